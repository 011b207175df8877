//! Abstract syntax tree of the constraint expression language, with byte spans.

use std::fmt;

/// A byte range `start..end` inside the expression source string.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default, PartialOrd, Ord)]
pub struct Span {
    /// First byte.
    pub start: usize,
    /// One past the last byte.
    pub end: usize,
}

impl Span {
    /// The span `start..end`.
    pub fn new(start: usize, end: usize) -> Span {
        Span { start, end }
    }
    /// The smallest span covering both.
    pub fn to(self, other: Span) -> Span {
        Span::new(self.start.min(other.start), self.end.max(other.end))
    }
    /// Length in bytes.
    pub fn len(&self) -> usize {
        self.end.saturating_sub(self.start)
    }
    /// True for an empty span.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// The span as a `Range<usize>` (for slicing the source).
    pub fn range(&self) -> std::ops::Range<usize> {
        self.start..self.end
    }
}

impl From<Span> for std::ops::Range<usize> {
    fn from(s: Span) -> Self {
        s.range()
    }
}

impl From<Span> for miette::SourceSpan {
    fn from(s: Span) -> Self {
        (s.start, s.len()).into()
    }
}

/// Binary operators.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum BinOp {
    /// `+`
    Add,
    /// `-`
    Sub,
    /// `*`
    Mul,
    /// `/`
    Div,
    /// `==` (a constraint: 1 residual for scalars, 3 for vec3, one per parameter for
    /// whole features)
    Eq,
    /// `&&` (conjunction of constraints)
    And,
}

impl BinOp {
    /// Source spelling.
    pub fn symbol(self) -> &'static str {
        match self {
            BinOp::Add => "+",
            BinOp::Sub => "-",
            BinOp::Mul => "*",
            BinOp::Div => "/",
            BinOp::Eq => "==",
            BinOp::And => "&&",
        }
    }
    /// Binding strength: larger binds tighter. `&&` 1, `==` 2, `+ -` 3, `* /` 4
    /// (unary minus is 5, postfix member access and calls 6).
    pub fn precedence(self) -> u8 {
        match self {
            BinOp::And => 1,
            BinOp::Eq => 2,
            BinOp::Add | BinOp::Sub => 3,
            BinOp::Mul | BinOp::Div => 4,
        }
    }
}

/// An expression node with its span in the source.
#[derive(Clone, Debug, PartialEq)]
pub struct Expr {
    /// What the node is.
    pub kind: ExprKind,
    /// Bytes of the source this node covers.
    pub span: Span,
}

/// The node kinds.
#[derive(Clone, Debug, PartialEq)]
pub enum ExprKind {
    /// A numeric literal.
    Num(f64),
    /// A bare identifier (`v1`, `ex`, a quantifier variable).
    Ident(String),
    /// Member access `base.name`.
    Member {
        /// The expression left of the dot.
        base: Box<Expr>,
        /// The member name.
        name: String,
        /// Span of the member name alone.
        name_span: Span,
    },
    /// Unary minus.
    Neg(Box<Expr>),
    /// A binary operation.
    Binary {
        /// The operator.
        op: BinOp,
        /// Span of the operator token.
        op_span: Span,
        /// Left operand.
        lhs: Box<Expr>,
        /// Right operand.
        rhs: Box<Expr>,
    },
    /// A function call `name(args...)`.
    Call {
        /// Function name.
        name: String,
        /// Span of the function name alone.
        name_span: Span,
        /// Arguments.
        args: Vec<Expr>,
    },
}

impl Expr {
    /// Nesting depth of the tree (a leaf has depth 1).
    pub fn depth(&self) -> usize {
        match &self.kind {
            ExprKind::Num(_) | ExprKind::Ident(_) => 1,
            ExprKind::Member { base, .. } => 1 + base.depth(),
            ExprKind::Neg(e) => 1 + e.depth(),
            ExprKind::Binary { lhs, rhs, .. } => 1 + lhs.depth().max(rhs.depth()),
            ExprKind::Call { args, .. } => 1 + args.iter().map(Expr::depth).max().unwrap_or(0),
        }
    }

    /// The expression with every binary and unary operation wrapped in parentheses
    /// (shows how precedence grouped the source).
    pub fn fully_parenthesized(&self) -> String {
        let mut s = String::new();
        self.write_full(&mut s);
        s
    }

