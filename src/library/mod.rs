//! The declarative hypothesis library (IV, Table I): a RON file declaring feature
//! kinds, elementary contact types, contact formation (CF) templates with their
//! reduction hypotheses (II-F), allowed transitions with the hypotheses proposed after
//! them, priors (V-A) and statistical settings (V-C).
//!
//! [`load_file`]/[`parse_source`] read and deserialize ([`schema`]); [`resolve`] turns
//! the schema into a name-resolved [`Library`], collecting every error with its span.
//! Expressions are checked by [`crate::compile`].
//!
//! # Diagnostic codes
//! `E000x` input (I/O, size, UTF-8, depth, RON syntax); `E01xx` names and structure
//! ([`LibraryError`]); `E02xx` graph, expressions and constraint analysis
//! ([`crate::compile::CompileError`]).

// Errors are cold and carry their full context for the diagnostics.
#![allow(clippy::result_large_err)]

mod error;
pub mod schema;
pub mod span;

pub use error::{LibraryError, Loc};
pub use schema::{LibraryFile, Side, Text, TransitionKind};
pub use span::Spanned;

use crate::diag::{did_you_mean, SourceFile};
use crate::expr::{builtin_constants, Binding, Frame, KindDef, Member, MemberDef};
use crate::model::EcKind;
use std::collections::BTreeMap;
use std::path::Path;

/// Limits applied while loading.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LoadOptions {
    /// Largest accepted file, in bytes.
    pub max_bytes: u64,
    /// Deepest accepted bracket nesting.
    pub max_depth: usize,
}

impl Default for LoadOptions {
    fn default() -> Self {
        LoadOptions {
            max_bytes: 1 << 20,
            max_depth: 32,
        }
    }
}

/// Most contacts in one template (bounds the constraint analysis).
pub const MAX_CONTACTS: usize = 12;
/// Most templates in one library.
pub const MAX_TEMPLATES: usize = 256;

/// Read a library file into a [`SourceFile`] (size bound and UTF-8 checked).
pub fn read_source(path: &Path, opts: &LoadOptions) -> Result<SourceFile, LibraryError> {
    let name = path.display().to_string();
    let io = |e| LibraryError::Io {
        path: name.clone(),
        source: e,
    };
    let meta = std::fs::metadata(path).map_err(io)?;
    if meta.is_dir() {
        return Err(LibraryError::Io {
            path: name.clone(),
            source: std::io::Error::other("is a directory"),
        });
    }
    if meta.len() > opts.max_bytes {
        return Err(LibraryError::TooLarge {
            size: meta.len(),
            limit: opts.max_bytes,
        });
    }
    use std::io::Read;
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .map_err(io)?
        .take(opts.max_bytes + 1)
        .read_to_end(&mut bytes)
        .map_err(io)?;
    source_from_bytes(&name, bytes, opts)
}

/// Wrap bytes as a [`SourceFile`] (size bound and UTF-8 checked).
pub fn source_from_bytes(
    name: &str,
    bytes: Vec<u8>,
    opts: &LoadOptions,
) -> Result<SourceFile, LibraryError> {
    if bytes.len() as u64 > opts.max_bytes {
        return Err(LibraryError::TooLarge {
            size: bytes.len() as u64,
            limit: opts.max_bytes,
        });
    }
    match String::from_utf8(bytes) {
        Ok(text) => Ok(SourceFile::new(name, text)),
        Err(e) => Err(LibraryError::NotUtf8 {
            offset: e.utf8_error().valid_up_to(),
        }),
    }
}

/// Deserialize a library source (depth bound, RON syntax and schema errors with
/// their position).
pub fn parse_source(src: &SourceFile, opts: &LoadOptions) -> Result<LibraryFile, LibraryError> {
    if src.text.len() as u64 > opts.max_bytes {
        return Err(LibraryError::TooLarge {
            size: src.text.len() as u64,
            limit: opts.max_bytes,
        });
    }
    let (_, over) = span::nesting_depth(&src.text, opts.max_depth);
    if let Some(at) = over {
        return Err(LibraryError::TooDeep {
            span: Some(at..at + 1),
            limit: opts.max_depth,
        });
    }
    let lits = span::scan_literals(&src.text);
    let ron_opts = ron::Options::default()
        .with_recursion_limit(opts.max_depth * 2 + 8)
        .with_default_extension(ron::extensions::Extensions::IMPLICIT_SOME);
    let parsed: Result<LibraryFile, ron::error::SpannedError> =
        span::with_literals(lits, || ron_opts.from_str(&src.text));
    parsed.map_err(|e| {
        let start = src.offset(e.span.start.line, e.span.start.col);
        let end = src.offset(e.span.end.line, e.span.end.col).max(start);
        let message = e.code.to_string();
        let help = syntax_help(&e.code);
        // RON reports the cursor after the token for most schema errors; show the
        // token itself.
        let span = if end > start {
            start..end
        } else {
            start..start + 1
        };
        LibraryError::Syntax {
            span: Some(span),
            message,
            help,
        }
    })
}

fn syntax_help(e: &ron::error::Error) -> Option<String> {
    use ron::error::Error as E;
    match e {
        E::NoSuchStructField {
            expected, found, ..
        } => {
            let s = did_you_mean(found, expected.iter().copied());
            Some(match s {
                Some(s) => format!("did you mean `{s}`? fields: {}", expected.join(", ")),
                None => format!("fields: {}", expected.join(", ")),
            })
        }
        E::MissingStructField { field, .. } => Some(format!("add `{field}: ...`")),
        E::NoSuchEnumVariant {
            expected, found, ..
        } => {
            let s = did_you_mean(found, expected.iter().copied());
            Some(match s {
                Some(s) => format!("did you mean `{s}`? variants: {}", expected.join(", ")),
                None => format!("variants: {}", expected.join(", ")),
            })
        }
        E::DuplicateStructField { field, .. } => Some(format!("remove one `{field}`")),
        _ => None,
    }
}

/// Read, deserialize and resolve a library file. I/O, size, UTF-8, depth and RON
/// errors come back alone (`Err`); name-resolution errors are all collected.
pub fn load_file(
    path: &Path,
    opts: &LoadOptions,
) -> Result<(SourceFile, Library, Vec<LibraryError>), LibraryError> {
    let src = read_source(path, opts)?;
    let file = parse_source(&src, opts)?;
    let (lib, errs) = resolve(&file, &src);
    Ok((src, lib, errs))
}

// ---------------------------------------------------------------------------
// Resolved model

