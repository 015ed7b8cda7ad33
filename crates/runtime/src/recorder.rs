//! The recorder: every record on the bus into one MCAP file, zstd chunks, flushed at least
//! once a second (so a killed process leaves a file readable up to the last second), the
//! summary written when the run ends.

use std::fs::File;
use std::io::BufWriter;
use std::path::Path;
use std::time::Duration;

use rfidbot_logs::McapRecorder;
use rfidbot_msgs::topics;
use tokio::sync::watch;

use crate::bus::Subscriber;

/// What the recorder did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RecorderStats {
    /// Records written.
    pub records: u64,
    /// Records the recorder missed because it fell behind.
    pub dropped: u64,
    /// Flushes.
    pub flushes: u64,
    /// Latency from a host-stamped record's time to its arrival at the recorder, µs: median.
    pub latency_p50_us: u64,
    /// The same, 99th percentile.
    pub latency_p99_us: u64,
}

/// Records everything `sub` receives into `path` until `stop` turns true, then takes what is
/// still queued, writes the summary and returns.
pub async fn record(
    mut sub: Subscriber,
    path: &Path,
    mut stop: watch::Receiver<bool>,
) -> Result<RecorderStats, String> {
    let file = File::create(path).map_err(|e| format!("cannot create {}: {e}", path.display()))?;
    let mut rec = McapRecorder::new(BufWriter::new(file)).map_err(|e| e.to_string())?.derive_tf(true);
    let mut stats = RecorderStats::default();
    let mut latencies: Vec<u64> = Vec::new();
    let mut tick = tokio::time::interval(Duration::from_secs(1));
    fn write<W: std::io::Write + std::io::Seek>(
        rec: &mut McapRecorder<W>,
        path: &Path,
        r: &rfidbot_msgs::Record,
        stats: &mut RecorderStats,
        latencies: &mut Vec<u64>,
    ) -> Result<(), String> {
        if r.topic == topics::ODOM || r.topic == topics::RFID_READS || r.topic == topics::ROBOT_STATE {
            let lat = rfidbot_serial::now().nanos() - r.time.nanos();
            latencies.push((lat.max(0) / 1000) as u64);
        }
        rec.write(r).map_err(|e| format!("{}: {e}", path.display()))?;
        stats.records += 1;
        Ok(())
    }
    loop {
        tokio::select! {
            r = sub.recv() => match r {
                Some(r) => write(&mut rec, path, &r, &mut stats, &mut latencies)?,
                None => break,
            },
            _ = tick.tick() => {
                rec.flush().map_err(|e| format!("{}: {e}", path.display()))?;
                stats.flushes += 1;
            }
            _ = stop.changed() => {
                // Whatever is still queued goes in too.
                while let Ok(Some(r)) = tokio::time::timeout(Duration::from_millis(100), sub.recv()).await {
                    write(&mut rec, path, &r, &mut stats, &mut latencies)?;
                }
                break;
            }
        }
    }
    stats.dropped = sub.dropped();
    latencies.sort_unstable();
    let pct = |p: f64| {
        latencies.get(((latencies.len() as f64 - 1.0) * p).round().max(0.0) as usize).copied().unwrap_or(0)
    };
    stats.latency_p50_us = pct(0.5);
    stats.latency_p99_us = pct(0.99);
    rec.finish().map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(stats)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bus::Bus;
    use rfidbot_logs::{Format, ReadOptions, read_file};
    use rfidbot_msgs::{Message, Odometry, Record};

    #[tokio::test]
    async fn records_everything_and_finishes_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r.mcap");
        let bus = Bus::new(1024);
        let (stop_tx, stop) = watch::channel(false);
        let sub = bus.subscribe();
        let p = path.clone();
        let task = tokio::spawn(async move { record(sub, &p, stop).await });
        for _ in 0..100 {
            bus.publish(Record::new(
                rfidbot_serial::now(),
                topics::ODOM,
                Message::Odometry(Odometry::default()),
            ));
        }
        stop_tx.send(true).unwrap();
        let stats = task.await.unwrap().unwrap();
        assert_eq!((stats.records, stats.dropped), (100, 0));
        let (log, format) = read_file(&path, None, ReadOptions::default()).unwrap();
        assert_eq!(format, Format::Mcap);
        assert_eq!(log.records.len(), 200, "100 odometry records and their /tf");
        assert!(log.report.damage.is_none());
        assert!(mcap::Summary::read(&std::fs::read(&path).unwrap()).unwrap().is_some());
    }

    #[tokio::test(start_paused = true)]
    async fn flushes_every_second_so_a_killed_run_leaves_a_readable_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r.mcap");
        let bus = Bus::new(1024);
        let (_stop_tx, stop) = watch::channel(false);
        let sub = bus.subscribe();
        let p = path.clone();
        let task = tokio::spawn(async move { record(sub, &p, stop).await });
        for _ in 0..50 {
            bus.publish(Record::new(
                rfidbot_serial::now(),
                topics::ODOM,
                Message::Odometry(Odometry::default()),
            ));
        }
        tokio::time::sleep(Duration::from_millis(1500)).await;
        // The process "dies" here: the file is as the last flush left it.
        let bytes = std::fs::read(&path).unwrap();
        task.abort();
        let log = rfidbot_logs::read_bytes("killed", &bytes, Format::Mcap, ReadOptions::default()).unwrap();
        // Every odometry record and the /tf of all but the last (which waits for the next
        // record, in case that is the log's own /tf).
        assert_eq!(log.records.len(), 99);
        assert_eq!(log.records.iter().filter(|r| r.topic == topics::ODOM).count(), 50);
    }
}
