//! Player 2.x text logs (`writelog` driver), as the 2009 report §III.D shows them:
//! `<time> <host> <robot> <interface> <index> <type> <subtype> <data...>`.
//!
//! Read: `laser` type 1 subtype 1 (scan) and subtype 2 (scan with pose), `position2d` type 1
//! subtype 1 (state: `x y yaw [vx vy vyaw [stall]]`). Everything else is skipped and counted.
//! Index 0 maps to `/scan` and `/odom`; index N > 0 to `/scanN` and `/odomN`.

use std::fmt::Write as _;

use rfidbot_msgs::{LaserScan, Message, Odometry, Pose2, Record, topics};

use crate::text::{Fields, Line, exact_time, read_lines};
use crate::{Log, ReadError, ReadOptions, WriteReport};

/// The host and robot (port) fields written into every line, as in the report's examples.
const HOST: &str = "16777343";
const ROBOT: &str = "6665";

pub(crate) fn read(source: &str, bytes: &[u8], options: ReadOptions) -> Result<Log, ReadError> {
    read_lines(source, bytes, options, parse_line)
}

fn topic(base: &str, index: u32) -> String {
    if index == 0 { base.to_owned() } else { format!("{base}{index}") }
}

fn topic_index(topic: &str, base: &str) -> Option<u32> {
    let rest = topic.strip_prefix(base)?;
    if rest.is_empty() { Some(0) } else { rest.parse().ok().filter(|&i| i > 0) }
}

fn parse_line(line: &str, out: &mut Vec<Record>) -> Result<Line, String> {
    let mut f = Fields::new(line);
    let time = f.time("the time")?;
    f.text("the host")?;
    f.text("the robot (port)")?;
    let interface = f.text("the interface name")?;
    let index: u32 = f.parse("the device index")?;
    let kind: u32 = f.parse("the message type")?;
    let subtype: u32 = f.parse("the message subtype")?;
    match (interface, kind, subtype) {
        ("laser", 1, 1 | 2) => {
            f.parse::<u32>("the scan id")?;
            let pose = if subtype == 2 {
                Some(Pose2::new(
                    f.float("the scan pose x")?,
                    f.float("the scan pose y")?,
                    f.float("the scan pose yaw")?,
                ))
            } else {
                None
            };
            let angle_min = f.float("the minimum angle")?;
            f.float("the maximum angle")?;
            let angle_increment = f.float("the angular resolution")?;
            let range_max = f.float("the maximum range")? as f32;
            let count: usize = f.parse("the number of readings")?;
            if f.remaining() != 2 * count {
                return Err(format!(
                    "the scan says {count} readings (range and intensity each), but {} fields follow",
                    f.remaining()
                ));
            }
            let mut ranges = Vec::with_capacity(count);
            let mut intensities = Vec::with_capacity(count);
            for _ in 0..count {
                ranges.push(f.float("a range")? as f32);
                intensities.push(f.float("an intensity")? as f32);
            }
            let scan = LaserScan {
                angle_min,
                angle_increment,
                range_min: 0.0,
                range_max,
                ranges,
                intensities: Some(intensities),
                odom: None,
                pose,
            };
            out.push(Record::new(time, topic(topics::SCAN, index), Message::Scan(scan)));
            Ok(Line::Records)
        }
        ("position2d", 1, 1) => {
            let pose = Pose2::new(f.float("x")?, f.float("y")?, f.float("yaw")?);
            let mut odom = Odometry { pose, ..Default::default() };
            if f.remaining() > 0 {
                odom.vx = f.float("the x velocity")?;
                odom.vy = f.float("the y velocity")?;
                odom.omega = f.float("the yaw velocity")?;
                if f.remaining() > 0 {
                    odom.stall = f.parse::<u8>("the stall flag")? != 0;
                }
            }
            f.end()?;
            out.push(Record::new(time, topic(topics::ODOM, index), Message::Odometry(odom)));
            Ok(Line::Records)
        }
        _ => Ok(Line::Skipped(format!("player {interface} type {kind} subtype {subtype}"))),
    }
}

