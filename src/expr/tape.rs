//! The compiled form: a flat scalar tape over input slots, evaluated forward and
//! differentiated by one reverse sweep per residual over that residual's dependency
//! cone. No allocation per evaluation.

use super::ast::Span;
use super::error::ExprError;
use std::collections::HashMap;
use std::fmt;

/// Index of a tape node.
pub(crate) type Node = u32;

/// One scalar operation. Operands always precede the node (topological order).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Op {
    /// `x[offsets[slot] + param]`
    Input {
        slot: u32,
        param: u32,
    },
    /// A constant.
    Const(f64),
    Add(Node, Node),
    Sub(Node, Node),
    Mul(Node, Node),
    Div(Node, Node),
    Neg(Node),
    /// `sqrt(max(a, 0))` with derivative 0 at `a <= 0` (see [`SQRT_GUARD`]).
    Sqrt(Node),
}

/// Below this argument, `sqrt` has derivative 0 instead of `1 / (2 sqrt(a))` (which
/// is infinite at 0): no NaN or infinity ever enters a Jacobian from `norm`.
pub const SQRT_GUARD: f64 = 1e-300;

#[derive(Clone, Copy, PartialEq, Eq, Hash)]
enum Key {
    Input(u32, u32),
    Const(u64),
    Bin(u8, Node, Node),
    Un(u8, Node),
}

/// Tape builder with constant folding and common-subexpression elimination.
#[derive(Default)]
pub(crate) struct TapeBuilder {
    pub(crate) ops: Vec<Op>,
    memo: HashMap<Key, Node>,
}

impl TapeBuilder {
    fn push(&mut self, key: Key, op: Op) -> Node {
        if let Some(&n) = self.memo.get(&key) {
            return n;
        }
        let n = self.ops.len() as Node;
        self.ops.push(op);
        self.memo.insert(key, n);
        n
    }
    fn konst(&self, n: Node) -> Option<f64> {
        match self.ops[n as usize] {
            Op::Const(c) => Some(c),
            _ => None,
        }
    }
    pub(crate) fn input(&mut self, slot: usize, param: usize) -> Node {
        let (s, p) = (slot as u32, param as u32);
        self.push(Key::Input(s, p), Op::Input { slot: s, param: p })
    }
    pub(crate) fn constant(&mut self, c: f64) -> Node {
        // normalise -0.0 so that CSE treats the zeros alike
        let c = if c == 0.0 { 0.0 } else { c };
        self.push(Key::Const(c.to_bits()), Op::Const(c))
    }
    pub(crate) fn add(&mut self, a: Node, b: Node) -> Node {
        match (self.konst(a), self.konst(b)) {
            (Some(x), Some(y)) => self.constant(x + y),
            (Some(0.0), _) => b,
            (_, Some(0.0)) => a,
            _ => {
                let (a, b) = if a <= b { (a, b) } else { (b, a) };
                self.push(Key::Bin(0, a, b), Op::Add(a, b))
            }
        }
    }
    pub(crate) fn sub(&mut self, a: Node, b: Node) -> Node {
        match (self.konst(a), self.konst(b)) {
            (Some(x), Some(y)) => self.constant(x - y),
            (_, Some(0.0)) => a,
            (Some(0.0), _) => self.neg(b),
            _ => self.push(Key::Bin(1, a, b), Op::Sub(a, b)),
        }
    }
    pub(crate) fn mul(&mut self, a: Node, b: Node) -> Node {
        match (self.konst(a), self.konst(b)) {
            (Some(x), Some(y)) => self.constant(x * y),
            (Some(0.0), _) | (_, Some(0.0)) => self.constant(0.0),
            (Some(1.0), _) => b,
            (_, Some(1.0)) => a,
            (Some(-1.0), _) => self.neg(b),
            (_, Some(-1.0)) => self.neg(a),
            _ => {
                let (a, b) = if a <= b { (a, b) } else { (b, a) };
                self.push(Key::Bin(2, a, b), Op::Mul(a, b))
            }
        }
    }
    /// `a / b`; the caller rejects a literal zero divisor.
    pub(crate) fn div(&mut self, a: Node, b: Node) -> Node {
        match (self.konst(a), self.konst(b)) {
            (Some(x), Some(y)) if y != 0.0 => self.constant(x / y),
            (Some(0.0), _) => self.constant(0.0),
            (_, Some(1.0)) => a,
            _ => self.push(Key::Bin(3, a, b), Op::Div(a, b)),
        }
    }
    pub(crate) fn neg(&mut self, a: Node) -> Node {
        match self.ops[a as usize] {
            Op::Const(x) => self.constant(-x),
            Op::Neg(inner) => inner,
            _ => self.push(Key::Un(0, a), Op::Neg(a)),
        }
    }
    pub(crate) fn sqrt(&mut self, a: Node) -> Node {
        match self.konst(a) {
            Some(x) => self.constant(x.max(0.0).sqrt()),
            None => self.push(Key::Un(1, a), Op::Sqrt(a)),
        }
    }
}

