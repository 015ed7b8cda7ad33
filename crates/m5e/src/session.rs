//! The host's session with a reader, as a state machine with time passed in.
//!
//! Boot sequence (as the report's driver and HRL's `lib_M5e.py` do it): open at 230400 and
//! ask for the version; with no answer, reopen at 9600 (the bootloader's rate after power-up),
//! set the rate to 230400 and reopen; then Boot Firmware (status 0x0101, "already running", is
//! fine), set the antenna ports, the read power, Gen2 and the region. Then loop: Read Tag
//! Multiple (50 ms), read the tag buffer page by page with its metadata, clear it, and emit one
//! batch of reads per cycle (empty cycles too: they say where no tag was heard).
//!
//! Feed it bytes with [`Session::handle_bytes`] and the passing of time with
//! [`Session::handle_timeout`]; take what it wants done, in order, from
//! [`Session::poll_action`]; [`Session::poll_timeout`] says when it next needs waking.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use crate::frame::{Decoder, Direction, ResponseFrame};
use crate::message::{
    Command, Metadata, Protocol, Region, Response, ResponseError, TagRecord, VersionInfo, parse_response,
};
use crate::{DecodeStats, Status};

/// How the session talks to the reader.
#[derive(Clone, Debug, PartialEq)]
pub struct SessionConfig {
    /// The rate the session runs at.
    pub fast_baud: u32,
    /// The bootloader's rate after power-up.
    pub boot_baud: u32,
    /// Transmit and receive antenna ports.
    pub antenna: (u8, u8),
    /// Read power, centi-dBm.
    pub read_power_cdbm: u16,
    /// Air protocol.
    pub protocol: Protocol,
    /// Region.
    pub region: Region,
    /// Read Tag Multiple's search time, ms.
    pub read_timeout_ms: u16,
    /// How long to wait for a response beyond the command's own time.
    pub response_timeout: Duration,
    /// How long Boot Firmware may take.
    pub boot_timeout: Duration,
    /// Consecutive timeouts while running before the boot sequence starts again.
    pub timeouts_before_restart: u32,
    /// First wait before trying again when the reader answers at no rate; doubles up to
    /// `max_backoff`.
    pub backoff: Duration,
    /// Longest wait between attempts.
    pub max_backoff: Duration,
}

impl Default for SessionConfig {
    fn default() -> Self {
        SessionConfig {
            fast_baud: 230_400,
            boot_baud: 9_600,
            antenna: (1, 1),
            read_power_cdbm: 3000,
            protocol: Protocol::Gen2,
            region: Region::Na,
            read_timeout_ms: 50,
            response_timeout: Duration::from_millis(200),
            boot_timeout: Duration::from_millis(1500),
            timeouts_before_restart: 3,
            backoff: Duration::from_millis(500),
            max_backoff: Duration::from_secs(8),
        }
    }
}

/// Something the session wants done, in the order given.
#[derive(Clone, Debug, PartialEq)]
pub enum Action {
    /// Set (or reopen) the serial port at this rate; discard anything buffered.
    SetBaud(u32),
    /// Write these bytes.
    Transmit(Vec<u8>),
    /// Tell the owner.
    Event(Event),
}

/// What happened.
#[derive(Clone, Debug, PartialEq)]
pub enum Event {
    /// The reader is configured and reading.
    Connected {
        /// Its version.
        version: VersionInfo,
        /// Whether it had to be booted from the bootloader.
        booted: bool,
    },
    /// One read cycle's tags (possibly none).
    Reads(Vec<TagRecord>),
    /// Nothing answered at this rate.
    NoAnswer {
        /// The rate tried.
        baud: u32,
    },
    /// A command went unanswered while running.
    Timeout {
        /// Its opcode.
        opcode: u8,
    },
    /// A response was an error, or made no sense.
    Error(ResponseError),
    /// The session starts the boot sequence again.
    Restarting {
        /// Why.
        reason: String,
    },
}

