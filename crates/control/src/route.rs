//! Following a list of waypoints, once or as a loop for a number of laps, for repeatable runs.
//! It needs a pose in the map (localization on the robot, ground truth in simulation) and still
//! stops for obstacles the laser sees.

use rfidbot_msgs::{Pose2, VelocityCommand, normalize_angle};

use crate::{ControlInput, Controller, nearest_ahead};

/// Tuning of the route follower.
#[derive(Clone, Debug, PartialEq)]
pub struct RouteConfig {
    /// Cruise speed, m/s.
    pub max_speed: f64,
    /// Fastest turn, rad/s.
    pub max_turn_rate: f64,
    /// Turn rate per radian of heading error.
    pub turn_gain: f64,
    /// Heading error at which forward speed reaches zero, radians.
    pub stop_turn_error: f64,
    /// A waypoint counts as reached within this distance, metres.
    pub reach: f64,
    /// Stop when an obstacle is this close ahead, metres.
    pub stop_distance: f64,
    /// Half-width of the corridor checked for obstacles, metres.
    pub half_width: f64,
}

impl Default for RouteConfig {
    fn default() -> Self {
        RouteConfig {
            max_speed: 0.35,
            max_turn_rate: 1.0,
            turn_gain: 2.0,
            stop_turn_error: 0.8,
            reach: 0.35,
            stop_distance: 0.35,
            half_width: 0.2,
        }
    }
}

/// Follows waypoints.
#[derive(Clone, Debug)]
pub struct RouteFollower {
    config: RouteConfig,
    waypoints: Vec<[f64; 2]>,
    is_loop: bool,
    laps: u32,
    next: usize,
    reached_in_lap: usize,
    laps_done: u32,
    done: bool,
}

impl RouteFollower {
    /// Follows `waypoints` once, or `laps` times around when `is_loop`.
    pub fn new(config: RouteConfig, waypoints: Vec<[f64; 2]>, is_loop: bool, laps: u32) -> Self {
        let done = waypoints.is_empty();
        RouteFollower {
            config,
            waypoints,
            is_loop,
            laps: laps.max(1),
            next: 0,
            reached_in_lap: 0,
            laps_done: 0,
            done,
        }
    }

    /// Laps completed.
    pub fn laps_done(&self) -> u32 {
        self.laps_done
    }

    /// The waypoint it is heading for.
    pub fn target(&self) -> Option<[f64; 2]> {
        (!self.done).then(|| self.waypoints[self.next])
    }

    /// Called when the current waypoint is reached. A lap of a loop is done on coming back to
    /// the first waypoint after reaching all the others.
    fn advance(&mut self) {
        let len = self.waypoints.len();
        self.reached_in_lap += 1;
        if !self.is_loop {
            self.next += 1;
            if self.next == len {
                self.laps_done = 1;
                self.done = true;
            }
            return;
        }
        if self.next == 0 && self.reached_in_lap > len {
            self.laps_done += 1;
            self.reached_in_lap = 1;
            if self.laps_done >= self.laps {
                self.done = true;
                return;
            }
        }
        self.next = (self.next + 1) % len;
    }

    /// The command to reach the current waypoint from `pose`.
    pub fn steer(&mut self, pose: Pose2) -> VelocityCommand {
        let c = self.config.clone();
        loop {
            let Some([tx, ty]) = self.target() else { return VelocityCommand::default() };
            let (dx, dy) = (tx - pose.x, ty - pose.y);
            if (dx * dx + dy * dy).sqrt() < c.reach {
                self.advance();
                continue;
            }
            let error = normalize_angle(dy.atan2(dx) - pose.theta);
            let angular = (c.turn_gain * error).clamp(-c.max_turn_rate, c.max_turn_rate);
            let linear = c.max_speed * (1.0 - error.abs() / c.stop_turn_error).max(0.0);
            return VelocityCommand { linear, angular };
        }
    }
}

impl Controller for RouteFollower {
    fn command(&mut self, input: &ControlInput<'_>) -> VelocityCommand {
        let Some(pose) = input.pose else { return VelocityCommand::default() };
        let mut cmd = self.steer(pose);
        let blocked = nearest_ahead(input.scan, input.laser_mount, self.config.half_width)
            .is_some_and(|d| d < self.config.stop_distance);
        if blocked || input.state.must_stop() {
            cmd.linear = 0.0;
        }
        cmd
    }

    fn finished(&self) -> bool {
        self.done
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn drive(f: &mut RouteFollower, mut pose: Pose2, steps: usize) -> Pose2 {
        for _ in 0..steps {
            let cmd = f.steer(pose);
            let dt = 0.1;
            pose.theta = normalize_angle(pose.theta + cmd.angular * dt);
            pose.x += cmd.linear * dt * pose.theta.cos();
            pose.y += cmd.linear * dt * pose.theta.sin();
            if f.finished() {
                break;
            }
        }
        pose
    }

    #[test]
    fn reaches_the_last_waypoint_and_stops() {
        let mut f = RouteFollower::new(RouteConfig::default(), vec![[2.0, 0.0], [2.0, 2.0]], false, 1);
        let end = drive(&mut f, Pose2::default(), 500);
        assert!(f.finished());
        assert!(((end.x - 2.0).powi(2) + (end.y - 2.0).powi(2)).sqrt() < 0.4, "{end:?}");
        assert_eq!(f.steer(end), VelocityCommand::default());
    }

    #[test]
    fn counts_laps_of_a_loop() {
        let square = vec![[0.0, 0.0], [3.0, 0.0], [3.0, 3.0], [0.0, 3.0]];
        let mut f = RouteFollower::new(RouteConfig::default(), square, true, 2);
        drive(&mut f, Pose2::default(), 5000);
        assert!(f.finished());
        assert_eq!(f.laps_done(), 2);
    }
}
