//! SLAM on simulated runs with ground truth: the map must be right where odometry is not, and
//! the same log must give the same trajectory.

use rfidbot_control::{Controller, HallwayDrive, RouteConfig, RouteFollower};
use rfidbot_msgs::{Message, Pose2, Record, topics};
use rfidbot_sim::{DriveKind, LaserConfig, OdometryConfig, RunOptions, SimConfig, Simulator, World, run};
use rfidbot_slam::eval::{Stamped, TrajectoryError, absolute_error};
use rfidbot_slam::matcher::Window;
use rfidbot_slam::{Mapper, MapperOptions, MapperStats};

fn lap_of_seed_test3() -> Vec<Record> {
    laps_of_seed_test3(1)
}

fn laps_of_seed_test3(laps: u32) -> Vec<Record> {
    let world = World::load("seed-test3").unwrap();
    let route = world.route.clone().unwrap();
    let mut follower = RouteFollower::new(RouteConfig::default(), route.waypoints, route.is_loop, laps);
    record(&world, &mut follower, 400.0 * f64::from(laps))
}

/// The first `seconds` of a run in the shipped world `name`, driven as the world says.
fn run_world(name: &str, seconds: f64) -> Vec<Record> {
    run_world_with(name, seconds, SimConfig::default())
}

/// The same, with this simulator's configuration.
fn run_world_with(name: &str, seconds: f64, config: SimConfig) -> Vec<Record> {
    let world = World::load(name).unwrap();
    let mut controller: Box<dyn Controller> = match (world.run.drive, &world.route) {
        (DriveKind::Route, Some(route)) => Box::new(RouteFollower::new(
            RouteConfig::default(),
            route.waypoints.clone(),
            route.is_loop,
            world.run.laps,
        )),
        _ => Box::new(HallwayDrive::default()),
    };
    record_with(&world, controller.as_mut(), seconds, config)
}

/// A simulated run's records.
fn record(world: &World, controller: &mut dyn Controller, seconds: f64) -> Vec<Record> {
    record_with(world, controller, seconds, SimConfig::default())
}

/// A simulated run's records, with this simulator's configuration.
fn record_with(
    world: &World,
    controller: &mut dyn Controller,
    seconds: f64,
    config: SimConfig,
) -> Vec<Record> {
    let mut sim = Simulator::new(world, config);
    let mut records = Vec::new();
    let options = RunOptions { duration_s: seconds, give_true_pose: true };
    run::<()>(
        &mut sim,
        controller,
        &options,
        &mut |r| {
            records.push(r.clone());
            Ok(())
        },
        &mut |_| {},
    )
    .unwrap();
    records
}

/// The records of the first `seconds`.
fn first_seconds(records: Vec<Record>, seconds: f64) -> Vec<Record> {
    let start = records[0].time.as_secs_f64();
    records.into_iter().take_while(|r| r.time.as_secs_f64() - start < seconds).collect()
}

/// Maps every other scan (5 Hz); returns the mapper, the truth and the odometry at each.
fn map(records: &[Record]) -> (Mapper, Vec<Stamped>, Vec<Stamped>) {
    map_with(records, 2, false)
}

/// Maps every `every`-th scan, with the odometry or (`perfect`) the true pose as odometry.
fn map_with(records: &[Record], every: usize, perfect: bool) -> (Mapper, Vec<Stamped>, Vec<Stamped>) {
    map_odometry(records, every, perfect, |_, p| p)
}

/// As [`map_with`], the odometry passed through `odometry(time since the start, pose)`.
fn map_odometry(
    records: &[Record],
    every: usize,
    perfect: bool,
    odometry: impl Fn(f64, Pose2) -> Pose2,
) -> (Mapper, Vec<Stamped>, Vec<Stamped>) {
    map_options(records, every, perfect, odometry, MapperOptions::default())
}

/// As [`map_odometry`], with these options (the laser's mounting set).
fn map_options(
    records: &[Record],
    every: usize,
    perfect: bool,
    odometry: impl Fn(f64, Pose2) -> Pose2,
    options: MapperOptions,
) -> (Mapper, Vec<Stamped>, Vec<Stamped>) {
    let (mut mapper, truth, odo) = added(records, every, perfect, odometry, options);
    mapper.finish();
    (mapper, truth, odo)
}

