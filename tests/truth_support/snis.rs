//! SNIS (eq. 23) with the TRUE contact model of every segment of a simulated
//! demonstration, as `examples/snis_truth.rs` describes; shared by that example and
//! `tests/snis_true_model.rs`.

use nalgebra::DVector;
use polyfeat::filter::consistency::Snis;
use polyfeat::filter::iekf::{project, CfLift, Information, Normalisation, ProjectionConfig};
use polyfeat::filter::nmskf::{
    default_prior_cov, relinearise_due_dense, Nmskf, NmskfConfig, SignUpdate,
};
use polyfeat::filter::{Constraints, Equalities, NoiseModel, PriorConfig};
use polyfeat::model::init::vertex_face_from_wrench;
use polyfeat::model::EcKind;
use polyfeat::sim::{scenario, simulate, SegmentKind, TruthContact};

pub const M: usize = 6;
const ALPHA: f64 = 0.005;
const TIE: f64 = 1e-4;

/// How the filter runs.
#[derive(Clone, Copy, Debug, Default)]
pub struct Opts {
    /// `SignUpdate::MomentMatching` instead of the default equality.
    pub moment_matching: bool,
    /// Re-linearise after each of the first `dense` updates too.
    pub dense: usize,
    /// Print one line per segment.
    pub verbose: bool,
    /// `FrictionAtRest::Disk` with `friction_load_cap` instead of the defaults.
    pub disk: bool,
}

/// `n_a · n_b = 0` between blocks `a` and `b`: a newly touched face perpendicular to
/// the first face (the library's `wall` assumption, part of the paper's H1 for CF4 and
/// CF5). Without it the tilt of the wall about its edge on the floor is observed by
/// neither the poses (the object slides flat on the floor) nor the wrench (the floor
/// takes the vertical load): the true primitive model leaves it to the prior.
struct Perp(Vec<(usize, usize)>);

impl Constraints for Perp {
    fn len(&self) -> usize {
        self.0.len()
    }
    fn eval(&self, x: &[f64], res: &mut [f64], jac: &mut [f64]) {
        jac.iter_mut().for_each(|v| *v = 0.0);
        let n = x.len();
        for (r, &(a, b)) in self.0.iter().enumerate() {
            let (oa, ob) = (7 * a + 3, 7 * b + 3);
            res[r] = (0..3).map(|q| x[oa + q] * x[ob + q]).sum();
            for q in 0..3 {
                jac[r * n + oa + q] = x[ob + q];
                jac[r * n + ob + q] = x[oa + q];
            }
        }
    }
}

/// Re-linearise the noise Jacobians at the IEKF projection onto the true model: the
/// primitive v-f ECs with the tied faces equal and a new face perpendicular to the first
/// (eqs. 19–22).
fn relinearise(f: &mut Nmskf, ties: &[(usize, usize)], perp: &[(usize, usize)]) {
    if f.n_contacts() == 0 {
        return;
    }
    let post = f.posterior();
    let Ok(info) = Information::from_posterior(&post) else {
        return;
    };
    let lift = CfLift::new(&post.kinds);
    let norm = Normalisation::new(&post.kinds);
    let eq = Equalities(
        ties.iter()
            .flat_map(|&(i, j)| (3..7).map(move |r| (7 * j + r, 7 * i + r)))
            .collect(),
    );
    let start = post.lin.clone();
    let pp = Perp(perp.to_vec());
    let mut cons: Vec<&dyn Constraints> = Vec::new();
    if !ties.is_empty() {
        cons.push(&eq);
    }
    if !perp.is_empty() {
        cons.push(&pp);
    }
    if let Ok(p) = project(
        &info,
        &lift,
        &norm,
        &cons,
        &start,
        &ProjectionConfig::default(),
    ) {
        for i in 0..post.kinds.len() {
            f.set_linearisation(i, &p.x.as_slice()[7 * i..7 * i + 7]);
        }
    }
}