pub(crate) fn write(records: &[Record], out: &mut String) -> WriteReport {
    let mut report = WriteReport::default();
    let mut scan_id = 0u32;
    for record in records {
        let t = exact_time(record.time);
        match &record.message {
            Message::Scan(scan) if topic_index(&record.topic, topics::SCAN).is_some() => {
                let index = topic_index(&record.topic, topics::SCAN).unwrap_or(0);
                let subtype = if scan.pose.is_some() { 2 } else { 1 };
                write!(out, "{t} {HOST} {ROBOT} laser {index:02} 001 {subtype:03} {:04}", scan_id % 10_000)
                    .expect("writing to a String");
                if let Some(p) = scan.pose {
                    write!(out, " {:+} {:+} {:+}", p.x, p.y, p.theta).expect("writing to a String");
                }
                write!(
                    out,
                    " {:+} {:+} {:+} {:+} {:04}",
                    scan.angle_min,
                    scan.angle_max(),
                    scan.angle_increment,
                    scan.range_max,
                    scan.ranges.len()
                )
                .expect("writing to a String");
                for (i, r) in scan.ranges.iter().enumerate() {
                    let intensity = scan.intensities.as_ref().and_then(|v| v.get(i)).copied().unwrap_or(0.0);
                    write!(out, " {r} {intensity}").expect("writing to a String");
                }
                out.push('\n');
                scan_id += 1;
                report.written += 1;
            }
            Message::Odometry(o) if topic_index(&record.topic, topics::ODOM).is_some() => {
                let index = topic_index(&record.topic, topics::ODOM).unwrap_or(0);
                let p = o.pose;
                writeln!(
                    out,
                    "{t} {HOST} {ROBOT} position2d {index:02} 001 001 {:+} {:+} {:+} {:+} {:+} {:+} {}",
                    p.x,
                    p.y,
                    p.theta,
                    o.vx,
                    o.vy,
                    o.omega,
                    u8::from(o.stall)
                )
                .expect("writing to a String");
                report.written += 1;
            }
            _ => report.cannot_hold(&record.topic),
        }
    }
    report
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The two example lines of the 2009 report, §III.D (the laser line completed to its 181
    /// readings).
    const POSITION: &str = "1245349416.451 16777343 6665 position2d 00 001 001 +01.155 -00.971 -1.736";

    fn laser_line() -> String {
        let mut line = String::from(
            "1245349397.275 16777343 6665 laser 00 001 001 0000 -1.5708 +1.5708 +0.01745329 +5.6000 0181",
        );
        line.push_str(" 1.264 0 1.264 0 0.938 0 0.939 0");
        for _ in 4..181 {
            line.push_str(" 2.500 0");
        }
        line
    }

    #[test]
    fn reads_the_reports_position_line() {
        let log = read("report", POSITION.as_bytes(), ReadOptions::default()).unwrap();
        assert_eq!(log.records.len(), 1);
        let r = &log.records[0];
        assert_eq!(r.time.nanos(), 1_245_349_416_451_000_000);
        assert_eq!(r.topic, "/odom");
        let Message::Odometry(o) = &r.message else { panic!("not odometry: {r:?}") };
        assert_eq!(o.pose, Pose2::new(1.155, -0.971, -1.736));
    }

    #[test]
    #[allow(clippy::approx_constant, reason = "-1.5708 is the value printed in the report's line")]
    fn reads_the_reports_laser_line() {
        let log = read("report", laser_line().as_bytes(), ReadOptions::default()).unwrap();
        let Message::Scan(s) = &log.records[0].message else { panic!() };
        assert_eq!(log.records[0].time.nanos(), 1_245_349_397_275_000_000);
        assert_eq!(s.angle_min, -1.5708);
        assert_eq!(s.angle_increment, 0.01745329);
        assert_eq!(s.range_max, 5.6);
        assert_eq!(s.ranges.len(), 181);
        assert_eq!(&s.ranges[..4], &[1.264, 1.264, 0.938, 0.939]);
        assert!((s.angle_max() - 1.5708).abs() < 1e-4);
    }

    #[test]
    fn counts_other_interfaces() {
        let text = format!("{POSITION}\n1245349416.5 16777343 6665 camera 00 001 001 abc\n");
        let log = read("x", text.as_bytes(), ReadOptions::default()).unwrap();
        assert_eq!(log.records.len(), 1);
        assert_eq!(log.report.skipped["player camera type 1 subtype 1"], 1);
    }

    #[test]
    fn names_the_line_and_field() {
        let text = format!("{POSITION}\n1245349416.5 16777343 6665 position2d 00 001 001 +1.0 abc 0\n");
        let err = read("run.log", text.as_bytes(), ReadOptions::default()).unwrap_err().to_string();
        assert_eq!(err, "run.log:2: expected y as field 9, found \"abc\"");
        let log = read("run.log", text.as_bytes(), ReadOptions { lenient: true, ..ReadOptions::default() })
            .unwrap();
        assert_eq!((log.records.len(), log.report.bad), (1, 1));
    }

    #[test]
    fn wrong_reading_count_is_an_error() {
        let line = "1.0 1 1 laser 00 001 001 0000 -1.5 1.5 0.5 5.6 0003 1.0 0 2.0 0\n";
        let err = read("x", line.as_bytes(), ReadOptions::default()).unwrap_err().to_string();
        assert!(err.contains("says 3 readings"), "{err}");
    }

    #[test]
    fn a_line_cut_short_is_damage_not_error() {
        let line = laser_line();
        let text = format!("{POSITION}\n{}", &line[..line.len() / 2]);
        let log = read("x", text.as_bytes(), ReadOptions::default()).unwrap();
        assert_eq!(log.records.len(), 1);
        assert!(log.report.damage.as_deref().unwrap().starts_with("line 2 is cut short"));
    }

    #[test]
    fn writes_what_it_reads() {
        let text = format!("{POSITION}\n{}\n", laser_line());
        let log = read("x", text.as_bytes(), ReadOptions::default()).unwrap();
        let mut out = String::new();
        let report = write(&log.records, &mut out);
        assert_eq!(report.written, 2);
        let again = read("y", out.as_bytes(), ReadOptions::default()).unwrap();
        let mut expected = log.records.clone();
        let Message::Odometry(o) = &mut expected[0].message else { panic!() };
        o.stall = false;
        assert_eq!(again.records, expected);
    }
}
