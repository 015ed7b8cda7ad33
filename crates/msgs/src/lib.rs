//! Message types shared by every part of rfidbot.
//!
//! Everything a run records is a [`Record`]: a [`Time`] (nanoseconds since the Unix epoch, as
//! the log carries it), a topic name following ROS conventions ([`topics`]) and a [`Message`].
//! The types are plain data (metres, radians, seconds, SI units unless a field name says
//! otherwise) with no I/O and no geometry library, so logged schemas stay stable.

mod camera;
mod command;
mod diagnostics;
mod geometry;
mod grid;
mod odom;
mod record;
mod rfid;
mod scan;
mod state;
mod time;
pub mod topics;
mod truth;

pub use camera::CameraFrame;
pub use command::VelocityCommand;
pub use diagnostics::Diagnostics;
pub use geometry::{Pose2, PoseStamped, Transform, normalize_angle};
pub use grid::OccupancyGrid;
pub use odom::Odometry;
pub use record::{Message, MessageKind, Record};
pub use rfid::{Epc, EpcError, TagRead, TagReads};
pub use scan::LaserScan;
pub use state::{Battery, Bumps, Cliffs, OiMode, RobotState, WheelDrops};
pub use time::Time;
pub use truth::{GroundTruthTags, TagTruth};
