use std::time::{Duration, Instant};

use anyhow::{Result, bail};
use clap::{Args, Subcommand};
use m5e::driver::{DriverConfig, Notice, Output, run};
use m5e::{Event, Region};
use rfidbot_msgs::Message;
use tokio::sync::{mpsc, watch};

/// Talk to a device and show what it says, for bringing up hardware.
#[derive(Subcommand, Debug)]
pub enum ProbeCommand {
    M5e(ProbeM5eArgs),
    Create(ProbeCreateArgs),
    Urg(ProbeUrgArgs),
}

impl ProbeCommand {
    pub fn run(self) -> Result<()> {
        match self {
            ProbeCommand::M5e(a) => a.run(),
            ProbeCommand::Create(a) => a.run(),
            ProbeCommand::Urg(a) => a.run(),
        }
    }
}

/// Connect to an iRobot Create 1 and print its state; with --drive, turn a little and back.
///
/// Prints the OI mode, the battery (V, mAh, %), bumpers, wheel drops and cliffs. With --drive
/// it turns on the spot a quarter turn left and back, printing the odometry (the driver's safety
/// stops stay on). Exits 1 if the port cannot be opened or the robot sends no sensor stream.
///
/// Example:
///   rfidbot probe create /dev/robot/create --drive
#[derive(Args, Debug)]
#[command(verbatim_doc_comment)]
pub struct ProbeCreateArgs {
    /// Serial port (or a mock's link)
    port: String,
    /// Turn a little on the spot and back
    #[arg(long)]
    drive: bool,
}

impl ProbeCreateArgs {
    pub fn run(self) -> Result<()> {
        let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
        rt.block_on(self.probe())
    }

    async fn probe(&self) -> Result<()> {
        use create_oi::driver::{DriverConfig, Notice, Output, run};
        use rfidbot_msgs::{Odometry, RobotState, VelocityCommand};
        let (cmd_tx, cmd_rx) = mpsc::channel(16);
        let (tx, mut rx) = mpsc::channel(1024);
        let (stop_tx, stop_rx) = watch::channel(false);
        let task = tokio::spawn(run(DriverConfig::new(self.port.clone()), cmd_rx, tx, stop_rx));
        let mut state: Option<RobotState> = None;
        let mut odom: Option<Odometry> = None;
        // Waits up to `d` for outputs, keeping the latest state and odometry.
        async fn pump(
            rx: &mut mpsc::Receiver<Output>,
            d: Duration,
            state: &mut Option<RobotState>,
            odom: &mut Option<Odometry>,
        ) -> Result<()> {
            let end = tokio::time::Instant::now() + d;
            while let Ok(Some(o)) = tokio::time::timeout_at(end, rx.recv()).await {
                match o {
                    Output::Record(r) => match r.message {
                        Message::RobotState(s) => *state = Some(s),
                        Message::Odometry(o) => *odom = Some(o),
                        _ => {}
                    },
                    Output::Notice(Notice::OpenFailed { reason, .. }) => bail!(reason),
                    Output::Notice(Notice::Session(create_oi::Event::Stopped(r))) => {
                        println!("stopped: {r:?}")
                    }
                    Output::Notice(_) => {}
                }
            }
            Ok(())
        }
        let outcome = async {
            pump(&mut rx, Duration::from_millis(700), &mut state, &mut odom).await?;
            let Some(s) = state else {
                bail!(
                    "{}: no sensor stream from the robot (is it a Create 1, switched on, at 57600 baud?)",
                    self.port
                )
            };
            let b = s.battery;
            println!("OI mode {:?}", s.oi_mode);
            println!(
                "battery {:.2} V, {} mA, {} °C, {}/{} mAh ({:.0} %)",
                f64::from(b.voltage_mv) / 1000.0,
                b.current_ma,
                b.temperature_c,
                b.charge_mah,
                b.capacity_mah,
                b.percent()
            );
            println!(
                "bumpers left {} right {}; wheel drops left {} right {} caster {}",
                s.bumps.left, s.bumps.right, s.wheel_drops.left, s.wheel_drops.right, s.wheel_drops.caster
            );
            let c = s.cliffs;
            println!(
                "cliffs left {} front-left {} front-right {} right {}",
                c.left, c.front_left, c.front_right, c.right
            );
            if self.drive {
                for (label, w) in [("left", 0.8), ("back", -0.8)] {
                    let end = tokio::time::Instant::now() + Duration::from_millis(2000);
                    while tokio::time::Instant::now() < end {
                        cmd_tx.send(VelocityCommand { linear: 0.0, angular: w }).await?;
                        pump(&mut rx, Duration::from_millis(100), &mut state, &mut odom).await?;
                    }
                    cmd_tx.send(VelocityCommand::default()).await?;
                    pump(&mut rx, Duration::from_millis(400), &mut state, &mut odom).await?;
                    if let Some(o) = &odom {
                        println!(
                            "turned {label}: odometry x {:.3} m, y {:.3} m, heading {:.1}°",
                            o.pose.x,
                            o.pose.y,
                            o.pose.theta.to_degrees()
                        );
                    }
                }
            }
            Ok(())
        }
        .await;
        let _ = stop_tx.send(true);
        let _ = task.await;
        outcome
    }
}

