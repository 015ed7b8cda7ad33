//! Reading the logs named on the command line, with the warnings a user should see.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, Result};
use clap::Args;
use rfidbot_logs::{
    Entry, Format, Log, Next, ReadOptions, ReadReport, TimeOrder, read_file, read_file_each,
    read_file_entries, read_file_until,
};
use rfidbot_msgs::Record;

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

/// Reads one log, only the records on `topics` (the others are passed over unread and
/// unsaid), printing to stderr what was skipped, bad or cut short.
pub fn read_topics(path: &Path, args: &ReadArgs, topics: &'static [&'static str]) -> Result<(Log, Format)> {
    let options = ReadOptions { lenient: args.lenient, topics: Some(topics) };
    let (log, format) = read_file(path, args.from, options).context("cannot read")?;
    say(path, &log.report, true);
    Ok((log, format))
}

/// Reads one log (only `topics`, if given), each record handed to `each` as it is read instead
/// of kept (an MCAP log is never in memory whole), printing to stderr what was skipped (with
/// `say_skipped`), bad or cut short.
pub fn read_log_each(
    path: &Path,
    args: &ReadArgs,
    say_skipped: bool,
    topics: Option<&'static [&'static str]>,
    mut each: impl FnMut(rfidbot_msgs::Record),
) -> Result<(ReadReport, Format)> {
    read_log_until(path, args, say_skipped, topics, |r| {
        each(r);
        Next::More
    })
}

/// [`read_log_each`], `each` saying after each record whether it wants more of its topic
/// ([`Next`]).
pub fn read_log_until(
    path: &Path,
    args: &ReadArgs,
    say_skipped: bool,
    topics: Option<&'static [&'static str]>,
    each: impl FnMut(rfidbot_msgs::Record) -> Next,
) -> Result<(ReadReport, Format)> {
    let options = ReadOptions { lenient: args.lenient, topics };
    let (report, format) = read_file_until(path, args.from, options, each).context("cannot read")?;
    say(path, &report, say_skipped);
    Ok((report, format))
}

/// Reads one log (only `topics`, if given), each record handed to `each` as an entry it
/// decodes or passes over ([`rfidbot_logs::read_file_entries`]); says nothing (see [`say`]).
pub fn read_entries(
    path: &Path,
    args: &ReadArgs,
    topics: Option<&'static [&'static str]>,
    each: impl FnMut(Entry<'_>) -> Next,
) -> Result<(ReadReport, Format)> {
    let options = ReadOptions { lenient: args.lenient, topics };
    read_file_entries(path, args.from, options, each).context("cannot read")
}

/// What [`read_in_time_order`] read.
pub struct InOrder {
    /// Records read (and handed on).
    pub records: usize,
    pub report: ReadReport,
    pub format: Format,
    /// Records that came more than the window after a later one, handed on out of order.
    pub late: u64,
}

/// Reads one log, handing its records to `each` put back in time order within `window` (at
/// most `max_held` held back, [`TimeOrder`]); says nothing (see [`say`]).
pub fn read_in_time_order(
    path: &Path,
    args: &ReadArgs,
    window: Duration,
    max_held: usize,
    mut each: impl FnMut(Record),
) -> Result<InOrder> {
    let mut order = TimeOrder::new(window, max_held);
    let mut records = 0;
    let options = ReadOptions { lenient: args.lenient, topics: None };
    let (report, format) = read_file_each(path, args.from, options, |r| {
        records += 1;
        order.push(r, &mut each);
    })
    .context("cannot read")?;
    order.finish(&mut each);
    Ok(InOrder { records, report, format, late: order.late() })
}

/// Prints to stderr what reading `path` skipped (with `say_skipped`), found bad or cut short.
pub fn say(path: &Path, r: &ReadReport, say_skipped: bool) {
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

/// Reads several logs and hands on their records merged in time order, as they are read: each
/// log is put in time order within a window ([`TimeOrder`]), then the logs are merged, records
/// of equal time from earlier logs first; what a stable sort of all the logs' records gives,
/// without holding them. One log is handed on as it is, in its own order.
pub fn read_merged_each(paths: &[PathBuf], args: &ReadArgs, mut each: impl FnMut(Record)) -> Result<()> {
    let said = |n: usize, path: &Path, format: Format| {
        eprintln!("read {n} records from {} ({format})", path.display());
    };
    if let [path] = paths {
        let mut n = 0;
        let (_, format) = read_log_each(path, args, true, None, |r| {
            n += 1;
            each(r);
        })?;
        said(n, path, format);
        return Ok(());
    }
    std::thread::scope(|scope| {
        let mut streams = Vec::new();
        for path in paths {
            let (tx, rx) = std::sync::mpsc::sync_channel::<Record>(256);
            let reader = scope.spawn(move || {
                read_in_time_order(path, args, MERGE_WINDOW, MERGE_MAX_HELD, |r| {
                    let _ = tx.send(r);
                })
            });
            streams.push((rx, reader));
        }
        let mut heads: Vec<Option<Record>> = streams.iter().map(|(rx, _)| rx.recv().ok()).collect();
        while let Some((_, i)) =
            heads.iter().enumerate().filter_map(|(i, h)| h.as_ref().map(|r| (r.time, i))).min()
        {
            let next = streams[i].0.recv().ok();
            if let Some(r) = std::mem::replace(&mut heads[i], next) {
                each(r);
            }
        }
        for ((_, reader), path) in streams.into_iter().zip(paths) {
            // What each log's reading says, said log by log in their order.
            let InOrder { records: n, report, format, late } =
                reader.join().map_err(|_| anyhow::anyhow!("the reader of {} panicked", path.display()))??;
            say(path, &report, true);
            said(n, path, format);
            if late > 0 {
                eprintln!(
                    "warning: {}: {late} records came more than {} s after a later one and were merged out of time order",
                    path.display(),
                    MERGE_WINDOW.as_secs()
                );
            }
        }
        Ok(())
    })
}

/// How far back in time a log's records may step and still be merged in time order.
const MERGE_WINDOW: Duration = Duration::from_secs(60);
/// The most records of one log held back to put them in order.
const MERGE_MAX_HELD: usize = 200_000;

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
