//! What every line-oriented format shares: gzip, line splitting, lenient mode, truncation, and
//! field parsing with messages that say what was expected.

use std::fmt::Write as _;
use std::io::Read;
use std::str::FromStr;

use rfidbot_msgs::{Record, Time};

use crate::{Log, ReadError, ReadOptions};

/// What one line held.
pub(crate) enum Line {
    /// Records (possibly none).
    Records,
    /// A line of a kind this reader skips on purpose, counted under this name.
    Skipped(String),
}

/// Decompresses gzip input (detected by its magic bytes); a stream cut short yields what came
/// before the cut and a description of the damage.
pub(crate) fn maybe_gunzip(bytes: &[u8]) -> (std::borrow::Cow<'_, [u8]>, Option<String>) {
    if bytes.len() < 2 || bytes[0] != 0x1f || bytes[1] != 0x8b {
        return (std::borrow::Cow::Borrowed(bytes), None);
    }
    let mut out = Vec::new();
    let mut decoder = flate2::read::MultiGzDecoder::new(bytes);
    let mut buf = [0u8; 64 * 1024];
    loop {
        match decoder.read(&mut buf) {
            Ok(0) => return (out.into(), None),
            Ok(n) => out.extend_from_slice(&buf[..n]),
            Err(e) => {
                let note = format!("gzip stream damaged after {} unpacked bytes ({e})", out.len());
                return (out.into(), Some(note));
            }
        }
    }
}

/// Reads a line-oriented log: `parse` is called for every line that is not blank and not a
/// `#` comment, and pushes the records it finds.
pub(crate) fn read_lines(
    source: &str,
    bytes: &[u8],
    options: ReadOptions,
    mut parse: impl FnMut(&str, &mut Vec<Record>) -> Result<Line, String>,
) -> Result<Log, ReadError> {
    let (text, damage) = maybe_gunzip(bytes);
    let mut log = Log::default();
    log.report.damage = damage;
    let text: &[u8] = &text;
    let ends_with_newline = text.last() == Some(&b'\n');
    let pieces: Vec<&[u8]> = text.split(|&b| b == b'\n').collect();
    let count = pieces.len();
    for (index, raw) in pieces.into_iter().enumerate() {
        let line_no = index + 1;
        let last_unterminated = index + 1 == count && !ends_with_newline;
        if last_unterminated && raw.is_empty() {
            break;
        }
        let raw = raw.strip_suffix(b"\r").unwrap_or(raw);
        let line = match std::str::from_utf8(raw) {
            Ok(line) => line,
            Err(e) => {
                let message = format!("not UTF-8 text (byte {} of the line)", e.valid_up_to() + 1);
                fail(source, line_no, message, last_unterminated, options, &mut log)?;
                continue;
            }
        };
        let trimmed = line.trim();
        if trimmed.is_empty() || trimmed.starts_with('#') {
            continue;
        }
        let before = log.records.len();
        match parse(trimmed, &mut log.records) {
            Ok(line) => {
                if let Line::Skipped(what) = line {
                    log.report.skip(what);
                }
                if last_unterminated {
                    note_damage(
                        &mut log,
                        format!("line {line_no} has no line end (the file may be cut short there)"),
                    );
                }
            }
            Err(message) => {
                log.records.truncate(before);
                fail(source, line_no, message, last_unterminated, options, &mut log)?;
            }
        }
    }
    Ok(log)
}

fn fail(
    source: &str,
    line: usize,
    message: String,
    last_unterminated: bool,
    options: ReadOptions,
    log: &mut Log,
) -> Result<(), ReadError> {
    if last_unterminated {
        note_damage(log, format!("line {line} is cut short ({message})"));
        return Ok(());
    }
    let error = ReadError::Line { source_name: source.to_owned(), line, message };
    if options.lenient {
        log.report.bad += 1;
        log.report.first_bad.get_or_insert(error);
        Ok(())
    } else {
        Err(error)
    }
}

fn note_damage(log: &mut Log, note: String) {
    match &mut log.report.damage {
        Some(d) => write!(d, "; {note}").expect("writing to a String"),
        None => log.report.damage = Some(note),
    }
}

/// Whitespace-separated fields of one line, parsed in order with messages naming the field.
pub(crate) struct Fields<'a> {
    items: Vec<&'a str>,
    next: usize,
}

impl<'a> Fields<'a> {
    pub(crate) fn new(line: &'a str) -> Self {
        Fields { items: line.split_whitespace().collect(), next: 0 }
    }

    /// Fields not yet taken.
    pub(crate) fn remaining(&self) -> usize {
        self.items.len() - self.next
    }

    /// The next field as text.
    pub(crate) fn text(&mut self, what: &str) -> Result<&'a str, String> {
        let item = self.items.get(self.next).copied().ok_or_else(|| {
            format!(
                "expected {what} as field {}, but the line has only {} fields",
                self.next + 1,
                self.items.len()
            )
        })?;
        self.next += 1;
        Ok(item)
    }

    /// The next field parsed as `T`.
    pub(crate) fn parse<T: FromStr>(&mut self, what: &str) -> Result<T, String> {
        let item = self.text(what)?;
        item.parse().map_err(|_| format!("expected {what} as field {}, found {item:?}", self.next))
    }

    /// The next field as a finite float.
    pub(crate) fn float(&mut self, what: &str) -> Result<f64, String> {
        let v: f64 = self.parse(what)?;
        if v.is_finite() { Ok(v) } else { Err(format!("{what} (field {}) is not finite", self.next)) }
    }

    /// The next field as a time in decimal seconds.
    pub(crate) fn time(&mut self, what: &str) -> Result<Time, String> {
        let item = self.text(what)?;
        Time::parse_decimal(item)
            .ok_or_else(|| format!("expected {what} in seconds as field {}, found {item:?}", self.next))
    }

    /// Fails unless every field was taken.
    pub(crate) fn end(&self) -> Result<(), String> {
        if self.remaining() == 0 {
            Ok(())
        } else {
            Err(format!("{} unexpected fields after field {}", self.remaining(), self.next))
        }
    }
}

/// A time with just as many decimals as it needs (3, 6 or 9), so text logs stay exact.
pub(crate) fn exact_time(t: Time) -> String {
    let n = t.nanos();
    let places = if n % 1_000_000 == 0 {
        3
    } else if n % 1_000 == 0 {
        6
    } else {
        9
    };
    t.decimal(places).to_string()
}
