//! A simulated M5e: the reader's side of the protocol, pure (bytes in, bytes out, delays as
//! data). The pseudo-terminal mock in [`crate::mock`] runs it over a real serial line.
//!
//! It starts in its bootloader at 9600 baud, hears the host only when the host's rate matches
//! its own, switches rate on Set Baud Rate (after replying at the old one), boots on Boot
//! Firmware, answers application commands in the bootloader with 0x0101, and keeps a tag
//! buffer with read and write indices.

use std::time::Duration;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::Status;
use crate::frame::{Decoder, Direction, ResponseFrame};
use crate::message::{BufferIndices, Command, Metadata, Region, TagBuffer, TagRecord, VersionInfo};

/// Faults the simulated reader can inject.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Faults {
    /// Probability that each byte it sends is corrupted.
    pub corrupt_rate: f64,
    /// Probability that a reply is not sent at all.
    pub drop_rate: f64,
    /// Fall back into the bootloader (at 9600 baud) after this many commands.
    pub reboot_after: Option<u64>,
    /// After this many commands, answer nothing for `stall_for`.
    pub stall_after: Option<u64>,
    /// How long a stall lasts.
    pub stall_for: Duration,
}

/// What the simulated reader sends back for some input.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Reply {
    /// Bytes to send, after `delay`.
    pub bytes: Vec<u8>,
    /// How long the command takes (a search's timeout, the boot).
    pub delay: Duration,
    /// Switch to this rate after sending.
    pub new_baud: Option<u32>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Mode {
    Bootloader,
    Application,
}

/// The simulated reader.
#[derive(Debug)]
pub struct SimulatedReader {
    mode: Mode,
    baud: u32,
    decoder: Decoder,
    buffer: Vec<TagRecord>,
    read_index: usize,
    last_page: Option<(usize, usize)>,
    commands: u64,
    faults: Faults,
    stalled_until_command: Option<u64>,
    rng: ChaCha8Rng,
    version: VersionInfo,
    region: Region,
    power_cdbm: u16,
}

/// The version the simulated reader reports (an M5e; protocols = Gen2 in the application).
pub fn simulated_version(in_bootloader: bool) -> VersionInfo {
    VersionInfo {
        bootloader: [0x09, 0x06, 0x15, 0x00],
        hardware: [0x00, 0x00, 0x00, 0x20],
        firmware_date: [0x20, 0x09, 0x06, 0x15],
        firmware_version: [0x01, 0x02, 0x09, 0x00],
        protocols: if in_bootloader { 0 } else { 0x0000_0010 },
    }
}

impl SimulatedReader {
    /// A reader just powered up: bootloader, 9600 baud.
    pub fn new(faults: Faults, seed: u64) -> Self {
        SimulatedReader {
            mode: Mode::Bootloader,
            baud: 9600,
            decoder: Decoder::new(Direction::ToReader),
            buffer: Vec::new(),
            read_index: 0,
            last_page: None,
            commands: 0,
            faults,
            stalled_until_command: None,
            rng: ChaCha8Rng::seed_from_u64(seed),
            version: simulated_version(false),
            region: Region::Na,
            power_cdbm: 3000,
        }
    }

    /// A reader whose application is already running at `baud`.
    pub fn booted(faults: Faults, seed: u64, baud: u32) -> Self {
        let mut r = SimulatedReader::new(faults, seed);
        r.mode = Mode::Application;
        r.baud = baud;
        r
    }

    /// The rate it listens and talks at.
    pub fn baud(&self) -> u32 {
        self.baud
    }

    /// Whether the application firmware runs.
    pub fn is_booted(&self) -> bool {
        self.mode == Mode::Application
    }

    /// Commands handled so far.
    pub fn commands(&self) -> u64 {
        self.commands
    }

    /// Power-cycles the reader: bootloader, 9600 baud, empty buffer.
    pub fn reboot(&mut self) {
        self.mode = Mode::Bootloader;
        self.baud = 9600;
        self.buffer.clear();
        self.read_index = 0;
        self.decoder.reset();
    }

    /// Whether the reader is stalled (answers nothing) for the stall's duration now.
    pub fn stall_duration(&mut self) -> Option<Duration> {
        match (self.faults.stall_after, self.stalled_until_command) {
            (Some(n), None) if self.commands >= n => {
                self.stalled_until_command = Some(self.commands);
                Some(self.faults.stall_for)
            }
            _ => None,
        }
    }

