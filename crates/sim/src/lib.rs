//! rfidbot's Stage: a deterministic simulator of the robot in a building.
//!
//! A [`World`] (walls with materials, boxes, tags, a route, or a map_server map) becomes a
//! [`Scene`] the sensors query. The [`Simulator`] advances a differential-drive [`Body`] in
//! fixed steps of simulated time and produces exactly the records a real run records — laser
//! scans, drifting odometry, robot state, RFID read cycles — plus ground truth. Everything is
//! seeded: the same world, seed and commands give the same records, bit for bit.

mod body;
mod laser;
mod odometry;
mod rfid;
mod run;
mod scene;
pub mod shipped;
mod simulator;
mod world;

pub use body::{Body, BodyConfig, Motion, advance};
pub use laser::{GRAZING, LaserConfig, NO_RETURN};
pub use odometry::{Increment, OdometryConfig, integrate};
pub use rfid::{Attenuation, Link, RfidConfig};
pub use run::{RunOptions, RunSummary, run};
pub use scene::{Hit, Scene};
pub use simulator::{SimConfig, Simulator};
pub use world::{BoxObstacle, DriveKind, Material, Route, RunDefaults, Tag, Wall, World, WorldError};
