use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use rfidbot_logs::Format;
use rfidbot_msgs::{Message, Pose2, Record, Time, topics};
use rfidbot_slam::eval;
use rfidbot_slam::{Mapper, MapperOptions};

use crate::input::{ReadArgs, poses_on, read_topics, stamped};

/// Build a map from a log's laser scans and odometry: SLAM with loop closure.
///
/// Writes DIR/map.pgm + DIR/map.yaml (ROS map_server, trinary), DIR/trajectory.tum (the
/// optimised pose of every scan at its time), DIR/map.png (a preview with the trajectory) and
/// prints a summary. Reads MCAP from rfidbot runs, Player logs and CARMEN logs.
///
/// Examples:
///   rfidbot map ../shared/datasets/intel/intel-drift.clf.gz -o intel/
///   rfidbot map run.mcap -o map/ --resolution 0.05
#[derive(Args, Debug)]
#[command(verbatim_doc_comment)]
pub struct MapArgs {
    /// The log
    log: PathBuf,
    /// The folder to write into (created if missing)
    #[arg(short, long, value_name = "DIR")]
    output: PathBuf,
    /// Cell size of the map written (map.pgm), metres. The scans are matched on cells of
    /// --match-resolution whatever this is, so a finer or coarser map keeps the trajectory
    #[arg(long, default_value_t = 0.05)]
    resolution: f64,
    /// Cell size of the likelihood fields the scans are matched on, metres. 0.05 suits the
    /// default --sigma; finer or coarser cells match worse on every log measured (the
    /// trajectory's errors at 0.03 and 0.1: docs/BENCHMARKS.md)
    #[arg(long, default_value_t = 0.05)]
    match_resolution: f64,
    /// The laser's distance ahead of the robot's centre, metres (default: the log's
    /// base_link → laser transform, or a CARMEN log's robot_frontlaser_offset PARAMs; else
    /// the mount its scans' laser poses agree on, as CARMEN logs record them beside the
    /// odometry; else 0. The summary says which)
    #[arg(long)]
    laser_x: Option<f64>,
    /// Readings beyond this are not used, metres
    #[arg(long, default_value_t = 25.0)]
    max_range: f64,
    /// Scans in the local map each scan is matched against
    #[arg(long, default_value_t = 15)]
    local_scans: usize,
    /// Score (0–1) a loop closure's match needs
    #[arg(long, default_value_t = 0.55)]
    loop_score: f64,
    /// Spread of the likelihood field scans are matched on, metres: how far from a wall a
    /// reading still counts as on it. Smaller is sharper and needs the search to land nearer
    /// (the Intel logs map best at 0.045–0.05, the simulated URG worlds at 0.07: see
    /// docs/BENCHMARKS.md)
    #[arg(long, default_value_t = 0.07)]
    sigma: f64,
    /// Trust the odometry as it is: do not learn its distance scale, turn scale and drift
    /// from the stretches where the scans measure the motion (learnt, they correct the
    /// prediction where the scans cannot: featureless or glass-walled corridors)
    #[arg(long)]
    no_odometry_calibration: bool,
    /// Refine each match against the odometry as surely as it has proved to predict where the
    /// scans measured the motion (learnt, at most 3 times surer or looser), not as its fixed
    /// noise model says (10 % of the distance and of the turn). With --sigma 0.05 the real
    /// Intel logs and the simulated URG worlds map better, the long SICK loops a little worse
    /// (docs/BENCHMARKS.md)
    #[arg(long)]
    learn_odometry_noise: bool,
    /// Skip the final search: when the log ends, every key scan half a metre apart is matched
    /// against the submaps (8 m stretches of path) of the other passes near it, and the
    /// closures found are added before the last optimisation (on by default: it finds the
    /// closures the online search, one wide search at a time while the map was still bent,
    /// missed)
    #[arg(long)]
    no_final_closures: bool,
    /// A last pass once the graph is final: every key scan refined against its 4 neighbours
    /// each side (the scans after it too) at their optimised poses, where the scan pins every
    /// direction; twice, the second round against the first's poses. Better on the Intel logs
    /// (0.059 → 0.053 m over the relations); on dense logs, and on sparse ones of long
    /// corridors, neighbouring scans jitter (the relative error over 1 m of travel up by a
    /// tenth to a third), and it costs two fields per key scan: twice as long on the Intel
    /// logs on one core, 1.5 times on two (docs/BENCHMARKS.md)
    #[arg(long)]
    polish: bool,
    /// Also write DIR/timings.csv: the wall time each scan took, with the graph's size then
    /// (the curve of time per scan as the graph grows)
    #[arg(long)]
    timings: bool,
    /// Threads for the end of the log (the final search, submap by submap, and --polish, a
    /// block of scans at a time); the scans themselves are matched in order on one. Default:
    /// one for every core. The map and trajectory are the same, byte for byte, for any number
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u16).range(1..))]
    threads: Option<u16>,
    /// Map only one scan every SECONDS of log time: the first of each SECONDS, counted from
    /// the log's first scan (a 10 Hz log's every 10·SECONDS-th scan; the odometry of the
    /// scans left out is joined up into each interval). A dense log mapped as a sparse one,
    /// as the benchmark logs are (a scan every 1–3 s), or a long one faster. Default: every
    /// scan
    #[arg(long, value_name = "SECONDS")]
    every: Option<f64>,
    /// With --every: count the intervals from this many seconds after the log's first scan
    /// (--every 2 --every-offset 1 takes the scans between those --every 2 takes)
    #[arg(long, value_name = "SECONDS", default_value_t = 0.0, requires = "every")]
    every_offset: f64,
    /// No progress bar
    #[arg(long, short)]
    quiet: bool,
    #[command(flatten)]
    read: ReadArgs,
}

