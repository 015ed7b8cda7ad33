use std::fs::File;
use std::io::BufWriter;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use rfidbot_control::{Controller, HallwayDrive, RouteConfig, RouteFollower};
use rfidbot_logs::McapRecorder;
use rfidbot_msgs::{Message, Record, Transform, topics};
use rfidbot_sim::{DriveKind, LaserConfig, OdometryConfig, RunOptions, SimConfig, Simulator, World, run};

/// Simulate a robot run in a world and record it as MCAP, with ground truth.
///
/// WORLD is a shipped world (seed-test1, seed-test2, seed-test3, hospital, ring-420m: a
/// 420 m loop of long corridors, hall-ring: a loop through an open hall, office-grid: a floor
/// of several loops between blocks of rooms), a world file (.toml) or a ROS map_server map (.yaml). The
/// log has the topics and schemas a real run records (/scan, /odom, /tf, /robot/state, /rfid/reads, /cmd_vel) plus /ground_truth/pose
/// and /ground_truth/tags. The same world, seed and options give the same file, byte for byte.
///
/// Examples:
///   rfidbot sim seed-test1 -o run.mcap
///   rfidbot sim seed-test3 -o loop.mcap --laps 6 --seed 7
///   rfidbot sim hospital -o hospital.mcap --duration 600
///   rfidbot sim map.yaml -o intel.mcap --laser sick-lms200 --duration 2644
#[derive(Args, Debug)]
#[command(verbatim_doc_comment)]
pub struct SimArgs {
    /// Shipped world name, world file (.toml) or map (.yaml)
    world: String,
    /// The MCAP file to write
    #[arg(short, long, value_name = "FILE")]
    output: PathBuf,
    /// Seeds every random draw (sensor noise, odometry drift, RFID fading)
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Simulated seconds (default: the world's)
    #[arg(long, value_name = "S", conflicts_with = "laps")]
    duration: Option<f64>,
    /// Laps of the world's route (implies --drive route)
    #[arg(long, value_name = "N")]
    laps: Option<u32>,
    /// How to drive (default: the world's)
    #[arg(long, value_enum)]
    drive: Option<Drive>,
    /// The laser scanner
    #[arg(long, value_enum, default_value_t = Laser::Urg04lx)]
    laser: Laser,
    /// Odometry without drift or noise (the wheels' true motion): what the scans alone then
    /// make of it shows the mapper's own errors
    #[arg(long, conflicts_with = "odometry_drift")]
    perfect_odometry: bool,
    /// The odometry's drift and noise times FACTOR: 1 is a Create's (1 % long, turns 2 %
    /// short, 0.23°/m of heading drift, and noise), 3 a robot with three times its errors,
    /// 0 none (as --perfect-odometry). With one seed the errors scale by the factor
    #[arg(long, value_name = "FACTOR", default_value_t = 1.0, allow_negative_numbers = true)]
    odometry_drift: f64,
    /// Start the odometry turned by DEG degrees against the world: the world's walls then lie
    /// at that angle to the map's grid, as a real building's do whichever way the robot
    /// started (`rfidbot eval truth` aligns a trajectory rigidly, so the scores compare)
    #[arg(long, value_name = "DEG", default_value_t = 0.0, allow_negative_numbers = true)]
    odometry_turn: f64,
    /// No progress bar
    #[arg(long, short)]
    quiet: bool,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
enum Laser {
    /// Hokuyo URG-04LX: 682 steps over 240°, 5.6 m, 10 scans/s (the robot's)
    #[value(name = "urg-04lx")]
    Urg04lx,
    /// SICK LMS 200: 181 beams over 180°, 80 m, 5 scans/s (the Intel and Freiburg logs')
    #[value(name = "sick-lms200")]
    SickLms200,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
enum Drive {
    /// Towards the centroid of free space (the report's hallway drive)
    Hallway,
    /// Along the world's route, with the true pose
    Route,
}

impl SimArgs {
    pub fn run(self) -> Result<()> {
        let world = World::load(&self.world)?;
        let drive = match (self.drive, self.laps) {
            (Some(Drive::Hallway), _) => DriveKind::Hallway,
            (Some(Drive::Route), _) | (None, Some(_)) => DriveKind::Route,
            (None, None) => world.run.drive,
        };
        let laps = self.laps.unwrap_or(world.run.laps);
        let mut controller: Box<dyn Controller> = match drive {
            DriveKind::Hallway => Box::new(HallwayDrive::default()),
            DriveKind::Route => {
                let Some(route) = &world.route else {
                    bail!("world {} has no [route] to follow; use --drive hallway", world.name);
                };
                Box::new(RouteFollower::new(
                    RouteConfig::default(),
                    route.waypoints.clone(),
                    route.is_loop,
                    laps,
                ))
            }
        };
        // With --laps the run ends when the laps are done; the duration is only a safety cap.
        let duration_s = match (self.duration, self.laps) {
            (Some(d), _) => d,
            (None, Some(n)) => world.run.duration_s.max(600.0 * f64::from(n)),
            (None, None) => world.run.duration_s,
        };
        if !(duration_s > 0.0 && duration_s.is_finite()) {
            bail!("--duration must be a positive number of seconds");
        }
        let laser = match self.laser {
            Laser::Urg04lx => LaserConfig::default(),
            Laser::SickLms200 => LaserConfig::sick_lms200(),
        };
        if !(self.odometry_drift >= 0.0 && self.odometry_drift.is_finite()) {
            bail!("--odometry-drift must be a factor of 0 or more, not {}", self.odometry_drift);
        }
        let odometry = if self.perfect_odometry {
            OdometryConfig::perfect()
        } else {
            OdometryConfig::default().scaled(self.odometry_drift)
        };
        if !self.odometry_turn.is_finite() {
            bail!("--odometry-turn must be a number of degrees");
        }
        let odometry_heading = rfidbot_msgs::normalize_angle(self.odometry_turn.to_radians());
        let config = SimConfig { seed: self.seed, laser, odometry, odometry_heading, ..SimConfig::default() };
        let mut sim = Simulator::new(&world, config.clone());

        let partial = self.output.with_extension("mcap.partial");
        let file = File::create(&partial).with_context(|| format!("cannot create {}", partial.display()))?;
        let mut recorder = McapRecorder::new(BufWriter::new(file))?.derive_tf(true);
        let mount = Transform { parent: "base_link".into(), child: "laser".into(), pose: config.laser.mount };
        recorder.write(&Record::new(sim.time(), topics::TF, Message::Transform(mount)))?;

        let bar = if self.quiet { ProgressBar::hidden() } else { ProgressBar::new(1000) };
        bar.set_style(
            ProgressStyle::with_template("{spinner} simulating {msg} [{bar:30}] {percent}% ({eta} left)")
                .expect("a valid template")
                .progress_chars("=> "),
        );
        bar.set_message(world.name.clone());
        let started = Instant::now();
        let options = RunOptions { duration_s, give_true_pose: matches!(drive, DriveKind::Route) };
        let summary = run(&mut sim, controller.as_mut(), &options, &mut |r| recorder.write(r), &mut |f| {
            bar.set_position((f * 1000.0) as u64)
        })?;
        bar.finish_and_clear();
        recorder.finish()?;
        std::fs::rename(&partial, &self.output)
            .with_context(|| format!("cannot write {}", self.output.display()))?;
        let wall = started.elapsed().as_secs_f64();
        println!(
            "simulated {:.1} s of {} in {:.2} s ({:.0}× real time): drove {:.1} m, {} scans, {} tag reads in {} cycles, {} bumps{}",
            summary.seconds,
            world.name,
            wall,
            summary.seconds / wall.max(1e-9),
            summary.distance_m,
            summary.scans,
            summary.tag_reads,
            summary.cycles_with_tags,
            summary.bumps,
            if summary.finished { ", route done" } else { "" }
        );
        println!("wrote {} records to {}", summary.records, self.output.display());
        Ok(())
    }
}
