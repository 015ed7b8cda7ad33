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
        // ⌊f⌋ is a column exactly when 0 ≤ f < width (NaN fails both), and there it is f
        // truncated: tested on the floats, without flooring the ones off the grid.
        (fx >= 0.0 && fy >= 0.0 && fx < self.width as f64 && fy < self.height as f64)
            .then_some((fx as usize, fy as usize))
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

/// [`GridGeometry::cell_of`] for many points on one grid: the same cells, by a
/// multiplication with the resolution's inverse wherever that cannot floor otherwise than the
/// division would (a division's latency is most of a lookup's cost where rays are walked by
/// the million).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CellLocator {
    geometry: GridGeometry,
    inverse: f64,
}

/// How near a cell's edge (in cells) a multiplied quotient defers to the division: the two
/// quotients lie within a few units in the last place of each other, under 1e-9 of a cell on
/// grids of fewer than 10⁶ cells a side.
const EDGE: f64 = 1e-6;

impl CellLocator {
    /// Locates points on `geometry`.
    pub fn new(geometry: GridGeometry) -> CellLocator {
        CellLocator { geometry, inverse: 1.0 / geometry.resolution }
    }

    /// The grid.
    pub fn geometry(&self) -> GridGeometry {
        self.geometry
    }

    /// [`GridGeometry::cell_of`], exactly.
    #[inline]
    pub fn cell_of(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let g = &self.geometry;
        let (qx, qy) = ((x - g.origin_x) * self.inverse, (y - g.origin_y) * self.inverse);
        // On the grid, away from its edges and its cells' (NaN fails every test): there the
        // quotient and the division's floor alike.
        let (tx, ty) = (qx as i64, qy as i64);
        let clear = |q: f64, t: i64, n: usize| {
            let f = q - t as f64;
            q >= 0.0 && q < n as f64 && n < 1_000_000 && f > EDGE && f < 1.0 - EDGE
        };
        if clear(qx, tx, g.width) && clear(qy, ty, g.height) {
            Some((tx as usize, ty as usize))
        } else {
            g.cell_of(x, y)
        }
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

    #[test]
    fn the_locator_floors_as_the_division_where_the_product_would_not() {
        let g = GridGeometry { resolution: 0.05, width: 2000, height: 1, origin_x: 0.0, origin_y: 0.0 };
        let locator = CellLocator::new(g);
        let mut apart = 0;
        for k in 0..2000 {
            // Points on cells' edges, as a sum of cell sizes puts them there.
            let x = k as f64 * 0.05;
            if (x * 20.0).floor() != (x / 0.05).floor() {
                apart += 1;
            }
            assert_eq!(locator.cell_of(x, 0.025), g.cell_of(x, 0.025), "x = {x}");
        }
        assert!(apart > 0, "no edge where the product and the division floor apart");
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

        #[test]
        fn the_locator_finds_the_cells_cell_of_does(
            resolution in 0.01f64..0.5,
            (width, height) in (1usize..3000, 1usize..3000),
            (origin_x, origin_y) in (-100.0f64..100.0, -100.0f64..100.0),
            (cx, cy) in (-5i64..3005, -5i64..3005),
            (ex, ey) in (-1e-9f64..1e-9, -1.0f64..1.0),
            any in proptest::num::f64::ANY,
        ) {
            let g = GridGeometry { resolution, width, height, origin_x, origin_y };
            let locator = CellLocator::new(g);
            // Near a cell's edge in x (where the division and the product may round apart),
            // anywhere in y, and any float at all.
            let x = origin_x + (cx as f64 + ex) * resolution;
            let y = origin_y + (cy as f64 + ey) * resolution;
            proptest::prop_assert_eq!(locator.cell_of(x, y), g.cell_of(x, y));
            proptest::prop_assert_eq!(locator.cell_of(any, y), g.cell_of(any, y));
            proptest::prop_assert_eq!(locator.cell_of(x, any), g.cell_of(x, any));
        }
    }
}
