//! Type, frame and kind checking, and lowering to the tape (one pass: checking *is*
//! lowering; a failed sub-expression becomes a poison value so that every independent
//! error of an expression is reported once, without cascades).

use super::ast::{BinOp, Expr, ExprKind, Span};
use super::error::ExprError;
use super::parser::parse;
use super::scope::{Binding, FeatureBinding, Frame, KindDef, MemberDef, Scope};
use super::tape::{CompiledConstraint, Equation, Merge, Node, SlotUse, TapeBuilder};
use super::MAX_DEPTH;

/// The type of a checked expression.
#[derive(Clone, Debug, PartialEq)]
pub enum Type {
    /// A scalar.
    Scalar,
    /// A 3-vector in a frame.
    Vec3(Frame),
    /// A feature of a kind.
    Feature(String),
    /// A constraint with this many residuals.
    Constraint(usize),
}

/// A built-in function.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Function {
    /// Name.
    pub name: &'static str,
    /// Number of arguments.
    pub arity: usize,
    /// Signature and meaning.
    pub doc: &'static str,
}

const FUNCTIONS: &[Function] = &[
    Function {
        name: "dot",
        arity: 2,
        doc: "dot(u: vec3, v: vec3) -> scalar",
    },
    Function {
        name: "cross",
        arity: 2,
        doc: "cross(u: vec3, v: vec3) -> vec3",
    },
    Function {
        name: "norm",
        arity: 1,
        doc: "norm(u: vec3) -> scalar = sqrt(dot(u, u)); not differentiable at 0, prefer cross(..) == 0",
    },
    Function {
        name: "sqrt",
        arity: 1,
        doc: "sqrt(s: scalar) -> scalar, guarded: sqrt(max(s, 0)), derivative 0 at 0",
    },
    Function {
        name: "vec3",
        arity: 3,
        doc: "vec3(x, y, z: scalar) -> frame-free vec3",
    },
    Function {
        name: "parallel",
        arity: 2,
        doc: "parallel(u, v: vec3) -> constraint cross(u, v) == 0 (3 residuals, rank 2)",
    },
    Function {
        name: "perpendicular",
        arity: 2,
        doc: "perpendicular(u, v: vec3) -> constraint dot(u, v) == 0",
    },
    Function {
        name: "on_line",
        arity: 3,
        doc: "on_line(p, a, b: vec3) -> constraint cross(p - a, b - a) == 0: p on the line through a and b",
    },
    Function {
        name: "in_plane",
        arity: 3,
        doc: "in_plane(p, q, n: vec3) -> constraint dot(p - q, n) == 0: p in the plane through q with normal n",
    },
    Function {
        name: "coincide",
        arity: 2,
        doc: "coincide(f, g: feature) -> constraint f == g (same kind; recorded as a merge)",
    },
];

/// The built-in functions and predicates.
pub fn functions() -> &'static [Function] {
    FUNCTIONS
}

/// The closest candidate within a small edit distance.
pub(crate) fn suggest<'x>(name: &str, cands: impl IntoIterator<Item = &'x str>) -> Option<String> {
    let limit = (name.chars().count() / 3).max(1);
    let mut best: Option<(usize, f64, &str)> = None;
    for c in cands {
        if c == name {
            continue;
        }
        let d = strsim::damerau_levenshtein(&name.to_lowercase(), &c.to_lowercase());
        if d > limit || d >= name.chars().count().max(c.chars().count()) {
            continue;
        }
        let jw = strsim::jaro_winkler(name, c);
        let better = match best {
            None => true,
            Some((bd, bj, _)) => d < bd || (d == bd && jw > bj),
        };
        if better {
            best = Some((d, jw, c));
        }
    }
    best.map(|(_, _, c)| c.to_string())
}

/// One equation of a constraint value during lowering.
#[derive(Clone, Debug)]
struct Eqn {
    span: Span,
    text: String,
    roots: Vec<Node>,
    merges: Vec<Merge>,
}

/// A lowered value.
#[derive(Clone, Debug)]
enum Val {
    Scalar(Node),
    Vec3([Node; 3], Frame),
    Feature {
        fb: FeatureBinding,
        name: String,
    },
    Constraint(Vec<Eqn>),
    /// An operand that already produced an error.
    Poison,
}

/// Where identifiers resolve.
#[derive(Clone)]
enum Env<'a> {
    /// The caller's scope.
    Top,
    /// Inside the definition of a derived member of `kind` for the feature `fb`.
    Derived {
        kind: &'a KindDef,
        fb: FeatureBinding,
        name: String,
    },
}

struct Ctx<'a> {
    scope: &'a dyn Scope,
    tb: TapeBuilder,
    errors: Vec<ExprError>,
    slots: Vec<SlotUse>,
    /// Derived members being expanded (cycle detection).
    expanding: Vec<(String, String)>,
}

use super::error::article;

