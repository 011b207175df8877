//! IEKF projection of the NMSKF posterior onto a minimal, possibly reduced, model
//! (III-B.2, eqs. 19–22) and its Laplace evidence (IV-A, eqs. 25–29).
//!
//! **Measurement.** The NMSKF is linear-Gaussian in the lifted state, so the data enter
//! the minimal model exactly through the likelihood
//! `L(x′) = p_NMSKF(z) · N(x′; µ′, P′) / N(x′; µ′₀, P′₀)`, a Gaussian form with
//! information `Λ = P′⁻¹ − P′₀⁻¹` and `η = P′⁻¹ µ′ − P′₀⁻¹ µ′₀`. The measurement
//! equation is `h(x) = g(x) − µ′` (eq. 21) weighted by the data information alone, so
//! the NMSKF's broad lifted prior is not counted a second time; the IEKF prior is the
//! primitive prior of V-A from which the lifted prior was moment-matched.
//!
//! **Constraints.** Each face carries `1 − (a² + b² + c²) = 0` (eq. 22) and a reduced
//! model adds its constraint set `c(x) = 0` (II-F). The iteration is Gauss–Newton on the
//! negative log posterior restricted to the constraint manifold (null-space steps), which
//! is the IEKF with perfect constraint measurements; the iteration count is reported.
//!
//! **Evidence.** With the conditional prior on the manifold and the Laplace formula
//! (eq. 29) for both the posterior mass and the prior normaliser:
//! `log p(z|M) = log p_NMSKF + c₀ − F(x̂) − ½ log det(TᵀHT) + F₀(x_m) + ½ log det(T_mᵀP₀⁻¹T_m)`,
//! exact for a linear-Gaussian model.
//!
//! **Wrench information** ([`Information::discount_wrench`]). The NMSKF also keeps the
//! information of its pose equations alone, `Λ_pose = Σ Hᵀ R⁻¹ H` (exact: they are
//! linear in the lift). What the rest of `Λ` says about the geometry comes from the
//! wrench equations and rests on the friction model (where along an edge a contact
//! sits, the tilt of a wall that the motion does not reveal); the projection may
//! weigh it by `ρ`: `Λ_pose + ρ (Λ − Λ_pose)`, a convex combination of two positive
//! semi-definite matrices, and likewise `η`. The estimate, its covariance and the
//! evidence are those of the weighted information.
//!
//! **Power likelihood** ([`Information::tempered`]). The data may enter as `L^τ`,
//! `0 < τ ≤ 1` (generalised Bayes for a misspecified model: Grünwald's learning rate,
//! the power posterior): `Λ`, `η` and the log-likelihood constant are scaled by `τ`,
//! and the estimate and the evidence are those of `L^τ p(x)`. A model error that is
//! coherent over many samples, such as the friction a contact model leaves out, is
//! then counted as `1/τ` fewer independent observations. The reported covariance is
//! the Laplace covariance of `L p(x)` at that estimate (the data counted once per
//! sample): on the simulator the power posterior's own, `1/τ` wider in variance,
//! was wider than the errors it covers.

use super::nmskf::{LiftedPosterior, PriorInverse};
use super::{Constraints, FilterError};
use crate::model::EcKind;
use nalgebra::{Cholesky, DMatrix, DMatrixView, DVector, Dyn, SymmetricEigen};
use std::borrow::Cow;

/// A lift `x′ = g(x)` with its Jacobian.
pub trait Lift {
    /// Dimension of the minimal (primitive) state.
    fn n_x(&self) -> usize;
    /// Dimension of the lifted state.
    fn n_lift(&self) -> usize;
    /// `g(x)` into `g`, `∂g/∂x` into `jac` (row-major n_lift × n_x).
    fn eval(&self, x: &[f64], g: &mut [f64], jac: &mut [f64]);
    /// The block structure of `∂g/∂x`, when it is block diagonal: per block the
    /// offset and length in `x`, then in `g`; `None` (the default) for a dense one.
    fn blocks(&self) -> Option<Vec<[usize; 4]>> {
        None
    }
    /// The second derivative of the lift along `v`, `g″(x)[v, v]`, into `out` (for
    /// the projection's geodesic acceleration). The default is the symmetric
    /// difference `g(x + v) + g(x − v) − 2 g(x)`, exact for a lift that is a
    /// polynomial of degree at most 3 in `x`, as every EC lift is (bilinear for v-f
    /// and f-v, trilinear for e-e); a lift of another kind should override it.
    fn second_directional(&self, x: &[f64], v: &[f64], out: &mut [f64]) {
        let (n, nl) = (self.n_x(), self.n_lift());
        let mut jac = vec![0.0; nl * n];
        let (mut g0, mut gm) = (vec![0.0; nl], vec![0.0; nl]);
        self.eval(x, &mut g0, &mut jac);
        let xp: Vec<f64> = x.iter().zip(v).map(|(a, b)| a + b).collect();
        let xm: Vec<f64> = x.iter().zip(v).map(|(a, b)| a - b).collect();
        self.eval(&xp, out, &mut jac);
        self.eval(&xm, &mut gm, &mut jac);
        for ((o, m), z) in out.iter_mut().zip(&gm).zip(&g0) {
            *o += m - 2.0 * z;
        }
    }
}

/// The lift of a CF: the EC lifts side by side.
#[derive(Clone, Debug)]
pub struct CfLift {
    kinds: Vec<EcKind>,
    n_x: usize,
    n_lift: usize,
}

impl CfLift {
    /// The lift of ECs of these kinds, in order.
    pub fn new(kinds: &[EcKind]) -> Self {
        CfLift {
            kinds: kinds.to_vec(),
            n_x: kinds.iter().map(|k| k.model().n_params()).sum(),
            n_lift: kinds.iter().map(|k| k.model().n_lift()).sum(),
        }
    }
}

impl Lift for CfLift {
    fn n_x(&self) -> usize {
        self.n_x
    }
    fn n_lift(&self) -> usize {
        self.n_lift
    }
    fn eval(&self, x: &[f64], g: &mut [f64], jac: &mut [f64]) {
        jac.iter_mut().for_each(|v| *v = 0.0);
        let (mut ox, mut ol) = (0, 0);
        let mut buf = Vec::new();
        for k in &self.kinds {
            let m = k.model();
            let (np, nl) = (m.n_params(), m.n_lift());
            m.lift(&x[ox..ox + np], &mut g[ol..ol + nl]);
            buf.resize(nl * np, 0.0);
            m.lift_jac(&x[ox..ox + np], &mut buf);
            for r in 0..nl {
                for c in 0..np {
                    jac[(ol + r) * self.n_x + ox + c] = buf[r * np + c];
                }
            }
            ox += np;
            ol += nl;
        }
    }
    fn blocks(&self) -> Option<Vec<[usize; 4]>> {
        let (mut ox, mut ol) = (0, 0);
        let mut out = Vec::with_capacity(self.kinds.len());
        for k in &self.kinds {
            let m = k.model();
            out.push([ox, m.n_params(), ol, m.n_lift()]);
            ox += m.n_params();
            ol += m.n_lift();
        }
        Some(out)
    }
}

/// The normalisation constraints of a CF's primitive parameters: unit normals (eq. 22)
/// and, for edge-edge, unit directions and a point gauge (closest point to the origin).
#[derive(Clone, Debug)]
pub struct Normalisation {
    rows: Vec<(usize, NormKind)>,
    n_x: usize,
}

#[derive(Clone, Copy, Debug)]
enum NormKind {
    /// `|v|² − 1` for the 3-vector at the offset.
    Unit,
    /// `p · u` for the point at the offset and the direction at offset + 3.
    Gauge,
}

