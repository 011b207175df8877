//! A plain recursive IEKF on the minimal state (III-A), kept as the baseline the
//! NMSKF → IEKF cascade is compared with (the paper's argument in III: a plain IEKF
//! depends on its starting values and on the non-linearity of the equations).
//!
//! State `[x_g; φ]`: the ECs' primitive parameters and one wrench coordinate per EC.
//! Per sample the measurement equations are the pose equations (2), the wrench
//! equation (9) `w − Σ φ_i G_i(x_g) = 0` and the normalisations `1 − |n|² = 0`
//! (eq. 22, as pseudo-measurements); `φ` is re-initialised with a large covariance
//! every step (eqs. 11–14). Each sample is iterated to convergence (IEKF).

use super::kalman::implicit_update;
use super::{FilterError, NoiseModel};
use crate::geometry::Sample;
use crate::model::EcKind;
use nalgebra::{DMatrix, DVector};

/// The plain IEKF.
#[derive(Clone, Debug)]
pub struct PlainIekf {
    kinds: Vec<EcKind>,
    noise: NoiseModel,
    /// Geometry estimate.
    pub x: DVector<f64>,
    /// Geometry covariance.
    pub p: DMatrix<f64>,
    phi_var: f64,
    iterations: usize,
}

impl PlainIekf {
    /// Start from a prior on the primitive parameters of the ECs (concatenated).
    pub fn new(kinds: &[EcKind], noise: NoiseModel, x0: DVector<f64>, p0: DMatrix<f64>) -> Self {
        PlainIekf {
            kinds: kinds.to_vec(),
            noise,
            x: x0,
            p: p0,
            phi_var: 1e6,
            iterations: 10,
        }
    }

    /// Process one sample (IEKF iterations on eqs. 2, 9, 22).
    pub fn update(&mut self, s: &Sample) -> Result<(), FilterError> {
        let k = self.kinds.len();
        let ng = self.x.len();
        let n = ng + k;
        let m = k + 6 + k;
        let mut x0 = DVector::zeros(n);
        x0.rows_mut(0, ng).copy_from(&self.x);
        let mut p0 = DMatrix::zeros(n, n);
        p0.view_mut((0, 0), (ng, ng)).copy_from(&self.p);
        for i in 0..k {
            p0[(ng + i, ng + i)] = self.phi_var;
        }
        // Initial φ by least squares at the current geometry.
        let mut xi = x0.clone();
        let mut rz = DMatrix::zeros(12 + k, 12 + k);
        rz.view_mut((0, 0), (6, 6))
            .copy_from(&DMatrix::from_column_slice(
                6,
                6,
                self.noise.pose.as_slice(),
            ));
        rz.view_mut((6, 6), (6, 6))
            .copy_from(&DMatrix::from_column_slice(
                6,
                6,
                self.noise.wrench.as_slice(),
            ));
        for i in 0..k {
            rz[(12 + i, 12 + i)] = 1e-6;
        }
        let mut last = None;
        for _ in 0..self.iterations {
            let mut h = DVector::zeros(m);
            let mut hx = DMatrix::zeros(m, n);
            let mut dz = DMatrix::zeros(m, 12 + k);
            let mut o = 0;
            let mut wrench = s.wrench;
            let mut buf = Vec::new();
            for (i, kind) in self.kinds.iter().enumerate() {
                let md = kind.model();
                let np = md.n_params();
                let xb: Vec<f64> = xi.rows(o, np).iter().copied().collect();
                h[i] = md.pose_residual(&xb, &s.pose);
                buf.resize(np, 0.0);
                md.pose_jac_x(&xb, &s.pose, &mut buf);
                for j in 0..np {
                    hx[(i, o + j)] = buf[j];
                }
                let dzp = md.pose_jac_z(&xb, &s.pose);
                for j in 0..6 {
                    dz[(i, j)] = dzp[j];
                }
                let phi = xi[ng + i];
                let g = md.wrench_base(&xb, &s.pose);
                wrench -= g * phi;
                buf.resize(6 * np, 0.0);
                md.wrench_base_jac_x(&xb, &s.pose, &mut buf);
                for r in 0..6 {
                    for j in 0..np {
                        hx[(k + r, o + j)] = -phi * buf[r * np + j];
                    }
                    hx[(k + r, ng + i)] = -g[r];
                }
                let gz = md.wrench_base_jac_z(&xb, &s.pose);
                for r in 0..6 {
                    for j in 0..6 {
                        dz[(k + r, j)] -= phi * gz[(r, j)];
                    }
                }
                // Normalisation pseudo-measurement on the normal (offset 3..6).
                let nn = xb[3] * xb[3] + xb[4] * xb[4] + xb[5] * xb[5];
                h[k + 6 + i] = 1.0 - nn;
                for j in 0..3 {
                    hx[(k + 6 + i, o + 3 + j)] = -2.0 * xb[3 + j];
                }
                dz[(k + 6 + i, 12 + i)] = 1.0;
                o += np;
            }
            for r in 0..6 {
                h[k + r] = wrench[r];
                dz[(k + r, 6 + r)] = 1.0;
            }
            let up = implicit_update(&x0, &p0, &xi, &h, &hx, &dz, &rz)?;
            let step = (&up.x - &xi).amax();
            xi = up.x.clone();
            last = Some(up);
            if step < 1e-12 {
                break;
            }
        }
        if let Some(up) = last {
            self.x = up.x.rows(0, ng).into_owned();
            self.p = up.p.view((0, 0), (ng, ng)).into_owned();
        }
        Ok(())
    }
}
