//! Deterministic ground-truth simulator of force-controlled demonstrations (section V).
//!
//! A convex polyhedral object is held in the gripper (vertices in `{g}`), the environment
//! is a set of planar faces (half-spaces `n · x − d ≥ 0` are free space, `n` unit in
//! `{w}`). A [`Scenario`] scripts a sequence of [`Step`]s: free-space motion and contact
//! formations (CFs), each a set of vertex-face contacts, with short transients (impact
//! disturbances) where a contact is gained or lost.
//!
//! In every CF the scripted contacts hold exactly (pose equation (2), residual below
//! 1e-12 m on the noiseless pose) while every remaining degree of freedom is persistently
//! excited (paper V): a multi-sine excitation over the scenario's modes is projected onto
//! the tangent space of the contact manifold and then onto the manifold itself by
//! Gauss–Newton on the six pose parameters. No vertex ever penetrates a face
//! ([`SimError::Penetration`] otherwise). Before a contact is gained its vertex
//! approaches its face; after a contact is lost its vertex moves away.
//!
//! The wrench (eqs. 3 and 9) is the sum over the contacts of a normal force `φ_i n_i`
//! (`φ_i > 0`, smoothly varying per contact) and a Coulomb friction force opposing the
//! sliding velocity of the contact point with a smooth saturation,
//! `−μ φ_i tanh(|v_t| / v₀) v_t / |v_t|`, expressed in `{g}` about the gripper origin:
//! `f_g = Rᵀ f_w`, `m = p × f_g`. Transients add an impact wrench. Measurement noise
//! follows the crate's conventions (`Pose::perturbed` for the pose).
//!
//! Everything is deterministic given the seed: the excitation phases, force profiles and
//! impacts come from one ChaCha8 stream, the measurement noise from another.

mod kinematics;
mod run;
mod scenarios;

use crate::geometry::{Pose, Sample};
use serde::{Deserialize, Serialize};

pub use run::simulate;
pub use scenarios::{scenario, scenario_names};

/// Standard deviations of the measurement noise, per axis.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Noise {
    /// Force (N).
    pub force: f64,
    /// Torque (N·m).
    pub torque: f64,
    /// Position (m), in `{w}`.
    pub position: f64,
    /// Orientation (rad), a small rotation vector in `{g}`.
    pub orientation: f64,
}

impl Default for Noise {
    /// The paper's sensor (V-A): 0.1 N, 0.01 N·m, 0.1 mm, 0.5 mrad.
    fn default() -> Self {
        Noise {
            force: 0.1,
            torque: 0.01,
            position: 1e-4,
            orientation: 5e-4,
        }
    }
}

impl Noise {
    /// As the filter's noise model (diagonal covariances).
    pub fn model(&self) -> crate::filter::NoiseModel {
        crate::filter::NoiseModel::from_std(
            self.position,
            self.orientation,
            self.force,
            self.torque,
        )
    }

    /// No noise at all: the measured samples equal the ground truth.
    pub fn zero() -> Self {
        Noise {
            force: 0.0,
            torque: 0.0,
            position: 0.0,
            orientation: 0.0,
        }
    }
}

/// A named point (an object vertex in `{g}`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NamedPoint {
    /// Identifier, e.g. `v1`.
    pub id: String,
    /// Position (m).
    pub position: [f64; 3],
}

/// A face of the object, by its vertices (any order; they must be coplanar).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectFace {
    /// Identifier, e.g. `bottom`.
    pub id: String,
    /// Vertex ids.
    pub vertices: Vec<String>,
}

/// The convex polyhedral object held in the gripper.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Object {
    /// Name, e.g. `cube`.
    pub name: String,
    /// Vertices in `{g}`.
    pub vertices: Vec<NamedPoint>,
    /// Faces (used for the ground truth only).
    pub faces: Vec<ObjectFace>,
}

/// A planar environment face `n · x = offset` in `{w}`, `n` pointing into free space.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NamedPlane {
    /// Identifier, e.g. `f1`.
    pub id: String,
    /// Normal (normalised by the simulator).
    pub normal: [f64; 3],
    /// Offset (m), for the normal as given (scaled with it on normalisation).
    pub offset: f64,
}

