//! The report's hallway drive (§IV.A, `hallwaydrive.cc`): rasterise the scan into a local grid
//! of free cells, steer towards the centroid of the free cells, slow down the harder it turns,
//! and stop before obstacles.

use rfidbot_msgs::{LaserScan, Pose2, VelocityCommand};

use crate::{ControlInput, Controller, nearest_ahead};

/// Tuning of the hallway drive.
#[derive(Clone, Debug, PartialEq)]
pub struct HallwayConfig {
    /// Cruise speed on a straight, m/s.
    pub max_speed: f64,
    /// Fastest turn, rad/s.
    pub max_turn_rate: f64,
    /// Turn rate per radian of heading error to the centroid.
    pub turn_gain: f64,
    /// The heading error at which forward speed reaches zero, radians.
    pub stop_turn_error: f64,
    /// How far ahead the local grid reaches, metres.
    pub look_ahead: f64,
    /// How far to each side the local grid reaches, metres.
    pub look_side: f64,
    /// Local grid cell size, metres.
    pub cell: f64,
    /// Stop when an obstacle is this close ahead (from the robot's centre), metres.
    pub stop_distance: f64,
    /// Half-width of the corridor checked for obstacles, metres (robot radius plus margin).
    pub half_width: f64,
    /// After a bump, back off for this long, seconds.
    pub backoff_s: f64,
}

impl Default for HallwayConfig {
    fn default() -> Self {
        HallwayConfig {
            max_speed: 0.35,
            max_turn_rate: 1.0,
            turn_gain: 1.5,
            stop_turn_error: 1.0,
            look_ahead: 3.0,
            look_side: 2.5,
            cell: 0.1,
            stop_distance: 0.45,
            half_width: 0.25,
            backoff_s: 0.6,
        }
    }
}

/// The hallway drive.
#[derive(Clone, Debug)]
pub struct HallwayDrive {
    config: HallwayConfig,
    backing_off_until: Option<rfidbot_msgs::Time>,
    /// The side it last chose when blocked (+1 left, −1 right), so it keeps turning one way.
    escape: f64,
}

impl HallwayDrive {
    /// A hallway drive with this tuning.
    pub fn new(config: HallwayConfig) -> Self {
        HallwayDrive { config, backing_off_until: None, escape: 0.0 }
    }

    /// The centroid of free cells in the robot frame, and how many cells are free.
    pub fn free_centroid(&self, scan: &LaserScan, mount: Pose2) -> Option<(f64, f64, usize)> {
        let c = &self.config;
        let cols = (c.look_ahead / c.cell).ceil() as usize;
        let rows = (2.0 * c.look_side / c.cell).ceil() as usize;
        let mut free = vec![false; cols * rows];
        let reach = (c.look_ahead.powi(2) + c.look_side.powi(2)).sqrt();
        for (i, &r) in scan.ranges.iter().enumerate() {
            let angle = scan.angle(i);
            // A reading with no return means free space out to the grid's edge.
            let length = if scan.is_valid(r) {
                f64::from(r) - c.cell / 2.0
            } else if r >= scan.range_max || r == 0.0 {
                reach
            } else {
                continue;
            };
            let steps = (length / (c.cell / 2.0)).max(0.0) as usize;
            for k in 0..=steps {
                let d = k as f64 * c.cell / 2.0;
                let p = mount.compose(&Pose2::new(d * angle.cos(), d * angle.sin(), 0.0));
                if p.x < 0.0 || p.x >= c.look_ahead || p.y.abs() >= c.look_side {
                    continue;
                }
                let col = (p.x / c.cell) as usize;
                let row = ((p.y + c.look_side) / c.cell) as usize;
                if col < cols && row < rows {
                    free[row * cols + col] = true;
                }
            }
        }
        let (mut sx, mut sy, mut n) = (0.0, 0.0, 0usize);
        for row in 0..rows {
            for col in 0..cols {
                if free[row * cols + col] {
                    sx += (col as f64 + 0.5) * c.cell;
                    sy += (row as f64 + 0.5) * c.cell - c.look_side;
                    n += 1;
                }
            }
        }
        (n > 0).then(|| (sx / n as f64, sy / n as f64, n))
    }
}

impl Default for HallwayDrive {
    fn default() -> Self {
        HallwayDrive::new(HallwayConfig::default())
    }
}

