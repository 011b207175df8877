//! Errors of the library layer (loading and name resolution). Every variant that is
//! about the file carries the byte span of the offending text.

use crate::diag::Diagnostic;
use std::ops::Range;
use thiserror::Error;

/// Byte range in the library file.
pub type Loc = Option<Range<usize>>;

fn dym(s: &Option<String>) -> String {
    match s {
        Some(s) => format!("did you mean `{s}`?"),
        None => String::new(),
    }
}

/// An error of the library layer.
#[derive(Debug, Error)]
pub enum LibraryError {
    /// The file cannot be read.
    #[error("cannot read `{path}`: {source}")]
    Io {
        /// The path.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file is larger than the limit.
    #[error("library file is {size} bytes; the limit is {limit} bytes")]
    TooLarge {
        /// Its size.
        size: u64,
        /// The limit.
        limit: u64,
    },
    /// The file is not UTF-8.
    #[error("library file is not valid UTF-8 (invalid byte at offset {offset})")]
    NotUtf8 {
        /// First invalid byte.
        offset: usize,
    },
    /// Brackets nest deeper than the limit.
    #[error("brackets nest deeper than {limit} levels")]
    TooDeep {
        /// The first bracket beyond the limit.
        span: Loc,
        /// The limit.
        limit: usize,
    },
    /// RON syntax or schema error.
    #[error("{message}")]
    Syntax {
        /// Where the parser stopped.
        span: Loc,
        /// RON's message.
        message: String,
        /// A hint derived from the message (expected fields ...).
        help: Option<String>,
    },
    /// Two things with the same name.
    #[error("duplicate {what} `{name}`")]
    Duplicate {
        /// What kind of thing (template, hypothesis, role, kind, ...).
        what: &'static str,
        /// The name.
        name: String,
        /// The second occurrence.
        span: Loc,
        /// The first occurrence.
        first: Loc,
    },
    /// A name that does not resolve.
    #[error("unknown {what} `{name}`")]
    Unknown {
        /// What kind of thing was expected (template, feature kind, parameter, ...).
        what: &'static str,
        /// The name.
        name: String,
        /// Its use.
        span: Loc,
        /// Closest known name.
        suggestion: Option<String>,
        /// The known names (shown when short).
        known: Vec<String>,
    },
    /// A frame name other than `g`/`w`.
    #[error("unknown frame `{name}`")]
    BadFrame {
        /// The name.
        name: String,
        /// Its use.
        span: Loc,
    },
    /// A contact with the wrong number of features for its type.
    #[error("contact of type `{ty}` takes {expected} features ({roles}), found {found}")]
    ContactArity {
        /// The contact type.
        ty: String,
        /// Its role names.
        roles: String,
        /// Expected count.
        expected: usize,
        /// Given count.
        found: usize,
        /// The type name in the contact.
        span: Loc,
    },
    /// A contact type whose roles don't match the elementary contact model.
    #[error("contact type `{ty}` declares a {found}-parameter block, but the `{ty}` model has {expected} parameters")]
    ContactBlock {
        /// The type.
        ty: String,
        /// Model parameter count.
        expected: usize,
        /// Declared count.
        found: usize,
        /// The declaration.
        span: Loc,
    },
    /// A member definition that does not fit its kind.
    #[error("member `{member}` of kind `{kind}`: {problem}")]
    BadMember {
        /// The kind.
        kind: String,
        /// The member.
        member: String,
        /// What is wrong.
        problem: String,
        /// The member.
        span: Loc,
    },
    /// A feature of the wrong kind.
    #[error("`{name}` is a {found}, but {context} needs a {expected}")]
    KindMismatch {
        /// The feature.
        name: String,
        /// Its kind.
        found: String,
        /// The needed kind.
        expected: String,
        /// Where.
        context: String,
        /// Its use.
        span: Loc,
    },
    /// A derived feature with the wrong number of parts.
    #[error("a {kind} is made of {expected} parts ({parts}), found {found}")]
    PartArity {
        /// The kind.
        kind: String,
        /// Its part names.
        parts: String,
        /// Expected count.
        expected: usize,
        /// Given count.
        found: usize,
        /// The kind name.
        span: Loc,
    },
    /// Creating a feature of a kind that has its own parameters.
    #[error("cannot create a `{kind}`: only kinds made of parts (edges, object faces) are created by hypotheses")]
    CreatePrimitive {
        /// The kind.
        kind: String,
        /// Its use.
        span: Loc,
    },
    /// A quantifier string that does not parse.
    #[error("malformed quantifier `{text}`")]
    BadQuantifier {
        /// The text.
        text: String,
        /// Its use.
        span: Loc,
    },
    /// A transition whose contact counts don't fit its kind.
    #[error("{kind} transition from `{from}` ({from_n} contacts) to `{to}` ({to_n} contacts): {expected}")]
    TransitionArity {
        /// Gain/Loss/FalseAlarm.
        kind: &'static str,
        /// Source template.
        from: String,
        /// Its contact count.
        from_n: usize,
        /// Target template.
        to: String,
        /// Its contact count.
        to_n: usize,
        /// What the kind requires.
        expected: &'static str,
        /// The transition's `from`.
        span: Loc,
    },
    /// A transition whose remaining contacts change type.
    #[error("{kind} transition from `{from}` to `{to}`: contact {index} is `{from_ty}` in the source but `{to_ty}` in the target")]
    TransitionMapping {
        /// Gain/Loss.
        kind: &'static str,
        /// Source template.
        from: String,
        /// Target template.
        to: String,
        /// 1-based position in the source.
        index: usize,
        /// Type in the source.
        from_ty: String,
        /// Type in the target.
        to_ty: String,
        /// The transition's `to`.
        span: Loc,
    },
    /// A field that does not belong to this transition kind.
    #[error("`{field}` is not allowed in a {kind} transition")]
    TransitionField {
        /// The field.
        field: &'static str,
        /// The kind.
        kind: &'static str,
        /// The field's value.
        span: Loc,
    },
    /// A `given` chain that loops.
    #[error("hypothesis `{name}` is given in terms of itself")]
    GivenCycle {
        /// The hypothesis.
        name: String,
        /// The reference closing the cycle.
        span: Loc,
    },
    /// The free-space template is missing or has contacts.
    #[error("{problem}")]
    FreeTemplate {
        /// What is wrong.
        problem: String,
        /// Where.
        span: Loc,
    },
    /// A prior or statistical setting out of range.
    #[error("setting `{field}` = {value} is out of range: {reason}")]
    BadSetting {
        /// The field.
        field: &'static str,
        /// The value.
        value: f64,
        /// Allowed range.
        reason: &'static str,
        /// The value.
        span: Loc,
    },
    /// Too many of something to analyse.
    #[error("{what}: {found} exceeds the limit of {limit}")]
    Limit {
        /// What.
        what: String,
        /// Count.
        found: usize,
        /// Limit.
        limit: usize,
        /// Where.
        span: Loc,
    },
}

impl LibraryError {
    /// The stable code (see the table in [`crate::library`]).
    pub fn code(&self) -> &'static str {
        use LibraryError::*;
        match self {
            Io { .. } => "E0001",
            TooLarge { .. } => "E0002",
            NotUtf8 { .. } => "E0003",
            TooDeep { .. } => "E0004",
            Syntax { .. } => "E0005",
            Duplicate { .. } => "E0101",
            Unknown { .. } => "E0102",
            BadFrame { .. } => "E0103",
            ContactArity { .. } => "E0104",
            ContactBlock { .. } => "E0105",
            BadMember { .. } => "E0106",
            KindMismatch { .. } => "E0107",
            PartArity { .. } => "E0108",
            CreatePrimitive { .. } => "E0109",
            BadQuantifier { .. } => "E0110",
            TransitionArity { .. } => "E0111",
            TransitionMapping { .. } => "E0112",
            TransitionField { .. } => "E0113",
            GivenCycle { .. } => "E0114",
            FreeTemplate { .. } => "E0116",
            BadSetting { .. } => "E0117",
            Limit { .. } => "E0118",
        }
    }

