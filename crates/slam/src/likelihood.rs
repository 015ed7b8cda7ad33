//! A likelihood field: for each cell, how likely a laser endpoint is there, `exp(−d²/2σ²)`
//! of the distance `d` to the nearest map point; sampled bilinearly with its gradient.

use rfidbot_gridmap::{CellLocator, GridGeometry, floor_index};

use crate::faces::{Ray, face_bit};

/// A line segment's two ends, world frame: a ray or a stretch of wall known to be seen.
pub type Segment = ([f64; 2], [f64; 2]);

/// What a map's scans saw: `rays` (beams, and the walls between their ends), seen from any
/// side, and `shadows`, each from a wall's face along its normal away from the laser that saw
/// it (the space behind the face), seen only through the face (see [`crate::faces`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Seen {
    pub rays: Vec<Segment>,
    pub shadows: Vec<Shadow>,
}

/// A shadow: the segment it covers, and the normal of the face it is seen through (away from
/// the laser that saw the face; any length).
pub type Shadow = (Segment, [f64; 2]);

/// The value of a cell the map cannot vouch for (scores skip it).
const UNKNOWN: f32 = -1.0;

/// The field.
#[derive(Clone, Debug)]
pub struct LikelihoodField {
    /// Where it lies.
    pub geometry: GridGeometry,
    values: Vec<f32>,
    /// Per cell, the bits of the faces through which alone it was seen ([`crate::faces`]);
    /// none for a cell a ray crossed. Empty when no cell has any.
    faces: Vec<u32>,
    unknown: f32,
    /// `1 / 2σ²`, per square metre.
    k: f64,
    /// How far a point's influence reaches, metres.
    reach: f64,
    /// [`vouched`](Self::vouched) tabulated.
    vouching: Vouching,
    /// See [`score_scale`](Self::score_scale).
    score_scale: f64,
    /// The grid the field would cover uncropped, and where this one's first column and row
    /// lie on it (see [`cropped`](Self::cropped)): rays are walked on it.
    extent: CellLocator,
    offset: (usize, usize),
    /// Where on the robot the scans it scores were seen from: a point is scored along its ray
    /// from there ([`with_laser`](Self::with_laser)).
    laser: [f64; 2],
    /// Whether rays pass through faces by [`Ray::strict`] ([`with_strict_faces`](Self::with_strict_faces)).
    strict_faces: bool,
}

/// A world-frame rectangle, metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds {
    pub min: [f64; 2],
    pub max: [f64; 2],
}

impl Bounds {
    /// The smallest holding every finite point of `points` (`None` when there is none).
    pub fn of(points: impl IntoIterator<Item = [f64; 2]>) -> Option<Bounds> {
        let mut out: Option<Bounds> = None;
        for p in points.into_iter().filter(|p| p[0].is_finite() && p[1].is_finite()) {
            let b = out.get_or_insert(Bounds { min: p, max: p });
            b.min = [b.min[0].min(p[0]), b.min[1].min(p[1])];
            b.max = [b.max[0].max(p[0]), b.max[1].max(p[1])];
        }
        out
    }

    /// Grown by `margin` on every side.
    pub fn grown(self, margin: f64) -> Bounds {
        Bounds {
            min: [self.min[0] - margin, self.min[1] - margin],
            max: [self.max[0] + margin, self.max[1] + margin],
        }
    }
}

/// The cell size and spread that match scores are measured against (the mapper's defaults).
const REFERENCE: (f64, f64) = (0.05, 0.07);

/// The mean value a perfectly placed scan scores, looked up at the nearest cell: a point on a
/// wall lies anywhere in its cell, up to half a cell from the centre whose value it gets, so
/// the mean of `exp(−d²/2σ²)` over a cell (0.96 for 5 cm cells and σ = 7 cm; 0.84 for 10 cm).
fn perfect_score(resolution: f64, sigma: f64) -> f64 {
    // Simpson's rule over half a cell, in each direction alike.
    let h = resolution / 2.0;
    let n = 64;
    let f = |u: f64| (-(u * u) / (2.0 * sigma * sigma)).exp();
    let mut sum = f(0.0) + f(h);
    for i in 1..n {
        sum += f(h * i as f64 / n as f64) * if i % 2 == 1 { 4.0 } else { 2.0 };
    }
    let mean = sum / (3.0 * n as f64);
    mean * mean
}

/// Which values the map vouches for, by the distance to unseen space (chamfer steps up to
/// the cap): the least positive value vouched for, and whether zero is. The nearest map
/// point's distance falls as the value rises, so each is one threshold; looked up, not
/// worked out (a logarithm and a root) for every cell.
#[derive(Clone, Debug, Default)]
struct Vouching {
    least: Vec<f32>,
    zero: Vec<bool>,
}

impl LikelihoodField {
    /// The field of `points` (world frame) with spread `sigma` (metres), over their bounding box
    /// plus `margin`.
    pub fn new(points: &[[f64; 2]], resolution: f64, sigma: f64, margin: f64) -> LikelihoodField {
        Self::with_distances(points, resolution, sigma, margin).0
    }

