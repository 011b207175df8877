//! Linear-Gaussian checks of the filter layer against closed forms:
//! the implicit update equals the Gaussian posterior, and the Laplace evidence of the
//! IEKF projection equals the exact Gaussian marginal likelihood, with and without a
//! linear reduction constraint.

use nalgebra::{DMatrix, DVector};
use polyfeat::filter::iekf::{project, Information, Lift, ProjectionConfig};
use polyfeat::filter::kalman::implicit_update;
use polyfeat::filter::nmskf::LiftedPosterior;
use polyfeat::filter::Constraints;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random_spd(rng: &mut ChaCha8Rng, n: usize, scale: f64) -> DMatrix<f64> {
    let a = DMatrix::from_fn(n, n, |_, _| rng.random_range(-1.0..1.0));
    (&a * a.transpose() + DMatrix::identity(n, n) * 0.5) * scale
}

fn random_vec(rng: &mut ChaCha8Rng, n: usize, scale: f64) -> DVector<f64> {
    DVector::from_fn(n, |_, _| rng.random_range(-scale..scale))
}

fn log_gauss(y: &DVector<f64>, mean: &DVector<f64>, cov: &DMatrix<f64>) -> f64 {
    let c = cov.clone().cholesky().expect("spd");
    let d = y - mean;
    let q = d.dot(&c.solve(&d));
    let ld = 2.0 * c.l().diagonal().iter().map(|v| v.ln()).sum::<f64>();
    -0.5 * (q + ld + y.len() as f64 * (2.0 * std::f64::consts::PI).ln())
}

#[test]
fn implicit_update_equals_closed_form_posterior() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut checked = 0;
    for _ in 0..25 {
        let n = rng.random_range(2..7);
        let m = rng.random_range(1..6);
        let x0 = random_vec(&mut rng, n, 2.0);
        let p0 = random_spd(&mut rng, n, 1.0);
        let a = DMatrix::from_fn(m, n, |_, _| rng.random_range(-1.0..1.0));
        let r = random_spd(&mut rng, m, 0.1);
        let z = random_vec(&mut rng, m, 3.0);
        // h(x, z) = z − A x: ∂h/∂x = −A, ∂h/∂z = I.
        let h_lin = &z - &a * &x0;
        let up = implicit_update(&x0, &p0, &x0, &h_lin, &(-&a), &DMatrix::identity(m, m), &r)
            .expect("update");
        let ri = r.clone().try_inverse().unwrap();
        let p0i = p0.clone().try_inverse().unwrap();
        let post_p = (&p0i + a.transpose() * &ri * &a).try_inverse().unwrap();
        let post_x = &post_p * (&p0i * &x0 + a.transpose() * &ri * &z);
        assert!((&up.x - &post_x).amax() < 1e-9 * (1.0 + post_x.amax()));
        assert!((&up.p - &post_p).amax() < 1e-9 * (1.0 + post_p.amax()));
        // Its log-likelihood is the exact predictive density of z.
        let pred = log_gauss(&z, &(&a * &x0), &(&a * &p0 * a.transpose() + &r));
        assert!((up.log_likelihood - pred).abs() < 1e-9 * pred.abs().max(1.0));
        checked += 1;
    }
    assert_eq!(checked, 25);
}

/// A linear lift `x′ = A x + b`.
struct LinearLift {
    a: DMatrix<f64>,
    b: DVector<f64>,
}

impl Lift for LinearLift {
    fn n_x(&self) -> usize {
        self.a.ncols()
    }
    fn n_lift(&self) -> usize {
        self.a.nrows()
    }
    fn eval(&self, x: &[f64], g: &mut [f64], jac: &mut [f64]) {
        let xv = DVector::from_column_slice(x);
        let gv = &self.a * xv + &self.b;
        g.copy_from_slice(gv.as_slice());
        for r in 0..self.a.nrows() {
            for c in 0..self.a.ncols() {
                jac[r * self.a.ncols() + c] = self.a[(r, c)];
            }
        }
    }
}

struct NoConstraint;
impl Constraints for NoConstraint {
    fn len(&self) -> usize {
        0
    }
    fn eval(&self, _x: &[f64], _res: &mut [f64], _jac: &mut [f64]) {}
}

/// `C x = c` (a linear reduction).
struct LinearConstraint {
    c: DMatrix<f64>,
    rhs: DVector<f64>,
}
impl Constraints for LinearConstraint {
    fn len(&self) -> usize {
        self.c.nrows()
    }
    fn eval(&self, x: &[f64], res: &mut [f64], jac: &mut [f64]) {
        let v = &self.c * DVector::from_column_slice(x) - &self.rhs;
        res.copy_from_slice(v.as_slice());
        for r in 0..self.c.nrows() {
            for k in 0..self.c.ncols() {
                jac[r * self.c.ncols() + k] = self.c[(r, k)];
            }
        }
    }
}

