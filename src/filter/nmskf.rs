//! The Non-Minimal State Kalman Filter (III-B.1, eqs. 15–18) for a contact formation.
//!
//! **State.** Each elementary contact contributes its lift `x′_i = g_i(x_i)` (for v-f:
//! `[n pᵀ, n, d]`, 13 numbers). The pose equations (2) are *exactly* linear in `x′`, so
//! they are processed without linearisation error.
//!
//! **Wrench equation.** The wrench coordinates `φ` have no dynamics: the paper
//! re-initialises them with a large `P_φ` at every step (eqs. 11–14). In the limit of an
//! uninformative `P_φ` this is the same as eliminating `φ`: the wrench only says that
//! `w` lies in the span of the CF's wrench base, which leaves `6 − r` scalar equations
//! for a base of rank `r` (a `k`-EC model keeps `6 − k` degrees of freedom, so a
//! contact *gain* — a force outside the span — is detected). With `W` the whitening of
//! the wrench noise, `N` an orthonormal basis of the complement of `span(W Ĝ)` and `φ̂`
//! the least-squares wrench coordinates, the equation
//! `Nᵀ W (w − Σ φ̂_i G_i(x′_i)) = 0` is linear in `x′` (exactly so for v-f, whose base
//! is linear in its lift); only `φ̂` and `N` are taken at the current estimate.
//!
//! **Noise.** Each equation's noise is `D Σ_z Dᵀ` with `D = ∂h/∂z` evaluated at a
//! *minimal* linearisation point with unit normals (the previous minimal estimate).
//! Evaluating `D` at the non-minimal estimate would let the estimate and its noise
//! shrink together towards the trivial solution `x′ = 0` of the homogeneous pose
//! equation (the collapse seen in a BFL implementation).
//!
//! **Process model** (eqs. 11–14, 15–16): geometry static; every diagonal variance is
//! kept above `floor_std²` so the filter never becomes "too accurate".
//!
//! All equations of one sample are decorrelated jointly (Cholesky of `R_eff`) and
//! processed as scalar Joseph-form updates, which keeps `P` symmetric positive definite.

use super::{cubature, FilterError, NoiseModel, PriorConfig};
use crate::geometry::Sample;
use crate::model::EcKind;
use nalgebra::{DMatrix, DVector, Matrix6, SymmetricEigen, Vector6};

/// Settings of the NMSKF.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NmskfConfig {
    /// Measurement noise used by the filter.
    pub noise: NoiseModel,
    /// Lower bound on the standard deviation of every lifted-state element.
    pub floor_std: f64,
    /// Relative singular-value tolerance for the rank of the wrench base.
    pub rank_tol: f64,
    /// Coulomb friction coefficient used as noise: at each contact a tangential
    /// force of standard deviation `friction · |φ̂_i|` per tangent direction acts at
    /// the contact point (V-A: ≈ 5 N at 28 N). Zero disables it.
    pub friction: f64,
}

impl NmskfConfig {
    /// Defaults with the given noise model.
    pub fn new(noise: NoiseModel) -> Self {
        NmskfConfig {
            noise,
            floor_std: 1e-7,
            rank_tol: 1e-6,
            friction: 0.0,
        }
    }
}

/// One elementary contact's block of the lifted state.
#[derive(Clone, Debug)]
pub struct Block {
    /// EC kind.
    pub kind: EcKind,
    /// Offset of the block in the lifted state.
    pub offset: usize,
    /// Minimal linearisation point (primitive parameters) for the noise Jacobians.
    pub lin: Vec<f64>,
    /// Prior mean of the primitive parameters.
    pub prior_x: DVector<f64>,
    /// Prior covariance of the primitive parameters.
    pub prior_px: DMatrix<f64>,
    /// Lifted prior mean.
    pub prior_mu: DVector<f64>,
    /// Lifted prior covariance.
    pub prior_p: DMatrix<f64>,
}

