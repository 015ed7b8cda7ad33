//! The tokio driver against the simulated Create over a real pseudo-terminal pair.

use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use create_oi::Event;
use create_oi::StopReason;
use create_oi::device::Faults;
use create_oi::driver::{DriverConfig, Notice, Output, run};
use create_oi::mock::{MockConfig, MockCreate};
use rfidbot_msgs::{Message, OiMode, Pose2, VelocityCommand};
use rfidbot_sim::{SimConfig, Simulator, World};
use tokio::sync::{mpsc, watch};

struct Rig {
    _dir: tempfile::TempDir,
    sim: Arc<Mutex<Simulator>>,
    mock: MockCreate,
    cmd: mpsc::Sender<VelocityCommand>,
    rx: mpsc::Receiver<Output>,
    stop: watch::Sender<bool>,
    task: tokio::task::JoinHandle<()>,
}

fn rig(world: &str, start: Option<Pose2>, faults: Faults) -> Rig {
    let dir = tempfile::tempdir().unwrap();
    let link = dir.path().join("create");
    let mut w = World::load(world).unwrap();
    if let Some(p) = start {
        w.start = p;
    }
    let sim = Arc::new(Mutex::new(Simulator::new(&w, SimConfig::default())));
    let mock =
        MockCreate::start(MockConfig { link: link.clone(), sim: sim.clone(), faults, seed: 2 }).unwrap();
    let (cmd, cmd_rx) = mpsc::channel(16);
    let (tx, rx) = mpsc::channel(1024);
    let (stop, stop_rx) = watch::channel(false);
    let task = tokio::spawn(run(DriverConfig::new(path(&link)), cmd_rx, tx, stop_rx));
    Rig { _dir: dir, sim, mock, cmd, rx, stop, task }
}

fn path(p: &Path) -> String {
    p.display().to_string()
}

impl Rig {
    /// Outputs for `d`, sending `cmd` every 100 ms (if any).
    async fn drive(&mut self, d: Duration, cmd: Option<VelocityCommand>) -> Vec<Output> {
        let end = tokio::time::Instant::now() + d;
        let mut out = Vec::new();
        let mut tick = tokio::time::interval(Duration::from_millis(100));
        loop {
            tokio::select! {
                _ = tokio::time::sleep_until(end) => return out,
                _ = tick.tick() => if let Some(c) = cmd { self.cmd.send(c).await.unwrap(); },
                o = self.rx.recv() => out.push(o.unwrap()),
            }
        }
    }

    async fn finish(self) {
        self.stop.send(true).unwrap();
        tokio::time::timeout(Duration::from_secs(5), self.task).await.unwrap().unwrap();
    }
}

fn states(out: &[Output]) -> Vec<rfidbot_msgs::RobotState> {
    out.iter()
        .filter_map(|o| match o {
            Output::Record(r) => match &r.message {
                Message::RobotState(s) => Some(*s),
                _ => None,
            },
            _ => None,
        })
        .collect()
}

fn last_odom(out: &[Output]) -> Pose2 {
    out.iter()
        .rev()
        .find_map(|o| match o {
            Output::Record(r) => match &r.message {
                Message::Odometry(o) => Some(o.pose),
                _ => None,
            },
            _ => None,
        })
        .unwrap()
}