/// Of `scans` (in recorded order, each with its time), those kept when only one every `every`
/// seconds is mapped: the first of each `every` seconds of log time, counted from `offset`
/// seconds after the first scan's time (so a 10 Hz log's every 20th scan at `every` 2, not
/// one every 2.1 s as "at least 2 s after the last kept" would give, whose 1.99 s intervals
/// are just short). A clock stepping back to an earlier slot keeps the scan it stepped back
/// to and counts on from there: a clock stepping back by an hour does not drop an hour.
pub fn one_every<S>(scans: Vec<S>, time: impl Fn(&S) -> Time, every: f64, offset: f64) -> Vec<S> {
    let Some(start) = scans.first().map(&time) else { return scans };
    let mut last: Option<f64> = None;
    scans
        .into_iter()
        .filter(|s| {
            let since = time(s).secs_since(start) - offset;
            if last.is_none() && since < 0.0 {
                return false;
            }
            let slot = (since / every).floor();
            let keep = last != Some(slot);
            last = Some(slot);
            keep
        })
        .collect()
}

/// The scans of a log, in the order it recorded them, with the odometry pose at each (the
/// scan's own, or the log's odometry interpolated at its time).
///
/// The recorded order, not the time order: a logger's clock can step back (the Intel logs'
/// laser times do, by up to 0.9 s, four times in 910 scans), and the scans and their own
/// odometry still came in the order they were taken; sorted by time, the robot would be
/// made to turn back and forth.
pub fn scans_with_odometry(records: &[Record]) -> Vec<(Time, Pose2, rfidbot_msgs::LaserScan)> {
    let mut odom: Vec<(Time, Pose2)> = records
        .iter()
        .filter(|r| r.topic == topics::ODOM)
        .filter_map(|r| if let Message::Odometry(o) = &r.message { Some((r.time, o.pose)) } else { None })
        .collect();
    odom.sort_by_key(|(t, _)| *t);
    let at = |t: Time| -> Option<Pose2> {
        let i = odom.partition_point(|(ot, _)| *ot < t);
        match (i.checked_sub(1).map(|j| odom[j]), odom.get(i).copied()) {
            // At an odometry record's own time, its pose as it is (not a + 1·(b − a)).
            (_, Some((tb, b))) if tb == t => Some(b),
            (Some((ta, a)), Some((tb, b))) => {
                let f = if tb == ta { 0.0 } else { t.secs_since(ta) / tb.secs_since(ta) };
                let dth = rfidbot_msgs::normalize_angle(b.theta - a.theta);
                Some(Pose2::new(
                    a.x + f * (b.x - a.x),
                    a.y + f * (b.y - a.y),
                    rfidbot_msgs::normalize_angle(a.theta + f * dth),
                ))
            }
            (Some((_, a)), None) => Some(a),
            (None, Some((_, b))) => Some(b),
            (None, None) => None,
        }
    };
    records
        .iter()
        .filter(|r| r.topic == topics::SCAN)
        .filter_map(|r| match &r.message {
            Message::Scan(s) => s.odom.or_else(|| at(r.time)).map(|o| (r.time, o, s.clone())),
            _ => None,
        })
        .collect()
}

impl MapArgs {
    pub fn run(self) -> Result<()> {
        match self.threads {
            Some(n) => rayon::ThreadPoolBuilder::new()
                .num_threads(usize::from(n))
                .build()
                .context("cannot start the threads")?
                .install(|| self.map()),
            None => self.map(),
        }
    }

