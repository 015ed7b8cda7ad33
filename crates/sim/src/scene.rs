//! The world as the sensors and the robot's body meet it: what the laser hits, whether the
//! robot fits, and what lies between the antenna and a tag.
//!
//! Walls are thick: each wall segment becomes the outline of a rectangle of its thickness, so
//! the laser hits a wall's face and a tag mounted on that face is outside it. Laser rays are cast
//! with parry2d against the outlines of everything the laser sees (not glass); the robot's
//! body is checked against everything solid; an occupancy map, if the world has one, adds its
//! occupied cells to both.

use parry2d::math::{Point, Vector};
use parry2d::query::{PointQuery, Ray, RayCast};
use parry2d::shape::Polyline;
use rfidbot_gridmap::{Cell, OccupancyMap};

use crate::rfid::Attenuation;
use crate::world::{Material, World, segments_intersect};

/// A laser ray's hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Distance from the ray's origin, metres.
    pub range: f64,
    /// Angle between the ray and the surface normal, radians (0 = head-on).
    pub incidence: f64,
}

/// Something between a reader and a tag, with what it costs the signal.
struct RfObstacle {
    a: [f64; 2],
    b: [f64; 2],
    material: Material,
}

/// The world's geometry, ready for queries.
pub struct Scene {
    laser: Option<Polyline>,
    solid: Option<Polyline>,
    rf: Vec<RfObstacle>,
    boxes: Vec<[[f64; 2]; 4]>,
    map: Option<OccupancyMap>,
}

fn outline(a: [f64; 2], b: [f64; 2], thickness: f64) -> [[f64; 2]; 4] {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len = (dx * dx + dy * dy).sqrt().max(1e-9);
    let (nx, ny) = (-dy / len * thickness / 2.0, dx / len * thickness / 2.0);
    // Extend each end by half the thickness so corners of joined segments close.
    let (ex, ey) = (dx / len * thickness / 2.0, dy / len * thickness / 2.0);
    let (a, b) = ([a[0] - ex, a[1] - ey], [b[0] + ex, b[1] + ey]);
    [[a[0] + nx, a[1] + ny], [b[0] + nx, b[1] + ny], [b[0] - nx, b[1] - ny], [a[0] - nx, a[1] - ny]]
}

fn polyline(rects: &[[[f64; 2]; 4]]) -> Option<Polyline> {
    if rects.is_empty() {
        return None;
    }
    let mut vertices = Vec::with_capacity(rects.len() * 4);
    let mut indices = Vec::with_capacity(rects.len() * 4);
    for r in rects {
        let base = vertices.len() as u32;
        vertices.extend(r.iter().map(|p| Point::new(p[0] as f32, p[1] as f32)));
        indices.extend([[base, base + 1], [base + 1, base + 2], [base + 2, base + 3], [base + 3, base]]);
    }
    Some(Polyline::new(vertices, Some(indices)))
}

impl Scene {
    /// Builds the scene of a world.
    pub fn new(world: &World) -> Scene {
        let mut laser_rects = Vec::new();
        let mut solid_rects = Vec::new();
        let mut rf = Vec::new();
        for wall in &world.walls {
            for (a, b) in wall.segments() {
                let r = outline(a, b, wall.thickness);
                if wall.material.blocks_laser() {
                    laser_rects.push(r);
                }
                solid_rects.push(r);
                rf.push(RfObstacle { a, b, material: wall.material });
            }
        }
        let boxes: Vec<_> = world.boxes.iter().map(|b| b.corners()).collect();
        laser_rects.extend(boxes.iter().copied());
        solid_rects.extend(boxes.iter().copied());
        Scene {
            laser: polyline(&laser_rects),
            solid: polyline(&solid_rects),
            rf,
            boxes,
            map: world.map.clone(),
        }
    }

    /// Casts a laser ray from `origin` at `angle` (world frame); the first surface within
    /// `max_range`, if any.
    pub fn cast(&self, origin: [f64; 2], angle: f64, max_range: f64) -> Option<Hit> {
        let (s, c) = angle.sin_cos();
        let mut best: Option<Hit> = None;
        if let Some(lines) = &self.laser {
            let ray =
                Ray::new(Point::new(origin[0] as f32, origin[1] as f32), Vector::new(c as f32, s as f32));
            if let Some(hit) = lines.cast_local_ray_and_get_normal(&ray, max_range as f32, false) {
                let n = hit.normal;
                let cos = (-(f64::from(n.x) * c + f64::from(n.y) * s)).abs().min(1.0);
                best = Some(Hit { range: f64::from(hit.time_of_impact), incidence: cos.acos() });
            }
        }
        if let Some(map) = &self.map {
            let limit = best.map_or(max_range, |h| h.range);
            if let Some(range) = march(map, origin, c, s, limit) {
                best = Some(Hit { range, incidence: 0.0 });
            }
        }
        best
    }