impl<'a> Ctx<'a> {
    fn new(scope: &'a dyn Scope) -> Ctx<'a> {
        Ctx {
            scope,
            tb: TapeBuilder::default(),
            errors: Vec::new(),
            slots: Vec::new(),
            expanding: Vec::new(),
        }
    }

    fn err(&mut self, e: ExprError) -> Val {
        self.errors.push(e);
        Val::Poison
    }

    fn describe(&self, v: &Val) -> String {
        match v {
            Val::Scalar(_) => "a scalar".into(),
            Val::Vec3(_, Frame::Free) => "a frame-free vec3".into(),
            Val::Vec3(_, f) => format!("a vec3 in {f}"),
            Val::Feature { fb, name } => {
                format!("the {} `{name}`", fb.kind)
            }
            Val::Constraint(_) => "a constraint".into(),
            Val::Poison => "an invalid value".into(),
        }
    }

    /// Hint for a feature used where a value is needed: its value members.
    fn member_hint(&self, v: &Val) -> Option<String> {
        let Val::Feature { fb, name } = v else {
            return None;
        };
        let kind = self.scope.kind(&fb.kind)?;
        let ms: Vec<String> = kind
            .members
            .iter()
            .map(|m| format!("`{name}.{}`", m.name))
            .collect();
        if ms.is_empty() {
            None
        } else {
            Some(format!("use one of its members: {}", ms.join(", ")))
        }
    }

    fn record_slot(&mut self, slot: usize, kind: &KindDef, name: &str) {
        if !self.slots.iter().any(|s| s.slot == slot) {
            self.slots.push(SlotUse {
                slot,
                kind: kind.name.clone(),
                name: name.to_string(),
                n_params: kind.params.len(),
            });
        }
    }

    /// Parameter `i` of feature `fb` as a tape input.
    fn param(
        &mut self,
        fb: &FeatureBinding,
        kind: &KindDef,
        i: usize,
        name: &str,
        span: Span,
    ) -> Option<Node> {
        let Some(slot) = fb.slot else {
            self.errors.push(ExprError::BadBinding {
                span,
                name: name.into(),
                kind: kind.name.clone(),
                problem: "the kind has parameters but the feature has no slot".into(),
            });
            return None;
        };
        if i >= kind.params.len() {
            self.errors.push(ExprError::BadBinding {
                span,
                name: name.into(),
                kind: kind.name.clone(),
                problem: format!(
                    "a member refers to parameter {i} but the kind declares {}",
                    kind.params.len()
                ),
            });
            return None;
        }
        self.record_slot(slot, kind, name);
        Some(self.tb.input(slot, i))
    }

    fn kind_of(&mut self, fb: &FeatureBinding, name: &str, span: Span) -> Option<&'a KindDef> {
        match self.scope.kind(&fb.kind) {
            Some(k) => Some(k),
            None => {
                self.errors.push(ExprError::UndeclaredKind {
                    span,
                    name: name.into(),
                    kind: fb.kind.clone(),
                });
                None
            }
        }
    }

    fn lower(&mut self, e: &Expr, env: &Env<'a>) -> Val {
        match &e.kind {
            ExprKind::Num(v) => Val::Scalar(self.tb.constant(*v)),
            ExprKind::Ident(name) => self.ident(name, e.span, env),
            ExprKind::Member {
                base,
                name,
                name_span,
            } => {
                let b = self.lower(base, env);
                self.member(b, base.span, name, *name_span, e.span)
            }
            ExprKind::Neg(inner) => match self.lower(inner, env) {
                Val::Scalar(n) => Val::Scalar(self.tb.neg(n)),
                Val::Vec3(v, f) => Val::Vec3(v.map(|c| self.tb.neg(c)), f),
                Val::Poison => Val::Poison,
                other => {
                    let found = self.describe(&other);
                    let hint = self.member_hint(&other);
                    self.err(ExprError::Type {
                        span: inner.span,
                        context: "operand of unary `-`".into(),
                        expected: "a scalar or a vec3".into(),
                        found,
                        hint,
                    })
                }
            },
            ExprKind::Binary {
                op,
                op_span,
                lhs,
                rhs,
            } => {
                let l = self.lower(lhs, env);
                let r = self.lower(rhs, env);
                self.binary(*op, *op_span, e, lhs, rhs, l, r)
            }
            ExprKind::Call {
                name,
                name_span,
                args,
            } => {
                let vals: Vec<Val> = args.iter().map(|a| self.lower(a, env)).collect();
                self.call(name, *name_span, e, args, vals)
            }
        }
    }

    fn binding_val(&mut self, b: Binding, name: &str) -> Val {
        match b {
            Binding::Feature(fb) => Val::Feature {
                fb,
                name: name.to_string(),
            },
            Binding::Scalar(c) => Val::Scalar(self.tb.constant(c)),
            Binding::Vec3 { value, frame } => Val::Vec3(value.map(|c| self.tb.constant(c)), frame),
        }
    }

