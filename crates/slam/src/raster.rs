//! Walking the cells of a line (Bresenham), for ray tracing into grids.

use std::hint::select_unpredictable;

/// Calls `visit` for every cell from `(x0, y0)` to `(x1, y1)` inclusive, in order.
pub fn line(x0: i64, y0: i64, x1: i64, y1: i64, mut visit: impl FnMut(i64, i64)) {
    let (mut x, mut y) = (x0, y0);
    let (dx, dy) = ((x1 - x).abs(), -(y1 - y).abs());
    let (sx, sy) = (if x < x1 { 1 } else { -1 }, if y < y1 { 1 } else { -1 });
    let mut err = dx + dy;
    loop {
        visit(x, y);
        if x == x1 && y == y1 {
            return;
        }
        let e2 = 2 * err;
        if e2 >= dy {
            err += dy;
            x += sx;
        }
        if e2 <= dx {
            err += dx;
            y += sy;
        }
    }
}

/// [`line()`] on a grid `width` cells wide with both ends on it: `visit` gets each cell's
/// row-major index. The same cells in the same order, walked along the major axis (a step of
/// it every cell, of the other where the error says), one branch a cell instead of three.
#[inline]
pub fn line_indices(x0: usize, y0: usize, x1: usize, y1: usize, width: usize, visit: impl FnMut(usize)) {
    walk::<true>(x0, y0, x1, y1, width, visit);
}

/// [`line_indices`] but for the last cell, `(x1, y1)`'s (none when the ends are one cell): a
/// beam's cells short of its end.
#[inline]
pub fn line_indices_before_end(
    x0: usize,
    y0: usize,
    x1: usize,
    y1: usize,
    width: usize,
    visit: impl FnMut(usize),
) {
    walk::<false>(x0, y0, x1, y1, width, visit);
}

/// [`line_indices`], the last cell visited if `END`.
#[inline]
fn walk<const END: bool>(
    x0: usize,
    y0: usize,
    x1: usize,
    y1: usize,
    width: usize,
    mut visit: impl FnMut(usize),
) {
    let (dx, dy) = (x1.abs_diff(x0) as i64, -(y1.abs_diff(y0) as i64));
    let sx: isize = if x0 < x1 { 1 } else { -1 };
    let sy: isize = if y0 < y1 { width as isize } else { -(width as isize) };
    let mut i = (y0 * width + x0) as isize;
    let mut err = dx + dy;
    let end = i64::from(END);
    // Whether the other axis steps varies from cell to cell in no pattern a branch predictor
    // learns: a conditional move instead of a branch.
    if dx >= -dy {
        for _ in 0..dx + end {
            visit(i as usize);
            let minor = select_unpredictable(2 * err <= dx, (dx, sy), (0, 0));
            err += dy + minor.0;
            i += sx + minor.1;
        }
    } else {
        for _ in 0..-dy + end {
            visit(i as usize);
            let minor = select_unpredictable(2 * err >= dy, (dy, sx), (0, 0));
            err += dx + minor.0;
            i += sy + minor.1;
        }
    }
}

