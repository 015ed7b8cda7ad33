//! Open Interface commands (Create 1, OI v2): one opcode byte and its data.

/// Opcodes.
pub mod opcode {
    /// Start: to Passive mode.
    pub const START: u8 = 128;
    /// Baud (1 byte: code).
    pub const BAUD: u8 = 129;
    /// Control (legacy Safe).
    pub const CONTROL: u8 = 130;
    /// Safe mode.
    pub const SAFE: u8 = 131;
    /// Full mode.
    pub const FULL: u8 = 132;
    /// Spot demo.
    pub const SPOT: u8 = 134;
    /// Cover demo.
    pub const COVER: u8 = 135;
    /// Demo (1 byte).
    pub const DEMO: u8 = 136;
    /// Drive (velocity, radius).
    pub const DRIVE: u8 = 137;
    /// Low-side drivers (1 byte).
    pub const LOW_SIDE_DRIVERS: u8 = 138;
    /// LEDs (3 bytes).
    pub const LEDS: u8 = 139;
    /// Song (2N + 2 bytes).
    pub const SONG: u8 = 140;
    /// Play song (1 byte).
    pub const PLAY: u8 = 141;
    /// Sensors (1 byte: packet id).
    pub const SENSORS: u8 = 142;
    /// Cover and dock.
    pub const COVER_AND_DOCK: u8 = 143;
    /// PWM low-side drivers (3 bytes).
    pub const PWM_LOW_SIDE_DRIVERS: u8 = 144;
    /// Drive Direct (right, left).
    pub const DRIVE_DIRECT: u8 = 145;
    /// Digital outputs (1 byte).
    pub const DIGITAL_OUTPUTS: u8 = 147;
    /// Stream (N + 1 bytes).
    pub const STREAM: u8 = 148;
    /// Query List (N + 1 bytes).
    pub const QUERY_LIST: u8 = 149;
    /// Pause/Resume Stream (1 byte).
    pub const PAUSE_RESUME_STREAM: u8 = 150;
    /// Send IR (1 byte).
    pub const SEND_IR: u8 = 151;
}

/// The special Drive radius for driving straight.
pub const STRAIGHT: i16 = i16::MIN; // 0x8000
/// The special Drive radius for spinning clockwise.
pub const SPIN_CW: i16 = -1;
/// The special Drive radius for spinning counter-clockwise.
pub const SPIN_CCW: i16 = 1;

/// A command.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Command {
    /// Start the OI (Passive mode).
    Start,
    /// Change the baud rate (code 0–11; 10 = 57600, 11 = 115200).
    Baud(u8),
    /// Legacy Control (= Safe).
    Control,
    /// Safe mode.
    Safe,
    /// Full mode.
    Full,
    /// Drive at `velocity` mm/s on a turn of `radius` mm (see [`STRAIGHT`], [`SPIN_CW`], [`SPIN_CCW`]).
    Drive {
        /// mm/s, −500…500.
        velocity: i16,
        /// mm, −2000…2000 or a special value.
        radius: i16,
    },
    /// Set each wheel's speed, mm/s (right first on the wire).
    DriveDirect {
        /// Right wheel, mm/s.
        right: i16,
        /// Left wheel, mm/s.
        left: i16,
    },
    /// LEDs: bits (1 Play, 3 Advance), power colour (0 green … 255 red), power intensity.
    Leds {
        /// LED bits.
        bits: u8,
        /// Power LED colour.
        color: u8,
        /// Power LED intensity.
        intensity: u8,
    },
    /// Define song `number` (0–15) as (MIDI note, duration in 1/64 s) pairs.
    Song {
        /// Song number.
        number: u8,
        /// Notes.
        notes: Vec<(u8, u8)>,
    },
    /// Play a song.
    Play(u8),
    /// Ask for one sensor packet (or group).
    Sensors(u8),
    /// Ask for several packets at once.
    QueryList(Vec<u8>),
    /// Stream these packets every 15 ms (empty: stop).
    Stream(Vec<u8>),
    /// Pause (false) or resume (true) the stream.
    PauseResume(bool),
    /// Any other opcode with its data.
    Other {
        /// Opcode.
        opcode: u8,
        /// Data.
        data: Vec<u8>,
    },
}

impl Command {
    /// The bytes on the wire.
    pub fn encode(&self) -> Vec<u8> {
        use opcode::*;
        let be = |v: i16| v.to_be_bytes();
        match self {
            Command::Start => vec![START],
            Command::Baud(c) => vec![BAUD, *c],
            Command::Control => vec![CONTROL],
            Command::Safe => vec![SAFE],
            Command::Full => vec![FULL],
            Command::Drive { velocity, radius } => {
                let (v, r) = (be(*velocity), be(*radius));
                vec![DRIVE, v[0], v[1], r[0], r[1]]
            }
            Command::DriveDirect { right, left } => {
                let (r, l) = (be(*right), be(*left));
                vec![DRIVE_DIRECT, r[0], r[1], l[0], l[1]]
            }
            Command::Leds { bits, color, intensity } => vec![LEDS, *bits, *color, *intensity],
            Command::Song { number, notes } => {
                let mut v = vec![SONG, *number, notes.len() as u8];
                for (n, d) in notes {
                    v.extend([*n, *d]);
                }
                v
            }
            Command::Play(n) => vec![PLAY, *n],
            Command::Sensors(id) => vec![SENSORS, *id],
            Command::QueryList(ids) => [vec![QUERY_LIST, ids.len() as u8], ids.clone()].concat(),
            Command::Stream(ids) => [vec![STREAM, ids.len() as u8], ids.clone()].concat(),
            Command::PauseResume(on) => vec![PAUSE_RESUME_STREAM, u8::from(*on)],
            Command::Other { opcode, data } => [vec![*opcode], data.clone()].concat(),
        }
    }
}

