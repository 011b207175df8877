//! Shared by the IEKF projection tests: the data information of a lifted posterior
//! `N(µ′, P′)` built on a broad prior.

use nalgebra::{DMatrix, DVector};
use polyfeat::filter::iekf::Information;
use polyfeat::filter::nmskf::LiftedPosterior;

/// The information of the posterior `N(mu, p)` over a lift that equals its primitive
/// state in dimension, with the prior `N(0, prior_var I)` on both.
pub fn information(mu: &[f64], p: DMatrix<f64>, prior_var: f64) -> Information {
    let n = mu.len();
    let post = LiftedPosterior {
        kinds: vec![],
        mu: DVector::from_column_slice(mu),
        p,
        prior_mu: DVector::zeros(n),
        prior_p: DMatrix::identity(n, n) * prior_var,
        prior_x: DVector::zeros(n),
        prior_px: DMatrix::identity(n, n) * prior_var,
        lin: DVector::zeros(n),
        log_evidence: 0.0,
        pose_information: None,
        pose_noise_information: None,
        prior_inverses: Default::default(),
    };
    Information::from_posterior(&post).expect("information")
}