/// What one NMSKF update produced.
#[derive(Clone, Debug, PartialEq)]
pub struct UpdateInfo {
    /// Normalised innovation squared of the sample.
    pub nis: f64,
    /// Number of scalar equations `n_h` (pose equations + wrench rank complement).
    pub n_h: usize,
    /// `log p(η)` of the sample: contribution to the NMSKF log marginal likelihood.
    pub log_likelihood: f64,
    /// Wrench decomposition (eq. 30): `φ̂` per EC after the update.
    pub phi: Vec<f64>,
    /// Standard deviation of each `φ̂_i` (from the wrench noise).
    pub phi_std: Vec<f64>,
    /// `‖w − Ĝ φ̂‖` (force part, N) and (moment part, N·m).
    pub residual: [f64; 2],
}

/// The lifted posterior handed to the IEKF projection (eq. 18).
#[derive(Clone, Debug)]
pub struct LiftedPosterior {
    /// EC kinds in block order.
    pub kinds: Vec<EcKind>,
    /// Posterior mean `µ′`.
    pub mu: DVector<f64>,
    /// Posterior covariance `P′`.
    pub p: DMatrix<f64>,
    /// Lifted prior mean.
    pub prior_mu: DVector<f64>,
    /// Lifted prior covariance (block diagonal).
    pub prior_p: DMatrix<f64>,
    /// Primitive prior mean (IEKF prior).
    pub prior_x: DVector<f64>,
    /// Primitive prior covariance (IEKF prior, block diagonal).
    pub prior_px: DMatrix<f64>,
    /// Minimal linearisation point (concatenated blocks).
    pub lin: DVector<f64>,
    /// Accumulated `log p(z)` of the NMSKF.
    pub log_evidence: f64,
}

/// The NMSKF of one contact formation.
#[derive(Clone, Debug)]
pub struct Nmskf {
    cfg: NmskfConfig,
    whiten: Matrix6<f64>,
    blocks: Vec<Block>,
    mu: DVector<f64>,
    p: DMatrix<f64>,
    log_evidence: f64,
}

/// The paper's prior covariance (V-A) for a new EC's primitive parameters.
pub fn default_prior_cov(kind: EcKind, prior: &PriorConfig) -> DMatrix<f64> {
    let sp2 = prior.sigma_p().powi(2);
    let sn2 = prior.sigma_abc.powi(2);
    let sd2 = prior.sigma_d().powi(2);
    let diag: Vec<f64> = match kind {
        EcKind::VertexFace | EcKind::FaceVertex => vec![sp2, sp2, sp2, sn2, sn2, sn2, sd2],
        EcKind::EdgeEdge => vec![sp2, sp2, sp2, sn2, sn2, sn2, sp2, sp2, sp2, sn2, sn2, sn2],
    };
    DMatrix::from_diagonal(&DVector::from_vec(diag))
}

/// Linear gauge equations `aᵀ x′ = 1` (with a loose tolerance σ) fixing the scale of
/// a block's lift at its prior mean.
fn gauge_rows(kind: EcKind, x: &[f64], nl: usize) -> Vec<(DVector<f64>, f64)> {
    match kind {
        // Both lifts are [n ⊗ point (9); n (3); d] with n at 9..12.
        EcKind::VertexFace | EcKind::FaceVertex => {
            let n = nalgebra::Vector3::new(x[3], x[4], x[5]);
            let s = n.norm();
            if s < 1e-12 {
                return vec![];
            }
            let mut a = DVector::zeros(nl);
            for i in 0..3 {
                a[9 + i] = n[i] / s / s;
            }
            vec![(a, 1e-2)]
        }
        _ => vec![],
    }
}

