//! Sensor packets 7–42 and groups 0–6 (Create 1), big-endian, in units the Create reports.

use rfidbot_msgs::OiMode;

/// The Create's sensors, as the packets carry them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Sensors {
    /// Packet 7: bit 0 bump right, 1 bump left, 2 wheel drop right, 3 left, 4 caster.
    pub bumps_wheel_drops: u8,
    /// Packet 8: wall seen.
    pub wall: bool,
    /// Packets 9–12: cliff left, front left, front right, right.
    pub cliffs: [bool; 4],
    /// Packet 13: virtual wall seen.
    pub virtual_wall: bool,
    /// Packet 14: overcurrent bits (LD1, LD0, LD2, right wheel, left wheel).
    pub overcurrents: u8,
    /// Packets 15, 16: unused.
    pub unused: [u8; 2],
    /// Packet 17: IR byte (255 = none).
    pub ir_byte: u8,
    /// Packet 18: buttons (bit 0 Play, bit 2 Advance).
    pub buttons: u8,
    /// Packet 19: distance since the last report, mm.
    pub distance_mm: i16,
    /// Packet 20: angle since the last report, whole degrees, counter-clockwise.
    pub angle_deg: i16,
    /// Packet 21: charging state (0 not charging … 5 fault).
    pub charging_state: u8,
    /// Packet 22: battery voltage, mV.
    pub voltage_mv: u16,
    /// Packet 23: battery current, mA (negative when discharging).
    pub current_ma: i16,
    /// Packet 24: battery temperature, °C.
    pub temperature_c: i8,
    /// Packet 25: battery charge, mAh.
    pub charge_mah: u16,
    /// Packet 26: battery capacity, mAh.
    pub capacity_mah: u16,
    /// Packet 27: wall signal, 0–4095.
    pub wall_signal: u16,
    /// Packets 28–31: cliff signals left, front left, front right, right, 0–4095.
    pub cliff_signals: [u16; 4],
    /// Packet 32: cargo bay digital inputs.
    pub cargo_digital: u8,
    /// Packet 33: cargo bay analog signal, 0–1023.
    pub cargo_analog: u16,
    /// Packet 34: charging sources available.
    pub charging_sources: u8,
    /// Packet 35: OI mode (0 Off, 1 Passive, 2 Safe, 3 Full).
    pub oi_mode: u8,
    /// Packet 36: song number.
    pub song_number: u8,
    /// Packet 37: song playing.
    pub song_playing: bool,
    /// Packet 38: number of stream packets.
    pub stream_packets: u8,
    /// Packet 39: requested velocity, mm/s.
    pub requested_velocity: i16,
    /// Packet 40: requested radius, mm.
    pub requested_radius: i16,
    /// Packet 41: requested right wheel velocity, mm/s.
    pub requested_right: i16,
    /// Packet 42: requested left wheel velocity, mm/s.
    pub requested_left: i16,
}

/// Why packet bytes do not decode.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum PacketError {
    /// Not a Create 1 packet or group.
    #[error("unknown sensor packet id {0}")]
    UnknownId(u8),
    /// The bytes do not have the packet's size.
    #[error("packet {id} needs {expected} bytes, got {got}")]
    WrongSize {
        /// The packet.
        id: u8,
        /// Its size.
        expected: usize,
        /// The bytes given.
        got: usize,
    },
}

/// The members of a group packet, or the packet itself.
pub fn members(id: u8) -> Option<std::ops::RangeInclusive<u8>> {
    Some(match id {
        0 => 7..=26,
        1 => 7..=16,
        2 => 17..=20,
        3 => 21..=26,
        4 => 27..=34,
        5 => 35..=42,
        6 => 7..=42,
        7..=42 => id..=id,
        _ => return None,
    })
}

/// Bytes of a single packet (7–42).
fn single_size(id: u8) -> usize {
    match id {
        19 | 20 | 22 | 23 | 25..=31 | 33 | 39..=42 => 2,
        _ => 1,
    }
}

/// Bytes of a single packet (not a group) as it appears in a stream frame.
pub fn single_packet_size(id: u8) -> Option<usize> {
    (7..=42).contains(&id).then(|| single_size(id))
}

/// Bytes of a packet or group.
pub fn packet_size(id: u8) -> Option<usize> {
    members(id).map(|m| m.map(single_size).sum())
}

impl Sensors {
    /// Reads packet or group `id` from exactly its bytes.
    pub fn decode(&mut self, id: u8, bytes: &[u8]) -> Result<(), PacketError> {
        let range = members(id).ok_or(PacketError::UnknownId(id))?;
        let expected = packet_size(id).unwrap_or(0);
        if bytes.len() != expected {
            return Err(PacketError::WrongSize { id, expected, got: bytes.len() });
        }
        let mut at = 0;
        for p in range {
            let n = single_size(p);
            self.set(p, &bytes[at..at + n]);
            at += n;
        }
        Ok(())
    }

    /// The bytes of packet or group `id`.
    pub fn encode(&self, id: u8) -> Result<Vec<u8>, PacketError> {
        let range = members(id).ok_or(PacketError::UnknownId(id))?;
        let mut out = Vec::with_capacity(packet_size(id).unwrap_or(0));
        for p in range {
            self.put(p, &mut out);
        }
        Ok(out)
    }