impl Normalisation {
    /// Normalisation of ECs of these kinds, in order.
    pub fn new(kinds: &[EcKind]) -> Self {
        let mut rows = Vec::new();
        let mut o = 0;
        for k in kinds {
            match k {
                EcKind::VertexFace | EcKind::FaceVertex => rows.push((o + 3, NormKind::Unit)),
                EcKind::EdgeEdge => {
                    rows.push((o + 3, NormKind::Unit));
                    rows.push((o + 9, NormKind::Unit));
                    rows.push((o, NormKind::Gauge));
                    rows.push((o + 6, NormKind::Gauge));
                }
            }
            o += k.model().n_params();
        }
        Normalisation { rows, n_x: o }
    }
}

impl Constraints for Normalisation {
    fn len(&self) -> usize {
        self.rows.len()
    }
    fn eval(&self, x: &[f64], res: &mut [f64], jac: &mut [f64]) {
        jac.iter_mut().for_each(|v| *v = 0.0);
        for (r, (o, kind)) in self.rows.iter().enumerate() {
            match kind {
                NormKind::Unit => {
                    res[r] = x[*o] * x[*o] + x[o + 1] * x[o + 1] + x[o + 2] * x[o + 2] - 1.0;
                    for j in 0..3 {
                        jac[r * self.n_x + o + j] = 2.0 * x[o + j];
                    }
                }
                NormKind::Gauge => {
                    res[r] = (0..3).map(|j| x[o + j] * x[o + 3 + j]).sum();
                    for j in 0..3 {
                        jac[r * self.n_x + o + j] = x[o + 3 + j];
                        jac[r * self.n_x + o + 3 + j] = x[o + j];
                    }
                }
            }
        }
    }
    fn add_curvature(&self, _x: &[f64], lambda: &[f64], h: &mut DMatrix<f64>) -> bool {
        for ((o, kind), &l) in self.rows.iter().zip(lambda) {
            match kind {
                NormKind::Unit => {
                    for j in 0..3 {
                        h[(o + j, o + j)] += 2.0 * l;
                    }
                }
                NormKind::Gauge => {
                    for j in 0..3 {
                        h[(o + j, o + 3 + j)] += l;
                        h[(o + 3 + j, o + j)] += l;
                    }
                }
            }
        }
        true
    }
}

/// The data information of an NMSKF posterior (see the module docs).
#[derive(Clone, Debug)]
pub struct Information {
    /// `Λ = P′⁻¹ − P′₀⁻¹`, clamped to be positive semi-definite.
    pub lambda: DMatrix<f64>,
    /// `η = P′⁻¹ µ′ − P′₀⁻¹ µ′₀`.
    pub eta: DVector<f64>,
    /// Constant so that `log L(x′) = log_evidence + c0 − ½ x′ᵀΛx′ + ηᵀx′`.
    pub c0: f64,
    /// `log p_NMSKF(z)`.
    pub log_evidence: f64,
    /// Primitive prior mean.
    pub prior_x: DVector<f64>,
    /// Primitive prior covariance.
    pub prior_px: DMatrix<f64>,
    prior_info: DMatrix<f64>,
    /// The power `τ` of the likelihood (1 unless [`Information::tempered`]).
    tempering: f64,
}

fn spd_inverse_logdet(
    m: &DMatrix<f64>,
    what: &'static str,
) -> Result<(DMatrix<f64>, f64), FilterError> {
    let c = m
        .clone()
        .cholesky()
        .ok_or(FilterError::NotPositiveDefinite {
            what,
            dim: m.nrows(),
        })?;
    let ld = 2.0 * c.l().diagonal().iter().map(|v| v.ln()).sum::<f64>();
    Ok((c.inverse(), ld))
}

impl Information {
    /// The power likelihood `L^τ` (see the module docs): `Λ`, `η`, `c₀` and
    /// `log p_NMSKF(z)` scaled by `τ`. `τ = 1` leaves the information unchanged; a
    /// `τ` outside `(0, 1]` is an error.
    pub fn tempered(mut self, tau: f64) -> Result<Self, FilterError> {
        if !(tau > 0.0 && tau <= 1.0) {
            return Err(FilterError::InvalidSetting {
                what: "likelihood tempering",
                range: "(0, 1]",
                value: tau,
            });
        }
        if tau < 1.0 {
            self.lambda *= tau;
            self.eta *= tau;
            self.c0 *= tau;
            self.log_evidence *= tau;
            self.tempering *= tau;
        }
        Ok(self)
    }

    /// Weigh the information that does not come from the pose equations by `ρ ∈ [0, 1]`:
    /// `Λ = Λ_pose + ρ (Λ − Λ_pose)` and likewise `η` (see the module docs). No change
    /// when the posterior does not track its pose information or `ρ = 1`; a `ρ`
    /// outside `[0, 1]` is an error.
    pub fn discount_wrench(
        mut self,
        post: &LiftedPosterior,
        rho: f64,
    ) -> Result<Self, FilterError> {
        if !(0.0..=1.0).contains(&rho) {
            return Err(FilterError::InvalidSetting {
                what: "weight of the wrench information",
                range: "[0, 1]",
                value: rho,
            });
        }
        let Some((lp, ep)) = &post.pose_information else {
            return Ok(self);
        };
        if rho == 1.0 || lp.nrows() != self.lambda.nrows() {
            return Ok(self);
        }
        // ρ Λ + (1 − ρ) Λ_pose: a convex combination of two positive semi-definite
        // matrices, so no clamping is needed.
        self.lambda = &self.lambda * rho + lp * (1.0 - rho);
        self.eta = &self.eta * rho + ep * (1.0 - rho);
        Ok(self)
    }

    /// The information behind a reported covariance ([`laplace_covariance`]): the
    /// wrench's weighed by `ρ ∈ [0, 1]` and the pose equations' corrected for the noise
    /// of the measured poses, `C(Λ_pose, Λ_noise) + ρ (Λ − Λ_pose)` of the plain
    /// posterior (no tempering). `Λ_noise` is what the pose noise alone lends the pose
    /// rows ([`LiftedPosterior::pose_noise_information`]) and `C` removes it, between 0
    /// and `Λ_pose` ([`corrected_information`]). Without pose information in the
    /// posterior, the plain information; a `ρ` outside `[0, 1]` is an error.
    pub fn reported(post: &LiftedPosterior, rho: f64) -> Result<Self, FilterError> {
        if !(0.0..=1.0).contains(&rho) {
            return Err(FilterError::InvalidSetting {
                what: "weight of the wrench information in the reported covariance",
                range: "[0, 1]",
                value: rho,
            });
        }
        let mut info = Information::from_posterior(post)?;
        let Some((lp, _)) = &post.pose_information else {
            return Ok(info);
        };
        if lp.nrows() != info.lambda.nrows() {
            return Ok(info);
        }
        let pose = match &post.pose_noise_information {
            Some(ln) if ln.nrows() == lp.nrows() => corrected_information(lp, ln),
            _ => lp.clone(),
        };
        info.lambda = (&info.lambda - lp) * rho + pose;
        Ok(info)
    }

