//! The sensor's noise read off the demonstration itself: what `polyfeat run` assumes
//! when it is not told (`--sensor-noise auto`, the default).
//!
//! A demonstration's motion and forces are smooth at the sampling rate (a human or a
//! robot moving an object); the sensor's noise is white. The fourth difference
//! `Σ c_j x_{k+j}` with `c = (1, −4, 6, −4, 1)` removes every cubic trend and leaves
//! white noise with variance `Σ c_j² σ² = 70 σ²`, so per axis
//! `σ ≈ median |Δ⁴x| / (0.6745 √70)` (the median makes the few impacts, stick–slip
//! onsets and contact changes outliers). Orientations enter as rotation vectors
//! relative to the middle sample of each window of five, where the noise of that
//! sample cancels (`Σ c_j = 0`). On the built-in scenarios at 5–100 Hz and one to ten
//! times the paper's noise the estimate lies within 1–15 % above the truth (motion
//! adds to the noise; it cannot remove any) for the pose and 1–60 % for the wrench.

use crate::geometry::{log_so3, Sample};
use crate::sim::Noise;
use nalgebra::Vector3;

/// Fewest windows of five samples an estimate is made from.
pub const MIN_WINDOWS: usize = 20;

/// The estimate and how many windows of five samples it was made from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NoiseEstimate {
    /// Per quantity the largest of the three axes' estimates (N, N·m, m, rad).
    pub noise: Noise,
    /// Windows of five consecutive samples used.
    pub windows: usize,
}

/// The sensor noise of `samples` ([module docs](self)); `None` with fewer than
/// [`MIN_WINDOWS`] windows, or where a value is not finite.
pub fn estimate_sensor_noise(samples: &[Sample]) -> Option<NoiseEstimate> {
    const C: [f64; 5] = [1.0, -4.0, 6.0, -4.0, 1.0];
    let windows = samples.len().saturating_sub(4);
    if windows < MIN_WINDOWS {
        return None;
    }
    // Per axis: force x, y, z, torque x, y, z, position x, y, z, orientation x, y, z.
    let mut d: Vec<Vec<f64>> = (0..12).map(|_| Vec::with_capacity(windows)).collect();
    for w in samples.windows(5) {
        let rm = w[2].pose.r.transpose();
        let mut dt = Vector3::zeros();
        let mut dr = Vector3::zeros();
        let mut dw = [0.0; 6];
        for (j, s) in w.iter().enumerate() {
            dt += s.pose.t * C[j];
            dr += log_so3(&(rm * s.pose.r)) * C[j];
            for (a, v) in dw.iter_mut().enumerate() {
                *v += s.wrench[a] * C[j];
            }
        }
        for a in 0..3 {
            d[a].push(dw[a].abs());
            d[3 + a].push(dw[3 + a].abs());
            d[6 + a].push(dt[a].abs());
            d[9 + a].push(dr[a].abs());
        }
    }
    let scale = 0.674_489_75 * 70f64.sqrt();
    let mut sd = [0.0; 12];
    for (a, v) in d.iter_mut().enumerate() {
        if v.iter().any(|x| !x.is_finite()) {
            return None;
        }
        sd[a] = median(v) / scale;
    }
    let max3 = |k: usize| sd[3 * k..3 * k + 3].iter().copied().fold(0.0, f64::max);
    Some(NoiseEstimate {
        noise: Noise {
            force: max3(0),
            torque: max3(1),
            position: max3(2),
            orientation: max3(3),
        },
        windows,
    })
}

/// The median of `v` (sorted in place; the mean of the middle two for an even count);
/// `v` must not be empty.
pub(crate) fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// The sensor noise to assume when not told: per quantity the estimate where it
/// exceeds `factor` times `reference` (the paper's sensor for the shipped settings),
/// else the reference. A sensor within a small factor of the reference is run as the
/// reference (V-A's model errors dominate there: at three and five times the paper's
/// noise the pipeline does as well untold as told); a much noisier one by its own
/// noise, which the tests then do not mistake for contact changes. Returns the noise
/// and, per quantity (force, torque, position, orientation), whether the estimate was
/// taken.
pub fn assumed_noise(estimate: &Noise, reference: &Noise, factor: f64) -> (Noise, [bool; 4]) {
    let pick = |e: f64, r: f64| {
        if e > factor * r {
            (e, true)
        } else {
            (r, false)
        }
    };
    let (force, f) = pick(estimate.force, reference.force);
    let (torque, t) = pick(estimate.torque, reference.torque);
    let (position, p) = pick(estimate.position, reference.position);
    let (orientation, o) = pick(estimate.orientation, reference.orientation);
    (
        Noise {
            force,
            torque,
            position,
            orientation,
        },
        [f, t, p, o],
    )
}
