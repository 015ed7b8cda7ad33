//! The host's session with a scanner, time passed in, no I/O: QT (stop whatever it was doing),
//! PP (its parameters), VV and II (for the log), optionally SS (RS-232 models), then continuous
//! MD; each scan is an event. A scan with a bad sum is dropped and counted; no scan for three
//! periods (plus half a second) means QT and MD again.

use std::time::{Duration, Instant};

use crate::command::Command;
use crate::params::Params;
use crate::reply::{Reply, ReplyError, ReplyFramer};

/// How to talk to the scanner.
#[derive(Clone, Debug, PartialEq)]
pub struct SessionConfig {
    /// Change the serial bit rate to this with SS (RS-232 models; USB and Ethernet ignore it).
    pub bit_rate: Option<u32>,
    /// First step to measure (default: AMIN).
    pub start: Option<u16>,
    /// Last step to measure (default: AMAX).
    pub end: Option<u16>,
    /// How long to wait for a reply while setting up.
    pub reply_timeout: Duration,
}

impl Default for SessionConfig {
    fn default() -> Self {
        SessionConfig { bit_rate: None, start: None, end: None, reply_timeout: Duration::from_millis(1000) }
    }
}

/// What the session wants done.
#[derive(Clone, Debug, PartialEq)]
pub enum Action {
    /// Write these bytes.
    Transmit(Vec<u8>),
    /// Tell the owner.
    Event(Event),
}

/// What happened.
#[derive(Clone, Debug, PartialEq)]
pub enum Event {
    /// The scanner answered PP, VV and II, and measures.
    Connected {
        /// Its parameters.
        params: Params,
        /// VV's lines.
        version: Vec<(String, String)>,
        /// II's lines.
        status: Vec<(String, String)>,
    },
    /// A scan: the sensor's timestamp (ms, 24 bits) and the values (mm) from `first_step`.
    Scan {
        /// Sensor time, ms.
        sensor_ms: u32,
        /// First step of the values.
        first_step: u32,
        /// The values, mm (below DMIN: error codes).
        values: Vec<u32>,
    },
    /// A reply was damaged or an error.
    Error(ReplyError),
    /// No scan for too long; measuring starts again.
    Timeout,
}

/// Counters.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SessionStats {
    /// Scans received.
    pub scans: u64,
    /// Scans dropped for a bad sum or bad form.
    pub bad_scans: u64,
    /// Replies dropped because their status line was damaged.
    pub bad_replies: u64,
    /// Times measuring was restarted after a timeout.
    pub restarts: u64,
}

#[derive(Clone, Debug, PartialEq)]
enum Step {
    Quit,
    Params,
    Version,
    Status,
    BitRate,
    Start,
    Streaming,
}

/// The session.
#[derive(Debug)]
pub struct Session {
    config: SessionConfig,
    step: Step,
    framer: ReplyFramer,
    actions: Vec<Action>,
    deadline: Option<Instant>,
    params: Option<Params>,
    version: Vec<(String, String)>,
    status: Vec<(String, String)>,
    measure: Option<Command>,
    stats: SessionStats,
}

impl Session {
    /// A session that starts at `now`.
    pub fn new(config: SessionConfig, now: Instant) -> Session {
        let mut s = Session {
            config,
            step: Step::Quit,
            framer: ReplyFramer::new(),
            actions: vec![],
            deadline: None,
            params: None,
            version: vec![],
            status: vec![],
            measure: None,
            stats: SessionStats::default(),
        };
        s.send(Command::Qt, Step::Quit, now);
        s
    }

    /// The scanner's parameters, once known.
    pub fn params(&self) -> Option<&Params> {
        self.params.as_ref()
    }

    /// The counters.
    pub fn stats(&self) -> SessionStats {
        SessionStats { bad_replies: self.framer.bad_replies, ..self.stats }
    }

    /// The next things to do.
    pub fn poll_actions(&mut self) -> Vec<Action> {
        std::mem::take(&mut self.actions)
    }

    /// When [`Session::handle_timeout`] must be called next.
    pub fn poll_timeout(&self) -> Option<Instant> {
        self.deadline
    }

    fn send(&mut self, cmd: Command, step: Step, now: Instant) {
        self.actions.push(Action::Transmit(cmd.encode()));
        self.step = step;
        self.deadline = Some(now + self.config.reply_timeout);
    }

