//! The IEKF projection's geodesic acceleration (`ProjectionConfig::geodesic_acceleration`,
//! Transtrum and Sethna 2012) and the lift's second directional derivative it rests on.
//!
//! - Every EC lift's `Lift::second_directional` (the symmetric difference
//!   `g(x + v) + g(x − v) − 2 g(x)`, exact for lifts of degree ≤ 3) against central
//!   differences of the analytic Jacobian, `(J(x + hv) − J(x − hv)) v / 2h`.
//! - Rosenbrock's valley as a projection: the lift `g(x) = (x₀, x₁ − x₀²)` with a
//!   likelihood of mean `(1, 0)` and standard deviations `(0.1, 0.001)` is the
//!   function `50 (1 − x₀)² + 5·10⁵ (x₁ − x₀²)²`, whose minimum is `(1, 1)` in closed
//!   form (the prior is 10⁶ times broader and moves it by less than 10⁻⁵). From the
//!   classic start `(−1.2, 1)` the damped Gauss–Newton iteration crawls along the
//!   curved valley; with the acceleration it reaches the minimum.

mod iekf_support;

use nalgebra::{DMatrix, DVector};
use polyfeat::filter::iekf::{project, CfLift, Information, Lift, ProjectionConfig};
use polyfeat::filter::Constraints;
use polyfeat::model::EcKind;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[test]
fn ec_lifts_second_directional_derivative_matches_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let kinds = [EcKind::VertexFace, EcKind::FaceVertex, EcKind::EdgeEdge];
    let lift = CfLift::new(&kinds);
    let (n, nl) = (lift.n_x(), lift.n_lift());
    let jac_at = |x: &[f64]| {
        let mut g = vec![0.0; nl];
        let mut jac = vec![0.0; nl * n];
        lift.eval(x, &mut g, &mut jac);
        jac
    };
    let mut points = 0;
    for _ in 0..25 {
        let x: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
        // Directions of the size of a real step and of a long one.
        let scale = if points % 2 == 0 { 1e-2 } else { 1.0 };
        let v: Vec<f64> = (0..n)
            .map(|_| scale * rng.random_range(-1.0..1.0))
            .collect();
        let mut out = vec![0.0; nl];
        lift.second_directional(&x, &v, &mut out);
        let h = 1e-6;
        let xp: Vec<f64> = x.iter().zip(&v).map(|(a, b)| a + h * b).collect();
        let xm: Vec<f64> = x.iter().zip(&v).map(|(a, b)| a - h * b).collect();
        let (jp, jm) = (jac_at(&xp), jac_at(&xm));
        for (i, o) in out.iter().enumerate() {
            let fd: f64 = (0..n)
                .map(|c| (jp[i * n + c] - jm[i * n + c]) / (2.0 * h) * v[c])
                .sum();
            assert!(
                (fd - o).abs() < 1e-6 * (scale * scale + fd.abs()),
                "row {i}: g''[v, v] = {o} vs finite differences {fd}"
            );
        }
        points += 1;
    }
    assert!(points >= 20, "checked {points} points");
}

/// `g(x) = (x₀, x₁ − x₀²)`.
struct Valley;

impl Lift for Valley {
    fn n_x(&self) -> usize {
        2
    }
    fn n_lift(&self) -> usize {
        2
    }
    fn eval(&self, x: &[f64], g: &mut [f64], jac: &mut [f64]) {
        g[0] = x[0];
        g[1] = x[1] - x[0] * x[0];
        jac.copy_from_slice(&[1.0, 0.0, -2.0 * x[0], 1.0]);
    }
}

/// No constraint.
struct Free;

impl Constraints for Free {
    fn len(&self) -> usize {
        0
    }
    fn eval(&self, _x: &[f64], _res: &mut [f64], _jac: &mut [f64]) {}
}

fn valley_information() -> Information {
    let p = DMatrix::from_diagonal(&DVector::from_column_slice(&[1e-2, 1e-6]));
    iekf_support::information(&[1.0, 0.0], p, 1e6)
}

#[test]
fn geodesic_acceleration_follows_rosenbrock_valley_to_its_minimum() {
    let info = valley_information();
    let none: Vec<&dyn Constraints> = Vec::new();
    let x0 = DVector::from_column_slice(&[-1.2, 1.0]);
    let plain = ProjectionConfig::default();
    let accelerated = ProjectionConfig {
        geodesic_acceleration: Some(0),
        ..plain
    };
    let a = project(&info, &Valley, &Free, &none, &x0, &accelerated).expect("projection");
    let p = project(&info, &Valley, &Free, &none, &x0, &plain).expect("projection");
    // The tolerance (nats) bounds the distance left: ½ λ_min ε² ≤ tolerance, with
    // λ_min of the Hessian JᵀΛJ at (1, 1) (J = [1 0; −2 1], Λ = diag(100, 10⁶)).
    let j = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, -2.0, 1.0]);
    let h = j.transpose() * DMatrix::from_diagonal(&DVector::from_column_slice(&[1e2, 1e6])) * j;
    let lambda_min: f64 = h.symmetric_eigenvalues().min();
    let bound = (2.0 * accelerated.tolerance / lambda_min).sqrt();
    let err = |x: &DVector<f64>| ((x[0] - 1.0).powi(2) + (x[1] - 1.0).powi(2)).sqrt();
    println!(
        "accelerated: {} iterations, converged {}, error {:.2e}; plain: {} iterations, \
         converged {}, error {:.2e} (bound {bound:.2e})",
        a.iterations,
        a.converged,
        err(&a.x),
        p.iterations,
        p.converged,
        err(&p.x)
    );
    assert!(a.converged, "accelerated: not converged");
    assert!(
        err(&a.x) < bound,
        "accelerated: error {:.2e} from (1, 1), bound {bound:.2e}",
        err(&a.x)
    );
    assert!(
        a.iterations < p.iterations,
        "accelerated: {} iterations, plain: {}",
        a.iterations,
        p.iterations
    );
}
