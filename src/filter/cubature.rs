//! Moments of the NMSKF prior `x′ = g(x)` for a Gaussian `x` (III-B).
//!
//! The NMSKF needs a Gaussian prior on the lifted state. A first-order propagation
//! `J P Jᵀ` would have rank `dim x` only, pinning `x′` to the tangent of the lift
//! manifold (the NMSKF would degrade to an EKF). Instead the mean and covariance of
//! `g(x)` are matched with a symmetric degree-5 cubature rule for `N(0, I)`, which is
//! exact for the mean of polynomials up to degree 5 and hence gives the exact mean and
//! covariance of bilinear lifts such as the vertex-face lift `n pᵀ`.
//!
//! The rule (derived from the moment conditions `E u_i² = 1`, `E u_i⁴ = 3`,
//! `E u_i² u_j² = 1`): the origin with weight `(n² − 7n + 18)/18`, the `2n` points
//! `±√3 e_i` with weight `(4 − n)/18`, and the `2n(n−1)` points `±√3 e_i ± √3 e_j`
//! (`i < j`) with weight `1/36`.

use super::FilterError;
use nalgebra::{DMatrix, DVector};

/// Points (columns) and weights of the degree-5 rule in `n` dimensions.
pub fn degree5_rule(n: usize) -> (DMatrix<f64>, Vec<f64>) {
    let r = 3f64.sqrt();
    let nf = n as f64;
    let count = 2 * n * n + 1;
    let mut pts = DMatrix::zeros(n, count);
    let mut w = Vec::with_capacity(count);
    w.push((nf * nf - 7.0 * nf + 18.0) / 18.0);
    let mut col = 1;
    for i in 0..n {
        for s in [1.0, -1.0] {
            pts[(i, col)] = s * r;
            w.push((4.0 - nf) / 18.0);
            col += 1;
        }
    }
    for i in 0..n {
        for j in (i + 1)..n {
            for (si, sj) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
                pts[(i, col)] = si * r;
                pts[(j, col)] = sj * r;
                w.push(1.0 / 36.0);
                col += 1;
            }
        }
    }
    (pts, w)
}

/// Mean and covariance of `f(x)` for `x ~ N(mean, cov)`, `f: Rⁿ → Rᵐ`.
///
/// The covariance is symmetrised; a matrix that comes out indefinite (possible only
/// for lifts of degree > 2) gets the smallest diagonal loading that makes it SPD.
pub fn propagate(
    mean: &DVector<f64>,
    cov: &DMatrix<f64>,
    m: usize,
    f: impl Fn(&[f64], &mut [f64]),
) -> Result<(DVector<f64>, DMatrix<f64>), FilterError> {
    let n = mean.len();
    let l = cov
        .clone()
        .cholesky()
        .ok_or(FilterError::NotPositiveDefinite {
            what: "prior covariance of a new contact",
            dim: n,
        })?
        .l();
    let (pts, w) = degree5_rule(n);
    let mut ys = DMatrix::zeros(m, pts.ncols());
    let mut x = vec![0.0; n];
    let mut y = vec![0.0; m];
    for c in 0..pts.ncols() {
        let xv = mean + &l * pts.column(c);
        x.copy_from_slice(xv.as_slice());
        f(&x, &mut y);
        ys.column_mut(c).copy_from_slice(&y);
    }
    let mut mu = DVector::zeros(m);
    for (c, wc) in w.iter().enumerate() {
        mu += ys.column(c) * *wc;
    }
    let mut p = DMatrix::zeros(m, m);
    for (c, wc) in w.iter().enumerate() {
        let d = ys.column(c) - &mu;
        p += (&d * d.transpose()) * *wc;
    }
    let p = (&p + p.transpose()) * 0.5;
    if !p.iter().all(|v| v.is_finite()) || !mu.iter().all(|v| v.is_finite()) {
        return Err(FilterError::NonFinite {
            what: "lifted prior",
        });
    }
    // Guard against an indefinite result (degree > 2 lifts): load the diagonal.
    let mut load = 0.0;
    let scale = p.diagonal().max().max(1e-300);
    for _ in 0..40 {
        let trial = &p + DMatrix::identity(m, m) * load;
        if trial.clone().cholesky().is_some() {
            return Ok((mu, trial));
        }
        load = if load == 0.0 {
            scale * 1e-12
        } else {
            load * 10.0
        };
    }
    Err(FilterError::NotPositiveDefinite {
        what: "lifted prior covariance",
        dim: m,
    })
}