    fn scan_deadline(&self, now: Instant) -> Instant {
        let period = self.params.as_ref().map_or(0.1, Params::period_s);
        now + Duration::from_secs_f64(3.0 * period + 0.5)
    }

    /// Bytes arrived from the scanner.
    pub fn handle_bytes(&mut self, bytes: &[u8], now: Instant) {
        self.framer.push(bytes);
        while let Some(reply) = self.framer.next_reply() {
            self.handle_reply(reply, now);
        }
    }

    fn handle_reply(&mut self, reply: Reply, now: Instant) {
        let cmd2 = reply.echo.get(..2).unwrap_or("");
        match (&self.step, cmd2) {
            (Step::Quit, "QT") => self.send(Command::Pp, Step::Params, now),
            (Step::Quit, "SC") => self.send(Command::Qt, Step::Quit, now),
            (Step::Params, "PP") => match reply.info().and_then(|i| Params::from_info(&i)) {
                Ok(p) => {
                    self.params = Some(p);
                    self.send(Command::Vv, Step::Version, now);
                }
                Err(e) => {
                    self.actions.push(Action::Event(Event::Error(e)));
                    self.send(Command::Pp, Step::Params, now);
                }
            },
            (Step::Version, "VV") => {
                self.version = reply.info().unwrap_or_default();
                self.send(Command::Ii, Step::Status, now);
            }
            (Step::Status, "II") => {
                self.status = reply.info().unwrap_or_default();
                match self.config.bit_rate {
                    Some(b) => self.send(Command::Ss(b), Step::BitRate, now),
                    None => self.start_measuring(now),
                }
            }
            (Step::BitRate, "SS") => self.start_measuring(now),
            (Step::Start, "MD") if reply.ok() => {
                self.step = Step::Streaming;
                self.deadline = Some(self.scan_deadline(now));
                let params = self.params.clone().unwrap_or_else(Params::urg_04lx);
                self.actions.push(Action::Event(Event::Connected {
                    params,
                    version: self.version.clone(),
                    status: self.status.clone(),
                }));
            }
            (Step::Start, "MD") => {
                self.actions.push(Action::Event(Event::Error(reply.status_error())));
                self.send(Command::Qt, Step::Quit, now);
            }
            (Step::Streaming, "MD") if reply.status == "99" => {
                self.deadline = Some(self.scan_deadline(now));
                match reply.scan(3) {
                    Ok((sensor_ms, values)) => {
                        self.stats.scans += 1;
                        let first_step = reply.echo.get(2..6).and_then(|s| s.parse().ok()).unwrap_or(0);
                        self.actions.push(Action::Event(Event::Scan { sensor_ms, first_step, values }));
                    }
                    Err(e) => {
                        self.stats.bad_scans += 1;
                        self.actions.push(Action::Event(Event::Error(e)));
                    }
                }
            }
            (Step::Streaming, "MD") if reply.status != "00" => {
                self.actions.push(Action::Event(Event::Error(reply.status_error())));
            }
            // Late answers to earlier commands, scans after a QT: nothing to do.
            _ => {}
        }
    }

    fn start_measuring(&mut self, now: Instant) {
        let p = self.params.clone().unwrap_or_else(Params::urg_04lx);
        let cmd = Command::Measure {
            three: true,
            start: self.config.start.unwrap_or(p.amin as u16),
            end: self.config.end.unwrap_or(p.amax as u16),
            cluster: 0,
            interval: 0,
            count: 0,
        };
        self.measure = Some(cmd.clone());
        self.send(cmd, Step::Start, now);
    }

    /// Time passed.
    pub fn handle_timeout(&mut self, now: Instant) {
        if self.deadline.is_none_or(|d| now < d) {
            return;
        }
        if self.step == Step::Streaming {
            self.stats.restarts += 1;
            self.actions.push(Action::Event(Event::Timeout));
        }
        self.framer.reset();
        // Stop whatever it was doing and set up again.
        self.send(Command::Qt, Step::Quit, now);
    }

    /// Stops measuring (QT): the laser goes off.
    pub fn shutdown(&mut self) {
        self.actions.push(Action::Transmit(Command::Qt.encode()));
        self.deadline = None;
    }
}