/// A feature slot used by a compiled constraint.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SlotUse {
    /// The slot number (index into the `offsets` argument of
    /// [`CompiledConstraint::eval`]).
    pub slot: usize,
    /// The kind of the feature in that slot.
    pub kind: String,
    /// How the expression reached it (`v1`, `e1.a`).
    pub name: String,
    /// Number of parameters of that kind (the block length at the slot's offset).
    pub n_params: usize,
}

/// A whole-feature equality `left == right` between two primitive features, recorded
/// so that the feature model can name the existing feature (a merge).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Merge {
    /// Kind of both features.
    pub kind: String,
    /// Source name of the left feature (`v2`, `e1.a`).
    pub left: String,
    /// Its slot.
    pub left_slot: usize,
    /// Source name of the right feature.
    pub right: String,
    /// Its slot.
    pub right_slot: usize,
    /// The `==` in the source.
    pub span: Span,
}

/// One `==` (or predicate) of the constraint with the residuals it produces.
#[derive(Clone, Debug, PartialEq)]
pub struct Equation {
    /// Its span in the source.
    pub span: Span,
    /// Canonical text (e.g. `dot(v3.p - v1.p, ez) == 0`).
    pub text: String,
    /// Index of its first residual.
    pub first_residual: usize,
    /// Number of residuals (1 scalar, 3 vec3, one per parameter for features).
    pub n_residuals: usize,
}

/// Scratch memory for [`CompiledConstraint::eval`] (values and adjoints per tape
/// node). Create it once with [`CompiledConstraint::workspace`]; a workspace of a
/// larger tape also fits a smaller one.
#[derive(Clone, Debug, Default)]
pub struct Workspace {
    vals: Vec<f64>,
    adj: Vec<f64>,
}

impl Workspace {
    /// A workspace for tapes of up to `n` nodes.
    pub fn with_capacity(n: usize) -> Workspace {
        Workspace {
            vals: vec![0.0; n],
            adj: vec![0.0; n],
        }
    }
    /// Number of tape nodes it can hold.
    pub fn capacity(&self) -> usize {
        self.vals.len()
    }
}

/// A checked, compiled constraint `c(x) = 0` with exact Jacobian (II-F).
#[derive(Clone, Debug)]
pub struct CompiledConstraint {
    pub(crate) source: String,
    pub(crate) pretty: String,
    pub(crate) ops: Vec<Op>,
    /// Root node of each residual.
    pub(crate) roots: Vec<Node>,
    /// Concatenated dependency cones (ascending node order), one range per residual.
    pub(crate) cone_nodes: Vec<Node>,
    pub(crate) cones: Vec<(u32, u32)>,
    pub(crate) slots: Vec<SlotUse>,
    pub(crate) merges: Vec<Merge>,
    pub(crate) equations: Vec<Equation>,
    /// Required `offsets.len()` (max slot + 1).
    pub(crate) n_slots: usize,
    /// Per slot, the largest parameter index read + 1 (0 if unused).
    pub(crate) slot_extent: Vec<usize>,
}

impl CompiledConstraint {
    /// Assemble a compiled constraint from a finished tape.
    pub(crate) fn from_parts(
        source: String,
        pretty: String,
        ops: Vec<Op>,
        roots: Vec<Node>,
        slots: Vec<SlotUse>,
        merges: Vec<Merge>,
        equations: Vec<Equation>,
    ) -> CompiledConstraint {
        let mut cone_nodes = Vec::new();
        let mut cones = Vec::with_capacity(roots.len());
        let mut mark = vec![false; ops.len()];
        for &r in &roots {
            mark.iter_mut().for_each(|m| *m = false);
            mark[r as usize] = true;
            for i in (0..=r as usize).rev() {
                if !mark[i] {
                    continue;
                }
                match ops[i] {
                    Op::Add(a, b) | Op::Sub(a, b) | Op::Mul(a, b) | Op::Div(a, b) => {
                        mark[a as usize] = true;
                        mark[b as usize] = true;
                    }
                    Op::Neg(a) | Op::Sqrt(a) => mark[a as usize] = true,
                    Op::Input { .. } | Op::Const(_) => {}
                }
            }
            let start = cone_nodes.len() as u32;
            cone_nodes.extend((0..=r).filter(|&i| mark[i as usize]));
            cones.push((start, cone_nodes.len() as u32));
        }
        let n_slots = ops
            .iter()
            .filter_map(|o| match o {
                Op::Input { slot, .. } => Some(*slot as usize + 1),
                _ => None,
            })
            .max()
            .unwrap_or(0);
        let mut slot_extent = vec![0; n_slots];
        for o in &ops {
            if let Op::Input { slot, param } = o {
                let e = &mut slot_extent[*slot as usize];
                *e = (*e).max(*param as usize + 1);
            }
        }
        CompiledConstraint {
            source,
            pretty,
            ops,
            roots,
            cone_nodes,
            cones,
            slots,
            merges,
            equations,
            n_slots,
            slot_extent,
        }
    }

