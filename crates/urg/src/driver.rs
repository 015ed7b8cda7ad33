//! The tokio actor that runs a [`Session`] over a serial port (USB models ignore the bit rate;
//! RS-232 ones need SS) or TCP (Ethernet models, port 10940): one code path above the two
//! transports. It publishes `/scan` for every scan, timestamped by mapping the sensor's clock
//! to host time; a bad sum drops the scan (counted), a silent scanner gets QT and MD again,
//! a lost connection is reopened with backoff.

use std::time::{Duration, Instant};

use rfidbot_msgs::{Message, Record, topics};
use rfidbot_serial::Link;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;
use tokio::sync::{mpsc, watch};

use crate::params::Params;
use crate::session::{Action, Event, Session, SessionConfig, SessionStats};
use crate::timesync::TimeSync;

/// Where and how to run.
#[derive(Clone, Debug)]
pub struct DriverConfig {
    /// A serial device path, or `HOST:PORT` for TCP.
    pub port: String,
    /// The serial rate to open at (USB models ignore it).
    pub baud: u32,
    /// The session's settings.
    pub session: SessionConfig,
    /// First wait before reconnecting; doubles up to 8 s.
    pub reopen_backoff: Duration,
}

impl DriverConfig {
    /// Defaults for a port or address.
    pub fn new(port: impl Into<String>) -> Self {
        DriverConfig {
            port: port.into(),
            baud: 115_200,
            session: SessionConfig::default(),
            reopen_backoff: Duration::from_millis(250),
        }
    }

    /// Whether the port names a TCP address (`host:port`, not a path).
    pub fn is_tcp(&self) -> bool {
        !self.port.starts_with('/')
            && self.port.rsplit_once(':').is_some_and(|(_, p)| p.parse::<u16>().is_ok())
    }
}

/// What the driver reports.
pub type Output = rfidbot_serial::Output<Event, SessionStats>;

/// Something that happened to the scanner or its connection (scans become records).
pub type Notice = rfidbot_serial::Notice<Event, SessionStats>;

enum Transport {
    Serial(Link),
    Tcp(TcpStream),
}

impl Transport {
    async fn open(config: &DriverConfig) -> Result<Transport, String> {
        if config.is_tcp() {
            let connect = TcpStream::connect(config.port.clone());
            match tokio::time::timeout(Duration::from_secs(3), connect).await {
                Ok(Ok(s)) => {
                    let _ = s.set_nodelay(true);
                    Ok(Transport::Tcp(s))
                }
                Ok(Err(e)) => Err(format!("cannot connect to {}: {e}", config.port)),
                Err(_) => Err(format!("cannot connect to {}: no answer in 3 s", config.port)),
            }
        } else {
            let (path, baud) = (config.port.clone(), config.baud);
            tokio::task::spawn_blocking(move || Link::open(&path, baud))
                .await
                .map_err(|e| e.to_string())?
                .map(Transport::Serial)
        }
    }

    async fn recv(&mut self, buf: &mut [u8]) -> Result<Vec<u8>, String> {
        match self {
            Transport::Serial(l) => l.recv().await,
            Transport::Tcp(s) => match s.read(buf).await {
                Ok(0) => Err("the scanner closed the connection".into()),
                Ok(n) => Ok(buf[..n].to_vec()),
                Err(e) => Err(e.to_string()),
            },
        }
    }

    async fn write(&mut self, bytes: &[u8]) -> Result<(), String> {
        match self {
            Transport::Serial(l) => l.write(bytes),
            Transport::Tcp(s) => s.write_all(bytes).await.map_err(|e| e.to_string()),
        }
    }
}

/// Runs the scanner until `shutdown` turns true.
pub async fn run(config: DriverConfig, out: mpsc::Sender<Output>, mut shutdown: watch::Receiver<bool>) {
    let mut retry = rfidbot_serial::Reconnect::new(config.reopen_backoff);
    while !*shutdown.borrow() {
        let transport = match Transport::open(&config).await {
            Ok(t) => t,
            Err(reason) => {
                if retry.open_failed(&config.port, reason, &out, &mut shutdown).await {
                    continue;
                }
                return;
            }
        };
        retry.opened();
        let Some(reason) = run_transport(&config, transport, &out, &mut shutdown).await else { return };
        if !retry.lost(reason, &out, &mut shutdown).await {
            return;
        }
    }
}

async fn run_transport(
    config: &DriverConfig,
    mut t: Transport,
    out: &mpsc::Sender<Output>,
    shutdown: &mut watch::Receiver<bool>,
) -> Option<String> {
    let mut session = Session::new(config.session.clone(), Instant::now());
    let mut sync = TimeSync::new(50);
    let mut params: Option<Params> = None;
    let mut buf = vec![0u8; 4096];
    let mut last_stats = Instant::now();
    loop {
        for action in session.poll_actions() {
            let sent = match action {
                Action::Transmit(bytes) => {
                    if let Err(e) = t.write(&bytes).await {
                        return Some(e);
                    }
                    true
                }
                Action::Event(Event::Scan { sensor_ms, first_step, values }) => {
                    let p = params
                        .get_or_insert_with(|| session.params().cloned().unwrap_or_else(Params::urg_04lx));
                    let time = sync.map(sensor_ms, rfidbot_serial::now());
                    let scan = p.message(first_step, 1, &values);
                    out.send(Output::Record(Record::new(time, topics::SCAN, Message::Scan(scan))))
                        .await
                        .is_ok()
                }
                Action::Event(e) => {
                    if let Event::Connected { params: p, .. } = &e {
                        params = Some(p.clone());
                    }
                    out.send(Output::Notice(Notice::Session(e))).await.is_ok()
                }
            };
            if !sent {
                return None;
            }
        }
        if last_stats.elapsed() >= Duration::from_secs(1) {
            last_stats = Instant::now();
            if out.send(Output::Notice(Notice::Stats(session.stats()))).await.is_err() {
                return None;
            }
        }
        let deadline = session.poll_timeout();
        tokio::select! {
            bytes = t.recv(&mut buf) => match bytes {
                Ok(bytes) => session.handle_bytes(&bytes, Instant::now()),
                Err(reason) => return Some(reason),
            },
            _ = rfidbot_serial::sleep_until(deadline) => {
                session.handle_timeout(Instant::now());
            }
            _ = shutdown.changed() => {
                session.shutdown();
                for a in session.poll_actions() {
                    if let Action::Transmit(b) = a {
                        let _ = t.write(&b).await;
                    }
                }
                return None;
            }
        }
    }
}