/// One scripted vertex-face contact.
#[derive(Clone, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct ContactSpec {
    /// Object vertex id.
    pub vertex: String,
    /// Environment face id.
    pub face: String,
}

/// A pose given as a rotation vector (rad, `{w}`) and a translation (m).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PoseSpec {
    /// Rotation vector of `R` (`R = exp([rotation]×)`).
    pub rotation: [f64; 3],
    /// Translation `t`.
    pub translation: [f64; 3],
}

impl PoseSpec {
    /// The pose.
    pub fn pose(&self) -> Pose {
        let w = nalgebra::Vector3::from(self.rotation);
        Pose {
            r: crate::geometry::exp_so3(&w),
            t: nalgebra::Vector3::from(self.translation),
        }
    }

    /// The spec of a pose.
    pub fn from_pose(p: &Pose) -> Self {
        let w = kinematics::log_rot(&p.r);
        PoseSpec {
            rotation: [w[0], w[1], w[2]],
            translation: [p.t[0], p.t[1], p.t[2]],
        }
    }
}

/// Kind of an excitation mode.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum ModeKind {
    /// A rotation about `axis` through the centroid of the CF's contact points.
    Rotation,
    /// A translation along `axis`.
    Translation,
}

/// One excitation mode of a contact step. The simulator projects it onto the free
/// directions of the CF, so a mode may have a constrained component.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Mode {
    /// Rotation or translation.
    pub kind: ModeKind,
    /// Axis in `{w}` (normalised by the simulator).
    pub axis: [f64; 3],
    /// Peak amplitude (rad or m).
    pub amplitude: f64,
}

/// A step of the script. Each step starts with `transient` samples (an impact
/// disturbance where a contact is gained or lost), then `samples` regular samples.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Step {
    /// Free-space motion, from the end of the previous step to the base pose of the next.
    Free {
        /// Transient samples at the start (after a contact loss).
        transient: usize,
        /// Free-space samples.
        samples: usize,
        /// Clearance motion (m, `{w}`): for a first step the start pose is the next
        /// base lifted by it, for a last step the end pose, else a bump on the way.
        lift: [f64; 3],
        /// Rotation vector (rad, `{w}`) added to the start pose of a first step.
        turn: [f64; 3],
        /// Peak impact force (N) during the transient.
        impact: f64,
    },
    /// A contact formation held while its free directions are excited.
    Contact {
        /// Formation name, e.g. `v-f`, `e-f`, `f-f+v-f`.
        formation: String,
        /// The contacts that hold (and carry force) throughout the step.
        contacts: Vec<ContactSpec>,
        /// Transient samples at the start (after a contact gain or loss).
        transient: usize,
        /// Contact samples after the transient.
        samples: usize,
        /// Nominal base pose; projected onto the contact manifold by the simulator.
        base: PoseSpec,
        /// Excitation modes.
        excitation: Vec<Mode>,
        /// Peak impact force (N) during the transient.
        impact: f64,
    },
}

impl Step {
    /// Transient samples at the start of the step.
    pub fn transient(&self) -> usize {
        match self {
            Step::Free { transient, .. } | Step::Contact { transient, .. } => *transient,
        }
    }

    /// Regular samples of the step (after the transient).
    pub fn samples(&self) -> usize {
        match self {
            Step::Free { samples, .. } | Step::Contact { samples, .. } => *samples,
        }
    }

    /// The scripted contacts (empty in free space).
    pub fn contacts(&self) -> &[ContactSpec] {
        match self {
            Step::Free { .. } => &[],
            Step::Contact { contacts, .. } => contacts,
        }
    }

    /// The formation name (`free` in free space).
    pub fn formation(&self) -> &str {
        match self {
            Step::Free { .. } => "free",
            Step::Contact { formation, .. } => formation,
        }
    }
}

/// Normal-force profile: each contact gets `φ(t) = m + s (0.8 sin(2πt/T₁ + a) + 0.2 sin(2πt/T₂ + b))`
/// with `m` within ±10 % of `mean`, `T₁` within ±20 % of `period`, `T₂ ≈ 0.41 T₁`, and
/// seed-dependent phases.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ForceProfile {
    /// Mean normal force (N).
    pub mean: f64,
    /// Swing (N); `0.9 mean − swing` must stay positive.
    pub swing: f64,
    /// Main period (s).
    pub period: f64,
}

