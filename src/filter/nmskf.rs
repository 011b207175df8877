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
//! **Unilateral contacts** (eqs. 5–7). `φ̂` is the bilateral least-squares solution. A
//! coordinate that comes out negative activates its sign constraint: the
//! pseudo-measurement `φ_i(x′) = 0`, with `φ(x′) = (W Ĝ)⁺ W w` and the derivative taken
//! through the moment arms only (where forces act, not their directions). It moves the
//! contact points until the centre of pressure lies between them (without it two ECs on
//! an edge slide together, `v2 → v1`). Its rows come after the tested ones and are not
//! counted in the NIS: an active inequality is not an equation with Gaussian noise.
//! [`SignUpdate::MomentMatching`] processes them instead as probit likelihoods
//! `Φ(φ_i(x′) / σ_w)` by moment matching, which does not make the in-face position of a
//! vertex certain where the data only bound it (the default stays the equality, see
//! [`SignUpdate`]). The reported decomposition (eq. 30) is the non-negative
//! least-squares one.
//!
//! **Friction** (V-A: ≈ 5 N at 28 N) is Coulomb friction opposing the sliding of the
//! contact point. Where the object's material point at a contact has measurably moved
//! along the contact plane over the last `friction_window` seconds (three standard
//! deviations of the pose noise; with [`Nmskf::update_ahead`], between a pose up to
//! `friction_window` before the sample and the one as far after it, a central
//! difference), its sliding direction `ŝ_i` is known and the
//! contact's wrench base column becomes `G_i − μ [Rᵀŝ_i; c_i × Rᵀŝ_i]` (the force
//! `φ_i (n − μ ŝ_i)` at the contact point `c_i`): friction is then *explained* and the
//! decomposition (eq. 30) reconstructs it, leaving as noise the magnitude error
//! (`friction_magnitude_std`), the direction error and the moment of the friction force
//! about the uncertain contact point (`δc × f`, independent per contact). The direction
//! is uncertain by the pose noise over the lag and by the contact point's own
//! uncertainty (under rotation): with an angle error of std `σ` the mean friction is
//! `κ = exp(−σ²/2)` of the full one and the rest is noise, which joins the known
//! direction (`σ → 0`) to the unknown one continuously. A contact standing still or
//! reversing keeps the unknown-direction model: magnitude `μ φ̂_i` in either tangent
//! direction. The noise is fully correlated between the contacts of one
//! face (they slide together). The coefficient `μ` itself is estimated online
//! ([`Nmskf::friction_coefficient`]). The sliding direction and the normal are taken at
//! the linearisation point; for v-f the moment arm `p = Nᵀn̂` is linear in the lift and
//! its derivative is part of `H` (held at `x̂` instead, the arm would only follow the
//! re-linearisations: a feedback loop that drove an unobserved vertex height and face
//! offset to metres). The number of wrench coordinates, hence the `6 − r` tested rows
//! that reveal a gain, is unchanged.
//!
//! **Pose information.** Beside the joint posterior the filter accumulates the
//! information of the pose rows alone, `Σ Hᵀ R⁻¹ H` and `Σ Hᵀ R⁻¹ y` with the rows'
//! joint noise `A Σ_pose Aᵀ` ([`LiftedPosterior::pose_information`]): the part of the
//! data information that no force model enters (see
//! [`Information::discount_wrench`](crate::filter::iekf::Information::discount_wrench)).
//!
//! **Pose rows on the contact manifold** ([`NmskfConfig::project_pose`]). The rows
//! `H(z)` of the pose equations are the pose itself, so the pose noise enters `H` as
//! well as the innovation (errors in the variables), and in a direction no motion
//! excites its scatter is counted as excitation. The rows can instead be built at the
//! measured pose projected onto the CF's contact manifold at the linearisation points
//! (the smallest correction in the metric of the pose noise that satisfies the pose
//! equations, [`project_pose`]): where the contacts pin the pose (a face on a face
//! pins height, roll and pitch) the projected pose carries no noise, and every point of
//! the object keeps its height, as the true motion does. The innovation stays the
//! equation at the measured pose; the two differ at second order.
//!
//! **Face ties.** Once a model that puts two vertices on one face is selected, the two
//! ECs' faces can be tied ([`Nmskf::tie_faces`]); the data information is unchanged.
//!
//! **Noise.** Each equation's noise is `D Σ_z Dᵀ` with `D = ∂h/∂z` evaluated at a
//! *minimal* linearisation point with unit normals (the previous minimal estimate).
//! Evaluating `D` at the non-minimal estimate would let the estimate and its noise
//! shrink together towards the trivial solution `x′ = 0` of the homogeneous pose
//! equation (the collapse seen in a BFL implementation).
//!
//! **Process model** (eqs. 11–14, 15–16): geometry static with a tiny process noise
//! `Q = process_std² I` per step, and every diagonal variance kept above `floor_std²`,
//! so the filter never becomes "too accurate". `Q` keeps `P` positive definite over
//! long runs: rounding in the updates (≈ ε‖P‖ per step) would otherwise, after tens of
//! thousands of samples on weakly observable data, drive the smallest eigenvalue of `P`
//! below zero (observed at ≈ 60 000 samples on 8 coplanar ECs without it).
//!
//! All equations of one sample are processed jointly (one Cholesky factor of the
//! innovation covariance `S`); this equals sequential scalar updates of the decorrelated
//! equations. `P` is updated on one triangle and mirrored, so it stays exactly symmetric.

use super::{cubature, FilterError, NoiseModel, PriorConfig};
use crate::geometry::{Pose, Sample};
use crate::model::EcKind;
use nalgebra::{DMatrix, DVector, Matrix3, Matrix6, SymmetricEigen, Vector3, Vector6};

/// Settings of the NMSKF.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NmskfConfig {
    /// Measurement noise used by the filter.
    pub noise: NoiseModel,
    /// Lower bound on the standard deviation of every lifted-state element.
    pub floor_std: f64,
    /// Standard deviation of the per-step process noise `Q = process_std² I` on the
    /// lifted state (eq. 16; default 1e-8, far below any posterior standard deviation
    /// here, but above the rounding drift of `P`).
    pub process_std: f64,
    /// Relative singular-value tolerance for the rank of the wrench base.
    pub rank_tol: f64,
    /// Standard deviation `σ_φ` (N) of the prior `N(0, σ_φ²)` with which the wrench
    /// coordinates are re-initialised at every step (eqs. 11–14, `P_φ,0|0 = σ_φ² I`).
    /// `f64::INFINITY` (the default) eliminates `φ` exactly: only the `6 − r` wrench
    /// components outside the span of the base are used. A finite `σ_φ` uses all six
    /// components with `φ` marginalised (`R += σ_φ² W Ĝ Ĝᵀ Wᵀ`, `φ̂` the ridge estimate),
    /// which penalises configurations that need implausibly large wrench coordinates:
    /// with `φ` free, two ECs whose vertices slide together along a contact edge
    /// explain an e-f wrench with `|φ̂| → ∞`, and the filter collapses onto that
    /// degenerate solution (v2 → v1), losing the ability to detect a further gain.
    pub phi_std: f64,
    /// Add the second-order noise of the linearisation in φ (see `update`).
    pub second_order: bool,
    /// Coulomb friction coefficient `μ` (V-A: ≈ 5 N at 28 N): a tangential force of
    /// magnitude `μ φ_i` at each contact point, opposing its sliding when the sliding
    /// direction is known (see `friction_window`), else of unknown direction (noise).
    /// Zero disables it.
    pub friction: f64,
    /// Process active sign constraints (eqs. 5–7) as pseudo-measurements (see
    /// `update`); `false` leaves them out (the decomposition is still clipped).
    pub sign_rows: bool,
    /// How an active sign constraint updates the state (see [`SignUpdate`]).
    pub sign_update: SignUpdate,
    /// Friction with a known sliding direction: when the contact point of an EC has
    /// moved along its face by more than three standard deviations of the pose noise
    /// within the last `friction_window` seconds (and the latest step does not reverse
    /// it), its friction is modelled as
    /// `−friction · φ_i · ŝ_i` (Coulomb, opposing the sliding direction `ŝ_i`) in the
    /// wrench base, with a relative magnitude uncertainty `friction_magnitude_std`;
    /// otherwise (standing still, reversing) as noise in an unknown tangent direction.
    /// With the samples after the current one ([`Nmskf::update_ahead`]) the
    /// displacement is taken between the `L`-th pose before and the `L`-th after it,
    /// each at most this far away. `0` disables the history (always an unknown
    /// direction).
    pub friction_window: f64,
    /// Relative standard deviation of the friction magnitude along a known sliding
    /// direction (default 1): the coefficient is not known exactly and friction
    /// saturates with speed, errors that persist over many samples, which white noise
    /// of the size of the error itself would over-weight (with 0.5 the friction
    /// moments' information on the contact heights made "two independent v-f" beat the
    /// e-f model on a CF2 seed).
    pub friction_magnitude_std: f64,
    /// Estimate the friction coefficient online (least squares over the tested wrench
    /// rows of the samples with a known sliding direction, see
    /// [`Nmskf::friction_coefficient`]), starting from `friction` with the weight of
    /// `friction_prior_samples` samples; `friction` stays the coefficient of the
    /// unknown-direction noise scale until data arrive.
    pub estimate_friction: bool,
    /// Weight of the configured `friction` against the data, in samples.
    pub friction_prior_samples: f64,
    /// Covariance of `[δt; δθ]` with which the sliding of a contact point is judged
    /// (`friction_window`): the pose sensor's own noise; `None` takes `noise.pose`.
    /// The inflation of the measurement noise (V-A, × 5 against linearisation errors)
    /// belongs to the contact equations, not to the displacement of a material point
    /// between two measured poses. Judged with the inflated noise, a sliding direction
    /// needed ≈ 5 mm of travel to be known, and the direction of a contact whose
    /// velocity turns (a rotation about the face normal combined with a translation)
    /// lagged by tens of degrees (with the true model, SNIS fired 100 times in the f-f
    /// segments of 20 `cube_in_corner` seeds, 23 times with the sensor's noise).
    pub sliding_pose_noise: Option<Matrix6<f64>>,
    /// The friction of a contact whose sliding direction is not known (standing still,
    /// or turning round): see [`FrictionAtRest`].
    pub friction_at_rest: FrictionAtRest,
    /// The loads `φ̂_i` that scale the friction of a face's contacts are scaled down to
    /// sum at most the measured force along that face's normal. The least-squares
    /// decomposition puts some contacts below zero and others above their load where
    /// the model misses a force (a gained contact): their sum, clipped at zero, then
    /// exceeds the load the face carries, and the friction allowed grows with the very
    /// misfit it should expose. Off by default: on its own it raised the spurious CF
    /// changes of the four box scenarios from 59 to 74 over 480 runs (clean runs 378
    /// instead of 373); with [`FrictionAtRest::Disk`] it is part of that option's
    /// figures (without it, 407 clean runs over the five scenarios instead of 416).
    pub friction_load_cap: bool,
    /// Accumulate the information of the pose equations alone
    /// ([`LiftedPosterior::pose_information`]); `k(k + 1)/2` blocks of the lift per
    /// sample for `k` ECs (each symmetric, and stored as its upper triangle, where the
    /// ECs are all of one kind), so off unless a user of the posterior needs it.
    pub track_pose_information: bool,
    /// Build the pose rows `H(z)` at the measured pose *projected onto the CF's contact
    /// manifold* (see [`project_pose`]) instead of at the measured pose itself (errors
    /// in the variables). The rows of the lift are the pose, so the pose noise enters
    /// `H` and, in a direction the motion leaves unexcited, is counted as excitation: a
    /// cube sliding flat on the floor moves every point horizontally, but the measured
    /// poses scatter the wall contact's height by ≈ 0.2 mm, which "observed" the wall's
    /// tilt about the line the contact slides on and carried the estimate tens of
    /// degrees away. On the manifold of the CF's other contacts (three on the floor)
    /// every point keeps its height, and the scatter is gone where the contacts pin the
    /// pose; the innovation stays `h(µ′, z)` at the measured pose. The scatter's share of
    /// the pose information ([`LiftedPosterior::pose_noise_information`]) is still
    /// computed at the measured pose with the full pose noise, which removes more than
    /// the projected rows hold where the contacts pin the pose: conservative. (With the
    /// projected pose's own noise `P δz` instead, the reported covariances covered the
    /// simulator's truth on 86 % of the features matched over 400 runs of the five
    /// built-in scenarios, against 90 % this way and 91 % without the projection.)
    pub project_pose: bool,
    /// Half-width `h` (samples) of the window over which the pose rows are averaged:
    /// the rows `H` of a sample are the mean of the rows `H(z_j)` built at the measured
    /// poses of the `h` samples before it and the `h` after it and its own (with
    /// [`Nmskf::update_ahead`]; `0`, or a plain [`Nmskf::update`], builds them at the
    /// sample's pose alone, eqs. 2 and 15–18). The innovation stays the equation at the
    /// sample's own pose, and the rows' noise `D Σ_pose Dᵀ` is unchanged.
    ///
    /// The rows are the pose itself (errors in the variables): the pose noise enters `H`
    /// and, in a direction the motion does not excite, the scatter of the measured
    /// poses counts as excitation and biases the estimate (attenuation; the wall's
    /// tilt about the line a contact slides on, a vertex along an edge that stays on
    /// its face). The mean of `2h + 1` rows carries `1/(2h + 1)` of that scatter (white
    /// pose noise), where the true rows agree: each satisfies the contact equation at
    /// the true state, linear in the lift, so their mean does too, exactly, wherever the
    /// same contacts hold over the window. A window therefore only reaches back to the
    /// last change of the EC set ([`Nmskf::add_contact`], [`Nmskf::remove_contact`]),
    /// takes its neighbours in pairs, one before and one after, about as far in time
    /// (a pair across a gap, such as a transient during which no update was made, ends
    /// it) and is shorter where either side runs out. The scatter's share of the pose
    /// information ([`LiftedPosterior::pose_noise_information`]) is still computed for
    /// rows at the measured pose: conservative for white noise, right for noise that
    /// does not average out over the window. Ignored with [`NmskfConfig::project_pose`].
    pub pose_row_window: usize,
}

/// The friction of a contact whose sliding direction is not known.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum FrictionAtRest {
    /// Sliding friction of unknown direction: magnitude `μ φ̂` on the circle, a variance
    /// `μ² φ̂² / 2` per tangent axis. A contact that slides too slowly for its direction
    /// to be known has nearly the full magnitude (the simulator's friction reaches 76 %
    /// of `μ φ` at 2 mm/s).
    #[default]
    Circle,
    /// Static friction: anywhere in the disk `|f| ≤ μ φ̂`, uniformly, a variance
    /// `μ² φ̂² / 4` per tangent axis. Measured in session 20 together with
    /// `friction_load_cap` (`pipeline_seeds -- 40 FIRST --friction-at-rest disk
    /// --friction-load-cap true`, FIRST = 0, 100, 200; 600 runs): gains are found
    /// sooner (within 6 samples after their transient: the cube 555 of 600 instead of
    /// 512, `tilted_box` 428 of 480 instead of 411, the rotated grasp 514 instead of
    /// 480, `prism_in_corner` 374 instead of 327; clean runs 416 instead of 375 over the
    /// five scenarios; with the true model, `tests/snis_true_model.rs`, 5 of the cube's
    /// 100 gains late instead of 17 and still no SNIS alarm inside a segment). It is not
    /// the default because of what it costs: the cube's wall comes out worse (median
    /// angle error 18° instead of 12° on seeds 0–39, and on seed 100 the wall is a
    /// confident copy of the floor), the cube at ten times the paper's sensor noise has
    /// 8 spurious CF changes over 5 seeds instead of at most 5
    /// (`tests/sensor_noise.rs`), and folded from 50 Hz the paper's counts come out on 6
    /// of 8 runs instead of 7 (`tests/engine_rate.rs`).
    Disk,
}

/// How an active sign constraint (eqs. 5–7: a contact that would have to pull,
/// `φ̂_i < 0`) updates the NMSKF.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum SignUpdate {
    /// The active-set form: the pseudo-measurement `φ_i(x′) = 0` with the noise of
    /// `φ̂_i`, processed with the sample's other rows; it may move every contact point.
    /// It shrinks the covariance at every sample the constraint is active, although the
    /// data only bound the contact point by the centre of pressure: with the true model
    /// on `cube_in_corner`, v2 after e-f came out 97 mm off its true place along the
    /// edge with σ ≈ 2.5 mm (medians over 20 seeds, `examples/snis_truth`).
    #[default]
    Equality,
    /// The probit likelihood `P(φ_i ≥ 0 | x′) = Φ(φ_i(x′) / σ_w)`, processed after the
    /// tested rows by moment matching (assumed density filtering): the estimate moves
    /// as far as the inequality needs, and its spread shrinks only as far as the
    /// truncation does. It moves the *other* contact points only: a contact that pulls
    /// lies on the far side of the line (or point) through the others from the centre
    /// of pressure, and moving it further away only tends to `φ_i → 0⁻` at infinity
    /// (with it, the vertex ran away to 1.5 m on one seed).
    MomentMatching,
}

