//! Device health, recorded beside the data (`/diagnostics`).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// One device's state and counters at a moment.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Diagnostics {
    /// The device: `laser`, `create`, `rfid`, …
    pub device: String,
    /// `ok`, `connecting`, `error`, …
    pub level: String,
    /// What happened, in words, if anything.
    pub message: String,
    /// Counters (frames, errors, timeouts, reconnects, …).
    pub counters: BTreeMap<String, u64>,
}
