//! Comparing an estimated feature model with a simulator's ground truth, and the table
//! of the paper's Fig. 5.
//!
//! The engine names features in the order it creates them (`v1`, `f1`, …) and names the
//! features after reduction (a vertex merged into an existing one carries the existing
//! one's name), while the simulator names the true vertices and faces of its object and
//! environment. The two namings are matched **by contacts**: over the samples of each
//! true contact segment, the estimated segment that covers most of them is taken, and a
//! true contact `(v, f)` is paired with the estimated contact `(v̂, f̂)` when it is the
//! only estimated contact of that segment consistent with the pairs already made, and
//! no other unpaired true contact could take it; the contacts gained at a transition
//! are paired first. This is repeated until nothing changes. A true feature whose
//! estimated counterpart is already paired with another true feature (a wrong merge)
//! stays unmatched; the face of its gained contact is still paired where that is
//! unique (`v4 = v1` on a wall that holds the whole edge v1–v4: v4 unmatched, the
//! wall matched). Conversely, a gained vertex that the model keeps on a face of its
//! own (an unmerged copy of a true face already paired) is paired by itself, its face
//! left unmatched.

use crate::engine::report::{ModelReport, SegmentKind as EstKind, SegmentReport};
use crate::sim::{SegmentKind as TruthKind, Truth};
use std::collections::BTreeMap;

/// True feature id → estimated feature id, for vertices and for faces.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct FeatureMatch {
    /// True vertex id → estimated vertex id.
    pub vertices: BTreeMap<String, String>,
    /// True environment face id → estimated face id.
    pub faces: BTreeMap<String, String>,
}

fn bind(map: &mut BTreeMap<String, String>, truth: &str, est: &str) {
    if !map.contains_key(truth) && !map.values().any(|v| v == est) {
        map.insert(truth.to_string(), est.to_string());
    }
}

fn consistent(map: &BTreeMap<String, String>, truth: &str, est: &str) -> bool {
    match map.get(truth) {
        Some(e) => e == est,
        None => !map.values().any(|v| v == est),
    }
}

type Pairs<'a> = Vec<(&'a str, &'a str)>;

/// `a − b` as multisets.
fn minus<'a>(a: &Pairs<'a>, b: &Pairs<'a>) -> Pairs<'a> {
    let mut rest = b.clone();
    a.iter()
        .filter(|c| match rest.iter().position(|r| r == *c) {
            Some(i) => {
                rest.swap_remove(i);
                false
            }
            None => true,
        })
        .copied()
        .collect()
}

/// Pair the unmatched true contacts of `tc` with the estimated contacts of `ec` where
/// the pairing is unique both ways; returns whether anything was bound.
fn bind_unique(m: &mut FeatureMatch, tc: &Pairs<'_>, ec: &Pairs<'_>) -> bool {
    let open: Vec<(&str, &str)> = tc
        .iter()
        .filter(|(tv, tf)| !(m.vertices.contains_key(*tv) && m.faces.contains_key(*tf)))
        .copied()
        .collect();
    let cands: Vec<Vec<(&str, &str)>> = open
        .iter()
        .map(|(tv, tf)| {
            let mut c: Vec<(&str, &str)> = ec
                .iter()
                .filter(|(ev, ef)| consistent(&m.vertices, tv, ev) && consistent(&m.faces, tf, ef))
                .copied()
                .collect();
            c.sort_unstable();
            c.dedup();
            c
        })
        .collect();
    let mut bound = false;
    for (i, (tv, tf)) in open.iter().enumerate() {
        if let [e] = cands[i].as_slice() {
            let claimed = cands.iter().filter(|c| c.contains(e)).count();
            if claimed == 1 {
                bind(&mut m.vertices, tv, e.0);
                bind(&mut m.faces, tf, e.1);
                bound = true;
            }
        }
    }
    bound
}

/// Which feature of a contact a one-sided pass pairs.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Side {
    /// Faces only: pair the unmatched true face of a contact with the estimated face
    /// where the contact's vertex cannot be paired (the model names, for it, a vertex
    /// already paired with another true vertex: a merge such as `v4 = v1`, where the
    /// whole edge v1–v4 lies in the wall).
    Face,
    /// Vertices only: pair the unmatched true vertex of a contact, whose true face is
    /// paired, with the estimated vertex where the contact's face cannot be paired
    /// (the model keeps the vertex on a face of its own that no reduction merged into
    /// the true face's estimate: `F2-H3`, v3 on an unreduced copy of the floor). Left
    /// unpaired, such a contact is free for a later true contact of the whole-set pass,
    /// which would pair the wall's gain with the old floor copy.
    Vertex,
}

