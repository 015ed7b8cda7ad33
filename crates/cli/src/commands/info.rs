use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use rfidbot_logs::summary;

use crate::input::{ReadArgs, read_log};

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
            let (log, format) = read_log(path, &self.read, false)?;
            let topics = summary::topics(&log.records);
            println!("{}: {format}, {} records", path.display(), log.records.len());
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
            for (what, n) in &log.report.skipped {
                println!("  skipped {n} × {what}");
            }
        }
        Ok(())
    }
}
