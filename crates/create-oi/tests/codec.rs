//! Property tests for the packet decoders, the stream framer and the command parser.

use create_oi::command::{Command, CommandParser};
use create_oi::packet::{Sensors, members, packet_size};
use create_oi::stream::{Framer, encode_frame};

use proptest::prelude::*;

fn sensors() -> impl Strategy<Value = Sensors> {
    (any::<[u8; 16]>(), any::<[u16; 12]>(), any::<[i16; 8]>()).prop_map(|(b, u, i)| Sensors {
        bumps_wheel_drops: b[0] & 0x1F,
        wall: b[1] & 1 == 1,
        cliffs: [b[2] & 1 == 1, b[2] & 2 == 2, b[2] & 4 == 4, b[2] & 8 == 8],
        virtual_wall: b[3] & 1 == 1,
        overcurrents: b[4],
        unused: [b[5], b[6]],
        ir_byte: b[7],
        buttons: b[8],
        distance_mm: i[0],
        angle_deg: i[1],
        charging_state: b[9],
        voltage_mv: u[0],
        current_ma: i[2],
        temperature_c: b[10] as i8,
        charge_mah: u[1],
        capacity_mah: u[2],
        wall_signal: u[3],
        cliff_signals: [u[4], u[5], u[6], u[7]],
        cargo_digital: b[11],
        cargo_analog: u[8],
        charging_sources: b[12],
        oi_mode: b[13],
        song_number: b[14],
        song_playing: b[15] & 1 == 1,
        stream_packets: b[15],
        requested_velocity: i[3],
        requested_radius: i[4],
        requested_right: i[5],
        requested_left: i[6],
    })
}

fn ids() -> impl Strategy<Value = Vec<u8>> {
    prop::collection::vec(prop_oneof![0u8..=6, 7u8..=42], 0..12)
}

proptest! {
    #[test]
    fn every_packet_and_group_round_trips(s in sensors(), id in 0u8..=42) {
        let bytes = s.encode(id).unwrap();
        prop_assert_eq!(bytes.len(), packet_size(id).unwrap());
        let mut back = Sensors::default();
        back.decode(id, &bytes).unwrap();
        // Exactly the members of the packet came back.
        let mut expected = Sensors::default();
        for m in members(id).unwrap() {
            expected.decode(m, &s.encode(m).unwrap()).unwrap();
        }
        prop_assert_eq!(back, expected);
    }

    #[test]
    fn stream_frames_round_trip_across_any_split(s in sensors(), ids in ids(), cut in any::<prop::sample::Index>()) {
        let frame = encode_frame(&s, &ids);
        let twice = [frame.clone(), frame].concat();
        let at = cut.index(twice.len() + 1);
        let mut f = Framer::new();
        let mut frames = vec![];
        for part in [&twice[..at], &twice[at..]] {
            f.push(part);
            while let Some(p) = f.next_frame() {
                frames.push(p);
            }
        }
        prop_assert_eq!(frames.len(), 2);
        // A frame holds at most 255 bytes of packets: the ids that fit.
        prop_assert_eq!(frames[0].iter().map(|(id, _)| *id).collect::<Vec<_>>(), create_oi::stream::fitting(&ids));
        prop_assert_eq!(f.stats().bad_checksums, 0);
    }

    #[test]
    fn garbage_never_panics(bytes in prop::collection::vec(any::<u8>(), 0..500), id in any::<u8>()) {
        let mut f = Framer::new();
        f.push(&bytes);
        while f.next_frame().is_some() {}
        let mut p = CommandParser::new();
        p.push(&bytes);
        while p.next_command().is_some() {}
        let mut s = Sensors::default();
        let _ = s.decode(id, &bytes);
        let _ = s.encode(id);
    }

    #[test]
    fn commands_round_trip(v in any::<i16>(), r in any::<i16>(), notes in prop::collection::vec((31u8..128, any::<u8>()), 1..16), ids in prop::collection::vec(7u8..=42, 0..10)) {
        let cmds = vec![
            Command::Start,
            Command::Drive { velocity: v, radius: r },
            Command::DriveDirect { right: v, left: r },
            Command::Song { number: 3, notes },
            Command::Stream(ids.clone()),
            Command::QueryList(ids),
            Command::PauseResume(true),
            Command::Full,
        ];
        let mut p = CommandParser::new();
        p.push(&cmds.iter().flat_map(Command::encode).collect::<Vec<u8>>());
        let mut got = vec![];
        while let Some(c) = p.next_command() {
            got.push(c);
        }
        prop_assert_eq!(got, cmds);
    }
}
