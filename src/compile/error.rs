//! Errors of the compile layer: expressions, the transition graph and the
//! constraint analysis.

use crate::diag::Diagnostic;
use crate::expr::ExprError;
use crate::library::Loc;
use thiserror::Error;

/// An error (or warning) found while compiling a resolved library.
#[derive(Debug, Error)]
pub enum CompileError {
    /// An expression that does not parse or check.
    #[error("in {context}: {error}")]
    Expr {
        /// Which hypothesis / member / normalisation.
        context: String,
        /// The expression error.
        error: ExprError,
        /// The error's span mapped into the file.
        span: Loc,
    },
    /// A template no transition path from free space reaches.
    #[error("template `{template}` is unreachable from `{free}`")]
    Unreachable {
        /// The template.
        template: String,
        /// The free template.
        free: String,
        /// Its name.
        span: Loc,
    },
    /// A template no transition leaves (other than false alarms).
    #[error("template `{template}` has no way out: no gain or loss transition leaves it")]
    NoWayOut {
        /// The template.
        template: String,
        /// Its name.
        span: Loc,
    },
    /// A part of a created feature that is not a role or quantifier variable.
    #[error("`{name}` in the parts of a created {kind} is not a feature role or quantifier variable here")]
    UnknownPart {
        /// The name.
        name: String,
        /// The created kind.
        kind: String,
        /// Closest name.
        suggestion: Option<String>,
        /// Its use.
        span: Loc,
    },
    /// A part of a created feature of the wrong kind.
    #[error("part `{part}` of a {kind} must be a {expected}, but `{name}` is a {found}")]
    PartKind {
        /// The created kind.
        kind: String,
        /// The part name.
        part: String,
        /// Expected kind.
        expected: String,
        /// Given feature.
        name: String,
        /// Its kind.
        found: String,
        /// Its use.
        span: Loc,
    },
    /// No feasible point: the constraints contradict each other (or the given ones).
    #[error("hypothesis `{hypothesis}` is inconsistent: no point satisfies its constraints{given} (residual {residual:.2e} after projection)")]
    Inconsistent {
        /// The hypothesis (with instance).
        hypothesis: String,
        /// " together with the given hypotheses" or "".
        given: String,
        /// Best residual norm reached.
        residual: f64,
        /// Its name.
        span: Loc,
    },
    /// Same constraint manifold as another hypothesis.
    #[error("hypothesis `{hypothesis}` is redundant with `{other}`: both define the same constraint manifold")]
    Redundant {
        /// The hypothesis.
        hypothesis: String,
        /// The other one.
        other: String,
        /// Its name.
        span: Loc,
    },
    /// The constraints add no reduction to the given ones.
    #[error("hypothesis `{hypothesis}` reduces nothing: its constraints are implied by the given hypotheses")]
    NoReduction {
        /// The hypothesis.
        hypothesis: String,
        /// Its name.
        span: Loc,
    },
    /// Declared parameter count differs from the compiled one.
    #[error("hypothesis `{hypothesis}` declares {declared} parameters, but its constraints leave {compiled}")]
    ParamCount {
        /// The hypothesis.
        hypothesis: String,
        /// Declared.
        declared: usize,
        /// Compiled (distinct counts over instances, comma separated).
        compiled: String,
        /// Primitive parameters of the template.
        primitive: usize,
        /// Rank of the constraint Jacobian.
        rank: String,
        /// The declared number.
        span: Loc,
    },
    /// Rows that are linearly dependent on the others (warning).
    #[error("hypothesis `{hypothesis}`{instance} has {redundant} linearly dependent constraint row(s) ({rows} rows, rank {rank})")]
    DependentRows {
        /// The hypothesis.
        hypothesis: String,
        /// " (instance `...`)" or "".
        instance: String,
        /// Row count.
        rows: usize,
        /// Added rank.
        rank: usize,
        /// rows − rank.
        redundant: usize,
        /// Its name.
        span: Loc,
    },
    /// A given hypothesis with no consistent instance in this context.
    #[error("given hypothesis `{given}` has no consistent instance in template `{template}`")]
    GivenUnusable {
        /// The given hypothesis.
        given: String,
        /// The template.
        template: String,
        /// The reference.
        span: Loc,
    },
    /// A given hypothesis that uses a role the current template lacks.
    #[error(
        "given hypothesis `{given}` uses role `{role}`, which template `{template}` does not have"
    )]
    GivenRole {
        /// The given hypothesis.
        given: String,
        /// The missing role.
        role: String,
        /// The template.
        template: String,
        /// The `given` reference.
        span: Loc,
    },
    /// A quantifier over existing features with nothing to range over in the typical
    /// context (warning: the analysis could not check the hypothesis).
    #[error("hypothesis `{hypothesis}` has no instance in the typical context of template `{template}` (no existing {collection} for `{var}`)")]
    NoInstance {
        /// The hypothesis.
        hypothesis: String,
        /// The template.
        template: String,
        /// The collection.
        collection: String,
        /// The variable.
        var: String,
        /// Its name.
        span: Loc,
    },
    /// Too many instances to analyse.
    #[error("hypothesis `{hypothesis}` expands to {found} instances; the limit is {limit}")]
    TooManyInstances {
        /// The hypothesis.
        hypothesis: String,
        /// Count.
        found: usize,
        /// Limit.
        limit: usize,
        /// Its name.
        span: Loc,
    },
}