/// As [`map_options`], the log's end not yet told ([`Mapper::finish`] not called).
fn added(
    records: &[Record],
    every: usize,
    perfect: bool,
    odometry: impl Fn(f64, Pose2) -> Pose2,
    options: MapperOptions,
) -> (Mapper, Vec<Stamped>, Vec<Stamped>) {
    let start = records[0].time.as_secs_f64();
    let options = MapperOptions { laser: Pose2::new(0.13, 0.0, 0.0), ..options };
    let mut odom = Pose2::default();
    let mut truth_now = Pose2::default();
    let mut mapper = Mapper::new(options);
    let (mut truth, mut odo) = (vec![], vec![]);
    let mut n = 0;
    for r in records {
        match &r.message {
            Message::Odometry(o) => odom = odometry(r.time.as_secs_f64() - start, o.pose),
            Message::Pose(p) if r.topic == topics::GROUND_TRUTH_POSE => truth_now = p.pose,
            Message::Scan(s) => {
                n += 1;
                if n % every == 0 {
                    mapper.add(r.time, if perfect { truth_now } else { odom }, s);
                    let t = r.time.as_secs_f64();
                    truth.push((t, truth_now.x, truth_now.y, truth_now.theta));
                    odo.push((t, odom.x, odom.y, odom.theta));
                }
            }
            _ => {}
        }
    }
    (mapper, truth, odo)
}

/// The SLAM's and the odometry's absolute trajectory errors against the truth.
fn errors(mapper: &Mapper, truth: &[Stamped], odo: &[Stamped]) -> (TrajectoryError, TrajectoryError) {
    (absolute_error(truth, &poses(mapper), 0.001).unwrap(), absolute_error(truth, odo, 0.001).unwrap())
}

/// The length of a path, metres.
fn path_length(p: &[Stamped]) -> f64 {
    p.windows(2).map(|w| (w[1].1 - w[0].1).hypot(w[1].2 - w[0].2)).sum()
}

/// The mapper's poses, stamped.
fn poses(mapper: &Mapper) -> Vec<Stamped> {
    mapper.nodes().iter().map(|n| (n.time.as_secs_f64(), n.pose.x, n.pose.y, n.pose.theta)).collect()
}

/// The figures of docs/BENCHMARKS.md: `cargo test --release -p rfidbot-slam --test sim -- --nocapture`.
/// (The target on this world, RMSE ≤ 0.05 m, is for all 6 laps: `rfidbot map`, in BENCHMARKS.)
#[test]
fn a_lap_of_seed_test3_is_mapped_deterministically() {
    let records = lap_of_seed_test3();
    let (mapper, truth, odo) = map(&records);
    let (slam, dead) = errors(&mapper, &truth, &odo);
    println!(
        "seed-test3, one lap: SLAM ATE {:.3} m (max {:.3}), odometry {:.3} m; {:?}",
        slam.rmse,
        slam.max,
        dead.rmse,
        mapper.stats()
    );
    assert_eq!(slam.matched, mapper.nodes().len());
    assert!(slam.rmse < dead.rmse, "SLAM ({:.3} m) must beat the odometry ({:.3} m)", slam.rmse, dead.rmse);
    // Deterministic: the same log, the same poses, bit for bit.
    let (again, _, _) = map(&records);
    let a: Vec<Pose2> = mapper.nodes().iter().map(|n| n.pose).collect();
    let b: Vec<Pose2> = again.nodes().iter().map(|n| n.pose).collect();
    assert_eq!(a, b);
}

/// The end of the log works on as many threads as there are (the final search submap by
/// submap, the last pass a block of scans at a time), and the map is the same on one.
#[test]
fn the_end_of_the_log_is_the_same_on_one_thread_as_on_four() {
    let records = lap_of_seed_test3();
    let options = MapperOptions { polish: true, ..MapperOptions::default() };
    let (mapper, _, _) = added(&records, 2, false, |_, p| p, options);
    let finished = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        let mut m = mapper.clone();
        pool.install(|| m.finish());
        m
    };
    let (one, four) = (finished(1), finished(4));
    let stats = one.stats();
    println!("{stats:?}");
    // Both parts ran, the last pass over more key scans than one block of 256.
    assert!(stats.final_accepted > 0 && stats.polished > 0 && stats.key_scans > 256, "{stats:?}");
    let poses = |m: &Mapper| m.nodes().iter().map(|n| n.pose).collect::<Vec<_>>();
    assert_eq!(poses(&one), poses(&four));
    assert_eq!(one.stats(), four.stats());
    assert_eq!(one.edge_count(), four.edge_count());
}