    /// [`new`](Self::new), only the part of it about `keep` (the cells some way around it
    /// too): every cell within `keep` holds what the whole field holds there, and so does it
    /// once [`with_unknown`](Self::with_unknown) has marked unknown space, the same rays
    /// marking it (a ray is walked on the whole field's grid and left out when an end is off
    /// it). Its coarse cells ([`max_pooled`](Self::max_pooled) by up to 4) about `keep` are
    /// the whole field's too. Beyond the crop the field is unknown, as beyond the whole
    /// field: a field to match a scan against needs to hold only where the scan can land.
    pub fn cropped(
        points: &[[f64; 2]],
        resolution: f64,
        sigma: f64,
        margin: f64,
        keep: Bounds,
    ) -> LikelihoodField {
        Self::build(points, resolution, sigma, margin, Some(keep)).0
    }

    /// [`new`](Self::new), and the squared distance from each cell's centre to the nearest
    /// point (infinite beyond the field's reach).
    pub(crate) fn with_distances(
        points: &[[f64; 2]],
        resolution: f64,
        sigma: f64,
        margin: f64,
    ) -> (LikelihoodField, Vec<f64>) {
        Self::build(points, resolution, sigma, margin, None)
    }

    /// The field (over the part of it about `keep`, if given), and its squared distances.
    fn build(
        points: &[[f64; 2]],
        resolution: f64,
        sigma: f64,
        margin: f64,
        keep: Option<Bounds>,
    ) -> (LikelihoodField, Vec<f64>) {
        let finite = |p: &&[f64; 2]| p[0].is_finite() && p[1].is_finite();
        let b = Bounds::of(points.iter().copied()).unwrap_or(Bounds { min: [0.0; 2], max: [0.0; 2] });
        let origin_x = ((b.min[0] - margin) / resolution).floor() * resolution;
        let origin_y = ((b.min[1] - margin) / resolution).floor() * resolution;
        let width = (((b.max[0] + margin) - origin_x) / resolution).ceil() as usize + 1;
        let height = (((b.max[1] + margin) - origin_y) / resolution).ceil() as usize + 1;
        let extent = GridGeometry { resolution, width, height, origin_x, origin_y };
        let reach = (3.0 * sigma / resolution).ceil() as i64;
        let k = 1.0 / (2.0 * sigma * sigma);
        let mut field = LikelihoodField {
            geometry: extent,
            values: Vec::new(),
            faces: Vec::new(),
            unknown: 0.0,
            k,
            reach: reach as f64 * resolution,
            vouching: Vouching::default(),
            score_scale: perfect_score(REFERENCE.0, REFERENCE.1) / perfect_score(resolution, sigma),
            extent: CellLocator::new(extent),
            offset: (0, 0),
            laser: [0.0, 0.0],
            strict_faces: false,
        };
        if let Some(keep) = keep {
            (field.geometry, field.offset) = field.crop(keep);
        }
        field.vouching = field.tabulate_vouching();
        let geometry = field.geometry;
        let (width, height) = (geometry.width, geometry.height);
        // Distance to the nearest point, by brushing each point's neighbourhood.
        let mut d2 = vec![f64::INFINITY; width * height];
        let near = field.near(field.reach + resolution);
        let reaches = |p: &&[f64; 2]| {
            p[0] >= near.min[0] && p[0] <= near.max[0] && p[1] >= near.min[1] && p[1] <= near.max[1]
        };
        for p in points.iter().filter(finite).filter(reaches) {
            field.brush_telling::<false>(&mut d2, *p, |_| {});
        }
        let values = d2.iter().map(|&d| field.value_at(d)).collect();
        (LikelihoodField { values, ..field }, d2)
    }

    /// The part of the whole grid (`self.extent`) that [`cropped`](Self::cropped) keeps about
    /// `keep`, and its first column and row on the whole grid: `keep`'s cells and the cells
    /// that decide their values and marks (the distance to unseen space looks as far as its
    /// cap), the edges on multiples of 4 cells from the whole grid's so that coarse cells are
    /// the same blocks of fine ones, and one coarse cell more.
    fn crop(&self, keep: Bounds) -> (GridGeometry, (usize, usize)) {
        let e = self.extent.geometry();
        let pad = i64::from(self.unseen_cap() / crate::distance::STEP) + 4;
        let column = |x: f64| floor_index((x - e.origin_x) / e.resolution);
        let row = |y: f64| floor_index((y - e.origin_y) / e.resolution);
        // (Saturating: a part to keep far off the grid, or not a number, is clamped onto it.)
        let down = |v: i64, n: usize| (v.saturating_sub(pad).div_euclid(4) * 4).clamp(0, n as i64) as usize;
        let up = |v: i64, n: usize| {
            (v.saturating_add(pad + 4).div_euclid(4).saturating_mul(4)).clamp(0, n as i64) as usize
        };
        let (x0, x1) = (down(column(keep.min[0]), e.width), up(column(keep.max[0]), e.width));
        let (y0, y1) = (down(row(keep.min[1]), e.height), up(row(keep.max[1]), e.height));
        let (x1, y1) = (x1.max(x0 + 1).min(e.width), y1.max(y0 + 1).min(e.height));
        let (x0, y0) = (x0.min(x1 - 1), y0.min(y1 - 1));
        let g = GridGeometry {
            resolution: e.resolution,
            width: x1 - x0,
            height: y1 - y0,
            origin_x: e.origin_x + x0 as f64 * e.resolution,
            origin_y: e.origin_y + y0 as f64 * e.resolution,
        };
        (g, (x0, y0))
    }

