//! Motion-JPEG frames to complete JPEGs: the marker segments are walked up to the scan, the
//! standard Huffman tables (ITU-T T.81 Annex K.3) are inserted when the frame has none, and the
//! bytes after the end-of-image marker are dropped.

/// Why a frame is not a JPEG.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum JpegError {
    /// It does not begin with the start-of-image marker FF D8.
    #[error("no JPEG start-of-image marker")]
    NoStart,
    /// A marker segment runs past the end of the frame.
    #[error("the frame ends inside a marker segment at byte {0}")]
    Truncated(usize),
    /// Where a marker was due, something else was.
    #[error("byte {0}: expected a JPEG marker")]
    NotAMarker(usize),
    /// A segment declares a length below its own two length bytes.
    #[error("byte {0}: a segment length below 2")]
    BadLength(usize),
    /// The image ends before its scan (no image data).
    #[error("no scan (start-of-scan marker) before the end of the image")]
    NoScan,
    /// The scan's data never reaches the end-of-image marker FF D9.
    #[error("no end-of-image marker after the scan (a frame cut short)")]
    NoEnd,
}

/// A frame as a complete JPEG: its own Huffman tables if it has them, else the standard ones;
/// nothing after the end-of-image marker.
pub fn complete(frame: &[u8]) -> Result<Vec<u8>, JpegError> {
    if frame.len() < 2 || frame[0] != 0xFF || frame[1] != 0xD8 {
        return Err(JpegError::NoStart);
    }
    let mut i = 2;
    let mut has_tables = false;
    let scan = loop {
        if i >= frame.len() {
            return Err(JpegError::Truncated(i));
        }
        if frame[i] != 0xFF {
            return Err(JpegError::NotAMarker(i));
        }
        // Fill bytes (FF FF …) may precede a marker.
        let mut m = i + 1;
        while m < frame.len() && frame[m] == 0xFF {
            m += 1;
        }
        let Some(&marker) = frame.get(m) else { return Err(JpegError::Truncated(i)) };
        match marker {
            0xD9 => return Err(JpegError::NoScan),
            // Standalone markers: TEM, RSTn.
            0x01 | 0xD0..=0xD7 => {
                i = m + 1;
                continue;
            }
            0x00 => return Err(JpegError::NotAMarker(i)),
            _ => {}
        }
        let Some(len) = frame.get(m + 1..m + 3).map(|b| usize::from(u16::from_be_bytes([b[0], b[1]]))) else {
            return Err(JpegError::Truncated(i));
        };
        if len < 2 {
            return Err(JpegError::BadLength(m + 1));
        }
        let end = m + 1 + len;
        if end > frame.len() {
            return Err(JpegError::Truncated(i));
        }
        if marker == 0xC4 {
            has_tables = true;
        }
        if marker == 0xDA {
            break (i, end);
        }
        i = end;
    };
    // The entropy-coded data: an FF in it is followed by 00 (stuffing) or a restart marker, so
    // the first FF D9 is the end of the image.
    let (sos, data) = scan;
    let eoi =
        frame[data..].windows(2).position(|w| w == [0xFF, 0xD9]).map(|p| data + p).ok_or(JpegError::NoEnd)?;
    let mut out = Vec::with_capacity(eoi + 2 + STANDARD_TABLES_LEN);
    out.extend_from_slice(&frame[..sos]);
    if !has_tables {
        out.extend_from_slice(&standard_tables());
    }
    out.extend_from_slice(&frame[sos..eoi + 2]);
    Ok(out)
}