/// [`line_indices`] on the part of a grid that is its columns `columns` and rows `rows`,
/// stored row-major (`columns.len()` wide): the cells of the line from `(x0, y0)` to
/// `(x1, y1)` (cells of the whole grid) that lie in the part, in order, as indices into it.
/// The walk starts where the line enters the part, not at its start: Bresenham's error term
/// has a closed form, so the cell and the error at any step are worked out directly.
pub fn line_indices_in(
    (x0, y0): (usize, usize),
    (x1, y1): (usize, usize),
    columns: std::ops::Range<usize>,
    rows: std::ops::Range<usize>,
    mut visit: impl FnMut(usize),
) {
    let inside = |x: usize, y: usize| columns.contains(&x) && rows.contains(&y);
    if inside(x0, y0) && inside(x1, y1) {
        // The whole line is (most are: the short ones).
        let (cx, cy) = (columns.start, rows.start);
        return line_indices(x0 - cx, y0 - cy, x1 - cx, y1 - cy, columns.len(), visit);
    }
    if x0.max(x1) < columns.start
        || x0.min(x1) >= columns.end
        || y0.max(y1) < rows.start
        || y0.min(y1) >= rows.end
    {
        return;
    }
    let (a, b) = (x1.abs_diff(x0) as i64, y1.abs_diff(y0) as i64);
    let (sx, sy): (i64, i64) = (if x0 < x1 { 1 } else { -1 }, if y0 < y1 { 1 } else { -1 });
    let x_major = a >= b;
    let (major, minor) = if x_major { (a, b) } else { (b, a) };
    // After k steps along the major axis, the other has taken this many (the walk steps it
    // when twice the error passes the major length; by induction on k, this is the count).
    let taken = |k: i64| if major == 0 { 0 } else { (2 * minor * k + major) / (2 * major) };
    let at = |k: i64| {
        let m = taken(k);
        if x_major {
            (x0 as i64 + sx * k, y0 as i64 + sy * m)
        } else {
            (x0 as i64 + sx * m, y0 as i64 + sy * k)
        }
    };
    // The steps whose cell is in the part: an interval, each coordinate being monotonic in the
    // step. The first step at or past which `past` holds (it holds from some step on).
    let first = |past: &dyn Fn(i64) -> bool| {
        let (mut lo, mut hi) = (0, major + 1);
        while lo < hi {
            let mid = lo + (hi - lo) / 2;
            if past(mid) { hi = mid } else { lo = mid + 1 }
        }
        lo
    };
    let (mut from, mut to) = (0, major + 1);
    for (axis, s, range) in [(0, sx, &columns), (1, sy, &rows)] {
        let c = |k: i64| if axis == 0 { at(k).0 } else { at(k).1 };
        let (lo, hi) = (range.start as i64, range.end as i64);
        let (enter, leave) = if s > 0 {
            (first(&|k| c(k) >= lo), first(&|k| c(k) >= hi))
        } else {
            (first(&|k| c(k) < hi), first(&|k| c(k) < lo))
        };
        (from, to) = (from.max(enter), to.min(leave));
    }
    if from >= to {
        return;
    }
    let width = columns.len() as i64;
    let (x, y) = at(from);
    let mut i = (y - rows.start as i64) * width + (x - columns.start as i64);
    let (step_x, step_y) = (sx, sy * width);
    // The error after `from` steps, as the walk of `line_indices` keeps it.
    let m = taken(from);
    let mut err = if x_major { a * (1 + m) - b * (from + 1) } else { a * (from + 1) - b * (1 + m) };
    // As in `walk`, the other axis's step a conditional move.
    if x_major {
        for _ in from..to {
            visit(i as usize);
            let minor = select_unpredictable(2 * err <= a, (a, step_y), (0, 0));
            err += minor.0 - b;
            i += step_x + minor.1;
        }
    } else {
        for _ in from..to {
            visit(i as usize);
            let minor = select_unpredictable(2 * err >= -b, (-b, step_x), (0, 0));
            err += a + minor.0;
            i += step_y + minor.1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn indices_are_the_cells_of_the_line(x0 in 0usize..60, y0 in 0usize..60, x1 in 0usize..60, y1 in 0usize..60) {
            let width = 60;
            let mut cells = vec![];
            line(x0 as i64, y0 as i64, x1 as i64, y1 as i64, |x, y| cells.push(y as usize * width + x as usize));
            let mut indices = vec![];
            line_indices(x0, y0, x1, y1, width, |i| indices.push(i));
            prop_assert_eq!(&indices, &cells);
            let mut short = vec![];
            line_indices_before_end(x0, y0, x1, y1, width, |i| short.push(i));
            prop_assert_eq!(short, &cells[..cells.len() - 1]);
        }

        /// The walk on a part of the grid visits the cells of the whole line that are in it,
        /// in the same order.
        #[test]
        fn a_part_sees_the_cells_of_the_line_in_it(
            x0 in 0usize..80, y0 in 0usize..80, x1 in 0usize..80, y1 in 0usize..80,
            cx in 0usize..80, cw in 1usize..40, cy in 0usize..80, ch in 1usize..40,
        ) {
            let (columns, rows) = (cx..cx + cw, cy..cy + ch);
            let mut cells = vec![];
            line(x0 as i64, y0 as i64, x1 as i64, y1 as i64, |x, y| {
                let (x, y) = (x as usize, y as usize);
                if columns.contains(&x) && rows.contains(&y) {
                    cells.push((y - cy) * cw + (x - cx));
                }
            });
            let mut indices = vec![];
            line_indices_in((x0, y0), (x1, y1), columns, rows, |i| indices.push(i));
            prop_assert_eq!(indices, cells);
        }
    }

    #[test]
    fn visits_every_cell_once_from_start_to_end() {
        let mut cells = vec![];
        line(0, 0, 4, 2, |x, y| cells.push((x, y)));
        assert_eq!(cells.first(), Some(&(0, 0)));
        assert_eq!(cells.last(), Some(&(4, 2)));
        assert_eq!(cells.len(), 5);
        let mut back = vec![];
        line(3, -1, 3, -4, |x, y| back.push((x, y)));
        assert_eq!(back, vec![(3, -1), (3, -2), (3, -3), (3, -4)]);
    }
}