/// Counters, for the status display and the log.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SessionStats {
    /// Read cycles completed.
    pub cycles: u64,
    /// Tags reported.
    pub reads: u64,
    /// Commands that timed out.
    pub timeouts: u64,
    /// Boot sequences started again.
    pub restarts: u64,
    /// Error statuses and malformed responses.
    pub errors: u64,
    /// What the frame decoder threw away.
    pub decoder: DecodeStats,
}

#[derive(Clone, Debug, PartialEq)]
enum Step {
    /// Get Version at the fast rate.
    Probe,
    /// Get Version at the boot rate.
    ProbeBoot,
    /// Set Baud Rate at the boot rate.
    SwitchBaud,
    /// Boot Firmware.
    Boot,
    /// The n-th configuration command.
    Configure(usize),
    /// Read Tag Multiple.
    Search,
    /// Get Tag Buffer pages; `expected` tags in all.
    Fetch { expected: u32 },
    /// Clear Tag Buffer.
    Clear,
    /// Waiting before the next attempt.
    Backoff,
}

/// The session.
#[derive(Debug)]
pub struct Session {
    config: SessionConfig,
    step: Step,
    pending: Option<Command>,
    deadline: Option<Instant>,
    decoder: Decoder,
    actions: VecDeque<Action>,
    version: Option<VersionInfo>,
    booted: bool,
    batch: Vec<TagRecord>,
    consecutive_timeouts: u32,
    backoff: Duration,
    stats: SessionStats,
}

impl Session {
    /// A session that starts its boot sequence at `now`.
    pub fn new(config: SessionConfig, now: Instant) -> Session {
        let backoff = config.backoff;
        let mut s = Session {
            config,
            step: Step::Probe,
            pending: None,
            deadline: None,
            decoder: Decoder::new(Direction::FromReader),
            actions: VecDeque::new(),
            version: None,
            booted: false,
            batch: Vec::new(),
            consecutive_timeouts: 0,
            backoff,
            stats: SessionStats::default(),
        };
        s.start(now);
        s
    }

    /// The counters.
    pub fn stats(&self) -> SessionStats {
        SessionStats { decoder: self.decoder.stats(), ..self.stats }
    }

    /// The reader's version, once known.
    pub fn version(&self) -> Option<VersionInfo> {
        self.version
    }

    /// Whether the reader is configured and reading.
    pub fn is_running(&self) -> bool {
        matches!(self.step, Step::Search | Step::Fetch { .. } | Step::Clear)
    }

    /// The next thing to do.
    pub fn poll_action(&mut self) -> Option<Action> {
        self.actions.pop_front()
    }

    /// When [`Session::handle_timeout`] must be called next.
    pub fn poll_timeout(&self) -> Option<Instant> {
        self.deadline
    }

    fn set_baud(&mut self, baud: u32) {
        self.decoder.reset();
        self.actions.push_back(Action::SetBaud(baud));
    }

    fn event(&mut self, e: Event) {
        self.actions.push_back(Action::Event(e));
    }

    fn send(&mut self, cmd: Command, step: Step, now: Instant) {
        let wait = match &cmd {
            Command::BootFirmware => self.config.boot_timeout,
            Command::ReadTagMultiple { timeout_ms, .. } => {
                self.config.response_timeout + Duration::from_millis(u64::from(*timeout_ms))
            }
            _ => self.config.response_timeout,
        };
        self.actions.push_back(Action::Transmit(cmd.encode()));
        self.pending = Some(cmd);
        self.step = step;
        self.deadline = Some(now + wait);
    }

    fn start(&mut self, now: Instant) {
        self.booted = false;
        self.set_baud(self.config.fast_baud);
        self.send(Command::GetVersion, Step::Probe, now);
    }

    fn restart(&mut self, reason: String, now: Instant) {
        self.stats.restarts += 1;
        self.batch.clear();
        self.event(Event::Restarting { reason });
        self.start(now);
    }