/// On a second lap most closures agree with the graph (the first ones of the lap corrected
/// it): they join it without an optimisation each, and the map is as good as when every
/// closure optimises it.
#[test]
fn closures_that_agree_with_the_graph_do_not_optimise_it() {
    let records = laps_of_seed_test3(2);
    let (mapper, truth, odo) = map(&records);
    let (slam, _) = errors(&mapper, &truth, &odo);
    let always = MapperOptions { loop_settled: 0.0, ..MapperOptions::default() };
    let (eager, _, _) = map_options(&records, 2, false, |_, p| p, always);
    let (eager_slam, _) = errors(&eager, &truth, &odo);
    let (s, e) = (mapper.stats(), eager.stats());
    println!(
        "seed-test3, two laps, optimising at every closure: ATE {:.3} m, {} optimisations; only at those that disagree: {:.3} m, {}",
        eager_slam.rmse, e.optimizations, slam.rmse, s.optimizations
    );
    assert!(s.loops_settled > 0 && e.loops_settled == 0, "{s:?}");
    assert!(s.optimizations + s.loops_settled / 2 < e.optimizations, "{s:?} {e:?}");
    assert!(slam.rmse < 1.2 * eager_slam.rmse, "{:.3} m against {:.3} m", slam.rmse, eager_slam.rmse);
}

/// Scans 10 a second, centimetres apart: nearly all are matched by refinement from the
/// prediction alone, and as well as by the full search.
#[test]
fn short_intervals_are_matched_without_the_search() {
    let first = first_seconds(lap_of_seed_test3(), 60.0);
    let (quick, truth, odo) = map_with(&first, 1, false);
    let always =
        MapperOptions { quick_motion: Window { linear: 0.0, angular: 0.0 }, ..MapperOptions::default() };
    let (searched, _, _) = map_options(&first, 1, false, |_, p| p, always);
    let ((q, _), (s, _)) = (errors(&quick, &truth, &odo), errors(&searched, &truth, &odo));
    let stats = quick.stats();
    println!(
        "60 s at 10 Hz: ATE {:.3} m with {} of {} scans matched from the prediction, {:.3} m searching every one",
        q.rmse, stats.quick_matches, stats.scans, s.rmse
    );
    assert!(stats.quick_matches > stats.scans * 8 / 10, "{stats:?}");
    assert_eq!(searched.stats().quick_matches, 0);
    assert!(q.rmse < 1.2 * s.rmse + 0.005, "{:.3} m against {:.3} m", q.rmse, s.rmse);
}

/// The odometry's drift (the simulator's wheels turn it 0.004 rad a metre) and its distance
/// scale are learnt along the corridors whichever way they lie on the grid. Each interval of a
/// 10 Hz log had to pin its turn four times better than the odometry does over 2 cm: only
/// where the walls lay along the grid's axes did enough matches pass, and the same run turned
/// 7° or 30° learnt no drift at all. Now the bar is the odometry's over a segment (for a turn
/// it could have made there). Turned 30°, fewer matches pass even that (a match's Hessian is
/// larger where the walls lie along the grid): after two laps about half the drift is learnt
/// (−0.0018 rad/m, −0.0021 before jamb corners thinned their shadows; a quarter, −0.0010,
/// while the distance was asked each interval's bar), which is what the last bound holds. The
/// distance was asked each interval's bar until the twenty-sixth session: 3.8 m of segments
/// aligned, none turned 7° or 30° (×1.0000); now 13–38 m, and ×0.9925–0.9954 where the
/// odometry's is ×0.9909. Turned 30°, most of those 38 m are passed by the bilinear gradient's
/// share along walls that lie across the grid (a tenth of the information across them), where
/// the match mostly repeats the prediction: hence ×0.9954 (×0.9951 before jamb corners),
/// inside the scale bound by 0.0010 (docs/BENCHMARKS.md, twenty-ninth and thirty-second
/// sessions).
#[test]
fn the_drift_and_the_distance_are_learnt_whichever_way_the_building_lies_on_the_grid() {
    let laps = laps_of_seed_test3(2);
    for (degrees, within) in [(0.0, 0.0015), (7.0, 0.0015), (30.0, 0.0032)] {
        let turned = Pose2::new(0.0, 0.0, f64::to_radians(degrees));
        let (mapper, truth, odo) = map_odometry(&laps, 1, false, |_, p| turned.compose(&p));
        let (_, drift) = mapper.calibration().turn();
        let c = mapper.calibration();
        let true_scale = path_length(&truth) / path_length(&odo);
        println!(
            "odometry turned {degrees}°: drift learnt {drift:.5} rad/m; distance ×{:.4} from {:.1} m (true ×{true_scale:.4})",
            c.scale(),
            c.metres_learnt()
        );
        assert!((drift + 0.004).abs() < within, "turned {degrees}°: {drift} rad/m");
        // Learnt from metres of segments, and most of the way from the nominal to the truth.
        assert!(c.metres_learnt() > 10.0, "turned {degrees}°: {} m", c.metres_learnt());
        assert!(
            (c.scale() - true_scale).abs() < 0.6 * (1.0 - true_scale),
            "turned {degrees}°: ×{}",
            c.scale()
        );
    }
}

