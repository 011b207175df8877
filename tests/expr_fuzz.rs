//! Robustness: random strings and random token sequences never panic and always give
//! `Ok` or `Err` quickly; whatever compiles also evaluates.

mod expr_support;

use expr_support::{offsets, scope, NX};
use polyfeat::expr::{compile, parse, MapScope};
use proptest::prelude::*;
use std::time::{Duration, Instant};

const BUDGET: Duration = Duration::from_millis(250);

fn run(sc: &MapScope, src: &str) -> Result<(), TestCaseError> {
    let t = Instant::now();
    let out = compile(src, sc);
    let dt = t.elapsed();
    prop_assert!(dt < BUDGET, "`{}` took {:?}", src, dt);
    match out {
        Ok(c) => {
            // Whatever compiles evaluates with the declared shapes.
            let x: Vec<f64> = (0..NX).map(|i| 0.1 * i as f64 - 1.0).collect();
            let mut ws = c.workspace();
            let mut res = vec![0.0; c.n_residuals()];
            let mut jac = vec![0.0; c.n_residuals() * NX];
            prop_assert!(c.eval(&x, &offsets(), &mut ws, &mut res, &mut jac).is_ok());
            // and its canonical form compiles to the same number of residuals
            let again = compile(c.pretty(), sc);
            prop_assert!(again.is_ok(), "{} -> {}", src, c.pretty());
            prop_assert_eq!(again.unwrap().n_residuals(), c.n_residuals());
        }
        Err(errs) => {
            prop_assert!(!errs.is_empty(), "`{}`: Err with no errors", src);
            for e in &errs {
                let _ = e.to_string();
                if let Some(sp) = e.span() {
                    prop_assert!(sp.start <= sp.end && sp.end <= src.len());
                    prop_assert!(src.is_char_boundary(sp.start) && src.is_char_boundary(sp.end));
                }
            }
        }
    }
    Ok(())
}

const TOKENS: &[&str] = &[
    "v1",
    "v2",
    "v3",
    "f1",
    "f2",
    "e1",
    "e2",
    "g1",
    "ex",
    "ey",
    "ez",
    "wz",
    "l",
    "axis",
    ".p",
    ".x",
    ".n",
    ".d",
    ".dir",
    ".a",
    ".b",
    "+",
    "-",
    "*",
    "/",
    "==",
    "&&",
    "(",
    ")",
    ",",
    "0",
    "1",
    "2.5",
    "1e3",
    "dot(",
    "cross(",
    "norm(",
    "sqrt(",
    "vec3(",
    "parallel(",
    "perpendicular(",
    "on_line(",
    "in_plane(",
    "coincide(",
    "foo(",
    "=",
    "||",
    "^",
    ".",
    "µ",
    " ",
];

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn random_strings_never_panic(src in "[ -~µé\\t\\n]{0,120}") {
        run(&scope(), &src)?;
    }

    #[test]
    fn random_unicode_never_panics(src in any::<String>()) {
        run(&scope(), &src)?;
    }

    #[test]
    fn random_token_sequences_never_panic(toks in prop::collection::vec(0..TOKENS.len(), 0..60)) {
        let src: String = toks.iter().map(|&i| TOKENS[i]).collect::<Vec<_>>().join(" ");
        run(&scope(), &src)?;
        let tight: String = toks.iter().map(|&i| TOKENS[i]).collect();
        run(&scope(), &tight)?;
    }

    #[test]
    fn long_repetitions_are_bounded(tok in 0..TOKENS.len(), n in 0usize..3000) {
        let src = TOKENS[tok].repeat(n);
        let t = Instant::now();
        let _ = parse(&src);
        prop_assert!(t.elapsed() < BUDGET);
        run(&scope(), &src)?;
    }
}

/// Token sequences that are well-formed by construction mostly compile: the fuzzer
/// above is not only exercising the error paths.
#[test]
fn valid_fragments_compile() {
    let sc = scope();
    let ok = [
        "v1.x == 0",
        "dot(v1.p, ez) == 0",
        "parallel(e1.dir, axis) && f1 == f2",
        "vec3(v1.x, 0, 1) == vec3(1, v2.y, 1)",
        "-(v1.p - v2.p) / 2 == 0",
    ];
    for s in ok {
        assert!(compile(s, &sc).is_ok(), "{s}");
    }
}
