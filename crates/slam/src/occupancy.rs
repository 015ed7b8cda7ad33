//! The map: every scan ray-traced from its optimised laser pose into log-odds cells (free
//! along the beam, occupied at its end), then thresholded into a map_server map.

use std::collections::HashMap;
use std::rc::Rc;

use rfidbot_gridmap::{GridGeometry, OccupancyMap};
use rfidbot_msgs::Pose2;

use crate::beams::{BeamDirections, LaserFrame, Layout, layout};
use crate::likelihood::Bounds;
use crate::mapper::Mapper;

/// Every beam of the mapper's scans at their poses: the laser's pose, the beam's end, and
/// whether it ended on a wall (a no-return beam clears space out to the usable range).
///
/// Each beam's direction on the laser is worked out once for all the scans that share the
/// laser's geometry (a log's scans nearly always do), and each scan's turn once for its beams.
fn beams(mapper: &Mapper) -> impl Iterator<Item = (Pose2, [f64; 2], bool)> + '_ {
    let o = mapper.options();
    let mut directions: HashMap<Layout, Rc<BeamDirections>> = HashMap::new();
    mapper.nodes().iter().flat_map(move |n| {
        let scan = &n.scan;
        let along =
            directions.entry(layout(scan)).or_insert_with(|| Rc::new(BeamDirections::of(scan))).clone();
        let laser = n.pose.compose(&o.laser);
        let frame = LaserFrame::new(&laser);
        let limit = f64::from(scan.range_max) - 1e-3;
        (0..scan.ranges.len()).filter_map(move |i| {
            let range = scan.ranges[i];
            let rr = f64::from(range);
            let valid = scan.is_valid(range) && rr >= o.min_range;
            let hit = valid && rr <= o.max_range && rr < limit;
            let length = if hit {
                rr
            } else if valid || range >= scan.range_max {
                rr.min(o.max_range).min(8.0)
            } else {
                return None;
            };
            Some((laser, frame.point(length, along.directions()[i]), hit))
        })
    })
}

/// Renders the mapper's scans at their poses into an occupancy map of `resolution`-metre
/// cells (any size: the scans were matched on the mapper's own).
///
/// The beams are worked out twice (for the map's extent, then to trace them) rather than
/// held: a long log has millions.
pub fn render(mapper: &Mapper, resolution: f64) -> OccupancyMap {
    let r = resolution;
    let Some(b) = Bounds::of(beams(mapper).flat_map(|(from, to, _)| [[from.x, from.y], to])) else {
        return OccupancyMap::unknown(GridGeometry {
            resolution: r,
            width: 1,
            height: 1,
            origin_x: 0.0,
            origin_y: 0.0,
        });
    };
    let origin_x = ((b.min[0] - 1.0) / r).floor() * r;
    let origin_y = ((b.min[1] - 1.0) / r).floor() * r;
    let width = ((b.max[0] + 1.0 - origin_x) / r).ceil() as usize;
    let height = ((b.max[1] + 1.0 - origin_y) / r).ceil() as usize;
    let g = GridGeometry { resolution: r, width, height, origin_x, origin_y };
    // A cell no beam touched holds -0.0: adding the updates to it is adding them to 0, and no
    // sum of them is -0.0 (x + -x is +0.0), so the log-odds tell the cells touched as well.
    let untouched = (-0.0f32).to_bits();
    let mut logodds = vec![-0.0f32; g.len()];
    let (l_free, l_occ, l_min, l_max) = (-0.4f32, 0.9f32, -2.0f32, 3.5f32);
    for (from, to, hit) in beams(mapper) {
        let cell = |x: f64, y: f64| g.cell_of(x, y);
        let (Some((x0, y0)), Some((x1, y1))) = (cell(from.x, from.y), cell(to[0], to[1])) else { continue };
        // Free along the beam, up to (not including) its end cell.
        let end = g.index(x1, y1);
        crate::raster::line_indices_before_end(x0, y0, x1, y1, g.width, |i| {
            logodds[i] = (logodds[i] + l_free).max(l_min);
        });
        let l = &mut logodds[end];
        *l = if hit { (*l + l_occ).min(l_max) } else { (*l + l_free).max(l_min) };
    }
    let mut map = OccupancyMap::unknown(g);
    for (m, &l) in map.cells.iter_mut().zip(&logodds) {
        if l.to_bits() != untouched {
            let p = 1.0 - 1.0 / (1.0 + f64::from(l).exp());
            *m = (p * 100.0).round() as i8;
        }
    }
    map
}
