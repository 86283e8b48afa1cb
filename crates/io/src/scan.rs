//! Allocation-free scanning of ASCII bodies: tokens with line numbers, and number parsing
//! straight from byte slices.

use std::path::PathBuf;

use crate::error::{Error, Result};

/// Whether `b` separates tokens (ASCII whitespace, including the `\r` of CRLF files).
pub(crate) fn is_space(b: u8) -> bool {
    matches!(b, b' ' | b'\t' | b'\r' | b'\n' | 0x0b | 0x0c)
}

/// A token for an error message: lossy UTF-8, cut to a readable length so that a binary blob
/// mistaken for text does not flood the message.
pub(crate) fn show(token: &[u8]) -> String {
    const MAX_CHARS: usize = 32;
    let text = String::from_utf8_lossy(token);
    if text.chars().count() > MAX_CHARS {
        let cut: String = text.chars().take(MAX_CHARS).collect();
        format!("{cut}…")
    } else {
        text.into_owned()
    }
}

/// Parses a decimal float (`1.5`, `-2e-3`, `nan`, `inf`).
pub(crate) fn parse_f64(token: &[u8]) -> Option<f64> {
    std::str::from_utf8(token).ok()?.parse().ok()
}

/// Parses a decimal float straight to `f32`, so that a value printed from an `f32` reads back
/// bit-exact (going through `f64` could round twice).
pub(crate) fn parse_f32(token: &[u8]) -> Option<f32> {
    std::str::from_utf8(token).ok()?.parse().ok()
}

/// Parses a decimal integer with optional sign.
pub(crate) fn parse_i64(token: &[u8]) -> Option<i64> {
    std::str::from_utf8(token).ok()?.parse().ok()
}

/// The lines of `bytes` with their 1-based numbers, without the `\n` or `\r\n` terminator.
pub(crate) fn lines(bytes: &[u8]) -> impl Iterator<Item = (usize, &[u8])> {
    // A trailing newline does not start one more (empty) line.
    let body = bytes.strip_suffix(b"\n").unwrap_or(bytes);
    let empty = bytes.is_empty();
    body.split(|&b| b == b'\n')
        .filter(move |_| !empty)
        .enumerate()
        .map(|(i, line)| (i + 1, line.strip_suffix(b"\r").unwrap_or(line)))
}

/// The whitespace-separated tokens of one line.
pub(crate) fn words(line: &[u8]) -> impl Iterator<Item = &[u8]> {
    line.split(|&b| is_space(b)).filter(|t| !t.is_empty())
}

/// A cursor over whitespace-separated tokens that knows its line number, for bodies where
/// values may wrap across lines (PLY ascii, VTK, OFF).
#[derive(Debug, Clone)]
pub(crate) struct Tokens<'a> {
    bytes: &'a [u8],
    pos: usize,
    line: usize,
    comment: Option<u8>,
    name: &'a str,
}

impl<'a> Tokens<'a> {
    /// Tokens of `bytes`, whose first line is line `first_line` of the file `name`. Tokens
    /// starting with `comment` begin a comment that runs to the end of its line.
    pub(crate) fn new(
        bytes: &'a [u8],
        first_line: usize,
        comment: Option<u8>,
        name: &'a str,
    ) -> Self {
        Self { bytes, pos: 0, line: first_line, comment, name }
    }

    /// The current line number (1-based), for error messages.
    pub(crate) fn line(&self) -> usize {
        self.line
    }

    /// Bytes not yet consumed.
    pub(crate) fn remaining(&self) -> usize {
        self.bytes.len().saturating_sub(self.pos)
    }

    fn skip_space(&mut self, stop_at_newline: bool) {
        while let Some(&b) = self.bytes.get(self.pos) {
            if b == b'\n' {
                if stop_at_newline {
                    return;
                }
                // The newline that ends the input starts no line: an error at the end of
                // input points at the last line.
                if self.pos + 1 < self.bytes.len() {
                    self.line += 1;
                }
            } else if Some(b) == self.comment {
                self.skip_to_newline();
                continue;
            } else if !is_space(b) {
                return;
            }
            self.pos += 1;
        }
    }

    fn skip_to_newline(&mut self) {
        while let Some(&b) = self.bytes.get(self.pos) {
            if b == b'\n' {
                return;
            }
            self.pos += 1;
        }
    }

