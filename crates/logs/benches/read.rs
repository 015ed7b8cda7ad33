//! Read speed of the CARMEN and MCAP readers on the shared Intel logs (MB/s of file bytes;
//! the CARMEN figure counts the unpacked text).
//!
//! Run: `cargo bench -p rfidbot-logs --bench read`

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rfidbot_logs::{Format, ReadOptions, WriteOptions, read_bytes, write_bytes};

fn intel(name: &str) -> Option<Vec<u8>> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/datasets/intel").join(name);
    std::fs::read(path).ok()
}

fn gunzip(bytes: &[u8]) -> Vec<u8> {
    use std::io::Read;
    let mut out = Vec::new();
    flate2::read::MultiGzDecoder::new(bytes).read_to_end(&mut out).expect("the shared log is valid gzip");
    out
}

fn bench(c: &mut Criterion) {
    let Some(gz) = intel("intel-corrected.log.gz") else {
        eprintln!("../shared/datasets/intel is not here; nothing to measure");
        return;
    };
    let text = gunzip(&gz);
    let mut group = c.benchmark_group("read");
    group.throughput(Throughput::Bytes(text.len() as u64));
    group.bench_function("carmen intel-corrected (text)", |b| {
        b.iter(|| read_bytes("intel", black_box(&text), Format::Carmen, ReadOptions::default()).unwrap())
    });
    group.bench_function("carmen intel-corrected (gzip, counted as text)", |b| {
        b.iter(|| read_bytes("intel", black_box(&gz), Format::Carmen, ReadOptions::default()).unwrap())
    });
    let log = read_bytes("intel", &text, Format::Carmen, ReadOptions::default()).unwrap();
    let (mcap, _) = write_bytes(&log.records, Format::Mcap, &WriteOptions::default()).unwrap();
    group.throughput(Throughput::Bytes(mcap.len() as u64));
    group.bench_function("mcap intel-corrected (zstd)", |b| {
        b.iter(|| read_bytes("intel", black_box(&mcap), Format::Mcap, ReadOptions::default()).unwrap())
    });
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = bench
}
criterion_main!(benches);
