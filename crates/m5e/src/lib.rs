//! The ThingMagic Mercury M5e UHF RFID reader's serial protocol.
//!
//! - [`crc`], [`frame`]: `FF LEN OP DATA CRC` (host → reader) and `FF LEN OP STATUS DATA CRC`
//!   (reader → host) with ThingMagic's CRC; a streaming [`Decoder`] that waits for partial
//!   frames and resynchronises on garbage and bad CRCs.
//! - [`message`]: typed commands and responses; [`Status`] words as typed errors (0x0400, "no
//!   tags found", is an empty result).
//! - [`session`]: the host's boot-and-read state machine, time passed in, no I/O.
//! - [`device`] (feature `sim`): a simulated reader, pure, for tests and the mock.
//! - `driver` (feature `driver`): the tokio actor over a real serial port; `mock` (feature
//!   `sim`): the simulated reader on a pseudo-terminal.
//!
//! Facts and byte-exact frames: `docs/protocols.md` §1 of the shared notes.

pub mod crc;
#[cfg(feature = "sim")]
pub mod device;
#[cfg(feature = "driver")]
pub mod driver;
pub mod frame;
pub mod message;
#[cfg(feature = "sim")]
pub mod mock;
pub mod session;
mod status;

pub use frame::{CommandFrame, DecodeStats, Decoder, Direction, ResponseFrame};
pub use message::{Command, Metadata, Protocol, Region, Response, ResponseError, TagRecord, VersionInfo};
pub use session::{Action, Event, Session, SessionConfig, SessionStats};
pub use status::Status;