/// Index of a template in [`Library::templates`].
pub type TemplateId = usize;
/// Index of a transition in [`Library::transitions`].
pub type TransitionId = usize;

/// A feature kind: the expression layer's [`KindDef`] plus library facts.
#[derive(Clone, Debug)]
pub struct Kind {
    /// The definition used by the expression checker.
    pub def: KindDef,
    /// Object or environment.
    pub side: Side,
    /// Collection name for quantifiers (`vertices`).
    pub plural: String,
    /// The normalisation constraint, if any (not counted as a reduction).
    pub normalisation: Option<Text>,
    /// The name in the file.
    pub span: Loc,
    /// The declaration had errors (dependent checks are skipped).
    pub broken: bool,
    /// Source of each derived member's definition (for error locations).
    pub derived_src: Vec<(String, Text)>,
}

impl Kind {
    /// Number of primitive parameters (0 for derived kinds).
    pub fn n_params(&self) -> usize {
        self.def.params.len()
    }
    /// True for kinds made of parts (edges, object faces).
    pub fn is_derived(&self) -> bool {
        self.def.params.is_empty() && !self.def.parts.is_empty()
    }
}

/// An elementary contact type.
#[derive(Clone, Debug)]
pub struct ContactType {
    /// The EC kind.
    pub ec: EcKind,
    /// Its roles: (role name, kind index), in block order.
    pub roles: Vec<(String, usize)>,
    /// Parameters in the EC's block.
    pub block_len: usize,
    /// The name in the file.
    pub span: Loc,
    /// The declaration had errors (dependent checks are skipped).
    pub broken: bool,
}

/// A named assumption.
#[derive(Clone, Debug)]
pub struct Assumption {
    /// Short name.
    pub name: String,
    /// What is assumed.
    pub text: String,
    /// The name in the file.
    pub span: Loc,
}

/// A feature role of a template (`v1`, `f1`).
#[derive(Clone, Debug)]
pub struct Role {
    /// The role name.
    pub name: String,
    /// Kind index.
    pub kind: usize,
    /// Contact index.
    pub contact: usize,
    /// Offset of its parameter block in the CF state.
    pub offset: usize,
    /// The name in the file.
    pub span: Loc,
}

/// One EC of a template.
#[derive(Clone, Debug)]
pub struct Contact {
    /// Contact type index.
    pub ty: usize,
    /// The EC kind.
    pub ec: EcKind,
    /// Role indices (into [`Template::roles`]), in the type's role order.
    pub roles: Vec<usize>,
    /// Offset of the EC's block in the CF state.
    pub offset: usize,
}

/// A CF template.
#[derive(Clone, Debug)]
pub struct Template {
    /// Name.
    pub name: String,
    /// Description.
    pub description: String,
    /// ECs in state order.
    pub contacts: Vec<Contact>,
    /// Feature roles in state order.
    pub roles: Vec<Role>,
    /// Reduction hypotheses.
    pub hypotheses: Vec<Hypothesis>,
    /// Primitive parameter count (3 per vertex + 4 per face ...).
    pub n_params: usize,
    /// The name in the file.
    pub span: Loc,
    /// Its contacts had errors (dependent checks are skipped).
    pub broken: bool,
}

impl Template {
    /// The role with this name.
    pub fn role(&self, name: &str) -> Option<usize> {
        self.roles.iter().position(|r| r.name == name)
    }
}

/// Where a quantifier variable ranges.
#[derive(Clone, Debug)]
pub enum Domain {
    /// Existing features of a kind (expanded when instantiated).
    Existing {
        /// Kind index.
        kind: usize,
    },
    /// Named constants (expanded at compile time).
    Constants(Vec<(String, Binding)>),
}

/// `var in domain`.
#[derive(Clone, Debug)]
pub struct Quantifier {
    /// The variable.
    pub var: String,
    /// Its range.
    pub domain: Domain,
    /// The quantifier string.
    pub span: Loc,
}

/// A derived feature created by a hypothesis.
#[derive(Clone, Debug)]
pub struct Create {
    /// Kind index (a kind with parts).
    pub kind: usize,
    /// Display name hint.
    pub name: Option<String>,
    /// Roles or quantifier variables filling the parts.
    pub parts: Vec<Text>,
}

/// A reference to a template hypothesis.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct HypRef {
    /// Template.
    pub template: TemplateId,
    /// Index in its hypotheses.
    pub index: usize,
}

/// A hypothesis (reduction of a template, or proposal after a transition).
#[derive(Clone, Debug)]
pub struct Hypothesis {
    /// Short name.
    pub name: String,
    /// Description.
    pub description: String,
    /// Instance label pattern (`{var}` placeholders).
    pub label: Option<String>,
    /// Hypotheses assumed already selected (for the compile-time analysis).
    pub given: Vec<(HypRef, Loc)>,
    /// Quantifiers.
    pub quantifiers: Vec<Quantifier>,
    /// Constraint expressions.
    pub constraints: Vec<Text>,
    /// Derived features created.
    pub creates: Vec<Create>,
    /// Declared parameter count.
    pub declared_params: Option<Spanned<usize>>,
    /// Assumption indices.
    pub assumptions: Vec<usize>,
    /// The name in the file.
    pub span: Loc,
    /// Its quantifiers, `given` or parts had errors (it is not compiled).
    pub broken: bool,
}

/// A transition edge.
#[derive(Clone, Debug)]
pub struct Transition {
    /// Gain, Loss or FalseAlarm.
    pub kind: TransitionKind,
    /// Source template.
    pub from: TemplateId,
    /// Target template.
    pub to: TemplateId,
    /// Gain: index of the new contact in the target.
    pub new_contact: Option<usize>,
    /// Loss: index of the dropped contact in the source.
    pub lost_contact: Option<usize>,
    /// For each source contact, its index in the target (`None` for the dropped one).
    pub contact_map: Vec<Option<usize>>,
    /// Hypotheses proposed after it, over the target's roles.
    pub propose: Vec<Hypothesis>,
    /// The `from` in the file.
    pub span: Loc,
}

/// Priors (V-A), in SI units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Priors {
    /// Length scale `l` (m).
    pub length_scale: f64,
    /// `σ_p = sigma_p_per_l · l`.
    pub sigma_p_per_l: f64,
    /// `σ_a = σ_b = σ_c`.
    pub sigma_abc: f64,
    /// `σ_d² = var_d_per_l2 · l²`.
    pub var_d_per_l2: f64,
    /// Factor on measured pose standard deviations.
    pub pose_std_factor: f64,
    /// Factor on measured wrench standard deviations.
    pub wrench_std_factor: f64,
}

