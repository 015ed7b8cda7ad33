//! Stream frames: `19, n, id, data…, id, data…, checksum`, where n counts the ids and data
//! and the checksum makes all the bytes sum to 0 (mod 256). One every 15 ms.

use crate::packet::{Sensors, packet_size};

/// The stream frame header byte.
pub const HEADER: u8 = 19;

/// The ids of `ids` that fit one stream frame (its length byte counts at most 255 bytes of
/// ids and data); unknown ids are left out.
pub fn fitting(ids: &[u8]) -> Vec<u8> {
    let mut n = 0;
    let mut out = Vec::new();
    for &id in ids {
        let Some(size) = crate::packet::packet_size(id) else { continue };
        if n + 1 + size > 255 {
            break;
        }
        n += 1 + size;
        out.push(id);
    }
    out
}

/// Builds a stream frame of the given packets (those that fit: see [`fitting`]).
pub fn encode_frame(sensors: &Sensors, ids: &[u8]) -> Vec<u8> {
    let mut body = Vec::new();
    for id in fitting(ids) {
        if let Ok(bytes) = sensors.encode(id) {
            body.push(id);
            body.extend(bytes);
        }
    }
    let mut frame = vec![HEADER, body.len() as u8];
    frame.extend(&body);
    let sum: u8 = frame.iter().fold(0u8, |a, b| a.wrapping_add(*b));
    frame.push(0u8.wrapping_sub(sum));
    frame
}

/// Counters of what the framer threw away.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FramerStats {
    /// Frames decoded.
    pub frames: u64,
    /// Frames with a bad checksum.
    pub bad_checksums: u64,
    /// Frames whose checksum held but whose contents were not packets.
    pub bad_frames: u64,
    /// Bytes skipped looking for a header.
    pub skipped_bytes: u64,
}

/// Splits a byte stream into stream frames, resynchronising on garbage and bad checksums.
#[derive(Clone, Debug, Default)]
pub struct Framer {
    buf: Vec<u8>,
    stats: FramerStats,
}

impl Framer {
    /// An empty framer.
    pub fn new() -> Self {
        Self::default()
    }

    /// The counters.
    pub fn stats(&self) -> FramerStats {
        self.stats
    }

    /// Adds bytes that arrived.
    pub fn push(&mut self, bytes: &[u8]) {
        self.buf.extend_from_slice(bytes);
    }

    /// The next frame's packets as `(id, bytes)`, or `None` until more bytes arrive.
    pub fn next_frame(&mut self) -> Option<Vec<(u8, Vec<u8>)>> {
        loop {
            let Some(start) = self.buf.iter().position(|&b| b == HEADER) else {
                self.stats.skipped_bytes += self.buf.len() as u64;
                self.buf.clear();
                return None;
            };
            if start > 0 {
                self.stats.skipped_bytes += start as u64;
                self.buf.drain(..start);
            }
            if self.buf.len() < 2 {
                return None;
            }
            let n = usize::from(self.buf[1]);
            if self.buf.len() < n + 3 {
                return None;
            }
            let sum = self.buf[..n + 3].iter().fold(0u8, |a, b| a.wrapping_add(*b));
            if sum != 0 {
                self.stats.bad_checksums += 1;
                self.skip();
                continue;
            }
            let body = &self.buf[2..2 + n];
            match split(body) {
                Some(packets) => {
                    self.buf.drain(..n + 3);
                    self.stats.frames += 1;
                    return Some(packets);
                }
                None => {
                    self.stats.bad_frames += 1;
                    self.skip();
                }
            }
        }
    }

    fn skip(&mut self) {
        self.buf.remove(0);
        self.stats.skipped_bytes += 1;
    }
}

fn split(mut body: &[u8]) -> Option<Vec<(u8, Vec<u8>)>> {
    let mut out = Vec::new();
    while let Some((&id, rest)) = body.split_first() {
        let n = packet_size(id)?;
        if rest.len() < n {
            return None;
        }
        out.push((id, rest[..n].to_vec()));
        body = &rest[n..];
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_specs_example_frame() {
        // 7, 19, 20, 22, 35 with 0, 0, 0, 15800 mV, 2.
        let s = Sensors { voltage_mv: 15_800, oi_mode: 2, ..Sensors::default() };
        let frame = encode_frame(&s, &[7, 19, 20, 22, 35]);
        assert_eq!(
            frame,
            vec![
                0x13, 0x0D, 0x07, 0x00, 0x13, 0x00, 0x00, 0x14, 0x00, 0x00, 0x16, 0x3D, 0xB8, 0x23, 0x02,
                0x82
            ]
        );
        let mut f = Framer::new();
        f.push(&frame);
        let packets = f.next_frame().unwrap();
        assert_eq!(packets.len(), 5);
        assert_eq!(packets[3], (22, vec![0x3D, 0xB8]));
    }

    #[test]
    fn bad_checksums_are_dropped_and_counted() {
        let s = Sensors { voltage_mv: 15_000, ..Sensors::default() };
        let good = encode_frame(&s, &[22, 35]);
        let mut bad = good.clone();
        let last = bad.len() - 1;
        bad[last] ^= 0x40;
        let mut f = Framer::new();
        f.push(&[1, 2, 3]);
        f.push(&bad);
        f.push(&good);
        assert_eq!(f.next_frame().unwrap()[0], (22, 15_000u16.to_be_bytes().to_vec()));
        assert!(f.next_frame().is_none());
        assert_eq!(f.stats().bad_checksums, 1);
    }
}
