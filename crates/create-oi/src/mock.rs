//! The simulated Create on a pseudo-terminal: a host opens the link's path as the robot's
//! serial port (57600 baud). It drives the simulator's body and streams every 15 ms of real
//! time, one simulator step each.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use rfidbot_serial::PtyLink;
use rfidbot_sim::Simulator;

use crate::device::{Faults, SimulatedCreate};

/// How to run the mock.
#[derive(Clone)]
pub struct MockConfig {
    /// Path of the link to create.
    pub link: PathBuf,
    /// The simulator whose body the robot drives (shared with the other simulated devices).
    pub sim: Arc<Mutex<Simulator>>,
    /// Faults to inject.
    pub faults: Faults,
    /// Seed for the faults.
    pub seed: u64,
}

/// A running mock; dropping it stops it and removes the link.
pub struct MockCreate {
    link: PathBuf,
    stop: Arc<AtomicBool>,
    lifted: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl MockCreate {
    /// Creates the pseudo-terminal, links it at `config.link` and starts the robot.
    pub fn start(config: MockConfig) -> std::io::Result<MockCreate> {
        let pty = PtyLink::create(&config.link)?;
        let stop = Arc::new(AtomicBool::new(false));
        let lifted = Arc::new(AtomicBool::new(false));
        let (stop2, lifted2) = (stop.clone(), lifted.clone());
        let link = config.link.clone();
        let thread = std::thread::Builder::new()
            .name("mock-create".into())
            .spawn(move || serve(config, pty, stop2, lifted2))?;
        Ok(MockCreate { link, stop, lifted, thread: Some(thread) })
    }

    /// The path hosts open.
    pub fn link(&self) -> &Path {
        &self.link
    }

    /// Lifts the robot (its wheels drop) or puts it down.
    pub fn lift(&self, lifted: bool) {
        self.lifted.store(lifted, Ordering::Relaxed);
    }
}

impl Drop for MockCreate {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn serve(config: MockConfig, mut pty: PtyLink, stop: Arc<AtomicBool>, lifted: Arc<AtomicBool>) {
    let mut robot = SimulatedCreate::new(config.faults.clone(), config.seed);
    let period = Duration::from_millis(15);
    let mut next = Instant::now() + period;
    let mut buf = [0u8; 256];
    let mut was_lifted = false;
    while !stop.load(Ordering::Relaxed) {
        let l = lifted.load(Ordering::Relaxed);
        if l != was_lifted {
            robot.set_wheel_drop(l);
            was_lifted = l;
        }
        let n = pty.read(&mut buf);
        if n > 0 {
            let host_baud = pty.host_baud();
            let reply = match config.sim.lock() {
                Ok(sim) => robot.receive(&buf[..n], host_baud, &sim),
                Err(_) => return,
            };
            if !reply.is_empty() && pty.write(&reply).is_err() {
                continue;
            }
        }
        if Instant::now() >= next {
            next += period;
            let frame = match config.sim.lock() {
                Ok(mut sim) => robot.tick(&mut sim),
                Err(_) => return,
            };
            if let Some(frame) = frame
                && pty.host_baud() == crate::device::BAUD
            {
                let _ = pty.write(&frame);
            }
        }
    }
}
