//! Readers and writers for the logs rfidbot reads and records.
//!
//! | format | read | write | what it holds |
//! |---|---|---|---|
//! | [`Format::Player`] | ✓ | ✓ | Player 2.x text logs: `laser` scans and `position2d` odometry |
//! | [`Format::RfidLog`] | ✓ | ✓ | the 2009 report's RFID log: one line per read cycle |
//! | [`Format::Carmen`] | ✓ | ✓ | CARMEN `.clf`/`.log` (optionally gzipped): `FLASER`, `RLASER`, `ROBOTLASER1`, `RAWLASER1`/`2`, `ODOM`, `TRUEPOS`, the laser mount's `PARAM`s |
//! | [`Format::Mcap`] | ✓ | ✓ | MCAP with Foxglove JSON schemas: every topic |
//! | [`Format::Tum`] | ✓ | ✓ | TUM trajectories (`timestamp x y z qx qy qz qw`) |
//!
//! Every reader is pure (bytes in memory, or a stream for MCAP: [`read_file_each`] and
//! [`McapFile`] are the file edges, so a run's camera frames never need to fit in memory),
//! returns an error naming the source, the line (or message) and what was expected, and never
//! panics. With
//! [`ReadOptions::lenient`] bad lines are skipped and counted instead. A file cut short (a
//! line cut mid-way, a gzip stream or an MCAP file without its end) reads up to the damage,
//! which [`ReadReport::damage`] describes.

mod carmen;
mod entry;
mod error;
mod format;
mod log;
mod mcap_log;
mod player;
mod rfid_log;
pub mod summary;
mod text;
mod time_order;
mod tum;

pub use entry::Entry;
pub use error::ReadError;
pub use format::{
    Format, McapFile, read_bytes, read_file, read_file_each, read_file_entries, read_file_until, write_bytes,
    write_file,
};
pub use log::{Log, Next, ReadOptions, ReadReport, WriteOptions, WriteReport, laser_mount};
pub use mcap_log::{McapRecorder, RecordError, schemas};
pub use time_order::TimeOrder;
pub use tum::{default_pose_topic, pose_of};
