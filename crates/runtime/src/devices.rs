//! The device actors on the bus: each driver runs as a task; its records go on the bus, its
//! notices become `/diagnostics` records (on every change, and its counters once a second).

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use rfidbot_msgs::{Diagnostics, Message, Pose2, Record, VelocityCommand, topics};
use tokio::sync::{mpsc, oneshot, watch};
use tokio::task::JoinHandle;

use crate::bus::Bus;
use crate::config::RobotConfig;

/// Whether a device came up: `Ok` when it answered, `Err` with the reason when it failed to
/// open or answer.
pub(crate) type FirstResult = oneshot::Sender<Result<(), String>>;

/// A device's health, published on the bus.
struct Health {
    device: &'static str,
    bus: Bus,
    diag: Diagnostics,
    first: Option<FirstResult>,
    last_published: Instant,
}

impl Health {
    fn new(device: &'static str, bus: Bus, first: FirstResult) -> Self {
        let diag = Diagnostics { device: device.into(), level: "connecting".into(), ..Default::default() };
        Health { device, bus, diag, first: Some(first), last_published: Instant::now() }
    }

    fn publish(&mut self) {
        self.last_published = Instant::now();
        self.bus.publish(Record::new(
            rfidbot_serial::now(),
            topics::DIAGNOSTICS,
            Message::Diagnostics(self.diag.clone()),
        ));
    }

    fn set(&mut self, level: &str, message: String) {
        if self.diag.level != level || self.diag.message != message {
            self.diag.level = level.into();
            self.diag.message = message;
            self.publish();
        }
    }

    fn up(&mut self, message: String) {
        if let Some(f) = self.first.take() {
            let _ = f.send(Ok(()));
        }
        self.set("ok", message);
    }

    fn failed(&mut self, reason: String) {
        if let Some(f) = self.first.take() {
            let _ = f.send(Err(format!("{}: {reason}", self.device)));
        }
        self.set("error", reason);
    }

    fn counters(&mut self, counters: BTreeMap<String, u64>) {
        self.diag.counters = counters;
        if self.last_published.elapsed() >= Duration::from_secs(1) {
            self.publish();
        }
    }

    fn count(&mut self, key: &str) {
        *self.diag.counters.entry(key.into()).or_default() += 1;
    }
}

/// The RFID reader.
pub(crate) fn spawn_rfid(
    config: &RobotConfig,
    bus: Bus,
    stop: watch::Receiver<bool>,
    first: FirstResult,
) -> JoinHandle<()> {
    use m5e::driver::{DriverConfig, Notice, Output, run};
    let mut dc = DriverConfig::new(config.rfid.port.clone());
    dc.session.region = m5e::Region::from_name(&config.rfid.region).unwrap_or(m5e::Region::Na);
    dc.session.read_power_cdbm = (config.rfid.power_dbm * 100.0).round() as u16;
    dc.session.read_timeout_ms = config.rfid.read_timeout_ms;
    tokio::spawn(async move {
        let (tx, mut rx) = mpsc::channel(256);
        let driver = tokio::spawn(run(dc, tx, stop));
        let mut health = Health::new("rfid", bus.clone(), first);
        while let Some(out) = rx.recv().await {
            match out {
                Output::Record(r) => bus.publish(r),
                Output::Notice(Notice::OpenFailed { reason, .. }) => health.failed(reason),
                Output::Notice(Notice::Disconnected { reason }) => health.failed(reason),
                Output::Notice(Notice::Session(m5e::Event::Connected { version, booted })) => {
                    health.up(format!("{} reading{}", version.model(), if booted { " (booted)" } else { "" }))
                }
                Output::Notice(Notice::Session(m5e::Event::NoAnswer { baud })) => {
                    health.set("connecting", format!("no answer at {baud} baud"))
                }
                Output::Notice(Notice::Session(m5e::Event::Restarting { reason })) => {
                    health.count("restarts_seen");
                    health.set("connecting", reason)
                }
                Output::Notice(Notice::Session(_)) => {}
                Output::Notice(Notice::Stats(s)) => {
                    let c = &s.session;
                    health.counters(BTreeMap::from([
                        ("cycles".into(), c.cycles),
                        ("reads".into(), c.reads),
                        ("timeouts".into(), c.timeouts),
                        ("restarts".into(), c.restarts),
                        ("status_errors".into(), c.errors),
                        ("crc_errors".into(), c.decoder.crc_errors),
                        ("reconnects".into(), s.reconnects),
                    ]))
                }
            }
        }
        let _ = driver.await;
    })
}

