//! ThingMagic's CRC: polynomial 0x1021, initial 0xFFFF, message bits shifted *into* the
//! register MSB first, no augmentation, no final XOR. It looks like CRC-16/CCITT-FALSE but is
//! not (ThingMagic's own source calls it "mutated"). It covers everything after the `FF`.

/// The CRC of `bytes` (the frame after its `FF` header, before the CRC).
pub fn crc(bytes: &[u8]) -> u16 {
    let mut crc: u16 = 0xFFFF;
    for &b in bytes {
        for bit in (0..8).rev() {
            let top = crc & 0x8000 != 0;
            crc = (crc << 1) | u16::from((b >> bit) & 1);
            if top {
                crc ^= 0x1021;
            }
        }
    }
    crc
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_published_frames() {
        // Get Version `FF 00 03 1D 0C`; Boot Firmware `FF 00 04 1D 0B`.
        assert_eq!(crc(&[0x00, 0x03]), 0x1D0C);
        assert_eq!(crc(&[0x00, 0x04]), 0x1D0B);
        // Read Tag Multiple response: 2 tags `FF 01 22 00 00 02 46 BA`.
        assert_eq!(crc(&[0x01, 0x22, 0x00, 0x00, 0x02]), 0x46BA);
    }

    #[test]
    fn is_not_crc16_ccitt_false() {
        // CRC-16/CCITT-FALSE of "123456789" is 0x29B1; ThingMagic's differs.
        assert_ne!(crc(b"123456789"), 0x29B1);
    }
}
