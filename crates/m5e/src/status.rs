//! The reader's status words.

use std::fmt;

/// A response's status word (big-endian on the wire). `0x0000` is success.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct Status(pub u16);

impl Status {
    /// Success.
    pub const OK: Status = Status(0x0000);
    /// Wrong number of data bytes.
    pub const WRONG_NUMBER_OF_DATA: Status = Status(0x0100);
    /// Invalid opcode; also "already in the application" for Boot Firmware, and the
    /// bootloader's answer to application commands.
    pub const INVALID_OPCODE: Status = Status(0x0101);
    /// The reader does not implement this opcode.
    pub const UNIMPLEMENTED_OPCODE: Status = Status(0x0102);
    /// Power too high.
    pub const POWER_TOO_HIGH: Status = Status(0x0103);
    /// Invalid frequency.
    pub const INVALID_FREQ: Status = Status(0x0104);
    /// Invalid parameter value.
    pub const INVALID_PARAMETER: Status = Status(0x0105);
    /// Power too low.
    pub const POWER_TOO_LOW: Status = Status(0x0106);
    /// The reader does not implement this feature.
    pub const UNIMPLEMENTED_FEATURE: Status = Status(0x0109);
    /// Invalid baud rate.
    pub const INVALID_BAUD_RATE: Status = Status(0x010A);
    /// Invalid region.
    pub const INVALID_REGION: Status = Status(0x010B);
    /// Bootloader: bad image CRC.
    pub const BL_INVALID_IMAGE_CRC: Status = Status(0x0200);
    /// Bootloader: bad application end address.
    pub const BL_INVALID_APP_END_ADDR: Status = Status(0x0201);
    /// No tags found: a normal, empty result of a read.
    pub const NO_TAGS_FOUND: Status = Status(0x0400);
    /// No protocol defined.
    pub const NO_PROTOCOL_DEFINED: Status = Status(0x0401);
    /// Invalid protocol.
    pub const INVALID_PROTOCOL: Status = Status(0x0402);
    /// The protocol read no data.
    pub const PROTOCOL_NO_DATA_READ: Status = Status(0x0404);
    /// General tag error.
    pub const GENERAL_TAG_ERROR: Status = Status(0x040A);
    /// Data too large.
    pub const DATA_TOO_LARGE: Status = Status(0x040B);
    /// Gen2 memory overrun.
    pub const GEN2_MEMORY_OVERRUN: Status = Status(0x0423);
    /// Gen2 memory locked.
    pub const GEN2_MEMORY_LOCKED: Status = Status(0x0424);
    /// No antenna connected.
    pub const ANTENNA_NOT_CONNECTED: Status = Status(0x0503);
    /// Too hot.
    pub const TEMPERATURE_EXCEEDS_LIMITS: Status = Status(0x0504);
    /// High return loss (antenna mismatch).
    pub const HIGH_RETURN_LOSS: Status = Status(0x0505);
    /// Not enough tags in the buffer.
    pub const TAG_BUFFER_NOT_ENOUGH_TAGS: Status = Status(0x0600);
    /// Tag buffer full.
    pub const TAG_BUFFER_FULL: Status = Status(0x0601);
    /// Repeated tag id.
    pub const TAG_BUFFER_REPEATED_TAG_ID: Status = Status(0x0602);
    /// Too many tags asked for.
    pub const TAG_BUFFER_NUM_TAG_TOO_LARGE: Status = Status(0x0603);
    /// Unknown system error.
    pub const SYSTEM_UNKNOWN_ERROR: Status = Status(0x7F00);
    /// Firmware assertion failed.
    pub const TM_ASSERT_FAILED: Status = Status(0x7F01);

    /// Whether the command succeeded.
    pub fn is_ok(self) -> bool {
        self == Status::OK
    }

    /// The name in ThingMagic's documentation, if the code is known.
    pub fn name(self) -> Option<&'static str> {
        Some(match self.0 {
            0x0000 => "success",
            0x0100 => "wrong number of data bytes",
            0x0101 => "invalid opcode",
            0x0102 => "unimplemented opcode",
            0x0103 => "power too high",
            0x0104 => "invalid frequency",
            0x0105 => "invalid parameter value",
            0x0106 => "power too low",
            0x0109 => "unimplemented feature",
            0x010A => "invalid baud rate",
            0x010B => "invalid region",
            0x0200 => "bootloader: invalid image CRC",
            0x0201 => "bootloader: invalid application end address",
            0x0400 => "no tags found",
            0x0401 => "no protocol defined",
            0x0402 => "invalid protocol specified",
            0x0404 => "protocol read no data",
            0x040A => "general tag error",
            0x040B => "data too large",
            0x0423 => "Gen2 memory overrun",
            0x0424 => "Gen2 memory locked",
            0x0503 => "antenna not connected",
            0x0504 => "temperature exceeds limits",
            0x0505 => "high return loss",
            0x0600 => "tag buffer: not enough tags available",
            0x0601 => "tag buffer full",
            0x0602 => "tag buffer: repeated tag id",
            0x0603 => "tag buffer: number of tags too large",
            0x7F00 => "unknown system error",
            0x7F01 => "firmware assertion failed",
            _ => return None,
        })
    }
}

impl fmt::Display for Status {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.name() {
            Some(n) => write!(f, "0x{:04X} ({n})", self.0),
            None => write!(f, "0x{:04X}", self.0),
        }
    }
}

impl fmt::Debug for Status {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Status({self})")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_codes() {
        assert_eq!(Status::NO_TAGS_FOUND.to_string(), "0x0400 (no tags found)");
        assert_eq!(Status(0x1234).to_string(), "0x1234");
        assert!(Status::OK.is_ok() && !Status::INVALID_OPCODE.is_ok());
    }
}
