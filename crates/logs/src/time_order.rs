//! Records put back in time order as they stream in, within a window of time.
//!
//! A recording's channels reach the recorder a little out of step (a camera frame is stamped
//! when it was taken, written when it was encoded), and some logs' clocks step back (the Intel
//! logs' laser clock, by up to 0.9 s). Sorting a whole log needs all of it in memory; an hour's
//! camera frames are gigabytes. [`TimeOrder`] holds only the records of the last `window`.

use std::cmp::{Ordering, Reverse};
use std::collections::BinaryHeap;
use std::time::Duration;

use rfidbot_msgs::{Record, Time};

/// Puts a stream of records back in time order, holding each record until one `window` newer
/// has come (or `max_held` records are held).
///
/// A stream whose times step back by less than the window comes out sorted, records of equal
/// time in the order they came: what a stable sort of the whole stream gives. A record older
/// than one already released comes out at once, in its place in the stream, and is counted
/// [`late`](TimeOrder::late).
#[derive(Debug)]
pub struct TimeOrder {
    window: i64,
    max_held: usize,
    held: BinaryHeap<Reverse<Held>>,
    arrivals: u64,
    newest: Option<Time>,
    released: Option<Time>,
    late: u64,
}

impl TimeOrder {
    /// Records held for `window` of log time, at most `max_held` of them (at least one).
    pub fn new(window: Duration, max_held: usize) -> Self {
        TimeOrder {
            window: i64::try_from(window.as_nanos()).unwrap_or(i64::MAX),
            max_held: max_held.max(1),
            held: BinaryHeap::new(),
            arrivals: 0,
            newest: None,
            released: None,
            late: 0,
        }
    }

    /// Takes `record`; hands every record now due, oldest first, to `out`.
    pub fn push(&mut self, record: Record, out: &mut impl FnMut(Record)) {
        if self.released.is_some_and(|t| record.time < t) {
            self.late += 1;
            out(record);
            return;
        }
        self.newest = Some(self.newest.map_or(record.time, |t| t.max(record.time)));
        self.held.push(Reverse(Held { arrival: self.arrivals, record }));
        self.arrivals += 1;
        let newest = self.newest.expect("set above").nanos();
        while let Some(Reverse(oldest)) = self.held.peek() {
            let due = newest.saturating_sub(oldest.record.time.nanos()) > self.window;
            if !due && self.held.len() <= self.max_held {
                break;
            }
            self.release(out);
        }
    }

    /// Hands every record still held to `out`, oldest first.
    pub fn finish(&mut self, out: &mut impl FnMut(Record)) {
        while !self.held.is_empty() {
            self.release(out);
        }
    }

    /// Records that came after a newer one had been released (handed on out of order).
    pub fn late(&self) -> u64 {
        self.late
    }

    /// Records held now.
    pub fn held(&self) -> usize {
        self.held.len()
    }

    fn release(&mut self, out: &mut impl FnMut(Record)) {
        if let Some(Reverse(h)) = self.held.pop() {
            self.released = Some(h.record.time);
            out(h.record);
        }
    }
}

/// A held record, ordered by its time, then by when it came.
#[derive(Debug)]
struct Held {
    arrival: u64,
    record: Record,
}

impl Held {
    fn key(&self) -> (Time, u64) {
        (self.record.time, self.arrival)
    }
}

impl PartialEq for Held {
    fn eq(&self, other: &Self) -> bool {
        self.key() == other.key()
    }
}

impl Eq for Held {}

impl PartialOrd for Held {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Held {
    fn cmp(&self, other: &Self) -> Ordering {
        self.key().cmp(&other.key())
    }
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;
    use rfidbot_msgs::{Message, Pose2, PoseStamped};

    use super::*;

    fn record(ms: i64, n: usize) -> Record {
        let pose = PoseStamped { frame_id: "map".into(), pose: Pose2 { x: n as f64, y: 0.0, theta: 0.0 } };
        Record::new(Time::from_nanos(ms * 1_000_000), format!("/t{n:03}"), Message::Pose(pose))
    }

