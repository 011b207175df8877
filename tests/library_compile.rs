//! Compiled shipped libraries: the paper's parameter counts, every Jacobian against
//! central finite differences, the instantiation API, and a library written at
//! runtime.

use polyfeat::compile::{
    load_library, CompiledHypothesis, CompiledLibrary, Context, ExistingFeature, RoleBinding,
};
use polyfeat::filter::Constraints;
use polyfeat::library::{LoadOptions, TransitionKind};
use std::path::Path;

fn shipped(name: &str) -> CompiledLibrary {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("library")
        .join(name);
    load_library(&p, &LoadOptions::default()).unwrap_or_else(|e| panic!("{name}: {e:?}"))
}

fn counts(cl: &CompiledLibrary, t: &str, h: &str) -> Vec<usize> {
    let h = cl.find(t, h).unwrap_or_else(|| panic!("{t}/{h}"));
    assert!(!h.analysis.is_empty(), "{t}/{} not analysed", h.name);
    assert!(
        h.analysis.iter().all(|a| a.feasible),
        "{t}/{} infeasible",
        h.name
    );
    h.analysis.iter().map(|a| a.params).collect()
}

#[test]
fn polyhedral_reproduces_the_paper_parameter_counts() {
    let cl = shipped("polyhedral.ron");
    let lib = &cl.library;
    let n = |t: &str| lib.templates[lib.template(t).unwrap()].n_params;
    // Primitive models (II-E): 7 per v-f EC.
    assert_eq!(
        (
            n("vertex_face"),
            n("edge_face"),
            n("face_face"),
            n("face_face_vertex")
        ),
        (7, 14, 21, 28)
    );
    // II-F: e-f 14 -> 9 (f2 = f1 and v2 in the object face through v1), -> 8 with a
    // known edge direction; V-B: f-f 21 -> 10, f-f + v-f 28 -> 15.
    assert!(counts(&cl, "edge_face", "F1-H2").iter().all(|&c| c == 9));
    assert!(counts(&cl, "edge_face", "F1-H1").iter().all(|&c| c == 8));
    assert!(counts(&cl, "face_face", "F2-H1").iter().all(|&c| c == 10));
    assert!(counts(&cl, "face_face_vertex", "F3-H1")
        .iter()
        .all(|&c| c == 15));
    // One instance per gripper axis for the box hypotheses.
    assert_eq!(counts(&cl, "edge_face", "F1-H1").len(), 3);
    // Faces coincide only: 14 - 4.
    assert_eq!(counts(&cl, "edge_face", "F1-H3"), vec![10]);
}

#[test]
fn polyhedral_encodes_table_one() {
    let cl = shipped("polyhedral.ron");
    for (t, hs) in [
        ("edge_face", &["F1-H1", "F1-H2", "F1-H3", "F1-H4"][..]),
        ("face_face", &["F2-H1", "F2-H2", "F2-H3"][..]),
        ("face_face_vertex", &["F3-H1", "F3-H2", "F3-H3"][..]),
        ("face_face_edge", &["F4-H1", "F4-H2", "F4-H3"][..]),
    ] {
        for h in hs {
            assert!(cl.find(t, h).is_some(), "{t}/{h}");
        }
    }
    // TR1..TR4: "new vertex contact" and "v_new = v_j for each existing vertex".
    let lib = &cl.library;
    for (k, (from, to, n_existing)) in [
        ("vertex_face", "edge_face", 1),
        ("edge_face", "face_face", 2),
        ("face_face", "face_face_vertex", 3),
        ("face_face_vertex", "face_face_edge", 4),
    ]
    .into_iter()
    .enumerate()
    {
        let tr = cl
            .transitions
            .iter()
            .find(|t| {
                t.transition.kind == TransitionKind::Gain
                    && lib.templates[t.transition.from].name == from
                    && lib.templates[t.transition.to].name == to
            })
            .unwrap();
        let names: Vec<&str> = tr.propose.iter().map(|h| h.name.as_str()).collect();
        assert_eq!(
            names,
            vec![format!("TR{}-H1", k + 1), format!("TR{}-H2", k + 1)]
        );
        assert_eq!(tr.propose[1].analysis.len(), n_existing, "{from}->{to}");
    }
    // Contact losses out of every contact template and a false alarm on every one.
    for (t, tpl) in lib.templates.iter().enumerate() {
        let out = cl.transitions_from(t);
        let kinds: Vec<TransitionKind> = out.iter().map(|&i| lib.transitions[i].kind).collect();
        assert!(kinds.contains(&TransitionKind::FalseAlarm), "{}", tpl.name);
        if !tpl.contacts.is_empty() {
            let losses = kinds.iter().filter(|k| **k == TransitionKind::Loss).count();
            assert_eq!(
                losses,
                tpl.contacts.len(),
                "{}: one loss per contact",
                tpl.name
            );
        }
    }
    // Named assumptions on the box hypotheses.
    assert_eq!(
        cl.find("edge_face", "F1-H1").unwrap().assumptions,
        vec!["box"]
    );
    assert!(cl
        .find("face_face_vertex", "F3-H1")
        .unwrap()
        .assumptions
        .contains(&"wall".to_string()));
}

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}