impl Side {
    /// (this side's id, the other side's id) of a contact `(vertex, face)`.
    fn of<'a>(self, &(v, f): &(&'a str, &'a str)) -> (&'a str, &'a str) {
        match self {
            Side::Face => (f, v),
            Side::Vertex => (v, f),
        }
    }
}

/// One side of the contacts of `tc` paired with that side of `ec` ([`Side`]), where the
/// other side cannot be paired, the estimated feature is the only one consistent with
/// the pairs already made, and no other unpaired true feature could take it.
fn bind_side_unique(m: &mut FeatureMatch, tc: &Pairs<'_>, ec: &Pairs<'_>, side: Side) -> bool {
    let FeatureMatch { vertices, faces } = m;
    let (own, other) = match side {
        Side::Face => (faces, &*vertices),
        Side::Vertex => (vertices, &*faces),
    };
    let open: Vec<(&str, &str)> = tc
        .iter()
        .map(|c| side.of(c))
        .filter(|(to, tx)| {
            !own.contains_key(*to) && other.contains_key(*tx) == (side == Side::Vertex)
        })
        .collect();
    let cands: Vec<Vec<&str>> = open
        .iter()
        .map(|(to, tx)| {
            let mut c: Vec<&str> = ec
                .iter()
                .map(|c| side.of(c))
                .filter(|(eo, ex)| consistent(own, to, eo) && !consistent(other, tx, ex))
                .map(|(eo, _)| eo)
                .collect();
            c.sort_unstable();
            c.dedup();
            c
        })
        .collect();
    let mut bound = false;
    for (i, (to, _)) in open.iter().enumerate() {
        if let [e] = cands[i].as_slice() {
            let claimed = open
                .iter()
                .zip(&cands)
                .filter(|((o, _), c)| o != to && c.contains(e))
                .count();
            if claimed == 0 && consistent(own, to, e) {
                bind(own, to, e);
                bound = true;
            }
        }
    }
    bound
}

/// Match the estimated features of `model` to the true features of `truth` by their
/// contacts (see the module docs). The contacts gained at each true transition are
/// paired first with those gained in the model, then whole contact sets; a pairing is
/// made only where it is unique both ways.
pub fn match_features(model: &ModelReport, truth: &Truth) -> FeatureMatch {
    // (true contacts, estimated contacts) per true contact segment.
    let mut pairs: Vec<(Pairs<'_>, Pairs<'_>)> = Vec::new();
    for ts in truth
        .segments
        .iter()
        .filter(|s| s.kind == TruthKind::Contact)
    {
        let best = model
            .segments
            .iter()
            .filter(|s| s.kind == EstKind::Contact)
            .map(|s| {
                let lo = s.start.max(ts.start);
                let hi = s.end.min(ts.end);
                (if hi >= lo { hi - lo + 1 } else { 0 }, s)
            })
            .filter(|(n, _)| *n > 0)
            .max_by_key(|(n, s)| (*n, std::cmp::Reverse(s.start)));
        if let Some((_, es)) = best {
            pairs.push((
                ts.contacts
                    .iter()
                    .map(|c| (c.vertex.as_str(), c.face.as_str()))
                    .collect(),
                es.contacts
                    .iter()
                    .map(|c| (c.vertex.as_str(), c.face.as_str()))
                    .collect(),
            ));
        }
    }
    // The contacts each segment gains over the previous one.
    let empty: (Pairs<'_>, Pairs<'_>) = (Vec::new(), Vec::new());
    let gained: Vec<(Pairs<'_>, Pairs<'_>)> = pairs
        .iter()
        .enumerate()
        .map(|(k, (t, e))| {
            let prev = if k == 0 { &empty } else { &pairs[k - 1] };
            (minus(t, &prev.0), minus(e, &prev.1))
        })
        .collect();
    let mut m = FeatureMatch::default();
    loop {
        let mut changed = false;
        for (t, e) in &gained {
            changed |= bind_unique(&mut m, t, e);
        }
        if !changed {
            for (t, e) in &gained {
                changed |= bind_side_unique(&mut m, t, e, Side::Vertex);
            }
        }
        if !changed {
            for (t, e) in &pairs {
                changed |= bind_unique(&mut m, t, e);
            }
        }
        if !changed {
            for (t, e) in &gained {
                changed |= bind_side_unique(&mut m, t, e, Side::Face);
            }
        }
        if !changed {
            break;
        }
    }
    m
}

