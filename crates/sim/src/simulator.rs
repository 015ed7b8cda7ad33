//! The simulation loop's state: time, the true body, the drifting odometry, and the sensors.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use rfidbot_msgs::{
    Battery, GroundTruthTags, Message, Odometry, OiMode, Pose2, PoseStamped, Record, RobotState, TagReads,
    TagTruth, Time, VelocityCommand, topics,
};

use crate::body::{Body, BodyConfig, Motion};
use crate::laser::LaserConfig;
use crate::odometry::{Increment, OdometryConfig, integrate};
use crate::rfid::{Link, RfidConfig, tag_read};
use crate::scene::Scene;
use crate::world::{Tag, World};

/// Everything about a simulation besides the world.
#[derive(Clone, Debug, PartialEq)]
pub struct SimConfig {
    /// Seeds every random draw.
    pub seed: u64,
    /// The clock at the start (seconds since the epoch in the records).
    pub start_time: Time,
    /// The physics step, seconds (also the odometry and state rate: the Create streams every
    /// 15 ms).
    pub step_s: f64,
    /// The base.
    pub body: BodyConfig,
    /// Odometry drift.
    pub odometry: OdometryConfig,
    /// The odometry's heading at the start, radians: 0 starts it along the robot, as a
    /// Create's does. Turned, its frame is turned against the world's, and the world's walls
    /// lie at that angle to a map's grid, as a real building's do whichever way the robot
    /// started (the shipped worlds' corridors lie along their axes).
    pub odometry_heading: f64,
    /// The laser.
    pub laser: LaserConfig,
    /// The RFID reader.
    pub rfid: RfidConfig,
    /// Battery capacity, mAh.
    pub battery_capacity_mah: f64,
    /// Current drawn standing still, mA.
    pub idle_current_ma: f64,
    /// Extra current drawn per m/s of wheel speed, mA.
    pub drive_current_ma: f64,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            seed: 1,
            start_time: Time::from_nanos(1_700_000_000_000_000_000),
            step_s: 0.015,
            body: BodyConfig::default(),
            odometry: OdometryConfig::default(),
            odometry_heading: 0.0,
            laser: LaserConfig::default(),
            rfid: RfidConfig::default(),
            battery_capacity_mah: 3000.0,
            idle_current_ma: 800.0,
            drive_current_ma: 1500.0,
        }
    }
}

/// Independent random streams, so that changing one sensor does not change the others' draws.
struct Streams {
    odometry: ChaCha8Rng,
    laser: ChaCha8Rng,
    rfid: ChaCha8Rng,
}

impl Streams {
    fn new(seed: u64) -> Self {
        let stream = |n: u64| {
            let mut r = ChaCha8Rng::seed_from_u64(seed);
            r.set_stream(n);
            r
        };
        Streams { odometry: stream(1), laser: stream(2), rfid: stream(3) }
    }
}

/// The simulator. Call [`Simulator::step`] with the current velocity command; it returns the
/// records of that step.
pub struct Simulator {
    config: SimConfig,
    scene: Scene,
    tags: Vec<Tag>,
    tag_offsets: Vec<f64>,
    body: Body,
    odom: Pose2,
    last_increment: Increment,
    last_motion: Motion,
    time: Time,
    steps: u64,
    next_scan: Time,
    next_rfid: Time,
    charge_mah: f64,
    streams: Streams,
}

impl Simulator {
    /// A simulator of `world` at its start pose.
    pub fn new(world: &World, config: SimConfig) -> Simulator {
        let mut streams = Streams::new(config.seed);
        let offset = Normal::new(0.0, config.rfid.tag_offset_sigma_db.max(0.0)).expect("a non-negative σ");
        let tag_offsets = world.tags.iter().map(|_| offset.sample(&mut streams.rfid)).collect();
        Simulator {
            scene: Scene::new(world),
            tags: world.tags.clone(),
            tag_offsets,
            body: Body::new(config.body.clone(), world.start),
            odom: Pose2::new(0.0, 0.0, config.odometry_heading),
            last_increment: Increment::default(),
            last_motion: Motion::default(),
            time: config.start_time,
            steps: 0,
            next_scan: config.start_time,
            next_rfid: config.start_time.add_secs(config.rfid.cycle_s / 2.0),
            charge_mah: config.battery_capacity_mah * 0.9,
            config,
            streams,
        }
    }

    /// Now.
    pub fn time(&self) -> Time {
        self.time
    }

    /// The robot's true pose.
    pub fn truth(&self) -> Pose2 {
        self.body.pose()
    }

    /// The odometry pose (starts at the origin, at [`SimConfig::odometry_heading`]; drifts).
    pub fn odometry(&self) -> Pose2 {
        self.odom
    }

    /// The configuration.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// The scene the sensors see.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The records that describe the world at the start: the tags' true positions.
    pub fn ground_truth_tags(&self) -> Record {
        let tags = self
            .tags
            .iter()
            .map(|t| TagTruth { epc: t.epc.clone(), x: t.x, y: t.y, z: t.height, facing: t.facing })
            .collect();
        Record::new(self.time, topics::GROUND_TRUTH_TAGS, Message::GroundTruthTags(GroundTruthTags { tags }))
    }

