//! The capture actor without a camera: what it says and that it keeps trying and stops.
#![cfg(feature = "v4l2")]

use std::time::Duration;

use rfidbot_camera::driver::{DriverConfig, Notice, Output, run};
use tokio::sync::{mpsc, watch};

/// Runs the actor on `device` for `d`, then stops it; returns its open failures' reasons
/// and how long it took to stop.
async fn failures(device: &str, d: Duration) -> (Vec<String>, Duration) {
    let (tx, mut rx) = mpsc::channel(64);
    let (stop, stop_rx) = watch::channel(false);
    let config = DriverConfig { retry: Duration::from_millis(50), ..DriverConfig::new(device) };
    let task = tokio::spawn(run(config, tx, stop_rx));
    let end = tokio::time::Instant::now() + d;
    let mut reasons = vec![];
    while let Ok(Some(o)) = tokio::time::timeout_at(end, rx.recv()).await {
        match o {
            Output::Notice(Notice::OpenFailed { reason, .. }) => reasons.push(reason),
            other => panic!("no camera, yet {other:?}"),
        }
    }
    let asked = std::time::Instant::now();
    stop.send(true).unwrap();
    tokio::time::timeout(Duration::from_secs(5), task).await.unwrap().unwrap();
    (reasons, asked.elapsed())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_missing_camera_is_reported_retried_and_stopped() {
    let (reasons, stopping) = failures("/dev/rfidbot-test-no-video", Duration::from_millis(800)).await;
    assert!(reasons.len() >= 2, "it tries again: {reasons:?}");
    assert!(reasons[0].contains("no camera at /dev/rfidbot-test-no-video"), "{reasons:?}");
    assert!(stopping < Duration::from_secs(2), "{stopping:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_file_that_is_no_camera_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("video0");
    std::fs::write(&file, b"not a device").unwrap();
    let (reasons, _) = failures(file.to_str().unwrap(), Duration::from_millis(300)).await;
    assert!(reasons[0].contains("is not a V4L2 device"), "{reasons:?}");
}