    fn ident(&mut self, name: &str, span: Span, env: &Env<'a>) -> Val {
        match env {
            Env::Top => match self.scope.resolve(name) {
                Some(b) => self.binding_val(b, name),
                None => {
                    let names = self.scope.names();
                    let suggestion = suggest(name, names.iter().map(String::as_str));
                    self.err(ExprError::UnknownIdent {
                        span,
                        name: name.into(),
                        suggestion,
                    })
                }
            },
            Env::Derived {
                kind,
                fb,
                name: fname,
            } => {
                if let Some(i) = kind.part(name) {
                    return self.part(fb, kind, i, fname, span);
                }
                if kind.member(name).is_some() {
                    let base = Val::Feature {
                        fb: fb.clone(),
                        name: fname.clone(),
                    };
                    return self.member(base, span, name, span, span);
                }
                match self.scope.resolve(name) {
                    Some(b @ (Binding::Scalar(_) | Binding::Vec3 { .. })) => {
                        self.binding_val(b, name)
                    }
                    _ => {
                        let mut cands: Vec<String> =
                            kind.parts.iter().map(|(n, _)| n.clone()).collect();
                        cands.extend(kind.members.iter().map(|m| m.name.clone()));
                        for n in self.scope.names() {
                            if matches!(
                                self.scope.resolve(&n),
                                Some(Binding::Scalar(_) | Binding::Vec3 { .. })
                            ) {
                                cands.push(n);
                            }
                        }
                        let suggestion = suggest(name, cands.iter().map(String::as_str));
                        self.err(ExprError::UnknownIdent {
                            span,
                            name: name.into(),
                            suggestion,
                        })
                    }
                }
            }
        }
    }

    fn part(
        &mut self,
        fb: &FeatureBinding,
        kind: &KindDef,
        i: usize,
        fname: &str,
        span: Span,
    ) -> Val {
        let (pname, pkind) = &kind.parts[i];
        let full = format!("{fname}.{pname}");
        match fb.parts.get(i) {
            Some(p) if &p.kind == pkind => Val::Feature {
                fb: p.clone(),
                name: full,
            },
            Some(p) => self.err(ExprError::BadBinding {
                span,
                name: full,
                kind: kind.name.clone(),
                problem: format!(
                    "part `{pname}` must be {} {pkind} but is bound to {} {}",
                    article(pkind),
                    article(&p.kind),
                    p.kind
                ),
            }),
            None => self.err(ExprError::BadBinding {
                span,
                name: full,
                kind: kind.name.clone(),
                problem: format!(
                    "the kind has {} parts but the feature is bound with {}",
                    kind.parts.len(),
                    fb.parts.len()
                ),
            }),
        }
    }

    fn member(
        &mut self,
        base: Val,
        base_span: Span,
        member: &str,
        name_span: Span,
        span: Span,
    ) -> Val {
        let (fb, fname) = match base {
            Val::Feature { fb, name } => (fb, name),
            Val::Poison => return Val::Poison,
            other => {
                let found = self.describe(&other);
                return self.err(ExprError::MemberOfNonFeature {
                    span: name_span,
                    member: member.into(),
                    found,
                });
            }
        };
        let Some(kind) = self.kind_of(&fb, &fname, base_span) else {
            return Val::Poison;
        };
        if let Some(problem) = binding_problem(&fb, kind) {
            return self.err(ExprError::BadBinding {
                span: base_span,
                name: fname,
                kind: kind.name.clone(),
                problem,
            });
        }
        if let Some(m) = kind.member(member) {
            return match &m.def {
                MemberDef::Param(i) => match self.param(&fb, kind, *i, &fname, span) {
                    Some(n) => Val::Scalar(n),
                    None => Val::Poison,
                },
                MemberDef::Vec3(ix) => {
                    let mut out = [0; 3];
                    for (o, &i) in out.iter_mut().zip(ix) {
                        match self.param(&fb, kind, i, &fname, span) {
                            Some(n) => *o = n,
                            None => return Val::Poison,
                        }
                    }
                    Val::Vec3(out, kind.frame)
                }
                MemberDef::Derived(def) => self.derived(kind, member, def, fb, &fname, span),
            };
        }
        if let Some(i) = kind.part(member) {
            return self.part(&fb, kind, i, &fname, span);
        }
        let mut cands: Vec<&str> = kind.members.iter().map(|m| m.name.as_str()).collect();
        cands.extend(kind.parts.iter().map(|(n, _)| n.as_str()));
        let suggestion = suggest(member, cands);
        let others: Vec<String> =
            self.scope
                .kind_names()
                .into_iter()
                .filter(|k| {
                    k != &kind.name
                        && self.scope.kind(k).is_some_and(|kd| {
                            kd.member(member).is_some() || kd.part(member).is_some()
                        })
                })
                .map(|k| format!("`{k}`"))
                .collect();
        let hint = if others.is_empty() {
            None
        } else {
            Some(format!(
                "`{member}` is a member of kind {}",
                others.join(", ")
            ))
        };
        self.err(ExprError::UnknownMember {
            span: name_span,
            base: fname,
            kind: kind.name.clone(),
            member: member.into(),
            suggestion,
            hint,
        })
    }

