//! No input makes the loader or compiler panic or hang: random bytes, random
//! mutations of the shipped libraries (truncation, deleted / duplicated lines,
//! swapped tokens), and the size and nesting limits.

use polyfeat::compile::check_source;
use polyfeat::diag::SourceFile;
use polyfeat::library::{self, LibraryError, LoadOptions};
use proptest::prelude::*;
use std::time::{Duration, Instant};

const SHIPPED: [&str; 2] = [
    include_str!("../library/polyhedral.ron"),
    include_str!("../library/peg_in_hole.ron"),
];

/// Run the whole check on `bytes`; must return within a bound.
fn run(bytes: Vec<u8>) {
    let t0 = Instant::now();
    let opts = LoadOptions::default();
    if let Ok(src) = library::source_from_bytes("fuzz.ron", bytes, &opts) {
        let rep = check_source(src, &opts);
        for d in &rep.diagnostics {
            let _ = d.render(Some(&rep.source));
            let _ = d.to_json(Some(&rep.source));
        }
    }
    assert!(
        t0.elapsed() < Duration::from_secs(10),
        "took {:?}",
        t0.elapsed()
    );
}

fn mutate(text: &str, kind: u8, a: usize, b: usize) -> String {
    let lines: Vec<&str> = text.lines().collect();
    if lines.is_empty() {
        return text.to_string();
    }
    match kind % 5 {
        4 => {
            // Swap the contents of two string literals: stays valid RON, exercises
            // name resolution, expressions and the analysis.
            let lits = library::span::scan_literals(text).strings;
            if lits.is_empty() {
                return text.to_string();
            }
            let (i, j) = (a % lits.len(), b % lits.len());
            let (i, j) = (i.min(j), i.max(j));
            if i == j {
                return text.to_string();
            }
            let (si, sj) = (lits[i].span.clone(), lits[j].span.clone());
            format!(
                "{}{}{}{}{}",
                &text[..si.start],
                &text[sj.clone()],
                &text[si.end..sj.start],
                &text[si.clone()],
                &text[sj.end..]
            )
        }
        0 => {
            let mut cut = a % (text.len() + 1);
            while !text.is_char_boundary(cut) {
                cut -= 1;
            }
            text[..cut].to_string()
        }
        1 => {
            let i = a % lines.len();
            lines
                .iter()
                .enumerate()
                .filter(|(k, _)| *k != i)
                .map(|(_, l)| *l)
                .collect::<Vec<_>>()
                .join("\n")
        }
        2 => {
            let i = a % lines.len();
            let mut v = lines.clone();
            v.insert(i, lines[i]);
            v.join("\n")
        }
        _ => {
            let mut toks: Vec<&str> = text.split(' ').collect();
            let (i, j) = (a % toks.len(), b % toks.len());
            toks.swap(i, j);
            toks.join(" ")
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, .. ProptestConfig::default() })]

    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
        run(bytes);
    }

    #[test]
    fn random_ron_like_text_never_panics(s in "[()\\[\\]{}:,\" a-z0-9_.=&*+-]{0,400}") {
        run(format!("Library({s})").into_bytes());
    }

    #[test]
    fn swapped_strings_never_panic(which in 0usize..2, a in any::<usize>(), b in any::<usize>()) {
        run(mutate(SHIPPED[which], 4, a, b).into_bytes());
    }

    #[test]
    fn mutated_shipped_libraries_never_panic(which in 0usize..2, kind in any::<u8>(), a in any::<usize>(), b in any::<usize>()) {
        run(mutate(SHIPPED[which], kind, a, b).into_bytes());
    }

    #[test]
    fn doubly_mutated_shipped_libraries_never_panic(k1 in any::<u8>(), k2 in any::<u8>(), a in any::<usize>(), b in any::<usize>()) {
        let once = mutate(SHIPPED[0], k1, a, b);
        run(mutate(&once, k2, b, a).into_bytes());
    }
}

#[test]
fn nesting_depth_is_bounded_with_a_clear_error() {
    let text = format!("Library(name: {}\"x\"{})", "[".repeat(200), "]".repeat(200));
    let src = SourceFile::new("deep.ron", text);
    let err = library::parse_source(&src, &LoadOptions::default()).unwrap_err();
    match &err {
        LibraryError::TooDeep { span, limit } => {
            assert_eq!(*limit, 32);
            // The 33rd opening bracket (the `Library(` paren is the first).
            assert_eq!(span.clone().unwrap().start, "Library(name: ".len() + 31);
        }
        e => panic!("expected TooDeep, got {e:?}"),
    }
    assert_eq!(err.to_string(), "brackets nest deeper than 32 levels");
}

#[test]
fn file_size_is_bounded_with_a_clear_error() {
    let opts = LoadOptions {
        max_bytes: 1000,
        ..LoadOptions::default()
    };
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("big.ron");
    std::fs::write(&p, vec![b' '; 5000]).unwrap();
    let err = library::read_source(&p, &opts).unwrap_err();
    assert!(matches!(
        err,
        LibraryError::TooLarge {
            size: 5000,
            limit: 1000
        }
    ));
    assert_eq!(
        err.to_string(),
        "library file is 5000 bytes; the limit is 1000 bytes"
    );
    assert!(err.is_unreadable());
    // Default limit: 1 MiB.
    assert_eq!(LoadOptions::default().max_bytes, 1 << 20);
}

#[test]
fn invalid_utf8_is_reported_with_its_offset() {
    let err = library::source_from_bytes(
        "bad.ron",
        b"Library(\xff)".to_vec(),
        &LoadOptions::default(),
    )
    .unwrap_err();
    assert!(matches!(err, LibraryError::NotUtf8 { offset: 8 }));
}
