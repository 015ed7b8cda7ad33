//! The scanner's replies: `echo LF`, `status sum LF`, data lines `data sum LF`…, then an
//! empty line. Status `00` is success, `99` "continuous data follows" (MD/MS scans).

use crate::encoding::{checksum, decode};

/// Why a reply does not parse.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ReplyError {
    /// A line's checksum does not match.
    #[error("line {line} of the reply to {echo:?}: bad checksum")]
    Checksum {
        /// The reply's echo.
        echo: String,
        /// 1-based line in the reply.
        line: usize,
    },
    /// The reply has not the form its command gives it.
    #[error("reply to {echo:?}: {message}")]
    Malformed {
        /// The reply's echo.
        echo: String,
        /// What was wrong.
        message: String,
    },
    /// The scanner answered with an error status.
    #[error("{echo:?} answered with status {status}: {meaning}")]
    Status {
        /// The reply's echo.
        echo: String,
        /// The two status characters.
        status: String,
        /// What the status means for that command.
        meaning: &'static str,
    },
}

/// A reply split into lines, before interpretation.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Reply {
    /// The command echoed (for MD/MS scans, with the remaining-scan count).
    pub echo: String,
    /// The status characters (usually two), the sum removed.
    pub status: String,
    /// The lines after the status, each with its sum character still on.
    pub body: Vec<Vec<u8>>,
}

/// Splits the scanner's bytes into replies at their empty line.
#[derive(Clone, Debug, Default)]
pub struct ReplyFramer {
    buf: Vec<u8>,
    /// Replies dropped because their status line did not check.
    pub bad_replies: u64,
}

impl ReplyFramer {
    /// An empty framer.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds bytes that arrived.
    pub fn push(&mut self, bytes: &[u8]) {
        self.buf.extend_from_slice(bytes);
    }

    /// Bytes waiting for the end of their reply.
    pub fn pending(&self) -> usize {
        self.buf.len()
    }

    /// Forgets a partial reply.
    pub fn reset(&mut self) {
        self.buf.clear();
    }

    /// The next complete reply, its status line checked. A reply whose echo or status line
    /// is damaged is dropped and counted; its data lines are checked by [`Reply::scan`].
    pub fn next_reply(&mut self) -> Option<Reply> {
        loop {
            let end = self.buf.windows(2).position(|w| w == b"\n\n")?;
            let block: Vec<u8> = self.buf.drain(..end + 2).collect();
            let text = &block[..end];
            let mut lines = text.split(|&b| b == b'\n').map(|l| l.strip_suffix(b"\r").unwrap_or(l).to_vec());
            let Some(echo) = lines.next() else { continue };
            let echo = String::from_utf8_lossy(&echo).into_owned();
            let Some(status_line) = lines.next() else {
                // An echo alone: a SCIP 1.1 or garbled answer.
                self.bad_replies += 1;
                continue;
            };
            let status = match status_line.as_slice() {
                // SCIP 1.1 answers `SCIP2.0` with a one-character status and no sum.
                [s] => (*s as char).to_string(),
                [a, b, sum] if checksum(&[*a, *b]) == *sum => String::from_utf8_lossy(&[*a, *b]).into_owned(),
                _ => {
                    self.bad_replies += 1;
                    continue;
                }
            };
            return Some(Reply { echo, status, body: lines.collect() });
        }
    }
}

/// Checks a data line's sum and returns its data.
fn checked<'a>(line: &'a [u8], echo: &str, n: usize) -> Result<&'a [u8], ReplyError> {
    match line.split_last() {
        Some((&sum, data)) if checksum(data) == sum => Ok(data),
        _ => Err(ReplyError::Checksum { echo: echo.to_owned(), line: n }),
    }
}

impl Reply {
    /// Whether the status is `00`.
    pub fn ok(&self) -> bool {
        self.status == "00"
    }

    /// A status error for this reply.
    pub fn status_error(&self) -> ReplyError {
        ReplyError::Status {
            echo: self.echo.clone(),
            status: self.status.clone(),
            meaning: status_meaning(&self.echo, &self.status),
        }
    }

