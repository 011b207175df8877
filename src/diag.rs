//! Diagnostics shared by every layer: a located message with a code, rendered like
//! rustc (`error[E…]: …`, ` --> file:line:col`, the source line, carets, `= help:`
//! lines) or as JSON for CI annotations.
//!
//! The renderer is deterministic (no colours, ASCII only) so its output can be
//! snapshot-tested. Library code builds [`Diagnostic`]s; only the CLI prints them.

use std::fmt::Write as _;
use std::ops::Range;

/// How serious a diagnostic is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Severity {
    /// The library cannot be used.
    Error,
    /// Suspicious but usable.
    Warning,
}

impl Severity {
    /// `error` or `warning`.
    pub fn label(self) -> &'static str {
        match self {
            Severity::Error => "error",
            Severity::Warning => "warning",
        }
    }
}

/// A source text with a display name and a line index.
#[derive(Clone, Debug)]
pub struct SourceFile {
    /// Name shown in ` --> name:line:col` (usually the path as given).
    pub name: String,
    /// The full text.
    pub text: String,
    line_starts: Vec<usize>,
}

impl SourceFile {
    /// Index `text` under `name`.
    pub fn new(name: impl Into<String>, text: impl Into<String>) -> SourceFile {
        let text = text.into();
        let mut line_starts = vec![0];
        for (i, b) in text.bytes().enumerate() {
            if b == b'\n' {
                line_starts.push(i + 1);
            }
        }
        SourceFile {
            name: name.into(),
            text,
            line_starts,
        }
    }

    /// 1-based line and 1-based column (in characters) of byte offset `pos`
    /// (clamped to the text; a position inside a multi-byte character counts as
    /// that character).
    pub fn line_col(&self, pos: usize) -> (usize, usize) {
        let pos = pos.min(self.text.len());
        let line = match self.line_starts.binary_search(&pos) {
            Ok(i) => i,
            Err(i) => i - 1,
        };
        let start = self.line_starts[line];
        let col = self.text[start..floor_char_boundary(&self.text, pos)]
            .chars()
            .count();
        (line + 1, col + 1)
    }

    /// Byte offset of 1-based `line`, 1-based character `col` (clamped).
    pub fn offset(&self, line: usize, col: usize) -> usize {
        if line == 0 || self.line_starts.is_empty() {
            return 0;
        }
        let li = (line - 1).min(self.line_starts.len() - 1);
        let start = self.line_starts[li];
        let end = self.line_end(li);
        let mut off = start;
        for (n, (i, _)) in self.text[start..end].char_indices().enumerate() {
            if n + 1 == col {
                return start + i;
            }
            off = start + i;
        }
        if col <= 1 {
            start
        } else {
            // Past the end of the line: point at its end.
            let _ = off;
            end
        }
    }

    /// The text of 0-based line `li` without its newline.
    fn line_text(&self, li: usize) -> &str {
        let start = self.line_starts[li];
        let end = self.line_end(li);
        &self.text[start..end]
    }

    fn line_end(&self, li: usize) -> usize {
        let mut end = self
            .line_starts
            .get(li + 1)
            .map(|&s| s - 1)
            .unwrap_or(self.text.len());
        if end > self.line_starts[li] && self.text.as_bytes().get(end - 1) == Some(&b'\r') {
            end -= 1;
        }
        end
    }
}

fn floor_char_boundary(s: &str, mut i: usize) -> usize {
    i = i.min(s.len());
    while i > 0 && !s.is_char_boundary(i) {
        i -= 1;
    }
    i
}

/// One located message.
#[derive(Clone, Debug, PartialEq)]
pub struct Diagnostic {
    /// Error or warning.
    pub severity: Severity,
    /// Stable code, e.g. `E0102` (see [`crate::library::LibraryError::code`] and
    /// [`crate::compile::CompileError::code`]).
    pub code: &'static str,
    /// The headline.
    pub message: String,
    /// Display name of the file it is about.
    pub file: String,
    /// Byte range in the file, if the problem has a location.
    pub span: Option<Range<usize>>,
    /// Short text printed next to the carets.
    pub label: Option<String>,
    /// `= help:` lines (what to do).
    pub help: Vec<String>,
    /// `= note:` lines (context).
    pub notes: Vec<String>,
}

impl Diagnostic {
    /// An error with a headline, not yet located.
    pub fn error(code: &'static str, message: impl Into<String>) -> Diagnostic {
        Diagnostic {
            severity: Severity::Error,
            code,
            message: message.into(),
            file: String::new(),
            span: None,
            label: None,
            help: Vec::new(),
            notes: Vec::new(),
        }
    }

    /// A warning with a headline, not yet located.
    pub fn warning(code: &'static str, message: impl Into<String>) -> Diagnostic {
        Diagnostic {
            severity: Severity::Warning,
            ..Diagnostic::error(code, message)
        }
    }

    /// Set the file and byte range.
    pub fn at(mut self, file: &str, span: Option<Range<usize>>) -> Diagnostic {
        self.file = file.to_string();
        self.span = span;
        self
    }