impl Default for ForceProfile {
    fn default() -> Self {
        ForceProfile {
            mean: 28.0,
            swing: 11.0,
            period: 24.0,
        }
    }
}

/// A complete simulated demonstration set-up.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Scenario {
    /// Scenario name.
    pub name: String,
    /// One-line description.
    pub description: String,
    /// Sample rate (Hz).
    pub rate_hz: f64,
    /// The object in the gripper.
    pub object: Object,
    /// Environment faces.
    pub faces: Vec<NamedPlane>,
    /// The script.
    pub script: Vec<Step>,
    /// Measurement noise.
    pub noise: Noise,
    /// Coulomb friction coefficient `μ` at every contact.
    pub friction: f64,
    /// Sliding speed (m/s) at which friction reaches `tanh(1) ≈ 76 %` of `μ φ`.
    pub friction_velocity: f64,
    /// Normal-force profile.
    pub force: ForceProfile,
}

impl Scenario {
    /// Total number of samples of the script.
    pub fn total_samples(&self) -> usize {
        self.script
            .iter()
            .map(|s| s.transient() + s.samples())
            .sum()
    }

    /// The same scenario with another noise model.
    pub fn with_noise(mut self, noise: Noise) -> Self {
        self.noise = noise;
        self
    }

    /// The same scenario sampled at `rate_hz`: the same motion, forces and impacts in
    /// time. Every boundary of the script (a step's start, the end of its transient)
    /// moves to the nearest sample at the new rate, so the timing does not drift over
    /// the steps; a part that had samples keeps at least one. An error for a rate that
    /// is not a positive number.
    pub fn at_rate(mut self, rate_hz: f64) -> Result<Self, SimError> {
        if !(rate_hz.is_finite() && rate_hz > 0.0) {
            return Err(SimError::InvalidRate { rate_hz });
        }
        let f = rate_hz / self.rate_hz;
        // Old and new cumulative sample positions.
        let (mut old, mut new) = (0usize, 0usize);
        let mut to = |n: usize| -> usize {
            old += n;
            let at = ((old as f64 * f).round() as usize).max(new + usize::from(n > 0));
            let len = at - new;
            new = at;
            len
        };
        for st in &mut self.script {
            match st {
                Step::Free {
                    transient, samples, ..
                }
                | Step::Contact {
                    transient, samples, ..
                } => {
                    *transient = to(*transient);
                    *samples = to(*samples);
                }
            }
        }
        self.rate_hz = rate_hz;
        Ok(self)
    }

    /// The same scenario with another friction coefficient.
    pub fn with_friction(mut self, mu: f64) -> Self {
        self.friction = mu;
        self
    }
}