/// Boot and configure an M5e RFID reader, then print every tag read.
///
/// Prints the firmware and hardware versions, the region and read power, then each read
/// (EPC, RSSI, antenna) for the given time, and a summary. Exits 1 if the port cannot be
/// opened or nothing answers at 230400 or 9600 baud.
///
/// Example:
///   rfidbot probe m5e /dev/robot/rfidreader --seconds 5
#[derive(Args, Debug)]
#[command(verbatim_doc_comment)]
pub struct ProbeM5eArgs {
    /// Serial port (or a mock's link)
    port: String,
    /// How long to read, seconds
    #[arg(long, default_value_t = 5.0)]
    seconds: f64,
    /// Region: na, eu, kr, in, jp, prc, eu2, eu3, open
    #[arg(long, default_value = "na")]
    region: String,
    /// Read power, dBm (at most 30)
    #[arg(long, default_value_t = 30.0)]
    power: f64,
}

impl ProbeM5eArgs {
    pub fn run(self) -> Result<()> {
        let Some(region) = Region::from_name(&self.region) else {
            bail!("unknown region {:?}; expected na, eu, kr, in, jp, prc, eu2, eu3 or open", self.region);
        };
        if !(5.0..=30.0).contains(&self.power) {
            bail!("--power must be between 5 and 30 dBm, not {}", self.power);
        }
        if !(self.seconds > 0.0 && self.seconds.is_finite()) {
            bail!("--seconds must be positive");
        }
        let mut config = DriverConfig::new(self.port.clone());
        config.session.region = region;
        config.session.read_power_cdbm = (self.power * 100.0).round() as u16;
        let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
        rt.block_on(self.probe(config))
    }

    async fn probe(&self, config: DriverConfig) -> Result<()> {
        let (tx, mut rx) = mpsc::channel(256);
        let (stop_tx, stop_rx) = watch::channel(false);
        let task = tokio::spawn(run(config.clone(), tx, stop_rx));
        let mut connected_at = None;
        let mut no_answer = 0;
        let (mut reads, mut cycles) = (0u64, 0u64);
        let mut last_stats = None;
        let outcome = loop {
            let wait = match connected_at {
                Some(t) => {
                    Duration::from_secs_f64(self.seconds).saturating_sub(Instant::now().duration_since(t))
                }
                None => Duration::from_secs(30),
            };
            let msg = match tokio::time::timeout(wait, rx.recv()).await {
                Ok(Some(m)) => m,
                Ok(None) => break Err(anyhow::anyhow!("the driver stopped")),
                Err(_) if connected_at.is_some() => break Ok(()),
                Err(_) => break Err(anyhow::anyhow!("{}: no answer within 30 s", self.port)),
            };
            match msg {
                Output::Notice(Notice::OpenFailed { reason, .. }) => break Err(anyhow::anyhow!(reason)),
                Output::Notice(Notice::Session(Event::NoAnswer { baud })) => {
                    println!("no answer at {baud} baud");
                    no_answer += 1;
                    if no_answer >= 4 {
                        break Err(anyhow::anyhow!(
                            "{}: no answer at 230400 or 9600 baud (is it an M5e, powered, on this port?)",
                            self.port
                        ));
                    }
                }
                Output::Notice(Notice::Session(Event::Connected { version, booted })) => {
                    let v = version;
                    let dotted =
                        |b: [u8; 4]| b.iter().map(|x| format!("{x:02x}")).collect::<Vec<_>>().join(".");
                    println!(
                        "reader: {} (hardware {}), firmware {} of {}, bootloader {}",
                        v.model(),
                        dotted(v.hardware),
                        dotted(v.firmware_version),
                        dotted(v.firmware_date),
                        dotted(v.bootloader)
                    );
                    println!(
                        "{}",
                        if booted {
                            "booted the application from the bootloader"
                        } else {
                            "the application was already running"
                        }
                    );
                    println!(
                        "region {:?}, read power {:.2} dBm, antenna 1/1, Gen2; reading for {} s",
                        config.session.region,
                        f64::from(config.session.read_power_cdbm) / 100.0,
                        self.seconds
                    );
                    connected_at = Some(Instant::now());
                }
                Output::Notice(Notice::Session(Event::Error(e))) => println!("error: {e}"),
                Output::Notice(Notice::Session(e)) => println!("{e:?}"),
                Output::Notice(Notice::Disconnected { reason }) => println!("disconnected: {reason}"),
                Output::Notice(Notice::Stats(s)) => last_stats = Some(s),
                Output::Record(r) => {
                    if let Message::TagReads(t) = r.message {
                        cycles += 1;
                        for read in &t.reads {
                            reads += 1;
                            println!(
                                "{}  {:>4} dBm  antenna {}  ×{}",
                                read.epc, read.rssi_dbm, read.antenna, read.read_count
                            );
                        }
                    }
                }
            }
        };
        let _ = stop_tx.send(true);
        let _ = task.await;
        outcome?;
        let secs = connected_at.map_or(self.seconds, |t| Instant::now().duration_since(t).as_secs_f64());
        let s = last_stats.unwrap_or_default();
        println!(
            "{cycles} read cycles, {reads} reads in {secs:.1} s ({:.1} reads/s, {:.1} cycles/s); {} CRC errors, {} timeouts, {} restarts",
            reads as f64 / secs,
            cycles as f64 / secs,
            s.session.decoder.crc_errors,
            s.session.timeouts,
            s.session.restarts
        );
        Ok(())
    }
}

