//! The pose graph's optimisation as the graph grows: a chain of scans 0.2 m apart around a
//! 40 m loop, a closure every 50 scans to the previous lap, optimised as after a loop closure
//! (3 Gauss–Newton iterations).
//!
//! Run: `cargo bench -p rfidbot-slam --bench graph`

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use rfidbot_msgs::Pose2;
use rfidbot_slam::graph::{Edge, diagonal, optimize};

/// `n` poses along a 40 m square loop, the chain's measurements slightly wrong, closures to the
/// pose one lap (200 poses) back every 50 poses.
fn graph(n: usize) -> (Vec<Pose2>, Vec<Edge>) {
    let lap = 200;
    let truth: Vec<Pose2> = (0..n)
        .map(|i| {
            let s = (i % lap) as f64 * 0.2;
            let (side, along) = ((s / 10.0) as usize, s % 10.0);
            let theta = side as f64 * std::f64::consts::FRAC_PI_2;
            let corners = [(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0)];
            let (cx, cy) = corners[side % 4];
            Pose2::new(cx + along * theta.cos(), cy + along * theta.sin(), theta)
        })
        .collect();
    let mut edges = Vec::new();
    let mut poses = vec![truth[0]];
    for i in 1..n {
        let mut z = truth[i - 1].between(&truth[i]);
        z.theta += 0.001;
        edges.push(Edge {
            from: i - 1,
            to: i,
            measurement: z,
            information: diagonal(1e4, 1e4, 1e5),
            robust: false,
        });
        poses.push(poses[i - 1].compose(&z));
        if i >= lap && i % 50 == 0 {
            let j = i - lap;
            edges.push(Edge {
                from: j,
                to: i,
                measurement: truth[j].between(&truth[i]),
                information: diagonal(400.0, 400.0, 4000.0),
                robust: true,
            });
        }
    }
    (poses, edges)
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("pose graph, 3 iterations");
    group.sample_size(10);
    for n in [1_000, 4_000, 16_000] {
        let (poses, edges) = graph(n);
        group.bench_with_input(BenchmarkId::from_parameter(format!("{n} poses")), &n, |b, _| {
            b.iter(|| {
                let mut p = poses.clone();
                black_box(optimize(&mut p, black_box(&edges), 3, 3.0))
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