impl Default for Priors {
    fn default() -> Self {
        Priors {
            length_scale: 0.25,
            sigma_p_per_l: 1.0,
            sigma_abc: 2.0,
            var_d_per_l2: 5.0,
            pose_std_factor: 5.0,
            wrench_std_factor: 50.0,
        }
    }
}

impl Priors {
    /// `σ_p` in metres.
    pub fn sigma_p(&self) -> f64 {
        self.sigma_p_per_l * self.length_scale
    }
    /// `σ_d` in metres.
    pub fn sigma_d(&self) -> f64 {
        (self.var_d_per_l2).sqrt() * self.length_scale
    }
}

/// Statistical settings (III-C, III-D, IV-A).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stats {
    /// SNIS window `m` (eq. 23).
    pub snis_window: usize,
    /// SNIS tail probability.
    pub snis_boundary: f64,
    /// Transient window `n_c` (eq. 24).
    pub transient_window: usize,
    /// Transient boundary.
    pub transient_boundary: f64,
    /// Samples of evidence before a decision.
    pub evidence_window: usize,
    /// Sampling rate (Hz) these settings (and the noise factors) are set for.
    pub rate_hz: f64,
}

impl Default for Stats {
    fn default() -> Self {
        Stats {
            snis_window: 6,
            snis_boundary: 0.005,
            transient_window: 6,
            transient_boundary: 0.60,
            evidence_window: 20,
            rate_hz: 10.0,
        }
    }
}

/// A name-resolved library.
#[derive(Clone, Debug)]
pub struct Library {
    /// Name.
    pub name: String,
    /// Version.
    pub version: String,
    /// Description.
    pub description: String,
    /// Feature kinds.
    pub kinds: Vec<Kind>,
    /// Contact types.
    pub contact_types: Vec<ContactType>,
    /// Named assumptions.
    pub assumptions: Vec<Assumption>,
    /// The free-space template.
    pub free: Option<TemplateId>,
    /// Templates.
    pub templates: Vec<Template>,
    /// Transitions (a Loss without `lost` and a FalseAlarm from `*` are expanded).
    pub transitions: Vec<Transition>,
    /// Priors.
    pub priors: Priors,
    /// Statistical settings.
    pub stats: Stats,
    /// Every template and transition resolved (graph checks are meaningful).
    pub graph_complete: bool,
}

impl Library {
    /// Kind index by name.
    pub fn kind(&self, name: &str) -> Option<usize> {
        self.kinds.iter().position(|k| k.def.name == name)
    }
    /// Template index by name.
    pub fn template(&self, name: &str) -> Option<TemplateId> {
        self.templates.iter().position(|t| t.name == name)
    }
    /// A template hypothesis.
    pub fn hypothesis(&self, r: HypRef) -> &Hypothesis {
        &self.templates[r.template].hypotheses[r.index]
    }
}

// ---------------------------------------------------------------------------
// Resolution

struct Resolver<'a> {
    file: &'a LibraryFile,
    src: &'a SourceFile,
    incomplete: bool,
    errs: Vec<LibraryError>,
}

fn sp(t: &Text) -> Loc {
    t.span.clone()
}

impl Resolver<'_> {
    fn unknown<'c>(
        &mut self,
        what: &'static str,
        t: &Text,
        candidates: impl IntoIterator<Item = &'c str> + Clone,
    ) {
        let suggestion = did_you_mean(t, candidates.clone());
        let known = candidates.into_iter().map(str::to_string).collect();
        self.errs.push(LibraryError::Unknown {
            what,
            name: t.value.clone(),
            span: sp(t),
            suggestion,
            known,
        });
    }

    fn dup_check<'t>(&mut self, what: &'static str, items: impl IntoIterator<Item = &'t Text>) {
        let mut seen: BTreeMap<&str, Loc> = BTreeMap::new();
        for t in items {
            if let Some(first) = seen.get(t.as_str()) {
                self.errs.push(LibraryError::Duplicate {
                    what,
                    name: t.value.clone(),
                    span: sp(t),
                    first: first.clone(),
                });
            } else {
                seen.insert(t.as_str(), sp(t));
            }
        }
    }
}

/// Resolve names and structure. Returns the library (with unresolvable pieces left
/// out) and every error found.
pub fn resolve(file: &LibraryFile, src: &SourceFile) -> (Library, Vec<LibraryError>) {
    let mut r = Resolver {
        file,
        src,
        incomplete: false,
        errs: Vec::new(),
    };
    let kinds = resolve_kinds(&mut r);
    let contact_types = resolve_contact_types(&mut r, &kinds);
    r.dup_check("assumption", file.assumptions.iter().map(|a| &a.name));
    let assumptions: Vec<Assumption> = file
        .assumptions
        .iter()
        .map(|a| Assumption {
            name: a.name.value.clone(),
            text: a.text.value.clone(),
            span: sp(&a.name),
        })
        .collect();
    if file.templates.len() > MAX_TEMPLATES {
        r.errs.push(LibraryError::Limit {
            what: "number of templates".into(),
            found: file.templates.len(),
            limit: MAX_TEMPLATES,
            span: sp(&file.templates[MAX_TEMPLATES].name),
        });
    }
    r.dup_check("template", file.templates.iter().map(|t| &t.name));
    let mut templates: Vec<Template> = file
        .templates
        .iter()
        .take(MAX_TEMPLATES)
        .map(|t| resolve_template_shape(&mut r, t, &kinds, &contact_types))
        .collect();
    let tnames: Vec<String> = templates.iter().map(|t| t.name.clone()).collect();
    // Hypotheses (need all template shapes for `given`).
    for (ti, t) in file.templates.iter().take(MAX_TEMPLATES).enumerate() {
        r.dup_check("hypothesis", t.hypotheses.iter().map(|h| &h.name));
        let hyps = t
            .hypotheses
            .iter()
            .map(|h| {
                resolve_hypothesis(
                    &mut r,
                    h,
                    ti,
                    &templates,
                    &file.templates,
                    &kinds,
                    &assumptions,
                )
            })
            .collect();
        templates[ti].hypotheses = hyps;
    }
    check_given_cycles(&mut r, &mut templates);
    // Free template.
    let free_name = file
        .free
        .clone()
        .unwrap_or_else(|| Spanned::unlocated("free".to_string()));
    let free = match templates.iter().position(|t| t.name == free_name.value) {
        Some(i) => {
            if !templates[i].contacts.is_empty() {
                r.errs.push(LibraryError::FreeTemplate {
                    problem: format!(
                        "the free-space template `{}` has {} contacts; it must have none",
                        free_name.value,
                        templates[i].contacts.len()
                    ),
                    span: templates[i].span.clone(),
                });
            }
            Some(i)
        }
        None => {
            if free_name.span.is_some() {
                r.unknown("template", &free_name, tnames.iter().map(String::as_str));
            } else {
                r.errs.push(LibraryError::FreeTemplate {
                    problem: "no free-space template: the library has no template named `free`"
                        .into(),
                    span: file.name.span.clone(),
                });
            }
            None
        }
    };
    let n_before_tr = r.errs.len();
    let transitions = resolve_transitions(&mut r, &templates, &kinds, &assumptions);
    let graph_complete = !r.incomplete
        && r.errs.len() == n_before_tr
        && !templates.iter().any(|t| t.broken)
        && templates.len() == file.templates.len()
        && templates
            .iter()
            .enumerate()
            .all(|(i, t)| templates[..i].iter().all(|u| u.name != t.name));
    let priors = resolve_priors(&mut r);
    let stats = resolve_stats(&mut r);
    let lib = Library {
        name: file.name.value.clone(),
        version: file.version.value.clone(),
        description: file
            .description
            .as_ref()
            .map(|d| d.value.clone())
            .unwrap_or_default(),
        kinds,
        contact_types,
        assumptions,
        free,
        templates,
        transitions,
        priors,
        stats,
        graph_complete,
    };
    (lib, r.errs)
}

