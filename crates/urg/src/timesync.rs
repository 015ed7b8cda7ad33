//! The sensor's millisecond clock (24 bits, wrapping every 4.66 hours) mapped to host time.
//!
//! Each scan gives a pair (sensor time, host arrival time). Arrival = sending + a latency that
//! is never negative and usually near its minimum, so the offset `host − sensor` is estimated as
//! the lowest one seen over a sliding window (robust to late arrivals), and the clocks' drift is
//! followed because old pairs leave the window. Wraps of the 24-bit counter are unwrapped.

use std::collections::VecDeque;

use rfidbot_msgs::Time;

/// Maps sensor timestamps to host time.
#[derive(Clone, Debug)]
pub struct TimeSync {
    window: usize,
    /// (unwrapped sensor ms, host − sensor ns).
    samples: VecDeque<(i64, i64)>,
    last_raw: Option<u32>,
    wraps: i64,
}

impl TimeSync {
    /// Keeps the last `window` pairs (about `window` scans).
    pub fn new(window: usize) -> Self {
        TimeSync { window: window.max(1), samples: VecDeque::new(), last_raw: None, wraps: 0 }
    }

    fn unwrap(&mut self, raw: u32) -> i64 {
        let raw = raw & 0xFF_FFFF;
        if let Some(last) = self.last_raw
            && raw < last
            && last - raw > 0x80_0000
        {
            self.wraps += 1;
        }
        self.last_raw = Some(raw);
        self.wraps * (1 << 24) + i64::from(raw)
    }

    /// Adds a scan's sensor timestamp and the host time it arrived; returns the host time the
    /// scan was taken at.
    pub fn map(&mut self, sensor_ms: u32, arrived: Time) -> Time {
        let s = self.unwrap(sensor_ms);
        let offset = arrived.nanos() - s * 1_000_000;
        self.samples.push_back((s, offset));
        while self.samples.len() > self.window {
            self.samples.pop_front();
        }
        let best = self.samples.iter().map(|(_, o)| *o).min().unwrap_or(offset);
        Time::from_nanos(s * 1_000_000 + best)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn late_arrivals_do_not_move_the_estimate() {
        let mut t = TimeSync::new(50);
        let base = 1_700_000_000_000_000_000i64;
        let mut out = vec![];
        for k in 0..100i64 {
            // Latency 2 ms, sometimes 40 ms.
            let latency = if k % 7 == 3 { 40_000_000 } else { 2_000_000 };
            let sensor = (k * 100) as u32;
            out.push(t.map(sensor, Time::from_nanos(base + k * 100_000_000 + latency)));
        }
        for (k, got) in out.iter().enumerate().skip(10) {
            let want = base + k as i64 * 100_000_000 + 2_000_000;
            assert_eq!(got.nanos(), want, "scan {k}");
        }
    }

    #[test]
    fn the_counter_wraps() {
        let mut t = TimeSync::new(10);
        let base = 1_700_000_000_000_000_000i64;
        let a = t.map(0xFF_FF00, Time::from_nanos(base));
        let b = t.map(0x00_0064, Time::from_nanos(base + 356_000_000));
        assert_eq!(b.nanos() - a.nanos(), 356_000_000);
    }
}