/// Errors of the simulator. Each names the offending item and how to fix it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// The sample rate is not a positive finite number.
    #[error("sample rate {rate_hz} Hz is invalid: give a positive finite rate")]
    InvalidRate {
        /// The rate given.
        rate_hz: f64,
    },
    /// The script has no steps.
    #[error("the script of scenario `{scenario}` is empty: add at least one step")]
    EmptyScript {
        /// Scenario name.
        scenario: String,
    },
    /// A step has no samples.
    #[error("step {step} has no samples: give it `samples > 0`")]
    EmptyStep {
        /// Step index.
        step: usize,
    },
    /// A contact names a vertex the object does not have.
    #[error("step {step} names vertex `{vertex}`, which the object does not have")]
    UnknownVertex {
        /// Step index.
        step: usize,
        /// The vertex id.
        vertex: String,
    },
    /// A contact names a face the environment does not have.
    #[error("step {step} names face `{face}`, which the environment does not have")]
    UnknownFace {
        /// Step index.
        step: usize,
        /// The face id.
        face: String,
    },
    /// A face normal is zero or not finite.
    #[error("face `{face}` has a zero or non-finite normal: give a unit normal into free space")]
    DegenerateFace {
        /// The face id.
        face: String,
    },
    /// The object has no vertices or a non-finite vertex.
    #[error("object `{object}` has no vertices or a non-finite one")]
    DegenerateObject {
        /// The object name.
        object: String,
    },
    /// A noise standard deviation is negative or not finite.
    #[error("noise `{field}` = {value} is invalid: give a finite standard deviation >= 0")]
    InvalidNoise {
        /// Field name.
        field: &'static str,
        /// The value given.
        value: f64,
    },
    /// Friction parameters are negative or not finite.
    #[error("friction mu = {mu}, v0 = {v0} m/s is invalid: give mu >= 0 and v0 > 0")]
    InvalidFriction {
        /// Coefficient.
        mu: f64,
        /// Saturation speed.
        v0: f64,
    },
    /// The normal-force profile could reach zero.
    #[error("force profile mean {mean} N, swing {swing} N, period {period} s can reach φ <= 0: keep 0.9 mean > swing and a positive period")]
    InvalidForce {
        /// Mean.
        mean: f64,
        /// Swing.
        swing: f64,
        /// Period.
        period: f64,
    },
    /// An excitation mode has a zero or non-finite axis or amplitude.
    #[error("step {step}, excitation mode {mode}: zero or non-finite axis or amplitude")]
    InvalidMode {
        /// Step index.
        step: usize,
        /// Mode index.
        mode: usize,
    },
    /// A step is too short for its entry, excitation and exit phases.
    #[error(
        "step {step} lasts {seconds:.2} s, too short for its transient and motion: lengthen it"
    )]
    StepTooShort {
        /// Step index.
        step: usize,
        /// Duration (s).
        seconds: f64,
    },
    /// The contacts of a step cannot all hold at once near its base pose.
    #[error("step {step}: the contacts cannot hold at once near the base pose (residual {residual:.3e} m): fix the base pose or the contacts")]
    Unreachable {
        /// Step index.
        step: usize,
        /// Residual reached.
        residual: f64,
    },
    /// The projection onto the contact manifold failed at a sample.
    #[error("step {step}, sample {sample}: projection onto the contacts failed (residual {residual:.3e} m): reduce the excitation")]
    ProjectionFailed {
        /// Step index.
        step: usize,
        /// Sample index.
        sample: usize,
        /// Residual reached.
        residual: f64,
    },
    /// A vertex penetrated a face.
    #[error("step {step}, sample {sample}: vertex `{vertex}` is {depth:.3e} m inside face `{face}`: reduce the excitation or move the base pose")]
    Penetration {
        /// Step index.
        step: usize,
        /// Sample index.
        sample: usize,
        /// Vertex id.
        vertex: String,
        /// Face id.
        face: String,
        /// Penetration depth (m, positive).
        depth: f64,
    },
}

/// Kind of a ground-truth segment.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SegmentKind {
    /// No contact.
    Free,
    /// A contact formation, no disturbance.
    Contact,
    /// Impact disturbance after a gain or a loss; the contacts listed already hold.
    Transient,
}

/// A contact of a ground-truth segment.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct TruthContact {
    /// Object vertex id.
    pub vertex: String,
    /// Environment face id.
    pub face: String,
}

/// A ground-truth segment: samples `start..=end` share kind and contacts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TruthSegment {
    /// First sample index.
    pub start: usize,
    /// Last sample index (inclusive).
    pub end: usize,
    /// Kind.
    pub kind: SegmentKind,
    /// Formation name (`free` without contacts; a transient carries the formation it enters).
    pub formation: String,
    /// Contacts holding on every sample of the segment (the force-carrying ones).
    pub contacts: Vec<TruthContact>,
    /// Index of the script step the segment belongs to.
    pub step: usize,
}

impl TruthSegment {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.end + 1 - self.start
    }

    /// Whether the segment is empty (never, by construction).
    pub fn is_empty(&self) -> bool {
        self.end < self.start
    }

    /// Sample index range.
    pub fn range(&self) -> std::ops::RangeInclusive<usize> {
        self.start..=self.end
    }
}

/// An environment face of the ground truth, in `{w}`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TruthFace {
    /// Identifier.
    pub id: String,
    /// Unit normal into free space.
    pub normal: [f64; 3],
    /// Offset (m): `normal · x = offset`.
    pub offset: f64,
}

/// An object vertex of the ground truth, in `{g}`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TruthVertex {
    /// Identifier.
    pub id: String,
    /// Position (m).
    pub position: [f64; 3],
}

/// An object face of the ground truth, in `{g}`, outward unit normal.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TruthObjectFace {
    /// Identifier.
    pub id: String,
    /// Vertex ids.
    pub vertices: Vec<String>,
    /// Unit normal out of the object.
    pub normal: [f64; 3],
    /// Offset (m).
    pub offset: f64,
}

