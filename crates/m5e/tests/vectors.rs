//! Every frame of the protocol notes (§1.2), byte for byte, both directions.

use m5e::message::{Command, Metadata, Protocol, Region, Response, TagBuffer, TagRecord, parse_response};
use m5e::{Decoder, Direction, ResponseFrame, Status};

fn hex(s: &str) -> Vec<u8> {
    s.split_whitespace().map(|b| u8::from_str_radix(b, 16).unwrap()).collect()
}

/// Encodes the command, checks the bytes, and decodes them back into the same command.
fn command(cmd: Command, bytes: &str) {
    let want = hex(bytes);
    assert_eq!(cmd.encode(), want, "{cmd:?}");
    let mut d = Decoder::new(Direction::ToReader);
    d.push(&want);
    let f = d.next_frame().unwrap();
    assert_eq!(Command::decode(f.opcode, &f.data), cmd);
}

/// Decodes a response, checks its parts, and re-encodes it to the same bytes.
fn response(bytes: &str) -> ResponseFrame {
    let want = hex(bytes);
    let mut d = Decoder::new(Direction::FromReader);
    d.push(&want);
    let f = d.next_frame().unwrap_or_else(|| panic!("{bytes} did not decode"));
    let frame = ResponseFrame { opcode: f.opcode, status: f.status.unwrap(), data: f.data };
    assert_eq!(frame.encode(), want);
    frame
}

#[test]
fn host_to_reader_frames() {
    command(Command::GetVersion, "FF 00 03 1D 0C");
    command(Command::BootFirmware, "FF 00 04 1D 0B");
    command(Command::ReadTagMultiple { flags: 0x0001, timeout_ms: 1000 }, "FF 04 22 00 01 03 E8 3F 8E");
    command(Command::GetTagBufferCount, "FF 00 29 1D 26");
    command(Command::SetRegion(Region::Eu), "FF 01 97 02 4B BF");
    command(Command::SetRegion(Region::Eu3), "FF 01 97 08 4B B5");
    command(Command::SetTagProtocol(Protocol::Gen2), "FF 02 93 00 05 51 7D");
    command(Command::Raw { opcode: 0x98, data: vec![3] }, "FF 01 98 03 44 BE");
    command(Command::SetReadTxPower(1000), "FF 02 92 03 E8 42 B1");
    command(Command::Raw { opcode: 0x9A, data: vec![1, 2, 1] }, "FF 03 9A 01 02 01 AD 5C");
    command(Command::Raw { opcode: 0x21, data: vec![0x03, 0xE8] }, "FF 02 21 03 E8 D5 09");
    command(Command::SetBaudRate(230_400), "FF 04 06 00 03 84 00 C2 22");
    command(Command::SetBaudRate(9600), "FF 04 06 00 00 25 80 53 C1");
    command(Command::SetAntennaPort { tx: 1, rx: 1 }, "FF 02 91 01 01 70 3B");
    command(Command::SetReadTxPower(2300), "FF 02 92 08 FC 49 A5");
    command(Command::SetReadTxPower(3000), "FF 02 92 0B B8 4A E1");
    command(Command::SetRegion(Region::Na), "FF 01 97 01 4B BC");
    command(Command::ReadTagMultiple { flags: 0, timeout_ms: 50 }, "FF 04 22 00 00 00 32 2C 75");
    command(Command::GetTagBuffer { metadata: Metadata::RSSI, read_option: 0 }, "FF 03 29 00 02 00 F6 22");
    command(Command::ClearTagBuffer, "FF 00 2A 1D 25");
}

#[test]
fn the_manuals_typo_is_rejected() {
    // [M5e-UG p.117] prints `FF 03 29 00 15 00 97 55`; its CRC is wrong (ours: E1 22).
    let mut d = Decoder::new(Direction::ToReader);
    d.push(&hex("FF 03 29 00 15 00 97 55"));
    assert!(d.next_frame().is_none());
    assert_eq!(d.stats().crc_errors, 1);
    assert_eq!(
        Command::GetTagBuffer { metadata: Metadata(0x0015), read_option: 0 }.encode(),
        hex("FF 03 29 00 15 00 E1 22")
    );
}