    #[allow(clippy::too_many_arguments)]
    fn derived(
        &mut self,
        kind: &'a KindDef,
        member: &str,
        def: &str,
        fb: FeatureBinding,
        fname: &str,
        span: Span,
    ) -> Val {
        let key = (kind.name.clone(), member.to_string());
        if self.expanding.contains(&key) || self.expanding.len() >= MAX_DEPTH {
            return self.err(ExprError::CyclicMember {
                span,
                kind: kind.name.clone(),
                member: member.into(),
            });
        }
        let ast = match parse(def) {
            Ok(a) => a,
            Err(reason) => {
                return self.err(ExprError::BadDerivedMember {
                    span,
                    kind: kind.name.clone(),
                    member: member.into(),
                    definition: def.into(),
                    reason: Box::new(reason),
                })
            }
        };
        let saved_errors = std::mem::take(&mut self.errors);
        self.expanding.push(key);
        let env = Env::Derived {
            kind,
            fb,
            name: fname.to_string(),
        };
        let v = self.lower(&ast, &env);
        self.expanding.pop();
        let inner = std::mem::replace(&mut self.errors, saved_errors);
        if let Some(first) = inner.into_iter().next() {
            // A cycle is reported at the outermost use, as itself.
            if let ExprError::CyclicMember { kind, member, .. } = first {
                return self.err(ExprError::CyclicMember { span, kind, member });
            }
            return self.err(ExprError::BadDerivedMember {
                span,
                kind: kind.name.clone(),
                member: member.into(),
                definition: def.into(),
                reason: Box::new(first),
            });
        }
        match v {
            Val::Scalar(_) | Val::Vec3(..) | Val::Feature { .. } | Val::Poison => v,
            Val::Constraint(_) => self.err(ExprError::BadDerivedMember {
                span,
                kind: kind.name.clone(),
                member: member.into(),
                definition: def.into(),
                reason: Box::new(ExprError::Type {
                    span: ast.span,
                    context: "derived member".into(),
                    expected: "a scalar, a vec3 or a feature".into(),
                    found: "a constraint".into(),
                    hint: None,
                }),
            }),
        }
    }

    fn frame_mismatch(&mut self, span: Span, context: &str, a: Frame, b: Frame) -> Val {
        self.err(ExprError::FrameMismatch {
            span,
            context: context.into(),
            left: a.label().into(),
            right: b.label().into(),
            hint: "{g} (object) and {w} (environment) are related only through the \
                   time-varying gripper pose; relate them through a contact, e.g. a face \
                   equality, or use axes of the same frame"
                .into(),
        })
    }

    /// Type error for a non-value operand (feature, constraint).
    fn not_value(&mut self, span: Span, context: &str, expected: &str, v: &Val) -> Val {
        if matches!(v, Val::Poison) {
            return Val::Poison;
        }
        let found = self.describe(v);
        let hint = match v {
            Val::Constraint(_) => Some("constraints combine only with `&&`".to_string()),
            _ => self.member_hint(v),
        };
        self.err(ExprError::Type {
            span,
            context: context.into(),
            expected: expected.into(),
            found,
            hint,
        })
    }

