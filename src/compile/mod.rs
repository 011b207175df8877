//! Compiler (II-F, IV): a resolved [`Library`] becomes
//!
//! * a `petgraph` [`DiGraph`] of CF templates with Gain / Loss / FalseAlarm edges;
//! * per hypothesis, compiled constraint sets over feature slots (one variant per
//!   assignment of the constant quantifiers, e.g. `a in [ex, ey, ez]`), instantiated
//!   for the engine by [`CompiledHypothesis::instantiate`];
//! * per hypothesis, the analysis in its *typical context* (the template's roles plus
//!   what its `given` hypotheses merged and created): feasibility, the rank of the
//!   constraint Jacobian at random feasible points and the minimal parameter count
//!   `primitive − rank` (the paper's 14 → 9 → 8, 21 → 10, 28 → 15).
//!
//! All errors are collected; [`check_source`] runs the whole pipeline for
//! `polyfeat check`.

// Errors are cold and carry their full context for the diagnostics.
#![allow(clippy::result_large_err)]

pub mod analysis;
mod error;
mod instance;

pub use error::CompileError;
pub use instance::{
    Context, CreatedFeature, ExistingFeature, Instance, MergeRecord, Place, RoleBinding,
};

use crate::diag::{did_you_mean, Diagnostic, SourceFile};
use crate::expr::{self, Binding, Expr, ExprKind, FeatureBinding, MapScope};
use crate::filter::Constraints;
use crate::library::{
    self, Domain, HypRef, Hypothesis, Library, LibraryError, LoadOptions, Loc, TemplateId,
    TransitionId, TransitionKind,
};
use analysis::{project, rank, Residuals, SplitMix, FEASIBLE_TOL};
use instance::Part;
use petgraph::graph::{DiGraph, NodeIndex};
use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;

/// Most instances of one hypothesis analysed at compile time.
pub const MAX_INSTANCES: usize = 512;
/// Most instance pairs compared when judging two hypotheses redundant.
pub const MAX_REDUNDANCY_PAIRS: usize = 2048;
/// Random starts per projection before a set is declared inconsistent.
pub const STARTS: usize = 6;
/// Gauss–Newton iterations per start.
pub const ITERATIONS: usize = 60;

/// A quantifier variable over existing features, with the slots it occupies.
#[derive(Clone, Debug)]
pub struct ExistingVar {
    /// Variable name.
    pub var: String,
    /// Kind name.
    pub kind: String,
    /// Collection name (`vertices`).
    pub collection: String,
    /// First slot of its primitive leaves.
    pub first_slot: usize,
    /// Number of primitive leaves.
    pub n_leaves: usize,
}

/// One assignment of the constant quantifiers, compiled.
#[derive(Clone, Debug)]
pub struct Variant {
    /// (variable, constant name).
    pub constants: Vec<(String, String)>,
    /// The compiled constraints (slots: roles, then existing-variable leaves).
    pub constraints: Vec<Arc<expr::CompiledConstraint>>,
    /// Per constraint, the rows kept (structurally zero rows dropped), `None` = all.
    pub keep: Vec<Option<Vec<usize>>>,
}

/// Which feature fills a part of a created feature.
#[derive(Clone, Debug)]
enum PartRef {
    Role(usize),
    Var(usize),
    /// Part `.1` of existing variable `.0` (`e.a`).
    VarPart(usize, usize),
}

/// The analysis of one instance in the typical context.
#[derive(Clone, Debug, PartialEq)]
pub struct InstanceAnalysis {
    /// Instance name.
    pub name: String,
    /// A feasible point was found.
    pub feasible: bool,
    /// Best residual norm.
    pub residual: f64,
    /// Rows contributed by the instance.
    pub rows: usize,
    /// Rank of the given constraints alone.
    pub base_rank: usize,
    /// Rank of given + instance constraints.
    pub rank: usize,
    /// Minimal parameter count: primitive − rank.
    pub params: usize,
}

/// Where a hypothesis comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Owner {
    /// A template's reduction hypothesis (F_i).
    Template(HypRef),
    /// A proposal after a transition (TR_i): (transition, index).
    Transition(TransitionId, usize),
}

/// A compiled hypothesis.
#[derive(Clone, Debug)]
pub struct CompiledHypothesis {
    /// Where it is declared.
    pub owner: Owner,
    /// The template whose roles it is written over.
    pub template: TemplateId,
    /// Name.
    pub name: String,
    /// Description.
    pub description: String,
    /// Instance label pattern.
    pub label: Option<String>,
    /// Variants (constant-quantifier assignments).
    pub variants: Vec<Variant>,
    /// Quantifier variables over existing features, in declaration order.
    pub existing: Vec<ExistingVar>,
    /// Roles named in the constraints (excluded from quantifier ranges).
    pub named_roles: Vec<usize>,
    /// Assumptions relied on (names).
    pub assumptions: Vec<String>,
    /// Left out of every comparison: it relies on an assumption turned off for this
    /// run ([`CompiledLibrary::exclude_assumptions`]).
    pub excluded: bool,
    /// Given hypotheses.
    pub given: Vec<HypRef>,
    /// Declared parameter count.
    pub declared_params: Option<usize>,
    /// Analysis of the instances in the typical context.
    pub analysis: Vec<InstanceAnalysis>,
    creates: Vec<(String, Option<String>, Vec<PartRef>)>,
    n_slots: usize,
    span: Loc,
}

impl CompiledHypothesis {
    /// The minimal parameter count in the typical context (first feasible instance).
    pub fn params(&self) -> Option<usize> {
        self.analysis.iter().find(|a| a.feasible).map(|a| a.params)
    }

    /// Number of slots its constraints use.
    pub fn n_slots(&self) -> usize {
        self.n_slots
    }

    /// Every instance for `ctx`: one per constant-quantifier variant and per
    /// assignment of the existing-feature variables to distinct features of their
    /// kind in `ctx.existing` that are not the features of roles named in the
    /// hypothesis. Slot offsets: role `i` at `ctx.roles[i].offset`.
    pub fn instantiate(&self, ctx: &Context) -> Vec<Instance> {
        let mut out = Vec::new();
        let named: Vec<usize> = self
            .named_roles
            .iter()
            .filter_map(|&r| ctx.roles.get(r).map(|b| b.offset))
            .collect();
        let named_ids: Vec<&str> = self
            .named_roles
            .iter()
            .filter_map(|&r| ctx.roles.get(r).map(|b| b.id.as_str()))
            .collect();
        // Candidates per existing variable.
        let cands: Vec<Vec<&ExistingFeature>> = self
            .existing
            .iter()
            .map(|v| {
                ctx.existing
                    .iter()
                    .filter(|f| f.kind == v.kind)
                    .filter(|f| match f.place {
                        Place::Block(o) => {
                            !named.contains(&o) && !named_ids.contains(&f.id.as_str())
                        }
                        Place::Parts(_) => true,
                    })
                    .collect()
            })
            .collect();
        let mut assign: Vec<usize> = vec![0; self.existing.len()];
        if cands.iter().any(Vec::is_empty) {
            return out;
        }
        loop {
            let chosen: Vec<&ExistingFeature> =
                assign.iter().zip(&cands).map(|(&i, c)| c[i]).collect();
            let distinct = (0..chosen.len()).all(|i| {
                (0..i).all(|j| {
                    chosen[i].id != chosen[j].id || self.existing[i].kind != self.existing[j].kind
                })
            });
            if distinct {
                for v in &self.variants {
                    if let Some(inst) = self.build_instance(ctx, v, &chosen) {
                        out.push(inst);
                    }
                }
            }
            // next assignment (odometer)
            let mut k = 0;
            loop {
                if k == assign.len() {
                    return out;
                }
                assign[k] += 1;
                if assign[k] < cands[k].len() {
                    break;
                }
                assign[k] = 0;
                k += 1;
            }
            if assign.is_empty() {
                return out;
            }
        }
    }

