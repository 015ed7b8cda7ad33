//! The iRobot Create 1 Open Interface (OI v2, 57600 baud).
//!
//! - [`command`]: opcodes, typed commands and their bytes, a parser for the robot's side,
//!   velocity commands to Drive Direct wheel speeds (±500 mm/s).
//! - [`packet`]: sensor packets 7–42 and groups 0–6 with their units.
//! - [`stream`]: stream frames (`19 n … checksum`) with resync on garbage and bad checksums.
//! - [`odometry`]: distance/angle integration that handles the Create 1's whole-degree
//!   truncation.
//! - [`session`]: the host's session with the safety stops in it; pure.
//! - `driver` (feature `driver`): the tokio actor; `device`, `mock` (feature `sim`): a
//!   simulated Create, pure and on a pseudo-terminal.

pub mod command;
#[cfg(feature = "sim")]
pub mod device;
#[cfg(feature = "driver")]
pub mod driver;
#[cfg(feature = "sim")]
pub mod mock;
pub mod odometry;
pub mod packet;
pub mod session;
pub mod stream;

pub use command::{Command, CommandParser, wheel_speeds};
pub use odometry::{AngleMode, OdometryIntegrator};
pub use packet::{PacketError, Sensors};
pub use session::{Action, Event, Session, SessionConfig, SessionStats, StopReason};
pub use stream::{Framer, FramerStats};
