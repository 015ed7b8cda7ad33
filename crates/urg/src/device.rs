//! A simulated Hokuyo scanner: the sensor's side of SCIP 2.0, pure. It answers every command
//! of [`crate::command::Command`] as the specification shows (with the exact echo, status and
//! sums, and the 64-character data lines), and streams MD/MS scans from a source of readings.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::command::{Command, LineSplitter, ParseError, parse};
use crate::encoding::{checksum, encode};
use crate::params::Params;

/// Faults the simulated scanner can inject.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Faults {
    /// Probability that a data line of a scan carries a wrong sum.
    pub bad_sum_rate: f64,
    /// Probability that a data line of a scan is left out.
    pub drop_line_rate: f64,
    /// After this many scans, send none for `stall_scans` scans.
    pub stall_after: Option<u64>,
    /// How many scans a stall lasts.
    pub stall_scans: u64,
}

#[derive(Clone, Debug)]
struct Measuring {
    three: bool,
    start: u32,
    end: u32,
    cluster: u32,
    interval: u32,
    /// Scans still to send; `None` for endless.
    remaining: Option<u32>,
    echo_prefix: String,
    string: Option<String>,
    skipped: u32,
}

/// The simulated scanner.
#[derive(Debug)]
pub struct SimulatedScanner {
    params: Params,
    laser_on: bool,
    high_sensitivity: bool,
    time_adjust: bool,
    splitter: LineSplitter,
    measuring: Option<Measuring>,
    scans_sent: u64,
    faults: Faults,
    rng: ChaCha8Rng,
    serial: String,
}

fn line(out: &mut Vec<u8>, text: &[u8]) {
    out.extend_from_slice(text);
    out.push(b'\n');
}

fn status(out: &mut Vec<u8>, code: &str) {
    let c = code.as_bytes();
    out.extend_from_slice(c);
    out.push(checksum(c));
    out.push(b'\n');
}

fn info(out: &mut Vec<u8>, kv: &str) {
    out.extend_from_slice(kv.as_bytes());
    out.push(b';');
    out.push(checksum(kv.as_bytes()));
    out.push(b'\n');
}

impl SimulatedScanner {
    /// A scanner with these parameters, laser off.
    pub fn new(params: Params, faults: Faults, seed: u64) -> Self {
        SimulatedScanner {
            params,
            laser_on: false,
            high_sensitivity: false,
            time_adjust: false,
            splitter: LineSplitter::new(),
            measuring: None,
            scans_sent: 0,
            faults,
            rng: ChaCha8Rng::seed_from_u64(seed),
            serial: "H0000001".into(),
        }
    }

    /// Its parameters.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// Whether MD/MS scans are being sent.
    pub fn is_measuring(&self) -> bool {
        self.measuring.is_some()
    }

    /// Bytes from the host; `now_ms` is the sensor's clock. `read` gives a full scan of
    /// readings (mm, with error codes) from AMIN to AMAX. Returns the bytes to send back.
    pub fn receive(&mut self, bytes: &[u8], now_ms: u32, read: &mut dyn FnMut() -> Vec<u32>) -> Vec<u8> {
        let mut out = Vec::new();
        for text in self.splitter.push(bytes) {
            self.answer(&text, now_ms, read, &mut out);
        }
        out
    }