    /// Data information of a lifted posterior.
    pub fn from_posterior(post: &LiftedPosterior) -> Result<Self, FilterError> {
        let (pi, ld) = spd_inverse_logdet(&post.p, "NMSKF posterior covariance")?;
        let priors = post
            .prior_inverses
            .0
            .get_or_init(|| {
                let (lifted, lifted_log_det) =
                    spd_inverse_logdet(&post.prior_p, "NMSKF prior covariance")?;
                let (primitive, _) = spd_inverse_logdet(&post.prior_px, "IEKF prior covariance")?;
                Ok(PriorInverse {
                    lifted,
                    lifted_log_det,
                    primitive,
                })
            })
            .as_ref()
            .map_err(Clone::clone)?;
        let (p0i, ld0) = (&priors.lifted, priors.lifted_log_det);
        let lam = &pi - p0i;
        let lam = (&lam + lam.transpose()) * 0.5;
        // Clamped to positive semi-definite where round-off (in directions the data
        // leave unobserved) makes it indefinite: a Cholesky factorisation of Λ + δI,
        // δ at round-off level, proves it is not (the usual case, far cheaper than
        // the eigendecomposition that clamps).
        let delta = 1e-12 * lam.diagonal().amax().max(1e-300);
        let shifted = &lam + DMatrix::identity(lam.nrows(), lam.ncols()) * delta;
        let lambda = if shifted.cholesky().is_some() {
            lam
        } else {
            let eig = SymmetricEigen::new(lam);
            let vals = eig.eigenvalues.map(|v| v.max(0.0));
            &eig.eigenvectors * DMatrix::from_diagonal(&vals) * eig.eigenvectors.transpose()
        };
        let eta = &pi * &post.mu - p0i * &post.prior_mu;
        let c0 = -0.5 * post.mu.dot(&(&pi * &post.mu))
            + 0.5 * post.prior_mu.dot(&(p0i * &post.prior_mu))
            - 0.5 * ld
            + 0.5 * ld0;
        let prior_info = priors.primitive.clone();
        Ok(Information {
            lambda,
            eta,
            c0,
            log_evidence: post.log_evidence,
            prior_x: post.prior_x.clone(),
            prior_px: post.prior_px.clone(),
            prior_info,
            tempering: 1.0,
        })
    }
}

/// The information `Λ` less the part `N` that noise alone would give, kept between 0
/// and `Λ` in the Loewner order: `S (I − S⁺ N S⁺)₊ S` with `S = Λ^{1/2}` (`⁺` the
/// pseudo-inverse, `(·)₊` the eigenvalues clamped at 0). In a direction where `N`
/// reaches `Λ` nothing is left; where `N ≪ Λ`, nearly `Λ`. (Clamping `Λ − N` itself
/// at 0 could exceed `Λ` in other directions.)
pub fn corrected_information(lambda: &DMatrix<f64>, noise: &DMatrix<f64>) -> DMatrix<f64> {
    let sym = |m: &DMatrix<f64>| (m + m.transpose()) * 0.5;
    let eig = SymmetricEigen::new(sym(lambda));
    let top = eig.eigenvalues.amax().max(0.0);
    let tol = 1e-12 * top;
    let root = eig
        .eigenvalues
        .map(|v| if v > tol { v.sqrt() } else { 0.0 });
    let inv_root = root.map(|v| if v > 0.0 { 1.0 / v } else { 0.0 });
    let v = &eig.eigenvectors;
    let s = v * DMatrix::from_diagonal(&root) * v.transpose();
    let si = v * DMatrix::from_diagonal(&inv_root) * v.transpose();
    let m = SymmetricEigen::new(sym(&(&si * sym(noise) * &si)));
    let keep = m.eigenvalues.map(|mu| (1.0 - mu).max(0.0));
    let inner = &m.eigenvectors * DMatrix::from_diagonal(&keep) * m.eigenvectors.transpose();
    sym(&(&s * inner * &s))
}

/// Settings of the projection.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProjectionConfig {
    /// Maximum Gauss–Newton (IEKF) iterations.
    pub max_iterations: usize,
    /// Convergence tolerance on the Newton decrement (predicted decrease of the
    /// negative log posterior), in nats: far below what a Bayes factor resolves.
    pub tolerance: f64,
    /// The same tolerance relative to the objective's magnitude (for large values).
    pub relative_tolerance: f64,
    /// Relative singular-value tolerance for constraint ranks.
    pub rank_tol: f64,
    /// Geodesic acceleration of the damped Gauss–Newton step (Transtrum and Sethna,
    /// "Improvements to the Levenberg–Marquardt algorithm for nonlinear
    /// least-squares minimization", 2012): the step's second-order correction along
    /// the lift's curvature, taken where it is small against the step. Along the
    /// long curved valleys of a wrong hypothesis (a vertex position the data leave
    /// loose, coupled through the bilinear lift to a normal they fix) the damped step
    /// otherwise shrinks the loose direction by orders of magnitude and the iteration
    /// converges linearly, to the iteration cap.
    ///
    /// `Some(k)` uses it from iteration `k` on (0-based; a projection that converges
    /// sooner is untouched by it); `None`, the default, switches it off. On the bench
    /// run it ends 66 of the 67 projections that stop at the cap, takes the run's
    /// iterations from 6518 to 2164 and its time down by a third (`Some(0)`). It
    /// is off because the engine's decisions are worse with it: over seeds 100–139
    /// of `cube_in_corner` 26 clean runs instead of 32 (33 with the engine's dense
    /// re-linearisation), 15–17 spurious CF changes instead of 7–11. The wrong
    /// hypotheses it lets converge gain evidence (their minima lie below where the cap
    /// stopped them): on 4 of those seeds the primitive `v4 = v3` then wins at the
    /// CF4 gain, and a spurious CF5 gain follows.
    pub geodesic_acceleration: Option<usize>,
}

impl Default for ProjectionConfig {
    fn default() -> Self {
        ProjectionConfig {
            max_iterations: 60,
            tolerance: 1e-2,
            relative_tolerance: 1e-8,
            rank_tol: 1e-8,
            geodesic_acceleration: None,
        }
    }
}

/// Result of a projection.
#[derive(Clone, Debug)]
pub struct Projection {
    /// Minimal estimate `x̂` (primitive parameter layout).
    pub x: DVector<f64>,
    /// Its covariance on the constraint manifold (rank = manifold dimension).
    pub cov: DMatrix<f64>,
    /// Laplace log evidence `log p(z | M)` (eq. 29).
    pub log_evidence: f64,
    /// IEKF iterations used.
    pub iterations: usize,
    /// Whether the iteration met the tolerance.
    pub converged: bool,
    /// Parameter count in the paper's convention: primitive parameters minus the rank
    /// of the reduction constraints (face normalisation not subtracted).
    pub n_params: usize,
    /// Dimension of the constraint manifold (all constraints).
    pub dof: usize,
    /// The prior normaliser on the model's manifold, `F₀(x_m) + ½ log det(T_mᵀP₀⁻¹T_m)`
    /// of eq. 29: it depends on the prior and the constraints only, so a caller that
    /// projects the same model again under the same prior can pass it back
    /// ([`project_with_prior`]).
    pub prior_normaliser: f64,
}

struct Stacked<'a> {
    sets: Vec<&'a dyn Constraints>,
    n_x: usize,
    m: usize,
    res: Vec<f64>,
    jac: Vec<f64>,
}

