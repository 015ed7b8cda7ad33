//! Typed commands and their responses.

use rfidbot_msgs::Epc;

use crate::Status;
use crate::frame::{CommandFrame, MAX_DATA, ResponseFrame};

/// Opcodes.
pub mod opcode {
    /// Get Version.
    pub const GET_VERSION: u8 = 0x03;
    /// Boot Firmware.
    pub const BOOT_FIRMWARE: u8 = 0x04;
    /// Set Baud Rate.
    pub const SET_BAUD_RATE: u8 = 0x06;
    /// Read Tag ID Multiple.
    pub const READ_TAG_MULTIPLE: u8 = 0x22;
    /// Get Tag Buffer.
    pub const GET_TAG_BUFFER: u8 = 0x29;
    /// Clear Tag Buffer.
    pub const CLEAR_TAG_BUFFER: u8 = 0x2A;
    /// Set Antenna Port.
    pub const SET_ANTENNA_PORT: u8 = 0x91;
    /// Set Read TX Power.
    pub const SET_READ_TX_POWER: u8 = 0x92;
    /// Set Tag Protocol.
    pub const SET_TAG_PROTOCOL: u8 = 0x93;
    /// Set Region.
    pub const SET_REGION: u8 = 0x97;
}

/// Air protocols.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Protocol {
    /// ISO 18000-6B.
    Iso180006b,
    /// EPC Class 1 Gen 2.
    Gen2,
    /// Another code.
    Other(u16),
}

impl Protocol {
    /// The wire code.
    pub fn code(self) -> u16 {
        match self {
            Protocol::Iso180006b => 0x0003,
            Protocol::Gen2 => 0x0005,
            Protocol::Other(c) => c,
        }
    }

    /// From the wire code.
    pub fn from_code(c: u16) -> Protocol {
        match c {
            0x0003 => Protocol::Iso180006b,
            0x0005 => Protocol::Gen2,
            c => Protocol::Other(c),
        }
    }
}

/// Regulatory regions.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Region {
    /// North America (FCC).
    Na,
    /// Europe.
    Eu,
    /// Korea.
    Kr,
    /// India.
    In,
    /// Japan.
    Jp,
    /// China.
    Prc,
    /// Europe, 2.
    Eu2,
    /// Europe, 3.
    Eu3,
    /// Open (no limits).
    Open,
    /// Another code.
    Other(u8),
}

impl Region {
    /// The wire code.
    pub fn code(self) -> u8 {
        match self {
            Region::Na => 0x01,
            Region::Eu => 0x02,
            Region::Kr => 0x03,
            Region::In => 0x04,
            Region::Jp => 0x05,
            Region::Prc => 0x06,
            Region::Eu2 => 0x07,
            Region::Eu3 => 0x08,
            Region::Open => 0xFF,
            Region::Other(c) => c,
        }
    }

    /// From the wire code.
    pub fn from_code(c: u8) -> Region {
        match c {
            0x01 => Region::Na,
            0x02 => Region::Eu,
            0x03 => Region::Kr,
            0x04 => Region::In,
            0x05 => Region::Jp,
            0x06 => Region::Prc,
            0x07 => Region::Eu2,
            0x08 => Region::Eu3,
            0xFF => Region::Open,
            c => Region::Other(c),
        }
    }

    /// From a name on the command line or in a config (`na`, `eu`, …).
    pub fn from_name(name: &str) -> Option<Region> {
        Some(match name.to_ascii_lowercase().as_str() {
            "na" | "us" | "fcc" => Region::Na,
            "eu" => Region::Eu,
            "kr" => Region::Kr,
            "in" => Region::In,
            "jp" => Region::Jp,
            "prc" | "cn" => Region::Prc,
            "eu2" => Region::Eu2,
            "eu3" => Region::Eu3,
            "open" => Region::Open,
            _ => return None,
        })
    }
}

/// Which metadata Get Tag Buffer returns with each tag (bit flags, in this order on the wire).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Metadata(pub u16);

impl Metadata {
    /// Read count (u8).
    pub const READ_COUNT: Metadata = Metadata(0x0001);
    /// RSSI (u8; signed dBm on current firmware).
    pub const RSSI: Metadata = Metadata(0x0002);
    /// Antenna id (u8: TX high nibble, RX low).
    pub const ANTENNA: Metadata = Metadata(0x0004);
    /// Frequency (u24, kHz).
    pub const FREQUENCY: Metadata = Metadata(0x0008);
    /// Timestamp (u32, ms).
    pub const TIMESTAMP: Metadata = Metadata(0x0010);
    /// Phase / reserved (u16).
    pub const PHASE: Metadata = Metadata(0x0020);
    /// Protocol (u8).
    pub const PROTOCOL: Metadata = Metadata(0x0040);
    /// What the driver asks for: read count, RSSI, antenna, frequency.
    pub const DRIVER: Metadata = Metadata(0x000F);

