//! End-to-end tests of the `polyfeat` binary: `check` exit codes (0 clean, 1 errors,
//! 2 unreadable), the JSON format, and `graph` (text and DOT).

use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_polyfeat"))
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn lib(name: &str) -> PathBuf {
    root().join("library").join(name)
}

fn fixture(name: &str) -> PathBuf {
    root().join("tests/fixtures").join(format!("{name}.ron"))
}

#[test]
fn check_shipped_libraries_exits_zero() {
    let out = bin()
        .arg("check")
        .arg(lib("polyhedral.ron"))
        .arg(lib("peg_in_hole.ron"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{err}");
    assert!(
        err.contains("check ok: 2 libraries, 0 errors, 0 warnings"),
        "{err}"
    );
}

#[test]
fn check_broken_library_exits_one_with_rendered_diagnostics() {
    let out = bin()
        .arg("check")
        .arg(fixture("unknown_template"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("error[E0102]: unknown template `edge_fase`"),
        "{err}"
    );
    assert!(err.contains("unknown_template.ron:27:47"), "{err}");
    assert!(err.contains("^^^^^^^^^^^ not a known template"), "{err}");
    assert!(err.contains("= help: did you mean `edge_face`?"), "{err}");
}

#[test]
fn check_unreadable_input_exits_two() {
    let out = bin()
        .arg("check")
        .arg(root().join("no/such/file.ron"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("error[E0001]: cannot read"), "{err}");
    // Unreadable dominates errors in other files.
    let out = bin()
        .arg("check")
        .arg(fixture("unknown_template"))
        .arg(root().join("missing.ron"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    // Too large for the given limit.
    let out = bin()
        .args(["check", "--max-bytes", "100"])
        .arg(lib("polyhedral.ron"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("E0002"));
}

#[test]
fn check_json_is_machine_readable() {
    let out = bin()
        .args(["check", "--format", "json"])
        .arg(fixture("many_errors"))
        .arg(lib("polyhedral.ron"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("valid JSON");
    assert_eq!(v["errors"], 3);
    let files = v["files"].as_array().unwrap();
    assert_eq!(files.len(), 2);
    assert_eq!(files[1]["errors"], 0);
    let d = &files[0]["diagnostics"][0];
    for key in [
        "file", "line", "col", "end", "severity", "code", "message", "help",
    ] {
        assert!(d.get(key).is_some(), "missing {key} in {d}");
    }
    assert_eq!(d["code"], "E0103");
    assert_eq!(d["line"], 8);
    assert_eq!(d["col"], 50);
    assert_eq!(d["end"]["col"], 53);
}

#[test]
fn graph_prints_text_and_dot() {
    let out = bin()
        .arg("graph")
        .arg(lib("polyhedral.ron"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(0));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("template edge_face: 14 primitive parameters"),
        "{text}"
    );
    assert!(
        text.contains("hypothesis F1-H1 -> 8 parameters (3 instances)"),
        "{text}"
    );
    assert!(
        text.contains("gain vertex_face -> edge_face (new v2/f2)"),
        "{text}"
    );

    let out = bin()
        .args(["graph", "--dot"])
        .arg(lib("polyhedral.ron"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(0));
    let dot = String::from_utf8_lossy(&out.stdout);
    assert!(dot.starts_with("digraph \"polyhedral\" {"), "{dot}");
    assert!(dot.trim_end().ends_with('}'));
    // 6 templates, 26 edges (5 gains, 15 losses, 6 false alarms).
    assert_eq!(dot.matches("[shape=").count(), 6);
    assert_eq!(dot.matches(" -> t").count(), 26);
    assert_eq!(dot.matches("style=dashed").count(), 15);
    assert_eq!(dot.matches("style=dotted").count(), 6);
}

#[test]
fn graph_of_broken_library_fails_with_diagnostics() {
    let out = bin()
        .arg("graph")
        .arg(fixture("unreachable"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("E0202"));
    let out = bin()
        .arg("graph")
        .arg(Path::new("/nonexistent.ron"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn usage_errors_exit_two_and_help_exits_zero() {
    let out = bin().arg("check").output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let out = bin().arg("--help").output().unwrap();
    assert_eq!(out.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&out.stdout).contains("check"));
}
