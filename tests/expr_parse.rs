//! Parser: precedence, associativity, spans, pretty-printer round trips.

use polyfeat::expr::{parse, BinOp, ExprKind, Span};
use proptest::prelude::*;

fn grouped(src: &str) -> String {
    parse(src)
        .unwrap_or_else(|e| panic!("{src}: {e}"))
        .fully_parenthesized()
}

#[test]
fn precedence_and_associativity() {
    let cases = [
        ("a + b * c", "(a + (b * c))"),
        ("a * b + c", "((a * b) + c)"),
        ("a - b - c", "((a - b) - c)"),
        ("a / b / c", "((a / b) / c)"),
        ("a - b + c", "((a - b) + c)"),
        ("-a * b", "((-a) * b)"),
        ("-a.x", "(-a.x)"),
        ("--a", "(-(-a))"),
        ("a * -b", "(a * (-b))"),
        ("a + b == c * d", "((a + b) == (c * d))"),
        (
            "a == b && c == d && e == f",
            "(((a == b) && (c == d)) && (e == f))",
        ),
        ("(a + b) * c", "((a + b) * c)"),
        ("(a + b).x", "(a + b).x"),
        ("e1.a.p", "e1.a.p"),
        ("dot(u, v + w) == 0", "(dot(u, (v + w)) == 0)"),
        ("f()", "f()"),
        ("1.5e-3 * x", "(0.0015 * x)"),
        ("2E2", "200"),
        ("  a\n==\tb ", "(a == b)"),
    ];
    for (src, want) in cases {
        assert_eq!(grouped(src), want, "{src}");
    }
}

#[test]
fn spans_point_into_the_source() {
    let src = "dot(v3.p - v1.p, ez) == 0";
    let e = parse(src).unwrap();
    assert_eq!(e.span, Span::new(0, src.len()));
    let ExprKind::Binary {
        op,
        op_span,
        lhs,
        rhs,
    } = &e.kind
    else {
        panic!("not a binary: {e:?}")
    };
    assert_eq!(*op, BinOp::Eq);
    assert_eq!(&src[op_span.range()], "==");
    assert_eq!(&src[rhs.span.range()], "0");
    let ExprKind::Call {
        name,
        name_span,
        args,
    } = &lhs.kind
    else {
        panic!("not a call")
    };
    assert_eq!(name, "dot");
    assert_eq!(&src[name_span.range()], "dot");
    assert_eq!(&src[args[0].span.range()], "v3.p - v1.p");
    assert_eq!(&src[args[1].span.range()], "ez");
    let ExprKind::Binary { lhs: a, .. } = &args[0].kind else {
        panic!()
    };
    let ExprKind::Member {
        name: m, name_span, ..
    } = &a.kind
    else {
        panic!()
    };
    assert_eq!(m, "p");
    assert_eq!(&src[name_span.range()], "p");
    assert_eq!(&src[a.span.range()], "v3.p");
    // parentheses belong to the span of the grouped node
    let e = parse("2 * (a + b)").unwrap();
    let ExprKind::Binary { rhs, .. } = &e.kind else {
        panic!()
    };
    assert_eq!(rhs.span, Span::new(4, 11));
}

#[test]
fn display_is_canonical_and_minimal() {
    let cases = [
        ("((a)) + (b * c)", "a + b * c"),
        ("(a + b) * c", "(a + b) * c"),
        ("a - (b - c)", "a - (b - c)"),
        ("a - (b + c)", "a - (b + c)"),
        ("(a - b) - c", "a - b - c"),
        ("a / (b * c)", "a / (b * c)"),
        ("-(a + b)", "-(a + b)"),
        ("-(a * b)", "-(a * b)"),
        ("(-a).x", "(-a).x"),
        ("(a == b) && (c == d)", "a == b && c == d"),
        ("a == (b == c)", "a == (b == c)"),
        ("(a == b) == c", "(a == b) == c"),
        ("a && (b && c)", "a && (b && c)"),
        ("f(a,b ,c)", "f(a, b, c)"),
        ("0.5*x", "0.5 * x"),
        ("1e300", "1e300"),
        ("0.0000001", "1e-7"),
    ];
    for (src, want) in cases {
        let e = parse(src).unwrap();
        assert_eq!(e.to_string(), want, "{src}");
        let back = parse(&e.to_string()).unwrap();
        assert!(back.same_shape(&e), "{src} -> {e} re-parses differently");
    }
}

/// Random trees (as source with full parentheses) pretty-print to text that parses
/// back to the same tree.
fn arb_src() -> impl Strategy<Value = String> {
    let leaf = prop_oneof![
        "[a-z][a-z0-9_]{0,3}".prop_filter("not a number", |s| !s.is_empty()),
        (0u32..1000).prop_map(|n| n.to_string()),
        (0u32..1000, 1u32..100).prop_map(|(a, b)| format!("{a}.{b}")),
    ];
    leaf.prop_recursive(6, 64, 4, |inner| {
        prop_oneof![
            (inner.clone(), "[-+*/]", inner.clone()).prop_map(|(a, o, b)| format!("({a} {o} {b})")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("({a} == {b})")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("({a} && {b})")),
            inner.clone().prop_map(|a| format!("(-{a})")),
            (inner.clone(), "[a-z]{1,3}").prop_map(|(a, m)| format!("({a}).{m}")),
            ("[a-z]{1,5}", prop::collection::vec(inner, 0..4))
                .prop_map(|(f, args)| format!("{f}({})", args.join(", "))),
        ]
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]
    #[test]
    fn pretty_print_round_trips(src in arb_src()) {
        let e = parse(&src).unwrap();
        let printed = e.to_string();
        let back = parse(&printed).unwrap();
        prop_assert!(back.same_shape(&e), "{} -> {} -> {}", src, printed, back);
        prop_assert_eq!(back.to_string(), printed);
        prop_assert_eq!(back.fully_parenthesized(), e.fully_parenthesized());
    }
}
