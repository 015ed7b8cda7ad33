use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use m5e::device::Faults;
use m5e::mock::{MockConfig, MockReader, TagSource};
use rfidbot_msgs::Epc;
use rfidbot_sim::{SimConfig, Simulator, World};

/// Run a simulated device on a pseudo-terminal, for drivers and clients to talk to.
///
/// The device speaks the real wire protocol; open the link path as its serial port.
/// Ctrl-C stops it and removes the link.
#[derive(Subcommand, Debug)]
pub enum MockCommand {
    M5e(MockM5eArgs),
    Create(MockCreateArgs),
    Urg(MockUrgArgs),
}

impl MockCommand {
    pub fn run(self) -> Result<()> {
        match self {
            MockCommand::M5e(a) => a.run(),
            MockCommand::Create(a) => a.run(),
            MockCommand::Urg(a) => a.run(),
        }
    }
}

/// A simulated iRobot Create 1 (Open Interface v2, 57600 baud).
///
/// It starts switched on with the OI off, follows the OI's modes (Passive ignores drive
/// commands; Safe drops to Passive on a wheel drop), answers Sensors and Query List, streams
/// every 15 ms, and drives a simulated body in WORLD (it bumps into walls); the battery drains.
///
/// Example:
///   rfidbot mock create --link /tmp/create --world seed-test1
#[derive(Args, Debug)]
#[command(verbatim_doc_comment)]
pub struct MockCreateArgs {
    /// Where to create the link to the pseudo-terminal
    #[arg(long, value_name = "PATH")]
    link: PathBuf,
    /// The world the robot drives in (shipped name or file)
    #[arg(long, value_name = "WORLD", default_value = "seed-test1")]
    world: String,
    /// Seed for the simulator and faults
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Probability that each byte the robot sends is corrupted
    #[arg(long, default_value_t = 0.0, value_name = "P")]
    corrupt_rate: f64,
    /// Probability that a stream frame is not sent
    #[arg(long, default_value_t = 0.0, value_name = "P")]
    drop_rate: f64,
    /// After N stream frames, send none for --stall-frames frames
    #[arg(long, value_name = "N")]
    stall_after: Option<u64>,
    /// How many frames a stall lasts (15 ms each)
    #[arg(long, default_value_t = 133, value_name = "N")]
    stall_frames: u64,
}

impl MockCreateArgs {
    pub fn run(self) -> Result<()> {
        check_probabilities(&[("--corrupt-rate", self.corrupt_rate), ("--drop-rate", self.drop_rate)])?;
        let world = World::load(&self.world)?;
        let sim = Arc::new(Mutex::new(Simulator::new(
            &world,
            SimConfig { seed: self.seed, ..SimConfig::default() },
        )));
        let faults = create_oi::device::Faults {
            corrupt_rate: self.corrupt_rate,
            drop_rate: self.drop_rate,
            stall_after: self.stall_after,
            stall_frames: self.stall_frames,
        };
        let config = create_oi::mock::MockConfig { link: self.link.clone(), sim, faults, seed: self.seed };
        let mock = create_oi::mock::MockCreate::start(config)
            .with_context(|| format!("cannot create the link {}", self.link.display()))?;
        eprintln!(
            "simulated Create on {} in {} (57600 baud); Ctrl-C to stop",
            mock.link().display(),
            world.name
        );
        wait_for_ctrl_c()?;
        drop(mock);
        Ok(())
    }
}

/// Fault options shared by the simulated devices.
#[derive(Args, Debug, Clone)]
pub struct FaultArgs {
    /// Probability that each byte the device sends is corrupted
    #[arg(long, default_value_t = 0.0, value_name = "P")]
    corrupt_rate: f64,
    /// Probability that a reply is not sent
    #[arg(long, default_value_t = 0.0, value_name = "P")]
    drop_rate: f64,
    /// Reboot (into the bootloader) after N commands
    #[arg(long, value_name = "N")]
    reboot_after: Option<u64>,
    /// Stop answering after N commands ...
    #[arg(long, value_name = "N")]
    stall_after: Option<u64>,
    /// ... for this many seconds
    #[arg(long, default_value_t = 2.0, value_name = "S")]
    stall_for: f64,
}

