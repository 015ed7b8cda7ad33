//! Whole simulated runs: determinism, the hallway drive, routes, drift, sensors and ground truth.

use std::io::Cursor;

use rfidbot_control::{HallwayDrive, RouteConfig, RouteFollower};
use rfidbot_logs::McapRecorder;
use rfidbot_msgs::{Message, Pose2, Record, topics};
use rfidbot_sim::{RunOptions, RunSummary, SimConfig, Simulator, World, run};

fn hallway_run(world: &str, seed: u64, seconds: f64) -> (Vec<Record>, RunSummary) {
    hallway_run_with(world, SimConfig { seed, ..SimConfig::default() }, seconds)
}

fn hallway_run_with(world: &str, config: SimConfig, seconds: f64) -> (Vec<Record>, RunSummary) {
    let world = World::load(world).unwrap();
    let mut sim = Simulator::new(&world, config);
    let mut records = Vec::new();
    let options = RunOptions { duration_s: seconds, give_true_pose: false };
    let summary = run::<()>(
        &mut sim,
        &mut HallwayDrive::default(),
        &options,
        &mut |r| {
            records.push(r.clone());
            Ok(())
        },
        &mut |_| {},
    )
    .unwrap();
    (records, summary)
}

fn mcap_bytes(records: &[Record]) -> Vec<u8> {
    let mut rec = McapRecorder::new(Cursor::new(Vec::new())).unwrap().derive_tf(true);
    for r in records {
        rec.write(r).unwrap();
    }
    rec.finish().unwrap().into_inner()
}

fn poses(records: &[Record], topic: &str) -> Vec<Pose2> {
    records
        .iter()
        .filter(|r| r.topic == topic)
        .filter_map(|r| match &r.message {
            Message::Pose(p) => Some(p.pose),
            Message::Odometry(o) => Some(o.pose),
            _ => None,
        })
        .collect()
}

#[test]
fn the_same_seed_gives_the_same_bytes() {
    let (a, _) = hallway_run("seed-test1", 7, 8.0);
    let (b, _) = hallway_run("seed-test1", 7, 8.0);
    let (c, _) = hallway_run("seed-test1", 8, 8.0);
    let (a, b, c) = (mcap_bytes(&a), mcap_bytes(&b), mcap_bytes(&c));
    assert_eq!(a, b);
    assert_ne!(a, c);
}

/// The odometry started turned is the same run with its poses turned about the origin: the
/// truth, the scans and every draw are the same.
#[test]
fn odometry_started_turned_turns_only_the_odometry() {
    let (plain, _) = hallway_run("seed-test1", 3, 20.0);
    let heading = 0.3;
    let (turned, _) = hallway_run_with(
        "seed-test1",
        SimConfig { seed: 3, odometry_heading: heading, ..SimConfig::default() },
        20.0,
    );
    assert_eq!(poses(&plain, topics::GROUND_TRUTH_POSE), poses(&turned, topics::GROUND_TRUTH_POSE));
    let scans = |r: &[Record]| r.iter().filter(|r| r.topic == topics::SCAN).cloned().collect::<Vec<_>>();
    assert_eq!(scans(&plain), scans(&turned));
    let (a, b) = (poses(&plain, topics::ODOM), poses(&turned, topics::ODOM));
    assert!(a.len() > 1000 && a.len() == b.len());
    assert!(a.last().unwrap().x.hypot(a.last().unwrap().y) > 3.0, "the robot drove");
    let frame = Pose2::new(0.0, 0.0, heading);
    for (p, q) in a.iter().zip(&b) {
        let expected = frame.compose(p);
        let dtheta = rfidbot_msgs::normalize_angle(q.theta - expected.theta);
        assert!(
            (q.x - expected.x).abs() < 1e-9 && (q.y - expected.y).abs() < 1e-9 && dtheta.abs() < 1e-9,
            "{p:?} {q:?}"
        );
    }
}

#[test]
fn the_hallway_drive_goes_down_seed_test1_without_touching_a_wall() {
    let (records, summary) = hallway_run("seed-test1", 1, 30.0);
    assert_eq!(summary.bumps, 0);
    let truth = poses(&records, topics::GROUND_TRUTH_POSE);
    let end = truth.last().unwrap();
    assert!(end.x > 8.0, "only reached {end:?}");
    // It keeps to the middle of the 2 m hall.
    let worst = truth.iter().map(|p| p.y.abs()).fold(0.0, f64::max);
    assert!(worst < 0.35, "strayed {worst} m from the centre line");
    // Rates: scans at 10 Hz, odometry and state at 66⅔ Hz, reads about every 55 ms.
    let count = |t: &str| records.iter().filter(|r| r.topic == t).count();
    assert_eq!(count(topics::SCAN), 301);
    assert_eq!(count(topics::ODOM), 2000);
    assert_eq!(count(topics::ROBOT_STATE), 2000);
    let cycles = count(topics::RFID_READS);
    assert!((500..=600).contains(&cycles), "{cycles}");
    assert_eq!(count(topics::GROUND_TRUTH_TAGS), 1);
}

#[test]
fn every_tag_of_seed_test1_is_read_and_strongest_near_where_it_is() {
    let (records, _) = hallway_run("seed-test1", 1, 40.0);
    let world = World::load("seed-test1").unwrap();
    let truth = poses(&records, topics::GROUND_TRUTH_POSE);
    let mut truth_iter = records.iter().filter(|r| r.topic == topics::GROUND_TRUTH_POSE).peekable();
    let mut best: Vec<(i16, f64)> = vec![(i16::MIN, 0.0); world.tags.len()];
    let mut pose = truth[0];
    for r in &records {
        while let Some(t) = truth_iter.peek() {
            if t.time > r.time {
                break;
            }
            if let Message::Pose(p) = &t.message {
                pose = p.pose;
            }
            truth_iter.next();
        }
        if let Message::TagReads(cycle) = &r.message {
            for read in &cycle.reads {
                let i = world.tags.iter().position(|t| t.epc == read.epc).unwrap();
                if read.rssi_dbm > best[i].0 {
                    best[i] = (read.rssi_dbm, pose.x);
                }
            }
        }
    }
    for (tag, (rssi, x)) in world.tags.iter().zip(&best) {
        assert!(*rssi > -60, "tag {} never read well: {rssi}", tag.epc);
        assert!((x - tag.x).abs() < 1.5, "tag {} at x = {} was strongest at x = {x}", tag.epc, tag.x);
    }
}

