//! The tokio actor that runs a [`Session`] over a real serial port.
//!
//! It opens the port, pumps bytes and timeouts into the session, applies its baud changes and
//! writes, and publishes one `/rfid/reads` record per read cycle, timestamped with the host's
//! clock when the cycle's last frame arrived. A port that cannot be opened, or that goes away
//! (unplugged), is reported and retried with backoff; the boot sequence runs again each time.
//! Blocking port reads happen on a thread of their own, so the actor never blocks the runtime.

use std::io::{Read, Write};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant, SystemTime};

use rfidbot_msgs::{Message, Record, TagRead, TagReads, Time, topics};
use serialport::SerialPort;
use tokio::sync::{mpsc, watch};

use crate::message::TagRecord;
use crate::session::{Action, Event, Session, SessionConfig, SessionStats};

/// Where and how to run.
#[derive(Clone, Debug)]
pub struct DriverConfig {
    /// Serial device path.
    pub port: String,
    /// The session's settings.
    pub session: SessionConfig,
    /// The topic to publish reads on.
    pub topic: String,
    /// First wait before reopening a port that failed; doubles up to 8 s.
    pub reopen_backoff: Duration,
}

impl DriverConfig {
    /// Defaults for a port.
    pub fn new(port: impl Into<String>) -> Self {
        DriverConfig {
            port: port.into(),
            session: SessionConfig::default(),
            topic: topics::RFID_READS.into(),
            reopen_backoff: Duration::from_millis(250),
        }
    }
}

/// What the driver reports.
#[derive(Clone, Debug, PartialEq)]
pub enum Output {
    /// A record for the bus.
    Record(Record),
    /// A change worth telling the user.
    Notice(Notice),
}

/// Something that happened to the reader or its port.
#[derive(Clone, Debug, PartialEq)]
pub enum Notice {
    /// The port could not be opened.
    OpenFailed {
        /// The port.
        port: String,
        /// Why, with a hint where one helps.
        reason: String,
    },
    /// The port went away or failed.
    Disconnected {
        /// Why.
        reason: String,
    },
    /// A session event.
    Session(Event),
    /// Counters, after each read cycle.
    Stats(DriverStats),
}

/// The driver's counters.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DriverStats {
    /// The current session's counters.
    pub session: SessionStats,
    /// Times the port was (re)opened after the first.
    pub reconnects: u64,
}

/// Why opening failed, in words a person bringing up hardware can act on.
pub fn explain_open_error(port: &str, e: &serialport::Error) -> String {
    match e.kind() {
        serialport::ErrorKind::NoDevice => format!(
            "no such port {port} (is the reader plugged in? `ls /dev/serial/by-id` lists serial devices)"
        ),
        serialport::ErrorKind::Io(std::io::ErrorKind::NotFound) => {
            format!(
                "no such port {port} (is the reader plugged in? `ls /dev/serial/by-id` lists serial devices)"
            )
        }
        serialport::ErrorKind::Io(std::io::ErrorKind::PermissionDenied) => format!(
            "permission denied on {port} (add yourself to the dialout group: `sudo usermod -aG dialout $USER`, then log in again)"
        ),
        _ => format!("{port}: {e}"),
    }
}

/// Converts a cycle's tag records into the bus message.
pub fn reads_message(records: &[TagRecord]) -> TagReads {
    TagReads {
        reads: records
            .iter()
            .map(|t| TagRead {
                epc: t.epc(),
                rssi_dbm: i16::from(t.rssi_dbm.unwrap_or(0)),
                antenna: t.antenna.map_or(0, |a| a >> 4),
                frequency_khz: t.frequency_khz,
                read_count: u16::from(t.read_count.unwrap_or(1)),
            })
            .collect(),
    }
}

