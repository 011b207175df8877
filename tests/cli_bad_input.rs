//! `polyfeat run` on every bad input of issue 4: a message naming the file, the line and
//! the column or field; exit code 2; and no output file afterwards. Each case is a
//! mutation of a control file that `run` accepts (checked first), so the failure is
//! caused by the mutation.

mod cli_support;
use cli_support::*;
use std::path::Path;

const OUTS: [&str; 3] = ["model.json", "phi.csv", "trace.csv"];

/// Write `text` as `demo.csv` in a fresh directory, run `polyfeat run` with the three
/// outputs into that directory, and return the directory and the result.
fn run_text(text: &str, extra: &[&str]) -> (tempfile::TempDir, Out) {
    let dir = tmp();
    std::fs::write(dir.path().join("demo.csv"), text).unwrap();
    let mut args = vec![
        "run",
        "demo.csv",
        "--out",
        "model.json",
        "--decomposition",
        "phi.csv",
        "--trace",
        "trace.csv",
    ];
    args.extend_from_slice(extra);
    let out = polyfeat(dir.path(), &args);
    (dir, out)
}

/// Exit 2, every `needles` in stderr, and the directory holds only `keep`.
fn assert_rejected(dir: &Path, out: &Out, needles: &[&str], keep: &[&str]) {
    assert_eq!(out.code, 2, "exit code; stderr:\n{}", out.stderr);
    for n in needles {
        assert!(
            out.stderr.contains(n),
            "stderr lacks `{n}`:\n{}",
            out.stderr
        );
    }
    let mut keep: Vec<String> = keep.iter().map(|s| s.to_string()).collect();
    keep.sort();
    assert_eq!(listing(dir), keep, "files left behind");
}

fn good() -> String {
    csv_text(HEADER, &free_rows(60))
}

#[test]
fn control_file_is_accepted_and_writes_all_outputs() {
    let (dir, out) = run_text(&good(), &[]);
    assert_eq!(out.code, 0, "stderr:\n{}", out.stderr);
    let mut want: Vec<String> = OUTS.iter().map(|s| s.to_string()).collect();
    want.push("demo.csv".into());
    want.sort();
    assert_eq!(listing(dir.path()), want);
}

#[test]
fn missing_column() {
    let text = good().replacen("qw,", "q_w,", 1);
    let (dir, out) = run_text(&text, &[]);
    assert_rejected(
        dir.path(),
        &out,
        &["demo.csv:1:", "missing column `qw`", "q_w"],
        &["demo.csv"],
    );
}

#[test]
fn duplicated_column() {
    let text = good().replacen("fx,fy", "fx,fx", 1);
    let (dir, out) = run_text(&text, &[]);
    assert_rejected(
        dir.path(),
        &out,
        &["demo.csv:1:", "column `fx` appears twice"],
        &["demo.csv"],
    );
}

/// Replace cell `col` (0-based) of data row `row` (0-based) by `cell`.
fn with_cell(row: usize, col: usize, cell: &str) -> String {
    let mut rows = free_rows(60);
    let mut cells: Vec<String> = rows[row].split(',').map(str::to_string).collect();
    cells[col] = cell.to_string();
    rows[row] = cells.join(",");
    csv_text(HEADER, &rows)
}

#[test]
fn cell_not_a_number() {
    // Data row 9 is line 11 (the header is line 1); column 9 is `fy`.
    let (dir, out) = run_text(&with_cell(9, 9, "1.2.3"), &[]);
    assert_rejected(
        dir.path(),
        &out,
        &["demo.csv:11:", "column `fy`", "`1.2.3` is not a number"],
        &["demo.csv"],
    );
}

#[test]
fn nan_cell() {
    let (dir, out) = run_text(&with_cell(4, 2, "NaN"), &[]);
    assert_rejected(
        dir.path(),
        &out,
        &["demo.csv:6:", "column `y`", "not a finite number"],
        &["demo.csv"],
    );
}

#[test]
fn infinite_cell() {
    let (dir, out) = run_text(&with_cell(20, 13, "-inf"), &[]);
    assert_rejected(
        dir.path(),
        &out,
        &["demo.csv:22:", "column `tz`", "not a finite number"],
        &["demo.csv"],
    );
}

#[test]
fn empty_file() {
    let (dir, out) = run_text("", &[]);
    assert_rejected(
        dir.path(),
        &out,
        &["demo.csv", "the file is empty"],
        &["demo.csv"],
    );
}

#[test]
fn header_only() {
    let (dir, out) = run_text(&format!("# a comment\n{HEADER}\n"), &[]);
    assert_rejected(
        dir.path(),
        &out,
        &["demo.csv:2:", "header but no data rows"],
        &["demo.csv"],
    );
}

#[test]
fn too_few_samples() {
    let (dir, out) = run_text(&csv_text(HEADER, &free_rows(5)), &[]);
    assert_rejected(
        dir.path(),
        &out,
        &["demo.csv", "only 5 sample(s), at least"],
        &["demo.csv"],
    );
}