impl CompileError {
    /// Stable code.
    pub fn code(&self) -> &'static str {
        use CompileError::*;
        match self {
            Expr { .. } => "E0201",
            Unreachable { .. } => "E0202",
            NoWayOut { .. } => "E0203",
            UnknownPart { .. } => "E0204",
            PartKind { .. } => "E0205",
            Inconsistent { .. } => "E0206",
            Redundant { .. } => "E0207",
            NoReduction { .. } => "E0208",
            ParamCount { .. } => "E0209",
            DependentRows { .. } => "W0210",
            GivenUnusable { .. } => "E0211",
            NoInstance { .. } => "W0212",
            TooManyInstances { .. } => "E0213",
            GivenRole { .. } => "E0214",
        }
    }

    /// True for warnings (the library is still usable).
    pub fn is_warning(&self) -> bool {
        matches!(
            self,
            CompileError::DependentRows { .. } | CompileError::NoInstance { .. }
        )
    }

    /// The span in the file.
    pub fn span(&self) -> Loc {
        use CompileError::*;
        match self {
            Expr { span, .. }
            | Unreachable { span, .. }
            | NoWayOut { span, .. }
            | UnknownPart { span, .. }
            | PartKind { span, .. }
            | Inconsistent { span, .. }
            | Redundant { span, .. }
            | NoReduction { span, .. }
            | ParamCount { span, .. }
            | DependentRows { span, .. }
            | GivenUnusable { span, .. }
            | NoInstance { span, .. }
            | TooManyInstances { span, .. }
            | GivenRole { span, .. } => span.clone(),
        }
    }

    /// The located diagnostic for file `file`.
    pub fn diagnostic(&self, file: &str) -> Diagnostic {
        use CompileError::*;
        let msg = match self {
            Expr { context, error, .. } => format!("{} (in {context})", expr_headline(error)),
            _ => self.to_string(),
        };
        let mut d = if self.is_warning() {
            Diagnostic::warning(self.code(), msg)
        } else {
            Diagnostic::error(self.code(), msg)
        }
        .at(file, self.span());
        match self {
            Expr { error, .. } => {
                d = d.with_label(expr_label(error)).with_note(format!("expression error `{}`", error.code()));
                if let Some(h) = expr_help(error) {
                    d = d.with_help(h);
                }
            }
            Unreachable { free, .. } => {
                d = d
                    .with_label("no path leads here")
                    .with_help(format!("add a gain transition into this template (from `{free}` or a reachable template)"))
            }
            NoWayOut { .. } => {
                d = d
                    .with_label("dead end")
                    .with_help("add a loss transition (contact loss) or a gain transition leaving it")
            }
            UnknownPart { suggestion, .. } => {
                d = d.with_label("unknown feature");
                if let Some(s) = suggestion {
                    d = d.with_help(format!("did you mean `{s}`?"));
                }
            }
            PartKind { .. } => d = d.with_label("wrong kind"),
            Inconsistent { .. } => {
                d = d
                    .with_label("no feasible point")
                    .with_help("remove the contradicting constraint, or check the `given` hypotheses")
            }
            Redundant { other, .. } => {
                d = d
                    .with_label("same manifold")
                    .with_note("judged by the rank of the constraint Jacobians at random feasible points")
                    .with_help(format!("remove this hypothesis or `{other}`"))
            }
            NoReduction { .. } => {
                d = d
                    .with_label("adds no constraint")
                    .with_help("remove it, or remove the given hypothesis that implies it")
            }
            ParamCount {
                primitive, rank, ..
            } => {
                d = d
                    .with_label("declared here")
                    .with_note(format!("{primitive} primitive parameters - rank {rank} of the constraint Jacobian at random feasible points"))
            }
            DependentRows { .. } => {
                d = d
                    .with_label("dependent rows")
                    .with_help("a minimal set of constraints keeps the IEKF projection well conditioned")
            }
            GivenUnusable { .. } => d = d.with_label("cannot hold here"),
            NoInstance { .. } => d = d.with_label("not analysed"),
            TooManyInstances { .. } => d = d.with_label("too many instances"),
            GivenRole { .. } => {
                d = d
                    .with_label("role missing here")
                    .with_help("give hypotheses of templates whose roles this template shares")
            }
        }
        d
    }
}

fn expr_headline(e: &ExprError) -> String {
    match e {
        ExprError::Syntax { .. } => format!("expression {e}"),
        _ => e.to_string(),
    }
}

fn expr_label(e: &ExprError) -> &'static str {
    match e {
        ExprError::Syntax { .. } => "syntax error",
        ExprError::UnknownIdent { .. } => "unknown identifier",
        ExprError::UnknownMember { .. } => "unknown member",
        ExprError::UnknownFunction { .. } => "unknown function",
        ExprError::FrameMismatch { .. } => "frames differ",
        ExprError::KindMismatch { .. } => "kinds differ",
        ExprError::Arity { .. } => "wrong number of arguments",
        ExprError::Type { .. } => "wrong type",
        _ => "here",
    }
}

fn expr_help(e: &ExprError) -> Option<String> {
    match e {
        ExprError::UnknownIdent {
            suggestion: Some(s),
            ..
        }
        | ExprError::UnknownMember {
            suggestion: Some(s),
            ..
        }
        | ExprError::UnknownFunction {
            suggestion: Some(s),
            ..
        } => Some(format!("did you mean `{s}`?")),
        _ => None,
    }
}
