//! CARMEN logs (`.clf`, `.log`, optionally gzipped).
//!
//! Read: `FLASER`/`RLASER` (no field of view in the line: from −90°, 180 or 181 readings at 1°,
//! 360 or 361 at 0.5°),
//! `ROBOTLASER1` (its own angles and remissions), `RAWLASER1`/`RAWLASER2` (the laser alone,
//! no pose: the odometry comes from `ODOM`), `ODOM`, `TRUEPOS`, and the front laser's mount
//! (`PARAM robot_frontlaser_offset`, `_side_offset`, `_angular_offset`). `SYNC`, `NEFF`, other
//! `PARAM`s and any other message are skipped and counted. The record time is the
//! `ipc_timestamp`.
//!
//! CARMEN's logger writes a `RAWLASER1` *and* a `ROBOTLASER1` for every front scan: where a
//! log has a laser's scans in lines with poses (`ROBOTLASER1`, `FLASER`; `RLASER`) and
//! without (`RAWLASER1`; `RAWLASER2`), those without are counted as skipped. The mount's
//! `PARAM`s become a `base_link → laser` transform on `/tf` only when the scans carry no laser
//! pose of their own (the poses say where the laser was).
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
    let mut state = State::default();
    let mut log = read_lines(source, bytes, options, |line, out| parse_line(line, out, &mut state))?;
    drop_raw_twins(&mut log, &state.scans);
    state.mount.apply(&mut log);
    Ok(log)
}

