//! Files in and out: demonstration CSV ([`csv`]) and the shared atomic writer.
//!
//! Every failure is an [`IoError`] naming the file (and, for content errors, the line
//! and the column); non-fatal findings are returned as typed [`IoWarning`]s. The library
//! never prints: the caller decides how to show errors and warnings.
//!
//! All outputs go through [`atomic_write`]: the bytes are written to a temporary file in
//! the destination's directory and then renamed over the destination, so a reader (or a
//! crash) never sees a half-written file, and a failed write leaves nothing behind.

use std::fmt;
use std::io::Write;
use std::path::{Path, PathBuf};

use thiserror::Error;

pub mod csv;

pub use self::csv::{
    parse_demonstration, read_demonstration, write_demonstration, Demonstration, DEMO_COLUMNS,
    QUAT_RENORMALISE_TOL, QUAT_ROUNDING_TOL,
};

/// Errors of the I/O layer. Content errors carry the file, the 1-based line number and
/// the column name, and the offending text where there is one.
#[derive(Debug, Error, miette::Diagnostic)]
pub enum IoError {
    /// The file could not be read (missing, permissions, …).
    #[error("cannot read `{}`: {source}", path.display())]
    #[diagnostic(
        code(polyfeat::io::read),
        help("check that the file exists and is readable")
    )]
    Read {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },

    /// The output could not be written (missing directory, permissions, a directory in
    /// the way, …). Nothing was written.
    #[error("cannot write `{}`: {source}", path.display())]
    #[diagnostic(
        code(polyfeat::io::write),
        help(
            "check that the directory exists and is writable, and that the path is not a directory"
        )
    )]
    Write {
        /// The destination.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },

    /// The file is not UTF-8 text.
    #[error("{}:{line}: the file is not UTF-8 text", path.display())]
    #[diagnostic(
        code(polyfeat::io::not_utf8),
        help("save the demonstration as plain UTF-8 (or ASCII) CSV")
    )]
    NotUtf8 {
        /// The file.
        path: PathBuf,
        /// The line holding the first invalid byte.
        line: usize,
    },

    /// No header line: the file is empty or holds only comments and blank lines.
    #[error(
        "{}: the file is empty; expected a header line `{}`",
        path.display(),
        DEMO_COLUMNS.join(",")
    )]
    #[diagnostic(code(polyfeat::io::empty))]
    Empty {
        /// The file.
        path: PathBuf,
    },

    /// A header but no data row.
    #[error("{}:{line}: the file has a header but no data rows", path.display())]
    #[diagnostic(
        code(polyfeat::io::header_only),
        help("add one row per sample below the header")
    )]
    HeaderOnly {
        /// The file.
        path: PathBuf,
        /// The header line.
        line: usize,
    },

    /// A required column is absent from the header.
    #[error(
        "{}:{line}: missing column `{column}`{}",
        path.display(),
        did_you_mean(suggestion.as_deref(), column)
    )]
    #[diagnostic(code(polyfeat::io::missing_column))]
    MissingColumn {
        /// The file.
        path: PathBuf,
        /// The header line.
        line: usize,
        /// The missing column.
        column: String,
        /// A header name close to the missing one (e.g. `q_w` for `qw`).
        suggestion: Option<String>,
    },

    /// A required column appears more than once in the header.
    #[error(
        "{}:{line}: column `{column}` appears twice (positions {first} and {second}); keep one",
        path.display()
    )]
    #[diagnostic(code(polyfeat::io::duplicate_column))]
    DuplicateColumn {
        /// The file.
        path: PathBuf,
        /// The header line.
        line: usize,
        /// The duplicated column.
        column: String,
        /// 1-based position of its first occurrence.
        first: usize,
        /// 1-based position of its second occurrence.
        second: usize,
    },

    /// A row has fewer cells than the header.
    #[error(
        "{}:{line}: column `{column}` is missing from this row ({found} cells, the header has {expected})",
        path.display()
    )]
    #[diagnostic(code(polyfeat::io::short_row))]
    MissingCell {
        /// The file.
        path: PathBuf,
        /// The row's line.
        line: usize,
        /// The first column without a cell.
        column: String,
        /// Cells in the row.
        found: usize,
        /// Columns in the header.
        expected: usize,
    },

    /// A row has more cells than the header.
    #[error(
        "{}:{line}: the row has {found} cells but the header has {expected} columns (a trailing comma?)",
        path.display()
    )]
    #[diagnostic(code(polyfeat::io::long_row))]
    ExtraCells {
        /// The file.
        path: PathBuf,
        /// The row's line.
        line: usize,
        /// Cells in the row.
        found: usize,
        /// Columns in the header.
        expected: usize,
    },

    /// A cell of a required column is not a number.
    #[error("{}:{line}: column `{column}`: `{text}` is not a number", path.display())]
    #[diagnostic(code(polyfeat::io::not_a_number))]
    NotANumber {
        /// The file.
        path: PathBuf,
        /// The row's line.
        line: usize,
        /// The column.
        column: String,
        /// The cell as written.
        text: String,
    },

    /// A cell of a required column is NaN or infinite.
    #[error(
        "{}:{line}: column `{column}`: `{text}` is not a finite number",
        path.display()
    )]
    #[diagnostic(
        code(polyfeat::io::non_finite),
        help("remove or repair the samples with NaN or infinite values")
    )]
    NonFinite {
        /// The file.
        path: PathBuf,
        /// The row's line.
        line: usize,
        /// The column.
        column: String,
        /// The cell as written.
        text: String,
    },

    /// Fewer samples than the caller needs.
    #[error(
        "{}: only {found} sample(s), at least {min} are needed",
        path.display()
    )]
    #[diagnostic(code(polyfeat::io::too_few_samples))]
    TooFewSamples {
        /// The file.
        path: PathBuf,
        /// Samples read.
        found: usize,
        /// Samples required.
        min: usize,
    },

    /// Time does not strictly increase from one row to the next.
    #[error(
        "{}:{line}: column `t`: time {t} is not after {previous_t} on line {previous_line}; time must strictly increase",
        path.display()
    )]
    #[diagnostic(code(polyfeat::io::time_not_increasing))]
    TimeNotIncreasing {
        /// The file.
        path: PathBuf,
        /// The offending row.
        line: usize,
        /// The previous data row.
        previous_line: usize,
        /// Time on `line`.
        t: f64,
        /// Time on `previous_line`.
        previous_t: f64,
    },

    /// The quaternion of a row is too far from unit to be a rounding error.
    #[error(
        "{}:{line}: columns `qw,qx,qy,qz`: quaternion norm {norm} is not 1 (allowed: |‖q‖ − 1| ≤ {tol}); the orientation is not a rotation",
        path.display(),
        tol = QUAT_RENORMALISE_TOL
    )]
    #[diagnostic(
        code(polyfeat::io::quaternion_not_unit),
        help("quaternions are written w-first: qw, qx, qy, qz")
    )]
    QuaternionNotUnit {
        /// The file.
        path: PathBuf,
        /// The row's line.
        line: usize,
        /// `‖q‖`.
        norm: f64,
    },

    /// The writer was given a sample with a NaN or infinite value.
    #[error(
        "{}: sample {index} (0-based) has a non-finite `{field}`; refusing to write an unreadable file",
        path.display()
    )]
    #[diagnostic(code(polyfeat::io::non_finite_sample))]
    NonFiniteSample {
        /// The destination.
        path: PathBuf,
        /// Index of the sample.
        index: usize,
        /// The column that would hold the value.
        field: &'static str,
    },
}