    /// The grid's rectangle in the world, grown by `margin`.
    fn near(&self, margin: f64) -> Bounds {
        let g = &self.geometry;
        let far = [g.origin_x + g.width as f64 * g.resolution, g.origin_y + g.height as f64 * g.resolution];
        Bounds { min: [g.origin_x, g.origin_y], max: far }.grown(margin)
    }

    /// The cells within reach of `p` whose squared distance `p` shortens, shortened;
    /// `changed` is told each one's index.
    pub(crate) fn brush(&self, d2: &mut [f64], p: [f64; 2], changed: impl FnMut(usize)) {
        self.brush_telling::<true>(d2, p, changed);
    }

    /// [`brush`](Self::brush), telling the changed cells only if `TELL` (without, a row is
    /// a minimum the compiler can take several cells at a time).
    fn brush_telling<const TELL: bool>(&self, d2: &mut [f64], p: [f64; 2], mut changed: impl FnMut(usize)) {
        let g = &self.geometry;
        let reach = self.reach_cells();
        let cx = floor_index((p[0] - g.origin_x) / g.resolution);
        let cy = floor_index((p[1] - g.origin_y) / g.resolution);
        let (x0, x1) = (cx.saturating_sub(reach).max(0), cx.saturating_add(reach).min(g.width as i64 - 1));
        let (y0, y1) = (cy.saturating_sub(reach).max(0), cy.saturating_add(reach).min(g.height as i64 - 1));
        if x0 > x1 || y0 > y1 {
            return;
        }
        // Squared offsets of the columns' and rows' centres, each worked out once.
        let n = (x1 - x0 + 1) as usize;
        let (mut near, mut far) = ([0.0f64; 64], Vec::new());
        let columns: &mut [f64] = if n <= near.len() {
            &mut near[..n]
        } else {
            far.resize(n, 0.0);
            &mut far
        };
        for (i, c) in columns.iter_mut().enumerate() {
            *c = (g.center_of(x0 as usize + i, 0).0 - p[0]).powi(2);
        }
        for y in y0..=y1 {
            let dy2 = (g.center_of(0, y as usize).1 - p[1]).powi(2);
            let row = y as usize * g.width + x0 as usize;
            let cells = &mut d2[row..row + n];
            if TELL {
                for (i, (d, dx2)) in cells.iter_mut().zip(&*columns).enumerate() {
                    let dd = dx2 + dy2;
                    if dd < *d {
                        *d = dd;
                        changed(row + i);
                    }
                }
            } else {
                for (d, dx2) in cells.iter_mut().zip(&*columns) {
                    let dd = dx2 + dy2;
                    *d = if dd < *d { dd } else { *d };
                }
            }
        }
    }

    /// How far a point's influence reaches, in cells.
    pub(crate) fn reach_cells(&self) -> i64 {
        (self.reach / self.geometry.resolution).round() as i64
    }

    /// A cell's value (before unknown space is marked) from its squared distance to the
    /// nearest point.
    pub(crate) fn value_at(&self, d2: f64) -> f32 {
        if d2.is_finite() { (-(d2 * self.k)).exp() as f32 } else { 0.0 }
    }

    /// The value at cell `(x, y)` (the unknown value off the grid).
    pub fn cell(&self, x: i64, y: i64) -> f32 {
        if x < 0 || y < 0 || x >= self.geometry.width as i64 || y >= self.geometry.height as i64 {
            self.unknown
        } else {
            self.values[y as usize * self.geometry.width + x as usize]
        }
    }

    /// Marks as unknown (a negative value, which scores skip) every cell whose value the map
    /// cannot vouch for: cells no beam crossed, and cells an unseen cell lies nearer to than
    /// the nearest map point (an obstacle there would raise the value). Past the end of a
    /// wall the field fades only because the map ends; a scan matched against that fade is
    /// pulled back towards where the map is (along a corridor, every scan a little: the map
    /// shrinks). `rays` are segments known to be seen: the beams of the map's scans (laser
    /// position, end) and the walls between their ends.
    pub fn with_unknown(self, rays: &[Segment]) -> LikelihoodField {
        self.with_unknown_mask(rays, &[]).0
    }

    /// [`with_unknown`](Self::with_unknown) with the shadows behind the walls seen too, each
    /// cell seen only through shadows scored only by rays through their faces.
    pub fn with_seen(self, seen: &Seen) -> LikelihoodField {
        self.with_unknown_mask(&seen.rays, &seen.shadows).0
    }

