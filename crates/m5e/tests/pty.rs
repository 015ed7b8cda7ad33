//! The tokio driver against the simulated reader over a real pseudo-terminal pair.

use std::path::{Path, PathBuf};
use std::time::Duration;

use m5e::Event;
use m5e::device::Faults;
use m5e::driver::{DriverConfig, Notice, Output, run};
use m5e::mock::{MockConfig, MockReader, TagSource};
use rfidbot_msgs::Message;
use tokio::sync::{mpsc, watch};

fn link(name: &str) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join(name);
    (dir, p)
}

fn mock(link: &Path, faults: Faults, booted: bool) -> MockReader {
    let tags = vec![
        ("300833b2ddd9014000000001".parse().unwrap(), -52),
        ("300833b2ddd9014000000002".parse().unwrap(), -60),
    ];
    MockReader::start(MockConfig {
        link: link.to_path_buf(),
        source: TagSource::Fixed(tags),
        faults,
        seed: 3,
        booted,
    })
    .unwrap()
}

struct Run {
    rx: mpsc::Receiver<Output>,
    stop: watch::Sender<bool>,
    task: tokio::task::JoinHandle<()>,
}

fn start(port: &Path) -> Run {
    let (tx, rx) = mpsc::channel(256);
    let (stop, stop_rx) = watch::channel(false);
    let config = DriverConfig::new(port.display().to_string());
    let task = tokio::spawn(run(config, tx, stop_rx));
    Run { rx, stop, task }
}

/// Collects outputs until `reads` read cycles with tags arrived, or the time is up.
async fn collect(run: &mut Run, reads: usize, within: Duration) -> (usize, Vec<Notice>) {
    let mut n = 0;
    let mut notices = Vec::new();
    let deadline = tokio::time::Instant::now() + within;
    while n < reads {
        let Ok(Some(out)) = tokio::time::timeout_at(deadline, run.rx.recv()).await else { break };
        match out {
            Output::Record(r) => {
                let Message::TagReads(t) = r.message else { panic!("not tag reads: {r:?}") };
                if !t.reads.is_empty() {
                    assert_eq!(t.reads[0].epc.as_str(), "300833b2ddd9014000000001");
                    assert!((-60..=-45).contains(&t.reads[0].rssi_dbm));
                    n += 1;
                }
            }
            Output::Notice(Notice::Stats(_)) => {}
            Output::Notice(notice) => notices.push(notice),
        }
    }
    (n, notices)
}

async fn stop(run: Run) {
    run.stop.send(true).unwrap();
    tokio::time::timeout(Duration::from_secs(5), run.task).await.expect("the driver stops").unwrap();
}

fn connected(notices: &[Notice]) -> Vec<bool> {
    notices
        .iter()
        .filter_map(|n| {
            if let Notice::Session(Event::Connected { booted, .. }) = n { Some(*booted) } else { None }
        })
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn boots_a_cold_reader_over_a_pty() {
    let (_dir, path) = link("rfid");
    let _m = mock(&path, Faults::default(), false);
    let mut r = start(&path);
    let (n, notices) = collect(&mut r, 20, Duration::from_secs(20)).await;
    assert_eq!(n, 20, "{notices:?}");
    assert_eq!(connected(&notices), vec![true]);
    assert!(notices.contains(&Notice::Session(Event::NoAnswer { baud: 230_400 })));
    stop(r).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn uses_a_booted_reader_at_230400() {
    let (_dir, path) = link("rfid");
    let _m = mock(&path, Faults::default(), true);
    let mut r = start(&path);
    let (n, notices) = collect(&mut r, 10, Duration::from_secs(10)).await;
    assert_eq!(n, 10);
    assert_eq!(connected(&notices), vec![false]);
    assert!(!notices.iter().any(|n| matches!(n, Notice::Session(Event::NoAnswer { .. }))));
    stop(r).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn recovers_when_the_reader_reboots_mid_run() {
    let (_dir, path) = link("rfid");
    let m = mock(&path, Faults::default(), true);
    let mut r = start(&path);
    let (n, _) = collect(&mut r, 5, Duration::from_secs(10)).await;
    assert_eq!(n, 5);
    m.power_cycle();
    let (n, notices) = collect(&mut r, 10, Duration::from_secs(30)).await;
    assert_eq!(n, 10, "{notices:?}");
    assert!(notices.iter().any(|n| matches!(n, Notice::Session(Event::Restarting { .. }))), "{notices:?}");
    assert_eq!(connected(&notices), vec![true]);
    stop(r).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn keeps_reading_through_one_percent_corrupted_bytes() {
    let (_dir, path) = link("rfid");
    let _m = mock(&path, Faults { corrupt_rate: 0.01, ..Faults::default() }, true);
    let mut r = start(&path);
    let mut last_stats = None;
    let mut n = 0;
    let deadline = tokio::time::Instant::now() + Duration::from_secs(40);
    while n < 100 {
        let Ok(Some(out)) = tokio::time::timeout_at(deadline, r.rx.recv()).await else { break };
        match out {
            Output::Record(rec) => {
                n += usize::from(matches!(rec.message, Message::TagReads(ref t) if !t.reads.is_empty()))
            }
            Output::Notice(Notice::Stats(s)) => last_stats = Some(s),
            _ => {}
        }
    }
    assert_eq!(n, 100);
    let s = last_stats.unwrap();
    assert!(s.session.decoder.crc_errors + s.session.timeouts > 0, "{s:?}");
    stop(r).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn survives_unplug_and_replug() {
    let (_dir, path) = link("rfid");
    let m = mock(&path, Faults::default(), true);
    let mut r = start(&path);
    assert_eq!(collect(&mut r, 3, Duration::from_secs(10)).await.0, 3);
    drop(m);
    // Unplugged: the driver notices and keeps trying to open the port.
    let mut saw = Vec::new();
    let deadline = tokio::time::Instant::now() + Duration::from_secs(10);
    while !saw.iter().any(|n| matches!(n, Notice::OpenFailed { .. })) {
        let Ok(Some(out)) = tokio::time::timeout_at(deadline, r.rx.recv()).await else {
            panic!("no notice of the unplug: {saw:?}")
        };
        if let Output::Notice(n) = out {
            saw.push(n);
        }
    }
    let _m = mock(&path, Faults::default(), false);
    let (n, notices) = collect(&mut r, 5, Duration::from_secs(30)).await;
    assert_eq!(n, 5, "{notices:?}");
    assert_eq!(connected(&notices), vec![true]);
    stop(r).await;
}

#[tokio::test]
async fn a_missing_port_says_so() {
    let (_dir, path) = link("nothing-here");
    let mut r = start(&path);
    let Some(Output::Notice(Notice::OpenFailed { reason, .. })) = r.rx.recv().await else { panic!() };
    assert!(reason.contains("no such port"), "{reason}");
    stop(r).await;
}