    fn map(self) -> Result<()> {
        if !(self.resolution > 0.005 && self.resolution < 1.0) {
            bail!("--resolution must be between 0.005 and 1 m");
        }
        if !(self.match_resolution > 0.005 && self.match_resolution < 1.0) {
            bail!("--match-resolution must be between 0.005 and 1 m");
        }
        if !(self.sigma > 0.005 && self.sigma < 1.0) {
            bail!("--sigma must be between 0.005 and 1 m");
        }
        if self.every.is_some_and(|e| !(e.is_finite() && e > 0.0)) {
            bail!("--every must be a number of seconds over 0");
        }
        if !(self.every_offset.is_finite() && self.every_offset >= 0.0) {
            bail!("--every-offset must be a number of seconds, 0 or more");
        }
        // The scans, the odometry at their times, and the laser's mount.
        let records = super::map_input::read_for_mapping(&self.log, &self.read)?;
        let (laser, mount_source) = laser_mount(self.laser_x, &records);
        let scans = scans_with_odometry(&records);
        drop(records); // the scans have what is needed of them (a long log holds millions)
        if scans.is_empty() {
            bail!("{} has no laser scans with odometry to map", self.log.display());
        }
        let scans = match self.every {
            Some(every) => {
                let all = scans.len();
                let kept = one_every(scans, |s| s.0, every, self.every_offset);
                if kept.is_empty() {
                    bail!(
                        "{} has no laser scans {} s or more after its first (--every-offset)",
                        self.log.display(),
                        self.every_offset
                    );
                }
                println!("kept {} of {all} scans, one every {every} s", kept.len());
                kept
            }
            None => scans,
        };
        let (first, last) = (scans.iter().map(|s| s.0).min(), scans.iter().map(|s| s.0).max());
        let options = MapperOptions {
            resolution: self.match_resolution,
            laser,
            max_range: self.max_range,
            local_scans: self.local_scans.max(1),
            loop_score: self.loop_score,
            calibrate_odometry: !self.no_odometry_calibration,
            learn_odometry_noise: self.learn_odometry_noise,
            final_closures: !self.no_final_closures,
            polish: self.polish,
            sigma: self.sigma,
            ..MapperOptions::default()
        };
        let mut mapper = Mapper::new(options);
        let bar = if self.quiet { ProgressBar::hidden() } else { ProgressBar::new(scans.len() as u64) };
        bar.set_style(
            ProgressStyle::with_template("{spinner} mapping [{bar:30}] {pos}/{len} scans ({eta} left)")
                .expect("a valid template")
                .progress_chars("=> "),
        );
        let started = Instant::now();
        let mut timings = String::from("scan,seconds,nodes,edges,loops_accepted\n");
        // Each scan is dropped once the mapper has its own copy.
        for (k, (t, odom, scan)) in scans.into_iter().enumerate() {
            let before = Instant::now();
            mapper.add(t, odom, &scan);
            if self.timings {
                let s = mapper.stats();
                timings.push_str(&format!(
                    "{k},{:.6},{},{},{}\n",
                    before.elapsed().as_secs_f64(),
                    mapper.nodes().len(),
                    mapper.edge_count(),
                    s.loops_accepted
                ));
            }
            bar.inc(1);
        }
        // The final search and optimisation take a while on long logs: say so.
        bar.set_style(ProgressStyle::with_template("{spinner} {msg}").expect("a valid template"));
        let mut doing = String::from(if mapper.options().final_closures {
            "searching the submaps of other passes for closures, optimising the graph"
        } else {
            "optimising the graph"
        });
        if mapper.options().polish {
            doing.push_str(", refining each key scan");
        }
        bar.set_message(doing);
        bar.enable_steady_tick(std::time::Duration::from_millis(120));
        mapper.finish();
        bar.finish_and_clear();
        let elapsed = started.elapsed().as_secs_f64();
        std::fs::create_dir_all(&self.output)
            .with_context(|| format!("cannot create {}", self.output.display()))?;
        let map = rfidbot_slam::occupancy::render(&mapper, self.resolution);
        map.save(&self.output, "map")?;
        let mut tum = String::from("# timestamp x y z qx qy qz qw\n");
        // In time order (the scans were mapped in the order they were recorded).
        let mut nodes: Vec<&rfidbot_slam::mapper::Node> = mapper.nodes().iter().collect();
        nodes.sort_by_key(|n| n.time);
        for n in nodes {
            let [qx, qy, qz, qw] = n.pose.quaternion();
            tum.push_str(&format!("{} {} {} 0 {qx} {qy} {qz} {qw}\n", n.time.decimal(6), n.pose.x, n.pose.y));
        }
        let tum_path = self.output.join("trajectory.tum");
        std::fs::write(&tum_path, tum).with_context(|| format!("cannot write {}", tum_path.display()))?;
        preview(&map, mapper.nodes().iter().map(|n| n.pose), &self.output.join("map.png"))?;
        if self.timings {
            let path = self.output.join("timings.csv");
            std::fs::write(&path, timings).with_context(|| format!("cannot write {}", path.display()))?;
        }
        let s = mapper.stats();
        let span = first.zip(last).map_or(0.0, |(a, b)| b.secs_since(a));
        println!(
            "mapped {} scans ({} key scans, {} matched without a search, {:.0} s of log) in {elapsed:.2} s ({:.0}× real time): {} loop closures accepted ({} agreeing with the graph, {} found in a wide window and confirmed, {} across a corridor only, {} withdrawn when a confirmed one put their scans elsewhere), {} rejected, {} weak matches, {} scans with too few points to match (the odometry's alone), {} odometry failures recovered; map {}×{} cells of {} m",
            s.scans,
            s.key_scans,
            s.quick_matches,
            span,
            span / elapsed.max(1e-9),
            s.loops_accepted,
            s.loops_settled,
            s.loops_wide,
            s.loops_across,
            s.loops_withdrawn,
            s.loops_rejected,
            s.weak_matches,
            s.unmeasured,
            s.recoveries,
            map.geometry.width,
            map.geometry.height,
            map.geometry.resolution
        );
        if s.odometry_jumps > 0 {
            println!(
                "warning: {} odometry readings were not numbers or jumped over {} m between two scans: taken as no motion",
                s.odometry_jumps,
                mapper.options().odometry_jump
            );
        }
        if s.unmeasured * 10 > s.scans {
            println!(
                "warning: {} of {} scans ({:.0} %) had too few points to match and were placed by the odometry alone: the laser sees little here (open space, glass), or --max-range {} m is too short for the building",
                s.unmeasured,
                s.scans,
                100.0 * s.unmeasured as f64 / s.scans.max(1) as f64,
                mapper.options().max_range
            );
        }
        if mapper.options().final_closures {
            println!(
                "final search against {} submaps: {} closures accepted, {} rejected",
                s.submaps, s.final_accepted, s.final_rejected
            );
        }
        if mapper.options().polish {
            println!(
                "last pass: {} key scans refined against their neighbours (the last of {} rounds)",
                s.polished,
                mapper.options().polish_rounds
            );
        }
        if mapper.options().calibrate_odometry {
            let c = mapper.calibration();
            let (turn, drift) = c.turn();
            let left_out = c.metres_left_out();
            let left_out = if left_out > 1e-9 {
                format!("; {left_out:.1} m more left out as disagreeing with the rest")
            } else {
                String::new()
            };
            println!(
                "odometry as measured by the scans: distance ×{:.4}, turns ×{:.4}, {:+.2}°/m of drift ({:.0} m and {:.0}° of segments{left_out})",
                c.scale(),
                turn,
                drift.to_degrees(),
                c.metres_learnt(),
                c.radians_learnt().to_degrees()
            );
        }
        if mapper.options().learn_odometry_noise {
            let (distance, turn) = mapper.odometry_noise().factors();
            println!(
                "odometry held {distance:.2}× (distance) and {turn:.2}× (turns) as surely as its noise model says, as it predicted where the scans measured the motion"
            );
        }
        println!(
            "laser at x {:.3} m, y {:.3} m, {:.1}° on the robot ({mount_source})",
            laser.x,
            laser.y,
            laser.theta.to_degrees()
        );
        println!("wrote map.pgm, map.yaml, map.png and trajectory.tum to {}", self.output.display());
        Ok(())
    }
}