impl<'a> Stacked<'a> {
    fn new(sets: Vec<&'a dyn Constraints>, n_x: usize) -> Self {
        let m = sets.iter().map(|s| s.len()).sum();
        Stacked {
            sets,
            n_x,
            m,
            res: vec![0.0; m],
            jac: vec![0.0; m * n_x],
        }
    }
    /// The normalisation of the unit normals, then the reduction's sets.
    fn with_normalisation(
        normalisation: &'a dyn Constraints,
        reduction: &[&'a dyn Constraints],
        n_x: usize,
    ) -> Self {
        let mut sets: Vec<&dyn Constraints> = vec![normalisation];
        sets.extend_from_slice(reduction);
        Stacked::new(sets, n_x)
    }
    /// [`Stacked::eval`] restricted to the rows in `keep`.
    fn eval_rows(&mut self, x: &[f64], keep: &[usize]) -> (DVector<f64>, DMatrix<f64>) {
        if keep.len() == self.m {
            return self.eval(x);
        }
        self.fill(x);
        let (res, jac, n) = (&self.res, &self.jac, self.n_x);
        (
            DVector::from_fn(keep.len(), |r, _| res[keep[r]]),
            DMatrix::from_fn(keep.len(), n, |r, c| jac[keep[r] * n + c]),
        )
    }
    /// `Σ λ_r ∇²c_r` of the sets that provide their curvature into `h` (`lambda` over
    /// all stacked rows).
    fn add_curvature(&self, x: &[f64], lambda: &[f64], h: &mut DMatrix<f64>) {
        let mut o = 0;
        for s in &self.sets {
            let l = s.len();
            let lam = &lambda[o..o + l];
            if lam.iter().any(|v| *v != 0.0) {
                s.add_curvature(x, lam, h);
            }
            o += l;
        }
    }
    /// Every set's residuals and Jacobian at `x` into the buffers (rows stacked, the
    /// Jacobian row-major).
    fn fill(&mut self, x: &[f64]) {
        let mut o = 0;
        for s in &self.sets {
            let l = s.len();
            s.eval(
                x,
                &mut self.res[o..o + l],
                &mut self.jac[o * self.n_x..(o + l) * self.n_x],
            );
            o += l;
        }
    }
    fn eval(&mut self, x: &[f64]) -> (DVector<f64>, DMatrix<f64>) {
        self.fill(x);
        (
            DVector::from_column_slice(&self.res),
            DMatrix::from_row_slice(self.m, self.n_x, &self.jac),
        )
    }
}

/// Solutions `M⁺ b` with a symmetric positive semi-definite matrix `M`: by Cholesky
/// where it is well conditioned (the usual case once redundant constraint rows are
/// left out), else by the eigen pseudo-inverse (eigenvalues below `tol` times the
/// largest dropped).
enum SymSolve {
    Cholesky(nalgebra::Cholesky<f64, nalgebra::Dyn>),
    Pinv(DMatrix<f64>),
}

impl SymSolve {
    fn new(m: &DMatrix<f64>, tol: f64) -> Self {
        // A tiny Cholesky pivot reveals a near-singular matrix: the pivots satisfy
        // λ_min ≤ min lᵢᵢ² and max lᵢᵢ² ≤ λ_max; their ratio is required to be far
        // above the tolerance.
        if let Some(c) = m.clone().cholesky() {
            let d = c.l_dirty().diagonal();
            let (lo, hi) = d.iter().fold((f64::INFINITY, 0.0_f64), |(lo, hi), v| {
                (lo.min(v * v), hi.max(v * v))
            });
            if lo > hi * tol * 1e4 {
                return SymSolve::Cholesky(c);
            }
        }
        SymSolve::Pinv(pinv_sym(m, tol))
    }

    fn solve(&self, b: &DVector<f64>) -> DVector<f64> {
        match self {
            SymSolve::Cholesky(c) => c.solve(b),
            SymSolve::Pinv(p) => p * b,
        }
    }
}

/// The damped KKT system of a constrained Gauss–Newton step, factored: `H = L Lᵀ`,
/// `B = L⁻¹ Cᵀ` and the Schur complement `C H⁻¹ Cᵀ = BᵀB` (by [`SymSolve`], so that
/// redundant constraints are harmless).
struct Kkt<'a> {
    hc: Cow<'a, Cholesky<f64, Dyn>>,
    /// `Bᵀ` and the Schur complement's solver, when there are constraints.
    constrained: Option<(DMatrix<f64>, SymSolve)>,
}

impl<'a> Kkt<'a> {
    fn new(hc: Cow<'a, Cholesky<f64, Dyn>>, cmt: &DMatrix<f64>) -> Self {
        let constrained = (cmt.ncols() > 0).then(|| {
            let mut b = cmt.clone();
            hc.l_dirty().solve_lower_triangular_mut(&mut b);
            let bt = b.transpose();
            let schur = SymSolve::new(&(&bt * &b), 1e-12);
            (bt, schur)
        });
        Kkt { hc, constrained }
    }

    /// `δ = −H⁻¹(g + Cᵀλ)` with `(C H⁻¹ Cᵀ) λ = c − C H⁻¹ g`, so that `C δ = −c`
    /// (`C H⁻¹ g = Bᵀ L⁻¹ g`); returns `(δ, λ)`.
    fn solve(
        &self,
        grad: &DVector<f64>,
        c: &DVector<f64>,
        cmt: &DMatrix<f64>,
    ) -> (DVector<f64>, DVector<f64>) {
        let mut lg = grad.clone();
        self.hc.l_dirty().solve_lower_triangular_mut(&mut lg);
        match &self.constrained {
            Some((bt, schur)) => {
                let lam = schur.solve(&(c - bt * &lg));
                (-self.hc.solve(&(grad + cmt * &lam)), lam)
            }
            None => (-self.hc.solve(grad), DVector::zeros(0)),
        }
    }
}

/// Pseudo-inverse of a symmetric positive semi-definite matrix (eigenvalues below
/// `tol` times the largest are dropped).
fn pinv_sym(m: &DMatrix<f64>, tol: f64) -> DMatrix<f64> {
    if m.nrows() == 0 {
        return DMatrix::zeros(0, 0);
    }
    let eig = SymmetricEigen::new((m + m.transpose()) * 0.5);
    let max = eig.eigenvalues.amax();
    let thr = (max * tol).max(1e-300);
    let inv = eig.eigenvalues.map(|v| if v > thr { 1.0 / v } else { 0.0 });
    &eig.eigenvectors * DMatrix::from_diagonal(&inv) * eig.eigenvectors.transpose()
}

/// A maximal set of linearly independent rows of `c` (in row order) and an
/// orthonormal basis of their span: Gram–Schmidt with pivoting, each step taking the
/// row with the most left outside the span so far (orthogonalised twice), until what
/// is left of every row is below `tol` of the largest row norm.
///
/// The pivoting makes the rank that of the singular values: in row order, an exact
/// dependency whose rows are nearly parallel to earlier ones (two nearly axis-aligned
/// faces set equal, each with its normalisation `1 − |n|² = 0`: the normalisation's
/// gradient is all but the `a` equality's) left a residual of round-off over the
/// small angle, 1e-8 for faces equal to 1e-11, and the spurious row took a true
/// direction (the wall's tilt) out of the tangent space: its reported σ was 1e-11.
fn row_basis(c: &DMatrix<f64>, tol: f64) -> (Vec<usize>, Vec<DVector<f64>>) {
    let (m, n) = c.shape();
    // Rows as columns: what is left of each outside the span so far, and its norm
    // (`None` once taken).
    let mut left = c.transpose();
    let mut norms: Vec<Option<f64>> = (0..m).map(|i| Some(left.column(i).norm())).collect();
    let scale = norms.iter().flatten().fold(0.0_f64, |a, &b| a.max(b));
    let mut basis: Vec<DVector<f64>> = Vec::new();
    let mut keep = Vec::new();
    while let Some((i, nmax)) = norms
        .iter()
        .enumerate()
        .filter_map(|(i, v)| v.map(|v| (i, v)))
        .fold(None, |b: Option<(usize, f64)>, x| match b {
            Some(b) if b.1 >= x.1 => Some(b),
            _ => Some(x),
        })
    {
        if !(nmax > tol * scale && nmax > 0.0) {
            break;
        }
        norms[i] = None;
        let mut r = left.column(i).into_owned();
        // Once more against the whole basis, against the drift of the updates.
        for b in &basis {
            let d = b.dot(&r);
            r.axpy(-d, b, 1.0);
        }
        let nr = r.norm();
        if nr.is_nan() || nr <= tol * scale {
            continue;
        }
        let u = r / nr;
        for (k, v) in norms.iter_mut().enumerate() {
            if v.is_some() {
                let mut col = left.column_mut(k);
                let d = u.dot(&col);
                col.axpy(-d, &u, 1.0);
                *v = Some(col.norm());
            }
        }
        basis.push(u);
        keep.push(i);
    }
    debug_assert!(basis.len() <= n.min(m));
    keep.sort_unstable();
    (keep, basis)
}

