//! What the pipeline produces: the CF sequence, the feature model with covariances,
//! the evidence, and per-sample traces (the output schema of `polyfeat run`).

use serde::Serialize;
use std::collections::BTreeMap;

/// An environment face in `{w}`: `normal · x = offset`, unit normal into free space.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct FaceReport {
    /// Feature id (`f1`).
    pub id: String,
    /// Unit normal.
    pub normal: [f64; 3],
    /// Offset (m).
    pub offset: f64,
    /// Covariance of `(a, b, c, d)` (4 × 4).
    pub covariance: Vec<Vec<f64>>,
}

/// An object vertex in `{g}` (m).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct VertexReport {
    /// Feature id (`v1`).
    pub id: String,
    /// Position in `{g}`.
    pub position: [f64; 3],
    /// Covariance (3 × 3).
    pub covariance: Vec<Vec<f64>>,
}

/// An object edge between two vertices.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct EdgeReport {
    /// Feature id (`e1`).
    pub id: String,
    /// Its two vertices.
    pub vertices: [String; 2],
    /// Unit direction in `{g}` (from the first vertex to the second).
    pub direction: [f64; 3],
}

/// An object face through vertices, in `{g}`.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct ObjectFaceReport {
    /// Feature id.
    pub id: String,
    /// Its vertices.
    pub vertices: Vec<String>,
    /// Unit normal in `{g}` (zero if fewer than three distinct vertices are known).
    pub normal: [f64; 3],
    /// Offset (m).
    pub offset: f64,
}

/// One elementary contact of a segment, named after reduction.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct ContactReport {
    /// EC type (`v-f`).
    #[serde(rename = "type")]
    pub ty: String,
    /// Object vertex id (v-f) or first feature.
    pub vertex: String,
    /// Environment face id (v-f) or second feature.
    pub face: String,
}

/// Faces and vertices as estimated at the end of a segment.
#[derive(Clone, Debug, Serialize, PartialEq, Default)]
pub struct FeatureSet {
    /// Environment faces.
    pub environment_faces: Vec<FaceReport>,
    /// Object vertices.
    pub object_vertices: Vec<VertexReport>,
}

/// Kind of a segment.
#[derive(Clone, Copy, Debug, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum SegmentKind {
    /// No contact.
    Free,
    /// A contact formation.
    Contact,
    /// A transient between CFs (estimates frozen).
    Transient,
}

/// A segment of the demonstration.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct SegmentReport {
    /// First sample (inclusive).
    pub start: usize,
    /// Last sample (inclusive).
    pub end: usize,
    /// Free, contact or transient.
    pub kind: SegmentKind,
    /// CF template name.
    pub formation: String,
    /// Selected hypothesis (reduced model) name.
    pub hypothesis: String,
    /// The library's assumptions the model rests on: those of every hypothesis in
    /// force (this CF's and the earlier ones' it keeps), sorted; `polyfeat run
    /// --without-assumption NAME` leaves out the hypotheses that rely on one.
    pub assumptions: Vec<String>,
    /// Parameter count of the selected model.
    pub parameters: usize,
    /// The ECs, named after reduction.
    pub contacts: Vec<ContactReport>,
    /// Log evidence of every model compared at the CF's last comparison, all over the
    /// same data (the reductions of a primitive model that trailed the best by more
    /// than `EngineConfig::primitive_margin` are not compared, and not listed).
    pub log_evidence: BTreeMap<String, f64>,
    /// Features at the end of the segment (contact segments).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub features: Option<FeatureSet>,
}

/// A decision taken by the engine (transition, hypothesis selection, switch).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct DecisionReport {
    /// Sample at which it was taken.
    pub sample: usize,
    /// `transition`, `false-alarm`, `primitive`, `reduction`, `switch`, `restart` (a
    /// gained contact started again, [`crate::engine::EngineConfig::restart_refused_retractions`]).
    pub what: String,
    /// Human-readable detail (`v-f → e-f (gain)`, `H1: v2 on e1`).
    pub detail: String,
}

/// The whole result.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct ModelReport {
    /// Library name.
    pub library: String,
    /// Number of samples processed.
    pub samples: usize,
    /// The CF sequence.
    pub segments: Vec<SegmentReport>,
    /// Environment faces (`{w}`).
    pub environment_faces: Vec<FaceReport>,
    /// Object vertices (`{g}`).
    pub object_vertices: Vec<VertexReport>,
    /// Object edges.
    pub object_edges: Vec<EdgeReport>,
    /// Object faces.
    pub object_faces: Vec<ObjectFaceReport>,
    /// Decisions in order (transitions, false alarms, selections, switches).
    pub decisions: Vec<DecisionReport>,
}

