//! Numerical analysis of constraint sets (II-F): projection of random points onto
//! the constraint manifold (damped Gauss–Newton with minimum-norm steps) and the
//! rank of the constraint Jacobian there. The minimal parameter count of a reduced
//! model is the primitive count minus that rank.

use nalgebra::{DMatrix, DVector};

/// Residual tolerance for a point to count as feasible.
pub const FEASIBLE_TOL: f64 = 1e-9;
/// Relative singular-value threshold for the rank.
pub const RANK_TOL: f64 = 1e-7;

/// Something that evaluates stacked residuals and a dense row-major Jacobian.
pub trait Residuals {
    /// Number of rows.
    fn rows(&self) -> usize;
    /// Evaluate at `x` (length `n`); `jac` is `rows × n`.
    fn eval(&mut self, x: &[f64], res: &mut [f64], jac: &mut [f64]);
}

/// Result of a projection.
#[derive(Clone, Debug)]
pub struct Projection {
    /// The point reached.
    pub x: Vec<f64>,
    /// `‖c(x)‖₂` there.
    pub residual: f64,
}

/// Project `x0` onto `{x : c(x) = 0}` by Levenberg–Marquardt damped Gauss–Newton
/// steps `δx = −Jᵀ (J Jᵀ + λ I)⁻¹ c` (the minimum-norm step for λ → 0), at most
/// `max_iter` iterations.
pub fn project(c: &mut dyn Residuals, x0: &[f64], max_iter: usize) -> Projection {
    let n = x0.len();
    let m = c.rows();
    let mut x = x0.to_vec();
    if m == 0 {
        return Projection { x, residual: 0.0 };
    }
    let mut res = vec![0.0; m];
    let mut jac = vec![0.0; m * n];
    let mut trial = vec![0.0; n];
    let mut res_t = vec![0.0; m];
    let mut jac_t = vec![0.0; m * n];
    c.eval(&x, &mut res, &mut jac);
    let mut norm = l2(&res);
    let mut lambda = 1e-6;
    for _ in 0..max_iter {
        if !norm.is_finite() || norm < FEASIBLE_TOL * 1e-3 {
            break;
        }
        let j = DMatrix::from_row_slice(m, n, &jac);
        let r = DVector::from_column_slice(&res);
        let jjt = &j * j.transpose();
        let mut improved = false;
        for _ in 0..12 {
            let mut a = jjt.clone();
            let scale = jjt.diagonal().max().max(1e-12);
            for i in 0..m {
                a[(i, i)] += lambda * scale;
            }
            let Some(y) = a.cholesky().map(|ch| ch.solve(&r)) else {
                lambda *= 10.0;
                continue;
            };
            let dx = j.transpose() * y;
            for i in 0..n {
                trial[i] = x[i] - dx[i];
            }
            c.eval(&trial, &mut res_t, &mut jac_t);
            let nt = l2(&res_t);
            if nt.is_finite() && nt < norm {
                std::mem::swap(&mut x, &mut trial);
                std::mem::swap(&mut res, &mut res_t);
                std::mem::swap(&mut jac, &mut jac_t);
                norm = nt;
                lambda = (lambda * 0.1).max(1e-15);
                improved = true;
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    Projection { x, residual: norm }
}

/// Numerical rank of a row-major `m × n` matrix (singular values above
/// [`RANK_TOL`] × max(1, σ_max)).
pub fn rank(m: usize, n: usize, jac: &[f64]) -> usize {
    if m == 0 || n == 0 {
        return 0;
    }
    let j = DMatrix::from_row_slice(m, n, jac);
    let sv = j.singular_values();
    let smax = sv.max().max(1.0);
    sv.iter().filter(|&&s| s > RANK_TOL * smax).count()
}

fn l2(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// A small deterministic generator (SplitMix64) for seeded random points.
#[derive(Clone, Debug)]
pub struct SplitMix(pub u64);

impl SplitMix {
    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [-1, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}