    /// Whether `flag` is set.
    pub fn has(self, flag: Metadata) -> bool {
        self.0 & flag.0 != 0
    }

    /// Bytes of metadata per tag record.
    pub fn record_bytes(self) -> usize {
        [(0x01, 1), (0x02, 1), (0x04, 1), (0x08, 3), (0x10, 4), (0x20, 2), (0x40, 1)]
            .iter()
            .filter(|(bit, _)| self.0 & bit != 0)
            .map(|(_, n)| n)
            .sum()
    }
}

/// A command to the reader.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Command {
    /// Get Version (works in the bootloader and the application).
    GetVersion,
    /// Start the application firmware from the bootloader.
    BootFirmware,
    /// Change the serial rate (the reply comes at the old rate).
    SetBaudRate(u32),
    /// Choose the transmit and receive antenna ports.
    SetAntennaPort {
        /// Transmit port.
        tx: u8,
        /// Receive port.
        rx: u8,
    },
    /// Read power, centi-dBm (3000 = 30.00 dBm).
    SetReadTxPower(u16),
    /// Air protocol.
    SetTagProtocol(Protocol),
    /// Regulatory region.
    SetRegion(Region),
    /// Search for tags for `timeout_ms`, filling the tag buffer.
    ReadTagMultiple {
        /// Search flags (0x0001: automatic multi-antenna).
        flags: u16,
        /// How long to search, ms.
        timeout_ms: u16,
    },
    /// How many tags the buffer holds (its read and write indices).
    GetTagBufferCount,
    /// The buffered tags with their metadata.
    GetTagBuffer {
        /// Which metadata to return.
        metadata: Metadata,
        /// 0: the next tags; 1: resend the last ones.
        read_option: u8,
    },
    /// Empty the tag buffer.
    ClearTagBuffer,
    /// Any other opcode, raw.
    Raw {
        /// Opcode.
        opcode: u8,
        /// Data.
        data: Vec<u8>,
    },
}

impl Command {
    /// The opcode.
    pub fn opcode(&self) -> u8 {
        self.frame().opcode
    }

    /// The frame carrying this command.
    pub fn frame(&self) -> CommandFrame {
        use opcode::*;
        let (opcode, data) = match self {
            Command::GetVersion => (GET_VERSION, vec![]),
            Command::BootFirmware => (BOOT_FIRMWARE, vec![]),
            Command::SetBaudRate(b) => (SET_BAUD_RATE, b.to_be_bytes().to_vec()),
            Command::SetAntennaPort { tx, rx } => (SET_ANTENNA_PORT, vec![*tx, *rx]),
            Command::SetReadTxPower(p) => (SET_READ_TX_POWER, p.to_be_bytes().to_vec()),
            Command::SetTagProtocol(p) => (SET_TAG_PROTOCOL, p.code().to_be_bytes().to_vec()),
            Command::SetRegion(r) => (SET_REGION, vec![r.code()]),
            Command::ReadTagMultiple { flags, timeout_ms } => {
                let mut d = flags.to_be_bytes().to_vec();
                d.extend_from_slice(&timeout_ms.to_be_bytes());
                (READ_TAG_MULTIPLE, d)
            }
            Command::GetTagBufferCount => (GET_TAG_BUFFER, vec![]),
            Command::GetTagBuffer { metadata, read_option } => {
                let mut d = metadata.0.to_be_bytes().to_vec();
                d.push(*read_option);
                (GET_TAG_BUFFER, d)
            }
            Command::ClearTagBuffer => (CLEAR_TAG_BUFFER, vec![]),
            Command::Raw { opcode, data } => (*opcode, data.clone()),
        };
        CommandFrame { opcode, data }
    }

    /// The bytes on the wire.
    pub fn encode(&self) -> Vec<u8> {
        self.frame().encode()
    }