/// Run a linear KF in the lifted space over `k` linear measurements and return the
/// lifted posterior, the stacked measurement matrix, values and noise.
#[allow(clippy::type_complexity)]
fn linear_nmskf(
    rng: &mut ChaCha8Rng,
    lift: &LinearLift,
    x0: &DVector<f64>,
    p0: &DMatrix<f64>,
    k: usize,
) -> (LiftedPosterior, DMatrix<f64>, DVector<f64>, DMatrix<f64>) {
    let nl = lift.n_lift();
    let mu0 = &lift.a * x0 + &lift.b;
    let pl0 = &lift.a * p0 * lift.a.transpose();
    let (mut mu, mut p) = (mu0.clone(), pl0.clone());
    let mut hs = DMatrix::zeros(0, nl);
    let mut ys = DVector::zeros(0);
    let mut rs = DMatrix::zeros(0, 0);
    let mut ll = 0.0;
    for _ in 0..k {
        let m = 2;
        let h = DMatrix::from_fn(m, nl, |_, _| rng.random_range(-1.0..1.0));
        let r = random_spd(rng, m, 0.05);
        let y = random_vec(rng, m, 1.0);
        let h_lin = &y - &h * &mu;
        let up = implicit_update(&mu, &p, &mu, &h_lin, &(-&h), &DMatrix::identity(m, m), &r)
            .expect("update");
        ll += up.log_likelihood;
        mu = up.x;
        p = up.p;
        let n0 = hs.nrows();
        hs = hs.insert_rows(n0, m, 0.0);
        hs.view_mut((n0, 0), (m, nl)).copy_from(&h);
        ys = ys.insert_rows(n0, m, 0.0);
        ys.rows_mut(n0, m).copy_from(&y);
        let mut rn = DMatrix::zeros(n0 + m, n0 + m);
        rn.view_mut((0, 0), (n0, n0)).copy_from(&rs);
        rn.view_mut((n0, n0), (m, m)).copy_from(&r);
        rs = rn;
    }
    let post = LiftedPosterior {
        kinds: vec![],
        mu,
        p,
        prior_mu: mu0,
        prior_p: pl0,
        prior_x: x0.clone(),
        prior_px: p0.clone(),
        lin: x0.clone(),
        log_evidence: ll,
        pose_information: None,
        pose_noise_information: None,
        prior_inverses: Default::default(),
    };
    (post, hs, ys, rs)
}

/// A random linear-Gaussian case: dimension, lift, primitive prior, and the lifted
/// posterior after 5 measurements (see [`linear_nmskf`]).
#[allow(clippy::type_complexity)]
fn random_case(
    rng: &mut ChaCha8Rng,
) -> (
    usize,
    LinearLift,
    DVector<f64>,
    DMatrix<f64>,
    (LiftedPosterior, DMatrix<f64>, DVector<f64>, DMatrix<f64>),
) {
    let n = rng.random_range(2..6);
    let lift = LinearLift {
        a: random_spd(rng, n, 1.0),
        b: random_vec(rng, n, 1.0),
    };
    let x0 = random_vec(rng, n, 1.0);
    let p0 = random_spd(rng, n, 2.0);
    let out = linear_nmskf(rng, &lift, &x0, &p0, 5);
    (n, lift, x0, p0, out)
}

#[test]
fn laplace_evidence_is_exact_for_linear_gaussian_models() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut checked = 0;
    for _ in 0..20 {
        let (n, lift, x0, p0, (post, hs, ys, rs)) = random_case(&mut rng);
        let info = Information::from_posterior(&post).expect("information");
        let proj = project(
            &info,
            &lift,
            &NoConstraint,
            &[],
            &x0,
            &ProjectionConfig::default(),
        )
        .expect("projection");
        let ha = &hs * &lift.a;
        let exact = log_gauss(
            &ys,
            &(&hs * (&lift.a * &x0 + &lift.b)),
            &(&ha * &p0 * ha.transpose() + &rs),
        );
        let rel = (proj.log_evidence - exact).abs() / exact.abs().max(1.0);
        assert!(
            rel <= 1e-9,
            "relative error {rel}: {} vs {}",
            proj.log_evidence,
            exact
        );
        // The projected posterior is the exact posterior of x.
        let ri = rs.clone().try_inverse().unwrap();
        let p0i = p0.clone().try_inverse().unwrap();
        let pp = (&p0i + ha.transpose() * &ri * &ha).try_inverse().unwrap();
        let xp = &pp * (&p0i * &x0 + ha.transpose() * &ri * (&ys - &hs * &lift.b));
        assert!((&proj.x - &xp).amax() < 1e-8 * (1.0 + xp.amax()));
        assert!((&proj.cov - &pp).amax() < 1e-8 * (1.0 + pp.amax()));
        assert_eq!(proj.n_params, n);
        checked += 1;
    }
    assert_eq!(checked, 20);
}

