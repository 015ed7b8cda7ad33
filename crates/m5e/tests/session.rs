//! The host session against the simulated reader, in memory with a hand-moved clock.

use std::time::{Duration, Instant};

use m5e::device::{Faults, SimulatedReader};
use m5e::message::TagRecord;
use m5e::{Action, Event, Session, SessionConfig};
use proptest::prelude::*;

fn tag(n: u8, rssi: i8) -> TagRecord {
    TagRecord {
        read_count: Some(2),
        rssi_dbm: Some(rssi),
        antenna: Some(0x11),
        frequency_khz: Some(915_250),
        timestamp_ms: None,
        phase: None,
        protocol: None,
        pc: 0x3000,
        epc: vec![0x30, 0x08, 0x33, 0xB2, 0xDD, 0xD9, 0x01, 0x40, 0, 0, 0, n],
        tag_crc: 0x1234,
    }
}

struct Bench {
    session: Session,
    reader: SimulatedReader,
    now: Instant,
    host_baud: u32,
    events: Vec<Event>,
    tags: Vec<TagRecord>,
    /// Bytes from the reader are lost while this is true (a disconnected cable).
    unplugged: bool,
}

impl Bench {
    fn new(reader: SimulatedReader, tags: Vec<TagRecord>) -> Bench {
        let now = Instant::now();
        Bench {
            session: Session::new(SessionConfig::default(), now),
            reader,
            now,
            host_baud: 0,
            events: vec![],
            tags,
            unplugged: false,
        }
    }

    /// Runs until `cycles` read cycles completed, or `limit` of simulated time passed.
    fn run(&mut self, cycles: usize, limit: Duration) {
        let end = self.now + limit;
        let target = self.reads() + cycles;
        while self.reads() < target && self.now < end {
            match self.session.poll_action() {
                Some(Action::SetBaud(b)) => self.host_baud = b,
                Some(Action::Transmit(bytes)) => {
                    let tags = self.tags.clone();
                    let mut search = |_: u16| tags.clone();
                    let replies = if self.unplugged {
                        vec![]
                    } else {
                        self.reader.receive(&bytes, self.host_baud, &mut search)
                    };
                    for r in replies {
                        self.now += r.delay + Duration::from_micros(300);
                        self.session.handle_bytes(&r.bytes, self.now);
                    }
                }
                Some(Action::Event(e)) => self.events.push(e),
                None => {
                    let t = self.session.poll_timeout().expect("the session always waits for something");
                    self.now = self.now.max(t);
                    self.session.handle_timeout(self.now);
                }
            }
        }
    }

    fn reads(&self) -> usize {
        self.events.iter().filter(|e| matches!(e, Event::Reads(_))).count()
    }

    fn connected(&self) -> Vec<bool> {
        self.events
            .iter()
            .filter_map(|e| if let Event::Connected { booted, .. } = e { Some(*booted) } else { None })
            .collect()
    }
}

#[test]
fn boots_a_cold_reader_and_reads() {
    let mut b = Bench::new(SimulatedReader::new(Faults::default(), 1), vec![tag(1, -50), tag(2, -61)]);
    b.run(5, Duration::from_secs(10));
    assert_eq!(b.connected(), vec![true]);
    assert!(b.events.contains(&Event::NoAnswer { baud: 230_400 }), "first tried the fast rate");
    assert_eq!(b.reader.baud(), 230_400);
    assert!(b.reader.is_booted());
    let Some(Event::Reads(last)) = b.events.iter().rev().find(|e| matches!(e, Event::Reads(_))) else {
        panic!()
    };
    assert_eq!(last.len(), 2);
    assert_eq!(last[0].rssi_dbm, Some(-50));
    assert_eq!(b.session.stats().cycles, 5);
}

#[test]
fn a_running_reader_at_230400_is_used_as_it_is() {
    let mut b = Bench::new(SimulatedReader::booted(Faults::default(), 1, 230_400), vec![tag(1, -40)]);
    b.run(3, Duration::from_secs(5));
    assert_eq!(b.connected(), vec![false]);
    assert!(!b.events.iter().any(|e| matches!(e, Event::NoAnswer { .. })));
}

#[test]
fn empty_cycles_are_reported() {
    let mut b = Bench::new(SimulatedReader::booted(Faults::default(), 1, 230_400), vec![]);
    b.run(4, Duration::from_secs(5));
    assert!(
        b.events
            .iter()
            .filter_map(|e| if let Event::Reads(r) = e { Some(r.len()) } else { None })
            .all(|n| n == 0)
    );
}

#[test]
fn many_tags_come_in_several_pages() {
    let tags: Vec<_> = (0..30).map(|i| tag(i, -45)).collect();
    let mut b = Bench::new(SimulatedReader::booted(Faults::default(), 1, 230_400), tags);
    b.run(2, Duration::from_secs(5));
    let Some(Event::Reads(last)) = b.events.iter().rev().find(|e| matches!(e, Event::Reads(_))) else {
        panic!()
    };
    assert_eq!(last.len(), 30);
}

#[test]
fn a_reader_that_reboots_mid_run_is_booted_again() {
    let faults = Faults { reboot_after: Some(40), ..Faults::default() };
    let mut b = Bench::new(SimulatedReader::new(faults, 1), vec![tag(1, -50)]);
    b.run(30, Duration::from_secs(60));
    assert_eq!(
        b.connected().len(),
        2,
        "{:?}",
        b.events.iter().filter(|e| !matches!(e, Event::Reads(_))).collect::<Vec<_>>()
    );
    assert!(b.events.iter().any(|e| matches!(e, Event::Restarting { .. })));
    assert_eq!(b.reads(), 30);
}

#[test]
fn corrupted_bytes_cost_some_cycles_not_the_session() {
    let faults = Faults { corrupt_rate: 0.01, ..Faults::default() };
    let mut b = Bench::new(SimulatedReader::booted(faults, 7, 230_400), vec![tag(1, -50), tag(2, -55)]);
    b.run(200, Duration::from_secs(120));
    assert_eq!(b.reads(), 200);
    let stats = b.session.stats();
    assert!(stats.decoder.crc_errors > 0, "{stats:?}");
    assert!(stats.timeouts > 0, "{stats:?}");
}

#[test]
fn a_silent_reader_is_retried_with_backoff() {
    let mut b = Bench::new(SimulatedReader::new(Faults::default(), 1), vec![]);
    b.unplugged = true;
    b.run(1, Duration::from_secs(30));
    let no_answer = b.events.iter().filter(|e| matches!(e, Event::NoAnswer { .. })).count();
    // Each attempt tries both rates; waits double from 0.5 s up to 8 s.
    assert!((6..=20).contains(&no_answer), "{no_answer}");
    b.unplugged = false;
    b.run(1, Duration::from_secs(30));
    assert_eq!(b.connected().len(), 1);
}

proptest! {
    #[test]
    fn garbage_from_the_reader_never_panics_the_session(chunks in prop::collection::vec(prop::collection::vec(any::<u8>(), 0..64), 0..40)) {
        let mut now = Instant::now();
        let mut s = Session::new(SessionConfig::default(), now);
        for c in chunks {
            s.handle_bytes(&c, now);
            now += Duration::from_millis(100);
            s.handle_timeout(now);
            while s.poll_action().is_some() {}
        }
    }
}