/// The paper's Fig. 5 table: parameter, real value, estimate, 2σ (lengths in mm, as
/// the paper prints them). One entry is not the printed digit: the paper prints
/// `c1 = 1`, the rounding of the unit normal's third component; with its `a1 = 0.0024`
/// and `b1 = 0.0040` that component is `√(1 − a1² − b1²) = 0.999 989 12`, an error
/// of 1.1e-5 (compared against the printed 1, no estimate could beat the paper's c1).
pub const PAPER_FIG5: [(&str, f64, f64, f64); 12] = [
    ("a1", 0.0, 0.0024, 0.0017),
    ("b1", 0.0, 0.0040, 0.00008),
    ("c1", 1.0, 0.999_989_12, 0.00006),
    ("d1", 680.0, 684.2, 6.5211),
    ("px1", 125.0, 130.136, 1.3551),
    ("py1", 125.0, 126.4425, 1.1649),
    ("pz1", 315.0, 317.9342, 6.3659),
    ("a2", -1.0, -0.9991, 0.00007),
    ("b2", 0.0, 0.0372, 0.0035),
    ("c2", 0.0, 0.0394, 0.0224),
    ("d2", -1000.0, -1041.2, 19.0577),
    ("px2", -125.0, -123.1753, 1.2260),
];

/// One row of the Fig. 5 comparison.
#[derive(Clone, Debug, PartialEq)]
pub struct Fig5Row {
    /// Parameter name as in the paper (`a1`, `d1`, `px1`, `px2` …).
    pub parameter: &'static str,
    /// Whether the value is a length printed in mm.
    pub mm: bool,
    /// Which true feature it is a parameter of (`f1`, `v1`, …: the simulator's id).
    pub feature: String,
    /// Which estimated feature it was matched to, if any.
    pub estimated_feature: Option<String>,
    /// True value (mm for lengths).
    pub truth: f64,
    /// Our estimate (mm for lengths), if the feature was matched.
    pub estimate: Option<f64>,
    /// Our 2σ (mm for lengths), if the feature was matched.
    pub two_sigma: Option<f64>,
    /// The paper's real value.
    pub paper_truth: f64,
    /// The paper's estimate.
    pub paper_estimate: f64,
    /// The paper's 2σ.
    pub paper_two_sigma: f64,
}

impl Fig5Row {
    /// `|estimate − truth|`, if estimated.
    pub fn error(&self) -> Option<f64> {
        self.estimate.map(|e| (e - self.truth).abs())
    }

    /// The paper's `|estimate − real value|`.
    pub fn paper_error(&self) -> f64 {
        (self.paper_estimate - self.paper_truth).abs()
    }
}

/// A contact's (vertex id, face id).
pub type ContactIds = (String, String);

/// The features the rows of Fig. 5 refer to, found from the true contacts:
/// `f1` the face of the first contact, `v1` its vertex, `f2` the second distinct face
/// to be touched, and the vertex of `px2` the first vertex to touch `f2` (the paper's
/// fourth v-f contact, Fig. 6 E4). `None` if the truth has no such contact.
pub fn fig5_features(truth: &Truth) -> (Option<ContactIds>, Option<ContactIds>) {
    let mut first: Option<ContactIds> = None;
    let mut second: Option<ContactIds> = None;
    for s in truth
        .segments
        .iter()
        .filter(|s| s.kind == TruthKind::Contact)
    {
        for c in &s.contacts {
            match &first {
                None => first = Some((c.vertex.clone(), c.face.clone())),
                Some((_, f1)) if second.is_none() && &c.face != f1 => {
                    second = Some((c.vertex.clone(), c.face.clone()))
                }
                _ => {}
            }
        }
    }
    (first, second)
}