    #[allow(clippy::too_many_arguments)]
    fn binary(
        &mut self,
        op: BinOp,
        op_span: Span,
        e: &Expr,
        lhs: &Expr,
        rhs: &Expr,
        l: Val,
        r: Val,
    ) -> Val {
        let sym = op.symbol();
        match op {
            BinOp::Add | BinOp::Sub => match (l, r) {
                (Val::Poison, _) | (_, Val::Poison) => Val::Poison,
                (Val::Scalar(a), Val::Scalar(b)) => Val::Scalar(if op == BinOp::Add {
                    self.tb.add(a, b)
                } else {
                    self.tb.sub(a, b)
                }),
                (Val::Vec3(a, fa), Val::Vec3(b, fb)) => match fa.join(fb) {
                    Some(f) => {
                        let mut out = [0; 3];
                        for k in 0..3 {
                            out[k] = if op == BinOp::Add {
                                self.tb.add(a[k], b[k])
                            } else {
                                self.tb.sub(a[k], b[k])
                            };
                        }
                        Val::Vec3(out, f)
                    }
                    None => self.frame_mismatch(op_span, &format!("`{sym}`"), fa, fb),
                },
                (l @ (Val::Scalar(_) | Val::Vec3(..)), r @ (Val::Scalar(_) | Val::Vec3(..))) => {
                    let expected = match l {
                        Val::Scalar(_) => "a scalar, like the left operand",
                        _ => "a vec3, like the left operand",
                    };
                    let found = self.describe(&r);
                    self.err(ExprError::Type {
                        span: rhs.span,
                        context: format!("right operand of `{sym}`"),
                        expected: expected.into(),
                        found,
                        hint: Some("scalars and vec3 cannot be added; pick a component (`v1.x`) or use `dot`".into()),
                    })
                }
                (Val::Scalar(_) | Val::Vec3(..), r) => self.not_value(
                    rhs.span,
                    &format!("right operand of `{sym}`"),
                    "a scalar or a vec3",
                    &r,
                ),
                (l, _) => self.not_value(
                    lhs.span,
                    &format!("left operand of `{sym}`"),
                    "a scalar or a vec3",
                    &l,
                ),
            },
            BinOp::Mul => match (l, r) {
                (Val::Poison, _) | (_, Val::Poison) => Val::Poison,
                (Val::Scalar(a), Val::Scalar(b)) => Val::Scalar(self.tb.mul(a, b)),
                (Val::Scalar(s), Val::Vec3(v, f)) | (Val::Vec3(v, f), Val::Scalar(s)) => {
                    Val::Vec3(v.map(|c| self.tb.mul(s, c)), f)
                }
                (Val::Vec3(..), Val::Vec3(..)) => self.err(ExprError::Type {
                    span: rhs.span,
                    context: "right operand of `*`".into(),
                    expected: "a scalar (the left operand is a vec3)".into(),
                    found: "a vec3".into(),
                    hint: Some("use `dot(u, v)` or `cross(u, v)` for products of vectors".into()),
                }),
                (Val::Scalar(_) | Val::Vec3(..), r) => {
                    self.not_value(rhs.span, "right operand of `*`", "a scalar or a vec3", &r)
                }
                (l, _) => self.not_value(lhs.span, "left operand of `*`", "a scalar or a vec3", &l),
            },
            BinOp::Div => match (l, r) {
                (Val::Poison, _) | (_, Val::Poison) => Val::Poison,
                (l @ (Val::Scalar(_) | Val::Vec3(..)), Val::Scalar(b)) => {
                    if matches!(self.tb.ops[b as usize], super::tape::Op::Const(c) if c == 0.0) {
                        return self.err(ExprError::DivisionByZero { span: rhs.span });
                    }
                    match l {
                        Val::Scalar(a) => Val::Scalar(self.tb.div(a, b)),
                        Val::Vec3(v, f) => Val::Vec3(v.map(|c| self.tb.div(c, b)), f),
                        _ => Val::Poison,
                    }
                }
                (Val::Scalar(_) | Val::Vec3(..), r) => {
                    self.not_value(rhs.span, "divisor of `/`", "a scalar", &r)
                }
                (l, _) => self.not_value(lhs.span, "left operand of `/`", "a scalar or a vec3", &l),
            },
            BinOp::Eq => self.equality(e, lhs, rhs, l, r, "`==`"),
            BinOp::And => {
                let mut out = Vec::new();
                let mut poisoned = false;
                for (v, side) in [(l, lhs), (r, rhs)] {
                    match v {
                        Val::Constraint(eqs) => out.extend(eqs),
                        Val::Poison => poisoned = true,
                        other => {
                            poisoned = true;
                            let found = self.describe(&other);
                            self.errors.push(ExprError::Type {
                                span: side.span,
                                context: "operand of `&&`".into(),
                                expected: "a constraint".into(),
                                found,
                                hint: Some("write an equation such as `x == 0`".into()),
                            });
                        }
                    }
                }
                if poisoned {
                    Val::Poison
                } else {
                    Val::Constraint(out)
                }
            }
        }
    }

    fn is_zero_literal(e: &Expr) -> bool {
        matches!(e.kind, ExprKind::Num(v) if v == 0.0)
    }

    /// `lhs == rhs` (also used by the predicates, `context` names the operation).
    fn equality(&mut self, e: &Expr, lhs: &Expr, rhs: &Expr, l: Val, r: Val, context: &str) -> Val {
        let text = e.to_string();
        let mk = |roots: Vec<Node>, merges: Vec<Merge>| {
            Val::Constraint(vec![Eqn {
                span: e.span,
                text: text.clone(),
                roots,
                merges,
            }])
        };
        match (l, r) {
            (Val::Poison, _) | (_, Val::Poison) => Val::Poison,
            (Val::Scalar(a), Val::Scalar(b)) => {
                let n = self.tb.sub(a, b);
                mk(vec![n], vec![])
            }
            (Val::Vec3(a, fa), Val::Vec3(b, fb)) => match fa.join(fb) {
                Some(_) => {
                    let roots = (0..3).map(|k| self.tb.sub(a[k], b[k])).collect();
                    mk(roots, vec![])
                }
                None => self.frame_mismatch(e.span, context, fa, fb),
            },
            (Val::Vec3(a, _), Val::Scalar(_)) if Self::is_zero_literal(rhs) => {
                mk(a.to_vec(), vec![])
            }
            (Val::Scalar(_), Val::Vec3(b, _)) if Self::is_zero_literal(lhs) => {
                mk(b.to_vec(), vec![])
            }
            (Val::Feature { fb: fa, name: na }, Val::Feature { fb: fbb, name: nb }) => {
                if fa.kind != fbb.kind {
                    return self.err(ExprError::KindMismatch {
                        span: e.span,
                        left: na,
                        left_kind: fa.kind,
                        right: nb,
                        right_kind: fbb.kind,
                    });
                }
                let mut roots = Vec::new();
                let mut merges = Vec::new();
                let before = self.errors.len();
                self.feature_eq(&fa, &na, &fbb, &nb, e.span, &mut roots, &mut merges, 0);
                if self.errors.len() > before {
                    return Val::Poison;
                }
                mk(roots, merges)
            }
            (l, r) => {
                if let v @ Val::Constraint(_) = &l {
                    return self.not_value(
                        lhs.span,
                        &format!("left side of {context}"),
                        "a value",
                        v,
                    );
                }
                if let v @ Val::Constraint(_) = &r {
                    return self.not_value(
                        rhs.span,
                        &format!("right side of {context}"),
                        "a value",
                        v,
                    );
                }
                let hint = match (&l, &r) {
                    (Val::Feature { .. }, _) | (_, Val::Feature { .. }) => Some(
                        "compare a member (such as `v1.p`), or two whole features of the same kind"
                            .to_string(),
                    ),
                    _ => Some(
                        "compare components (`v1.x == 0`), or a vec3 with a vec3 or with `0`"
                            .to_string(),
                    ),
                };
                let left = self.describe(&l);
                let right = self.describe(&r);
                self.err(ExprError::CompareMismatch {
                    span: e.span,
                    left,
                    right,
                    hint,
                })
            }
        }
    }

