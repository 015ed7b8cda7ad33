//! What a map is built from, read from a log: its laser scans, the laser's mount, and the
//! odometry at each scan's time, decoding no more of the odometry than that needs.

use std::path::Path;

use anyhow::Result;
use rfidbot_logs::{Entry, Next};
use rfidbot_msgs::{Message, Record, Time, topics};

use crate::input::{ReadArgs, read_entries, read_log_until, say};

/// The records a map needs, in the order the log holds them: every laser scan, the first
/// base_link → laser transform on /tf, and the odometry records that
/// [`scans_with_odometry`](super::map::scans_with_odometry) interpolates between (all of
/// them, or the two around each scan without its own odometry: the same poses come of
/// either). Says on stderr what was skipped, bad or cut short.
///
/// A run's log holds its odometry 13 times as often as its scans, and decoding those JSON
/// messages was half of reading it. They are picked as they stream by ([`Brackets`]), which
/// holds while the log comes in time order; a log that does not, or whose odometry does not
/// all decode as odometry, is read again, every record decoded.
pub fn read_for_mapping(path: &Path, args: &ReadArgs) -> Result<Vec<Record>> {
    let wanted = Some(&[topics::SCAN, topics::ODOM, topics::TF][..]);
    let source = path.display().to_string();
    let mut records = Vec::new();
    let mut brackets = Brackets::default();
    let mut needed = false;
    let mut again = false;
    // A message that does not decode (or not as what its topic says) is for the full reading
    // to report, with --lenient or without.
    let decode = |e: Entry<'_>, odometry: bool| match e.decode(&source) {
        Ok(r) if !odometry || matches!(r.message, Message::Odometry(_)) => Some(r),
        _ => None,
    };
    let (report, _) = read_entries(path, args, wanted, |e| {
        let topic = e.topic();
        if topic == topics::TF {
            let Some(r) = decode(e, false) else {
                again = true;
                return Next::Stop;
            };
            return keep_mount(&mut records, r);
        }
        if topic == topics::ODOM {
            let time = e.time();
            if let Some(e) = brackets.odometry(time, e.into_owned()) {
                let Some(r) = decode(e, true) else {
                    again = true;
                    return Next::Stop;
                };
                records.push(r);
            }
            return Next::More;
        }
        // A scan (the only topic left).
        let time = e.time();
        let Some(r) = decode(e, false) else {
            again = true;
            return Next::Stop;
        };
        if matches!(&r.message, Message::Scan(s) if s.odom.is_none()) {
            needed = true;
            for e in brackets.scan(time) {
                let Some(o) = decode(e, true) else {
                    again = true;
                    return Next::Stop;
                };
                records.push(o);
            }
        }
        records.push(r);
        Next::More
    })?;
    // In time order the picked records are the ones; otherwise they may not be.
    if !again && (!needed || brackets.in_order()) {
        say(path, &report, true);
        return Ok(records);
    }
    drop(records);
    let mut records = Vec::new();
    read_log_until(path, args, true, wanted, |r| {
        if r.topic == topics::TF {
            return keep_mount(&mut records, r);
        }
        records.push(r);
        Next::More
    })?;
    Ok(records)
}

/// Keeps a /tf record that is the base_link → laser transform, the first of them, and is done
/// with the topic; passes over the others (a run's /tf also holds the odometry again, a
/// transform for every /odom record: not decoded once the mount is found).
fn keep_mount(records: &mut Vec<Record>, r: Record) -> Next {
    if rfidbot_logs::laser_mount(std::slice::from_ref(&r)).is_none() {
        return Next::More;
    }
    records.push(r);
    Next::DoneWithTopic
}

/// Picks, as a log streams by, the odometry records that bracket each laser scan in time: the
/// last before the scan's time and the first at or after it, the only two that
/// [`scans_with_odometry`](super::map::scans_with_odometry) interpolates between. It holds
/// at most three records undecided (`T`, a record not yet decoded). Exact while the scans
/// and the odometry come in time order, [`in_order`](Self::in_order) says whether they did.
///
/// Sorted by time (stably, as `scans_with_odometry` sorts), the records before a scan at `t`
/// in a log in time order are those at or before `t`, so the last before `t` is the last of
/// them older than `t`; the first at or after `t` is the first of those at `t`, else the first
/// record after the scan. Hence what is held: the first and the latest record of the latest
/// time (a run of records can share one), and the latest of the time before.
#[derive(Debug)]
pub struct Brackets<T> {
    /// The latest time of an odometry record or a scan.
    latest: Option<Time>,
    in_order: bool,
    /// The time the latest odometry records share, and how many of them there are.
    run: Option<(Time, usize)>,
    /// The first of them, while undecided.
    first: Option<T>,
    /// The latest of them when there are two or more, while undecided.
    last: Option<T>,
    /// The latest record of the time before, while undecided.
    before: Option<T>,
    /// A scan came after the latest odometry record: the next one brackets it.
    next_wanted: bool,
}

