//! The local map's likelihood field, built from a set of scans and then extended one scan at a
//! time: a new scan's points and rays go in, and only the tiles of the grid they changed are
//! worked out again (which cells are unknown, the coarse field). A dense log adds a key scan
//! every ten centimetres; rebuilding the whole field for each is most of the work of mapping
//! it.
//!
//! What an insertion adds is what a rebuild from the same scans would hold, with two
//! differences: a wall point is added only where no earlier point lies in its half cell (a
//! rebuild averages them: the wall stays one point thick either way), and a point or ray
//! off the grid is left out (a rebuild's grid would grow to take it; the mapper builds the
//! field again rather than insert a scan whose walls reach off it).

use rfidbot_gridmap::floor_index;

use crate::distance::chamfer;
use crate::faces::face_bit;
use crate::likelihood::{LikelihoodField, Seen};

/// Tile edge, cells: the unit of work after an insertion (a multiple of the coarse factor).
const TILE: usize = 32;

/// The coarse field's cells are this many fine cells across.
pub(crate) const COARSE: usize = 4;

/// A likelihood field that takes more scans.
#[derive(Clone, Debug)]
pub(crate) struct LocalField {
    /// The field matched against.
    pub fine: LikelihoodField,
    /// Its max-pooled version, for the coarse search.
    pub coarse: LikelihoodField,
    /// Squared distance from each cell's centre to the nearest point.
    d2: Vec<f64>,
    /// Each cell's value from `d2`, before unknown space is marked (worked out when `d2`
    /// changes, not for every cell of a tile worked out again).
    raw: Vec<f32>,
    /// Cells some ray or shadow crossed.
    seen: Vec<bool>,
    /// Each cell's distance to unseen space, chamfer steps (capped).
    to_unseen: Vec<u32>,
    /// Half cells holding a wall point, on a grid two cells wider than the field each side.
    occupied: Vec<bool>,
    /// The world half-cell index of `occupied`'s first column and row.
    occupied_origin: (i64, i64),
    occupied_width: usize,
    /// Wall points in the field.
    points: usize,
}

impl LocalField {
    /// The field of wall points `points` (one per half cell) and what was `seen`, as
    /// [`LikelihoodField::new`] and [`LikelihoodField::with_seen`] build it.
    pub fn build(points: &[[f64; 2]], seen: &Seen, resolution: f64, sigma: f64, margin: f64) -> LocalField {
        let (field, d2) = LikelihoodField::with_distances(points, resolution, sigma, margin);
        let raw = field.values().to_vec();
        let (fine, seen, to_unseen) = field.with_unknown_mask(&seen.rays, &seen.shadows);
        let coarse = fine.max_pooled(COARSE);
        let g = fine.geometry;
        let half = resolution / 2.0;
        let occupied_origin = (floor_index(g.origin_x / half) - 4, floor_index(g.origin_y / half) - 4);
        let occupied_width = 2 * g.width + 8;
        let occupied = vec![false; occupied_width * (2 * g.height + 8)];
        let mut out = LocalField {
            fine,
            coarse,
            d2,
            raw,
            seen,
            to_unseen,
            occupied,
            occupied_origin,
            occupied_width,
            points: 0,
        };
        for p in points {
            if let Some(i) = out.half_cell(*p) {
                out.occupied[i] = true;
            }
        }
        out.points = points.len();
        out
    }

    /// Wall points in the field.
    pub fn points(&self) -> usize {
        self.points
    }

    /// The index in `occupied` of the half cell holding `p`, if it is on that grid.
    fn half_cell(&self, p: [f64; 2]) -> Option<usize> {
        if !(p[0].is_finite() && p[1].is_finite()) {
            return None;
        }
        let half = self.fine.geometry.resolution / 2.0;
        let x = floor_index(p[0] / half).saturating_sub(self.occupied_origin.0);
        let y = floor_index(p[1] / half).saturating_sub(self.occupied_origin.1);
        let h = self.occupied.len() / self.occupied_width;
        (x >= 0 && y >= 0 && (x as usize) < self.occupied_width && (y as usize) < h)
            .then(|| y as usize * self.occupied_width + x as usize)
    }