    /// Residuals of a whole-feature equality: every parameter, recursively over parts.
    #[allow(clippy::too_many_arguments)]
    fn feature_eq(
        &mut self,
        a: &FeatureBinding,
        na: &str,
        b: &FeatureBinding,
        nb: &str,
        span: Span,
        roots: &mut Vec<Node>,
        merges: &mut Vec<Merge>,
        depth: usize,
    ) {
        if depth > MAX_DEPTH {
            self.errors.push(ExprError::TooDeep {
                span,
                max: MAX_DEPTH,
            });
            return;
        }
        let Some(kind) = self.kind_of(a, na, span) else {
            return;
        };
        if !kind.params.is_empty() {
            for i in 0..kind.params.len() {
                let (Some(x), Some(y)) = (
                    self.param(a, kind, i, na, span),
                    self.param(b, kind, i, nb, span),
                ) else {
                    return;
                };
                roots.push(self.tb.sub(x, y));
            }
            if let (Some(ls), Some(rs)) = (a.slot, b.slot) {
                merges.push(Merge {
                    kind: kind.name.clone(),
                    left: na.into(),
                    left_slot: ls,
                    right: nb.into(),
                    right_slot: rs,
                    span,
                });
            }
        }
        for (i, (pname, _)) in kind.parts.iter().enumerate() {
            let pa = self.part(a, kind, i, na, span);
            let pb = self.part(b, kind, i, nb, span);
            if let (Val::Feature { fb: fa, name: fna }, Val::Feature { fb: fbb, name: fnb }) =
                (pa, pb)
            {
                let _ = pname;
                self.feature_eq(&fa, &fna, &fbb, &fnb, span, roots, merges, depth + 1);
            }
        }
    }

    fn vec_arg(&mut self, f: &str, i: usize, arg: &Expr, v: &Val) -> Option<([Node; 3], Frame)> {
        match v {
            Val::Vec3(n, fr) => Some((*n, *fr)),
            Val::Poison => None,
            other => {
                let found = self.describe(other);
                let hint = match other {
                    Val::Scalar(_) => Some("build a vector with `vec3(x, y, z)`".to_string()),
                    Val::Constraint(_) => Some("constraints combine only with `&&`".to_string()),
                    _ => self.member_hint(other),
                };
                self.errors.push(ExprError::Type {
                    span: arg.span,
                    context: format!("argument {} of `{f}`", i + 1),
                    expected: "a vec3".into(),
                    found,
                    hint,
                });
                None
            }
        }
    }

    fn scalar_arg(&mut self, f: &str, i: usize, arg: &Expr, v: &Val) -> Option<Node> {
        match v {
            Val::Scalar(n) => Some(*n),
            Val::Poison => None,
            other => {
                let found = self.describe(other);
                let hint = match other {
                    Val::Vec3(..) => Some("pick a component, or use `dot`/`norm`".to_string()),
                    _ => self.member_hint(other),
                };
                self.errors.push(ExprError::Type {
                    span: arg.span,
                    context: format!("argument {} of `{f}`", i + 1),
                    expected: "a scalar".into(),
                    found,
                    hint,
                });
                None
            }
        }
    }

    fn dot(&mut self, a: [Node; 3], b: [Node; 3]) -> Node {
        let p0 = self.tb.mul(a[0], b[0]);
        let p1 = self.tb.mul(a[1], b[1]);
        let p2 = self.tb.mul(a[2], b[2]);
        let s = self.tb.add(p0, p1);
        self.tb.add(s, p2)
    }

    fn cross(&mut self, a: [Node; 3], b: [Node; 3]) -> [Node; 3] {
        let mut out = [0; 3];
        for (k, o) in out.iter_mut().enumerate() {
            let (i, j) = ((k + 1) % 3, (k + 2) % 3);
            let x = self.tb.mul(a[i], b[j]);
            let y = self.tb.mul(a[j], b[i]);
            *o = self.tb.sub(x, y);
        }
        out
    }

    fn sub3(&mut self, a: [Node; 3], b: [Node; 3]) -> [Node; 3] {
        [
            self.tb.sub(a[0], b[0]),
            self.tb.sub(a[1], b[1]),
            self.tb.sub(a[2], b[2]),
        ]
    }