impl<T> Default for Brackets<T> {
    fn default() -> Self {
        Brackets {
            latest: None,
            in_order: true,
            run: None,
            first: None,
            last: None,
            before: None,
            next_wanted: false,
        }
    }
}

impl<T> Brackets<T> {
    /// An odometry record at `time`: returned when it brackets a scan already seen (to be
    /// decoded now), otherwise held (and given back by [`scan`](Self::scan) if a later scan
    /// needs it).
    pub fn odometry(&mut self, time: Time, record: T) -> Option<T> {
        self.saw(time);
        let (now, held) =
            if std::mem::take(&mut self.next_wanted) { (Some(record), None) } else { (None, Some(record)) };
        match self.run {
            Some((t, n)) if t == time => {
                self.last = held;
                self.run = Some((t, n + 1));
            }
            Some((_, n)) => {
                self.before = if n >= 2 { self.last.take() } else { self.first.take() };
                self.last = None;
                self.first = held;
                self.run = Some((time, 1));
            }
            None => {
                self.first = held;
                self.run = Some((time, 1));
            }
        }
        now
    }

    /// A scan at `time` that needs the odometry at its time: the held records that bracket it
    /// (to be decoded now; those given back before are not given again).
    pub fn scan(&mut self, time: Time) -> Vec<T> {
        self.saw(time);
        match self.run {
            Some((t, _)) if t == time => {
                [self.before.take(), self.first.take()].into_iter().flatten().collect()
            }
            Some((_, n)) => {
                self.next_wanted = true;
                let latest = if n >= 2 { self.last.take() } else { self.first.take() };
                latest.into_iter().collect()
            }
            None => {
                self.next_wanted = true;
                Vec::new()
            }
        }
    }

    /// Whether every odometry record and scan came no earlier than the ones before it.
    pub fn in_order(&self) -> bool {
        self.in_order
    }

    fn saw(&mut self, time: Time) {
        if self.latest.is_some_and(|l| time < l) {
            self.in_order = false;
        }
        self.latest = self.latest.max(Some(time));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::commands::map::scans_with_odometry;
    use proptest::prelude::*;
    use rfidbot_logs::{Format, WriteOptions};
    use rfidbot_msgs::{LaserScan, Odometry, Pose2};

    /// The odometry records `scans_with_odometry` interpolates between for each scan: of
    /// the records sorted by time (stably), the last older than the scan and the first at or
    /// after it.
    fn bracketing(events: &[(bool, i64)]) -> Vec<usize> {
        let mut odometry: Vec<(i64, usize)> =
            events.iter().enumerate().filter(|(_, e)| !e.0).map(|(i, e)| (e.1, i)).collect();
        odometry.sort_by_key(|o| o.0);
        let mut wanted = Vec::new();
        for &(_, t) in events.iter().filter(|e| e.0) {
            let i = odometry.partition_point(|o| o.0 < t);
            wanted.extend(i.checked_sub(1).map(|j| odometry[j].1));
            wanted.extend(odometry.get(i).map(|o| o.1));
        }
        wanted.sort_unstable();
        wanted.dedup();
        wanted
    }

    /// What [`Brackets`] picks from `events` (a scan, or odometry; and its time), by index.
    fn picked(events: &[(bool, i64)]) -> (Vec<usize>, bool) {
        let mut b = Brackets::default();
        let mut out = Vec::new();
        for (i, &(scan, t)) in events.iter().enumerate() {
            let time = Time::from_nanos(t);
            if scan {
                out.extend(b.scan(time));
            } else {
                out.extend(b.odometry(time, i));
            }
        }
        out.sort_unstable();
        let unique = out.windows(2).all(|w| w[0] != w[1]);
        assert!(unique, "a record given back twice: {out:?}");
        (out, b.in_order())
    }

    #[test]
    fn each_scan_gets_the_records_around_it_and_no_others() {
        // Odometry every 10, scans at 25 and 60 (the latter on a record's time).
        let events = [(false, 0), (false, 10), (false, 20), (true, 25), (false, 30), (false, 40)];
        assert_eq!(picked(&events), (vec![2, 4], true));
        let events = [(false, 50), (false, 60), (false, 60), (true, 60), (false, 60), (false, 70)];
        assert_eq!(picked(&events), (vec![0, 1], true));
        // A scan before any odometry, and one after the last.
        assert_eq!(picked(&[(true, 0), (false, 5), (false, 9), (true, 12)]), (vec![1, 2], true));
    }

    #[test]
    fn a_log_out_of_time_order_is_said_to_be() {
        assert!(!picked(&[(false, 10), (true, 5), (false, 20)]).1);
        assert!(!picked(&[(false, 10), (true, 15), (false, 12)]).1);
        assert!(!picked(&[(false, 10), (false, 9), (true, 15)]).1);
    }

    /// What a map is made of when read from `records` written as MCAP: the scans' times and
    /// odometry poses, by [`read_for_mapping`] and from every record.
    type Poses = Vec<(Time, Pose2)>;

    fn both_ways(records: &[Record]) -> (Poses, Poses) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("log.mcap");
        rfidbot_logs::write_file(&path, records, Format::Mcap, &WriteOptions::default()).unwrap();
        let poses = |records: &[Record]| -> Poses {
            scans_with_odometry(records).iter().map(|(t, o, _)| (*t, *o)).collect()
        };
        let read = read_for_mapping(&path, &ReadArgs { from: None, lenient: false }).unwrap();
        (poses(&read), poses(records))
    }