fn resolve_kinds(r: &mut Resolver) -> Vec<Kind> {
    let file = r.file;
    r.dup_check("feature kind", file.features.iter().map(|k| &k.name));
    let names: Vec<&str> = file.features.iter().map(|k| k.name.as_str()).collect();
    let mut out = Vec::new();
    for k in &file.features {
        let n_errs = r.errs.len();
        let frame = match Frame::from_name(&k.frame) {
            Some(Frame::Free) | None => {
                r.errs.push(LibraryError::BadFrame {
                    name: k.frame.value.clone(),
                    span: sp(&k.frame),
                });
                Frame::Gripper
            }
            Some(f) => f,
        };
        r.dup_check("parameter", k.params.iter());
        let mut parts = Vec::new();
        for p in &k.parts {
            if !names.contains(&p.1.as_str()) {
                r.unknown("feature kind", &p.1, names.iter().copied());
            } else if p.1.value == k.name.value {
                r.errs.push(LibraryError::BadMember {
                    kind: k.name.value.clone(),
                    member: p.0.value.clone(),
                    problem: "a kind cannot be a part of itself".into(),
                    span: sp(&p.1),
                });
            }
            parts.push((p.0.value.clone(), p.1.value.clone()));
        }
        r.dup_check("part", k.parts.iter().map(|p| &p.0));
        if !k.params.is_empty() && !k.parts.is_empty() {
            r.errs.push(LibraryError::BadMember {
                kind: k.name.value.clone(),
                member: k.parts[0].0.value.clone(),
                problem: "a kind has either parameters or parts, not both".into(),
                span: sp(&k.parts[0].0),
            });
        }
        if k.params.is_empty() && k.parts.is_empty() {
            r.errs.push(LibraryError::BadMember {
                kind: k.name.value.clone(),
                member: String::new(),
                problem: "the kind has neither parameters nor parts".into(),
                span: sp(&k.name),
            });
        }
        r.dup_check(
            "member",
            k.members
                .iter()
                .map(|m| m.name())
                .chain(k.parts.iter().map(|p| &p.0)),
        );
        let pnames: Vec<&str> = k.params.iter().map(|p| p.as_str()).collect();
        let mut members = Vec::new();
        for m in &k.members {
            let def = match m {
                schema::MemberDecl::Param(_, p) => {
                    match pnames.iter().position(|x| *x == p.as_str()) {
                        Some(i) => Some(MemberDef::Param(i)),
                        None => {
                            r.unknown("parameter", p, pnames.iter().copied());
                            None
                        }
                    }
                }
                schema::MemberDecl::Vec3(n, ps) => {
                    if ps.len() != 3 {
                        r.errs.push(LibraryError::BadMember {
                            kind: k.name.value.clone(),
                            member: n.value.clone(),
                            problem: format!(
                                "a Vec3 member takes 3 parameters, found {}",
                                ps.len()
                            ),
                            span: sp(n),
                        });
                        None
                    } else {
                        let mut idx = [0usize; 3];
                        let mut ok = true;
                        for (j, p) in ps.iter().enumerate() {
                            match pnames.iter().position(|x| *x == p.as_str()) {
                                Some(i) => idx[j] = i,
                                None => {
                                    r.unknown("parameter", p, pnames.iter().copied());
                                    ok = false;
                                }
                            }
                        }
                        ok.then_some(MemberDef::Vec3(idx))
                    }
                }
                schema::MemberDecl::Derived(_, e) => Some(MemberDef::Derived(e.value.clone())),
            };
            if let Some(def) = def {
                members.push(Member {
                    name: m.name().value.clone(),
                    def,
                });
            }
        }
        let plural = k
            .plural
            .as_ref()
            .map(|p| p.value.clone())
            .unwrap_or_else(|| default_plural(&k.name));
        out.push(Kind {
            def: KindDef {
                name: k.name.value.clone(),
                frame,
                params: k.params.iter().map(|p| p.value.clone()).collect(),
                parts,
                members,
            },
            side: k.side,
            plural,
            normalisation: k.normalisation.clone(),
            span: sp(&k.name),
            broken: r.errs.len() > n_errs,
            derived_src: k
                .members
                .iter()
                .filter_map(|m| match m {
                    schema::MemberDecl::Derived(n, e) => Some((n.value.clone(), e.clone())),
                    _ => None,
                })
                .collect(),
        });
    }
    out
}

fn default_plural(name: &str) -> String {
    if let Some(stem) = name.strip_suffix("ex") {
        format!("{stem}ices")
    } else {
        format!("{name}s")
    }
}