/// Central differences of every instance of `h` in its typical context; returns the
/// number of instances checked.
fn fd_check(cl: &CompiledLibrary, h: &CompiledHypothesis, rng: &mut Rng) -> usize {
    let (ctx, _) = cl.typical_context(h);
    let insts = h.instantiate(&ctx);
    let n = ctx.n_state;
    for inst in &insts {
        let m = inst.len();
        for _ in 0..2 {
            let x: Vec<f64> = (0..n).map(|_| rng.next()).collect();
            let mut res = vec![0.0; m];
            let mut jac = vec![0.0; m * n];
            inst.eval(&x, &mut res, &mut jac);
            let step = 1e-6;
            for j in 0..n {
                let (mut xp, mut xm) = (x.clone(), x.clone());
                xp[j] += step;
                xm[j] -= step;
                let (mut rp, mut rm) = (vec![0.0; m], vec![0.0; m]);
                let mut scratch = vec![0.0; m * n];
                inst.eval(&xp, &mut rp, &mut scratch);
                inst.eval(&xm, &mut rm, &mut scratch);
                for i in 0..m {
                    let fd = (rp[i] - rm[i]) / (2.0 * step);
                    let an = jac[i * n + j];
                    assert!(
                        (fd - an).abs() <= 1e-6 * (1.0 + an.abs()),
                        "{} row {i} col {j}: analytic {an} vs fd {fd}",
                        inst.name
                    );
                }
            }
        }
    }
    insts.len()
}

#[test]
fn every_jacobian_matches_central_differences() {
    let mut rng = Rng(0x1234_5678_9abc_def1);
    let mut checked = 0;
    let mut expected = 0;
    for name in ["polyhedral.ron", "peg_in_hole.ron"] {
        let cl = shipped(name);
        for hs in &cl.hypotheses {
            for h in hs {
                checked += fd_check(&cl, h, &mut rng);
                expected += h.analysis.len();
            }
        }
        for tr in &cl.transitions {
            for h in &tr.propose {
                checked += fd_check(&cl, h, &mut rng);
                expected += h.analysis.len();
            }
        }
    }
    // Every analysed instance of both shipped libraries (Table I sets included).
    assert_eq!(checked, expected);
    assert!(checked >= 100, "only {checked} instances checked");
    eprintln!("checked {checked} hypothesis instances");
}

#[test]
fn instantiation_binds_offsets_names_and_merges() {
    let cl = shipped("polyhedral.ron");
    let t = cl.library.template("face_face").unwrap();
    let tr = cl
        .transitions
        .iter()
        .find(|x| x.transition.kind == TransitionKind::Gain && x.transition.to == t)
        .unwrap();
    let h = tr.propose.iter().find(|h| h.name == "TR2-H2").unwrap();
    // An engine-like state: 5 leading entries, then the CF blocks; model ids differ
    // from role names.
    let base = 5;
    let tpl = &cl.library.templates[t];
    let ids = ["A", "F", "B", "F2", "C", "F3"];
    let ctx = Context {
        roles: tpl
            .roles
            .iter()
            .zip(ids)
            .map(|(r, id)| RoleBinding {
                id: id.into(),
                offset: base + r.offset,
            })
            .collect(),
        existing: vec![
            ExistingFeature::block("A", "vertex", base),
            ExistingFeature::block("B", "vertex", base + 7),
            ExistingFeature::block("C", "vertex", base + 14),
            ExistingFeature::block("F", "face", base + 3),
        ],
        n_state: base + 21,
    };
    let insts = h.instantiate(&ctx);
    let names: Vec<&str> = insts.iter().map(|i| i.name.as_str()).collect();
    assert_eq!(names, vec!["v3 = A", "v3 = B"]);
    assert_eq!(insts[1].merges[0].from, "C");
    assert_eq!(insts[1].merges[0].into, "B");
    let x: Vec<f64> = (0..ctx.n_state).map(|i| i as f64 * 0.5).collect();
    let mut res = vec![0.0; 3];
    let mut jac = vec![0.0; 3 * x.len()];
    insts[1].eval(&x, &mut res, &mut jac);
    for k in 0..3 {
        // v3 - v2 with v3 at base+14, v2 at base+7.
        assert_eq!(res[k], x[base + 14 + k] - x[base + 7 + k]);
        assert_eq!(jac[k * x.len() + base + 14 + k], 1.0);
        assert_eq!(jac[k * x.len() + base + 7 + k], -1.0);
        assert_eq!(
            jac[k * x.len()..(k + 1) * x.len()]
                .iter()
                .filter(|v| **v != 0.0)
                .count(),
            2
        );
    }
    // Wrong state size: NaN, no panic.
    let mut r2 = vec![0.0; 3];
    let mut j2 = vec![0.0; 3 * 4];
    insts[0].eval(&[0.0; 4], &mut r2, &mut j2);
    assert!(r2.iter().all(|v| v.is_nan()));
}

