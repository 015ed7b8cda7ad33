//! SCIP's character encodings and checksum: values in 6-bit groups, most significant first,
//! each plus 0x30; a line's sum is `(sum of its bytes & 0x3F) + 0x30`.

/// The checksum character of `bytes`.
pub fn checksum(bytes: &[u8]) -> u8 {
    (bytes.iter().fold(0u32, |a, &b| a + u32::from(b)) & 0x3F) as u8 + 0x30
}

/// Encodes `value` in `chars` characters (2: ≤ 4095, 3: ≤ 262 143, 4: ≤ 16 777 215).
pub fn encode(value: u32, chars: usize, out: &mut Vec<u8>) {
    for i in (0..chars).rev() {
        out.push(((value >> (6 * i)) & 0x3F) as u8 + 0x30);
    }
}

/// Decodes a value from its characters; `None` if a character is outside `0x30..=0x6F`.
pub fn decode(chars: &[u8]) -> Option<u32> {
    chars.iter().try_fold(0u32, |acc, &c| {
        let v = c.checked_sub(0x30).filter(|v| *v < 64)?;
        Some((acc << 6) | u32::from(v))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn spec_examples() {
        let mut v = Vec::new();
        encode(5432, 3, &mut v);
        assert_eq!(v, b"1Dh");
        v.clear();
        encode(16_000_000, 4, &mut v);
        assert_eq!(v, b"m2@0");
        assert_eq!(decode(b"1Dh"), Some(5432));
        assert_eq!(decode(b"0?X"), Some(1000));
        assert_eq!(checksum(b"00"), b'P');
        assert_eq!(checksum(b"99"), b'b');
        assert_eq!(checksum(b"DMIN:20"), b'4');
        assert_eq!(decode(b"0\x7f"), None);
    }

    proptest! {
        #[test]
        fn round_trips(v in 0u32..(1 << 24), chars in 2usize..=4) {
            let v = v & ((1u32 << (6 * chars)) - 1);
            let mut out = Vec::new();
            encode(v, chars, &mut out);
            prop_assert_eq!(out.len(), chars);
            prop_assert_eq!(decode(&out), Some(v));
        }
    }
}