#[test]
fn time_not_strictly_increasing() {
    // Row 30 (line 32) gets the time of row 29 (line 31).
    let t29 = free_rows(60)[29].split(',').next().unwrap().to_string();
    let (dir, out) = run_text(&with_cell(30, 0, &t29), &[]);
    assert_rejected(
        dir.path(),
        &out,
        &["demo.csv:32:", "column `t`", "line 31", "strictly increase"],
        &["demo.csv"],
    );
}

/// Scale the quaternion of data row `row` by `s`.
fn scaled_quaternion(row: usize, s: f64) -> String {
    let mut rows = free_rows(60);
    let mut cells: Vec<String> = rows[row].split(',').map(str::to_string).collect();
    for c in &mut cells[4..8] {
        let v: f64 = c.parse().unwrap();
        *c = format!("{}", v * s);
    }
    rows[row] = cells.join(",");
    csv_text(HEADER, &rows)
}

#[test]
fn quaternion_far_from_unit_is_an_error() {
    let (dir, out) = run_text(&scaled_quaternion(12, 1.01), &[]);
    assert_rejected(
        dir.path(),
        &out,
        &["demo.csv:14:", "qw,qx,qy,qz", "is not 1"],
        &["demo.csv"],
    );
}

#[test]
fn quaternion_near_unit_is_renormalised_with_a_warning() {
    let (dir, out) = run_text(&scaled_quaternion(12, 1.0 + 4e-4), &[]);
    assert_eq!(out.code, 0, "stderr:\n{}", out.stderr);
    assert!(out.stderr.contains("warning:"), "{}", out.stderr);
    assert!(out.stderr.contains("demo.csv:14:"), "{}", out.stderr);
    assert!(out.stderr.contains("renormalised"), "{}", out.stderr);
    assert!(dir.path().join("model.json").exists());
}

#[test]
fn library_failing_check_shows_its_diagnostics() {
    let lib = repo().join("tests/fixtures/expr_unknown_ident.ron");
    let lib = lib.to_str().unwrap();
    let (dir, out) = run_text(&good(), &["--library", lib]);
    // The same diagnostics `polyfeat check` prints for that file.
    let check = polyfeat(dir.path(), &["check", lib]);
    assert_eq!(check.code, 1);
    let diag: String = check
        .stderr
        .lines()
        .take_while(|l| !l.starts_with("check failed"))
        .collect::<Vec<_>>()
        .join("\n");
    assert!(diag.contains(":21:47"), "{}", check.stderr);
    assert!(
        out.stderr.contains(diag.trim_end()),
        "run's stderr:\n{}\ncheck's:\n{}",
        out.stderr,
        diag
    );
    assert_rejected(dir.path(), &out, &["fails `polyfeat check`"], &["demo.csv"]);
}

#[test]
fn missing_library_file() {
    let (dir, out) = run_text(&good(), &["--library", "no_such_library.ron"]);
    assert_rejected(dir.path(), &out, &["no_such_library.ron"], &["demo.csv"]);
}

#[test]
fn missing_demonstration_file() {
    let dir = tmp();
    let out = polyfeat(dir.path(), &["run", "absent.csv", "--out", "model.json"]);
    assert_rejected(dir.path(), &out, &["cannot read `absent.csv`"], &[]);
}

#[test]
fn unwritable_output_path_writes_nothing() {
    // Parent directory missing, for each of the three outputs in turn.
    for (i, target) in OUTS.iter().enumerate() {
        let dir = tmp();
        std::fs::write(dir.path().join("demo.csv"), good()).unwrap();
        let mut args = vec!["run", "demo.csv"];
        let names = ["--out", "--decomposition", "--trace"];
        let bad = format!("missing_dir/{target}");
        for (j, f) in names.iter().enumerate() {
            args.push(f);
            args.push(if j == i { bad.as_str() } else { OUTS[j] });
        }
        let out = polyfeat(dir.path(), &args);
        assert_rejected(
            dir.path(),
            &out,
            &[
                &format!("cannot write `{bad}`"),
                "missing_dir",
                "does not exist",
            ],
            &["demo.csv"],
        );
    }
}

#[test]
fn output_path_that_is_a_directory() {
    let dir = tmp();
    std::fs::write(dir.path().join("demo.csv"), good()).unwrap();
    std::fs::create_dir(dir.path().join("model.json")).unwrap();
    let out = polyfeat(
        dir.path(),
        &[
            "run",
            "demo.csv",
            "--out",
            "model.json",
            "--trace",
            "trace.csv",
        ],
    );
    assert_rejected(
        dir.path(),
        &out,
        &["cannot write `model.json`", "directory"],
        &["demo.csv", "model.json"],
    );
    assert!(listing(&dir.path().join("model.json")).is_empty());
}

