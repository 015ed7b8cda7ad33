use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::Args;
use rfidbot_msgs::{Message, PoseStamped, Record, topics};
use rfidbot_runtime::{Behavior, RobotConfig, RunOptions, Teleop, TeleopKey};
use rfidbot_sim::{SimConfig, Simulator, World};

/// Run the robot: the Create, the laser and the RFID reader on one bus, the behaviour, the
/// recorder (MCAP) and a live status line. Ctrl-C stops the motors first, then finishes the log.
///
/// With --sim WORLD the three devices are simulated on pseudo-terminals and the real drivers
/// run against them: the whole stack over real serial I/O, with the simulator's ground truth
/// recorded as well.
///
/// Examples:
///   rfidbot run --config robot.toml
///   rfidbot run --sim seed-test1 --duration 60 -o sim.mcap
///   rfidbot run --sim hospital --teleop
#[derive(Args, Debug)]
#[command(verbatim_doc_comment)]
pub struct RunArgs {
    /// robot.toml (see `rfidbot config --example`); defaults when absent
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Simulate the devices in this world (shipped name or file) instead of using hardware
    #[arg(long, value_name = "WORLD")]
    sim: Option<String>,
    /// The log to write (default: LOG_DIR/run-<unix time>.mcap)
    #[arg(short, long, value_name = "FILE")]
    output: Option<PathBuf>,
    /// Stop after this many seconds
    #[arg(long, value_name = "S")]
    duration: Option<f64>,
    /// Devices that must come up, e.g. laser,create (overrides robot.toml's [run] require)
    #[arg(long, value_delimiter = ',', value_name = "DEVICES")]
    require: Option<Vec<String>>,
    /// Drive from the keyboard: arrows or WASD, space stops, t switches to the hallway drive
    /// and back, q quits
    #[arg(long)]
    teleop: bool,
    /// No status line
    #[arg(long, short)]
    quiet: bool,
    /// Simulation seed
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Simulation fault: the laser stops sending scans after N scans ...
    #[arg(long, value_name = "N")]
    laser_stall_after: Option<u64>,
    /// ... for this many scans
    #[arg(long, default_value_t = 20, value_name = "N")]
    laser_stall_scans: u64,
    /// Simulation fault: the RFID reader reboots after N commands
    #[arg(long, value_name = "N")]
    rfid_reboot_after: Option<u64>,
}

/// The simulated devices of `--sim`, alive while it is.
struct SimDevices {
    _create: create_oi::mock::MockCreate,
    _laser: urg::mock::MockScanner,
    _rfid: m5e::mock::MockReader,
    dir: PathBuf,
}

impl Drop for SimDevices {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

impl RunArgs {
    pub fn run(self) -> Result<()> {
        let mut config = match &self.config {
            Some(p) => RobotConfig::load(p)?,
            None => RobotConfig::default(),
        };
        if let Some(r) = &self.require {
            for d in r {
                if !rfidbot_runtime::config::DEVICES.contains(&d.as_str()) {
                    bail!("--require: unknown device {d:?} (laser, create, rfid)");
                }
            }
            config.run.require = r.clone();
        }
        if let Some(d) = self.duration
            && !(d > 0.0 && d.is_finite())
        {
            bail!("--duration must be a positive number of seconds");
        }
        let mut sampler = None;
        let _sim_devices = match &self.sim {
            Some(world) => {
                let (devices, s) = self.start_sim(world, &mut config)?;
                sampler = Some(s);
                Some(devices)
            }
            None => None,
        };
        let output = match &self.output {
            Some(p) => p.clone(),
            None => {
                std::fs::create_dir_all(&config.log.dir)
                    .with_context(|| format!("cannot create {}", config.log.dir))?;
                PathBuf::from(&config.log.dir).join(format!("run-{}.mcap", rfidbot_serial::now().decimal(0)))
            }
        };
        let teleop = self.teleop.then(|| Teleop::new(Behavior::Teleop));
        if teleop.is_some() && !std::io::IsTerminal::is_terminal(&std::io::stdin()) {
            bail!("--teleop needs a terminal to read keys from");
        }
        let options = RunOptions {
            config,
            log_path: output.clone(),
            duration: self.duration.map(Duration::from_secs_f64),
            teleop: teleop.clone(),
            sampler,
            status_line: !self.quiet && teleop.is_none(),
        };
        let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
        eprintln!("recording to {}; Ctrl-C to stop", output.display());
        let summary = rt.block_on(async move {
            let (quit_tx, quit_rx) = tokio::sync::oneshot::channel::<()>();
            let keyboard = teleop.map(|t| std::thread::spawn(move || keyboard(t, quit_tx)));
            let shutdown = async move {
                // Without a keyboard the quit sender is gone at once: that is not a quit.
                let quit = async {
                    if quit_rx.await.is_err() {
                        std::future::pending::<()>().await
                    }
                };
                tokio::select! {
                    _ = super::interrupted() => {}
                    _ = quit => {}
                }
            };
            let r = rfidbot_runtime::run(options, shutdown).await;
            if let Some(k) = keyboard {
                let _ = crossterm::terminal::disable_raw_mode();
                drop(k);
            }
            r
        });
        let summary = summary.map_err(anyhow::Error::msg)?;
        let r = &summary.recorder;
        println!(
            "wrote {} records to {} ({} dropped by the recorder; latency p50 {:.2} ms, p99 {:.2} ms)",
            r.records,
            output.display(),
            r.dropped,
            r.latency_p50_us as f64 / 1000.0,
            r.latency_p99_us as f64 / 1000.0
        );
        for d in summary.devices.values() {
            let counters: Vec<String> = d.counters.iter().map(|(k, v)| format!("{k} {v}")).collect();
            println!("  {}: {} {} ({})", d.device, d.level, d.message, counters.join(", "));
        }
        Ok(())
    }