/// Per scenario: (fires inside segments, samples tested, missed transitions,
/// worst detection delay, worst SNIS / boundary inside a segment).
#[derive(Debug, Default)]
pub struct Tally {
    pub fires: usize,
    pub tested: usize,
    pub missed: usize,
    pub missed_from_start: usize,
    pub transitions: usize,
    pub worst_delay: usize,
    pub worst_ratio: f64,
    pub where_worst: String,
    /// Per formation: Σ‖force residual‖², Σ‖true friction‖², samples (eq. 30, Fig. 7).
    pub rms: std::collections::BTreeMap<String, (f64, f64, usize)>,
    /// Per (formation, vertex) at the segment ends.
    pub vertices: std::collections::BTreeMap<(String, String), Vec<VertexEnd>>,
    /// `(seed, sample)` of each transition missed within `M` samples after its transient.
    pub missed_at: Vec<(u64, usize)>,
}

/// A vertex at a segment end: |error|, largest σ, NEES.
pub type VertexEnd = (f64, f64, f64);

impl Tally {
    /// One line: the fires inside segments and the transitions missed.
    pub fn summary(&self, name: &str) -> String {
        format!(
            "{name}: {} fires in {} samples inside segments (worst SNIS/boundary {:.2} at {}); \
             {} of {} transitions missed within {M} samples after the transient (worst delay \
             {}), {} within {M} samples of its start",
            self.fires,
            self.tested,
            self.worst_ratio,
            self.where_worst,
            self.missed,
            self.transitions,
            self.worst_delay,
            self.missed_from_start
        )
    }
}

pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