/// One row of the force decomposition (eq. 30).
#[derive(Clone, Debug, PartialEq)]
pub struct DecompositionRow {
    /// Time (s).
    pub t: f64,
    /// Segment index.
    pub segment: usize,
    /// `φ_i` per EC.
    pub phi: Vec<f64>,
    /// Standard deviation of each `φ_i`.
    pub phi_std: Vec<f64>,
    /// `‖w − G φ‖` force part (N).
    pub residual_force: f64,
    /// `‖w − G φ‖` moment part (N·m).
    pub residual_moment: f64,
}

impl DecompositionRow {
    /// A sample with no decomposition (a transient, or not yet decided).
    pub fn empty(t: f64) -> Self {
        DecompositionRow {
            t,
            segment: usize::MAX,
            phi: vec![],
            phi_std: vec![],
            residual_force: f64::NAN,
            residual_moment: f64::NAN,
        }
    }

    /// The decomposition (eq. 30) of one NMSKF update, in segment `segment`.
    pub fn from_update(t: f64, segment: usize, info: &crate::filter::nmskf::UpdateInfo) -> Self {
        DecompositionRow {
            t,
            segment,
            phi: info.phi.clone(),
            phi_std: info.phi_std.clone(),
            residual_force: info.residual[0],
            residual_moment: info.residual[1],
        }
    }
}

/// One row of the consistency trace (what Fig. 4 shows).
#[derive(Clone, Debug, PartialEq)]
pub struct TraceRow {
    /// Time (s).
    pub t: f64,
    /// NIS of the sample (NaN when not updated).
    pub nis: f64,
    /// SNIS (eq. 23).
    pub snis: f64,
    /// SNIS boundary.
    pub snis_boundary: f64,
    /// Transient statistic (eq. 24).
    pub transient: f64,
    /// Its boundary.
    pub transient_boundary: f64,
}

/// Everything one run produces.
#[derive(Clone, Debug)]
pub struct RunOutput {
    /// The model (model.json).
    pub model: ModelReport,
    /// Per-sample decomposition (phi.csv).
    pub decomposition: Vec<DecompositionRow>,
    /// Per-sample trace (trace.csv).
    pub trace: Vec<TraceRow>,
    /// The demonstration's sampling rate (Hz, from its median interval).
    pub rate_hz: Option<f64>,
    /// The settings the run used: the configuration given, folded back to its
    /// reference rate for a faster demonstration
    /// ([`EngineConfig::at_rate`](crate::engine::EngineConfig::at_rate)).
    pub settings: crate::engine::EngineConfig,
}

/// How much the measured wrench scatters in a free-space segment: there it is the
/// sensor's noise alone (the object touches nothing), to compare with the noise the
/// filter was told.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FreeScatter {
    /// The segment's first and last sample (inclusive).
    pub start: usize,
    /// Last sample.
    pub end: usize,
    /// Standard deviation of the force (N) and torque (N·m), the largest over the three
    /// axes of each.
    pub force: f64,
    /// Torque (N·m).
    pub torque: f64,
}

/// The wrench scatter of the longest recognised free-space segment of at least
/// `min_len` samples ([`FreeScatter`]). Robust to slow drift and outliers: per axis the
/// median absolute sample-to-sample difference, `σ ≈ MAD(Δw) / (0.6745 √2)`.
pub fn free_space_scatter(
    model: &ModelReport,
    samples: &[crate::geometry::Sample],
    min_len: usize,
) -> Option<FreeScatter> {
    let seg = model
        .segments
        .iter()
        .filter(|s| s.kind == SegmentKind::Free && s.end < samples.len())
        .filter(|s| s.end + 1 >= s.start + min_len.max(3))
        .max_by_key(|s| s.end - s.start)?;
    let w = &samples[seg.start..=seg.end];
    let sd = |axis: usize| {
        let mut d: Vec<f64> = w
            .windows(2)
            .map(|p| (p[1].wrench[axis] - p[0].wrench[axis]).abs())
            .filter(|v| v.is_finite())
            .collect();
        if d.is_empty() {
            return 0.0;
        }
        crate::engine::noise::median(&mut d) / (0.674_489_75 * std::f64::consts::SQRT_2)
    };
    Some(FreeScatter {
        start: seg.start,
        end: seg.end,
        force: (0..3).map(sd).fold(0.0, f64::max),
        torque: (3..6).map(sd).fold(0.0, f64::max),
    })
}
