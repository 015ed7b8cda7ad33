//! Walking the cells of a line (Bresenham), for ray tracing into grids.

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

#[cfg(test)]
mod tests {
    use super::*;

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