    /// The command a frame carries (what a simulated reader does on receiving it). Forms this
    /// crate does not know come back as [`Command::Raw`].
    pub fn decode(opcode: u8, data: &[u8]) -> Command {
        use opcode::*;
        let raw = || Command::Raw { opcode, data: data.to_vec() };
        match (opcode, data) {
            (GET_VERSION, []) => Command::GetVersion,
            (BOOT_FIRMWARE, []) => Command::BootFirmware,
            (SET_BAUD_RATE, [a, b, c, d]) => Command::SetBaudRate(u32::from_be_bytes([*a, *b, *c, *d])),
            (SET_ANTENNA_PORT, [tx, rx]) => Command::SetAntennaPort { tx: *tx, rx: *rx },
            (SET_READ_TX_POWER, [a, b]) => Command::SetReadTxPower(u16::from_be_bytes([*a, *b])),
            (SET_TAG_PROTOCOL, [a, b]) => {
                Command::SetTagProtocol(Protocol::from_code(u16::from_be_bytes([*a, *b])))
            }
            (SET_REGION, [r]) => Command::SetRegion(Region::from_code(*r)),
            (READ_TAG_MULTIPLE, [a, b, c, d]) => Command::ReadTagMultiple {
                flags: u16::from_be_bytes([*a, *b]),
                timeout_ms: u16::from_be_bytes([*c, *d]),
            },
            (GET_TAG_BUFFER, []) => Command::GetTagBufferCount,
            (GET_TAG_BUFFER, [a, b, o]) => {
                Command::GetTagBuffer { metadata: Metadata(u16::from_be_bytes([*a, *b])), read_option: *o }
            }
            (CLEAR_TAG_BUFFER, []) => Command::ClearTagBuffer,
            _ => raw(),
        }
    }
}

/// Why a response is not what its command expects.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ResponseError {
    /// The reader answered with an error status.
    #[error("the reader answered opcode 0x{opcode:02X} with status {status}")]
    Status {
        /// The command's opcode.
        opcode: u8,
        /// The status.
        status: Status,
    },
    /// The response is for another command.
    #[error("expected a response to opcode 0x{expected:02X}, got one to 0x{got:02X}")]
    WrongOpcode {
        /// The command sent.
        expected: u8,
        /// The opcode answered.
        got: u8,
    },
    /// The data does not have the expected form.
    #[error("response to opcode 0x{opcode:02X}: {message}")]
    Malformed {
        /// The command's opcode.
        opcode: u8,
        /// What was wrong.
        message: String,
    },
}

/// Version information (Get Version and Boot Firmware).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct VersionInfo {
    /// Bootloader version.
    pub bootloader: [u8; 4],
    /// Hardware version; byte 0 is the model (0x00 M5e, 0x01 M5e-Compact, …).
    pub hardware: [u8; 4],
    /// Firmware date.
    pub firmware_date: [u8; 4],
    /// Firmware version.
    pub firmware_version: [u8; 4],
    /// Supported protocols as a bit mask; 0 means the bootloader is running.
    pub protocols: u32,
}

impl VersionInfo {
    /// Whether the reader is in its bootloader.
    pub fn in_bootloader(&self) -> bool {
        self.protocols == 0
    }

    /// The model name from the hardware version.
    pub fn model(&self) -> &'static str {
        match self.hardware[0] {
            0x00 => "M5e",
            0x01 => "M5e-Compact",
            0x02 => "M5e-EU/I",
            0x03 => "M4e",
            0x18 => "M6e",
            _ => "unknown model",
        }
    }

    /// The 20 data bytes.
    pub fn encode(&self) -> Vec<u8> {
        let mut d = Vec::with_capacity(20);
        for part in [self.bootloader, self.hardware, self.firmware_date, self.firmware_version] {
            d.extend_from_slice(&part);
        }
        d.extend_from_slice(&self.protocols.to_be_bytes());
        d
    }

    fn parse(data: &[u8]) -> Option<VersionInfo> {
        let d: &[u8; 20] = data.get(..20)?.try_into().ok()?;
        let four = |i: usize| [d[i], d[i + 1], d[i + 2], d[i + 3]];
        Some(VersionInfo {
            bootloader: four(0),
            hardware: four(4),
            firmware_date: four(8),
            firmware_version: four(12),
            protocols: u32::from_be_bytes(four(16)),
        })
    }
}

/// One tag of the tag buffer.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TagRecord {
    /// Read count, if asked for.
    pub read_count: Option<u8>,
    /// RSSI byte read as signed dBm, if asked for.
    pub rssi_dbm: Option<i8>,
    /// Antenna byte (TX high nibble, RX low), if asked for.
    pub antenna: Option<u8>,
    /// Frequency, kHz, if asked for.
    pub frequency_khz: Option<u32>,
    /// Reader timestamp, ms, if asked for.
    pub timestamp_ms: Option<u32>,
    /// Phase / reserved, if asked for.
    pub phase: Option<u16>,
    /// Protocol code, if asked for.
    pub protocol: Option<u8>,
    /// Protocol control word.
    pub pc: u16,
    /// EPC bytes.
    pub epc: Vec<u8>,
    /// The tag's CRC.
    pub tag_crc: u16,
}

