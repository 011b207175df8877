//! `compare`: estimated features are matched to the truth by their contacts, never by
//! their ids, and the Fig. 5 rows take the matched feature's value and 2σ.

use polyfeat::compare::{fig5_rows, match_features, transitions_seen, PAPER_FIG5};
use polyfeat::engine::report::*;
use polyfeat::sim::{
    Noise, SegmentKind as TK, Truth, TruthContact, TruthFace, TruthSegment, TruthVertex,
};
use std::collections::BTreeMap;

fn truth_seg(start: usize, end: usize, kind: TK, contacts: &[(&str, &str)]) -> TruthSegment {
    TruthSegment {
        start,
        end,
        kind,
        formation: String::new(),
        contacts: contacts
            .iter()
            .map(|(v, f)| TruthContact {
                vertex: v.to_string(),
                face: f.to_string(),
            })
            .collect(),
        step: 0,
    }
}

/// The cube-in-corner contact sequence (v1 f1; +v2; +v3; +v4 on f2; +v5 on f2).
fn truth() -> Truth {
    let c1 = [("v1", "f1")];
    let c2 = [("v1", "f1"), ("v2", "f1")];
    let c3 = [("v1", "f1"), ("v2", "f1"), ("v3", "f1")];
    let c4 = [("v1", "f1"), ("v2", "f1"), ("v3", "f1"), ("v4", "f2")];
    let c5 = [
        ("v1", "f1"),
        ("v2", "f1"),
        ("v3", "f1"),
        ("v4", "f2"),
        ("v5", "f2"),
    ];
    let v = |id: &str, p: [f64; 3]| TruthVertex {
        id: id.into(),
        position: p,
    };
    Truth {
        scenario: "synthetic".into(),
        seed: 0,
        rate_hz: 10.0,
        friction: 0.0,
        friction_velocity: 0.0,
        noise: Noise::zero(),
        faces: vec![
            TruthFace {
                id: "f1".into(),
                normal: [0.0, 0.0, 1.0],
                offset: 0.68,
            },
            TruthFace {
                id: "f2".into(),
                normal: [-1.0, 0.0, 0.0],
                offset: -1.0,
            },
        ],
        vertices: vec![
            v("v1", [0.125, 0.125, 0.315]),
            v("v2", [-0.125, 0.125, 0.315]),
            v("v3", [-0.125, -0.125, 0.315]),
            v("v4", [0.125, 0.125, 0.065]),
            v("v5", [-0.125, 0.125, 0.065]),
        ],
        object_faces: vec![],
        segments: vec![
            truth_seg(0, 99, TK::Free, &[]),
            truth_seg(100, 104, TK::Transient, &c1),
            truth_seg(105, 199, TK::Contact, &c1),
            truth_seg(200, 204, TK::Transient, &c2),
            truth_seg(205, 299, TK::Contact, &c2),
            truth_seg(300, 304, TK::Transient, &c3),
            truth_seg(305, 399, TK::Contact, &c3),
            truth_seg(400, 404, TK::Transient, &c4),
            truth_seg(405, 499, TK::Contact, &c4),
            truth_seg(500, 504, TK::Transient, &c5),
            truth_seg(505, 599, TK::Contact, &c5),
        ],
        poses: vec![],
        wrenches: vec![],
        normal_forces: vec![],
        friction_forces: vec![],
        disturbances: vec![],
    }
}

fn seg(start: usize, end: usize, kind: SegmentKind, contacts: &[(&str, &str)]) -> SegmentReport {
    SegmentReport {
        start,
        end,
        kind,
        formation: String::new(),
        hypothesis: String::new(),
        assumptions: vec![],
        parameters: 0,
        contacts: contacts
            .iter()
            .map(|(v, f)| ContactReport {
                ty: "v-f".into(),
                vertex: v.to_string(),
                face: f.to_string(),
            })
            .collect(),
        log_evidence: BTreeMap::new(),
        features: None,
    }
}

fn cov(d: &[f64]) -> Vec<Vec<f64>> {
    (0..d.len())
        .map(|i| {
            (0..d.len())
                .map(|j| if i == j { d[i] } else { 0.0 })
                .collect()
        })
        .collect()
}

