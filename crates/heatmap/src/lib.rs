//! RFID heatmaps and tag positions from a run: where the robot's antenna was each read cycle,
//! which tags answered and how strongly.
//!
//! Pure: records and a trajectory in, heatmaps and estimates out; no I/O, no clock.
//!
//! - [`cycles`](mod@cycles): each read cycle placed in the world: the antenna's pose (the
//!   robot's pose at the cycle's time, interpolated on a trajectory, composed with the
//!   antenna's mount) and the tags read with their RSSI. A cycle that missed a tag is evidence too.
//! - [`heatmap`]: per tag, a grid over the antenna's positions: cycles, detections, mean RSSI.
//! - [`estimate`](mod@estimate): per tag, the position that best explains its detections
//!   *and* misses under a beam-and-range detection model whose range is fitted to the tag's
//!   own data.

pub mod cycles;
pub mod estimate;
pub mod heatmap;

pub use cycles::{Cycle, Trajectory, cycles};
pub use estimate::{DetectionModel, Estimate, EstimateOptions, estimate};
pub use heatmap::{CellStats, Heatmap, tags_in_order};