    /// `KEY:VALUE` lines (VV, PP, II). The sum covers `KEY:VALUE` without the `;`; some
    /// firmware includes the `;`, which is accepted too.
    pub fn info(&self) -> Result<Vec<(String, String)>, ReplyError> {
        let mut out = Vec::new();
        for (i, line) in self.body.iter().enumerate() {
            let n = i + 3;
            let malformed = |m: &str| ReplyError::Malformed {
                echo: self.echo.clone(),
                message: format!("line {n}: {m}"),
            };
            let (&sum, rest) = line.split_last().ok_or_else(|| malformed("empty"))?;
            let text = rest.strip_suffix(b";").ok_or_else(|| malformed("no `;` before the sum"))?;
            if checksum(text) != sum && checksum(rest) != sum {
                return Err(ReplyError::Checksum { echo: self.echo.clone(), line: n });
            }
            let text = std::str::from_utf8(text).map_err(|_| malformed("not ASCII"))?;
            let (k, v) = text.split_once(':').ok_or_else(|| malformed("no `:`"))?;
            out.push((k.to_owned(), v.to_owned()));
        }
        Ok(out)
    }

    /// A scan (GD/GS/MD/MS): the sensor's 4-character timestamp, then data lines of up to 64
    /// characters each with a sum, decoded `chars` characters a value.
    pub fn scan(&self, chars: usize) -> Result<(u32, Vec<u32>), ReplyError> {
        let malformed = |m: String| ReplyError::Malformed { echo: self.echo.clone(), message: m };
        let (ts_line, data_lines) =
            self.body.split_first().ok_or_else(|| malformed("no timestamp line".into()))?;
        let ts = checked(ts_line, &self.echo, 3)?;
        if ts.len() != 4 {
            return Err(malformed(format!("a timestamp of {} characters", ts.len())));
        }
        let timestamp = decode(ts).ok_or_else(|| malformed("timestamp characters out of range".into()))?;
        let mut data = Vec::with_capacity(data_lines.len() * 64);
        for (i, line) in data_lines.iter().enumerate() {
            let d = checked(line, &self.echo, i + 4)?;
            if d.len() > 64 {
                return Err(malformed(format!(
                    "data line {} has {} characters (at most 64)",
                    i + 4,
                    d.len()
                )));
            }
            data.extend_from_slice(d);
        }
        if data.len() % chars != 0 {
            return Err(malformed(format!(
                "{} data characters are not whole {chars}-character values",
                data.len()
            )));
        }
        let values = data
            .chunks(chars)
            .map(|c| decode(c).ok_or_else(|| malformed("data characters out of range".into())))
            .collect::<Result<Vec<u32>, _>>()?;
        Ok((timestamp, values))
    }
}

