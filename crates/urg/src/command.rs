//! SCIP 2.0 commands: two letters, parameters, an optional `;string`, then LF (CR and CRLF
//! are accepted too).

/// A command to the scanner.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Command {
    /// Switch a SCIP 1.1 sensor to SCIP 2.0.
    Scip20,
    /// Version information.
    Vv,
    /// Parameters (DMIN, DMAX, ARES, AMIN, AMAX, AFRT, SCAN).
    Pp,
    /// Status information.
    Ii,
    /// Laser on.
    Bm,
    /// Laser off; stops MD/MS.
    Qt,
    /// Reset.
    Rs,
    /// Serial bit rate.
    Ss(u32),
    /// High sensitivity on or off.
    Hs(bool),
    /// Time adjustment: 0 enter, 1 read the 4-char time, 2 leave.
    Tm(u8),
    /// One scan: `GD` (3-char values) or `GS` (2-char).
    Get {
        /// 3-char encoding (GD) rather than 2-char (GS).
        three: bool,
        /// First step.
        start: u16,
        /// Last step.
        end: u16,
        /// Steps merged into one value (0 and 1: none).
        cluster: u8,
    },
    /// Continuous scans: `MD` (3-char) or `MS` (2-char).
    Measure {
        /// 3-char encoding (MD) rather than 2-char (MS).
        three: bool,
        /// First step.
        start: u16,
        /// Last step.
        end: u16,
        /// Steps merged into one value.
        cluster: u8,
        /// Scans skipped between those sent (0–9).
        interval: u8,
        /// Scans to send (0: until QT).
        count: u8,
    },
}

impl Command {
    /// The command's text without the terminator (what the scanner echoes).
    pub fn text(&self) -> String {
        match self {
            Command::Scip20 => "SCIP2.0".into(),
            Command::Vv => "VV".into(),
            Command::Pp => "PP".into(),
            Command::Ii => "II".into(),
            Command::Bm => "BM".into(),
            Command::Qt => "QT".into(),
            Command::Rs => "RS".into(),
            Command::Ss(b) => format!("SS{b:06}"),
            Command::Hs(on) => format!("HS{}", u8::from(*on)),
            Command::Tm(c) => format!("TM{c}"),
            Command::Get { three, start, end, cluster } => {
                format!("{}{start:04}{end:04}{cluster:02}", if *three { "GD" } else { "GS" })
            }
            Command::Measure { three, start, end, cluster, interval, count } => {
                format!(
                    "{}{start:04}{end:04}{cluster:02}{interval:01}{count:02}",
                    if *three { "MD" } else { "MS" }
                )
            }
        }
    }

    /// The bytes to send.
    pub fn encode(&self) -> Vec<u8> {
        let mut v = self.text().into_bytes();
        v.push(b'\n');
        v
    }
}