    fn answer(&mut self, text: &str, now_ms: u32, read: &mut dyn FnMut() -> Vec<u32>, out: &mut Vec<u8>) {
        if text.is_empty() {
            return;
        }
        line(out, text.as_bytes());
        let (cmd, string) = match parse(text) {
            Ok(c) => c,
            Err(ParseError::Undefined) => return self.end(out, "0E"),
            Err(ParseError::BadParameter(code) | ParseError::BadString(code)) => return self.end(out, code),
        };
        let _ = string;
        let p = self.params.clone();
        match cmd {
            Command::Scip20 => self.end(out, "0E"),
            Command::Vv => {
                status(out, "00");
                for kv in [
                    "VEND:Hokuyo Automatic Co.,Ltd.".to_string(),
                    format!("PROD:SOKUIKI Sensor {}", p.model),
                    "FIRM:3.4.03(17/Dec./2007)".into(),
                    "PROT:SCIP 2.0".into(),
                    format!("SERI:{}", self.serial),
                ] {
                    info(out, &kv);
                }
                out.push(b'\n');
            }
            Command::Pp => {
                status(out, "00");
                for kv in p.info_lines() {
                    info(out, &kv);
                }
                out.push(b'\n');
            }
            Command::Ii => {
                status(out, "00");
                for kv in [
                    format!("MODL:{}", p.model),
                    format!("LASR:{}", if self.laser_on { "ON" } else { "OFF" }),
                    format!("SCSP:Initial({}[rpm])", p.scan_rpm),
                    format!(
                        "MESM:{}",
                        if self.high_sensitivity {
                            "High Sensitivity Mode"
                        } else {
                            "Measuring by Normal Mode"
                        }
                    ),
                    "SBPS:USB only".into(),
                    format!("TIME:{:06X}", now_ms & 0xFF_FFFF),
                    "STAT:Sensor works well.".into(),
                ] {
                    info(out, &kv);
                }
                out.push(b'\n');
            }
            Command::Bm => {
                let code = if self.laser_on { "02" } else { "00" };
                self.laser_on = true;
                self.end(out, code);
            }
            Command::Qt => {
                self.laser_on = false;
                self.measuring = None;
                self.end(out, "00");
            }
            Command::Rs => {
                self.laser_on = false;
                self.measuring = None;
                self.time_adjust = false;
                self.high_sensitivity = false;
                self.end(out, "00");
            }
            Command::Ss(_) => self.end(out, "00"),
            Command::Hs(on) => {
                let code = if self.high_sensitivity == on { "02" } else { "00" };
                self.high_sensitivity = on;
                self.end(out, code);
            }
            Command::Tm(0) => {
                let code = if self.time_adjust {
                    "02"
                } else if self.laser_on {
                    "04"
                } else {
                    "00"
                };
                self.time_adjust |= code == "00";
                self.end(out, code);
            }
            Command::Tm(1) if self.time_adjust => {
                status(out, "00");
                let mut t = Vec::new();
                encode(now_ms & 0xFF_FFFF, 4, &mut t);
                let sum = checksum(&t);
                t.push(sum);
                line(out, &t);
                out.push(b'\n');
            }
            Command::Tm(2) if self.time_adjust => {
                self.time_adjust = false;
                self.end(out, "00");
            }
            Command::Tm(_) => self.end(out, "03"),
            Command::Get { three, start, end, cluster } => {
                if let Some(code) = self.check_range(u32::from(start), u32::from(end)) {
                    return self.end(out, code);
                }
                if !self.laser_on {
                    return self.end(out, "10");
                }
                status(out, "00");
                let values = read();
                self.data(out, now_ms, &values, u32::from(start), u32::from(end), u32::from(cluster), three);
            }
            Command::Measure { three, start, end, cluster, interval, count } => {
                if let Some(code) = self.check_range(u32::from(start), u32::from(end)) {
                    return self.end(out, code);
                }
                self.end(out, "00");
                self.laser_on = true;
                let prefix =
                    format!("{}{start:04}{end:04}{cluster:02}{interval:01}", if three { "MD" } else { "MS" });
                self.measuring = Some(Measuring {
                    three,
                    start: u32::from(start),
                    end: u32::from(end),
                    cluster: u32::from(cluster),
                    interval: u32::from(interval),
                    remaining: (count > 0).then_some(u32::from(count)),
                    echo_prefix: prefix,
                    string,
                    skipped: 0,
                });
            }
        }
    }

    fn end(&mut self, out: &mut Vec<u8>, code: &str) {
        status(out, code);
        out.push(b'\n');
    }