fn did_you_mean(suggestion: Option<&str>, column: &str) -> String {
    match suggestion {
        Some(s) => format!("; the header has `{s}`: did you mean `{column}`?"),
        None => format!("; the header must name `{}`", DEMO_COLUMNS.join(",")),
    }
}

/// Non-fatal findings of a read, for the caller to show.
#[derive(Clone, Debug, PartialEq)]
pub enum IoWarning {
    /// Quaternions off unit by more than rounding (> [`QUAT_ROUNDING_TOL`]) but within
    /// [`QUAT_RENORMALISE_TOL`] were renormalised. One warning per file.
    QuaternionRenormalised {
        /// The file.
        path: PathBuf,
        /// Number of rows renormalised.
        rows: usize,
        /// The first such row's line.
        first_line: usize,
        /// The row with the largest deviation.
        worst_line: usize,
        /// Its `|‖q‖ − 1|`.
        worst_deviation: f64,
    },
    /// Header columns that are not part of the format and were ignored.
    IgnoredColumns {
        /// The file.
        path: PathBuf,
        /// The header line.
        line: usize,
        /// The ignored names, in header order.
        columns: Vec<String>,
    },
}

impl fmt::Display for IoWarning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            IoWarning::QuaternionRenormalised {
                path,
                rows,
                first_line,
                worst_line,
                worst_deviation,
            } => write!(
                f,
                "{}:{first_line}: columns `qw,qx,qy,qz`: {rows} quaternion(s) were not unit and were renormalised (worst: line {worst_line}, |‖q‖ − 1| = {worst_deviation:.3e})",
                path.display()
            ),
            IoWarning::IgnoredColumns {
                path,
                line,
                columns,
            } => write!(
                f,
                "{}:{line}: ignored column(s) `{}`",
                path.display(),
                columns.join(",")
            ),
        }
    }
}

/// Write `bytes` to `path` atomically: into a temporary file in the same directory,
/// flushed to disk, then renamed over `path`. On any failure nothing is left behind
/// (the temporary file is removed) and an existing `path` is untouched.
///
/// The new file gets the permissions of the file it replaces, or `0644` on Unix for a
/// new file (the temporary file itself is created `0600`).
pub fn atomic_write(path: &Path, bytes: &[u8]) -> Result<(), IoError> {
    let err = |source: std::io::Error| IoError::Write {
        path: path.to_path_buf(),
        source,
    };
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    if path.is_dir() {
        return Err(err(std::io::Error::new(
            std::io::ErrorKind::IsADirectory,
            "the path is a directory",
        )));
    }
    let mut tmp = tempfile::NamedTempFile::new_in(dir).map_err(|e| err(temp_error(dir, e)))?;
    tmp.write_all(bytes).map_err(err)?;
    tmp.as_file().sync_all().map_err(err)?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(path)
            .map(|m| m.permissions().mode() & 0o7777)
            .unwrap_or(0o644);
        tmp.as_file()
            .set_permissions(std::fs::Permissions::from_mode(mode))
            .map_err(err)?;
    }
    tmp.persist(path).map_err(|e| err(e.error))?;
    Ok(())
}

/// A readable reason for failing to create the temporary file in `dir` (tempfile's
/// own error names the random temporary path, which means nothing to a user).
fn temp_error(dir: &Path, e: std::io::Error) -> std::io::Error {
    use std::io::{Error, ErrorKind};
    if !dir.exists() {
        Error::new(
            ErrorKind::NotFound,
            format!("the directory `{}` does not exist", dir.display()),
        )
    } else if !dir.is_dir() {
        Error::new(
            ErrorKind::NotADirectory,
            format!("`{}` is not a directory", dir.display()),
        )
    } else {
        Error::new(
            e.kind(),
            format!("cannot create a file in `{}`: {}", dir.display(), e.kind()),
        )
    }
}
