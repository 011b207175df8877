//! Every error kind of the expression layer: its variant, message and span (snapshots
//! of a caret rendering in `tests/snapshots/`).

mod expr_support;

use expr_support::{render, scope};
use polyfeat::expr::{
    check_kind, compile, parse, Binding, ExprError, FeatureBinding, Frame, KindDef, MapScope,
    Member, MemberDef, MAX_DEPTH, MAX_LEN,
};

/// The test scope plus broken kinds and bindings for the kind/binding errors.
fn broken_scope() -> MapScope {
    let mut s = scope();
    let derived = |n: &str, d: &str| Member {
        name: n.into(),
        def: MemberDef::Derived(d.into()),
    };
    s.add_kind(KindDef {
        name: "loop".into(),
        frame: Frame::Gripper,
        params: vec![],
        parts: vec![],
        members: vec![derived("u", "w + ex"), derived("w", "u - ex")],
    });
    s.add_kind(KindDef {
        name: "bad".into(),
        frame: Frame::Gripper,
        params: vec![],
        parts: vec![("a".into(), "vertex".into())],
        members: vec![derived("m", "cross(a.p, ezz)"), derived("q", "a.p ==")],
    });
    s.bind(
        "lp",
        Binding::Feature(FeatureBinding::derived("loop", vec![])),
    );
    s.bind(
        "bd",
        Binding::Feature(FeatureBinding::derived(
            "bad",
            vec![FeatureBinding::primitive("vertex", 0)],
        )),
    );
    s.bind(
        "h1",
        Binding::Feature(FeatureBinding::primitive("hole", 20)),
    );
    s.bind(
        "e9",
        Binding::Feature(FeatureBinding::derived(
            "edge",
            vec![FeatureBinding::primitive("vertex", 0)],
        )),
    );
    s
}

