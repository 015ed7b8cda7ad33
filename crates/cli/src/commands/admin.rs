use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::Args;
use rfidbot_msgs::{Message, topics};

use crate::input::{ReadArgs, read_in_time_order, read_log_each, say};

/// Print robot.toml's settings: --example prints the commented defaults; with FILE, checks it.
///
/// Examples:
///   rfidbot config --example > robot.toml
///   rfidbot config robot.toml
#[derive(Args, Debug)]
#[command(verbatim_doc_comment)]
pub struct ConfigArgs {
    /// Print the commented default configuration
    #[arg(long, conflicts_with = "file")]
    example: bool,
    /// A robot.toml to check
    file: Option<PathBuf>,
}

impl ConfigArgs {
    pub fn run(self) -> Result<()> {
        match (self.example, &self.file) {
            (true, _) => print!("{}", rfidbot_runtime::config::EXAMPLE),
            (false, Some(f)) => {
                let c = rfidbot_runtime::RobotConfig::load(f)?;
                println!("{}: ok", f.display());
                println!("{c:#?}");
            }
            (false, None) => bail!("give --example, or a robot.toml to check"),
        }
        Ok(())
    }
}

/// Print udev rules that name the robot's devices /dev/robot/create, laser, rfidreader and
/// webcam, with the commands that install them.
///
/// Example:
///   rfidbot udev | sudo tee /etc/udev/rules.d/99-rfidbot.rules
#[derive(Args, Debug)]
#[command(verbatim_doc_comment)]
pub struct UdevArgs {}

impl UdevArgs {
    pub fn run(self) -> Result<()> {
        print!("{}", rfidbot_runtime::config::UDEV_RULES);
        Ok(())
    }
}

/// Publish a recorded log on the bus at its original pace, as a live run would, with the
/// status line; -o records what was published (a re-recording).
///
/// The log is read as it is replayed, never whole into memory. Records up to 5 s out of time
/// order (channels recorded a little out of step, a clock stepping back) are published in
/// time order; any later than that are published as they come, and counted. Ctrl-C (or
/// SIGTERM) stops it, the recording finished with what was published; the exit code is then 130.
///
/// Examples:
///   rfidbot replay run.mcap
///   rfidbot replay run.mcap --speed 10 -o copy.mcap
#[derive(Args, Debug)]
#[command(verbatim_doc_comment)]
pub struct ReplayArgs {
    /// The log
    log: PathBuf,
    /// Times as fast as recorded (0: as fast as possible)
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Record the replay into this MCAP file
    #[arg(short, long, value_name = "FILE")]
    output: Option<PathBuf>,
    /// No status line
    #[arg(long, short)]
    quiet: bool,
    #[command(flatten)]
    read: ReadArgs,
}

impl ReplayArgs {
    pub fn run(self) -> Result<()> {
        if !(self.speed >= 0.0 && self.speed.is_finite()) {
            bail!("--speed must be a number ≥ 0");
        }
        // The log streams in from a reader thread, put back in time order within a window
        // (channels recorded a little out of step, a clock stepping back), never whole in memory.
        let (tx, rx) = tokio::sync::mpsc::channel(1024);
        let (path, read) = (self.log.clone(), self.read.clone());
        let reader = std::thread::spawn(move || -> Result<u64> {
            let read = read_in_time_order(&path, &read, REORDER_WINDOW, REORDER_MAX_HELD, |r| {
                // A replay that has ended takes no more; the rest of the log is passed over.
                let _ = tx.blocking_send(r);
            })?;
            say(&path, &read.report, true);
            Ok(read.late)
        });
        let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
        let replayed = rt.block_on(rfidbot_runtime::replay(
            rx,
            self.speed,
            self.output.as_deref(),
            !self.quiet,
            super::interrupted(),
        ));
        let s = replayed.map_err(anyhow::Error::msg)?;
        if s.stopped {
            // The reader may be waiting to hand on the next record: it ends with the process.
            println!(
                "stopped after {} records ({:.1} s of log) in {:.1} s",
                s.published, s.log_seconds, s.wall_seconds
            );
            if let (Some(r), Some(o)) = (&s.recorder, &self.output) {
                println!("wrote {} records to {}", r.records, o.display());
            }
            std::process::exit(INTERRUPTED);
        }
        let late = reader.join().map_err(|_| anyhow::anyhow!("the log reader panicked"))??;
        if late > 0 {
            eprintln!(
                "warning: {late} records came more than {} s after a later one and were published late, out of time order",
                REORDER_WINDOW.as_secs()
            );
        }
        println!(
            "replayed {} records ({:.1} s of log) in {:.1} s",
            s.published, s.log_seconds, s.wall_seconds
        );
        match (s.recorder, &self.output) {
            (Some(r), Some(o)) => {
                println!("wrote {} records to {}", r.records, o.display());
                if r.dropped > 0 {
                    eprintln!("warning: the recorder fell behind and missed {} records", r.dropped);
                }
            }
            (None, Some(o)) => eprintln!("warning: nothing to record; {} was not written", o.display()),
            _ => {}
        }
        Ok(())
    }
}

/// The exit code of a replay stopped by Ctrl-C or SIGTERM (128 + SIGINT, as shells give).
const INTERRUPTED: i32 = 130;

/// How far back in time a log's records may step and still be replayed in time order.
const REORDER_WINDOW: Duration = Duration::from_secs(5);
/// The most records held back to put them in order (a log of bursts does not fill memory).
const REORDER_MAX_HELD: usize = 200_000;

/// Write a log's camera frames out as numbered JPEG files with a timestamp index (the 2009
/// log2jpeg).
///
/// DIR gets 000000.jpg, 000001.jpg, … and index.txt: one line per frame, `number time file`.
///
/// Example:
///   rfidbot frames run.mcap -o frames/
#[derive(Args, Debug)]
#[command(verbatim_doc_comment)]
pub struct FramesArgs {
    /// The log
    log: PathBuf,
    /// The folder to write into (created if missing)
    #[arg(short, long, value_name = "DIR")]
    output: PathBuf,
    #[command(flatten)]
    read: ReadArgs,
}

impl FramesArgs {
    pub fn run(self) -> Result<()> {
        std::fs::create_dir_all(&self.output)
            .with_context(|| format!("cannot create {}", self.output.display()))?;
        // Written as they are read: an hour's frames are gigabytes.
        let mut index = String::new();
        let mut n = 0usize;
        let mut failed = None;
        read_log_each(&self.log, &self.read, true, Some(&[topics::CAMERA]), |r| {
            let Message::CameraFrame(f) = &r.message else { return };
            if failed.is_some() {
                return;
            }
            let ext = if f.format.eq_ignore_ascii_case("jpeg") || f.format.eq_ignore_ascii_case("jpg") {
                "jpg"
            } else {
                f.format.as_str()
            };
            let name = format!("{n:06}.{ext}");
            let path = self.output.join(&name);
            if let Err(e) = std::fs::write(&path, &f.data) {
                failed = Some(anyhow::Error::new(e).context(format!("cannot write {}", path.display())));
                return;
            }
            index.push_str(&format!("{n} {} {name}\n", r.time.decimal(6)));
            n += 1;
        })?;
        if let Some(e) = failed {
            return Err(e);
        }
        if n == 0 {
            bail!("{} has no camera frames", self.log.display());
        }
        let idx = self.output.join("index.txt");
        std::fs::write(&idx, index).with_context(|| format!("cannot write {}", idx.display()))?;
        println!("wrote {n} frames and index.txt to {}", self.output.display());
        Ok(())
    }
}
