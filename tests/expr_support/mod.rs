//! Shared test scope for the expression tests: a contact formation of `N` v-f contacts
//! (state blocks `[p_i(3), f_i(4)]`), the paper's kinds plus an object-face kind.
#![allow(dead_code)]

use polyfeat::expr::{
    polyhedral_kinds, Binding, FeatureBinding, Frame, KindDef, MapScope, Member, MemberDef,
};

/// Number of v-f contacts in the test formation.
pub const N: usize = 5;
/// Length of the state vector.
pub const NX: usize = 7 * N;

/// Slot of vertex `v_i` (1-based).
pub fn vslot(i: usize) -> usize {
    2 * (i - 1)
}
/// Slot of face `f_i` (1-based).
pub fn fslot(i: usize) -> usize {
    2 * (i - 1) + 1
}

/// Offsets of every slot in `x = [p1, f1, p2, f2, ...]`.
pub fn offsets() -> Vec<usize> {
    (0..2 * N)
        .map(|s| {
            if s % 2 == 0 {
                7 * (s / 2)
            } else {
                7 * (s / 2) + 3
            }
        })
        .collect()
}

/// An object face through three vertices: `n = cross(b.p - a.p, c.p - a.p)`,
/// `d = dot(n, a.p)`, `p = a.p`.
pub fn object_face_kind() -> KindDef {
    KindDef {
        name: "oface".into(),
        frame: Frame::Gripper,
        params: vec![],
        parts: vec![
            ("a".into(), "vertex".into()),
            ("b".into(), "vertex".into()),
            ("c".into(), "vertex".into()),
        ],
        members: vec![
            Member {
                name: "n".into(),
                def: MemberDef::Derived("cross(b.p - a.p, c.p - a.p)".into()),
            },
            Member {
                name: "d".into(),
                def: MemberDef::Derived("dot(n, a.p)".into()),
            },
            Member {
                name: "p".into(),
                def: MemberDef::Derived("a.p".into()),
            },
        ],
    }
}

pub fn vertex(i: usize) -> FeatureBinding {
    FeatureBinding::primitive("vertex", vslot(i))
}

/// The scope: `v1..v5`, `f1..f5`, edges `e1 = (v1, v2)`, `e2 = (v2, v3)`, object face
/// `g1 = (v1, v2, v3)`, gripper/world axes, a length `l = 0.25`, and a quantifier
/// variable `axis` bound to `ez`.
pub fn scope() -> MapScope {
    let mut s = MapScope::with_builtins();
    for k in polyhedral_kinds() {
        s.add_kind(k);
    }
    s.add_kind(object_face_kind());
    for i in 1..=N {
        s.bind_feature(format!("v{i}"), "vertex", vslot(i));
        s.bind_feature(format!("f{i}"), "face", fslot(i));
    }
    s.bind(
        "e1",
        Binding::Feature(FeatureBinding::derived("edge", vec![vertex(1), vertex(2)])),
    );
    s.bind(
        "e2",
        Binding::Feature(FeatureBinding::derived("edge", vec![vertex(2), vertex(3)])),
    );
    s.bind(
        "g1",
        Binding::Feature(FeatureBinding::derived(
            "oface",
            vec![vertex(1), vertex(2), vertex(3)],
        )),
    );
    s.bind("l", Binding::Scalar(0.25));
    s.bind(
        "axis",
        Binding::Vec3 {
            value: [0.0, 0.0, 1.0],
            frame: Frame::Gripper,
        },
    );
    s
}

/// Render errors the way a reader would see them (source, caret line, message), for
/// snapshots. Rendering lives in the tests: the library layer owns real rendering.
pub fn render(src: &str, errs: &[polyfeat::expr::ExprError]) -> String {
    let mut out = String::new();
    for e in errs {
        out.push_str(&format!("[{}] {e}\n", e.code()));
        if let Some(sp) = e.span() {
            out.push_str(&format!("  | {src}\n  | "));
            let pre = src.get(..sp.start).map(|s| s.chars().count()).unwrap_or(0);
            let len = src
                .get(sp.range())
                .map(|s| s.chars().count())
                .unwrap_or(0)
                .max(1);
            out.push_str(&" ".repeat(pre));
            out.push_str(&"^".repeat(len));
            out.push_str(&format!(" {}..{}\n", sp.start, sp.end));
        }
    }
    out
}