/// (snapshot name, source, expected error codes in order)
const CASES: &[(&str, &str, &[&str])] = &[
    ("syntax_single_equals", "v1.x = 0", &["expr::syntax"]),
    ("syntax_unclosed_call", "dot(v1.p, ", &["expr::syntax"]),
    ("syntax_unclosed_paren", "(v1.x == 0", &["expr::syntax"]),
    ("syntax_missing_comma", "dot(v1.p ez) == 0", &["expr::syntax"]),
    ("syntax_missing_operand", "v1.p == )", &["expr::syntax"]),
    ("syntax_empty", "", &["expr::syntax"]),
    ("syntax_or", "v1.x == 0 || v2.x == 0", &["expr::syntax"]),
    ("syntax_power", "v1.x ^ 2 == 0", &["expr::syntax"]),
    ("syntax_trailing_and", "v1.x == 0 &&", &["expr::syntax"]),
    ("syntax_double_dot", "v1..x == 0", &["expr::syntax"]),
    ("syntax_unicode", "v1.x == µ", &["expr::syntax"]),
    ("syntax_less_than", "v1.x < 0", &["expr::syntax"]),
    ("chained_comparison", "v1.x == v2.x == 0", &["expr::chained-comparison"]),
    ("bad_number", "v1.x == 1e999", &["expr::bad-number"]),
    ("too_deep", "(((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((v1.x))))))))))))))))))))))))))))))))))))))))))))))))))))))))))))))))) == 0", &["expr::too-deep"]),
    ("unknown_ident", "v11.p == v1.p", &["expr::unknown-ident"]),
    ("unknown_axis", "dot(v2.p - v1.p, ezz) == 0", &["expr::unknown-ident"]),
    ("unknown_member_other_kind", "v1.n == v2.p", &["expr::unknown-member"]),
    ("unknown_member_suggest", "v1.px == 0", &["expr::unknown-member"]),
    ("unknown_member_edge", "cross(e1.dri, ex) == 0", &["expr::unknown-member"]),
    ("member_of_vector", "ez.x == 0", &["expr::member-of-non-feature"]),
    ("unknown_function", "dott(v1.p, ez) == 0", &["expr::unknown-function"]),
    ("unknown_predicate", "paralel(e1.dir, ex)", &["expr::unknown-function"]),
    ("arity_too_few", "dot(v1.p) == 0", &["expr::arity"]),
    ("arity_too_many", "cross(v1.p, ex, ey) == 0", &["expr::arity"]),
    ("type_vec_times_vec", "v1.p * v2.p == 0", &["expr::type"]),
    ("type_scalar_plus_vec", "v1.x + v1.p == 0", &["expr::type"]),
    ("type_scalar_arg", "dot(v1.x, ez) == 0", &["expr::type"]),
    ("type_feature_in_arithmetic", "v1 + v2 == v3.p", &["expr::type"]),
    ("type_nested_constraint", "(v1.x == 0) + 1 == 2", &["expr::type"]),
    ("type_and_operand", "v1.x == 0 && v2.x", &["expr::type"]),
    ("compare_vec_scalar", "v1.p == 1", &["expr::compare-mismatch"]),
    ("compare_feature_value", "v1 == v1.p", &["expr::compare-mismatch"]),
    ("frame_dot", "dot(v1.p, f1.n) == 0", &["expr::frame-mismatch"]),
    ("frame_equality", "v1.p == f1.n", &["expr::frame-mismatch"]),
    ("frame_world_axis", "v1.p + wz == v2.p", &["expr::frame-mismatch"]),
    ("kind_vertex_face", "v2 == f1", &["expr::kind-mismatch"]),
    ("kind_coincide", "coincide(e1, v1)", &["expr::kind-mismatch"]),
    ("not_a_constraint", "v1.x + 1", &["expr::not-a-constraint"]),
    ("not_a_constraint_dot", "dot(v1.p, ez)", &["expr::not-a-constraint"]),
    ("division_by_zero", "v1.x / (2 - 2) == 1", &["expr::division-by-zero"]),
    ("cyclic_member", "lp.u == ex", &["expr::cyclic-member"]),
    ("bad_derived_member", "bd.m == 0", &["expr::bad-derived-member"]),
    ("undeclared_kind", "h1.p == v1.p", &["expr::undeclared-kind"]),
    ("bad_binding", "e9.dir == 0", &["expr::bad-binding"]),
    (
        "collects_all_errors",
        "dott(v1.p, ez) == 0 && v7.x == 0 && dot(v1.p, f1.n) == 0 && v2 == f2",
        &[
            "expr::unknown-function",
            "expr::unknown-ident",
            "expr::frame-mismatch",
            "expr::kind-mismatch",
        ],
    ),
];

#[test]
fn every_error_kind_has_message_and_span() {
    let sc = broken_scope();
    let mut seen = std::collections::BTreeSet::new();
    for (name, src, codes) in CASES {
        let errs = match compile(src, &sc) {
            Ok(c) => panic!("{name}: `{src}` compiled to {c}"),
            Err(e) => e,
        };
        let got: Vec<&str> = errs.iter().map(ExprError::code).collect();
        assert_eq!(&got, codes, "{name}: {errs:?}");
        for e in &errs {
            let sp = e.span().expect("source errors have spans");
            assert!(sp.start <= sp.end && sp.end <= src.len(), "{name}: {sp:?}");
            assert!(src.is_char_boundary(sp.start) && src.is_char_boundary(sp.end));
            seen.insert(e.code());
        }
        insta::assert_snapshot!(*name, render(src, &errs));
    }
    println!("{} cases, {} distinct error kinds", CASES.len(), seen.len());
    assert!(seen.len() >= 19, "{seen:?}");
}