/// Where the laser sits on the robot, and how that was found: `--laser-x` (straight ahead);
/// else the log's base_link → laser transform; else the scans' own laser poses, where the log
/// records them beside the odometry (CARMEN's `FLASER` and `ROBOTLASER1` do) and nearly all
/// of them agree on one mount; else the robot's centre.
fn laser_mount(laser_x: Option<f64>, records: &[Record]) -> (Pose2, &'static str) {
    if let Some(x) = laser_x {
        return (Pose2::new(x, 0.0, 0.0), "--laser-x");
    }
    if let Some(mount) = rfidbot_logs::laser_mount(records) {
        return (mount, "the log's base_link → laser transform");
    }
    let offsets: Vec<Pose2> = records
        .iter()
        .filter(|r| r.topic == topics::SCAN)
        .filter_map(|r| match &r.message {
            Message::Scan(s) => s.odom.zip(s.pose).map(|(odom, laser)| odom.between(&laser)),
            _ => None,
        })
        .collect();
    match agreed_mount(&offsets) {
        Some(mount) => (mount, "the scans' laser poses in the log"),
        None => (Pose2::default(), "at the centre: the log does not say"),
    }
}

/// The mount the laser poses' offsets from the odometry agree on: their median, when at least
/// 95 % of them lie within 1 cm and 0.01 rad of it (a log whose laser poses are zeros, or
/// corrected poses beside raw odometry, agrees on nothing).
fn agreed_mount(offsets: &[Pose2]) -> Option<Pose2> {
    let finite = |p: &&Pose2| p.x.is_finite() && p.y.is_finite() && p.theta.is_finite();
    let offsets: Vec<Pose2> = offsets.iter().filter(finite).copied().collect();
    if offsets.is_empty() {
        return None;
    }
    let median = |f: fn(&Pose2) -> f64| {
        let mut v: Vec<f64> = offsets.iter().map(f).collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let mount = Pose2::new(median(|p| p.x), median(|p| p.y), median(|p| p.theta));
    let agree = offsets
        .iter()
        .filter(|p| {
            (p.x - mount.x).hypot(p.y - mount.y) <= 0.01
                && rfidbot_msgs::normalize_angle(p.theta - mount.theta).abs() <= 0.01
        })
        .count();
    (agree * 100 >= offsets.len() * 95).then_some(mount)
}

/// A PNG of the map with the trajectory in red.
fn preview(
    map: &rfidbot_gridmap::OccupancyMap,
    poses: impl Iterator<Item = Pose2>,
    path: &std::path::Path,
) -> Result<()> {
    let g = map.geometry;
    let grey = map.to_grey();
    let mut img = image::RgbImage::new(g.width as u32, g.height as u32);
    for (i, v) in grey.iter().enumerate() {
        img.put_pixel((i % g.width) as u32, (i / g.width) as u32, image::Rgb([*v, *v, *v]));
    }
    for p in poses {
        if let Some((c, r)) = g.cell_of(p.x, p.y) {
            img.put_pixel(c as u32, (g.height - 1 - r) as u32, image::Rgb([220, 30, 30]));
        }
    }
    img.save(path).with_context(|| format!("cannot write {}", path.display()))
}

/// AutoQuantize a map_server PGM (the report's filter for AMCL): pixels brighter than the mean
/// of the non-background pixels become white.
///
/// Example:
///   rfidbot quantize map/map.pgm -o map/map-quantized.pgm
#[derive(Args, Debug)]
#[command(verbatim_doc_comment)]
pub struct QuantizeArgs {
    /// The PGM map
    map: PathBuf,
    /// The PGM to write
    #[arg(short, long, value_name = "FILE")]
    output: PathBuf,
}

impl QuantizeArgs {
    pub fn run(self) -> Result<()> {
        let img = image::open(&self.map)
            .with_context(|| format!("cannot read {}", self.map.display()))?
            .into_luma8();
        let (w, h) = img.dimensions();
        let mut px = img.into_raw();
        let (background, threshold) = rfidbot_slam::quantize::auto_quantize(&mut px);
        let mut pgm = format!("P5\n{w} {h}\n255\n").into_bytes();
        pgm.extend(px);
        std::fs::write(&self.output, pgm)
            .with_context(|| format!("cannot write {}", self.output.display()))?;
        println!("background {background}, threshold {threshold:.1}: wrote {}", self.output.display());
        Ok(())
    }
}

/// Score trajectories.
#[derive(Subcommand, Debug)]
pub enum EvalCommand {
    Relations(EvalRelationsArgs),
    Truth(EvalTruthArgs),
}

impl EvalCommand {
    pub fn run(self) -> Result<()> {
        match self {
            EvalCommand::Relations(a) => a.run(),
            EvalCommand::Truth(a) => a.run(),
        }
    }
}

/// The Kümmerle et al. 2009 relations metric of a TUM trajectory (the numbers of
/// tools/relations_metric.py).
///
/// Example:
///   rfidbot eval relations ../shared/datasets/intel/intel.relations intel/trajectory.tum
#[derive(Args, Debug)]
#[command(verbatim_doc_comment)]
pub struct EvalRelationsArgs {
    /// The relations file (t1 t2 x y z roll pitch yaw)
    relations: PathBuf,
    /// The trajectory (TUM)
    trajectory: PathBuf,
    /// Largest time difference between a relation's time and a pose, seconds
    #[arg(long, default_value_t = 0.005)]
    tolerance: f64,
    /// Print JSON
    #[arg(long)]
    json: bool,
}

impl EvalRelationsArgs {
    pub fn run(self) -> Result<()> {
        let read =
            |p: &PathBuf| std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()));
        let rels = eval::parse_relations(&self.relations.display().to_string(), &read(&self.relations)?)
            .map_err(anyhow::Error::msg)?;
        let traj = eval::parse_tum(&self.trajectory.display().to_string(), &read(&self.trajectory)?)
            .map_err(anyhow::Error::msg)?;
        let r = eval::relations(&rels, &traj, self.tolerance);
        if self.json {
            let u = &r.unambiguous;
            let v = serde_json::json!({
                "relations_total": r.total,
                "relations_matched": r.matched,
                "abs_trans_m": mean_std_json(r.trans),
                "sqr_trans_m2": mean_std_json(r.trans_sq),
                "abs_rot_deg": mean_std_json(r.rot),
                "sqr_rot_deg2": mean_std_json(r.rot_sq),
                "epsilon": r.epsilon,
                "unambiguous": {
                    "relations_matched": u.matched,
                    "abs_trans_m": mean_std_json(u.trans),
                    "abs_rot_deg": mean_std_json(u.rot),
                },
            });
            println!("{}", serde_json::to_string_pretty(&v)?);
        } else {
            println!("relations matched: {}/{} (tolerance {} s)", r.matched, r.total, self.tolerance);
            println!("translational error: {:.4} +- {:.4} m", r.trans.mean, r.trans.std);
            println!("rotational error:    {:.4} +- {:.4} deg", r.rot.mean, r.rot.std);
            println!("squared translation: {:.5} +- {:.5} m^2", r.trans_sq.mean, r.trans_sq.std);
            println!("squared rotation:    {:.4} +- {:.4} deg^2", r.rot_sq.mean, r.rot_sq.std);
            let u = &r.unambiguous;
            println!(
                "unambiguous: {} of the {} have no other relation time within {} s of either end (a pose there could be either): {:.4} +- {:.4} m, {:.4} +- {:.4} deg",
                u.matched,
                r.matched,
                2.0 * self.tolerance,
                u.trans.mean,
                u.trans.std,
                u.rot.mean,
                u.rot.std
            );
        }
        if r.matched == 0 {
            bail!("no relation matched a pose of {} within {} s", self.trajectory.display(), self.tolerance);
        }
        Ok(())
    }
}