impl TagRecord {
    /// The EPC as rfidbot's type.
    pub fn epc(&self) -> Epc {
        Epc::from_bytes(&self.epc)
    }

    /// The record's bytes for the given metadata.
    pub fn encode(&self, metadata: Metadata, out: &mut Vec<u8>) {
        if metadata.has(Metadata::READ_COUNT) {
            out.push(self.read_count.unwrap_or(1));
        }
        if metadata.has(Metadata::RSSI) {
            out.push(self.rssi_dbm.unwrap_or(0) as u8);
        }
        if metadata.has(Metadata::ANTENNA) {
            out.push(self.antenna.unwrap_or(0x11));
        }
        if metadata.has(Metadata::FREQUENCY) {
            out.extend_from_slice(&self.frequency_khz.unwrap_or(0).to_be_bytes()[1..]);
        }
        if metadata.has(Metadata::TIMESTAMP) {
            out.extend_from_slice(&self.timestamp_ms.unwrap_or(0).to_be_bytes());
        }
        if metadata.has(Metadata::PHASE) {
            out.extend_from_slice(&self.phase.unwrap_or(0).to_be_bytes());
        }
        if metadata.has(Metadata::PROTOCOL) {
            out.push(self.protocol.unwrap_or(0x05));
        }
        let bits = ((self.epc.len() + 4) * 8) as u16;
        out.extend_from_slice(&bits.to_be_bytes());
        out.extend_from_slice(&self.pc.to_be_bytes());
        out.extend_from_slice(&self.epc);
        out.extend_from_slice(&self.tag_crc.to_be_bytes());
    }

    /// Bytes this record takes on the wire.
    pub fn encoded_len(&self, metadata: Metadata) -> usize {
        metadata.record_bytes() + 2 + 2 + self.epc.len() + 2
    }
}

/// The tag buffer's indices (Get Tag Buffer without data).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BufferIndices {
    /// Next tag to be read out.
    pub read: u16,
    /// Next free slot.
    pub write: u16,
}

impl BufferIndices {
    /// Tags waiting in the buffer.
    pub fn remaining(&self) -> u16 {
        self.write.saturating_sub(self.read)
    }
}

/// A page of the tag buffer.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TagBuffer {
    /// The metadata flags echoed.
    pub metadata: Metadata,
    /// The read option echoed.
    pub read_option: u8,
    /// The tags.
    pub tags: Vec<TagRecord>,
}

impl TagBuffer {
    /// The response's data bytes.
    pub fn encode(&self) -> Vec<u8> {
        let mut d = self.metadata.0.to_be_bytes().to_vec();
        d.push(self.read_option);
        d.push(self.tags.len() as u8);
        for t in &self.tags {
            t.encode(self.metadata, &mut d);
        }
        d
    }

    /// How many records of `metadata` with `epc_len`-byte EPCs fit in one response.
    pub fn capacity(metadata: Metadata, epc_len: usize) -> usize {
        (MAX_DATA - 4) / (metadata.record_bytes() + 6 + epc_len)
    }
}

/// A decoded response to a specific command.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Response {
    /// Nothing but success.
    Done,
    /// Get Version / Boot Firmware.
    Version(VersionInfo),
    /// Read Tag Multiple: how many tags were found (0 when the status said "no tags found").
    TagsFound(u32),
    /// Get Tag Buffer indices.
    Indices(BufferIndices),
    /// Get Tag Buffer records.
    Buffer(TagBuffer),
}

fn malformed(opcode: u8, message: impl Into<String>) -> ResponseError {
    ResponseError::Malformed { opcode, message: message.into() }
}