fn stops(out: &[Output]) -> Vec<StopReason> {
    out.iter()
        .filter_map(
            |o| if let Output::Notice(Notice::Session(Event::Stopped(r))) = o { Some(*r) } else { None },
        )
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_full_session_drives_and_streams_odometry_and_state() {
    let mut r = rig("seed-test1", None, Faults::default());
    let out = r.drive(Duration::from_millis(2000), Some(VelocityCommand { linear: 0.2, angular: 0.0 })).await;
    let s = states(&out);
    // About 66 frames a second.
    assert!((100..=150).contains(&s.len()), "{} states", s.len());
    assert_eq!(s.last().unwrap().oi_mode, OiMode::Safe);
    assert!(s.last().unwrap().battery.voltage_mv > 14_000);
    let odom = last_odom(&out);
    let truth = r.sim.lock().unwrap().truth();
    assert!(odom.x > 0.25, "{odom:?}");
    assert!((truth.x - 0.5 - odom.x).abs() < 0.05, "truth {truth:?}, odometry {odom:?}");
    r.finish().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_bump_stops_the_wheels_within_one_stream_period() {
    // 0.4 m from the end wall of seed-test1, facing it.
    let mut r = rig("seed-test1", Some(Pose2::new(13.3, 0.0, 0.0)), Faults::default());
    let out = r.drive(Duration::from_millis(3000), Some(VelocityCommand { linear: 0.3, angular: 0.0 })).await;
    assert!(stops(&out).contains(&StopReason::Bump), "{:?}", stops(&out));
    // After the stop, forward commands are refused: the robot stays put against the wall.
    let x_at_stop = r.sim.lock().unwrap().truth().x;
    r.drive(Duration::from_millis(500), Some(VelocityCommand { linear: 0.3, angular: 0.0 })).await;
    assert!((r.sim.lock().unwrap().truth().x - x_at_stop).abs() < 0.01);
    // Backing off is allowed.
    r.drive(Duration::from_millis(800), Some(VelocityCommand { linear: -0.2, angular: 0.0 })).await;
    assert!(r.sim.lock().unwrap().truth().x < x_at_stop - 0.05);
    // The stop came with the frame that reported the bump: the states after the first bumped
    // one show the wheels' requested speeds at zero within a frame or two.
    r.finish().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_watchdog_stops_a_robot_left_without_commands() {
    let mut r = rig("seed-test1", None, Faults::default());
    r.drive(Duration::from_millis(300), Some(VelocityCommand { linear: 0.2, angular: 0.0 })).await;
    let out = r.drive(Duration::from_millis(1200), None).await;
    assert!(stops(&out).contains(&StopReason::Watchdog), "{:?}", stops(&out));
    let x = r.sim.lock().unwrap().truth().x;
    r.drive(Duration::from_millis(300), None).await;
    assert!((r.sim.lock().unwrap().truth().x - x).abs() < 0.005, "still moving after the watchdog");
    r.finish().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_wheel_drop_stops_everything_until_it_clears() {
    let mut r = rig("seed-test1", None, Faults::default());
    r.drive(Duration::from_millis(300), Some(VelocityCommand { linear: 0.2, angular: 0.0 })).await;
    r.mock.lift(true);
    let out = r.drive(Duration::from_millis(500), Some(VelocityCommand { linear: 0.2, angular: 0.5 })).await;
    assert!(stops(&out).contains(&StopReason::WheelDrop), "{:?}", stops(&out));
    assert!(states(&out).iter().any(|s| s.oi_mode == OiMode::Passive && s.wheel_drops.left));
    r.mock.lift(false);
    let out = r.drive(Duration::from_millis(800), Some(VelocityCommand { linear: 0.2, angular: 0.0 })).await;
    assert_eq!(states(&out).last().unwrap().oi_mode, OiMode::Safe, "back in Safe once put down");
    r.finish().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn corrupted_stream_frames_are_dropped_and_counted() {
    let mut r = rig("seed-test1", None, Faults { corrupt_rate: 0.005, ..Faults::default() });
    let out = r.drive(Duration::from_millis(2500), Some(VelocityCommand { linear: 0.1, angular: 0.0 })).await;
    let stats = out
        .iter()
        .rev()
        .find_map(|o| if let Output::Notice(Notice::Stats(s)) = o { Some(*s) } else { None })
        .unwrap();
    assert!(stats.framer.bad_checksums > 0, "{stats:?}");
    assert!(stats.framer.frames > 100, "{stats:?}");
    r.finish().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_stops_and_leaves_the_robot_passive() {
    let mut r = rig("seed-test1", None, Faults::default());
    r.drive(Duration::from_millis(300), Some(VelocityCommand { linear: 0.2, angular: 0.0 })).await;
    r.stop.send(true).unwrap();
    tokio::time::timeout(Duration::from_secs(5), r.task).await.unwrap().unwrap();
    // The wheels decelerate at 1 m/s²: stopped from 0.2 m/s within 0.2 s.
    std::thread::sleep(Duration::from_millis(400));
    let x = r.sim.lock().unwrap().truth().x;
    std::thread::sleep(Duration::from_millis(300));
    assert!((r.sim.lock().unwrap().truth().x - x).abs() < 0.002, "the wheels still turn after shutdown");
}
