//! CARMEN logs (`.clf`, `.log`, optionally gzipped).
//!
//! Read: `FLASER`/`RLASER` (180 readings over 180° at 1°, no field of view in the line),
//! `ROBOTLASER1` (its own angles and remissions), `ODOM`, `TRUEPOS`. `PARAM`, `SYNC`, `NEFF`
//! and any other message are skipped and counted. The record time is the `ipc_timestamp`.
//!
//! `FLASER` lines carry no maximum range; the SICK LMS these logs come from saturates at
//! 81.83 m ("no return"), so scans read from them have `range_max` = 81.83 and readings at or
//! beyond it count as invalid.

use std::f64::consts::{FRAC_PI_2, PI};
use std::fmt::Write as _;

use rfidbot_msgs::{LaserScan, Message, Odometry, Pose2, PoseStamped, Record, Time, topics};

use crate::text::{Fields, Line, exact_time, read_lines};
use crate::{Log, ReadError, ReadOptions, WriteReport};

/// The saturation range of the SICK LMS in CARMEN `FLASER` logs, metres.
pub(crate) const FLASER_RANGE_MAX: f32 = 81.83;
const HOST: &str = "rfidbot";

pub(crate) fn read(source: &str, bytes: &[u8], options: ReadOptions) -> Result<Log, ReadError> {
    read_lines(source, bytes, options, parse_line)
}

fn pose(f: &mut Fields<'_>, what: &str) -> Result<Pose2, String> {
    Ok(Pose2::new(
        f.float(&format!("{what} x"))?,
        f.float(&format!("{what} y"))?,
        f.float(&format!("{what} theta"))?,
    ))
}

/// `ipc_timestamp ipc_hostname [logger_timestamp]`, returning the ipc timestamp.
fn trailer(f: &mut Fields<'_>) -> Result<Time, String> {
    let time = f.time("the ipc timestamp")?;
    f.text("the ipc hostname")?;
    if f.remaining() > 0 {
        f.time("the logger timestamp")?;
    }
    f.end()?;
    Ok(time)
}

fn ranges(f: &mut Fields<'_>, count: usize) -> Result<Vec<f32>, String> {
    (0..count).map(|_| f.float("a range").map(|r| r as f32)).collect()
}

fn parse_line(line: &str, out: &mut Vec<Record>) -> Result<Line, String> {
    let mut f = Fields::new(line);
    let kind = f.text("the message name")?;
    match kind {
        "FLASER" | "RLASER" => {
            let count: usize = f.parse("the number of readings")?;
            if f.remaining() < count + 8 {
                return Err(format!(
                    "{kind} says {count} readings, then 6 pose fields and a timestamp, but only {} fields follow",
                    f.remaining()
                ));
            }
            let ranges = ranges(&mut f, count)?;
            let laser_pose = pose(&mut f, "the laser pose")?;
            let odom = pose(&mut f, "the odometry pose")?;
            let time = trailer(&mut f)?;
            let (angle_min, angle_increment) = flaser_angles(count);
            let scan = LaserScan {
                angle_min,
                angle_increment,
                range_min: 0.0,
                range_max: FLASER_RANGE_MAX,
                ranges,
                intensities: None,
                odom: Some(odom),
                pose: Some(laser_pose),
            };
            let topic = if kind == "FLASER" { topics::SCAN } else { topics::REAR_SCAN };
            out.push(Record::new(time, topic, Message::Scan(scan)));
        }
        "ROBOTLASER1" => {
            f.text("the laser type")?;
            let angle_min = f.float("the start angle")?;
            f.float("the field of view")?;
            let angle_increment = f.float("the angular resolution")?;
            let range_max = f.float("the maximum range")? as f32;
            f.float("the accuracy")?;
            f.text("the remission mode")?;
            let count: usize = f.parse("the number of readings")?;
            if f.remaining() < count {
                return Err(format!(
                    "ROBOTLASER1 says {count} readings, but {} fields follow",
                    f.remaining()
                ));
            }
            let ranges = ranges(&mut f, count)?;
            let remission_count: usize = f.parse("the number of remissions")?;
            if f.remaining() < remission_count {
                return Err(format!(
                    "ROBOTLASER1 says {remission_count} remissions, but {} fields follow",
                    f.remaining()
                ));
            }
            let remissions = (0..remission_count)
                .map(|_| f.float("a remission").map(|r| r as f32))
                .collect::<Result<Vec<_>, _>>()?;
            let laser_pose = pose(&mut f, "the laser pose")?;
            let robot_pose = pose(&mut f, "the robot pose")?;
            for what in
                ["the laser tv", "the laser rv", "the forward safety distance", "the side safety distance"]
            {
                f.float(what)?;
            }
            f.float("the turn axis")?;
            let time = trailer(&mut f)?;
            let scan = LaserScan {
                angle_min,
                angle_increment,
                range_min: 0.0,
                range_max,
                ranges,
                intensities: (remission_count > 0).then_some(remissions),
                odom: Some(robot_pose),
                pose: Some(laser_pose),
            };
            out.push(Record::new(time, topics::SCAN, Message::Scan(scan)));
        }
        "ODOM" => {
            let pose = pose(&mut f, "the odometry")?;
            let vx = f.float("the translational velocity")?;
            let omega = f.float("the rotational velocity")?;
            f.float("the acceleration")?;
            let time = trailer(&mut f)?;
            let odom = Odometry { pose, vx, vy: 0.0, omega, stall: false };
            out.push(Record::new(time, topics::ODOM, Message::Odometry(odom)));
        }
        "TRUEPOS" => {
            let truth = pose(&mut f, "the true pose")?;
            pose(&mut f, "the odometry pose")?;
            let time = trailer(&mut f)?;
            let msg = Message::Pose(PoseStamped { frame_id: "world".into(), pose: truth });
            out.push(Record::new(time, topics::GROUND_TRUTH_POSE, msg));
        }
        other => return Ok(Line::Skipped(format!("carmen {other}"))),
    }
    Ok(Line::Records)
}