    fn take_token(&mut self) -> Option<&'a [u8]> {
        let start = self.pos;
        while let Some(&b) = self.bytes.get(self.pos) {
            if is_space(b) {
                break;
            }
            self.pos += 1;
        }
        let token = self.bytes.get(start..self.pos)?;
        (!token.is_empty()).then_some(token)
    }

    /// The next token, on this line or a later one; `None` at the end of input.
    pub(crate) fn next_token(&mut self) -> Option<&'a [u8]> {
        self.skip_space(false);
        self.take_token()
    }

    /// The next token on the current line; `None` when the line (or the input) ends.
    pub(crate) fn next_in_line(&mut self) -> Option<&'a [u8]> {
        self.skip_space(true);
        self.take_token()
    }

    /// Skips the rest of the current line, including its newline.
    pub(crate) fn skip_line(&mut self) {
        self.skip_to_newline();
        if self.pos < self.bytes.len() {
            self.pos += 1;
            if self.pos < self.bytes.len() {
                self.line += 1;
            }
        }
    }

    /// A parse error at the current line.
    pub(crate) fn error(&self, message: impl std::fmt::Display) -> Error {
        Error::Parse {
            path: PathBuf::from(self.name),
            message: format!("line {}: {message}", self.line),
        }
    }

    fn expect_token(&mut self, what: &str) -> Result<&'a [u8]> {
        self.next_token()
            .ok_or_else(|| self.error(format_args!("unexpected end of file, expected {what}")))
    }

    fn bad(&self, token: &[u8], what: &str) -> Error {
        self.error(format_args!("expected {what}, found `{}`", show(token)))
    }

    /// The next token as an `f32`.
    ///
    /// # Errors
    /// [`Error::Parse`] at the end of input or for a non-numeric token.
    pub(crate) fn f32(&mut self, what: &str) -> Result<f32> {
        let token = self.expect_token(what)?;
        parse_f32(token).ok_or_else(|| self.bad(token, what))
    }

    /// The next token as an integer.
    ///
    /// # Errors
    /// [`Error::Parse`] at the end of input or for a token that is not an integer.
    pub(crate) fn int(&mut self, what: &str) -> Result<i64> {
        let token = self.expect_token(what)?;
        parse_i64(token).ok_or_else(|| self.bad(token, what))
    }

    /// The next token as a non-negative count.
    ///
    /// # Errors
    /// [`Error::Parse`] at the end of input or for a token that is not a non-negative integer.
    pub(crate) fn count(&mut self, what: &str) -> Result<u64> {
        let token = self.expect_token(what)?;
        std::str::from_utf8(token)
            .ok()
            .and_then(|s| s.parse::<u64>().ok())
            .ok_or_else(|| self.bad(token, what))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_strip_crlf_and_number_from_one() {
        let v: Vec<_> = lines(b"a\r\nb\n\nc").collect();
        assert_eq!(v, vec![(1, &b"a"[..]), (2, b"b"), (3, b""), (4, b"c")]);
        assert_eq!(lines(b"a\n").count(), 1);
        assert_eq!(lines(b"").count(), 0);
    }

    #[test]
    fn tokens_track_lines_and_comments() {
        let mut t = Tokens::new(b"1 2\r\n# skip 9\n  3\n", 5, Some(b'#'), "m");
        assert_eq!(t.int("a").unwrap(), 1);
        assert_eq!(t.next_in_line(), Some(&b"2"[..]));
        assert_eq!(t.next_in_line(), None);
        assert_eq!(t.f32("c").unwrap(), 3.0);
        assert_eq!(t.line(), 7);
        let err = t.f32("x").unwrap_err().to_string();
        assert!(err.contains("line 7") && err.contains("end of file"), "{err}");
    }

    #[test]
    fn numbers_parse_without_allocation_and_reject_junk() {
        assert_eq!(parse_f32(b"-1.5e2"), Some(-150.0));
        assert!(parse_f32(b"nan").unwrap().is_nan());
        assert!(parse_f64(b"-inf").unwrap().is_infinite());
        assert_eq!(parse_f64(b"1.2.3"), None);
        assert_eq!(parse_i64(b"+7"), Some(7));
        assert_eq!(parse_i64(b"7.0"), None);
        let mut t = Tokens::new(b"abc", 1, None, "m");
        let err = t.f32("x coordinate").unwrap_err().to_string();
        assert!(err.contains("`abc`") && err.contains("x coordinate"), "{err}");
    }

    #[test]
    fn show_cuts_long_tokens() {
        assert!(show(&[b'a'; 100]).ends_with('…'));
    }
}