/// Connect to a Hokuyo scanner, print what it says about itself, and take 10 scans.
///
/// Prints VV, PP and II, then the scan rate of 10 MD scans, the invalid steps of each, and the
/// 181 one-degree ranges (−90°…+90°, nearest step) of the last. PORT is a serial device or
/// HOST:PORT for Ethernet models. Exits 1 if it cannot connect or no scan arrives.
///
/// Example:
///   rfidbot probe urg /dev/robot/laser
#[derive(Args, Debug)]
#[command(verbatim_doc_comment)]
pub struct ProbeUrgArgs {
    /// Serial port, or HOST:PORT
    port: String,
    /// Scans to take
    #[arg(long, default_value_t = 10)]
    scans: usize,
}

impl ProbeUrgArgs {
    pub fn run(self) -> Result<()> {
        let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
        rt.block_on(self.probe())
    }

    async fn probe(&self) -> Result<()> {
        use urg::driver::{DriverConfig, Notice, Output, run};
        let (tx, mut rx) = mpsc::channel(256);
        let (stop_tx, stop_rx) = watch::channel(false);
        let task = tokio::spawn(run(DriverConfig::new(self.port.clone()), tx, stop_rx));
        let mut scans = Vec::new();
        let mut started = None;
        let outcome: Result<()> = loop {
            let msg = match tokio::time::timeout(Duration::from_secs(5), rx.recv()).await {
                Ok(Some(m)) => m,
                Ok(None) => break Err(anyhow::anyhow!("the driver stopped")),
                Err(_) => break Err(anyhow::anyhow!("{}: no scan within 5 s", self.port)),
            };
            match msg {
                Output::Notice(Notice::OpenFailed { reason, .. }) => break Err(anyhow::anyhow!(reason)),
                Output::Notice(Notice::Session(urg::Event::Connected { params, version, status })) => {
                    for (what, lines) in [("VV", &version), ("II", &status)] {
                        println!("{what}:");
                        for (k, v) in lines {
                            println!("  {k}: {v}");
                        }
                    }
                    println!("PP:");
                    for l in params.info_lines() {
                        println!("  {}", l.replacen(':', ": ", 1));
                    }
                }
                Output::Notice(Notice::Session(urg::Event::Error(e))) => println!("dropped: {e}"),
                Output::Notice(Notice::Session(urg::Event::Timeout)) => {
                    println!("no scan for too long: measuring again")
                }
                Output::Notice(_) => {}
                Output::Record(r) => {
                    if let Message::Scan(s) = r.message {
                        started.get_or_insert(Instant::now());
                        let invalid = s.ranges.iter().filter(|&&x| !s.is_valid(x)).count();
                        println!("scan {}: {} steps, {invalid} invalid", scans.len() + 1, s.ranges.len());
                        scans.push(s);
                        if scans.len() >= self.scans.max(1) {
                            break Ok(());
                        }
                    }
                }
            }
        };
        let _ = stop_tx.send(true);
        let _ = task.await;
        outcome?;
        let secs = started.map_or(0.0, |t| t.elapsed().as_secs_f64());
        if scans.len() > 1 && secs > 0.0 {
            println!("{:.1} scans/s", (scans.len() - 1) as f64 / secs);
        }
        if let Some(last) = scans.last() {
            let bins = urg::downsample(last, -90.0, 181, urg::BinChoice::Nearest);
            let text: Vec<String> = bins
                .ranges
                .iter()
                .map(|r| if bins.is_valid(*r) { format!("{r:.3}") } else { "-".into() })
                .collect();
            println!("181 bins, -90..+90 deg (m; - = invalid):");
            for chunk in text.chunks(15) {
                println!("  {}", chunk.join(" "));
            }
        }
        Ok(())
    }
}