/// A first lap of hall-ring comes back metres off, past the online window (1.2 m), and the
/// look-alike inside it must not win over the truth beyond it. Seed 1: at the last corner the
/// graph was 1.55 m off, and the window's match (the scan 2.4 m along the corridor it turns
/// into, 70 % of it on the map) was taken; the wide window's match, 2 cm from the truth,
/// scored more. Before: RMSE 0.58 m, the largest error 1.6 m; now 0.18 and 0.36 m.
#[test]
fn a_lap_come_back_past_the_window_closes_on_the_truth_not_its_look_alike() {
    let records = run_world("hall-ring", 870.0);
    let (mapper, truth, odo) = map_with(&records, 1, false);
    let (slam, odometry) = errors(&mapper, &truth, &odo);
    println!("hall-ring, the first 870 s: {slam:?} (odometry {odometry:?})");
    assert!(slam.max < 0.8, "{slam:?}");
    assert!(odometry.max > 3.0, "odometry alone is metres off: {odometry:?}");
}

/// Hall-ring seed 8's first lap comes back down its west corridor metres off along it, to a
/// start corner whose map is only the log's first scans: they saw that corridor's southern
/// 5.6 m. A scan a second from 0.5 s (`rfidbot map --every 1 --every-offset 0.5`): 9.4 m up
/// the corridor, the online window's fit, 5.4 m from the truth, lays the scan wholly on that
/// map, and so scores more than the truth, 2 m of which is on the map. But there 9 % of the
/// scan ends in the open, where the map's beams passed. Taken, that closure put the return
/// 5 m out along the corridor: over these 900 s 1.26 m RMSE, 3.5 m at worst (over the whole
/// log 3.1 m RMSE). A fit so contradicted is not a closure while the graph is unsure by more
/// than the window: 0.27 and 0.61 m.
#[test]
fn a_return_does_not_close_where_its_scan_ends_in_space_the_map_saw_through() {
    let config = SimConfig { seed: 8, ..SimConfig::default() };
    let records = run_world_with("hall-ring", 900.0, config);
    // The URG's 10 scans a second, one a second from 0.5 s.
    let mut scans = 0;
    let thinned: Vec<Record> = records
        .into_iter()
        .filter(|r| {
            let Message::Scan(_) = r.message else { return true };
            scans += 1;
            scans % 10 == 6
        })
        .collect();
    let (mapper, truth, odo) = map_with(&thinned, 1, false);
    let (slam, odometry) = errors(&mapper, &truth, &odo);
    println!(
        "hall-ring seed 8, the first 900 s, a scan a second: {slam:?} (odometry {odometry:?}); {:?}",
        mapper.stats()
    );
    assert!(odometry.max > 3.0, "odometry alone is metres off: {odometry:?}");
    assert!(slam.rmse < 0.5 && slam.max < 1.5, "{slam:?}");
}

/// With three times the simulated Create's drift, hall-ring's first lap comes back into its
/// first corridor 3.8 m and 7.5° off. Every search there found the same correction in the wide
/// window, half a metre along the first pass from the last, and each replaced the one held
/// before it, so none was confirmed and the corridor was mapped twice: the first 900 s 1.21 m
/// RMSE, 5.0 m at worst. A run of holds that agree is kept until it spans 4 m of the pass:
/// 0.52 and 1.7 m.
#[test]
fn a_lap_come_back_metres_off_is_confirmed_by_a_run_of_agreeing_holds() {
    let config = SimConfig { odometry: OdometryConfig::default().scaled(3.0), ..SimConfig::default() };
    let records = run_world_with("hall-ring", 900.0, config);
    let (mapper, truth, odo) = map_with(&records, 1, false);
    let (slam, odometry) = errors(&mapper, &truth, &odo);
    println!(
        "hall-ring, the first 900 s, the drift ×3: {slam:?} (odometry {odometry:?}); {:?}",
        mapper.stats()
    );
    assert!(mapper.stats().loops_wide >= 2, "confirmed: {:?}", mapper.stats());
    assert!(slam.rmse < 0.8 && slam.max < 3.0, "{slam:?}");
}