    /// [`with_seen`](Self::with_seen), which cells the rays and shadows saw, and each cell's
    /// distance to unseen space (chamfer steps, capped at [`unseen_cap`](Self::unseen_cap)).
    pub(crate) fn with_unknown_mask(
        mut self,
        rays: &[Segment],
        shadows: &[Shadow],
    ) -> (LikelihoodField, Vec<bool>, Vec<u32>) {
        let g = self.geometry;
        let mut seen = vec![false; g.len()];
        let mut faces = if shadows.is_empty() { Vec::new() } else { vec![0u32; g.len()] };
        // A segment that passes a cropped grid by marks nothing on it (and on the whole grid
        // each marks cells only if both its ends are on it).
        let near = self.near(g.resolution);
        let whole = self.whole();
        let crossing = |(a, b): &&Segment| {
            let (lo, hi) = ([a[0].min(b[0]), a[1].min(b[1])], [a[0].max(b[0]), a[1].max(b[1])]);
            whole
                || (hi[0] >= near.min[0]
                    && lo[0] <= near.max[0]
                    && hi[1] >= near.min[1]
                    && lo[1] <= near.max[1])
        };
        self.walk(rays.iter().filter(crossing).map(|r| (r, ())), |(), i| seen[i] = true);
        // A shadow's cell keeps its face's bit, unless a ray crossed it.
        let shadows = shadows.iter().filter(|s| crossing(&&s.0)).map(|(s, n)| (s, face_bit(n[0], n[1])));
        self.walk(shadows, |bit, i| {
            if !seen[i] || faces[i] != 0 {
                faces[i] |= bit;
                seen[i] = true;
            }
        });
        let unseen: Vec<bool> = seen.iter().map(|s| !s).collect();
        let to_unseen = crate::distance::chamfer(&unseen, g.width, g.height, self.unseen_cap());
        let mut values = std::mem::take(&mut self.values);
        for ((v, s), du) in values.iter_mut().zip(&seen).zip(&to_unseen) {
            *v = self.vouched(*v, *s, *du);
        }
        self.values = values;
        self.faces = faces;
        self.unknown = UNKNOWN;
        (self, seen, to_unseen)
    }

    /// Whether the field is the whole grid its rays are located on, not a part of it
    /// ([`cropped`](Self::cropped)'s).
    fn whole(&self) -> bool {
        let e = self.extent.geometry();
        (self.geometry.width, self.geometry.height) == (e.width, e.height)
    }

    /// Visits the cells each of `segments` marks seen: those it crosses, and its far end's four
    /// neighbours (the wall's surface on both sides of a hit), telling `visit` the segment's
    /// tag and the cell's index (a cell as often as it is marked); a segment with an end off
    /// the grid its rays are located on marks nothing.
    pub(crate) fn walk<'a, T: Copy>(
        &self,
        segments: impl IntoIterator<Item = (&'a Segment, T)>,
        mut visit: impl FnMut(T, usize),
    ) {
        let (g, located) = (self.geometry, &self.extent);
        let whole = self.whole();
        let (ox, oy) = self.offset;
        let (columns, rows) = (ox..ox + g.width, oy..oy + g.height);
        // The beams of a scan share their start: its cell is looked up once.
        let mut start = ([f64::NAN; 2], None);
        for ((a, b), tag) in segments {
            if a.map(f64::to_bits) != start.0.map(f64::to_bits) {
                start = (*a, located.cell_of(a[0], a[1]));
            }
            let (Some((x0, y0)), Some((x1, y1))) = (start.1, located.cell_of(b[0], b[1])) else {
                continue;
            };
            let mut mark = |i: usize| visit(tag, i);
            if whole {
                crate::raster::line_indices(x0, y0, x1, y1, g.width, &mut mark);
            } else {
                crate::raster::line_indices_in((x0, y0), (x1, y1), columns.clone(), rows.clone(), &mut mark);
            }
            // The wall's surface on both sides of the hit (a cell of the whole grid, on this one).
            let (x, y) = (x1 as i64 - ox as i64, y1 as i64 - oy as i64);
            let (w, h) = (g.width as i64, g.height as i64);
            if x >= 1 && y >= 1 && x + 1 < w && y + 1 < h {
                let i = (y * w + x) as usize;
                for j in [i - 1, i + 1, i - g.width, i + g.width] {
                    mark(j);
                }
            } else {
                for (x, y) in [(x - 1, y), (x + 1, y), (x, y - 1), (x, y + 1)] {
                    if x >= 0 && y >= 0 && x < w && y < h {
                        mark((y * w + x) as usize);
                    }
                }
            }
        }
    }

    /// The field for scans whose laser sits at `laser` (x, y) on the robot: their points are
    /// scored along their rays from there, which decides the faces a ray passes through
    /// ([`nearest_seen`](Self::nearest_seen)). (From the robot's centre instead, a point seen
    /// 120° off the heading 1 m away by a laser 0.13 m ahead lies 6° off its ray.)
    pub fn with_laser(mut self, laser: [f64; 2]) -> LikelihoodField {
        self.laser = laser;
        self
    }

    /// The field with rays passing through faces by [`Ray::strict`]: never past a quarter
    /// turn of a face's normal. For the local map a scan is refined against, where a wall's
    /// near face scored against its far face pulls every match back (on office-grid every 3 s
    /// with perfect odometry, the backward pull at the true pose was a quarter less); not for
    /// a loop closure's, whose checks count the grazing readings the strict rule leaves out
    /// (docs/BENCHMARKS.md).
    pub fn with_strict_faces(mut self) -> LikelihoodField {
        self.strict_faces = true;
        self
    }