    /// The conjunction of several compiled constraints over the same slot numbering
    /// (e.g. the accumulated reductions of an incremental hypothesis): residuals,
    /// equations and merges in order, slots deduplicated by slot number, sources
    /// joined with `&&`. Equation spans stay relative to their own source.
    pub fn join(parts: &[&CompiledConstraint]) -> CompiledConstraint {
        let mut ops = Vec::new();
        let mut roots = Vec::new();
        let mut slots: Vec<SlotUse> = Vec::new();
        let mut merges = Vec::new();
        let mut equations = Vec::new();
        for c in parts {
            let base = ops.len() as Node;
            ops.extend(c.ops.iter().map(|op| match *op {
                Op::Add(a, b) => Op::Add(a + base, b + base),
                Op::Sub(a, b) => Op::Sub(a + base, b + base),
                Op::Mul(a, b) => Op::Mul(a + base, b + base),
                Op::Div(a, b) => Op::Div(a + base, b + base),
                Op::Neg(a) => Op::Neg(a + base),
                Op::Sqrt(a) => Op::Sqrt(a + base),
                o @ (Op::Input { .. } | Op::Const(_)) => o,
            }));
            for q in &c.equations {
                let mut q = q.clone();
                q.first_residual += roots.len();
                equations.push(q);
            }
            roots.extend(c.roots.iter().map(|r| r + base));
            for s in &c.slots {
                if !slots.iter().any(|t| t.slot == s.slot) {
                    slots.push(s.clone());
                }
            }
            merges.extend(c.merges.iter().cloned());
        }
        // `&&` is the loosest operator: joining the texts needs no parentheses.
        let join_text = |f: fn(&CompiledConstraint) -> &str| {
            parts.iter().map(|c| f(c)).collect::<Vec<_>>().join(" && ")
        };
        let source = join_text(|c| &c.source);
        let pretty = join_text(|c| &c.pretty);
        CompiledConstraint::from_parts(source, pretty, ops, roots, slots, merges, equations)
    }

    /// Number of scalar residuals.
    pub fn n_residuals(&self) -> usize {
        self.roots.len()
    }
    /// Feature slots used, in order of first use.
    pub fn slots(&self) -> &[SlotUse] {
        &self.slots
    }
    /// Minimum length of the `offsets` argument of [`eval`](Self::eval) (max slot + 1).
    pub fn n_slots(&self) -> usize {
        self.n_slots
    }
    /// Whole-feature equalities, recorded as merges.
    pub fn merges(&self) -> &[Merge] {
        &self.merges
    }
    /// The equations with their residual ranges.
    pub fn equations(&self) -> &[Equation] {
        &self.equations
    }
    /// The source it was compiled from.
    pub fn source(&self) -> &str {
        &self.source
    }
    /// Canonical pretty-printed form of the expression.
    pub fn pretty(&self) -> &str {
        &self.pretty
    }
    /// Number of scalar operations on the tape.
    pub fn tape_len(&self) -> usize {
        self.ops.len()
    }
    /// A workspace sized for this constraint.
    pub fn workspace(&self) -> Workspace {
        Workspace::with_capacity(self.ops.len())
    }

    fn validate(
        &self,
        x: &[f64],
        offsets: &[usize],
        ws: &Workspace,
        res: &[f64],
    ) -> Result<(), ExprError> {
        if offsets.len() < self.n_slots {
            return Err(ExprError::EvalShape {
                what: "offsets",
                expected: self.n_slots,
                found: offsets.len(),
            });
        }
        for (s, &ext) in self.slot_extent.iter().enumerate() {
            if ext > 0 {
                let need = offsets[s].saturating_add(ext);
                if need > x.len() {
                    return Err(ExprError::EvalShape {
                        what: "x",
                        expected: need,
                        found: x.len(),
                    });
                }
            }
        }
        if ws.vals.len() < self.ops.len() || ws.adj.len() < self.ops.len() {
            return Err(ExprError::EvalShape {
                what: "workspace",
                expected: self.ops.len(),
                found: ws.vals.len().min(ws.adj.len()),
            });
        }
        if res.len() != self.roots.len() {
            return Err(ExprError::EvalShape {
                what: "res",
                expected: self.roots.len(),
                found: res.len(),
            });
        }
        Ok(())
    }