/// Given perfect odometry, matching scans along corridors must keep the distance driven: a
/// matcher drawn towards where its map is densest, ends, or is seen from farthest (a wall
/// first seen at the laser's 5.6 m limit looks nearer than it is) shrinks or stretches every
/// corridor a little with each scan. Before those were found the map ran 0.23 m short after
/// 15 m (and 4 % short along each corridor of a lap).
#[test]
fn perfect_odometry_stays_perfect_along_corridors() {
    let first = first_seconds(lap_of_seed_test3(), 60.0);
    let (mapper, truth, _) = map_with(&first, 1, true);
    let worst = mapper
        .nodes()
        .iter()
        .zip(&truth)
        .map(|(n, t)| (n.pose.x - t.1).hypot(n.pose.y - t.2))
        .fold(0.0, f64::max);
    let last = mapper.nodes().last().unwrap();
    println!(
        "perfect odometry, 60 s of corridors: worst position error {worst:.3} m, at the end {:?}",
        last.pose
    );
    assert!(worst < 0.08, "the matcher moved a perfectly predicted scan by {worst:.3} m");
}

/// The same with a SICK LMS 200's 1° beams and a scan a second, along ring-420m's bare
/// corridors: their side walls' readings lie 0.3–1 m apart from 4 m to 7 m, and a map of such dots
/// drew each scan along the corridor by its dips, a few centimetres one way or the other
/// (over the first half of the ring, 418 m: ATE 0.31 m, the path 0.23 % too long; over the
/// whole log 0.5 %). Joined where they lie on a line, up to 1 m apart, they are a wall that
/// pins nothing along it, and the prediction stands (0.14 m, +0.13 %; the dots farther out,
/// past 7 m, still pull a little: joined up to 2 m apart, 0.08 m).
#[test]
fn perfect_odometry_stays_perfect_along_bare_corridors_seen_through_wide_beams() {
    let world = World::load("ring-420m").unwrap();
    let route = world.route.clone().unwrap();
    let mut follower = RouteFollower::new(RouteConfig::default(), route.waypoints, route.is_loop, 1);
    let config = SimConfig { laser: LaserConfig::sick_lms200(), ..SimConfig::default() };
    let records = record_with(&world, &mut follower, 1200.0, config);
    // The SICK's 5 scans a second, one a second.
    let (mapper, truth, _) = added(&records, 5, true, |_, p| p, MapperOptions::default());
    let path: Vec<Stamped> = poses(&mapper);
    let (mapped, driven) = (path_length(&path), path_length(&truth));
    let (slam, _) = errors(&mapper, &truth, &truth);
    println!(
        "perfect odometry, {driven:.1} m of bare corridors a scan a second: mapped {mapped:.2} m ({:+.2} %), ATE {:.3} m",
        100.0 * (mapped / driven - 1.0),
        slam.rmse
    );
    assert!(slam.rmse < 0.2, "perfect odometry mapped {:.3} m off", slam.rmse);
    assert!((mapped / driven - 1.0).abs() < 0.002, "mapped {mapped:.2} m of {driven:.2} m");
}

/// The same along hall-ring's corridors, a URG's scan a second, the calibration off: door
/// jambs stand 25 cm out of the walls every 3–9 m, and each hid a stretch of wall beyond it
/// that the shadows at its base called seen. A nearer scan's points on that stretch were pulled
/// forward, to where the map saw the wall again: over these 209 m the path came out 0.79 % long
/// (over the whole log 0.76 %, 0.33 m ATE). The shadows thin towards a jamb's base: +0.38 %
/// (+0.25 %, 0.14 m).
#[test]
fn perfect_odometry_is_not_pulled_forward_past_door_jambs() {
    let records = run_world("hall-ring", 600.0);
    let options = MapperOptions { calibrate_odometry: false, ..MapperOptions::default() };
    let (mapper, truth, _) = added(&records, 10, true, |_, p| p, options);
    let path: Vec<Stamped> = poses(&mapper);
    let (mapped, driven) = (path_length(&path), path_length(&truth));
    println!(
        "perfect odometry, {driven:.1} m of hall-ring a scan a second: mapped {mapped:.2} m ({:+.2} %)",
        100.0 * (mapped / driven - 1.0)
    );
    assert!((mapped / driven - 1.0).abs() < 0.0055, "mapped {mapped:.2} m of {driven:.2} m");
}

