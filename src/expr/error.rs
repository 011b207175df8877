//! Errors of the expression layer. Every variant that points into the source carries a
//! [`Span`] (byte range in the expression string); the library layer maps it into the
//! file and renders it.

use super::ast::Span;
use thiserror::Error;

/// Render an optional "did you mean" suggestion.
fn did_you_mean(s: &Option<String>) -> String {
    match s {
        Some(s) => format!("; did you mean `{s}`?"),
        None => String::new(),
    }
}

/// `a`, `a or b`, `a, b or c`.
fn one_of(items: &[String]) -> String {
    match items {
        [] => String::new(),
        [a] => a.clone(),
        [init @ .., last] => format!("{} or {last}", init.join(", ")),
    }
}

/// `a` or `an` before a kind name.
pub(crate) fn article(kind: &str) -> &'static str {
    match kind.chars().next() {
        Some('a' | 'e' | 'i' | 'o' | 'u') => "an",
        _ => "a",
    }
}

fn opt_hint(h: &Option<String>) -> String {
    match h {
        Some(h) => format!(" ({h})"),
        None => String::new(),
    }
}

/// An error of the expression layer (parse, check, compile or evaluation shape).
#[derive(Clone, Debug, PartialEq, Error)]
pub enum ExprError {
    /// The source is not a well-formed expression.
    #[error("syntax error: expected {}, found {found}{}", one_of(.expected), opt_hint(.hint))]
    Syntax {
        /// Where the parser stopped.
        span: Span,
        /// Human names of what would have been accepted there.
        expected: Vec<String>,
        /// What was found (a quoted token or `end of input`).
        found: String,
        /// A fix, when the mistake is a common one (`=` for `==`).
        hint: Option<String>,
    },
    /// `a == b == c`.
    #[error("comparisons cannot be chained; write `a == b && b == c`")]
    ChainedComparison {
        /// The second `==`.
        span: Span,
    },
    /// A numeric literal that is not a finite `f64`.
    #[error("number `{text}` is out of range")]
    BadNumber {
        /// The literal.
        span: Span,
        /// Its text.
        text: String,
    },
    /// The source is longer than the limit.
    #[error("expression is {len} bytes long; the limit is {max}")]
    TooLong {
        /// The part beyond the limit.
        span: Span,
        /// Actual length.
        len: usize,
        /// The limit.
        max: usize,
    },
    /// Brackets or operators nest deeper than the limit.
    #[error("expression nests deeper than {max} levels; split it into several constraints")]
    TooDeep {
        /// The node (or bracket) beyond the limit.
        span: Span,
        /// The limit.
        max: usize,
    },
    /// An identifier that the scope does not know.
    #[error("unknown identifier `{name}`{}", did_you_mean(.suggestion))]
    UnknownIdent {
        /// The identifier.
        span: Span,
        /// Its name.
        name: String,
        /// The closest known name.
        suggestion: Option<String>,
    },
    /// `f.m` where kind of `f` has no member `m`.
    #[error("{kind} `{base}` has no member `{member}`{}{}", did_you_mean(.suggestion), opt_hint(.hint))]
    UnknownMember {
        /// The member name.
        span: Span,
        /// Source text of the base.
        base: String,
        /// Kind of the base.
        kind: String,
        /// The member name.
        member: String,
        /// The closest member of that kind.
        suggestion: Option<String>,
        /// E.g. "`n` is a member of kind `face`".
        hint: Option<String>,
    },
    /// A member access on something that is not a feature.
    #[error("`.{member}` needs a feature on its left, found {found}")]
    MemberOfNonFeature {
        /// The member name.
        span: Span,
        /// The member name.
        member: String,
        /// Description of the base's type.
        found: String,
    },
    /// A call of an unknown function.
    #[error("unknown function `{name}`{}", did_you_mean(.suggestion))]
    UnknownFunction {
        /// The function name.
        span: Span,
        /// Its name.
        name: String,
        /// The closest built-in function.
        suggestion: Option<String>,
    },
    /// A call with the wrong number of arguments.
    #[error("`{func}` takes {expected} argument{}, found {found}", if *.expected == 1 { "" } else { "s" })]
    Arity {
        /// The call.
        span: Span,
        /// The function.
        func: String,
        /// Expected number of arguments.
        expected: usize,
        /// Given number.
        found: usize,
    },
    /// An operand of the wrong type.
    #[error("{context}: expected {expected}, found {found}{}", opt_hint(.hint))]
    Type {
        /// The offending operand.
        span: Span,
        /// Where (e.g. "left operand of `*`", "argument 1 of `dot`").
        context: String,
        /// What was expected ("a scalar", "a vec3").
        expected: String,
        /// What was found ("a vec3 in {g}").
        found: String,
        /// How to fix it.
        hint: Option<String>,
    },
    /// `==` between values of different shapes (scalar vs vec3, feature vs value).
    #[error("cannot compare {left} with {right}{}", opt_hint(.hint))]
    CompareMismatch {
        /// The comparison.
        span: Span,
        /// Type of the left side.
        left: String,
        /// Type of the right side.
        right: String,
        /// How to fix it.
        hint: Option<String>,
    },
    /// Two vec3 values in different frames combined.
    #[error("frame mismatch in {context}: {left} vector with {right} vector ({hint})")]
    FrameMismatch {
        /// The operation.
        span: Span,
        /// The operation (`+`, `dot`, `==`, ...).
        context: String,
        /// Frame of the left operand.
        left: String,
        /// Frame of the right operand.
        right: String,
        /// Why and what to do.
        hint: String,
    },
    /// A feature of one kind where another kind is expected (whole-feature equality).
    #[error("kind mismatch: `{left}` is {} {left_kind} but `{right}` is {} {right_kind}; only features of the same kind can be equal", article(.left_kind), article(.right_kind))]
    KindMismatch {
        /// The comparison.
        span: Span,
        /// Source of the left side.
        left: String,
        /// Its kind.
        left_kind: String,
        /// Source of the right side.
        right: String,
        /// Its kind.
        right_kind: String,
    },
    /// The top-level expression is not a constraint.
    #[error(
        "expected a constraint (`==`, `&&` or a predicate such as `parallel(u, v)`), found {found}"
    )]
    NotAConstraint {
        /// The expression.
        span: Span,
        /// What it is.
        found: String,
    },
    /// Division by a literal zero.
    #[error("division by zero")]
    DivisionByZero {
        /// The divisor.
        span: Span,
    },
    /// A derived member whose definition refers back to itself.
    #[error("member `{member}` of kind `{kind}` is defined in terms of itself")]
    CyclicMember {
        /// The use that triggered the expansion.
        span: Span,
        /// The kind.
        kind: String,
        /// The member.
        member: String,
    },
    /// A derived member whose definition does not check (see [`check_kind`](super::check_kind)).
    #[error(
        "member `{member}` of kind `{kind}` has an invalid definition `{definition}`: {reason}"
    )]
    BadDerivedMember {
        /// The use of the member.
        span: Span,
        /// The kind.
        kind: String,
        /// The member.
        member: String,
        /// Its definition source.
        definition: String,
        /// The first error of the definition.
        reason: Box<ExprError>,
    },
    /// The scope refers to a kind it does not define.
    #[error("identifier `{name}` is bound to a feature of undeclared kind `{kind}`")]
    UndeclaredKind {
        /// The use.
        span: Span,
        /// The identifier or member path.
        name: String,
        /// The missing kind.
        kind: String,
    },
    /// A binding whose structure does not match its kind (missing slot or parts).
    #[error("feature `{name}` of kind `{kind}` is bound inconsistently: {problem}")]
    BadBinding {
        /// The use.
        span: Span,
        /// The identifier or member path.
        name: String,
        /// Its kind.
        kind: String,
        /// What is wrong.
        problem: String,
    },
    /// `eval` called with buffers of the wrong size (not a source error).
    #[error("eval: {what} has length {found}, expected {expected}")]
    EvalShape {
        /// Which buffer.
        what: &'static str,
        /// Expected length (a minimum for `x`, `offsets`, workspace).
        expected: usize,
        /// Actual length.
        found: usize,
    },
}