    /// Join the frames of vec3 arguments, reporting a mismatch at the call.
    fn join_frames(&mut self, f: &str, span: Span, frames: &[Frame]) -> Option<Frame> {
        let mut acc = Frame::Free;
        for &fr in frames {
            match acc.join(fr) {
                Some(j) => acc = j,
                None => {
                    self.frame_mismatch(span, &format!("`{f}`"), acc, fr);
                    return None;
                }
            }
        }
        Some(acc)
    }

    fn constraint(&mut self, e: &Expr, roots: Vec<Node>) -> Val {
        Val::Constraint(vec![Eqn {
            span: e.span,
            text: e.to_string(),
            roots,
            merges: vec![],
        }])
    }

    fn call(
        &mut self,
        name: &str,
        name_span: Span,
        e: &Expr,
        args: &[Expr],
        vals: Vec<Val>,
    ) -> Val {
        let Some(f) = FUNCTIONS.iter().find(|f| f.name == name) else {
            let suggestion = suggest(name, FUNCTIONS.iter().map(|f| f.name));
            return self.err(ExprError::UnknownFunction {
                span: name_span,
                name: name.into(),
                suggestion,
            });
        };
        if args.len() != f.arity {
            return self.err(ExprError::Arity {
                span: e.span,
                func: name.into(),
                expected: f.arity,
                found: args.len(),
            });
        }
        if vals.iter().any(|v| matches!(v, Val::Poison)) {
            return Val::Poison;
        }
        match name {
            "dot" | "cross" | "parallel" | "perpendicular" | "on_line" | "in_plane" => {
                let vs: Vec<Option<([Node; 3], Frame)>> = args
                    .iter()
                    .zip(&vals)
                    .enumerate()
                    .map(|(i, (a, v))| self.vec_arg(name, i, a, v))
                    .collect();
                if vs.iter().any(Option::is_none) {
                    return Val::Poison;
                }
                let vs: Vec<([Node; 3], Frame)> = vs.into_iter().flatten().collect();
                let frames: Vec<Frame> = vs.iter().map(|v| v.1).collect();
                let Some(frame) = self.join_frames(name, e.span, &frames) else {
                    return Val::Poison;
                };
                let v = |i: usize| vs[i].0;
                match name {
                    "dot" => Val::Scalar(self.dot(v(0), v(1))),
                    "cross" => Val::Vec3(self.cross(v(0), v(1)), frame),
                    "parallel" => {
                        let c = self.cross(v(0), v(1));
                        self.constraint(e, c.to_vec())
                    }
                    "perpendicular" => {
                        let d = self.dot(v(0), v(1));
                        self.constraint(e, vec![d])
                    }
                    "on_line" => {
                        let pa = self.sub3(v(0), v(1));
                        let ba = self.sub3(v(2), v(1));
                        let c = self.cross(pa, ba);
                        self.constraint(e, c.to_vec())
                    }
                    _ => {
                        let pq = self.sub3(v(0), v(1));
                        let d = self.dot(pq, v(2));
                        self.constraint(e, vec![d])
                    }
                }
            }
            "norm" => match self.vec_arg(name, 0, &args[0], &vals[0]) {
                Some((a, _)) => {
                    let d = self.dot(a, a);
                    Val::Scalar(self.tb.sqrt(d))
                }
                None => Val::Poison,
            },
            "sqrt" => match self.scalar_arg(name, 0, &args[0], &vals[0]) {
                Some(a) => Val::Scalar(self.tb.sqrt(a)),
                None => Val::Poison,
            },
            "vec3" => {
                let cs: Vec<Option<Node>> = (0..3)
                    .map(|i| self.scalar_arg(name, i, &args[i], &vals[i]))
                    .collect();
                match (cs[0], cs[1], cs[2]) {
                    (Some(x), Some(y), Some(z)) => Val::Vec3([x, y, z], Frame::Free),
                    _ => Val::Poison,
                }
            }
            _ => {
                // coincide(f, g)
                let mut it = vals.into_iter();
                let (l, r) = (
                    it.next().unwrap_or(Val::Poison),
                    it.next().unwrap_or(Val::Poison),
                );
                for (i, v) in [&l, &r].into_iter().enumerate() {
                    if !matches!(v, Val::Feature { .. }) {
                        let found = self.describe(v);
                        self.errors.push(ExprError::Type {
                            span: args[i].span,
                            context: format!("argument {} of `coincide`", i + 1),
                            expected: "a feature".into(),
                            found,
                            hint: Some(
                                "`coincide` equates whole features; compare values with `==`"
                                    .into(),
                            ),
                        });
                        return Val::Poison;
                    }
                }
                self.equality(e, &args[0], &args[1], l, r, "`coincide`")
            }
        }
    }

    fn ty(&self, v: &Val) -> Option<Type> {
        match v {
            Val::Scalar(_) => Some(Type::Scalar),
            Val::Vec3(_, f) => Some(Type::Vec3(*f)),
            Val::Feature { fb, .. } => Some(Type::Feature(fb.kind.clone())),
            Val::Constraint(eqs) => Some(Type::Constraint(eqs.iter().map(|q| q.roots.len()).sum())),
            Val::Poison => None,
        }
    }
}