/// An odometry that misses 1.2 rad of turn (a wheel slipping in a turn on the spot):
/// the match in the usual window fails, the search over headings a quarter turn either side
/// finds the turn, and the map stays right. The slip teaches the odometry's calibration
/// nothing: summed in with the rest (a temporary build), it made the turn ×1.025 and the drift
/// −3.2°/m where they are ×1.017 and −0.2°/m without it, and the map 0.19 m off.
#[test]
fn an_odometry_that_misses_a_turn_is_recovered() {
    let first = first_seconds(lap_of_seed_test3(), 90.0);
    let start = first[0].time.as_secs_f64();
    // From 20 s on, the odometry turned 1.2 rad more, about where it then was.
    let at = first
        .iter()
        .find_map(|r| match &r.message {
            Message::Odometry(o) if r.time.as_secs_f64() - start >= 20.0 => {
                Some(Pose2::new(o.pose.x, o.pose.y, 0.0))
            }
            _ => None,
        })
        .unwrap();
    let slip = at.compose(&Pose2::new(0.0, 0.0, 1.2)).compose(&at.inverse());
    let (mapper, truth, odo) =
        map_odometry(&first, 2, false, |t, p| if t < 20.0 { p } else { slip.compose(&p) });
    let (slam, dead) = errors(&mapper, &truth, &odo);
    println!(
        "odometry missing a 1.2 rad turn: SLAM ATE {:.3} m, odometry {:.3} m; {:?}",
        slam.rmse,
        dead.rmse,
        mapper.stats()
    );
    // The slip's scan fails the refinement from the prediction and is searched.
    assert!(mapper.stats().recoveries >= 1 && mapper.stats().quick_matches > 0, "{:?}", mapper.stats());
    assert!(slam.rmse < 0.1 && dead.rmse > 0.4, "SLAM {:.3} m, odometry {:.3} m", slam.rmse, dead.rmse);
    let (without, _, _) = map_odometry(&first, 2, false, |_, p| p);
    let ((turn, drift), (turn_without, drift_without)) =
        (mapper.calibration().turn(), without.calibration().turn());
    println!("slipped: ×{turn:.4}, {drift:.4} rad/m; without: ×{turn_without:.4}, {drift_without:.4} rad/m");
    assert!(
        (turn - turn_without).abs() < 0.003 && (drift - drift_without).abs() < 0.002,
        "slipped: ×{turn:.4}, {drift:.4} rad/m; without: ×{turn_without:.4}, {drift_without:.4} rad/m"
    );
}

/// The final search closes what the online one did not: here the online search is kept from
/// finding anything (no scan is far enough back for it), so only the final search can close the
/// lap, against the submaps of the lap's start.
#[test]
fn a_loop_the_online_search_missed_is_closed_at_the_end() {
    let records = lap_of_seed_test3();
    let blind = MapperOptions { loop_min_gap: usize::MAX, ..MapperOptions::default() };
    // An odometry that turns 0.1° a second more than the robot does.
    let drift = |t: f64, p: Pose2| {
        let a = 0.1f64.to_radians() * t;
        let (s, c) = a.sin_cos();
        Pose2::new(c * p.x - s * p.y, s * p.x + c * p.y, p.theta + a)
    };
    let run = |final_closures| {
        let options = MapperOptions { final_closures, ..blind.clone() };
        let (mapper, truth, odo) = map_options(&records, 2, false, drift, options);
        let (slam, _) = errors(&mapper, &truth, &odo);
        (slam, mapper.stats().clone())
    };
    let (open, open_stats) = run(false);
    let (closed, stats) = run(true);
    println!(
        "seed-test3, one lap, no online closures: ATE {:.3} m without the final search, {:.3} m with it ({} submaps, {} closures accepted, {} rejected)",
        open.rmse, closed.rmse, stats.submaps, stats.final_accepted, stats.final_rejected
    );
    assert_eq!((open_stats.loops_accepted, stats.loops_accepted), (0, 0));
    assert!(stats.final_accepted > 0 && stats.submaps > 1, "{stats:?}");
    // The submaps cut the path into stretches of at most `submap_travel`, in order.
    let (mapper, _, _) = map_options(&records, 2, false, drift, blind.clone());
    let submaps = mapper.submaps();
    assert_eq!(submaps.len(), stats.submaps);
    for pair in submaps.windows(2) {
        assert!(pair[0].travel.1 < pair[1].travel.0 && pair[0].nodes.last() < pair[1].nodes.first());
    }
    for s in &submaps {
        assert!(s.travel.1 - s.travel.0 < blind.submap_travel && s.nodes.contains(&s.anchor), "{s:?}");
        assert!(s.nodes.windows(2).all(|w| w[0] < w[1]) && s.nodes.len() <= 2 * blind.loop_map_scans + 1);
    }
    assert!(
        closed.rmse < 0.7 * open.rmse,
        "{:.3} m with the final search, {:.3} m without",
        closed.rmse,
        open.rmse
    );
}