/// What the reader keeps across lines.
#[derive(Default)]
struct State {
    mount: MountParams,
    /// Each scan record's index and the message it came from.
    scans: Vec<(usize, &'static str)>,
}

/// Each laser's posed lines, and its line without poses.
const SOURCES: [(&[&str], &str); 2] = [(&["ROBOTLASER1", "FLASER"], "RAWLASER1"), (&["RLASER"], "RAWLASER2")];

/// CARMEN's logger writes a `RAWLASER1` and a `ROBOTLASER1` for every front scan: where a log
/// has a laser's scans both with poses and without, those without are the same scans again,
/// and are counted as skipped.
fn drop_raw_twins(log: &mut Log, scans: &[(usize, &'static str)]) {
    let mut drop = vec![false; log.records.len()];
    for (posed, raw) in SOURCES {
        let Some(best) = posed.iter().find(|k| scans.iter().any(|(_, s)| s == *k)) else { continue };
        for &(i, kind) in scans.iter().filter(|(_, kind)| *kind == raw) {
            drop[i] = true;
            log.report.skip(format!("carmen {kind} (the same scans as {best})"));
        }
    }
    let mut i = 0;
    log.records.retain(|_| {
        i += 1;
        !drop[i - 1]
    });
}

/// The front laser's mount as the log's `PARAM` lines give it.
#[derive(Default)]
struct MountParams {
    forward: Option<f64>,
    side: Option<f64>,
    angle: Option<f64>,
    lines: usize,
}

impl MountParams {
    const FORWARD: &str = "robot_frontlaser_offset";
    const SIDE: &str = "robot_frontlaser_side_offset";
    const ANGLE: &str = "robot_frontlaser_angular_offset";

    /// Reads `PARAM name value …`; false when it is not one of the mount's.
    fn read(&mut self, f: &mut Fields<'_>) -> Result<bool, String> {
        let name = f.text("the parameter name")?;
        let slot = match name {
            Self::FORWARD => &mut self.forward,
            Self::SIDE => &mut self.side,
            Self::ANGLE => &mut self.angle,
            _ => return Ok(false),
        };
        *slot = Some(f.float(&format!("the value of {name}"))?);
        self.lines += 1;
        Ok(true)
    }

    /// Adds the mount as a `/tf` transform when the scans need it (they have no laser pose),
    /// and counts its lines as skipped when they do not.
    fn apply(self, log: &mut Log) {
        if self.lines == 0 {
            return;
        }
        let unposed = log
            .records
            .iter()
            .any(|r| r.topic == topics::SCAN && matches!(&r.message, Message::Scan(s) if s.pose.is_none()));
        if !unposed {
            for _ in 0..self.lines {
                log.report.skip("carmen PARAM");
            }
            return;
        }
        let pose =
            Pose2::new(self.forward.unwrap_or(0.0), self.side.unwrap_or(0.0), self.angle.unwrap_or(0.0));
        let (parent, child) = (crate::mcap_log::BASE_FRAME.into(), crate::mcap_log::LASER_FRAME.into());
        let transform = rfidbot_msgs::Transform { parent, child, pose };
        // At the log's start (the PARAM lines' own times are the logger's, usually 0).
        let time = log.records.iter().map(|r| r.time).min().unwrap_or_default();
        log.records.insert(0, Record::new(time, topics::TF, Message::Transform(transform)));
    }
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

/// What `RAWLASER` and `ROBOTLASER1` lines begin with: the laser's geometry, its readings
/// and remissions.
struct LaserHead {
    angle_min: f64,
    angle_increment: f64,
    range_max: f32,
    ranges: Vec<f32>,
    remissions: Vec<f32>,
}

fn laser_head(f: &mut Fields<'_>, kind: &str) -> Result<LaserHead, String> {
    f.text("the laser type")?;
    let angle_min = f.float("the start angle")?;
    f.float("the field of view")?;
    let angle_increment = f.float("the angular resolution")?;
    let range_max = f.float("the maximum range")? as f32;
    f.float("the accuracy")?;
    f.text("the remission mode")?;
    let count: usize = f.parse("the number of readings")?;
    if f.remaining() < count {
        return Err(format!("{kind} says {count} readings, but {} fields follow", f.remaining()));
    }
    let ranges = ranges(f, count)?;
    let remission_count: usize = f.parse("the number of remissions")?;
    if f.remaining() < remission_count {
        return Err(format!("{kind} says {remission_count} remissions, but {} fields follow", f.remaining()));
    }
    let remissions = (0..remission_count)
        .map(|_| f.float("a remission").map(|r| r as f32))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(LaserHead { angle_min, angle_increment, range_max, ranges, remissions })
}

impl LaserHead {
    fn scan(self, odom: Option<Pose2>, pose: Option<Pose2>) -> LaserScan {
        let intensities = (!self.remissions.is_empty()).then_some(self.remissions);
        LaserScan {
            angle_min: self.angle_min,
            angle_increment: self.angle_increment,
            range_min: 0.0,
            range_max: self.range_max,
            ranges: self.ranges,
            intensities,
            odom,
            pose,
        }
    }
}

fn parse_line(line: &str, out: &mut Vec<Record>, state: &mut State) -> Result<Line, String> {
    let mut f = Fields::new(line);
    let kind = f.text("the message name")?;
    // A scan is pushed last, once its whole line has parsed: its index stays valid.
    let mut scan = |out: &mut Vec<Record>, kind: &'static str, time: Time, topic: &str, scan: LaserScan| {
        state.scans.push((out.len(), kind));
        out.push(Record::new(time, topic, Message::Scan(scan)));
    };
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
            let laser = LaserScan {
                angle_min,
                angle_increment,
                range_min: 0.0,
                range_max: FLASER_RANGE_MAX,
                ranges,
                intensities: None,
                odom: Some(odom),
                pose: Some(laser_pose),
            };
            let (kind, topic) =
                if kind == "FLASER" { ("FLASER", topics::SCAN) } else { ("RLASER", topics::REAR_SCAN) };
            scan(out, kind, time, topic, laser);
        }
        "ROBOTLASER1" => {
            let head = laser_head(&mut f, kind)?;
            let laser_pose = pose(&mut f, "the laser pose")?;
            let robot_pose = pose(&mut f, "the robot pose")?;
            for what in
                ["the laser tv", "the laser rv", "the forward safety distance", "the side safety distance"]
            {
                f.float(what)?;
            }
            f.float("the turn axis")?;
            let time = trailer(&mut f)?;
            scan(out, "ROBOTLASER1", time, topics::SCAN, head.scan(Some(robot_pose), Some(laser_pose)));
        }
        "RAWLASER1" | "RAWLASER2" => {
            let head = laser_head(&mut f, kind)?;
            let time = trailer(&mut f)?;
            let (kind, topic) = if kind == "RAWLASER1" {
                ("RAWLASER1", topics::SCAN)
            } else {
                ("RAWLASER2", topics::REAR_SCAN)
            };
            scan(out, kind, time, topic, head.scan(None, None));
        }
        "PARAM" => {
            if !state.mount.read(&mut f)? {
                return Ok(Line::Skipped("carmen PARAM".into()));
            }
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

/// FLASER's implied geometry, from −90°: `count` readings over 180°, both ends included
/// (181 at 1°, 361 at 0.5°); a multiple of 180 is the SICK's 1° or 0.5° (or 0.25°) with the
/// last beam left out, as CARMEN reads them (180 from −90° to +89°).
fn flaser_angles(count: usize) -> (f64, f64) {
    if count < 2 || count.is_multiple_of(180) {
        (-FRAC_PI_2, PI / count.max(180) as f64)
    } else {
        (-FRAC_PI_2, PI / (count - 1) as f64)
    }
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
    fn flaser_beams_are_1_or_half_a_degree_apart_as_carmen_reads_them() {
        let deg = PI / 180.0;
        for (count, increment) in
            [(180, deg), (181, deg), (360, deg / 2.0), (361, deg / 2.0), (91, 2.0 * deg)]
        {
            let (min, inc) = flaser_angles(count);
            assert_eq!(min, -FRAC_PI_2);
            assert!((inc - increment).abs() < 1e-15, "{count} readings: {inc} rad apart");
        }
        assert_eq!(flaser_angles(0), flaser_angles(180));
        assert_eq!(flaser_angles(1), flaser_angles(180));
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

    /// A logtools-style log: the laser alone, the odometry apart, the mount in `PARAM`s.
    const RAW: &str = "PARAM robot_frontlaser_offset 0.12 nohost 0\n\
        PARAM robot_frontlaser_side_offset -0.02 nohost 0\n\
        PARAM robot_frontlaser_angular_offset 0.05 nohost 0\n\
        PARAM robot_rearlaser_offset 0.0 nohost 0\n\
        ODOM 1 2 0.5 0 0 0 100.0 h 0.0\n\
        RAWLASER1 0 -1.5 3.0 0.0175 80.95 0.05 0 3 1.5 2.5 3.5 0 100.05 h 0.05\n\
        RAWLASER2 0 -1.570796 3.141593 0.017453 80.95 0.05 0 2 4.0 5.0 2 7 8 100.06 h 0.06\n\
        RAWLASER3 0 0 0 0 0 0 0 0 0 100.07 h 0.07\n";

    #[test]
    fn a_raw_laser_log_gives_scans_without_poses_and_its_mount_on_tf() {
        let log = read("raw.log", RAW.as_bytes(), ReadOptions::default()).unwrap();
        let Message::Transform(tf) = &log.records[0].message else { panic!("{:?}", log.records[0]) };
        assert_eq!((tf.parent.as_str(), tf.child.as_str()), ("base_link", "laser"));
        assert_eq!(tf.pose, Pose2::new(0.12, -0.02, 0.05));
        // At the log's first time, not the PARAM lines' logger time 0.
        assert_eq!(log.records[0].time, Time::from_secs_f64(100.0));
        assert_eq!(crate::laser_mount(&log.records), Some(Pose2::new(0.12, -0.02, 0.05)));
        let scans: Vec<(&str, &LaserScan)> = log
            .records
            .iter()
            .filter_map(
                |r| if let Message::Scan(s) = &r.message { Some((r.topic.as_str(), s)) } else { None },
            )
            .collect();
        assert_eq!(scans.len(), 2);
        let (topic, front) = scans[0];
        assert_eq!(topic, topics::SCAN);
        assert_eq!(front.ranges, vec![1.5, 2.5, 3.5]);
        assert_eq!((front.angle_min, front.angle_increment, front.range_max), (-1.5, 0.0175, 80.95));
        assert_eq!((front.odom, front.pose, front.intensities.as_ref()), (None, None, None));
        let (topic, rear) = scans[1];
        assert_eq!(topic, topics::REAR_SCAN);
        assert_eq!(rear.intensities.as_deref(), Some(&[7.0, 8.0][..]));
        assert_eq!(log.report.skipped["carmen PARAM"], 1, "the rear laser's offset is not read");
        assert_eq!(log.report.skipped["carmen RAWLASER3"], 1);
    }

    #[test]
    fn raw_laser_lines_beside_posed_ones_are_the_same_scans_and_are_skipped() {
        let text = format!(
            "{RAW}ROBOTLASER1 0 -1.5 3.0 1.5 30.0 0.01 0 3 1.0 2.0 3.0 0 \
             1.1 2.0 0.5 1 2 0.5 0 0 0 0 0 100.05 h 0.05\n"
        );
        let log = read("both.log", text.as_bytes(), ReadOptions::default()).unwrap();
        let front: Vec<&LaserScan> = log
            .records
            .iter()
            .filter(|r| r.topic == topics::SCAN)
            .filter_map(|r| if let Message::Scan(s) = &r.message { Some(s) } else { None })
            .collect();
        assert_eq!(front.len(), 1);
        assert_eq!(front[0].pose, Some(Pose2::new(1.1, 2.0, 0.5)));
        assert_eq!(log.report.skipped["carmen RAWLASER1 (the same scans as ROBOTLASER1)"], 1);
        // The scans say where the laser is: the PARAMs are not turned into a transform.
        assert!(log.records.iter().all(|r| r.topic != topics::TF));
        assert_eq!(log.report.skipped["carmen PARAM"], 4);
        // The rear laser has no posed scans: its raw one stays.
        assert_eq!(log.records.iter().filter(|r| r.topic == topics::REAR_SCAN).count(), 1);
        // With an RLASER, the rear laser's raw scan is dropped too.
        let rlaser = "RLASER 1 4.0 1 2 0 1 2 0 100.06 h 0.06\n";
        let log = read("rear.log", format!("{rlaser}{text}").as_bytes(), ReadOptions::default()).unwrap();
        let kept: Vec<(&str, usize)> = log
            .records
            .iter()
            .filter_map(|r| {
                if let Message::Scan(s) = &r.message {
                    Some((r.topic.as_str(), s.ranges.len()))
                } else {
                    None
                }
            })
            .collect();
        assert_eq!(kept, vec![(topics::REAR_SCAN, 1), (topics::SCAN, 3)], "the RLASER and the ROBOTLASER1");
        assert_eq!(log.report.skipped["carmen RAWLASER2 (the same scans as RLASER)"], 1);
    }

    #[test]
    fn a_bad_mount_parameter_names_its_line() {
        for (line, says) in [
            ("PARAM robot_frontlaser_offset abc nohost 0", "the value of robot_frontlaser_offset"),
            ("PARAM robot_frontlaser_angular_offset nan nohost 0", "offset (field 3) is not finite"),
            ("PARAM", "the parameter name"),
        ] {
            let err =
                read("p.log", format!("ODOM 0 0 0 0 0 0 1 h 1\n{line}\n").as_bytes(), ReadOptions::default())
                    .unwrap_err()
                    .to_string();
            assert!(err.starts_with("p.log:2: ") && err.contains(says), "{line}: {err}");
        }
        let short = "RAWLASER1 0 -1.5 3.0 1.5 30.0 0.01 0 3 1.0 2.0\n";
        let err = read("r.log", short.as_bytes(), ReadOptions::default()).unwrap_err().to_string();
        assert!(err.contains("RAWLASER1 says 3 readings, but 2 fields follow"), "{err}");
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