    fn set(&mut self, id: u8, b: &[u8]) {
        let u16v = || u16::from_be_bytes([b[0], b[1]]);
        let i16v = || i16::from_be_bytes([b[0], b[1]]);
        match id {
            7 => self.bumps_wheel_drops = b[0] & 0x1F,
            8 => self.wall = b[0] != 0,
            9..=12 => self.cliffs[usize::from(id - 9)] = b[0] != 0,
            13 => self.virtual_wall = b[0] != 0,
            14 => self.overcurrents = b[0],
            15 | 16 => self.unused[usize::from(id - 15)] = b[0],
            17 => self.ir_byte = b[0],
            18 => self.buttons = b[0],
            19 => self.distance_mm = i16v(),
            20 => self.angle_deg = i16v(),
            21 => self.charging_state = b[0],
            22 => self.voltage_mv = u16v(),
            23 => self.current_ma = i16v(),
            24 => self.temperature_c = b[0] as i8,
            25 => self.charge_mah = u16v(),
            26 => self.capacity_mah = u16v(),
            27 => self.wall_signal = u16v(),
            28..=31 => self.cliff_signals[usize::from(id - 28)] = u16v(),
            32 => self.cargo_digital = b[0],
            33 => self.cargo_analog = u16v(),
            34 => self.charging_sources = b[0],
            35 => self.oi_mode = b[0],
            36 => self.song_number = b[0],
            37 => self.song_playing = b[0] != 0,
            38 => self.stream_packets = b[0],
            39 => self.requested_velocity = i16v(),
            40 => self.requested_radius = i16v(),
            41 => self.requested_right = i16v(),
            42 => self.requested_left = i16v(),
            _ => {}
        }
    }

    fn put(&self, id: u8, out: &mut Vec<u8>) {
        let b = |v: bool| u8::from(v);
        match id {
            7 => out.push(self.bumps_wheel_drops & 0x1F),
            8 => out.push(b(self.wall)),
            9..=12 => out.push(b(self.cliffs[usize::from(id - 9)])),
            13 => out.push(b(self.virtual_wall)),
            14 => out.push(self.overcurrents),
            15 | 16 => out.push(self.unused[usize::from(id - 15)]),
            17 => out.push(self.ir_byte),
            18 => out.push(self.buttons),
            19 => out.extend(self.distance_mm.to_be_bytes()),
            20 => out.extend(self.angle_deg.to_be_bytes()),
            21 => out.push(self.charging_state),
            22 => out.extend(self.voltage_mv.to_be_bytes()),
            23 => out.extend(self.current_ma.to_be_bytes()),
            24 => out.push(self.temperature_c as u8),
            25 => out.extend(self.charge_mah.to_be_bytes()),
            26 => out.extend(self.capacity_mah.to_be_bytes()),
            27 => out.extend(self.wall_signal.to_be_bytes()),
            28..=31 => out.extend(self.cliff_signals[usize::from(id - 28)].to_be_bytes()),
            32 => out.push(self.cargo_digital),
            33 => out.extend(self.cargo_analog.to_be_bytes()),
            34 => out.push(self.charging_sources),
            35 => out.push(self.oi_mode),
            36 => out.push(self.song_number),
            37 => out.push(b(self.song_playing)),
            38 => out.push(self.stream_packets),
            39 => out.extend(self.requested_velocity.to_be_bytes()),
            40 => out.extend(self.requested_radius.to_be_bytes()),
            41 => out.extend(self.requested_right.to_be_bytes()),
            42 => out.extend(self.requested_left.to_be_bytes()),
            _ => {}
        }
    }

    /// Bump right, bump left.
    pub fn bumps(&self) -> (bool, bool) {
        (self.bumps_wheel_drops & 1 != 0, self.bumps_wheel_drops & 2 != 0)
    }

    /// Wheel drop right, left, caster.
    pub fn wheel_drops(&self) -> (bool, bool, bool) {
        let w = self.bumps_wheel_drops;
        (w & 4 != 0, w & 8 != 0, w & 16 != 0)
    }

    /// The OI mode.
    pub fn mode(&self) -> OiMode {
        match self.oi_mode {
            1 => OiMode::Passive,
            2 => OiMode::Safe,
            3 => OiMode::Full,
            _ => OiMode::Off,
        }
    }

    /// The bus message for these readings.
    pub fn robot_state(&self) -> rfidbot_msgs::RobotState {
        use rfidbot_msgs::{Battery, Bumps, Cliffs, RobotState, WheelDrops};
        let (br, bl) = self.bumps();
        let (wr, wl, wc) = self.wheel_drops();
        RobotState {
            bumps: Bumps { left: bl, right: br },
            wheel_drops: WheelDrops { left: wl, right: wr, caster: wc },
            cliffs: Cliffs {
                left: self.cliffs[0],
                front_left: self.cliffs[1],
                front_right: self.cliffs[2],
                right: self.cliffs[3],
            },
            battery: Battery {
                voltage_mv: self.voltage_mv,
                current_ma: self.current_ma,
                temperature_c: self.temperature_c,
                charge_mah: self.charge_mah,
                capacity_mah: self.capacity_mah,
            },
            oi_mode: self.mode(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn group_sizes_are_the_specs() {
        let sizes: Vec<usize> = (0..=6).map(|g| packet_size(g).unwrap()).collect();
        assert_eq!(sizes, vec![26, 10, 6, 10, 14, 12, 52]);
        assert_eq!(packet_size(19), Some(2));
        assert_eq!(packet_size(43), None);
    }

    #[test]
    fn decodes_units_and_signs() {
        let mut s = Sensors::default();
        s.decode(3, &[2, 0x3D, 0xB8, 0xFE, 0x0C, 0xE7, 0x0A, 0x8C, 0x0B, 0xB8]).unwrap();
        assert_eq!(s.charging_state, 2);
        assert_eq!(s.voltage_mv, 15_800);
        assert_eq!(s.current_ma, -500);
        assert_eq!(s.temperature_c, -25);
        assert_eq!((s.charge_mah, s.capacity_mah), (2700, 3000));
        assert_eq!(s.decode(19, &[1]), Err(PacketError::WrongSize { id: 19, expected: 2, got: 1 }));
    }
}
