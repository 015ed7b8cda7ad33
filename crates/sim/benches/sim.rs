//! Simulation speed: simulated time per wall time on the `hospital` world under the hallway
//! drive, and the laser ray-casting rate.
//!
//! Run: `cargo bench -p rfidbot-sim --bench sim`

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rfidbot_control::HallwayDrive;
use rfidbot_msgs::Pose2;
use rfidbot_sim::{RunOptions, SimConfig, Simulator, World, run};

fn bench(c: &mut Criterion) {
    let world = World::load("hospital").expect("the shipped world loads");
    let mut group = c.benchmark_group("sim");
    group.sample_size(10);
    // One simulated minute per iteration: criterion reports the time for it.
    group.throughput(Throughput::Elements(60));
    group.bench_function("hospital, 60 simulated s, hallway drive (elements = simulated s)", |b| {
        b.iter(|| {
            let mut sim = Simulator::new(&world, SimConfig::default());
            let mut drive = HallwayDrive::default();
            let options = RunOptions { duration_s: 60.0, give_true_pose: false };
            let mut n = 0u64;
            let summary = run::<()>(
                &mut sim,
                &mut drive,
                &options,
                &mut |_| {
                    n += 1;
                    Ok(())
                },
                &mut |_| {},
            )
            .unwrap();
            black_box((summary, n))
        })
    });
    let laser = SimConfig::default().laser;
    let scene = rfidbot_sim::Scene::new(&world);
    group.throughput(Throughput::Elements(laser.steps() as u64));
    group.bench_function("laser scan, 682 rays (elements = rays)", |b| {
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(1);
        b.iter(|| black_box(laser.scan_mm(&scene, Pose2::new(10.0, 0.0, 0.3), &mut rng)))
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