    /// Adds a scan: its wall points (world frame, one per half cell) and what it saw.
    pub fn insert(&mut self, points: &[[f64; 2]], what: &Seen) {
        let g = self.fine.geometry;
        let tiles_x = g.width.div_ceil(TILE);
        let tiles_y = g.height.div_ceil(TILE);
        // Tiles whose values changed (a point came nearer), and those where unseen space did too.
        let mut dirty = vec![false; tiles_x * tiles_y];
        let mut unseen_moved = vec![false; tiles_x * tiles_y];
        let tile_of = |i: usize| (i / g.width / TILE) * tiles_x + (i % g.width) / TILE;
        let mut d2 = std::mem::take(&mut self.d2);
        let mut nearer = Vec::new();
        for p in points {
            let on_grid = g.cell_of(p[0], p[1]).is_some();
            let Some(h) = self.half_cell(*p).filter(|_| on_grid) else { continue };
            if self.occupied[h] {
                continue;
            }
            self.occupied[h] = true;
            self.points += 1;
            self.fine.brush(&mut d2, *p, |i| {
                dirty[tile_of(i)] = true;
                nearer.push(i);
            });
        }
        for i in nearer {
            self.raw[i] = self.fine.value_at(d2[i]);
        }
        self.d2 = d2;
        // A newly seen cell changes how far unseen space is, for cells up to the cap away.
        let reach = (self.fine.unseen_cap() / crate::distance::STEP) as usize;
        let mut seen = std::mem::take(&mut self.seen);
        let mut newly = |i: usize| {
            let (x, y) = (i % g.width, i / g.width);
            let (tx0, tx1) = (x.saturating_sub(reach) / TILE, ((x + reach) / TILE).min(tiles_x - 1));
            let (ty0, ty1) = (y.saturating_sub(reach) / TILE, ((y + reach) / TILE).min(tiles_y - 1));
            for ty in ty0..=ty1 {
                for tx in tx0..=tx1 {
                    dirty[ty * tiles_x + tx] = true;
                    unseen_moved[ty * tiles_x + tx] = true;
                }
            }
        };
        // A cell a ray crosses has no face bits; one seen only through shadows keeps theirs
        // (only the order of the bits' changes differs from a rebuild's).
        let mut faces = std::mem::take(self.fine.faces_mut());
        self.fine.walk(what.rays.iter().map(|r| (r, ())), |(), i| {
            faces[i] = 0;
            if !seen[i] {
                seen[i] = true;
                newly(i);
            }
        });
        let shadows = what.shadows.iter().map(|(s, n)| (s, face_bit(n[0], n[1])));
        self.fine.walk(shadows, |bit, i| {
            if !seen[i] {
                seen[i] = true;
                faces[i] = bit;
                newly(i);
            } else if faces[i] != 0 {
                faces[i] |= bit;
            }
        });
        *self.fine.faces_mut() = faces;
        self.seen = seen;
        // The distances to unseen space, over each run of neighbouring tiles in a row at once
        // (the margin a tile's window needs is shared by its neighbours'), then the values.
        for ty in 0..tiles_y {
            let row = &unseen_moved[ty * tiles_x..(ty + 1) * tiles_x];
            let mut tx = 0;
            while tx < tiles_x {
                if !row[tx] {
                    tx += 1;
                    continue;
                }
                let end = tx + row[tx..].iter().take_while(|m| **m).count();
                self.unseen_distances(tx * TILE, end * TILE, ty * TILE, reach);
                tx = end;
            }
        }
        for (t, _) in dirty.iter().enumerate().filter(|(_, d)| **d) {
            self.rework(t % tiles_x * TILE, t / tiles_x * TILE);
        }
    }