/// Bits (code counts per length 1–16) and values of the four standard tables.
const DC_LUMA_BITS: [u8; 16] = [0, 1, 5, 1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0, 0];
const DC_CHROMA_BITS: [u8; 16] = [0, 3, 1, 1, 1, 1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0];
const DC_VALUES: [u8; 12] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11];
const AC_LUMA_BITS: [u8; 16] = [0, 2, 1, 3, 3, 2, 4, 3, 5, 5, 4, 4, 0, 0, 1, 0x7d];
const AC_LUMA_VALUES: [u8; 162] = [
    0x01, 0x02, 0x03, 0x00, 0x04, 0x11, 0x05, 0x12, 0x21, 0x31, 0x41, 0x06, 0x13, 0x51, 0x61, 0x07, 0x22,
    0x71, 0x14, 0x32, 0x81, 0x91, 0xa1, 0x08, 0x23, 0x42, 0xb1, 0xc1, 0x15, 0x52, 0xd1, 0xf0, 0x24, 0x33,
    0x62, 0x72, 0x82, 0x09, 0x0a, 0x16, 0x17, 0x18, 0x19, 0x1a, 0x25, 0x26, 0x27, 0x28, 0x29, 0x2a, 0x34,
    0x35, 0x36, 0x37, 0x38, 0x39, 0x3a, 0x43, 0x44, 0x45, 0x46, 0x47, 0x48, 0x49, 0x4a, 0x53, 0x54, 0x55,
    0x56, 0x57, 0x58, 0x59, 0x5a, 0x63, 0x64, 0x65, 0x66, 0x67, 0x68, 0x69, 0x6a, 0x73, 0x74, 0x75, 0x76,
    0x77, 0x78, 0x79, 0x7a, 0x83, 0x84, 0x85, 0x86, 0x87, 0x88, 0x89, 0x8a, 0x92, 0x93, 0x94, 0x95, 0x96,
    0x97, 0x98, 0x99, 0x9a, 0xa2, 0xa3, 0xa4, 0xa5, 0xa6, 0xa7, 0xa8, 0xa9, 0xaa, 0xb2, 0xb3, 0xb4, 0xb5,
    0xb6, 0xb7, 0xb8, 0xb9, 0xba, 0xc2, 0xc3, 0xc4, 0xc5, 0xc6, 0xc7, 0xc8, 0xc9, 0xca, 0xd2, 0xd3, 0xd4,
    0xd5, 0xd6, 0xd7, 0xd8, 0xd9, 0xda, 0xe1, 0xe2, 0xe3, 0xe4, 0xe5, 0xe6, 0xe7, 0xe8, 0xe9, 0xea, 0xf1,
    0xf2, 0xf3, 0xf4, 0xf5, 0xf6, 0xf7, 0xf8, 0xf9, 0xfa,
];
const AC_CHROMA_BITS: [u8; 16] = [0, 2, 1, 2, 4, 4, 3, 4, 7, 5, 4, 4, 0, 1, 2, 0x77];
const AC_CHROMA_VALUES: [u8; 162] = [
    0x00, 0x01, 0x02, 0x03, 0x11, 0x04, 0x05, 0x21, 0x31, 0x06, 0x12, 0x41, 0x51, 0x07, 0x61, 0x71, 0x13,
    0x22, 0x32, 0x81, 0x08, 0x14, 0x42, 0x91, 0xa1, 0xb1, 0xc1, 0x09, 0x23, 0x33, 0x52, 0xf0, 0x15, 0x62,
    0x72, 0xd1, 0x0a, 0x16, 0x24, 0x34, 0xe1, 0x25, 0xf1, 0x17, 0x18, 0x19, 0x1a, 0x26, 0x27, 0x28, 0x29,
    0x2a, 0x35, 0x36, 0x37, 0x38, 0x39, 0x3a, 0x43, 0x44, 0x45, 0x46, 0x47, 0x48, 0x49, 0x4a, 0x53, 0x54,
    0x55, 0x56, 0x57, 0x58, 0x59, 0x5a, 0x63, 0x64, 0x65, 0x66, 0x67, 0x68, 0x69, 0x6a, 0x73, 0x74, 0x75,
    0x76, 0x77, 0x78, 0x79, 0x7a, 0x82, 0x83, 0x84, 0x85, 0x86, 0x87, 0x88, 0x89, 0x8a, 0x92, 0x93, 0x94,
    0x95, 0x96, 0x97, 0x98, 0x99, 0x9a, 0xa2, 0xa3, 0xa4, 0xa5, 0xa6, 0xa7, 0xa8, 0xa9, 0xaa, 0xb2, 0xb3,
    0xb4, 0xb5, 0xb6, 0xb7, 0xb8, 0xb9, 0xba, 0xc2, 0xc3, 0xc4, 0xc5, 0xc6, 0xc7, 0xc8, 0xc9, 0xca, 0xd2,
    0xd3, 0xd4, 0xd5, 0xd6, 0xd7, 0xd8, 0xd9, 0xda, 0xe2, 0xe3, 0xe4, 0xe5, 0xe6, 0xe7, 0xe8, 0xe9, 0xea,
    0xf2, 0xf3, 0xf4, 0xf5, 0xf6, 0xf7, 0xf8, 0xf9, 0xfa,
];