/// Data bytes that follow an opcode, given the bytes after it seen so far; `None` when more
/// bytes are needed to tell (Song, Stream, Query List carry their own length).
fn data_len(op: u8, rest: &[u8]) -> Option<usize> {
    use opcode::*;
    Some(match op {
        START | CONTROL | SAFE | FULL | SPOT | COVER | COVER_AND_DOCK | 153 | 154 => 0,
        BAUD | DEMO | LOW_SIDE_DRIVERS | PLAY | SENSORS | DIGITAL_OUTPUTS | PAUSE_RESUME_STREAM | SEND_IR
        | 155 | 158 => 1,
        156 | 157 => 2,
        LEDS | PWM_LOW_SIDE_DRIVERS => 3,
        DRIVE | DRIVE_DIRECT => 4,
        SONG => 2 + 2 * usize::from(*rest.get(1)?),
        STREAM | QUERY_LIST | 152 => 1 + usize::from(*rest.first()?),
        _ => 0,
    })
}

/// Splits a byte stream from the host into commands (what a robot does). Unknown opcodes are
/// taken as commands without data; bytes below 128 where an opcode should be are skipped.
#[derive(Clone, Debug, Default)]
pub struct CommandParser {
    buf: Vec<u8>,
    skipped: u64,
}

impl CommandParser {
    /// A parser with nothing buffered.
    pub fn new() -> Self {
        Self::default()
    }

    /// Bytes skipped because they could not start a command.
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    /// Adds bytes that arrived.
    pub fn push(&mut self, bytes: &[u8]) {
        self.buf.extend_from_slice(bytes);
    }

    /// The next complete command.
    pub fn next_command(&mut self) -> Option<Command> {
        use opcode::*;
        while let Some(&op) = self.buf.first() {
            if op < 128 {
                self.buf.remove(0);
                self.skipped += 1;
                continue;
            }
            let n = data_len(op, &self.buf[1..])?;
            if self.buf.len() < 1 + n {
                return None;
            }
            let d: Vec<u8> = self.buf[1..1 + n].to_vec();
            self.buf.drain(..1 + n);
            let i16_at = |i: usize| i16::from_be_bytes([d[i], d[i + 1]]);
            return Some(match op {
                START => Command::Start,
                BAUD => Command::Baud(d[0]),
                CONTROL => Command::Control,
                SAFE => Command::Safe,
                FULL => Command::Full,
                DRIVE => Command::Drive { velocity: i16_at(0), radius: i16_at(2) },
                DRIVE_DIRECT => Command::DriveDirect { right: i16_at(0), left: i16_at(2) },
                LEDS => Command::Leds { bits: d[0], color: d[1], intensity: d[2] },
                SONG => {
                    Command::Song { number: d[0], notes: d[2..].chunks(2).map(|c| (c[0], c[1])).collect() }
                }
                PLAY => Command::Play(d[0]),
                SENSORS => Command::Sensors(d[0]),
                QUERY_LIST => Command::QueryList(d[1..].to_vec()),
                STREAM => Command::Stream(d[1..].to_vec()),
                PAUSE_RESUME_STREAM => Command::PauseResume(d[0] != 0),
                _ => Command::Other { opcode: op, data: d },
            });
        }
        None
    }
}

/// Drive Direct wheel speeds (right, left) in mm/s for a velocity command, each clamped to
/// ±500 mm/s, with the Create's 258 mm wheel base.
pub fn wheel_speeds(linear_mps: f64, angular_radps: f64, wheel_base_m: f64) -> (i16, i16) {
    let half = wheel_base_m / 2.0;
    let clamp = |v: f64| (v * 1000.0).round().clamp(-500.0, 500.0) as i16;
    (clamp(linear_mps + angular_radps * half), clamp(linear_mps - angular_radps * half))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drive_direct_is_right_wheel_first() {
        assert_eq!(
            Command::DriveDirect { right: 200, left: -200 }.encode(),
            vec![145, 0x00, 0xC8, 0xFF, 0x38]
        );
        assert_eq!(
            Command::Drive { velocity: -200, radius: STRAIGHT }.encode(),
            vec![137, 0xFF, 0x38, 0x80, 0x00]
        );
        assert_eq!(Command::Stream(vec![7, 19, 20]).encode(), vec![148, 3, 7, 19, 20]);
    }

    #[test]
    fn wheel_speeds_clamp_at_500() {
        assert_eq!(wheel_speeds(0.2, 0.0, 0.258), (200, 200));
        assert_eq!(wheel_speeds(0.0, 1.0, 0.258), (129, -129));
        assert_eq!(wheel_speeds(1.0, 0.0, 0.258), (500, 500));
        assert_eq!(wheel_speeds(0.45, 2.0, 0.258), (500, 192));
    }

    #[test]
    fn parses_a_byte_stream_into_commands() {
        let mut p = CommandParser::new();
        let cmds = vec![
            Command::Start,
            Command::Safe,
            Command::Song { number: 1, notes: vec![(60, 16), (62, 16)] },
            Command::DriveDirect { right: 100, left: 100 },
            Command::Stream(vec![7, 19]),
        ];
        let bytes: Vec<u8> = cmds.iter().flat_map(Command::encode).collect();
        let mut got = vec![];
        for b in bytes {
            p.push(&[b]);
            while let Some(c) = p.next_command() {
                got.push(c);
            }
        }
        assert_eq!(got, cmds);
    }
}