/// Everything the simulator knows: geometry, segmentation and the noiseless signals.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Truth {
    /// Scenario name.
    pub scenario: String,
    /// Seed.
    pub seed: u64,
    /// Sample rate (Hz).
    pub rate_hz: f64,
    /// Friction coefficient.
    pub friction: f64,
    /// Friction saturation speed (m/s).
    pub friction_velocity: f64,
    /// Noise standard deviations used.
    pub noise: Noise,
    /// Environment faces `{w}`.
    pub faces: Vec<TruthFace>,
    /// Object vertices `{g}`.
    pub vertices: Vec<TruthVertex>,
    /// Object faces `{g}`.
    pub object_faces: Vec<TruthObjectFace>,
    /// Segments, in order, covering every sample.
    pub segments: Vec<TruthSegment>,
    /// Noiseless poses, one per sample.
    #[serde(serialize_with = "serialize_poses")]
    pub poses: Vec<Pose>,
    /// Noiseless wrenches `[f; m]` in `{g}`, one per sample.
    pub wrenches: Vec<[f64; 6]>,
    /// Normal force `φ_i` per sample, per contact of the sample's segment (in order).
    pub normal_forces: Vec<Vec<f64>>,
    /// Friction force (N, `{w}`) per sample, per contact of the sample's segment.
    pub friction_forces: Vec<Vec<[f64; 3]>>,
    /// Impact disturbance wrench (`{g}`, about the gripper origin) per sample.
    pub disturbances: Vec<[f64; 6]>,
}

fn serialize_poses<S: serde::Serializer>(poses: &[Pose], s: S) -> Result<S::Ok, S::Error> {
    use serde::ser::SerializeSeq;
    #[derive(Serialize)]
    struct P {
        t: [f64; 3],
        q: [f64; 4],
    }
    let mut seq = s.serialize_seq(Some(poses.len()))?;
    for p in poses {
        seq.serialize_element(&P {
            t: [p.t[0], p.t[1], p.t[2]],
            q: p.wxyz(),
        })?;
    }
    seq.end()
}

impl Truth {
    /// The segment containing sample `i`.
    pub fn segment_at(&self, i: usize) -> Option<&TruthSegment> {
        self.segments.iter().find(|s| s.start <= i && i <= s.end)
    }

    /// The contact segments, in order.
    pub fn contact_segments(&self) -> impl Iterator<Item = &TruthSegment> {
        self.segments
            .iter()
            .filter(|s| s.kind == SegmentKind::Contact)
    }

    /// Sample indices where the contact set changes (a gain or a loss happens exactly
    /// there: the first sample with the new contact set).
    pub fn transitions(&self) -> Vec<usize> {
        self.segments
            .windows(2)
            .filter(|w| w[0].contacts != w[1].contacts)
            .map(|w| w[1].start)
            .collect()
    }

    /// The first sample after the transient that begins at sample `t` (the start of
    /// the first non-transient segment from `t` on; `t` itself if there is none).
    pub fn settled(&self, t: usize) -> usize {
        self.segments
            .iter()
            .find(|g| g.start >= t && g.kind != SegmentKind::Transient)
            .map_or(t, |g| g.start)
    }

    /// An environment face by id.
    pub fn face(&self, id: &str) -> Option<&TruthFace> {
        self.faces.iter().find(|f| f.id == id)
    }

    /// An object vertex by id.
    pub fn vertex(&self, id: &str) -> Option<&TruthVertex> {
        self.vertices.iter().find(|v| v.id == id)
    }
}

/// A simulated demonstration with its ground truth.
#[derive(Clone, Debug, PartialEq)]
pub struct Simulation {
    /// Measured samples (noisy).
    pub samples: Vec<Sample>,
    /// Ground truth.
    pub truth: Truth,
}

impl Simulation {
    /// The ground-truth segments.
    pub fn true_segments(&self) -> &[TruthSegment] {
        &self.truth.segments
    }

    /// The measured samples of a segment.
    pub fn segment_samples(&self, seg: &TruthSegment) -> &[Sample] {
        &self.samples[seg.start..=seg.end]
    }
}
