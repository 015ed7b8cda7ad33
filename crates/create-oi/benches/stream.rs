//! Stream frames decoded per second on one core: the session's 16-packet frame, framed and
//! decoded into sensors, odometry and robot state.
//!
//! Run: `cargo bench -p create-oi --bench stream`

use std::hint::black_box;
use std::time::{Duration, Instant};

use create_oi::packet::Sensors;
use create_oi::session::{STREAM_PACKETS, Session, SessionConfig};
use create_oi::stream::encode_frame;
use criterion::{Criterion, Throughput, criterion_group, criterion_main};

fn bench(c: &mut Criterion) {
    let s = Sensors {
        voltage_mv: 15_800,
        distance_mm: 5,
        angle_deg: 1,
        oi_mode: 2,
        requested_right: 200,
        requested_left: 180,
        ..Sensors::default()
    };
    let frame = encode_frame(&s, &STREAM_PACKETS);
    let stream: Vec<u8> = std::iter::repeat_n(frame.as_slice(), 1000).flatten().copied().collect();
    let mut group = c.benchmark_group("create-oi");
    group.throughput(Throughput::Elements(1000));
    group.bench_function("1000 stream frames of 16 packets through the session (elements = frames)", |b| {
        b.iter(|| {
            let t0 = Instant::now();
            let mut session = Session::new(SessionConfig::default(), t0);
            for (i, chunk) in black_box(&stream).chunks(frame.len()).enumerate() {
                session.handle_bytes(chunk, t0 + Duration::from_millis(15 * i as u64));
            }
            black_box(session.poll_actions().len())
        })
    });
    group.finish();
    println!(
        "frame size {} bytes; at 57600 baud the link carries {:.0} frames/s, the Create sends 66.7",
        frame.len(),
        5760.0 / frame.len() as f64
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
