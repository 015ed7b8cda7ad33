//! What every device driver and simulated device shares at the I/O edge.
//!
//! - [`Link`]: a serial port whose blocking reads run on a thread of their own and arrive on a
//!   tokio channel, so a driver's actor can `select!` on bytes, timers and commands without
//!   blocking the runtime.
//! - [`PtyLink`]: a pseudo-terminal pair with a symlink at a chosen path, for simulated
//!   devices; the device side can read the baud rate the host set.
//! - [`now`]: the host clock as a record time (a clock before 1970 reads as 0, never a panic).

use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, SystemTime};

use rfidbot_msgs::Time;
use serialport::{SerialPort, TTYPort};
use tokio::sync::mpsc;

/// The host's wall clock now, as a record time.
pub fn now() -> Time {
    let nanos = SystemTime::now().duration_since(SystemTime::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
    Time::from_nanos(i64::try_from(nanos).unwrap_or(i64::MAX))
}

/// Why a port did not open, in words a person bringing up hardware can act on.
pub fn explain_open_error(port: &str, e: &serialport::Error) -> String {
    let missing = || {
        format!("no such port {port} (is the device plugged in? `ls /dev/serial/by-id` lists serial devices)")
    };
    match e.kind() {
        serialport::ErrorKind::NoDevice => missing(),
        serialport::ErrorKind::Io(std::io::ErrorKind::NotFound) => missing(),
        serialport::ErrorKind::Io(std::io::ErrorKind::PermissionDenied) => format!(
            "permission denied on {port} (add yourself to the dialout group: `sudo usermod -aG dialout $USER`, then log in again)"
        ),
        _ => format!("{port}: {e}"),
    }
}

/// An open serial port: writes go straight out, reads arrive on [`Link::recv`].
pub struct Link {
    port: Box<dyn SerialPort>,
    rx: mpsc::Receiver<Result<Vec<u8>, String>>,
    stop: Arc<AtomicBool>,
    reader: Option<JoinHandle<()>>,
    name: String,
}

impl Link {
    /// Opens `path` at `baud` (8N1). Blocking: call it from `spawn_blocking` in an actor.
    pub fn open(path: &str, baud: u32) -> Result<Link, String> {
        let port = serialport::new(path, baud)
            .timeout(Duration::from_millis(20))
            .open()
            .map_err(|e| explain_open_error(path, &e))?;
        let mut reader = port.try_clone().map_err(|e| format!("cannot read {path}: {e}"))?;
        let (tx, rx) = mpsc::channel(64);
        let stop = Arc::new(AtomicBool::new(false));
        let stop_reader = stop.clone();
        let handle = std::thread::Builder::new()
            .name(format!("read {path}"))
            .spawn(move || {
                let mut buf = [0u8; 1024];
                while !stop_reader.load(Ordering::Relaxed) {
                    match reader.read(&mut buf) {
                        Ok(0) => {}
                        Ok(n) => {
                            if tx.blocking_send(Ok(buf[..n].to_vec())).is_err() {
                                return;
                            }
                        }
                        Err(e)
                            if matches!(
                                e.kind(),
                                std::io::ErrorKind::TimedOut | std::io::ErrorKind::Interrupted
                            ) => {}
                        Err(e) => {
                            let _ = tx.blocking_send(Err(e.to_string()));
                            return;
                        }
                    }
                }
            })
            .map_err(|e| format!("cannot start reading {path}: {e}"))?;
        Ok(Link { port, rx, stop, reader: Some(handle), name: path.to_owned() })
    }

    /// The port's path.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The next bytes read; an error when the port failed or went away.
    pub async fn recv(&mut self) -> Result<Vec<u8>, String> {
        match self.rx.recv().await {
            Some(Ok(bytes)) => Ok(bytes),
            Some(Err(e)) => Err(format!("{} failed: {e}", self.name)),
            None => Err(format!("{} closed", self.name)),
        }
    }

    /// Writes all bytes.
    pub fn write(&mut self, bytes: &[u8]) -> Result<(), String> {
        self.port
            .write_all(bytes)
            .and_then(|_| self.port.flush())
            .map_err(|e| format!("cannot write to {}: {e}", self.name))
    }

    /// Changes the rate and drops whatever was buffered at the old one.
    pub fn set_baud(&mut self, baud: u32) -> Result<(), String> {
        self.port.set_baud_rate(baud).map_err(|e| format!("cannot set {} to {baud} baud: {e}", self.name))?;
        let _ = self.port.clear(serialport::ClearBuffer::Input);
        Ok(())
    }
}

impl Drop for Link {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        self.rx.close();
        if let Some(h) = self.reader.take() {
            // The reader wakes within its 20 ms timeout.
            let _ = h.join();
        }
    }
}

/// A pseudo-terminal for a simulated device: hosts open [`PtyLink::path`] as a serial port.
pub struct PtyLink {
    /// The device's end.
    pub master: TTYPort,
    /// Kept open so the device can read the host's settings and reads do not fail when the
    /// host closes its end.
    pub slave: TTYPort,
    path: PathBuf,
}