    /// True when the input could not be read at all (exit code 2 in `check`).
    pub fn is_unreadable(&self) -> bool {
        matches!(
            self,
            LibraryError::Io { .. } | LibraryError::TooLarge { .. } | LibraryError::NotUtf8 { .. }
        )
    }

    /// The span in the file, if any.
    pub fn span(&self) -> Loc {
        use LibraryError::*;
        match self {
            Io { .. } | TooLarge { .. } => None,
            NotUtf8 { offset } => Some(*offset..*offset + 1),
            TooDeep { span, .. }
            | Syntax { span, .. }
            | Duplicate { span, .. }
            | Unknown { span, .. }
            | BadFrame { span, .. }
            | ContactArity { span, .. }
            | ContactBlock { span, .. }
            | BadMember { span, .. }
            | KindMismatch { span, .. }
            | PartArity { span, .. }
            | CreatePrimitive { span, .. }
            | BadQuantifier { span, .. }
            | TransitionArity { span, .. }
            | TransitionMapping { span, .. }
            | TransitionField { span, .. }
            | GivenCycle { span, .. }
            | FreeTemplate { span, .. }
            | BadSetting { span, .. }
            | Limit { span, .. } => span.clone(),
        }
    }

    /// The located diagnostic for file `file`.
    pub fn diagnostic(&self, file: &str) -> Diagnostic {
        use LibraryError::*;
        let mut d = Diagnostic::error(self.code(), self.to_string()).at(file, self.span());
        match self {
            Io { .. } => {}
            TooLarge { .. } => {
                d = d.with_help("split the library or raise the limit with `LoadOptions::max_bytes`")
            }
            NotUtf8 { .. } => d = d.with_help("save the file as UTF-8"),
            TooDeep { .. } => {
                d = d
                    .with_label("nested too deeply")
                    .with_help("a library needs only a few levels; check for unbalanced brackets")
            }
            Syntax { help, .. } => {
                d = d.with_label("here");
                if let Some(h) = help {
                    d = d.with_help(h.clone());
                }
            }
            Duplicate { what, first, .. } => {
                d = d.with_label(format!("second {what} with this name"));
                if first.is_some() {
                    d = d.with_note(format!("{what} names must be unique"));
                }
                d = d.with_help("rename one of them");
            }
            Unknown {
                what,
                suggestion,
                known,
                ..
            } => {
                d = d.with_label(format!("not a known {what}"));
                if suggestion.is_some() {
                    d = d.with_help(dym(suggestion));
                } else if !known.is_empty() && known.len() <= 12 {
                    d = d.with_note(format!("known: {}", known.join(", ")));
                }
            }
            BadFrame { .. } => {
                d = d
                    .with_label("not a frame")
                    .with_help("use \"g\" (gripper, object features) or \"w\" (world, environment features)")
            }
            ContactArity { .. } => d = d.with_label("wrong number of features"),
            ContactBlock { .. } => {
                d = d
                    .with_label("block size differs from the model")
                    .with_help("the roles' parameters, concatenated, must be the model's parameter block (see crate::model)")
            }
            BadMember { .. } => d = d.with_label("invalid member"),
            KindMismatch { .. } => d = d.with_label("wrong kind"),
            PartArity { .. } => d = d.with_label("wrong number of parts"),
            CreatePrimitive { .. } => d = d.with_label("has its own parameters"),
            BadQuantifier { .. } => {
                d = d
                    .with_label("expected `VAR in COLLECTION`")
                    .with_help("write e.g. \"j in vertices\" or \"a in [ex, ey, ez]\"")
            }
            TransitionArity { .. } => d = d.with_label("contact counts do not fit"),
            TransitionMapping { .. } => {
                d = d
                    .with_label("contact types change")
                    .with_help("use `new`/`lost` to say which contact is gained or lost")
            }
            TransitionField { .. } => d = d.with_label("not used by this kind"),
            GivenCycle { .. } => d = d.with_label("closes the cycle"),
            FreeTemplate { .. } => {
                d = d.with_help("declare a template with `contacts: []` named by `free` (default \"free\")")
            }
            BadSetting { .. } => d = d.with_label("out of range"),
            Limit { .. } => d = d.with_label("too many"),
        }
        d
    }
}
