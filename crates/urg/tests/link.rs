//! The tokio driver against the simulated scanner over a pseudo-terminal and over TCP.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use rfidbot_msgs::Message;
use rfidbot_sim::{SimConfig, Simulator, World};
use tokio::sync::{mpsc, watch};
use urg::device::Faults;
use urg::driver::{DriverConfig, Notice, Output, run};
use urg::mock::{Endpoint, MockConfig, MockScanner};
use urg::{Event, Params};

fn sim() -> Arc<Mutex<Simulator>> {
    Arc::new(Mutex::new(Simulator::new(&World::load("seed-test1").unwrap(), SimConfig::default())))
}

fn mock(endpoint: Endpoint, params: Params, faults: Faults) -> MockScanner {
    MockScanner::start(MockConfig { endpoint, params, sim: sim(), faults, seed: 4 }).unwrap()
}

/// Runs the driver for `d`; returns the scans' valid counts and the notices.
async fn drive(port: String, d: Duration) -> (Vec<(rfidbot_msgs::Time, usize, usize)>, Vec<Notice>) {
    let (tx, mut rx) = mpsc::channel(256);
    let (stop, stop_rx) = watch::channel(false);
    let task = tokio::spawn(run(DriverConfig::new(port), tx, stop_rx));
    let end = tokio::time::Instant::now() + d;
    let mut scans = vec![];
    let mut notices = vec![];
    while let Ok(Some(o)) = tokio::time::timeout_at(end, rx.recv()).await {
        match o {
            Output::Record(r) => {
                let Message::Scan(s) = r.message else { panic!() };
                let valid = s.valid_readings().count();
                scans.push((r.time, s.ranges.len(), valid));
            }
            Output::Notice(n) => notices.push(n),
        }
    }
    stop.send(true).unwrap();
    tokio::time::timeout(Duration::from_secs(5), task).await.unwrap().unwrap();
    (scans, notices)
}

fn connected(notices: &[Notice]) -> Vec<Params> {
    notices
        .iter()
        .filter_map(|n| {
            if let Notice::Session(Event::Connected { params, .. }) = n { Some(params.clone()) } else { None }
        })
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn measures_over_a_pty_at_10_hz() {
    let dir = tempfile::tempdir().unwrap();
    let link = dir.path().join("laser");
    let _m = mock(Endpoint::Pty(link.clone()), Params::urg_04lx(), Faults::default());
    let (scans, notices) = drive(link.display().to_string(), Duration::from_millis(2500)).await;
    assert_eq!(connected(&notices), vec![Params::urg_04lx()]);
    assert!((12..=26).contains(&scans.len()), "{} scans in 2.5 s", scans.len());
    // The hallway's walls: most of the 682 steps see something within 5.6 m.
    assert!(scans.iter().all(|&(_, n, valid)| n == 682 && valid > 300), "{scans:?}");
    // Timestamps mapped from the sensor's clock always increase and are 100 ms apart on
    // average, however late each scan reached us. (Single gaps can shrink while the offset
    // estimate settles on the lowest latency seen.)
    let gaps: Vec<i64> = scans.windows(2).map(|w| w[1].0.nanos() - w[0].0.nanos()).collect();
    assert!(gaps.iter().all(|&g| g > 0), "{gaps:?}");
    let mean = gaps.iter().sum::<i64>() as f64 / gaps.len() as f64;
    assert!((mean - 100e6).abs() < 10e6, "{mean}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn measures_a_utm_30lx_over_tcp() {
    let m = mock(Endpoint::Tcp("127.0.0.1:0".parse().unwrap()), Params::utm_30lx(), Faults::default());
    let addr = m.local_addr().unwrap();
    let (scans, notices) = drive(addr.to_string(), Duration::from_millis(1500)).await;
    assert_eq!(connected(&notices), vec![Params::utm_30lx()]);
    assert!(scans.len() >= 30, "{} scans in 1.5 s at 40 Hz", scans.len());
    assert!(scans.iter().all(|&(_, n, _)| n == 1081));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn drops_scans_with_bad_sums_and_keeps_going() {
    let dir = tempfile::tempdir().unwrap();
    let link = dir.path().join("laser");
    let _m = mock(
        Endpoint::Pty(link.clone()),
        Params::urg_04lx(),
        Faults { bad_sum_rate: 0.01, drop_line_rate: 0.005, ..Faults::default() },
    );
    let (scans, notices) = drive(link.display().to_string(), Duration::from_millis(3000)).await;
    let errors = notices.iter().filter(|n| matches!(n, Notice::Session(Event::Error(_)))).count();
    assert!(errors > 0, "no damaged scan noticed");
    assert!(scans.len() >= 10, "{} good scans", scans.len());
    let stats =
        notices.iter().rev().find_map(|n| if let Notice::Stats(s) = n { Some(*s) } else { None }).unwrap();
    assert!(stats.bad_scans > 0, "{stats:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stalled_scanner_gets_qt_and_md_again() {
    let dir = tempfile::tempdir().unwrap();
    let link = dir.path().join("laser");
    let _m = mock(
        Endpoint::Pty(link.clone()),
        Params::urg_04lx(),
        Faults { stall_after: Some(5), stall_scans: 20, ..Faults::default() },
    );
    let (scans, notices) = drive(link.display().to_string(), Duration::from_millis(4500)).await;
    assert!(notices.iter().any(|n| matches!(n, Notice::Session(Event::Timeout))), "{notices:?}");
    assert!(connected(&notices).len() >= 2, "measuring started again");
    assert!(scans.len() >= 10, "{} scans", scans.len());
}

#[tokio::test]
async fn nothing_listening_says_so() {
    let (scans, notices) = drive("127.0.0.1:1".into(), Duration::from_millis(300)).await;
    assert!(scans.is_empty());
    assert!(
        matches!(&notices[0], Notice::OpenFailed { reason, .. } if reason.contains("cannot connect to 127.0.0.1:1")),
        "{notices:?}"
    );
}