/// `r` minus its projection on the orthonormal `basis` (twice, for stability).
fn orthogonalise(r: &mut DVector<f64>, basis: &[DVector<f64>]) {
    for _ in 0..2 {
        for b in basis {
            let d = b.dot(r);
            r.axpy(-d, b, 1.0);
        }
    }
}

/// The rows of [`row_basis`].
fn independent_rows(c: &DMatrix<f64>, tol: f64) -> Vec<usize> {
    row_basis(c, tol).0
}

/// Orthonormal basis `T` (n × (n − rank)) of the null space of `C`: the orthogonal
/// complement of the row basis, completed from the coordinate axes.
fn null_basis(c: &DMatrix<f64>, tol: f64) -> DMatrix<f64> {
    let n = c.ncols();
    let (_, mut basis) = row_basis(c, tol);
    let rank = basis.len();
    let mut free: Vec<DVector<f64>> = Vec::new();
    // Axes well outside the span first; the second pass takes any remainder.
    for threshold in [0.1, 1e-8] {
        for j in 0..n {
            if rank + free.len() == n {
                break;
            }
            let mut v = DVector::zeros(n);
            v[j] = 1.0;
            orthogonalise(&mut v, &basis);
            let nv = v.norm();
            if nv > threshold {
                let v = v / nv;
                basis.push(v.clone());
                free.push(v);
            }
        }
    }
    let mut t = DMatrix::zeros(n, free.len());
    for (k, v) in free.iter().enumerate() {
        t.column_mut(k).copy_from(v);
    }
    t
}

/// Minimum-norm Newton steps `y ← y − Cᵀ(C Cᵀ)⁻¹ c(y)` onto the constraint manifold,
/// with the Jacobian at each new point, on the rows `keep` (else on independent rows
/// selected at each step), until `|c| < tol` or after `steps` steps.
fn onto_manifold(
    st: &mut Stacked,
    y: DVector<f64>,
    keep: Option<&[usize]>,
    steps: usize,
    tol: f64,
    rank_tol: f64,
) -> DVector<f64> {
    onto_manifold_evaluated(st, y, keep, steps, tol, rank_tol).0
}

/// Constraint values `c` and Jacobian `C` at a point.
type Evaluated = (DVector<f64>, DMatrix<f64>);

/// [`onto_manifold`], with the rows `keep` of `c` and `C` at the point returned where
/// the last step evaluated them there (so that the caller need not evaluate again).
fn onto_manifold_evaluated(
    st: &mut Stacked,
    mut y: DVector<f64>,
    keep: Option<&[usize]>,
    steps: usize,
    tol: f64,
    rank_tol: f64,
) -> (DVector<f64>, Option<Evaluated>) {
    for _ in 0..steps {
        let (cv, cm) = match keep {
            Some(rows) => st.eval_rows(y.as_slice(), rows),
            None => {
                let (cv, cm) = st.eval(y.as_slice());
                if cv.amax() < tol {
                    break;
                }
                let rows = independent_rows(&cm, rank_tol);
                (cv.select_rows(&rows), cm.select_rows(&rows))
            }
        };
        if cv.amax() < tol {
            return (y, keep.map(|_| (cv, cm)));
        }
        let cmt = cm.transpose();
        let z = SymSolve::new(&(&cm * &cmt), 1e-12).solve(&cv);
        let next = &y - &cmt * z;
        if !next.iter().all(|v| v.is_finite()) {
            return (y, keep.map(|_| (cv, cm)));
        }
        y = next;
    }
    (y, None)
}

/// Rank of the Jacobian of a constraint set at `x`.
pub fn constraint_rank(sets: &[&dyn Constraints], x: &DVector<f64>, tol: f64) -> usize {
    let mut st = Stacked::new(sets.to_vec(), x.len());
    let (_, c) = st.eval(x.as_slice());
    row_basis(&c, tol).0.len()
}

/// A point of the manifold `normalisation ∧ sets` near `x` (minimum-norm Newton steps
/// from `x`), for [`same_manifold`].
pub fn onto_constraints(
    normalisation: &dyn Constraints,
    sets: &[&dyn Constraints],
    x: &DVector<f64>,
    rank_tol: f64,
) -> DVector<f64> {
    let mut st = Stacked::with_normalisation(normalisation, sets, x.len());
    onto_manifold(&mut st, x.clone(), None, 30, 1e-12, rank_tol)
}

/// Whether the constraint sets `a` and `b` (each with the normalisation) describe the
/// same manifold near `x_a`, a point of `a`'s ([`onto_constraints`]): `x_a` satisfies
/// `b` as well, and `a`, `b` and both together have Jacobians of one rank there (the
/// same tangent space). Exact for constraints linear in the parameters (a vertex in a
/// plane through one of several vertices the base already puts in that plane); for
/// others a local statement. A projection onto either then gives the same estimate
/// and evidence.
pub fn same_manifold(
    normalisation: &dyn Constraints,
    a: &[&dyn Constraints],
    b: &[&dyn Constraints],
    x_a: &DVector<f64>,
    rank_tol: f64,
) -> bool {
    let n = x_a.len();
    let mut sa = Stacked::with_normalisation(normalisation, a, n);
    let (ca, ja) = sa.eval(x_a.as_slice());
    let mut sb = Stacked::with_normalisation(normalisation, b, n);
    let (cb, jb) = sb.eval(x_a.as_slice());
    let tol = 1e-9;
    if ca.amax() > tol || cb.amax() > tol {
        return false;
    }
    let ra = row_basis(&ja, rank_tol).0.len();
    let rb = row_basis(&jb, rank_tol).0.len();
    if ra != rb {
        return false;
    }
    let mut both = DMatrix::zeros(ja.nrows() + jb.nrows(), n);
    both.rows_mut(0, ja.nrows()).copy_from(&ja);
    both.rows_mut(ja.nrows(), jb.nrows()).copy_from(&jb);
    row_basis(&both, rank_tol).0.len() == ra
}

/// A constrained minimum: point, tangent basis, Gauss–Newton Hessian, objective,
/// iterations, convergence.
struct Minimum {
    x: DVector<f64>,
    t: DMatrix<f64>,
    hess: DMatrix<f64>,
    f: f64,
    iterations: usize,
    converged: bool,
}

/// A lift evaluated at a point: `g(x)` and its Jacobian (row-major).
struct Lifted {
    at: Option<DVector<f64>>,
    g: Vec<f64>,
    jg: Vec<f64>,
    /// `Λ g(x)` at the same point, once computed (the line search's value at the
    /// accepted point, reused by the next iteration's objective there).
    lg: Option<DVector<f64>>,
}

