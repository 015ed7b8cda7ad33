//! Replaying a recorded log onto the bus at its original pace (or faster), so consumers run
//! the same way on recorded and live data.

use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use rfidbot_msgs::Record;
use tokio::sync::{mpsc, watch};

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
    /// Whether `shutdown` stopped it before the log's end.
    pub stopped: bool,
}

/// Publishes the records that come on `records` (in time order: each is due at its time since
/// the first's) on a bus, `speed` times as fast as they were recorded (0 or less: as fast as
/// possible), with the status line and, if `record_to` is given, the recorder subscribed.
///
/// Records are taken as they come, so a log need not be in memory whole; the recorder starts
/// with the first record (no record, no file). A subscriber that falls behind is waited for
/// (the pace slips) rather than left to miss records. When `shutdown` completes (Ctrl-C), it
/// stops publishing and the recording is finished with what was published.
pub async fn replay(
    mut records: mpsc::Receiver<Record>,
    speed: f64,
    record_to: Option<&Path>,
    status_line: bool,
    shutdown: impl std::future::Future<Output = ()>,
) -> Result<ReplaySummary, String> {
    tokio::pin!(shutdown);
    let bus = Bus::new(65_536);
    let (stop_tx, stop) = watch::channel(false);
    let first = records.recv().await;
    let recorder = record_to.filter(|_| first.is_some()).map(|p| {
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
    let start_log = first.as_ref().map(|r| r.time);
    let mut last_line = Instant::now();
    let mut summary = ReplaySummary::default();
    let mut next = first;
    while let Some(r) = next {
        if let Some(t0) = start_log
            && speed > 0.0
        {
            let due = start_wall + Duration::from_secs_f64((r.time.secs_since(t0) / speed).max(0.0));
            tokio::select! {
                _ = &mut shutdown => {
                    summary.stopped = true;
                    break;
                }
                _ = tokio::time::sleep_until(tokio::time::Instant::from_std(due)) => {}
            }
        }
        summary.log_seconds = start_log.map_or(0.0, |t0| r.time.secs_since(t0).max(summary.log_seconds));
        // Unlike a live run's devices, a replay can wait for a subscriber that falls behind
        // (the recorder, as fast as possible) instead of making it miss records.
        while bus.backlog() >= bus.capacity() / 2 {
            tokio::time::sleep(Duration::from_millis(1)).await;
        }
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
        next = tokio::select! {
            _ = &mut shutdown => {
                summary.stopped = true;
                break;
            }
            r = records.recv() => r,
        };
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
