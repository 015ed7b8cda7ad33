//! The shared Intel Research Lab logs must read without a single error.

use std::path::PathBuf;

use rfidbot_logs::{Format, ReadOptions, read_file};
use rfidbot_msgs::Message;

fn dataset(name: &str) -> Option<PathBuf> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/datasets/intel").join(name);
    if path.exists() {
        Some(path)
    } else {
        eprintln!("skipping: {} is not here", path.display());
        None
    }
}

fn count(log: &rfidbot_logs::Log, f: impl Fn(&Message) -> bool) -> usize {
    log.records.iter().filter(|r| f(&r.message)).count()
}

#[test]
fn intel_corrected_reads_cleanly() {
    let Some(path) = dataset("intel-corrected.log.gz") else { return };
    let (log, format) = read_file(&path, None, ReadOptions::default()).unwrap();
    assert_eq!(format, Format::Carmen);
    assert!(log.report.damage.is_none());
    assert_eq!(log.report.bad, 0);
    assert_eq!(count(&log, |m| matches!(m, Message::Scan(_))), 910);
    assert_eq!(count(&log, |m| matches!(m, Message::Odometry(_))), 14541);
    assert_eq!(log.report.skipped["carmen NEFF"], 910);
    assert_eq!(log.report.skipped["carmen PARAM"], 2);
    let Message::Scan(first) =
        &log.records.iter().find(|r| matches!(r.message, Message::Scan(_))).unwrap().message
    else {
        unreachable!()
    };
    assert_eq!(first.ranges.len(), 180);
}

#[test]
fn intel_drift_logs_read_cleanly() {
    for name in ["intel-drift.clf.gz", "intel-drift-hard.clf.gz"] {
        let Some(path) = dataset(name) else { return };
        let (log, _) = read_file(&path, None, ReadOptions::default()).unwrap();
        assert!(
            log.report.damage.is_none() && log.report.bad == 0 && log.report.skipped.is_empty(),
            "{name}"
        );
        assert_eq!(count(&log, |m| matches!(m, Message::Scan(_))), 910, "{name}");
        assert_eq!(count(&log, |m| matches!(m, Message::Odometry(_))), 910, "{name}");
        let first = log.records.first().unwrap();
        assert_eq!(first.time.decimal(6).to_string(), "976052890.244000");
    }
}