    /// Whether a disc of `radius` at `p` touches nothing solid; if it does, the direction
    /// (world frame, radians) from `p` to the nearest contact.
    pub fn contact(&self, p: [f64; 2], radius: f64) -> Option<f64> {
        if let Some(lines) = &self.solid {
            let pt = Point::new(p[0] as f32, p[1] as f32);
            let proj = lines.project_local_point(&pt, false);
            let (dx, dy) = (f64::from(proj.point.x) - p[0], f64::from(proj.point.y) - p[1]);
            if (dx * dx + dy * dy).sqrt() < radius {
                return Some(dy.atan2(dx));
            }
            // Inside a box (a closed outline) counts too.
            if self.boxes.iter().any(|b| inside_polygon(b, p)) {
                return Some(dy.atan2(dx));
            }
        }
        if let Some(map) = &self.map {
            let g = map.geometry;
            let cells = (radius / g.resolution).ceil() as i64;
            let (cx, cy) = (p[0], p[1]);
            let mut nearest: Option<(f64, f64)> = None;
            for di in -cells..=cells {
                for dj in -cells..=cells {
                    let (x, y) = (cx + di as f64 * g.resolution, cy + dj as f64 * g.resolution);
                    if map.cell_at(x, y) == Cell::Occupied {
                        let d = ((x - cx).powi(2) + (y - cy).powi(2)).sqrt();
                        if d < radius && nearest.is_none_or(|(best, _)| d < best) {
                            nearest = Some((d, (y - cy).atan2(x - cx)));
                        }
                    }
                }
            }
            if let Some((_, dir)) = nearest {
                return Some(dir);
            }
        }
        None
    }

    /// What lies on the straight line from `a` to `b` (reader to tag), as RF attenuation.
    pub fn between(&self, a: [f64; 2], b: [f64; 2]) -> Attenuation {
        let mut att = Attenuation::default();
        for o in &self.rf {
            if segments_intersect(a, b, o.a, o.b) {
                match o.material {
                    Material::Wall => att.walls += 1,
                    Material::Glass => att.glass += 1,
                    Material::Door => att.doors += 1,
                }
            }
        }
        for corners in &self.boxes {
            let crosses = (0..4).any(|i| segments_intersect(a, b, corners[i], corners[(i + 1) % 4]));
            if crosses {
                att.boxes += 1;
            }
        }
        if let Some(map) = &self.map {
            att.walls += occupied_runs(map, a, b);
        }
        att
    }
}

fn inside_polygon(poly: &[[f64; 2]; 4], p: [f64; 2]) -> bool {
    let mut inside = false;
    let mut j = 3;
    for i in 0..4 {
        let (a, b) = (poly[i], poly[j]);
        if (a[1] > p[1]) != (b[1] > p[1]) && p[0] < (b[0] - a[0]) * (p[1] - a[1]) / (b[1] - a[1]) + a[0] {
            inside = !inside;
        }
        j = i;
    }
    inside
}

/// Steps along a ray through the map's cells (Amanatides–Woo), returning the distance to the
/// first occupied cell's boundary within `limit`.
fn march(map: &OccupancyMap, origin: [f64; 2], c: f64, s: f64, limit: f64) -> Option<f64> {
    let g = map.geometry;
    let (fx, fy) = ((origin[0] - g.origin_x) / g.resolution, (origin[1] - g.origin_y) / g.resolution);
    let (mut ix, mut iy) = (fx.floor() as i64, fy.floor() as i64);
    let step_x = if c > 0.0 { 1 } else { -1 };
    let step_y = if s > 0.0 { 1 } else { -1 };
    let t_delta_x = if c != 0.0 { g.resolution / c.abs() } else { f64::INFINITY };
    let t_delta_y = if s != 0.0 { g.resolution / s.abs() } else { f64::INFINITY };
    let next_x = if c > 0.0 { (ix + 1) as f64 - fx } else { fx - ix as f64 };
    let next_y = if s > 0.0 { (iy + 1) as f64 - fy } else { fy - iy as f64 };
    let mut t_max_x = if c != 0.0 { next_x * g.resolution / c.abs() } else { f64::INFINITY };
    let mut t_max_y = if s != 0.0 { next_y * g.resolution / s.abs() } else { f64::INFINITY };
    let mut t = 0.0;
    while t <= limit {
        if ix >= 0 && iy >= 0 && (ix as usize) < g.width && (iy as usize) < g.height {
            if map.cell(ix as usize, iy as usize) == Cell::Occupied {
                return Some(t);
            }
        } else if t > 0.0 {
            // Left the map: nothing beyond it.
            return None;
        }
        if t_max_x < t_max_y {
            t = t_max_x;
            t_max_x += t_delta_x;
            ix += step_x;
        } else {
            t = t_max_y;
            t_max_y += t_delta_y;
            iy += step_y;
        }
    }
    None
}