    fn forward(&self, x: &[f64], offsets: &[usize], vals: &mut [f64]) {
        for (i, op) in self.ops.iter().enumerate() {
            let v = match *op {
                Op::Input { slot, param } => x[offsets[slot as usize] + param as usize],
                Op::Const(c) => c,
                Op::Add(a, b) => vals[a as usize] + vals[b as usize],
                Op::Sub(a, b) => vals[a as usize] - vals[b as usize],
                Op::Mul(a, b) => vals[a as usize] * vals[b as usize],
                Op::Div(a, b) => vals[a as usize] / vals[b as usize],
                Op::Neg(a) => -vals[a as usize],
                Op::Sqrt(a) => vals[a as usize].max(0.0).sqrt(),
            };
            vals[i] = v;
        }
    }

    /// Residuals only (no Jacobian). Same contract as [`eval`](Self::eval).
    pub fn eval_residuals(
        &self,
        x: &[f64],
        offsets: &[usize],
        ws: &mut Workspace,
        res: &mut [f64],
    ) -> Result<(), ExprError> {
        self.validate(x, offsets, ws, res)?;
        self.forward(x, offsets, &mut ws.vals);
        for (r, &root) in res.iter_mut().zip(&self.roots) {
            *r = ws.vals[root as usize];
        }
        Ok(())
    }

    /// Evaluate the residuals `c(x)` into `res` (length [`n_residuals`](Self::n_residuals))
    /// and the exact Jacobian `∂c/∂x` into `jac` (row-major `n_residuals × x.len()`).
    ///
    /// `offsets[s]` is the offset in `x` of the parameter block of the feature in slot
    /// `s` (parameter `i` is `x[offsets[s] + i]`). Buffers of the wrong size give
    /// [`ExprError::EvalShape`]; nothing is allocated. Derivatives are exact (one
    /// reverse sweep per residual over its dependency cone); `sqrt` at 0 contributes a
    /// zero derivative rather than an infinite one ([`SQRT_GUARD`]).
    pub fn eval(
        &self,
        x: &[f64],
        offsets: &[usize],
        ws: &mut Workspace,
        res: &mut [f64],
        jac: &mut [f64],
    ) -> Result<(), ExprError> {
        self.validate(x, offsets, ws, res)?;
        let n = x.len();
        if jac.len() != self.roots.len() * n {
            return Err(ExprError::EvalShape {
                what: "jac",
                expected: self.roots.len() * n,
                found: jac.len(),
            });
        }
        let Workspace { vals, adj } = ws;
        self.forward(x, offsets, vals);
        jac.iter_mut().for_each(|j| *j = 0.0);
        for (r, (&root, &(c0, c1))) in self.roots.iter().zip(&self.cones).enumerate() {
            res[r] = vals[root as usize];
            let cone = &self.cone_nodes[c0 as usize..c1 as usize];
            for &i in cone {
                adj[i as usize] = 0.0;
            }
            adj[root as usize] = 1.0;
            let row = &mut jac[r * n..(r + 1) * n];
            for &i in cone.iter().rev() {
                let g = adj[i as usize];
                if g == 0.0 {
                    continue;
                }
                match self.ops[i as usize] {
                    Op::Input { slot, param } => {
                        row[offsets[slot as usize] + param as usize] += g;
                    }
                    Op::Const(_) => {}
                    Op::Add(a, b) => {
                        adj[a as usize] += g;
                        adj[b as usize] += g;
                    }
                    Op::Sub(a, b) => {
                        adj[a as usize] += g;
                        adj[b as usize] -= g;
                    }
                    Op::Mul(a, b) => {
                        let (va, vb) = (vals[a as usize], vals[b as usize]);
                        adj[a as usize] += g * vb;
                        adj[b as usize] += g * va;
                    }
                    Op::Div(a, b) => {
                        let vb = vals[b as usize];
                        adj[a as usize] += g / vb;
                        adj[b as usize] -= g * vals[i as usize] / vb;
                    }
                    Op::Neg(a) => adj[a as usize] -= g,
                    Op::Sqrt(a) => {
                        let s = vals[i as usize];
                        if vals[a as usize] > SQRT_GUARD && s > 0.0 {
                            adj[a as usize] += g * 0.5 / s;
                        }
                    }
                }
            }
        }
        Ok(())
    }
}

impl fmt::Display for CompiledConstraint {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.pretty)
    }
}