/// Why a command line is not a command (the status the scanner answers with).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ParseError {
    /// Not a command this scanner knows (`0E`).
    Undefined,
    /// A parameter is missing or not a number: the status to answer with (`01`–`07`, `0C`).
    BadParameter(&'static str),
    /// The string after `;` is too long (`0G`) or has characters outside `[A-Za-z0-9 ._+@]`
    /// (`0H`).
    BadString(&'static str),
}

fn digits(s: &str, n: usize) -> Option<u32> {
    (s.len() >= n && s.as_bytes()[..n].iter().all(u8::is_ascii_digit)).then(|| s[..n].parse().ok()).flatten()
}

/// Parses one command line (without its terminator); returns the command and its `;string`.
pub fn parse(line: &str) -> Result<(Command, Option<String>), ParseError> {
    let (body, string) = match line.split_once(';') {
        Some((b, s)) => {
            if s.len() > 16 {
                return Err(ParseError::BadString("0G"));
            }
            if !s.chars().all(|c| c.is_ascii_alphanumeric() || " ._+@".contains(c)) {
                return Err(ParseError::BadString("0H"));
            }
            (b, Some(s.to_owned()))
        }
        None => (line, None),
    };
    let cmd = match body.get(..2) {
        _ if body == "SCIP2.0" => Command::Scip20,
        Some("VV") if body.len() == 2 => Command::Vv,
        Some("PP") if body.len() == 2 => Command::Pp,
        Some("II") if body.len() == 2 => Command::Ii,
        Some("BM") if body.len() == 2 => Command::Bm,
        Some("QT") if body.len() == 2 => Command::Qt,
        Some("RS") if body.len() == 2 => Command::Rs,
        Some("SS") => Command::Ss(
            digits(&body[2..], 6).filter(|_| body.len() == 8).ok_or(ParseError::BadParameter("0C"))?,
        ),
        Some("HS") => match &body[2..] {
            "0" => Command::Hs(false),
            "1" => Command::Hs(true),
            _ => return Err(ParseError::BadParameter("0C")),
        },
        Some("TM") => match &body[2..] {
            c @ ("0" | "1" | "2") => Command::Tm(c.as_bytes()[0] - b'0'),
            _ => return Err(ParseError::BadParameter("0C")),
        },
        Some(c @ ("GD" | "GS")) => {
            let p = &body[2..];
            let start = digits(p, 4).ok_or(ParseError::BadParameter("01"))?;
            let end = digits(p.get(4..).unwrap_or(""), 4).ok_or(ParseError::BadParameter("02"))?;
            let cluster = digits(p.get(8..).unwrap_or(""), 2).ok_or(ParseError::BadParameter("03"))?;
            if p.len() != 10 {
                return Err(ParseError::BadParameter("0C"));
            }
            Command::Get { three: c == "GD", start: start as u16, end: end as u16, cluster: cluster as u8 }
        }
        Some(c @ ("MD" | "MS")) => {
            let p = &body[2..];
            let start = digits(p, 4).ok_or(ParseError::BadParameter("01"))?;
            let end = digits(p.get(4..).unwrap_or(""), 4).ok_or(ParseError::BadParameter("02"))?;
            let cluster = digits(p.get(8..).unwrap_or(""), 2).ok_or(ParseError::BadParameter("03"))?;
            let interval = digits(p.get(10..).unwrap_or(""), 1).ok_or(ParseError::BadParameter("06"))?;
            let count = digits(p.get(11..).unwrap_or(""), 2).ok_or(ParseError::BadParameter("07"))?;
            if p.len() != 13 {
                return Err(ParseError::BadParameter("0C"));
            }
            Command::Measure {
                three: c == "MD",
                start: start as u16,
                end: end as u16,
                cluster: cluster as u8,
                interval: interval as u8,
                count: count as u8,
            }
        }
        _ => return Err(ParseError::Undefined),
    };
    Ok((cmd, string))
}

/// Splits the host's bytes into command lines at LF, CR or CR LF.
#[derive(Clone, Debug, Default)]
pub struct LineSplitter {
    buf: Vec<u8>,
    last_was_cr: bool,
}

impl LineSplitter {
    /// An empty splitter.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds bytes; returns the complete lines.
    pub fn push(&mut self, bytes: &[u8]) -> Vec<String> {
        let mut lines = Vec::new();
        for &b in bytes {
            match b {
                b'\n' if self.last_was_cr => {}
                b'\n' | b'\r' => {
                    lines.push(String::from_utf8_lossy(&std::mem::take(&mut self.buf)).into_owned())
                }
                _ => self.buf.push(b),
            }
            self.last_was_cr = b == b'\r';
        }
        lines
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn encodes_the_commands() {
        assert_eq!(Command::Get { three: true, start: 384, end: 386, cluster: 0 }.text(), "GD0384038600");
        let md = Command::Measure { three: true, start: 384, end: 386, cluster: 0, interval: 0, count: 2 };
        assert_eq!(md.text(), "MD0384038600002");
        assert_eq!(Command::Ss(115_200).text(), "SS115200");
        assert_eq!(parse("MD0384038600002"), Ok((md, None)));
        assert_eq!(parse("VV;hello"), Ok((Command::Vv, Some("hello".into()))));
    }

    #[test]
    fn bad_commands_get_their_status() {
        assert_eq!(parse("XX"), Err(ParseError::Undefined));
        assert_eq!(parse("GDabcd038600"), Err(ParseError::BadParameter("01")));
        assert_eq!(parse("GD0384zz8600"), Err(ParseError::BadParameter("02")));
        assert_eq!(parse("MD03840386000x2"), Err(ParseError::BadParameter("07")));
        assert_eq!(parse("VV;12345678901234567"), Err(ParseError::BadString("0G")));
        assert_eq!(parse("VV;a*b"), Err(ParseError::BadString("0H")));
    }

    #[test]
    fn splits_lf_cr_and_crlf() {
        let mut s = LineSplitter::new();
        assert_eq!(s.push(b"VV\nPP\rII\r\nBM"), vec!["VV", "PP", "II"]);
        assert_eq!(s.push(b"\n"), vec!["BM"]);
    }
}