/// What is structurally wrong with a feature binding for its kind, if anything.
fn binding_problem(fb: &FeatureBinding, kind: &KindDef) -> Option<String> {
    if !kind.params.is_empty() && fb.slot.is_none() {
        return Some("the kind has parameters but the feature has no slot".into());
    }
    if fb.parts.len() != kind.parts.len() {
        return Some(format!(
            "the kind has {} parts but the feature is bound with {}",
            kind.parts.len(),
            fb.parts.len()
        ));
    }
    for ((pname, pkind), p) in kind.parts.iter().zip(&fb.parts) {
        if &p.kind != pkind {
            return Some(format!(
                "part `{pname}` must be {} {pkind} but is bound to {} {}",
                article(pkind),
                article(&p.kind),
                p.kind
            ));
        }
    }
    None
}

/// Type-check any expression (constraint or value) against a scope and return its
/// type; all independent errors are collected.
pub fn check(expr: &Expr, scope: &dyn Scope) -> Result<Type, Vec<ExprError>> {
    let mut cx = Ctx::new(scope);
    let v = cx.lower(expr, &Env::Top);
    if !cx.errors.is_empty() {
        return Err(cx.errors);
    }
    cx.ty(&v).ok_or_else(Vec::new)
}

/// Check the derived-member definitions of `kind` in isolation (each evaluated for a
/// stand-in feature whose parts have the declared kinds). Returns `(member name,
/// error)` pairs with spans relative to the member's definition string; an empty
/// list means every derived member is well-defined.
pub fn check_kind(kind: &KindDef, scope: &dyn Scope) -> Vec<(String, ExprError)> {
    fn stand_in(kind: &str, scope: &dyn Scope, next: &mut usize, depth: usize) -> FeatureBinding {
        let slot = *next;
        *next += 1;
        let parts = match scope.kind(kind) {
            Some(k) if depth < 8 => k
                .parts
                .iter()
                .map(|(_, pk)| stand_in(pk, scope, next, depth + 1))
                .collect(),
            _ => Vec::new(),
        };
        FeatureBinding {
            kind: kind.to_string(),
            slot: Some(slot),
            parts,
        }
    }
    let mut out = Vec::new();
    for m in &kind.members {
        let MemberDef::Derived(def) = &m.def else {
            continue;
        };
        let ast = match parse(def) {
            Ok(a) => a,
            Err(e) => {
                out.push((m.name.clone(), e));
                continue;
            }
        };
        let mut next = 0;
        let mut fb = stand_in(&kind.name, scope, &mut next, 0);
        fb.kind = kind.name.clone();
        if fb.parts.len() != kind.parts.len() {
            let mut n = 1000;
            fb.parts = kind
                .parts
                .iter()
                .map(|(_, pk)| stand_in(pk, scope, &mut n, 1))
                .collect();
        }
        let mut cx = Ctx::new(scope);
        cx.expanding.push((kind.name.clone(), m.name.clone()));
        let env = Env::Derived {
            kind,
            fb,
            name: "self".into(),
        };
        let v = cx.lower(&ast, &env);
        for e in cx.errors.drain(..) {
            out.push((m.name.clone(), e));
        }
        if let Val::Constraint(_) = v {
            out.push((
                m.name.clone(),
                ExprError::Type {
                    span: ast.span,
                    context: "derived member".into(),
                    expected: "a scalar, a vec3 or a feature".into(),
                    found: "a constraint".into(),
                    hint: None,
                },
            ));
        }
    }
    out
}

/// Parse, check and compile a constraint; all errors are collected.
pub fn compile(src: &str, scope: &dyn Scope) -> Result<CompiledConstraint, Vec<ExprError>> {
    let expr = parse(src).map_err(|e| vec![e])?;
    compile_expr(&expr, src, scope)
}

/// Check and compile a parsed constraint (`src` is its source, used in messages and
/// kept for display).
pub fn compile_expr(
    expr: &Expr,
    src: &str,
    scope: &dyn Scope,
) -> Result<CompiledConstraint, Vec<ExprError>> {
    let mut cx = Ctx::new(scope);
    let v = cx.lower(expr, &Env::Top);
    let eqs = match v {
        Val::Constraint(eqs) => eqs,
        Val::Poison => Vec::new(),
        other => {
            let found = cx.describe(&other);
            cx.errors.push(ExprError::NotAConstraint {
                span: expr.span,
                found,
            });
            Vec::new()
        }
    };
    if !cx.errors.is_empty() {
        return Err(cx.errors);
    }
    let mut roots = Vec::new();
    let mut merges = Vec::new();
    let mut equations = Vec::new();
    for q in eqs {
        equations.push(Equation {
            span: q.span,
            text: q.text,
            first_residual: roots.len(),
            n_residuals: q.roots.len(),
        });
        roots.extend(q.roots);
        merges.extend(q.merges);
    }
    Ok(CompiledConstraint::from_parts(
        src.to_string(),
        expr.to_string(),
        cx.tb.ops,
        roots,
        cx.slots,
        merges,
        equations,
    ))
}
