//! A simulated Create 1: the robot's side of the OI, pure. It keeps the OI modes with their
//! real transitions (Start → Passive, Safe, Full; Safe drops to Passive on a wheel drop or
//! cliff), ignores drive commands in Passive and Off, answers Sensors and Query List with the
//! packets' exact sizes, streams with correct checksums, and moves the simulator's body.
//!
//! Distance and angle are reported as the Create 1 does: since the last report, in whole mm
//! and whole degrees, truncated towards zero; the angle's remainder is dropped (the
//! firmware's whole-degree angle bug), the distance's carried to the next report.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rfidbot_msgs::{OiMode, VelocityCommand};
use rfidbot_sim::Simulator;

use crate::command::{Command, CommandParser, SPIN_CCW, SPIN_CW, STRAIGHT};
use crate::packet::{Sensors, members};
use crate::stream::encode_frame;

/// Faults the simulated Create can inject.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Faults {
    /// Probability that each byte it sends is corrupted.
    pub corrupt_rate: f64,
    /// Probability that a stream frame is not sent.
    pub drop_rate: f64,
    /// After this many stream frames, send none for `stall_frames` frames.
    pub stall_after: Option<u64>,
    /// How many frames a stall lasts.
    pub stall_frames: u64,
}

/// The simulated Create.
#[derive(Debug)]
pub struct SimulatedCreate {
    mode: OiMode,
    parser: CommandParser,
    stream: Vec<u8>,
    paused: bool,
    right: i16,
    left: i16,
    velocity: i16,
    radius: i16,
    pending_distance_m: f64,
    pending_angle_rad: f64,
    wheel_drop: bool,
    bumps: (bool, bool),
    frames: u64,
    faults: Faults,
    rng: ChaCha8Rng,
    wheel_base_m: f64,
}

/// The serial rate of a Create 1.
pub const BAUD: u32 = 57_600;

impl SimulatedCreate {
    /// A Create switched on, OI not started (Off).
    pub fn new(faults: Faults, seed: u64) -> Self {
        SimulatedCreate {
            mode: OiMode::Off,
            parser: CommandParser::new(),
            stream: Vec::new(),
            paused: false,
            right: 0,
            left: 0,
            velocity: 0,
            radius: 0,
            pending_distance_m: 0.0,
            pending_angle_rad: 0.0,
            wheel_drop: false,
            bumps: (false, false),
            frames: 0,
            faults,
            rng: ChaCha8Rng::seed_from_u64(seed),
            wheel_base_m: 0.258,
        }
    }

    /// The OI mode.
    pub fn mode(&self) -> OiMode {
        self.mode
    }

    /// Lifts the robot (wheel drop) or puts it down.
    pub fn set_wheel_drop(&mut self, dropped: bool) {
        self.wheel_drop = dropped;
        if dropped && self.mode == OiMode::Safe {
            self.mode = OiMode::Passive;
            self.halt();
        }
    }

    fn halt(&mut self) {
        self.right = 0;
        self.left = 0;
        self.velocity = 0;
        self.radius = 0;
    }

    fn can_drive(&self) -> bool {
        matches!(self.mode, OiMode::Safe | OiMode::Full)
    }

