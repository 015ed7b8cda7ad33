//! Motion-JPEG frames made from real JPEGs: the tables taken out, padding added, then
//! completed and decoded by an independent decoder (the `image` crate's).

use image::{ImageFormat, RgbImage};
use proptest::prelude::*;
use rfidbot_camera::jpeg::{JpegError, complete};

/// A JPEG of a gradient with some structure, from the `image` crate's encoder.
fn jpeg() -> Vec<u8> {
    let img =
        RgbImage::from_fn(64, 48, |x, y| image::Rgb([(x * 4) as u8, (y * 5) as u8, ((x ^ y) * 3) as u8]));
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, ImageFormat::Jpeg).unwrap();
    out.into_inner()
}

/// The segments of a JPEG up to its scan: (start, end, marker).
fn segments(j: &[u8]) -> Vec<(usize, usize, u8)> {
    let mut i = 2;
    let mut out = vec![];
    while j[i + 1] != 0xDA {
        let len = usize::from(u16::from_be_bytes([j[i + 2], j[i + 3]]));
        out.push((i, i + 2 + len, j[i + 1]));
        i += 2 + len;
    }
    out
}

/// The JPEG without its DHT segments: what a UVC camera sends as MJPEG.
fn as_mjpeg(j: &[u8]) -> Vec<u8> {
    let mut out = j[..2].to_vec();
    let segs = segments(j);
    for &(a, b, m) in &segs {
        if m != 0xC4 {
            out.extend_from_slice(&j[a..b]);
        }
    }
    out.extend_from_slice(&j[segs.last().unwrap().1..]);
    out
}

fn decode(j: &[u8]) -> RgbImage {
    image::load_from_memory_with_format(j, ImageFormat::Jpeg).unwrap().to_rgb8()
}

#[test]
fn an_mjpeg_frame_decodes_as_the_jpeg_it_came_from() {
    let original = jpeg();
    assert!(segments(&original).iter().any(|s| s.2 == 0xC4), "the encoder wrote its tables");
    let mut frame = as_mjpeg(&original);
    assert!(image::load_from_memory_with_format(&frame, ImageFormat::Jpeg).is_err(), "no tables, no image");
    // Cameras pad their buffers.
    frame.extend_from_slice(&[0u8; 300]);
    let fixed = complete(&frame).unwrap();
    assert_eq!(fixed.len(), original.len() - (original.len() - as_mjpeg(&original).len()) + 420);
    assert_eq!(decode(&fixed), decode(&original));
    assert_eq!(&fixed[fixed.len() - 2..], &[0xFF, 0xD9]);
}

#[test]
fn a_complete_jpeg_is_kept_as_it_is() {
    let original = jpeg();
    assert_eq!(complete(&original).unwrap(), original);
}

#[test]
fn a_frame_cut_short_is_refused() {
    let frame = as_mjpeg(&jpeg());
    assert_eq!(complete(&frame[..frame.len() - 2]), Err(JpegError::NoEnd));
}

proptest! {
    /// Garbage never panics.
    #[test]
    fn garbage_is_an_error_not_a_panic(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
        let _ = complete(&bytes);
        let mut framed = vec![0xFF, 0xD8];
        framed.extend_from_slice(&bytes);
        let _ = complete(&framed);
    }

    /// Every truncation of a real frame is an error or a shorter JPEG; never a panic.
    #[test]
    fn truncations_never_panic(cut in 0usize..2000) {
        let frame = as_mjpeg(&jpeg());
        let cut = cut.min(frame.len());
        if let Ok(out) = complete(&frame[..cut]) {
            prop_assert_eq!(&out[out.len() - 2..], &[0xFF, 0xD9]);
        }
    }

    /// Damage to single bytes: an error or a JPEG that ends properly.
    #[test]
    fn flipped_bytes_never_panic(at in 0usize..2000, value in any::<u8>()) {
        let mut frame = as_mjpeg(&jpeg());
        let at = at % frame.len();
        frame[at] = value;
        if let Ok(out) = complete(&frame) {
            prop_assert_eq!(&out[..2], &[0xFF, 0xD8]);
            prop_assert_eq!(&out[out.len() - 2..], &[0xFF, 0xD9]);
        }
    }
}
