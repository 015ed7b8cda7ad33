//! TUM trajectories, the format the `evo` tool reads: `timestamp x y z qx qy qz qw` per line.
//!
//! Read: poses on `/localization/pose` in the `map` frame (heading from the quaternion's yaw).
//! Write: the poses of one topic (see [`crate::WriteOptions::pose_topic`]).

use std::fmt::Write as _;

use rfidbot_msgs::{Message, Pose2, PoseStamped, Record, topics};

use crate::text::{Fields, Line, exact_time, read_lines};
use crate::{Log, ReadError, ReadOptions, WriteReport};

pub(crate) fn read(source: &str, bytes: &[u8], options: ReadOptions) -> Result<Log, ReadError> {
    read_lines(source, bytes, options, parse_line)
}

fn parse_line(line: &str, out: &mut Vec<Record>) -> Result<Line, String> {
    let mut f = Fields::new(line);
    let time = f.time("the timestamp")?;
    let x = f.float("x")?;
    let y = f.float("y")?;
    f.float("z")?;
    let q = [f.float("qx")?, f.float("qy")?, f.float("qz")?, f.float("qw")?];
    f.end()?;
    let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    if !(0.5..=1.5).contains(&norm) {
        return Err(format!("the quaternion has norm {norm:.3}, not 1"));
    }
    let pose = Pose2::new(x, y, Pose2::yaw_of_quaternion(q));
    let msg = Message::Pose(PoseStamped { frame_id: "map".into(), pose });
    out.push(Record::new(time, topics::LOCALIZATION_POSE, msg));
    Ok(Line::Records)
}

/// The pose a record contributes to a trajectory, if any.
pub fn pose_of(message: &Message) -> Option<Pose2> {
    match message {
        Message::Pose(p) => Some(p.pose),
        Message::Odometry(o) => Some(o.pose),
        Message::Transform(t) => Some(t.pose),
        Message::Scan(s) => s.odom.or(s.pose),
        _ => None,
    }
}

/// The topic a trajectory is taken from when none is named.
pub fn default_pose_topic(records: &[Record]) -> Option<&str> {
    [topics::LOCALIZATION_POSE, topics::GROUND_TRUTH_POSE, topics::ODOM, topics::SCAN]
        .into_iter()
        .find(|t| records.iter().any(|r| r.topic == *t && pose_of(&r.message).is_some()))
}

pub(crate) fn write(records: &[Record], topic: Option<&str>, out: &mut String) -> WriteReport {
    let mut report = WriteReport::default();
    let topic = topic.or_else(|| default_pose_topic(records));
    for record in records {
        let pose = (Some(record.topic.as_str()) == topic).then(|| pose_of(&record.message)).flatten();
        let Some(p) = pose else {
            report.cannot_hold(&record.topic);
            continue;
        };
        let [qx, qy, qz, qw] = p.quaternion();
        writeln!(out, "{} {} {} 0 {qx} {qy} {qz} {qw}", exact_time(record.time), p.x, p.y)
            .expect("writing to a String");
        report.written += 1;
    }
    report
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_and_writes_a_pose() {
        let text = "# timestamp x y z qx qy qz qw\n976052896.784509 1.5 -2 0 0 0 0.7071067811865476 0.7071067811865476\n";
        let log = read("t.tum", text.as_bytes(), ReadOptions::default()).unwrap();
        let Message::Pose(p) = &log.records[0].message else { panic!() };
        assert!((p.pose.theta - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        let mut out = String::new();
        write(&log.records, None, &mut out);
        assert!(out.starts_with("976052896.784509 1.5 -2 0 0 0 0.7071067811865"), "{out}");
    }

    #[test]
    fn rejects_a_bad_quaternion() {
        let err = read("t.tum", b"1 0 0 0 0 0 0 0\n", ReadOptions::default()).unwrap_err().to_string();
        assert_eq!(err, "t.tum:1: the quaternion has norm 0.000, not 1");
    }
}