    fn write_full(&self, out: &mut String) {
        match &self.kind {
            ExprKind::Num(v) => out.push_str(&fmt_num(*v)),
            ExprKind::Ident(n) => out.push_str(n),
            ExprKind::Member { base, name, .. } => {
                base.write_full(out);
                out.push('.');
                out.push_str(name);
            }
            ExprKind::Neg(e) => {
                out.push_str("(-");
                e.write_full(out);
                out.push(')');
            }
            ExprKind::Binary { op, lhs, rhs, .. } => {
                out.push('(');
                lhs.write_full(out);
                out.push(' ');
                out.push_str(op.symbol());
                out.push(' ');
                rhs.write_full(out);
                out.push(')');
            }
            ExprKind::Call { name, args, .. } => {
                out.push_str(name);
                out.push('(');
                for (i, a) in args.iter().enumerate() {
                    if i > 0 {
                        out.push_str(", ");
                    }
                    a.write_full(out);
                }
                out.push(')');
            }
        }
    }

    /// Precedence of this node as an operand (6 for atoms, postfix and calls).
    fn prec(&self) -> u8 {
        match &self.kind {
            ExprKind::Binary { op, .. } => op.precedence(),
            ExprKind::Neg(_) => 5,
            _ => 6,
        }
    }

    /// True when two trees are equal ignoring spans.
    pub fn same_shape(&self, other: &Expr) -> bool {
        match (&self.kind, &other.kind) {
            (ExprKind::Num(a), ExprKind::Num(b)) => a == b,
            (ExprKind::Ident(a), ExprKind::Ident(b)) => a == b,
            (
                ExprKind::Member {
                    base: a, name: n, ..
                },
                ExprKind::Member {
                    base: b, name: m, ..
                },
            ) => n == m && a.same_shape(b),
            (ExprKind::Neg(a), ExprKind::Neg(b)) => a.same_shape(b),
            (
                ExprKind::Binary {
                    op: o1,
                    lhs: l1,
                    rhs: r1,
                    ..
                },
                ExprKind::Binary {
                    op: o2,
                    lhs: l2,
                    rhs: r2,
                    ..
                },
            ) => o1 == o2 && l1.same_shape(l2) && r1.same_shape(r2),
            (
                ExprKind::Call {
                    name: n1, args: a1, ..
                },
                ExprKind::Call {
                    name: n2, args: a2, ..
                },
            ) => {
                n1 == n2 && a1.len() == a2.len() && a1.iter().zip(a2).all(|(x, y)| x.same_shape(y))
            }
            _ => false,
        }
    }
}

/// Shortest decimal spelling that parses back to the same `f64`.
pub(crate) fn fmt_num(v: f64) -> String {
    if v == 0.0 || (1e-6..1e15).contains(&v.abs()) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// Canonical pretty-printing with the minimal parentheses (re-parses to the same tree).
impl fmt::Display for Expr {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.kind {
            ExprKind::Num(v) => write!(f, "{}", fmt_num(*v)),
            ExprKind::Ident(n) => write!(f, "{n}"),
            ExprKind::Member { base, name, .. } => {
                if base.prec() < 6 || matches!(base.kind, ExprKind::Num(_)) {
                    write!(f, "({base}).{name}")
                } else {
                    write!(f, "{base}.{name}")
                }
            }
            ExprKind::Neg(e) => {
                if e.prec() < 5 {
                    write!(f, "-({e})")
                } else {
                    write!(f, "-{e}")
                }
            }
            ExprKind::Binary { op, lhs, rhs, .. } => {
                let p = op.precedence();
                // Left-associative: the left operand may have equal precedence, the
                // right operand must bind strictly tighter. `==` does not chain.
                let lp = if *op == BinOp::Eq { p + 1 } else { p };
                if lhs.prec() < lp {
                    write!(f, "({lhs})")?;
                } else {
                    write!(f, "{lhs}")?;
                }
                write!(f, " {} ", op.symbol())?;
                if rhs.prec() <= p {
                    write!(f, "({rhs})")
                } else {
                    write!(f, "{rhs}")
                }
            }
            ExprKind::Call { name, args, .. } => {
                write!(f, "{name}(")?;
                for (i, a) in args.iter().enumerate() {
                    if i > 0 {
                        write!(f, ", ")?;
                    }
                    write!(f, "{a}")?;
                }
                write!(f, ")")
            }
        }
    }
}
