//! Occupancy grids.

use serde::{Deserialize, Serialize};

use crate::Pose2;

/// An occupancy grid as ROS's `nav_msgs/OccupancyGrid` has it: row-major from the origin
/// cell, each cell −1 (unknown) or 0–100 (percent occupied).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct OccupancyGrid {
    /// Cell edge, metres.
    pub resolution: f64,
    /// Cells per row.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Pose of cell (0, 0)'s outer corner in the `map` frame.
    pub origin: Pose2,
    /// `width * height` cells.
    pub data: Vec<i8>,
}