/// The DHT segment's size: marker, length, and four tables of class/id + 16 counts + values.
const STANDARD_TABLES_LEN: usize = 4 + 4 * 17 + 12 + 12 + 162 + 162;

/// One DHT segment holding the four standard tables (DC/AC × luminance/chrominance).
fn standard_tables() -> Vec<u8> {
    let tables: [(u8, &[u8], &[u8]); 4] = [
        (0x00, &DC_LUMA_BITS, &DC_VALUES),
        (0x10, &AC_LUMA_BITS, &AC_LUMA_VALUES),
        (0x01, &DC_CHROMA_BITS, &DC_VALUES),
        (0x11, &AC_CHROMA_BITS, &AC_CHROMA_VALUES),
    ];
    let mut out = vec![0xFF, 0xC4, 0, 0];
    for (class_id, bits, values) in tables {
        out.push(class_id);
        out.extend_from_slice(bits);
        out.extend_from_slice(values);
    }
    let len = (out.len() - 2) as u16;
    out[2..4].copy_from_slice(&len.to_be_bytes());
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_standard_tables_are_consistent() {
        for (bits, n) in [
            (DC_LUMA_BITS, DC_VALUES.len()),
            (DC_CHROMA_BITS, DC_VALUES.len()),
            (AC_LUMA_BITS, AC_LUMA_VALUES.len()),
            (AC_CHROMA_BITS, AC_CHROMA_VALUES.len()),
        ] {
            assert_eq!(bits.iter().map(|&b| usize::from(b)).sum::<usize>(), n);
        }
        let t = standard_tables();
        assert_eq!(t.len(), STANDARD_TABLES_LEN);
        assert_eq!(&t[..4], &[0xFF, 0xC4, 0x01, 0xA2], "the 418-byte DHT every MJPEG decoder knows");
    }

    #[test]
    fn short_and_broken_frames_say_why() {
        assert_eq!(complete(b""), Err(JpegError::NoStart));
        assert_eq!(complete(&[0xFF, 0xD8]), Err(JpegError::Truncated(2)));
        assert_eq!(complete(&[0xFF, 0xD8, 0xFF, 0xD9]), Err(JpegError::NoScan));
        assert_eq!(complete(&[0xFF, 0xD8, 0x12]), Err(JpegError::NotAMarker(2)));
        assert_eq!(complete(&[0xFF, 0xD8, 0xFF, 0xE0, 0x00, 0x01]), Err(JpegError::BadLength(4)));
        assert_eq!(complete(&[0xFF, 0xD8, 0xFF, 0xE0, 0x00, 0x10, 0]), Err(JpegError::Truncated(2)));
        // A scan whose data never ends.
        assert_eq!(complete(&[0xFF, 0xD8, 0xFF, 0xDA, 0x00, 0x02, 0x12, 0x34]), Err(JpegError::NoEnd));
    }
}
