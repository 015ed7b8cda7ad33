//! The tokio actor that runs a [`Session`] over a real serial port.
//!
//! It opens the port, pumps bytes and timeouts into the session, applies its baud changes and
//! writes, and publishes one `/rfid/reads` record per read cycle, timestamped with the host's
//! clock when the cycle's last frame arrived. A port that cannot be opened, or that goes away
//! (unplugged), is reported and retried with backoff; the boot sequence runs again each time.

use std::time::{Duration, Instant};

use rfidbot_msgs::{Message, Record, TagRead, TagReads, topics};
use rfidbot_serial::Link;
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
pub type Output = rfidbot_serial::Output<Event, DriverStats>;

/// Something that happened to the reader or its port.
pub type Notice = rfidbot_serial::Notice<Event, DriverStats>;

/// The driver's counters.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DriverStats {
    /// The current session's counters.
    pub session: SessionStats,
    /// Times the port was (re)opened after the first.
    pub reconnects: u64,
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

/// Runs the reader until `shutdown` turns true, sending what happens to `out`. Returns when
/// shut down or when `out` is closed.
pub async fn run(config: DriverConfig, out: mpsc::Sender<Output>, mut shutdown: watch::Receiver<bool>) {
    let mut stats = DriverStats::default();
    let mut retry = rfidbot_serial::Reconnect::new(config.reopen_backoff);
    while !*shutdown.borrow() {
        let (path, baud) = (config.port.clone(), config.session.fast_baud);
        let link = match tokio::task::spawn_blocking(move || Link::open(&path, baud)).await {
            Ok(Ok(link)) => link,
            Ok(Err(reason)) => {
                if retry.open_failed(&config.port, reason, &out, &mut shutdown).await {
                    continue;
                }
                return;
            }
            Err(_) => return,
        };
        retry.opened();
        stats.reconnects = retry.reconnects();
        let Some(reason) = run_link(&config, link, &out, &mut shutdown, &mut stats).await else { return };
        if !retry.lost(reason, &out, &mut shutdown).await {
            return;
        }
    }
}

/// Runs one session on an open link; `None` on shutdown (or when the owner went away), else
/// why the link was lost.
async fn run_link(
    config: &DriverConfig,
    mut link: Link,
    out: &mpsc::Sender<Output>,
    shutdown: &mut watch::Receiver<bool>,
    stats: &mut DriverStats,
) -> Option<String> {
    let mut session = Session::new(config.session.clone(), Instant::now());
    loop {
        match apply(&mut session, &mut link, config, out, stats).await {
            Ok(true) => {}
            Ok(false) => return None,
            Err(reason) => return Some(reason),
        }
        let deadline = session.poll_timeout();
        tokio::select! {
            bytes = link.recv() => match bytes {
                Ok(bytes) => session.handle_bytes(&bytes, Instant::now()),
                Err(reason) => return Some(reason),
            },
            _ = rfidbot_serial::sleep_until(deadline) => {
                session.handle_timeout(Instant::now());
            }
            _ = shutdown.changed() => return None,
        }
    }
}

/// Carries out the session's actions: `Ok(false)` if the owner went away, `Err` if the port
/// failed.
async fn apply(
    session: &mut Session,
    link: &mut Link,
    config: &DriverConfig,
    out: &mpsc::Sender<Output>,
    stats: &mut DriverStats,
) -> Result<bool, String> {
    while let Some(action) = session.poll_action() {
        let sent = match action {
            Action::SetBaud(b) => {
                link.set_baud(b)?;
                true
            }
            Action::Transmit(bytes) => {
                link.write(&bytes)?;
                true
            }
            Action::Event(Event::Reads(records)) => {
                let msg = Message::TagReads(reads_message(&records));
                stats.session = session.stats();
                out.send(Output::Record(Record::new(rfidbot_serial::now(), config.topic.clone(), msg)))
                    .await
                    .is_ok()
                    && out.send(Output::Notice(Notice::Stats(*stats))).await.is_ok()
            }
            Action::Event(e) => out.send(Output::Notice(Notice::Session(e))).await.is_ok(),
        };
        if !sent {
            return Ok(false);
        }
    }
    Ok(true)
}
