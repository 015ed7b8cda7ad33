//! The host's session with a Create, with the safety rules in it: time passed in, no I/O.
//!
//! Start → Safe (Full only when configured) → Stream the packets it needs (every 15 ms). Each
//! stream frame becomes an odometry pose and a robot state. Safety lives here, not in callers:
//! a bump, wheel drop or cliff stops the wheels at once (on the frame that reports it); while
//! a bump lasts only backing off or turning on the spot is let through, while a wheel drop or
//! cliff lasts nothing is; no velocity command for the watchdog period stops the wheels; a
//! stream that goes quiet restarts the sequence; [`Session::shutdown`] stops, then Passive.

use std::time::{Duration, Instant};

use rfidbot_msgs::{Odometry, OiMode, RobotState, VelocityCommand};

use crate::command::{Command, wheel_speeds};
use crate::odometry::{AngleMode, OdometryIntegrator};
use crate::packet::Sensors;
use crate::stream::{Framer, FramerStats};

/// The packets the session streams: bumps and wheel drops, cliffs, distance, angle, battery,
/// OI mode, requested wheel speeds.
pub const STREAM_PACKETS: [u8; 16] = [7, 9, 10, 11, 12, 19, 20, 21, 22, 23, 24, 25, 26, 35, 41, 42];

/// How the session drives the Create.
#[derive(Clone, Debug, PartialEq)]
pub struct SessionConfig {
    /// Use Full mode (no cliff or wheel-drop protection in the firmware) instead of Safe.
    pub full_mode: bool,
    /// Stop when no velocity command came for this long.
    pub watchdog: Duration,
    /// Restart the sequence when no stream frame came for this long.
    pub stream_timeout: Duration,
    /// Distance between the wheels, metres.
    pub wheel_base_m: f64,
    /// How turns are integrated.
    pub angle_mode: AngleMode,
}

impl Default for SessionConfig {
    fn default() -> Self {
        SessionConfig {
            full_mode: false,
            watchdog: Duration::from_millis(500),
            stream_timeout: Duration::from_millis(1000),
            wheel_base_m: 0.258,
            angle_mode: AngleMode::Fused,
        }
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

/// Why the wheels were stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopReason {
    /// A bumper is pressed.
    Bump,
    /// A wheel dropped.
    WheelDrop,
    /// A cliff sensor fired.
    Cliff,
    /// No velocity command for the watchdog period.
    Watchdog,
    /// The session is shutting down.
    Shutdown,
}

/// What happened.
#[derive(Clone, Debug, PartialEq)]
pub enum Event {
    /// The start sequence was sent.
    Started,
    /// New odometry (one per stream frame).
    Odometry(Odometry),
    /// New robot state (one per stream frame).
    State(RobotState),
    /// The wheels were stopped.
    Stopped(StopReason),
    /// No stream frame for the stream timeout; the sequence starts again.
    StreamLost,
}

/// Counters.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SessionStats {
    /// What the stream framer saw.
    pub framer: FramerStats,
    /// Safety stops.
    pub safety_stops: u64,
    /// Watchdog stops.
    pub watchdog_stops: u64,
    /// Restarts after a quiet stream.
    pub restarts: u64,
}

/// The session.
#[derive(Debug)]
pub struct Session {
    config: SessionConfig,
    framer: Framer,
    sensors: Sensors,
    odometry: OdometryIntegrator,
    actions: Vec<Action>,
    last_frame: Instant,
    last_command: Option<Instant>,
    moving: bool,
    hazard: Option<StopReason>,
    stats: SessionStats,
    shut_down: bool,
}

impl Session {
    /// A session that sends its start sequence at `now`.
    pub fn new(config: SessionConfig, now: Instant) -> Session {
        let odometry = OdometryIntegrator::new(config.wheel_base_m, config.angle_mode);
        let mut s = Session {
            config,
            framer: Framer::new(),
            sensors: Sensors::default(),
            odometry,
            actions: Vec::new(),
            last_frame: now,
            last_command: None,
            moving: false,
            hazard: None,
            stats: SessionStats::default(),
            shut_down: false,
        };
        s.start();
        s
    }

    fn send(&mut self, cmd: Command) {
        self.actions.push(Action::Transmit(cmd.encode()));
    }

    fn start(&mut self) {
        self.send(Command::Start);
        self.send(if self.config.full_mode { Command::Full } else { Command::Safe });
        self.send(Command::Stream(STREAM_PACKETS.to_vec()));
        self.actions.push(Action::Event(Event::Started));
    }

    /// The counters.
    pub fn stats(&self) -> SessionStats {
        SessionStats { framer: self.framer.stats(), ..self.stats }
    }

    /// The latest sensor readings.
    pub fn sensors(&self) -> &Sensors {
        &self.sensors
    }

