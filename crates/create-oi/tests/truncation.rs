//! The Create 1's whole-degree angle truncation on a simulated run, and what the fused
//! integration recovers: the simulated Create and the host session in memory, 15 ms steps,
//! the hallway drive (with its slow steering corrections) in `seed-test1` and a route of
//! `seed-test3`.
//!
//! `cargo test -p create-oi --test truncation -- --nocapture` prints the figures in
//! docs/BENCHMARKS.md.

use std::time::{Duration, Instant};

use create_oi::device::{BAUD, Faults, SimulatedCreate};
use create_oi::{Action, AngleMode, Event, Session, SessionConfig};
use rfidbot_control::{ControlInput, Controller, HallwayDrive, RouteConfig, RouteFollower};
use rfidbot_msgs::{Pose2, RobotState, normalize_angle};
use rfidbot_sim::{SimConfig, Simulator, World};

/// Final heading error (degrees) of the session's odometry against the simulator's own
/// odometry model (which the Create's reports truncate) and against the truth, after `seconds`.
fn heading_error(world: &str, mode: AngleMode, seconds: f64, route: bool) -> (f64, f64) {
    let w = World::load(world).unwrap();
    let mut sim = Simulator::new(&w, SimConfig::default());
    let mut robot = SimulatedCreate::new(Faults::default(), 1);
    let t0 = Instant::now();
    let mut session = Session::new(SessionConfig { angle_mode: mode, ..SessionConfig::default() }, t0);
    let mut controller: Box<dyn Controller> = if route {
        let r = w.route.clone().unwrap();
        Box::new(RouteFollower::new(RouteConfig::default(), r.waypoints, r.is_loop, 1))
    } else {
        Box::new(HallwayDrive::default())
    };
    let mut odom = Pose2::default();
    let steps = (seconds / 0.015) as usize;
    for k in 0..steps {
        let now = t0 + Duration::from_millis(15 * k as u64);
        for a in session.poll_actions() {
            match a {
                Action::Transmit(bytes) => {
                    let reply = robot.receive(&bytes, BAUD, &sim);
                    session.handle_bytes(&reply, now);
                }
                Action::Event(Event::Odometry(o)) => odom = o.pose,
                Action::Event(_) => {}
            }
        }
        if let Some(frame) = robot.tick(&mut sim) {
            session.handle_bytes(&frame, now);
        }
        if k % 7 == 0 {
            let mm = sim.scan_mm();
            let scan = sim.config().laser.message(&mm);
            let input = ControlInput {
                time: sim.time(),
                scan: &scan,
                laser_mount: sim.config().laser.mount,
                state: RobotState::default(),
                pose: Some(sim.truth()),
            };
            let cmd = controller.command(&input);
            session.command(cmd, now);
        }
    }
    let reference = sim.odometry();
    let truth_turned = normalize_angle(sim.truth().theta - w.start.theta);
    (
        normalize_angle(odom.theta - reference.theta).to_degrees().abs(),
        normalize_angle(odom.theta - truth_turned).to_degrees().abs(),
    )
}

#[test]
fn fused_integration_recovers_what_truncation_drops() {
    for (world, seconds, route) in [("seed-test1", 40.0, false), ("seed-test3", 170.0, true)] {
        let (reported, reported_truth) = heading_error(world, AngleMode::Reported, seconds, route);
        let (fused, fused_truth) = heading_error(world, AngleMode::Fused, seconds, route);
        println!(
            "{world}, {seconds} s: heading error against the odometry model: whole-degree reports {reported:.1}°, \
             fused {fused:.1}°; against the truth: {reported_truth:.1}°, {fused_truth:.1}°"
        );
        assert!(fused < 0.05 * reported && fused < 5.0, "{world}: fused {fused}°, reported {reported}°");
    }
}
