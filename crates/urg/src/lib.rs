//! Hokuyo scanning laser range finders over SCIP 2.0 (URG-04LX, and anything PP describes:
//! UTM-30LX, UST, …).
//!
//! - [`encoding`]: 2-, 3- and 4-character values and the SCIP checksum.
//! - [`command`]: commands, their text, a parser (the sensor's side) and a line splitter for
//!   LF, CR and CR LF.
//! - [`reply`]: replies split at their empty line, status and data-line sums checked, info
//!   lines, scan data; every status code with its meaning.
//! - [`params`]: PP's parameters, scans as laser messages (error codes stay invalid
//!   readings), downsampling to one-degree bins.
//! - [`timesync`]: the sensor's 24-bit millisecond clock to host time.
//! - [`session`]: the host's setup-and-measure state machine, time passed in.
//! - `driver` (feature `driver`): the tokio actor over serial or TCP; `device`, `mock`
//!   (feature `sim`): a simulated scanner, pure and on a pseudo-terminal or TCP port.

pub mod command;
#[cfg(feature = "sim")]
pub mod device;
#[cfg(feature = "driver")]
pub mod driver;
pub mod encoding;
#[cfg(feature = "sim")]
pub mod mock;
pub mod params;
pub mod reply;
pub mod session;
pub mod timesync;

pub use command::Command;
pub use params::{BinChoice, Params, downsample};
pub use reply::{Reply, ReplyError, ReplyFramer};
pub use session::{Action, Event, Session, SessionConfig, SessionStats};
pub use timesync::TimeSync;