    /// Set the caret label.
    pub fn with_label(mut self, label: impl Into<String>) -> Diagnostic {
        self.label = Some(label.into());
        self
    }

    /// Add a help line.
    pub fn with_help(mut self, help: impl Into<String>) -> Diagnostic {
        self.help.push(help.into());
        self
    }

    /// Add a note line.
    pub fn with_note(mut self, note: impl Into<String>) -> Diagnostic {
        self.notes.push(note.into());
        self
    }

    /// True for errors.
    pub fn is_error(&self) -> bool {
        self.severity == Severity::Error
    }

    /// Render like rustc against `src` (which must be the file named by
    /// [`Diagnostic::file`]; pass `None` when the text is unavailable).
    pub fn render(&self, src: Option<&SourceFile>) -> String {
        let mut out = String::new();
        let _ = writeln!(
            out,
            "{}[{}]: {}",
            self.severity.label(),
            self.code,
            self.message
        );
        let located = match (src, &self.span) {
            (Some(s), Some(sp)) => Some((s, sp.clone())),
            _ => None,
        };
        match located {
            Some((s, sp)) => {
                let (l0, c0) = s.line_col(sp.start);
                let (l1, c1) = s.line_col(sp.end.max(sp.start));
                let width = l1.to_string().len().max(l0.to_string().len());
                let pad = " ".repeat(width);
                let _ = writeln!(out, "{pad}--> {}:{l0}:{c0}", self.file);
                let _ = writeln!(out, "{pad} |");
                let line = s.line_text(l0 - 1);
                let _ = writeln!(out, "{l0:>width$} | {}", line.replace('\t', " "));
                let end_col = if l1 == l0 {
                    c1.max(c0 + 1)
                } else {
                    line.chars().count() + 1
                };
                let carets = "^".repeat((end_col - c0).max(1));
                let lead = " ".repeat(c0 - 1);
                match &self.label {
                    Some(l) => {
                        let _ = writeln!(out, "{pad} | {lead}{carets} {l}");
                    }
                    None => {
                        let _ = writeln!(out, "{pad} | {lead}{carets}");
                    }
                }
                self.write_tail(&mut out, &pad);
            }
            None => {
                if !self.file.is_empty() {
                    let _ = writeln!(out, " --> {}", self.file);
                }
                self.write_tail(&mut out, "");
            }
        }
        out
    }

    fn write_tail(&self, out: &mut String, pad: &str) {
        if !self.help.is_empty() || !self.notes.is_empty() {
            let _ = writeln!(out, "{pad} |");
        }
        for n in &self.notes {
            let _ = writeln!(out, "{pad} = note: {n}");
        }
        for h in &self.help {
            let _ = writeln!(out, "{pad} = help: {h}");
        }
    }

    /// The diagnostic as a JSON object (`file`, `line`, `col`, `end` {line, col},
    /// `severity`, `code`, `message`, `label`, `help`, `notes`); positions are 1-based
    /// and `null` when unlocated.
    pub fn to_json(&self, src: Option<&SourceFile>) -> serde_json::Value {
        let (start, end) = match (src, &self.span) {
            (Some(s), Some(sp)) => (Some(s.line_col(sp.start)), Some(s.line_col(sp.end))),
            _ => (None, None),
        };
        serde_json::json!({
            "file": self.file,
            "line": start.map(|p| p.0),
            "col": start.map(|p| p.1),
            "end": end.map(|p| serde_json::json!({"line": p.0, "col": p.1})),
            "severity": self.severity.label(),
            "code": self.code,
            "message": self.message,
            "label": self.label,
            "help": self.help,
            "notes": self.notes,
        })
    }
}

/// Edit distance (Levenshtein, on characters).
pub fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    let mut cur = vec![0; b.len() + 1];
    for (i, ca) in a.chars().enumerate() {
        cur[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let sub = prev[j] + usize::from(ca != *cb);
            cur[j + 1] = sub.min(prev[j + 1] + 1).min(cur[j] + 1);
        }
        std::mem::swap(&mut prev, &mut cur);
    }
    prev[b.len()]
}

/// The candidate closest to `name` if it is close enough to be a plausible typo
/// (edit distance at most a third of the longer name, at least 1; or a
/// case-insensitive match).
pub fn did_you_mean<'a, I>(name: &str, candidates: I) -> Option<String>
where
    I: IntoIterator<Item = &'a str>,
{
    let mut best: Option<(usize, &str)> = None;
    for c in candidates {
        if c == name {
            continue;
        }
        let d = if c.eq_ignore_ascii_case(name) {
            0
        } else {
            edit_distance(name, c)
        };
        let limit = (name.chars().count().max(c.chars().count()) / 3).max(1);
        if d <= limit && best.is_none_or(|(bd, _)| d < bd) {
            best = Some((d, c));
        }
    }
    best.map(|(_, c)| c.to_string())
}
