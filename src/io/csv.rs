//! Demonstration files: one sample per row, header
//! `t,x,y,z,qw,qx,qy,qz,fx,fy,fz,tx,ty,tz`.
//!
//! Meaning (see the crate conventions): `t` time (s); `x, y, z` the gripper origin in
//! `{w}` (m); `qw, qx, qy, qz` the gripper orientation, w-first, mapping `{g}` to `{w}`;
//! `fx … tz` the wrench exerted by the environment on the object, in `{g}`, about the
//! gripper origin (N, N·m).
//!
//! Reading rules:
//! * columns are matched by name, in any order; other columns are ignored (and listed
//!   in an [`IoWarning::IgnoredColumns`]);
//! * lines whose first non-blank character is `#` are comments; blank lines are
//!   skipped; whitespace around cells is ignored; a UTF-8 byte-order mark is tolerated;
//! * every row has exactly as many cells as the header; required cells are finite
//!   numbers; time strictly increases;
//! * a quaternion with `|‖q‖ − 1| ≤` [`QUAT_ROUNDING_TOL`] is normalised silently (the
//!   rounding of printed digits), up to [`QUAT_RENORMALISE_TOL`] it is normalised with
//!   one [`IoWarning::QuaternionRenormalised`] for the file, beyond it is an error.
//!
//! The writer prints every number in Rust's shortest round-trip form, so `t`, the
//! position and the wrench read back bit for bit; the orientation goes through a
//! quaternion and reads back to within a few ulps.

use std::path::{Path, PathBuf};

use nalgebra::{Quaternion, UnitQuaternion, Vector3, Vector6};

use super::{atomic_write, IoError, IoWarning};
use crate::geometry::{Pose, Sample};

/// The required columns, in the order the writer uses.
pub const DEMO_COLUMNS: [&str; 14] = [
    "t", "x", "y", "z", "qw", "qx", "qy", "qz", "fx", "fy", "fz", "tx", "ty", "tz",
];

/// Quaternion norm deviations up to this are rounding and are normalised silently.
pub const QUAT_ROUNDING_TOL: f64 = 1e-9;
/// Quaternion norm deviations up to this are normalised with a warning; beyond, error.
pub const QUAT_RENORMALISE_TOL: f64 = 1e-3;

/// A demonstration read from a file.
#[derive(Clone, Debug, PartialEq)]
pub struct Demonstration {
    /// The samples, in file order (time strictly increasing).
    pub samples: Vec<Sample>,
    /// Non-fatal findings, for the caller to show.
    pub warnings: Vec<IoWarning>,
}

/// Read a demonstration file; at least `min_samples` rows are required.
pub fn read_demonstration(path: &Path, min_samples: usize) -> Result<Demonstration, IoError> {
    let bytes = std::fs::read(path).map_err(|source| IoError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let text = match String::from_utf8(bytes) {
        Ok(t) => t,
        Err(e) => {
            let good = &e.as_bytes()[..e.utf8_error().valid_up_to()];
            let line = 1 + good.iter().filter(|b| **b == b'\n').count();
            return Err(IoError::NotUtf8 {
                path: path.to_path_buf(),
                line,
            });
        }
    };
    parse_demonstration(&text, path, min_samples)
}

/// Parse demonstration text; `path` is only used to name the source in errors and
/// warnings.
pub fn parse_demonstration(
    text: &str,
    path: &Path,
    min_samples: usize,
) -> Result<Demonstration, IoError> {
    let p = || path.to_path_buf();
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));

    let (header_line, header) = lines.next().ok_or_else(|| IoError::Empty { path: p() })?;
    let names: Vec<String> = split_cells(header)
        .map(|c| c.trim_matches('"').trim().to_string())
        .collect();
    let index = column_index(&names, path, header_line)?;
    let mut warnings = Vec::new();
    let ignored: Vec<String> = names
        .iter()
        .filter(|n| !DEMO_COLUMNS.contains(&n.as_str()))
        .cloned()
        .collect();
    if !ignored.is_empty() {
        warnings.push(IoWarning::IgnoredColumns {
            path: p(),
            line: header_line,
            columns: ignored,
        });
    }

    let mut samples = Vec::new();
    let mut prev: Option<(usize, f64)> = None;
    let mut renorm: Option<(usize, usize, usize, f64)> = None; // rows, first, worst, dev
    for (line, row) in lines {
        let cells: Vec<&str> = split_cells(row).collect();
        if cells.len() < names.len() {
            return Err(IoError::MissingCell {
                path: p(),
                line,
                column: names[cells.len()].clone(),
                found: cells.len(),
                expected: names.len(),
            });
        }
        if cells.len() > names.len() {
            return Err(IoError::ExtraCells {
                path: p(),
                line,
                found: cells.len(),
                expected: names.len(),
            });
        }
        let mut v = [0.0; 14];
        for (k, col) in DEMO_COLUMNS.iter().enumerate() {
            let text = cells[index[k]];
            let value: f64 = text.parse().map_err(|_| IoError::NotANumber {
                path: p(),
                line,
                column: col.to_string(),
                text: text.to_string(),
            })?;
            if !value.is_finite() {
                return Err(IoError::NonFinite {
                    path: p(),
                    line,
                    column: col.to_string(),
                    text: text.to_string(),
                });
            }
            v[k] = value;
        }
        let t = v[0];
        if let Some((pl, pt)) = prev {
            if t <= pt {
                return Err(IoError::TimeNotIncreasing {
                    path: p(),
                    line,
                    previous_line: pl,
                    t,
                    previous_t: pt,
                });
            }
        }
        prev = Some((line, t));

        let q = Quaternion::new(v[4], v[5], v[6], v[7]);
        let norm = q.norm();
        let dev = (norm - 1.0).abs();
        // A NaN norm (overflow of huge components) is rejected too.
        if dev.is_nan() || dev > QUAT_RENORMALISE_TOL {
            return Err(IoError::QuaternionNotUnit {
                path: p(),
                line,
                norm,
            });
        }
        if dev > QUAT_ROUNDING_TOL {
            renorm = Some(match renorm {
                None => (1, line, line, dev),
                Some((n, first, worst, wdev)) => {
                    if dev > wdev {
                        (n + 1, first, line, dev)
                    } else {
                        (n + 1, first, worst, wdev)
                    }
                }
            });
        }
        let pose = Pose::from_quaternion(
            &UnitQuaternion::new_unchecked(q / norm),
            Vector3::new(v[1], v[2], v[3]),
        );
        samples.push(Sample {
            t,
            pose,
            wrench: Vector6::new(v[8], v[9], v[10], v[11], v[12], v[13]),
        });
    }

    if samples.is_empty() {
        return Err(IoError::HeaderOnly {
            path: p(),
            line: header_line,
        });
    }
    if samples.len() < min_samples {
        return Err(IoError::TooFewSamples {
            path: p(),
            found: samples.len(),
            min: min_samples,
        });
    }
    if let Some((rows, first_line, worst_line, worst_deviation)) = renorm {
        warnings.push(IoWarning::QuaternionRenormalised {
            path: p(),
            rows,
            first_line,
            worst_line,
            worst_deviation,
        });
    }
    Ok(Demonstration { samples, warnings })
}