fn model(segments: Vec<SegmentReport>) -> ModelReport {
    let face = |id: &str, n: [f64; 3], d: f64, var: f64| FaceReport {
        id: id.into(),
        normal: n,
        offset: d,
        covariance: cov(&[var, 2.0 * var, 3.0 * var, 1e-6]),
    };
    let vertex = |id: &str, p: [f64; 3]| VertexReport {
        id: id.into(),
        position: p,
        covariance: cov(&[1e-6, 4e-6, 9e-6]),
    };
    ModelReport {
        library: "test".into(),
        samples: 600,
        segments,
        // The engine's own naming: `fa` is the floor, `fb` the wall.
        environment_faces: vec![
            face("fb", [-0.999, 0.01, 0.0], -1.002, 1e-8),
            face("fa", [0.001, 0.0, 1.0], 0.681, 4e-8),
        ],
        object_vertices: vec![
            vertex("q9", [0.124, 0.126, 0.316]),
            vertex("q7", [-0.125, 0.125, 0.315]),
            vertex("q3", [-0.125, -0.125, 0.315]),
            vertex("q1", [0.126, 0.125, 0.064]),
            vertex("q2", [-0.125, 0.125, 0.065]),
        ],
        object_edges: vec![],
        object_faces: vec![],
        decisions: vec![],
    }
}

use SegmentKind::{Contact as C, Free as F, Transient as T};

/// Ids unrelated to the truth's, contacts listed in another order, segment boundaries
/// a few samples off.
fn shuffled() -> Vec<SegmentReport> {
    vec![
        seg(0, 101, F, &[]),
        seg(102, 106, T, &[]),
        seg(107, 201, C, &[("q9", "fa")]),
        seg(202, 207, T, &[]),
        seg(208, 302, C, &[("q7", "fa"), ("q9", "fa")]),
        seg(303, 308, T, &[]),
        seg(309, 401, C, &[("q3", "fa"), ("q9", "fa"), ("q7", "fa")]),
        seg(402, 406, T, &[]),
        seg(
            407,
            502,
            C,
            &[("q1", "fb"), ("q9", "fa"), ("q7", "fa"), ("q3", "fa")],
        ),
        seg(503, 507, T, &[]),
        seg(
            508,
            599,
            C,
            &[
                ("q2", "fb"),
                ("q1", "fb"),
                ("q3", "fa"),
                ("q9", "fa"),
                ("q7", "fa"),
            ],
        ),
    ]
}

#[test]
fn matches_by_contacts_not_by_ids() {
    let m = match_features(&model(shuffled()), &truth());
    let want_v: BTreeMap<String, String> = [
        ("v1", "q9"),
        ("v2", "q7"),
        ("v3", "q3"),
        ("v4", "q1"),
        ("v5", "q2"),
    ]
    .into_iter()
    .map(|(a, b)| (a.to_string(), b.to_string()))
    .collect();
    assert_eq!(m.vertices, want_v);
    assert_eq!(m.faces.get("f1").map(String::as_str), Some("fa"));
    assert_eq!(m.faces.get("f2").map(String::as_str), Some("fb"));
}

#[test]
fn a_wrong_merge_leaves_the_true_feature_unmatched() {
    // The engine merged the second contact into the first vertex (`v2 = v1`).
    let mut s = shuffled();
    s[4] = seg(208, 302, C, &[("q9", "fa"), ("q9", "fa")]);
    s[6] = seg(309, 401, C, &[("q3", "fa"), ("q9", "fa"), ("q9", "fa")]);
    s[8] = seg(
        407,
        502,
        C,
        &[("q1", "fb"), ("q9", "fa"), ("q9", "fa"), ("q3", "fa")],
    );
    s[10] = seg(
        508,
        599,
        C,
        &[("q2", "fb"), ("q1", "fb"), ("q3", "fa"), ("q9", "fa")],
    );
    let m = match_features(&model(s), &truth());
    assert_eq!(m.vertices.get("v1").map(String::as_str), Some("q9"));
    assert_eq!(m.vertices.get("v2"), None, "q9 is v1's; v2 was merged away");
    assert_eq!(m.vertices.get("v3").map(String::as_str), Some("q3"));
    assert_eq!(m.vertices.get("v4").map(String::as_str), Some("q1"));
}

