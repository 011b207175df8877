//! The IEKF projection (eqs. 19–22) on a curved constraint: a unit normal `|n| = 1`
//! fitted to a lifted posterior that prefers another length (the data fix `n` only up
//! to scale). The minimum of `½ (n − m)ᵀ Λ (n − m)` on the sphere with an isotropic
//! `Λ` is `m / |m|` in closed form; the prior is constant on the sphere.
//!
//! With the constraint's curvature in the Hessian of the Lagrangian
//! (`Constraints::add_curvature`) the constrained Gauss–Newton step is Newton's step on
//! the sphere; without it the tangent step overshoots by `|m|` when `|m| > 1`, and the
//! iteration crawls under its damping.

mod iekf_support;

use nalgebra::{DMatrix, DVector, Vector3};
use polyfeat::filter::iekf::{project, Information, Lift, ProjectionConfig};
use polyfeat::filter::Constraints;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// `x′ = x` on three coordinates.
struct Identity;

impl Lift for Identity {
    fn n_x(&self) -> usize {
        3
    }
    fn n_lift(&self) -> usize {
        3
    }
    fn eval(&self, x: &[f64], g: &mut [f64], jac: &mut [f64]) {
        g.copy_from_slice(x);
        jac.iter_mut().for_each(|v| *v = 0.0);
        for i in 0..3 {
            jac[i * 3 + i] = 1.0;
        }
    }
}

/// `|x|² − 1 = 0`, with (`curved`) or without its curvature `∇²c = 2 I`.
struct Sphere {
    curved: bool,
}

impl Constraints for Sphere {
    fn len(&self) -> usize {
        1
    }
    fn eval(&self, x: &[f64], res: &mut [f64], jac: &mut [f64]) {
        res[0] = x.iter().map(|v| v * v).sum::<f64>() - 1.0;
        for (j, v) in jac.iter_mut().zip(x) {
            *j = 2.0 * v;
        }
    }
    fn add_curvature(&self, _x: &[f64], lambda: &[f64], h: &mut DMatrix<f64>) -> bool {
        if self.curved {
            for i in 0..3 {
                h[(i, i)] += 2.0 * lambda[0];
            }
        }
        self.curved
    }
}

fn information(m: &Vector3<f64>, sigma: f64) -> Information {
    iekf_support::information(
        m.as_slice(),
        DMatrix::identity(3, 3) * (sigma * sigma),
        100.0,
    )
}

#[test]
fn projection_onto_a_sphere_reaches_the_closed_form_in_few_newton_steps() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let cfg = ProjectionConfig::default();
    let none: Vec<&dyn Constraints> = Vec::new();
    let (mut cases, mut with_curvature, mut without) = (0, 0, 0);
    for _ in 0..40 {
        // A direction, a length the data prefer, and a start up to 60° away on the sphere.
        let dir = Vector3::from_fn(|_, _| rng.random_range(-1.0..1.0)).normalize();
        let len = rng.random_range(0.3..5.0);
        let m = dir * len;
        let perp = dir.cross(&Vector3::from_fn(|_, _| rng.random_range(-1.0..1.0)));
        let angle: f64 = rng.random_range(0.05..1.0);
        let start = (dir * angle.cos() + perp.normalize() * angle.sin()).normalize();
        let info = information(&m, 0.01);
        let x0 = DVector::from_column_slice(start.as_slice());
        let curved = Sphere { curved: true };
        let p = project(&info, &Identity, &curved, &none, &x0, &cfg).expect("projection");
        assert!(p.converged, "|m| = {len:.2}: not converged");
        // The tolerance (nats) bounds the angle left: ½ Λ |m| ε² ≤ tolerance.
        let err = (Vector3::new(p.x[0], p.x[1], p.x[2]) - dir).norm();
        let bound = (2.0 * cfg.tolerance / (1e4 * len)).sqrt();
        assert!(
            err < bound,
            "|m| = {len:.2}: error {err:e} from m/|m| (bound {bound:e})"
        );
        assert!(
            p.iterations <= 10,
            "|m| = {len:.2}: {} iterations",
            p.iterations
        );
        with_curvature += p.iterations;
        let flat = Sphere { curved: false };
        let q = project(&info, &Identity, &flat, &none, &x0, &cfg).expect("projection");
        without += q.iterations;
        cases += 1;
    }
    assert_eq!(cases, 40);
    println!(
        "iterations over {cases} cases: {with_curvature} with the curvature, {without} without"
    );
    assert!(
        2 * with_curvature < without,
        "the curvature should at least halve the iterations: {with_curvature} vs {without}"
    );
}

/// The normalisation's curvature `Σ λ_r ∇²c_r` (unit normals and edge directions, the
/// e-e gauge `p · u = 0`) against central differences of its Jacobian.
#[test]
fn normalisation_curvature_matches_finite_differences() {
    use polyfeat::filter::iekf::Normalisation;
    use polyfeat::model::EcKind;
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let kinds = [EcKind::VertexFace, EcKind::EdgeEdge, EcKind::FaceVertex];
    let norm = Normalisation::new(&kinds);
    let n = kinds.iter().map(|k| k.model().n_params()).sum::<usize>();
    let m = norm.len();
    let jac_at = |x: &[f64]| {
        let mut res = vec![0.0; m];
        let mut jac = vec![0.0; m * n];
        norm.eval(x, &mut res, &mut jac);
        jac
    };
    let mut points = 0;
    for _ in 0..25 {
        let x: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
        let lambda: Vec<f64> = (0..m).map(|_| rng.random_range(-3.0..3.0)).collect();
        let mut h = DMatrix::zeros(n, n);
        assert!(norm.add_curvature(&x, &lambda, &mut h));
        let step = 1e-6;
        for j in 0..n {
            let (mut xp, mut xm) = (x.clone(), x.clone());
            xp[j] += step;
            xm[j] -= step;
            let (jp, jm) = (jac_at(&xp), jac_at(&xm));
            for i in 0..n {
                let fd: f64 = (0..m)
                    .map(|r| lambda[r] * (jp[r * n + i] - jm[r * n + i]) / (2.0 * step))
                    .sum();
                assert!(
                    (fd - h[(i, j)]).abs() < 1e-6 * (1.0 + fd.abs()),
                    "∂²/∂x{i}∂x{j}: {} vs finite differences {fd}",
                    h[(i, j)]
                );
            }
        }
        points += 1;
    }
    assert!(points >= 20, "checked {points} points");
}
