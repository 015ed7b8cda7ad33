//! `rfidbot run`: the devices, the behaviour, the recorder and the status line, started
//! together and stopped in order — motors first, the log's summary last.

use std::collections::BTreeMap;
use std::future::Future;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use rfidbot_control::{ControlInput, Controller, HallwayDrive};
use rfidbot_msgs::{Diagnostics, Message, Record, RobotState, VelocityCommand, topics};
use tokio::sync::{mpsc, oneshot, watch};

use crate::bus::Bus;
use crate::config::{Behavior, RobotConfig};
use crate::devices::{laser_mount, spawn_camera, spawn_create, spawn_laser, spawn_rfid};
use crate::recorder::{RecorderStats, record};
use crate::status::Status;

/// A key of the teleop keyboard.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TeleopKey {
    /// Faster forward.
    Forward,
    /// Faster backward.
    Back,
    /// Turn left more.
    Left,
    /// Turn right more.
    Right,
    /// Stop.
    Stop,
    /// Switch between teleop and the hallway drive.
    Toggle,
}

#[derive(Clone, Copy, Debug)]
struct TeleopState {
    mode: Behavior,
    cmd: VelocityCommand,
}

/// The shared teleop state: the keyboard presses keys, the behaviour reads it.
#[derive(Clone, Debug)]
pub struct Teleop(Arc<Mutex<TeleopState>>);

impl Teleop {
    /// Starts in `mode`.
    pub fn new(mode: Behavior) -> Self {
        Teleop(Arc::new(Mutex::new(TeleopState { mode, cmd: VelocityCommand::default() })))
    }

    /// A key was pressed; returns the mode and command after it.
    pub fn press(&self, key: TeleopKey) -> (Behavior, VelocityCommand) {
        let mut s = self.0.lock().unwrap_or_else(|e| e.into_inner());
        let c = &mut s.cmd;
        match key {
            TeleopKey::Forward => c.linear = (c.linear + 0.05).min(0.5),
            TeleopKey::Back => c.linear = (c.linear - 0.05).max(-0.5),
            TeleopKey::Left => c.angular = (c.angular + 0.2).min(2.0),
            TeleopKey::Right => c.angular = (c.angular - 0.2).max(-2.0),
            TeleopKey::Stop => *c = VelocityCommand::default(),
            TeleopKey::Toggle => {
                s.mode = if s.mode == Behavior::Teleop { Behavior::Hallway } else { Behavior::Teleop };
                s.cmd = VelocityCommand::default();
            }
        }
        (s.mode, s.cmd)
    }

