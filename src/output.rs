//! The files `polyfeat run` writes, as bytes: the feature model (JSON or RON, the
//! schema of [`ModelReport`]), the force decomposition `phi.csv` (eq. 30) and the
//! consistency trace `trace.csv` (eqs. 23–24, what Fig. 4 shows).
//!
//! Nothing here touches the file system except [`OutputSet`], which writes a group of
//! files all-or-nothing: every file is first written and flushed to a temporary file in
//! its destination directory, and only when all of them are complete are they renamed
//! into place. A failure before the renames leaves no file behind.
//!
//! CSV conventions: a header row, one row per sample, numbers in Rust's shortest
//! round-trip form; a value that does not exist for a sample (the NIS of a sample that
//! was not used for an update, `φ_i` of an EC that does not exist in the sample's
//! segment) is an empty cell.

use crate::engine::report::{DecompositionRow, ModelReport, TraceRow};
use crate::io::IoError;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// Serialisation format of the model file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ModelFormat {
    /// Pretty-printed JSON (non-finite numbers become `null`).
    Json,
    /// Pretty-printed RON.
    Ron,
}

impl ModelFormat {
    /// The format a file name asks for: `.ron` is RON, anything else JSON.
    pub fn from_path(path: &Path) -> ModelFormat {
        match path.extension().and_then(|e| e.to_str()) {
            Some(e) if e.eq_ignore_ascii_case("ron") => ModelFormat::Ron,
            _ => ModelFormat::Json,
        }
    }
}