fn now_time() -> Time {
    // Robots boot with wrong clocks: a clock before the epoch reads as 0, never a panic.
    let nanos = SystemTime::now().duration_since(SystemTime::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
    Time::from_nanos(i64::try_from(nanos).unwrap_or(i64::MAX))
}

type Port = Box<dyn SerialPort>;

fn open(port: &str, baud: u32) -> Result<Port, serialport::Error> {
    serialport::new(port, baud).timeout(Duration::from_millis(20)).open()
}

/// Runs the reader until `shutdown` turns true, sending what happens to `out`. Returns when
/// shut down or when `out` is closed.
pub async fn run(config: DriverConfig, out: mpsc::Sender<Output>, mut shutdown: watch::Receiver<bool>) {
    let mut stats = DriverStats::default();
    let mut backoff = config.reopen_backoff;
    let mut first = true;
    loop {
        if *shutdown.borrow() {
            return;
        }
        let path = config.port.clone();
        let baud = config.session.fast_baud;
        let opened = tokio::task::spawn_blocking(move || open(&path, baud)).await;
        let port = match opened {
            Ok(Ok(p)) => p,
            Ok(Err(e)) => {
                let reason = explain_open_error(&config.port, &e);
                if out
                    .send(Output::Notice(Notice::OpenFailed { port: config.port.clone(), reason }))
                    .await
                    .is_err()
                {
                    return;
                }
                if sleep_or_shutdown(backoff, &mut shutdown).await {
                    return;
                }
                backoff = (backoff * 2).min(Duration::from_secs(8));
                continue;
            }
            Err(_) => return,
        };
        if !first {
            stats.reconnects += 1;
        }
        first = false;
        backoff = config.reopen_backoff;
        let reason = run_port(&config, port, &out, &mut shutdown, &mut stats).await;
        match reason {
            None => return,
            Some(reason) => {
                if out.send(Output::Notice(Notice::Disconnected { reason })).await.is_err() {
                    return;
                }
                if sleep_or_shutdown(backoff, &mut shutdown).await {
                    return;
                }
            }
        }
    }
}

async fn sleep_or_shutdown(d: Duration, shutdown: &mut watch::Receiver<bool>) -> bool {
    tokio::select! {
        _ = tokio::time::sleep(d) => *shutdown.borrow(),
        _ = shutdown.changed() => true,
    }
}

/// Runs one session on an open port; `None` on shutdown, else why the port was lost.
async fn run_port(
    config: &DriverConfig,
    mut port: Port,
    out: &mpsc::Sender<Output>,
    shutdown: &mut watch::Receiver<bool>,
    stats: &mut DriverStats,
) -> Option<String> {
    let mut reader = match port.try_clone() {
        Ok(r) => r,
        Err(e) => return Some(format!("cannot read {}: {e}", config.port)),
    };
    let (bytes_tx, mut bytes_rx) = mpsc::channel::<Result<Vec<u8>, String>>(64);
    let stop = Arc::new(AtomicBool::new(false));
    let stop_reader = stop.clone();
    let reader_thread = std::thread::spawn(move || {
        let mut buf = [0u8; 512];
        while !stop_reader.load(Ordering::Relaxed) {
            match reader.read(&mut buf) {
                Ok(0) => {}
                Ok(n) => {
                    if bytes_tx.blocking_send(Ok(buf[..n].to_vec())).is_err() {
                        return;
                    }
                }
                Err(e)
                    if e.kind() == std::io::ErrorKind::TimedOut
                        || e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => {
                    let _ = bytes_tx.blocking_send(Err(e.to_string()));
                    return;
                }
            }
        }
    });
    let mut session = Session::new(config.session.clone(), Instant::now());
    let result = loop {
        if let Some(reason) = apply(&mut session, &mut port, config, out, stats).await {
            break reason;
        }
        let deadline = session.poll_timeout().map(tokio::time::Instant::from_std);
        tokio::select! {
            msg = bytes_rx.recv() => match msg {
                Some(Ok(bytes)) => session.handle_bytes(&bytes, Instant::now()),
                Some(Err(e)) => break Some(format!("{} failed: {e}", config.port)),
                None => break Some(format!("{} closed", config.port)),
            },
            _ = async { match deadline { Some(d) => tokio::time::sleep_until(d).await, None => std::future::pending().await } } => {
                session.handle_timeout(Instant::now());
            }
            _ = shutdown.changed() => break None,
        }
    };
    stop.store(true, Ordering::Relaxed);
    drop(bytes_rx);
    let _ = tokio::task::spawn_blocking(move || reader_thread.join()).await;
    result
}

/// Carries out the session's actions; `Some(Some(reason))` if the port failed, `Some(None)` if
/// the owner went away.
async fn apply(
    session: &mut Session,
    port: &mut Port,
    config: &DriverConfig,
    out: &mpsc::Sender<Output>,
    stats: &mut DriverStats,
) -> Option<Option<String>> {
    while let Some(action) = session.poll_action() {
        match action {
            Action::SetBaud(b) => {
                if let Err(e) = port.set_baud_rate(b) {
                    return Some(Some(format!("cannot set {} to {b} baud: {e}", config.port)));
                }
                let _ = port.clear(serialport::ClearBuffer::Input);
            }
            Action::Transmit(bytes) => {
                if let Err(e) = port.write_all(&bytes).and_then(|_| port.flush()) {
                    return Some(Some(format!("cannot write to {}: {e}", config.port)));
                }
            }
            Action::Event(Event::Reads(records)) => {
                let msg = Message::TagReads(reads_message(&records));
                if out.send(Output::Record(Record::new(now_time(), config.topic.clone(), msg))).await.is_err()
                {
                    return Some(None);
                }
                stats.session = session.stats();
                if out.send(Output::Notice(Notice::Stats(*stats))).await.is_err() {
                    return Some(None);
                }
            }
            Action::Event(e) => {
                if out.send(Output::Notice(Notice::Session(e))).await.is_err() {
                    return Some(None);
                }
            }
        }
    }
    None
}