/// The truth of `truth()` with the demonstration ending in CF4 (as `tilted_box` does).
fn truth_ending_in_cf4() -> Truth {
    let mut t = truth();
    t.segments.truncate(9);
    t.segments[8].end = 599;
    t
}

#[test]
fn a_wall_contact_merged_into_an_old_vertex_still_matches_the_wall() {
    // The engine took the wall contact at v1's vertex (`v4 = v1`: the whole edge
    // v1–v4 lies in the wall), and the demonstration ends in that CF (as
    // `tilted_box` does), so no other contact names the wall.
    let mut s = shuffled();
    s[8] = seg(
        407,
        599,
        C,
        &[("q9", "fb"), ("q9", "fa"), ("q7", "fa"), ("q3", "fa")],
    );
    s.truncate(9);
    let t = truth_ending_in_cf4();
    let m = match_features(&model(s), &t);
    assert_eq!(m.vertices.get("v1").map(String::as_str), Some("q9"));
    assert_eq!(
        m.vertices.get("v4"),
        None,
        "q9 is v1's; v4 was merged into it"
    );
    assert_eq!(m.faces.get("f1").map(String::as_str), Some("fa"));
    assert_eq!(
        m.faces.get("f2").map(String::as_str),
        Some("fb"),
        "the wall"
    );
    // A merge into a vertex on the floor does not make the wall the floor: with the
    // wall contact named on the floor face, f2 has no face of its own to match.
    let mut s = shuffled();
    s[8] = seg(
        407,
        502,
        C,
        &[("q9", "fa"), ("q9", "fa"), ("q7", "fa"), ("q3", "fa")],
    );
    s.truncate(9);
    let m = match_features(&model(s), &t);
    assert_eq!(m.faces.get("f2"), None, "{:?}", m.faces);
}

#[test]
fn a_vertex_kept_on_its_own_face_is_matched_and_that_face_is_not_the_wall() {
    // CF3 unreduced: the third floor vertex on a face of its own (`fc`, F2-H3), then
    // the wall contact taken at v1's vertex (`v4 = v1`), as on `cube_in_corner` seed 32
    // (demo --seed 32 printed the wall's row against `fc`, 90° off).
    let mut s = shuffled();
    s[6] = seg(309, 401, C, &[("q3", "fc"), ("q9", "fa"), ("q7", "fa")]);
    s[8] = seg(
        407,
        599,
        C,
        &[("q9", "fb"), ("q9", "fa"), ("q7", "fa"), ("q3", "fc")],
    );
    s.truncate(9);
    let t = truth_ending_in_cf4();
    let m = match_features(&model(s), &t);
    assert_eq!(m.vertices.get("v3").map(String::as_str), Some("q3"));
    assert_eq!(m.vertices.get("v4"), None, "q9 is v1's");
    assert_eq!(m.faces.get("f1").map(String::as_str), Some("fa"));
    assert_eq!(
        m.faces.get("f2").map(String::as_str),
        Some("fb"),
        "the wall, not the floor's copy: {:?}",
        m.faces
    );
}

#[test]
fn a_missed_cf_leaves_its_new_features_unmatched() {
    // The wall contacts were never recognised.
    let mut s = shuffled();
    s.truncate(7);
    s.push(seg(
        402,
        599,
        C,
        &[("q3", "fa"), ("q9", "fa"), ("q7", "fa")],
    ));
    let md = model(s);
    let m = match_features(&md, &truth());
    assert_eq!(m.vertices.len(), 3);
    assert_eq!(m.faces.get("f2"), None);
    // The table still lists every parameter, without an estimate for the missed ones.
    let rows = fig5_rows(&md, &truth());
    assert_eq!(rows.len(), 12);
    for r in &rows {
        let missed = ["a2", "b2", "c2", "d2", "px2"].contains(&r.parameter);
        assert_eq!(r.estimate.is_none(), missed, "{}", r.parameter);
    }
}

