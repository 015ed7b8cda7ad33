//! Decode throughput of the M5e frame decoder and response parser on one core, against the
//! serial link's maximum (230400 baud, 10 bits a byte: 23 040 bytes/s).
//!
//! Run: `cargo bench -p m5e --bench decode`

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use m5e::message::{Command, Metadata, TagBuffer, TagRecord, parse_response};
use m5e::{Decoder, Direction, ResponseFrame, Status};

fn bench(c: &mut Criterion) {
    // A typical cycle's answer: a tag buffer page of 8 tags with the driver's metadata.
    let tags: Vec<TagRecord> = (0..8u8)
        .map(|i| TagRecord {
            read_count: Some(3),
            rssi_dbm: Some(-55),
            antenna: Some(0x11),
            frequency_khz: Some(915_250),
            timestamp_ms: None,
            phase: None,
            protocol: None,
            pc: 0x3000,
            epc: vec![0x30, 0x08, 0x33, 0xB2, 0xDD, 0xD9, 0x01, 0x40, 0, 0, 0, i],
            tag_crc: 0x1234,
        })
        .collect();
    let page = TagBuffer { metadata: Metadata::DRIVER, read_option: 0, tags };
    let frame = ResponseFrame { opcode: 0x29, status: Status::OK, data: page.encode() }.encode();
    let stream: Vec<u8> = std::iter::repeat_n(frame.as_slice(), 1000).flatten().copied().collect();
    let cmd = Command::GetTagBuffer { metadata: Metadata::DRIVER, read_option: 0 };
    let mut group = c.benchmark_group("m5e");
    group.throughput(Throughput::Elements(1000));
    group.bench_function("decode + parse 1000 tag-buffer frames of 8 tags (elements = frames)", |b| {
        b.iter(|| {
            let mut d = Decoder::new(Direction::FromReader);
            d.push(black_box(&stream));
            let mut n = 0;
            while let Some(f) = d.next_frame() {
                let f =
                    ResponseFrame { opcode: f.opcode, status: f.status.unwrap_or(Status::OK), data: f.data };
                n += usize::from(parse_response(&cmd, &f).is_ok());
            }
            assert_eq!(n, 1000);
        })
    });
    group.finish();
    println!(
        "frame size {} bytes; the link carries at most {:.0} such frames/s",
        frame.len(),
        23_040.0 / frame.len() as f64
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