fn split_cells(row: &str) -> impl Iterator<Item = &str> {
    row.split(',').map(str::trim)
}

/// Positions (0-based) of the required columns in the header.
fn column_index(names: &[String], path: &Path, line: usize) -> Result<[usize; 14], IoError> {
    let mut index = [usize::MAX; 14];
    for (k, col) in DEMO_COLUMNS.iter().enumerate() {
        let mut hits = names.iter().enumerate().filter(|(_, n)| n == col);
        match (hits.next(), hits.next()) {
            (Some((i, _)), None) => index[k] = i,
            (Some((i, _)), Some((j, _))) => {
                return Err(IoError::DuplicateColumn {
                    path: path.to_path_buf(),
                    line,
                    column: col.to_string(),
                    first: i + 1,
                    second: j + 1,
                })
            }
            (None, _) => {
                return Err(IoError::MissingColumn {
                    path: path.to_path_buf(),
                    line,
                    column: col.to_string(),
                    suggestion: suggest(col, names),
                })
            }
        }
    }
    Ok(index)
}

/// The header name closest to a missing column `col` among the names that are not
/// themselves required columns: smallest case-insensitive Levenshtein distance, at most
/// 2 and smaller than both lengths (so `q_w` → `qw`, `T` → `t`, but `a` ↛ `t`).
fn suggest(col: &str, names: &[String]) -> Option<String> {
    let target = col.to_lowercase();
    names
        .iter()
        .filter(|n| !DEMO_COLUMNS.contains(&n.as_str()))
        .filter_map(|n| {
            let lower = n.to_lowercase();
            let d = strsim::levenshtein(&target, &lower);
            let ok = lower == target || (d <= 2 && d < target.len().max(lower.len()));
            ok.then_some((d, n))
        })
        .min_by_key(|(d, _)| *d)
        .map(|(_, n)| n.clone())
}

/// Shortest round-trip decimal form; exponent form for very small or large magnitudes.
fn number(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 || (1e-4..1e15).contains(&a) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// Write a demonstration file atomically (see [`atomic_write`]). Each entry of
/// `comment_header` becomes a `# ` comment line above the header (embedded newlines
/// give several lines). Samples with NaN or infinite values are refused.
pub fn write_demonstration(
    path: &Path,
    samples: &[Sample],
    comment_header: &[String],
) -> Result<(), IoError> {
    let text = format_demonstration(path, samples, comment_header)?;
    atomic_write(path, text.as_bytes())
}

fn format_demonstration(
    path: &Path,
    samples: &[Sample],
    comment_header: &[String],
) -> Result<String, IoError> {
    let mut out = String::with_capacity(64 + samples.len() * 200);
    for c in comment_header {
        for l in c.lines() {
            out.push_str("# ");
            out.push_str(l);
            out.push('\n');
        }
    }
    out.push_str(&DEMO_COLUMNS.join(","));
    out.push('\n');
    for (index, s) in samples.iter().enumerate() {
        if s.pose.r.iter().any(|x| !x.is_finite()) {
            return Err(IoError::NonFiniteSample {
                path: PathBuf::from(path),
                index,
                field: "qw",
            });
        }
        let q = s.pose.wxyz();
        let v = [
            s.t,
            s.pose.t[0],
            s.pose.t[1],
            s.pose.t[2],
            q[0],
            q[1],
            q[2],
            q[3],
            s.wrench[0],
            s.wrench[1],
            s.wrench[2],
            s.wrench[3],
            s.wrench[4],
            s.wrench[5],
        ];
        if let Some(k) = v.iter().position(|x| !x.is_finite()) {
            return Err(IoError::NonFiniteSample {
                path: PathBuf::from(path),
                index,
                field: DEMO_COLUMNS[k],
            });
        }
        for (k, x) in v.iter().enumerate() {
            if k > 0 {
                out.push(',');
            }
            out.push_str(&number(*x));
        }
        out.push('\n');
    }
    Ok(out)
}