    fn start_sim(
        &self,
        world: &str,
        config: &mut RobotConfig,
    ) -> Result<(SimDevices, (Duration, rfidbot_runtime::Sampler))> {
        let world = World::load(world)?;
        let sim = Arc::new(Mutex::new(Simulator::new(
            &world,
            SimConfig { seed: self.seed, ..SimConfig::default() },
        )));
        let dir = std::env::temp_dir().join(format!("rfidbot-sim-{}", std::process::id()));
        std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let (create_link, laser_link, rfid_link) =
            (dir.join("create"), dir.join("laser"), dir.join("rfidreader"));
        let create = create_oi::mock::MockCreate::start(create_oi::mock::MockConfig {
            link: create_link.clone(),
            sim: sim.clone(),
            faults: Default::default(),
            seed: self.seed,
        })?;
        let laser = urg::mock::MockScanner::start(urg::mock::MockConfig {
            endpoint: urg::mock::Endpoint::Pty(laser_link.clone()),
            params: urg::Params::urg_04lx(),
            sim: sim.clone(),
            faults: urg::device::Faults {
                stall_after: self.laser_stall_after,
                stall_scans: self.laser_stall_scans,
                ..Default::default()
            },
            seed: self.seed,
        })?;
        let rfid = m5e::mock::MockReader::start(m5e::mock::MockConfig {
            link: rfid_link.clone(),
            source: m5e::mock::TagSource::World(sim.clone()),
            faults: m5e::device::Faults { reboot_after: self.rfid_reboot_after, ..Default::default() },
            seed: self.seed,
            booted: false,
        })?;
        config.create.port = create_link.display().to_string();
        config.laser.port = laser_link.display().to_string();
        config.rfid.port = rfid_link.display().to_string();
        eprintln!("simulating {} on {}", world.name, dir.display());
        let mut first = true;
        let sampler: rfidbot_runtime::Sampler = Box::new(move || {
            let Ok(s) = sim.lock() else { return vec![] };
            let now = rfidbot_serial::now();
            let mut out = vec![];
            if first {
                first = false;
                let mut tags = s.ground_truth_tags();
                tags.time = now;
                out.push(tags);
            }
            out.push(Record::new(
                now,
                topics::GROUND_TRUTH_POSE,
                Message::Pose(PoseStamped { frame_id: "map".into(), pose: s.truth() }),
            ));
            out
        });
        Ok((
            SimDevices { _create: create, _laser: laser, _rfid: rfid, dir },
            (Duration::from_millis(15), sampler),
        ))
    }
}

/// Reads keys in raw mode until q (or Ctrl-C) and turns them into teleop presses.
fn keyboard(teleop: Teleop, quit: tokio::sync::oneshot::Sender<()>) {
    use crossterm::event::{Event, KeyCode, KeyEventKind, KeyModifiers, read};
    if crossterm::terminal::enable_raw_mode().is_err() {
        let _ = quit.send(());
        return;
    }
    eprint!("teleop: arrows/WASD drive, space stops, t toggles hallway drive, q quits\r\n");
    loop {
        let Ok(Event::Key(k)) = read() else { continue };
        if k.kind != KeyEventKind::Press {
            continue;
        }
        let key = match k.code {
            KeyCode::Up | KeyCode::Char('w') => TeleopKey::Forward,
            KeyCode::Down | KeyCode::Char('s') => TeleopKey::Back,
            KeyCode::Left | KeyCode::Char('a') => TeleopKey::Left,
            KeyCode::Right | KeyCode::Char('d') => TeleopKey::Right,
            KeyCode::Char(' ') => TeleopKey::Stop,
            KeyCode::Char('t') => TeleopKey::Toggle,
            KeyCode::Char('q') => break,
            KeyCode::Char('c') if k.modifiers.contains(KeyModifiers::CONTROL) => break,
            _ => continue,
        };
        let (mode, cmd) = teleop.press(key);
        eprint!("\r{mode:?}: {:+.2} m/s {:+.2} rad/s\x1b[K", cmd.linear, cmd.angular);
    }
    let _ = crossterm::terminal::disable_raw_mode();
    eprint!("\r\n");
    let _ = quit.send(());
}
