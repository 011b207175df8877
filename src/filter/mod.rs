//! Estimation (section III and IV-A): the implicit Kalman update, the non-minimal state
//! Kalman filter (NMSKF, eqs. 15–18), the IEKF projection onto a (possibly reduced)
//! minimal model (eqs. 19–22), consistency tests (SNIS eq. 23, transients eq. 24) and
//! the Laplace evidence (eqs. 25–29).

/// A reduced model (II-F) as a set of equality constraints `c(x) = 0` over the IEKF
/// state `x` of a contact formation.
///
/// The IEKF state of a CF with `s` ECs is the concatenation of the ECs' primitive
/// parameter blocks in CF order (v-f: `[px, py, pz, a, b, c, d]`, see
/// [`crate::model`]). Implementations must not allocate per call.
pub trait Constraints: Send + Sync {
    /// Number of scalar residuals.
    fn len(&self) -> usize;
    /// True when there are no residuals.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Evaluate `c(x)` into `res` (length [`Constraints::len`]) and `∂c/∂x` into `jac`
    /// (row-major, `len × x.len()`).
    fn eval(&self, x: &[f64], res: &mut [f64], jac: &mut [f64]);
    /// Add `Σ_r λ_r ∇²c_r(x)` to `h` (`x.len()` square), the constraints' part of the
    /// Hessian of the Lagrangian `F + λᵀc`; `lambda` has one multiplier per residual.
    /// Returns `false` (the default) when the set does not provide its curvature:
    /// the projection then leaves this set's curvature out (exact for linear sets).
    fn add_curvature(&self, _x: &[f64], _lambda: &[f64], _h: &mut nalgebra::DMatrix<f64>) -> bool {
        false
    }
}

/// Equalities `x[a] = x[b]`, one per pair: the simplest reduction (a vertex or a face
/// shared by two ECs) written as a Rust value; linear, so it has no curvature.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Equalities(pub Vec<(usize, usize)>);

impl Constraints for Equalities {
    fn len(&self) -> usize {
        self.0.len()
    }
    fn eval(&self, x: &[f64], res: &mut [f64], jac: &mut [f64]) {
        jac.iter_mut().for_each(|v| *v = 0.0);
        let n = x.len();
        for (r, &(a, b)) in self.0.iter().enumerate() {
            res[r] = x[a] - x[b];
            jac[r * n + a] = 1.0;
            jac[r * n + b] = -1.0;
        }
    }
    fn add_curvature(&self, _x: &[f64], _lambda: &[f64], _h: &mut nalgebra::DMatrix<f64>) -> bool {
        true
    }
}

pub mod consistency;
pub mod cubature;
pub mod iekf;
pub mod kalman;
pub mod nmskf;
pub mod plain;

use nalgebra::Matrix6;

/// Errors of the filter layer. Numerical failure is reported, never a panic or NaN.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum FilterError {
    /// A matrix that must be symmetric positive definite is not.
    #[error("{what} ({dim}×{dim}) is not positive definite; check the measurement noise and the prior covariances")]
    NotPositiveDefinite {
        /// Which matrix.
        what: &'static str,
        /// Its dimension.
        dim: usize,
    },
    /// A non-finite number appeared.
    #[error("non-finite value in {what}; the input sample or the noise model is invalid")]
    NonFinite {
        /// Where.
        what: &'static str,
    },
    /// A face tie between ECs that are not two distinct v-f ECs of the formation.
    #[error("cannot tie the faces of ECs {i} and {j}: both must be distinct vertex-face contacts among the formation's {n} ECs")]
    InvalidTie {
        /// First EC index.
        i: usize,
        /// Second EC index.
        j: usize,
        /// Number of ECs in the formation.
        n: usize,
    },
    /// A setting outside its range.
    #[error("{what} must lie in {range}, found {value}")]
    InvalidSetting {
        /// Which setting.
        what: &'static str,
        /// Its admissible range, e.g. `(0, 1]`.
        range: &'static str,
        /// Its value.
        value: f64,
    },
    /// Sizes do not agree.
    #[error("dimension mismatch in {what}: expected {expected}, found {found}")]
    Dimension {
        /// Where.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Found length.
        found: usize,
    },
}

/// Measurement noise model: covariance of the pose perturbation `[δt; δθ]` and of the
/// wrench `[f; m]` (crate noise convention).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NoiseModel {
    /// Covariance of `[δt; δθ]` (m², rad²).
    pub pose: Matrix6<f64>,
    /// Covariance of the wrench (N², N²m²).
    pub wrench: Matrix6<f64>,
}

impl NoiseModel {
    /// Diagonal model from standard deviations: position (m), orientation (rad),
    /// force (N), torque (N·m).
    pub fn from_std(position: f64, orientation: f64, force: f64, torque: f64) -> Self {
        let p = Matrix6::from_diagonal(&nalgebra::Vector6::new(
            position * position,
            position * position,
            position * position,
            orientation * orientation,
            orientation * orientation,
            orientation * orientation,
        ));
        let w = Matrix6::from_diagonal(&nalgebra::Vector6::new(
            force * force,
            force * force,
            force * force,
            torque * torque,
            torque * torque,
            torque * torque,
        ));
        NoiseModel { pose: p, wrench: w }
    }

    /// The paper's sensor noise (V-A): 0.1 mm, 0.5 mrad, 0.1 N, 0.01 N·m.
    pub fn paper_sensor() -> Self {
        Self::from_std(1e-4, 5e-4, 0.1, 0.01)
    }

    /// Scale the standard deviations: pose by `pose_factor`, wrench by `wrench_factor`
    /// (V-A uses 5 and 50 to absorb linearisation errors and friction).
    pub fn inflated(&self, pose_factor: f64, wrench_factor: f64) -> Self {
        NoiseModel {
            pose: self.pose * (pose_factor * pose_factor),
            wrench: self.wrench * (wrench_factor * wrench_factor),
        }
    }

    /// This sensor's noise plus the model errors V-A's factors stand for:
    /// `Σ = Σ_sensor + (f² − 1) Σ_reference`, with `reference` the sensor the factors
    /// were set for (the paper's). The factors absorb what the equations leave out
    /// (linearisation, friction), which does not grow with a noisier sensor; for the
    /// reference sensor itself this is [`NoiseModel::inflated`].
    pub fn with_model_error(
        &self,
        reference: &NoiseModel,
        pose_factor: f64,
        wrench_factor: f64,
    ) -> Self {
        // Written as the reference's inflated noise plus the difference of the sensors,
        // so that for the reference sensor itself it is exactly `inflated`.
        let inflated = reference.inflated(pose_factor.max(1.0), wrench_factor.max(1.0));
        NoiseModel {
            pose: inflated.pose + (self.pose - reference.pose),
            wrench: inflated.wrench + (self.wrench - reference.wrench),
        }
    }
}

/// Prior of a new elementary contact's primitive parameters (V-A).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PriorConfig {
    /// Length scale `l` of the object (m); `σ_p = l`, `σ_d² = 5 l²`.
    pub length_scale: f64,
    /// Standard deviation of each of `a, b, c` (paper: 2).
    pub sigma_abc: f64,
}

impl Default for PriorConfig {
    fn default() -> Self {
        PriorConfig {
            length_scale: 0.25,
            sigma_abc: 2.0,
        }
    }
}

impl PriorConfig {
    /// Standard deviation of a vertex coordinate.
    pub fn sigma_p(&self) -> f64 {
        self.length_scale
    }
    /// Standard deviation of a face offset `d`.
    pub fn sigma_d(&self) -> f64 {
        (5.0f64).sqrt() * self.length_scale
    }
}
