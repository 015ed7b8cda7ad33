//! Wheel odometry.

use serde::{Deserialize, Serialize};

use crate::Pose2;

/// The robot's pose as integrated from its wheels, with its velocities in the robot frame.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Odometry {
    /// Pose in the `odom` frame.
    pub pose: Pose2,
    /// Forward velocity, m/s.
    pub vx: f64,
    /// Sideways velocity, m/s (0 for a differential drive).
    pub vy: f64,
    /// Turn rate, rad/s, counter-clockwise.
    pub omega: f64,
    /// The motors report a stall (Player's `stall` field).
    pub stall: bool,
}