    fn run(order: &mut TimeOrder, records: Vec<Record>) -> Vec<Record> {
        let mut out = Vec::new();
        for r in records {
            order.push(r, &mut |r| out.push(r));
        }
        order.finish(&mut |r| out.push(r));
        out
    }

    #[test]
    fn a_clock_stepping_back_within_the_window_comes_out_sorted() {
        let times = [0, 100, 200, 150, 300, 250, 250, 1000, 1400, 900];
        let records = times.iter().enumerate().map(|(n, &t)| record(t, n)).collect();
        let mut order = TimeOrder::new(Duration::from_millis(600), 1000);
        let out = run(&mut order, records);
        let got: Vec<(i64, String)> =
            out.iter().map(|r| (r.time.nanos() / 1_000_000, r.topic.clone())).collect();
        let want: Vec<(i64, String)> = [0, 100, 150, 200, 250, 250, 300, 900, 1000, 1400]
            .iter()
            .zip(["/t000", "/t001", "/t003", "/t002", "/t005", "/t006", "/t004", "/t009", "/t007", "/t008"])
            .map(|(&t, n)| (t, n.to_string()))
            .collect();
        assert_eq!(got, want);
        assert_eq!(order.late(), 0);
    }

    #[test]
    fn a_record_older_than_the_window_comes_out_at_once_and_late() {
        let records = [0, 100, 2000, 50, 2100].iter().enumerate().map(|(n, &t)| record(t, n)).collect();
        let mut order = TimeOrder::new(Duration::from_millis(500), 1000);
        let out = run(&mut order, records);
        let topics: Vec<&str> = out.iter().map(|r| r.topic.as_str()).collect();
        assert_eq!(topics, ["/t000", "/t001", "/t003", "/t002", "/t004"]);
        assert_eq!(order.late(), 1);
    }

    #[test]
    fn no_more_than_max_held_are_held() {
        let mut order = TimeOrder::new(Duration::from_secs(3600), 3);
        let mut out = Vec::new();
        for n in 0..10 {
            order.push(record(n, n as usize), &mut |r| out.push(r));
            assert!(order.held() <= 3);
        }
        assert_eq!(out.len(), 7);
    }

    proptest! {
        /// Every record comes out once; within the window the stream is what a stable sort
        /// gives, and only records that came after a newer one was released are out of order.
        #[test]
        fn what_comes_out_is_the_stream_sorted_up_to_the_late_ones(
            steps in proptest::collection::vec(-800i64..1000, 0..200),
            window_ms in 0u64..1500,
            max_held in 1usize..50,
        ) {
            let mut t = 0i64;
            let records: Vec<Record> = steps
                .iter()
                .enumerate()
                .map(|(n, s)| {
                    t += s;
                    record(t, n)
                })
                .collect();
            let mut sorted = records.clone();
            sorted.sort_by_key(|r| r.time);
            let mut order = TimeOrder::new(Duration::from_millis(window_ms), max_held);
            let out = run(&mut order, records.clone());
            let mut ids: Vec<&str> = out.iter().map(|r| r.topic.as_str()).collect();
            ids.sort_unstable();
            let mut all: Vec<&str> = records.iter().map(|r| r.topic.as_str()).collect();
            all.sort_unstable();
            prop_assert_eq!(ids, all);
            let descents = out.windows(2).filter(|w| w[1].time < w[0].time).count() as u64;
            prop_assert!(descents <= order.late());
            let back = steps.iter().scan(0i64, |t, s| { *t += s; Some(*t) }).collect::<Vec<_>>();
            let mut max_back = 0i64;
            let mut newest = i64::MIN;
            for &x in &back {
                newest = newest.max(x);
                max_back = max_back.max(newest - x);
            }
            if max_back <= window_ms as i64 && records.len() <= max_held {
                let got: Vec<&str> = out.iter().map(|r| r.topic.as_str()).collect();
                let want: Vec<&str> = sorted.iter().map(|r| r.topic.as_str()).collect();
                prop_assert_eq!(got, want);
                prop_assert_eq!(order.late(), 0);
            }
        }
    }
}
