//! The runtime that runs on the robot's computer (the 2009 stack's Player + createbrain.cfg +
//! hallwaydrive, in one process): device actors publish timestamped records on one [`Bus`];
//! the recorder, the behaviour and the status line subscribe.

mod bus;
pub mod config;
mod devices;
mod recorder;
mod replay;
mod run;
mod status;

pub use bus::{Bus, Subscriber};
pub use config::{Behavior, RobotConfig};
pub use recorder::{RecorderStats, record};
pub use replay::{ReplaySummary, replay};
pub use run::{RunOptions, RunSummary, Sampler, Teleop, TeleopKey, run};
pub use status::Status;