/// A mean ± standard deviation as JSON (`mean`, `std`).
fn mean_std_json(m: eval::MeanStd) -> serde_json::Value {
    serde_json::json!({"mean": m.mean, "std": m.std})
}

/// The absolute trajectory error against a simulated run's ground truth, after the best rigid
/// alignment: RMSE and max; the relative error over 1 m and 10 m of true travel (the relations
/// metric, each pose related to the first that far on), which tells a trajectory jittering
/// from scan to scan from one merely bent; and the path's length, stretch by stretch (3 m
/// chords of the true path in both), which tells a map shrunk or stretched along the way; and
/// the corners: the turn between consecutive straight legs (2 m or more, the true heading
/// within 3°) that turn 30° or more, the estimate's against the truth's (a line fitted to each
/// leg in both), which tells corridors meeting at the wrong angle (`seed-test3`'s target:
/// its corners within 1°).
///
/// The ground truth is a log's /ground_truth/pose, or a TUM trajectory (motion capture, a
/// survey, a run's truth converted: `rfidbot convert run.mcap truth.tum --pose-topic
/// /ground_truth/pose`), as evo reads one.
///
/// Examples:
///   rfidbot eval truth loop.mcap map/trajectory.tum
///   rfidbot eval truth truth.tum map/trajectory.tum
#[derive(Args, Debug)]
#[command(verbatim_doc_comment)]
pub struct EvalTruthArgs {
    /// A log with /ground_truth/pose (from `rfidbot sim` or `rfidbot run --sim`), or a TUM
    /// trajectory that is the ground truth itself
    log: PathBuf,
    /// The trajectory (TUM)
    trajectory: PathBuf,
    /// Largest time difference between poses compared, seconds
    #[arg(long, default_value_t = 0.02)]
    tolerance: f64,
    /// Print JSON (the same figures, unrounded; a figure that cannot be measured is null)
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    read: ReadArgs,
}