impl Lifted {
    /// `g(x)` and its Jacobian, evaluated unless they are already at `x` (bit for bit).
    fn eval(&mut self, lift: &dyn Lift, x: &DVector<f64>) -> (&[f64], &[f64]) {
        let same = self.at.as_ref().is_some_and(|a| {
            a.len() == x.len()
                && a.iter()
                    .zip(x.iter())
                    .all(|(a, b)| a.to_bits() == b.to_bits())
        });
        if !same {
            lift.eval(x.as_slice(), &mut self.g, &mut self.jg);
            self.at = Some(x.clone());
            self.lg = None;
        }
        (&self.g, &self.jg)
    }

    /// [`Lifted::eval`] and `Λ g(x)`, computed unless it is already at `x`.
    fn eval_lg(
        &mut self,
        lift: &dyn Lift,
        x: &DVector<f64>,
        lambda: &DMatrix<f64>,
    ) -> (&[f64], &[f64], &DVector<f64>) {
        self.eval(lift, x);
        let g = &self.g;
        let lg = self
            .lg
            .get_or_insert_with(|| lambda * DVector::from_column_slice(g));
        (&self.g, &self.jg, lg)
    }
}

/// Minimise `F(x) = ½ gᵀΛg − ηᵀg + ½ (x − x₀)ᵀ P₀⁻¹ (x − x₀)` on `c(x) = 0` by
/// constrained Gauss–Newton. With `lambda = None` only the prior term is used.
fn minimise(
    info: &Information,
    lift: &dyn Lift,
    data: bool,
    st: &mut Stacked,
    x_init: &DVector<f64>,
    cfg: &ProjectionConfig,
) -> Result<Minimum, FilterError> {
    let nx = lift.n_x();
    let nl = lift.n_lift();
    let blocks = lift.blocks();
    // The lift `g(x)` and its Jacobian, and the point they were evaluated at (the line
    // search's last evaluation is the next iteration's point).
    let mut lifted = Lifted {
        at: None,
        g: vec![0.0; nl],
        jg: vec![0.0; nl * nx],
        lg: None,
    };
    let objective = |x: &DVector<f64>, lifted: &mut Lifted| -> (f64, DVector<f64>, DMatrix<f64>) {
        let dx = x - &info.prior_x;
        let pdx = &info.prior_info * &dx;
        let mut f = 0.5 * dx.dot(&pdx);
        let mut grad = pdx;
        let mut hess = info.prior_info.clone();
        if data {
            let (g, jg, lg) = lifted.eval_lg(lift, x, &info.lambda);
            let gv = DVector::from_column_slice(g);
            // The row-major Jacobian read as `J` (row stride n_x) and as `Jᵀ`
            // (column-major), without copies: the products read the same entries.
            let jm = DMatrixView::from_slice_with_strides(jg, nl, nx, nx, 1);
            let jt = DMatrixView::from_slice(jg, nx, nl);
            f += 0.5 * gv.dot(lg) - info.eta.dot(&gv);
            grad += jt * (lg - &info.eta);
            match &blocks {
                // Jᵀ Λ J with a block-diagonal J (one block per EC): Λ J one
                // column block at a time, then Jᵀ (Λ J) one row block at a time.
                Some(bl) => {
                    let mut lj = DMatrix::zeros(nl, nx);
                    for &[ox, np, ol, nb] in bl {
                        lj.columns_mut(ox, np).copy_from(
                            &(info.lambda.columns(ol, nb) * jm.view((ol, ox), (nb, np))),
                        );
                    }
                    for &[ox, np, ol, nb] in bl {
                        let rows = jt.view((ox, ol), (np, nb)) * lj.rows(ol, nb);
                        let mut hr = hess.rows_mut(ox, np);
                        hr += rows;
                    }
                }
                None => {
                    let jm = jm.into_owned();
                    hess += jm.transpose() * &info.lambda * &jm
                }
            }
        }
        (f, grad, hess)
    };
    // The objective's value alone, for the line search.
    let value = |x: &DVector<f64>, lifted: &mut Lifted| -> f64 {
        let dx = x - &info.prior_x;
        let mut f = 0.5 * dx.dot(&(&info.prior_info * &dx));
        if data {
            let (g, _, lg) = lifted.eval_lg(lift, x, &info.lambda);
            let gv = DVector::from_column_slice(g);
            f += 0.5 * gv.dot(lg) - info.eta.dot(&gv);
        }
        f
    };
    // Start on the constraint manifold: Newton steps of minimum norm onto c(x) = 0
    // (a reduced model's start rarely satisfies its constraints, e.g. v4 = v2).
    // (On independent rows, see below, selected at each step.)
    let mut x = onto_manifold(st, x_init.clone(), None, 30, 1e-12, cfg.rank_tol);
    // Redundant rows (f2 = f1 together with both normalisations) make C Cᵀ singular;
    // the iteration uses a maximal independent subset of the rows at the start, and
    // the rest hold with them on the manifold.
    let keep = {
        let (_, cm) = st.eval(x.as_slice());
        independent_rows(&cm, cfg.rank_tol)
    };
    let mut converged = false;
    let mut iterations = 0;
    let mut rho = 0.0_f64;
    let mut damping = 0.0_f64;
    let mut lam_full: Option<Vec<f64>> = None;
    // `c` and `C` at the accepted point, as its restoration evaluated them.
    let mut c_at_x: Option<Evaluated> = None;
    for it in 0..cfg.max_iterations {
        iterations = it + 1;
        let (f, grad, hess) = objective(&x, &mut lifted);
        let (cv, cm) = c_at_x
            .take()
            .unwrap_or_else(|| st.eval_rows(x.as_slice(), &keep));
        // Constrained Gauss–Newton step through the Schur complement of the KKT
        // system: δ = −H⁻¹(∇F + Cᵀλ), (C H⁻¹ Cᵀ) λ = c − C H⁻¹ ∇F, with a
        // pseudo-inverse so that redundant constraints (e.g. f2 = f1 with both
        // normalisations) are harmless. `damping` μ adds μ diag(H) (Levenberg–
        // Marquardt).
        // With the last step's multipliers, the constraints' curvature joins H (the
        // Hessian of the Lagrangian F + λᵀc): on the unit-normal spheres the step is
        // then Newton's instead of a tangent step that overshoots by |n′| where the
        // data prefer another length (the projections of the bench run took 20.6
        // iterations on average, 123 of 977 hit the cap; now 11.7, 23 of 614). Where
        // it makes H indefinite, the Gauss–Newton H alone.
        // (The factor that proves it positive definite is the undamped step's.)
        let curved = lam_full.as_ref().and_then(|l| {
            let mut h = hess.clone();
            st.add_curvature(x.as_slice(), l, &mut h);
            h.clone().cholesky().map(|c| (h, c))
        });
        let (hl, hl_factor) = match &curved {
            Some((h, c)) => (h, Some(c)),
            None => (&hess, None),
        };
        // `Cᵀ`, for every solve of this iteration.
        let cmt = cm.transpose();
        // The step for a damping μ, with the KKT system's factors (which its
        // acceleration reuses).
        let solve = |damping: f64| -> Result<(DVector<f64>, DVector<f64>, Kkt<'_>), FilterError> {
            let hc = match (hl_factor, damping > 0.0) {
                (Some(c), false) => Cow::Borrowed(c),
                _ => {
                    let mut h = hl.clone();
                    if damping > 0.0 {
                        for i in 0..nx {
                            h[(i, i)] *= 1.0 + damping;
                        }
                    }
                    Cow::Owned(h.cholesky().ok_or(FilterError::NotPositiveDefinite {
                        what: "IEKF information",
                        dim: nx,
                    })?)
                }
            };
            let kkt = Kkt::new(hc, &cmt);
            let (delta, lam) = kkt.solve(&grad, &cv, &cmt);
            Ok((delta, lam, kkt))
        };
        // The lift's Jacobian at x, for the acceleration (the line search moves
        // `lifted` to its trial points).
        let j_at_x = (data && cfg.geodesic_acceleration.is_some_and(|from| it >= from))
            .then(|| lifted.jg.clone());
        // Geodesic acceleration: with r(x) = Lᵀg(x) (Λ = L Lᵀ) the residual, its
        // second derivative along δ is Lᵀ g″[δ, δ], and the correction `a` solves the
        // same damped KKT system with the gradient Jᵀ Λ g″[δ, δ] and the constraints'
        // second derivative c″[δ, δ] (so that x + δ + a/2 stays on the manifold to
        // second order); it is used where 2‖a‖ ≤ ¾‖δ‖ in the norm of diag(H).
        let accelerated = |delta: &DVector<f64>, kkt: &Kkt, st: &mut Stacked| {
            let j0 = j_at_x.as_ref()?;
            let mut gpp = DVector::zeros(nl);
            lift.second_directional(x.as_slice(), delta.as_slice(), gpp.as_mut_slice());
            let jt = DMatrixView::from_slice(j0, nx, nl);
            let b = jt * (&info.lambda * gpp);
            let cpp = if keep.is_empty() {
                DVector::zeros(0)
            } else {
                let (cp, _) = st.eval_rows((&x + delta).as_slice(), &keep);
                let (cn, _) = st.eval_rows((&x - delta).as_slice(), &keep);
                cp + cn - &cv * 2.0
            };
            let (a, _) = kkt.solve(&b, &cpp, &cmt);
            let norm = |v: &DVector<f64>| {
                v.iter()
                    .enumerate()
                    .map(|(i, e)| e * e * hess[(i, i)])
                    .sum::<f64>()
                    .sqrt()
            };
            (a.iter().all(|v| v.is_finite()) && 2.0 * norm(&a) <= 0.75 * norm(delta))
                .then(|| delta + a * 0.5)
        };
        let violation = cv.amax();
        // Restoration: minimum-norm Newton steps back onto the manifold, with the
        // Jacobian at the restored point (the evaluation computes it anyway); a chord
        // method with this iteration's C converged too slowly after long steps along
        // curved constraints, and the merit then rejected them. Down to 1e-11, a
        // decade inside the convergence test's 1e-10 (at 1e-13 the last Newton step
        // of each restoration only polished round-off).
        let restore = |y: DVector<f64>, st: &mut Stacked| {
            let (y, evaluated) =
                onto_manifold_evaluated(st, y, Some(&keep), 6, 1e-11, cfg.rank_tol);
            let c = evaluated.unwrap_or_else(|| st.eval_rows(y.as_slice(), &keep));
            (y, c)
        };
        // The step is accepted on the exact-penalty merit F + ρ‖c‖₁ (ρ above the
        // multipliers), so that an infeasible iterate cannot run away. A rejected
        // step raises the damping first: along the curved valleys of the bilinear
        // lift (a poorly determined vertex position coupled with a well determined
        // normal) shortening the Gauss–Newton step in every direction alike crawls,
        // while damping shortens it in the poorly determined directions. Backtracking
        // along the last step is the fallback.
        let (mut delta, mut multipliers, mut kkt) = solve(damping)?;
        // Newton decrement: the predicted decrease of F in nats (scale-free).
        let decrement = -grad.dot(&delta);
        let mut accepted = false;
        let mut x_new = x.clone();
        let mut step = 1.0;
        let m_ref = |rho: f64| f + rho * cv.iter().map(|v| v.abs()).sum::<f64>();
        for attempt in 0..28 {
            rho = rho.max(2.0 * multipliers.amax() + 1e-9);
            let backtracking = attempt >= 8;
            if backtracking {
                step *= 0.5;
            }
            let trial = match backtracking {
                false => accelerated(&delta, &kkt, st).unwrap_or_else(|| &delta * step),
                true => &delta * step,
            };
            let (y, c_new) = restore(&x + trial, st);
            x_new = y;
            let cy = &c_new.0;
            let m_new = value(&x_new, &mut lifted) + rho * cy.iter().map(|v| v.abs()).sum::<f64>();
            let m0 = m_ref(rho);
            if m_new.is_finite() && m_new <= m0 + 1e-9 * (1.0 + m0.abs()) {
                accepted = true;
                c_at_x = Some(c_new);
                if !backtracking {
                    // A step that the quadratic model predicted well lowers the damping.
                    let predicted = -grad.dot(&delta) - 0.5 * delta.dot(&(&hess * &delta));
                    let ratio = (m0 - m_new) / predicted.abs().max(1e-300);
                    if ratio > 0.75 {
                        damping = if damping < 1e-9 { 0.0 } else { damping / 3.0 };
                    }
                }
                break;
            }
            if !backtracking {
                damping = if damping == 0.0 { 1e-4 } else { damping * 4.0 };
                if attempt < 7 {
                    (delta, multipliers, kkt) = solve(damping)?;
                }
            }
        }
        if !accepted {
            // No step decreases the merit: x is a minimum to working precision if the
            // predicted decrease is small, otherwise the iteration is stuck.
            converged = violation < 1e-10
                && decrement.abs() < (10.0 * cfg.tolerance).max(1e-6 * (1.0 + f.abs()));
            break;
        }
        let mut lf = vec![0.0; st.m];
        for (k, &r) in keep.iter().enumerate() {
            lf[r] = multipliers[k];
        }
        lam_full = Some(lf);
        x = x_new;
        if !x.iter().all(|v| v.is_finite()) {
            return Err(FilterError::NonFinite {
                what: "IEKF iterate",
            });
        }
        // (A damped step understates the decrement, by about 1 + μ where H is well
        // conditioned; along a loose direction of an ill-conditioned H by up to
        // μ max(diag H) / λ_min(H), so that a crawl may stop early here.)
        let tol = cfg.tolerance.max(cfg.relative_tolerance * (1.0 + f.abs()));
        let small = decrement.abs() * (1.0 + damping) < tol;
        if small && violation < 1e-10 {
            converged = true;
            break;
        }
    }
    // (The Laplace term of eq. 29 keeps the Gauss–Newton Hessian of F on the tangent
    // space. With the normalisations' curvature Σλ∇²c added there as well, the
    // reductions' own curvature being unknown, equivalent models — v5 in the plane
    // through v1, v2 or v3 perpendicular to ez, the same plane once f-f holds —
    // differed by thousands of nats where the multipliers were large.)
    let (f, _, hess) = objective(&x, &mut lifted);
    let (cv, cm) = st.eval(x.as_slice());
    // The rows left out must hold with the others (they do where they were redundant).
    converged &= cv.amax() < 1e-8;
    let t = null_basis(&cm, cfg.rank_tol);
    Ok(Minimum {
        x,
        t,
        hess,
        f,
        iterations,
        converged,
    })
}

