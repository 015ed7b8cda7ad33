//! Distances on a grid to the nearest marked cell by the 5-7 chamfer transform (Borgefors
//! 1986): two raster passes, integer arithmetic, within 8 % of the Euclidean distance (at most
//! about 1 % under it).

/// The chamfer cost of one orthogonal step; a diagonal step costs 7.
pub const STEP: u32 = 5;
const DIAGONAL: u32 = 7;

/// Distances from every cell of a `width × height` grid to the nearest cell with `marked[i]`,
/// in [`STEP`]s per cell, capped at `cap` (the cap everywhere when none is marked).
pub fn chamfer(marked: &[bool], width: usize, height: usize, cap: u32) -> Vec<u32> {
    assert_eq!(marked.len(), width * height, "the mask must cover the grid");
    let mut d: Vec<u32> = marked.iter().map(|&m| if m { 0 } else { cap }).collect();
    let at = |x: usize, y: usize| y * width + x;
    // Forwards: from the left and the row above.
    for y in 0..height {
        for x in 0..width {
            let mut v = d[at(x, y)];
            if v == 0 {
                continue;
            }
            if x > 0 {
                v = v.min(d[at(x - 1, y)] + STEP);
            }
            if y > 0 {
                v = v.min(d[at(x, y - 1)] + STEP);
                if x > 0 {
                    v = v.min(d[at(x - 1, y - 1)] + DIAGONAL);
                }
                if x + 1 < width {
                    v = v.min(d[at(x + 1, y - 1)] + DIAGONAL);
                }
            }
            d[at(x, y)] = v.min(cap);
        }
    }
    // Backwards: from the right and the row below.
    for y in (0..height).rev() {
        for x in (0..width).rev() {
            let mut v = d[at(x, y)];
            if v == 0 {
                continue;
            }
            if x + 1 < width {
                v = v.min(d[at(x + 1, y)] + STEP);
            }
            if y + 1 < height {
                v = v.min(d[at(x, y + 1)] + STEP);
                if x + 1 < width {
                    v = v.min(d[at(x + 1, y + 1)] + DIAGONAL);
                }
                if x > 0 {
                    v = v.min(d[at(x - 1, y + 1)] + DIAGONAL);
                }
            }
            d[at(x, y)] = v.min(cap);
        }
    }
    d
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn euclidean(marked: &[bool], width: usize, height: usize) -> Vec<f64> {
        (0..width * height)
            .map(|i| {
                let (x, y) = ((i % width) as f64, (i / width) as f64);
                marked
                    .iter()
                    .enumerate()
                    .filter(|(_, m)| **m)
                    .map(|(j, _)| ((j % width) as f64 - x).hypot((j / width) as f64 - y))
                    .fold(f64::INFINITY, f64::min)
            })
            .collect()
    }

    #[test]
    fn one_marked_cell() {
        let mut marked = vec![false; 5 * 4];
        marked[2 * 5 + 1] = true;
        let d = chamfer(&marked, 5, 4, 1000);
        assert_eq!(d[2 * 5 + 1], 0);
        assert_eq!(d[2 * 5 + 4], 3 * STEP);
        assert_eq!(d[0], DIAGONAL + STEP);
        assert!(chamfer(&[false; 6], 3, 2, 40).iter().all(|&v| v == 40));
        assert!(chamfer(&marked, 5, 4, 6).iter().all(|&v| v <= 6));
    }

    proptest! {
        #[test]
        fn is_near_the_euclidean_distance(
            (width, height, marked) in (1usize..14, 1usize..14)
                .prop_flat_map(|(w, h)| (Just(w), Just(h), proptest::collection::vec(proptest::bool::weighted(0.1), w * h)))
        ) {
            let d = chamfer(&marked, width, height, u32::MAX / 2);
            for (c, e) in d.iter().zip(euclidean(&marked, width, height)) {
                if e.is_infinite() {
                    prop_assert_eq!(*c, u32::MAX / 2);
                } else {
                    let c = f64::from(*c) / f64::from(STEP);
                    prop_assert!(c >= 0.985 * e - 1e-9 && c <= 1.08 * e + 1e-9, "{} vs {}", c, e);
                }
            }
        }
    }
}