    /// Bytes from the host at `host_baud`. `search` runs a search of `timeout_ms` and returns
    /// the tags it heard. Returns the replies, in order.
    pub fn receive(
        &mut self,
        bytes: &[u8],
        host_baud: u32,
        search: &mut dyn FnMut(u16) -> Vec<TagRecord>,
    ) -> Vec<Reply> {
        if host_baud != self.baud {
            // At the wrong rate the UART hears only framing errors: nothing decodes.
            return Vec::new();
        }
        self.decoder.push(bytes);
        let mut replies = Vec::new();
        while let Some(frame) = self.decoder.next_frame() {
            self.commands += 1;
            if let Some(n) = self.faults.reboot_after
                && self.commands == n
            {
                self.reboot();
                return replies;
            }
            let command = Command::decode(frame.opcode, &frame.data);
            let mut reply = self.execute(&command, frame.opcode, search);
            if self.faults.drop_rate > 0.0 && self.rng.random::<f64>() < self.faults.drop_rate {
                continue;
            }
            if self.faults.corrupt_rate > 0.0 {
                for b in &mut reply.bytes {
                    if self.rng.random::<f64>() < self.faults.corrupt_rate {
                        *b ^= 1 << self.rng.random_range(0..8);
                    }
                }
            }
            let switch = reply.new_baud;
            replies.push(reply);
            if let Some(b) = switch {
                self.baud = b;
                break;
            }
        }
        replies
    }

    fn respond(opcode: u8, status: Status, data: Vec<u8>) -> Reply {
        Reply {
            bytes: ResponseFrame { opcode, status, data }.encode(),
            delay: Duration::ZERO,
            new_baud: None,
        }
    }

    fn execute(&mut self, command: &Command, op: u8, search: &mut dyn FnMut(u16) -> Vec<TagRecord>) -> Reply {
        let ok = |data: Vec<u8>| Self::respond(op, Status::OK, data);
        let fail = |status: Status| Self::respond(op, status, vec![]);
        match (self.mode, command) {
            (_, Command::GetVersion) => ok(simulated_version(self.mode == Mode::Bootloader).encode()),
            (_, Command::SetBaudRate(b)) => {
                if [9600, 19_200, 38_400, 57_600, 115_200, 230_400, 460_800, 921_600].contains(b) {
                    Reply { new_baud: Some(*b), ..ok(vec![]) }
                } else {
                    fail(Status::INVALID_BAUD_RATE)
                }
            }
            (Mode::Bootloader, Command::BootFirmware) => {
                self.mode = Mode::Application;
                Reply { delay: Duration::from_millis(150), ..ok(self.version.encode()) }
            }
            (Mode::Application, Command::BootFirmware) => fail(Status::INVALID_OPCODE),
            (Mode::Bootloader, _) => fail(Status::INVALID_OPCODE),
            (Mode::Application, Command::SetAntennaPort { tx, rx }) => {
                if *tx == 1 && *rx == 1 {
                    ok(vec![])
                } else {
                    fail(Status::INVALID_PARAMETER)
                }
            }
            (Mode::Application, Command::SetReadTxPower(p)) => {
                if *p > 3000 {
                    fail(Status::POWER_TOO_HIGH)
                } else if *p < 500 {
                    fail(Status::POWER_TOO_LOW)
                } else {
                    self.power_cdbm = *p;
                    ok(vec![])
                }
            }
            (Mode::Application, Command::SetTagProtocol(p)) => {
                if p.code() == 0x0005 {
                    ok(vec![])
                } else {
                    fail(Status::INVALID_PROTOCOL)
                }
            }
            (Mode::Application, Command::SetRegion(r)) => {
                if matches!(r, Region::Other(_)) {
                    fail(Status::INVALID_REGION)
                } else {
                    self.region = *r;
                    ok(vec![])
                }
            }
            (Mode::Application, Command::ReadTagMultiple { timeout_ms, .. }) => {
                let heard = search(*timeout_ms);
                let found = heard.len();
                for tag in heard {
                    match self.buffer.iter_mut().find(|t| t.epc == tag.epc) {
                        Some(t) => {
                            t.read_count =
                                Some(t.read_count.unwrap_or(1).saturating_add(tag.read_count.unwrap_or(1)));
                            t.rssi_dbm = t.rssi_dbm.max(tag.rssi_dbm);
                        }
                        None => self.buffer.push(tag),
                    }
                }
                let delay = Duration::from_millis(u64::from(*timeout_ms));
                let reply =
                    if found == 0 { fail(Status::NO_TAGS_FOUND) } else { ok(vec![found.min(255) as u8]) };
                Reply { delay, ..reply }
            }
            (Mode::Application, Command::GetTagBufferCount) => {
                let i = BufferIndices { read: self.read_index as u16, write: self.buffer.len() as u16 };
                let mut d = i.read.to_be_bytes().to_vec();
                d.extend_from_slice(&i.write.to_be_bytes());
                ok(d)
            }
            (Mode::Application, Command::GetTagBuffer { metadata, read_option }) => {
                let (start, end) = if *read_option == 1 {
                    match self.last_page {
                        Some(p) => p,
                        None => return fail(Status::TAG_BUFFER_NOT_ENOUGH_TAGS),
                    }
                } else {
                    if self.read_index >= self.buffer.len() {
                        return fail(Status::TAG_BUFFER_NOT_ENOUGH_TAGS);
                    }
                    let epc_len = self.buffer[self.read_index].epc.len();
                    let n = TagBuffer::capacity(*metadata, epc_len).max(1);
                    let end = (self.read_index + n).min(self.buffer.len());
                    (self.read_index, end)
                };
                self.last_page = Some((start, end));
                self.read_index = end;
                let page = TagBuffer {
                    metadata: *metadata,
                    read_option: *read_option,
                    tags: self.buffer[start..end].to_vec(),
                };
                ok(page.encode())
            }
            (Mode::Application, Command::ClearTagBuffer) => {
                self.buffer.clear();
                self.read_index = 0;
                self.last_page = None;
                ok(vec![])
            }
            (Mode::Application, Command::Raw { .. }) => fail(Status::INVALID_OPCODE),
        }
    }
}