/// The Fig. 5 comparison: for each parameter of the paper's table, the true value from
/// `truth`, our final estimate from `model` (matched by contacts, [`match_features`])
/// and its 2σ, beside the paper's numbers.
pub fn fig5_rows(model: &ModelReport, truth: &Truth) -> Vec<Fig5Row> {
    let m = match_features(model, truth);
    let (first, second) = fig5_features(truth);
    let mut rows = Vec::with_capacity(PAPER_FIG5.len());
    for (i, &(name, pt, pe, p2)) in PAPER_FIG5.iter().enumerate() {
        // Which feature and which component.
        let (pair, is_face, comp) = match i {
            0..=3 => (&first, true, i),
            4..=6 => (&first, false, i - 4),
            7..=10 => (&second, true, i - 7),
            _ => (&second, false, 0),
        };
        let mm = !is_face || comp == 3;
        let scale = if mm { 1000.0 } else { 1.0 };
        let Some((tv, tf)) = pair else {
            continue;
        };
        let (feature, truth_value, est) = if is_face {
            let t = truth.face(tf);
            let tval = t.map(|f| if comp == 3 { f.offset } else { f.normal[comp] });
            let est = m.faces.get(tf).and_then(|id| {
                model
                    .environment_faces
                    .iter()
                    .find(|f| &f.id == id)
                    .map(|f| {
                        let v = if comp == 3 { f.offset } else { f.normal[comp] };
                        let var = f
                            .covariance
                            .get(comp)
                            .and_then(|r| r.get(comp))
                            .copied()
                            .unwrap_or(f64::NAN);
                        (id.clone(), v, 2.0 * var.max(0.0).sqrt())
                    })
            });
            (tf.clone(), tval, est)
        } else {
            let t = truth.vertex(tv);
            let tval = t.map(|v| v.position[comp]);
            let est = m.vertices.get(tv).and_then(|id| {
                model.object_vertices.iter().find(|v| &v.id == id).map(|v| {
                    let var = v
                        .covariance
                        .get(comp)
                        .and_then(|r| r.get(comp))
                        .copied()
                        .unwrap_or(f64::NAN);
                    (id.clone(), v.position[comp], 2.0 * var.max(0.0).sqrt())
                })
            });
            (tv.clone(), tval, est)
        };
        let Some(truth_value) = truth_value else {
            continue;
        };
        rows.push(Fig5Row {
            parameter: name,
            mm,
            feature,
            estimated_feature: est.as_ref().map(|e| e.0.clone()),
            truth: truth_value * scale,
            estimate: est.as_ref().map(|e| e.1 * scale),
            two_sigma: est.as_ref().map(|e| e.2 * scale),
            paper_truth: pt,
            paper_estimate: pe,
            paper_two_sigma: p2,
        });
    }
    rows
}

/// The model's CF changes against the true transitions.
///
/// A model transition is the start of a run of segments with the same formation
/// and contacts (transient segments in between do not break a run). A true
/// transition at `t` is *recognised* by the first model transition that starts in
/// `[t − before, next true transition − before)` with as many contacts as the truth
/// (`before` allows for the SNIS window the engine rolls back). Every other model
/// transition is *spurious*: a CF change that did not happen.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TransitionsSeen {
    /// Per true transition: its first sample and the recognising model transition.
    pub transitions: Vec<(usize, Option<usize>)>,
    /// Starts of the model transitions that match no true one.
    pub spurious: Vec<usize>,
}

/// [`TransitionsSeen`] of a model.
pub fn transitions_seen(model: &ModelReport, truth: &Truth, before: usize) -> TransitionsSeen {
    // Runs of the same CF, transients skipped.
    let mut runs: Vec<(usize, &SegmentReport)> = Vec::new();
    for s in model
        .segments
        .iter()
        .filter(|s| s.kind != EstKind::Transient)
    {
        let same = runs.last().is_some_and(|(_, r)| {
            r.formation == s.formation && r.contacts == s.contacts && r.kind == s.kind
        });
        if !same {
            runs.push((s.start, s));
        }
    }
    let trans = truth.transitions();
    let mut used = vec![false; runs.len()];
    let transitions = trans
        .iter()
        .enumerate()
        .map(|(i, &t)| {
            let next = trans.get(i + 1).copied().unwrap_or(usize::MAX);
            let n_true = truth.segment_at(t).map(|s| s.contacts.len()).unwrap_or(0);
            let lo = t.saturating_sub(before);
            let hi = next.saturating_sub(before);
            let hit = runs.iter().enumerate().skip(1).find(|(j, (start, r))| {
                !used[*j]
                    && *start >= lo
                    && *start < hi
                    && r.contacts.len() == n_true
                    && (r.kind == EstKind::Contact) == (n_true > 0)
            });
            (
                t,
                hit.map(|(j, (start, _))| {
                    used[j] = true;
                    *start
                }),
            )
        })
        .collect::<Vec<_>>();
    let spurious = runs
        .iter()
        .enumerate()
        .skip(1)
        .filter(|(j, _)| !used[*j])
        .map(|(_, (start, _))| *start)
        .collect();
    TransitionsSeen {
        transitions,
        spurious,
    }
}