/// Errors of formatting an output.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// The model could not be serialised as JSON.
    #[error("cannot serialise the model as JSON: {0}")]
    Json(#[from] serde_json::Error),
    /// The model could not be serialised as RON.
    #[error("cannot serialise the model as RON: {0}")]
    Ron(#[from] ron::Error),
}

/// The model document (the output schema of `polyfeat run`), newline-terminated.
pub fn model_document(model: &ModelReport, format: ModelFormat) -> Result<String, OutputError> {
    let mut s = match format {
        ModelFormat::Json => serde_json::to_string_pretty(model)?,
        ModelFormat::Ron => {
            ron::ser::to_string_pretty(model, ron::ser::PrettyConfig::new().struct_names(false))?
        }
    };
    s.push('\n');
    Ok(s)
}

fn cell(out: &mut String, v: f64) {
    if v.is_finite() {
        let _ = write!(out, "{v}");
    }
}

/// The force decomposition of eq. (30), one row per sample:
/// `t, segment, phi1, phi1_std, …, phiK, phiK_std, residual_force, residual_moment`,
/// where `K` is the largest number of ECs of any sample, `segment` indexes
/// `model.segments`, and the residuals are the norms of the force part (N) and the
/// moment part (N·m) of `w − G φ`.
pub fn decomposition_csv(rows: &[DecompositionRow]) -> String {
    let k = rows.iter().map(|r| r.phi.len()).max().unwrap_or(0);
    let mut out = String::with_capacity(64 + rows.len() * (40 + 40 * k));
    out.push_str("t,segment");
    for i in 1..=k {
        let _ = write!(out, ",phi{i},phi{i}_std");
    }
    out.push_str(",residual_force,residual_moment\n");
    for r in rows {
        cell(&mut out, r.t);
        let _ = write!(out, ",{}", r.segment);
        for i in 0..k {
            out.push(',');
            if let Some(&v) = r.phi.get(i) {
                cell(&mut out, v);
            }
            out.push(',');
            if let Some(&v) = r.phi_std.get(i) {
                cell(&mut out, v);
            }
        }
        out.push(',');
        cell(&mut out, r.residual_force);
        out.push(',');
        cell(&mut out, r.residual_moment);
        out.push('\n');
    }
    out
}

/// The consistency trace, one row per sample:
/// `t, nis, snis, snis_boundary, transient, transient_boundary` (eqs. 23 and 24).
pub fn trace_csv(rows: &[TraceRow]) -> String {
    let mut out = String::with_capacity(64 + rows.len() * 80);
    out.push_str("t,nis,snis,snis_boundary,transient,transient_boundary\n");
    for r in rows {
        for (i, v) in [
            r.t,
            r.nis,
            r.snis,
            r.snis_boundary,
            r.transient,
            r.transient_boundary,
        ]
        .into_iter()
        .enumerate()
        {
            if i > 0 {
                out.push(',');
            }
            cell(&mut out, v);
        }
        out.push('\n');
    }
    out
}

/// Check, before any work is done, that a file can be created at `path`: its directory
/// exists, is a directory and accepts a new file, and `path` itself is not a directory.
/// Nothing is left behind.
pub fn check_writable(path: &Path) -> Result<(), IoError> {
    let err = |source: std::io::Error| IoError::Write {
        path: path.to_path_buf(),
        source,
    };
    if path.is_dir() {
        return Err(err(std::io::Error::new(
            std::io::ErrorKind::IsADirectory,
            "the path is a directory",
        )));
    }
    let dir = parent_dir(path);
    if !dir.exists() {
        return Err(err(std::io::Error::new(
            std::io::ErrorKind::NotFound,
            format!("the directory `{}` does not exist", dir.display()),
        )));
    }
    if !dir.is_dir() {
        return Err(err(std::io::Error::new(
            std::io::ErrorKind::NotADirectory,
            format!("`{}` is not a directory", dir.display()),
        )));
    }
    if let Ok(meta) = std::fs::metadata(path) {
        if meta.permissions().readonly() {
            return Err(err(std::io::Error::new(
                std::io::ErrorKind::PermissionDenied,
                "the file exists and is read-only",
            )));
        }
    }
    tempfile::NamedTempFile::new_in(dir).map(drop).map_err(|e| {
        err(std::io::Error::new(
            e.kind(),
            format!("cannot create a file in `{}`: {}", dir.display(), e.kind()),
        ))
    })
}

fn parent_dir(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// A group of output files written all-or-nothing (see the module docs).
#[derive(Debug, Default)]
pub struct OutputSet {
    files: Vec<(PathBuf, Vec<u8>)>,
}

impl OutputSet {
    /// An empty set.
    pub fn new() -> OutputSet {
        OutputSet::default()
    }

    /// Add a file to write.
    pub fn add(&mut self, path: impl Into<PathBuf>, bytes: impl Into<Vec<u8>>) {
        self.files.push((path.into(), bytes.into()));
    }

    /// The destinations, in the order added.
    pub fn paths(&self) -> impl Iterator<Item = &Path> {
        self.files.iter().map(|(p, _)| p.as_path())
    }

    /// Write every file to a temporary file beside its destination, then rename them
    /// all into place. If any temporary file cannot be written, nothing is renamed and
    /// every temporary file is removed. A new file gets mode `0644` on Unix, a replaced
    /// file keeps its mode.
    pub fn commit(self) -> Result<(), IoError> {
        let mut staged = Vec::with_capacity(self.files.len());
        for (path, bytes) in self.files {
            let err = |source: std::io::Error| IoError::Write {
                path: path.clone(),
                source,
            };
            if path.is_dir() {
                return Err(err(std::io::Error::new(
                    std::io::ErrorKind::IsADirectory,
                    "the path is a directory",
                )));
            }
            let dir = parent_dir(&path);
            let mut tmp = tempfile::NamedTempFile::new_in(dir).map_err(|e| {
                err(std::io::Error::new(
                    e.kind(),
                    format!("cannot create a file in `{}`: {}", dir.display(), e.kind()),
                ))
            })?;
            tmp.write_all(&bytes).map_err(err)?;
            tmp.as_file().sync_all().map_err(err)?;
            #[cfg(unix)]
            {
                use std::os::unix::fs::PermissionsExt;
                let mode = std::fs::metadata(&path)
                    .map(|m| m.permissions().mode() & 0o7777)
                    .unwrap_or(0o644);
                tmp.as_file()
                    .set_permissions(std::fs::Permissions::from_mode(mode))
                    .map_err(err)?;
            }
            staged.push((path, tmp));
        }
        for (path, tmp) in staged {
            tmp.persist(&path).map_err(|e| IoError::Write {
                path: path.clone(),
                source: e.error,
            })?;
        }
        Ok(())
    }
}