    fn build_instance(
        &self,
        ctx: &Context,
        v: &Variant,
        chosen: &[&ExistingFeature],
    ) -> Option<Instance> {
        let mut offsets = vec![0usize; self.n_slots];
        let mut slot_ids: Vec<String> = vec![String::new(); self.n_slots];
        let n_roles = self.existing.first().map_or(self.n_slots, |e| e.first_slot);
        for i in 0..n_roles.min(ctx.roles.len()) {
            offsets[i] = ctx.roles[i].offset;
            slot_ids[i] = ctx.roles[i].id.clone();
        }
        for (ev, f) in self.existing.iter().zip(chosen) {
            let mut leaves = Vec::new();
            f.leaf_offsets(&mut leaves);
            let mut ids = Vec::new();
            leaf_ids(f, &mut ids);
            if leaves.len() != ev.n_leaves {
                return None;
            }
            for (k, (o, id)) in leaves.into_iter().zip(ids).enumerate() {
                offsets[ev.first_slot + k] = o;
                slot_ids[ev.first_slot + k] = id;
            }
        }
        let mut assignment: Vec<(String, String)> = Vec::new();
        for (ev, f) in self.existing.iter().zip(chosen) {
            assignment.push((ev.var.clone(), f.id.clone()));
        }
        assignment.extend(v.constants.iter().cloned());
        let name = self.instance_name(&assignment);
        let mut merges = Vec::new();
        for cc in &v.constraints {
            for m in cc.merges() {
                merges.push(MergeRecord {
                    kind: m.kind.clone(),
                    from: slot_ids
                        .get(m.left_slot)
                        .cloned()
                        .unwrap_or_else(|| m.left.clone()),
                    into: slot_ids
                        .get(m.right_slot)
                        .cloned()
                        .unwrap_or_else(|| m.right.clone()),
                });
            }
        }
        let mut creates = Vec::new();
        for (kind, hint, parts) in &self.creates {
            let mut ps = Vec::new();
            for p in parts {
                match p {
                    PartRef::Role(r) => {
                        let rb = ctx.roles.get(*r)?;
                        ps.push(ExistingFeature {
                            id: rb.id.clone(),
                            kind: String::new(),
                            place: Place::Block(rb.offset),
                        });
                    }
                    PartRef::Var(k) => ps.push((*chosen.get(*k)?).clone()),
                    PartRef::VarPart(k, i) => match &chosen.get(*k)?.place {
                        Place::Parts(sub) => ps.push(sub.get(*i)?.clone()),
                        Place::Block(_) => return None,
                    },
                }
            }
            let id = hint.clone().unwrap_or_else(|| {
                format!(
                    "{kind}({})",
                    ps.iter()
                        .map(|p| p.id.as_str())
                        .collect::<Vec<_>>()
                        .join(",")
                )
            });
            creates.push(CreatedFeature {
                kind: kind.clone(),
                name: hint.clone(),
                feature: ExistingFeature {
                    id,
                    kind: kind.clone(),
                    place: Place::Parts(ps),
                },
            });
        }
        let parts = v
            .constraints
            .iter()
            .zip(&v.keep)
            .map(|(cc, keep)| Part {
                cc: cc.clone(),
                keep: keep.clone(),
            })
            .collect();
        Some(Instance::new(
            name,
            self.name.clone(),
            assignment,
            merges,
            creates,
            parts,
            offsets,
            ctx.n_state,
        ))
    }