fn resolve_contact_types(r: &mut Resolver, kinds: &[Kind]) -> Vec<ContactType> {
    let file = r.file;
    r.dup_check("contact type", file.contact_types.iter().map(|c| &c.name));
    let knames: Vec<&str> = kinds.iter().map(|k| k.def.name.as_str()).collect();
    let ec_names: Vec<&str> = EcKind::ALL.iter().map(|k| k.name()).collect();
    let mut out = Vec::new();
    for c in &file.contact_types {
        let Some(ec) = EcKind::from_name(&c.name) else {
            r.unknown("contact type", &c.name, ec_names.iter().copied());
            continue;
        };
        r.dup_check("role", c.roles.iter().map(|p| &p.0));
        let mut roles = Vec::new();
        let mut ok = true;
        for p in &c.roles {
            match knames.iter().position(|n| *n == p.1.as_str()) {
                Some(ki) => {
                    if kinds[ki].n_params() == 0 {
                        r.errs.push(LibraryError::KindMismatch {
                            name: p.1.value.clone(),
                            found: "kind made of parts".into(),
                            expected: "kind with its own parameters".into(),
                            context: format!(
                                "role `{}` of contact type `{}`",
                                p.0.value, c.name.value
                            ),
                            span: sp(&p.1),
                        });
                        ok = false;
                    }
                    roles.push((p.0.value.clone(), ki));
                }
                None => {
                    r.unknown("feature kind", &p.1, knames.iter().copied());
                    ok = false;
                }
            }
        }
        let block_len: usize = roles.iter().map(|(_, k)| kinds[*k].n_params()).sum();
        // Only the vertex-face model is implemented in crate::model today; the others
        // are validated by the engine when it builds the filter.
        if ok && ec == EcKind::VertexFace {
            let expected = ec.model().n_params();
            if expected != block_len {
                r.errs.push(LibraryError::ContactBlock {
                    ty: c.name.value.clone(),
                    expected,
                    found: block_len,
                    span: sp(&c.name),
                });
            }
        }
        let broken = !ok
            || r.errs.iter().any(
                |e| matches!(e, LibraryError::ContactBlock { span, .. } if *span == sp(&c.name)),
            );
        out.push(ContactType {
            ec,
            roles,
            block_len,
            span: sp(&c.name),
            broken,
        });
    }
    out
}

fn resolve_template_shape(
    r: &mut Resolver,
    t: &schema::TemplateDecl,
    kinds: &[Kind],
    cts: &[ContactType],
) -> Template {
    let mut contacts = Vec::new();
    let mut roles: Vec<Role> = Vec::new();
    let mut offset = 0;
    let n_errs = r.errs.len();
    if t.contacts.len() > MAX_CONTACTS {
        r.errs.push(LibraryError::Limit {
            what: format!("contacts in template `{}`", t.name.value),
            found: t.contacts.len(),
            limit: MAX_CONTACTS,
            span: sp(&t.name),
        });
    }
    let ct_names: Vec<&str> = cts.iter().map(|c| c.ec.name()).collect();
    let mut silent_broken = false;
    for c in t.contacts.iter().take(MAX_CONTACTS) {
        let Some(ti) = cts.iter().position(|x| x.ec.name() == c.ty.as_str()) else {
            r.unknown("contact type", &c.ty, ct_names.iter().copied());
            continue;
        };
        let ct = &cts[ti];
        if ct.broken {
            silent_broken = true;
            continue;
        }
        if c.features.len() != ct.roles.len() {
            r.errs.push(LibraryError::ContactArity {
                ty: c.ty.value.clone(),
                roles: ct
                    .roles
                    .iter()
                    .map(|(n, k)| format!("{n}: {}", kinds[*k].def.name))
                    .collect::<Vec<_>>()
                    .join(", "),
                expected: ct.roles.len(),
                found: c.features.len(),
                span: sp(&c.ty),
            });
            continue;
        }
        let ci = contacts.len();
        let start = offset;
        let mut ridx = Vec::new();
        for (f, (_, ki)) in c.features.iter().zip(&ct.roles) {
            if let Some(prev) = roles.iter().find(|x| x.name == f.value) {
                r.errs.push(LibraryError::Duplicate {
                    what: "feature role",
                    name: f.value.clone(),
                    span: sp(f),
                    first: prev.span.clone(),
                });
            }
            if kinds
                .iter()
                .any(|k| k.def.name == f.value || k.plural == f.value)
                || builtin_constants().iter().any(|(n, _)| *n == f.value)
            {
                r.errs.push(LibraryError::Duplicate {
                    what: "name (role vs. kind or constant)",
                    name: f.value.clone(),
                    span: sp(f),
                    first: None,
                });
            }
            ridx.push(roles.len());
            roles.push(Role {
                name: f.value.clone(),
                kind: *ki,
                contact: ci,
                offset,
                span: sp(f),
            });
            offset += kinds[*ki].n_params();
        }
        contacts.push(Contact {
            ty: ti,
            ec: ct.ec,
            roles: ridx,
            offset: start,
        });
    }
    Template {
        name: t.name.value.clone(),
        description: t
            .description
            .as_ref()
            .map(|d| d.value.clone())
            .unwrap_or_default(),
        contacts,
        roles,
        hypotheses: Vec::new(),
        n_params: offset,
        span: sp(&t.name),
        broken: silent_broken || r.errs.len() > n_errs,
    }
}

/// Parse `var in collection` / `var in [c1, c2]`. Returns (var, items or collection).
fn parse_quantifier(s: &str) -> Option<(String, Result<Vec<String>, String>)> {
    let s = s.trim();
    let (var, rest) = s.split_once(char::is_whitespace)?;
    let rest = rest.trim_start();
    let rest = rest.strip_prefix("in")?;
    if !rest.starts_with(char::is_whitespace) && !rest.starts_with('[') {
        return None;
    }
    let rest = rest.trim();
    if !is_ident(var) {
        return None;
    }
    if let Some(inner) = rest.strip_prefix('[') {
        let inner = inner.strip_suffix(']')?;
        let items: Vec<String> = inner.split(',').map(|x| x.trim().to_string()).collect();
        if items.is_empty() || items.iter().any(|x| !is_ident(x)) {
            return None;
        }
        Some((var.to_string(), Ok(items)))
    } else if is_ident(rest) {
        Some((var.to_string(), Err(rest.to_string())))
    } else {
        None
    }
}

fn is_ident(s: &str) -> bool {
    let mut c = s.chars();
    matches!(c.next(), Some(ch) if ch.is_ascii_alphabetic() || ch == '_')
        && c.all(|ch| ch.is_ascii_alphanumeric() || ch == '_')
}

/// Sub-span of `name` inside quantifier text `t` (falls back to the whole string).
fn sub_span_of(t: &Text, name: &str) -> Loc {
    match t.value.find(name) {
        Some(i) => t.sub_span(i..i + name.len()),
        None => sp(t),
    }
}