impl Nmskf {
    /// An NMSKF with no contact (free space).
    pub fn new(cfg: NmskfConfig) -> Result<Self, FilterError> {
        let l = cfg
            .noise
            .wrench
            .cholesky()
            .ok_or(FilterError::NotPositiveDefinite {
                what: "wrench noise covariance",
                dim: 6,
            })?;
        let whiten = l
            .l()
            .try_inverse()
            .ok_or(FilterError::NotPositiveDefinite {
                what: "wrench noise covariance",
                dim: 6,
            })?;
        Ok(Nmskf {
            cfg,
            whiten,
            blocks: Vec::new(),
            mu: DVector::zeros(0),
            p: DMatrix::zeros(0, 0),
            log_evidence: 0.0,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &NmskfConfig {
        &self.cfg
    }

    /// The blocks (one per EC).
    pub fn blocks(&self) -> &[Block] {
        &self.blocks
    }

    /// Number of ECs.
    pub fn n_contacts(&self) -> usize {
        self.blocks.len()
    }

    /// Lifted mean.
    pub fn mean(&self) -> &DVector<f64> {
        &self.mu
    }

    /// Lifted covariance.
    pub fn covariance(&self) -> &DMatrix<f64> {
        &self.p
    }

    /// Accumulated log marginal likelihood of everything processed.
    pub fn log_evidence(&self) -> f64 {
        self.log_evidence
    }

    /// Add an EC with a Gaussian prior on its primitive parameters (contact gain,
    /// II-E). The lifted prior is moment-matched (see [`cubature`]); the new block is
    /// independent of the existing ones. The prior mean is also the first minimal
    /// linearisation point.
    pub fn add_contact(
        &mut self,
        kind: EcKind,
        prior_x: &DVector<f64>,
        prior_px: &DMatrix<f64>,
    ) -> Result<(), FilterError> {
        let model = kind.model();
        let np = model.n_params();
        let nl = model.n_lift();
        if prior_x.len() != np {
            return Err(FilterError::Dimension {
                what: "prior of a new contact",
                expected: np,
                found: prior_x.len(),
            });
        }
        let (mut mu_b, mut p_b) =
            cubature::propagate(prior_x, prior_px, nl, |x, out| model.lift(x, out))?;
        // Gauge: the pose and (φ-free) wrench equations are homogeneous in the scale of
        // the lift, so the scale is a pure gauge freedom that only the weak prior would
        // fix (σ_abc = 2 on a unit normal). Left free, the estimate can drift through
        // zero and flip. Pin it with the linear equation `n_lin · n = 1` folded into the
        // lifted prior (so the IEKF's data information, P′⁻¹ − P′₀⁻¹, excludes it).
        for (a, sigma) in gauge_rows(kind, prior_x.as_slice(), nl) {
            let pa = &p_b * &a;
            let s = a.dot(&pa) + sigma * sigma;
            let innov = 1.0 - a.dot(&mu_b);
            mu_b += &pa * (innov / s);
            p_b -= &pa * pa.transpose() / s;
            p_b = (&p_b + p_b.transpose()) * 0.5;
        }
        let off = self.mu.len();
        let n = off + nl;
        let mut mu = DVector::zeros(n);
        mu.rows_mut(0, off).copy_from(&self.mu);
        mu.rows_mut(off, nl).copy_from(&mu_b);
        let mut p = DMatrix::zeros(n, n);
        p.view_mut((0, 0), (off, off)).copy_from(&self.p);
        p.view_mut((off, off), (nl, nl)).copy_from(&p_b);
        self.mu = mu;
        self.p = p;
        self.blocks.push(Block {
            kind,
            offset: off,
            lin: prior_x.as_slice().to_vec(),
            prior_x: prior_x.clone(),
            prior_px: prior_px.clone(),
            prior_mu: mu_b,
            prior_p: p_b,
        });
        Ok(())
    }

    /// Remove EC `i` (contact loss, II-E): its block is marginalised out.
    pub fn remove_contact(&mut self, i: usize) {
        if i >= self.blocks.len() {
            return;
        }
        let b = self.blocks.remove(i);
        let nl = b.kind.model().n_lift();
        self.mu = self.mu.clone().remove_rows(b.offset, nl);
        self.p = self
            .p
            .clone()
            .remove_rows(b.offset, nl)
            .remove_columns(b.offset, nl);
        for bj in self.blocks.iter_mut().skip(i) {
            bj.offset -= nl;
        }
    }

    /// Set the minimal linearisation point of EC `i` (typically the latest IEKF
    /// estimate, with a unit normal).
    pub fn set_linearisation(&mut self, i: usize, x: &[f64]) {
        if let Some(b) = self.blocks.get_mut(i) {
            if b.lin.len() == x.len() && x.iter().all(|v| v.is_finite()) {
                b.lin.copy_from_slice(x);
            }
        }
    }

    /// Wrench base columns at the current lifted estimate, and its whitened form.
    fn wrench_bases(&self, sample: &Sample) -> DMatrix<f64> {
        let k = self.blocks.len();
        let mut g = DMatrix::zeros(6, k);
        for (i, b) in self.blocks.iter().enumerate() {
            let m = b.kind.model();
            let xl = &self.mu.as_slice()[b.offset..b.offset + m.n_lift()];
            g.column_mut(i)
                .copy_from(&m.wrench_base_from_lift(xl, &sample.pose));
        }
        g
    }

    /// Least-squares wrench coordinates `φ̂` (whitened), their standard deviations, the
    /// rank of the base and an orthonormal basis `N` of the complement of its span.
    fn decompose(
        &self,
        gw: &DMatrix<f64>,
        ww: &Vector6<f64>,
    ) -> (Vec<f64>, Vec<f64>, usize, DMatrix<f64>) {
        let k = gw.ncols();
        if k == 0 {
            return (vec![], vec![], 0, DMatrix::identity(6, 6));
        }
        // Unilateral contacts (eqs. 5–7): the wrench coordinates are found by
        // non-negative least squares (active set: drop the most negative coordinate and
        // solve again). Without it, two ECs along an edge can slide together — the span
        // of their bases does not change — and explain any moment with large opposite
        // coordinates; with it, a contact point must lie beyond every centre of pressure.
        let mut active: Vec<usize> = (0..k).collect();
        let mut phi = vec![0.0; k];
        let mut std = vec![f64::MAX; k];
        let wv = DVector::from_column_slice(ww.as_slice());
        for _ in 0..=k {
            if active.is_empty() {
                break;
            }
            let ga = DMatrix::from_fn(6, active.len(), |r, c| gw[(r, active[c])]);
            let svd = ga.svd(true, true);
            let (u, vt) = match (svd.u.as_ref(), svd.v_t.as_ref()) {
                (Some(u), Some(vt)) => (u, vt),
                _ => break,
            };
            let smax = svd.singular_values.max();
            let mut pa = DVector::zeros(active.len());
            let mut var = DVector::zeros(active.len());
            let utw = u.transpose() * &wv;
            for j in 0..svd.singular_values.len() {
                let sv = svd.singular_values[j];
                let v = vt.row(j).transpose();
                if sv > smax * self.cfg.rank_tol && sv > 0.0 {
                    pa += &v * (utw[j] / sv);
                    var += v.map(|e| e * e) / (sv * sv);
                } else {
                    var += v.map(|e| if e.abs() > 1e-12 { 1e12 } else { 0.0 });
                }
            }
            let (imin, vmin) = pa
                .iter()
                .enumerate()
                .fold(
                    (0, f64::INFINITY),
                    |acc, (i, v)| if *v < acc.1 { (i, *v) } else { acc },
                );
            if vmin < 0.0 && active.len() > 1 {
                active.remove(imin);
                continue;
            }
            phi = vec![0.0; k];
            std = vec![f64::MAX; k];
            for (c, &i) in active.iter().enumerate() {
                phi[i] = pa[c].max(0.0);
                std[i] = var[c].sqrt();
            }
            if vmin < 0.0 {
                active.clear();
            }
            break;
        }
        // The equations live on the complement of the span of the active bases.
        let ga = DMatrix::from_fn(6, active.len(), |r, c| gw[(r, active[c])]);
        let ggt = &ga * ga.transpose();
        let eig = SymmetricEigen::new(ggt);
        let max = eig.eigenvalues.max().max(0.0);
        let tol = max * self.cfg.rank_tol * self.cfg.rank_tol;
        let null: Vec<usize> = (0..6)
            .filter(|&i| active.is_empty() || eig.eigenvalues[i] <= tol)
            .collect();
        let rank = 6 - null.len();
        let mut nmat = DMatrix::zeros(6, null.len());
        for (c, &i) in null.iter().enumerate() {
            nmat.column_mut(c).copy_from(&eig.eigenvectors.column(i));
        }
        (phi, std, rank, nmat)
    }

    /// Process one sample: pose equations (2) of every EC and the wrench equation (9)
    /// reduced to its `6 − r` informative components; eqs. (15)–(17).
    ///
    /// With no contact (free space) the wrench must be zero: `n_h = 6` equations and no
    /// state.
    pub fn update(&mut self, sample: &Sample) -> Result<UpdateInfo, FilterError> {
        if !sample.wrench.iter().all(|v| v.is_finite())
            || !sample.pose.t.iter().all(|v| v.is_finite())
            || !sample.pose.r.iter().all(|v| v.is_finite())
        {
            return Err(FilterError::NonFinite {
                what: "input sample",
            });
        }
        let k = self.blocks.len();
        let ww = self.whiten * sample.wrench;
        let n = self.mu.len();
        let g_mu = self.wrench_bases(sample);
        let gw = DMatrix::from_column_slice(6, 6, self.whiten.as_slice()) * &g_mu;
        let (phi, _, rank, nmat) = self.decompose(&gw, &ww);
        let n_w = 6 - rank;
        let m = k + n_w;
        if m == 0 {
            return Ok(self.info(sample, 0.0, 0, 0.0));
        }
        // Stack the equations e(x′) = H x′ + c (linear), their value at the current
        // estimate, and the noise Jacobian D over z = [δt; δθ; δw].
        let mut h = DMatrix::zeros(m, n);
        let mut e0 = DVector::zeros(m);
        let nz = 12 + 2 * k;
        let mut d = DMatrix::zeros(m, nz);
        let mut row = vec![0.0; 0];
        for (i, b) in self.blocks.iter().enumerate() {
            let model = b.kind.model();
            let nl = model.n_lift();
            row.resize(nl, 0.0);
            let c = model.pose_row(&sample.pose, &mut row);
            let xl = &self.mu.as_slice()[b.offset..b.offset + nl];
            let mut val = c;
            for j in 0..nl {
                h[(i, b.offset + j)] = row[j];
                val += row[j] * xl[j];
            }
            e0[i] = val;
            let dz = model.pose_jac_z(&b.lin, &sample.pose);
            for j in 0..6 {
                d[(i, j)] = dz[j];
            }
        }
        if n_w > 0 {
            let ntw = nmat.transpose() * self.whiten; // n_w × 6
            let mut jac = vec![0.0; 0];
            let mut dgz = Matrix6::zeros();
            for (i, b) in self.blocks.iter().enumerate() {
                let model = b.kind.model();
                let nl = model.n_lift();
                jac.resize(6 * nl, 0.0);
                let xl = &self.mu.as_slice()[b.offset..b.offset + nl];
                model.wrench_base_from_lift_jac(xl, &sample.pose, &mut jac);
                let mi = DMatrix::from_row_slice(6, nl, &jac);
                let hi = &ntw * mi * (-phi[i]);
                h.view_mut((k, b.offset), (n_w, nl)).copy_from(&hi);
                dgz += model.wrench_base_jac_z(&b.lin, &sample.pose) * phi[i];
            }
            let resid = DVector::from_column_slice(sample.wrench.as_slice())
                - &g_mu * DVector::from_column_slice(&phi);
            let e_w = &ntw * resid;
            e0.rows_mut(k, n_w).copy_from(&e_w);
            let dzp = -(&ntw * DMatrix::from_column_slice(6, 6, dgz.as_slice()));
            d.view_mut((k, 0), (n_w, 6)).copy_from(&dzp);
            d.view_mut((k, 6), (n_w, 6)).copy_from(&ntw);
            // Friction: unit tangential forces at each contact point (columns of the
            // friction noise), in {g} about the gripper origin.
            if self.cfg.friction > 0.0 {
                for (i, b) in self.blocks.iter().enumerate() {
                    let model = b.kind.model();
                    let g = model.wrench_base(&b.lin, &sample.pose);
                    let u = nalgebra::Vector3::new(g[0], g[1], g[2]);
                    if u.norm() < 1e-12 {
                        continue;
                    }
                    let u = u.normalize();
                    let c = sample
                        .pose
                        .inverse_transform(&model.contact_point_world(&b.lin, &sample.pose));
                    let a = if u[0].abs() < 0.9 {
                        nalgebra::Vector3::x()
                    } else {
                        nalgebra::Vector3::y()
                    };
                    let t1 = u.cross(&a).normalize();
                    let t2 = u.cross(&t1);
                    for (j, t) in [t1, t2].iter().enumerate() {
                        let m = c.cross(t);
                        let col = nalgebra::Vector6::new(t[0], t[1], t[2], m[0], m[1], m[2]);
                        let dc = &ntw * DVector::from_column_slice(col.as_slice());
                        d.view_mut((k, 12 + 2 * i + j), (n_w, 1)).copy_from(&dc);
                    }
                }
            }
        }
        let mut sz = DMatrix::zeros(nz, nz);
        // Friction on one contact cannot exceed μ times the whole measured force.
        let f_total = sample.wrench.fixed_rows::<3>(0).norm();
        for i in 0..k {
            // |f_t| ≤ μ φ: half of it as the standard deviation of each tangential axis
            // (a friction force spread over the disc of radius μ φ).
            let sig =
                0.5 * self.cfg.friction * phi.get(i).copied().unwrap_or(0.0).abs().min(f_total);
            sz[(12 + 2 * i, 12 + 2 * i)] = sig * sig;
            sz[(13 + 2 * i, 13 + 2 * i)] = sig * sig;
        }
        sz.view_mut((0, 0), (6, 6))
            .copy_from(&DMatrix::from_column_slice(
                6,
                6,
                self.cfg.noise.pose.as_slice(),
            ));
        sz.view_mut((6, 6), (6, 6))
            .copy_from(&DMatrix::from_column_slice(
                6,
                6,
                self.cfg.noise.wrench.as_slice(),
            ));
        let r_eff = &d * sz * d.transpose();
        let mut r_eff = (&r_eff + r_eff.transpose()) * 0.5;
        // With more pose equations than the 6 pose-noise dimensions (s > 6 ECs) some
        // combinations are noise-free; a relative loading of 1e-4 on the variances
        // (1 % of each standard deviation) keeps D R Dᵀ invertible.
        for i in 0..m {
            r_eff[(i, i)] *= 1.0 + 1e-4;
        }
        let chol = r_eff.cholesky().ok_or(FilterError::NotPositiveDefinite {
            what: "equation noise D R Dᵀ",
            dim: m,
        })?;
        let log_det_r: f64 = 2.0 * chol.l().diagonal().iter().map(|v| v.ln()).sum::<f64>();
        let l = chol.l();
        let ht = l
            .solve_lower_triangular(&h)
            .ok_or(FilterError::NotPositiveDefinite {
                what: "equation noise D R Dᵀ",
                dim: m,
            })?;
        let et = l
            .solve_lower_triangular(&e0)
            .ok_or(FilterError::NotPositiveDefinite {
                what: "equation noise D R Dᵀ",
                dim: m,
            })?;
        // Sequential scalar Joseph updates of the decorrelated equations.
        let mu0 = self.mu.clone();
        let mut nis = 0.0;
        let mut log_lik = -0.5 * log_det_r;
        let mut u = DVector::zeros(n);
        for j in 0..m {
            let hj = ht.row(j);
            let shift = (hj * (&self.mu - &mu0))[(0, 0)];
            let nu = -(et[j] + shift);
            u.gemv(1.0, &self.p, &hj.transpose(), 0.0);
            let s = hj.dot(&u.transpose()) + 1.0;
            if !(s.is_finite() && s > 0.0) {
                return Err(FilterError::NotPositiveDefinite {
                    what: "innovation variance",
                    dim: 1,
                });
            }
            let kgain = &u / s;
            self.mu.axpy(nu, &kgain, 1.0);
            // Joseph form for a scalar measurement with unit noise:
            // P ← (I − k h) P (I − k h)ᵀ + k kᵀ = P − k uᵀ − u kᵀ + s k kᵀ.
            self.p.ger(-1.0, &kgain, &u, 1.0);
            self.p.ger(-1.0, &u, &kgain, 1.0);
            self.p.ger(s, &kgain, &kgain, 1.0);
            nis += nu * nu / s;
            log_lik -= 0.5 * (nu * nu / s + s.ln() + (2.0 * std::f64::consts::PI).ln());
        }
        // Process model: covariance floor (eqs. 11–14).
        let floor = self.cfg.floor_std * self.cfg.floor_std;
        for i in 0..n {
            if self.p[(i, i)] < floor {
                self.p[(i, i)] = floor;
            }
        }
        let p = &self.p;
        self.p = (p + p.transpose()) * 0.5;
        if !self.mu.iter().all(|v| v.is_finite()) || !self.p.iter().all(|v| v.is_finite()) {
            return Err(FilterError::NonFinite {
                what: "NMSKF estimate",
            });
        }
        self.log_evidence += log_lik;
        Ok(self.info(sample, nis, m, log_lik))
    }

    /// Free-space consistency or the wrench decomposition after an update.
    fn info(&self, sample: &Sample, nis: f64, n_h: usize, log_lik: f64) -> UpdateInfo {
        let ww = self.whiten * sample.wrench;
        if self.blocks.is_empty() {
            let nis = ww.norm_squared();
            let ll = -0.5
                * (nis
                    + 6.0 * (2.0 * std::f64::consts::PI).ln()
                    + self.cfg.noise.wrench.determinant().max(1e-300).ln());
            return UpdateInfo {
                nis,
                n_h: 6,
                log_likelihood: ll,
                phi: vec![],
                phi_std: vec![],
                residual: [
                    sample.wrench.fixed_rows::<3>(0).norm(),
                    sample.wrench.fixed_rows::<3>(3).norm(),
                ],
            };
        }
        let g = self.wrench_bases(sample);
        let gw = DMatrix::from_column_slice(6, 6, self.whiten.as_slice()) * &g;
        let (phi, phi_std, _, _) = self.decompose(&gw, &ww);
        let rec = &g * DVector::from_vec(phi.clone());
        let res = DVector::from_column_slice(sample.wrench.as_slice()) - rec;
        UpdateInfo {
            nis,
            n_h,
            log_likelihood: log_lik,
            phi,
            phi_std,
            residual: [res.rows(0, 3).norm(), res.rows(3, 3).norm()],
        }
    }

    /// The lifted posterior for the IEKF projection (eq. 18).
    pub fn posterior(&self) -> LiftedPosterior {
        let n = self.mu.len();
        let np: usize = self.blocks.iter().map(|b| b.prior_x.len()).sum();
        let mut prior_mu = DVector::zeros(n);
        let mut prior_p = DMatrix::zeros(n, n);
        let mut prior_x = DVector::zeros(np);
        let mut prior_px = DMatrix::zeros(np, np);
        let mut lin = DVector::zeros(np);
        let mut o = 0;
        for b in &self.blocks {
            let nl = b.prior_mu.len();
            prior_mu.rows_mut(b.offset, nl).copy_from(&b.prior_mu);
            prior_p
                .view_mut((b.offset, b.offset), (nl, nl))
                .copy_from(&b.prior_p);
            let k = b.prior_x.len();
            prior_x.rows_mut(o, k).copy_from(&b.prior_x);
            prior_px.view_mut((o, o), (k, k)).copy_from(&b.prior_px);
            lin.rows_mut(o, k).copy_from_slice(&b.lin);
            o += k;
        }
        LiftedPosterior {
            kinds: self.blocks.iter().map(|b| b.kind).collect(),
            mu: self.mu.clone(),
            p: self.p.clone(),
            prior_mu,
            prior_p,
            prior_x,
            prior_px,
            lin,
            log_evidence: self.log_evidence,
        }
    }
}

impl Nmskf {
    /// The part of a measured wrench that the current model does not explain,
    /// `w − Ĝ φ̂` (the whole wrench in free space): the wrench of a newly gained contact.
    pub fn residual_wrench(&self, sample: &Sample) -> Vector6<f64> {
        if self.blocks.is_empty() {
            return sample.wrench;
        }
        let ww = self.whiten * sample.wrench;
        let g = self.wrench_bases(sample);
        let gw = DMatrix::from_column_slice(6, 6, self.whiten.as_slice()) * &g;
        let (phi, _, _, _) = self.decompose(&gw, &ww);
        let rec = &g * DVector::from_vec(phi);
        sample.wrench - Vector6::from_column_slice(rec.as_slice())
    }
}
