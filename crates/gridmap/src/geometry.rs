//! World ↔ cell conversion.

/// `x.floor() as i64`, without the call into libm that `f64::floor` compiles to on x86-64
/// before SSE4.1 (the baseline target): the same value for every input, NaN (0) and the
/// infinities (saturated) included. Grid lookups do this for every laser point.
#[inline]
pub fn floor_index(x: f64) -> i64 {
    let t = x as i64;
    t.saturating_sub(i64::from((t as f64) > x))
}

/// Where a grid lies in the world: cell size, size in cells, and the world position of the
/// lower-left corner of cell (0, 0). The grid is axis-aligned (map_server's origin yaw is
/// kept in [`crate::MapYaml`] but must be 0 to be used here).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridGeometry {
    /// Cell edge, metres.
    pub resolution: f64,
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// World x of the grid's left edge, metres.
    pub origin_x: f64,
    /// World y of the grid's bottom edge, metres.
    pub origin_y: f64,
}

impl GridGeometry {
    /// The cell containing world point `(x, y)`, if it is on the grid.
    pub fn cell_of(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let (fx, fy) = ((x - self.origin_x) / self.resolution, (y - self.origin_y) / self.resolution);
        if fx.is_nan() || fy.is_nan() {
            return None;
        }
        let (c, r) = (floor_index(fx), floor_index(fy));
        (c >= 0 && r >= 0 && (c as u64) < self.width as u64 && (r as u64) < self.height as u64)
            .then_some((c as usize, r as usize))
    }

    /// The world position of a cell's centre.
    pub fn center_of(&self, col: usize, row: usize) -> (f64, f64) {
        (
            self.origin_x + (col as f64 + 0.5) * self.resolution,
            self.origin_y + (row as f64 + 0.5) * self.resolution,
        )
    }

    /// Row-major index of a cell (row 0 at the bottom).
    pub fn index(&self, col: usize, row: usize) -> usize {
        row * self.width + col
    }

    /// Cells in the grid.
    pub fn len(&self) -> usize {
        self.width * self.height
    }

    /// Whether the grid has no cells.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// World width and height, metres.
    pub fn extent(&self) -> (f64, f64) {
        (self.width as f64 * self.resolution, self.height as f64 * self.resolution)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn converts_both_ways() {
        let g = GridGeometry { resolution: 0.05, width: 100, height: 50, origin_x: -1.0, origin_y: 2.0 };
        assert_eq!(g.cell_of(-1.0, 2.0), Some((0, 0)));
        assert_eq!(g.cell_of(-0.951, 2.049), Some((0, 0)));
        assert_eq!(g.cell_of(-0.949, 2.051), Some((1, 1)));
        assert_eq!(g.cell_of(-1.001, 2.0), None);
        assert_eq!(g.cell_of(3.999, 4.499), Some((99, 49)));
        assert_eq!(g.cell_of(4.0, 3.0), None);
        let (x, y) = g.center_of(10, 20);
        assert_eq!(g.cell_of(x, y), Some((10, 20)));
        assert!((x - (-0.475)).abs() < 1e-12 && (y - 3.025).abs() < 1e-12);
    }

    proptest::proptest! {
        #[test]
        fn floor_index_is_floor_for_every_float(x in proptest::num::f64::ANY) {
            proptest::prop_assert_eq!(floor_index(x), x.floor() as i64);
        }

        #[test]
        fn floor_index_is_floor_near_integers(i in -1_000_000i64..1_000_000, e in -1e-9f64..1e-9) {
            let x = i as f64 + e;
            proptest::prop_assert_eq!(floor_index(x), x.floor() as i64);
        }

        #[test]
        fn cell_of_is_the_floored_cell(x in proptest::num::f64::ANY, y in -10.0f64..10.0) {
            let g = GridGeometry { resolution: 0.05, width: 300, height: 200, origin_x: -5.0, origin_y: -4.0 };
            let (c, r) = (((x + 5.0) / 0.05).floor(), ((y + 4.0) / 0.05).floor());
            let expected = (c >= 0.0 && r >= 0.0 && (c as usize) < 300 && (r as usize) < 200)
                .then_some((c as usize, r as usize));
            proptest::prop_assert_eq!(g.cell_of(x, y), expected);
        }
    }
}