    /// The ray in world direction `ray`, passing through faces as this field has them.
    fn ray(&self, ray: [f64; 2]) -> Ray {
        if self.strict_faces { Ray::strict(ray[0], ray[1]) } else { Ray::new(ray[0], ray[1]) }
    }

    /// Where on the robot the scans it scores were seen from ([`with_laser`](Self::with_laser)).
    pub fn laser(&self) -> [f64; 2] {
        self.laser
    }

    /// Whether some cell was seen only through shadows ([`crate::faces`]).
    pub fn has_faces(&self) -> bool {
        !self.faces.is_empty()
    }

    /// Cell `(x, y)`'s face bits (none off the grid).
    pub(crate) fn face_bits(&self, x: i64, y: i64) -> u32 {
        let g = &self.geometry;
        let on = x >= 0 && y >= 0 && x < g.width as i64 && y < g.height as i64;
        if on && !self.faces.is_empty() { self.faces[y as usize * g.width + x as usize] } else { 0 }
    }

    /// Each cell's face bits, to change: allocated (none) if there were none.
    pub(crate) fn faces_mut(&mut self) -> &mut Vec<u32> {
        if self.faces.is_empty() {
            self.faces = vec![0; self.geometry.len()];
        }
        &mut self.faces
    }

    /// The cap of the distance to unseen space, in [`crate::distance::STEP`]s: as far as
    /// an unseen cell can matter.
    pub(crate) fn unseen_cap(&self) -> u32 {
        ((self.reach / self.geometry.resolution).ceil() as u32 + 2) * crate::distance::STEP
    }

    /// A cell's value `v` as the map can vouch for it: unknown unless the cell was seen and
    /// no unseen cell (`du` steps away; a point in it may lie half a cell nearer than its
    /// centre) is nearer than the nearest map point.
    pub(crate) fn vouched(&self, v: f32, seen: bool, du: u32) -> f32 {
        if !seen {
            return UNKNOWN;
        }
        let t = &self.vouching;
        match t.least.get(du as usize) {
            Some(&least) if v > 0.0 && v <= 1.0 => {
                if v >= least {
                    v
                } else {
                    UNKNOWN
                }
            }
            Some(_) if v == 0.0 => {
                if t.zero[du as usize] {
                    v
                } else {
                    UNKNOWN
                }
            }
            _ => self.vouched_exactly(v, seen, du),
        }
    }

    /// [`vouched`](Self::vouched), worked out.
    fn vouched_exactly(&self, v: f32, seen: bool, du: u32) -> f32 {
        let res = self.geometry.resolution;
        let du = (f64::from(du) / f64::from(crate::distance::STEP) - 0.5) * res;
        let d = if v > 0.0 { (-f64::from(v).ln() / self.k).sqrt() } else { self.reach };
        if !seen || du < d { UNKNOWN } else { v }
    }

    /// The thresholds of [`Vouching`], each found by bisecting the positive values (ordered as
    /// their bits) with [`vouched_exactly`](Self::vouched_exactly) itself.
    fn tabulate_vouching(&self) -> Vouching {
        let ok = |v: f32, du: u32| self.vouched_exactly(v, true, du) >= 0.0;
        let one = 1.0f32.to_bits();
        let mut out = Vouching::default();
        for du in 0..=self.unseen_cap() {
            out.zero.push(ok(0.0, du));
            // The least positive value vouched for; above 1 (no value is) when 1 is not.
            let least = if !ok(1.0, du) {
                f32::INFINITY
            } else {
                let (mut lo, mut hi) = (1u32, one); // ok(hi); the answer is in lo..=hi
                while lo < hi {
                    let mid = lo + (hi - lo) / 2;
                    if ok(f32::from_bits(mid), du) { hi = mid } else { lo = mid + 1 }
                }
                f32::from_bits(lo)
            };
            out.least.push(least);
        }
        out
    }

    /// What match scores on this field are multiplied by, so that a perfect fit scores the same
    /// whatever the cell size and spread (the thresholds on scores, the loop-closure score
    /// among them, are set at 5 cm cells and σ = 7 cm, where it is exactly 1): against 10 cm
    /// cells a right match scores about a tenth less, and a recovery's right heading had
    /// fallen under the 0.8 it asks for.
    pub fn score_scale(&self) -> f64 {
        self.score_scale
    }

    /// What [`cell`](Self::cell) gives off the grid.
    pub(crate) fn off_grid(&self) -> f32 {
        self.unknown
    }

    /// The values, row by row (row 0 at the bottom).
    pub(crate) fn values(&self) -> &[f32] {
        &self.values
    }

    /// The values, row by row (row 0 at the bottom), to change.
    pub(crate) fn values_mut(&mut self) -> &mut [f32] {
        &mut self.values
    }