#[allow(clippy::too_many_arguments)]
fn resolve_hypothesis(
    r: &mut Resolver,
    h: &schema::HypothesisDecl,
    own_template: TemplateId,
    templates: &[Template],
    decls: &[schema::TemplateDecl],
    kinds: &[Kind],
    assumptions: &[Assumption],
) -> Hypothesis {
    let n_errs = r.errs.len();
    // given
    let mut given = Vec::new();
    for g in &h.given {
        let (tname, hname) = match g.value.split_once('/') {
            Some((t, n)) => (t.trim(), n.trim()),
            None => (templates[own_template].name.as_str(), g.value.trim()),
        };
        let Some(ti) = templates.iter().position(|t| t.name == tname) else {
            let cands: Vec<String> = templates
                .iter()
                .flat_map(|t| {
                    decls
                        .iter()
                        .find(|d| d.name.value == t.name)
                        .into_iter()
                        .flat_map(|d| {
                            d.hypotheses
                                .iter()
                                .map(|x| format!("{}/{}", t.name, x.name.value))
                        })
                        .collect::<Vec<_>>()
                })
                .collect();
            r.unknown("hypothesis", g, cands.iter().map(String::as_str));
            continue;
        };
        let hyps: Vec<&str> = decls
            .iter()
            .find(|d| d.name.value == tname)
            .map(|d| d.hypotheses.iter().map(|x| x.name.as_str()).collect())
            .unwrap_or_default();
        match hyps.iter().position(|x| *x == hname) {
            Some(hi) => given.push((
                HypRef {
                    template: ti,
                    index: hi,
                },
                sp(g),
            )),
            None => {
                let cands: Vec<String> = hyps.iter().map(|x| format!("{tname}/{x}")).collect();
                let mut t2 = g.clone();
                t2.value = format!("{tname}/{hname}");
                let sugg = did_you_mean(&t2, cands.iter().map(String::as_str));
                r.errs.push(LibraryError::Unknown {
                    what: "hypothesis",
                    name: g.value.clone(),
                    span: sp(g),
                    suggestion: sugg,
                    known: cands,
                });
            }
        }
    }
    // quantifiers
    let mut quantifiers = Vec::new();
    let consts = builtin_constants();
    let plurals: Vec<&str> = kinds.iter().map(|k| k.plural.as_str()).collect();
    let mut vars: Vec<&Text> = Vec::new();
    for q in &h.quantifiers {
        let Some((var, dom)) = parse_quantifier(q) else {
            r.errs.push(LibraryError::BadQuantifier {
                text: q.value.clone(),
                span: sp(q),
            });
            continue;
        };
        vars.push(q);
        let domain = match dom {
            Err(coll) => match kinds.iter().position(|k| k.plural == coll) {
                Some(ki) => Domain::Existing { kind: ki },
                None => {
                    let mut t = q.clone();
                    t.value = coll.clone();
                    let at = q.value.rfind(&coll).unwrap_or(0);
                    t.span = q.sub_span(at..at + coll.len());
                    r.unknown("feature collection", &t, plurals.iter().copied());
                    continue;
                }
            },
            Ok(items) => {
                let mut vals = Vec::new();
                for it in &items {
                    match consts.iter().find(|(n, _)| n == it) {
                        Some((n, b)) => vals.push((n.to_string(), b.clone())),
                        None => {
                            let mut t = q.clone();
                            t.value = it.clone();
                            t.span = sub_span_of(q, it);
                            r.unknown("constant", &t, consts.iter().map(|(n, _)| *n));
                        }
                    }
                }
                Domain::Constants(vals)
            }
        };
        if templates[own_template].role(&var).is_some() && !templates[own_template].roles.is_empty()
        {
            r.errs.push(LibraryError::Duplicate {
                what: "name (quantifier variable vs. role)",
                name: var.clone(),
                span: sub_span_of(q, &var),
                first: None,
            });
        }
        quantifiers.push(Quantifier {
            var,
            domain,
            span: sp(q),
        });
    }
    {
        let mut seen: Vec<&str> = Vec::new();
        for (q, t) in quantifiers.iter().zip(&vars) {
            if seen.contains(&q.var.as_str()) {
                r.errs.push(LibraryError::Duplicate {
                    what: "quantifier variable",
                    name: q.var.clone(),
                    span: sub_span_of(t, &q.var),
                    first: None,
                });
            }
            seen.push(&q.var);
        }
    }
    // creates
    let mut creates = Vec::new();
    let knames: Vec<&str> = kinds.iter().map(|k| k.def.name.as_str()).collect();
    for c in &h.creates {
        let Some(ki) = kinds.iter().position(|k| k.def.name == c.kind.value) else {
            r.unknown("feature kind", &c.kind, knames.iter().copied());
            continue;
        };
        if !kinds[ki].is_derived() {
            r.errs.push(LibraryError::CreatePrimitive {
                kind: c.kind.value.clone(),
                span: sp(&c.kind),
            });
            continue;
        }
        let parts = &kinds[ki].def.parts;
        if parts.len() != c.parts.len() {
            r.errs.push(LibraryError::PartArity {
                kind: c.kind.value.clone(),
                parts: parts
                    .iter()
                    .map(|p| p.0.clone())
                    .collect::<Vec<_>>()
                    .join(", "),
                expected: parts.len(),
                found: c.parts.len(),
                span: sp(&c.kind),
            });
            continue;
        }
        creates.push(Create {
            kind: ki,
            name: c.name.as_ref().map(|n| n.value.clone()),
            parts: c.parts.clone(),
        });
    }
    // assumptions
    let mut aidx = Vec::new();
    for a in &h.assumptions {
        match assumptions.iter().position(|x| x.name == a.value) {
            Some(i) => aidx.push(i),
            None => r.unknown("assumption", a, assumptions.iter().map(|x| x.name.as_str())),
        }
    }
    Hypothesis {
        name: h.name.value.clone(),
        description: h
            .description
            .as_ref()
            .map(|d| d.value.clone())
            .unwrap_or_default(),
        label: h.label.as_ref().map(|l| l.value.clone()),
        given,
        quantifiers,
        constraints: h.constraints.clone(),
        creates,
        declared_params: h.params.clone(),
        assumptions: aidx,
        span: sp(&h.name),
        broken: r.errs.len() > n_errs,
    }
}