impl FaultArgs {
    fn faults(&self) -> Result<Faults> {
        check_probabilities(&[("--corrupt-rate", self.corrupt_rate), ("--drop-rate", self.drop_rate)])?;
        if !(self.stall_for >= 0.0 && self.stall_for.is_finite()) {
            bail!("--stall-for must be a non-negative number of seconds");
        }
        Ok(Faults {
            corrupt_rate: self.corrupt_rate,
            drop_rate: self.drop_rate,
            reboot_after: self.reboot_after,
            stall_after: self.stall_after,
            stall_for: Duration::from_secs_f64(self.stall_for),
        })
    }
}

/// A simulated ThingMagic M5e RFID reader.
///
/// It starts in its bootloader at 9600 baud (or running at 230400 with --booted), answers only
/// at its own baud rate, and reports the tags of a simulated world (antenna at the robot's start
/// pose) or a fixed list.
///
/// Examples:
///   rfidbot mock m5e --link /tmp/rfid --world seed-test1
///   rfidbot mock m5e --link /tmp/rfid --tag 300833b2ddd9014000000001:-55 --corrupt-rate 0.01
#[derive(Args, Debug)]
#[command(verbatim_doc_comment)]
pub struct MockM5eArgs {
    /// Where to create the link to the pseudo-terminal
    #[arg(long, value_name = "PATH")]
    link: PathBuf,
    /// Report the tags of this world (shipped name or file)
    #[arg(long, value_name = "WORLD", conflicts_with = "tag")]
    world: Option<String>,
    /// Report this tag in every search: EPC:RSSI (dBm); repeat for more
    #[arg(long, value_name = "EPC:RSSI")]
    tag: Vec<String>,
    /// Seed for faults, noise and the world's RFID model
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Start with the application running at 230400 baud
    #[arg(long)]
    booted: bool,
    #[command(flatten)]
    faults: FaultArgs,
}

fn parse_tag(s: &str) -> Result<(Epc, i8)> {
    let (epc, rssi) = s.split_once(':').with_context(|| format!("--tag {s:?}: expected EPC:RSSI"))?;
    let epc: Epc = epc.parse().map_err(|e| anyhow::anyhow!("--tag {s:?}: {e}"))?;
    let rssi: i8 =
        rssi.parse().with_context(|| format!("--tag {s:?}: RSSI must be a whole number of dBm, -128..0"))?;
    Ok((epc, rssi))
}

impl MockM5eArgs {
    pub fn run(self) -> Result<()> {
        let source = match &self.world {
            Some(w) => {
                let world = World::load(w)?;
                TagSource::World(Arc::new(Mutex::new(Simulator::new(
                    &world,
                    SimConfig { seed: self.seed, ..SimConfig::default() },
                ))))
            }
            None if self.tag.is_empty() => bail!("give the tags to report: --world WORLD or --tag EPC:RSSI"),
            None => TagSource::Fixed(self.tag.iter().map(|t| parse_tag(t)).collect::<Result<_>>()?),
        };
        let config = MockConfig {
            link: self.link.clone(),
            source,
            faults: self.faults.faults()?,
            seed: self.seed,
            booted: self.booted,
        };
        let mock = MockReader::start(config)
            .with_context(|| format!("cannot create the link {}", self.link.display()))?;
        eprintln!(
            "simulated M5e on {} ({}); Ctrl-C to stop",
            mock.link().display(),
            if self.booted { "running at 230400 baud" } else { "bootloader at 9600 baud" }
        );
        wait_for_ctrl_c()?;
        drop(mock);
        Ok(())
    }
}

/// Fails naming the option when a fault probability is outside 0..1.
fn check_probabilities(options: &[(&str, f64)]) -> Result<()> {
    for (name, p) in options {
        if !(0.0..=1.0).contains(p) {
            bail!("{name} must be a probability between 0 and 1, not {p}");
        }
    }
    Ok(())
}

