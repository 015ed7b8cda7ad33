//! Property tests: every command and response survives encode → decode; garbage never panics.

use m5e::message::{Command, Metadata, Protocol, Region, Response, TagBuffer, TagRecord, parse_response};
use m5e::{Decoder, Direction, ResponseFrame, Status};
use proptest::prelude::*;

fn command() -> impl Strategy<Value = Command> {
    prop_oneof![
        Just(Command::GetVersion),
        Just(Command::BootFirmware),
        any::<u32>().prop_map(Command::SetBaudRate),
        (any::<u8>(), any::<u8>()).prop_map(|(tx, rx)| Command::SetAntennaPort { tx, rx }),
        any::<u16>().prop_map(Command::SetReadTxPower),
        any::<u16>().prop_map(|c| Command::SetTagProtocol(Protocol::from_code(c))),
        any::<u8>().prop_map(|c| Command::SetRegion(Region::from_code(c))),
        (any::<u16>(), any::<u16>())
            .prop_map(|(flags, timeout_ms)| Command::ReadTagMultiple { flags, timeout_ms }),
        Just(Command::GetTagBufferCount),
        (any::<u16>(), 0u8..2)
            .prop_map(|(m, read_option)| Command::GetTagBuffer { metadata: Metadata(m), read_option }),
        Just(Command::ClearTagBuffer),
    ]
}

fn record(metadata: Metadata) -> impl Strategy<Value = TagRecord> {
    (
        any::<[u8; 4]>(),
        any::<u32>(),
        any::<u32>(),
        any::<u16>(),
        any::<u8>(),
        any::<u16>(),
        prop::collection::vec(any::<u8>(), 0..16),
        any::<u16>(),
    )
        .prop_map(move |(b, freq, ts, phase, proto, pc, epc, tag_crc)| TagRecord {
            read_count: metadata.has(Metadata::READ_COUNT).then_some(b[0]),
            rssi_dbm: metadata.has(Metadata::RSSI).then_some(b[1] as i8),
            antenna: metadata.has(Metadata::ANTENNA).then_some(b[2]),
            frequency_khz: metadata.has(Metadata::FREQUENCY).then_some(freq & 0xFF_FFFF),
            timestamp_ms: metadata.has(Metadata::TIMESTAMP).then_some(ts),
            phase: metadata.has(Metadata::PHASE).then_some(phase),
            protocol: metadata.has(Metadata::PROTOCOL).then_some(proto),
            pc,
            epc,
            tag_crc,
        })
}

fn page() -> impl Strategy<Value = TagBuffer> {
    (0u16..0x80).prop_flat_map(|m| {
        let metadata = Metadata(m);
        prop::collection::vec(record(metadata), 0..6).prop_map(move |tags| TagBuffer {
            metadata,
            read_option: 0,
            tags,
        })
    })
}

proptest! {
    #[test]
    fn commands_round_trip(cmd in command()) {
        let bytes = cmd.encode();
        let mut d = Decoder::new(Direction::ToReader);
        d.push(&bytes);
        let f = d.next_frame().unwrap();
        prop_assert_eq!(Command::decode(f.opcode, &f.data), cmd);
        prop_assert!(d.next_frame().is_none());
    }

    #[test]
    fn tag_buffer_pages_round_trip(p in page()) {
        prop_assume!(p.encode().len() <= m5e::frame::MAX_DATA);
        let frame = ResponseFrame { opcode: 0x29, status: Status::OK, data: p.encode() };
        let mut d = Decoder::new(Direction::FromReader);
        d.push(&frame.encode());
        let raw = d.next_frame().unwrap();
        let back = ResponseFrame { opcode: raw.opcode, status: raw.status.unwrap(), data: raw.data };
        let cmd = Command::GetTagBuffer { metadata: p.metadata, read_option: 0 };
        prop_assert_eq!(parse_response(&cmd, &back), Ok(Response::Buffer(p)));
    }

    #[test]
    fn frames_survive_being_split_anywhere(cmds in prop::collection::vec(command(), 1..8), cut in any::<prop::sample::Index>()) {
        let bytes: Vec<u8> = cmds.iter().flat_map(|c| c.encode()).collect();
        let at = cut.index(bytes.len() + 1);
        let mut d = Decoder::new(Direction::ToReader);
        let mut got = Vec::new();
        for part in [&bytes[..at], &bytes[at..]] {
            d.push(part);
            while let Some(f) = d.next_frame() {
                got.push(Command::decode(f.opcode, &f.data));
            }
        }
        prop_assert_eq!(got, cmds);
    }

    #[test]
    fn random_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..600), cmd in command()) {
        for dir in [Direction::ToReader, Direction::FromReader] {
            let mut d = Decoder::new(dir);
            d.push(&bytes);
            while let Some(f) = d.next_frame() {
                let _ = Command::decode(f.opcode, &f.data);
                let frame = ResponseFrame { opcode: f.opcode, status: f.status.unwrap_or(Status::OK), data: f.data };
                let _ = parse_response(&cmd, &frame);
            }
        }
        // Data of any shape under the right opcode: parse, never panic.
        let data: Vec<u8> = bytes.iter().copied().take(248).collect();
        let frame = ResponseFrame { opcode: cmd.opcode(), status: Status::OK, data };
        let _ = parse_response(&cmd, &frame);
    }
}
