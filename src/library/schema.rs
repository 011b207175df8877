//! The RON schema of a hypothesis library (what a library file says, before any
//! name is resolved). Every string is [`Spanned`] so that semantic errors point at it.
//!
//! A library file is one `Library(...)` value; see `library/polyhedral.ron` for a
//! complete, commented example and the crate README for the language.

use super::span::Spanned;
use serde::Deserialize;

/// A string with its location.
pub type Text = Spanned<String>;

/// The whole file.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, rename = "Library")]
pub struct LibraryFile {
    /// Library name (reported in model files).
    pub name: Text,
    /// Library version (free-form, e.g. `"1.0.0"`).
    pub version: Text,
    /// What the library is for.
    #[serde(default)]
    pub description: Option<Text>,
    /// The feature kinds: their parameters, frame, parts and members (II-A).
    pub features: Vec<KindDecl>,
    /// The elementary contact types used (II-B…II-E): `v-f`, `f-v`, `e-e`.
    pub contact_types: Vec<ContactTypeDecl>,
    /// Named assumptions hypotheses may rely on (e.g. "box: object edges parallel to
    /// the gripper axes").
    #[serde(default)]
    pub assumptions: Vec<AssumptionDecl>,
    /// Name of the template with no contacts (default `"free"`).
    #[serde(default)]
    pub free: Option<Text>,
    /// Contact formation templates (II-E) with their reduction hypotheses (II-F).
    pub templates: Vec<TemplateDecl>,
    /// Allowed transitions (gain, loss, false alarm) with the hypotheses proposed
    /// after them (Table I, TR_i).
    #[serde(default)]
    pub transitions: Vec<TransitionDecl>,
    /// Prior settings (V-A); every field defaults to the paper's value.
    #[serde(default)]
    pub priors: PriorsDecl,
    /// Statistical settings (V-C); every field defaults to the paper's value.
    #[serde(default)]
    pub stats: StatsDecl,
}

/// Which body a feature belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
pub enum Side {
    /// The manipulated object (moves with `{g}`).
    Object,
    /// The environment (static in `{w}`).
    Environment,
}

/// A feature kind.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KindDecl {
    /// Kind name (`vertex`, `face`, `edge`, ...).
    pub name: Text,
    /// Collection name used by quantifiers (`for j in vertices`); default name + "s".
    #[serde(default)]
    pub plural: Option<Text>,
    /// Object or environment.
    pub side: Side,
    /// Frame of the kind's vectors: `"g"` or `"w"`.
    pub frame: Text,
    /// Primitive parameters in state-block order (`["px", "py", "pz"]`); empty for a
    /// kind derived from parts.
    #[serde(default)]
    pub params: Vec<Text>,
    /// Parts of a derived kind: `("a", "vertex")`.
    #[serde(default)]
    pub parts: Vec<PartDecl>,
    /// Members usable as `feature.member`.
    #[serde(default)]
    pub members: Vec<MemberDecl>,
    /// Normalisation constraint of the non-minimal parametrisation (e.g.
    /// `"n == n"`-style expression `"a*a + b*b + c*c == 1"` over the parameters);
    /// not counted as a reduction.
    #[serde(default)]
    pub normalisation: Option<Text>,
}

/// `(name, kind)` pair: a part of a derived kind, or a role of a contact type.
#[derive(Clone, Debug, Deserialize)]
pub struct PartDecl(pub Text, pub Text);

/// A member of a kind.
#[derive(Clone, Debug, Deserialize)]
pub enum MemberDecl {
    /// `Param("x", "px")`: one scalar parameter.
    Param(Text, Text),
    /// `Vec3("p", ["px", "py", "pz"])`: three parameters as a vector in the kind's frame.
    Vec3(Text, Vec<Text>),
    /// `Derived("dir", "b.p - a.p")`: an expression over parts and other members.
    Derived(Text, Text),
}

impl MemberDecl {
    /// The member's name.
    pub fn name(&self) -> &Text {
        match self {
            MemberDecl::Param(n, _) | MemberDecl::Vec3(n, _) | MemberDecl::Derived(n, _) => n,
        }
    }
}

/// An elementary contact type.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactTypeDecl {
    /// `v-f`, `f-v` or `e-e` (see [`crate::model::EcKind`]).
    pub name: Text,
    /// Its roles in state-block order: `[("vertex", "vertex"), ("face", "face")]`.
    pub roles: Vec<PartDecl>,
}

/// A named assumption.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AssumptionDecl {
    /// Short name referenced by hypotheses (`box`).
    pub name: Text,
    /// What is assumed.
    pub text: Text,
}

/// A contact formation template.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TemplateDecl {
    /// Template name.
    pub name: Text,
    /// What the CF is.
    #[serde(default)]
    pub description: Option<Text>,
    /// Its ECs, in state-block order.
    pub contacts: Vec<ContactDecl>,
    /// Reduction hypotheses (II-F; Table I, F_i).
    #[serde(default)]
    pub hypotheses: Vec<HypothesisDecl>,
}

