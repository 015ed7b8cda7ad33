//! The simulated reader on a pseudo-terminal: a host opens the link's path as if it were the
//! reader's serial port. The reader hears the host only at its own baud rate, read from the
//! pseudo-terminal's settings, exactly as a real UART would (or would not).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rfidbot_msgs::Epc;
use rfidbot_serial::PtyLink;
use rfidbot_sim::Simulator;

use crate::device::{Faults, SimulatedReader};
use crate::message::TagRecord;

/// Where the simulated reader's tags come from.
#[derive(Clone)]
pub enum TagSource {
    /// A fixed list of tags, each heard in every search with about this RSSI (dBm).
    Fixed(Vec<(Epc, i8)>),
    /// The simulator's RFID model at the robot's current pose.
    World(Arc<Mutex<Simulator>>),
}

/// How to run the mock.
#[derive(Clone)]
pub struct MockConfig {
    /// Path of the link to create (a symlink to the pseudo-terminal).
    pub link: PathBuf,
    /// Tags.
    pub source: TagSource,
    /// Faults to inject.
    pub faults: Faults,
    /// Seed for faults and the fixed tags' noise.
    pub seed: u64,
    /// Start with the application already running at 230400 baud.
    pub booted: bool,
}

/// A running mock. Dropping it stops the mock and removes the link.
pub struct MockReader {
    link: PathBuf,
    stop: Arc<AtomicBool>,
    reboot: Arc<AtomicBool>,
    commands: Arc<AtomicU64>,
    thread: Option<JoinHandle<()>>,
}

impl MockReader {
    /// Creates the pseudo-terminal, links it at `config.link` and starts answering.
    pub fn start(config: MockConfig) -> std::io::Result<MockReader> {
        let pty = PtyLink::create(&config.link)?;
        let stop = Arc::new(AtomicBool::new(false));
        let reboot = Arc::new(AtomicBool::new(false));
        let commands = Arc::new(AtomicU64::new(0));
        let (stop2, reboot2, commands2) = (stop.clone(), reboot.clone(), commands.clone());
        let link = config.link.clone();
        let thread = std::thread::Builder::new()
            .name("mock-m5e".into())
            .spawn(move || serve(config, pty, stop2, reboot2, commands2))?;
        Ok(MockReader { link, stop, reboot, commands, thread: Some(thread) })
    }

    /// The path hosts open.
    pub fn link(&self) -> &Path {
        &self.link
    }

    /// Power-cycles the reader now (it falls back to its bootloader at 9600 baud).
    pub fn power_cycle(&self) {
        self.reboot.store(true, Ordering::Relaxed);
    }

    /// Commands the reader has answered.
    pub fn commands(&self) -> u64 {
        self.commands.load(Ordering::Relaxed)
    }
}

impl Drop for MockReader {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn serve(
    config: MockConfig,
    mut pty: PtyLink,
    stop: Arc<AtomicBool>,
    reboot: Arc<AtomicBool>,
    commands: Arc<AtomicU64>,
) {
    let mut reader = if config.booted {
        SimulatedReader::booted(config.faults.clone(), config.seed, 230_400)
    } else {
        SimulatedReader::new(config.faults.clone(), config.seed)
    };
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed ^ 0x5EED);
    let mut buf = [0u8; 512];
    while !stop.load(Ordering::Relaxed) {
        if reboot.swap(false, Ordering::Relaxed) {
            reader.reboot();
        }
        let n = pty.read(&mut buf);
        if n == 0 {
            continue;
        }
        let host_baud = pty.host_baud();
        let mut search = |timeout_ms: u16| search(&config.source, timeout_ms, &mut rng);
        let replies = reader.receive(&buf[..n], host_baud, &mut search);
        commands.store(reader.commands(), Ordering::Relaxed);
        for reply in replies {
            if !reply.delay.is_zero() {
                std::thread::sleep(reply.delay);
            }
            if pty.write(&reply.bytes).is_err() {
                break;
            }
        }
        if let Some(stall) = reader.stall_duration() {
            std::thread::sleep(stall);
            // Whatever the host sent meanwhile is lost.
            pty.discard_input();
        }
    }
}

fn search(source: &TagSource, timeout_ms: u16, rng: &mut ChaCha8Rng) -> Vec<TagRecord> {
    let record = |epc: &Epc, rssi: i8, count: u8, freq: Option<u32>| TagRecord {
        read_count: Some(count),
        rssi_dbm: Some(rssi),
        antenna: Some(0x11),
        frequency_khz: freq,
        timestamp_ms: None,
        phase: None,
        protocol: Some(0x05),
        pc: 0x3000,
        epc: epc.to_bytes(),
        tag_crc: 0x1234,
    };
    match source {
        TagSource::Fixed(tags) => {
            let freq = 902_750 + 500 * rng.random_range(0..50u32);
            tags.iter()
                .map(|(epc, rssi)| {
                    let noisy = (i16::from(*rssi) + rng.random_range(-2..=2)).clamp(-128, 0) as i8;
                    record(epc, noisy, 1 + (timeout_ms / 25).min(3) as u8, Some(freq))
                })
                .collect()
        }
        TagSource::World(sim) => {
            let Ok(mut sim) = sim.lock() else { return vec![] };
            let (reads, freq) = sim.rfid_cycle();
            reads
                .reads
                .iter()
                .map(|r| {
                    record(&r.epc, r.rssi_dbm.clamp(-128, 0) as i8, r.read_count.min(255) as u8, Some(freq))
                })
                .collect()
        }
    }
}
