//! Framing: `FF LEN OP DATA CRC` from the host, `FF LEN OP STATUS DATA CRC` from the reader.
//! LEN counts DATA only (not the opcode, not the status word); the CRC covers everything after
//! the `FF` and is sent high byte first.

use crate::Status;
use crate::crc::crc;

/// The largest DATA length the reader sends or accepts.
pub const MAX_DATA: usize = 0xF8;

/// A frame from the host to the reader.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CommandFrame {
    /// Opcode.
    pub opcode: u8,
    /// Data bytes.
    pub data: Vec<u8>,
}

/// A frame from the reader to the host.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ResponseFrame {
    /// The opcode of the command answered.
    pub opcode: u8,
    /// Status word.
    pub status: Status,
    /// Data bytes.
    pub data: Vec<u8>,
}

impl CommandFrame {
    /// The bytes on the wire. `data` longer than [`MAX_DATA`] is a programming error.
    pub fn encode(&self) -> Vec<u8> {
        assert!(self.data.len() <= MAX_DATA, "M5e frames carry at most {MAX_DATA} data bytes");
        let mut out = Vec::with_capacity(self.data.len() + 5);
        out.push(0xFF);
        out.push(self.data.len() as u8);
        out.push(self.opcode);
        out.extend_from_slice(&self.data);
        let c = crc(&out[1..]);
        out.extend_from_slice(&c.to_be_bytes());
        out
    }
}

impl ResponseFrame {
    /// The bytes on the wire.
    pub fn encode(&self) -> Vec<u8> {
        assert!(self.data.len() <= MAX_DATA, "M5e frames carry at most {MAX_DATA} data bytes");
        let mut out = Vec::with_capacity(self.data.len() + 7);
        out.push(0xFF);
        out.push(self.data.len() as u8);
        out.push(self.opcode);
        out.extend_from_slice(&self.status.0.to_be_bytes());
        out.extend_from_slice(&self.data);
        let c = crc(&out[1..]);
        out.extend_from_slice(&c.to_be_bytes());
        out
    }
}

/// Which way the frames go, which decides whether a status word follows the opcode.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Direction {
    /// Frames the host sends (decoded by a simulated reader).
    ToReader,
    /// Frames the reader sends (decoded by the host).
    FromReader,
}

/// Counters of what the decoder threw away.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DecodeStats {
    /// Frames whose CRC did not match.
    pub crc_errors: u64,
    /// Bytes skipped while looking for a frame start.
    pub skipped_bytes: u64,
    /// Frames decoded.
    pub frames: u64,
}

/// A streaming decoder: feed it bytes as they arrive and take frames out. A partial frame
/// waits for more bytes; garbage and frames with a bad CRC are skipped (and counted) by
/// resynchronising on the next `FF`.
#[derive(Clone, Debug)]
pub struct Decoder {
    direction: Direction,
    buf: Vec<u8>,
    /// Bytes before this are consumed (compacted away lazily, so decoding stays linear).
    start: usize,
    stats: DecodeStats,
}

/// A decoded frame of either direction.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RawFrame {
    /// Opcode.
    pub opcode: u8,
    /// Status word (only for frames from the reader).
    pub status: Option<Status>,
    /// Data bytes.
    pub data: Vec<u8>,
}

impl Decoder {
    /// A decoder for frames going `direction`.
    pub fn new(direction: Direction) -> Self {
        Decoder { direction, buf: Vec::new(), start: 0, stats: DecodeStats::default() }
    }

    /// What was decoded and thrown away so far.
    pub fn stats(&self) -> DecodeStats {
        self.stats
    }

    /// Bytes waiting for the rest of their frame.
    pub fn pending(&self) -> usize {
        self.buf.len() - self.start
    }

    /// Forgets any partial frame (after a reopen at another baud rate).
    pub fn reset(&mut self) {
        self.stats.skipped_bytes += self.pending() as u64;
        self.buf.clear();
        self.start = 0;
    }

    /// Adds bytes that arrived.
    pub fn push(&mut self, bytes: &[u8]) {
        if self.start > 0 && self.start >= self.buf.len() / 2 {
            self.buf.drain(..self.start);
            self.start = 0;
        }
        self.buf.extend_from_slice(bytes);
    }

    fn consume(&mut self, n: usize) {
        self.start += n;
        if self.start == self.buf.len() {
            self.buf.clear();
            self.start = 0;
        }
    }

