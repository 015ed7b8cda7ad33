//! Replaying a recorded log onto the bus at its original pace (or faster), so consumers run
//! the same way on recorded and live data.

use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use rfidbot_msgs::Record;
use tokio::sync::watch;

use crate::bus::Bus;
use crate::recorder::{RecorderStats, record};
use crate::status::Status;

/// What a replay did.
#[derive(Clone, Debug, Default)]
pub struct ReplaySummary {
    /// Records published.
    pub published: u64,
    /// Log seconds replayed.
    pub log_seconds: f64,
    /// Wall seconds it took.
    pub wall_seconds: f64,
    /// The recorder's counts, when recording.
    pub recorder: Option<RecorderStats>,
}

/// Publishes `records` (in time order) on a bus, `speed` times as fast as they were recorded
/// (0 or less: as fast as possible), with the status line and, if `record_to` is given, the
/// recorder subscribed.
pub async fn replay(
    records: Vec<Record>,
    speed: f64,
    record_to: Option<&Path>,
    status_line: bool,
) -> Result<ReplaySummary, String> {
    let bus = Bus::new(65_536);
    let (stop_tx, stop) = watch::channel(false);
    let recorder = record_to.map(|p| {
        let sub = bus.subscribe();
        let p = p.to_path_buf();
        let stop = stop.clone();
        tokio::spawn(async move { record(sub, &p, stop).await })
    });
    let status = Arc::new(Mutex::new(Status::default()));
    let mut sub = bus.subscribe();
    let status2 = status.clone();
    let watcher = tokio::spawn(async move {
        while let Some(r) = sub.recv().await {
            if let Ok(mut s) = status2.lock() {
                s.update(&r);
            }
        }
    });
    let start_wall = Instant::now();
    let start_log = records.first().map(|r| r.time);
    let mut last_line = Instant::now();
    let mut summary = ReplaySummary::default();
    for r in records {
        if let Some(t0) = start_log
            && speed > 0.0
        {
            let due = start_wall + Duration::from_secs_f64((r.time.secs_since(t0) / speed).max(0.0));
            tokio::time::sleep_until(tokio::time::Instant::from_std(due)).await;
        }
        summary.log_seconds = start_log.map_or(0.0, |t0| r.time.secs_since(t0));
        bus.publish(r);
        summary.published += 1;
        if status_line && last_line.elapsed() >= Duration::from_secs(1) {
            let secs = last_line.elapsed().as_secs_f64();
            last_line = Instant::now();
            if let Ok(mut s) = status.lock() {
                eprint!("\r{}\x1b[K", s.line(secs, 0));
            }
        }
        if summary.published % 1024 == 0 {
            tokio::task::yield_now().await;
        }
    }
    if status_line {
        eprintln!();
    }
    let _ = stop_tx.send(true);
    summary.recorder = match recorder {
        Some(r) => Some(r.await.map_err(|e| e.to_string())??),
        None => None,
    };
    drop(bus);
    let _ = watcher.await;
    summary.wall_seconds = start_wall.elapsed().as_secs_f64();
    Ok(summary)
}
