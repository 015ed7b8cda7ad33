//! Points merged into one point per grid cell: their mean.

use rfidbot_gridmap::floor_index;

/// A cell index, clamped to what 32 bits hold (a point farther out shares the edge's cell).
fn cell(v: f64, size: f64) -> i64 {
    floor_index(v / size).clamp(-(1 << 31), (1 << 31) - 1)
}

/// Where the points' cells are looked up densely: a table of the cells of their bounding box,
/// when it has no more than this many cells a point, and no more than [`MAX_SLOTS`] (a hash
/// map of the cells otherwise).
const DENSE_CELLS_A_POINT: u64 = 128;

/// The most cells a table holds (2 MB).
const MAX_SLOTS: u64 = 1 << 19;

/// A table of cells for [`cell_means`] to look the points' cells up in, kept between calls
/// with every slot empty (`u32::MAX`): a call empties the slots it filled, so it need not clear
/// the whole table or allocate it again.
#[derive(Clone, Default)]
pub struct CellTable(Vec<u32>);

impl std::fmt::Debug for CellTable {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "CellTable({} slots)", self.0.len())
    }
}

/// The mean of the `points` in each `size`-metre cell of the grid whose cell (0, 0) has its
/// corner at the origin: each cell's points summed in the order they come, the cells in the
/// order their first point comes. With a `table`, the cells are looked up in it when the
/// points are close enough together (a hash map of them otherwise); the same means either way.
pub fn cell_means(points: &[[f64; 2]], size: f64, table: Option<&mut CellTable>) -> Vec<[f64; 2]> {
    if points.is_empty() {
        return Vec::new();
    }
    let cells: Vec<[i64; 2]> = points.iter().map(|p| [cell(p[0], size), cell(p[1], size)]).collect();
    let (mut lo, mut hi) = ([i64::MAX; 2], [i64::MIN; 2]);
    for c in &cells {
        for k in 0..2 {
            lo[k] = lo[k].min(c[k]);
            hi[k] = hi[k].max(c[k]);
        }
    }
    let mut sums: Vec<(f64, f64, f64)> = Vec::new();
    let mut add = |slot: &mut u32, p: &[f64; 2]| {
        if *slot == u32::MAX {
            *slot = sums.len() as u32;
            sums.push((0.0, 0.0, 0.0));
        }
        let s = &mut sums[*slot as usize];
        s.0 += p[0];
        s.1 += p[1];
        s.2 += 1.0;
    };
    let width = (hi[0] - lo[0] + 1).max(0) as u64;
    let height = (hi[1] - lo[1] + 1).max(0) as u64;
    let area = width.saturating_mul(height);
    match table {
        Some(CellTable(slots)) if area <= (DENSE_CELLS_A_POINT * points.len() as u64).min(MAX_SLOTS) => {
            if slots.len() < area as usize {
                slots.resize(area as usize, u32::MAX);
            }
            let index = |c: &[i64; 2]| ((c[0] - lo[0]) as u64 + (c[1] - lo[1]) as u64 * width) as usize;
            for (c, p) in cells.iter().zip(points) {
                add(&mut slots[index(c)], p);
            }
            for c in &cells {
                slots[index(c)] = u32::MAX;
            }
        }
        _ => {
            let mut slots: foldhash::HashMap<[i64; 2], u32> = foldhash::HashMap::default();
            slots.reserve(points.len() / 4);
            for (c, p) in cells.iter().zip(points) {
                add(slots.entry(*c).or_insert(u32::MAX), p);
            }
        }
    }
    sums.into_iter().map(|(sx, sy, count)| [sx / count, sy / count]).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The means as the definition says, cell by cell.
    fn plainly(points: &[[f64; 2]], size: f64) -> Vec<[f64; 2]> {
        let mut order: Vec<[i64; 2]> = Vec::new();
        let mut sums: Vec<(f64, f64, f64)> = Vec::new();
        for p in points {
            let c = [cell(p[0], size), cell(p[1], size)];
            let i = order.iter().position(|o| *o == c).unwrap_or_else(|| {
                order.push(c);
                sums.push((0.0, 0.0, 0.0));
                order.len() - 1
            });
            sums[i].0 += p[0];
            sums[i].1 += p[1];
            sums[i].2 += 1.0;
        }
        sums.into_iter().map(|(x, y, n)| [x / n, y / n]).collect()
    }

    #[test]
    fn points_of_a_cell_are_their_mean_in_the_order_cells_come() {
        let points = [[0.25, 0.125], [1.25, 0.125], [0.75, 0.375], [-0.25, 0.5], [1.75, 0.375]];
        let want = vec![[0.5, 0.25], [1.5, 0.25], [-0.25, 0.5]];
        assert_eq!(cell_means(&points, 1.0, None), want);
        assert_eq!(cell_means(&points, 1.0, Some(&mut CellTable::default())), want);
        assert!(cell_means(&[], 1.0, Some(&mut CellTable::default())).is_empty());
    }

    proptest! {
        /// Clustered (the table) or spread far apart (the hash map), one table used again and
        /// again, or none: the means the definition gives, bit for bit.
        #[test]
        fn the_means_are_the_definitions(
            runs in proptest::collection::vec(
                (proptest::collection::vec((-4.0f64..4.0, -4.0f64..4.0), 0..80), 0.01f64..2.0, any::<bool>()),
                1..6,
            ),
        ) {
            let mut table = CellTable::default();
            for (points, size, far) in runs {
                // Within a few cells of each other (the table), but for one a thousand
                // kilometres away if `far` (too large a box for it: the hash map).
                let mut points: Vec<[f64; 2]> = points.into_iter().map(|(x, y)| [x * size, y * size]).collect();
                if let (Some(p), true) = (points.first_mut(), far) {
                    p[0] += 1e6;
                }
                let want = plainly(&points, size);
                for got in [cell_means(&points, size, Some(&mut table)), cell_means(&points, size, None)] {
                    prop_assert_eq!(got.len(), want.len());
                    for (g, w) in got.iter().zip(&want) {
                        prop_assert_eq!(g[0].to_bits(), w[0].to_bits());
                        prop_assert_eq!(g[1].to_bits(), w[1].to_bits());
                    }
                }
            }
        }

        /// Points beyond what 32 bits of cells hold, or not numbers, are no panic.
        #[test]
        fn any_floats_are_no_panic(points in proptest::collection::vec((any::<f64>(), any::<f64>()), 0..20)) {
            let points: Vec<[f64; 2]> = points.into_iter().map(|(x, y)| [x, y]).collect();
            let n = plainly(&points, 0.05).len();
            prop_assert_eq!(cell_means(&points, 0.05, Some(&mut CellTable::default())).len(), n);
            prop_assert_eq!(cell_means(&points, 0.05, None).len(), n);
        }
    }
}