fn log_det_spd(a: &DMatrix<f64>, what: &'static str) -> Result<f64, FilterError> {
    if a.nrows() == 0 {
        return Ok(0.0);
    }
    let c = a
        .clone()
        .cholesky()
        .ok_or(FilterError::NotPositiveDefinite {
            what,
            dim: a.nrows(),
        })?;
    Ok(2.0 * c.l().diagonal().iter().map(|v| v.ln()).sum::<f64>())
}

/// Project the NMSKF posterior onto a model (eqs. 19–22) and compute its Laplace
/// evidence (eq. 29).
///
/// `normalisation` holds the model-independent constraints (unit normals, eq. 22);
/// `reduction` the hypothesis' constraint sets (II-F). `x_init` is the starting
/// point (e.g. the unlifted NMSKF mean, or the previous estimate).
pub fn project(
    info: &Information,
    lift: &dyn Lift,
    normalisation: &dyn Constraints,
    reduction: &[&dyn Constraints],
    x_init: &DVector<f64>,
    cfg: &ProjectionConfig,
) -> Result<Projection, FilterError> {
    project_with_prior(info, lift, normalisation, reduction, x_init, cfg, None)
}

/// [`project`] with the prior normaliser of an earlier projection of the same model
/// under the same prior ([`Projection::prior_normaliser`]), which saves its
/// minimisation; `None` computes it.
pub fn project_with_prior(
    info: &Information,
    lift: &dyn Lift,
    normalisation: &dyn Constraints,
    reduction: &[&dyn Constraints],
    x_init: &DVector<f64>,
    cfg: &ProjectionConfig,
    prior_normaliser: Option<f64>,
) -> Result<Projection, FilterError> {
    let nx = lift.n_x();
    if nx == 0 {
        return Ok(Projection {
            x: DVector::zeros(0),
            cov: DMatrix::zeros(0, 0),
            log_evidence: info.log_evidence,
            iterations: 0,
            converged: true,
            n_params: 0,
            dof: 0,
            prior_normaliser: 0.0,
        });
    }
    if x_init.len() != nx || info.prior_x.len() != nx {
        return Err(FilterError::Dimension {
            what: "IEKF state",
            expected: nx,
            found: x_init.len(),
        });
    }
    let mut st = Stacked::with_normalisation(normalisation, reduction, nx);
    let Minimum {
        x,
        t,
        hess,
        f,
        iterations,
        converged,
    } = minimise(info, lift, true, &mut st, x_init, cfg)?;
    let a = t.transpose() * &hess * &t;
    let ld_a = log_det_spd(&a, "IEKF information on the constraint manifold")?;
    // The reported covariance counts the data once per sample: with a power
    // likelihood, the Hessian of its data part divided by τ (the estimate and the
    // evidence stay the power posterior's).
    let a_cov = if info.tempering < 1.0 {
        let h = (&hess - &info.prior_info) / info.tempering + &info.prior_info;
        t.transpose() * h * &t
    } else {
        a.clone()
    };
    let cov = tangent_covariance(&t, a_cov, nx)?;
    // Prior normaliser on the manifold.
    let prior_normaliser = match prior_normaliser {
        Some(v) => v,
        None => {
            let prior_min = minimise(info, lift, false, &mut st, &info.prior_x, cfg)?;
            let a0 = prior_min.t.transpose() * &prior_min.hess * &prior_min.t;
            let ld_a0 = log_det_spd(&a0, "prior information on the constraint manifold")?;
            prior_min.f + 0.5 * ld_a0
        }
    };
    let log_evidence = info.log_evidence + info.c0 - f - 0.5 * ld_a + prior_normaliser;
    let n_params = nx - constraint_rank(reduction, &x, cfg.rank_tol);
    if !log_evidence.is_finite() {
        return Err(FilterError::NonFinite {
            what: "log evidence",
        });
    }
    Ok(Projection {
        x,
        cov,
        log_evidence,
        iterations,
        converged,
        n_params,
        dof: t.ncols(),
        prior_normaliser,
    })
}