/// A scan every 3–4 s (the sparse logs have one every 1–3 s) with the URG's 5.6 m: a
/// scan a metre or more on often looks into a corridor the map has not seen yet and fits
/// nothing where the odometry (right to a degree) puts it, while a quarter turn lays it over
/// the corridor behind. Taken for the odometry's failure (a turn it missed), that quarter turn
/// bent the maps by 90° (hospital every 3 s: 7.1 m off over 600 s; `seed-test3` every 4 s:
/// 10.7 m). A turn is now taken for a slip only where a heading error growing along the
/// interval would have left the position within the search window, and where the scan at
/// the odometry's prediction overlaps the map (crossing hall-ring's hall, a scan every 1 s
/// that sees only the far walls, turned onto the corridor behind after 0.35 m: 6.5 m off in
/// 200 s), and where the scan before does not fit the odometry's heading clearly better
/// (hall-ring at 865 s, a quarter turn with 17 % of the scan on the map at the prediction,
/// against 57 % turned: 2.2 m off at 900 s, 41 m at the end), and not at the edge of the
/// recovery's own ±90° (`seed-test3` at 568 s: a corner turned, 88° by the odometry, taken
/// for a further 92° onto the corridor behind: 1.9 m off in 600 s, 8 m in 848 s). (Hospital
/// every 3 s: 0.06 m while a scan was thinned to the first point in each cell, 0.15 m since it
/// is thinned to their mean; the failures were metres.)
#[test]
fn a_scan_into_new_space_does_not_overturn_the_odometry() {
    for (world, every, seconds, most) in
        [("hospital", 30, 200.0, 0.25), ("seed-test3", 40, 600.0, 0.15), ("hall-ring", 10, 900.0, 1.5)]
    {
        let (ate, stats) = thinned(world, seconds, every);
        assert_eq!(stats.recoveries, 0, "{world}");
        assert!(ate < most, "{world}: {ate} m");
    }
}

/// hall-ring with a scan every 2 s: entering the hall at 60 s, a scan sees mostly space the
/// map has not seen, and a part of it fits the corridor behind 0.4 m aside and 8° turned
/// (a score of 0.34, where the odometry, right to 0.2°, is out by 7 of its standard
/// deviations). Matched there, the map bent (1.5 m off in 200 s); the scan before fits this one
/// at the odometry's prediction (0.44 against 0.19), and the match is not taken.
#[test]
fn a_poor_match_far_from_the_odometry_that_the_scan_before_contradicts_is_not_taken() {
    let (ate, _) = thinned("hall-ring", 200.0, 20);
    assert!(ate < 1.0, "{ate} m");
}

/// The ATE RMSE of `seconds` of `world` mapped with every `every`th scan (the simulator's 10 a
/// second), printed with the odometry's alone and what the mapper did.
fn thinned(world: &str, seconds: f64, every: usize) -> (f64, MapperStats) {
    let records = run_world(world, seconds);
    let (mapper, truth, odo) = map_with(&records, every, false);
    let (slam, dead) = errors(&mapper, &truth, &odo);
    println!(
        "{world}, a scan every {} s: SLAM ATE {:.3} m, odometry {:.3} m; {:?}",
        every / 10,
        slam.rmse,
        dead.rmse,
        mapper.stats()
    );
    (slam.rmse, mapper.stats().clone())
}

/// A scan every 3 s in `seed-test1`: some scans see, a metre on, nothing the map has seen
/// where the odometry puts them, and a look-alike 0.7 m back; matched there, the map ran
/// 0.29 m off (the odometry 0.06). A match that finds known space only away from where the
/// odometry puts the scan, where it has next to none, keeps the odometry.
#[test]
fn a_scan_on_no_known_space_is_not_slid_onto_a_look_alike() {
    let (ate, _) = thinned("seed-test1", 45.0, 30);
    assert!(ate < 0.1, "{ate} m");
}