    /// The value nearest a world point.
    pub fn nearest(&self, x: f64, y: f64) -> f32 {
        let g = &self.geometry;
        self.cell(floor_index((x - g.origin_x) / g.resolution), floor_index((y - g.origin_y) / g.resolution))
    }

    /// [`nearest`](Self::nearest) for a point at the end of a ray in direction `ray` (world
    /// frame, any length): unknown in a cell seen only through shadows of faces the ray does
    /// not pass through.
    pub fn nearest_seen(&self, x: f64, y: f64, ray: [f64; 2]) -> f32 {
        let g = &self.geometry;
        let (cx, cy) =
            (floor_index((x - g.origin_x) / g.resolution), floor_index((y - g.origin_y) / g.resolution));
        let v = self.cell(cx, cy);
        if v < 0.0 || self.faces.is_empty() {
            return v;
        }
        if self.ray(ray).scores(self.face_bits(cx, cy)) { v } else { UNKNOWN }
    }

    /// The bilinearly interpolated value and its gradient (per metre) at a world point; `None`
    /// where a neighbouring cell is unknown.
    pub fn sample_known(&self, x: f64, y: f64) -> Option<(f64, f64, f64)> {
        let (corners, _, tx, ty) = self.corners::<false>(x, y);
        corners.iter().all(|&v| v >= 0.0).then(|| self.interpolate(corners, tx, ty))
    }

    /// [`sample_known`](Self::sample_known) for a point at the end of a ray in direction `ray`
    /// (world frame, any length): `None` too where a neighbouring cell was seen only through
    /// shadows of faces the ray does not pass through.
    pub fn sample_seen(&self, x: f64, y: f64, ray: [f64; 2]) -> Option<(f64, f64, f64)> {
        let (corners, faces, tx, ty) = self.corners::<true>(x, y);
        if !corners.iter().all(|&v| v >= 0.0) {
            return None;
        }
        if faces != [0; 4] {
            let r = self.ray(ray);
            if !faces.iter().all(|&f| r.scores(f)) {
                return None;
            }
        }
        Some(self.interpolate(corners, tx, ty))
    }

    /// The bilinearly interpolated value and its gradient (per metre) at a world point.
    pub fn sample(&self, x: f64, y: f64) -> (f64, f64, f64) {
        let (corners, _, tx, ty) = self.corners::<false>(x, y);
        self.interpolate(corners, tx, ty)
    }

    /// The four cells about a world point (as `cell` gives them: lower left, lower right,
    /// upper left, upper right), their face bits if `FACES` (none off the grid; all none if
    /// not), and the point's fractions of the way across them.
    fn corners<const FACES: bool>(&self, x: f64, y: f64) -> ([f32; 4], [u32; 4], f64, f64) {
        let g = &self.geometry;
        let fx = (x - g.origin_x) / g.resolution - 0.5;
        let fy = (y - g.origin_y) / g.resolution - 0.5;
        let with_faces = FACES && !self.faces.is_empty();
        // All four on the grid exactly when 0 ≤ ⌊f⌋ and ⌊f⌋ + 1 < width, that is when
        // 0 ≤ f < width − 1 (NaN fails both), where ⌊f⌋ is f truncated.
        if fx >= 0.0
            && fy >= 0.0
            && fx < g.width.saturating_sub(1) as f64
            && fy < g.height.saturating_sub(1) as f64
        {
            let (x0, y0) = (fx as usize, fy as usize);
            let i = y0 * g.width + x0;
            let v = &self.values;
            let corners = [v[i], v[i + 1], v[i + g.width], v[i + g.width + 1]];
            let faces = if with_faces {
                let f = &self.faces;
                [f[i], f[i + 1], f[i + g.width], f[i + g.width + 1]]
            } else {
                [0; 4]
            };
            return (corners, faces, fx - x0 as f64, fy - y0 as f64);
        }
        let (x0, y0) = (floor_index(fx), floor_index(fy));
        let at = [(x0, y0), (x0 + 1, y0), (x0, y0 + 1), (x0 + 1, y0 + 1)];
        let corners = at.map(|(x, y)| self.cell(x, y));
        let faces = if with_faces { at.map(|(x, y)| self.face_bits(x, y)) } else { [0; 4] };
        (corners, faces, fx - x0 as f64, fy - y0 as f64)
    }

    fn interpolate(&self, [v00, v10, v01, v11]: [f32; 4], tx: f64, ty: f64) -> (f64, f64, f64) {
        let (v00, v10, v01, v11) = (f64::from(v00), f64::from(v10), f64::from(v01), f64::from(v11));
        let res = self.geometry.resolution;
        let v = v00 * (1.0 - tx) * (1.0 - ty) + v10 * tx * (1.0 - ty) + v01 * (1.0 - tx) * ty + v11 * tx * ty;
        let dx = ((v10 - v00) * (1.0 - ty) + (v11 - v01) * ty) / res;
        let dy = ((v01 - v00) * (1.0 - tx) + (v11 - v10) * tx) / res;
        (v, dx, dy)
    }