impl ExprError {
    /// The span inside the expression source, if the error points into it.
    pub fn span(&self) -> Option<Span> {
        use ExprError::*;
        match self {
            Syntax { span, .. }
            | ChainedComparison { span }
            | BadNumber { span, .. }
            | TooLong { span, .. }
            | TooDeep { span, .. }
            | UnknownIdent { span, .. }
            | UnknownMember { span, .. }
            | MemberOfNonFeature { span, .. }
            | UnknownFunction { span, .. }
            | Arity { span, .. }
            | Type { span, .. }
            | CompareMismatch { span, .. }
            | FrameMismatch { span, .. }
            | KindMismatch { span, .. }
            | NotAConstraint { span, .. }
            | DivisionByZero { span }
            | CyclicMember { span, .. }
            | BadDerivedMember { span, .. }
            | UndeclaredKind { span, .. }
            | BadBinding { span, .. } => Some(*span),
            EvalShape { .. } => None,
        }
    }

    /// A short stable code per variant (for JSON diagnostics), e.g. `expr::unknown-ident`.
    pub fn code(&self) -> &'static str {
        use ExprError::*;
        match self {
            Syntax { .. } => "expr::syntax",
            ChainedComparison { .. } => "expr::chained-comparison",
            BadNumber { .. } => "expr::bad-number",
            TooLong { .. } => "expr::too-long",
            TooDeep { .. } => "expr::too-deep",
            UnknownIdent { .. } => "expr::unknown-ident",
            UnknownMember { .. } => "expr::unknown-member",
            MemberOfNonFeature { .. } => "expr::member-of-non-feature",
            UnknownFunction { .. } => "expr::unknown-function",
            Arity { .. } => "expr::arity",
            Type { .. } => "expr::type",
            CompareMismatch { .. } => "expr::compare-mismatch",
            FrameMismatch { .. } => "expr::frame-mismatch",
            KindMismatch { .. } => "expr::kind-mismatch",
            NotAConstraint { .. } => "expr::not-a-constraint",
            DivisionByZero { .. } => "expr::division-by-zero",
            CyclicMember { .. } => "expr::cyclic-member",
            BadDerivedMember { .. } => "expr::bad-derived-member",
            UndeclaredKind { .. } => "expr::undeclared-kind",
            BadBinding { .. } => "expr::bad-binding",
            EvalShape { .. } => "expr::eval-shape",
        }
    }
}