fn check_given_cycles(r: &mut Resolver, templates: &mut [Template]) {
    let mut cyclic = Vec::new();
    // DFS over given references; report each hypothesis that reaches itself once.
    let all: Vec<HypRef> = templates
        .iter()
        .enumerate()
        .flat_map(|(ti, t)| {
            (0..t.hypotheses.len()).map(move |hi| HypRef {
                template: ti,
                index: hi,
            })
        })
        .collect();
    for start in all {
        let mut stack = vec![start];
        let mut seen = std::collections::BTreeSet::new();
        let mut hit: Option<Loc> = None;
        while let Some(h) = stack.pop() {
            for (g, loc) in &templates[h.template].hypotheses[h.index].given {
                if *g == start {
                    hit = Some(loc.clone());
                    break;
                }
                if seen.insert(*g) {
                    stack.push(*g);
                }
            }
            if hit.is_some() {
                break;
            }
        }
        if let Some(loc) = hit {
            cyclic.push(start);
            r.errs.push(LibraryError::GivenCycle {
                name: templates[start.template].hypotheses[start.index]
                    .name
                    .clone(),
                span: loc,
            });
        }
    }
    for h in cyclic {
        templates[h.template].hypotheses[h.index].broken = true;
    }
}

fn kind_label(k: TransitionKind) -> &'static str {
    match k {
        TransitionKind::Gain => "gain",
        TransitionKind::Loss => "loss",
        TransitionKind::FalseAlarm => "false-alarm",
    }
}

fn resolve_transitions(
    r: &mut Resolver,
    templates: &[Template],
    kinds: &[Kind],
    assumptions: &[Assumption],
) -> Vec<Transition> {
    let file = r.file;
    let tnames: Vec<&str> = templates.iter().map(|t| t.name.as_str()).collect();
    let decls = &file.templates;
    let mut out = Vec::new();
    for tr in &file.transitions {
        let label = kind_label(tr.kind);
        let find = |r: &mut Resolver, t: &Text| -> Option<TemplateId> {
            let i = tnames.iter().position(|n| *n == t.as_str());
            if i.is_none() {
                r.unknown("template", t, tnames.iter().copied());
            }
            i
        };
        let froms: Vec<TemplateId> = if tr.from.value == "*" {
            if tr.kind != TransitionKind::FalseAlarm {
                r.errs.push(LibraryError::TransitionField {
                    field: "from: \"*\"",
                    kind: label,
                    span: sp(&tr.from),
                });
                continue;
            }
            (0..templates.len()).collect()
        } else {
            match find(r, &tr.from) {
                Some(i) => vec![i],
                None => {
                    if let Some(t) = &tr.to {
                        find(r, t);
                    }
                    continue;
                }
            }
        };
        let to = match (&tr.to, tr.kind) {
            (Some(t), _) => match find(r, t) {
                Some(i) => Some(i),
                None => continue,
            },
            (None, TransitionKind::FalseAlarm) => None,
            (None, _) => {
                r.errs.push(LibraryError::Syntax {
                    span: sp(&tr.from),
                    message: format!("{label} transition from `{}` has no `to`", tr.from.value),
                    help: Some("add `to: \"TEMPLATE\"`".into()),
                });
                continue;
            }
        };
        if tr.kind != TransitionKind::Gain {
            if let Some(n) = &tr.new {
                r.errs.push(LibraryError::TransitionField {
                    field: "new",
                    kind: label,
                    span: sp(n),
                });
            }
        }
        if tr.kind != TransitionKind::Loss {
            if let Some(n) = &tr.lost {
                r.errs.push(LibraryError::TransitionField {
                    field: "lost",
                    kind: label,
                    span: sp(n),
                });
            }
        }
        for from in froms {
            let to = to.unwrap_or(from);
            let (fs, ts) = (&templates[from], &templates[to]);
            if fs.broken || ts.broken {
                r.incomplete = true;
                continue;
            }
            let (fnn, tn) = (fs.contacts.len(), ts.contacts.len());
            let arity_err = |expected: &'static str| LibraryError::TransitionArity {
                kind: label,
                from: fs.name.clone(),
                from_n: fnn,
                to: ts.name.clone(),
                to_n: tn,
                expected,
                span: sp(&tr.from),
            };
            // Which contacts map where.
            // (new contact, lost contact, contact map)
            type Case = (Option<usize>, Option<usize>, Vec<Option<usize>>);
            let mut cases: Vec<Case> = Vec::new();
            match tr.kind {
                TransitionKind::FalseAlarm => {
                    if from != to {
                        r.errs
                            .push(arity_err("a false alarm stays in the same template"));
                        continue;
                    }
                    cases.push((None, None, (0..fnn).map(Some).collect()));
                }
                TransitionKind::Gain => {
                    if tn != fnn + 1 {
                        r.errs.push(arity_err("a gain adds exactly one contact"));
                        continue;
                    }
                    let new = match &tr.new {
                        Some(n) => match ts.role(n) {
                            Some(ri) => ts.roles[ri].contact,
                            None => {
                                r.unknown(
                                    "feature role",
                                    n,
                                    ts.roles.iter().map(|x| x.name.as_str()),
                                );
                                continue;
                            }
                        },
                        None => tn - 1,
                    };
                    let map = (0..fnn)
                        .map(|i| Some(if i < new { i } else { i + 1 }))
                        .collect();
                    cases.push((Some(new), None, map));
                }
                TransitionKind::Loss => {
                    if tn + 1 != fnn {
                        r.errs.push(arity_err("a loss removes exactly one contact"));
                        continue;
                    }
                    let lost: Vec<usize> = match &tr.lost {
                        Some(n) => match fs.role(n) {
                            Some(ri) => vec![fs.roles[ri].contact],
                            None => {
                                r.unknown(
                                    "feature role",
                                    n,
                                    fs.roles.iter().map(|x| x.name.as_str()),
                                );
                                continue;
                            }
                        },
                        None => (0..fnn).collect(),
                    };
                    for l in lost {
                        let map = (0..fnn)
                            .map(|i| match i.cmp(&l) {
                                std::cmp::Ordering::Less => Some(i),
                                std::cmp::Ordering::Equal => None,
                                std::cmp::Ordering::Greater => Some(i - 1),
                            })
                            .collect();
                        cases.push((None, Some(l), map));
                    }
                }
            }
            for (new, lost, map) in cases {
                // contact types must be preserved
                let mut bad = false;
                for (i, m) in map.iter().enumerate() {
                    if let Some(j) = m {
                        let (a, b) = (fs.contacts[i].ec, ts.contacts[*j].ec);
                        if a != b && !bad {
                            bad = true;
                            r.errs.push(LibraryError::TransitionMapping {
                                kind: label,
                                from: fs.name.clone(),
                                to: ts.name.clone(),
                                index: i + 1,
                                from_ty: a.name().into(),
                                to_ty: b.name().into(),
                                span: tr.to.as_ref().map(sp).unwrap_or(sp(&tr.from)),
                            });
                        }
                    }
                }
                if bad {
                    continue;
                }
                let n_before = r.errs.len();
                let propose: Vec<Hypothesis> = tr
                    .propose
                    .iter()
                    .map(|h| resolve_hypothesis(r, h, to, templates, decls, kinds, assumptions))
                    .collect();
                if tr.from.value == "*"
                    && out
                        .iter()
                        .any(|t: &Transition| t.kind == TransitionKind::FalseAlarm)
                {
                    // Report proposal errors of a wildcard transition once.
                    r.errs.truncate(n_before);
                }
                out.push(Transition {
                    kind: tr.kind,
                    from,
                    to,
                    new_contact: new,
                    lost_contact: lost,
                    contact_map: map,
                    propose,
                    span: sp(&tr.from),
                });
            }
        }
        let mut seen: BTreeMap<&str, Loc> = BTreeMap::new();
        for h in &tr.propose {
            if let Some(first) = seen.get(h.name.as_str()) {
                r.errs.push(LibraryError::Duplicate {
                    what: "hypothesis",
                    name: h.name.value.clone(),
                    span: sp(&h.name),
                    first: first.clone(),
                });
            } else {
                seen.insert(h.name.as_str(), sp(&h.name));
            }
        }
    }
    // Duplicate transitions (same kind, endpoints and contact map).
    for i in 0..out.len() {
        for j in 0..i {
            let (a, b) = (&out[i], &out[j]);
            if a.kind == b.kind
                && a.from == b.from
                && a.to == b.to
                && a.contact_map == b.contact_map
            {
                r.errs.push(LibraryError::Duplicate {
                    what: "transition",
                    name: format!(
                        "{} {} -> {}",
                        kind_label(a.kind),
                        templates[a.from].name,
                        templates[a.to].name
                    ),
                    span: a.span.clone(),
                    first: b.span.clone(),
                });
                break;
            }
        }
    }
    out
}

