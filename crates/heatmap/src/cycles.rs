//! Read cycles placed in the world.

use rfidbot_msgs::{Epc, Message, Pose2, Record, Time, normalize_angle, topics};

/// Robot poses over time, interpolated between neighbours.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Trajectory {
    poses: Vec<(Time, Pose2)>,
    max_gap_s: f64,
}

impl Trajectory {
    /// From timestamped poses (sorted here); a time between two poses further apart than
    /// `max_gap_s` has no pose.
    pub fn new(mut poses: Vec<(Time, Pose2)>, max_gap_s: f64) -> Trajectory {
        poses.sort_by_key(|p| p.0);
        Trajectory { poses, max_gap_s }
    }

    /// The poses.
    pub fn poses(&self) -> &[(Time, Pose2)] {
        &self.poses
    }

    /// The pose at `t`, interpolated; `None` outside the trajectory or across a gap.
    pub fn at(&self, t: Time) -> Option<Pose2> {
        let i = self.poses.partition_point(|(pt, _)| *pt < t);
        if let Some((pt, p)) = self.poses.get(i)
            && *pt == t
        {
            return Some(*p);
        }
        let (ta, a) = *self.poses.get(i.checked_sub(1)?)?;
        let (tb, b) = *self.poses.get(i)?;
        let span = tb.secs_since(ta);
        if span > self.max_gap_s || span <= 0.0 {
            return None;
        }
        let f = t.secs_since(ta) / span;
        Some(Pose2::new(
            a.x + f * (b.x - a.x),
            a.y + f * (b.y - a.y),
            normalize_angle(a.theta + f * normalize_angle(b.theta - a.theta)),
        ))
    }
}

/// One read cycle in the world.
#[derive(Clone, Debug, PartialEq)]
pub struct Cycle {
    /// When.
    pub time: Time,
    /// The antenna's pose in the world (its boresight along `theta`).
    pub antenna: Pose2,
    /// The tags read and their RSSI, dBm.
    pub reads: Vec<(Epc, f64)>,
}

impl Cycle {
    /// The RSSI of `epc` in this cycle, if it was read.
    pub fn rssi(&self, epc: &Epc) -> Option<f64> {
        self.reads.iter().find(|(e, _)| e == epc).map(|(_, r)| *r)
    }
}

/// The `/rfid/reads` cycles of `records` that `trajectory` covers, with the antenna mounted
/// at `mount` on the robot. Returns the cycles and how many had no pose.
pub fn cycles(records: &[Record], trajectory: &Trajectory, mount: Pose2) -> (Vec<Cycle>, usize) {
    let mut out = Vec::new();
    let mut unplaced = 0;
    for r in records.iter().filter(|r| r.topic == topics::RFID_READS) {
        let Message::TagReads(reads) = &r.message else { continue };
        let Some(robot) = trajectory.at(r.time) else {
            unplaced += 1;
            continue;
        };
        out.push(Cycle {
            time: r.time,
            antenna: robot.compose(&mount),
            reads: reads.reads.iter().map(|t| (t.epc.clone(), f64::from(t.rssi_dbm))).collect(),
        });
    }
    (out, unplaced)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolates_and_refuses_gaps() {
        let t = |s: f64| Time::from_nanos((s * 1e9) as i64);
        let traj = Trajectory::new(
            vec![
                (t(2.0), Pose2::new(2.0, 0.0, 3.0)),
                (t(0.0), Pose2::new(0.0, 0.0, 0.0)),
                (t(1.0), Pose2::new(1.0, 0.0, -3.0)),
                (t(10.0), Pose2::new(9.0, 0.0, 0.0)),
            ],
            1.5,
        );
        let p = traj.at(t(0.5)).unwrap();
        assert!((p.x - 0.5).abs() < 1e-9 && (p.theta + 1.5).abs() < 1e-9);
        // From −3 to 3 rad the shorter way round, across ±π.
        let q = traj.at(t(1.5)).unwrap();
        assert!(q.theta.abs() > 3.0, "{q:?}");
        assert_eq!(traj.at(t(2.0)), Some(Pose2::new(2.0, 0.0, 3.0)));
        assert_eq!(traj.at(t(5.0)), None, "an 8 s gap");
        assert_eq!(traj.at(t(-1.0)), None);
        assert_eq!(traj.at(t(11.0)), None);
    }
}
