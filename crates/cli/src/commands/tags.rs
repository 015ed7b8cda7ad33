use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::Args;
use rfidbot_logs::summary;
use rfidbot_msgs::{Message, Time};

use crate::input::{ReadArgs, read_merged_each};

/// List every unique RFID tag in the order first seen (the report's QuickRFIDView).
///
/// Each tag gets an integer id, 0 for the first tag seen, 1 for the next and so on, as the
/// heatmaps number them. Reads count every answer of the tag; the strength is the reader's
/// RSSI (the 2009 logs' raw strength number).
///
/// Example:
///   rfidbot tags rfidtags.log
#[derive(Args, Debug)]
#[command(verbatim_doc_comment)]
pub struct TagsArgs {
    /// Logs with RFID reads (RFID log, MCAP, ...)
    #[arg(required = true)]
    logs: Vec<PathBuf>,
    /// Print JSON instead of a table
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    read: ReadArgs,
}

impl TagsArgs {
    pub fn run(self) -> Result<()> {
        // Only the read cycles are kept (a run's camera frames are gigabytes), in the order
        // the logs merged by time give them; times are from the first record of any topic.
        let mut cycles = Vec::new();
        let mut start: Option<Time> = None;
        read_merged_each(&self.logs, &self.read, |r| {
            start.get_or_insert(r.time);
            if matches!(r.message, Message::TagReads(_)) {
                cycles.push(r);
            }
        })?;
        let tags = summary::tags(&cycles);
        if self.json {
            let rows: Vec<_> = tags
                .iter()
                .map(|t| {
                    serde_json::json!({"id": t.id, "epc": t.epc.as_str(), "reads": t.reads, "cycles": t.cycles,
                        "max_rssi": t.max_rssi, "first_seen": t.first_seen.as_secs_f64()})
                })
                .collect();
            println!("{}", serde_json::to_string_pretty(&rows)?);
            return Ok(());
        }
        if tags.is_empty() {
            bail!(
                "no RFID reads in {}",
                self.logs.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
            );
        }
        let width = tags.iter().map(|t| t.epc.as_str().len()).max().unwrap_or(3).max(3);
        println!("{:>4}  {:<width$}  {:>7}  {:>6}  {:>12}", "ID", "EPC", "READS", "MAX", "FIRST SEEN");
        for t in &tags {
            let seen = start.map(|s| t.first_seen.secs_since(s)).unwrap_or(0.0);
            println!(
                "{:>4}  {:<width$}  {:>7}  {:>6}  {:>10.3} s",
                t.id,
                t.epc.as_str(),
                t.reads,
                t.max_rssi,
                seen
            );
        }
        println!("{} tags", tags.len());
        Ok(())
    }
}