#[test]
fn reader_to_host_frames() {
    let rtm = Command::ReadTagMultiple { flags: 0, timeout_ms: 50 };
    let f = response("FF 01 22 00 00 02 46 BA");
    assert_eq!(parse_response(&rtm, &f), Ok(Response::TagsFound(2)));
    let f = response("FF 01 22 00 00 01 46 B9");
    assert_eq!(parse_response(&rtm, &f), Ok(Response::TagsFound(1)));
    let f = response("FF 00 22 04 00 84 E0");
    assert_eq!(f.status, Status::NO_TAGS_FOUND);
    assert_eq!(parse_response(&rtm, &f), Ok(Response::TagsFound(0)));

    let f = response("FF 04 29 00 00 00 01 00 04 87 72");
    let Ok(Response::Indices(i)) = parse_response(&Command::GetTagBufferCount, &f) else { panic!() };
    assert_eq!((i.read, i.write, i.remaining()), (1, 4, 3));
    // The notes' computed "ReadIndex 0, WriteIndex 1" frame, `FF 04 29 00 00 00 00 00 00 00 01
    // AB 6F`, carries six data bytes under LEN 4 (its CRC covers all six), so no reader sends
    // it; the frame with LEN 4 is this one:
    let f = response("FF 04 29 00 00 00 00 00 01 97 56");
    let Ok(Response::Indices(i)) = parse_response(&Command::GetTagBufferCount, &f) else { panic!() };
    assert_eq!((i.read, i.write), (0, 1));
    let mut d = Decoder::new(Direction::FromReader);
    d.push(&hex("FF 04 29 00 00 00 00 00 00 00 01 AB 6F"));
    assert!(d.next_frame().is_none());
    assert_eq!(d.stats().crc_errors, 1);

    for (op, bytes) in [
        (0x98, "FF 00 98 00 00 86 71"),
        (0x92, "FF 00 92 00 00 27 3B"),
        (0x9A, "FF 00 9A 00 00 A6 33"),
        (0x91, "FF 00 91 00 00 17 58"),
        (0x2A, "FF 00 2A 00 00 01 E8"),
    ] {
        let f = response(bytes);
        assert_eq!((f.opcode, f.status, f.data.len()), (op, Status::OK, 0));
    }
    let f = response("FF 00 04 01 01 C5 45");
    assert_eq!(f.status, Status::INVALID_OPCODE);
    assert_eq!(parse_response(&Command::BootFirmware, &f), Ok(Response::Done), "already running is fine");
}

#[test]
fn a_tag_buffer_page_with_rssi() {
    let bytes = "FF 17 29 00 00 00 02 00 01 C5 00 80 30 00 30 08 33 B2 DD D9 01 40 00 00 00 01 12 34 CD 3E";
    let f = response(bytes);
    let cmd = Command::GetTagBuffer { metadata: Metadata::RSSI, read_option: 0 };
    let Ok(Response::Buffer(page)) = parse_response(&cmd, &f) else { panic!() };
    assert_eq!(page.tags.len(), 1);
    let t = &page.tags[0];
    assert_eq!(t.rssi_dbm, Some(0xC5u8 as i8));
    assert_eq!(t.pc, 0x3000);
    assert_eq!(t.epc().as_str(), "300833b2ddd9014000000001");
    assert_eq!(t.tag_crc, 0x1234);
    // And back: the page encodes to the same data.
    let rebuilt = TagBuffer { metadata: Metadata::RSSI, read_option: 0, tags: vec![t.clone()] };
    assert_eq!(rebuilt.encode(), f.data);
    assert_eq!(TagBuffer::capacity(Metadata::RSSI, 12), 12);
    let _: &TagRecord = t;
}