    fn configure_command(&self, i: usize) -> Option<Command> {
        let c = &self.config;
        Some(match i {
            0 => Command::SetAntennaPort { tx: c.antenna.0, rx: c.antenna.1 },
            1 => Command::SetReadTxPower(c.read_power_cdbm),
            2 => Command::SetTagProtocol(c.protocol),
            3 => Command::SetRegion(c.region),
            _ => return None,
        })
    }

    fn search(&mut self, now: Instant) {
        let cmd = Command::ReadTagMultiple { flags: 0, timeout_ms: self.config.read_timeout_ms };
        self.send(cmd, Step::Search, now);
    }

    fn configure(&mut self, i: usize, now: Instant) {
        match self.configure_command(i) {
            Some(cmd) => self.send(cmd, Step::Configure(i), now),
            None => {
                let version = self.version.unwrap_or_default();
                self.event(Event::Connected { version, booted: self.booted });
                self.backoff = self.config.backoff;
                self.search(now);
            }
        }
    }

    /// Bytes arrived from the reader.
    pub fn handle_bytes(&mut self, bytes: &[u8], now: Instant) {
        self.decoder.push(bytes);
        loop {
            let crc_errors = self.decoder.stats().crc_errors;
            let frame = self.decoder.next_frame();
            if self.decoder.stats().crc_errors > crc_errors && self.pending.is_some() {
                // The answer we wait for arrived damaged: ask again now rather than time out.
                self.retry_damaged(now);
            }
            let Some(raw) = frame else { break };
            let frame = ResponseFrame {
                opcode: raw.opcode,
                status: raw.status.unwrap_or(Status::OK),
                data: raw.data,
            };
            self.handle_frame(frame, now);
        }
    }

    fn retry_damaged(&mut self, now: Instant) {
        let Some(cmd) = self.pending.clone() else { return };
        match self.step.clone() {
            // The tag count was lost: read pages until the buffer says it is empty.
            Step::Search => self.fetch(u32::MAX, now),
            // Ask for the same page again.
            Step::Fetch { expected } => {
                let again = Command::GetTagBuffer { metadata: Metadata::DRIVER, read_option: 1 };
                self.send(again, Step::Fetch { expected }, now);
            }
            step => self.send(cmd, step, now),
        }
    }

    fn handle_frame(&mut self, frame: ResponseFrame, now: Instant) {
        let Some(cmd) = self.pending.clone() else { return };
        let response = match parse_response(&cmd, &frame) {
            // A late answer to an earlier command: ignore it and keep waiting.
            Err(ResponseError::WrongOpcode { .. }) => return,
            r => r,
        };
        self.pending = None;
        self.deadline = None;
        self.consecutive_timeouts = 0;
        let step = self.step.clone();
        match (step, response) {
            (Step::Probe | Step::ProbeBoot, Ok(Response::Version(v))) => {
                self.version = Some(v);
                if self.step == Step::ProbeBoot {
                    self.send(Command::SetBaudRate(self.config.fast_baud), Step::SwitchBaud, now);
                } else {
                    self.booted = v.in_bootloader();
                    self.send(Command::BootFirmware, Step::Boot, now);
                }
            }
            (Step::SwitchBaud, Ok(_)) => {
                self.set_baud(self.config.fast_baud);
                self.send(Command::GetVersion, Step::Probe, now);
            }
            (Step::Boot, Ok(r)) => {
                if let Response::Version(v) = r {
                    self.version = Some(v);
                }
                self.configure(0, now);
            }
            (Step::Configure(i), r) => {
                if let Err(e) = r {
                    if e == (ResponseError::Status { opcode: cmd.opcode(), status: Status::INVALID_OPCODE }) {
                        // The application is not running: boot it.
                        self.booted = true;
                        self.send(Command::BootFirmware, Step::Boot, now);
                        return;
                    }
                    self.stats.errors += 1;
                    self.event(Event::Error(e));
                }
                self.configure(i + 1, now);
            }
            (Step::Search, Ok(Response::TagsFound(0))) => self.finish_cycle(now),
            (Step::Search, Ok(Response::TagsFound(n))) => {
                self.batch.clear();
                self.fetch(n, now);
            }
            (Step::Fetch { expected }, Ok(Response::Buffer(page))) => {
                let empty = page.tags.is_empty();
                self.batch.extend(page.tags);
                if empty || self.batch.len() as u32 >= expected {
                    self.send(Command::ClearTagBuffer, Step::Clear, now);
                } else {
                    self.fetch(expected, now);
                }
            }
            (
                Step::Fetch { .. },
                Err(ResponseError::Status { status: Status::TAG_BUFFER_NOT_ENOUGH_TAGS, .. }),
            ) => {
                self.send(Command::ClearTagBuffer, Step::Clear, now);
            }
            (Step::Clear, _) => self.finish_cycle(now),
            (_, Err(ResponseError::Status { status: Status::INVALID_OPCODE, .. })) => {
                // The reader fell back into its bootloader (it was reset): boot it again.
                self.stats.restarts += 1;
                self.event(Event::Restarting { reason: "the reader is in its bootloader".into() });
                self.booted = true;
                self.batch.clear();
                self.send(Command::BootFirmware, Step::Boot, now);
            }
            (step, Err(e)) => {
                self.stats.errors += 1;
                self.event(Event::Error(e));
                match step {
                    Step::Probe | Step::ProbeBoot | Step::SwitchBaud | Step::Boot => {
                        self.restart("bad answer while booting".into(), now)
                    }
                    _ => {
                        self.batch.clear();
                        self.search(now);
                    }
                }
            }
            (step, Ok(other)) => {
                self.stats.errors += 1;
                let message = format!("unexpected {other:?} in {step:?}");
                self.event(Event::Error(ResponseError::Malformed { opcode: cmd.opcode(), message }));
                self.restart("the session lost its place".into(), now);
            }
        }
    }