/// What a status means for the command it answers (SCIP 2.0 §3.2).
pub fn status_meaning(echo: &str, status: &str) -> &'static str {
    let cmd = echo.get(..2).unwrap_or("");
    match (cmd, status) {
        (_, "00") => "success",
        ("MD" | "MS", "99") => "scan data follows",
        ("GD" | "GS" | "MD" | "MS", "01") => "start step is not a number",
        ("GD" | "GS" | "MD" | "MS", "02") => "end step is not a number",
        ("GD" | "GS" | "MD" | "MS", "03") => "cluster count is not a number",
        ("GD" | "GS" | "MD" | "MS", "04") => "end step out of range",
        ("GD" | "GS" | "MD" | "MS", "05") => "end step before start step",
        ("MD" | "MS", "06") => "scan interval is not a number",
        ("MD" | "MS", "07") => "scan count is not a number",
        ("GD" | "GS", "10") => "the laser is off (send BM first)",
        ("MD" | "MS", "98") => "resumed after a hardware problem",
        ("GD" | "GS" | "MD" | "MS", s) if s.as_bytes().first().is_some_and(|c| (b'5'..=b'9').contains(c)) => {
            "hardware trouble"
        }
        ("BM", "01") => "the laser cannot be lit (malfunction)",
        ("BM", "02") => "the laser is already on",
        ("SS", "01") | ("SS", "02") => "invalid bit rate",
        ("SS", "03") => "already at that bit rate",
        ("SS", "04") => "not compatible with this sensor",
        ("HS", "01") => "parameter error",
        ("HS", "02") => "already in that mode",
        ("HS", "03") => "incompatible with the current mode",
        ("TM", "01") => "invalid control code",
        ("TM", "02") => "already in time adjustment mode",
        ("TM", "03") => "not in time adjustment mode (send TM0 first)",
        ("TM", "04") => "the laser is on",
        ("SC", "0E") => "already in SCIP 2.0",
        (_, "0A") => "unable to create transmission data",
        (_, "0B") => "buffer shortage",
        (_, "0C") => "parameter error",
        (_, "0D") | (_, "0E") => "undefined command",
        (_, "0F") => "insufficient parameters",
        (_, "0G") => "string longer than 16 characters",
        (_, "0H") => "invalid characters in the string",
        (_, "0I") => "the sensor is updating its firmware",
        (_, "0M") => "unstable scanner condition",
        _ => "unknown status",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_spec_vectors() {
        let mut f = ReplyFramer::new();
        f.push(b"GD0384038600\n00P\n4SAF>\n0?X0GL1DhW\n\n");
        let r = f.next_reply().unwrap();
        assert_eq!((r.echo.as_str(), r.status.as_str()), ("GD0384038600", "00"));
        assert_eq!(r.scan(3), Ok((0x123456, vec![1000, 1500, 5432])));
        f.push(b"GS0384038600\n00P\n4SAF>\n?XGLnPX\n\n");
        assert_eq!(f.next_reply().unwrap().scan(2), Ok((0x123456, vec![1000, 1500, 4000])));
        f.push(b"MD0384038600002\n00P\n\nMD0384038600001\n99b\n4SAF>\n0?X0GL1DhW\n\n");
        let ack = f.next_reply().unwrap();
        assert!(ack.ok() && ack.body.is_empty());
        let scan = f.next_reply().unwrap();
        assert_eq!((scan.echo.as_str(), scan.status.as_str()), ("MD0384038600001", "99"));
        assert_eq!(scan.scan(3).unwrap().1, vec![1000, 1500, 5432]);
    }

    #[test]
    fn info_lines_with_and_without_the_semicolon_in_the_sum() {
        let mut f = ReplyFramer::new();
        f.push(b"PP\n00P\nDMIN:20;4\nAMAX:725;o\nSCAN:600;e\n\n");
        let info = f.next_reply().unwrap().info().unwrap();
        assert_eq!(info[0], ("DMIN".into(), "20".into()));
        assert_eq!(info[2], ("SCAN".into(), "600".into()));
        // Sum including the `;` (firmware variance): DMIN:20; sums to ...
        let with_semicolon = checksum(b"DMIN:20;");
        let mut f = ReplyFramer::new();
        f.push(&[b"PP\n00P\nDMIN:20;".as_slice(), &[with_semicolon], b"\n\n"].concat());
        assert!(f.next_reply().unwrap().info().is_ok());
    }

    #[test]
    fn damaged_lines_are_errors_not_panics() {
        let mut f = ReplyFramer::new();
        f.push(b"GD0384038600\n00P\n4SAF>\n0?X0GL1DhX\n\n");
        assert!(matches!(f.next_reply().unwrap().scan(3), Err(ReplyError::Checksum { line: 4, .. })));
        f.push(b"GD0384038600\n00Q\n4SAF>\n\n");
        assert!(f.next_reply().is_none());
        assert_eq!(f.bad_replies, 1);
    }

    #[test]
    fn statuses_say_what_they_mean() {
        assert_eq!(status_meaning("GD0044072500", "10"), "the laser is off (send BM first)");
        assert_eq!(status_meaning("BM", "02"), "the laser is already on");
        assert_eq!(status_meaning("XX", "0E"), "undefined command");
    }
}