    /// Moves the body one step and measures it; the measured increment is what a Create
    /// reports as distance and angle.
    pub fn step_body(&mut self, cmd: VelocityCommand) -> (Motion, Increment) {
        let dt = self.config.step_s;
        let motion = self.body.step(cmd, dt, &self.scene);
        let inc =
            self.config.odometry.measure(&motion, self.config.body.wheel_base, &mut self.streams.odometry);
        self.odom = integrate(self.odom, inc);
        let speed = (motion.left.abs() + motion.right.abs()) / 2.0 / dt;
        let current = self.config.idle_current_ma + self.config.drive_current_ma * speed;
        self.charge_mah = (self.charge_mah - current * dt / 3600.0).max(0.0);
        self.steps += 1;
        self.time = self.config.start_time.add_secs(self.steps as f64 * dt);
        self.last_motion = motion;
        self.last_increment = inc;
        (motion, inc)
    }

    /// The base's state now.
    pub fn robot_state(&self) -> RobotState {
        let fraction = self.charge_mah / self.config.battery_capacity_mah;
        let speed = (self.last_motion.left.abs() + self.last_motion.right.abs()) / 2.0 / self.config.step_s;
        let current = -(self.config.idle_current_ma + self.config.drive_current_ma * speed);
        RobotState {
            bumps: self.last_motion.bumps,
            battery: Battery {
                voltage_mv: (13_800.0 + 3_000.0 * fraction).round() as u16,
                current_ma: current.round() as i16,
                temperature_c: 27,
                charge_mah: self.charge_mah.round() as u16,
                capacity_mah: self.config.battery_capacity_mah.round() as u16,
            },
            oi_mode: OiMode::Safe,
            ..Default::default()
        }
    }

    /// One laser scan from the true pose, in mm with error codes.
    pub fn scan_mm(&mut self) -> Vec<u32> {
        let pose = self.body.pose();
        self.config.laser.scan_mm(&self.scene, pose, &mut self.streams.laser)
    }

    /// One RFID read cycle from the antenna's true pose, and the carrier frequency it used.
    pub fn rfid_cycle(&mut self) -> (TagReads, u32) {
        let cfg = &self.config.rfid;
        let antenna = self.body.pose().compose(&cfg.antenna_mount);
        let channel = self.streams.rfid.random_range(0..50u32);
        let frequency_khz = 902_750 + 500 * channel;
        let mut reads = Vec::new();
        for (tag, offset) in self.tags.iter().zip(&self.tag_offsets) {
            let (dx, dy) = (tag.x - antenna.x, tag.y - antenna.y);
            if dx * dx + dy * dy > cfg.max_range_m * cfg.max_range_m {
                continue;
            }
            let attenuation = self.scene.between([antenna.x, antenna.y], [tag.x, tag.y]);
            let link = Link::new(antenna, cfg.antenna_height_m, tag, attenuation);
            if let Some((count, rssi)) = cfg.read(&link, *offset, &mut self.streams.rfid) {
                reads.push(tag_read(tag, count, rssi, frequency_khz));
            }
        }
        (TagReads { reads }, frequency_khz)
    }

    /// Advances one step under `cmd` and appends the records a real run would record then:
    /// odometry, robot state and ground truth every step, a scan every laser period, a read
    /// cycle every RFID period. Returns whether a scan was produced (controllers run then).
    pub fn step(&mut self, cmd: VelocityCommand, out: &mut Vec<Record>) -> bool {
        let (_, inc) = self.step_body(cmd);
        let t = self.time;
        let dt = self.config.step_s;
        let odom =
            Odometry { pose: self.odom, vx: inc.distance / dt, vy: 0.0, omega: inc.angle / dt, stall: false };
        out.push(Record::new(t, topics::ODOM, Message::Odometry(odom)));
        out.push(Record::new(t, topics::ROBOT_STATE, Message::RobotState(self.robot_state())));
        let truth = PoseStamped { frame_id: "map".into(), pose: self.body.pose() };
        out.push(Record::new(t, topics::GROUND_TRUTH_POSE, Message::Pose(truth)));
        let mut scanned = false;
        if t >= self.next_scan {
            let mm = self.scan_mm();
            out.push(Record::new(t, topics::SCAN, Message::Scan(self.config.laser.message(&mm))));
            self.next_scan = self.next_scan.add_secs(self.config.laser.period_s);
            scanned = true;
        }
        if t >= self.next_rfid {
            let (reads, _) = self.rfid_cycle();
            out.push(Record::new(t, topics::RFID_READS, Message::TagReads(reads)));
            // Each cycle takes its timeout plus a little; the overhead varies.
            let jitter = self.streams.rfid.random_range(0.0..0.01);
            self.next_rfid = self.next_rfid.add_secs(self.config.rfid.cycle_s + jitter);
        }
        scanned
    }
}