    fn get(&self) -> TeleopState {
        *self.0.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// A source of extra records sampled at a fixed period (the simulator's ground truth).
pub type Sampler = Box<dyn FnMut() -> Vec<Record> + Send>;

/// How to run.
pub struct RunOptions {
    /// The robot.
    pub config: RobotConfig,
    /// The MCAP file to write.
    pub log_path: PathBuf,
    /// Stop after this long (as if Ctrl-C was pressed), if given.
    pub duration: Option<Duration>,
    /// Keyboard driving, if wanted (the mode comes from it then).
    pub teleop: Option<Teleop>,
    /// Extra records to publish, and how often.
    pub sampler: Option<(Duration, Sampler)>,
    /// Print the status line (to stderr) every second.
    pub status_line: bool,
}

/// What a run did.
#[derive(Clone, Debug, Default)]
pub struct RunSummary {
    /// The recorder's counts.
    pub recorder: RecorderStats,
    /// Records published on the bus.
    pub published: u64,
    /// Each device's last diagnostics.
    pub devices: BTreeMap<String, Diagnostics>,
}

/// Runs until `shutdown` completes (Ctrl-C) or the duration passes. A required device that
/// fails to come up ends the run with an error (after the others are stopped in order).
pub async fn run(options: RunOptions, shutdown: impl Future<Output = ()>) -> Result<RunSummary, String> {
    let config = options.config.clone();
    let bus = Bus::new(8192);
    let (rec_stop_tx, rec_stop) = watch::channel(false);
    let recorder = {
        let sub = bus.subscribe();
        let path = options.log_path.clone();
        tokio::spawn(async move { record(sub, &path, rec_stop).await })
    };
    // The laser's place on the robot, for Foxglove's 3D panel (odom → base_link comes with
    // every odometry record).
    let mount = rfidbot_msgs::Transform {
        parent: "base_link".into(),
        child: "laser".into(),
        pose: laser_mount(&config),
    };
    bus.publish(Record::new(rfidbot_serial::now(), topics::TF, Message::Transform(mount)));
    let (laser_stop_tx, laser_stop) = watch::channel(false);
    let (rfid_stop_tx, rfid_stop) = watch::channel(false);
    let (create_stop_tx, create_stop) = watch::channel(false);
    let (ctl_stop_tx, ctl_stop) = watch::channel(false);
    let (first_laser, laser_up) = oneshot::channel();
    let (first_rfid, rfid_up) = oneshot::channel();
    let (first_create, create_up) = oneshot::channel();
    let laser = spawn_laser(&config, bus.clone(), laser_stop, first_laser);
    let rfid = spawn_rfid(&config, bus.clone(), rfid_stop, first_rfid);
    let (cmd_tx, create) = spawn_create(&config, bus.clone(), create_stop, first_create);
    let (camera_stop_tx, camera_stop) = watch::channel(false);
    let (first_camera, camera_up) = oneshot::channel();
    let camera = config.camera.as_ref().map(|c| spawn_camera(c, bus.clone(), camera_stop, first_camera));

    let teleop = options.teleop.clone().unwrap_or_else(|| Teleop::new(config.behavior));
    let controller =
        tokio::spawn(control(bus.clone(), bus.subscribe(), cmd_tx, teleop, laser_mount(&config), ctl_stop));

    let status = Arc::new(Mutex::new(Status::default()));
    let (aux_stop_tx, aux_stop) = watch::channel(false);
    let status_task = tokio::spawn(status_loop(
        bus.subscribe(),
        status.clone(),
        options.log_path.clone(),
        options.status_line,
        aux_stop.clone(),
    ));
    let sampler_task = options.sampler.map(|(period, mut f)| {
        let bus = bus.clone();
        let mut stop = aux_stop.clone();
        tokio::spawn(async move {
            let mut tick = tokio::time::interval(period);
            loop {
                tokio::select! {
                    _ = tick.tick() => for r in f() { bus.publish(r) },
                    _ = stop.changed() => return,
                }
            }
        })
    });

    // Required devices must come up.
    let mut failure = None;
    for (name, up) in [("laser", laser_up), ("rfid", rfid_up), ("create", create_up), ("camera", camera_up)] {
        if config.run.require.iter().any(|d| d == name) {
            match tokio::time::timeout(Duration::from_secs(10), up).await {
                Ok(Ok(Ok(()))) => {}
                Ok(Ok(Err(reason))) => failure = Some(format!("required device failed: {reason}")),
                _ => failure = Some(format!("required device {name} did not come up within 10 s")),
            }
        }
    }
    if failure.is_none() {
        let wait = async {
            match options.duration {
                Some(d) => tokio::time::sleep(d).await,
                None => std::future::pending().await,
            }
        };
        tokio::select! {
            _ = shutdown => {}
            _ = wait => {}
        }
    }

    // Motors first: no more commands, then the Create stops and goes Passive.
    let _ = ctl_stop_tx.send(true);
    let _ = controller.await;
    let _ = create_stop_tx.send(true);
    let _ = tokio::time::timeout(Duration::from_secs(3), create).await;
    let _ = laser_stop_tx.send(true);
    let _ = rfid_stop_tx.send(true);
    let _ = tokio::time::timeout(Duration::from_secs(3), laser).await;
    let _ = tokio::time::timeout(Duration::from_secs(3), rfid).await;
    let _ = camera_stop_tx.send(true);
    if let Some(camera) = camera {
        let _ = tokio::time::timeout(Duration::from_secs(3), camera).await;
    }
    let _ = aux_stop_tx.send(true);
    if let Some(t) = sampler_task {
        let _ = t.await;
    }
    let _ = status_task.await;
    if options.status_line {
        eprintln!();
    }
    let _ = rec_stop_tx.send(true);
    let recorder = recorder.await.map_err(|e| e.to_string())??;
    let devices = status.lock().map(|s| s.devices().clone()).unwrap_or_default();
    match failure {
        Some(f) => Err(f),
        None => Ok(RunSummary { recorder, published: bus.published(), devices }),
    }
}

async fn control(
    bus: Bus,
    mut sub: crate::bus::Subscriber,
    cmd: mpsc::Sender<VelocityCommand>,
    teleop: Teleop,
    mount: rfidbot_msgs::Pose2,
    mut stop: watch::Receiver<bool>,
) {
    let mut hallway = HallwayDrive::default();
    let mut state = RobotState::default();
    loop {
        let r = tokio::select! {
            r = sub.recv() => match r { Some(r) => r, None => return },
            _ = stop.changed() => return,
        };
        match &r.message {
            Message::RobotState(s) => state = *s,
            Message::Scan(scan) if r.topic == topics::SCAN => {
                let t = teleop.get();
                let command = match t.mode {
                    Behavior::Idle => continue,
                    Behavior::Teleop => t.cmd,
                    Behavior::Hallway => hallway.command(&ControlInput {
                        time: r.time,
                        scan,
                        laser_mount: mount,
                        state,
                        pose: None,
                    }),
                };
                // Never block on the driver: if it is busy, the next scan brings a new command.
                let _ = cmd.try_send(command);
                bus.publish(Record::new(r.time, topics::CMD_VEL, Message::VelocityCommand(command)));
            }
            _ => {}
        }
    }
}

async fn status_loop(
    mut sub: crate::bus::Subscriber,
    status: Arc<Mutex<Status>>,
    log: PathBuf,
    print: bool,
    mut stop: watch::Receiver<bool>,
) {
    let mut tick = tokio::time::interval(Duration::from_secs(1));
    tick.tick().await;
    loop {
        tokio::select! {
            r = sub.recv() => match r {
                Some(r) => if let Ok(mut s) = status.lock() { s.update(&r) },
                None => return,
            },
            _ = tick.tick() => if print {
                let size = std::fs::metadata(&log).map_or(0, |m| m.len());
                if let Ok(mut s) = status.lock() {
                    eprint!("\r{}\x1b[K", s.line(1.0, size));
                }
            },
            _ = stop.changed() => return,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn teleop_keys_change_speed_and_mode() {
        let t = Teleop::new(Behavior::Teleop);
        t.press(TeleopKey::Forward);
        let (_, c) = t.press(TeleopKey::Forward);
        assert!((c.linear - 0.1).abs() < 1e-12);
        let (_, c) = t.press(TeleopKey::Left);
        assert!((c.angular - 0.2).abs() < 1e-12);
        assert_eq!(t.press(TeleopKey::Stop).1, VelocityCommand::default());
        for _ in 0..20 {
            t.press(TeleopKey::Back);
        }
        assert_eq!(t.get().cmd.linear, -0.5, "clamped");
        assert_eq!(t.press(TeleopKey::Toggle).0, Behavior::Hallway);
        assert_eq!(t.press(TeleopKey::Toggle), (Behavior::Teleop, VelocityCommand::default()));
    }
}