    /// Bytes from the host at `host_baud`; returns the bytes to send back (Sensors and Query
    /// List replies). At the wrong rate nothing is heard.
    pub fn receive(&mut self, bytes: &[u8], host_baud: u32, sim: &Simulator) -> Vec<u8> {
        if host_baud != BAUD {
            return Vec::new();
        }
        self.parser.push(bytes);
        let mut out = Vec::new();
        while let Some(cmd) = self.parser.next_command() {
            match cmd {
                Command::Start => {
                    self.mode = OiMode::Passive;
                    self.halt();
                }
                // Safe mode cannot be entered with a wheel dropped.
                Command::Safe | Command::Control if self.mode != OiMode::Off && !self.wheel_drop => {
                    self.mode = OiMode::Safe;
                }
                Command::Full if self.mode != OiMode::Off => self.mode = OiMode::Full,
                Command::Drive { velocity, radius } if self.can_drive() => {
                    let v = velocity.clamp(-500, 500);
                    self.velocity = v;
                    self.radius = radius;
                    let (r, l) = drive_to_wheels(v, radius, self.wheel_base_m);
                    self.right = r;
                    self.left = l;
                }
                Command::DriveDirect { right, left } if self.can_drive() => {
                    self.right = right.clamp(-500, 500);
                    self.left = left.clamp(-500, 500);
                    self.velocity = ((i32::from(self.right) + i32::from(self.left)) / 2) as i16;
                    self.radius = 0;
                }
                Command::Sensors(id) if self.mode != OiMode::Off => {
                    if let Some(bytes) = self.packet(id, sim) {
                        out.extend(bytes);
                    }
                }
                Command::QueryList(ids) if self.mode != OiMode::Off => {
                    for id in ids {
                        if let Some(bytes) = self.packet(id, sim) {
                            out.extend(bytes);
                        }
                    }
                }
                Command::Stream(ids) if self.mode != OiMode::Off => {
                    // What does not fit one frame is not streamed.
                    self.stream = crate::stream::fitting(&ids);
                    self.paused = false;
                }
                Command::PauseResume(on) => self.paused = !on,
                _ => {}
            }
        }
        self.corrupt(&mut out);
        out
    }

    fn corrupt(&mut self, bytes: &mut [u8]) {
        if self.faults.corrupt_rate > 0.0 {
            for b in bytes.iter_mut() {
                if self.rng.random::<f64>() < self.faults.corrupt_rate {
                    *b ^= 1 << self.rng.random_range(0..8);
                }
            }
        }
    }

    /// The sensor readings now; reading distance or angle resets them, as on the Create.
    fn sensors(&mut self, sim: &Simulator, reset: bool) -> Sensors {
        let state = sim.robot_state();
        let mut s = Sensors {
            bumps_wheel_drops: u8::from(self.bumps.0)
                | (u8::from(self.bumps.1) << 1)
                | if self.wheel_drop { 0b1100 } else { 0 },
            ir_byte: 255,
            charging_state: 0,
            voltage_mv: state.battery.voltage_mv,
            current_ma: state.battery.current_ma,
            temperature_c: state.battery.temperature_c,
            charge_mah: state.battery.charge_mah,
            capacity_mah: state.battery.capacity_mah,
            cliff_signals: [1800; 4],
            oi_mode: match self.mode {
                OiMode::Off => 0,
                OiMode::Passive => 1,
                OiMode::Safe => 2,
                OiMode::Full => 3,
            },
            stream_packets: self.stream.len() as u8,
            requested_velocity: self.velocity,
            requested_radius: self.radius,
            requested_right: self.right,
            requested_left: self.left,
            ..Sensors::default()
        };
        // Whole units, truncated towards zero. The distance keeps its remainder for the next
        // report; the angle's remainder is lost (the Create 1 firmware's behaviour).
        s.distance_mm = (self.pending_distance_m * 1000.0).trunc().clamp(-32768.0, 32767.0) as i16;
        s.angle_deg = self.pending_angle_rad.to_degrees().trunc().clamp(-32768.0, 32767.0) as i16;
        if reset {
            self.pending_distance_m -= f64::from(s.distance_mm) / 1000.0;
            self.pending_angle_rad = 0.0;
        }
        s
    }

    fn packet(&mut self, id: u8, sim: &Simulator) -> Option<Vec<u8>> {
        let range = members(id)?;
        let resets = range.contains(&19) || range.contains(&20);
        self.sensors(sim, resets).encode(id).ok()
    }