#[test]
fn fig5_rows_use_the_matched_features() {
    let md = model(shuffled());
    let rows = fig5_rows(&md, &truth());
    let names: Vec<&str> = rows.iter().map(|r| r.parameter).collect();
    let paper: Vec<&str> = PAPER_FIG5.iter().map(|p| p.0).collect();
    assert_eq!(names, paper);
    let get = |p: &str| rows.iter().find(|r| r.parameter == p).unwrap();
    // f1 ↔ fa: normal and offset of `fa`; 2σ = 2·sqrt(variance); d in mm.
    let d1 = get("d1");
    assert_eq!(d1.estimated_feature.as_deref(), Some("fa"));
    assert!((d1.truth - 680.0).abs() < 1e-9);
    assert!((d1.estimate.unwrap() - 681.0).abs() < 1e-9);
    assert!((d1.two_sigma.unwrap() - 2.0).abs() < 1e-9); // 2·sqrt(1e-6) m = 2 mm
    assert!((d1.error().unwrap() - 1.0).abs() < 1e-9);
    let b1 = get("b1");
    assert!(!b1.mm);
    assert!((b1.two_sigma.unwrap() - 2.0 * (8e-8f64).sqrt()).abs() < 1e-12);
    // v1 ↔ q9, in mm.
    let py1 = get("py1");
    assert_eq!(py1.feature, "v1");
    assert_eq!(py1.estimated_feature.as_deref(), Some("q9"));
    assert!((py1.estimate.unwrap() - 126.0).abs() < 1e-9);
    assert!((py1.two_sigma.unwrap() - 4.0).abs() < 1e-9);
    // f2 ↔ fb, and px2 is the first vertex on f2 (v4 ↔ q1).
    let a2 = get("a2");
    assert_eq!(a2.feature, "f2");
    assert!((a2.estimate.unwrap() + 0.999).abs() < 1e-12);
    let px2 = get("px2");
    assert_eq!(px2.feature, "v4");
    assert_eq!(px2.estimated_feature.as_deref(), Some("q1"));
    assert!((px2.truth - 125.0).abs() < 1e-9);
    assert!((px2.estimate.unwrap() - 126.0).abs() < 1e-9);
    // The paper's own numbers, beside ours.
    assert!((px2.paper_estimate + 123.1753).abs() < 1e-9);
    assert!((d1.paper_error() - 4.2).abs() < 1e-9);
}

/// The paper prints its floor normal as (0.0024, 0.0040, 1): the third component is
/// the rounding of a unit vector's, so its error is what the first two imply.
#[test]
fn paper_c1_is_the_unit_normal_component_its_a1_and_b1_imply() {
    let get = |p: &str| PAPER_FIG5.iter().find(|r| r.0 == p).copied().unwrap();
    let (a1, b1, c1) = (get("a1").2, get("b1").2, get("c1").2);
    assert!((a1 * a1 + b1 * b1 + c1 * c1 - 1.0).abs() < 1e-9);
    // Still 1 to the four decimals the paper prints.
    assert_eq!(format!("{c1:.4}"), "1.0000");
}

#[test]
fn transitions_seen_matches_cf_changes_and_reports_spurious_ones() {
    let mut s = shuffled();
    // The e-f CF is first mistaken for a loss (no contacts) before being recognised.
    s[4] = seg(208, 230, F, &[]);
    s.insert(5, seg(231, 302, C, &[("q7", "fa"), ("q9", "fa")]));
    let seen = transitions_seen(&model(s.clone()), &truth(), 6);
    let t: Vec<usize> = seen.transitions.iter().map(|x| x.0).collect();
    assert_eq!(t, [100, 200, 300, 400, 500]);
    let r: Vec<Option<usize>> = seen.transitions.iter().map(|x| x.1).collect();
    assert_eq!(r, [Some(107), Some(231), Some(309), Some(407), Some(508)]);
    assert_eq!(seen.spurious, [208]);
    // A CF recognised too late for its window is missed, and its change is spurious;
    // transient segments inside a CF do not break it.
    let mut late = shuffled();
    late[6] = seg(309, 340, C, &[("q7", "fa"), ("q9", "fa")]);
    late.insert(7, seg(341, 345, T, &[]));
    late.insert(8, seg(346, 401, C, &[("q7", "fa"), ("q9", "fa")]));
    late.insert(
        9,
        seg(402, 402, C, &[("q3", "fa"), ("q9", "fa"), ("q7", "fa")]),
    );
    let seen = transitions_seen(&model(late), &truth(), 6);
    assert_eq!(seen.transitions[2], (300, None));
    assert_eq!(seen.transitions[3], (400, Some(407)));
    assert_eq!(seen.spurious, [402]);
}
