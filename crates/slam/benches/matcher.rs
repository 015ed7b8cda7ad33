//! The scan matcher's parts on a building of corridors and rooms (40 m × 24 m): building a
//! local map's field from the walls within 8 m (unknown space marked by the rays), and the
//! correlative search of one scan (720 beams) against it, in a window of ±0.6 m and ±0.3 rad.
//! The scan either reaches 6 m, no farther than the field, or 25 m as a SICK's do, far past it
//! down the corridor (the benchmark's name says how many of its points lie off the field).
//!
//! Run: `cargo bench -p rfidbot-slam --bench matcher`

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use rfidbot_msgs::Pose2;
use rfidbot_slam::likelihood::{LikelihoodField, Segment};
use rfidbot_slam::matcher::{Window, correlative};

type Wall = ([f64; 2], [f64; 2]);

/// The outline, a corridor along the middle with a door every 5 m, and rooms off it.
fn building() -> Vec<Wall> {
    let mut walls: Vec<Wall> = vec![
        ([-20.0, -12.0], [20.0, -12.0]),
        ([20.0, -12.0], [20.0, 12.0]),
        ([20.0, 12.0], [-20.0, 12.0]),
        ([-20.0, 12.0], [-20.0, -12.0]),
    ];
    for side in [-1.0, 1.0] {
        let y = side * 1.25;
        for k in 0..8 {
            let x = -20.0 + 5.0 * k as f64;
            walls.push(([x, y], [x + 4.0, y]));
            walls.push(([x + 5.0, y], [x + 5.0, side * 12.0]));
        }
    }
    walls
}

/// Points every 2.5 cm along the walls.
fn wall_points(walls: &[Wall]) -> Vec<[f64; 2]> {
    let mut points = Vec::new();
    for (a, b) in walls {
        let n = ((b[0] - a[0]).hypot(b[1] - a[1]) / 0.025).ceil() as usize;
        for i in 0..=n {
            let t = i as f64 / n as f64;
            points.push([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]);
        }
    }
    points
}

/// What 720 beams (every half degree) from `pose` hit within `range`, in its frame.
fn scan(walls: &[Wall], pose: Pose2, range: f64) -> Vec<[f64; 2]> {
    (0..720)
        .filter_map(|i| {
            let angle = i as f64 * std::f64::consts::PI / 360.0;
            let (s, c) = angle.sin_cos();
            // The nearest wall along the beam's direction in the world.
            let (ws, wc) = (pose.theta + angle).sin_cos();
            let hit = walls
                .iter()
                .filter_map(|(a, b)| {
                    let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
                    let den = wc * ey - ws * ex;
                    if den.abs() < 1e-12 {
                        return None;
                    }
                    let (qx, qy) = (a[0] - pose.x, a[1] - pose.y);
                    let t = (qx * ey - qy * ex) / den;
                    let u = (qx * ws - qy * wc) / den;
                    (t > 0.0 && (0.0..=1.0).contains(&u)).then_some(t)
                })
                .fold(f64::INFINITY, f64::min);
            (hit < range).then_some([hit * c, hit * s])
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let walls = building();
    let local: Vec<[f64; 2]> = wall_points(&walls).into_iter().filter(|p| p[0].hypot(p[1]) < 8.0).collect();
    let rays: Vec<Segment> = local.iter().map(|&p| ([0.0, 0.0], p)).collect();
    let mut group = c.benchmark_group("matcher");
    group.sample_size(20);
    group.bench_function("local field of 8 m of walls, unknown space marked", |b| {
        b.iter(|| black_box(LikelihoodField::new(black_box(&local), 0.05, 0.07, 1.0).with_unknown(&rays)))
    });
    let field = LikelihoodField::new(&local, 0.05, 0.07, 1.0).with_unknown(&rays);
    let coarse = field.max_pooled(4);
    let truth = Pose2::new(0.3, -0.2, 0.08);
    let guess = Pose2::new(0.0, 0.0, 0.0);
    let window = Window { linear: 0.6, angular: 0.3 };
    let g = field.geometry;
    for range in [6.0, 25.0] {
        let scan = scan(&walls, truth, range);
        let world = |p: &[f64; 2]| truth.compose(&Pose2::new(p[0], p[1], 0.0));
        let off = scan.iter().map(world).filter(|q| g.cell_of(q.x, q.y).is_none()).count();
        let name =
            format!("correlative search, a scan of {range} m ({} points, {off} off the field)", scan.len());
        group.bench_function(name, |b| {
            b.iter(|| black_box(correlative(&field, &coarse, black_box(&scan), guess, window, 6)))
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