    /// A coarser field whose cells hold the maximum of `factor × factor` cells of this one (an
    /// upper bound, for the coarse search).
    pub fn max_pooled(&self, factor: usize) -> LikelihoodField {
        let g = self.geometry;
        let w = g.width.div_ceil(factor);
        let h = g.height.div_ceil(factor);
        let mut values = vec![0f32; w * h];
        for (y, row) in self.values.chunks_exact(g.width).enumerate() {
            let out = &mut values[(y / factor) * w..(y / factor + 1) * w];
            for (o, cells) in out.iter_mut().zip(row.chunks(factor)) {
                for &v in cells {
                    if v > *o {
                        *o = v;
                    }
                }
            }
        }
        let geometry = GridGeometry {
            resolution: g.resolution * factor as f64,
            width: w,
            height: h,
            origin_x: g.origin_x,
            origin_y: g.origin_y,
        };
        // Unknown counts as nothing in the coarse sums, off the grid too.
        LikelihoodField {
            geometry,
            values,
            faces: Vec::new(),
            unknown: 0.0,
            k: self.k,
            reach: self.reach,
            vouching: Vouching::default(),
            score_scale: self.score_scale,
            extent: CellLocator::new(geometry),
            offset: (0, 0),
            laser: self.laser,
            strict_faces: self.strict_faces,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    proptest::proptest! {
        /// Sampling inside the grid reads the same four cells, to the bit, as `cell` does at
        /// its edges and beyond.
        #[test]
        fn sampling_reads_the_cells_about_the_point(x in -1.5f64..1.5, y in -1.5f64..1.5) {
            let walls = [[0.0, 0.0], [0.5, 0.3], [-0.4, 0.6]];
            let rays: Vec<Segment> = walls.iter().map(|&w| ([0.1, -0.2], w)).collect();
            let f = LikelihoodField::new(&walls, 0.05, 0.07, 0.5).with_unknown(&rays);
            let g = f.geometry;
            let fx = (x - g.origin_x) / g.resolution - 0.5;
            let fy = (y - g.origin_y) / g.resolution - 0.5;
            let (x0, y0) = (floor_index(fx), floor_index(fy));
            let corners = [f.cell(x0, y0), f.cell(x0 + 1, y0), f.cell(x0, y0 + 1), f.cell(x0 + 1, y0 + 1)];
            let expected = f.interpolate(corners, fx - x0 as f64, fy - y0 as f64);
            let bits = |(a, b, c): (f64, f64, f64)| (a.to_bits(), b.to_bits(), c.to_bits());
            proptest::prop_assert_eq!(bits(f.sample(x, y)), bits(expected));
            let known = corners.iter().all(|&v| v >= 0.0);
            proptest::prop_assert_eq!(f.sample_known(x, y).map(bits), known.then(|| bits(expected)));
        }

        /// A cropped field holds the whole field's values, unknown marks and coarse cells
        /// over what it was asked to keep, wherever that lies (partly off the field too).
        #[test]
        fn a_cropped_field_is_the_whole_field_where_it_keeps(
            clutter in proptest::collection::vec((-3.0f64..3.0, -3.0f64..3.0), 0..40),
            radius in 0.5f64..3.0,
            laser in (-0.4f64..0.4, -0.4f64..0.4),
            corner in (-5.0f64..4.0, -5.0f64..4.0),
            size in (0.0f64..3.0, 0.0f64..3.0),
        ) {
            // A round room, densely seen from inside (its walls every 2 cm), and some clutter.
            let n = (std::f64::consts::TAU * radius / 0.02) as usize;
            let mut walls: Vec<[f64; 2]> = (0..n)
                .map(|i| i as f64 * std::f64::consts::TAU / n as f64)
                .map(|a| [radius * a.cos(), radius * a.sin()])
                .collect();
            walls.extend(clutter.iter().map(|&(x, y)| [x, y]));
            let mut rays: Vec<Segment> = walls.iter().map(|&w| ([laser.0, laser.1], w)).collect();
            rays.push(([laser.0, laser.1], [laser.0 + 40.0, laser.1])); // its end is off the field
            let keep = Bounds { min: [corner.0, corner.1], max: [corner.0 + size.0, corner.1 + size.1] };
            let whole = LikelihoodField::new(&walls, 0.05, 0.07, 0.5).with_unknown(&rays);
            let part = LikelihoodField::cropped(&walls, 0.05, 0.07, 0.5, keep).with_unknown(&rays);
            proptest::prop_assert_eq!(part.extent.geometry(), whole.geometry);
            let (g, (ox, oy)) = (part.geometry, part.offset);
            proptest::prop_assert!(g.width <= whole.geometry.width && g.height <= whole.geometry.height);
            // Whether cell (x, y) of `field` overlaps the part kept.
            let kept = |field: &LikelihoodField, x: usize, y: usize| {
                let r = field.geometry.resolution;
                let (x0, y0) = (field.geometry.origin_x + x as f64 * r, field.geometry.origin_y + y as f64 * r);
                x0 + r > keep.min[0] && x0 < keep.max[0] && y0 + r > keep.min[1] && y0 < keep.max[1]
            };
            let mut compared = 0;
            for y in 0..g.height {
                for x in 0..g.width {
                    if !kept(&part, x, y) {
                        continue;
                    }
                    let (a, b) = (part.cell(x as i64, y as i64), whole.cell((x + ox) as i64, (y + oy) as i64));
                    proptest::prop_assert!((a - b).abs() < 1e-6 && (a < 0.0) == (b < 0.0), "{x} {y}: {a} {b}");
                    compared += 1;
                }
            }
            let (cp, cw) = (part.max_pooled(4), whole.max_pooled(4));
            for y in 0..cp.geometry.height {
                for x in 0..cp.geometry.width {
                    if kept(&cp, x, y) {
                        let (a, b) = (cp.cell(x as i64, y as i64), cw.cell((x + ox / 4) as i64, (y + oy / 4) as i64));
                        proptest::prop_assert!((a - b).abs() < 1e-6, "coarse {x} {y}: {a} {b}");
                    }
                }
            }
            // Unless the part to keep is off the field altogether, some of it was compared.
            let on = |lo: f64, hi: f64, o: f64, n: usize| hi > o && lo < o + n as f64 * 0.05;
            let w = whole.geometry;
            if on(keep.min[0], keep.max[0], w.origin_x, w.width) && on(keep.min[1], keep.max[1], w.origin_y, w.height) {
                proptest::prop_assert!(compared > 0);
            }
        }

        /// The tabulated vouching is the worked-out one, value for value.
        #[test]
        fn vouching_looked_up_is_vouching_worked_out(
            sigma in 0.02f64..0.2,
            resolution in 0.01f64..0.1,
            v in proptest::prop_oneof![proptest::strategy::Strategy::prop_map(0.0f64..=1.0, |v| v as f32), proptest::num::f32::POSITIVE, proptest::strategy::Just(0.0)],
            du in 0u32..400,
        ) {
            let f = LikelihoodField::new(&[[0.0, 0.0]], resolution, sigma, 0.2);
            for seen in [false, true] {
                proptest::prop_assert_eq!(
                    f.vouched(v, seen, du).to_bits(),
                    f.vouched_exactly(v, seen, du).to_bits()
                );
            }
        }
    }

    #[test]
    fn a_part_to_keep_off_the_grid_or_not_a_number_is_clamped_onto_it() {
        let walls = [[0.0, 0.0], [1.0, 0.5]];
        let whole = LikelihoodField::new(&walls, 0.05, 0.07, 0.5);
        for (min, max) in [
            ([-1e300, -1e300], [1e300, 1e300]),
            ([f64::NAN, 0.0], [f64::NAN, 1.0]),
            ([1e6, 1e6], [1e6 + 1.0, 1e6 + 1.0]),
            ([f64::NEG_INFINITY, 0.0], [f64::INFINITY, 0.0]),
        ] {
            let part = LikelihoodField::cropped(&walls, 0.05, 0.07, 0.5, Bounds { min, max });
            let (g, w) = (part.geometry, whole.geometry);
            assert!(
                g.width >= 1 && g.height >= 1 && g.width <= w.width && g.height <= w.height,
                "{min:?} {max:?}: {g:?}"
            );
            let part = part.with_unknown(&[([0.5, 0.2], [0.0, 0.0])]);
            assert_eq!(part.values.len(), g.width * g.height);
        }
    }

    #[test]
    fn a_perfect_fit_scores_alike_at_every_resolution() {
        assert_eq!(LikelihoodField::new(&[[0.0, 0.0]], 0.05, 0.07, 0.2).score_scale(), 1.0);
        // A straight wall, and the scan's points on it (between the map's, half a cell apart).
        let wall: Vec<[f64; 2]> = (0..400).map(|i| [i as f64 * 0.01, 0.0123]).collect();
        let scan: Vec<[f64; 2]> = (0..97).map(|i| [0.3 + i as f64 * 0.0337, 0.0123]).collect();
        let scores: Vec<f64> = [0.025, 0.05, 0.1]
            .iter()
            .map(|&res| {
                let f = LikelihoodField::new(&wall, res, 0.07, 0.3);
                crate::matcher::score(&f, &scan, rfidbot_msgs::Pose2::default())
            })
            .collect();
        let raw_coarse = scores[2] / LikelihoodField::new(&wall, 0.1, 0.07, 0.3).score_scale();
        assert!(raw_coarse < 0.9 * scores[1], "unscaled, 10 cm cells score less: {raw_coarse} {scores:?}");
        for s in &scores {
            assert!((s - scores[1]).abs() < 0.03, "{scores:?}");
        }
    }

    #[test]
    fn peaks_at_points_and_falls_off() {
        let f = LikelihoodField::new(&[[1.0, 1.0]], 0.05, 0.1, 0.5);
        assert!(f.nearest(1.0, 1.0) > 0.85);
        assert!(f.nearest(1.1, 1.0) < f.nearest(1.0, 1.0) && f.nearest(1.1, 1.0) > 0.3);
        assert_eq!(f.nearest(1.5, 1.0), 0.0);
        let (_, gx, _) = f.sample(1.08, 1.0);
        assert!(gx < 0.0, "the gradient points back to the point");
        let coarse = f.max_pooled(4);
        assert!(coarse.nearest(1.0, 1.0) >= f.nearest(1.0, 1.0));
    }
}