impl NmskfConfig {
    /// Defaults with the given noise model.
    pub fn new(noise: NoiseModel) -> Self {
        NmskfConfig {
            noise,
            floor_std: 1e-7,
            process_std: 1e-8,
            rank_tol: 1e-6,
            phi_std: f64::INFINITY,
            second_order: false,
            friction: 0.0,
            sign_rows: true,
            sign_update: SignUpdate::Equality,
            friction_window: 0.5,
            friction_magnitude_std: 1.0,
            estimate_friction: true,
            friction_prior_samples: 50.0,
            sliding_pose_noise: None,
            friction_at_rest: FrictionAtRest::Circle,
            friction_load_cap: false,
            track_pose_information: false,
            project_pose: false,
            pose_row_window: 0,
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
    /// The part of `nis` due to the pose equations alone (their own NIS, with one
    /// degree of freedom per EC); the rest is the wrench equations' given the poses.
    /// A lost contact shows here, a gained one in the rest.
    pub nis_pose: f64,
    /// Each EC's pose equation on its own (block order): its innovation over its
    /// standard deviation, `ν_i / √S_ii` (empty in free space). The EC whose vertex
    /// has left its face shows here.
    pub pose_z: Vec<f64>,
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
    /// The pose equations' own information `(Σ Hᵀ R⁻¹ H, Σ Hᵀ R⁻¹ y)` in the lift, when
    /// tracked (see [`Information::discount_wrench`](crate::filter::iekf::Information::discount_wrench)).
    pub pose_information: Option<(DMatrix<f64>, DVector<f64>)>,
    /// The information the pose noise alone lends the pose equations, when tracked:
    /// `Σ E[δHᵀ R⁻¹ δH]` with `δH` the change of the rows `H` (built from the
    /// *measured* pose) under the pose noise `Σ_pose`. A direction the motion does not
    /// excite (a vertex along an edge that stays on its face, the tilt of a wall about
    /// the line a vertex slides on) still gets information from the scatter of the
    /// measured poses, which the linear model counts as excitation (errors in the
    /// variables); `Λ_pose − this` is the corrected information (corrected least
    /// squares), zero there and nearly `Λ_pose` where the motion excites.
    pub pose_noise_information: Option<DMatrix<f64>>,
    /// The inverses of `prior_p` and `prior_px`, computed on first use and shared by
    /// every posterior of one prior (see [`PriorInverses`]); `Default::default()` for a
    /// posterior built by hand.
    pub prior_inverses: PriorInverses,
}

/// A cache of the inverses of a posterior's priors, `P′₀⁻¹` with `log det P′₀` and
/// the primitive prior's inverse, for [`Information::from_posterior`](crate::filter::iekf::Information::from_posterior).
/// The priors change only when an EC is added, removed or tied, while a CF's models
/// are projected from hundreds of posteriors: the [`Nmskf`] hands the same cache to
/// all of them and starts a new one with each change of its prior.
#[derive(Clone, Debug, Default)]
pub struct PriorInverses(
    pub(crate) std::sync::Arc<std::sync::OnceLock<Result<PriorInverse, FilterError>>>,
);

/// The inverses held by [`PriorInverses`].
#[derive(Clone, Debug)]
pub struct PriorInverse {
    /// `P′₀⁻¹`.
    pub lifted: DMatrix<f64>,
    /// `log det P′₀`.
    pub lifted_log_det: f64,
    /// The inverse of the primitive (IEKF) prior covariance.
    pub primitive: DMatrix<f64>,
}

/// A pose equation whose residual at the linearisation point exceeds this many of its
/// standard deviations (`(D Σ Dᵀ)_ii`, with the filter's inflated pose noise) is left
/// out of [`project_pose`]: its contact's estimate is not yet where the data put it (a
/// new EC, the step after a transition), and projecting onto it would move the pose by
/// more than its noise.
const PROJECTION_MAX_Z: f64 = 3.0;

/// The measured pose projected onto the CF's contact manifold at the minimal
/// linearisation points (used by [`NmskfConfig::project_pose`]): the smallest
/// correction in the metric of the pose noise `Σ` that satisfies the pose equations (2)
/// to first order, one Gauss–Newton step `δz = −Σ Dᵀ (D Σ Dᵀ)⁺ r` with
/// `r_i = h_i(x̂_i, z)` and `D_i = ∂h_i/∂z`, over the equations within
/// [`PROJECTION_MAX_Z`] of their noise. Returns the projected pose and
/// `P = I − Σ Dᵀ (D Σ Dᵀ)⁺ D`, which maps the pose noise `δz` onto the projected pose's
/// (`δẑ = P δz`); `None` when no equation takes part.
pub(crate) fn project_pose(
    blocks: &[Block],
    pose: &Pose,
    sigma: &Matrix6<f64>,
) -> Option<(Pose, Matrix6<f64>)> {
    // In the whitened pose space (`Σ = L Lᵀ`, `A = D L`): `Σ Dᵀ (D Σ Dᵀ)⁺ = L A⁺` and
    // `A⁺ = (AᵀA)⁺ Aᵀ`, so everything is 6 × 6 whatever the number of equations:
    // `δz = −L M⁺ Lᵀ Dᵀ r` and `P = I − L M⁺ Lᵀ DᵀD` with `M = Lᵀ DᵀD L`.
    let l = sigma.cholesky()?.l();
    let (mut dtd, mut dtr) = (Matrix6::zeros(), Vector6::zeros());
    let mut used = 0;
    for b in blocks {
        let model = b.kind.model();
        let ri = model.pose_residual(&b.lin, pose);
        let di = model.pose_jac_z(&b.lin, pose);
        let var = (di.transpose() * sigma * di)[(0, 0)];
        if !(ri.is_finite() && var > 0.0 && var.is_finite()) {
            continue;
        }
        if ri * ri <= PROJECTION_MAX_Z * PROJECTION_MAX_Z * var {
            dtd += di * di.transpose();
            dtr += di * ri;
            used += 1;
        }
    }
    if used == 0 {
        return None;
    }
    // More equations than the pose has dimensions, or nearly dependent ones (coplanar
    // contacts at one point): the pseudo-inverse on the eigenvalues above a relative
    // tolerance.
    let m = l.transpose() * dtd * l;
    let eig = SymmetricEigen::new(m);
    let top = eig.eigenvalues.iter().cloned().fold(0.0_f64, f64::max);
    if !(top > 0.0 && top.is_finite()) {
        return None;
    }
    let mut m_pinv = Matrix6::zeros();
    for (k, &ev) in eig.eigenvalues.iter().enumerate() {
        if ev > 1e-10 * top {
            let v = eig.eigenvectors.column(k);
            m_pinv += (v * v.transpose()) / ev;
        }
    }
    let g = l * m_pinv * l.transpose();
    let dz = -(g * dtr);
    if !dz.iter().all(|v| v.is_finite()) {
        return None;
    }
    Some((pose.perturbed(&dz), Matrix6::identity() - g * dtd))
}

/// `m` in the leading block of an `n × n` zero matrix (a new EC's rows and columns).
fn zero_padded(m: &DMatrix<f64>, n: usize) -> DMatrix<f64> {
    let mut out = DMatrix::zeros(n, n);
    out.view_mut((0, 0), (m.nrows(), m.ncols())).copy_from(m);
    out
}

/// The accumulated information of the pose equations (or of the pose noise in them),
/// `Σ_t Σ_{a ≤ b} w_ab(t) M_ab(t)` over the blocks `a ≤ b` of the lift, with
/// `w_ab = R⁻¹_ab` of the sample's pose rows and `M_ab` a product of the rows (of
/// their derivatives) of blocks `a` and `b`: the blocks on and above the block
/// diagonal of an `n × n` matrix (the ones below are their transposes, filled in where
/// it is read, [`Nmskf::pose_information`]).
#[derive(Clone, Debug)]
enum PoseAcc {
    /// The blocks on and above the block diagonal of the `n × n` matrix (column-major),
    /// the ones below zero.
    Dense(DMatrix<f64>),
    /// All `k` blocks of one kind, with lifts of `nl`. A kind's pose row depends on the
    /// pose only, so every `M_ab(t)` is the same symmetric `M(t)`, and so is every
    /// block: stored as the upper triangles, entry-major: entry `e(i, j) = j(j + 1)/2 +
    /// i` (`i ≤ j`) of block `p(a, b) = b(b + 1)/2 + a` at `e · k(k + 1)/2 + p`, so that
    /// a sample adds `M_ij w` to one contiguous run of `k(k + 1)/2` values per entry
    /// (91 runs for v-f) instead of scattering `k(k + 1)/2` blocks of 13 × 13 over the
    /// `n × n` matrix. The blocks' lower triangles are the upper ones, to the bit.
    SameKind { k: usize, nl: usize, acc: Vec<f64> },
}

impl PoseAcc {
    /// The lift size of the blocks' one kind, if they are all of one kind.
    fn one_kind(blocks: &[Block]) -> Option<usize> {
        let first = blocks.first()?.kind;
        blocks
            .iter()
            .all(|b| b.kind == first)
            .then(|| first.model().n_lift())
    }

    /// The compact form's layout over `k` blocks of lift `nl` (block `a` at offset
    /// `a · nl`, as the blocks of one kind lie): for every entry `i ≤ j` of every block
    /// `a ≤ b`, `(index in the compact form, a · nl, b · nl, i, j)`.
    fn layout(k: usize, nl: usize) -> impl Iterator<Item = (usize, usize, usize, usize, usize)> {
        let np = k * (k + 1) / 2;
        (0..k).flat_map(move |b| {
            (0..=b).flat_map(move |a| {
                let p = b * (b + 1) / 2 + a;
                (0..nl).flat_map(move |j| {
                    (0..=j).map(move |i| ((j * (j + 1) / 2 + i) * np + p, a * nl, b * nl, i, j))
                })
            })
        })
    }

    /// The blocks on and above the block diagonal as an `n × n` matrix.
    fn to_dense(&self) -> DMatrix<f64> {
        match self {
            PoseAcc::Dense(m) => m.clone(),
            PoseAcc::SameKind { k, nl, acc } => {
                let mut m = DMatrix::zeros(k * nl, k * nl);
                for (e, oa, ob, i, j) in PoseAcc::layout(*k, *nl) {
                    m[(oa + i, ob + j)] = acc[e];
                    m[(oa + j, ob + i)] = acc[e];
                }
                m
            }
        }
    }

    /// From the blocks on and above the block diagonal of `m` (for `blocks`): the
    /// compact form where they are all of one kind (the blocks' upper triangles).
    fn from_dense(m: DMatrix<f64>, blocks: &[Block]) -> PoseAcc {
        match PoseAcc::one_kind(blocks) {
            Some(nl) => {
                let k = blocks.len();
                let mut acc = vec![0.0; nl * (nl + 1) / 2 * (k * (k + 1) / 2)];
                for (e, oa, ob, i, j) in PoseAcc::layout(k, nl) {
                    acc[e] = m[(oa + i, ob + j)];
                }
                PoseAcc::SameKind { k, nl, acc }
            }
            None => PoseAcc::Dense(m),
        }
    }

    /// The upper-pair weights `w_ab = (R⁻¹_ab + R⁻¹_ba)/2`, `a ≤ b`, in the order
    /// `p(a, b)`.
    fn pair_weights(ri: &DMatrix<f64>, out: &mut Vec<f64>) {
        let k = ri.nrows();
        out.clear();
        for b in 0..k {
            for a in 0..=b {
                out.push(0.5 * (ri[(a, b)] + ri[(b, a)]));
            }
        }
    }

    /// Adds `Σ_{a ≤ b} w_ab M_ab` for a symmetric `M_ab = M` (column-major `nl × nl`,
    /// `m(i, j)` its entry `i ≤ j`) to the compact form; `wu` from
    /// [`PoseAcc::pair_weights`].
    fn add_same_kind(acc: &mut [f64], nl: usize, wu: &[f64], m: impl Fn(usize, usize) -> f64) {
        let np = wu.len();
        let mut runs = acc.chunks_exact_mut(np);
        for j in 0..nl {
            for i in 0..=j {
                let mij = m(i, j);
                let Some(run) = runs.next() else {
                    return;
                };
                for (d, w) in run.iter_mut().zip(wu) {
                    *d += mij * w;
                }
            }
        }
    }
}

/// Add one sample's `E[δHᵀ R⁻¹ δH]` to the blocks on and above the diagonal of
/// `acc` (see [`LiftedPosterior::pose_noise_information`]; the lower blocks are
/// their transposes, filled in by [`Nmskf::pose_noise_information`]). With `δz = L ξ`
/// (`L` a Cholesky factor of `Σ_pose`, `ξ ~ N(0, I)`) and `d_j(κ)` the derivative of
/// a row of kind `κ` along the column `l_j`
/// ([`ContactModel::pose_row_dz`](crate::model::ContactModel::pose_row_dz), which
/// depends on the pose and the kind only), block `(a, b)` gains `R⁻¹_ab Σ_j d_j(κ_a) d_j(κ_b)ᵀ`.
fn accumulate_pose_noise_information(
    acc: &mut PoseAcc,
    blocks: &[Block],
    pose: &Pose,
    sigma_pose: &Matrix6<f64>,
    ri: &DMatrix<f64>,
    sc: &mut PoseNoiseScratch,
) {
    // The factor of the (configured, constant) pose covariance, computed once.
    if sc.chol.as_ref().is_none_or(|(sp, _)| sp != sigma_pose) {
        let Some(l) = sigma_pose.cholesky() else {
            return;
        };
        sc.chol = Some((*sigma_pose, l.l()));
    }
    let Some((_, l)) = sc.chol.as_ref() else {
        return;
    };
    sc.kinds.clear();
    for b in blocks {
        if !sc.kinds.contains(&b.kind) {
            sc.kinds.push(b.kind);
        }
    }
    let nk = sc.kinds.len();
    // Per kind, the six derivatives: an nl × 6 column-major matrix `d[i + nl j]`.
    sc.ds.resize_with(nk, Vec::new);
    for (kind, d) in sc.kinds.iter().zip(sc.ds.iter_mut()) {
        let model = kind.model();
        let nl = model.n_lift();
        d.clear();
        d.resize(nl * 6, 0.0);
        for j in 0..6 {
            let dz: Vector6<f64> = l.column(j).into_owned();
            model.pose_row_dz(pose, &dz, &mut d[nl * j..nl * (j + 1)]);
        }
    }
    // Σ_j d_j(κ_a) d_j(κ_b)ᵀ per pair of kinds (n_a × n_b, column-major), computed on
    // first use.
    sc.outer.resize_with(nk * nk, Vec::new);
    sc.done.clear();
    sc.done.resize(nk * nk, false);
    let am = match acc {
        PoseAcc::Dense(m) => m,
        PoseAcc::SameKind { nl, acc, .. } => {
            // One kind: the one product `Σ_j d_j d_jᵀ`, added with every pair's weight.
            let nl = *nl;
            let (d, m) = (&sc.ds[0], &mut sc.outer[0]);
            m.clear();
            m.resize(nl * nl, 0.0);
            outer_sum(d, d, m);
            PoseAcc::pair_weights(ri, &mut sc.wu);
            PoseAcc::add_same_kind(acc, nl, &sc.wu, |i, j| m[j * nl + i]);
            return;
        }
    };
    let n = am.nrows();
    let am = am.as_mut_slice();
    for (ai, ba) in blocks.iter().enumerate() {
        let ka = sc.kinds.iter().position(|x| *x == ba.kind).unwrap_or(0);
        for (bi, bb) in blocks.iter().enumerate().skip(ai) {
            let w = 0.5 * (ri[(ai, bi)] + ri[(bi, ai)]);
            if w == 0.0 {
                continue;
            }
            let kb = sc.kinds.iter().position(|x| *x == bb.kind).unwrap_or(0);
            let slot = ka * nk + kb;
            let (na, nb) = (sc.ds[ka].len() / 6, sc.ds[kb].len() / 6);
            if !sc.done[slot] {
                let (da, db) = (&sc.ds[ka], &sc.ds[kb]);
                let m = &mut sc.outer[slot];
                m.clear();
                m.resize(na * nb, 0.0);
                outer_sum(da, db, m);
                sc.done[slot] = true;
            }
            for (c, mc) in sc.outer[slot].chunks_exact(na).enumerate() {
                let col = &mut am[(bb.offset + c) * n + ba.offset..][..na];
                for (e, v) in col.iter_mut().zip(mc) {
                    *e += w * v;
                }
            }
        }
    }
}

/// `m += Σ_j d_a,j d_b,jᵀ` (`m` column-major `n_a × n_b`) for the six columns `d_·,j`
/// of `da`, `db` (column-major `n × 6`): column by column, the six terms in order (a
/// zero term, which leaves the sum as it is, skipped).
fn outer_sum(da: &[f64], db: &[f64], m: &mut [f64]) {
    let (na, nb) = (da.len() / 6, db.len() / 6);
    for (c, mc) in m.chunks_exact_mut(na).enumerate() {
        for (j, daj) in da.chunks_exact(na).enumerate() {
            let x = db[c + nb * j];
            if x == 0.0 {
                continue;
            }
            for (e, d) in mc.iter_mut().zip(daj) {
                *e += d * x;
            }
        }
    }
}

/// Reused buffers of [`accumulate_pose_noise_information`].
#[derive(Clone, Debug, Default)]
struct PoseNoiseScratch {
    /// `Σ_pose` and its Cholesky factor `L`.
    chol: Option<(Matrix6<f64>, Matrix6<f64>)>,
    kinds: Vec<EcKind>,
    ds: Vec<Vec<f64>>,
    outer: Vec<Vec<f64>>,
    done: Vec<bool>,
    /// The pairs' weights of the compact form ([`PoseAcc::pair_weights`]).
    wu: Vec<f64>,
}

/// The NMSKF of one contact formation.
#[derive(Clone, Debug)]
pub struct Nmskf {
    cfg: NmskfConfig,
    whiten: Matrix6<f64>,
    blocks: Vec<Block>,
    mu: DVector<f64>,
    p: DMatrix<f64>,
    /// Joint lifted prior (block-diagonal over the ECs unless faces were tied).
    prior_mu: DVector<f64>,
    prior_p: DMatrix<f64>,
    /// Pairs of ECs whose faces are tied (see [`Nmskf::tie_faces`]).
    ties: Vec<(usize, usize)>,
    /// The information of the pose equations alone, `Σ Hᵀ R⁻¹ H` and `Σ Hᵀ R⁻¹ y`
    /// (exactly linear in the lift): the part of the data information that does not
    /// depend on the wrench model.
    pose_info: PoseAcc,
    pose_eta: DVector<f64>,
    /// The part of `pose_info` that the pose noise alone would put there,
    /// `Σ E[δHᵀ R⁻¹ δH]` over the noise of the measured pose in the rows `H`
    /// (errors in the variables: see [`LiftedPosterior::pose_noise_information`]).
    pose_noise_info: PoseAcc,
    log_evidence: f64,
    /// Recent measured poses `(t, pose)`, newest last: the sliding directions of the
    /// contact points for the friction model.
    history: std::collections::VecDeque<(f64, Pose)>,
    /// The poses whose rows are averaged with the sample's (`pose_row_window`).
    window: Vec<Pose>,
    /// Updates since the EC set last changed.
    since_change: usize,
    /// Online friction estimate: `Σ vᵀv` and `Σ vᵀv μ_k` over the samples used.
    mu_stats: (f64, f64, usize),
    /// The inverses of the priors, shared by the posteriors until the prior changes.
    prior_inverses: PriorInverses,
    scratch: Scratch,
}

/// How many past poses are kept for the sliding directions.
const HISTORY: usize = 8;
/// The largest lift of any EC kind (e-e: 75), for the pose-row buffers.
const MAX_LIFT: usize = 80;

/// How many of the samples after the current one [`Nmskf::update_ahead`] reads: as
/// many as the history keeps before it.
pub const FRICTION_AHEAD: usize = HISTORY;

/// The sliding state of one EC's contact point for the friction model.
#[derive(Clone, Copy, Debug, Default)]
struct Slide {
    /// Mean friction wrench per unit normal force, `−μ κ [Rᵀŝ; c × Rᵀŝ]` in `{g}` (zero
    /// when the direction is unknown); the base column is `G_i + col`.
    col: Vector6<f64>,
    /// Unit sliding direction `Rᵀŝ` in `{g}` and the mean cosine `κ = exp(−σ²/2)` of
    /// its angle error (std `σ`, rad), when known.
    dir: Option<(Vector3<f64>, f64)>,
    /// Standard deviation (m) of the contact point per axis: the friction force acts
    /// there, so its moment has this arm error.
    arm: f64,
    /// `[Rᵀŝ; c × Rᵀŝ]`: the friction wrench per unit `μ φ` (zero when unknown).
    unit: Vector6<f64>,
}

/// Per-sample work buffers of [`Nmskf::update`], kept between calls so that an update
/// does not allocate once the dimensions are stable.
#[derive(Clone, Debug, Default)]
struct Scratch {
    /// Equation rows `H` (row-major, `m × n`).
    h: Vec<f64>,
    /// First and one-past-last non-zero column of each row of `H`.
    span: Vec<(usize, usize)>,
    /// Equation values at the current estimate.
    e0: Vec<f64>,
    /// `∂e/∂[δt; δθ]` (row-major, `m × 6`).
    a: Vec<f64>,
    /// Equation noise `R_eff`, then the innovation covariance `S` (column-major `m × m`).
    s: Vec<f64>,
    /// The lift of the linearisation point, `g(x̂)`.
    mlin: DVector<f64>,
    /// `P Hᵀ`, then `P Hᵀ L_S⁻ᵀ` (column-major `n × m`).
    ph: Vec<f64>,
    /// Model Jacobian buffer.
    jac: Vec<f64>,
    /// `φ̂` and its standard deviations.
    phi: Vec<f64>,
    phi_std: Vec<f64>,
    /// Solve buffer.
    tmp: Vec<f64>,
    /// `(kind, offset)` of every block.
    keys: Vec<Key>,
    /// Sliding state per block.
    slides: Vec<Slide>,
    /// Whitened row operators `u` of the dense (wrench and sign) rows, and `Wᵀ u`.
    urows: Vec<Vector6<f64>>,
    uws: Vec<Vector6<f64>>,
    /// ECs with an active sign constraint.
    neg: Vec<usize>,
    /// Per EC: the unit normal of its wrench (in `{g}`) and the load that scales its
    /// friction.
    units: Vec<nalgebra::Vector3<f64>>,
    loads: Vec<f64>,
    /// The diagonal of `R_eff` (before `H P Hᵀ` is added).
    rdiag: Vec<f64>,
    /// Buffers of the sign constraints' moment matching.
    adf: SignScratch,
    /// Friction groups: (normal, tangent axes, friction wrench per axis).
    friction: Vec<FrictionGroup>,
    /// Buffers of the pose-noise information.
    pose_noise: PoseNoiseScratch,
    /// The stacked `R⁻¹_ab r_a` of the pose information's column pass.
    stacked: Vec<f64>,
    /// The pose rows' noise: its Cholesky factor and inverse (see [`spd_inverse_into`]),
    /// and the rows' values `y`.
    chol_k: Vec<f64>,
    ri: DMatrix<f64>,
    y: Vec<f64>,
}

/// The tested equations of one update (pose rows and the wrench rows outside the span).
#[derive(Clone, Debug, Default)]
struct Tested {
    nis: f64,
    nis_pose: f64,
    pose_z: Vec<f64>,
    n_h: usize,
    log_lik: f64,
    /// The sample's friction evidence `(vᵀv, yᵀv)` (see [`Nmskf::friction_coefficient`]).
    mu_sample: Option<(f64, f64)>,
}

/// Contacts sharing a face normal: their friction forces are correlated.
type FrictionGroup = (
    nalgebra::Vector3<f64>,
    [nalgebra::Vector3<f64>; 2],
    [Vector6<f64>; 2],
);

/// Contacts whose normals agree this closely (cosine) are taken to be on one face:
/// their friction forces are correlated, and their loads share that face's.
const SAME_FACE_COS: f64 = 0.99;

/// One wrench-base column: the EC kind, its block offset and the mean friction
/// column added to `G_i` (see [`Slide`]).
type Key = (EcKind, usize, Vector6<f64>);

/// Up to this many ECs the wrench base is decomposed with a fixed-size (stack) SVD.
const MAX_FIXED: usize = 6;

/// When to re-project and re-linearise ([`Nmskf::set_linearisation`]), given the number
/// of updates since the EC set changed: after 5, 10 and 15 updates, every 10 up to 100,
/// then every 50.
pub fn relinearise_due(updates: usize) -> bool {
    matches!(updates, 5 | 10 | 15)
        || (updates <= 100 && updates.is_multiple_of(10))
        || (updates > 0 && updates.is_multiple_of(50))
}

/// [`relinearise_due`], and after each of the first `dense` updates as well: while a
/// new contact's vertex is still uncertain by decimetres, the wrench rows linearised
/// at a point ten updates old can throw it far off in one step (with
/// [`SignUpdate::MomentMatching`], v2 of one `cube_in_corner` seed jumped to the wrong
/// side of v1 early in e-f and stayed there; re-linearised after each of the first 60
/// updates, SNIS fired on none of the 130 180 in-segment samples of `snis_truth`).
pub fn relinearise_due_dense(updates: usize, dense: usize) -> bool {
    (updates > 0 && updates <= dense) || relinearise_due(updates)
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
            prior_mu: DVector::zeros(0),
            prior_p: DMatrix::zeros(0, 0),
            ties: Vec::new(),
            pose_info: PoseAcc::Dense(DMatrix::zeros(0, 0)),
            pose_eta: DVector::zeros(0),
            pose_noise_info: PoseAcc::Dense(DMatrix::zeros(0, 0)),
            log_evidence: 0.0,
            history: std::collections::VecDeque::with_capacity(HISTORY),
            window: Vec::new(),
            since_change: 0,
            mu_stats: (0.0, 0.0, 0),
            prior_inverses: PriorInverses::default(),
            scratch: Scratch::default(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &NmskfConfig {
        &self.cfg
    }

    /// The last measured pose the filter saw (none before the first update).
    pub fn last_pose(&self) -> Option<&Pose> {
        self.history.back().map(|(_, p)| p)
    }

    /// The blocks (one per EC).
    pub fn blocks(&self) -> &[Block] {
        &self.blocks
    }

    /// Number of ECs.
    pub fn n_contacts(&self) -> usize {
        self.blocks.len()
    }

    /// The pose equations' information `Σ Hᵀ R⁻¹ H`.
    fn pose_information(&self) -> DMatrix<f64> {
        self.symmetric_from_upper_blocks(self.pose_info.to_dense())
    }

    /// The pose noise's information `Σ E[δHᵀ R⁻¹ δH]`.
    fn pose_noise_information(&self) -> DMatrix<f64> {
        self.symmetric_from_upper_blocks(self.pose_noise_info.to_dense())
    }

    /// A block-symmetric matrix over the ECs' lifts from its accumulated blocks on and
    /// above the block diagonal (their transposes below it).
    fn symmetric_from_upper_blocks(&self, mut m: DMatrix<f64>) -> DMatrix<f64> {
        for (ai, ba) in self.blocks.iter().enumerate() {
            let nla = ba.kind.model().n_lift();
            for bb in &self.blocks[ai + 1..] {
                let nlb = bb.kind.model().n_lift();
                let upper = m.view((ba.offset, bb.offset), (nla, nlb)).transpose();
                m.view_mut((bb.offset, ba.offset), (nlb, nla))
                    .copy_from(&upper);
            }
        }
        m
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
        self.since_change = 0;
        self.prior_inverses = PriorInverses::default();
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
        let mut pm = DVector::zeros(n);
        pm.rows_mut(0, off).copy_from(&self.prior_mu);
        pm.rows_mut(off, nl).copy_from(&mu_b);
        let mut pp = DMatrix::zeros(n, n);
        pp.view_mut((0, 0), (off, off)).copy_from(&self.prior_p);
        pp.view_mut((off, off), (nl, nl)).copy_from(&p_b);
        self.prior_mu = pm;
        self.prior_p = pp;
        let padded_info = zero_padded(&self.pose_info.to_dense(), n);
        let padded_noise = zero_padded(&self.pose_noise_info.to_dense(), n);
        let mut pe = DVector::zeros(n);
        pe.rows_mut(0, off).copy_from(&self.pose_eta);
        self.pose_eta = pe;
        self.blocks.push(Block {
            kind,
            offset: off,
            lin: prior_x.as_slice().to_vec(),
            prior_x: prior_x.clone(),
            prior_px: prior_px.clone(),
            prior_mu: mu_b,
            prior_p: p_b,
        });
        self.pose_info = PoseAcc::from_dense(padded_info, &self.blocks);
        self.pose_noise_info = PoseAcc::from_dense(padded_noise, &self.blocks);
        Ok(())
    }

    /// Remove EC `i` (contact loss, II-E): its block is marginalised out.
    pub fn remove_contact(&mut self, i: usize) {
        self.since_change = 0;
        if i >= self.blocks.len() {
            return;
        }
        self.prior_inverses = PriorInverses::default();
        let (info, noise) = (self.pose_info.to_dense(), self.pose_noise_info.to_dense());
        let b = self.blocks.remove(i);
        let nl = b.kind.model().n_lift();
        self.mu = self.mu.clone().remove_rows(b.offset, nl);
        let without = |m: &DMatrix<f64>| {
            m.clone()
                .remove_rows(b.offset, nl)
                .remove_columns(b.offset, nl)
        };
        self.p = without(&self.p);
        self.prior_mu = self.prior_mu.clone().remove_rows(b.offset, nl);
        self.prior_p = without(&self.prior_p);
        self.pose_eta = self.pose_eta.clone().remove_rows(b.offset, nl);
        self.ties.retain(|&(a, b)| a != i && b != i);
        for t in self.ties.iter_mut() {
            t.0 -= usize::from(t.0 > i);
            t.1 -= usize::from(t.1 > i);
        }
        for bj in self.blocks.iter_mut().skip(i) {
            bj.offset -= nl;
        }
        // The blocks on and above the diagonal stay so without block i.
        self.pose_info = PoseAcc::from_dense(without(&info), &self.blocks);
        self.pose_noise_info = PoseAcc::from_dense(without(&noise), &self.blocks);
    }

    /// Tie the faces of two v-f ECs `i` and `j` (two vertices on one environment face,
    /// II-F: `a_j = a_i, …, d_j = d_i`), once a hypothesis with that reduction is
    /// selected. In the lift these are linear equalities between the `n` and `d`
    /// entries of the two blocks, processed as noise-free measurements (standard
    /// deviations `sigma_n`, `sigma_d`: a tight Gaussian tie that keeps `P` invertible).
    ///
    /// The tie conditions the lifted prior in the same way, so the data information
    /// `P′⁻¹ − P′₀⁻¹` handed to the IEKF (and every Bayes factor computed from it)
    /// is unchanged: the tie improves the estimate and its linearisation (a face seen
    /// by one pose equation of a vertex that only slides in it is otherwise unobserved)
    /// without counting as evidence for the hypothesis that introduced it.
    pub fn tie_faces(
        &mut self,
        i: usize,
        j: usize,
        sigma_n: f64,
        sigma_d: f64,
    ) -> Result<(), FilterError> {
        let vf = |e: usize| {
            self.blocks
                .get(e)
                .is_some_and(|b| b.kind == EcKind::VertexFace)
        };
        self.prior_inverses = PriorInverses::default();
        if i == j || !vf(i) || !vf(j) {
            return Err(FilterError::InvalidTie {
                i,
                j,
                n: self.blocks.len(),
            });
        }
        let (bi, bj) = (&self.blocks[i], &self.blocks[j]);
        let (oi, oj) = (bi.offset + 9, bj.offset + 9);
        let n = self.mu.len();
        for r in 0..4 {
            let sigma = if r < 3 { sigma_n } else { sigma_d };
            let var = sigma * sigma;
            for (mu, p) in [
                (&mut self.mu, &mut self.p),
                (&mut self.prior_mu, &mut self.prior_p),
            ] {
                // Scalar update with a = e_{oi+r} − e_{oj+r}.
                let pa = p.column(oi + r) - p.column(oj + r);
                let s = pa[oi + r] - pa[oj + r] + var;
                if !(s > 0.0 && s.is_finite()) {
                    return Err(FilterError::NotPositiveDefinite {
                        what: "face tie innovation",
                        dim: 1,
                    });
                }
                let innov = mu[oj + r] - mu[oi + r];
                *mu += &pa * (innov / s);
                // P − (P a)(P a)ᵀ / s: the optimal-gain Joseph form, kept symmetric.
                for c in 0..n {
                    for q in 0..n {
                        p[(q, c)] -= pa[q] * pa[c] / s;
                    }
                }
                let sym = (&*p + p.transpose()) * 0.5;
                *p = sym;
            }
        }
        let li = self.blocks[i].lin.clone();
        self.blocks[j].lin[3..7].copy_from_slice(&li[3..7]);
        self.ties.push((i.min(j), i.max(j)));
        Ok(())
    }

    /// Whether the faces of ECs `i` and `j` are tied.
    pub fn tied(&self, i: usize, j: usize) -> bool {
        self.ties.contains(&(i.min(j), i.max(j)))
    }

    /// Set the minimal linearisation point of EC `i` (typically the latest IEKF
    /// estimate, with a unit normal). The pose-noise Jacobians, the wrench equations
    /// (their `Ĝ`, `φ̂` and tested directions) and the sliding directions are evaluated
    /// there, so keep it current: re-project often while a new EC's estimate still
    /// moves (every 10 samples over its first 100 samples works on the built-in
    /// scenarios), then now and then.
    pub fn set_linearisation(&mut self, i: usize, x: &[f64]) {
        if let Some(b) = self.blocks.get_mut(i) {
            if b.lin.len() == x.len() && x.iter().all(|v| v.is_finite()) {
                b.lin.copy_from_slice(x);
            }
        }
    }

    /// Process one sample: pose equations (2) of every EC and the wrench equation (9)
    /// reduced to its `6 − r` informative components; eqs. (15)–(17).
    ///
    /// With no contact (free space) the wrench must be zero: `n_h = 6` equations and no
    /// state.
    ///
    /// **Implementation.** The `m` equations are linear in `x′`: `e(x′) = H x′ + c`, with
    /// noise `R_eff = D Σ_z Dᵀ`. They are processed jointly: `S = H P Hᵀ + R_eff`,
    /// `µ ← µ + P Hᵀ S⁻¹ ν`, `P ← P − V Vᵀ` with `V = P Hᵀ L_S⁻ᵀ` (`S = L_S L_Sᵀ`), which
    /// equals the sequential scalar updates of the decorrelated equations. (For a
    /// scalar update with its optimal gain the Joseph form `(I − k h) P (I − k h)ᵀ + k kᵀ`
    /// is algebraically `P − u uᵀ / s`; `P − V Vᵀ` is that, summed; it is evaluated on
    /// one triangle and mirrored, so `P` stays exactly symmetric.) A pose row only
    /// touches its own EC's block, so `P Hᵀ` costs `13 n` per pose row. The whitened
    /// wrench noise of the wrench rows is `Nᵀ W Σ_w Wᵀ N = I`. No heap allocation once
    /// the dimensions are stable (up to 6 ECs; more use a dynamic decomposition).
    pub fn update(&mut self, sample: &Sample) -> Result<UpdateInfo, FilterError> {
        self.update_ahead(sample, &[])
    }

    /// [`Nmskf::update`] with the samples that follow `sample` in the demonstration
    /// (the first of them next, at most [`FRICTION_AHEAD`] used): the sliding
    /// directions of the friction model are then the central differences of the
    /// contact points' positions over the poses before and after `sample`, not the
    /// backward ones. A backward difference is the velocity half its lag ago: where the
    /// motion turns, the friction it predicts lags the true one, and that misfit is
    /// coherent over seconds: the evidence then buys models that absorb it. With the
    /// true segmentation of CF1 and CF2 on 5 `cube_in_corner` seeds the force residual
    /// (eq. 30) is 2.26 N rms against 2.83 N backward, of 5 N of friction
    /// (`tests/friction_residual.rs`). Only the poses of `ahead` are read, and an empty
    /// `ahead` (the end of the demonstration, or a live stream) falls back to the
    /// backward difference.
    pub fn update_ahead(
        &mut self,
        sample: &Sample,
        ahead: &[Sample],
    ) -> Result<UpdateInfo, FilterError> {
        if !sample.wrench.iter().all(|v| v.is_finite())
            || !sample.pose.t.iter().all(|v| v.is_finite())
            || !sample.pose.r.iter().all(|v| v.is_finite())
        {
            return Err(FilterError::NonFinite {
                what: "input sample",
            });
        }
        let mu_f = self.friction_coefficient();
        let mut slides = std::mem::take(&mut self.scratch.slides);
        self.slides_into(sample, ahead, mu_f, &mut slides);
        self.scratch.slides = slides;
        self.fill_window(sample, ahead);
        let stepped = self.step(sample, mu_f);
        self.since_change += 1;
        if let Ok(Some(Tested {
            mu_sample: Some((vv, yv)),
            ..
        })) = &stepped
        {
            let mu_k = mu_f - yv / vv;
            let (a, b, n) = self.mu_stats;
            self.mu_stats = (a + vv, b + vv * mu_k, n + 1);
        }
        if self.history.len() == HISTORY {
            self.history.pop_front();
        }
        self.history.push_back((sample.t, sample.pose));
        match stepped? {
            None => Ok(self.info(sample, Tested::default())),
            Some(t) => {
                self.log_evidence += t.log_lik;
                Ok(self.info(sample, t))
            }
        }
    }

    /// The neighbours whose pose rows are averaged with `sample`'s
    /// ([`NmskfConfig::pose_row_window`]): pairs of the poses updated before it with the
    /// current EC set and of those of `ahead`, the two of a pair about as far from the
    /// sample in time (within half the later one's distance); the first pair that is
    /// missing or lopsided ends the window.
    fn fill_window(&mut self, sample: &Sample, ahead: &[Sample]) {
        self.window.clear();
        if self.cfg.project_pose {
            // The projected pose's rows replace the window's.
            return;
        }
        let h = self.cfg.pose_row_window.min(self.since_change);
        for (i, a) in ahead.iter().take(h).enumerate() {
            let Some((tp, pp)) = self.history.iter().rev().nth(i) else {
                break;
            };
            let (before, after) = (sample.t - tp, a.t - sample.t);
            if !(before > 0.0 && after > 0.0 && (before - after).abs() <= 0.5 * after) {
                break;
            }
            self.window.push(*pp);
            self.window.push(a.pose);
        }
    }

    /// The friction coefficient in use: the configured one, or its online estimate.
    ///
    /// With `N` the tested directions (orthogonal to the whitened base, friction at the
    /// current `μ̂` included), the tested rows of a sample see
    /// `y = Nᵀ W w ≈ (μ̂ − μ) v` with `v = Nᵀ W Σ_i φ̂_i [Rᵀŝ_i; c_i × Rᵀŝ_i]`; each sample
    /// gives `μ_k = μ̂ − yᵀv / vᵀv` with weight `vᵀv`, and the estimate is their weighted
    /// mean, with the configured `friction` counted as `friction_prior_samples` samples
    /// of average weight. One sample moves it by `1/n` of its own estimate, so a newly
    /// gained contact's unexplained wrench is not absorbed into `μ̂`.
    pub fn friction_coefficient(&self) -> f64 {
        let (a, b, n) = self.mu_stats;
        let w0 = self.cfg.friction_prior_samples.max(0.0);
        if !self.cfg.estimate_friction || a <= 0.0 {
            return self.cfg.friction;
        }
        // The prior counts as `w0` samples of the mean information per sample.
        let n = n.max(1) as f64;
        let a0 = w0 * a / n;
        ((b + a0 * self.cfg.friction) / (a + a0)).max(0.0)
    }

    /// The sliding state of every EC's contact point at `sample`, from the poses of
    /// the last `friction_window` seconds (and, where `ahead` holds the samples after
    /// it, of as many seconds after it: a central difference, see
    /// [`Nmskf::update_ahead`]): the displacement of the object's material
    /// point at the contact, projected on the contact plane, over the shortest lag at
    /// which it exceeds three standard deviations of the pose noise
    /// (`2 (σ_t² + σ_θ² |c|²)` per axis, `sliding_pose_noise`), and not contradicted by the latest step (a
    /// reversal). The contact point's own uncertainty `σ_c` (under the rotation over
    /// the lag it turns the direction) sets the direction error, and is the arm error
    /// of the friction moment.
    fn slides_into(&self, sample: &Sample, ahead: &[Sample], mu_f: f64, out: &mut Vec<Slide>) {
        out.clear();
        let sp = self
            .cfg
            .sliding_pose_noise
            .as_ref()
            .unwrap_or(&self.cfg.noise.pose);
        let st2 = (sp[(0, 0)] + sp[(1, 1)] + sp[(2, 2)]) / 3.0;
        let sr2 = (sp[(3, 3)] + sp[(4, 4)] + sp[(5, 5)]) / 3.0;
        let ahead = &ahead[..ahead.len().min(FRICTION_AHEAD)];
        // A central pair looks `friction_window` back and as far ahead.
        let span = self.cfg.friction_window * if ahead.is_empty() { 1.0 } else { 2.0 };
        for b in &self.blocks {
            let mut sl = Slide::default();
            if self.cfg.friction > 0.0 && self.cfg.friction_window > 0.0 {
                let model = b.kind.model();
                let g = model.wrench_base(&b.lin, &sample.pose);
                let u = Vector3::new(g[0], g[1], g[2]);
                if u.norm() > 1e-12 {
                    let nw = sample.pose.r * u.normalize();
                    let cw = model.contact_point_world(&b.lin, &sample.pose);
                    let cg = sample.pose.inverse_transform(&cw);
                    // Uncertainty of the contact point itself: it moves the material
                    // point by `(R − R_h) δc` over the window. (The mean variance of the
                    // nine `n ⊗ p` lift elements, used before, counts the normal's
                    // prior uncertainty times |p| even once the face is tied: 0.17 m²
                    // for a vertex known to a few mm.)
                    let nl = model.n_lift().min(9);
                    let nh = Vector3::new(b.lin[3], b.lin[4], b.lin[5]);
                    let var_c = if b.kind == EcKind::VertexFace && nh.norm() > 1e-12 {
                        // v-f: the vertex is `p = Nᵀ n̂` (`N = n pᵀ` at offsets
                        // `3 i + a`), linear in the lift.
                        let nh = nh.normalize();
                        let mut v = 0.0;
                        for a in 0..3 {
                            for i in 0..3 {
                                for i2 in 0..3 {
                                    v += nh[i]
                                        * nh[i2]
                                        * self.p[(b.offset + 3 * i + a, b.offset + 3 * i2 + a)];
                                }
                            }
                        }
                        // The contact point is taken at the linearisation point: its
                        // distance from the current estimate is part of its error (a
                        // vertex still converging after the first contact moves by
                        // centimetres between re-linearisations, and the sliding
                        // direction of a contact the object pivots about was then
                        // known with confidence and wrong).
                        let o = b.offset;
                        let pm: Vector3<f64> = Vector3::from_fn(|a, _| {
                            (0..3).map(|i| nh[i] * self.mu[o + 3 * i + a]).sum::<f64>()
                        });
                        (v + (pm - cg).norm_squared()) / 3.0
                    } else {
                        (0..nl)
                            .map(|j| self.p[(b.offset + j, b.offset + j)])
                            .sum::<f64>()
                            / 3.0
                    };
                    let sd0 = (2.0 * (st2 + sr2 * cg.norm_squared())).sqrt();
                    // The pairs of poses the displacement is taken between, shortest
                    // lag first: centred on this sample (the L-th pose before it and
                    // the L-th after it) while the demonstration goes on, else this
                    // pose and the L-th before it.
                    let pairs = self
                        .history
                        .iter()
                        .rev()
                        .enumerate()
                        .map_while(|(l, (th, ph))| {
                            if ahead.is_empty() {
                                Some((sample.t - th, &sample.pose, ph))
                            } else {
                                ahead.get(l).map(|a| (a.t - th, &a.pose, ph))
                            }
                        });
                    // The latest step: a direction that it contradicts is a reversal.
                    let mut latest: Option<Vector3<f64>> = None;
                    for (dt, pa, ph) in pairs {
                        if dt.is_nan() || dt <= 0.0 {
                            continue;
                        }
                        if dt > span {
                            break;
                        }
                        // The direction is known once the step exceeds the pose noise;
                        // the contact point's own uncertainty turns it (under rotation).
                        let dr = (pa.r - ph.r).norm_squared();
                        let sd = (sd0 * sd0 + dr * var_c).sqrt();
                        let d = pa.transform(&cg) - ph.transform(&cg);
                        let dtan = d - nw * nw.dot(&d);
                        let len = dtan.norm();
                        let back = latest.get_or_insert(dtan).dot(&dtan) < 0.0;
                        if back {
                            break;
                        }
                        if len >= 3.0 * sd0 && len.is_finite() {
                            let s_g = sample.pose.r.transpose() * (dtan / len);
                            let m = cg.cross(&s_g);
                            let rel = sd / len;
                            let kappa = (-0.5 * rel * rel).exp();
                            sl.unit = Vector6::new(s_g[0], s_g[1], s_g[2], m[0], m[1], m[2]);
                            sl.col = sl.unit * (-mu_f * kappa);
                            sl.dir = Some((s_g, kappa));
                            sl.arm = var_c.sqrt();
                            break;
                        }
                    }
                }
            }
            out.push(sl);
        }
    }

    /// The measurement update proper; `None` when there is no equation.
    ///
    /// `mu_f` is the friction coefficient of this sample's friction columns.
    fn step(&mut self, sample: &Sample, mu_f: f64) -> Result<Option<Tested>, FilterError> {
        let Nmskf {
            cfg,
            whiten,
            blocks,
            mu,
            p,
            pose_info,
            pose_eta,
            pose_noise_info,
            scratch: sc,
            window,
            ..
        } = self;
        let k = blocks.len();
        let n = mu.len();
        let ww = *whiten * sample.wrench;
        // Finite P_φ: all six wrench rows, φ marginalised with its prior N(0, σ_φ²).
        let marginal = k > 0 && cfg.phi_std.is_finite() && cfg.phi_std > 0.0;
        let ridge = if marginal {
            1.0 / (cfg.phi_std * cfg.phi_std)
        } else {
            0.0
        };
        let mut null = Matrix6::zeros();
        let mut phi = std::mem::take(&mut sc.phi);
        let mut phi_std = std::mem::take(&mut sc.phi_std);
        let mut keys = std::mem::take(&mut sc.keys);
        keys.clear();
        keys.extend(
            blocks
                .iter()
                .zip(&sc.slides)
                .map(|(b, sl)| (b.kind, b.offset, sl.col)),
        );
        // The wrench equations are linearised at the lift `g(x̂)` of the minimal
        // linearisation point, on the manifold of lifts: there `Ĝ` is a physical wrench
        // base and `φ̂` a physical decomposition. (At the lifted mean `µ′` itself, off
        // that manifold wherever the data leave directions unobserved — the in-face
        // position of a vertex, the tilt of a wall about its edge on the floor — the
        // split of the load between the contacts is arbitrary, and the equations
        // linearised there feed the state with wrong information: with the true model,
        // SNIS fired on 25 % of the f-f + v-f samples.)
        let mut mlin_v = std::mem::take(&mut sc.mlin);
        if mlin_v.len() != n {
            mlin_v = DVector::zeros(n);
        }
        let mlin = mlin_v.as_mut_slice();
        for b in blocks.iter() {
            let model = b.kind.model();
            let nl = model.n_lift();
            model.lift(&b.lin, &mut mlin[b.offset..b.offset + nl]);
        }
        let mlin = &mlin_v;
        // Bilateral least squares (no sign constraint): the linearisation point of the
        // wrench equations.
        let mut factors = None;
        let rank = decompose_ls(
            whiten,
            &keys,
            mlin,
            sample,
            &ww,
            cfg.rank_tol,
            ridge,
            &mut phi,
            &mut phi_std,
            &mut null,
            &mut factors,
        );
        let rank = match rank {
            Some(r) => r,
            None => {
                sc.phi = phi;
                sc.mlin = mlin_v;
                sc.phi_std = phi_std;
                sc.keys = keys;
                return Err(FilterError::NonFinite {
                    what: "wrench base decomposition",
                });
            }
        };
        // Tested equations (the n_h reported): k pose rows and the 6 − r wrench rows
        // outside the span of the base.
        let n_h = k + 6 - rank;
        let n_w = if marginal {
            null = Matrix6::identity();
            6
        } else {
            6 - rank
        };
        // Online friction coefficient: with `N ⊥ W Ĝ` (friction at μ̂ included), the
        // tested rows see `Nᵀ W w ≈ (μ̂ − μ) Nᵀ W Σ φ̂_i f_i`.
        let mut mu_sample = None;
        if cfg.estimate_friction && !marginal && n_w > 0 {
            let mut fw = Vector6::zeros();
            for (i, sl) in sc.slides.iter().enumerate() {
                let kappa = sl.dir.map_or(0.0, |d| d.1);
                fw += sl.unit * (kappa * phi.get(i).copied().unwrap_or(0.0).max(0.0));
            }
            let fw = *whiten * fw;
            let (mut vv, mut yv) = (0.0, 0.0);
            for r in 0..n_w {
                let c = null.column(r);
                let v = c.dot(&fw);
                vv += v * v;
                yv += c.dot(&ww) * v;
            }
            mu_sample = (vv > 1.0 && vv.is_finite() && yv.is_finite()).then_some((vv, yv));
        }
        // Active sign constraints (eqs. 5–7): an identifiable wrench coordinate that
        // came out negative. Each adds the pseudo-measurement φ_i(x′) = 0, with φ_i(x′)
        // the least-squares coordinate as a function of the geometry,
        // φ = (W Ĝ)⁺ W w, so dφ_i = −(W Ĝ)⁺_i W Σ_j φ̂_j dG_j: the contact points move
        // until the centre of pressure lies between them. These rows update the state
        // but are not part of the consistency test (an active inequality is not an
        // equation with Gaussian noise), so they come last.
        let mut urows = std::mem::take(&mut sc.urows);
        urows.clear();
        for r in 0..n_w {
            urows.push(null.column(r).into_owned());
        }
        let mut neg = std::mem::take(&mut sc.neg);
        neg.clear();
        if !marginal && cfg.sign_rows {
            neg.extend((0..k).filter(|&i| phi[i] < 0.0 && phi_std[i] < 1e5));
        }
        if !neg.is_empty() {
            // `(W Ĝ)⁺` from the SVD of the decomposition above where it made one (the
            // same matrix, the base at `g(x̂)`), else from its own.
            if let Some(f) = &factors {
                for &i in neg.iter() {
                    urows.push(f.pinv_row(i, 1e-12));
                }
            } else {
                let mut gw = DMatrix::zeros(6, k);
                for (i, key) in keys.iter().enumerate() {
                    gw.set_column(i, &(*whiten * base_column(key, mlin, sample)));
                }
                match gw.pseudo_inverse(1e-12) {
                    Ok(pinv) => {
                        for &i in neg.iter() {
                            urows.push(pinv.row(i).transpose().fixed_rows::<6>(0).into_owned());
                        }
                    }
                    Err(_) => neg.clear(),
                }
            }
        }
        let n_s = neg.len();
        let nd = n_w + n_s;
        let adf = cfg.sign_update == SignUpdate::MomentMatching;
        let m = k + nd;
        if m == 0 {
            sc.phi = phi;
            sc.mlin = mlin_v;
            sc.phi_std = phi_std;
            sc.keys = keys;
            sc.urows = urows;
            sc.neg = neg;
            return Ok(None);
        }
        sc.h.clear();
        sc.h.resize(m * n, 0.0);
        sc.span.clear();
        sc.e0.clear();
        sc.e0.resize(m, 0.0);
        sc.a.clear();
        sc.a.resize(m * 6, 0.0);
        sc.s.clear();
        sc.s.resize(m * m, 0.0);
        // The pose at which the rows are built: the measured one, or its projection
        // onto the contact manifold (`project_pose`).
        let projected = if cfg.project_pose && k > 0 {
            project_pose(blocks, &sample.pose, &cfg.noise.pose)
        } else {
            None
        };
        let row_pose = projected.as_ref().map_or(&sample.pose, |(z, _)| z);
        // Pose rows (eq. 2), exactly linear in the block's lift; the innovation is the
        // equation at the measured pose.
        for (i, b) in blocks.iter().enumerate() {
            let model = b.kind.model();
            let nl = model.n_lift();
            let row = &mut sc.h[i * n + b.offset..i * n + b.offset + nl];
            let c = model.pose_row(&sample.pose, row);
            let xl = &mu.as_slice()[b.offset..b.offset + nl];
            let mut val = c;
            for j in 0..nl {
                val += row[j] * xl[j];
            }
            sc.e0[i] = val;
            if projected.is_some() {
                model.pose_row(row_pose, row);
            } else if !window.is_empty() {
                // The mean of the rows over the window (`pose_row_window`).
                let mut tmp = [0.0; MAX_LIFT];
                let tmp = &mut tmp[..nl];
                for q in window.iter() {
                    model.pose_row(q, tmp);
                    for (r, t) in row.iter_mut().zip(tmp.iter()) {
                        *r += t;
                    }
                }
                let c = 1.0 / (window.len() + 1) as f64;
                for r in row.iter_mut() {
                    *r *= c;
                }
            }
            sc.span.push((b.offset, b.offset + nl));
            let dz = model.pose_jac_z(&b.lin, &sample.pose);
            sc.a[i * 6..i * 6 + 6].copy_from_slice(dz.as_slice());
        }
        // Dense rows `uᵀ W (w − Σ φ̂_i G_i(x′_i))`: u a column of N (wrench equation,
        // value uᵀ W w since Nᵀ W Ĝ = 0) or a row of (W Ĝ)⁺ (sign constraint, value φ̂_i).
        if nd > 0 {
            // (uᵀ W)ᵀ of every dense row, once per sample.
            let mut uws = std::mem::take(&mut sc.uws);
            uws.clear();
            uws.extend(urows.iter().map(|u| whiten.transpose() * u));
            let mut dgz = Matrix6::zeros();
            for (i, b) in blocks.iter().enumerate() {
                let model = b.kind.model();
                let nl = model.n_lift();
                sc.jac.clear();
                sc.jac.resize(6 * nl, 0.0);
                let xl = &mlin.as_slice()[b.offset..b.offset + nl];
                model.wrench_base_from_lift_jac(xl, &sample.pose, &mut sc.jac);
                let ph = phi[i];
                // A sign row moves where the forces act (the moment arms, `N = n pᵀ`),
                // not their directions: the faces are the pose equations' business.
                let arms = match b.kind {
                    EcKind::VertexFace | EcKind::FaceVertex => 9,
                    EcKind::EdgeEdge => nl,
                };
                // The friction column's moment arm moves with the vertex: for v-f,
                // `p = Nᵀ n̂` (n̂ the unit normal at x̂), so `−μ (p × s)` is linear in `N`
                // and its derivative belongs in `H` (else the arm only follows the
                // linearisation point, a feedback loop along unobserved directions).
                let fr = match (b.kind, sc.slides.get(i).and_then(|sl| sl.dir)) {
                    (EcKind::VertexFace, Some((sdir, kappa))) => {
                        let nh = Vector3::new(b.lin[3], b.lin[4], b.lin[5]);
                        (nh.norm() > 1e-12).then(|| (nh.normalize(), sdir * kappa))
                    }
                    _ => None,
                };
                for (r, uw) in uws.iter().enumerate() {
                    if r >= n_w && adf && neg[r - n_w] == i {
                        continue;
                    }
                    let base = (k + r) * n + b.offset;
                    let cols = if r < n_w { nl } else { arms };
                    for j in 0..cols {
                        let mut acc = 0.0;
                        for q in 0..6 {
                            acc += uw[q] * sc.jac[q * nl + j];
                        }
                        sc.h[base + j] = acc * (-ph);
                    }
                    if let Some((nh, sdir)) = fr {
                        let um = Vector3::new(uw[3], uw[4], uw[5]);
                        let sx = sdir.cross(&um);
                        for ii in 0..3 {
                            for aa in 0..3 {
                                sc.h[base + 3 * ii + aa] += ph * mu_f * nh[ii] * sx[aa];
                            }
                        }
                    }
                }
                dgz += model.wrench_base_jac_z(&b.lin, &sample.pose) * ph;
            }
            for (r, (u, uw)) in urows.iter().zip(&uws).enumerate() {
                let dzp = -(dgz.transpose() * uw);
                // uᵀ W w: for a sign row this is φ̂_i itself.
                // Linearised at g(x̂), evaluated at µ′: e(µ′) = e(g(x̂)) + H (µ′ − g(x̂)).
                let row = &sc.h[(k + r) * n..(k + r + 1) * n];
                sc.e0[k + r] = u.dot(&ww)
                    + row
                        .iter()
                        .zip(mu.iter().zip(mlin.iter()))
                        .map(|(h, (a, b))| h * (a - b))
                        .sum::<f64>();
                sc.span.push((0, n));
                for q in 0..6 {
                    sc.a[(k + r) * 6 + q] = dzp[q];
                }
                // Whitened wrench noise: uᵀ W Σ_w Wᵀ u′ = uᵀ u′.
                for (r2, u2) in urows.iter().enumerate() {
                    sc.s[(k + r) + (k + r2) * m] += u.dot(u2);
                }
            }
            // The marginalised wrench coordinates: σ_φ² (W Ĝ)(W Ĝ)ᵀ.
            if marginal {
                let var = cfg.phi_std * cfg.phi_std;
                for key in keys.iter() {
                    let g = *whiten * base_column(key, mu, sample);
                    for r2 in 0..6 {
                        for r1 in 0..6 {
                            sc.s[(k + r1) + (k + r2) * m] += var * g[r1] * g[r2];
                        }
                    }
                }
            }
            // Second-order term of the linearisation in φ: the equation uses φ̂, and
            // the error (φ_i − φ̂_i) multiplies the geometry error of the block,
            // uᵀW M_i δx′_i; its variance var(φ_i) · uᵀW M_i P_i M_iᵀ Wᵀu is added to
            // the equation noise. It matters where P_i is large: early after a gain and
            // along directions the data do not observe (a vertex inside a face).
            if cfg.second_order {
                for (i, b) in blocks.iter().enumerate() {
                    let model = b.kind.model();
                    let nl = model.n_lift();
                    sc.jac.clear();
                    sc.jac.resize(6 * nl, 0.0);
                    let xl = &mu.as_slice()[b.offset..b.offset + nl];
                    model.wrench_base_from_lift_jac(xl, &sample.pose, &mut sc.jac);
                    let sd = phi_std.get(i).copied().unwrap_or(0.0).min(1e3);
                    let var = sd * sd;
                    if var <= 0.0 {
                        continue;
                    }
                    // X = uᵀW M_i (nd × nl).
                    let mut x = DMatrix::zeros(nd, nl);
                    for (r, uw) in uws.iter().enumerate() {
                        for j in 0..nl {
                            let mut acc = 0.0;
                            for q in 0..6 {
                                acc += uw[q] * sc.jac[q * nl + j];
                            }
                            x[(r, j)] = acc;
                        }
                    }
                    let pb = p.view((b.offset, b.offset), (nl, nl));
                    let xp = &x * pb;
                    let xpx = &xp * x.transpose();
                    for r2 in 0..nd {
                        for r1 in 0..nd {
                            sc.s[(k + r1) + (k + r2) * m] += var * xpx[(r1, r2)];
                        }
                    }
                }
            }
            // Friction (V-A: ≈ 5 N at 28 N): at a contact whose sliding direction is not
            // known, a tangential force in a direction the model does not know, of
            // magnitude up to `μ φ_i` (`FrictionAtRest`: uniform in that disk, a variance
            // `μ² φ_i² / 4` per tangent axis; on its circle, `/ 2`); along a known sliding
            // direction, see below. Contacts on one face slide together (the
            // object moves as a rigid body, mostly translating along the face), so their
            // friction forces are taken fully correlated: one random tangential force per
            // face direction, distributed over its contacts in proportion to their
            // loads. Contacts on different faces are independent.
            if cfg.friction > 0.0 {
                let f_total = sample.wrench.fixed_rows::<3>(0).norm();
                let mut groups = std::mem::take(&mut sc.friction);
                groups.clear();
                sc.units.clear();
                sc.units.extend(blocks.iter().map(|b| {
                    let g = b.kind.model().wrench_base(&b.lin, &sample.pose);
                    let u = nalgebra::Vector3::new(g[0], g[1], g[2]);
                    if u.norm() < 1e-12 {
                        nalgebra::Vector3::zeros()
                    } else {
                        u.normalize()
                    }
                }));
                // The loads: a contact pulling (φ̂ < 0) carries none; with
                // `friction_load_cap`, a face's contacts together carry at most the
                // measured force along its normal.
                sc.loads.clear();
                sc.loads.extend(phi.iter().take(k).map(|v| v.max(0.0)));
                if cfg.friction_load_cap {
                    let f = sample.wrench.fixed_rows::<3>(0);
                    for i in 0..k {
                        let u = sc.units[i];
                        if u == nalgebra::Vector3::zeros() {
                            continue;
                        }
                        let total: f64 = (0..k)
                            .filter(|&j| sc.units[j].dot(&u) > SAME_FACE_COS)
                            .map(|j| phi[j].max(0.0))
                            .sum();
                        let cap = f.dot(&u).max(0.0);
                        if total > cap {
                            sc.loads[i] *= cap / total;
                        }
                    }
                }
                for (i, b) in blocks.iter().enumerate() {
                    let model = b.kind.model();
                    let u = sc.units[i];
                    if u == nalgebra::Vector3::zeros() {
                        continue;
                    }
                    // One contact's friction cannot exceed μ times the measured force.
                    let sig =
                        cfg.friction * sc.loads[i].min(f_total) * std::f64::consts::FRAC_1_SQRT_2;
                    if sig <= 0.0 {
                        continue;
                    }
                    let c = sample
                        .pose
                        .inverse_transform(&model.contact_point_world(&b.lin, &sample.pose));
                    let gi = match groups
                        .iter()
                        .position(|(n, _, _)| n.dot(&u) > SAME_FACE_COS)
                    {
                        Some(gi) => gi,
                        None => {
                            let a = if u[0].abs() < 0.9 {
                                nalgebra::Vector3::x()
                            } else {
                                nalgebra::Vector3::y()
                            };
                            let t1 = u.cross(&a).normalize();
                            let t2 = u.cross(&t1);
                            groups.push((u, [t1, t2], [Vector6::zeros(); 2]));
                            groups.len() - 1
                        }
                    };
                    let (_, ts, cols) = &mut groups[gi];
                    // A known sliding direction: the magnitude along it and the
                    // direction error across it; else both tangent axes alike.
                    let sl = sc.slides.get(i).copied().unwrap_or_default();
                    let (axes, sigs) = match sl.dir {
                        Some((sdir, kappa)) => {
                            // Magnitude `μ φ m` (mean 1, std `friction_magnitude_std`) at
                            // an angle error of std σ (wrapped normal, `E cos = κ`,
                            // `E cos² = (1 + κ⁴)/2`) about the mean `μ φ κ ŝ`: from the
                            // known direction (σ → 0) to the unknown one (σ → ∞).
                            let full = sig * std::f64::consts::SQRT_2;
                            let m2 = 1.0 + cfg.friction_magnitude_std.powi(2);
                            let k4 = kappa.powi(4);
                            let along = (m2 * 0.5 * (1.0 + k4) - kappa * kappa).max(0.0);
                            let across = m2 * 0.5 * (1.0 - k4);
                            (
                                [sdir, u.cross(&sdir)],
                                [full * along.sqrt(), full * across.sqrt()],
                            )
                        }
                        None => {
                            // The circle: `μ φ̂ / √2` per axis; the disk: `μ φ̂ / 2`.
                            let sd = match cfg.friction_at_rest {
                                FrictionAtRest::Circle => sig,
                                FrictionAtRest::Disk => sig * std::f64::consts::FRAC_1_SQRT_2,
                            };
                            (*ts, [sd, sd])
                        }
                    };
                    for ((t, col), sg) in axes.iter().zip(cols.iter_mut()).zip(sigs) {
                        let mm = c.cross(t);
                        *col += Vector6::new(t[0], t[1], t[2], mm[0], mm[1], mm[2]) * sg;
                    }
                    // The arm of a known friction force: `δc × f` for an error `δc` of
                    // the contact point in its plane (independent per contact).
                    if sl.dir.is_some() {
                        let f = axes[0] * (sig * std::f64::consts::SQRT_2);
                        let cols = axes.map(|e| {
                            let mm = e.cross(&f) * sl.arm;
                            Vector6::new(0.0, 0.0, 0.0, mm[0], mm[1], mm[2])
                        });
                        groups.push((nalgebra::Vector3::zeros(), axes, cols));
                    }
                }
                for (_, _, cols) in groups.iter() {
                    for col in cols {
                        let col = *whiten * col;
                        for (r2, u2) in urows.iter().enumerate() {
                            let d2 = u2.dot(&col);
                            for (r1, u1) in urows.iter().enumerate() {
                                sc.s[(k + r1) + (k + r2) * m] += u1.dot(&col) * d2;
                            }
                        }
                    }
                }
                sc.friction = groups;
            }
            sc.uws = uws;
        }
        // Pose noise: A Σ_pose Aᵀ.
        let sp = &cfg.noise.pose;
        for r2 in 0..m {
            let a2 = &sc.a[r2 * 6..r2 * 6 + 6];
            let mut b2 = [0.0; 6];
            for (q, bq) in b2.iter_mut().enumerate() {
                *bq = (0..6).map(|l| sp[(q, l)] * a2[l]).sum();
            }
            for r1 in 0..m {
                let a1 = &sc.a[r1 * 6..r1 * 6 + 6];
                sc.s[r1 + r2 * m] += (0..6).map(|q| a1[q] * b2[q]).sum::<f64>();
            }
        }
        // With more pose equations than the 6 pose-noise dimensions (s > 6 ECs) some
        // combinations are noise-free; a relative loading of 1e-4 on the variances
        // (1 % of each standard deviation) keeps D R Dᵀ invertible.
        for i in 0..m {
            sc.s[i + i * m] *= 1.0 + 1e-4;
        }
        // The pose equations' own information: rows `H_i` with `H_i x′ = −c_i` and the
        // noise `A Σ_pose Aᵀ` (correlated between the ECs through the one pose).
        if k > 0 && cfg.track_pose_information {
            // Their noise `A Σ_pose Aᵀ` (loaded as in S) is the leading k × k block of S
            // so far: the wrench and friction terms enter the dense rows only.
            if spd_inverse_into(&sc.s, m, k, &mut sc.chol_k, &mut sc.ri) {
                let ri = &sc.ri;
                // y_b = −c_b = row_b · µ_b − e0_b.
                let y = &mut sc.y;
                y.clear();
                y.resize(k, 0.0);
                for (bi, bb) in blocks.iter().enumerate() {
                    let nl = bb.kind.model().n_lift();
                    let row = &sc.h[bi * n + bb.offset..bi * n + bb.offset + nl];
                    let xl = &mu.as_slice()[bb.offset..bb.offset + nl];
                    y[bi] = row.iter().zip(xl).map(|(r, x)| r * x).sum::<f64>() - sc.e0[bi];
                }
                // Block (a, b) += R⁻¹_ab r_a r_bᵀ for a ≤ b only (the lower blocks are
                // their transposes, filled in by `pose_information`): for each column
                // of block b, one pass down the rows of all the blocks a ≤ b at once,
                // `+= u r_b,col` with `u` the stacked `R⁻¹_ab r_a`.
                // All blocks of one kind: the one row `r`, `M = r rᵀ` with every pair's
                // weight into the compact form.
                let mut pm = match pose_info {
                    PoseAcc::Dense(m) => Some(m.as_mut_slice()),
                    PoseAcc::SameKind { nl, acc, .. } => {
                        let r = &sc.h[..*nl];
                        let wu = &mut sc.pose_noise.wu;
                        PoseAcc::pair_weights(ri, wu);
                        PoseAcc::add_same_kind(acc, *nl, wu, |i, j| r[i] * r[j]);
                        None
                    }
                };
                let u = &mut sc.stacked;
                for (bi, bb) in blocks.iter().enumerate() {
                    let Some(pm) = pm.as_deref_mut() else {
                        break;
                    };
                    let nlb = bb.kind.model().n_lift();
                    let rb = &sc.h[bi * n + bb.offset..bi * n + bb.offset + nlb];
                    let upper = &blocks[..=bi];
                    let len = upper
                        .iter()
                        .map(|ba| ba.offset + ba.kind.model().n_lift())
                        .max()
                        .unwrap_or(0);
                    u.clear();
                    u.resize(len, 0.0);
                    for (ai, ba) in upper.iter().enumerate() {
                        let nla = ba.kind.model().n_lift();
                        let ra = &sc.h[ai * n + ba.offset..ai * n + ba.offset + nla];
                        let w = 0.5 * (ri[(ai, bi)] + ri[(bi, ai)]);
                        for (d, va) in u[ba.offset..ba.offset + nla].iter_mut().zip(ra) {
                            *d = w * va;
                        }
                    }
                    for (ib, vb) in rb.iter().enumerate() {
                        let c0 = (bb.offset + ib) * n;
                        for (e, d) in pm[c0..c0 + len].iter_mut().zip(u.iter()) {
                            *e += d * vb;
                        }
                    }
                }
                for (ai, ba) in blocks.iter().enumerate() {
                    let nla = ba.kind.model().n_lift();
                    let ra = &sc.h[ai * n + ba.offset..ai * n + ba.offset + nla];
                    let mut wy = 0.0;
                    for (bi, yb) in y.iter().enumerate() {
                        wy += 0.5 * (ri[(ai, bi)] + ri[(bi, ai)]) * yb;
                    }
                    for (ia, va) in ra.iter().enumerate() {
                        pose_eta[ba.offset + ia] += va * wy;
                    }
                }
                accumulate_pose_noise_information(
                    pose_noise_info,
                    blocks,
                    &sample.pose,
                    &cfg.noise.pose,
                    ri,
                    &mut sc.pose_noise,
                );
            }
        }
        // P Hᵀ: a pose row touches its block only; the dense wrench rows share each
        // column of P (one pass over P for three of them). Every entry is written, so
        // the buffer is not cleared first.
        sc.ph.resize(n * m, 0.0);
        {
            let pm = p.as_slice();
            let h = &sc.h[..];
            let (pose_cols, mut wcols) = sc.ph.split_at_mut(k * n);
            for r in 0..k {
                let col = &mut pose_cols[r * n..(r + 1) * n];
                p_times_rows::<1>(pm, n, [&h[r * n..(r + 1) * n]], sc.span[r], [col]);
            }
            let mut r = k;
            while r < m {
                let rows = |q: usize| &h[(r + q) * n..(r + q + 1) * n];
                match m - r {
                    1 => {
                        p_times_rows::<1>(pm, n, [rows(0)], (0, n), [&mut wcols[..n]]);
                    }
                    2 => {
                        let (c0, c1) = wcols[..2 * n].split_at_mut(n);
                        p_times_rows::<2>(pm, n, [rows(0), rows(1)], (0, n), [c0, c1]);
                    }
                    _ => {
                        let (c0, rest) = wcols[..3 * n].split_at_mut(n);
                        let (c1, c2) = rest.split_at_mut(n);
                        p_times_rows::<3>(pm, n, [rows(0), rows(1), rows(2)], (0, n), [c0, c1, c2]);
                    }
                }
                let done = (m - r).min(3);
                wcols = &mut std::mem::take(&mut wcols)[done * n..];
                r += done;
            }
        }
        // The sign rows' own noise (the diagonal of R_eff), for their moment matching.
        sc.rdiag.clear();
        if adf {
            sc.rdiag.extend((0..m).map(|i| sc.s[i + i * m]));
        }
        // S = H P Hᵀ + R_eff (symmetrised). Four columns of S at a time, each entry
        // summed in the same order as alone: the four sums run side by side instead of
        // waiting on one another.
        {
            let (h, ph, s) = (&sc.h, &sc.ph, &mut sc.s);
            let mut r2 = 0;
            while r2 + 4 <= m {
                for r1 in 0..m {
                    let (a0, a1) = sc.span[r1];
                    let hr = &h[r1 * n + a0..r1 * n + a1];
                    let col = |q: usize| &ph[(r2 + q) * n + a0..(r2 + q) * n + a1];
                    let (p0, p1, p2, p3) = (col(0), col(1), col(2), col(3));
                    let (mut c0, mut c1, mut c2, mut c3) = (0.0, 0.0, 0.0, 0.0);
                    for (j, x) in hr.iter().enumerate() {
                        c0 += x * p0[j];
                        c1 += x * p1[j];
                        c2 += x * p2[j];
                        c3 += x * p3[j];
                    }
                    s[r1 + r2 * m] += c0;
                    s[r1 + (r2 + 1) * m] += c1;
                    s[r1 + (r2 + 2) * m] += c2;
                    s[r1 + (r2 + 3) * m] += c3;
                }
                r2 += 4;
            }
            for r2 in r2..m {
                for r1 in 0..m {
                    let (a0, a1) = sc.span[r1];
                    let hr = &h[r1 * n + a0..r1 * n + a1];
                    let p0 = &ph[r2 * n + a0..r2 * n + a1];
                    let mut acc = 0.0;
                    for (x, y) in hr.iter().zip(p0) {
                        acc += x * y;
                    }
                    s[r1 + r2 * m] += acc;
                }
            }
        }
        for r2 in 0..m {
            for r1 in 0..r2 {
                let v = 0.5 * (sc.s[r1 + r2 * m] + sc.s[r2 + r1 * m]);
                sc.s[r1 + r2 * m] = v;
                sc.s[r2 + r1 * m] = v;
            }
        }
        let pose_z: Vec<f64> = (0..k)
            .map(|i| -sc.e0[i] / sc.s[i + i * m].max(f64::MIN_POSITIVE).sqrt())
            .collect();
        if !cholesky_in_place(&mut sc.s, m) {
            return Err(FilterError::NotPositiveDefinite {
                what: "innovation covariance H P Hᵀ + D R Dᵀ",
                dim: m,
            });
        }
        // The tested rows come first: their NIS and likelihood are those of the leading
        // block of the Cholesky factor.
        let tested = if marginal { m } else { k + n_w };
        let log_det_s: f64 = 2.0 * (0..tested).map(|i| sc.s[i + i * m].ln()).sum::<f64>();
        // y = L⁻¹ ν with ν = −e(µ).
        sc.tmp.clear();
        sc.tmp.extend(sc.e0.iter().map(|v| -v));
        for r in 0..m {
            let mut v = sc.tmp[r];
            for q in 0..r {
                v -= sc.s[r + q * m] * sc.tmp[q];
            }
            sc.tmp[r] = v / sc.s[r + r * m];
        }
        let nis: f64 = sc.tmp[..tested].iter().map(|v| v * v).sum();
        let nis_pose = sc.tmp[..k].iter().map(|v| v * v).sum();
        // V = P Hᵀ L⁻ᵀ, in place, column by column, for the tested rows (the sign
        // rows' columns stay P Hᵀ, for their moment matching below).
        let mt = if adf { tested } else { m };
        for r in 0..mt {
            let (done, rest) = sc.ph.split_at_mut(r * n);
            let col = &mut rest[..n];
            for q in 0..r {
                let l = sc.s[r + q * m];
                if l != 0.0 {
                    let vq = &done[q * n..(q + 1) * n];
                    for (ci, vi) in col.iter_mut().zip(vq) {
                        *ci -= l * vi;
                    }
                }
            }
            let inv = 1.0 / sc.s[r + r * m];
            col.iter_mut().for_each(|c| *c *= inv);
        }
        // µ ← µ + V y; P ← P − V Vᵀ (upper triangle, then mirrored).
        {
            let mus = mu.as_mut_slice();
            for r in 0..mt {
                let y = sc.tmp[r];
                let v = &sc.ph[r * n..(r + 1) * n];
                for (mi, vi) in mus.iter_mut().zip(v) {
                    *mi += y * vi;
                }
            }
            let pm = p.as_mut_slice();
            let v = &sc.ph[..];
            let col = |q: usize| &v[q * n..(q + 1) * n];
            let mut r = 0;
            while r + 4 <= mt {
                downdate_upper::<4>(pm, n, [col(r), col(r + 1), col(r + 2), col(r + 3)]);
                r += 4;
            }
            match mt - r {
                3 => downdate_upper::<3>(pm, n, [col(r), col(r + 1), col(r + 2)]),
                2 => downdate_upper::<2>(pm, n, [col(r), col(r + 1)]),
                1 => downdate_upper::<1>(pm, n, [col(r)]),
                _ => {}
            }
            // Active sign constraints (eqs. 5–7), after the tested rows: each is the
            // probit factor P(φ_i ≥ 0 | x′) = Φ(φ_i(x′) / σ_w), processed by moment
            // matching (assumed density filtering), not as the equality φ_i = 0.
            if mt < m {
                sign_moment_match(
                    mus,
                    pm,
                    n,
                    mt,
                    m,
                    &sc.h,
                    &sc.ph,
                    &sc.tmp,
                    &sc.e0,
                    &sc.rdiag,
                    &mut sc.adf,
                );
            }
            // Process model (eqs. 11–14): process noise Q = process_std² I, and every
            // variance kept above floor_std²; mirror the upper triangle.
            let floor = cfg.floor_std * cfg.floor_std;
            let q = cfg.process_std * cfg.process_std;
            let mut finite = true;
            for j in 0..n {
                pm[j + j * n] += q;
                if pm[j + j * n] < floor {
                    pm[j + j * n] = floor;
                }
                finite &= pm[j + j * n].is_finite();
            }
            finite &= mirror_upper(pm, n);
            if !finite || !mus.iter().all(|v| v.is_finite()) {
                return Err(FilterError::NonFinite {
                    what: "NMSKF estimate",
                });
            }
        }
        sc.phi = phi;
        sc.mlin = mlin_v;
        sc.phi_std = phi_std;
        sc.keys = keys;
        sc.urows = urows;
        sc.neg = neg;
        let log_lik = -0.5 * (nis + log_det_s + tested as f64 * (2.0 * std::f64::consts::PI).ln());
        Ok(Some(Tested {
            nis,
            nis_pose,
            pose_z,
            n_h,
            log_lik,
            mu_sample,
        }))
    }

    /// Free-space consistency or the wrench decomposition after an update.
    fn info(&self, sample: &Sample, t: Tested) -> UpdateInfo {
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
                nis_pose: 0.0,
                pose_z: vec![],
                log_likelihood: ll,
                phi: vec![],
                phi_std: vec![],
                residual: [
                    sample.wrench.fixed_rows::<3>(0).norm(),
                    sample.wrench.fixed_rows::<3>(3).norm(),
                ],
            };
        }
        let (phi, phi_std) = self.fit(sample, &ww, &self.scratch.slides);
        let res = sample.wrench - self.reconstruct(sample, &phi, &self.scratch.slides);
        UpdateInfo {
            nis: t.nis,
            n_h: t.n_h,
            nis_pose: t.nis_pose,
            pose_z: t.pose_z,
            log_likelihood: t.log_lik,
            phi,
            phi_std,
            residual: [res.fixed_rows::<3>(0).norm(), res.fixed_rows::<3>(3).norm()],
        }
    }

    /// `φ̂` and its standard deviations at the current estimate.
    fn fit(&self, sample: &Sample, ww: &Vector6<f64>, slides: &[Slide]) -> (Vec<f64>, Vec<f64>) {
        let k = self.blocks.len();
        let (mut phi, mut std) = (Vec::with_capacity(k), Vec::with_capacity(k));
        let mut null = Matrix6::zeros();
        // The keys on the stack up to 16 ECs: this runs for every sample.
        const STACK: usize = 16;
        let key = |i: usize, b: &Block| -> Key {
            let col = slides.get(i).map_or(Vector6::zeros(), |s| s.col);
            (b.kind, b.offset, col)
        };
        let mut stack = [(EcKind::VertexFace, 0usize, Vector6::zeros()); STACK];
        let heap: Vec<Key>;
        let keys: &[Key] = if k <= STACK {
            for (i, (slot, b)) in stack.iter_mut().zip(&self.blocks).enumerate() {
                *slot = key(i, b);
            }
            &stack[..k]
        } else {
            heap = self
                .blocks
                .iter()
                .enumerate()
                .map(|(i, b)| key(i, b))
                .collect();
            &heap
        };
        match decompose(
            &self.whiten,
            keys,
            &self.mu,
            sample,
            ww,
            self.cfg.rank_tol,
            0.0,
            &mut phi,
            &mut std,
            &mut null,
        ) {
            Some(_) => (phi, std),
            None => (vec![0.0; k], vec![f64::MAX; k]),
        }
    }

    /// `Ĝ φ` at the current estimate.
    fn reconstruct(&self, sample: &Sample, phi: &[f64], slides: &[Slide]) -> Vector6<f64> {
        let mut rec = Vector6::zeros();
        for (i, (b, ph)) in self.blocks.iter().zip(phi).enumerate() {
            let m = b.kind.model();
            let xl = &self.mu.as_slice()[b.offset..b.offset + m.n_lift()];
            let fc = slides.get(i).map_or(Vector6::zeros(), |s| s.col);
            rec += (m.wrench_base_from_lift(xl, &sample.pose) + fc) * *ph;
        }
        rec
    }

    /// The vertex of v-f block `i` in the current mean, `p = Nᵀ n̂` (the lift holds
    /// `N = n pᵀ`; `n̂` the unit normal at the block's linearisation point), with its
    /// covariance `Σ_{i,i′} n̂_i n̂_i′ P[N_ia, N_i′b]`; `None` for another kind of block
    /// or a zero normal.
    pub fn vertex_estimate(&self, i: usize) -> Option<(Vector3<f64>, Matrix3<f64>)> {
        let b = self
            .blocks
            .get(i)
            .filter(|b| b.kind == EcKind::VertexFace)?;
        let nh = Vector3::new(b.lin[3], b.lin[4], b.lin[5]);
        if nh.norm() <= 1e-12 {
            return None;
        }
        let (nh, o) = (nh.normalize(), b.offset);
        let v = Vector3::from_fn(|a, _| (0..3).map(|k| nh[k] * self.mu[o + 3 * k + a]).sum());
        let c = Matrix3::from_fn(|a, a2| {
            let mut s = 0.0;
            for k in 0..3 {
                for k2 in 0..3 {
                    s += nh[k] * nh[k2] * self.p[(o + 3 * k + a, o + 3 * k2 + a2)];
                }
            }
            s
        });
        Some((v, c))
    }

    /// The lifted posterior for the IEKF projection (eq. 18).
    pub fn posterior(&self) -> LiftedPosterior {
        let np: usize = self.blocks.iter().map(|b| b.prior_x.len()).sum();
        let mut prior_x = DVector::zeros(np);
        let mut prior_px = DMatrix::zeros(np, np);
        let mut lin = DVector::zeros(np);
        let mut o = 0;
        for b in &self.blocks {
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
            prior_mu: self.prior_mu.clone(),
            prior_p: self.prior_p.clone(),
            prior_x,
            prior_px,
            lin,
            log_evidence: self.log_evidence,
            pose_information: self
                .cfg
                .track_pose_information
                .then(|| (self.pose_information(), self.pose_eta.clone())),
            pose_noise_information: self
                .cfg
                .track_pose_information
                .then(|| self.pose_noise_information()),
            prior_inverses: self.prior_inverses.clone(),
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
        let mut slides = Vec::new();
        self.slides_into(sample, &[], self.friction_coefficient(), &mut slides);
        let (phi, _) = self.fit(sample, &ww, &slides);
        sample.wrench - self.reconstruct(sample, &phi, &slides)
    }
}

/// Wrench coordinates by non-negative least squares (unilateral contacts, eqs. 5–7),
/// with the complement of the span of the *active* bases; see [`decompose_ls`] for
/// the outputs. Active set: drop the most negative coordinate and solve again.
///
/// Without the sign constraint two ECs along an edge (or in a face) can slide
/// together — the span of their bases does not change — and explain any moment with
/// large opposite coordinates; with it a contact point must lie beyond every centre of
/// pressure. A finite `ridge` (a prior on φ) keeps the plain least squares.
#[allow(clippy::too_many_arguments)]
fn decompose(
    whiten: &Matrix6<f64>,
    all: &[Key],
    mu: &DVector<f64>,
    sample: &Sample,
    ww: &Vector6<f64>,
    rank_tol: f64,
    ridge: f64,
    phi: &mut Vec<f64>,
    std: &mut Vec<f64>,
    null: &mut Matrix6<f64>,
) -> Option<usize> {
    let k = all.len();
    let mut factors = None;
    let rank = decompose_ls(
        whiten,
        all,
        mu,
        sample,
        ww,
        rank_tol,
        ridge,
        phi,
        std,
        null,
        &mut factors,
    )?;
    if ridge > 0.0 || phi.iter().all(|v| *v >= 0.0) {
        return Some(rank);
    }
    // The whitened columns once: the active set decomposes subsets of them.
    let cols: Vec<Vector6<f64>> = all
        .iter()
        .map(|b| whiten * base_column(b, mu, sample))
        .collect();
    // Active set (rare: only when a coordinate came out negative).
    let mut active: Vec<usize> = (0..k).collect();
    let (mut sp, mut ss) = (phi.clone(), std.clone());
    let mut r = rank;
    let mut sub = Vec::with_capacity(k);
    while active.len() > 1 {
        let (imin, vmin) =
            sp.iter().enumerate().fold(
                (0, f64::INFINITY),
                |a, (c, &v)| if v < a.1 { (c, v) } else { a },
            );
        if vmin >= 0.0 {
            break;
        }
        active.remove(imin);
        sub.clear();
        sub.extend(active.iter().map(|&i| cols[i]));
        r = decompose_cols(
            &sub,
            ww,
            rank_tol,
            0.0,
            &mut sp,
            &mut ss,
            null,
            &mut factors,
        )?;
    }
    let last_negative = active.len() == 1 && sp.first().is_some_and(|v| *v < 0.0);
    for i in 0..k {
        phi[i] = 0.0;
        std[i] = 1e6;
    }
    for (c, &i) in active.iter().enumerate() {
        phi[i] = if last_negative { 0.0 } else { sp[c].max(0.0) };
        std[i] = ss[c];
    }
    Some(r)
}

/// The wrench base `G` (eq. 9) of every block at the lifted estimate, column by column.
fn base_column(b: &Key, mu: &DVector<f64>, sample: &Sample) -> Vector6<f64> {
    let m = b.0.model();
    let xl = &mu.as_slice()[b.1..b.1 + m.n_lift()];
    m.wrench_base_from_lift(xl, &sample.pose) + b.2
}

/// Least-squares wrench coordinates `φ̂ = (W Ĝ)⁺ W w` (minimum norm), their standard
/// deviations (`1e6` where a coordinate is not identifiable), the rank of the whitened
/// base `W Ĝ` (relative singular-value tolerance `rank_tol`) and, in the first
/// `6 − rank` columns of `null`, an orthonormal basis of the complement of its span.
///
/// Up to 6 ECs: the truncated SVD of `W Ĝ` ([`Svd6::of_base`]), left in `factors`.
/// More ECs: the symmetric eigen-decomposition of `W Ĝ Ĝᵀ Wᵀ` (6 × 6). No heap
/// allocation up to 16 ECs once `phi` and `std` have grown to `k`. `None` if the base
/// is not finite.
#[allow(clippy::too_many_arguments)]
fn decompose_ls(
    whiten: &Matrix6<f64>,
    blocks: &[Key],
    mu: &DVector<f64>,
    sample: &Sample,
    ww: &Vector6<f64>,
    rank_tol: f64,
    ridge: f64,
    phi: &mut Vec<f64>,
    std: &mut Vec<f64>,
    null: &mut Matrix6<f64>,
    factors: &mut Option<Svd6>,
) -> Option<usize> {
    // The columns on the stack up to 16 ECs: this runs several times a sample.
    const STACK: usize = 16;
    let col = |b: &Key| whiten * base_column(b, mu, sample);
    let mut stack = [Vector6::zeros(); STACK];
    let heap: Vec<Vector6<f64>>;
    let cols: &[Vector6<f64>] = if blocks.len() <= STACK {
        for (slot, b) in stack.iter_mut().zip(blocks) {
            *slot = col(b);
        }
        &stack[..blocks.len()]
    } else {
        heap = blocks.iter().map(col).collect();
        &heap
    };
    decompose_cols(cols, ww, rank_tol, ridge, phi, std, null, factors)
}

/// [`decompose_ls`] of the whitened base columns `W Ĝ_i`.
#[allow(clippy::too_many_arguments)]
fn decompose_cols(
    cols: &[Vector6<f64>],
    ww: &Vector6<f64>,
    rank_tol: f64,
    ridge: f64,
    phi: &mut Vec<f64>,
    std: &mut Vec<f64>,
    null: &mut Matrix6<f64>,
    factors: &mut Option<Svd6>,
) -> Option<usize> {
    let k = cols.len();
    phi.clear();
    phi.resize(k, 0.0);
    std.clear();
    std.resize(k, 0.0);
    *null = Matrix6::zeros();
    *factors = None;
    if k == 0 {
        *null = Matrix6::identity();
        return Some(0);
    }
    let mut c = 0;
    if k <= MAX_FIXED {
        let mut gw = Matrix6::zeros();
        for (i, g) in cols.iter().enumerate() {
            gw.set_column(i, g);
        }
        if !gw.iter().all(|v| v.is_finite()) {
            return None;
        }
        let Svd6 { u, sv, vt } = Svd6::of_base(&gw, k, rank_tol);
        let thr = sv.max() * rank_tol;
        for j in 0..6 {
            let s = sv[j];
            if s <= thr {
                null.set_column(c, &u.column(j));
                c += 1;
            }
            if s > thr && s > 0.0 {
                let coef = u.column(j).dot(ww) * s / (s * s + ridge);
                for i in 0..k {
                    let v = vt[(j, i)];
                    phi[i] += v * coef;
                    std[i] += v * v / (s * s);
                }
            } else {
                for i in 0..k {
                    if vt[(j, i)].abs() > 1e-12 {
                        std[i] += 1e12;
                    }
                }
            }
        }
        *factors = Some(Svd6 { u, sv, vt });
    } else {
        let mut ggt = Matrix6::zeros();
        for g in cols {
            ggt += g * g.transpose();
        }
        if !ggt.iter().all(|v| v.is_finite()) {
            return None;
        }
        let eig = SymmetricEigen::new(ggt);
        let tol = eig.eigenvalues.max().max(0.0) * rank_tol * rank_tol;
        // Row-space weight of each coordinate, to flag the unidentifiable ones.
        let mut row_space = vec![0.0; k];
        for j in 0..6 {
            let l = eig.eigenvalues[j];
            let u = eig.eigenvectors.column(j);
            if l <= tol {
                null.set_column(c, &u);
                c += 1;
                continue;
            }
            let coef = u.dot(ww) / (l + ridge);
            for i in 0..k {
                let gu = cols[i].dot(&u); // s v_i
                phi[i] += gu * coef;
                std[i] += gu * gu / (l * l);
                row_space[i] += gu * gu / l;
            }
        }
        for i in 0..k {
            if 1.0 - row_space[i] > 1e-12 {
                std[i] += 1e12;
            }
        }
    }
    for v in std.iter_mut() {
        *v = v.sqrt();
    }
    Some(6 - c)
}

/// A singular value decomposition `A = U diag(sv) Vᵀ` of a 6 × k wrench base (k ≤ 6,
/// padded with zero columns to 6 × 6), truncated at its rank `r`: the first `r`
/// columns of `U` span the range, with the singular values above the rank tolerance;
/// the other `6 − r` are an orthonormal basis of its complement, with singular value 0.
/// Rows `0..r` of `Vᵀ` hold the right singular vectors of the range, the next `k − r`
/// those of the singular values dropped, then zeros.
#[derive(Clone, Copy, Debug)]
struct Svd6 {
    u: Matrix6<f64>,
    sv: Vector6<f64>,
    vt: Matrix6<f64>,
}

impl Svd6 {
    /// The truncated SVD of the first `k` columns of `gw`, the singular values up to
    /// `rank_tol` times the largest taken as zero, by one-sided (Hestenes) Jacobi: plane
    /// rotations of column pairs until every pair is orthogonal to rounding, the
    /// rotations accumulated in `V`; then `s_j = |a_j|`, `u_j = a_j / s_j`, and the
    /// complement of the range from [`complete_basis`]. Accurate for the small singular
    /// values too, and with no heap allocation. The pairs go in round-robin order, so
    /// that the angles of a round (disjoint pairs) are computed side by side: each is a
    /// chain of square roots and divisions, which in the cyclic order waited on one
    /// another. (It replaces nalgebra's SVD of the base padded to 6 × 6, which this ran
    /// up to three times a sample.)
    // Indexed loops: the rotations and the columns of `U`, `Vᵀ` as in the formulas.
    #[allow(clippy::needless_range_loop)]
    fn of_base(gw: &Matrix6<f64>, k: usize, rank_tol: f64) -> Svd6 {
        let k = k.min(6);
        let mut a = [[0.0f64; 6]; 6];
        let mut v = [[0.0f64; 6]; 6];
        for j in 0..k {
            for i in 0..6 {
                a[j][i] = gw[(i, j)];
            }
            v[j][j] = 1.0;
        }
        let dot = |x: &[f64; 6], y: &[f64; 6]| (0..6).map(|i| x[i] * y[i]).sum::<f64>();
        // Round-robin ordering: each round rotates disjoint pairs, whose angles are
        // independent (computed side by side, then applied); every pair once a sweep.
        let kk = k + k % 2;
        let mut order = [0usize, 1, 2, 3, 4, 5];
        for _sweep in 0..60 {
            let mut rotated = false;
            for _round in 0..kk.saturating_sub(1) {
                let mut rots = [(0usize, 0usize, 1.0f64, 0.0f64); 3];
                let mut nr = 0;
                for i in 0..kk / 2 {
                    let (p, q) = (order[i], order[kk - 1 - i]);
                    if p >= k || q >= k {
                        continue;
                    }
                    let (alpha, beta, gamma) =
                        (dot(&a[p], &a[p]), dot(&a[q], &a[q]), dot(&a[p], &a[q]));
                    if gamma == 0.0 || gamma.abs() <= f64::EPSILON * (alpha * beta).sqrt() {
                        continue;
                    }
                    let zeta = (beta - alpha) / (2.0 * gamma);
                    let t = zeta.signum() / (zeta.abs() + (1.0 + zeta * zeta).sqrt());
                    let c = 1.0 / (1.0 + t * t).sqrt();
                    rots[nr] = (p, q, c, c * t);
                    nr += 1;
                }
                rotated |= nr > 0;
                for &(p, q, c, s) in &rots[..nr] {
                    for m in [&mut a, &mut v] {
                        for i in 0..6 {
                            let (x, y) = (m[p][i], m[q][i]);
                            m[p][i] = c * x - s * y;
                            m[q][i] = s * x + c * y;
                        }
                    }
                }
                // Keep the first index, turn the others by one place.
                order[1..kk].rotate_right(1);
            }
            if !rotated {
                break;
            }
        }
        let norms: [f64; 6] =
            std::array::from_fn(|j| if j < k { dot(&a[j], &a[j]).sqrt() } else { 0.0 });
        let thr = norms.iter().copied().fold(0.0, f64::max) * rank_tol;
        let mut out = Svd6 {
            u: Matrix6::zeros(),
            sv: Vector6::zeros(),
            vt: Matrix6::zeros(),
        };
        let kept = (0..k).filter(|&j| norms[j] > thr && norms[j] > 0.0);
        let dropped = (0..k).filter(|&j| !(norms[j] > thr && norms[j] > 0.0));
        let mut r = 0;
        for j in kept {
            for i in 0..6 {
                out.u[(i, r)] = a[j][i] / norms[j];
            }
            out.sv[r] = norms[j];
            for i in 0..k {
                out.vt[(r, i)] = v[j][i];
            }
            r += 1;
        }
        for (row, j) in (r..).zip(dropped) {
            for i in 0..k {
                out.vt[(row, i)] = v[j][i];
            }
        }
        complete_basis(&mut out.u, r);
        out
    }

    /// Row `i` of the pseudo-inverse `A⁺ = V diag(1/sv) Uᵀ` of the truncated
    /// decomposition (the same truncation as the coordinates `φ̂ = A⁺ W w` it
    /// differentiates), the singular values up to `eps` also taken as zero.
    fn pinv_row(&self, i: usize, eps: f64) -> Vector6<f64> {
        let mut row = Vector6::zeros();
        for j in 0..6 {
            let s = self.sv[j];
            if s > eps {
                row += self.u.column(j) * (self.vt[(j, i)] / s);
            }
        }
        row
    }
}

/// Columns `r..6` of `u` from its orthonormal columns `0..r`: an orthonormal basis of
/// their complement, the last `6 − r` columns of `Q = H_0 ⋯ H_{r−1}` in the Householder
/// QR of the first `r`.
#[allow(clippy::needless_range_loop)] // The reflections' rows `i..6`, as in the formulas.
fn complete_basis(u: &mut Matrix6<f64>, r: usize) {
    let r = r.min(6);
    let mut a = [[0.0f64; 6]; 6];
    for (c, col) in a.iter_mut().enumerate().take(r) {
        for (i, x) in col.iter_mut().enumerate() {
            *x = u[(i, c)];
        }
    }
    // `Q` by columns.
    let mut q = [[0.0f64; 6]; 6];
    for (c, col) in q.iter_mut().enumerate() {
        col[c] = 1.0;
    }
    for i in 0..r {
        let norm = (i..6).map(|t| a[i][t] * a[i][t]).sum::<f64>().sqrt();
        if norm == 0.0 {
            continue;
        }
        let alpha = if a[i][i] > 0.0 { -norm } else { norm };
        let mut h = [0.0f64; 6];
        h[i..6].copy_from_slice(&a[i][i..6]);
        h[i] -= alpha;
        let hh: f64 = (i..6).map(|t| h[t] * h[t]).sum();
        if hh == 0.0 {
            continue;
        }
        // a ← H a (columns i..r), q ← q H (rows of q against h), H = I − 2 h hᵀ / hᵀh.
        for col in a.iter_mut().take(r).skip(i) {
            let f = 2.0 * (i..6).map(|t| h[t] * col[t]).sum::<f64>() / hh;
            for t in i..6 {
                col[t] -= f * h[t];
            }
        }
        for row in 0..6 {
            let f = 2.0 * (i..6).map(|t| q[t][row] * h[t]).sum::<f64>() / hh;
            for t in i..6 {
                q[t][row] -= f * h[t];
            }
        }
    }
    for (c, col) in q.iter().enumerate().skip(r) {
        for (i, x) in col.iter().enumerate() {
            u[(i, c)] = *x;
        }
    }
}

/// The unilateral constraints (eqs. 5–7) of the sign rows `mt..m` as probit factors,
/// by moment matching (assumed density filtering, one row after the other).
///
/// A sign row `q` says that the least-squares wrench coordinate `φ_i(x′)`, linearised
/// as `c = e0_q + h_q (x′ − µ_old)`, belongs to a contact that pushes: the true `φ_i`,
/// measured with the noise `σ_w² = R_qq`, is non-negative, a likelihood
/// `Φ(c / σ_w)`. With `c ~ N(m_c, σ_c²)` under the current estimate and
/// `s² = σ_c² + σ_w²`, `z = m_c / s` and the inverse Mills ratio `λ = ϕ(z)/Φ(z)`, the
/// moments of `c` under the factor are `m_c + λ σ_c²/s` and
/// `σ_c² (1 − σ_c² λ (λ + z)/s²)`; the state follows along the gain `g = P h_qᵀ`.
///
/// Processed as the equality `φ_i = 0` (the active-set form) the same constraint shrinks
/// the covariance at every sample it is active, although the data say only that the
/// contact point lies beyond the centre of pressure: the in-face position of a vertex
/// then became certain to 2 mm and wrong by 10 cm. The factor moves the estimate as
/// far as the inequality needs and reduces its spread only as far as the truncation
/// does (not at all once the constraint is satisfied with margin).
///
/// On entry `mu` and the upper triangle of `p` (`n × n`, column-major) hold the update
/// by the tested rows `0..mt`: `ph` holds their columns `V_r` (`P Hᵀ L⁻ᵀ`) followed by
/// `P_old h_qᵀ` of the sign rows, `y` the whitened innovations, `e0` every row's value at
/// `µ_old` and `rdiag` every row's noise variance.
#[allow(clippy::too_many_arguments)]
fn sign_moment_match(
    mu: &mut [f64],
    p: &mut [f64],
    n: usize,
    mt: usize,
    m: usize,
    h: &[f64],
    ph: &[f64],
    y: &[f64],
    e0: &[f64],
    rdiag: &[f64],
    sc: &mut SignScratch,
) {
    // The sign rows already matched: `(step_j, β_j)` and their gains `g_j` in `gains`.
    let SignScratch { gains, done, g } = sc;
    gains.clear();
    done.clear();
    g.clear();
    g.resize(n, 0.0);
    for q in mt..m {
        let hq = &h[q * n..(q + 1) * n];
        // After the tested rows: P h_qᵀ = P_old h_qᵀ − Σ V_r (V_r · h_q), and the mean
        // moved by Σ V_r y_r; after the earlier sign rows, by −β_j g_j (g_j · h_q) and
        // step_j g_j.
        g.copy_from_slice(&ph[q * n..(q + 1) * n]);
        let mut mc = e0[q];
        for r in 0..mt {
            let v = &ph[r * n..(r + 1) * n];
            let a: f64 = v.iter().zip(hq).map(|(x, y)| x * y).sum();
            mc += a * y[r];
            for (gi, vi) in g.iter_mut().zip(v) {
                *gi -= a * vi;
            }
        }
        for (j, &(step, beta)) in done.iter().enumerate() {
            let gj = &gains[j * n..(j + 1) * n];
            let a: f64 = gj.iter().zip(hq).map(|(x, y)| x * y).sum();
            mc += a * step;
            for (gi, vi) in g.iter_mut().zip(gj) {
                *gi -= beta * a * vi;
            }
        }
        let sc2: f64 = g.iter().zip(hq).map(|(x, y)| x * y).sum();
        let g = &g[..];
        let sw2 = rdiag[q];
        // A row that cannot be matched changes nothing, and is not recorded.
        if !(sc2 > 0.0 && sw2 >= 0.0 && sc2.is_finite() && mc.is_finite()) {
            continue;
        }
        let s2 = sc2 + sw2;
        let s = s2.sqrt();
        let z = mc / s;
        let lam = inverse_mills(z);
        // µ += g λ / s; P −= β g gᵀ with β = λ (λ + z) / s², in (0, 1/s²).
        let step = lam / s;
        let beta = lam * (lam + z) / s2;
        if !(step.is_finite() && beta.is_finite()) || beta <= 0.0 {
            continue;
        }
        for (mi, gi) in mu.iter_mut().zip(g) {
            *mi += step * gi;
        }
        for j in 0..n {
            let gj = g[j] * beta;
            let pc = &mut p[j * n..j * n + j + 1];
            for (pi, gi) in pc.iter_mut().zip(&g[..=j]) {
                *pi -= gi * gj;
            }
        }
        done.push((step, beta));
        gains.extend_from_slice(g);
    }
}

/// Reused buffers of [`sign_moment_match`].
#[derive(Clone, Debug, Default)]
struct SignScratch {
    /// The gains `g_j` of the rows matched so far, one after the other.
    gains: Vec<f64>,
    /// Their `(step_j, β_j)`.
    done: Vec<(f64, f64)>,
    /// The current row's gain.
    g: Vec<f64>,
}

/// The inverse Mills ratio `ϕ(z) / Φ(z)` of the standard normal, stable for `z → −∞`
/// (where it tends to `−z`).
fn inverse_mills(z: f64) -> f64 {
    if z < -30.0 {
        // Φ(z) = ϕ(z)/(−z) (1 − 1/z² + 3/z⁴ − 15/z⁶ + …); Φ itself underflows
        // near z = −38.
        let z2 = z * z;
        return -z / (1.0 - 1.0 / z2 + 3.0 / (z2 * z2) - 15.0 / (z2 * z2 * z2));
    }
    let pdf = (-0.5 * z * z).exp() / (2.0 * std::f64::consts::PI).sqrt();
    let cdf = 0.5 * statrs::function::erf::erfc(-z / std::f64::consts::SQRT_2);
    pdf / cdf
}

/// Copies the upper triangle of `P` (column-major `n × n`) into the lower one; false if
/// an entry above the diagonal is not finite. Two columns at a time: each pair of
/// entries `(i, j), (i, j + 1)` lands side by side in column `i`.
fn mirror_upper(p: &mut [f64], n: usize) -> bool {
    let mut finite = true;
    let mut j = 1;
    while j + 2 <= n {
        let (left, right) = p.split_at_mut(j * n);
        let (cj, cj1) = right[..2 * n].split_at_mut(n);
        finite &= all_finite(&cj[..j]) & all_finite(&cj1[..=j]);
        for (d, (a, b)) in left.chunks_exact_mut(n).zip(cj[..j].iter().zip(&cj1[..j])) {
            d[j] = *a;
            d[j + 1] = *b;
        }
        cj[j + 1] = cj1[j];
        j += 2;
    }
    if j < n {
        let (left, right) = p.split_at_mut(j * n);
        let cj = &right[..j];
        finite &= all_finite(cj);
        for (d, a) in left.chunks_exact_mut(n).zip(cj) {
            d[j] = *a;
        }
    }
    finite
}

/// Whether every element is finite. `0 · x` is zero for a finite `x` and NaN otherwise;
/// four independent sums of it (which cannot overflow) stay zero exactly when all are.
fn all_finite(xs: &[f64]) -> bool {
    let mut acc = [0.0f64; 4];
    let mut chunks = xs.chunks_exact(4);
    for c in &mut chunks {
        for l in 0..4 {
            acc[l] += c[l] * 0.0;
        }
    }
    for x in chunks.remainder() {
        acc[0] += x * 0.0;
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) == 0.0
}

/// `P ← P − Σ_r v_r v_rᵀ` on the upper triangle of `P` (column-major `n × n`), each
/// entry as `p_ij − (v_0i v_0j + v_1i v_1j + …)` summed in the order of the rows. Four
/// columns at a time, then two: the elements `v_ri` they share are loaded once.
fn downdate_upper<const R: usize>(p: &mut [f64], n: usize, v: [&[f64]; R]) {
    let v = v.map(|vr| &vr[..n]);
    let entry = |i: usize, a: &[f64; R]| {
        let mut s = v[0][i] * a[0];
        for q in 1..R {
            s += v[q][i] * a[q];
        }
        s
    };
    let mut j = 0;
    while j + 4 <= n {
        let cs: [[f64; R]; 4] = std::array::from_fn(|c| std::array::from_fn(|q| v[q][j + c]));
        let (c0, rest) = p[j * n..(j + 4) * n].split_at_mut(n);
        let (c1, rest) = rest.split_at_mut(n);
        let (c2, c3) = rest.split_at_mut(n);
        let len = j + 1;
        let vs = v.map(|vr| &vr[..len]);
        {
            let (c0, c1, c2, c3) = (
                &mut c0[..len],
                &mut c1[..len],
                &mut c2[..len],
                &mut c3[..len],
            );
            for i in 0..len {
                let x = vs[0][i];
                let mut s = [x * cs[0][0], x * cs[1][0], x * cs[2][0], x * cs[3][0]];
                for q in 1..R {
                    let x = vs[q][i];
                    for (sc, c) in s.iter_mut().zip(&cs) {
                        *sc += x * c[q];
                    }
                }
                c0[i] -= s[0];
                c1[i] -= s[1];
                c2[i] -= s[2];
                c3[i] -= s[3];
            }
        }
        // The entries of the diagonal block below the common rows.
        c1[len] -= entry(len, &cs[1]);
        c2[len] -= entry(len, &cs[2]);
        c2[len + 1] -= entry(len + 1, &cs[2]);
        c3[len] -= entry(len, &cs[3]);
        c3[len + 1] -= entry(len + 1, &cs[3]);
        c3[len + 2] -= entry(len + 2, &cs[3]);
        j += 4;
    }
    while j + 2 <= n {
        let a: [f64; R] = std::array::from_fn(|q| v[q][j]);
        let b: [f64; R] = std::array::from_fn(|q| v[q][j + 1]);
        let (c0, c1) = p[j * n..(j + 2) * n].split_at_mut(n);
        let len = j + 1;
        let (c0, c1) = (&mut c0[..len], &mut c1[..len + 1]);
        let vs = v.map(|vr| &vr[..len]);
        for i in 0..len {
            let mut s0 = vs[0][i] * a[0];
            let mut s1 = vs[0][i] * b[0];
            for q in 1..R {
                s0 += vs[q][i] * a[q];
                s1 += vs[q][i] * b[q];
            }
            c0[i] -= s0;
            c1[i] -= s1;
        }
        c1[len] -= entry(len, &b);
        j += 2;
    }
    if j < n {
        let a: [f64; R] = std::array::from_fn(|q| v[q][j]);
        for (i, pi) in p[j * n..j * n + j + 1].iter_mut().enumerate() {
            *pi -= entry(i, &a);
        }
    }
}

/// `out_r = P h_rᵀ` for `R` rows `h_r` of length `n` that are zero outside the columns
/// `j0..j1` (`P` column-major `n × n`). Each entry is summed over `j` in ascending order
/// from zero, skipping the zero elements of `h_r`: the sums of adding `P[:, j] h_rj`
/// column by column, bit for bit. Eight (then four) entries of every row are kept in registers
/// while the columns are read, so each column of `P` is loaded once for the `R` rows and
/// no partial sum goes through memory.
fn p_times_rows<const R: usize>(
    p: &[f64],
    n: usize,
    h: [&[f64]; R],
    (j0, j1): (usize, usize),
    out: [&mut [f64]; R],
) {
    if n == 0 {
        return;
    }
    let w = j1 - j0;
    let h = h.map(|hr| &hr[j0..j1]);
    let p = &p[j0 * n..j1 * n];
    /// Entries `i0..i0 + L` of every output row.
    fn chunk<const R: usize, const L: usize>(
        p: &[f64],
        n: usize,
        w: usize,
        h: &[&[f64]; R],
        i0: usize,
        out: &mut [&mut [f64]; R],
    ) {
        let mut acc = [[0.0f64; L]; R];
        for (jj, pc) in p.chunks_exact(n).enumerate().take(w) {
            let pc: &[f64; L] = pc[i0..i0 + L].try_into().unwrap();
            for r in 0..R {
                let hj = h[r][jj];
                if hj == 0.0 {
                    continue;
                }
                for l in 0..L {
                    acc[r][l] += pc[l] * hj;
                }
            }
        }
        for r in 0..R {
            out[r][i0..i0 + L].copy_from_slice(&acc[r]);
        }
    }
    let mut out = out;
    let mut i0 = 0;
    while i0 + 8 <= n {
        chunk::<R, 8>(p, n, w, &h, i0, &mut out);
        i0 += 8;
    }
    if i0 + 4 <= n {
        chunk::<R, 4>(p, n, w, &h, i0, &mut out);
        i0 += 4;
    }
    for i in i0..n {
        let mut acc = [0.0f64; R];
        for (jj, pc) in p.chunks_exact(n).enumerate().take(w) {
            let pij = pc[i];
            for r in 0..R {
                let hj = h[r][jj];
                if hj != 0.0 {
                    acc[r] += pij * hj;
                }
            }
        }
        for r in 0..R {
            out[r][i] = acc[r];
        }
    }
}

/// The inverse of the leading `k × k` block of the symmetric positive definite `s`
/// (column-major `m × m`, its lower triangle read) into `out`, by the Cholesky factor
/// `L` (in `chol`) and `L⁻¹`, computed in place over it: `out = L⁻ᵀ L⁻¹`, symmetric
/// to the bit. No allocation once `chol` and `out` have their size. `false` (and
/// `out` unspecified) if the block is not positive definite.
fn spd_inverse_into(
    s: &[f64],
    m: usize,
    k: usize,
    chol: &mut Vec<f64>,
    out: &mut DMatrix<f64>,
) -> bool {
    chol.clear();
    for b in 0..k {
        chol.extend_from_slice(&s[b * m..b * m + k]);
    }
    if !cholesky_in_place(chol, k) {
        return false;
    }
    // `X = L⁻¹` column by column (forward substitution of the unit vectors), each
    // column over `L`'s: `X_ij = −(L_ij X_jj + Σ_{j<q<i} L_iq X_qj) / L_ii`, with the
    // columns `q > j` of `L` not yet overwritten and `X_qj`, `q < i`, already there.
    for j in 0..k {
        let d = 1.0 / chol[j + j * k];
        for i in j + 1..k {
            let mut v = chol[i + j * k] * d;
            for q in j + 1..i {
                v += chol[i + q * k] * chol[q + j * k];
            }
            chol[i + j * k] = -v / chol[i + i * k];
        }
        chol[j + j * k] = d;
    }
    if out.shape() != (k, k) {
        *out = DMatrix::zeros(k, k);
    }
    for b in 0..k {
        for a in b..k {
            // (Xᵀ X)_ab = Σ_{q ≥ a} X_qa X_qb (a ≥ b).
            let mut v = 0.0;
            for q in a..k {
                v += chol[q + a * k] * chol[q + b * k];
            }
            out[(a, b)] = v;
            out[(b, a)] = v;
        }
    }
    out.iter().all(|v| v.is_finite())
}

/// In-place Cholesky factorisation of a column-major `m × m` matrix: the lower
/// triangle is overwritten with `L` (`A = L Lᵀ`). False if `A` is not positive definite.
fn cholesky_in_place(a: &mut [f64], m: usize) -> bool {
    for j in 0..m {
        let mut d = a[j + j * m];
        for q in 0..j {
            d -= a[j + q * m] * a[j + q * m];
        }
        if !(d > 0.0 && d.is_finite()) {
            return false;
        }
        let l = d.sqrt();
        a[j + j * m] = l;
        for i in j + 1..m {
            let mut v = a[i + j * m];
            for q in 0..j {
                v -= a[i + q * m] * a[j + q * m];
            }
            a[i + j * m] = v / l;
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::{inverse_mills, sign_moment_match, SignScratch, Svd6};
    use crate::model::EcKind;
    use nalgebra::{DMatrix, Matrix6, Vector6};
    use rand::{Rng, SeedableRng};

    /// The Jacobi SVD of a base (1 to 6 columns; some tiny, some huge, some along an
    /// axis, some rank-deficient, and zero) against its definition: `U` orthogonal,
    /// `A = U Σ Vᵀ` to rounding where the base has full rank and to the truncation where
    /// it has not, the singular values those of nalgebra's SVD, and the pseudo-inverse
    /// rows those of nalgebra's pseudo-inverse of the unpadded 6 × k base.
    #[test]
    fn the_jacobi_svd_of_the_base_gives_its_pseudo_inverse() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let mut checked = 0;
        for k in 1..=6 {
            for trial in 0..40 {
                let scale = [1.0, 1e-7, 1e5][trial % 3];
                let mut gw = Matrix6::zeros();
                for c in 0..k {
                    let col = Vector6::from_fn(|_, _| rng.random_range(-1.0..1.0) * scale);
                    gw.set_column(c, &col);
                }
                if trial % 10 == 0 {
                    // Along an axis.
                    let mut col = Vector6::zeros();
                    col[trial / 10] = -scale;
                    gw.set_column(0, &col);
                }
                // Rank-deficient bases: a column a combination of two others, or zero.
                let deficient = k > 2 && trial % 4 == 1;
                if deficient {
                    let c = gw.column(0) * 0.3 - gw.column(1) * 1.7;
                    gw.set_column(k - 1, &c);
                }
                if trial == 39 {
                    gw = Matrix6::zeros();
                }
                let f = Svd6::of_base(&gw, k, 1e-6);
                let orth = (f.u.transpose() * f.u - Matrix6::identity()).abs().max();
                assert!(orth < 1e-13, "k {k}: U not orthogonal: {orth:e}");
                let rec = f.u * Matrix6::from_diagonal(&f.sv) * f.vt;
                let tol = if deficient { 1e-12 } else { 1e-13 } * scale;
                assert!((rec - gw).abs().max() <= tol, "k {k}: A ≠ U Σ Vᵀ");
                let mut mine: Vec<f64> = f.sv.iter().copied().filter(|s| *s > 0.0).collect();
                let sub = DMatrix::from_column_slice(6, k, &gw.as_slice()[..6 * k]);
                let svd = sub.clone().svd(false, false);
                let smax = svd.singular_values.max();
                let mut theirs: Vec<f64> = svd
                    .singular_values
                    .iter()
                    .copied()
                    .filter(|s| *s > 1e-6 * smax && *s > 0.0)
                    .collect();
                mine.sort_by(f64::total_cmp);
                theirs.sort_by(f64::total_cmp);
                assert_eq!(mine.len(), theirs.len(), "k {k}: rank");
                for (a, b) in mine.iter().zip(&theirs) {
                    assert!((a - b).abs() <= 1e-12 * smax, "k {k}: σ {a} vs {b}");
                }
                let pinv = sub.pseudo_inverse(1e-6 * smax.max(1e-300)).unwrap();
                let pmax = pinv.abs().max().max(1e-300);
                for i in 0..k {
                    let row = f.pinv_row(i, 1e-300);
                    for q in 0..6 {
                        assert!(
                            (row[q] - pinv[(i, q)]).abs() <= 1e-10 * pmax,
                            "k {k} row {i}: {} vs {}",
                            row[q],
                            pinv[(i, q)]
                        );
                    }
                }
                checked += 1;
            }
        }
        assert_eq!(checked, 240);
    }

    /// `k` v-f ECs (vertices in the plane `z = 0.3` of the gripper) on the floor while
    /// the object slides and turns on it, and a filter with the pose information on.
    fn floor_filter(k: usize) -> (super::Nmskf, Vec<crate::geometry::Sample>) {
        use crate::geometry::{exp_so3, Pose, Sample};
        use nalgebra::{DVector, Vector3};
        let sample = |i: usize| {
            let s = i as f64 * 0.05;
            let n = Vector3::new(0.0, 0.0, 1.0);
            let r0 = exp_so3(&Vector3::new(std::f64::consts::PI, 0.0, 0.0));
            let r = exp_so3(&(n * (0.5 * s.sin()))) * r0;
            let mut w = Vector6::zeros();
            for j in 0..k {
                let a = j as f64 * 2.4;
                let p = Vector3::new(0.15 * a.cos(), 0.15 * a.sin(), 0.3);
                let u = r.transpose() * n;
                let m = p.cross(&u);
                w +=
                    Vector6::new(u[0], u[1], u[2], m[0], m[1], m[2]) * (20.0 + 5.0 * (s + a).sin());
            }
            Sample {
                t: s,
                pose: Pose {
                    r,
                    t: Vector3::new(0.1 * s.cos(), 0.05 * (1.3 * s).sin(), 0.3),
                },
                wrench: w,
            }
        };
        let noise = crate::filter::NoiseModel::paper_sensor().inflated(5.0, 50.0);
        let mut cfg = super::NmskfConfig::new(noise);
        cfg.friction = 0.2;
        cfg.track_pose_information = true;
        let mut f = super::Nmskf::new(cfg).unwrap();
        let prior = crate::filter::PriorConfig::default();
        for j in 0..k {
            let a = j as f64 * 2.4;
            let x0 = DVector::from_vec(vec![
                0.15 * a.cos() + 0.02,
                0.15 * a.sin() - 0.01,
                0.25,
                0.05,
                -0.03,
                1.0,
                0.05,
            ]);
            let pc = super::default_prior_cov(EcKind::VertexFace, &prior);
            f.add_contact(EcKind::VertexFace, &x0, &pc).unwrap();
        }
        (f, (0..120).map(sample).collect())
    }

    /// [`super::project_pose`] against its definition, at random perturbations of a pose
    /// on the manifold of three floor contacts and one wall contact: the pose
    /// equations (2) vanish at the projected pose to second order, the correction
    /// `δ` is the smallest one in the metric of `Σ` (`Σ⁻¹ δ` lies in the span of the
    /// rows `D_i`, which characterises the minimum-norm solution of `D δ = −r`), and
    /// `P` is the projector onto the constraints' null space (`D P = 0`, `P² = P`). An
    /// equation beyond the gate (a wall estimate 5 cm off) is left out: it keeps its
    /// residual, and the floor's equations still vanish.
    #[test]
    fn the_projected_pose_lies_on_the_contact_manifold() {
        use crate::geometry::{exp_so3, log_so3, Pose};
        use nalgebra::{DVector, Vector3};
        let noise = crate::filter::NoiseModel::paper_sensor().inflated(5.0, 50.0);
        let sigma = noise.pose;
        let pose0 = Pose {
            r: exp_so3(&Vector3::new(std::f64::consts::PI, 0.0, 0.0))
                * exp_so3(&Vector3::new(0.0, 0.0, 0.3)),
            t: Vector3::new(0.1, -0.05, 0.4),
        };
        let contacts = |wall_d: f64| {
            let mut f = super::Nmskf::new(super::NmskfConfig::new(noise)).unwrap();
            let pc = super::default_prior_cov(
                EcKind::VertexFace,
                &crate::filter::PriorConfig::default(),
            );
            let floor = [(0.2, 0.1), (-0.1, 0.2), (0.0, -0.2)];
            for (x, y) in floor {
                let p = pose0.inverse_transform(&Vector3::new(x, y, 0.0));
                let x0 = DVector::from_vec(vec![p[0], p[1], p[2], 0.0, 0.0, 1.0, 0.0]);
                f.add_contact(EcKind::VertexFace, &x0, &pc).unwrap();
            }
            let p = pose0.inverse_transform(&Vector3::new(0.5, 0.0, 0.1));
            let x0 = DVector::from_vec(vec![p[0], p[1], p[2], 1.0, 0.0, 0.0, wall_d]);
            f.add_contact(EcKind::VertexFace, &x0, &pc).unwrap();
            f
        };
        let residuals = |f: &super::Nmskf, z: &Pose| -> Vec<f64> {
            f.blocks()
                .iter()
                .map(|b| b.kind.model().pose_residual(&b.lin, z))
                .collect()
        };
        let f = contacts(0.5);
        let chol = sigma.cholesky().unwrap().l();
        let mut rng = rand::rngs::StdRng::seed_from_u64(11);
        let mut checked = 0;
        for _ in 0..25 {
            // One standard deviation of the (inflated) pose noise per axis.
            let xi = Vector6::from_fn(|_, _| rng.random_range(-1.0..1.0));
            let z = pose0.perturbed(&(chol * xi));
            let r0 = residuals(&f, &z);
            let (zp, proj) = super::project_pose(f.blocks(), &z, &sigma).expect("projected");
            let r1 = residuals(&f, &zp);
            let big = r0.iter().fold(0.0_f64, |m, r| m.max(r.abs()));
            assert!(big > 1e-5, "the perturbation moves the contacts");
            for (a, b) in r0.iter().zip(&r1) {
                assert!(b.abs() < 1e-2 * big, "residual {a:e} → {b:e}");
            }
            let delta = {
                let t = zp.t - z.t;
                let th = log_so3(&(z.r.transpose() * zp.r));
                Vector6::new(t[0], t[1], t[2], th[0], th[1], th[2])
            };
            let d = DMatrix::from_fn(4, 6, |i, j| {
                let b = &f.blocks()[i];
                b.kind.model().pose_jac_z(&b.lin, &z)[j]
            });
            // Σ⁻¹ δ in the row space of D: its residual after least squares on Dᵀ.
            let w = sigma.try_inverse().unwrap() * delta;
            let dt = d.transpose();
            let coef =
                (&d * &dt).try_inverse().unwrap() * (&d * DVector::from_column_slice(w.as_slice()));
            let off = DVector::from_column_slice(w.as_slice()) - &dt * coef;
            assert!(
                off.norm() < 1e-6 * w.norm(),
                "not the smallest correction: {off}"
            );
            let dp = &d * DMatrix::from_column_slice(6, 6, proj.as_slice());
            assert!(dp.amax() < 1e-9 * d.amax(), "D P = {dp}");
            assert!((proj * proj - proj).amax() < 1e-9, "P is not a projector");
            checked += 1;
        }
        assert_eq!(checked, 25);
        // The wall estimate 5 cm off: beyond the gate, its equation is left out.
        let f = contacts(0.55);
        let z = pose0.perturbed(&(chol * Vector6::new(0.5, -0.3, 0.2, 0.1, -0.4, 0.3)));
        let r0 = residuals(&f, &z);
        let (zp, _) = super::project_pose(f.blocks(), &z, &sigma).expect("the floor's");
        let r1 = residuals(&f, &zp);
        for i in 0..3 {
            assert!(
                r1[i].abs() < 1e-2 * r0[i].abs().max(1e-6),
                "floor {i}: {} → {}",
                r0[i],
                r1[i]
            );
        }
        assert!(
            (r1[3] - r0[3]).abs() < 0.1 * r0[3].abs(),
            "wall: {} → {}",
            r0[3],
            r1[3]
        );
    }

    /// The compact accumulation of the pose information (all ECs of one kind) against
    /// the dense one on the same updates (the filter's accumulators turned dense
    /// first): the same matrices to rounding, for 1 to 5 ECs; and both forms survive
    /// adding and removing a contact of another kind (the f-v block turns the form
    /// dense and its removal back), keeping what was accumulated.
    #[test]
    fn the_compact_pose_information_equals_the_dense_one() {
        use super::PoseAcc;
        let mut checked = 0;
        for k in 1..=5 {
            let (mut compact, samples) = floor_filter(k);
            let mut dense = compact.clone();
            dense.pose_info = PoseAcc::Dense(dense.pose_info.to_dense());
            dense.pose_noise_info = PoseAcc::Dense(dense.pose_noise_info.to_dense());
            assert!(matches!(compact.pose_info, PoseAcc::SameKind { .. }));
            for smp in &samples {
                compact.update(smp).unwrap();
                dense.update(smp).unwrap();
            }
            assert!(matches!(dense.pose_info, PoseAcc::Dense(_)));
            let rel = |x: &DMatrix<f64>, y: &DMatrix<f64>| (x - y).amax() / y.amax();
            let (a, b) = (compact.pose_information(), dense.pose_information());
            assert!(
                b.amax() > 0.0 && rel(&a, &b) < 1e-12,
                "k {k}: {}",
                rel(&a, &b)
            );
            let (a, b) = (
                compact.pose_noise_information(),
                dense.pose_noise_information(),
            );
            assert!(
                b.amax() > 0.0 && rel(&a, &b) < 1e-12,
                "k {k}: noise {}",
                rel(&a, &b)
            );
            // Another kind in, then out again.
            let (info, noise) = (compact.pose_information(), compact.pose_noise_information());
            let n = info.nrows();
            let fv = nalgebra::DVector::from_vec(vec![0.0, 0.0, 1.0, 0.3, 0.1, 0.1, 0.0]);
            let pc = super::default_prior_cov(EcKind::FaceVertex, &Default::default());
            compact.add_contact(EcKind::FaceVertex, &fv, &pc).unwrap();
            assert!(matches!(compact.pose_info, PoseAcc::Dense(_)));
            let grown = compact.pose_information();
            assert_eq!(grown.view((0, 0), (n, n)), info.view((0, 0), (n, n)));
            assert_eq!(grown.columns(n, grown.ncols() - n).amax(), 0.0);
            compact.remove_contact(k);
            assert!(matches!(compact.pose_info, PoseAcc::SameKind { .. }));
            assert_eq!(compact.pose_information(), info);
            assert_eq!(compact.pose_noise_information(), noise);
            checked += 1;
        }
        assert_eq!(checked, 5);
    }

    /// The in-place inverse of the leading block of an SPD matrix against nalgebra's
    /// Cholesky inverse and against `A A⁻¹ = I`, for blocks of 1 to 10 inside larger
    /// matrices, well and badly conditioned; an indefinite block is refused.
    #[test]
    fn spd_inverse_of_the_leading_block_is_the_inverse() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let (mut chol, mut out) = (Vec::new(), DMatrix::zeros(0, 0));
        let mut checked = 0;
        for k in 1..=10 {
            for trial in 0..8 {
                let m = k + trial % 3;
                let b = DMatrix::from_fn(m, m, |_, _| rng.random_range(-1.0..1.0));
                let mut a = &b * b.transpose() + DMatrix::identity(m, m) * 1e-3;
                if trial % 4 == 3 {
                    // Badly scaled: variances from 1e-8 to 1e4.
                    let d = DMatrix::from_fn(m, m, |i, j| {
                        if i == j {
                            10f64.powf(-4.0 + 8.0 * i as f64 / m as f64)
                        } else {
                            0.0
                        }
                    });
                    a = &d * a * &d;
                }
                assert!(super::spd_inverse_into(
                    a.as_slice(),
                    m,
                    k,
                    &mut chol,
                    &mut out
                ));
                let lead = a.view((0, 0), (k, k)).into_owned();
                let want = lead.clone().cholesky().unwrap().inverse();
                let scale = want.abs().max();
                assert!(
                    (&out - &want).abs().max() <= 1e-9 * scale,
                    "k {k} trial {trial}"
                );
                assert_eq!(out, out.transpose());
                if trial % 4 != 3 {
                    let id = &lead * &out;
                    assert!((id - DMatrix::identity(k, k)).abs().max() < 1e-8, "k {k}");
                }
                checked += 1;
            }
        }
        assert_eq!(checked, 80);
        let mut bad = DMatrix::identity(3, 3);
        bad[(1, 1)] = -1.0;
        assert!(!super::spd_inverse_into(
            bad.as_slice(),
            3,
            3,
            &mut chol,
            &mut out
        ));
    }

    /// `N(x; µ, P)` up to its constant, for a 2 × 2 `P`.
    fn gauss2(x: [f64; 2], mu: [f64; 2], p: [[f64; 2]; 2]) -> f64 {
        let det = p[0][0] * p[1][1] - p[0][1] * p[1][0];
        let (a, b) = (x[0] - mu[0], x[1] - mu[1]);
        let q = (p[1][1] * a * a - 2.0 * p[0][1] * a * b + p[0][0] * b * b) / det;
        (-0.5 * q).exp()
    }

    fn std_cdf(z: f64) -> f64 {
        0.5 * statrs::function::erf::erfc(-z / std::f64::consts::SQRT_2)
    }

    /// One tested row and one sign row on a 2-D state: the update by the tested row
    /// (closed form) followed by `sign_moment_match` must give the mean and covariance
    /// of prior × Gaussian likelihood × probit factor, computed here by quadrature on
    /// a grid. (A single probit factor on a Gaussian is matched exactly.)
    #[test]
    fn sign_moment_match_equals_the_moments_of_the_truncated_posterior() {
        let mut cases = 0;
        for &(e0s, sw2) in &[(-2.0f64, 0.3f64), (-0.4, 1.0), (0.5, 0.2), (-5.0, 0.05)] {
            let mu0: [f64; 2] = [0.3, -0.2];
            let p0: [[f64; 2]; 2] = [[2.0, 0.6], [0.6, 1.0]];
            // Tested row: value e_t(x) = e0t + ht·(x − µ0), noise rt, measured 0.
            let (ht, e0t, rt): ([f64; 2], f64, f64) = ([1.0, -0.5], 0.7, 0.5);
            // Sign row: c(x) = e0s + hs·(x − µ0), factor Φ(c / σ_w).
            let hs: [f64; 2] = [0.4, 1.2];
            // The filter's form of the tested update: L = √S, y = −e0t / L,
            // V = P htᵀ / L.
            let pht = [
                p0[0][0] * ht[0] + p0[0][1] * ht[1],
                p0[1][0] * ht[0] + p0[1][1] * ht[1],
            ];
            let l = (ht[0] * pht[0] + ht[1] * pht[1] + rt).sqrt();
            let y = -e0t / l;
            let v = [pht[0] / l, pht[1] / l];
            let mut mu = [mu0[0] + v[0] * y, mu0[1] + v[1] * y];
            // Column-major, upper triangle used.
            let mut p = [
                p0[0][0] - v[0] * v[0],
                p0[1][0] - v[1] * v[0],
                p0[0][1] - v[0] * v[1],
                p0[1][1] - v[1] * v[1],
            ];
            let phs = [
                p0[0][0] * hs[0] + p0[0][1] * hs[1],
                p0[1][0] * hs[0] + p0[1][1] * hs[1],
            ];
            let h = [ht[0], ht[1], hs[0], hs[1]];
            let ph = [v[0], v[1], phs[0], phs[1]];
            let mut scratch = SignScratch::default();
            sign_moment_match(
                &mut mu,
                &mut p,
                2,
                1,
                2,
                &h,
                &ph,
                &[y],
                &[e0t, e0s],
                &[rt, sw2],
                &mut scratch,
            );
            // Quadrature over ±10 σ of the prior.
            let (nq, w) = (801, 10.0);
            let (mut z, mut m1, mut m2) = (0.0, [0.0; 2], [[0.0; 2]; 2]);
            for i in 0..nq {
                for j in 0..nq {
                    let x = [
                        mu0[0] + w * p0[0][0].sqrt() * (2.0 * i as f64 / (nq - 1) as f64 - 1.0),
                        mu0[1] + w * p0[1][1].sqrt() * (2.0 * j as f64 / (nq - 1) as f64 - 1.0),
                    ];
                    let d = [x[0] - mu0[0], x[1] - mu0[1]];
                    let et = e0t + ht[0] * d[0] + ht[1] * d[1];
                    let c = e0s + hs[0] * d[0] + hs[1] * d[1];
                    let f =
                        gauss2(x, mu0, p0) * (-0.5 * et * et / rt).exp() * std_cdf(c / sw2.sqrt());
                    z += f;
                    for a in 0..2 {
                        m1[a] += f * x[a];
                        for b in 0..2 {
                            m2[a][b] += f * x[a] * x[b];
                        }
                    }
                }
            }
            let mean = [m1[0] / z, m1[1] / z];
            for a in 0..2 {
                assert!(
                    (mu[a] - mean[a]).abs() < 1e-6,
                    "case ({e0s}, {sw2}): mean[{a}] {} vs quadrature {}",
                    mu[a],
                    mean[a]
                );
                for b in a..2 {
                    let cov = m2[a][b] / z - mean[a] * mean[b];
                    // Upper triangle: entry (a, b) with a ≤ b at a + 2 b.
                    assert!(
                        (p[a + 2 * b] - cov).abs() < 1e-6,
                        "case ({e0s}, {sw2}): P[{a}][{b}] {} vs quadrature {cov}",
                        p[a + 2 * b]
                    );
                }
            }
            cases += 1;
        }
        assert_eq!(cases, 4);
    }

    /// Two sign rows in one call equal the same rows matched one after the other, each
    /// from the state the previous one left (the bookkeeping of the earlier rows' gains
    /// and mean shifts).
    #[test]
    fn sign_rows_in_one_call_equal_one_row_at_a_time() {
        let n = 3;
        let mu0 = [0.1, -0.4, 0.25];
        // Column-major, symmetric.
        let p0 = [1.5, 0.3, -0.2, 0.3, 0.8, 0.1, -0.2, 0.1, 0.6];
        let hs = [[0.5, -1.0, 0.3], [1.1, 0.2, -0.7]];
        let e0 = [-0.8, -0.3];
        let rd = [0.2, 0.4];
        let pmul = |p: &[f64], h: &[f64]| -> Vec<f64> {
            (0..n)
                .map(|i| (0..n).map(|j| p[i + j * n] * h[j]).sum())
                .collect()
        };
        let full = |p: &mut [f64]| {
            for j in 0..n {
                for i in 0..j {
                    p[j + i * n] = p[i + j * n];
                }
            }
        };
        // Both at once.
        let (mut mu_a, mut p_a) = (mu0.to_vec(), p0.to_vec());
        let h: Vec<f64> = hs.iter().flatten().copied().collect();
        let ph: Vec<f64> = hs.iter().flat_map(|hq| pmul(&p0, hq)).collect();
        let mut scratch = SignScratch::default();
        sign_moment_match(
            &mut mu_a,
            &mut p_a,
            n,
            0,
            2,
            &h,
            &ph,
            &[],
            &e0,
            &rd,
            &mut scratch,
        );
        full(&mut p_a);
        // One, then the other from the state it left.
        let (mut mu_b, mut p_b) = (mu0.to_vec(), p0.to_vec());
        sign_moment_match(
            &mut mu_b,
            &mut p_b,
            n,
            0,
            1,
            &hs[0],
            &pmul(&p0, &hs[0]),
            &[],
            &e0[..1],
            &rd[..1],
            &mut scratch,
        );
        full(&mut p_b);
        let shift: f64 = (0..n).map(|j| hs[1][j] * (mu_b[j] - mu0[j])).sum();
        let ph2 = pmul(&p_b, &hs[1]);
        sign_moment_match(
            &mut mu_b,
            &mut p_b,
            n,
            0,
            1,
            &hs[1],
            &ph2,
            &[],
            &[e0[1] + shift],
            &rd[1..],
            &mut scratch,
        );
        full(&mut p_b);
        // Both rows were active (they moved the estimate).
        assert!((0..n).all(|j| (mu_a[j] - mu0[j]).abs() > 1e-3));
        for j in 0..n {
            assert!((mu_a[j] - mu_b[j]).abs() < 1e-12, "µ[{j}]");
        }
        for (a, b) in p_a.iter().zip(&p_b) {
            assert!((a - b).abs() < 1e-12, "P {a} vs {b}");
        }
    }

    /// `P hᵀ` by blocks of eight and four entries against the column-by-column sums, bit
    /// for bit, for 1 to 3 rows with zeros and a restricted span, at sizes around the
    /// block widths.
    #[test]
    fn p_times_rows_equals_the_column_sums() {
        fn check<const R: usize>(n: usize, span: (usize, usize)) {
            let p: Vec<f64> = (0..n * n).map(|e| (e as f64 * 0.37).sin()).collect();
            let h: Vec<Vec<f64>> = (0..R)
                .map(|r| {
                    (0..n)
                        .map(|j| {
                            let inside = (span.0..span.1).contains(&j);
                            let zero = (j + r) % 3 == 0;
                            if inside && !zero {
                                ((j * 5 + r) as f64 * 0.71).cos()
                            } else {
                                0.0
                            }
                        })
                        .collect()
                })
                .collect();
            let mut out: Vec<Vec<f64>> = vec![vec![f64::NAN; n]; R];
            {
                let mut it = out.iter_mut();
                let outs: [&mut [f64]; R] = std::array::from_fn(|_| &mut it.next().unwrap()[..]);
                super::p_times_rows::<R>(&p, n, std::array::from_fn(|r| &h[r][..]), span, outs);
            }
            for r in 0..R {
                for i in 0..n {
                    let mut want = 0.0;
                    for j in span.0..span.1 {
                        if h[r][j] != 0.0 {
                            want += p[i + j * n] * h[r][j];
                        }
                    }
                    assert_eq!(
                        out[r][i].to_bits(),
                        want.to_bits(),
                        "R {R} n {n} ({r}, {i})"
                    );
                }
            }
        }
        let mut sizes = 0;
        for n in [1usize, 3, 4, 5, 7, 8, 11, 12, 13, 26, 104] {
            for span in [(0, n), (n / 3, n - n / 4)] {
                check::<1>(n, span);
                check::<2>(n, span);
                check::<3>(n, span);
            }
            sizes += 1;
        }
        assert_eq!(sizes, 11);
    }

    /// The blocked downdate against the entry-by-entry formula, bit for bit (the same
    /// sums in the same order), for 1 to 4 rows and sizes around the block widths; the
    /// lower triangle is left alone.
    #[test]
    fn downdate_upper_equals_the_entrywise_sums() {
        #[allow(clippy::needless_range_loop)] // The formula's indices.
        fn check<const R: usize>(n: usize) {
            let v: Vec<Vec<f64>> = (0..R)
                .map(|r| {
                    (0..n)
                        .map(|i| ((i * 7 + r * 3) as f64 * 0.61).cos())
                        .collect()
                })
                .collect();
            let p0: Vec<f64> = (0..n * n).map(|e| (e as f64 * 0.37).sin()).collect();
            let mut got = p0.clone();
            super::downdate_upper::<R>(&mut got, n, std::array::from_fn(|r| &v[r][..]));
            for j in 0..n {
                for i in 0..n {
                    let e = i + j * n;
                    let want = if i <= j {
                        let mut s = v[0][i] * v[0][j];
                        for q in 1..R {
                            s += v[q][i] * v[q][j];
                        }
                        p0[e] - s
                    } else {
                        p0[e]
                    };
                    assert_eq!(got[e].to_bits(), want.to_bits(), "R {R} n {n} ({i}, {j})");
                }
            }
        }
        let mut sizes = 0;
        for n in [0usize, 1, 2, 3, 4, 5, 6, 7, 8, 9, 13, 28] {
            check::<1>(n);
            check::<2>(n);
            check::<3>(n);
            check::<4>(n);
            sizes += 1;
        }
        assert_eq!(sizes, 12);
    }

    /// The two-column mirror against the element-by-element one, on odd and even sizes.
    #[test]
    fn mirror_upper_copies_every_entry_above_the_diagonal() {
        let mut sizes = 0;
        for n in [0usize, 1, 2, 7, 8, 9, 16, 17, 31, 104] {
            let src: Vec<f64> = (0..n * n).map(|e| (e as f64 * 0.37).sin()).collect();
            let mut got = src.clone();
            assert!(super::mirror_upper(&mut got, n));
            for j in 0..n {
                for i in 0..n {
                    let want = if i <= j {
                        src[i + j * n]
                    } else {
                        src[j + i * n]
                    };
                    assert_eq!(got[i + j * n], want, "n = {n}, entry ({i}, {j})");
                }
            }
            if n > 1 {
                let mut bad = src.clone();
                bad[(n - 2) + (n - 1) * n] = f64::NAN;
                assert!(
                    !super::mirror_upper(&mut bad, n),
                    "n = {n}: NaN above the diagonal"
                );
                let mut below = src.clone();
                below[(n - 1) + (n - 2) * n] = f64::INFINITY;
                assert!(
                    super::mirror_upper(&mut below, n),
                    "n = {n}: below is overwritten"
                );
                assert_eq!(below[(n - 1) + (n - 2) * n], src[(n - 2) + (n - 1) * n]);
            }
            sizes += 1;
        }
        assert_eq!(sizes, 10);
    }

    /// The inverse Mills ratio against `ϕ(z) / Φ(z)` from statrs' normal distribution,
    /// its value at 0 (`2 ϕ(0) = √(2/π)`) and its limit `−z` (`z → −∞`).
    #[test]
    fn inverse_mills_ratio() {
        use statrs::distribution::{Continuous, ContinuousCDF, Normal};
        let nd = Normal::new(0.0, 1.0).unwrap();
        let mut checked = 0;
        for i in 0..=380 {
            let z = -30.0 + 0.1 * i as f64;
            let want = nd.pdf(z) / nd.cdf(z);
            let got = inverse_mills(z);
            assert!(
                (got - want).abs() <= 1e-9 * want.max(1.0),
                "λ({z}) = {got}, want {want}"
            );
            checked += 1;
        }
        assert!(checked > 300);
        assert!((inverse_mills(0.0) - (2.0 / std::f64::consts::PI).sqrt()).abs() < 1e-15);
        // Across the switch to the series, and far out.
        let (a, b) = (inverse_mills(-30.0 + 1e-9), inverse_mills(-30.0 - 1e-9));
        assert!((a - b).abs() < 1e-8 * a, "{a} vs {b}");
        let far = inverse_mills(-1e3);
        assert!((far - 1e3).abs() < 1e-2, "{far}");
    }

    /// The pose rows' window (`pose_row_window`) against its definition: pairs of the
    /// poses before and after the sample, the nearest first; none before `h` updates
    /// with the current EC set (after `add_contact` and `remove_contact` it starts
    /// again); a lopsided pair (a gap in time, as a transient leaves) ends it; a
    /// plain `update` (nothing ahead) has none. And the rows it builds: the filter
    /// with the window, fed noiseless poses of a vertex sliding on its face, has every
    /// averaged row on the true lift (the innovation of a noiseless sample is zero at
    /// the truth whatever the rows), so its update is the same as without the window
    /// up to the rows' gain: both keep the truth exactly.
    #[test]
    fn the_pose_row_window_pairs_neighbours_within_one_ec_set() {
        use crate::geometry::{exp_so3, Pose, Sample};
        use nalgebra::{DVector, Vector3, Vector6};
        let noise = crate::filter::NoiseModel::paper_sensor().inflated(5.0, 50.0);
        let mut cfg = super::NmskfConfig::new(noise);
        cfg.pose_row_window = 2;
        // The wrenches below carry no friction.
        cfg.friction = 0.0;
        cfg.estimate_friction = false;
        let pc =
            super::default_prior_cov(EcKind::VertexFace, &crate::filter::PriorConfig::default());
        // A vertex at p (in {g}) on the floor z = 0 (normal +z), the gripper turning and
        // sliding so that it stays there; a 10 N push along the normal.
        let p = Vector3::new(0.05, -0.02, 0.3);
        let sample = |k: usize, t: f64| {
            let r = exp_so3(&Vector3::new(std::f64::consts::PI, 0.0, 0.0))
                * exp_so3(&Vector3::new(
                    0.02 * k as f64,
                    -0.01 * k as f64,
                    0.05 * k as f64,
                ));
            let on = Vector3::new(0.01 * k as f64, 0.003 * k as f64, 0.0);
            let t_w = on - r * p;
            let f_g = r.transpose() * Vector3::new(0.0, 0.0, 10.0);
            let m_g = p.cross(&f_g);
            Sample {
                t,
                pose: Pose { r, t: t_w },
                wrench: Vector6::new(f_g[0], f_g[1], f_g[2], m_g[0], m_g[1], m_g[2]),
            }
        };
        let s: Vec<Sample> = (0..12).map(|k| sample(k, 0.1 * k as f64)).collect();
        let truth = DVector::from_vec(vec![p[0], p[1], p[2], 0.0, 0.0, 1.0, 0.0]);
        let mut f = super::Nmskf::new(cfg).unwrap();
        f.add_contact(EcKind::VertexFace, &truth, &pc).unwrap();
        let mut plain = f.clone();
        plain.cfg.pose_row_window = 0;
        let mut sizes = Vec::new();
        for k in 0..6 {
            f.fill_window(&s[k], &s[k + 1..]);
            sizes.push(f.window.len());
            if k == 4 {
                // The nearest pair first: samples 3 and 5, then 2 and 6.
                let ts: Vec<Vector3<f64>> = f.window.iter().map(|q| q.t).collect();
                let want = [&s[3], &s[5], &s[2], &s[6]].map(|q| q.pose.t);
                assert_eq!(ts, want.to_vec());
            }
            f.update_ahead(&s[k], &s[k + 1..]).unwrap();
            plain.update(&s[k]).unwrap();
        }
        assert_eq!(sizes, [0, 2, 4, 4, 4, 4]);
        // Noiseless, on the contact: both keep the truth (the lift of the truth).
        for g in [&f, &plain] {
            let post = g.posterior();
            let mut lifted = vec![0.0; 13];
            EcKind::VertexFace
                .model()
                .lift(truth.as_slice(), &mut lifted);
            for (a, b) in post.mu.iter().zip(lifted.iter()) {
                assert!((a - b).abs() < 1e-9, "{a} vs {b}");
            }
        }
        // Nothing ahead: no window.
        f.fill_window(&s[6], &[]);
        assert!(f.window.is_empty());
        // A new EC set starts the window again.
        let mut g = f.clone();
        g.add_contact(EcKind::VertexFace, &truth, &pc).unwrap();
        g.fill_window(&s[6], &s[7..]);
        assert!(g.window.is_empty());
        let mut g = f.clone();
        g.remove_contact(0);
        g.fill_window(&s[6], &s[7..]);
        assert!(g.window.is_empty());
        // A gap: the sample after a transient of 2 s, its predecessor 2 s back.
        let late = sample(6, 2.5);
        let ahead: Vec<Sample> = (7..10)
            .map(|k| sample(k, 2.5 + 0.1 * (k - 6) as f64))
            .collect();
        f.fill_window(&late, &ahead);
        assert!(f.window.is_empty());
    }
}