pub fn run(name: &str, seed: u64, t: &mut Tally, opts: &Opts) {
    let s = scenario(name).expect("scenario");
    let sim = simulate(&s, seed).expect("simulate");
    let prior = PriorConfig::default();
    let pc = default_prior_cov(EcKind::VertexFace, &prior);
    let mut cfg = NmskfConfig::new(NoiseModel::paper_sensor().inflated(5.0, 50.0));
    cfg.friction = 0.2;
    cfg.sliding_pose_noise = Some(NoiseModel::paper_sensor().pose);
    if opts.moment_matching {
        cfg.sign_update = SignUpdate::MomentMatching;
    }
    if opts.disk {
        cfg.friction_at_rest = polyfeat::filter::nmskf::FrictionAtRest::Disk;
        cfg.friction_load_cap = true;
    }
    let mut f = Nmskf::new(cfg).expect("filter");
    let mut held: Vec<TruthContact> = Vec::new();
    let mut ties: Vec<(usize, usize)> = Vec::new();
    let mut snis = Snis::new(M, ALPHA);
    let segs = &sim.truth.segments;
    let mut i = 0;
    let mut since = 0usize;
    for (si, seg) in segs.iter().enumerate() {
        if seg.contacts != held {
            // A transition at seg.start: the old model must fire within M samples of
            // the end of its transient (III-D: no test while the transient lasts, the
            // estimates are frozen), and, more strictly, of its start.
            if si > 0 {
                t.transitions += 1;
                let after = segs[si..]
                    .iter()
                    .find(|g| g.kind != SegmentKind::Transient)
                    .map(|g| g.start)
                    .unwrap_or(seg.start);
                let detect = |from: usize| {
                    let mut g = f.clone();
                    let mut sn = snis.clone();
                    for (d, smp) in sim.samples[from..].iter().take(M).enumerate() {
                        let u = g.update(smp).expect("update");
                        if sn.push(u.nis, u.n_h).fired {
                            return Some(d);
                        }
                    }
                    None
                };
                match detect(after) {
                    Some(d) => t.worst_delay = t.worst_delay.max(d),
                    None => {
                        t.missed += 1;
                        t.missed_at.push((seed, after));
                    }
                }
                if detect(seg.start).is_none() {
                    t.missed_from_start += 1;
                }
            }
            // Change the model: losses first, then gains.
            let mut k = 0;
            while k < held.len() {
                if seg.contacts.contains(&held[k]) {
                    k += 1;
                } else {
                    held.remove(k);
                    f.remove_contact(k);
                    ties.retain(|&(a, b)| a != k && b != k);
                    for t in ties.iter_mut() {
                        t.0 -= usize::from(t.0 > k);
                        t.1 -= usize::from(t.1 > k);
                    }
                }
            }
            // Gains wait for the first sample after the transient (frozen estimates).
            let first = segs[si..]
                .iter()
                .find(|g| g.kind != SegmentKind::Transient)
                .map(|g| g.start)
                .unwrap_or(seg.start);
            for c in &seg.contacts {
                if held.contains(c) {
                    continue;
                }
                let smp = &sim.samples[first];
                let r = f.residual_wrench(smp);
                let mut x0 = vertex_face_from_wrench(&r, &smp.pose, 0.5)
                    .map(|v| v.to_vec())
                    .unwrap_or_else(|| vec![0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
                x0[0] = 0.0;
                x0[1] = 0.0;
                x0[2] = 0.0;
                if let Some(j) = held.iter().position(|h| h.face == c.face) {
                    let lin = &f.blocks()[j].lin;
                    x0[3..7].copy_from_slice(&lin[3..7]);
                } else {
                    // p = 0: the face through the gripper origin's position.
                    let n = nalgebra::Vector3::new(x0[3], x0[4], x0[5]);
                    x0[6] = n.dot(&smp.pose.t);
                }
                f.add_contact(EcKind::VertexFace, &DVector::from_vec(x0), &pc)
                    .expect("add");
                // The true model: a vertex on a face already in contact shares it.
                if let Some(j) = held.iter().position(|h| h.face == c.face) {
                    f.tie_faces(j, held.len(), TIE, TIE).expect("tie");
                    ties.push((j, held.len()));
                }
                held.push(c.clone());
            }
            snis.reset();
            since = 0;
        }
        if seg.kind == SegmentKind::Transient {
            i = seg.end + 1;
            continue;
        }
        let f0 = t.fires;
        let mut segmax: f64 = 0.0;
        let mut fired_at: Vec<usize> = Vec::new();
        for idx in seg.start..=seg.end {
            let u = f.update(&sim.samples[idx]).expect("update");
            let v = snis.push(u.nis, u.n_h);
            let fr: nalgebra::Vector3<f64> = sim.truth.friction_forces[idx]
                .iter()
                .map(|f| nalgebra::Vector3::new(f[0], f[1], f[2]))
                .sum();
            let e = t.rms.entry(seg.formation.clone()).or_default();
            e.0 += u.residual[0] * u.residual[0];
            e.1 += fr.norm_squared();
            e.2 += 1;
            t.tested += 1;
            if v.fired {
                t.fires += 1;
                fired_at.push(idx);
            }
            let ratio = v.snis / v.boundary;
            if snis.len() == M && ratio > t.worst_ratio && since >= M {
                t.worst_ratio = ratio;
                t.where_worst = format!("seed {seed} {} sample {idx}", seg.formation);
            }
            if snis.len() == M {
                segmax = segmax.max(ratio);
            }
            since += 1;
            if relinearise_due_dense(since, opts.dense) {
                // A face first touched after the first one is a wall on it.
                let first = held.first().map(|h| &h.face);
                let perp: Vec<(usize, usize)> = (0..held.len())
                    .filter(|&b| {
                        Some(&held[b].face) != first
                            && !held[..b].iter().any(|g| g.face == held[b].face)
                    })
                    .map(|b| (0, b))
                    .collect();
                relinearise(&mut f, &ties, &perp);
            }
        }
        if seg.kind == SegmentKind::Contact {
            for (b, h) in held.iter().enumerate() {
                let Some(tv) = sim.truth.vertex(&h.vertex) else {
                    continue;
                };
                let Some((v, c)) = f.vertex_estimate(b) else {
                    continue;
                };
                let e = v - nalgebra::Vector3::from(tv.position);
                let nees = c.try_inverse().map_or(f64::INFINITY, |ci| e.dot(&(ci * e)));
                let sd = (0..3).map(|a| c[(a, a)].sqrt()).fold(0.0, f64::max);
                t.vertices
                    .entry((seg.formation.clone(), h.vertex.clone()))
                    .or_default()
                    .push((e.norm(), sd, nees));
            }
        }
        if opts.verbose {
            let at: Vec<String> = fired_at.iter().take(8).map(|k| k.to_string()).collect();
            println!(
                "{name} seed {seed} {} [{}..{}]: {} fires, max ratio {:.2}{}",
                seg.formation,
                seg.start,
                seg.end,
                t.fires - f0,
                segmax,
                if at.is_empty() {
                    String::new()
                } else {
                    format!(" (at {})", at.join(", "))
                }
            );
        }
        i = seg.end + 1;
    }
    assert_eq!(i, sim.samples.len());
}
