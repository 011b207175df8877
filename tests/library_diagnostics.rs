//! One broken library per diagnostic in tests/fixtures/: each must produce the code
//! named on its first line (`// expect: E0102`), and its rendered diagnostics are
//! snapshot-tested (tests/snapshots/library_diagnostics__*.snap).

use polyfeat::compile::check_source;
use polyfeat::diag::SourceFile;
use polyfeat::library::LoadOptions;
use std::collections::BTreeSet;
use std::path::Path;

fn fixtures() -> Vec<(String, String)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures");
    let mut v: Vec<(String, String)> = std::fs::read_dir(&dir)
        .expect("fixtures dir")
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "ron"))
        .map(|p| {
            let stem = p.file_stem().unwrap().to_string_lossy().to_string();
            (stem, std::fs::read_to_string(&p).unwrap())
        })
        .collect();
    v.sort();
    v
}

fn render(name: &str, text: &str) -> (Vec<&'static str>, String) {
    let src = SourceFile::new(format!("tests/fixtures/{name}.ron"), text);
    let rep = check_source(src, &LoadOptions::default());
    let mut out = String::new();
    for d in &rep.diagnostics {
        out.push_str(&d.render(Some(&rep.source)));
        out.push('\n');
    }
    (rep.diagnostics.iter().map(|d| d.code).collect(), out)
}

#[test]
fn every_fixture_reports_its_diagnostic() {
    let fx = fixtures();
    assert!(fx.len() >= 40, "only {} fixtures", fx.len());
    let mut codes = BTreeSet::new();
    for (name, text) in &fx {
        let expected = text
            .lines()
            .next()
            .and_then(|l| l.strip_prefix("// expect: "))
            .unwrap_or_else(|| panic!("{name}: first line must be `// expect: CODE`"))
            .trim()
            .to_string();
        let (got, rendered) = render(name, text);
        assert!(
            got.contains(&expected.as_str()),
            "{name}: expected {expected}, got {got:?}\n{rendered}"
        );
        codes.insert(expected);
        insta::assert_snapshot!(name.as_str(), rendered);
    }
    assert!(
        codes.len() >= 15,
        "only {} distinct codes: {codes:?}",
        codes.len()
    );
}

#[test]
fn json_diagnostics_carry_positions() {
    let (name, text) = fixtures()
        .into_iter()
        .find(|(n, _)| n == "unknown_template")
        .unwrap();
    let src = SourceFile::new(format!("{name}.ron"), text.clone());
    let rep = check_source(src, &LoadOptions::default());
    let d = rep.diagnostics.iter().find(|d| d.code == "E0102").unwrap();
    let j = d.to_json(Some(&rep.source));
    // Independent check: the reported line/col is where `"edge_fase"` is in the text.
    let off = text.find("\"edge_fase\"").unwrap();
    let line = text[..off].matches('\n').count() + 1;
    let col = off - text[..off].rfind('\n').map_or(0, |i| i + 1) + 1;
    assert_eq!(j["line"], line);
    assert_eq!(j["col"], col);
    assert_eq!(j["end"]["col"], col + "\"edge_fase\"".len());
    assert_eq!(j["severity"], "error");
    assert_eq!(j["help"][0], "did you mean `edge_face`?");
}

#[test]
fn all_errors_are_collected_in_one_run() {
    let (_, text) = fixtures()
        .into_iter()
        .find(|(n, _)| n == "many_errors")
        .unwrap();
    let (codes, _) = render("many_errors", &text);
    for c in ["E0103", "E0201", "E0102"] {
        assert!(codes.contains(&c), "{c} missing from {codes:?}");
    }
}