/// Blocks until SIGINT or SIGTERM.
pub fn wait_for_ctrl_c() -> Result<()> {
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    rt.block_on(super::interrupted());
    Ok(())
}

/// A simulated Hokuyo scanner speaking SCIP 2.0, on a pseudo-terminal or a TCP port.
///
/// It answers SCIP2.0, VV, PP, II, BM, QT, RS, SS, HS, TM, GD/GS and MD/MS as the
/// specification shows, ray-casting into WORLD from the robot's start pose.
///
/// Examples:
///   rfidbot mock urg --link /tmp/laser --world seed-test1
///   rfidbot mock urg --tcp 127.0.0.1:10940 --model utm-30lx
#[derive(Args, Debug)]
#[command(verbatim_doc_comment)]
pub struct MockUrgArgs {
    /// Where to create the link to the pseudo-terminal
    #[arg(long, value_name = "PATH", required_unless_present = "tcp", conflicts_with = "tcp")]
    link: Option<PathBuf>,
    /// Listen on this TCP address instead (as Ethernet models do)
    #[arg(long, value_name = "ADDR")]
    tcp: Option<std::net::SocketAddr>,
    /// The world it scans (shipped name or file)
    #[arg(long, value_name = "WORLD", default_value = "seed-test1")]
    world: String,
    /// The scanner model
    #[arg(long, default_value = "urg-04lx", value_parser = ["urg-04lx", "utm-30lx"])]
    model: String,
    /// Seed for the simulator, noise and faults
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Probability that a data line carries a wrong sum
    #[arg(long, default_value_t = 0.0, value_name = "P")]
    bad_sum_rate: f64,
    /// Probability that a data line is left out
    #[arg(long, default_value_t = 0.0, value_name = "P")]
    drop_line_rate: f64,
    /// After N scans, send none for --stall-scans scans
    #[arg(long, value_name = "N")]
    stall_after: Option<u64>,
    /// How many scans a stall lasts
    #[arg(long, default_value_t = 20, value_name = "N")]
    stall_scans: u64,
}

impl MockUrgArgs {
    pub fn run(self) -> Result<()> {
        check_probabilities(&[
            ("--bad-sum-rate", self.bad_sum_rate),
            ("--drop-line-rate", self.drop_line_rate),
        ])?;
        let world = World::load(&self.world)?;
        let sim = Arc::new(Mutex::new(Simulator::new(
            &world,
            SimConfig { seed: self.seed, ..SimConfig::default() },
        )));
        let params = if self.model == "utm-30lx" { urg::Params::utm_30lx() } else { urg::Params::urg_04lx() };
        let endpoint = match (&self.link, self.tcp) {
            (_, Some(addr)) => urg::mock::Endpoint::Tcp(addr),
            (Some(path), None) => urg::mock::Endpoint::Pty(path.clone()),
            (None, None) => bail!("give --link PATH or --tcp ADDR"),
        };
        let faults = urg::device::Faults {
            bad_sum_rate: self.bad_sum_rate,
            drop_line_rate: self.drop_line_rate,
            stall_after: self.stall_after,
            stall_scans: self.stall_scans,
        };
        let config = urg::mock::MockConfig {
            endpoint: endpoint.clone(),
            params: params.clone(),
            sim,
            faults,
            seed: self.seed,
        };
        let mock = urg::mock::MockScanner::start(config).context("cannot start the simulated scanner")?;
        let place = match (&endpoint, mock.local_addr()) {
            (_, Some(addr)) => format!("tcp {addr}"),
            (urg::mock::Endpoint::Pty(p), None) => p.display().to_string(),
            _ => String::new(),
        };
        eprintln!("simulated {} on {place} in {}; Ctrl-C to stop", params.model, world.name);
        wait_for_ctrl_c()?;
        drop(mock);
        Ok(())
    }
}