/// The power likelihood `L^τ` of a linear-Gaussian model: the projection's estimate is
/// the exact posterior mean with the noise covariance `R/τ`, its covariance the plain
/// posterior's (noise `R`), and its evidence is
/// `log ∫ L^τ p dx = log N(y; H x₀, H P₀ Hᵀ + R/τ) + c`, with
/// `c = log[(2π)^{−mτ/2} |R|^{−τ/2}] − log[(2π)^{−m/2} |R/τ|^{−1/2}]` (the constant
/// by which `L^τ` differs from the Gaussian density with covariance `R/τ`).
#[test]
fn tempered_projection_is_the_power_posterior_in_closed_form() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut checked = 0;
    for case in 0..20 {
        let tau = [0.5, 0.3, 0.8, 1.0][case % 4];
        let (_, lift, x0, p0, (post, hs, ys, rs)) = random_case(&mut rng);
        let info = Information::from_posterior(&post)
            .and_then(|i| i.tempered(tau))
            .expect("information");
        let proj = project(
            &info,
            &lift,
            &NoConstraint,
            &[],
            &x0,
            &ProjectionConfig::default(),
        )
        .expect("projection");
        let ha = &hs * &lift.a;
        let rt = &rs / tau;
        let m = ys.len() as f64;
        let ld_r = rs.clone().cholesky().unwrap().ln_determinant();
        let ld_rt = rt.clone().cholesky().unwrap().ln_determinant();
        let c = -0.5 * m * tau * (2.0 * std::f64::consts::PI).ln() - 0.5 * tau * ld_r
            + 0.5 * m * (2.0 * std::f64::consts::PI).ln()
            + 0.5 * ld_rt;
        let exact = log_gauss(
            &ys,
            &(&hs * (&lift.a * &x0 + &lift.b)),
            &(&ha * &p0 * ha.transpose() + &rt),
        ) + c;
        let rel = (proj.log_evidence - exact).abs() / exact.abs().max(1.0);
        assert!(rel <= 1e-9, "τ = {tau}: {} vs {exact}", proj.log_evidence);
        // The estimate is the power posterior's (noise R/τ)...
        let ri = rt.clone().try_inverse().unwrap();
        let p0i = p0.clone().try_inverse().unwrap();
        let pp = (&p0i + ha.transpose() * &ri * &ha).try_inverse().unwrap();
        let xp = &pp * (&p0i * &x0 + ha.transpose() * &ri * (&ys - &hs * &lift.b));
        assert!((&proj.x - &xp).amax() < 1e-8 * (1.0 + xp.amax()));
        // ... and the covariance the plain posterior's (noise R).
        let ri1 = rs.clone().try_inverse().unwrap();
        let pp1 = (&p0i + ha.transpose() * &ri1 * &ha).try_inverse().unwrap();
        assert!((&proj.cov - &pp1).amax() < 1e-8 * (1.0 + pp1.amax()));
        checked += 1;
    }
    assert_eq!(checked, 20);
    // Outside (0, 1] the setting is refused.
    let (post, ..) = linear_nmskf(
        &mut rng,
        &LinearLift {
            a: DMatrix::identity(2, 2),
            b: DVector::zeros(2),
        },
        &DVector::zeros(2),
        &DMatrix::identity(2, 2),
        1,
    );
    for bad in [0.0, -1.0, 1.5, f64::NAN] {
        assert!(Information::from_posterior(&post)
            .unwrap()
            .tempered(bad)
            .is_err());
    }
}

#[test]
fn laplace_evidence_with_a_linear_reduction_equals_the_conditional_prior_marginal() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut checked = 0;
    for _ in 0..20 {
        let n = rng.random_range(3..6);
        let lift = LinearLift {
            a: random_spd(&mut rng, n, 1.0),
            b: random_vec(&mut rng, n, 1.0),
        };
        let x0 = random_vec(&mut rng, n, 1.0);
        let p0 = random_spd(&mut rng, n, 2.0);
        let (post, hs, ys, rs) = linear_nmskf(&mut rng, &lift, &x0, &p0, 4);
        let q = rng.random_range(1..n);
        let c = DMatrix::from_fn(q, n, |_, _| rng.random_range(-1.0..1.0));
        let rhs = random_vec(&mut rng, q, 0.5);
        let red = LinearConstraint {
            c: c.clone(),
            rhs: rhs.clone(),
        };
        let info = Information::from_posterior(&post).expect("information");
        let proj = project(
            &info,
            &lift,
            &NoConstraint,
            &[&red],
            &x0,
            &ProjectionConfig::default(),
        )
        .expect("projection");
        // Exact: the prior conditioned on C x = rhs is Gaussian (singular covariance).
        let s = &c * &p0 * c.transpose();
        let kc = &p0 * c.transpose() * s.clone().try_inverse().unwrap();
        let xc = &x0 + &kc * (&rhs - &c * &x0);
        let pc = &p0 - &kc * &c * &p0;
        let ha = &hs * &lift.a;
        let exact = log_gauss(
            &ys,
            &(&hs * (&lift.a * &xc + &lift.b)),
            &(&ha * &pc * ha.transpose() + &rs),
        );
        let rel = (proj.log_evidence - exact).abs() / exact.abs().max(1.0);
        assert!(
            rel <= 1e-9,
            "relative error {rel}: {} vs {}",
            proj.log_evidence,
            exact
        );
        assert_eq!(proj.n_params, n - q);
        assert!((&c * &proj.x - &rhs).amax() < 1e-9);
        checked += 1;
    }
    assert_eq!(checked, 20);
}
