//! Topic names, following ROS conventions so Foxglove layouts and ROS users feel at home.

/// Laser scans.
pub const SCAN: &str = "/scan";
/// A second (rear) laser, as CARMEN's `RLASER`.
pub const REAR_SCAN: &str = "/rear/scan";
/// Wheel odometry.
pub const ODOM: &str = "/odom";
/// Frame transforms.
pub const TF: &str = "/tf";
/// Velocity commands.
pub const CMD_VEL: &str = "/cmd_vel";
/// RFID read cycles.
pub const RFID_READS: &str = "/rfid/reads";
/// The base's bumpers, cliffs, battery and mode.
pub const ROBOT_STATE: &str = "/robot/state";
/// Camera frames.
pub const CAMERA: &str = "/camera/image/compressed";
/// Pose estimates in the map (AMCL, SLAM trajectories).
pub const LOCALIZATION_POSE: &str = "/localization/pose";
/// The simulator's true robot pose.
pub const GROUND_TRUTH_POSE: &str = "/ground_truth/pose";
/// The simulator's true tag positions.
pub const GROUND_TRUTH_TAGS: &str = "/ground_truth/tags";
/// Occupancy grid maps.
pub const MAP: &str = "/map";
/// Device health and counters.
pub const DIAGNOSTICS: &str = "/diagnostics";