    fn odometry(x: f64) -> Message {
        Message::Odometry(Odometry { pose: Pose2::new(x, 0.5 * x, 0.1 * x), ..Odometry::default() })
    }

    fn scan(own: Option<f64>) -> Message {
        let odom = own.map(|x| Pose2::new(x, -x, 0.2));
        Message::Scan(LaserScan { ranges: vec![1.0; 5], odom, ..LaserScan::default() })
    }

    #[test]
    fn the_poses_are_those_of_every_record_in_order_or_not() {
        let t = Time::from_nanos;
        let in_order = vec![
            Record::new(t(10), topics::ODOM, odometry(1.0)),
            Record::new(t(20), topics::ODOM, odometry(2.0)),
            Record::new(t(25), topics::SCAN, scan(None)),
            Record::new(t(30), topics::ODOM, odometry(3.0)),
            Record::new(t(30), topics::SCAN, scan(None)),
            Record::new(t(35), topics::SCAN, scan(Some(7.0))),
            Record::new(t(40), topics::ODOM, odometry(4.0)),
        ];
        let (got, every) = both_ways(&in_order);
        assert_eq!(got.len(), 3);
        assert_eq!(got, every);
        // The odometry recorded late: read again whole, the same poses.
        let mut late = in_order.clone();
        late.swap(0, 1);
        let (got, every) = both_ways(&late);
        assert_eq!(got, every);
        // /odom holding a pose without velocities is no odometry: passed over as before.
        let mut poses = in_order;
        poses[1].message = Message::Pose(rfidbot_msgs::PoseStamped {
            frame_id: "odom".into(),
            pose: Pose2::new(9.0, 9.0, 0.0),
        });
        let (got, every) = both_ways(&poses);
        assert_eq!(got, every);
        // (The scan at 25 lies between the odometry at 10 and at 30.)
        assert_eq!((got[0].1.x, got[0].1.y), (2.5, 1.25));
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]
        /// Any log of scans (some with odometry of their own) and odometry, in time order or
        /// shuffled: the scans' poses are those every record gives.
        #[test]
        fn any_log_maps_from_the_same_poses(
            events in proptest::collection::vec((0u8..4, 0i64..4), 0..50),
            shuffle in proptest::collection::vec(any::<proptest::sample::Index>(), 0..4),
        ) {
            let mut time = 1_000;
            let mut records: Vec<Record> = events.iter().enumerate().map(|(i, &(kind, step))| {
                time += step;
                let message = match kind {
                    0 => scan(None),
                    1 => scan(Some(i as f64)),
                    _ => odometry(i as f64),
                };
                let topic = if kind < 2 { topics::SCAN } else { topics::ODOM };
                Record::new(Time::from_nanos(time), topic, message)
            }).collect();
            for (k, at) in shuffle.iter().enumerate() {
                let n = records.len();
                if n > 1 {
                    records.swap(at.index(n), k % n);
                }
            }
            let (got, every) = both_ways(&records);
            prop_assert_eq!(got, every);
        }

        /// In time order, exactly the records `scans_with_odometry` would interpolate
        /// between, each once (ties of time are common: small steps of few values).
        #[test]
        fn in_time_order_the_picked_records_are_the_bracketing_ones(
            kinds in proptest::collection::vec(any::<bool>(), 0..60),
            steps in proptest::collection::vec(0i64..3, 60),
        ) {
            let mut t = 0;
            let events: Vec<(bool, i64)> = kinds.iter().zip(&steps).map(|(&k, &s)| { t += s; (k, t) }).collect();
            let (got, in_order) = picked(&events);
            prop_assert!(in_order);
            prop_assert_eq!(got, bracketing(&events));
        }

        /// Out of order it is said to be, whatever it picked.
        #[test]
        fn out_of_order_is_noticed(events in proptest::collection::vec((any::<bool>(), 0i64..20), 0..40)) {
            let sorted = events.windows(2).all(|w| w[0].1 <= w[1].1);
            prop_assert_eq!(picked(&events).1, sorted);
        }
    }
}