impl PtyLink {
    /// Creates the pair and a symlink at `path` to its host end (replacing an old link).
    pub fn create(path: &Path) -> std::io::Result<PtyLink> {
        let (mut master, slave) = TTYPort::pair().map_err(std::io::Error::other)?;
        let name = slave.name().ok_or_else(|| std::io::Error::other("the pseudo-terminal has no name"))?;
        if path.symlink_metadata().is_ok() {
            std::fs::remove_file(path)?;
        }
        std::os::unix::fs::symlink(&name, path)?;
        master.set_timeout(Duration::from_millis(5)).map_err(std::io::Error::other)?;
        Ok(PtyLink { master, slave, path: path.to_owned() })
    }

    /// The link hosts open.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The baud rate the host set on its end.
    pub fn host_baud(&self) -> u32 {
        self.slave.baud_rate().unwrap_or(0)
    }

    /// Reads what the host sent (nothing within 5 ms, or no host: empty).
    pub fn read(&mut self, buf: &mut [u8]) -> usize {
        match self.master.read(buf) {
            Ok(n) => n,
            Err(e) if matches!(e.kind(), std::io::ErrorKind::TimedOut | std::io::ErrorKind::Interrupted) => 0,
            Err(_) => {
                // No host has the port open yet.
                std::thread::sleep(Duration::from_millis(5));
                0
            }
        }
    }

    /// Sends bytes to the host.
    pub fn write(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        self.master.write_all(bytes)
    }

    /// Drops what the host sent and nobody read.
    pub fn discard_input(&mut self) {
        let _ = self.master.clear(serialport::ClearBuffer::Input);
    }
}

impl Drop for PtyLink {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

/// What a device driver reports: records for the bus and notices for people.
#[derive(Clone, Debug, PartialEq)]
pub enum Output<E, S> {
    /// A record for the bus.
    Record(rfidbot_msgs::Record),
    /// Something worth telling.
    Notice(Notice<E, S>),
}

/// Something that happened to a device or its connection; `E` are the device session's
/// events, `S` its counters.
#[derive(Clone, Debug, PartialEq)]
pub enum Notice<E, S> {
    /// The port (or address) could not be opened.
    OpenFailed {
        /// The port.
        port: String,
        /// Why, with a hint where one helps.
        reason: String,
    },
    /// The connection went away or failed.
    Disconnected {
        /// Why.
        reason: String,
    },
    /// A session event.
    Session(E),
    /// Counters.
    Stats(S),
}

/// Sleeps for `d`; true if shutdown was asked for meanwhile (or before).
pub async fn sleep_or_shutdown(d: Duration, shutdown: &mut tokio::sync::watch::Receiver<bool>) -> bool {
    tokio::select! {
        _ = tokio::time::sleep(d) => *shutdown.borrow(),
        _ = shutdown.changed() => true,
    }
}

/// The next wait after a failed connection: doubled, at most 8 s.
pub fn next_backoff(d: Duration) -> Duration {
    (d * 2).min(Duration::from_secs(8))
}

/// Sleeps until a session's deadline; never wakes when there is none.
pub async fn sleep_until(deadline: Option<std::time::Instant>) {
    match deadline {
        Some(d) => tokio::time::sleep_until(tokio::time::Instant::from_std(d)).await,
        None => std::future::pending().await,
    }
}

/// A driver's reconnection policy: report what went wrong, wait (doubling from the first
/// wait up to 8 s, reset on every successful open), and say whether to try again.
#[derive(Clone, Debug)]
pub struct Reconnect {
    first: Duration,
    wait: Duration,
    opened: u64,
}

impl Reconnect {
    /// Starts waiting `first` after the first failure.
    pub fn new(first: Duration) -> Self {
        Reconnect { first, wait: first, opened: 0 }
    }

    /// The port opened: the next failure waits the first wait again.
    pub fn opened(&mut self) {
        self.wait = self.first;
        self.opened += 1;
    }

    /// Times the port was opened again after the first time.
    pub fn reconnects(&self) -> u64 {
        self.opened.saturating_sub(1)
    }

    /// Reports that `port` did not open and waits; false when the run should end (shutdown, or
    /// nobody listens any more).
    pub async fn open_failed<E, S>(
        &mut self,
        port: &str,
        reason: String,
        out: &tokio::sync::mpsc::Sender<Output<E, S>>,
        shutdown: &mut tokio::sync::watch::Receiver<bool>,
    ) -> bool {
        let again = self.report(Notice::OpenFailed { port: port.to_owned(), reason }, out, shutdown).await;
        self.wait = next_backoff(self.wait);
        again
    }

    /// Reports that the connection was lost and waits; false when the run should end.
    pub async fn lost<E, S>(
        &mut self,
        reason: String,
        out: &tokio::sync::mpsc::Sender<Output<E, S>>,
        shutdown: &mut tokio::sync::watch::Receiver<bool>,
    ) -> bool {
        self.report(Notice::Disconnected { reason }, out, shutdown).await
    }

    async fn report<E, S>(
        &self,
        notice: Notice<E, S>,
        out: &tokio::sync::mpsc::Sender<Output<E, S>>,
        shutdown: &mut tokio::sync::watch::Receiver<bool>,
    ) -> bool {
        out.send(Output::Notice(notice)).await.is_ok() && !sleep_or_shutdown(self.wait, shutdown).await
    }
}
