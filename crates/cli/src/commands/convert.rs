use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::Args;
use rfidbot_logs::{Format, McapFile, WriteOptions, write_file};
use rfidbot_msgs::Message;

use crate::input::{ReadArgs, parse_format, read_merged_each};

/// Convert logs from one format to another, merging several inputs in time order.
///
/// The output format comes from OUT's extension (.mcap, .tum, .clf, .player, .rfid; .gz
/// compresses text) or --to. Records a format cannot hold (RFID reads in a Player log, say)
/// are counted and reported, never silently dropped. An MCAP output is written as the inputs
/// are read (a run's camera frames need not fit in memory); several inputs are merged as they
/// stream, each put back in time order where its clock steps back by up to a minute.
///
/// Examples:
///   rfidbot convert rawdata.log rfidtags.log run.mcap     # Player + RFID log into one MCAP
///   rfidbot convert intel.clf.gz intel.mcap               # CARMEN into MCAP
///   rfidbot convert intel-drift.clf.gz odom.tum           # the odometry as a TUM trajectory
#[derive(Args, Debug)]
#[command(verbatim_doc_comment, override_usage = "rfidbot convert [OPTIONS] <IN>... <OUT>")]
pub struct ConvertArgs {
    /// Input logs, then the output file
    #[arg(value_name = "PATH", num_args = 2.., required = true)]
    paths: Vec<PathBuf>,
    /// Output format, when OUT's extension does not say
    /// [possible values: player, rfid, carmen, mcap, tum]
    #[arg(long, value_parser = parse_format, value_name = "FORMAT")]
    to: Option<Format>,
    /// MCAP: do not add `/tf` (odom → base_link) transforms derived from odometry
    #[arg(long)]
    no_tf: bool,
    /// TUM: the topic whose poses make the trajectory (default: /localization/pose,
    /// /ground_truth/pose, /odom or /scan, the first present)
    #[arg(long, value_name = "TOPIC")]
    pose_topic: Option<String>,
    #[command(flatten)]
    read: ReadArgs,
}

impl ConvertArgs {
    pub fn run(self) -> Result<()> {
        let (out, inputs) = self.paths.split_last().expect("clap requires two paths");
        let Some(format) = self.to.or_else(|| Format::from_path(out)) else {
            bail!("cannot tell the output format from {}; name it with --to", out.display());
        };
        for input in inputs {
            if input.canonicalize().ok().zip(out.canonicalize().ok()).is_some_and(|(a, b)| a == b) {
                bail!("{} is both an input and the output", out.display());
            }
        }
        let options = WriteOptions { derive_tf: !self.no_tf, pose_topic: self.pose_topic.clone() };
        if format == Format::Mcap {
            // Written as the inputs are read: a run's camera frames need not fit in memory.
            let mut file = McapFile::create(out, &options).map_err(anyhow::Error::msg)?;
            let mut failed = None;
            read_merged_each(inputs, &self.read, |r| {
                if failed.is_none() {
                    failed = file.write(&r).err();
                }
            })?;
            if let Some(e) = failed {
                bail!(e);
            }
            let report = file.finish().map_err(anyhow::Error::msg)?;
            println!("wrote {} records to {} ({format})", report.written, out.display());
            return Ok(());
        }
        // A text log holds no camera frames: they are counted as they pass, not kept.
        let mut records = Vec::new();
        let mut frames = 0usize;
        let mut frame_topic = None;
        read_merged_each(inputs, &self.read, |r| {
            if matches!(r.message, Message::CameraFrame(_)) {
                frames += 1;
                frame_topic.get_or_insert(r.topic);
            } else {
                records.push(r);
            }
        })?;
        if let Some(topic) = &options.pose_topic
            && !records.iter().any(|r| &r.topic == topic)
        {
            bail!("no records on {topic} to make a trajectory from");
        }
        if records.is_empty()
            && let Some(topic) = &frame_topic
        {
            bail!(
                "a {format} log can hold none of the {frames} records (topics {topic}); nothing was written"
            );
        }
        let mut report = write_file(out, &records, format, &options).map_err(anyhow::Error::msg)?;
        if let Some(topic) = frame_topic {
            *report.unrepresentable.entry(topic).or_default() += frames;
        }
        if format == Format::Tum {
            let topic = options
                .pose_topic
                .clone()
                .or_else(|| rfidbot_logs::default_pose_topic(&records).map(String::from));
            eprintln!("trajectory from {}", topic.as_deref().unwrap_or("(no topic with poses)"));
        } else {
            for (topic, n) in &report.unrepresentable {
                eprintln!(
                    "warning: {n} records on {topic} cannot be written to a {format} log; they were left out"
                );
            }
        }
        println!("wrote {} records to {} ({format})", report.written, out.display());
        Ok(())
    }
}
