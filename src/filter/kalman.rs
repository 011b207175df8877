//! Kalman measurement update for implicit measurement equations `h(x, z) = 0` (III-A.2).
//!
//! The equation is linearised in the state around `x_lin` and in the measurement around
//! the measured `z`: `h(x, z) ≈ h(x_lin, ẑ) + H (x − x_lin) + D (z − ẑ)`, so the
//! measurement noise enters as `R_eff = D R Dᵀ`. The covariance update uses the
//! Joseph form, which keeps `P` symmetric positive definite.

use super::FilterError;
use nalgebra::{DMatrix, DVector};

/// Result of one update.
#[derive(Clone, Debug)]
pub struct Update {
    /// Posterior mean.
    pub x: DVector<f64>,
    /// Posterior covariance (Joseph form, symmetrised).
    pub p: DMatrix<f64>,
    /// Normalised innovation squared `ηᵀ S⁻¹ η`.
    pub nis: f64,
    /// `log N(η; 0, S)`: this update's contribution to the log marginal likelihood.
    pub log_likelihood: f64,
}

/// One implicit-measurement Kalman update.
///
/// * `x`, `p`: prior mean and covariance;
/// * `x_lin`: linearisation point (`x` for an EKF, the current iterate for an IEKF);
/// * `h_lin = h(x_lin, ẑ)`, `hx = ∂h/∂x`, `dz = ∂h/∂z` at `(x_lin, ẑ)`, `r` = Cov(z).
///
/// The predicted equation value at the prior mean is `h_lin + H (x − x_lin)`; the
/// innovation is `η = −(h_lin + H (x − x_lin))`, `S = H P Hᵀ + D R Dᵀ`,
/// `K = P Hᵀ S⁻¹`, `x⁺ = x + K η`, `P⁺ = (I − K H) P (I − K H)ᵀ + K D R Dᵀ Kᵀ`.
pub fn implicit_update(
    x: &DVector<f64>,
    p: &DMatrix<f64>,
    x_lin: &DVector<f64>,
    h_lin: &DVector<f64>,
    hx: &DMatrix<f64>,
    dz: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<Update, FilterError> {
    let n = x.len();
    let m = h_lin.len();
    if hx.nrows() != m || hx.ncols() != n {
        return Err(FilterError::Dimension {
            what: "∂h/∂x",
            expected: m * n,
            found: hx.nrows() * hx.ncols(),
        });
    }
    let r_eff = dz * r * dz.transpose();
    let eta = -(h_lin + hx * (x - x_lin));
    let s = hx * p * hx.transpose() + &r_eff;
    let s = (&s + s.transpose()) * 0.5;
    let chol = s
        .clone()
        .cholesky()
        .ok_or(FilterError::NotPositiveDefinite {
            what: "innovation covariance S",
            dim: m,
        })?;
    let s_inv_eta = chol.solve(&eta);
    let nis = eta.dot(&s_inv_eta);
    let pht = p * hx.transpose();
    let k = chol.solve(&pht.transpose()).transpose();
    let x_new = x + &k * &eta;
    let i_kh = DMatrix::identity(n, n) - &k * hx;
    let p_new = &i_kh * p * i_kh.transpose() + &k * &r_eff * k.transpose();
    let p_new = (&p_new + p_new.transpose()) * 0.5;
    let log_det = 2.0 * chol.l().diagonal().iter().map(|v| v.ln()).sum::<f64>();
    let log_likelihood = -0.5 * (nis + log_det + m as f64 * (2.0 * std::f64::consts::PI).ln());
    if !x_new.iter().all(|v| v.is_finite()) || !p_new.iter().all(|v| v.is_finite()) {
        return Err(FilterError::NonFinite {
            what: "Kalman update",
        });
    }
    Ok(Update {
        x: x_new,
        p: p_new,
        nis,
        log_likelihood,
    })
}