/// FLASER's implied geometry: `count` readings spread over 180°, centred ahead.
fn flaser_angles(count: usize) -> (f64, f64) {
    if count == 180 || count < 2 { (-FRAC_PI_2, PI / 180.0) } else { (-FRAC_PI_2, PI / (count - 1) as f64) }
}

fn is_flaser_shaped(scan: &LaserScan) -> bool {
    let (min, inc) = flaser_angles(scan.ranges.len());
    scan.intensities.is_none()
        && scan.angle_min == min
        && scan.angle_increment == inc
        && scan.range_min == 0.0
        && scan.range_max == FLASER_RANGE_MAX
}

pub(crate) fn write(records: &[Record], out: &mut String) -> WriteReport {
    let mut report = WriteReport::default();
    let mut last_odom = Pose2::default();
    // A scan's laser pose, when it has none of its own: the odometry moved by the laser's
    // mount, as CARMEN's loggers write it (so the mount survives the conversion).
    let mount = crate::laser_mount(records).unwrap_or_default();
    for record in records {
        let t = exact_time(record.time);
        match (&record.message, record.topic.as_str()) {
            (Message::Odometry(o), topics::ODOM) => {
                let p = o.pose;
                writeln!(out, "ODOM {} {} {} {} {} 0 {t} {HOST} {t}", p.x, p.y, p.theta, o.vx, o.omega)
                    .expect("writing to a String");
                last_odom = p;
            }
            (Message::Scan(scan), topic @ (topics::SCAN | topics::REAR_SCAN)) => {
                let odom = scan.odom.unwrap_or(last_odom);
                let laser = scan.pose.unwrap_or_else(|| odom.compose(&mount));
                if is_flaser_shaped(scan) {
                    let name = if topic == topics::SCAN { "FLASER" } else { "RLASER" };
                    write!(out, "{name} {}", scan.ranges.len()).expect("writing to a String");
                    for r in &scan.ranges {
                        write!(out, " {r}").expect("writing to a String");
                    }
                } else if topic == topics::SCAN {
                    let fov = scan.angle_increment * scan.ranges.len().saturating_sub(1) as f64;
                    write!(
                        out,
                        "ROBOTLASER1 0 {} {fov} {} {} 0.01 0 {}",
                        scan.angle_min,
                        scan.angle_increment,
                        scan.range_max,
                        scan.ranges.len()
                    )
                    .expect("writing to a String");
                    for r in &scan.ranges {
                        write!(out, " {r}").expect("writing to a String");
                    }
                    let remissions = scan.intensities.as_deref().unwrap_or(&[]);
                    write!(out, " {}", remissions.len()).expect("writing to a String");
                    for r in remissions {
                        write!(out, " {r}").expect("writing to a String");
                    }
                } else {
                    report.cannot_hold(topic);
                    continue;
                }
                write!(out, " {} {} {} {} {} {}", laser.x, laser.y, laser.theta, odom.x, odom.y, odom.theta)
                    .expect("writing to a String");
                if !is_flaser_shaped(scan) {
                    out.push_str(" 0 0 0 0 0");
                }
                writeln!(out, " {t} {HOST} {t}").expect("writing to a String");
            }
            (Message::Pose(p), topics::GROUND_TRUTH_POSE) => {
                let q = p.pose;
                writeln!(
                    out,
                    "TRUEPOS {} {} {} {} {} {} {t} {HOST} {t}",
                    q.x, q.y, q.theta, last_odom.x, last_odom.y, last_odom.theta
                )
                .expect("writing to a String");
            }
            _ => {
                report.cannot_hold(&record.topic);
                continue;
            }
        }
        report.written += 1;
    }
    report
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_flaser_and_odom() {
        let mut line = String::from("FLASER 180");
        for i in 0..180 {
            write!(line, " {}", 1.0 + i as f32 / 100.0).unwrap();
        }
        line.push_str(" 1.5 2.5 0.1 1.4 2.4 0.2 976052890.244000 drift 976052890.244000\n");
        line.push_str("ODOM 0.116123 -0.037516 -0.554472 0 0 0 976052892.442300 drift 976052892.442300\n");
        line.push_str("PARAM robot_frontlaser_offset 0.0 nohost 0\n");
        let log = read("x.clf", line.as_bytes(), ReadOptions::default()).unwrap();
        assert_eq!(log.records.len(), 2);
        let Message::Scan(s) = &log.records[0].message else { panic!() };
        assert_eq!(s.ranges.len(), 180);
        assert_eq!(s.ranges[1], 1.01);
        assert_eq!(s.odom, Some(Pose2::new(1.4, 2.4, 0.2)));
        assert_eq!(s.pose, Some(Pose2::new(1.5, 2.5, 0.1)));
        assert_eq!(log.records[0].time.nanos(), 976_052_890_244_000_000);
        let Message::Odometry(o) = &log.records[1].message else { panic!() };
        assert_eq!(o.pose.theta, -0.554472);
        assert_eq!(log.report.skipped["carmen PARAM"], 1);
    }

    #[test]
    fn reads_robotlaser1() {
        let line = "ROBOTLASER1 0 -1.5 3.0 1.5 30.0 0.01 0 3 1.0 2.0 3.0 3 10 20 30 \
                    1 2 0.5 0.9 1.9 0.4 0 0 0 0 0 12.5 host 12.6\n";
        let log = read("x", line.as_bytes(), ReadOptions::default()).unwrap();
        let Message::Scan(s) = &log.records[0].message else { panic!() };
        assert_eq!((s.angle_min, s.angle_increment, s.range_max), (-1.5, 1.5, 30.0));
        assert_eq!(s.intensities.as_deref(), Some(&[10.0, 20.0, 30.0][..]));
        assert_eq!(s.odom, Some(Pose2::new(0.9, 1.9, 0.4)));
        assert_eq!(log.records[0].time.nanos(), 12_500_000_000);
    }

    #[test]
    fn a_scan_without_a_laser_pose_is_written_with_the_odometry_moved_by_the_mount() {
        let scan = LaserScan {
            angle_min: -FRAC_PI_2,
            angle_increment: PI / 179.0,
            range_min: 0.0,
            range_max: FLASER_RANGE_MAX,
            ranges: vec![2.0; 180],
            intensities: None,
            odom: Some(Pose2::new(1.0, 2.0, FRAC_PI_2)),
            pose: None,
        };
        let mount = rfidbot_msgs::Transform {
            parent: "base_link".into(),
            child: "laser".into(),
            pose: Pose2::new(0.13, 0.0, 0.0),
        };
        let records = vec![
            Record::new(Time::from_secs_f64(1.0), topics::TF, Message::Transform(mount)),
            Record::new(Time::from_secs_f64(2.0), topics::SCAN, Message::Scan(scan)),
        ];
        let mut text = String::new();
        write(&records, &mut text);
        let log = read("x.clf", text.as_bytes(), ReadOptions::default()).unwrap();
        let Some(Message::Scan(s)) =
            log.records.iter().map(|r| &r.message).find(|m| matches!(m, Message::Scan(_)))
        else {
            panic!("{text}")
        };
        let laser = s.pose.expect("FLASER has a laser pose");
        // Facing +y, the laser is 0.13 m up from the robot.
        assert!((laser.x - 1.0).abs() < 1e-9 && (laser.y - 2.13).abs() < 1e-9, "{laser:?}");
        assert_eq!(s.odom, Some(Pose2::new(1.0, 2.0, FRAC_PI_2)));
    }

    #[test]
    fn short_flaser_names_the_line() {
        let text = "ODOM 0 0 0 0 0 0 1.0 h 1.0\nFLASER 180 1 2 3 0 0 0 0 0 0 1.0 h 1.0\n";
        let err = read("log.clf", text.as_bytes(), ReadOptions::default()).unwrap_err().to_string();
        assert!(err.starts_with("log.clf:2: FLASER says 180 readings"), "{err}");
    }
}