fn resolve_priors(r: &mut Resolver) -> Priors {
    let d = Priors::default();
    let p = &r.file.priors;
    let check = |r: &mut Resolver, field: &'static str, v: Option<f64>, dflt: f64| -> f64 {
        match v {
            Some(x) if !(x.is_finite() && x > 0.0) => {
                r.errs.push(LibraryError::BadSetting {
                    field,
                    value: x,
                    reason: "must be a positive finite number",
                    span: locate_field_value(&r.src.text, field),
                });
                dflt
            }
            Some(x) => x,
            None => dflt,
        }
    };
    Priors {
        length_scale: check(r, "length_scale", p.length_scale, d.length_scale),
        sigma_p_per_l: check(r, "sigma_p_per_l", p.sigma_p_per_l, d.sigma_p_per_l),
        sigma_abc: check(r, "sigma_abc", p.sigma_abc, d.sigma_abc),
        var_d_per_l2: check(r, "var_d_per_l2", p.var_d_per_l2, d.var_d_per_l2),
        pose_std_factor: check(r, "pose_std_factor", p.pose_std_factor, d.pose_std_factor),
        wrench_std_factor: check(
            r,
            "wrench_std_factor",
            p.wrench_std_factor,
            d.wrench_std_factor,
        ),
    }
}

fn resolve_stats(r: &mut Resolver) -> Stats {
    let d = Stats::default();
    let s = r.file.stats.clone();
    let prob = |r: &mut Resolver, field: &'static str, v: Option<f64>, dflt: f64| -> f64 {
        match v {
            Some(x) if !(x > 0.0 && x < 1.0) => {
                r.errs.push(LibraryError::BadSetting {
                    field,
                    value: x,
                    reason: "must be a probability strictly between 0 and 1",
                    span: locate_field_value(&r.src.text, field),
                });
                dflt
            }
            Some(x) => x,
            None => dflt,
        }
    };
    let snis_boundary = prob(r, "snis_boundary", s.snis_boundary, d.snis_boundary);
    let transient_boundary = prob(
        r,
        "transient_boundary",
        s.transient_boundary,
        d.transient_boundary,
    );
    let window = |r: &mut Resolver, field: &'static str, v: Option<usize>, dflt: usize| -> usize {
        match v {
            Some(0) => {
                r.errs.push(LibraryError::BadSetting {
                    field,
                    value: 0.0,
                    reason: "must be at least 1",
                    span: locate_field_value(&r.src.text, field),
                });
                dflt
            }
            Some(x) => x,
            None => dflt,
        }
    };
    let snis_window = window(r, "snis_window", s.snis_window, d.snis_window);
    let transient_window = window(
        r,
        "transient_window",
        s.transient_window,
        d.transient_window,
    );
    let evidence_window = window(r, "evidence_window", s.evidence_window, d.evidence_window);
    let rate_hz = match s.rate_hz {
        Some(x) if !(x.is_finite() && x > 0.0) => {
            r.errs.push(LibraryError::BadSetting {
                field: "rate_hz",
                value: x,
                reason: "must be a positive sampling rate in Hz",
                span: locate_field_value(&r.src.text, "rate_hz"),
            });
            d.rate_hz
        }
        Some(x) => x,
        None => d.rate_hz,
    };
    Stats {
        snis_window,
        snis_boundary,
        transient_window,
        transient_boundary,
        evidence_window,
        rate_hz,
    }
}

/// Byte range of the value after `field:` (first occurrence outside strings).
pub fn locate_field_value(text: &str, field: &str) -> Loc {
    let bytes = text.as_bytes();
    let mut from = 0;
    while let Some(i) = text[from..].find(field) {
        let at = from + i;
        let before_ok =
            at == 0 || !(bytes[at - 1].is_ascii_alphanumeric() || bytes[at - 1] == b'_');
        let mut j = at + field.len();
        while j < bytes.len() && bytes[j].is_ascii_whitespace() {
            j += 1;
        }
        if before_ok && j < bytes.len() && bytes[j] == b':' {
            j += 1;
            while j < bytes.len() && bytes[j].is_ascii_whitespace() {
                j += 1;
            }
            let s = j;
            while j < bytes.len() && !matches!(bytes[j], b',' | b')' | b'\n' | b']') {
                j += 1;
            }
            let mut e = j;
            while e > s && bytes[e - 1].is_ascii_whitespace() {
                e -= 1;
            }
            return Some(s..e.max(s + 1));
        }
        from = at + field.len();
    }
    None
}
