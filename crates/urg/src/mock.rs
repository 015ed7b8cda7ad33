//! The simulated scanner on a pseudo-terminal or a TCP port (as Ethernet models, port 10940).
//! Its readings are ray-cast into the simulator's world from the robot's current pose.

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rfidbot_serial::PtyLink;
use rfidbot_sim::{LaserConfig, Simulator};

use crate::device::{Faults, SimulatedScanner};
use crate::params::Params;

/// Where hosts reach the mock.
#[derive(Clone, Debug)]
pub enum Endpoint {
    /// A symlink to a pseudo-terminal.
    Pty(PathBuf),
    /// A TCP address to listen on (port 0: any free port).
    Tcp(SocketAddr),
}

/// How to run the mock.
#[derive(Clone)]
pub struct MockConfig {
    /// Where.
    pub endpoint: Endpoint,
    /// The model's parameters.
    pub params: Params,
    /// The simulator it scans (shared with the other simulated devices).
    pub sim: Arc<Mutex<Simulator>>,
    /// Faults.
    pub faults: Faults,
    /// Seed for noise and faults.
    pub seed: u64,
}

/// A running mock; dropping it stops it (and removes a pty link).
pub struct MockScanner {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    local: Option<SocketAddr>,
}

impl MockScanner {
    /// Starts the scanner.
    pub fn start(config: MockConfig) -> std::io::Result<MockScanner> {
        let stop = Arc::new(AtomicBool::new(false));
        let stop2 = stop.clone();
        let (io, local) = match &config.endpoint {
            Endpoint::Pty(path) => (Io::Pty(Box::new(PtyLink::create(path)?)), None),
            Endpoint::Tcp(addr) => {
                let l = TcpListener::bind(addr)?;
                l.set_nonblocking(true)?;
                let local = l.local_addr()?;
                (Io::Tcp { listener: l, client: None }, Some(local))
            }
        };
        let thread =
            std::thread::Builder::new().name("mock-urg".into()).spawn(move || serve(config, io, stop2))?;
        Ok(MockScanner { stop, thread: Some(thread), local })
    }

    /// The TCP address it listens on, for a TCP mock.
    pub fn local_addr(&self) -> Option<SocketAddr> {
        self.local
    }
}

impl Drop for MockScanner {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

enum Io {
    Pty(Box<PtyLink>),
    Tcp { listener: TcpListener, client: Option<TcpStream> },
}

impl Io {
    fn read(&mut self, buf: &mut [u8]) -> usize {
        match self {
            Io::Pty(p) => p.read(buf),
            Io::Tcp { listener, client } => {
                if client.is_none() {
                    match listener.accept() {
                        Ok((s, _)) => {
                            let _ = s.set_read_timeout(Some(Duration::from_millis(5)));
                            let _ = s.set_nodelay(true);
                            *client = Some(s);
                        }
                        Err(_) => {
                            std::thread::sleep(Duration::from_millis(5));
                            return 0;
                        }
                    }
                }
                let Some(s) = client.as_mut() else { return 0 };
                match s.read(buf) {
                    // The client went away: wait for the next.
                    Ok(0) => {
                        *client = None;
                        0
                    }
                    Ok(n) => n,
                    Err(e)
                        if matches!(
                            e.kind(),
                            std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                        ) =>
                    {
                        0
                    }
                    Err(_) => {
                        *client = None;
                        0
                    }
                }
            }
        }
    }

    fn write(&mut self, bytes: &[u8]) {
        match self {
            Io::Pty(p) => {
                let _ = p.write(bytes);
            }
            Io::Tcp { client, .. } => {
                if let Some(s) = client.as_mut()
                    && s.write_all(bytes).is_err()
                {
                    *client = None;
                }
            }
        }
    }
}

fn laser_of(p: &Params, base: &LaserConfig) -> LaserConfig {
    LaserConfig {
        first_step: p.amin,
        last_step: p.amax,
        front_step: p.afrt,
        steps_per_turn: p.ares,
        min_mm: p.dmin,
        max_mm: p.dmax,
        period_s: p.period_s(),
        ..base.clone()
    }
}

fn serve(config: MockConfig, mut io: Io, stop: Arc<AtomicBool>) {
    let mut scanner = SimulatedScanner::new(config.params.clone(), config.faults.clone(), config.seed);
    let laser = match config.sim.lock() {
        Ok(s) => laser_of(&config.params, &s.config().laser),
        Err(_) => return,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed ^ 0x0A5E);
    let started = Instant::now();
    let period = Duration::from_secs_f64(config.params.period_s());
    let mut next_scan = started + period;
    let mut buf = [0u8; 512];
    let sim = config.sim.clone();
    let mut read = move || match sim.lock() {
        Ok(s) => laser.scan_mm(s.scene(), s.truth(), &mut rng),
        Err(_) => Vec::new(),
    };
    while !stop.load(Ordering::Relaxed) {
        let now_ms = started.elapsed().as_millis() as u32;
        let n = io.read(&mut buf);
        if n > 0 {
            let was_measuring = scanner.is_measuring();
            let out = scanner.receive(&buf[..n], now_ms, &mut read);
            if !out.is_empty() {
                io.write(&out);
            }
            if !was_measuring && scanner.is_measuring() {
                // A real scanner sends a stream's first scan once it has measured a whole turn
                // after the command, never in the same breath as the echo (a client reading up
                // to a blank line would take both for one message and lose the scan): the
                // first scan is the first on the schedule a period or more from now.
                let soonest = Instant::now() + period;
                while next_scan < soonest {
                    next_scan += period;
                }
            }
        }
        if Instant::now() >= next_scan {
            // A real scanner's clock stamps every scan on its own schedule; this thread may be
            // late (the machine is busy) but the timestamp it sends is the scheduled one.
            let scheduled_ms = (next_scan - started).as_millis() as u32;
            next_scan += period;
            if let Some(out) = scanner.scan(scheduled_ms, &mut read) {
                io.write(&out);
            }
        }
    }
}