/// Per matched true feature ([`match_features`]), the [`mahalanobis2`] of its
/// estimate's error under the reported covariance: a face's over `(a, b, c, d)`
/// (χ²(3) with a right covariance, the unit normal removing one direction), a
/// vertex's over its position (χ²(3)). Faces first, then vertices, each by true id.
pub fn matched_mahalanobis2(model: &ModelReport, truth: &Truth) -> Vec<(String, f64)> {
    let m = match_features(model, truth);
    let faces = m.faces.iter().filter_map(|(tf, ef)| {
        let t = truth.face(tf)?;
        let f = model.environment_faces.iter().find(|f| &f.id == ef)?;
        let mut e: Vec<f64> = (0..3).map(|i| f.normal[i] - t.normal[i]).collect();
        e.push(f.offset - t.offset);
        Some((tf.clone(), mahalanobis2(&e, &f.covariance)))
    });
    let vertices = m.vertices.iter().filter_map(|(tv, ev)| {
        let t = truth.vertex(tv)?;
        let v = model.object_vertices.iter().find(|v| &v.id == ev)?;
        let e: Vec<f64> = (0..3).map(|i| v.position[i] - t.position[i]).collect();
        Some((tv.clone(), mahalanobis2(&e, &v.covariance)))
    });
    faces.chain(vertices).collect()
}

/// `eᵀ C⁺ e`: the squared Mahalanobis length of an error `e` under a reported
/// covariance `C` (row-major rows), with the pseudo-inverse over the eigenvalues
/// above 1e-12 of the largest (a face's 4 × 4 covariance over `a, b, c, d` has rank 3:
/// the unit normal). With a right covariance of rank `r` it is χ²(r)-distributed.
/// `+∞` when `C` is not `e.len()` square.
pub fn mahalanobis2(e: &[f64], cov: &[Vec<f64>]) -> f64 {
    use nalgebra::{DMatrix, DVector, SymmetricEigen};
    let n = e.len();
    if cov.len() != n || cov.iter().any(|r| r.len() != n) {
        return f64::INFINITY;
    }
    let c = DMatrix::from_fn(n, n, |i, j| 0.5 * (cov[i][j] + cov[j][i]));
    let eig = SymmetricEigen::new(c);
    let top = eig.eigenvalues.amax();
    let ev = DVector::from_column_slice(e);
    (0..n)
        .filter(|&k| eig.eigenvalues[k] > 1e-12 * top && eig.eigenvalues[k] > 0.0)
        .map(|k| eig.eigenvectors.column(k).dot(&ev).powi(2) / eig.eigenvalues[k])
        .sum()
}

#[cfg(test)]
mod tests {
    use super::mahalanobis2;

    /// Closed form: a diagonal covariance gives `Σ eᵢ²/σᵢ²`; a rank-deficient one
    /// ignores the error along its null direction; a wrong shape is infinite.
    #[test]
    fn mahalanobis_of_known_covariances() {
        let d = vec![
            vec![4.0, 0.0, 0.0],
            vec![0.0, 1.0, 0.0],
            vec![0.0, 0.0, 0.25],
        ];
        let v = mahalanobis2(&[2.0, 1.0, 1.0], &d);
        assert!((v - (1.0 + 1.0 + 4.0)).abs() < 1e-12, "{v}");
        // Rotated by 45° about z: the same value for the rotated error.
        let (c, s) = (0.5f64.sqrt(), 0.5f64.sqrt());
        let r = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]];
        let rot = |m: &Vec<Vec<f64>>| -> Vec<Vec<f64>> {
            (0..3)
                .map(|i| {
                    (0..3)
                        .map(|j| {
                            (0..3)
                                .map(|k| (0..3).map(|l| r[i][k] * m[k][l] * r[j][l]).sum::<f64>())
                                .sum()
                        })
                        .collect()
                })
                .collect()
        };
        let e = [2.0, 1.0, 1.0];
        let re: Vec<f64> = (0..3)
            .map(|i| (0..3).map(|k| r[i][k] * e[k]).sum())
            .collect();
        assert!((mahalanobis2(&re, &rot(&d)) - 6.0).abs() < 1e-9);
        let singular = vec![vec![1.0, 0.0], vec![0.0, 0.0]];
        assert!((mahalanobis2(&[3.0, 100.0], &singular) - 9.0).abs() < 1e-12);
        assert!(mahalanobis2(&[1.0], &singular).is_infinite());
    }
}