impl Controller for HallwayDrive {
    fn command(&mut self, input: &ControlInput<'_>) -> VelocityCommand {
        let c = self.config.clone();
        let s = input.state;
        if s.bumps.left || s.bumps.right || s.must_stop() {
            self.backing_off_until = Some(input.time.add_secs(c.backoff_s));
            self.escape = if s.bumps.left && !s.bumps.right { -1.0 } else { 1.0 };
        }
        if let Some(until) = self.backing_off_until {
            if input.time < until {
                return VelocityCommand { linear: -0.1, angular: 0.0 };
            }
            self.backing_off_until = None;
        }
        let Some((cx, cy, _)) = self.free_centroid(input.scan, input.laser_mount) else {
            return VelocityCommand { linear: 0.0, angular: c.max_turn_rate };
        };
        let error = cy.atan2(cx);
        let blocked =
            nearest_ahead(input.scan, input.laser_mount, c.half_width).is_some_and(|d| d < c.stop_distance);
        if blocked {
            // Turn on the spot towards the freer side, and keep turning that way until clear.
            if self.escape == 0.0 {
                self.escape = if cy >= 0.0 { 1.0 } else { -1.0 };
            }
            return VelocityCommand { linear: 0.0, angular: self.escape * c.max_turn_rate };
        }
        self.escape = 0.0;
        let angular = (c.turn_gain * error).clamp(-c.max_turn_rate, c.max_turn_rate);
        let linear = c.max_speed * (1.0 - error.abs() / c.stop_turn_error).max(0.0);
        VelocityCommand { linear, angular }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rfidbot_msgs::{RobotState, Time};

    /// A scan of a hallway whose walls are at y = `left` and y = −`right` (robot frame), from
    /// a laser at the robot's centre, 181 beams over ±90°.
    fn hallway_scan(left: f64, right: f64, end: Option<f64>) -> LaserScan {
        let ranges = (0..181)
            .map(|i| {
                let a = (i as f64 - 90.0).to_radians();
                let mut r = f64::INFINITY;
                if a.sin() > 1e-6 {
                    r = r.min(left / a.sin());
                }
                if a.sin() < -1e-6 {
                    r = r.min(-right / a.sin());
                }
                if let Some(e) = end
                    && a.cos() > 1e-6
                {
                    r = r.min(e / a.cos());
                }
                if r > 5.6 { 0.0 } else { r as f32 }
            })
            .collect();
        LaserScan {
            angle_min: -std::f64::consts::FRAC_PI_2,
            angle_increment: std::f64::consts::PI / 180.0,
            range_min: 0.02,
            range_max: 5.6,
            ranges,
            ..Default::default()
        }
    }

    fn command(drive: &mut HallwayDrive, scan: &LaserScan) -> VelocityCommand {
        drive.command(&ControlInput {
            time: Time::ZERO,
            scan,
            laser_mount: Pose2::default(),
            state: RobotState::default(),
            pose: None,
        })
    }

    #[test]
    fn cruises_down_the_middle_and_steers_back_to_it() {
        let mut d = HallwayDrive::default();
        let centred = command(&mut d, &hallway_scan(1.0, 1.0, None));
        assert!(centred.angular.abs() < 0.05 && centred.linear > 0.3, "{centred:?}");
        let off_right = command(&mut d, &hallway_scan(1.6, 0.4, None));
        assert!(off_right.angular > 0.1, "steers left towards the middle: {off_right:?}");
        assert!(off_right.linear < centred.linear);
    }

    #[test]
    fn takes_the_turn_where_the_hall_opens() {
        let mut d = HallwayDrive::default();
        // The hall ends 1.5 m ahead, but the left wall is gone: a left turn.
        let scan = hallway_scan(10.0, 1.0, Some(1.5));
        let cmd = command(&mut d, &scan);
        assert!(cmd.angular > 0.2, "{cmd:?}");
    }

    #[test]
    fn stops_before_an_obstacle_and_turns() {
        let mut d = HallwayDrive::default();
        let cmd = command(&mut d, &hallway_scan(1.0, 1.0, Some(0.3)));
        assert_eq!(cmd.linear, 0.0);
        assert!(cmd.angular.abs() > 0.5);
    }

    #[test]
    fn backs_off_after_a_bump() {
        let mut d = HallwayDrive::default();
        let scan = hallway_scan(1.0, 1.0, None);
        let mut state = RobotState::default();
        state.bumps.left = true;
        let input =
            ControlInput { time: Time::ZERO, scan: &scan, laser_mount: Pose2::default(), state, pose: None };
        assert!(d.command(&input).linear < 0.0);
        let later =
            ControlInput { time: Time::from_nanos(1_000_000_000), state: RobotState::default(), ..input };
        assert!(d.command(&later).linear > 0.0);
    }
}