/// The metadata flags rfidbot's driver asks for; kept here so the mock and the driver agree.
pub const DRIVER_METADATA: Metadata = Metadata::DRIVER;

#[cfg(test)]
mod tests {
    use super::*;

    fn no_tags(_: u16) -> Vec<TagRecord> {
        vec![]
    }

    #[test]
    fn starts_in_the_bootloader_at_9600_and_hears_nothing_at_230400() {
        let mut r = SimulatedReader::new(Faults::default(), 1);
        let get_version = Command::GetVersion.encode();
        assert!(r.receive(&get_version, 230_400, &mut no_tags).is_empty());
        let replies = r.receive(&get_version, 9600, &mut no_tags);
        assert_eq!(replies.len(), 1);
        // protocols = 0: in the bootloader.
        assert_eq!(&replies[0].bytes[..5], &[0xFF, 20, crate::message::opcode::GET_VERSION, 0, 0]);
        assert_eq!(&replies[0].bytes[21..25], &[0, 0, 0, 0]);
        // Application commands are refused with 0x0101 in the bootloader.
        let r2 = r.receive(&Command::SetRegion(Region::Na).encode(), 9600, &mut no_tags);
        assert_eq!(&r2[0].bytes[3..5], &[0x01, 0x01]);
    }

    #[test]
    fn switches_baud_after_replying_at_the_old_rate() {
        let mut r = SimulatedReader::new(Faults::default(), 1);
        let replies = r.receive(&Command::SetBaudRate(230_400).encode(), 9600, &mut no_tags);
        assert_eq!(replies[0].new_baud, Some(230_400));
        assert_eq!(r.baud(), 230_400);
        assert_eq!(
            replies[0].bytes,
            ResponseFrame { opcode: 0x06, status: Status::OK, data: vec![] }.encode()
        );
    }

    #[test]
    fn boots_once() {
        let mut r = SimulatedReader::new(Faults::default(), 1);
        let boot = Command::BootFirmware.encode();
        assert_eq!(&r.receive(&boot, 9600, &mut no_tags)[0].bytes[3..5], &[0, 0]);
        // `FF 00 04 01 01 C5 45`: already running.
        let hex = [0xFF, 0x00, 0x04, 0x01, 0x01, 0xC5, 0x45];
        assert_eq!(r.receive(&boot, 9600, &mut no_tags)[0].bytes, hex);
    }
}
