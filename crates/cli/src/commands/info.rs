use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use rfidbot_logs::summary;

use crate::input::{ReadArgs, read_log_each};

/// Show what a log holds: format, topics, message counts, rates and time span.
///
/// Example:
///   rfidbot info run.mcap
#[derive(Args, Debug)]
#[command(verbatim_doc_comment)]
pub struct InfoArgs {
    /// Logs to describe
    #[arg(required = true)]
    logs: Vec<PathBuf>,
    #[command(flatten)]
    read: ReadArgs,
}

impl InfoArgs {
    pub fn run(self) -> Result<()> {
        for path in &self.logs {
            // Counted as read, not held: a robot's run with camera frames is gigabytes.
            let mut tally = summary::TopicTally::default();
            let mut records = 0usize;
            let (report, format) = read_log_each(path, &self.read, false, None, |r| {
                tally.add(&r);
                records += 1;
            })?;
            let topics = tally.finish();
            println!("{}: {format}, {records} records", path.display());
            if let (Some(first), Some(last)) =
                (topics.iter().map(|t| t.first).min(), topics.iter().map(|t| t.last).max())
            {
                println!(
                    "  span   {} .. {} ({:.3} s)",
                    first.decimal(3),
                    last.decimal(3),
                    last.secs_since(first)
                );
            }
            let width = topics.iter().map(|t| t.topic.len()).max().unwrap_or(5).max(5);
            println!("  {:<width$}  {:<16}  {:>8}  {:>9}", "TOPIC", "KIND", "COUNT", "RATE");
            for t in &topics {
                let kind = format!("{:?}", t.kind);
                println!("  {:<width$}  {kind:<16}  {:>8}  {:>6.2} Hz", t.topic, t.count, t.rate_hz());
            }
            for (what, n) in &report.skipped {
                println!("  skipped {n} × {what}");
            }
        }
        Ok(())
    }
}
