//! Helpers of the end-to-end tests: run the `polyfeat` binary, build demonstration
//! files.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

/// What a run of the binary produced.
pub struct Out {
    pub code: i32,
    pub stdout: String,
    pub stderr: String,
}

/// Run `polyfeat` with `args` in `cwd`.
pub fn polyfeat(cwd: &Path, args: &[&str]) -> Out {
    let o = Command::new(env!("CARGO_BIN_EXE_polyfeat"))
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("the polyfeat binary runs");
    Out {
        code: o.status.code().unwrap_or(-1),
        stdout: String::from_utf8_lossy(&o.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&o.stderr).into_owned(),
    }
}

/// The header of a demonstration file.
pub const HEADER: &str = "t,x,y,z,qw,qx,qy,qz,fx,fy,fz,tx,ty,tz";

/// `n` rows of a free-space motion at 10 Hz: the gripper translates and turns about z,
/// the wrench is a small deterministic sensor-noise-like signal (≤ 0.1 N, 0.01 N·m).
pub fn free_rows(n: usize) -> Vec<String> {
    (0..n)
        .map(|i| {
            let t = i as f64 * 0.1;
            let a = 0.2 * (0.3 * t).sin();
            let (qw, qz) = ((a / 2.0).cos(), (a / 2.0).sin());
            let e = |k: f64| ((i as f64) * 1.7 + k).sin();
            format!(
                "{t},{},{},{},{qw},0,0,{qz},{},{},{},{},{},{}",
                0.5 + 0.01 * t,
                0.1 * (0.2 * t).cos(),
                1.0,
                0.05 * e(0.0),
                0.05 * e(1.0),
                0.05 * e(2.0),
                0.005 * e(3.0),
                0.005 * e(4.0),
                0.005 * e(5.0)
            )
        })
        .collect()
}

/// A file text from a header and rows.
pub fn csv_text(header: &str, rows: &[String]) -> String {
    let mut s = String::from(header);
    s.push('\n');
    for r in rows {
        s.push_str(r);
        s.push('\n');
    }
    s
}

/// A fresh temporary directory.
pub fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().expect("temporary directory")
}

/// The names of the entries of `dir`, sorted.
pub fn listing(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .expect("readable directory")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// The repository root (where `library/` lives).
pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Read a CSV written by polyfeat into its header and rows of cells.
pub fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).expect("readable CSV");
    let mut lines = text.lines().filter(|l| !l.starts_with('#'));
    let header = lines
        .next()
        .expect("a header")
        .split(',')
        .map(str::to_string)
        .collect();
    let rows = lines
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    (header, rows)
}

/// `(start, end, formation, hypothesis)` of every segment of a model file.
pub fn segments(path: &Path) -> Vec<(u64, u64, String, String)> {
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).expect("model.json is JSON");
    v["segments"]
        .as_array()
        .expect("segments")
        .iter()
        .map(|s| {
            (
                s["start"].as_u64().unwrap(),
                s["end"].as_u64().unwrap(),
                s["formation"].as_str().unwrap().to_string(),
                s["hypothesis"].as_str().unwrap().to_string(),
            )
        })
        .collect()
}

/// The same tuples of a model the library API returned.
pub fn report_segments(
    m: &polyfeat::engine::report::ModelReport,
) -> Vec<(u64, u64, String, String)> {
    m.segments
        .iter()
        .map(|s| {
            (
                s.start as u64,
                s.end as u64,
                s.formation.clone(),
                s.hypothesis.clone(),
            )
        })
        .collect()
}