/// The Laplace covariance of a model at `x` under `info`: `T (Tᵀ H T)⁻¹ Tᵀ` with `T`
/// an orthonormal basis of the tangent space of the constraints (the normalisation
/// and `reduction`) at `x` and `H = Jᵀ Λ J + P₀⁻¹` the Gauss–Newton Hessian of the
/// objective of eq. (19)–(22) (`J` the lift's Jacobian). At a projection's own
/// estimate and information it is the covariance the projection reports; with
/// [`Information::reported`], the reported covariance of the engine's features.
pub fn laplace_covariance(
    info: &Information,
    lift: &dyn Lift,
    normalisation: &dyn Constraints,
    reduction: &[&dyn Constraints],
    x: &DVector<f64>,
    cfg: &ProjectionConfig,
) -> Result<DMatrix<f64>, FilterError> {
    let nx = lift.n_x();
    if x.len() != nx || info.prior_info.nrows() != nx {
        return Err(FilterError::Dimension {
            what: "IEKF state",
            expected: nx,
            found: x.len(),
        });
    }
    let mut st = Stacked::with_normalisation(normalisation, reduction, nx);
    let (_, cm) = st.eval(x.as_slice());
    let t = null_basis(&cm, cfg.rank_tol);
    let nl = lift.n_lift();
    let (mut g, mut jg) = (vec![0.0; nl], vec![0.0; nl * nx]);
    lift.eval(x.as_slice(), &mut g, &mut jg);
    let jm = DMatrix::from_row_slice(nl, nx, &jg);
    let h = jm.transpose() * &info.lambda * &jm + &info.prior_info;
    tangent_covariance(&t, t.transpose() * h * &t, nx)
}

/// `T A⁻¹ Tᵀ` (symmetrised) for the information `A` on the tangent space with basis
/// `T` (n × k); zero when `k = 0`, an error when `A` is not positive definite.
fn tangent_covariance(
    t: &DMatrix<f64>,
    a: DMatrix<f64>,
    n: usize,
) -> Result<DMatrix<f64>, FilterError> {
    if t.ncols() == 0 {
        return Ok(DMatrix::zeros(n, n));
    }
    let ai = a
        .cholesky()
        .map(|c| c.inverse())
        .ok_or(FilterError::NotPositiveDefinite {
            what: "IEKF information on the constraint manifold",
            dim: t.ncols(),
        })?;
    let cov = t * ai * t.transpose();
    Ok((&cov + cov.transpose()) * 0.5)
}

/// A starting point for the projection from a lifted mean (the paper: "setting the
/// minimal state equal to the current estimate of the non-minimal filter").
///
/// For v-f and f-v blocks (lift `[n ⊗ point; n; d]`) the normal and offset are read off the lift and the point is
/// the least-squares solution of `N = n pᵀ`, then the face is scaled to a unit normal;
/// other kinds fall back to `fallback` (e.g. the linearisation point).
pub fn unlift(kinds: &[EcKind], mu: &DVector<f64>, fallback: &DVector<f64>) -> DVector<f64> {
    let mut x = fallback.clone();
    let (mut ox, mut ol) = (0, 0);
    for k in kinds {
        let m = k.model();
        if matches!(k, EcKind::VertexFace | EcKind::FaceVertex) {
            let n = nalgebra::Vector3::new(mu[ol + 9], mu[ol + 10], mu[ol + 11]);
            let nn = n.norm_squared();
            if nn > 1e-12 {
                let mut p = nalgebra::Vector3::zeros();
                for j in 0..3 {
                    p[j] = (0..3).map(|i| mu[ol + 3 * i + j] * n[i]).sum::<f64>() / nn;
                }
                let s = nn.sqrt();
                for j in 0..3 {
                    x[ox + j] = p[j];
                    x[ox + 3 + j] = n[j] / s;
                }
                x[ox + 6] = mu[ol + 12] / s;
            }
        }
        ox += m.n_params();
        ol += m.n_lift();
    }
    x
}
