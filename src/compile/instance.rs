//! Instantiation of compiled hypotheses for the engine: bind the template's roles and
//! the quantifier variables to offsets in the IEKF state and get one
//! [`Instance`] (a [`Constraints`] implementation) per quantifier assignment.

use crate::expr::{CompiledConstraint, Workspace};
use crate::filter::Constraints;
use std::sync::{Arc, Mutex};

/// Where an existing feature's parameters are in the state.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Place {
    /// A primitive feature: its parameter block starts at this offset.
    Block(usize),
    /// A derived feature: its parts, in the order of the kind's parts.
    Parts(Vec<ExistingFeature>),
}

/// A feature of the running model.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ExistingFeature {
    /// Model id (`v1`, `f1`, `e1`) used in instance names and merges.
    pub id: String,
    /// Kind name (`vertex`).
    pub kind: String,
    /// Where it is.
    pub place: Place,
}

impl ExistingFeature {
    /// A primitive feature at `offset`.
    pub fn block(id: impl Into<String>, kind: impl Into<String>, offset: usize) -> Self {
        ExistingFeature {
            id: id.into(),
            kind: kind.into(),
            place: Place::Block(offset),
        }
    }

    /// Offsets of its primitive blocks, depth first.
    pub fn leaf_offsets(&self, out: &mut Vec<usize>) {
        match &self.place {
            Place::Block(o) => out.push(*o),
            Place::Parts(ps) => ps.iter().for_each(|p| p.leaf_offsets(out)),
        }
    }
}

/// A role of the hypothesis' template bound into the state.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RoleBinding {
    /// Model id of the feature playing the role.
    pub id: String,
    /// Offset of its parameter block in the state.
    pub offset: usize,
}

/// What a hypothesis is instantiated against.
#[derive(Clone, Debug, Default)]
pub struct Context {
    /// One binding per role of the hypothesis' template, in template role order.
    pub roles: Vec<RoleBinding>,
    /// Features that already exist (quantifiers range over these).
    pub existing: Vec<ExistingFeature>,
    /// State dimension `x.len()` the instances will be evaluated with.
    pub n_state: usize,
}

/// A merge recorded by a whole-feature equality (`v2 == v1`): `from` is the same
/// feature as `into`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MergeRecord {
    /// Kind.
    pub kind: String,
    /// The feature that disappears (the left side).
    pub from: String,
    /// The feature it is merged into (the right side).
    pub into: String,
}

/// A derived feature the instance creates when selected.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CreatedFeature {
    /// Kind.
    pub kind: String,
    /// Name hint from the library.
    pub name: Option<String>,
    /// The created feature with its parts bound (its `id` is the name hint or
    /// `kind(part ids)`).
    pub feature: ExistingFeature,
}

/// Rows kept from one compiled constraint (structurally zero rows are dropped).
#[derive(Clone, Debug)]
pub(crate) struct Part {
    pub(crate) cc: Arc<CompiledConstraint>,
    /// `None`: all rows; else the kept row indices.
    pub(crate) keep: Option<Vec<usize>>,
}

struct Scratch {
    ws: Workspace,
    res: Vec<f64>,
    jac: Vec<f64>,
}

/// One instance of a hypothesis: a constraint set `c(x) = 0` over the IEKF state.
pub struct Instance {
    /// Readable name (`v2 = v1`).
    pub name: String,
    /// The hypothesis it instantiates.
    pub hypothesis: String,
    /// Quantifier assignment: (variable, feature id or constant name).
    pub assignment: Vec<(String, String)>,
    /// Merges (whole-feature equalities).
    pub merges: Vec<MergeRecord>,
    /// Derived features created.
    pub creates: Vec<CreatedFeature>,
    pub(crate) parts: Vec<Part>,
    pub(crate) offsets: Vec<usize>,
    len: usize,
    n_state: usize,
    scratch: Mutex<Scratch>,
}

impl std::fmt::Debug for Instance {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Instance")
            .field("name", &self.name)
            .field("hypothesis", &self.hypothesis)
            .field("len", &self.len)
            .field("offsets", &self.offsets)
            .finish()
    }
}

impl Instance {
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn new(
        name: String,
        hypothesis: String,
        assignment: Vec<(String, String)>,
        merges: Vec<MergeRecord>,
        creates: Vec<CreatedFeature>,
        parts: Vec<Part>,
        offsets: Vec<usize>,
        n_state: usize,
    ) -> Instance {
        let len = parts
            .iter()
            .map(|p| p.keep.as_ref().map_or(p.cc.n_residuals(), Vec::len))
            .sum();
        let ws_cap = parts.iter().map(|p| p.cc.tape_len()).max().unwrap_or(0);
        let max_rows = parts
            .iter()
            .filter(|p| p.keep.is_some())
            .map(|p| p.cc.n_residuals())
            .max()
            .unwrap_or(0);
        Instance {
            name,
            hypothesis,
            assignment,
            merges,
            creates,
            parts,
            offsets,
            len,
            n_state,
            scratch: Mutex::new(Scratch {
                ws: Workspace::with_capacity(ws_cap),
                res: vec![0.0; max_rows],
                jac: vec![0.0; max_rows * n_state],
            }),
        }
    }

    /// The state dimension it was built for.
    pub fn n_state(&self) -> usize {
        self.n_state
    }

    /// Canonical text of its constraints (`a && b`).
    pub fn constraint_text(&self) -> String {
        self.parts
            .iter()
            .map(|p| p.cc.pretty().to_string())
            .collect::<Vec<_>>()
            .join(" && ")
    }
}

impl Constraints for Instance {
    fn len(&self) -> usize {
        self.len
    }

    /// Evaluate the stacked constraints. `x.len()` must be the `n_state` of the
    /// [`Context`]; on a shape mismatch the residuals are set to NaN (never panics).
    fn eval(&self, x: &[f64], res: &mut [f64], jac: &mut [f64]) {
        let n = x.len();
        let bad = n != self.n_state || res.len() != self.len || jac.len() != self.len * n;
        let mut guard = match self.scratch.lock() {
            Ok(g) => g,
            Err(p) => p.into_inner(),
        };
        let Scratch {
            ws,
            res: rbuf,
            jac: jbuf,
        } = &mut *guard;
        let mut row = 0;
        let mut failed = bad;
        if !bad {
            for p in &self.parts {
                let m = p.cc.n_residuals();
                match &p.keep {
                    None => {
                        let r = &mut res[row..row + m];
                        let j = &mut jac[row * n..(row + m) * n];
                        if p.cc.eval(x, &self.offsets, ws, r, j).is_err() {
                            failed = true;
                            break;
                        }
                        row += m;
                    }
                    Some(keep) => {
                        let r = &mut rbuf[..m];
                        let j = &mut jbuf[..m * n];
                        if p.cc.eval(x, &self.offsets, ws, r, j).is_err() {
                            failed = true;
                            break;
                        }
                        for &k in keep {
                            res[row] = r[k];
                            jac[row * n..(row + 1) * n].copy_from_slice(&j[k * n..(k + 1) * n]);
                            row += 1;
                        }
                    }
                }
            }
        }
        if failed {
            res.iter_mut().for_each(|r| *r = f64::NAN);
            jac.iter_mut().for_each(|j| *j = f64::NAN);
        }
    }
}
