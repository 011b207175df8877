//! Type, frame and kind checking, and lowering to the tape.

use super::ast::Expr;
use super::error::ExprError;
use super::scope::{Frame, KindDef, Scope};
use super::tape::CompiledConstraint;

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

/// The built-in functions and predicates.
pub fn functions() -> &'static [Function] {
    &[]
}

/// Type-check any expression (constraint or value) against a scope; all errors are
/// collected.
pub fn check(_expr: &Expr, _scope: &dyn Scope) -> Result<Type, Vec<ExprError>> {
    Err(vec![])
}

/// Check the derived-member definitions of a kind (spans relative to each definition).
pub fn check_kind(_kind: &KindDef, _scope: &dyn Scope) -> Vec<(String, ExprError)> {
    vec![]
}

/// Parse, check and compile a constraint.
pub fn compile(_src: &str, _scope: &dyn Scope) -> Result<CompiledConstraint, Vec<ExprError>> {
    Err(vec![])
}

/// Check and compile a parsed constraint (`src` is its source, kept for display).
pub fn compile_expr(
    _expr: &Expr,
    _src: &str,
    _scope: &dyn Scope,
) -> Result<CompiledConstraint, Vec<ExprError>> {
    Err(vec![])
}