    /// One 15 ms step: moves the simulator's body under the wheel speeds (stopped unless in
    /// Safe or Full) and returns the stream frame, if streaming.
    pub fn tick(&mut self, sim: &mut Simulator) -> Option<Vec<u8>> {
        let cmd = if self.can_drive() {
            let (r, l) = (f64::from(self.right) / 1000.0, f64::from(self.left) / 1000.0);
            VelocityCommand { linear: (r + l) / 2.0, angular: (r - l) / self.wheel_base_m }
        } else {
            VelocityCommand::default()
        };
        let (motion, inc) = sim.step_body(cmd);
        self.bumps = (motion.bumps.right, motion.bumps.left);
        self.pending_distance_m += inc.distance;
        self.pending_angle_rad += inc.angle;
        if self.stream.is_empty() || self.paused || self.mode == OiMode::Off {
            return None;
        }
        self.frames += 1;
        if let Some(after) = self.faults.stall_after
            && self.frames > after
            && self.frames <= after + self.faults.stall_frames
        {
            return None;
        }
        if self.faults.drop_rate > 0.0 && self.rng.random::<f64>() < self.faults.drop_rate {
            return None;
        }
        let ids = self.stream.clone();
        let sensors = self.sensors(
            sim,
            ids.iter().any(|id| members(*id).is_some_and(|m| m.contains(&19) || m.contains(&20))),
        );
        let mut frame = encode_frame(&sensors, &ids);
        self.corrupt(&mut frame);
        Some(frame)
    }
}

/// Wheel speeds (right, left) for a Drive command.
pub fn drive_to_wheels(velocity: i16, radius: i16, wheel_base_m: f64) -> (i16, i16) {
    let v = f64::from(velocity);
    let half = wheel_base_m * 500.0; // mm
    match radius {
        STRAIGHT | i16::MAX => (velocity, velocity),
        SPIN_CW => (-velocity, velocity),
        SPIN_CCW => (velocity, -velocity),
        r => {
            let r = f64::from(r.clamp(-2000, 2000));
            (((v * (r + half)) / r).round() as i16, ((v * (r - half)) / r).round() as i16)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rfidbot_sim::{SimConfig, World};

    fn sim() -> Simulator {
        Simulator::new(&World::load("seed-test1").unwrap(), SimConfig::default())
    }

    #[test]
    fn modes_follow_the_oi() {
        let s = sim();
        let mut c = SimulatedCreate::new(Faults::default(), 1);
        c.receive(&Command::Safe.encode(), BAUD, &s);
        assert_eq!(c.mode(), OiMode::Off, "Safe before Start does nothing");
        c.receive(&Command::Start.encode(), BAUD, &s);
        assert_eq!(c.mode(), OiMode::Passive);
        c.receive(&Command::DriveDirect { right: 100, left: 100 }.encode(), BAUD, &s);
        assert_eq!(c.right, 0, "drive is ignored in Passive");
        c.receive(&Command::Safe.encode(), BAUD, &s);
        c.receive(&Command::DriveDirect { right: 100, left: 100 }.encode(), BAUD, &s);
        assert_eq!((c.mode(), c.right), (OiMode::Safe, 100));
        c.set_wheel_drop(true);
        assert_eq!((c.mode(), c.right), (OiMode::Passive, 0), "Safe drops to Passive on a wheel drop");
        c.receive(&Command::Full.encode(), BAUD, &s);
        assert_eq!(c.mode(), OiMode::Full);
    }

    #[test]
    fn sensors_replies_have_exact_sizes() {
        let s = sim();
        let mut c = SimulatedCreate::new(Faults::default(), 1);
        c.receive(&Command::Start.encode(), BAUD, &s);
        for (id, size) in
            [(0u8, 26usize), (1, 10), (2, 6), (3, 10), (4, 14), (5, 12), (6, 52), (19, 2), (35, 1)]
        {
            assert_eq!(c.receive(&Command::Sensors(id).encode(), BAUD, &s).len(), size, "packet {id}");
        }
        let q = c.receive(&Command::QueryList(vec![22, 35, 7]).encode(), BAUD, &s);
        assert_eq!(q.len(), 4);
        assert_eq!(q[2], 1, "OI mode Passive");
        assert!(c.receive(&Command::Sensors(35).encode(), 115_200, &s).is_empty(), "wrong baud: silence");
    }

    #[test]
    fn drive_radius_maps_to_wheels() {
        assert_eq!(drive_to_wheels(200, STRAIGHT, 0.258), (200, 200));
        assert_eq!(drive_to_wheels(100, SPIN_CCW, 0.258), (100, -100));
        assert_eq!(drive_to_wheels(100, SPIN_CW, 0.258), (-100, 100));
        let (r, l) = drive_to_wheels(200, 1000, 0.258);
        assert!(r > l && (r + l) / 2 == 200);
    }
}