/// The last pass refines each key scan with a weak prior: along a corridor, which the scan
/// does not pin, or through the glass walkway, where it sees a few points, it would slide by
/// noise, neighbouring scans a little apart each (here scans 2 s apart, as the Intel logs').
/// Refinements that pin a direction poorly, relatively or absolutely, are left out: the
/// relative error over 1 m fell (0.0139 → 0.0128 m) where it grew by two thirds (0.0235;
/// 0.0190 with the relative gate alone). Since a scan is thinned to the mean of each cell's
/// points (not the first), the last pass no longer improves this run (0.0149 → 0.0162 m), but
/// it must not make it worse by more than a tenth.
#[test]
fn the_last_pass_leaves_corridor_scans_where_the_odometry_holds_them() {
    let records = first_seconds(lap_of_seed_test3(), 300.0);
    let relative = |polish: bool| {
        let options = MapperOptions { polish, ..MapperOptions::default() };
        let (mapper, truth, _) = map_options(&records, 20, false, |_, p| p, options);
        (
            rfidbot_slam::eval::relative_error(&truth, &poses(&mapper), 0.001, 1.0).unwrap().trans.mean,
            mapper.stats().polished,
        )
    };
    let ((plain, _), (polished, refined)) = (relative(false), relative(true));
    println!("relative error over 1 m: {plain:.4} m, {polished:.4} m with the last pass ({refined} refined)");
    assert!(refined > 0);
    assert!(polished < 1.1 * plain, "{plain} m without, {polished} m with the last pass");
}

/// Along a corridor the match of a scan a second apart mostly repeats the prediction, even
/// where the Hessian feels a door jamb: an interval teaches the distance calibration only
/// where the search could tell how far along the scan lies. Taught by the others, it learnt
/// from itself and wandered (here ×1.028 where the truth is ×0.991).
#[test]
fn a_corridor_a_scan_a_second_does_not_teach_the_distance_calibration_its_own_prediction() {
    let (learnt, true_scale, metres) = hall_ring_distance_scale(600.0, 10);
    println!(
        "hall-ring, a scan every second: distance ×{learnt:.4} learnt from {metres:.1} m, ×{true_scale:.4} true"
    );
    assert!((learnt - true_scale).abs() < 0.01, "×{learnt:.4} learnt, ×{true_scale:.4} true");
}

/// The distance scale learnt from `seconds` of hall-ring mapped with every `every`th scan,
/// the true one (the true path's length over the odometry's), and the metres it was learnt from.
fn hall_ring_distance_scale(seconds: f64, every: usize) -> (f64, f64, f64) {
    let records = run_world("hall-ring", seconds);
    let (mapper, truth, odo) = map_with(&records, every, false);
    let c = mapper.calibration();
    (c.scale(), path_length(&truth) / path_length(&odo), c.metres_learnt())
}

/// A scan every 3 s through hall-ring's corridors with the URG's 5.6 m: each scan sees mostly
/// what the map has not, and where less than half of it lies on known space the match is drawn
/// back towards the map. Those intervals do not teach the distance calibration; taught by
/// them it learnt ×0.962–0.986 where the truth is ×0.990 (`rfidbot map --every 3`, seeds
/// 1–8), and every stretch the odometry alone measured (the hall's 40 m) came out short. Two
/// laps here: ×0.9702 learnt before, ×0.9856 now, ×0.9893 true.
#[test]
fn a_scan_mostly_beyond_the_map_does_not_teach_the_distance_calibration() {
    let (learnt, true_scale, metres) = hall_ring_distance_scale(1600.0, 30);
    println!(
        "hall-ring, a scan every 3 s: distance ×{learnt:.4} learnt from {metres:.1} m, ×{true_scale:.4} true"
    );
    assert!(metres > 5.0, "learnt from {metres:.1} m only");
    assert!((learnt - true_scale).abs() < 0.006, "×{learnt:.4} learnt, ×{true_scale:.4} true");
}

/// `seed-test3`'s north corridor is 9 m of glass both sides, which the laser sees through: in
/// the middle of it a scan has too few points to match, and its interval is the odometry's
/// alone. Held there as surely as the odometry model says (the odometry's share of a matched
/// interval), the stretch stays where the odometry puts it between the walls at either end; held
/// by a few decimetres a scan, the closures pulled it along the corridor: 0.13 m on every lap
/// of the six (`rfidbot map`: ATE RMSE 0.043 → 0.024 m on seed 1, max 0.141 → 0.076 m). Two
/// laps here: 0.031 m, max 0.098 m before; 0.022 m, max 0.075 m now.
#[test]
fn a_stretch_the_laser_cannot_see_is_held_by_the_odometry() {
    let laps = laps_of_seed_test3(2);
    let (mapper, truth, odo) = map(&laps);
    let (slam, _) = errors(&mapper, &truth, &odo);
    let stats = mapper.stats();
    println!(
        "seed-test3, two laps: ATE {:.4} m, max {:.4} m; {} scans too sparse to match, {} weak matches",
        slam.rmse, slam.max, stats.unmeasured, stats.weak_matches
    );
    assert!(stats.unmeasured > 50, "{stats:?}");
    assert!(slam.rmse < 0.027 && slam.max < 0.087, "ATE {:.4} m, max {:.4} m", slam.rmse, slam.max);
}