#[test]
fn a_lap_of_seed_test3_closes_the_route_but_not_the_odometry() {
    let world = World::load("seed-test3").unwrap();
    let route = world.route.clone().unwrap();
    let mut sim = Simulator::new(&world, SimConfig::default());
    let mut follower = RouteFollower::new(RouteConfig::default(), route.waypoints, route.is_loop, 1);
    let mut records = Vec::new();
    let options = RunOptions { duration_s: 400.0, give_true_pose: true };
    let summary = run::<()>(
        &mut sim,
        &mut follower,
        &options,
        &mut |r| {
            records.push(r.clone());
            Ok(())
        },
        &mut |_| {},
    )
    .unwrap();
    assert!(summary.finished, "the lap was not finished in {} s", summary.seconds);
    assert_eq!(summary.bumps, 0);
    assert!((45.0..60.0).contains(&summary.distance_m), "{}", summary.distance_m);
    // Truth returns to the start; the drifting odometry does not (the report's bent loop).
    let truth = *poses(&records, topics::GROUND_TRUTH_POSE).last().unwrap();
    assert!(truth.x.hypot(truth.y) < 0.5, "{truth:?}");
    let odom = *poses(&records, topics::ODOM).last().unwrap();
    let heading_error = rfidbot_msgs::normalize_angle(odom.theta - truth.theta).abs().to_degrees();
    let position_error = (odom.x - truth.x).hypot(odom.y - truth.y);
    // The defaults: −2 % turn scale (−7.2° a lap) and 0.004 rad/m bias (+11.2° over 49 m).
    assert!((2.0..8.0).contains(&heading_error), "odometry heading drifted {heading_error}°");
    assert!(position_error > 0.15, "odometry drifted only {position_error} m");
}

#[test]
fn glass_lets_the_laser_through_in_seed_test3() {
    // On the walkway the robot sees no wall on either side through the glass (x in 3..12).
    let world = World::load("seed-test3").unwrap();
    let mut w = world.clone();
    w.start = Pose2::new(7.5, 9.2, std::f64::consts::PI);
    let mut sim = Simulator::new(&w, SimConfig::default());
    let mut records = Vec::new();
    sim.step(Default::default(), &mut records);
    let Some(Message::Scan(scan)) = records.iter().find(|r| r.topic == topics::SCAN).map(|r| &r.message)
    else {
        panic!("no scan")
    };
    // Beams straight left and right (±90°) find nothing within range through the glass.
    let index = |deg: f64| ((deg.to_radians() - scan.angle_min) / scan.angle_increment).round() as usize;
    assert!(!scan.is_valid(scan.ranges[index(90.0)]), "{}", scan.ranges[index(90.0)]);
    // The same place with the glass made of brick: the wall is 1 m to the side.
    let mut solid = world;
    solid.walls.iter_mut().for_each(|w| w.material = rfidbot_sim::Material::Wall);
    solid.start = w.start;
    let mut sim = Simulator::new(&solid, SimConfig::default());
    let mut records = Vec::new();
    sim.step(Default::default(), &mut records);
    let Some(Message::Scan(scan)) = records.iter().find(|r| r.topic == topics::SCAN).map(|r| &r.message)
    else {
        panic!("no scan")
    };
    let r = scan.ranges[index(90.0)];
    assert!(scan.is_valid(r) && (r - 1.0).abs() < 0.05, "{r}");
}

#[test]
fn a_map_server_map_is_a_world() {
    use rfidbot_gridmap::{GridGeometry, OccupancyMap};
    // A 6 m × 4 m room: free inside, walls one cell thick around.
    let g = GridGeometry { resolution: 0.05, width: 120, height: 80, origin_x: -1.0, origin_y: -2.0 };
    let mut map = OccupancyMap::unknown(g);
    for row in 0..g.height {
        for col in 0..g.width {
            let edge = row == 0 || col == 0 || row == g.height - 1 || col == g.width - 1;
            map.cells[g.index(col, row)] = if edge { 100 } else { 0 };
        }
    }
    let dir = tempfile::tempdir().unwrap();
    map.save(dir.path(), "room").unwrap();
    let world = World::from_file(&dir.path().join("room.yaml")).unwrap();
    let mut sim = Simulator::new(&world, SimConfig::default());
    let mut records = Vec::new();
    sim.step(Default::default(), &mut records);
    let Some(Message::Scan(scan)) = records.iter().find(|r| r.topic == topics::SCAN).map(|r| &r.message)
    else {
        panic!("no scan")
    };
    // The laser at x = 0.13 sees the east wall's inner edge at x = 4.95: 4.82 m ahead.
    let ahead = scan.ranges[340];
    assert!((ahead - 4.82).abs() < 0.06, "{ahead}");
    let (_, summary) = {
        let mut drive = HallwayDrive::default();
        let options = RunOptions { duration_s: 20.0, give_true_pose: false };
        let s = run::<()>(&mut sim, &mut drive, &options, &mut |_| Ok(()), &mut |_| {}).unwrap();
        ((), s)
    };
    assert_eq!(summary.bumps, 0);
}
