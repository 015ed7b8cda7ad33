//! The 2009 report's AutoQuantize (§III.E, `AutoQuantize.cpp`): the grey-level histogram's
//! peak is the background; the mean of all other pixels is the threshold; pixels brighter
//! than it become white, the rest stay as they are. It makes the light grey just outside the
//! driven path count as free, which AMCL localises much better against.

/// Quantizes grey pixels in place; returns (background, threshold).
pub fn auto_quantize(pixels: &mut [u8]) -> (u8, f64) {
    let mut hist = [0usize; 256];
    for &p in pixels.iter() {
        hist[p as usize] += 1;
    }
    // The first of equally common levels is the background.
    let background = (0..256).max_by_key(|&v| (hist[v], std::cmp::Reverse(v))).unwrap_or(0) as u8;
    let (sum, n) = pixels
        .iter()
        .filter(|&&p| p != background)
        .fold((0u64, 0u64), |(s, n), &p| (s + u64::from(p), n + 1));
    if n == 0 {
        return (background, f64::from(background));
    }
    let threshold = sum as f64 / n as f64;
    for p in pixels.iter_mut() {
        if *p != background && f64::from(*p) > threshold {
            *p = 255;
        }
    }
    (background, threshold)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn brightens_above_the_mean_of_the_non_background() {
        // Background 205 (unknown) everywhere but a path: 250, 240, 200 and a wall 0.
        let mut px = vec![205u8; 20];
        px[0] = 250;
        px[1] = 240;
        px[2] = 200;
        px[3] = 0;
        let (bg, t) = auto_quantize(&mut px);
        assert_eq!(bg, 205);
        assert!((t - 172.5).abs() < 1e-9);
        assert_eq!(&px[..5], &[255, 255, 255, 0, 205]);
    }

    #[test]
    fn an_image_of_one_level_is_left_alone() {
        let mut px = vec![7u8; 9];
        assert_eq!(auto_quantize(&mut px), (7, 7.0));
        assert!(px.iter().all(|&p| p == 7));
    }
}
