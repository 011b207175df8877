//! Source locations for deserialized values.
//!
//! serde/RON reports no spans for values, so the loader scans the RON text for string
//! and number literals (skipping comments and char literals) before deserializing.
//! [`Spanned`] values pick their literal from that list while serde visits the input
//! in source order: a string takes the next string literal with the same content, a
//! number the next number literal with the same value after the last located value.

use serde::{Deserialize, Deserializer};
use std::cell::RefCell;
use std::ops::Range;

/// A deserialized value with the byte range of its literal in the source (including
/// quotes for strings), when it could be located.
#[derive(Clone, Debug, PartialEq)]
pub struct Spanned<T> {
    /// The value.
    pub value: T,
    /// Where it is written.
    pub span: Option<Range<usize>>,
    /// For strings without escapes: the byte range of the content, so that an offset
    /// inside the string maps to `content.start + offset` in the file.
    pub content: Option<Range<usize>>,
}

impl<T> Spanned<T> {
    /// A value with no location (built in code, or a default).
    pub fn unlocated(value: T) -> Spanned<T> {
        Spanned {
            value,
            span: None,
            content: None,
        }
    }
}

impl Spanned<String> {
    /// The string.
    pub fn as_str(&self) -> &str {
        &self.value
    }
    /// The file range of bytes `rel` of the string's content: exact when the literal
    /// has no escapes, else the whole literal.
    pub fn sub_span(&self, rel: Range<usize>) -> Option<Range<usize>> {
        match &self.content {
            Some(c) if rel.end <= c.len() => Some(c.start + rel.start..c.start + rel.end),
            _ => self.span.clone(),
        }
    }
}

impl std::ops::Deref for Spanned<String> {
    type Target = str;
    fn deref(&self) -> &str {
        &self.value
    }
}

impl<T: std::fmt::Display> std::fmt::Display for Spanned<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.value.fmt(f)
    }
}

/// One literal found in the source.
#[derive(Clone, Debug, PartialEq)]
pub struct Literal {
    /// Its unescaped content (strings) or spelling (numbers).
    pub text: String,
    /// Byte range of the whole literal.
    pub span: Range<usize>,
    /// Byte range of the content when it maps byte-for-byte onto the source (no
    /// escapes); `None` otherwise.
    pub raw_content: Option<Range<usize>>,
}

/// String and number literals of a RON text, in source order.
#[derive(Clone, Debug, Default)]
pub struct Literals {
    /// String literals.
    pub strings: Vec<Literal>,
    /// Number literals.
    pub numbers: Vec<(f64, Range<usize>)>,
}

thread_local! {
    static CURSOR: RefCell<Option<Cursor>> = const { RefCell::new(None) };
}

struct Cursor {
    lits: Literals,
    next_str: usize,
    pos: usize,
}

/// Run `f` (a deserialization of the text `lits` was scanned from) with `lits` as
/// the span source for [`Spanned`] values; restores the previous state afterwards.
pub fn with_literals<R>(lits: Literals, f: impl FnOnce() -> R) -> R {
    let prev = CURSOR.with(|c| {
        c.borrow_mut().replace(Cursor {
            lits,
            next_str: 0,
            pos: 0,
        })
    });
    struct Restore(Option<Option<Cursor>>);
    impl Drop for Restore {
        fn drop(&mut self) {
            let p = self.0.take().flatten();
            CURSOR.with(|c| *c.borrow_mut() = p);
        }
    }
    let _restore = Restore(Some(prev));
    f()
}

fn locate_string(value: &str) -> Option<(Range<usize>, Option<Range<usize>>)> {
    CURSOR.with(|c| {
        let mut c = c.borrow_mut();
        let cur = c.as_mut()?;
        let idx =
            (cur.next_str..cur.lits.strings.len()).find(|&i| cur.lits.strings[i].text == value)?;
        cur.next_str = idx + 1;
        let lit = &cur.lits.strings[idx];
        let (span, raw) = (lit.span.clone(), lit.raw_content.clone());
        cur.pos = span.end;
        Some((span, raw))
    })
}