/// Interprets a response frame as the answer to `command`.
pub fn parse_response(command: &Command, frame: &ResponseFrame) -> Result<Response, ResponseError> {
    let op = command.opcode();
    if frame.opcode != op {
        return Err(ResponseError::WrongOpcode { expected: op, got: frame.opcode });
    }
    let d = &frame.data[..];
    match command {
        Command::ReadTagMultiple { .. } if frame.status == Status::NO_TAGS_FOUND => {
            return Ok(Response::TagsFound(0));
        }
        Command::BootFirmware if frame.status == Status::INVALID_OPCODE => return Ok(Response::Done),
        _ if !frame.status.is_ok() => return Err(ResponseError::Status { opcode: op, status: frame.status }),
        _ => {}
    }
    Ok(match command {
        Command::GetVersion | Command::BootFirmware => match VersionInfo::parse(d) {
            Some(v) => Response::Version(v),
            None if matches!(command, Command::BootFirmware) && d.is_empty() => Response::Done,
            None => return Err(malformed(op, format!("version info needs 20 bytes, got {}", d.len()))),
        },
        Command::ReadTagMultiple { .. } => Response::TagsFound(match d {
            [n] => u32::from(*n),
            [_, _, _, n] => u32::from(*n),
            [_, _, _, a, b, c, e] => u32::from_be_bytes([*a, *b, *c, *e]),
            _ => return Err(malformed(op, format!("a tag count in {} bytes", d.len()))),
        }),
        Command::GetTagBufferCount => match d {
            [a, b, c, e] => Response::Indices(BufferIndices {
                read: u16::from_be_bytes([*a, *b]),
                write: u16::from_be_bytes([*c, *e]),
            }),
            [_, _, _, _, a, b, c, e] => Response::Indices(BufferIndices {
                read: u16::from_be_bytes([*a, *b]),
                write: u16::from_be_bytes([*c, *e]),
            }),
            _ => return Err(malformed(op, format!("buffer indices in {} bytes", d.len()))),
        },
        Command::GetTagBuffer { .. } => Response::Buffer(parse_tag_buffer(op, d)?),
        _ => Response::Done,
    })
}

fn parse_tag_buffer(op: u8, d: &[u8]) -> Result<TagBuffer, ResponseError> {
    if d.len() < 4 {
        return Err(malformed(op, format!("a tag buffer page needs 4 header bytes, got {}", d.len())));
    }
    let metadata = Metadata(u16::from_be_bytes([d[0], d[1]]));
    let read_option = d[2];
    let count = d[3] as usize;
    let mut at = 4;
    let mut take = |n: usize, what: &str| -> Result<&[u8], ResponseError> {
        let s =
            d.get(at..at + n).ok_or_else(|| malformed(op, format!("tag record cut short in its {what}")))?;
        at += n;
        Ok(s)
    };
    let mut tags = Vec::with_capacity(count);
    for _ in 0..count {
        let mut t = TagRecord {
            read_count: None,
            rssi_dbm: None,
            antenna: None,
            frequency_khz: None,
            timestamp_ms: None,
            phase: None,
            protocol: None,
            pc: 0,
            epc: vec![],
            tag_crc: 0,
        };
        if metadata.has(Metadata::READ_COUNT) {
            t.read_count = Some(take(1, "read count")?[0]);
        }
        if metadata.has(Metadata::RSSI) {
            t.rssi_dbm = Some(take(1, "RSSI")?[0] as i8);
        }
        if metadata.has(Metadata::ANTENNA) {
            t.antenna = Some(take(1, "antenna")?[0]);
        }
        if metadata.has(Metadata::FREQUENCY) {
            let f = take(3, "frequency")?;
            t.frequency_khz = Some(u32::from_be_bytes([0, f[0], f[1], f[2]]));
        }
        if metadata.has(Metadata::TIMESTAMP) {
            let s = take(4, "timestamp")?;
            t.timestamp_ms = Some(u32::from_be_bytes([s[0], s[1], s[2], s[3]]));
        }
        if metadata.has(Metadata::PHASE) {
            let s = take(2, "phase")?;
            t.phase = Some(u16::from_be_bytes([s[0], s[1]]));
        }
        if metadata.has(Metadata::PROTOCOL) {
            t.protocol = Some(take(1, "protocol")?[0]);
        }
        let bits = take(2, "EPC length")?;
        let bits = u16::from_be_bytes([bits[0], bits[1]]) as usize;
        if !bits.is_multiple_of(8) || bits < 32 {
            return Err(malformed(
                op,
                format!("EPC length {bits} bits is not PC + EPC + CRC in whole bytes"),
            ));
        }
        let body = take(bits / 8, "EPC")?;
        t.pc = u16::from_be_bytes([body[0], body[1]]);
        t.epc = body[2..body.len() - 2].to_vec();
        t.tag_crc = u16::from_be_bytes([body[body.len() - 2], body[body.len() - 1]]);
        tags.push(t);
    }
    if at != d.len() {
        return Err(malformed(op, format!("{} bytes after the last tag record", d.len() - at)));
    }
    Ok(TagBuffer { metadata, read_option, tags })
}

/// The response a reader sends: success with data.
pub fn ok_response(opcode: u8, data: Vec<u8>) -> ResponseFrame {
    ResponseFrame { opcode, status: Status::OK, data }
}