    /// Works out the distances to unseen space again over the cells `x0..x1` (clipped to the
    /// grid) of the tile row from `y0`, from the cells seen as far around them as can matter.
    fn unseen_distances(&mut self, x0: usize, x1: usize, y0: usize, reach: usize) {
        let g = self.fine.geometry;
        let (x1, y1) = (x1.min(g.width), (y0 + TILE).min(g.height));
        let (wx0, wy0) = (x0.saturating_sub(reach), y0.saturating_sub(reach));
        let (wx1, wy1) = ((x1 + reach).min(g.width), (y1 + reach).min(g.height));
        let ww = wx1 - wx0;
        let mut unseen = Vec::with_capacity(ww * (wy1 - wy0));
        for y in wy0..wy1 {
            unseen.extend(self.seen[y * g.width + wx0..y * g.width + wx1].iter().map(|s| !s));
        }
        let to_unseen = chamfer(&unseen, ww, wy1 - wy0, self.fine.unseen_cap());
        for y in y0..y1 {
            let (row, window_row) = (y * g.width, (y - wy0) * ww);
            self.to_unseen[row + x0..row + x1]
                .copy_from_slice(&to_unseen[window_row + x0 - wx0..window_row + x1 - wx0]);
        }
    }

    /// Works out the values of the tile at cell `(x0, y0)` again, and its coarse cells.
    fn rework(&mut self, x0: usize, y0: usize) {
        let g = self.fine.geometry;
        let (x1, y1) = ((x0 + TILE).min(g.width), (y0 + TILE).min(g.height));
        let mut row = [0f32; TILE];
        for y in y0..y1 {
            let cells = y * g.width + x0..y * g.width + x1;
            let out = &mut row[..x1 - x0];
            for (((o, &v), &seen), &du) in out
                .iter_mut()
                .zip(&self.raw[cells.clone()])
                .zip(&self.seen[cells.clone()])
                .zip(&self.to_unseen[cells.clone()])
            {
                *o = self.fine.vouched(v, seen, du);
            }
            self.fine.values_mut()[cells].copy_from_slice(out);
        }
        let (cw, values) = (self.coarse.geometry.width, self.fine.values());
        let coarse = self.coarse.values_mut();
        for cy in y0 / COARSE..y1.div_ceil(COARSE) {
            let rows = cy * COARSE..((cy + 1) * COARSE).min(g.height);
            for cx in x0 / COARSE..x1.div_ceil(COARSE) {
                let columns = cx * COARSE..((cx + 1) * COARSE).min(g.width);
                let mut best = 0f32;
                for y in rows.clone() {
                    for &v in &values[y * g.width + columns.start..y * g.width + columns.end] {
                        best = best.max(v);
                    }
                }
                coarse[cy * cw + cx] = best;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A room's walls seen from `(x, y)`: points every half cell on the walls within 3 m,
    /// the rays to them and the shadows behind them.
    fn scan_from(x: f64, y: f64) -> (Vec<[f64; 2]>, Seen) {
        sparse_scan_from(x, y, 1)
    }

    /// [`scan_from`] with a ray to only every `every`th point: unseen gaps between the rays
    /// inside the room, as a long-range scan's beams leave far out.
    fn sparse_scan_from(x: f64, y: f64, every: usize) -> (Vec<[f64; 2]>, Seen) {
        let mut points = Vec::new();
        let mut seen = Seen::default();
        let mut wall = |p: [f64; 2], normal: [f64; 2]| {
            if (p[0] - x).hypot(p[1] - y) < 3.0 {
                if points.len() % every == 0 {
                    seen.rays.push(([x, y], p));
                }
                seen.shadows.push(((p, [p[0] + 0.21 * normal[0], p[1] + 0.21 * normal[1]]), normal));
                points.push(p);
            }
        };
        for i in 0..=160 {
            let t = i as f64 * 0.025;
            wall([t, 0.0], [0.0, -1.0]);
            wall([t, 2.5], [0.0, 1.0]);
            wall([0.0, t.min(2.5)], [-1.0, 0.0]);
            wall([4.0, t.min(2.5)], [1.0, 0.0]);
        }
        (points, seen)
    }

    /// Only the points whose half cell holds no earlier one: what an insertion keeps.
    fn first_per_half_cell(scans: &[(Vec<[f64; 2]>, Seen)]) -> Vec<[f64; 2]> {
        let mut taken = std::collections::HashSet::new();
        let mut out = Vec::new();
        for (points, _) in scans {
            for p in points {
                if taken.insert((floor_index(p[0] / 0.025), floor_index(p[1] / 0.025))) {
                    out.push(*p);
                }
            }
        }
        out
    }

    /// The same values and face bits in every cell.
    fn same(a: &LikelihoodField, b: &LikelihoodField) -> bool {
        let g = a.geometry;
        let cell = |f: &LikelihoodField, x, y| (f.cell(x, y).to_bits(), f.face_bits(x, y));
        g == b.geometry
            && (0..g.height as i64).all(|y| (0..g.width as i64).all(|x| cell(a, x, y) == cell(b, x, y)))
    }

    proptest! {
        #[test]
        fn inserting_scans_gives_the_field_built_from_them_all(
            xs in proptest::collection::vec((0.3f64..3.7, 0.3f64..2.2), 2..5),
            every in 1usize..40,
        ) {
            let scans: Vec<_> = xs.iter().map(|&(x, y)| sparse_scan_from(x, y, every)).collect();
            let all_points = first_per_half_cell(&scans);
            let all = Seen {
                rays: scans.iter().flat_map(|s| s.1.rays.clone()).collect(),
                shadows: scans.iter().flat_map(|s| s.1.shadows.clone()).collect(),
            };
            // A grid large enough for every scan, so that nothing is left out.
            let mut grid_points = all_points.clone();
            grid_points.extend([[-0.5, -0.5], [4.5, 3.0]]);
            let reference = LocalField::build(&grid_points, &all, 0.05, 0.07, 0.5);
            let mut first = grid_points[grid_points.len() - 2..].to_vec();
            first.extend(first_per_half_cell(&scans[..1]));
            let mut grown = LocalField::build(&first, &scans[0].1, 0.05, 0.07, 0.5);
            for s in &scans[1..] {
                grown.insert(&s.0, &s.1);
            }
            prop_assert!(same(&grown.fine, &reference.fine));
            // Shadows were seen through their faces only: some cells have bits.
            let g = reference.fine.geometry;
            let bits = (0..g.height as i64).any(|y| (0..g.width as i64).any(|x| reference.fine.face_bits(x, y) != 0));
            prop_assert!(bits);
            prop_assert!(same(&grown.coarse, &reference.coarse));
            prop_assert_eq!(grown.points(), reference.points());
        }
    }

    #[test]
    fn a_point_in_an_occupied_half_cell_adds_nothing() {
        let (points, rays) = scan_from(2.0, 1.2);
        let mut field = LocalField::build(&points, &rays, 0.05, 0.07, 0.5);
        let before = field.fine.clone();
        let key = |p: &[f64; 2]| (floor_index(p[0] / 0.025), floor_index(p[1] / 0.025));
        let nudged: Vec<[f64; 2]> = points
            .iter()
            .map(|p| [p[0] + 0.004, p[1] + 0.004])
            .filter(|q| points.iter().any(|p| key(p) == key(q)))
            .collect();
        assert!(nudged.len() > points.len() / 2);
        field.insert(&nudged, &rays);
        assert!(same(&field.fine, &before));
        assert_eq!(field.points(), points.len());
    }

    #[test]
    fn what_lies_off_the_grid_is_left_out() {
        let (points, rays) = scan_from(1.0, 1.2);
        let mut field = LocalField::build(&points, &rays, 0.05, 0.07, 0.3);
        let n = field.points();
        let far = Seen {
            rays: vec![([1.0, 1.2], [40.0, 40.0])],
            shadows: vec![(([40.0, 40.0], [40.0, 40.2]), [0.0, 1.0])],
        };
        field.insert(&[[40.0, 40.0], [-30.0, 1.0]], &far);
        assert_eq!(field.points(), n);
    }
}
