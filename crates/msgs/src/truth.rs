//! Ground truth recorded by the simulator.

use serde::{Deserialize, Serialize};

use crate::Epc;

/// Where one tag really is.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TagTruth {
    /// The tag's EPC.
    pub epc: Epc,
    /// Metres, `map` frame.
    pub x: f64,
    /// Metres, `map` frame.
    pub y: f64,
    /// Height above the floor, metres.
    pub z: f64,
    /// Direction the tag's face points to, radians.
    pub facing: f64,
}

/// Every tag of a simulated world (`/ground_truth/tags`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GroundTruthTags {
    /// The tags.
    pub tags: Vec<TagTruth>,
}
