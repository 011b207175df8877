//! The constraint expression language (II-F, IV, Table I): reduction hypotheses such as
//! "both faces coincide" or "v3 lies in the ground face of the cube" written as
//! strings, parsed with pest (`grammar/expr.pest`), checked against a data-driven
//! [`Scope`], and compiled into a flat scalar tape with exact Jacobians.
//!
//! # Language
//!
//! ```text
//! f2 == f1 && dot(v2.p - v1.p, ez) == 0
//! cross(e1.dir, ex) == 0
//! in_plane(v3.p, v1.p, ez)
//! ```
//!
//! * **Values.** Numbers (`1`, `0.25`, `1e-3`), identifiers resolved by the [`Scope`]
//!   (features such as `v1`, `f1`, `e1`; constants such as the gripper axes `ex`,
//!   `ey`, `ez` in `{g}` and world axes `wx`, `wy`, `wz` in `{w}`; quantifier
//!   variables), member access `v1.p`, `v1.x`, `f1.n`, `f1.d`, `e1.dir`, `e1.a.p`.
//!   Members are declared per feature kind by the library ([`KindDef`]): a scalar
//!   parameter, a vec3 of three parameters, a derived expression over the kind's
//!   parts (an edge's `dir = b.p - a.p`), or a part itself (`e1.a`).
//! * **Types.** scalar; vec3 tagged with a [`Frame`] (`{g}`, `{w}` or frame-free);
//!   feature of a kind; constraint. Frame-free vectors (`vec3(0, 0, 1)`) combine with
//!   either frame; combining `{g}` with `{w}` is an error (the relation between them is
//!   the unknown-in-time gripper pose, so no time-invariant constraint can mix them).
//! * **Operators**, loosest first: `&&` (conjunction of constraints), `==`
//!   (non-associative; `a == b == c` is an error), `+ -` (left-assoc), `* /`
//!   (left-assoc), unary `-`, then postfix `.member` and calls. `+ -` act on two
//!   scalars or two vec3; `*` on scalar·scalar, scalar·vec3, vec3·scalar; `/` divides
//!   by a scalar. `vec3 * vec3` is an error (use `dot` or `cross`).
//! * **Functions.** `dot(u, v)`, `cross(u, v)`, `norm(u)`, `vec3(x, y, z)`, `sqrt(s)`,
//!   and predicates (constraints) that lower to core operations:
//!   `parallel(u, v)` ≡ `cross(u, v) == 0` (3 residuals, rank 2),
//!   `perpendicular(u, v)` ≡ `dot(u, v) == 0`,
//!   `on_line(p, a, b)` ≡ `cross(p - a, b - a) == 0` (p on the line through a, b),
//!   `in_plane(p, q, n)` ≡ `dot(p - q, n) == 0` (p in the plane through q with normal n),
//!   `coincide(f, g)` ≡ `f == g` for features.
//! * **Constraints.** `a == b` gives 1 residual `a − b` for scalars, 3 for vec3, and for
//!   two features of the same kind one residual per parameter (`f2 == f1` gives
//!   `a2−a1, b2−b1, c2−c1, d2−d1`, the paper's II-F example); a whole-feature equality
//!   is also recorded as a [`Merge`]. A vec3 compared with the literal `0` compares
//!   against the zero vector. `&&` concatenates residuals. The top level must be a
//!   constraint.
//!
//! # Scope, slots and evaluation
//! The caller (the library layer) implements [`Scope`]: it answers what an identifier
//! is ([`Binding`]: a feature of kind K with its parameter block in slot `s`, a
//! feature made of parts, or a scalar/vec3 constant such as a quantifier value) and
//! what members each kind has ([`KindDef`]). Member lookup on a feature tries the
//! kind's members, then its parts. Derived member definitions resolve names to the
//! kind's parts, then its other members, then scalar/vec3 constants of the scope;
//! [`check_kind`] validates them once per kind, with spans into the definition.
//!
//! [`compile`] lowers a constraint to a flat scalar tape (vec3 operations expanded,
//! constants folded, common subexpressions shared). [`CompiledConstraint::eval`]
//! takes the state `x`, `offsets[s]` = offset of slot `s`'s block in `x`, and a
//! [`Workspace`]; it writes the residuals and the exact row-major Jacobian without
//! allocating. [`CompiledConstraint::join`] concatenates constraints over the same
//! slot numbering (accumulated hypotheses).
//!
//! # Errors
//! [`ExprError`] variants carry byte spans into the expression string, names,
//! expected/found descriptions, "did you mean" suggestions (edit distance, `strsim`)
//! and hints. A syntax error stops parsing; semantic errors are all collected (a failed
//! operand is poisoned, so one mistake gives one error).
//!
//! # Why `cross(u, v) == 0` and not `norm(cross(u, v)) == 0`
//! `norm` is `sqrt(u·u)`, whose derivative is unbounded at `u = 0`, exactly where such a
//! constraint holds: its Jacobian at the solution is zero (rank 0 instead of 2), so the
//! rank-based parameter count and the IEKF linearisation (eqs. 19–22) break. Write
//! vector equalities as `cross(u, v) == 0` / `parallel(u, v)`. `sqrt` (hence `norm`)
//! is guarded: its value is `sqrt(max(a, 0))` and its derivative is 0 at `a = 0`, so
//! no NaN or infinity can appear.
//!
//! # Limits
//! Sources longer than [`MAX_LEN`] bytes and trees or brackets nested deeper than
//! [`MAX_DEPTH`] are rejected before any recursion, so no input can overflow the stack
//! or take long to parse.

// `ExprError` carries names, suggestions and hints by value; it is only built on the
// (cold) error path of library loading, so its size does not matter.
#![allow(clippy::result_large_err)]

mod ast;
mod check;
mod error;
mod parser;
mod scope;
mod tape;

pub use ast::{BinOp, Expr, ExprKind, Span};
pub use check::{check, check_kind, compile, compile_expr, functions, Function, Type};
pub use error::ExprError;
pub use parser::parse;
pub use scope::{
    builtin_constants, polyhedral_kinds, Binding, FeatureBinding, Frame, KindDef, MapScope, Member,
    MemberDef, Scope,
};
pub use tape::{CompiledConstraint, Equation, Merge, SlotUse, Workspace, SQRT_GUARD};

/// Maximum length of an expression source in bytes.
pub const MAX_LEN: usize = 4096;
/// Maximum nesting depth of brackets and of the syntax tree.
pub const MAX_DEPTH: usize = 64;