/// The stretches of path `eval truth` measures the path's length over, metres.
const PATH_STRETCH: f64 = 3.0;

/// The travel `eval truth`'s relative errors are over, metres.
const RELATIVE_TRAVEL: [f64; 2] = [1.0, 10.0];

impl EvalTruthArgs {
    pub fn run(self) -> Result<()> {
        let (log, format) =
            read_topics(&self.log, &self.read, &[topics::GROUND_TRUTH_POSE, topics::LOCALIZATION_POSE])?;
        // A TUM file's poses (read onto /localization/pose) are the truth itself.
        let (topic, what) = if format == Format::Tum {
            (topics::LOCALIZATION_POSE, "poses")
        } else {
            (topics::GROUND_TRUTH_POSE, "/ground_truth/pose")
        };
        let truth = stamped(&poses_on(&log.records, topic));
        if truth.is_empty() {
            bail!("{} has no {what}", self.log.display());
        }
        let text = std::fs::read_to_string(&self.trajectory)
            .with_context(|| format!("cannot read {}", self.trajectory.display()))?;
        let est =
            eval::parse_tum(&self.trajectory.display().to_string(), &text).map_err(anyhow::Error::msg)?;
        let Some(e) = eval::absolute_error(&truth, &est, self.tolerance) else {
            bail!("fewer than two poses of {} match the ground truth in time", self.trajectory.display());
        };
        let relative: Vec<(f64, eval::RelationsScore)> = RELATIVE_TRAVEL
            .iter()
            .filter_map(|&d| eval::relative_error(&truth, &est, self.tolerance, d).map(|r| (d, r)))
            .collect();
        let path = eval::path_scale(&truth, &est, self.tolerance, PATH_STRETCH);
        let corners = eval::corner_turns(&truth, &est, self.tolerance);
        if self.json {
            let v = serde_json::json!({
                "poses_matched": e.matched,
                "ate": {"rmse_m": e.rmse, "max_m": e.max, "heading_mean_deg": e.heading_mean_deg},
                "relative": relative.iter().map(|(d, r)| serde_json::json!({
                    "travel_m": d,
                    "pairs": r.matched,
                    "trans_m": mean_std_json(r.trans),
                    "rot_deg": mean_std_json(r.rot),
                })).collect::<Vec<_>>(),
                "path": path.map(|p| serde_json::json!({
                    "stretch_m": PATH_STRETCH, "stretches": p.stretches,
                    "estimate_m": p.estimate_metres, "truth_m": p.truth_metres, "ratio": p.ratio()
                })),
                "corners": corners.map(|c| serde_json::json!({
                    "corners": c.corners, "max_error_deg": c.max_error_deg, "mean_error_deg": c.mean_error_deg
                })),
            });
            println!("{}", serde_json::to_string_pretty(&v)?);
            return Ok(());
        }
        println!("poses matched: {}", e.matched);
        println!(
            "ATE RMSE {:.4} m, max {:.4} m, mean heading error {:.3} deg",
            e.rmse, e.max, e.heading_mean_deg
        );
        for (distance, r) in &relative {
            println!(
                "relative error over {distance} m of travel: {:.4} +- {:.4} m, {:.3} +- {:.3} deg ({} pairs)",
                r.trans.mean, r.trans.std, r.rot.mean, r.rot.std, r.matched
            );
        }
        if let Some(p) = path {
            let percent = 100.0 * (p.ratio() - 1.0);
            // As printed: within ±0.005 % it is as long.
            let how = if percent <= -0.005 {
                "shrunk along the way"
            } else if percent >= 0.005 {
                "stretched along the way"
            } else {
                "as long as the truth"
            };
            println!(
                "path length: {} stretches of {PATH_STRETCH} m, {:.3} m against the truth's {:.3} m ({percent:+.2} %: {how})",
                p.stretches, p.estimate_metres, p.truth_metres,
            );
        }
        if let Some(c) = corners {
            println!(
                "corners: {} (turns of 30° or more between straight legs): the estimate's within {:.3}° of the truth's, mean {:.3}°",
                c.corners, c.max_error_deg, c.mean_error_deg
            );
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rfidbot_msgs::{LaserScan, Odometry};

    fn scan(odom: Option<Pose2>) -> Message {
        Message::Scan(LaserScan { ranges: vec![1.0; 5], odom, ..LaserScan::default() })
    }

    #[test]
    fn scans_keep_the_recorded_order_when_the_clock_steps_back() {
        let t = Time::from_secs_f64;
        // The second scan's time is before the first's (a logger's clock stepping back): it
        // still comes second, with its own odometry.
        let records = vec![
            Record::new(t(10.0), topics::SCAN, scan(Some(Pose2::new(1.0, 0.0, 0.5)))),
            Record::new(t(9.9), topics::SCAN, scan(Some(Pose2::new(1.1, 0.0, 1.0)))),
            Record::new(t(10.2), topics::SCAN, scan(Some(Pose2::new(1.2, 0.0, 1.5)))),
        ];
        let got: Vec<(Time, Pose2)> =
            scans_with_odometry(&records).iter().map(|(t, o, _)| (*t, *o)).collect();
        assert_eq!(
            got,
            vec![
                (t(10.0), Pose2::new(1.0, 0.0, 0.5)),
                (t(9.9), Pose2::new(1.1, 0.0, 1.0)),
                (t(10.2), Pose2::new(1.2, 0.0, 1.5)),
            ]
        );
        // Scans without odometry of their own take the odometry topic's, interpolated at their
        // time, whatever order that topic was recorded in.
        let odom =
            |x: f64| Message::Odometry(Odometry { pose: Pose2::new(x, 0.0, 0.0), ..Odometry::default() });
        let records = vec![
            Record::new(t(2.0), topics::ODOM, odom(2.0)),
            Record::new(t(1.0), topics::ODOM, odom(1.0)),
            Record::new(t(1.5), topics::SCAN, scan(None)),
            Record::new(t(1.25), topics::SCAN, scan(None)),
        ];
        let xs: Vec<f64> = scans_with_odometry(&records).iter().map(|(_, o, _)| o.x).collect();
        assert_eq!(xs, vec![1.5, 1.25]);
    }

    #[test]
    fn one_every_keeps_the_first_scan_of_each_interval_from_the_offset_and_where_the_clock_steps_back() {
        let kept = |ts: &[f64], every: f64, offset: f64| -> Vec<f64> {
            let ts: Vec<Time> = ts.iter().map(|&s| Time::from_secs_f64(s)).collect();
            one_every(ts, |t| *t, every, offset).iter().map(|t| t.as_secs_f64()).collect()
        };
        // Four scans a second for 3 s: their numbers kept.
        let quarter: Vec<f64> = (0..13).map(|i| 100.0 + i as f64 * 0.25).collect();
        let numbers = |got: Vec<f64>| got.iter().map(|t| (t - 100.0) * 4.0).collect::<Vec<_>>();
        assert_eq!(numbers(kept(&quarter, 1.0, 0.0)), vec![0.0, 4.0, 8.0, 12.0]);
        assert_eq!(numbers(kept(&quarter, 0.75, 0.0)), vec![0.0, 3.0, 6.0, 9.0, 12.0]);
        // An every that is no multiple of the scans' period does not drift: one a slot.
        assert_eq!(numbers(kept(&quarter, 0.6, 0.0)), vec![0.0, 3.0, 5.0, 8.0, 10.0, 12.0]);
        // The offset takes the ones in between.
        assert_eq!(numbers(kept(&quarter, 1.0, 0.5)), vec![2.0, 6.0, 10.0]);
        // A clock stepping back keeps the scan it stepped back to and counts on from it.
        let stepping = kept(&[10.0, 10.5, 11.0, 9.5, 10.0, 10.5, 11.0, 11.5, 12.0], 1.0, 0.0);
        assert_eq!(stepping, vec![10.0, 11.0, 9.5, 10.0, 11.0, 12.0]);
        // Nothing past the offset, nothing kept; nothing in, nothing out.
        assert!(kept(&quarter, 1.0, 10.0).is_empty());
        assert!(kept(&[], 1.0, 0.0).is_empty());
    }

    #[test]
    fn a_mount_the_laser_poses_agree_on_is_theirs_and_none_otherwise() {
        let mount = Pose2::new(0.13, -0.02, 0.01);
        let mut offsets: Vec<Pose2> =
            (0..100).map(|i| Pose2::new(0.13 + 0.001 * (i % 3) as f64, -0.02, 0.01)).collect();
        offsets.extend([Pose2::new(5.0, 1.0, 2.0), Pose2::new(f64::NAN, 0.0, 0.0)]);
        let found = agreed_mount(&offsets).expect("they agree");
        assert!(found.between(&mount).x.abs() < 0.002 && (found.y - mount.y).abs() < 1e-9, "{found:?}");
        // Laser poses that are the odometry: a mount at the centre.
        assert_eq!(agreed_mount(&[Pose2::default(); 10]), Some(Pose2::default()));
        // Laser poses that are zeros beside odometry that moves: nothing agreed.
        let scattered: Vec<Pose2> =
            (0..50).map(|i| Pose2::new(i as f64 * 0.3, -(i as f64) * 0.1, 0.05 * i as f64)).collect();
        assert_eq!(agreed_mount(&scattered), None);
        assert_eq!(agreed_mount(&[]), None);
    }

    #[test]
    fn the_command_line_then_the_transform_then_the_laser_poses_say_where_the_laser_is() {
        let scan = |odom: Pose2, laser: Pose2| {
            let s = rfidbot_msgs::LaserScan {
                angle_min: 0.0,
                angle_increment: 0.01,
                range_min: 0.0,
                range_max: 5.0,
                ranges: vec![1.0; 3],
                intensities: None,
                odom: Some(odom),
                pose: Some(laser),
            };
            Record::new(Time::from_secs_f64(1.0), topics::SCAN, Message::Scan(s))
        };
        let odom = Pose2::new(1.0, 2.0, 0.5);
        let records = vec![scan(odom, odom.compose(&Pose2::new(0.2, 0.0, 0.0)))];
        let (mount, source) = laser_mount(None, &records);
        assert!((mount.x - 0.2).abs() < 1e-9 && source.contains("laser poses"), "{mount:?} {source}");
        assert_eq!(laser_mount(Some(0.3), &records).0, Pose2::new(0.3, 0.0, 0.0));
        let tf = rfidbot_msgs::Transform {
            parent: "base_link".into(),
            child: "laser".into(),
            pose: Pose2::new(0.1, 0.0, 0.0),
        };
        let mut with_tf = records.clone();
        with_tf.push(Record::new(Time::from_secs_f64(0.5), topics::TF, Message::Transform(tf)));
        assert_eq!(
            laser_mount(None, &with_tf),
            (Pose2::new(0.1, 0.0, 0.0), "the log's base_link → laser transform")
        );
        assert_eq!(laser_mount(None, &[]).0, Pose2::default());
    }
}