#[test]
fn output_under_a_regular_file() {
    let dir = tmp();
    std::fs::write(dir.path().join("demo.csv"), good()).unwrap();
    std::fs::write(dir.path().join("plain"), "x").unwrap();
    let out = polyfeat(
        dir.path(),
        &["run", "demo.csv", "--out", "plain/model.json"],
    );
    assert_rejected(
        dir.path(),
        &out,
        &["cannot write `plain/model.json`", "not a directory"],
        &["demo.csv", "plain"],
    );
}

#[test]
fn existing_output_is_untouched_on_failure() {
    let dir = tmp();
    std::fs::write(dir.path().join("demo.csv"), with_cell(3, 1, "oops")).unwrap();
    std::fs::write(dir.path().join("model.json"), "previous").unwrap();
    let out = polyfeat(dir.path(), &["run", "demo.csv", "--out", "model.json"]);
    assert_eq!(out.code, 2);
    assert!(out.stderr.contains("demo.csv:5:"), "{}", out.stderr);
    assert_eq!(
        std::fs::read_to_string(dir.path().join("model.json")).unwrap(),
        "previous"
    );
    assert_eq!(listing(dir.path()), vec!["demo.csv", "model.json"]);
}

#[test]
fn simulate_unknown_scenario_and_unwritable_output() {
    let dir = tmp();
    let out = polyfeat(
        dir.path(),
        &["simulate", "--scenario", "cube_in_coner", "--out", "d.csv"],
    );
    assert_eq!(out.code, 2);
    assert!(out.stderr.contains("unknown scenario `cube_in_coner`"));
    assert!(out.stderr.contains("did you mean `cube_in_corner`"));
    let out = polyfeat(
        dir.path(),
        &[
            "simulate",
            "--scenario",
            "contact_loss",
            "--out",
            "d.csv",
            "--truth",
            "nodir/t.json",
        ],
    );
    assert_eq!(out.code, 2);
    assert!(
        out.stderr.contains("cannot write `nodir/t.json`"),
        "{}",
        out.stderr
    );
    assert!(listing(dir.path()).is_empty(), "{:?}", listing(dir.path()));
}

#[test]
fn demo_into_a_file_fails_cleanly() {
    let dir = tmp();
    std::fs::write(dir.path().join("taken"), "x").unwrap();
    let out = polyfeat(dir.path(), &["demo", "--out-dir", "taken"]);
    assert_eq!(out.code, 2);
    assert!(
        out.stderr.contains("cannot create the directory `taken`"),
        "{}",
        out.stderr
    );
    assert_eq!(listing(dir.path()), vec!["taken"]);
}

/// `simulate --rate` takes a positive number of Hz; anything else is refused before
/// anything is written, naming the option and the value.
#[test]
fn simulate_rate_is_validated() {
    for (value, needle) in [
        ("0", "must be a positive number of Hz, found 0"),
        ("-10", "must be a positive number of Hz, found -10"),
        ("fast", "the sampling rate `fast` is not a number of Hz"),
    ] {
        let dir = tmp();
        let out = polyfeat(
            dir.path(),
            &[
                "simulate",
                "--scenario",
                "contact_loss",
                "--out",
                "d.csv",
                &format!("--rate={value}"),
            ],
        );
        assert_eq!(out.code, 2, "{value}: {}", out.stderr);
        assert!(
            out.stderr.contains("--rate") && out.stderr.contains(needle),
            "{value}: {}",
            out.stderr
        );
        assert!(listing(dir.path()).is_empty(), "{value}: wrote something");
    }
}

/// `--sensor-noise` takes four positive standard deviations, `auto` or `paper`;
/// anything else is refused before any work, naming the option and the value.
#[test]
fn sensor_noise_option_is_validated() {
    for (value, needle) in [
        ("0.1,0.01,1e-4", "found 3 value(s)"),
        (
            "0.1,0.01,1e-4,-5e-4",
            "orientation (rad) standard deviation must be positive",
        ),
        (
            "0.1,abc,1e-4,5e-4",
            "torque (N·m) standard deviation `abc` is not a number",
        ),
    ] {
        let (dir, out) = run_text(&good(), &["--sensor-noise", value]);
        assert_rejected(dir.path(), &out, &["--sensor-noise", needle], &["demo.csv"]);
    }
    let (dir, out) = run_text(&good(), &["--sensor-noise", "noisy"]);
    assert_rejected(
        dir.path(),
        &out,
        &[
            "--sensor-noise",
            "or `auto` (read off the demonstration) or `paper`",
        ],
        &["demo.csv"],
    );
    // Valid values are accepted.
    for value in ["0.2,0.02,2e-4,1e-3", "auto", "paper"] {
        let (dir, out) = run_text(&good(), &["--sensor-noise", value]);
        assert_eq!(out.code, 0, "{value}: stderr:\n{}", out.stderr);
        assert!(dir.path().join("model.json").exists());
    }
}