    /// The next things to do, in order.
    pub fn poll_actions(&mut self) -> Vec<Action> {
        std::mem::take(&mut self.actions)
    }

    /// When [`Session::handle_timeout`] must be called next.
    pub fn poll_timeout(&self) -> Option<Instant> {
        if self.shut_down {
            return None;
        }
        let stream = self.last_frame + self.config.stream_timeout;
        let watchdog = self.last_command.filter(|_| self.moving).map(|t| t + self.config.watchdog);
        Some(watchdog.map_or(stream, |w| w.min(stream)))
    }

    fn stop(&mut self, reason: StopReason) {
        self.send(Command::DriveDirect { right: 0, left: 0 });
        self.moving = false;
        match reason {
            StopReason::Watchdog => self.stats.watchdog_stops += 1,
            StopReason::Shutdown => {}
            _ => self.stats.safety_stops += 1,
        }
        self.actions.push(Action::Event(Event::Stopped(reason)));
    }

    fn hazard_now(&self) -> Option<StopReason> {
        let (dr, dl, dc) = self.sensors.wheel_drops();
        if dr || dl || dc {
            return Some(StopReason::WheelDrop);
        }
        if self.sensors.cliffs.iter().any(|&c| c) {
            return Some(StopReason::Cliff);
        }
        let (br, bl) = self.sensors.bumps();
        (br || bl).then_some(StopReason::Bump)
    }

    /// Bytes arrived from the Create.
    pub fn handle_bytes(&mut self, bytes: &[u8], now: Instant) {
        self.framer.push(bytes);
        while let Some(packets) = self.framer.next_frame() {
            let dt = now.saturating_duration_since(self.last_frame).as_secs_f64().clamp(0.001, 0.1);
            self.last_frame = now;
            let mut distance = 0i16;
            let mut angle = 0i16;
            for (id, data) in &packets {
                // The framer checked the sizes; a failure here cannot happen.
                let _ = self.sensors.decode(*id, data);
                match id {
                    19 => distance = self.sensors.distance_mm,
                    20 => angle = self.sensors.angle_deg,
                    _ => {}
                }
            }
            let requested = packets
                .iter()
                .any(|(id, _)| *id == 41)
                .then_some((self.sensors.requested_right, self.sensors.requested_left));
            let turn = self.odometry.update(distance, angle, requested, dt);
            let pose = self.odometry.pose();
            let odom = Odometry {
                pose,
                vx: f64::from(distance) / 1000.0 / dt,
                vy: 0.0,
                omega: turn / dt,
                stall: false,
            };
            self.actions.push(Action::Event(Event::Odometry(odom)));
            self.actions.push(Action::Event(Event::State(self.sensors.robot_state())));
            let hazard = self.hazard_now();
            if let Some(h) = hazard
                && self.hazard != Some(h)
            {
                self.stop(h);
            }
            self.hazard = hazard;
            // Safe mode drops to Passive on a wheel drop or cliff; go back once it has cleared.
            if hazard.is_none() && self.sensors.mode() == OiMode::Passive && !self.shut_down {
                self.send(if self.config.full_mode { Command::Full } else { Command::Safe });
            }
        }
    }

    /// A velocity command from the bus; returns whether it was let through.
    pub fn command(&mut self, cmd: VelocityCommand, now: Instant) -> bool {
        if self.shut_down {
            return false;
        }
        self.last_command = Some(now);
        let (right, left) = wheel_speeds(cmd.linear, cmd.angular, self.config.wheel_base_m);
        let allowed = match self.hazard {
            None => true,
            // Against a bump only backing off or turning on the spot helps.
            Some(StopReason::Bump) => cmd.linear <= 0.0,
            Some(_) => false,
        };
        if !allowed {
            if self.moving {
                self.stop(self.hazard.unwrap_or(StopReason::Bump));
            }
            return false;
        }
        self.send(Command::DriveDirect { right, left });
        self.moving = right != 0 || left != 0;
        true
    }

    /// Time passed; call at (or after) [`Session::poll_timeout`].
    pub fn handle_timeout(&mut self, now: Instant) {
        if self.shut_down {
            return;
        }
        if self.moving && self.last_command.is_some_and(|t| now >= t + self.config.watchdog) {
            self.stop(StopReason::Watchdog);
        }
        if now >= self.last_frame + self.config.stream_timeout {
            self.stats.restarts += 1;
            self.last_frame = now;
            self.actions.push(Action::Event(Event::StreamLost));
            if self.moving {
                self.stop(StopReason::Watchdog);
            }
            self.start();
        }
    }

    /// Stops the wheels, then leaves the robot in Passive mode with the stream stopped.
    pub fn shutdown(&mut self) {
        self.stop(StopReason::Shutdown);
        self.send(Command::Stream(vec![]));
        self.send(Command::Start);
        self.shut_down = true;
    }
}