    fn fetch(&mut self, expected: u32, now: Instant) {
        let cmd = Command::GetTagBuffer { metadata: Metadata::DRIVER, read_option: 0 };
        self.send(cmd, Step::Fetch { expected }, now);
    }

    fn finish_cycle(&mut self, now: Instant) {
        self.stats.cycles += 1;
        self.stats.reads += self.batch.len() as u64;
        let batch = std::mem::take(&mut self.batch);
        self.event(Event::Reads(batch));
        self.search(now);
    }

    /// Time passed; call at (or after) [`Session::poll_timeout`].
    pub fn handle_timeout(&mut self, now: Instant) {
        let Some(deadline) = self.deadline else { return };
        if now < deadline {
            return;
        }
        self.deadline = None;
        let pending = self.pending.take();
        match self.step.clone() {
            Step::Probe => {
                self.event(Event::NoAnswer { baud: self.config.fast_baud });
                self.set_baud(self.config.boot_baud);
                self.send(Command::GetVersion, Step::ProbeBoot, now);
            }
            Step::ProbeBoot | Step::SwitchBaud => {
                self.event(Event::NoAnswer { baud: self.config.boot_baud });
                self.step = Step::Backoff;
                self.deadline = Some(now + self.backoff);
                self.backoff = (self.backoff * 2).min(self.config.max_backoff);
            }
            Step::Backoff => self.start(now),
            step => {
                self.stats.timeouts += 1;
                self.consecutive_timeouts += 1;
                let opcode = pending.as_ref().map_or(0, Command::opcode);
                self.event(Event::Timeout { opcode });
                if self.consecutive_timeouts >= self.config.timeouts_before_restart {
                    self.consecutive_timeouts = 0;
                    self.restart(
                        format!("{} commands in a row went unanswered", self.config.timeouts_before_restart),
                        now,
                    );
                } else if let Some(cmd) = pending {
                    // Try the same command again; a search restarts its cycle.
                    match step {
                        Step::Fetch { .. } | Step::Clear | Step::Search => {
                            self.batch.clear();
                            self.search(now)
                        }
                        s => self.send(cmd, s, now),
                    }
                }
            }
        }
    }
}
