//! Consistency tests: the SNIS test for CF transitions (III-C, eq. 23) and the
//! transient detector (III-D, eq. 24).

use nalgebra::{Matrix6, Vector6};
use statrs::distribution::{ChiSquared, ContinuousCDF};
use std::collections::{HashMap, VecDeque};

/// Upper quantile `χ²_p(dof)`: the value exceeded with probability `1 − p`.
/// Returns `+∞` for `dof = 0` (nothing can be inconsistent) and clamps `p` into
/// `(0, 1)` (statrs panics outside `[0, 1]`).
pub fn chi2_quantile(p: f64, dof: usize) -> f64 {
    if dof == 0 {
        return f64::INFINITY;
    }
    let p = p.clamp(1e-15, 1.0 - 1e-15);
    match ChiSquared::new(dof as f64) {
        Ok(d) => d.inverse_cdf(p),
        Err(_) => f64::INFINITY,
    }
}

/// Cache of χ² quantiles at one probability, per number of degrees of freedom.
#[derive(Clone, Debug)]
pub struct Chi2Cache {
    p: f64,
    cache: HashMap<usize, f64>,
}

impl Chi2Cache {
    /// A cache for the quantile at probability `p`.
    pub fn new(p: f64) -> Self {
        Chi2Cache {
            p,
            cache: HashMap::new(),
        }
    }
    /// `χ²_p(dof)`.
    pub fn get(&mut self, dof: usize) -> f64 {
        let p = self.p;
        *self
            .cache
            .entry(dof)
            .or_insert_with(|| chi2_quantile(p, dof))
    }
}

/// The SNIS test (eq. 23): the sum of the last `m` NIS values, χ²-distributed with
/// `Σ n_h` degrees of freedom, compared with the upper `alpha` boundary.
#[derive(Clone, Debug)]
pub struct Snis {
    m: usize,
    window: VecDeque<(f64, usize)>,
    quantiles: Chi2Cache,
}

/// Outcome of one SNIS step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SnisValue {
    /// The SNIS value.
    pub snis: f64,
    /// Degrees of freedom of the window.
    pub dof: usize,
    /// The χ² boundary.
    pub boundary: f64,
    /// True when the window is full and `snis > boundary`.
    pub fired: bool,
}

impl Snis {
    /// SNIS over `m` samples with upper tail probability `alpha` (paper: 6, 0.005).
    pub fn new(m: usize, alpha: f64) -> Self {
        Snis {
            m: m.max(1),
            window: VecDeque::with_capacity(m.max(1) + 1),
            quantiles: Chi2Cache::new(1.0 - alpha),
        }
    }

    /// Window length `m`.
    pub fn len(&self) -> usize {
        self.m
    }

    /// True when the window holds no sample yet.
    pub fn is_empty(&self) -> bool {
        self.window.is_empty()
    }

    /// Forget the window (after a transition).
    pub fn reset(&mut self) {
        self.window.clear();
    }

    /// Push one update's NIS and its number of scalar equations; return eq. (23).
    pub fn push(&mut self, nis: f64, n_h: usize) -> SnisValue {
        self.window.push_back((nis, n_h));
        while self.window.len() > self.m {
            self.window.pop_front();
        }
        let snis: f64 = self.window.iter().map(|v| v.0).sum();
        let dof: usize = self.window.iter().map(|v| v.1).sum();
        let boundary = self.quantiles.get(dof);
        SnisValue {
            snis,
            dof,
            boundary,
            fired: self.window.len() == self.m && snis > boundary,
        }
    }
}

/// The transient detector (eq. 24): `Σ (w_i − w̄)ᵀ R_c⁻¹ (w_i − w̄)` over the last `n_c`
/// wrenches, compared with the χ² quantile at `boundary` with `6 n_c` degrees of
/// freedom (the paper's count).
#[derive(Clone, Debug)]
pub struct TransientDetector {
    n_c: usize,
    r_inv: Matrix6<f64>,
    window: VecDeque<Vector6<f64>>,
    threshold: f64,
}

/// Outcome of one transient-detector step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TransientValue {
    /// The statistic of eq. (24).
    pub statistic: f64,
    /// Its boundary.
    pub boundary: f64,
    /// True when the window is full and the statistic exceeds the boundary.
    pub transient: bool,
}

impl TransientDetector {
    /// Detector over `n_c` samples with wrench covariance `r_c` and boundary
    /// probability `boundary` (paper: 6 and 0.60). Returns `None` if `r_c` is singular.
    pub fn new(n_c: usize, r_c: &Matrix6<f64>, boundary: f64) -> Option<Self> {
        let r_inv = r_c.try_inverse()?;
        let n_c = n_c.max(2);
        Some(TransientDetector {
            n_c,
            r_inv,
            window: VecDeque::with_capacity(n_c + 1),
            threshold: chi2_quantile(boundary, 6 * n_c),
        })
    }

    /// Push a wrench and evaluate eq. (24).
    pub fn push(&mut self, w: &Vector6<f64>) -> TransientValue {
        self.window.push_back(*w);
        while self.window.len() > self.n_c {
            self.window.pop_front();
        }
        let k = self.window.len() as f64;
        let mean = self.window.iter().fold(Vector6::zeros(), |a, b| a + b) / k;
        let statistic = self
            .window
            .iter()
            .map(|wi| {
                let d = wi - mean;
                d.dot(&(self.r_inv * d))
            })
            .sum();
        TransientValue {
            statistic,
            boundary: self.threshold,
            transient: self.window.len() == self.n_c && statistic > self.threshold,
        }
    }
}
