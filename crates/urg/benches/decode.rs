//! MD scans decoded per second on one core: full URG-04LX scans (682 steps, 3-character
//! values, 32 data lines) split from a stream, sums checked, decoded, made laser messages.
//!
//! Run: `cargo bench -p urg --bench decode`

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use urg::device::{Faults, SimulatedScanner};
use urg::{Action, Event, Params, Session, SessionConfig};

fn bench(c: &mut Criterion) {
    let mut dev = SimulatedScanner::new(Params::urg_04lx(), Faults::default(), 1);
    let mut read = || (0..682u32).map(|i| 500 + i * 7).collect::<Vec<u32>>();
    dev.receive(b"MD0044072500000\n", 0, &mut read);
    let scan = dev.scan(100, &mut read).unwrap();
    let stream: Vec<u8> = std::iter::repeat_n(scan.as_slice(), 200).flatten().copied().collect();
    let p = Params::urg_04lx();
    let mut group = c.benchmark_group("urg");
    group.throughput(Throughput::Elements(200));
    group.bench_function("200 MD scans of 682 steps through the session (elements = scans)", |b| {
        b.iter(|| {
            let t0 = Instant::now();
            let mut s = Session::new(SessionConfig::default(), t0);
            // Bring the session to streaming with the replies it expects.
            for reply in [&b"QT\n00P\n\n"[..], b"PP\n00P\nDMIN:20;4\nDMAX:5600;_\nARES:1024;\\\nAMIN:44;7\nAMAX:725;o\nAFRT:384;6\nSCAN:600;e\n\n", b"VV\n00P\n\n", b"II\n00P\n\n", b"MD0044072500000\n00P\n\n"] {
                s.handle_bytes(reply, t0);
            }
            s.handle_bytes(black_box(&stream), t0 + Duration::from_millis(1));
            let mut n = 0;
            for a in s.poll_actions() {
                if let Action::Event(Event::Scan { first_step, values, .. }) = a {
                    black_box(p.message(first_step, 1, &values));
                    n += 1;
                }
            }
            assert_eq!(n, 200);
        })
    });
    group.finish();
    println!("scan size {} bytes; at 10 Hz the sensor sends {} bytes/s", scan.len(), scan.len() * 10);
}

criterion_group!(benches, bench);
criterion_main!(benches);
