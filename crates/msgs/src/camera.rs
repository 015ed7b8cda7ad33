//! Camera frames.

use serde::{Deserialize, Serialize};

/// One compressed camera image (`/camera/image/compressed`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CameraFrame {
    /// Image format, e.g. `jpeg`.
    pub format: String,
    /// The compressed image bytes.
    pub data: Vec<u8>,
}