#[test]
fn suggestions_are_the_nearest_names() {
    let sc = scope();
    let sug = |src: &str| -> Option<String> {
        match &compile(src, &sc).unwrap_err()[0] {
            ExprError::UnknownIdent { suggestion, .. }
            | ExprError::UnknownMember { suggestion, .. }
            | ExprError::UnknownFunction { suggestion, .. } => suggestion.clone(),
            e => panic!("{e:?}"),
        }
    };
    assert_eq!(sug("dott(v1.p, ez) == 0").as_deref(), Some("dot"));
    assert_eq!(
        sug("perpendicullar(v1.p, ez)").as_deref(),
        Some("perpendicular")
    );
    assert_eq!(sug("dot(v1.p, ezz) == 0").as_deref(), Some("ez"));
    assert_eq!(sug("cross(e1.dri, ex) == 0").as_deref(), Some("dir"));
    assert_eq!(sug("v1.px == 0").as_deref(), Some("p"));
    assert_eq!(sug("vertex_position == 0"), None);
}

#[test]
fn limits_are_enforced_without_recursion() {
    let sc = scope();
    let long = format!("v1.x == {}", "1 + ".repeat(MAX_LEN / 4) + "1");
    assert!(matches!(
        compile(&long, &sc).unwrap_err()[0],
        ExprError::TooLong { len, max, .. } if len == long.len() && max == MAX_LEN
    ));
    let deep_parens = format!("{}v1.x{} == 0", "(".repeat(10_000), ")".repeat(10_000));
    let deep_parens = &deep_parens[..MAX_LEN.min(deep_parens.len())];
    assert!(matches!(
        parse(deep_parens).unwrap_err(),
        ExprError::TooDeep { span, max } if span.start == MAX_DEPTH && max == MAX_DEPTH
    ));
    let deep_neg = format!("{}v1.x == 0", "-".repeat(3000));
    assert!(matches!(
        parse(&deep_neg).unwrap_err(),
        ExprError::TooDeep { .. }
    ));
    let long_chain = format!("{}v1.x == 0", "v1.x + ".repeat(500));
    assert!(matches!(
        parse(&long_chain).unwrap_err(),
        ExprError::TooDeep { .. }
    ));
    let deep_calls = format!("{}v1.p{} == 0", "norm(".repeat(70), ")".repeat(70));
    assert!(matches!(
        parse(&deep_calls).unwrap_err(),
        ExprError::TooDeep { .. }
    ));
    // just inside the limits is fine
    let ok = format!(
        "{}v1.x{} == 0",
        "(".repeat(MAX_DEPTH - 1),
        ")".repeat(MAX_DEPTH - 1)
    );
    assert!(compile(&ok, &sc).is_ok());
    let ok_chain = format!("{}v1.x == 0", "v1.x + ".repeat(MAX_DEPTH - 3));
    assert!(compile(&ok_chain, &sc).is_ok());
}

#[test]
fn check_kind_reports_bad_definitions_relative_to_them() {
    let sc = broken_scope();
    let bad = sc.kinds["bad"].clone();
    let errs = check_kind(&bad, &sc);
    let got: Vec<(String, &str, String)> = errs
        .iter()
        .map(|(m, e)| {
            let def = match &bad.member(m).unwrap().def {
                MemberDef::Derived(d) => d.clone(),
                _ => unreachable!(),
            };
            (
                m.clone(),
                e.code(),
                def[e.span().unwrap().range()].to_string(),
            )
        })
        .collect();
    assert_eq!(
        got,
        vec![
            ("m".to_string(), "expr::unknown-ident", "ezz".to_string()),
            ("q".to_string(), "expr::syntax", "".to_string()),
        ]
    );
    for k in ["vertex", "face", "edge", "oface"] {
        assert!(check_kind(&sc.kinds[k], &sc).is_empty(), "{k}");
    }
    let lp = sc.kinds["loop"].clone();
    let errs = check_kind(&lp, &sc);
    assert_eq!(errs.len(), 2, "{errs:?}");
    assert!(errs.iter().all(|(_, e)| e.code() == "expr::cyclic-member"));
}