/// One EC of a template.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactDecl {
    /// Contact type name (`v-f`).
    #[serde(rename = "type")]
    pub ty: Text,
    /// Feature role names, one per role of the type, in its order: `["v1", "f1"]`.
    pub features: Vec<Text>,
}

/// A hypothesis: a named constraint set over a template's roles.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HypothesisDecl {
    /// Short name (`F1-H1`).
    pub name: Text,
    /// Human description (the Table I text).
    #[serde(default)]
    pub description: Option<Text>,
    /// Instance name pattern with `{var}` placeholders for quantifier variables
    /// (`"v2 = {j}"`); default `name[var=value, ...]`.
    #[serde(default)]
    pub label: Option<Text>,
    /// Hypotheses assumed already selected when this one is proposed
    /// (`"edge_face/F1-H1"`, or a name in the same template). Used for the
    /// compile-time analysis (parameter counts, consistency, redundancy).
    #[serde(default)]
    pub given: Vec<Text>,
    /// Quantifiers: `"j in vertices"` (existing features of a kind) or
    /// `"a in [ex, ey, ez]"` (constants, expanded at compile time).
    #[serde(default, rename = "for")]
    pub quantifiers: Vec<Text>,
    /// Constraint expressions (each `lhs == rhs`, possibly joined by `&&`).
    #[serde(default)]
    pub constraints: Vec<Text>,
    /// Derived features created when the hypothesis is selected.
    #[serde(default)]
    pub creates: Vec<CreateDecl>,
    /// Declared parameter count (checked against the compiled one).
    #[serde(default)]
    pub params: Option<Spanned<usize>>,
    /// Names of the assumptions it relies on.
    #[serde(default)]
    pub assumptions: Vec<Text>,
}

/// A derived feature created by a hypothesis: `(kind: "edge", parts: ["v1", "v2"])`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CreateDecl {
    /// Kind of the new feature (a kind with parts).
    pub kind: Text,
    /// Display name hint (`e1`); the engine assigns model ids.
    #[serde(default)]
    pub name: Option<Text>,
    /// Features (roles or quantifier variables) filling the kind's parts, in order.
    pub parts: Vec<Text>,
}

/// Kind of a transition.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Hash, PartialOrd, Ord)]
pub enum TransitionKind {
    /// One EC more.
    Gain,
    /// One EC less.
    Loss,
    /// Same CF (the SNIS detection was a false alarm).
    FalseAlarm,
}

/// An allowed transition.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TransitionDecl {
    /// Gain, Loss or FalseAlarm.
    pub kind: TransitionKind,
    /// Source template (`"*"` with FalseAlarm: every template).
    pub from: Text,
    /// Target template (omit for FalseAlarm).
    #[serde(default)]
    pub to: Option<Text>,
    /// Gain: a feature role of the target naming the new contact (default: its last).
    #[serde(default)]
    pub new: Option<Text>,
    /// Loss: a feature role of the source naming the dropped contact (default: any
    /// contact, one graph edge each).
    #[serde(default)]
    pub lost: Option<Text>,
    /// Hypotheses proposed after the transition, over the target's roles (Table I,
    /// TR_i).
    #[serde(default)]
    pub propose: Vec<HypothesisDecl>,
}

/// Priors (V-A). Lengths scale with `length_scale` `l`.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PriorsDecl {
    /// `l` in metres (default 0.25).
    #[serde(default)]
    pub length_scale: Option<f64>,
    /// `σ_p / l` (default 1).
    #[serde(default)]
    pub sigma_p_per_l: Option<f64>,
    /// `σ_a = σ_b = σ_c` (default 2).
    #[serde(default)]
    pub sigma_abc: Option<f64>,
    /// `σ_d² / l²` (default 5).
    #[serde(default)]
    pub var_d_per_l2: Option<f64>,
    /// Factor on the measured pose standard deviations (default 5).
    #[serde(default)]
    pub pose_std_factor: Option<f64>,
    /// Factor on the measured wrench standard deviations (default 50).
    #[serde(default)]
    pub wrench_std_factor: Option<f64>,
}

/// Statistical settings (III-C, III-D, IV-A; values of V-C).
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StatsDecl {
    /// SNIS window `m` (default 6).
    #[serde(default)]
    pub snis_window: Option<usize>,
    /// SNIS tail probability (default 0.005).
    #[serde(default)]
    pub snis_boundary: Option<f64>,
    /// Transient window `n_c` (default 6).
    #[serde(default)]
    pub transient_window: Option<usize>,
    /// Transient boundary (default 0.60).
    #[serde(default)]
    pub transient_boundary: Option<f64>,
    /// Samples of evidence accumulated before a decision (default 20).
    #[serde(default)]
    pub evidence_window: Option<usize>,
    /// Sampling rate (Hz) the windows, boundaries and noise factors are set for
    /// (default 10, the paper's). A faster demonstration is folded back to it.
    #[serde(default)]
    pub rate_hz: Option<f64>,
}
