//! Reading the logs named on the command line, with the warnings a user should see.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::Args;
use rfidbot_logs::{Format, Log, ReadOptions, ReadReport, read_file, read_file_each};

/// Options shared by every command that reads logs.
#[derive(Args, Debug, Clone)]
pub struct ReadArgs {
    /// Input format, when neither the file name nor its first line tells
    /// [possible values: player, rfid, carmen, mcap, tum]
    #[arg(long, value_parser = parse_format, value_name = "FORMAT")]
    pub from: Option<Format>,
    /// Skip bad lines (counted and reported) instead of stopping at the first one
    #[arg(long)]
    pub lenient: bool,
}

/// A format named on the command line.
pub fn parse_format(name: &str) -> Result<Format, String> {
    Format::from_name(name).ok_or_else(|| {
        let names: Vec<_> = Format::ALL.iter().map(|f| f.name()).collect();
        format!("unknown format {name:?}; expected one of {}", names.join(", "))
    })
}

/// Reads one log, printing to stderr what was skipped (with `say_skipped`), bad or cut short.
pub fn read_log(path: &Path, args: &ReadArgs, say_skipped: bool) -> Result<(Log, Format)> {
    read(path, args, say_skipped, None)
}

/// [`read_log`], only the records on `topics` (the others are passed over unread and unsaid).
pub fn read_topics(path: &Path, args: &ReadArgs, topics: &'static [&'static str]) -> Result<(Log, Format)> {
    read(path, args, true, Some(topics))
}

fn read(
    path: &Path,
    args: &ReadArgs,
    say_skipped: bool,
    topics: Option<&'static [&'static str]>,
) -> Result<(Log, Format)> {
    let (log, format) =
        read_file(path, args.from, ReadOptions { lenient: args.lenient, topics }).context("cannot read")?;
    say(path, &log.report, say_skipped);
    Ok((log, format))
}

/// [`read_log`] (only `topics`, if given), each record handed to `each` as it is read
/// instead of kept (an MCAP log is never in memory whole).
pub fn read_log_each(
    path: &Path,
    args: &ReadArgs,
    say_skipped: bool,
    topics: Option<&'static [&'static str]>,
    each: impl FnMut(rfidbot_msgs::Record),
) -> Result<(ReadReport, Format)> {
    let options = ReadOptions { lenient: args.lenient, topics };
    let (report, format) = read_file_each(path, args.from, options, each).context("cannot read")?;
    say(path, &report, say_skipped);
    Ok((report, format))
}

/// Prints to stderr what reading `path` skipped (with `say_skipped`), found bad or cut short.
fn say(path: &Path, r: &ReadReport, say_skipped: bool) {
    for (what, n) in r.skipped.iter().filter(|_| say_skipped) {
        eprintln!("{}: skipped {n} × {what}", path.display());
    }
    if r.bad > 0 {
        let first = r.first_bad.as_ref().map(|e| e.to_string()).unwrap_or_default();
        eprintln!("warning: {}: skipped {} bad line(s); the first: {first}", path.display(), r.bad);
    }
    if let Some(d) = &r.damage {
        eprintln!("warning: {}: {d}; everything before it was read", path.display());
    }
}

/// Reads several logs and merges their records in time order (stable: records with equal times
/// keep their file's order, and earlier files come first).
pub fn read_merged(paths: &[PathBuf], args: &ReadArgs) -> Result<Vec<rfidbot_msgs::Record>> {
    let mut records = Vec::new();
    for path in paths {
        let (log, format) = read_log(path, args, true)?;
        eprintln!("read {} records from {} ({format})", log.records.len(), path.display());
        records.extend(log.records);
    }
    if paths.len() > 1 {
        records.sort_by_key(|r| r.time);
    }
    Ok(records)
}

/// The poses a log holds on `topic`, with their times.
pub fn poses_on(
    records: &[rfidbot_msgs::Record],
    topic: &str,
) -> Vec<(rfidbot_msgs::Time, rfidbot_msgs::Pose2)> {
    records
        .iter()
        .filter(|r| r.topic == topic)
        .filter_map(|r| rfidbot_logs::pose_of(&r.message).map(|p| (r.time, p)))
        .collect()
}

/// Poses as the evaluation's `(seconds, x, y, θ)`.
pub fn stamped(poses: &[(rfidbot_msgs::Time, rfidbot_msgs::Pose2)]) -> Vec<rfidbot_slam::eval::Stamped> {
    poses.iter().map(|(t, p)| (t.as_secs_f64(), p.x, p.y, p.theta)).collect()
}
