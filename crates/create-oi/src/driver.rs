//! The tokio actor that runs a [`Session`] over a real serial port (57600 baud): it publishes
//! `/odom` and `/robot/state` for every stream frame, takes velocity commands from a channel,
//! and keeps the session's safety rules (bump, wheel drop, cliff, 500 ms watchdog). On
//! shutdown it stops the wheels and leaves the robot in Passive mode before returning. A port
//! that fails or goes away is reported and reopened with backoff.

use std::time::{Duration, Instant};

use rfidbot_msgs::{Message, Record, VelocityCommand, topics};
use rfidbot_serial::Link;
use tokio::sync::{mpsc, watch};

use crate::device::BAUD;
use crate::session::{Action, Event, Session, SessionConfig, SessionStats};

/// Where and how to run.
#[derive(Clone, Debug)]
pub struct DriverConfig {
    /// Serial device path.
    pub port: String,
    /// The session's settings.
    pub session: SessionConfig,
    /// First wait before reopening a port that failed; doubles up to 8 s.
    pub reopen_backoff: Duration,
}

impl DriverConfig {
    /// Defaults for a port.
    pub fn new(port: impl Into<String>) -> Self {
        DriverConfig {
            port: port.into(),
            session: SessionConfig::default(),
            reopen_backoff: Duration::from_millis(250),
        }
    }
}

/// What the driver reports.
pub type Output = rfidbot_serial::Output<Event, SessionStats>;

/// Something that happened to the robot or its port (odometry and state become records).
pub type Notice = rfidbot_serial::Notice<Event, SessionStats>;

/// Runs the robot until `shutdown` turns true; velocity commands come on `commands`.
pub async fn run(
    config: DriverConfig,
    mut commands: mpsc::Receiver<VelocityCommand>,
    out: mpsc::Sender<Output>,
    mut shutdown: watch::Receiver<bool>,
) {
    let mut retry = rfidbot_serial::Reconnect::new(config.reopen_backoff);
    while !*shutdown.borrow() {
        let path = config.port.clone();
        let link = match tokio::task::spawn_blocking(move || Link::open(&path, BAUD)).await {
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
        let Some(reason) = run_link(&config, link, &mut commands, &out, &mut shutdown).await else { return };
        if !retry.lost(reason, &out, &mut shutdown).await {
            return;
        }
    }
}

async fn run_link(
    config: &DriverConfig,
    mut link: Link,
    commands: &mut mpsc::Receiver<VelocityCommand>,
    out: &mpsc::Sender<Output>,
    shutdown: &mut watch::Receiver<bool>,
) -> Option<String> {
    let mut session = Session::new(config.session.clone(), Instant::now());
    let mut last_stats = Instant::now();
    loop {
        match apply(&mut session, &mut link, out).await {
            Ok(true) => {}
            Ok(false) => return None,
            Err(reason) => return Some(reason),
        }
        if last_stats.elapsed() >= Duration::from_secs(1) {
            last_stats = Instant::now();
            if out.send(Output::Notice(Notice::Stats(session.stats()))).await.is_err() {
                return None;
            }
        }
        let deadline = session.poll_timeout();
        tokio::select! {
            bytes = link.recv() => match bytes {
                Ok(bytes) => session.handle_bytes(&bytes, Instant::now()),
                Err(reason) => return Some(reason),
            },
            cmd = commands.recv() => match cmd {
                Some(cmd) => { session.command(cmd, Instant::now()); }
                // Nobody can command the robot any more: stop it, as on shutdown.
                None => {
                    session.shutdown();
                    let _ = apply(&mut session, &mut link, out).await;
                    return None;
                }
            },
            _ = rfidbot_serial::sleep_until(deadline) => {
                session.handle_timeout(Instant::now());
            }
            _ = shutdown.changed() => {
                session.shutdown();
                let _ = apply(&mut session, &mut link, out).await;
                return None;
            }
        }
    }
}

/// Carries out the session's actions: `Ok(false)` if the owner went away, `Err` if the port
/// failed.
async fn apply(session: &mut Session, link: &mut Link, out: &mpsc::Sender<Output>) -> Result<bool, String> {
    for action in session.poll_actions() {
        let sent = match action {
            Action::Transmit(bytes) => {
                link.write(&bytes)?;
                true
            }
            Action::Event(Event::Odometry(o)) => out
                .send(Output::Record(Record::new(rfidbot_serial::now(), topics::ODOM, Message::Odometry(o))))
                .await
                .is_ok(),
            Action::Event(Event::State(s)) => out
                .send(Output::Record(Record::new(
                    rfidbot_serial::now(),
                    topics::ROBOT_STATE,
                    Message::RobotState(s),
                )))
                .await
                .is_ok(),
            Action::Event(e) => out.send(Output::Notice(Notice::Session(e))).await.is_ok(),
        };
        if !sent {
            return Ok(false);
        }
    }
    Ok(true)
}
