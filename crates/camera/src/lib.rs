//! The robot's camera: V4L2 webcams deliver Motion-JPEG, whose frames leave out the Huffman
//! tables (every decoder is meant to assume the standard ones) and often carry padding after
//! the image. [`jpeg::complete`] makes each frame a complete JPEG that any decoder, Foxglove's
//! included, reads; pure and tested without a camera.
//!
//! With the `v4l2` feature, `driver::run` is the tokio actor that opens the camera,
//! negotiates MJPEG at the configured size and rate, and sends each frame as a timestamped
//! `/camera/image/compressed` record, reporting and retrying (with backoff) when the camera is
//! missing, busy or unplugged.

pub mod jpeg;

#[cfg(feature = "v4l2")]
pub mod driver;