fn locate_number(value: f64) -> Option<Range<usize>> {
    CURSOR.with(|c| {
        let mut c = c.borrow_mut();
        let cur = c.as_mut()?;
        let pos = cur.pos;
        let found = cur
            .lits
            .numbers
            .iter()
            .find(|(v, s)| {
                s.start >= pos && (*v == value || (v - value).abs() <= 1e-12 * value.abs())
            })?
            .1
            .clone();
        cur.pos = found.end;
        // Keep string order consistent: skip string literals before this number.
        while cur.next_str < cur.lits.strings.len()
            && cur.lits.strings[cur.next_str].span.start < found.start
        {
            cur.next_str += 1;
        }
        Some(found)
    })
}

impl<'de> Deserialize<'de> for Spanned<String> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let value = String::deserialize(d)?;
        let (span, content) = match locate_string(&value) {
            Some((s, c)) => (Some(s), c),
            None => (None, None),
        };
        Ok(Spanned {
            value,
            span,
            content,
        })
    }
}

impl<'de> Deserialize<'de> for Spanned<usize> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let value = usize::deserialize(d)?;
        let span = locate_number(value as f64);
        Ok(Spanned {
            value,
            span,
            content: None,
        })
    }
}

impl<'de> Deserialize<'de> for Spanned<f64> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let value = f64::deserialize(d)?;
        let span = locate_number(value);
        Ok(Spanned {
            value,
            span,
            content: None,
        })
    }
}

/// Scan a RON text for string and number literals (comments, identifiers and char
/// literals are skipped). Never fails: malformed input yields what could be found.
pub fn scan_literals(src: &str) -> Literals {
    let b = src.as_bytes();
    let n = b.len();
    let mut i = 0;
    let mut out = Literals::default();
    while i < n {
        let c = b[i];
        if c == b'/' && i + 1 < n && b[i + 1] == b'/' {
            while i < n && b[i] != b'\n' {
                i += 1;
            }
        } else if c == b'/' && i + 1 < n && b[i + 1] == b'*' {
            let mut depth = 1usize;
            i += 2;
            while i < n && depth > 0 {
                if b[i] == b'/' && i + 1 < n && b[i + 1] == b'*' {
                    depth += 1;
                    i += 2;
                } else if b[i] == b'*' && i + 1 < n && b[i + 1] == b'/' {
                    depth -= 1;
                    i += 2;
                } else {
                    i += 1;
                }
            }
        } else if c == b'"' {
            let start = i;
            i += 1;
            let mut text = String::new();
            let mut escaped = false;
            let content_start = i;
            let mut closed = false;
            while i < n {
                let ch = b[i];
                if ch == b'"' {
                    closed = true;
                    break;
                }
                if ch == b'\\' && i + 1 < n {
                    escaped = true;
                    let e = b[i + 1];
                    i += 2;
                    match e {
                        b'n' => text.push('\n'),
                        b't' => text.push('\t'),
                        b'r' => text.push('\r'),
                        b'0' => text.push('\0'),
                        b'\\' => text.push('\\'),
                        b'"' => text.push('"'),
                        b'\'' => text.push('\''),
                        // \u{XXXX}
                        b'u' if i < n && b[i] == b'{' => {
                            let s = i + 1;
                            while i < n && b[i] != b'}' {
                                i += 1;
                            }
                            if let Some(ch) = src
                                .get(s..i.min(n))
                                .and_then(|h| u32::from_str_radix(h, 16).ok())
                                .and_then(char::from_u32)
                            {
                                text.push(ch);
                            }
                            i += 1;
                        }
                        b'x' => {
                            if let Some(v) = src
                                .get(i..(i + 2).min(n))
                                .and_then(|h| u8::from_str_radix(h, 16).ok())
                            {
                                text.push(v as char);
                            }
                            i += 2;
                        }
                        b'\n' => {
                            // line continuation: skip leading whitespace
                            while i < n
                                && (b[i] == b' ' || b[i] == b'\t' || b[i] == b'\n' || b[i] == b'\r')
                            {
                                i += 1;
                            }
                        }
                        _ => {}
                    }
                    continue;
                }
                // push one UTF-8 char
                let ch_len = utf8_len(ch);
                if let Some(s) = src.get(i..(i + ch_len).min(n)) {
                    text.push_str(s);
                }
                i += ch_len;
            }
            let end = (i + 1).min(n);
            let raw = (!escaped && closed).then_some(content_start..i);
            i = end;
            out.strings.push(Literal {
                text,
                span: start..end,
                raw_content: raw,
            });
        } else if c == b'r'
            && i + 1 < n
            && (b[i + 1] == b'"' || b[i + 1] == b'#')
            && !prev_is_ident(b, i)
        {
            // raw string r#"..."#
            let start = i;
            let mut j = i + 1;
            let mut hashes = 0;
            while j < n && b[j] == b'#' {
                hashes += 1;
                j += 1;
            }
            if j < n && b[j] == b'"' {
                let content_start = j + 1;
                let mut k = content_start;
                let mut end_content = n;
                let mut end = n;
                while k < n {
                    if b[k] == b'"' && (k + 1..k + 1 + hashes).all(|h| h < n && b[h] == b'#') {
                        end_content = k;
                        end = k + 1 + hashes;
                        break;
                    }
                    k += 1;
                }
                let text = src
                    .get(content_start..end_content)
                    .unwrap_or("")
                    .to_string();
                out.strings.push(Literal {
                    text,
                    span: start..end,
                    raw_content: Some(content_start..end_content),
                });
                i = end;
            } else {
                i = j;
            }
        } else if c == b'\'' {
            // char literal 'x' or '\n' (skip); lone quotes are skipped too
            let mut j = i + 1;
            if j < n && b[j] == b'\\' {
                j += 2;
            } else {
                j += utf8_len(b.get(j).copied().unwrap_or(b' '));
            }
            while j < n && j < i + 12 && b[j] != b'\'' {
                j += 1;
            }
            i = (j + 1).min(n).max(i + 1);
        } else if (c.is_ascii_digit()
            || ((c == b'-' || c == b'+' || c == b'.') && i + 1 < n && b[i + 1].is_ascii_digit()))
            && !prev_is_ident(b, i)
        {
            let start = i;
            i += 1;
            while i < n {
                let d = b[i];
                let exp_sign = (d == b'-' || d == b'+') && matches!(b[i - 1], b'e' | b'E');
                if d.is_ascii_alphanumeric() || d == b'.' || d == b'_' || exp_sign {
                    i += 1;
                } else {
                    break;
                }
            }
            let spelled: String = src[start..i].chars().filter(|&c| c != '_').collect();
            if let Ok(v) = spelled.parse::<f64>() {
                out.numbers.push((v, start..i));
            }
        } else if c.is_ascii_alphabetic() || c == b'_' {
            while i < n && (b[i].is_ascii_alphanumeric() || b[i] == b'_') {
                i += 1;
            }
        } else {
            i += utf8_len(c);
        }
    }
    out
}

