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
}

impl ProbeCommand {
    pub fn run(self) -> Result<()> {
        match self {
            ProbeCommand::M5e(a) => a.run(),
        }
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
