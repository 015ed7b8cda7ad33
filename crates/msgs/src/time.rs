//! One clock for everything a run records.

use std::fmt;

use serde::{Deserialize, Serialize};

/// A point in time: nanoseconds since the Unix epoch (or since the logger started, for logs
/// that carry relative time, such as some CARMEN logs).
///
/// Integer nanoseconds keep conversions between text logs and MCAP exact: a decimal timestamp
/// with up to nine fraction digits survives any round trip unchanged.
#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Time(i64);

impl Time {
    /// The epoch itself.
    pub const ZERO: Time = Time(0);

    /// From nanoseconds since the epoch.
    pub const fn from_nanos(nanos: i64) -> Self {
        Time(nanos)
    }

    /// Nanoseconds since the epoch.
    pub const fn nanos(self) -> i64 {
        self.0
    }

    /// From (possibly fractional) seconds, rounded to the nearest nanosecond.
    pub fn from_secs_f64(secs: f64) -> Self {
        Time((secs * 1e9).round() as i64)
    }

    /// Seconds since the epoch (loses precision below ~0.2 µs for present-day times).
    pub fn as_secs_f64(self) -> f64 {
        self.0 as f64 * 1e-9
    }

    /// Seconds from `earlier` to `self` (negative when `earlier` is later).
    pub fn secs_since(self, earlier: Time) -> f64 {
        (self.0 - earlier.0) as f64 * 1e-9
    }

    /// This time moved by `secs` seconds.
    pub fn add_secs(self, secs: f64) -> Time {
        Time(self.0 + (secs * 1e9).round() as i64)
    }

    /// Parses a decimal number of seconds exactly (`1245349416.451`, `-0.5`, `+12`); more than
    /// nine fraction digits are rounded; exponent forms (`1e9`) go through `f64`.
    pub fn parse_decimal(text: &str) -> Option<Time> {
        let (negative, body) = match text.as_bytes().first()? {
            b'-' => (true, &text[1..]),
            b'+' => (false, &text[1..]),
            _ => (false, text),
        };
        if body.contains(['e', 'E']) {
            let secs: f64 = text.parse().ok()?;
            return secs.is_finite().then(|| Time::from_secs_f64(secs));
        }
        let (int_part, frac_part) = body.split_once('.').unwrap_or((body, ""));
        if int_part.is_empty() && frac_part.is_empty() {
            return None;
        }
        let digits = |s: &str| s.bytes().all(|b| b.is_ascii_digit());
        if !digits(int_part) || !digits(frac_part) {
            return None;
        }
        let secs: i128 = if int_part.is_empty() { 0 } else { int_part.parse().ok()? };
        let mut frac: i128 = 0;
        for (i, b) in frac_part.bytes().take(9).enumerate() {
            frac += i128::from(b - b'0') * 10i128.pow(8 - i as u32);
        }
        if frac_part.as_bytes().get(9).is_some_and(|&b| b >= b'5') {
            frac += 1;
        }
        let nanos = secs.checked_mul(1_000_000_000)?.checked_add(frac)?;
        i64::try_from(if negative { -nanos } else { nanos }).ok().map(Time)
    }

    /// Formats as decimal seconds with `places` fraction digits (0–9), rounding half away from
    /// zero: `Time::from_nanos(1_500_000_000).decimal(3)` shows `1.500`.
    pub fn decimal(self, places: u32) -> Decimal {
        Decimal { time: self, places: places.min(9) }
    }
}

/// A [`Time`] shown as decimal seconds; see [`Time::decimal`].
#[derive(Clone, Copy, Debug)]
pub struct Decimal {
    time: Time,
    places: u32,
}

impl fmt::Display for Decimal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let unit = 10i128.pow(9 - self.places);
        let nanos = i128::from(self.time.0);
        let magnitude = nanos.abs();
        let rounded = (magnitude + unit / 2) / unit;
        let scale = 10i128.pow(self.places);
        let sign = if nanos < 0 && rounded != 0 { "-" } else { "" };
        if self.places == 0 {
            write!(f, "{sign}{rounded}")
        } else {
            let width = self.places as usize;
            write!(f, "{sign}{}.{:0width$}", rounded / scale, rounded % scale)
        }
    }
}

impl fmt::Debug for Time {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Time({})", self.decimal(9))
    }
}

impl fmt::Display for Time {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.decimal(9))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn parses_report_timestamps_exactly() {
        let t = Time::parse_decimal("1245349416.451").unwrap();
        assert_eq!(t.nanos(), 1_245_349_416_451_000_000);
        assert_eq!(t.decimal(3).to_string(), "1245349416.451");
        assert_eq!(Time::parse_decimal("0.000246").unwrap().nanos(), 246_000);
        assert_eq!(Time::parse_decimal("-1.5").unwrap().nanos(), -1_500_000_000);
        assert_eq!(Time::parse_decimal("+2").unwrap().nanos(), 2_000_000_000);
        assert_eq!(Time::parse_decimal(".5").unwrap().nanos(), 500_000_000);
        assert_eq!(Time::parse_decimal("1e3").unwrap().nanos(), 1_000_000_000_000);
        assert_eq!(Time::parse_decimal("0.1234567896").unwrap().nanos(), 123_456_790);
    }

    #[test]
    fn rejects_non_numbers() {
        for bad in ["", "-", ".", "abc", "1.2.3", "1,5", "12a", "1e", "nan", "inf"] {
            assert_eq!(Time::parse_decimal(bad), None, "{bad:?}");
        }
        assert_eq!(Time::parse_decimal("99999999999999999999"), None);
    }

    #[test]
    fn rounds_when_shown() {
        let t = Time::from_nanos(1_999_600_000);
        assert_eq!(t.decimal(3).to_string(), "2.000");
        assert_eq!(t.decimal(0).to_string(), "2");
        assert_eq!(Time::from_nanos(-400_000).decimal(3).to_string(), "0.000");
        assert_eq!(Time::from_nanos(-1_500_000).decimal(3).to_string(), "-0.002");
    }

    proptest! {
        #[test]
        fn decimal_round_trips(nanos in any::<i64>()) {
            let t = Time::from_nanos(nanos);
            prop_assert_eq!(Time::parse_decimal(&t.decimal(9).to_string()), Some(t));
        }

        #[test]
        fn parse_never_panics(s in "\\PC{0,24}") {
            let _ = Time::parse_decimal(&s);
        }
    }
}