/// The laser.
pub(crate) fn spawn_laser(
    config: &RobotConfig,
    bus: Bus,
    stop: watch::Receiver<bool>,
    first: FirstResult,
) -> JoinHandle<()> {
    use urg::driver::{DriverConfig, Notice, Output, run};
    let mut dc = DriverConfig::new(config.laser.port.clone());
    dc.baud = config.laser.baud;
    tokio::spawn(async move {
        let (tx, mut rx) = mpsc::channel(256);
        let driver = tokio::spawn(run(dc, tx, stop));
        let mut health = Health::new("laser", bus.clone(), first);
        while let Some(out) = rx.recv().await {
            match out {
                Output::Record(r) => bus.publish(r),
                Output::Notice(Notice::OpenFailed { reason, .. })
                | Output::Notice(Notice::Disconnected { reason }) => health.failed(reason),
                Output::Notice(Notice::Session(urg::Event::Connected { params, .. })) => {
                    health.up(format!("{} measuring", params.model))
                }
                Output::Notice(Notice::Session(urg::Event::Timeout)) => {
                    health.count("timeouts");
                    health.set("connecting", "no scan for too long: measuring again".into())
                }
                Output::Notice(Notice::Session(urg::Event::Error(_))) => health.count("bad_replies"),
                Output::Notice(Notice::Session(_)) => {}
                Output::Notice(Notice::Stats(s)) => {
                    let timeouts = health.diag.counters.get("timeouts").copied().unwrap_or(0);
                    health.counters(BTreeMap::from([
                        ("scans".into(), s.scans),
                        ("bad_scans".into(), s.bad_scans),
                        ("bad_replies".into(), s.bad_replies),
                        ("restarts".into(), s.restarts),
                        ("timeouts".into(), timeouts),
                    ]))
                }
            }
        }
        let _ = driver.await;
    })
}

/// The Create; velocity commands go in on the returned sender.
pub(crate) fn spawn_create(
    config: &RobotConfig,
    bus: Bus,
    stop: watch::Receiver<bool>,
    first: FirstResult,
) -> (mpsc::Sender<VelocityCommand>, JoinHandle<()>) {
    use create_oi::driver::{DriverConfig, Notice, Output, run};
    let mut dc = DriverConfig::new(config.create.port.clone());
    dc.session.full_mode = config.create.full_mode;
    let (cmd_tx, cmd_rx) = mpsc::channel(16);
    let handle = tokio::spawn(async move {
        let (tx, mut rx) = mpsc::channel(1024);
        let driver = tokio::spawn(run(dc, cmd_rx, tx, stop));
        let mut health = Health::new("create", bus.clone(), first);
        while let Some(out) = rx.recv().await {
            match out {
                Output::Record(r) => {
                    if r.topic == topics::ODOM && health.first.is_some() {
                        health.up("streaming".into());
                    }
                    bus.publish(r)
                }
                Output::Notice(Notice::OpenFailed { reason, .. })
                | Output::Notice(Notice::Disconnected { reason }) => health.failed(reason),
                Output::Notice(Notice::Session(create_oi::Event::Stopped(reason))) => {
                    health.count(&format!("stops_{reason:?}").to_lowercase());
                    health.publish();
                }
                Output::Notice(Notice::Session(create_oi::Event::StreamLost)) => {
                    health.set("connecting", "the stream went quiet".into())
                }
                Output::Notice(Notice::Session(_)) => {}
                Output::Notice(Notice::Stats(s)) => {
                    let mut c = health.diag.counters.clone();
                    c.insert("frames".into(), s.framer.frames);
                    c.insert("bad_checksums".into(), s.framer.bad_checksums);
                    c.insert("safety_stops".into(), s.safety_stops);
                    c.insert("watchdog_stops".into(), s.watchdog_stops);
                    c.insert("restarts".into(), s.restarts);
                    health.counters(c);
                    if health.diag.level != "ok" {
                        health.up("streaming".into());
                    }
                }
            }
        }
        let _ = driver.await;
    });
    (cmd_tx, handle)
}

/// The laser's pose on the robot from the configuration.
pub(crate) fn laser_mount(config: &RobotConfig) -> Pose2 {
    let m = config.laser.mount;
    Pose2::new(m.x, m.y, m.theta_deg.to_radians())
}

/// The camera, when robot.toml has one.
#[cfg(feature = "camera")]
pub(crate) fn spawn_camera(
    config: &crate::config::CameraConfig,
    bus: Bus,
    stop: watch::Receiver<bool>,
    first: FirstResult,
) -> JoinHandle<()> {
    use rfidbot_camera::driver::{DriverConfig, Event, Notice, Output, run};
    let dc = DriverConfig {
        width: config.width,
        height: config.height,
        fps: config.fps,
        ..DriverConfig::new(&config.device)
    };
    tokio::spawn(async move {
        let (tx, mut rx) = mpsc::channel(64);
        let driver = tokio::spawn(run(dc, tx, stop));
        let mut health = Health::new("camera", bus.clone(), first);
        while let Some(out) = rx.recv().await {
            match out {
                Output::Record(r) => bus.publish(r),
                Output::Notice(Notice::OpenFailed { reason, .. } | Notice::Disconnected { reason }) => {
                    health.failed(reason)
                }
                Output::Notice(Notice::Session(Event::Streaming { width, height, format })) => {
                    health.up(format!("{width}×{height} {format}"))
                }
                Output::Notice(Notice::Session(Event::BadFrame(_))) => health.count("bad_frames_seen"),
                Output::Notice(Notice::Stats(s)) => health.counters(BTreeMap::from([
                    ("frames".into(), s.frames),
                    ("bad_frames".into(), s.bad_frames),
                    ("reconnects".into(), s.reconnects),
                ])),
            }
        }
        let _ = driver.await;
    })
}

/// Without the camera feature a configured camera is an error on the bus, not silence.
#[cfg(not(feature = "camera"))]
pub(crate) fn spawn_camera(
    _config: &crate::config::CameraConfig,
    bus: Bus,
    _stop: watch::Receiver<bool>,
    first: FirstResult,
) -> JoinHandle<()> {
    tokio::spawn(async move {
        let mut health = Health::new("camera", bus, first);
        health.failed(
            "robot.toml has a [camera] but this rfidbot was built without the `camera` feature".into(),
        );
    })
}