fn prev_is_ident(b: &[u8], i: usize) -> bool {
    i > 0 && (b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_')
}

fn utf8_len(first: u8) -> usize {
    match first {
        0x00..=0x7f => 1,
        0xc0..=0xdf => 2,
        0xe0..=0xef => 3,
        0xf0..=0xf7 => 4,
        _ => 1,
    }
}

/// Maximum bracket nesting depth of a RON text (outside strings and comments), and
/// the byte offset of the first bracket that reaches `limit + 1`, if any.
pub fn nesting_depth(src: &str, limit: usize) -> (usize, Option<usize>) {
    let b = src.as_bytes();
    let n = b.len();
    let mut depth = 0usize;
    let mut max = 0usize;
    let mut first_over = None;
    let mut i = 0;
    while i < n {
        match b[i] {
            b'/' if i + 1 < n && b[i + 1] == b'/' => {
                while i < n && b[i] != b'\n' {
                    i += 1;
                }
                continue;
            }
            b'/' if i + 1 < n && b[i + 1] == b'*' => {
                let mut d = 1usize;
                i += 2;
                while i < n && d > 0 {
                    if b[i] == b'/' && i + 1 < n && b[i + 1] == b'*' {
                        d += 1;
                        i += 2;
                    } else if b[i] == b'*' && i + 1 < n && b[i + 1] == b'/' {
                        d -= 1;
                        i += 2;
                    } else {
                        i += 1;
                    }
                }
                continue;
            }
            b'"' => {
                i += 1;
                while i < n && b[i] != b'"' {
                    if b[i] == b'\\' {
                        i += 1;
                    }
                    i += 1;
                }
            }
            b'(' | b'[' | b'{' => {
                depth += 1;
                if depth > max {
                    max = depth;
                }
                if depth > limit && first_over.is_none() {
                    first_over = Some(i);
                }
            }
            b')' | b']' | b'}' => depth = depth.saturating_sub(1),
            _ => {}
        }
        i += 1;
    }
    (max, first_over)
}
