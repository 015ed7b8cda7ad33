//! Behaviours that turn what the robot senses into velocity commands. They are pure: time and
//! sensor data come in as arguments, so the same controller drives the simulator and the robot.

mod hallway;
mod route;

pub use hallway::{HallwayConfig, HallwayDrive};
pub use route::{RouteConfig, RouteFollower};

use rfidbot_msgs::{LaserScan, Pose2, RobotState, Time, VelocityCommand};

/// What a controller gets each time a scan arrives.
#[derive(Clone, Copy, Debug)]
pub struct ControlInput<'a> {
    /// Now.
    pub time: Time,
    /// The latest scan, in the laser's frame.
    pub scan: &'a LaserScan,
    /// The laser's pose on the robot.
    pub laser_mount: Pose2,
    /// The base's latest state (bumpers, cliffs).
    pub state: RobotState,
    /// The robot's pose in the map, when something provides one (localization; in simulation,
    /// the ground truth).
    pub pose: Option<Pose2>,
}

/// A behaviour.
pub trait Controller {
    /// The command for this moment.
    fn command(&mut self, input: &ControlInput<'_>) -> VelocityCommand;
    /// Whether the behaviour has nothing left to do (a route's last lap is done).
    fn finished(&self) -> bool {
        false
    }
}

/// The points of a scan's valid readings in the robot frame.
pub(crate) fn points_in_robot(scan: &LaserScan, mount: Pose2) -> impl Iterator<Item = (f64, f64)> + '_ {
    scan.valid_readings().map(move |(angle, r)| {
        let p = mount.compose(&Pose2::new(f64::from(r) * angle.cos(), f64::from(r) * angle.sin(), 0.0));
        (p.x, p.y)
    })
}

/// The closest obstacle ahead within a corridor of half-width `half_width`, metres from the
/// robot's centre; `None` if nothing is there.
pub(crate) fn nearest_ahead(scan: &LaserScan, mount: Pose2, half_width: f64) -> Option<f64> {
    points_in_robot(scan, mount)
        .filter(|&(x, y)| x > 0.0 && y.abs() < half_width)
        .map(|(x, _)| x)
        .min_by(f64::total_cmp)
}
