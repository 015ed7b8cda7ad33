//! Motion commands.

use serde::{Deserialize, Serialize};

/// A velocity command for a differential-drive base (`/cmd_vel`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct VelocityCommand {
    /// Forward speed, m/s.
    pub linear: f64,
    /// Turn rate, rad/s, counter-clockwise.
    pub angular: f64,
}
