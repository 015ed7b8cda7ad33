//! RFID tag reads.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// A tag's EPC, kept as the hexadecimal text it is shown as.
///
/// Readers deliver whole bytes, but the 2009 RFID logs print some ids with an odd number of
/// digits (a leading zero nibble dropped); the text is kept as given so such logs round-trip,
/// and [`Epc::to_bytes`] restores the missing nibble.
#[derive(Clone, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct Epc(String);

/// Why a text is not an EPC.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum EpcError {
    /// The text is empty.
    Empty,
    /// The text has a character that is not a hexadecimal digit.
    NotHex(char),
}

impl fmt::Display for EpcError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EpcError::Empty => write!(f, "empty EPC"),
            EpcError::NotHex(c) => write!(f, "EPC has a non-hexadecimal character {c:?}"),
        }
    }
}

impl std::error::Error for EpcError {}

impl Epc {
    /// An EPC from its bytes, shown as lower-case hex, two digits a byte.
    pub fn from_bytes(bytes: &[u8]) -> Self {
        Epc(bytes.iter().map(|b| format!("{b:02x}")).collect())
    }

    /// The EPC's bytes (a leading zero nibble added when the text has an odd length).
    pub fn to_bytes(&self) -> Vec<u8> {
        let digits: Vec<u8> = self.0.bytes().map(|b| (b as char).to_digit(16).unwrap_or(0) as u8).collect();
        let padded: Vec<u8> =
            if digits.len() % 2 == 1 { std::iter::once(0).chain(digits).collect() } else { digits };
        padded.chunks(2).map(|p| (p[0] << 4) | p[1]).collect()
    }

    /// The hexadecimal text.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl FromStr for Epc {
    type Err = EpcError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s.is_empty() {
            return Err(EpcError::Empty);
        }
        if let Some(c) = s.chars().find(|c| !c.is_ascii_hexdigit()) {
            return Err(EpcError::NotHex(c));
        }
        Ok(Epc(s.to_owned()))
    }
}

impl TryFrom<String> for Epc {
    type Error = EpcError;
    fn try_from(s: String) -> Result<Self, Self::Error> {
        s.parse()
    }
}

impl From<Epc> for String {
    fn from(e: Epc) -> String {
        e.0
    }
}

impl fmt::Display for Epc {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl fmt::Debug for Epc {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Epc({})", self.0)
    }
}

/// One tag seen in one read cycle.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TagRead {
    /// The tag's EPC.
    pub epc: Epc,
    /// Received signal strength as the reader reports it, dBm. (The 2009 RFID logs carry the
    /// M5e's raw "strength" number; it is stored here unchanged.)
    pub rssi_dbm: i16,
    /// Antenna port that saw the tag (1-based; 0 when unknown).
    pub antenna: u8,
    /// Carrier frequency of the read, kHz, when reported.
    pub frequency_khz: Option<u32>,
    /// How many times the tag answered during the cycle (at least 1).
    pub read_count: u16,
}

/// All tags seen in one read cycle (`/rfid/reads`); possibly empty.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TagReads {
    /// The reads of the cycle.
    pub reads: Vec<TagRead>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn odd_length_ids_keep_their_text() {
        let e: Epc = "0000000000000000000000000114c".parse().unwrap();
        assert_eq!(e.to_string(), "0000000000000000000000000114c");
        assert_eq!(e.to_bytes().len(), 15);
        assert_eq!(*e.to_bytes().last().unwrap(), 0x4c);
        assert_eq!(Epc::from_bytes(&[0x30, 0x08, 0xab]).as_str(), "3008ab");
    }

    #[test]
    fn rejects_bad_text() {
        assert_eq!("".parse::<Epc>(), Err(EpcError::Empty));
        assert_eq!("12g4".parse::<Epc>(), Err(EpcError::NotHex('g')));
        assert!(serde_json::from_str::<Epc>("\"zz\"").is_err());
    }
}