    fn instance_name(&self, assignment: &[(String, String)]) -> String {
        match &self.label {
            Some(l) => {
                let mut s = l.clone();
                for (var, val) in assignment {
                    s = s.replace(&format!("{{{var}}}"), val);
                }
                s
            }
            None if assignment.is_empty() => self.name.clone(),
            None => format!(
                "{}[{}]",
                self.name,
                assignment
                    .iter()
                    .map(|(a, b)| format!("{a}={b}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        }
    }
}

fn leaf_ids(f: &ExistingFeature, out: &mut Vec<String>) {
    match &f.place {
        Place::Block(_) => out.push(f.id.clone()),
        Place::Parts(ps) => ps.iter().for_each(|p| leaf_ids(p, out)),
    }
}

/// A transition edge's data in the graph.
#[derive(Clone, Debug)]
pub struct CompiledTransition {
    /// The resolved transition.
    pub transition: library::Transition,
    /// Compiled proposals (TR_i).
    pub propose: Vec<CompiledHypothesis>,
}

/// A compiled library.
#[derive(Clone, Debug)]
pub struct CompiledLibrary {
    /// The resolved library.
    pub library: Library,
    /// Transition graph over templates (node weight: template id; edge weight:
    /// transition id).
    pub graph: DiGraph<TemplateId, TransitionId>,
    /// Graph node of each template.
    pub nodes: Vec<NodeIndex>,
    /// Compiled reduction hypotheses, per template (same order as the library).
    pub hypotheses: Vec<Vec<CompiledHypothesis>>,
    /// Compiled transitions (same order as [`Library::transitions`]).
    pub transitions: Vec<CompiledTransition>,
    /// Compiled normalisation constraint of each kind (over slot 0), if any.
    pub normalisations: Vec<Option<Arc<expr::CompiledConstraint>>>,
}

impl CompiledLibrary {
    /// Compiled template hypothesis.
    pub fn hypothesis(&self, r: HypRef) -> &CompiledHypothesis {
        &self.hypotheses[r.template][r.index]
    }

    /// Find a template hypothesis by `template/name`.
    pub fn find(&self, template: &str, name: &str) -> Option<&CompiledHypothesis> {
        let t = self.library.template(template)?;
        self.hypotheses[t].iter().find(|h| h.name == name)
    }

    /// Turn off the named assumptions (the library's `assumptions`, e.g. `box` when the
    /// object is known not to be a box): every hypothesis that relies on one of them
    /// is left out of the comparisons. The hypotheses keep their places, so the
    /// references between them stay valid. Returns how many were left out, or every
    /// name the library does not declare (nothing is changed then).
    pub fn exclude_assumptions(&mut self, names: &[String]) -> Result<usize, Vec<String>> {
        let unknown: Vec<String> = names
            .iter()
            .filter(|n| !self.library.assumptions.iter().any(|a| &a.name == *n))
            .cloned()
            .collect();
        if !unknown.is_empty() {
            return Err(unknown);
        }
        let mut count = 0;
        let all = self.hypotheses.iter_mut().flatten().chain(
            self.transitions
                .iter_mut()
                .flat_map(|t| t.propose.iter_mut()),
        );
        for h in all {
            if !h.excluded && h.assumptions.iter().any(|a| names.contains(a)) {
                h.excluded = true;
                count += 1;
            }
        }
        Ok(count)
    }

    /// Outgoing transitions of a template.
    pub fn transitions_from(&self, t: TemplateId) -> Vec<TransitionId> {
        let mut v: Vec<TransitionId> = self
            .graph
            .edges(self.nodes[t])
            .map(|e| *e.weight())
            .collect();
        v.sort_unstable();
        v
    }

    /// The typical context of template `t` (roles as existing features, offsets of
    /// the template layout).
    pub fn template_context(&self, t: TemplateId) -> Context {
        let tpl = &self.library.templates[t];
        Context {
            roles: tpl
                .roles
                .iter()
                .map(|r| RoleBinding {
                    id: r.name.clone(),
                    offset: r.offset,
                })
                .collect(),
            existing: tpl
                .roles
                .iter()
                .map(|r| {
                    ExistingFeature::block(
                        r.name.clone(),
                        self.library.kinds[r.kind].def.name.clone(),
                        r.offset,
                    )
                })
                .collect(),
            n_state: tpl.n_params,
        }
    }

    /// The typical context of `h` in its template (after its given hypotheses, each
    /// at its first consistent instance) and the instances of those givens.
    pub fn typical_context(&self, h: &CompiledHypothesis) -> (Context, Vec<Instance>) {
        let mut errs = Vec::new();
        self.context_for(h.template, &h.given, &mut errs)
    }

    /// Rebind hypothesis `h` (written over its own template's roles) into template
    /// `into`, whose roles are bound by `ctx` (in `into`'s role order): each role of
    /// `h`'s template takes the binding of the role with the same name in `into`. This
    /// is how a selected hypothesis stays in force after a transition (the engine's
    /// accumulated constraints). Fails with the name of a role `h` uses that `into`
    /// lacks.
    pub fn context_in(
        &self,
        h: &CompiledHypothesis,
        into: TemplateId,
        ctx: &Context,
    ) -> Result<Context, String> {
        let tpl = &self.library.templates[into];
        let gt = &self.library.templates[h.template];
        let mut roles = Vec::new();
        for (i, r) in gt.roles.iter().enumerate() {
            match tpl.role(&r.name).and_then(|j| ctx.roles.get(j)) {
                Some(b) => roles.push(b.clone()),
                None => {
                    if h.named_roles.contains(&i) {
                        return Err(r.name.clone());
                    }
                    // Unused by the constraints: bind out of range; never read.
                    roles.push(RoleBinding {
                        id: r.name.clone(),
                        offset: usize::MAX / 4,
                    })
                }
            }
        }
        Ok(Context {
            roles,
            existing: ctx.existing.clone(),
            n_state: ctx.n_state,
        })
    }

    fn context_for(
        &self,
        t: TemplateId,
        given: &[HypRef],
        errs: &mut Vec<(HypRef, String)>,
    ) -> (Context, Vec<Instance>) {
        let mut ctx = self.template_context(t);
        let mut base: Vec<Instance> = Vec::new();
        let mut order = Vec::new();
        let mut seen = BTreeSet::new();
        for g in given {
            given_order(self, *g, &mut order, &mut seen, 0);
        }
        for g in order {
            let gh = self.hypothesis(g);
            let gctx = match self.context_in(gh, t, &ctx) {
                Ok(c) => c,
                Err(m) => {
                    errs.push((g, m));
                    continue;
                }
            };
            let insts = gh.instantiate(&gctx);
            let mut chosen = None;
            for inst in insts {
                let mut set = Stack::new(&base, Some(&inst), ctx.n_state, self, t);
                let (feasible, _, _) = set.find_feasible(0x5EED ^ g.index as u64);
                if feasible {
                    chosen = Some(inst);
                    break;
                }
            }
            let Some(inst) = chosen else {
                errs.push((g, String::new()));
                continue;
            };
            apply_instance(&mut ctx, &inst);
            base.push(inst);
        }
        (ctx, base)
    }
}

fn given_order(
    lib: &CompiledLibrary,
    g: HypRef,
    out: &mut Vec<HypRef>,
    seen: &mut BTreeSet<HypRef>,
    depth: usize,
) {
    if depth > 64 || !seen.insert(g) {
        return;
    }
    for gg in &lib.hypothesis(g).given {
        given_order(lib, *gg, out, seen, depth + 1);
    }
    out.push(g);
}

/// Apply a selected instance to a context: merged features disappear from the
/// existing list, created features appear.
pub fn apply_instance(ctx: &mut Context, inst: &Instance) {
    for m in &inst.merges {
        ctx.existing.retain(|f| f.id != m.from);
    }
    for c in &inst.creates {
        ctx.existing.push(c.feature.clone());
    }
}

/// Stacked constraints for the analysis: base instances, one instance, and the
/// normalisations of the template's features (kept out of the rank).
struct Stack<'a> {
    parts: Vec<&'a Instance>,
    norms: Vec<(Arc<expr::CompiledConstraint>, usize)>,
    n: usize,
    ws: expr::Workspace,
    rows: usize,
    norm_rows: usize,
}

impl<'a> Stack<'a> {
    fn new(
        base: &'a [Instance],
        inst: Option<&'a Instance>,
        n: usize,
        lib: &CompiledLibrary,
        t: TemplateId,
    ) -> Stack<'a> {
        let mut parts: Vec<&Instance> = base.iter().collect();
        if let Some(i) = inst {
            parts.push(i);
        }
        let tpl = &lib.library.templates[t];
        let mut norms = Vec::new();
        for r in &tpl.roles {
            if let Some(Some(cc)) = lib.normalisations.get(r.kind) {
                norms.push((cc.clone(), r.offset));
            }
        }
        let cap = norms.iter().map(|(c, _)| c.tape_len()).max().unwrap_or(0);
        let rows = parts.iter().map(|p| p.len()).sum();
        let norm_rows = norms.iter().map(|(c, _)| c.n_residuals()).sum();
        Stack {
            parts,
            norms,
            n,
            ws: expr::Workspace::with_capacity(cap),
            rows,
            norm_rows,
        }
    }

    /// Rows of the constraint parts only (no normalisation).
    fn constraint_jac(&mut self, x: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let n = self.n;
        let mut res = vec![0.0; self.rows];
        let mut jac = vec![0.0; self.rows * n];
        let mut row = 0;
        for p in &self.parts {
            let m = p.len();
            p.eval(x, &mut res[row..row + m], &mut jac[row * n..(row + m) * n]);
            row += m;
        }
        (res, jac)
    }

    /// Project random points; returns (feasible, best point, best residual).
    fn find_feasible(&mut self, seed: u64) -> (bool, Vec<f64>, f64) {
        let mut rng = SplitMix(seed.wrapping_mul(0x2545_F491_4F6C_DD1D) ^ 0xA5A5);
        let mut best = (Vec::new(), f64::INFINITY);
        for _ in 0..STARTS {
            let x0: Vec<f64> = (0..self.n).map(|_| rng.uniform()).collect();
            let p = project(self, &x0, ITERATIONS);
            if p.residual < best.1 {
                best = (p.x, p.residual);
            }
            if best.1 < FEASIBLE_TOL {
                break;
            }
        }
        (best.1 < FEASIBLE_TOL, best.0, best.1)
    }
}

impl Residuals for Stack<'_> {
    fn rows(&self) -> usize {
        self.rows + self.norm_rows
    }
    fn eval(&mut self, x: &[f64], res: &mut [f64], jac: &mut [f64]) {
        let n = self.n;
        let mut row = 0;
        for p in &self.parts {
            let m = p.len();
            p.eval(x, &mut res[row..row + m], &mut jac[row * n..(row + m) * n]);
            row += m;
        }
        for (cc, off) in &self.norms {
            let m = cc.n_residuals();
            let offs = [*off];
            if cc
                .eval(
                    x,
                    &offs,
                    &mut self.ws,
                    &mut res[row..row + m],
                    &mut jac[row * n..(row + m) * n],
                )
                .is_err()
            {
                res[row..row + m].iter_mut().for_each(|r| *r = f64::NAN);
            }
            row += m;
        }
    }
}

/// Compile each kind's normalisation (written over the feature `self`).
fn compile_normalisations(
    lib: &Library,
) -> (
    Vec<Option<Arc<expr::CompiledConstraint>>>,
    Vec<CompileError>,
) {
    let mut out = Vec::new();
    let mut errs = Vec::new();
    for k in &lib.kinds {
        let Some(t) = k.normalisation.as_ref().filter(|_| !k.broken) else {
            out.push(None);
            continue;
        };
        let mut scope = base_scope(lib);
        scope.bind(
            "self",
            Binding::Feature(FeatureBinding::primitive(k.def.name.clone(), 0)),
        );
        match expr::compile(t, &scope) {
            Ok(cc) => out.push(Some(Arc::new(cc))),
            Err(es) => {
                for e in es {
                    let span = e
                        .span()
                        .and_then(|s| t.sub_span(s.range()))
                        .or(t.span.clone());
                    errs.push(CompileError::Expr {
                        context: format!("the normalisation of kind `{}`", k.def.name),
                        error: e,
                        span,
                    });
                }
                out.push(None);
            }
        }
    }
    (out, errs)
}

fn base_scope(lib: &Library) -> MapScope {
    let mut scope = MapScope::with_builtins();
    for k in &lib.kinds {
        scope.add_kind(k.def.clone());
    }
    scope
}

/// Identifiers used in an expression (bases of member chains included).
fn idents(e: &Expr, out: &mut BTreeSet<String>) {
    match &e.kind {
        ExprKind::Ident(n) => {
            out.insert(n.clone());
        }
        ExprKind::Num(_) => {}
        ExprKind::Member { base, .. } => idents(base, out),
        ExprKind::Neg(x) => idents(x, out),
        ExprKind::Binary { lhs, rhs, .. } => {
            idents(lhs, out);
            idents(rhs, out);
        }
        ExprKind::Call { args, .. } => args.iter().for_each(|a| idents(a, out)),
    }
}

/// Binding for an existing-feature variable of `kind` starting at `slot`; returns
/// the binding and the number of leaves.
fn var_binding(lib: &Library, kind: &str, slot: usize, depth: usize) -> (FeatureBinding, usize) {
    let Some(k) = lib.kinds.iter().find(|k| k.def.name == kind) else {
        return (FeatureBinding::primitive(kind, slot), 1);
    };
    if !k.def.params.is_empty() || k.def.parts.is_empty() || depth > 8 {
        return (FeatureBinding::primitive(kind, slot), 1);
    }
    let mut parts = Vec::new();
    let mut used = 0;
    for (_, pk) in &k.def.parts {
        let (b, n) = var_binding(lib, pk, slot + used, depth + 1);
        parts.push(b);
        used += n;
    }
    (FeatureBinding::derived(kind, parts), used)
}

fn compile_hypothesis(
    lib: &Library,
    t: TemplateId,
    h: &Hypothesis,
    owner: Owner,
    errs: &mut Vec<CompileError>,
) -> Option<CompiledHypothesis> {
    let tpl = &lib.templates[t];
    let ctxname = match owner {
        Owner::Template(_) => format!("hypothesis `{}` of template `{}`", h.name, tpl.name),
        Owner::Transition(tr, _) => {
            let tr = &lib.transitions[tr];
            format!(
                "hypothesis `{}` proposed after {} `{}` -> `{}`",
                h.name,
                match tr.kind {
                    TransitionKind::Gain => "gain",
                    TransitionKind::Loss => "loss",
                    TransitionKind::FalseAlarm => "false alarm",
                },
                lib.templates[tr.from].name,
                tpl.name
            )
        }
    };
    // Parse.
    let mut asts = Vec::new();
    let mut ok = true;
    for c in &h.constraints {
        match expr::parse(c) {
            Ok(a) => asts.push(a),
            Err(e) => {
                ok = false;
                let span = e
                    .span()
                    .and_then(|s| c.sub_span(s.range()))
                    .or(c.span.clone());
                errs.push(CompileError::Expr {
                    context: ctxname.clone(),
                    error: e,
                    span,
                });
            }
        }
    }
    if !ok {
        return None;
    }
    let mut used = BTreeSet::new();
    for a in &asts {
        idents(a, &mut used);
    }
    // Roles the hypothesis names: in its constraints or as parts of what it creates.
    for c in &h.creates {
        for p in &c.parts {
            used.insert(p.value.clone());
        }
    }
    let named_roles: Vec<usize> = tpl
        .roles
        .iter()
        .enumerate()
        .filter(|(_, r)| used.contains(&r.name))
        .map(|(i, _)| i)
        .collect();
    // Slots: roles, then existing variables.
    let mut slot = tpl.roles.len();
    let mut existing = Vec::new();
    let mut var_bindings = Vec::new();
    let mut const_domains: Vec<(&str, &Vec<(String, Binding)>)> = Vec::new();
    for q in &h.quantifiers {
        match &q.domain {
            Domain::Existing { kind } => {
                let k = &lib.kinds[*kind];
                let (b, n) = var_binding(lib, &k.def.name, slot, 0);
                existing.push(ExistingVar {
                    var: q.var.clone(),
                    kind: k.def.name.clone(),
                    collection: k.plural.clone(),
                    first_slot: slot,
                    n_leaves: n,
                });
                var_bindings.push((q.var.clone(), b));
                slot += n;
            }
            Domain::Constants(vals) => const_domains.push((&q.var, vals)),
        }
    }
    let n_slots = slot;
    // Constant variants.
    let mut combos: Vec<Vec<usize>> = vec![vec![]];
    for (_, vals) in &const_domains {
        let mut next = Vec::new();
        for c in &combos {
            for i in 0..vals.len() {
                let mut c2 = c.clone();
                c2.push(i);
                next.push(c2);
            }
        }
        combos = next;
        if combos.len() > MAX_INSTANCES {
            errs.push(CompileError::TooManyInstances {
                hypothesis: h.name.clone(),
                found: combos.len(),
                limit: MAX_INSTANCES,
                span: h.span.clone(),
            });
            return None;
        }
    }
    if const_domains.iter().any(|(_, v)| v.is_empty()) {
        return None;
    }
    let mut variants = Vec::new();
    for (ci, combo) in combos.iter().enumerate() {
        let mut scope = base_scope(lib);
        for (i, r) in tpl.roles.iter().enumerate() {
            scope.bind_feature(r.name.clone(), &lib.kinds[r.kind].def.name, i);
        }
        for (v, b) in &var_bindings {
            scope.bind(v.clone(), Binding::Feature(b.clone()));
        }
        let mut constants = Vec::new();
        for ((var, vals), &i) in const_domains.iter().zip(combo) {
            scope.bind(var.to_string(), vals[i].1.clone());
            constants.push((var.to_string(), vals[i].0.clone()));
        }
        let mut ccs = Vec::new();
        let mut vok = true;
        for (a, src) in asts.iter().zip(&h.constraints) {
            match expr::compile_expr(a, src, &scope) {
                Ok(cc) => ccs.push(Arc::new(cc)),
                Err(es) => {
                    vok = false;
                    if ci == 0 || !errs.iter().any(|e| matches!(e, CompileError::Expr { context, .. } if *context == ctxname)) {
                        let ctx2 = if ci == 0 || constants.is_empty() {
                            ctxname.clone()
                        } else {
                            format!(
                                "{ctxname} with {}",
                                constants.iter().map(|(a, b)| format!("{a} = {b}")).collect::<Vec<_>>().join(", ")
                            )
                        };
                        for e in es {
                            let span = e.span().and_then(|s| src.sub_span(s.range())).or(src.span.clone());
                            errs.push(CompileError::Expr {
                                context: ctx2.clone(),
                                error: e,
                                span,
                            });
                        }
                    }
                }
            }
        }
        if !vok {
            return None;
        }
        let keep = structural_rows(&ccs, n_slots, lib, tpl, &existing);
        variants.push(Variant {
            constants,
            constraints: ccs,
            keep,
        });
    }
    // Created features.
    let mut creates = Vec::new();
    for c in &h.creates {
        let kd = &lib.kinds[c.kind].def;
        let mut parts = Vec::new();
        let mut cok = true;
        for (p, (pname, pkind)) in c.parts.iter().zip(&kd.parts) {
            let (r, found_kind) = if let Some(ri) = tpl.role(p) {
                (
                    Some(PartRef::Role(ri)),
                    lib.kinds[tpl.roles[ri].kind].def.name.clone(),
                )
            } else if let Some(k) = existing.iter().position(|e| e.var == p.value) {
                (Some(PartRef::Var(k)), existing[k].kind.clone())
            } else if let Some((k, i, pk)) = p.value.split_once('.').and_then(|(v, part)| {
                let k = existing.iter().position(|e| e.var == v)?;
                let kd = lib.kinds.iter().find(|x| x.def.name == existing[k].kind)?;
                let i = kd.def.part(part)?;
                Some((k, i, kd.def.parts[i].1.clone()))
            }) {
                (Some(PartRef::VarPart(k, i)), pk)
            } else {
                let cands: Vec<&str> = tpl
                    .roles
                    .iter()
                    .map(|r| r.name.as_str())
                    .chain(existing.iter().map(|e| e.var.as_str()))
                    .collect();
                errs.push(CompileError::UnknownPart {
                    name: p.value.clone(),
                    kind: kd.name.clone(),
                    suggestion: did_you_mean(p, cands),
                    span: p.span.clone(),
                });
                cok = false;
                (None, String::new())
            };
            if let Some(r) = r {
                if &found_kind != pkind {
                    errs.push(CompileError::PartKind {
                        kind: kd.name.clone(),
                        part: pname.clone(),
                        expected: pkind.clone(),
                        name: p.value.clone(),
                        found: found_kind,
                        span: p.span.clone(),
                    });
                    cok = false;
                } else {
                    parts.push(r);
                }
            }
        }
        if cok {
            creates.push((kd.name.clone(), c.name.clone(), parts));
        }
    }
    Some(CompiledHypothesis {
        owner,
        template: t,
        name: h.name.clone(),
        description: h.description.clone(),
        label: h.label.clone(),
        variants,
        existing,
        named_roles,
        assumptions: h
            .assumptions
            .iter()
            .map(|&a| lib.assumptions[a].name.clone())
            .collect(),
        excluded: false,
        given: h.given.iter().map(|(g, _)| *g).collect(),
        declared_params: h.declared_params.as_ref().map(|p| p.value),
        analysis: Vec::new(),
        creates,
        n_slots,
        span: h.span.clone(),
    })
}

/// Rows that are exactly zero with a zero Jacobian at three random points (e.g. the
/// first row of `cross(u, ex)`), per constraint; `None` when all rows are kept.
fn structural_rows(
    ccs: &[Arc<expr::CompiledConstraint>],
    n_slots: usize,
    lib: &Library,
    tpl: &library::Template,
    existing: &[ExistingVar],
) -> Vec<Option<Vec<usize>>> {
    // Layout: each slot gets its own block of the largest parameter count.
    let width = lib
        .kinds
        .iter()
        .map(|k| k.n_params())
        .max()
        .unwrap_or(1)
        .max(1);
    let _ = (tpl, existing);
    let n = n_slots * width;
    let offsets: Vec<usize> = (0..n_slots).map(|s| s * width).collect();
    let mut rng = SplitMix(0x0057_A71C);
    let mut out = Vec::new();
    for cc in ccs {
        let m = cc.n_residuals();
        let mut zero = vec![true; m];
        let mut ws = cc.workspace();
        for _ in 0..3 {
            let x: Vec<f64> = (0..n).map(|_| rng.uniform()).collect();
            let mut res = vec![0.0; m];
            let mut jac = vec![0.0; m * n];
            if cc.eval(&x, &offsets, &mut ws, &mut res, &mut jac).is_err() {
                zero.iter_mut().for_each(|z| *z = false);
                break;
            }
            for r in 0..m {
                if res[r] != 0.0 || jac[r * n..(r + 1) * n].iter().any(|&j| j != 0.0) {
                    zero[r] = false;
                }
            }
        }
        if zero.iter().any(|&z| z) {
            out.push(Some((0..m).filter(|&r| !zero[r]).collect()));
        } else {
            out.push(None);
        }
    }
    out
}

/// Compile a resolved library: graph, hypotheses, analysis. Returns the compiled
/// library and every error and warning.
pub fn compile(lib: Library) -> (CompiledLibrary, Vec<CompileError>) {
    let mut errs = Vec::new();
    // Kinds: derived member definitions.
    let scope = base_scope(&lib);
    for k in &lib.kinds {
        if k.broken {
            continue;
        }
        for (member, e) in expr::check_kind(&k.def, &scope) {
            let span = k
                .derived_src
                .iter()
                .find(|(n, _)| *n == member)
                .and_then(|(_, t)| {
                    e.span()
                        .and_then(|sp| t.sub_span(sp.range()))
                        .or(t.span.clone())
                })
                .or(k.span.clone());
            errs.push(CompileError::Expr {
                context: format!("member `{member}` of kind `{}`", k.def.name),
                span,
                error: e,
            });
        }
    }
    let (normalisations, nerrs) = compile_normalisations(&lib);
    errs.extend(nerrs);
    // Graph.
    let mut graph = DiGraph::new();
    let nodes: Vec<NodeIndex> = (0..lib.templates.len())
        .map(|t| graph.add_node(t))
        .collect();
    for (i, tr) in lib.transitions.iter().enumerate() {
        graph.add_edge(nodes[tr.from], nodes[tr.to], i);
    }
    if let Some(free) = lib.free.filter(|_| lib.graph_complete) {
        let mut reach = vec![false; lib.templates.len()];
        let mut stack = vec![free];
        reach[free] = true;
        while let Some(t) = stack.pop() {
            for tr in lib.transitions.iter().filter(|x| x.from == t) {
                if !reach[tr.to] {
                    reach[tr.to] = true;
                    stack.push(tr.to);
                }
            }
        }
        for (t, tpl) in lib.templates.iter().enumerate() {
            if !reach[t] {
                errs.push(CompileError::Unreachable {
                    template: tpl.name.clone(),
                    free: lib.templates[free].name.clone(),
                    span: tpl.span.clone(),
                });
            }
        }
    }
    for (t, tpl) in lib.templates.iter().enumerate() {
        let out = lib
            .transitions
            .iter()
            .any(|x| x.from == t && x.to != t && x.kind != TransitionKind::FalseAlarm);
        if !out && lib.templates.len() > 1 && lib.graph_complete {
            errs.push(CompileError::NoWayOut {
                template: tpl.name.clone(),
                span: tpl.span.clone(),
            });
        }
    }
    // Hypotheses.
    let mut hyps = Vec::new();
    for (t, tpl) in lib.templates.iter().enumerate() {
        let mut v = Vec::new();
        for (i, h) in tpl.hypotheses.iter().enumerate() {
            let r = HypRef {
                template: t,
                index: i,
            };
            if tpl.broken || h.broken {
                v.push(placeholder(h, t, Owner::Template(r)));
                continue;
            }
            match compile_hypothesis(&lib, t, h, Owner::Template(r), &mut errs) {
                Some(c) => v.push(c),
                None => v.push(placeholder(h, t, Owner::Template(r))),
            }
        }
        hyps.push(v);
    }
    let mut transitions = Vec::new();
    for (i, tr) in lib.transitions.iter().enumerate() {
        let mut v = Vec::new();
        let n_before = errs.len();
        for (k, h) in tr.propose.iter().enumerate() {
            if h.broken {
                v.push(placeholder(h, tr.to, Owner::Transition(i, k)));
                continue;
            }
            match compile_hypothesis(&lib, tr.to, h, Owner::Transition(i, k), &mut errs) {
                Some(c) => v.push(c),
                None => v.push(placeholder(h, tr.to, Owner::Transition(i, k))),
            }
        }
        dedup_errors(&mut errs, n_before);
        transitions.push(CompiledTransition {
            transition: tr.clone(),
            propose: v,
        });
    }
    let mut cl = CompiledLibrary {
        library: lib,
        graph,
        nodes,
        hypotheses: hyps,
        transitions,
        normalisations,
    };
    analyse(&mut cl, &mut errs);
    dedup_errors(&mut errs, 0);
    (cl, errs)
}

/// Drop repeated errors (same code, message and span) from `from` on.
fn dedup_errors(errs: &mut Vec<CompileError>, from: usize) {
    let mut seen: BTreeSet<(String, Option<(usize, usize)>)> = BTreeSet::new();
    let mut i = 0;
    errs.retain(|e| {
        let keep = if i < from {
            true
        } else {
            let key = (
                format!("{}{}", e.code(), e),
                e.span().map(|s| (s.start, s.end)),
            );
            seen.insert(key)
        };
        i += 1;
        keep
    });
}

fn placeholder(h: &Hypothesis, t: TemplateId, owner: Owner) -> CompiledHypothesis {
    CompiledHypothesis {
        owner,
        template: t,
        name: h.name.clone(),
        description: h.description.clone(),
        label: h.label.clone(),
        variants: Vec::new(),
        existing: Vec::new(),
        named_roles: Vec::new(),
        assumptions: Vec::new(),
        excluded: false,
        given: h.given.iter().map(|(g, _)| *g).collect(),
        declared_params: None,
        analysis: Vec::new(),
        creates: Vec::new(),
        n_slots: 0,
        span: h.span.clone(),
    }
}

fn analyse(cl: &mut CompiledLibrary, errs: &mut Vec<CompileError>) {
    // Owners in a deterministic order: templates, then transitions.
    let mut owners: Vec<Owner> = Vec::new();
    for (t, hs) in cl.hypotheses.iter().enumerate() {
        for i in 0..hs.len() {
            owners.push(Owner::Template(HypRef {
                template: t,
                index: i,
            }));
        }
    }
    for (i, tr) in cl.transitions.iter().enumerate() {
        for k in 0..tr.propose.len() {
            owners.push(Owner::Transition(i, k));
        }
    }
    let mut given_errs = Vec::new();
    for o in &owners {
        let h = get(cl, *o);
        if h.variants.is_empty() {
            continue;
        }
        let mut gerrs = Vec::new();
        let (ctx, base) = cl.context_for(h.template, &h.given, &mut gerrs);
        for (g, role) in gerrs {
            given_errs.push((*o, g, role));
        }
        let insts = h.instantiate(&ctx);
        if insts.is_empty() {
            if let Some(ev) = h.existing.first() {
                errs.push(CompileError::NoInstance {
                    hypothesis: h.name.clone(),
                    template: cl.library.templates[h.template].name.clone(),
                    collection: ev.collection.clone(),
                    var: ev.var.clone(),
                    span: h.span.clone(),
                });
            }
        }
        if insts.len() > MAX_INSTANCES {
            errs.push(CompileError::TooManyInstances {
                hypothesis: h.name.clone(),
                found: insts.len(),
                limit: MAX_INSTANCES,
                span: h.span.clone(),
            });
            continue;
        }
        let n = ctx.n_state;
        let primitive = cl.library.templates[h.template].n_params;
        let mut an = Vec::new();
        // Base rank (at a feasible point of the base alone).
        let base_rank = {
            let mut st = Stack::new(&base, None, n, cl, h.template);
            let (_, x, _) = st.find_feasible(0xBA5E);
            if x.is_empty() {
                0
            } else {
                let (_, j) = st.constraint_jac(&x);
                rank(st.rows, n, &j)
            }
        };
        for (k, inst) in insts.iter().enumerate() {
            let mut st = Stack::new(&base, Some(inst), n, cl, h.template);
            let (feasible, x, resid) = st.find_feasible(0xC0FFEE + k as u64);
            let mut rk = 0;
            if feasible {
                // Rank at two feasible points; keep the larger (generic) one.
                let (_, j) = st.constraint_jac(&x);
                rk = rank(st.rows, n, &j);
                let (f2, x2, _) = st.find_feasible(0xD00D + k as u64);
                if f2 {
                    let (_, j2) = st.constraint_jac(&x2);
                    rk = rk.max(rank(st.rows, n, &j2));
                }
            }
            an.push(InstanceAnalysis {
                name: inst.name.clone(),
                feasible,
                residual: resid,
                rows: inst.len(),
                base_rank,
                rank: rk,
                params: primitive.saturating_sub(rk),
            });
        }
        // Diagnostics for this hypothesis.
        let given_txt = if h.given.is_empty() {
            String::new()
        } else {
            " together with the given hypotheses".to_string()
        };
        if !an.is_empty() && an.iter().all(|a| !a.feasible) {
            let best = an.iter().map(|a| a.residual).fold(f64::INFINITY, f64::min);
            errs.push(CompileError::Inconsistent {
                hypothesis: h.name.clone(),
                given: given_txt,
                residual: best,
                span: h.span.clone(),
            });
        } else {
            let feas: Vec<&InstanceAnalysis> = an.iter().filter(|a| a.feasible).collect();
            if feas.iter().any(|a| a.rows > 0 && a.rank == a.base_rank)
                && feas.iter().all(|a| a.rows == 0 || a.rank == a.base_rank)
            {
                errs.push(CompileError::NoReduction {
                    hypothesis: h.name.clone(),
                    span: h.span.clone(),
                });
            } else if let Some(a) = feas.iter().find(|a| a.rows > a.rank - a.base_rank) {
                errs.push(CompileError::DependentRows {
                    hypothesis: h.name.clone(),
                    instance: if a.name == h.name {
                        String::new()
                    } else {
                        format!(" (instance `{}`)", a.name)
                    },
                    rows: a.rows,
                    rank: a.rank - a.base_rank,
                    redundant: a.rows - (a.rank - a.base_rank),
                    span: h.span.clone(),
                });
            }
            if let Some(d) = h.declared_params {
                let counts: BTreeSet<usize> = feas.iter().map(|a| a.params).collect();
                if !counts.is_empty() && (counts.len() > 1 || !counts.contains(&d)) {
                    let ranks: BTreeSet<usize> = feas.iter().map(|a| a.rank).collect();
                    let span = declared_span(cl, *o).or(h.span.clone());
                    errs.push(CompileError::ParamCount {
                        hypothesis: h.name.clone(),
                        declared: d,
                        compiled: join(&counts),
                        primitive,
                        rank: join(&ranks),
                        span,
                    });
                }
            }
        }
        set_analysis(cl, *o, an);
    }
    for (o, g, role) in given_errs {
        let h = get(cl, o);
        let gh = cl.hypothesis(g);
        let span = given_span(cl, o, g).or(h.span.clone());
        if role.is_empty() {
            errs.push(CompileError::GivenUnusable {
                given: format!("{}/{}", cl.library.templates[gh.template].name, gh.name),
                template: cl.library.templates[h.template].name.clone(),
                span,
            });
        } else {
            errs.push(CompileError::GivenRole {
                given: format!("{}/{}", cl.library.templates[gh.template].name, gh.name),
                role,
                template: cl.library.templates[h.template].name.clone(),
                span,
            });
        }
    }
    redundancy(cl, &owners, errs);
}

fn join(s: &BTreeSet<usize>) -> String {
    s.iter()
        .map(|x| x.to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

fn get(cl: &CompiledLibrary, o: Owner) -> &CompiledHypothesis {
    match o {
        Owner::Template(r) => &cl.hypotheses[r.template][r.index],
        Owner::Transition(t, k) => &cl.transitions[t].propose[k],
    }
}

fn set_analysis(cl: &mut CompiledLibrary, o: Owner, an: Vec<InstanceAnalysis>) {
    match o {
        Owner::Template(r) => cl.hypotheses[r.template][r.index].analysis = an,
        Owner::Transition(t, k) => cl.transitions[t].propose[k].analysis = an,
    }
}

fn src_hyp(cl: &CompiledLibrary, o: Owner) -> &Hypothesis {
    match o {
        Owner::Template(r) => cl.library.hypothesis(r),
        Owner::Transition(t, k) => &cl.library.transitions[t].propose[k],
    }
}

fn declared_span(cl: &CompiledLibrary, o: Owner) -> Loc {
    src_hyp(cl, o)
        .declared_params
        .as_ref()
        .and_then(|p| p.span.clone())
}

fn given_span(cl: &CompiledLibrary, o: Owner, g: HypRef) -> Loc {
    let h = src_hyp(cl, o);
    h.given
        .iter()
        .find(|(x, _)| *x == g)
        .map(|(_, l)| l.clone())
        .unwrap_or_else(|| h.given.first().and_then(|(_, l)| l.clone()))
}

/// Pairwise same-manifold test inside each scope (a template's hypotheses; one
/// transition's proposals).
fn redundancy(cl: &CompiledLibrary, owners: &[Owner], errs: &mut Vec<CompileError>) {
    let mut scopes: BTreeMap<String, Vec<Owner>> = BTreeMap::new();
    for o in owners {
        let key = match o {
            Owner::Template(r) => format!("t{}", r.template),
            Owner::Transition(t, _) => format!("r{t}"),
        };
        scopes.entry(key).or_default().push(*o);
    }
    let mut reported: BTreeSet<String> = BTreeSet::new();
    for group in scopes.values() {
        for (bi, b) in group.iter().enumerate() {
            for a in &group[..bi] {
                let (ha, hb) = (get(cl, *a), get(cl, *b));
                if ha.variants.is_empty() || hb.variants.is_empty() {
                    continue;
                }
                if same_manifolds(cl, ha, hb) {
                    let key = format!("{}|{}|{:?}", hb.name, ha.name, hb.span);
                    if reported.insert(key) {
                        errs.push(CompileError::Redundant {
                            hypothesis: hb.name.clone(),
                            other: ha.name.clone(),
                            span: hb.span.clone(),
                        });
                    }
                }
            }
        }
    }
}

/// Full constraint set (base + instance) of every feasible instance, with a point.
fn full_sets(
    cl: &CompiledLibrary,
    h: &CompiledHypothesis,
) -> Option<(Context, Vec<Instance>, Vec<Instance>)> {
    let mut e = Vec::new();
    let (ctx, base) = cl.context_for(h.template, &h.given, &mut e);
    if !e.is_empty() {
        return None;
    }
    let insts = h.instantiate(&ctx);
    Some((ctx, base, insts))
}

fn same_manifolds(cl: &CompiledLibrary, a: &CompiledHypothesis, b: &CompiledHypothesis) -> bool {
    let (Some((ctx, base_a, ia)), Some((_, base_b, ib))) = (full_sets(cl, a), full_sets(cl, b))
    else {
        return false;
    };
    if ia.is_empty() || ib.is_empty() {
        return false;
    }
    let n = ctx.n_state;
    let t = a.template;
    // Bound the pairwise work (each pair costs a projection and three ranks).
    if ia.len() * ib.len() > MAX_REDUNDANCY_PAIRS {
        return false;
    }
    // Every instance of a matches some instance of b and vice versa.
    let covers = |xs: &[Instance], bx: &[Instance], ys: &[Instance], by: &[Instance]| -> bool {
        xs.iter().enumerate().all(|(k, x)| {
            let mut sx = Stack::new(bx, Some(x), n, cl, t);
            let (fx, px, _) = sx.find_feasible(0xE0 + k as u64);
            if !fx {
                return false;
            }
            let (_, jx) = sx.constraint_jac(&px);
            let rx = rank(sx.rows, n, &jx);
            ys.iter().any(|y| {
                let mut sy = Stack::new(by, Some(y), n, cl, t);
                let (ry, jy) = sy.constraint_jac(&px);
                if ry.iter().map(|r| r * r).sum::<f64>().sqrt() > 1e-6 {
                    return false;
                }
                let ryk = rank(sy.rows, n, &jy);
                let mut both = jx.clone();
                both.extend_from_slice(&jy);
                let rb = rank(sx.rows + sy.rows, n, &both);
                rx == ryk && rx == rb
            })
        })
    };
    covers(&ia, &base_a, &ib, &base_b) && covers(&ib, &base_b, &ia, &base_a)
}

// ---------------------------------------------------------------------------
// The whole pipeline for `polyfeat check`.

/// Result of checking one library source.
#[derive(Debug)]
pub struct CheckReport {
    /// The source (for rendering).
    pub source: SourceFile,
    /// All diagnostics, in file order.
    pub diagnostics: Vec<Diagnostic>,
    /// The compiled library when there were no errors.
    pub compiled: Option<CompiledLibrary>,
}

impl CheckReport {
    /// Number of errors.
    pub fn errors(&self) -> usize {
        self.diagnostics.iter().filter(|d| d.is_error()).count()
    }
}

/// Deserialize, resolve and compile a library source, collecting every diagnostic.
pub fn check_source(source: SourceFile, opts: &LoadOptions) -> CheckReport {
    let name = source.name.clone();
    let file = match library::parse_source(&source, opts) {
        Ok(f) => f,
        Err(e) => {
            return CheckReport {
                diagnostics: vec![e.diagnostic(&name)],
                source,
                compiled: None,
            }
        }
    };
    let (lib, lerrs) = library::resolve(&file, &source);
    let mut diags: Vec<Diagnostic> = lerrs.iter().map(|e| e.diagnostic(&name)).collect();
    let (cl, cerrs) = compile(lib);
    diags.extend(cerrs.iter().map(|e| e.diagnostic(&name)));
    diags.sort_by_key(|d| (d.span.as_ref().map_or(usize::MAX, |s| s.start), d.code));
    let ok = !diags.iter().any(Diagnostic::is_error);
    CheckReport {
        source,
        diagnostics: diags,
        compiled: ok.then_some(cl),
    }
}

/// Load and compile a library file; any error (as diagnostics) makes it fail.
pub fn load_library(
    path: &std::path::Path,
    opts: &LoadOptions,
) -> Result<CompiledLibrary, LoadFailure> {
    let src = library::read_source(path, opts).map_err(LoadFailure::Unreadable)?;
    load_library_source(src, opts)
}

/// Compile a library from a source text (e.g. one embedded in the binary).
pub fn load_library_source(
    src: SourceFile,
    opts: &LoadOptions,
) -> Result<CompiledLibrary, LoadFailure> {
    let rep = check_source(src, opts);
    match rep.compiled {
        Some(c) => Ok(c),
        None => Err(LoadFailure::Invalid {
            file: rep.source,
            diagnostics: rep.diagnostics,
        }),
    }
}

/// Why a library could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum LoadFailure {
    /// It could not be read.
    #[error(transparent)]
    Unreadable(LibraryError),
    /// It has errors.
    #[error("library `{}` has {} error(s)", .file.name, .diagnostics.iter().filter(|d| d.is_error()).count())]
    Invalid {
        /// The source.
        file: SourceFile,
        /// All diagnostics.
        diagnostics: Vec<Diagnostic>,
    },
}

/// The transition graph as text (one line per template and per transition).
pub fn graph_text(cl: &CompiledLibrary) -> String {
    use std::fmt::Write;
    let lib = &cl.library;
    let mut s = String::new();
    let _ = writeln!(s, "library {} {}", lib.name, lib.version);
    for (t, tpl) in lib.templates.iter().enumerate() {
        let contacts: Vec<String> = tpl
            .contacts
            .iter()
            .map(|c| {
                format!(
                    "{}({})",
                    c.ec.name(),
                    c.roles
                        .iter()
                        .map(|&r| tpl.roles[r].name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                )
            })
            .collect();
        let free = if Some(t) == lib.free { " [free]" } else { "" };
        let _ = writeln!(
            s,
            "template {}{free}: {} primitive parameters; contacts [{}]",
            tpl.name,
            tpl.n_params,
            contacts.join(", ")
        );
        for h in &cl.hypotheses[t] {
            let _ = writeln!(s, "  hypothesis {} -> {}", h.name, params_text(h));
        }
    }
    for (i, ct) in cl.transitions.iter().enumerate() {
        let tr = &ct.transition;
        let _ = writeln!(s, "transition {i}: {}", edge_label(lib, tr));
        for h in &ct.propose {
            let _ = writeln!(s, "  propose {} -> {}", h.name, params_text(h));
        }
    }
    s
}

fn params_text(h: &CompiledHypothesis) -> String {
    let counts: BTreeSet<usize> = h
        .analysis
        .iter()
        .filter(|a| a.feasible)
        .map(|a| a.params)
        .collect();
    if counts.is_empty() {
        "? parameters".into()
    } else {
        format!(
            "{} parameters ({} instances)",
            join(&counts),
            h.analysis.len()
        )
    }
}

fn edge_label(lib: &Library, tr: &library::Transition) -> String {
    let from = &lib.templates[tr.from];
    let to = &lib.templates[tr.to];
    match tr.kind {
        TransitionKind::Gain => {
            let c = tr.new_contact.and_then(|c| to.contacts.get(c));
            let what = c
                .map(|c| {
                    c.roles
                        .iter()
                        .map(|&r| to.roles[r].name.as_str())
                        .collect::<Vec<_>>()
                        .join("/")
                })
                .unwrap_or_default();
            format!("gain {} -> {} (new {what})", from.name, to.name)
        }
        TransitionKind::Loss => {
            let c = tr.lost_contact.and_then(|c| from.contacts.get(c));
            let what = c
                .map(|c| {
                    c.roles
                        .iter()
                        .map(|&r| from.roles[r].name.as_str())
                        .collect::<Vec<_>>()
                        .join("/")
                })
                .unwrap_or_default();
            format!("loss {} -> {} (lost {what})", from.name, to.name)
        }
        TransitionKind::FalseAlarm => format!("false-alarm {} -> {}", from.name, to.name),
    }
}

/// The transition graph in Graphviz DOT.
pub fn graph_dot(cl: &CompiledLibrary) -> String {
    use std::fmt::Write;
    let lib = &cl.library;
    let mut s = String::new();
    let _ = writeln!(s, "digraph \"{}\" {{", esc(&lib.name));
    let _ = writeln!(s, "  rankdir=LR;");
    for (t, tpl) in lib.templates.iter().enumerate() {
        let shape = if Some(t) == lib.free {
            "doublecircle"
        } else {
            "box"
        };
        let hyps: Vec<String> = cl.hypotheses[t]
            .iter()
            .map(|h| format!("{} ({})", h.name, params_text(h)))
            .collect();
        let mut label = format!("{}\\n{} params", esc(&tpl.name), tpl.n_params);
        for h in hyps {
            label.push_str("\\n");
            label.push_str(&esc(&h));
        }
        let _ = writeln!(s, "  t{t} [shape={shape}, label=\"{label}\"];");
    }
    for (i, ct) in cl.transitions.iter().enumerate() {
        let tr = &ct.transition;
        let style = match tr.kind {
            TransitionKind::Gain => "solid",
            TransitionKind::Loss => "dashed",
            TransitionKind::FalseAlarm => "dotted",
        };
        let names: Vec<String> = ct.propose.iter().map(|h| h.name.clone()).collect();
        let label = format!("{}\\n{}", esc(&edge_label(lib, tr)), esc(&names.join(", ")));
        let _ = writeln!(
            s,
            "  t{} -> t{} [style={style}, label=\"{label}\", id=\"tr{i}\"];",
            tr.from, tr.to
        );
    }
    let _ = writeln!(s, "}}");
    s
}

fn esc(s: &str) -> String {
    s.replace('\\', "\\\\").replace('"', "\\\"")
}

/// Evaluate an instance into fresh buffers (allocates; a convenience for tests and
/// tools, not for the filter loop, which calls [`Constraints::eval`]).
pub fn eval_instance(inst: &Instance, x: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let mut res = vec![0.0; inst.len()];
    let mut jac = vec![0.0; inst.len() * x.len()];
    inst.eval(x, &mut res, &mut jac);
    (res, jac)
}