#[test]
fn edge_on_axis_drops_the_structurally_zero_row() {
    let cl = shipped("polyhedral.ron");
    let h = cl.find("edge_face", "F1-H1").unwrap();
    let (ctx, _) = cl.typical_context(h);
    let insts = h.instantiate(&ctx);
    // f2 == f1 (4 rows) + parallel(v2.p - v1.p, axis) (3 rows, one identically zero).
    assert!(insts.iter().all(|i| i.len() == 6));
    assert_eq!(insts[0].creates[0].feature.id, "e1");
    assert_eq!(insts[0].merges[0].from, "f2");
}

#[test]
fn a_library_written_at_runtime_loads_and_compiles() {
    let text = r#"
// A table-top slider: a block resting on a table, then pushed against a fence.
Library(
    name: "slider", version: "0.0.1",
    features: [
        (name: "vertex", plural: "vertices", side: Object, frame: "g", params: ["x", "y", "z"],
         members: [Vec3("p", ["x", "y", "z"]), Param("z", "z")]),
        (name: "face", side: Environment, frame: "w", params: ["a", "b", "c", "d"],
         members: [Vec3("n", ["a", "b", "c"])], normalisation: "dot(self.n, self.n) == 1"),
    ],
    contact_types: [(name: "v-f", roles: [("vertex", "vertex"), ("face", "face")])],
    templates: [
        (name: "free", contacts: []),
        (name: "resting", contacts: [(type: "v-f", features: ["v1", "f1"])]),
        (name: "pushed", contacts: [(type: "v-f", features: ["v1", "f1"]), (type: "v-f", features: ["v2", "f2"])],
         hypotheses: [
            (name: "same-height", constraints: ["v2.z == v1.z"], params: 13),
            (name: "fence-square", constraints: ["dot(f2.n, f1.n) == 0", "v2.z == v1.z"], params: 12),
         ]),
    ],
    transitions: [
        (kind: Gain, from: "free", to: "resting"),
        (kind: Gain, from: "resting", to: "pushed"),
        (kind: Loss, from: "pushed", to: "resting"),
        (kind: Loss, from: "resting", to: "free"),
        (kind: FalseAlarm, from: "*"),
    ],
)
"#;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("slider.ron");
    std::fs::write(&path, text).unwrap();
    let cl = load_library(&path, &LoadOptions::default()).expect("compiles");
    // Graph: 3 templates; 2 gains + (2 + 1) losses + 3 false alarms.
    assert_eq!(cl.graph.node_count(), 3);
    assert_eq!(cl.graph.edge_count(), 8);
    let pushed = cl.library.template("pushed").unwrap();
    assert_eq!(cl.transitions_from(pushed).len(), 3);
    let h = cl.find("pushed", "same-height").unwrap();
    assert_eq!(h.params(), Some(13));
    assert_eq!(
        cl.find("pushed", "fence-square").unwrap().params(),
        Some(12)
    );
    // Constraint value against the closed form: v2.z - v1.z.
    let (ctx, _) = cl.typical_context(h);
    let inst = &h.instantiate(&ctx)[0];
    let x: Vec<f64> = (0..14).map(|i| (i * i) as f64).collect();
    let mut res = [0.0];
    let mut jac = vec![0.0; 14];
    inst.eval(&x, &mut res, &mut jac);
    assert_eq!(res[0], x[9] - x[2]);
    assert_eq!((jac[9], jac[2]), (1.0, -1.0));
    assert_eq!(cl.library.priors.length_scale, 0.25, "defaults apply");
    assert_eq!(cl.library.stats.snis_window, 6);
}

#[test]
fn peg_in_hole_overrides_settings() {
    let cl = shipped("peg_in_hole.ron");
    assert_eq!(cl.library.priors.length_scale, 0.05);
    assert_eq!(cl.library.priors.sigma_abc, 2.0);
    assert_eq!(cl.library.stats.snis_window, 8);
    assert_eq!(cl.library.stats.snis_boundary, 0.005);
    assert_eq!(counts(&cl, "tip_rim", "R-H1"), vec![11]);
    assert_eq!(counts(&cl, "jammed", "J-H1"), vec![14]);
}

#[test]
fn a_selected_hypothesis_is_carried_into_the_next_template() {
    let cl = shipped("polyhedral.ron");
    let h = cl.find("edge_face", "F1-H1").unwrap();
    let ff = cl.library.template("face_face").unwrap();
    let ctx = cl.template_context(ff);
    let carried = cl.context_in(h, ff, &ctx).unwrap();
    let inst = &h.instantiate(&carried)[0];
    assert_eq!(inst.n_state(), 21);
    // f2 == f1 in the face_face layout: f1 at 3..7, f2 at 10..14.
    let x: Vec<f64> = (0..21).map(|i| (i as f64).sin()).collect();
    let mut res = vec![0.0; inst.len()];
    let mut jac = vec![0.0; inst.len() * 21];
    inst.eval(&x, &mut res, &mut jac);
    for k in 0..4 {
        assert_eq!(res[k], x[10 + k] - x[3 + k]);
    }
    // A hypothesis over v4 cannot be carried into a template without v4.
    let f3 = cl.find("face_face_vertex", "F3-H1").unwrap();
    assert_eq!(cl.context_in(f3, ff, &ctx).unwrap_err(), "v4");
}