    fn check_range(&self, start: u32, end: u32) -> Option<&'static str> {
        if end > self.params.amax || start < self.params.amin {
            Some("04")
        } else if end < start {
            Some("05")
        } else {
            None
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn data(
        &mut self,
        out: &mut Vec<u8>,
        now_ms: u32,
        values: &[u32],
        start: u32,
        end: u32,
        cluster: u32,
        three: bool,
    ) {
        let mut ts = Vec::new();
        encode(now_ms & 0xFF_FFFF, 4, &mut ts);
        let s = checksum(&ts);
        ts.push(s);
        line(out, &ts);
        let amin = self.params.amin;
        let (chars, cap) = if three { (3, 262_143) } else { (2, 4095) };
        let steps: Vec<u32> =
            (start..=end).map(|step| values.get((step - amin) as usize).copied().unwrap_or(0)).collect();
        let dmin = self.params.dmin;
        let grouped: Vec<u32> = if cluster > 1 {
            steps
                .chunks(cluster as usize)
                .map(|g| g.iter().copied().filter(|v| *v >= dmin).min().unwrap_or_else(|| g[0]))
                .collect()
        } else {
            steps
        };
        let mut encoded = Vec::with_capacity(grouped.len() * chars);
        for v in grouped {
            encode(v.min(cap), chars, &mut encoded);
        }
        for chunk in encoded.chunks(64) {
            if self.faults.drop_line_rate > 0.0 && self.rng.random::<f64>() < self.faults.drop_line_rate {
                continue;
            }
            let mut l = chunk.to_vec();
            let mut sum = checksum(chunk);
            if self.faults.bad_sum_rate > 0.0 && self.rng.random::<f64>() < self.faults.bad_sum_rate {
                sum = if sum == b'0' { b'1' } else { sum - 1 };
            }
            l.push(sum);
            line(out, &l);
        }
        out.push(b'\n');
    }

    /// Called once per scan period while measuring: the next MD/MS scan's bytes, if one is
    /// due (the scan interval skips some; a stall sends none).
    pub fn scan(&mut self, now_ms: u32, read: &mut dyn FnMut() -> Vec<u32>) -> Option<Vec<u8>> {
        let m = self.measuring.as_mut()?;
        if m.skipped < m.interval {
            m.skipped += 1;
            return None;
        }
        m.skipped = 0;
        let remaining = match m.remaining {
            Some(r) => {
                let r = r.saturating_sub(1);
                m.remaining = Some(r);
                r
            }
            None => 0,
        };
        let m = m.clone();
        self.scans_sent += 1;
        if let Some(after) = self.faults.stall_after
            && self.scans_sent > after
            && self.scans_sent <= after + self.faults.stall_scans
        {
            return None;
        }
        let mut out = Vec::new();
        let mut echo = format!("{}{remaining:02}", m.echo_prefix);
        if let Some(s) = &m.string {
            echo.push(';');
            echo.push_str(s);
        }
        line(&mut out, echo.as_bytes());
        status(&mut out, "99");
        let values = read();
        self.data(&mut out, now_ms, &values, m.start, m.end, m.cluster, m.three);
        if m.remaining == Some(0) {
            self.measuring = None;
            self.laser_on = false;
        }
        Some(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A scan where steps 384, 385, 386 read 1000, 1500, 5432 mm.
    fn reading() -> Vec<u32> {
        let mut v = vec![3000u32; 682];
        v[384 - 44] = 1000;
        v[385 - 44] = 1500;
        v[386 - 44] = 5432;
        v
    }

    #[test]
    fn answers_exactly_as_the_spec_shows() {
        let mut s = SimulatedScanner::new(Params::urg_04lx(), Faults::default(), 1);
        let mut read = reading;
        let ts = 0x123456;
        assert_eq!(s.receive(b"GD0384038600\n", ts, &mut read), b"GD0384038600\n10Q\n\n", "laser off");
        assert_eq!(s.receive(b"BM\n", ts, &mut read), b"BM\n00P\n\n");
        assert_eq!(s.receive(b"BM\n", ts, &mut read), b"BM\n02R\n\n");
        assert_eq!(s.receive(b"GD0384038600\n", ts, &mut read), b"GD0384038600\n00P\n4SAF>\n0?X0GL1DhW\n\n");
        let mut four = || {
            let mut v = reading();
            v[386 - 44] = 4000;
            v
        };
        assert_eq!(s.receive(b"GS0384038600\n", ts, &mut four), b"GS0384038600\n00P\n4SAF>\n?XGLnPX\n\n");
        assert_eq!(s.receive(b"MD0384038600002\n", ts, &mut read), b"MD0384038600002\n00P\n\n");
        assert_eq!(s.scan(ts, &mut read).unwrap(), b"MD0384038600001\n99b\n4SAF>\n0?X0GL1DhW\n\n");
        assert_eq!(s.scan(ts, &mut read).unwrap(), b"MD0384038600000\n99b\n4SAF>\n0?X0GL1DhW\n\n");
        assert!(s.scan(ts, &mut read).is_none(), "two scans were asked for");
        assert_eq!(s.receive(b"SCIP2.0\n", ts, &mut read), b"SCIP2.0\n0Ee\n\n");
        assert_eq!(s.receive(b"XX\r", ts, &mut read), b"XX\n0Ee\n\n");
        assert_eq!(s.receive(b"GD0700080000\n", ts, &mut read), b"GD0700080000\n04T\n\n");
    }

    #[test]
    fn pp_and_vv_lines() {
        let mut s = SimulatedScanner::new(Params::urg_04lx(), Faults::default(), 1);
        let pp = String::from_utf8(s.receive(b"PP\n", 0, &mut reading)).unwrap();
        for l in [
            "DMIN:20;4",
            "DMAX:5600;_",
            "ARES:1024;\\",
            "AMIN:44;7",
            "AMAX:725;o",
            "AFRT:384;6",
            "SCAN:600;e",
        ] {
            assert!(pp.contains(&format!("{l}\n")), "{l} not in {pp}");
        }
        let vv = String::from_utf8(s.receive(b"VV\n", 0, &mut reading)).unwrap();
        for l in [
            "VEND:Hokuyo Automatic Co.,Ltd.;[",
            "PROD:SOKUIKI Sensor URG-04LX;[",
            "FIRM:3.4.03(17/Dec./2007);X",
            "PROT:SCIP 2.0;N",
        ] {
            assert!(vv.contains(&format!("{l}\n")), "{l} not in {vv}");
        }
    }

    #[test]
    fn full_scans_have_64_character_lines() {
        let mut s = SimulatedScanner::new(Params::urg_04lx(), Faults::default(), 1);
        s.receive(b"MD0044072500000\n", 0, &mut reading);
        let scan = s.scan(100, &mut reading).unwrap();
        let lines: Vec<&[u8]> = scan.split(|&b| b == b'\n').collect();
        // echo, status, timestamp, 31 full lines + 1 of 62 characters (each + sum), "", "".
        assert_eq!(lines.len(), 3 + 32 + 2);
        assert!(lines[3..34].iter().all(|l| l.len() == 65));
        assert_eq!(lines[34].len(), 63);
    }
}