/// How many separate runs of occupied cells the segment `a`–`b` crosses.
fn occupied_runs(map: &OccupancyMap, a: [f64; 2], b: [f64; 2]) -> u32 {
    let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
    let steps = (len / (map.geometry.resolution / 2.0)).ceil().max(1.0) as usize;
    let mut runs = 0;
    let mut inside = false;
    for i in 0..=steps {
        let t = i as f64 / steps as f64;
        let occ = map.cell_at(a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])) == Cell::Occupied;
        if occ && !inside {
            runs += 1;
        }
        inside = occ;
    }
    runs
}

#[cfg(test)]
mod tests {
    use super::*;
    use rfidbot_gridmap::GridGeometry;

    fn world(text: &str) -> World {
        World::parse("t", text, None).unwrap()
    }

    #[test]
    fn ray_hits_the_face_of_a_thick_wall() {
        let w = world("[[wall]]\nthickness = 0.2\npoints = [[3, -5], [3, 5]]\n");
        let s = Scene::new(&w);
        let hit = s.cast([0.0, 0.0], 0.0, 10.0).unwrap();
        assert!((hit.range - 2.9).abs() < 1e-5, "{hit:?}");
        assert!(hit.incidence.abs() < 1e-5);
        // 45°: the face is at x = 2.9, so the range is 2.9·√2 and the incidence 45°.
        let hit = s.cast([0.0, 0.0], std::f64::consts::FRAC_PI_4, 10.0).unwrap();
        assert!((hit.range - 2.9 * 2f64.sqrt()).abs() < 1e-5, "{hit:?}");
        assert!((hit.incidence - std::f64::consts::FRAC_PI_4).abs() < 1e-5);
        assert!(s.cast([0.0, 0.0], std::f64::consts::PI, 10.0).is_none());
        assert!(s.cast([0.0, 0.0], 0.0, 2.0).is_none());
    }

    #[test]
    fn glass_is_invisible_to_the_laser_but_solid() {
        let w = world(
            "[[wall]]\nmaterial = \"glass\"\npoints = [[1, -5], [1, 5]]\n[[wall]]\npoints = [[4, -5], [4, 5]]\n",
        );
        let s = Scene::new(&w);
        assert!((s.cast([0.0, 0.0], 0.0, 10.0).unwrap().range - 3.95).abs() < 1e-5);
        assert!(s.contact([0.9, 0.0], 0.17).is_some());
        assert!(s.contact([0.5, 0.0], 0.17).is_none());
        let att = s.between([0.0, 0.0], [5.0, 0.0]);
        assert_eq!((att.glass, att.walls), (1, 1));
    }

    #[test]
    fn contact_points_to_the_obstacle() {
        let w = world("[[box]]\nx = 1.0\ny = 0.0\nwidth = 0.4\ndepth = 0.4\n");
        let s = Scene::new(&w);
        let dir = s.contact([0.7, 0.0], 0.17).unwrap();
        assert!(dir.abs() < 1e-6, "{dir}");
        assert!(s.contact([1.0, 0.0], 0.17).is_some(), "inside the box");
        assert!(s.contact([0.5, 0.0], 0.17).is_none());
        assert_eq!(s.between([0.0, 0.0], [2.0, 0.0]).boxes, 1);
    }

    #[test]
    fn rays_march_through_an_occupancy_map() {
        let g = GridGeometry { resolution: 0.1, width: 50, height: 50, origin_x: -2.5, origin_y: -2.5 };
        let mut map = OccupancyMap::unknown(g);
        map.cells.iter_mut().for_each(|c| *c = 0);
        for row in 0..50 {
            map.cells[g.index(40, row)] = 100; // a wall from x = 1.5 to 1.6
        }
        let w = World { map: Some(map), ..world("") };
        let s = Scene::new(&w);
        let hit = s.cast([0.0, 0.0], 0.0, 5.0).unwrap();
        assert!((hit.range - 1.5).abs() < 1e-9, "{hit:?}");
        let hit = s.cast([0.0, 0.0], 0.5, 5.0).unwrap();
        assert!((hit.range - 1.5 / 0.5f64.cos()).abs() < 0.1 / 0.5f64.cos() + 1e-9, "{hit:?}");
        assert!(s.cast([0.0, 0.0], std::f64::consts::PI, 5.0).is_none());
        assert!(s.contact([1.4, 0.0], 0.17).is_some());
        assert!(s.contact([1.0, 0.0], 0.17).is_none());
        assert_eq!(s.between([0.0, 0.0], [2.3, 0.0]).walls, 1);
    }
}