    /// The next complete frame, or `None` until more bytes arrive.
    pub fn next_frame(&mut self) -> Option<RawFrame> {
        let overhead = match self.direction {
            Direction::ToReader => 5,
            Direction::FromReader => 7,
        };
        loop {
            let window = &self.buf[self.start..];
            let Some(at) = window.iter().position(|&b| b == 0xFF) else {
                self.stats.skipped_bytes += window.len() as u64;
                self.buf.clear();
                self.start = 0;
                return None;
            };
            if at > 0 {
                self.stats.skipped_bytes += at as u64;
                self.consume(at);
            }
            let w = &self.buf[self.start..];
            if w.len() < 2 {
                return None;
            }
            let len = w[1] as usize;
            if len > MAX_DATA {
                self.skip_one();
                continue;
            }
            let total = len + overhead;
            if w.len() < total {
                return None;
            }
            let expected = u16::from_be_bytes([w[total - 2], w[total - 1]]);
            if crc(&w[1..total - 2]) != expected {
                self.stats.crc_errors += 1;
                self.skip_one();
                continue;
            }
            let opcode = w[2];
            let (status, data_start) = match self.direction {
                Direction::ToReader => (None, 3),
                Direction::FromReader => (Some(Status(u16::from_be_bytes([w[3], w[4]]))), 5),
            };
            let data = w[data_start..data_start + len].to_vec();
            self.consume(total);
            self.stats.frames += 1;
            return Some(RawFrame { opcode, status, data });
        }
    }

    fn skip_one(&mut self) {
        self.consume(1);
        self.stats.skipped_bytes += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hex(s: &str) -> Vec<u8> {
        s.split_whitespace().map(|b| u8::from_str_radix(b, 16).unwrap()).collect()
    }

    #[test]
    fn encodes_commands_and_responses() {
        assert_eq!(CommandFrame { opcode: 0x03, data: vec![] }.encode(), hex("FF 00 03 1D 0C"));
        let r = ResponseFrame { opcode: 0x22, status: Status::OK, data: vec![2] };
        assert_eq!(r.encode(), hex("FF 01 22 00 00 02 46 BA"));
    }

    #[test]
    fn needs_more_then_decodes() {
        let bytes = hex("FF 01 22 00 00 02 46 BA");
        let mut d = Decoder::new(Direction::FromReader);
        for (i, b) in bytes.iter().enumerate() {
            d.push(&[*b]);
            let f = d.next_frame();
            if i + 1 < bytes.len() {
                assert!(f.is_none());
            } else {
                assert_eq!(f, Some(RawFrame { opcode: 0x22, status: Some(Status::OK), data: vec![2] }));
            }
        }
    }

    #[test]
    fn resynchronises_on_garbage_and_bad_crc() {
        let good = hex("FF 00 2A 00 00 01 E8");
        let mut bad = good.clone();
        bad[6] ^= 1;
        let mut d = Decoder::new(Direction::FromReader);
        d.push(&[0x12, 0x34, 0xFF, 0xF9]);
        d.push(&bad);
        d.push(&good);
        let f = d.next_frame().unwrap();
        assert_eq!((f.opcode, f.status, f.data.len()), (0x2A, Some(Status::OK), 0));
        assert!(d.next_frame().is_none());
        assert_eq!(d.stats().crc_errors, 1);
        assert!(d.stats().skipped_bytes >= 4);
    }

    #[test]
    fn a_false_start_with_a_plausible_length_recovers_when_more_bytes_come() {
        // `FF 05` looks like the start of a 12-byte frame; the real frame hides inside it.
        let good = hex("FF 00 2A 00 00 01 E8");
        let mut d = Decoder::new(Direction::FromReader);
        d.push(&[0xFF, 0x05]);
        d.push(&good);
        assert!(d.next_frame().is_none(), "waits for the false frame's bytes");
        d.push(&good);
        assert_eq!(d.next_frame().map(|f| f.opcode), Some(0x2A));
        assert_eq!(d.next_frame().map(|f| f.opcode), Some(0x2A));
        assert_eq!(d.stats().crc_errors, 1);
    }

    #[test]
    fn an_impossible_length_is_skipped() {
        let mut d = Decoder::new(Direction::ToReader);
        d.push(&[0xFF, 0xFA]);
        d.push(&hex("FF 00 03 1D 0C"));
        assert_eq!(d.next_frame().unwrap().opcode, 0x03);
    }
}
