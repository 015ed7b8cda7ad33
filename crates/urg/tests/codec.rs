//! Property tests: commands round-trip through their text, replies through the framer; any
//! bytes into the parsers are errors, never panics.

use proptest::prelude::*;
use urg::command::{Command, LineSplitter, parse};
use urg::device::{Faults, SimulatedScanner};
use urg::{Params, ReplyFramer};

fn command() -> impl Strategy<Value = Command> {
    prop_oneof![
        Just(Command::Vv),
        Just(Command::Pp),
        Just(Command::Ii),
        Just(Command::Bm),
        Just(Command::Qt),
        Just(Command::Rs),
        (0u32..1_000_000).prop_map(Command::Ss),
        any::<bool>().prop_map(Command::Hs),
        (0u8..3).prop_map(Command::Tm),
        (any::<bool>(), 0u16..10000, 0u16..10000, 0u8..100)
            .prop_map(|(three, start, end, cluster)| Command::Get { three, start, end, cluster }),
        (any::<bool>(), 0u16..10000, 0u16..10000, 0u8..100, 0u8..10, 0u8..100).prop_map(
            |(three, start, end, cluster, interval, count)| Command::Measure {
                three,
                start,
                end,
                cluster,
                interval,
                count
            }
        ),
    ]
}

proptest! {
    #[test]
    fn commands_round_trip(cmd in command(), term in prop_oneof![Just("\n"), Just("\r"), Just("\r\n")]) {
        let text = format!("{}{term}", cmd.text());
        let lines = LineSplitter::new().push(text.as_bytes());
        prop_assert_eq!(lines.len(), 1);
        prop_assert_eq!(parse(&lines[0]), Ok((cmd, None)));
    }

    #[test]
    fn scans_round_trip_through_the_framer(values in prop::collection::vec(0u32..262_144, 1..700), ts in 0u32..(1 << 24), cut in any::<prop::sample::Index>()) {
        let n = values.len() as u32;
        let p = Params { amin: 0, amax: n - 1, ..Params::urg_04lx() };
        let mut dev = SimulatedScanner::new(p, Faults::default(), 1);
        let v = values.clone();
        let mut read = move || v.clone();
        dev.receive(format!("MD0000{:04}00000\n", n - 1).as_bytes(), ts, &mut read);
        let bytes = dev.scan(ts, &mut read).unwrap();
        let at = cut.index(bytes.len() + 1);
        let mut f = ReplyFramer::new();
        f.push(&bytes[..at]);
        let mut got = f.next_reply();
        f.push(&bytes[at..]);
        if got.is_none() {
            got = f.next_reply();
        }
        let reply = got.unwrap();
        prop_assert_eq!(reply.status.as_str(), "99");
        prop_assert_eq!(reply.scan(3).unwrap(), (ts, values));
    }

    #[test]
    fn garbage_never_panics(bytes in prop::collection::vec(any::<u8>(), 0..800), chars in 2usize..=4) {
        let mut f = ReplyFramer::new();
        f.push(&bytes);
        while let Some(r) = f.next_reply() {
            let _ = r.scan(chars);
            let _ = r.info();
        }
        for line in LineSplitter::new().push(&bytes) {
            let _ = parse(&line);
        }
        let mut dev = SimulatedScanner::new(Params::urg_04lx(), Faults::default(), 1);
        let _ = dev.receive(&bytes, 0, &mut || vec![1000; 682]);
        let _ = dev.scan(0, &mut || vec![1000; 682]);
        let _ = urg::encoding::decode(&bytes);
    }
}
