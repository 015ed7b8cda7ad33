//! The SLAM front end and back end together: scans in, optimised poses out.

use rfidbot_gridmap::floor_index;
use rfidbot_msgs::{LaserScan, Pose2, Time, normalize_angle};

use crate::calibration::OdometryCalibration;
use crate::graph::{Edge, diagonal, in_frame, optimize};
use crate::likelihood::{Bounds, LikelihoodField, Segment};
use crate::local_field::LocalField;
use crate::matcher::{Match, Window, correlative, coverage, hessian, refine, score, weak_prior};
use crate::odometry_noise::OdometryNoise;
use crate::uncertainty::{Adjacency, Drift, Uncertainty};

/// Options, with defaults that suit 2-D laser logs of buildings.
#[derive(Clone, Debug, PartialEq)]
pub struct MapperOptions {
    /// Cell size of the likelihood fields scans are matched on, metres (and of the points a
    /// scan keeps: one per cell). Not the written map's: [`crate::occupancy::render`] takes
    /// its own, so a finer or coarser map does not change how the scans are matched.
    pub resolution: f64,
    /// The laser's pose on the robot.
    pub laser: Pose2,
    /// Readings beyond this are not used, metres.
    pub max_range: f64,
    /// Readings within this fraction of the sensor's own maximum range are not used: near its
    /// limit a sensor returns only the readings its noise made short (the others are "no
    /// return"), so a wall seen there looks nearer than it is, and a scan matched against it
    /// is pushed on (approaching an end wall) or back (leaving one).
    pub range_margin: f64,
    /// Readings closer than this are not used (the robot itself), metres.
    pub min_range: f64,
    /// Scans in the local map a new scan is matched against: the latest key scans.
    pub local_scans: usize,
    /// Key scans are inserted into the local map as they come; once this many have been, it
    /// is built again from the latest [`local_scans`](Self::local_scans) (and whenever the
    /// graph moves): it holds the latest `local_scans` to `local_scans + local_rebuild`.
    pub local_rebuild: usize,
    /// A scan is a key scan (it joins the local map) when the robot has moved this far
    /// (metres) or turned this much (radians) since the last one: a motion filter, so that a
    /// dense log (10 scans a second) matches against a map spanning metres, not centimetres,
    /// and the map is rebuilt only when it changes.
    pub key_motion: Window,
    /// Learn the odometry's scale, turn scale and turn per metre where the scans measure the
    /// motion ([`crate::calibration`]), and predict with the corrected odometry.
    pub calibrate_odometry: bool,
    /// Refine each match against the odometry as surely as it has proved to predict where the
    /// scans measured the motion ([`crate::odometry_noise`]), not as the fixed noise model says
    /// (off by default: see docs/BENCHMARKS.md).
    pub learn_odometry_noise: bool,
    /// A local match scoring under this (0–1) is searched again over a wider window and
    /// [`recovery_turn`](Self::recovery_turn) either side; when that scores far better, and
    /// at least this, the odometry's heading for the interval is given up. So is a match whose
    /// heading is at the edge of its window (within a tenth of it), when the wider search
    /// scores at least this: however well it fits, the odometry erred past the window.
    pub recovery_score: f64,
    /// How far (radians) the recovery may turn a scan from its odometry's heading. A better
    /// fit beyond a quarter turn is likelier the scene's symmetry than the odometry's error:
    /// a corridor or a rectangular room looks the same turned half round, and a scan of new
    /// space (which fits the map poorly wherever it is) lies on the known half turned round.
    pub recovery_turn: f64,
    /// An interval whose odometry moved farther than this (metres) is not a robot's motion
    /// between two scans but a reset or a corrupt reading: it is taken as no motion.
    pub odometry_jump: f64,
    /// An interval whose odometry moved less than this (metres, radians) is matched by
    /// Gauss–Newton from the prediction alone (its error cannot have taken it out of the
    /// refinement's reach, about the field's spread); the correlative search runs only when
    /// that fits worse than [`recovery_score`](Self::recovery_score). A dense log's scans,
    /// centimetres apart, skip the search.
    pub quick_motion: Window,
    /// Local search window around the odometry prediction when the robot stood still; it
    /// widens with the interval's motion (odometry errs in proportion to it).
    pub window: Window,
    /// Spread of the likelihood field, metres.
    pub sigma: f64,
    /// Look for loop closures with scans within this distance, metres.
    pub loop_radius: f64,
    /// ... and at least this many scans back ...
    pub loop_min_gap: usize,
    /// ... and at least this far back along the path travelled, metres (a revisit, not the
    /// corridor just driven).
    pub loop_min_travel: f64,
    /// The widest search window of a loop closure: the window is three standard deviations
    /// of the candidate's pose relative to the scan's ([`crate::uncertainty`]), within this
    /// and [`loop_window_min`](Self::loop_window_min).
    pub loop_window: Window,
    /// The narrowest.
    pub loop_window_min: Window,
    /// When the graph's uncertainty is wider than [`loop_window`](Self::loop_window) (a long
    /// stretch of odometry alone: an open hall, a courtyard) and the search within it found
    /// nothing, the candidate is searched again in a window up to this wide. Such a closure
    /// is only taken when the next wide search, within
    /// [`loop_confirm_travel`](Self::loop_confirm_travel), finds one that moves the graph the
    /// same way: a wide window lets look-alikes in.
    pub loop_window_wide: Window,
    /// The travel (metres) within which a wide closure must be confirmed ...
    pub loop_confirm_travel: f64,
    /// ... by one whose correction, applied to its scan, agrees within this (metres, radians).
    pub loop_confirm_agreement: Window,
    /// The front end's drift, for the loop-closure window.
    pub drift: Drift,
    /// A loop closure is accepted when its match scores at least this (0–1).
    pub loop_score: f64,
    /// Key scans each side of a loop candidate that make its map, at most ...
    pub loop_map_scans: usize,
    /// ... spread over up to this much travel each side, metres.
    pub loop_map_travel: f64,
    /// A loop closure is rejected when the translations scoring nearly as well as its best
    /// spread wider than this (standard deviation, metres), or than a quarter of its window:
    /// the match is ambiguous.
    pub loop_max_spread: f64,
    /// ... or when its match's translational information in the weakest direction is less
    /// than this fraction of the strongest (a featureless corridor).
    pub loop_min_conditioning: f64,
    /// A loop closure that lies within this of where the graph already has the scan (its
    /// residual squared in its own standard deviations, χ²) joins the graph without
    /// optimising it at once: it would barely move, and a dense log's repeated pass closes
    /// dozens of such loops. The next closure that disagrees more, or the end, optimises
    /// with it.
    pub loop_settled: f64,
    /// Loop closures are searched for once per this much travel (metres; turning counts 0.2 m
    /// a radian).
    pub loop_search_every: f64,
    /// Consecutive readings closer than this are one wall in the map scans are matched
    /// against (metres): farther apart, a gap (a doorway, an edge in depth).
    pub wall_gap: f64,
    /// When the log ends, match key scans against the [`Submap`]s of the other passes
    /// through the same place ([`Mapper::finish`]): the closures the online search, one
    /// candidate at a time in a wide window while the map was still bent, did not find.
    pub final_closures: bool,
    /// The travel a submap spans, metres.
    pub submap_travel: f64,
    /// The search window of a final closure: narrow, the map is consistent by then.
    pub final_window: Window,
    /// When the graph is final, refine key scans against their neighbours' scans at the
    /// optimised poses ([`Mapper::finish`]): each was matched against a map of the scans
    /// before it only, as they were placed then. Off by default: it costs a field per key
    /// scan and round (two rounds: about twice the time) and gains on the Intel logs only; on
    /// dense logs, and sparse ones of corridors, neighbouring scans jitter (docs/BENCHMARKS.md).
    pub polish: bool,
    /// The neighbours each side a polished scan is refined against ...
    pub polish_neighbours: usize,
    /// ... at least this far apart along the path (metres), as are the scans polished (0:
    /// every key scan, its nearest neighbours); the others take the corrections of the
    /// polished scans about them.
    pub polish_spacing: f64,
    /// Rounds of the last pass: each refines against the neighbours where the round before
    /// left them.
    pub polish_rounds: usize,
}

impl Default for MapperOptions {
    fn default() -> Self {
        MapperOptions {
            resolution: 0.05,
            laser: Pose2::default(),
            max_range: 25.0,
            range_margin: 0.03,
            min_range: 0.1,
            local_scans: 15,
            local_rebuild: 5,
            key_motion: Window { linear: 0.1, angular: 0.05 },
            calibrate_odometry: true,
            learn_odometry_noise: false,
            recovery_score: 0.8,
            recovery_turn: std::f64::consts::FRAC_PI_2,
            quick_motion: Window { linear: 0.1, angular: 0.05 },
            odometry_jump: 10.0,
            window: Window { linear: 0.3, angular: 0.2 },
            sigma: 0.07,
            loop_radius: 4.0,
            loop_min_gap: 40,
            loop_min_travel: 10.0,
            loop_window: Window { linear: 1.2, angular: 0.45 },
            loop_window_min: Window { linear: 0.3, angular: 0.1 },
            loop_window_wide: Window { linear: 4.0, angular: 0.45 },
            loop_confirm_travel: 10.0,
            loop_confirm_agreement: Window { linear: 0.3, angular: 0.035 },
            drift: Drift::default(),
            loop_score: 0.55,
            loop_map_scans: 8,
            loop_map_travel: 4.0,
            loop_max_spread: 0.3,
            loop_min_conditioning: 0.02,
            loop_search_every: 0.5,
            loop_settled: 1.0,
            wall_gap: 0.3,
            final_closures: true,
            submap_travel: 8.0,
            final_window: Window { linear: 0.4, angular: 0.15 },
            polish: false,
            polish_neighbours: 4,
            polish_spacing: 0.0,
            polish_rounds: 2,
        }
    }
}

/// What the mapper did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MapperStats {
    /// Scans added.
    pub scans: usize,
    /// Scans whose local match was poor and that kept the odometry prediction.
    pub weak_matches: usize,
    /// Loop closures accepted.
    pub loops_accepted: usize,
    /// Loop candidates tried and rejected.
    pub loops_rejected: usize,
    /// Of the closures accepted, those that agreed with the graph (no optimisation then).
    pub loops_settled: usize,
    /// Of the closures accepted, those found in a wide window and confirmed by a second.
    pub loops_wide: usize,
    /// Scans matched by refinement from the prediction alone ([`MapperOptions::quick_motion`]).
    pub quick_matches: usize,
    /// Intervals whose odometry was not a number or jumped ([`MapperOptions::odometry_jump`]).
    pub odometry_jumps: usize,
    /// Scans whose odometry's heading was given up for a wider search
    /// ([`MapperOptions::recovery_turn`]).
    pub recoveries: usize,
    /// Key scans: those that joined the local map.
    pub key_scans: usize,
    /// Key scans the last pass's last round refined against their neighbours
    /// ([`Mapper::finish`]).
    pub polished: usize,
    /// Graph optimisations run.
    pub optimizations: usize,
    /// Submaps the final search matched against.
    pub submaps: usize,
    /// Closures the final search accepted.
    pub final_accepted: usize,
    /// ... and rejected.
    pub final_rejected: usize,
}

/// A stretch of the path (about [`MapperOptions::submap_travel`] metres of it) whose key
/// scans make one map at their current poses: what the final closures match against.
#[derive(Clone, Debug, PartialEq)]
pub struct Submap {
    /// The key scans it is made of (at most `2 × loop_map_scans + 1`, evenly spread).
    pub nodes: Vec<usize>,
    /// Its middle scan (a closure is measured from the member nearest the scan it matched).
    pub anchor: usize,
    /// The travel at its first and last scan, metres.
    pub travel: (f64, f64),
}

/// One scan in the graph.
#[derive(Clone, Debug)]
pub struct Node {
    /// The scan's time.
    pub time: Time,
    /// The optimised robot pose.
    pub pose: Pose2,
    /// The odometry pose at the scan.
    pub odom: Pose2,
    /// The scan's endpoints in the robot frame (thinned to one a cell).
    pub points: Vec<[f64; 2]>,
    /// The laser scan itself (for the final map).
    pub scan: LaserScan,
    /// Distance travelled from the first scan to this one (by the odometry), metres.
    pub travel: f64,
    /// Whether the scan was matched when it came: its pose measured, not the odometry's alone.
    pub matched: bool,
}

/// The mapper.
#[derive(Clone, Debug, Default)]
pub struct Mapper {
    options: MapperOptions,
    nodes: Vec<Node>,
    edges: Vec<Edge>,
    stats: MapperStats,
    since_loop: usize,
    /// Travel at the last loop-closure search, metres.
    last_search_travel: f64,
    /// ... and at the last in a wide window.
    last_wide_travel: f64,
    /// The key scans, in order.
    keys: Vec<usize>,
    /// Bumped whenever the graph is optimised (every pose may have moved).
    generation: u64,
    /// The local map: its field, key scans inserted as they come (see `local_map`).
    local: Option<LocalMap>,
    /// What the odometry's errors have been found to be.
    calibration: OdometryCalibration,
    /// How well the (calibrated) odometry has predicted.
    odometry_noise: OdometryNoise,
    /// The latest scans' [`ScanGeometry`], by node.
    geometries: std::collections::VecDeque<(usize, std::sync::Arc<ScanGeometry>)>,
    /// The same, of older scans.
    old_geometries: std::collections::VecDeque<(usize, std::sync::Arc<ScanGeometry>)>,
    /// The graph's edges by node, for the uncertainty between two poses.
    adjacency: Adjacency,
    /// A closure found in a wide window, waiting for a second to confirm it.
    tentative: Option<Tentative>,
}

/// A wide-window closure not yet confirmed ([`MapperOptions::loop_window_wide`]).
#[derive(Clone, Debug)]
struct Tentative {
    /// The closure's edge.
    edge: Edge,
    /// The rigid correction it asks of the graph: its pose of the scan, composed with the
    /// inverse of the graph's.
    correction: Pose2,
    /// The scan's travel, metres.
    travel: f64,
    /// The travel of the old scan whose map it matched, metres.
    candidate_travel: f64,
    /// The graph's generation it was found in (if the graph moves, it is dropped).
    generation: u64,
}

/// What a scan contributes to a likelihood field, in the robot frame.
#[derive(Clone, Debug, Default)]
struct ScanGeometry {
    /// Segments known to be seen.
    seen: Vec<Segment>,
    /// Points on its walls, every half cell.
    walls: Vec<[f64; 2]>,
}

/// The local map's field, and what it holds.
#[derive(Clone, Debug)]
struct LocalMap {
    /// The key scans up to this one (not included) are in it ...
    keys: usize,
    /// ... at the poses of this generation of the graph ...
    generation: u64,
    /// ... this many of them inserted since it was built.
    inserted: usize,
    field: LocalField,
}

impl Mapper {
    /// A mapper with these options.
    pub fn new(options: MapperOptions) -> Mapper {
        Mapper { options, ..Default::default() }
    }

    /// The scans so far with their poses.
    pub fn nodes(&self) -> &[Node] {
        &self.nodes
    }

    /// The constraints in the pose graph (the chain of matches and the loop closures).
    pub fn edge_count(&self) -> usize {
        self.edges.len()
    }

    /// The counters.
    pub fn stats(&self) -> &MapperStats {
        &self.stats
    }

    /// What the odometry's systematic errors have been found to be.
    pub fn calibration(&self) -> &OdometryCalibration {
        &self.calibration
    }

    /// How much surer than its noise model the odometry has proved (distance, turn).
    pub fn odometry_noise(&self) -> &OdometryNoise {
        &self.odometry_noise
    }

    /// The options.
    pub fn options(&self) -> &MapperOptions {
        &self.options
    }

    /// Endpoints of a scan's usable readings in the robot frame, thinned to one per cell.
    pub fn scan_points(&self, scan: &LaserScan) -> Vec<[f64; 2]> {
        let o = &self.options;
        let usable = self.usable(scan);
        let mut seen = foldhash::HashSet::default();
        let mut out = Vec::new();
        for (i, &r) in scan.ranges.iter().enumerate() {
            if !usable[i] {
                continue;
            }
            let (r, angle) = (f64::from(r), scan.angle(i));
            let p = o.laser.compose(&Pose2::new(r * angle.cos(), r * angle.sin(), 0.0));
            let key = (floor_index(p.x / o.resolution), floor_index(p.y / o.resolution));
            if seen.insert(key) {
                out.push([p.x, p.y]);
            }
        }
        // Every scan's points are kept to the end: not with room for more.
        out.shrink_to_fit();
        out
    }

    /// Which readings of `scan` are used: valid, beyond the robot, and clear of the range
    /// limit (the options' maximum or the sensor's own, whichever is nearer). Near a limit the
    /// readings that come through are the ones their noise made short, so a wall there looks
    /// nearer than it is; and any cut-off of our own does the same again if it is applied to
    /// the reading itself. So a reading is kept when it is short of the limit by
    /// [`MapperOptions::range_margin`] and a neighbouring reading is short of it by twice that:
    /// the choice rests on the neighbours' noise, not on the reading's own.
    fn usable(&self, scan: &LaserScan) -> Vec<bool> {
        let o = &self.options;
        let limit = f64::from(scan.range_max).min(o.max_range);
        let (far, near) = (limit * (1.0 - o.range_margin), limit * (1.0 - 2.0 * o.range_margin));
        let r = |i: usize| scan.ranges.get(i).copied().filter(|&r| scan.is_valid(r)).map(f64::from);
        (0..scan.ranges.len())
            .map(|i| {
                let Some(ri) = r(i) else { return false };
                let neighbour_near = [i.checked_sub(1), Some(i + 1)]
                    .into_iter()
                    .flatten()
                    .any(|j| r(j).is_some_and(|rj| rj >= o.min_range && rj < near));
                ri >= o.min_range && ri < far && neighbour_near
            })
            .collect()
    }

    /// What a scan contributes to a likelihood field, in the robot frame (computed once per
    /// scan: the local map reuses it for as long as the scan is in it).
    ///
    /// Seen: the beams of used readings (as many as [`ray_step`] keeps), free space short of
    /// the limit where the sensor said "nothing within range" (the URG's error code 0); any
    /// other reading says nothing (one not used would mark a wall's cells seen with no point
    /// on them, and a reading at the maximum, CARMEN's 81.83 m, is only "no return": out of
    /// range, or a dark, shiny or glass surface well within it). The walls between the beams' ends were seen too, and so,
    /// as far as the field reaches, is the space just behind them: a point that lands there went
    /// through a wall and is scored as such (were it unknown, only the points short of a wall
    /// would count, and each would pull the scan onto the wall: forwards, approaching one).
    /// Behind a wall, not past its end: the shadow falls along the wall's normal.
    ///
    /// Walls: the [`wall_segments`](Self::wall_segments) sampled every half cell. A wall seen
    /// far away or at a grazing angle is a row of dots 10–30 cm apart; a field of dots dips
    /// between them, and those dips pull a scan along the wall (along a corridor, always back
    /// towards where the map is dense: the map shrinks).
    fn scan_geometry(&self, scan: &LaserScan) -> ScanGeometry {
        let o = &self.options;
        let shadow = 3.0 * o.sigma;
        let half = o.resolution / 2.0;
        let laser = o.laser;
        let mut seen = Vec::new();
        let usable = self.usable(scan);
        let nothing_within = f64::from(scan.range_max).min(o.max_range) * (1.0 - 2.0 * o.range_margin);
        let step = ray_step(scan.angle_increment, o.resolution);
        for (i, &r) in scan.ranges.iter().enumerate().step_by(step) {
            let length = if usable[i] {
                f64::from(r)
            } else if r == 0.0 {
                nothing_within
            } else {
                continue;
            };
            let a = scan.angle(i);
            let end = laser.compose(&Pose2::new(length * a.cos(), length * a.sin(), 0.0));
            seen.push(([laser.x, laser.y], [end.x, end.y]));
        }
        let mut walls = Vec::new();
        for (a, b) in self.wall_segments(scan) {
            seen.push((a, b));
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            let length = dx.hypot(dy);
            // Away from the laser: along the normal, or the beam for a lone reading.
            let (mut nx, mut ny) = if length > 1e-9 {
                (-dy / length, dx / length)
            } else {
                let (bx, by) = (a[0] - laser.x, a[1] - laser.y);
                let r = bx.hypot(by).max(1e-9);
                (bx / r, by / r)
            };
            if nx * (a[0] - laser.x) + ny * (a[1] - laser.y) < 0.0 {
                (nx, ny) = (-nx, -ny);
            }
            let steps = (length / half).ceil().max(1.0) as usize;
            for i in 0..=steps {
                let t = i as f64 / steps as f64;
                let p = [a[0] + t * dx, a[1] + t * dy];
                seen.push((p, [p[0] + nx * shadow, p[1] + ny * shadow]));
                walls.push(p);
            }
        }
        ScanGeometry { seen, walls }
    }

    /// Node `i`'s [`ScanGeometry`], from the cache of the latest ones when it is there.
    ///
    /// Two caches: one of the scans the local map is built from, one of older scans (the loop
    /// closures' maps), so that a loop search does not push the local map's scans out.
    fn geometry(&mut self, i: usize) -> std::sync::Arc<ScanGeometry> {
        let o = &self.options;
        let first_local = self.keys.len().saturating_sub(o.local_scans + o.local_rebuild + 1);
        let local = self.keys.get(first_local).is_none_or(|&k| i >= k);
        let capacity = if local { 2 * o.local_scans + 2 } else { 4 * o.loop_map_scans + 4 };
        let cache = if local { &self.geometries } else { &self.old_geometries };
        if let Some((_, g)) = cache.iter().find(|(j, _)| *j == i) {
            return g.clone();
        }
        let g = std::sync::Arc::new(self.scan_geometry(&self.nodes[i].scan));
        let cache = if local { &mut self.geometries } else { &mut self.old_geometries };
        if cache.len() >= capacity {
            cache.pop_front();
        }
        cache.push_back((i, g.clone()));
        g
    }

    /// The field's material for scans `nodes` in the world: the seen segments, and the walls
    /// as one point (their mean) per half cell.
    fn world_map(&mut self, nodes: &[usize]) -> (Vec<[f64; 2]>, Vec<Segment>) {
        let half = self.options.resolution / 2.0;
        let mut walls: Vec<[f64; 2]> = Vec::new();
        let mut seen = Vec::new();
        for &i in nodes {
            let g = self.geometry(i);
            let pose = self.nodes[i].pose;
            let (s, c) = pose.theta.sin_cos();
            let world = |p: &[f64; 2]| [pose.x + c * p[0] - s * p[1], pose.y + s * p[0] + c * p[1]];
            seen.extend(g.seen.iter().map(|(a, b)| (world(a), world(b))));
            walls.extend(g.walls.iter().map(world));
        }
        // Each half cell's points summed in the order they came, the cells in the order their
        // first point came (the cell packed into one key).
        let offset = |v: f64| (floor_index(v / half).clamp(-(1 << 31), (1 << 31) - 1) + (1 << 31)) as u64;
        let mut cells: foldhash::HashMap<u64, usize> = foldhash::HashMap::default();
        cells.reserve(walls.len());
        let mut sums: Vec<(f64, f64, f64)> = Vec::new();
        for w in &walls {
            let next = sums.len();
            let cell = *cells.entry(offset(w[0]) << 32 | offset(w[1])).or_insert(next);
            if cell == next {
                sums.push((0.0, 0.0, 0.0));
            }
            let s = &mut sums[cell];
            s.0 += w[0];
            s.1 += w[1];
            s.2 += 1.0;
        }
        let points = sums.into_iter().map(|(sx, sy, count)| [sx / count, sy / count]).collect();
        (points, seen)
    }

    /// A scan's usable readings as wall segments in the robot frame: consecutive readings less
    /// than [`MapperOptions::wall_gap`] apart are joined (the surface between them was seen,
    /// the beams merely missed it); a reading with no such neighbour is a segment of length
    /// zero.
    fn wall_segments(&self, scan: &LaserScan) -> Vec<Segment> {
        let o = &self.options;
        let usable = self.usable(scan);
        let mut out = Vec::new();
        let mut prev: Option<(usize, [f64; 2])> = None;
        let mut joined = false;
        for (i, &r) in scan.ranges.iter().enumerate() {
            let rr = f64::from(r);
            if !usable[i] {
                continue;
            }
            let a = scan.angle(i);
            let q = o.laser.compose(&Pose2::new(rr * a.cos(), rr * a.sin(), 0.0));
            let p = [q.x, q.y];
            match prev {
                Some((j, pp)) if j + 1 == i && (p[0] - pp[0]).hypot(p[1] - pp[1]) < o.wall_gap => {
                    out.push((pp, p));
                    joined = true;
                }
                Some((_, pp)) => {
                    if !joined {
                        out.push((pp, pp));
                    }
                    joined = false;
                }
                None => {}
            }
            prev = Some((i, p));
        }
        if let (Some((_, pp)), false) = (prev, joined) {
            out.push((pp, pp));
        }
        out
    }

    /// Brings the local map up to date: the key scans since it was built are inserted, or,
    /// when the graph has moved or [`MapperOptions::local_rebuild`] scans have been inserted,
    /// it is built again from the latest [`MapperOptions::local_scans`]; false when the map is
    /// too small to match against.
    fn local_map(&mut self) -> bool {
        let o = &self.options;
        let keys = self.keys.len();
        let rebuild = match &self.local {
            None => true,
            Some(m) => m.generation != self.generation || m.inserted + (keys - m.keys) > o.local_rebuild,
        };
        if rebuild {
            let from = keys.saturating_sub(o.local_scans);
            let nodes = self.keys[from..].to_vec();
            let (points, seen) = self.world_map(&nodes);
            let o = &self.options;
            // Margin for the search window; points past it land on unknown space anyway.
            let margin = o.window.linear + 3.0 * o.sigma;
            let field = LocalField::build(&points, &seen, o.resolution, o.sigma, margin);
            self.local = Some(LocalMap { keys, generation: self.generation, inserted: 0, field });
        } else if let Some(m) = self.local.as_ref().filter(|m| m.keys < keys) {
            let new = self.keys[m.keys..].to_vec();
            for k in new {
                let (points, seen) = self.world_map(&[k]);
                let m = self.local.as_mut().expect("checked");
                m.field.insert(&points, &seen);
                m.inserted += 1;
                m.keys += 1;
            }
        }
        self.local.as_ref().is_some_and(|m| m.field.points() >= 20)
    }

    /// Adds a scan taken at `time` with the odometry pose `odom`.
    pub fn add(&mut self, time: Time, odom: Pose2, scan: &LaserScan) {
        let points = self.scan_points(scan);
        self.stats.scans += 1;
        let finite = |p: &Pose2| p.x.is_finite() && p.y.is_finite() && p.theta.is_finite();
        let Some(prev) = self.nodes.last() else {
            let odom = if finite(&odom) { odom } else { Pose2::default() };
            self.nodes.push(Node {
                time,
                pose: odom,
                odom,
                points,
                scan: scan.clone(),
                travel: 0.0,
                matched: false,
            });
            self.keys.push(0);
            self.stats.key_scans += 1;
            return;
        };
        // The prediction: the previous pose moved by this interval's odometry. Odometry that
        // is not a number, or jumped farther than a robot drives between two scans (a reset, a
        // corrupt message), predicts no motion; the next interval is measured from here.
        let mut delta = prev.odom.between(&odom);
        let mut odom = odom;
        if !finite(&odom) || !finite(&delta) || delta.x.hypot(delta.y) > self.options.odometry_jump {
            self.stats.odometry_jumps += 1;
            delta = Pose2::default();
            odom = prev.odom;
        }
        let predicted =
            if self.options.calibrate_odometry { self.calibration.correct(&delta) } else { delta };
        let guess = prev.pose.compose(&predicted);
        let o = self.options.clone();
        let k = self.nodes.len();
        let mut pose = guess;
        let mut info = diagonal(25.0, 25.0, 100.0); // odometry-only: a few decimetres, a few degrees
        let mut pinned = (false, false);
        let mut matched = false;
        if points.len() >= 10 && self.local_map() {
            let window = o.window.widened(&delta);
            let local = self.local.as_ref().expect("just built");
            let (field, coarse) = (&local.field.fine, &local.field.coarse);
            let nominal = odometry_information(&delta);
            // The chain's edge holds the odometry by the model (an interval's error says little
            // of how errors add up over many: a calibrated odometry's are alike from one to the
            // next); the match is refined against it as surely as it has proved to predict.
            let mut h_odom = nominal;
            let mut h_prior =
                if o.learn_odometry_noise { self.odometry_noise.information(&nominal) } else { nominal };
            let dist = delta.x.hypot(delta.y);
            // A short interval's prediction is within the refinement's reach: refined from it
            // alone, a good fit is the match. Otherwise (and when that fit is poor) search.
            let quick = (dist < o.quick_motion.linear && delta.theta.abs() < o.quick_motion.angular)
                .then(|| refine(field, &points, guess, guess, h_prior / 10.0, 15))
                .filter(|m| m.score >= o.recovery_score);
            let (m, recovered) = match quick {
                Some(m) => {
                    self.stats.quick_matches += 1;
                    (m, false)
                }
                None => {
                    let m = correlative(field, coarse, &points, guess, window, 6);
                    // A turn the scan before fits worse than the odometry's is not taken
                    // (hall-ring with a scan every second: a quarter turn it fits not at all,
                    // the odometry's heading 0.82; intel-drift-hard's missed turns fit it as
                    // well or better where they are found).
                    let turn =
                        recover(field, coarse, &points, guess, dist, window, &m, &o).filter(|(_, found)| {
                            let before = self.scan_before(k);
                            !before_prefers_prediction(
                                &before,
                                &points,
                                guess,
                                found.pose,
                                RECOVERY_MARGIN,
                                &o,
                            )
                        });
                    let (m, anchor, recovered) = match turn {
                        Some((anchor, m)) => {
                            self.stats.recoveries += 1;
                            // The odometry's heading is not to be trusted for this interval.
                            h_odom[(2, 2)] = weak_prior(points.len())[(2, 2)] * 10.0;
                            h_prior[(2, 2)] = h_odom[(2, 2)];
                            (m, anchor, true)
                        }
                        None => (m, guess, false),
                    };
                    (refine(field, &points, m.pose, anchor, h_prior / 10.0, 15), recovered)
                }
            };
            // A scan that lies on next to no known space where the odometry puts it, and found
            // some only away from there (a look-alike a metre back), is no measure of the
            // motion: as for a recovery. Nor is a match that does not fit well, far beyond the
            // odometry's noise from its prediction, where the scan before fits the prediction
            // better (a scan entering a hall, slid 0.4 m and turned 8° onto a part of the
            // corridor behind; one slid 0.8 m along a corridor onto a look-alike door). A
            // recovered turn, which fits well, is refused only by a margin.
            let look_alike = !recovered
                && m.score < o.recovery_score
                && beyond_odometry(guess, m.pose, &h_prior)
                && before_prefers_prediction(&self.scan_before(k), &points, guess, m.pose, 0.0, &o);
            if m.score > 0.3 && !look_alike && overlaps_at_prediction(field, &points, guess, m.pose) {
                pose = m.pose;
                matched = true;
                let h_match = match_information(field, &points, m.pose);
                let total = h_match + h_odom;
                info = floored(&in_frame(&total, pose.theta));
                // Did the scan measure this motion, several times better than the odometry
                // could (its distance along the way the robot went; its turn)? Not a recovered
                // interval: its odometry failed, and one slip would outweigh metres of
                // calibration. (Leaving those out biases the estimate a little where the
                // odometry is very noisy: the search window, wider for larger odometry turns,
                // lets more of the overstated turns through than of the understated ones.)
                // (The direction of motion in the world, where the Hessian is.)
                let (s, c) = self.nodes[k - 1].pose.theta.sin_cos();
                let (ux, uy) = if dist > 1e-6 { (delta.x / dist, delta.y / dist) } else { (0.0, 0.0) };
                let u = nalgebra::Vector3::new(c * ux - s * uy, s * ux + c * uy, 0.0);
                pinned = (
                    !recovered && dist > 1e-6 && u.dot(&(h_match * u)) >= 4.0 * nominal[(0, 0)],
                    !recovered && h_match[(2, 2)] >= 4.0 * nominal[(2, 2)],
                );
            } else {
                self.stats.weak_matches += 1;
            }
        } else {
            self.stats.weak_matches += 1;
        }
        let measured = self.nodes[k - 1].pose.between(&pose);
        self.calibration.observe(&delta, &measured, pinned.0, pinned.1);
        self.odometry_noise.observe(&predicted, &measured, &odometry_information(&delta), pinned.0, pinned.1);
        self.push_edge(Edge { from: k - 1, to: k, measurement: measured, information: info, robust: false });
        let travel = self.nodes[k - 1].travel + delta.x.hypot(delta.y) + 0.2 * delta.theta.abs();
        self.nodes.push(Node { time, pose, odom, points, scan: scan.clone(), travel, matched });
        let last_key = self.nodes[*self.keys.last().expect("the first scan is a key")].odom;
        let moved = last_key.between(&odom);
        if moved.x.hypot(moved.y) >= o.key_motion.linear || moved.theta.abs() >= o.key_motion.angular {
            self.keys.push(k);
            self.stats.key_scans += 1;
        }
        self.since_loop += 1;
        self.try_loop_closure();
    }

    fn push_edge(&mut self, edge: Edge) {
        self.adjacency.add(&edge, &self.options.drift);
        self.edges.push(edge);
    }

    /// The search window for a closure between two scans whose relative uncertainty is `u`
    /// (`None`: no path joins them): three standard deviations, within the options' bounds.
    fn loop_window(&self, u: Option<Uncertainty>, hi: Window) -> Window {
        let lo = self.options.loop_window_min;
        match u {
            Some(u) => {
                let (sp, sh) = u.sigma();
                Window {
                    linear: (3.0 * sp).clamp(lo.linear, hi.linear),
                    angular: (3.0 * sh).clamp(lo.angular, hi.angular),
                }
            }
            None => hi,
        }
    }

    /// The scan before scan `k` in the world, for [`before_prefers_prediction`] to ask; none
    /// if the odometry alone placed it: after a turn the odometry missed there, it would vouch for the wrong
    /// heading at every scan after.
    fn scan_before(&self, k: usize) -> Vec<[f64; 2]> {
        match k.checked_sub(1).map(|j| &self.nodes[j]) {
            Some(n) if n.matched => in_world(&n.points, n.pose),
            _ => Vec::new(),
        }
    }

    fn try_loop_closure(&mut self) {
        let o = self.options.clone();
        let k = self.nodes.len() - 1;
        // Search again only once the robot has moved on (a dense log's scans, 10 a second,
        // would search the same place over and over).
        let moved = self.nodes[k].travel - self.last_search_travel;
        if k < o.loop_min_gap
            || self.nodes[k].points.len() < 20
            || self.since_loop < 3
            || moved < o.loop_search_every
        {
            return;
        }
        self.last_search_travel = self.nodes[k].travel;
        let me = self.nodes[k].pose;
        // The nearest old scan.
        let travel = self.nodes[k].travel;
        let candidate = (0..k - o.loop_min_gap)
            .filter(|&j| travel - self.nodes[j].travel >= o.loop_min_travel)
            .map(|j| (j, (self.nodes[j].pose.x - me.x).hypot(self.nodes[j].pose.y - me.y)))
            .filter(|(_, d)| *d < o.loop_radius)
            .min_by(|a, b| a.1.total_cmp(&b.1));
        let Some((j, _)) = candidate else { return };
        // Its map: key scans about it along the path, up to `loop_map_travel` metres each
        // way, about evenly spaced (a dense log's key scans are centimetres apart; the map
        // must span metres to be told from a look-alike), none of the last few metres.
        let end = self.keys.partition_point(|&i| i < k - o.loop_min_gap / 2);
        let at = self.keys.partition_point(|&i| i < j);
        if at >= end {
            return;
        }
        let spacing = o.loop_map_travel / o.loop_map_scans.max(1) as f64;
        let (before, after) = self.keys_about(at, end, o.loop_map_scans, spacing, o.loop_map_travel);
        let mut keys: Vec<usize> = before.into_iter().rev().collect();
        keys.push(self.keys[at]);
        keys.extend(after);
        let keys = &keys[..];
        let (map, seen) = self.world_map(keys);
        if map.len() < 50 {
            return;
        }
        // One search of the graph for both windows (it visits most of the graph when `j` is a
        // loop back).
        let uncertainty = self.adjacency.between(j, k);
        let window = self.loop_window(uncertainty, o.loop_window);
        let points = &self.nodes[k].points;
        let field = closure_field(&map, &seen, points, me, window, &o);
        let coarse = field.max_pooled(4);
        // The spread is measured within the window, so a narrow window asks for a narrower
        // spread: a quarter of the window at most.
        let max_spread = o.loop_max_spread.min(window.linear / 4.0);
        let (pose, information) =
            match closure_search(&field, &coarse, points, me, window, true, max_spread, &o) {
                Ok(found) => found,
                Err(why) => {
                    self.stats.loops_rejected += 1;
                    // Nothing fits in the window, and the graph is unsure by more than it: search
                    // wider (once per confirmation's spacing of travel), to be confirmed.
                    let due = self.nodes[k].travel - self.last_wide_travel >= o.loop_map_travel / 2.0;
                    if why != Rejection::NotFound || !due {
                        return;
                    }
                    let wide = self.loop_window(uncertainty, o.loop_window_wide);
                    if wide.linear > window.linear || wide.angular > window.angular {
                        self.last_wide_travel = self.nodes[k].travel;
                        self.try_wide_closure(j, k, &map, &seen, wide);
                    }
                    return;
                }
            };
        self.stats.loops_accepted += 1;
        self.since_loop = 0;
        // The edge: scan k seen from scan j, through the closure's pose of k.
        let measurement = self.nodes[j].pose.between(&pose);
        // How far the closure is from where the graph already has scan k: squared, in its own
        // standard deviations.
        let r = self.nodes[k].pose.between(&pose);
        let r = nalgebra::Vector3::new(r.x, r.y, r.theta);
        let disagreement = r.dot(&(information * r));
        self.push_edge(Edge { from: j, to: k, measurement, information, robust: true });
        if disagreement < o.loop_settled {
            self.stats.loops_settled += 1;
            return;
        }
        let mut poses: Vec<Pose2> = self.nodes.iter().map(|n| n.pose).collect();
        optimize(&mut poses, &self.edges, 3, 3.0);
        self.stats.optimizations += 1;
        self.generation += 1;
        for (n, p) in self.nodes.iter_mut().zip(poses) {
            n.pose = p;
        }
    }

    /// A closure of scan `k` with `j`'s map (`map`, `seen`) searched in a `wide` window: held
    /// until the next one confirms it (see [`MapperOptions::loop_window_wide`]), then both
    /// join the graph and it is optimised. Without the robust kernel: confirmed, they are
    /// trusted, and the kernel would all but ignore a closure metres from the graph's poses.
    fn try_wide_closure(&mut self, j: usize, k: usize, map: &[[f64; 2]], seen: &[Segment], wide: Window) {
        let o = &self.options;
        let me = self.nodes[k].pose;
        let field = closure_field(map, seen, &self.nodes[k].points, me, wide, o);
        let coarse = field.max_pooled(4);
        let max_spread = o.loop_max_spread.min(wide.linear / 4.0);
        let Ok((pose, information)) =
            closure_search(&field, &coarse, &self.nodes[k].points, me, wide, true, max_spread, o)
        else {
            return;
        };
        // In the window's outer quarter a match is more likely the top of a slope than a peak.
        let d = me.between(&pose);
        if (pose.x - me.x).abs().max((pose.y - me.y).abs()) > 0.75 * wide.linear
            || d.theta.abs() > 0.75 * wide.angular
        {
            return;
        }
        let edge = Edge {
            from: j,
            to: k,
            measurement: self.nodes[j].pose.between(&pose),
            information,
            robust: false,
        };
        let found = Tentative {
            edge,
            correction: pose.compose(&me.inverse()),
            travel: self.nodes[k].travel,
            candidate_travel: self.nodes[j].travel,
            generation: self.generation,
        };
        let agree = o.loop_confirm_agreement;
        let confirms = |t: &Tentative| {
            let d = t.correction.compose(&me).between(&pose);
            t.generation == self.generation
                && found.travel - t.travel <= o.loop_confirm_travel
                && (found.candidate_travel - t.candidate_travel).abs() >= o.loop_map_travel / 2.0
                && d.x.hypot(d.y) <= agree.linear
                && d.theta.abs() <= agree.angular
        };
        match self.tentative.take() {
            Some(t) if confirms(&t) => {
                self.push_edge(t.edge);
                self.push_edge(found.edge);
                self.stats.loops_accepted += 2;
                self.stats.loops_wide += 2;
                self.since_loop = 0;
                let mut poses: Vec<Pose2> = self.nodes.iter().map(|n| n.pose).collect();
                optimize(&mut poses, &self.edges, 10, 3.0);
                self.stats.optimizations += 1;
                self.generation += 1;
                for (n, p) in self.nodes.iter_mut().zip(poses) {
                    n.pose = p;
                }
            }
            _ => self.tentative = Some(found),
        }
    }

    /// The end of the log: the whole graph optimised, then (with
    /// [`MapperOptions::final_closures`]) every key scan a
    /// [`loop_search_every`](MapperOptions::loop_search_every) apart matched against the
    /// submaps of the other passes near it, the closures found added, and the graph optimised
    /// again.
    pub fn finish(&mut self) {
        self.optimize_all(20);
        if self.options.final_closures && self.final_closures() > 0 {
            self.optimize_all(20);
        }
        if self.options.polish {
            for _ in 0..self.options.polish_rounds {
                self.polish();
            }
        }
    }

    /// Key scans about `keys[at]` along the path, itself left out: up to `each_side` before it
    /// and as many after it (before `keys[end]`), each at least `spacing` of travel on from
    /// the last taken and within `reach` of `keys[at]`'s; nearest first on each side.
    fn keys_about(
        &self,
        at: usize,
        end: usize,
        each_side: usize,
        spacing: f64,
        reach: f64,
    ) -> (Vec<usize>, Vec<usize>) {
        let travel_at = |i: usize| self.nodes[self.keys[i]].travel;
        let centre = travel_at(at);
        let (mut before, mut after) = (Vec::new(), Vec::new());
        let (mut next, mut i) = (centre - spacing, at);
        while i > 0 && before.len() < each_side {
            i -= 1;
            let t = travel_at(i);
            if t < centre - reach {
                break;
            }
            if t <= next {
                before.push(self.keys[i]);
                next = t - spacing;
            }
        }
        let (mut next, mut i) = (centre + spacing, at);
        while i + 1 < end && after.len() < each_side {
            i += 1;
            let t = travel_at(i);
            if t > centre + reach {
                break;
            }
            if t >= next {
                after.push(self.keys[i]);
                next = t + spacing;
            }
        }
        (before, after)
    }

    /// A round of the last pass: key scans [`polish_spacing`](MapperOptions::polish_spacing) apart,
    /// each refined (Gauss–Newton, a weak prior, no search) against its
    /// [`polish_neighbours`](MapperOptions::polish_neighbours) each side at their optimised
    /// poses, the scans after it included (online, a scan was matched against those before it
    /// only, where the graph had them then). A refinement that fits poorly or would move the
    /// scan far (it is the graph's pose give or take centimetres) is dropped. The scans
    /// between two polished ones take their corrections, interpolated by travel.
    fn polish(&mut self) {
        let o = self.options.clone();
        // Which key scans (indices into `keys`) are polished.
        let mut chosen = Vec::new();
        let mut next = f64::MIN;
        for (i, &k) in self.keys.iter().enumerate() {
            let travel = self.nodes[k].travel;
            if travel >= next {
                chosen.push(i);
                next = travel + o.polish_spacing;
            }
        }
        // Each one's correction, in the world frame about the scan (dx, dy, dθ).
        let mut corrections: Vec<(usize, [f64; 3])> = Vec::new();
        for &c in &chosen {
            let (mut neighbours, after) =
                self.keys_about(c, self.keys.len(), o.polish_neighbours, o.polish_spacing, f64::INFINITY);
            neighbours.extend(after);
            let k = self.keys[c];
            if self.nodes[k].points.len() < 20 {
                continue;
            }
            let (map, seen) = self.world_map(&neighbours);
            if map.len() < 50 {
                continue;
            }
            let (points, pose) = (&self.nodes[k].points, self.nodes[k].pose);
            // Only where the scan can land (the neighbours' maps reach far beyond it): the
            // whole field's cells there.
            let field = match landing(points, pose, POLISH_REACH) {
                Some(keep) => LikelihoodField::cropped(&map, o.resolution, o.sigma, 1.0, keep),
                None => LikelihoodField::new(&map, o.resolution, o.sigma, 1.0),
            }
            .with_unknown(&seen);
            let m = refine(&field, points, pose, pose, weak_prior(points.len()), 20);
            let d = [m.pose.x - pose.x, m.pose.y - pose.y, normalize_angle(m.pose.theta - pose.theta)];
            // With a weak prior the refinement slides freely along what the scan does not
            // pin (a corridor, a few points through glass): there the graph's pose, held by
            // the odometry, stays.
            let (weakest, strongest) = translation_information(&match_information(&field, points, m.pose));
            if m.score >= POLISH_SCORE
                && d[0].hypot(d[1]) <= POLISH_REACH.linear
                && d[2].abs() <= POLISH_REACH.angular
                && weakest >= POLISH_CONDITIONING * strongest
                && weakest >= POLISH_PIN.powi(-2)
            {
                corrections.push((k, d));
            }
        }
        self.stats.polished = corrections.len();
        if corrections.is_empty() {
            return;
        }
        // Every scan: the corrections of the polished scans about it (by scan order),
        // interpolated by travel; before the first and after the last, theirs.
        let mut at = 0;
        for i in 0..self.nodes.len() {
            while at + 1 < corrections.len() && corrections[at + 1].0 <= i {
                at += 1;
            }
            let (a, da) = corrections[at];
            let d = match corrections.get(at + 1) {
                Some(&(b, db)) if a < i => {
                    let (ta, tb) = (self.nodes[a].travel, self.nodes[b].travel);
                    let f =
                        if tb > ta { ((self.nodes[i].travel - ta) / (tb - ta)).clamp(0.0, 1.0) } else { 0.0 };
                    [da[0] + f * (db[0] - da[0]), da[1] + f * (db[1] - da[1]), da[2] + f * (db[2] - da[2])]
                }
                _ => da,
            };
            let p = &mut self.nodes[i].pose;
            *p = Pose2::new(p.x + d[0], p.y + d[1], normalize_angle(p.theta + d[2]));
        }
    }

    fn optimize_all(&mut self, iterations: usize) {
        let mut poses: Vec<Pose2> = self.nodes.iter().map(|n| n.pose).collect();
        optimize(&mut poses, &self.edges, iterations, 3.0);
        self.stats.optimizations += 1;
        self.generation += 1;
        for (n, p) in self.nodes.iter_mut().zip(poses) {
            n.pose = p;
        }
    }

    /// The key scans cut into submaps of [`MapperOptions::submap_travel`] metres of travel.
    pub fn submaps(&self) -> Vec<Submap> {
        let o = &self.options;
        let mut out = Vec::new();
        let mut start = 0;
        while start < self.keys.len() {
            let t0 = self.nodes[self.keys[start]].travel;
            let end =
                start + self.keys[start..].partition_point(|&i| self.nodes[i].travel < t0 + o.submap_travel);
            let end = end.max(start + 1);
            let members = &self.keys[start..end];
            // Evenly spread, by travel, at most 2 × loop_map_scans + 1 of them.
            let most = 2 * o.loop_map_scans + 1;
            let spacing = o.submap_travel / most as f64;
            let mut nodes = Vec::new();
            let mut next = f64::MIN;
            for &i in members {
                if self.nodes[i].travel >= next {
                    nodes.push(i);
                    next = self.nodes[i].travel + spacing;
                }
            }
            let anchor = nodes[nodes.len() / 2];
            let travel = (t0, self.nodes[members[members.len() - 1]].travel);
            out.push(Submap { nodes, anchor, travel });
            start = end;
        }
        out
    }

    /// The final closures (see [`finish`](Self::finish)); returns how many were accepted.
    fn final_closures(&mut self) -> usize {
        let o = self.options.clone();
        let submaps = self.submaps();
        self.stats.submaps = submaps.len();
        // Which scans to match against which submaps: each swept key scan against the two
        // nearest submaps (by their nearest scan) of other passes.
        let mut pairs: Vec<(usize, usize)> = Vec::new();
        let mut last = f64::MIN;
        for &k in &self.keys {
            let node = &self.nodes[k];
            if node.travel - last < o.loop_search_every || node.points.len() < 20 {
                continue;
            }
            last = node.travel;
            let me = node.pose;
            let mut near: Vec<(f64, usize)> = submaps
                .iter()
                .enumerate()
                .filter(|(_, s)| {
                    node.travel < s.travel.0 - o.loop_min_travel
                        || node.travel > s.travel.1 + o.loop_min_travel
                })
                .filter_map(|(i, s)| {
                    let d = s
                        .nodes
                        .iter()
                        .map(|&j| (self.nodes[j].pose.x - me.x).hypot(self.nodes[j].pose.y - me.y))
                        .fold(f64::INFINITY, f64::min);
                    (d < o.loop_radius / 2.0).then_some((d, i))
                })
                .collect();
            near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            pairs.extend(near.iter().take(2).map(|&(_, si)| (si, k)));
        }
        // Submap by submap: each field is built once, and only one is held at a time (the
        // graph does not move until all are matched, so the order changes nothing).
        pairs.sort_unstable();
        let mut accepted = Vec::new();
        for group in pairs.chunk_by(|a, b| a.0 == b.0) {
            let submap = &submaps[group[0].0];
            let (map, seen) = self.world_map(&submap.nodes);
            let margin = o.final_window.linear + 1.0;
            let field = LikelihoodField::new(&map, o.resolution, o.sigma, margin).with_unknown(&seen);
            let coarse = field.max_pooled(4);
            for &(_, k) in group {
                let points = &self.nodes[k].points;
                let guess = self.nodes[k].pose;
                let Some((pose, information)) = closure_search(
                    &field,
                    &coarse,
                    points,
                    guess,
                    o.final_window,
                    false,
                    o.loop_max_spread,
                    &o,
                )
                .ok() else {
                    self.stats.final_rejected += 1;
                    continue;
                };
                self.stats.final_accepted += 1;
                // Measured from the submap's scan nearest the match: the submap's part the
                // scan overlaps most, and the shortest lever should the submap bend.
                let near_to = |j: &usize| {
                    let p = self.nodes[*j].pose;
                    (p.x - pose.x).hypot(p.y - pose.y)
                };
                let from = *submap
                    .nodes
                    .iter()
                    .min_by(|a, b| near_to(a).total_cmp(&near_to(b)))
                    .expect("a submap has a scan");
                accepted.push(Edge {
                    from,
                    to: k,
                    measurement: self.nodes[from].pose.between(&pose),
                    information,
                    robust: true,
                });
            }
        }
        let n = accepted.len();
        self.edges.extend(accepted);
        n
    }
}

/// A scan match's information at `pose`: its Hessian on `field`, in the units of the graph's
/// (see [`odometry_information`]).
fn match_information(field: &LikelihoodField, points: &[[f64; 2]], pose: Pose2) -> nalgebra::Matrix3<f64> {
    hessian(field, points, pose) * 10.0
}

/// The odometry's information over an interval that moved `delta`, from its drift, in the
/// units of the matcher's Hessian × 10 (the field's residuals count about 0.3 on its 0–1
/// scale). Weighed against the match: where the scan pins a direction the match decides;
/// along a featureless corridor the odometry does.
fn odometry_information(delta: &Pose2) -> nalgebra::Matrix3<f64> {
    let dist = delta.x.hypot(delta.y);
    let st = 0.02 + 0.1 * dist;
    let sr = 0.005 + 0.1 * delta.theta.abs() + 0.02 * dist;
    nalgebra::Matrix3::from_diagonal(&nalgebra::Vector3::new(
        1.0 / (st * st),
        1.0 / (st * st),
        1.0 / (sr * sr),
    ))
}

/// Why a loop closure's match was rejected.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Rejection {
    /// Nothing in the window fits well enough, or the best lies beyond it: the truth may be
    /// farther away than the window reaches.
    NotFound,
    /// Poses far apart fit nearly as well, or the match pins too little (a corridor).
    Ambiguous,
}

/// How far out [`ray_step`] keeps neighbouring rays within a cell of each other, metres: about
/// as far as the walls a building's scans mostly see.
const RAY_SPACING_RANGE: f64 = 4.0;

/// Every how many beams a scan's free space is marked by a ray: as few as keep neighbouring
/// rays within a cell of each other [`RAY_SPACING_RANGE`] out (every other of a URG's 0.35°
/// beams at 5 cm cells, every one of a SICK's 1°). Between rays farther apart the cells just in
/// front of a wall lie unseen, and the unknown mask then leaves a wall known behind (its
/// shadow) but not in front: at 1° and every other beam, the Intel scans' front end mapped
/// worse the finer the cells (docs/BENCHMARKS.md).
fn ray_step(increment: f64, resolution: f64) -> usize {
    let step = resolution / (RAY_SPACING_RANGE * increment.abs());
    if step.is_finite() { step.clamp(1.0, 64.0) as usize } else { 1 }
}

/// The field of a closure's map (walls `map`, seen `seen`) for matching `points` about `guess`
/// in `window`: only where they can land (the whole map's field is a few times larger).
fn closure_field(
    map: &[[f64; 2]],
    seen: &[Segment],
    points: &[[f64; 2]],
    guess: Pose2,
    window: Window,
    o: &MapperOptions,
) -> LikelihoodField {
    let margin = window.linear + 1.0;
    match landing(points, guess, window) {
        Some(keep) => LikelihoodField::cropped(map, o.resolution, o.sigma, margin, keep),
        None => LikelihoodField::new(map, o.resolution, o.sigma, margin),
    }
    .with_unknown(seen)
}

/// Where `points` (robot frame) can land when matched about `guess` in `window`: the search
/// goes a coarse step past the window's edges (turns of up to 0.04 rad) and the refinement
/// moves on from its best, so turns 0.1 rad past it and shifts a metre past it are held.
fn landing(points: &[[f64; 2]], guess: Pose2, window: Window) -> Option<Bounds> {
    let turn = window.angular + 0.1;
    let reach = points.iter().map(|p| p[0].hypot(p[1])).fold(0.0, f64::max);
    let at = |theta: f64| {
        let (s, c) = theta.sin_cos();
        points.iter().map(move |p| [guess.x + c * p[0] - s * p[1], guess.y + s * p[0] + c * p[1]])
    };
    let ends = at(guess.theta - turn).chain(at(guess.theta)).chain(at(guess.theta + turn));
    // Each point's arc bulges from the chords between those three by its sagitta at most.
    let sagitta = reach * (1.0 - (turn / 2.0).cos());
    Bounds::of(ends).map(|b| b.grown(window.linear + 1.0 + sagitta))
}

/// A loop-closure match of `points` about `guess` in `window` against `field`: the correlative
/// search, its refinement, and the gates. An ambiguous match (poses far apart score nearly as
/// well, a spread over `max_spread`: a featureless corridor, a row of identical doors) would
/// assert a place it cannot tell: not a closure; nor is one that scores under the loop score,
/// or whose scan pins one direction far less than the other (the weakest translational
/// information under [`MapperOptions::loop_min_conditioning`] of the strongest: only a
/// corridor's side walls on the map's known part); nor, when the window is `bounded` by the
/// graph's uncertainty, one outside it. Returns the matched pose and the edge's information.
/// (The Hessian only for a match that passed the cheaper tests.) The error says why a match
/// was rejected.
///
/// The refinement is kept only when it scores about as well as the search's pose (within
/// [`REFINED_SLACK`]). With only a weak prior to hold it, Gauss–Newton can walk off the
/// search's peak onto a pose that fits part of the scan better and moves the rest onto
/// unknown space, which its cost (the mean over the points on known space) does not count
/// against it: from a few metres away, a closure in the Intel map fitted 110 of 172 points at
/// the truth, the refinement 22 cm off fitted 67 and was taken.
#[allow(clippy::too_many_arguments)]
fn closure_search(
    field: &LikelihoodField,
    coarse: &LikelihoodField,
    points: &[[f64; 2]],
    guess: Pose2,
    window: Window,
    bounded: bool,
    max_spread: f64,
    o: &MapperOptions,
) -> Result<(Pose2, nalgebra::Matrix3<f64>), Rejection> {
    let found = correlative(field, coarse, points, guess, window, 8);
    let refined = refine(field, points, found.pose, found.pose, weak_prior(points.len()), 20);
    let m = if refined.score >= found.score - REFINED_SLACK { refined } else { found };
    // The search's grid reaches a little past the window; when the window is the graph's
    // uncertainty, a best match out there is farther than it allows: the top of a slope
    // (along a corridor, towards where more of the scan overlaps the map), not a peak.
    let outside = bounded
        && ((m.pose.x - guess.x).abs() > window.linear
            || (m.pose.y - guess.y).abs() > window.linear
            || normalize_angle(m.pose.theta - guess.theta).abs() > window.angular);
    if m.score < o.loop_score || outside {
        return Err(Rejection::NotFound);
    }
    if found.spread > max_spread {
        return Err(Rejection::Ambiguous);
    }
    let h = hessian(field, points, m.pose);
    if translation_conditioning(&h) < o.loop_min_conditioning {
        return Err(Rejection::Ambiguous);
    }
    Ok((m.pose, closure_information(&h, found.spread, m.pose.theta)))
}

/// The least score a polished scan's refinement must have to be taken ([`Mapper::finish`]):
/// the recovery's "fits well".
const POLISH_SCORE: f64 = 0.8;

/// The least [`translation_conditioning`] of a polished scan's refinement ([`Mapper::finish`]):
/// its weakest direction pinned at least a tenth as firmly as its strongest.
const POLISH_CONDITIONING: f64 = 0.1;

/// The weakest standard deviation a polished scan's refinement may have in position (by its
/// [`match_information`]), metres: half of what the pass may move it.
const POLISH_PIN: f64 = 0.05;

/// The farthest a polish may move a scan from the graph's pose: it corrects centimetres.
const POLISH_REACH: Window = Window { linear: 0.1, angular: 0.02 };

/// How much lower than the correlative search's pose a closure's refinement may score and be
/// kept: the refinement fits between cells, the score is taken at their centres, and a right
/// refinement scores within a few hundredths of its start (on the simulated logs within 0.01;
/// the ones that walked off, 0.06–0.41 lower).
const REFINED_SLACK: f64 = 0.05;

/// A chain edge's information no better than a few millimetres and a few hundredths of a
/// degree, `(Λ⁻¹ + S)⁻¹` (a match's Hessian alone would claim far more, and its errors from
/// scan to scan are not independent).
fn floored(info: &nalgebra::Matrix3<f64>) -> nalgebra::Matrix3<f64> {
    let floor = diagonal(1e-5, 1e-5, 1e-6);
    let m = (nalgebra::Matrix3::identity() + floor * info)
        .try_inverse()
        .map_or_else(|| diagonal(1e5, 1e5, 1e6), |inv| info * inv);
    (m + m.transpose()) / 2.0
}

/// A loop closure's information in its edge's frame: as sure of the position as the match's
/// spread allows (a corridor's closure pins little) in the direction its Hessian pins best,
/// less in the others in proportion (along a corridor, as little as the conditioning gate
/// lets through); about a degree in heading.
fn closure_information(h: &nalgebra::Matrix3<f64>, spread: f64, theta: f64) -> nalgebra::Matrix3<f64> {
    let best = 1.0 / spread.max(0.03).powi(2);
    let xy = h.fixed_view::<2, 2>(0, 0).into_owned();
    let strongest = xy.symmetric_eigenvalues().max();
    let shape = if strongest > 0.0 { xy / strongest } else { nalgebra::Matrix2::identity() };
    let mut world = diagonal(0.0, 0.0, 4000.0);
    world.fixed_view_mut::<2, 2>(0, 0).copy_from(&(shape * best));
    in_frame(&world, theta)
}

/// The fewest points a scan must have to be searched by [`recover`] (at cells of 5 cm or
/// finer; at coarser ones, as much wall).
const RECOVERY_POINTS: usize = 50;

/// The least share of a scan's points on known space at the odometry's prediction, as a
/// part of the share where [`recover`] would turn the scan, for the recovery to doubt the
/// odometry. intel-drift-hard's recoveries of its missed turns on the spot overlap the map a
/// fifth as much or more at 5 and 10 cm cells; the false quarter turns of hall-ring with a scan
/// every 1–2 s, 0–4 % as much. The scan matcher asks the same of a match away from the
/// prediction ([`Mapper::add`]).
const RECOVERY_OVERLAP: f64 = 0.1;

/// How much better than the odometry's heading a recovered one must fit (not at the window's
/// edge): the map, for the recovery to be tried; the scan before, for it to be refused.
const RECOVERY_MARGIN: f64 = 0.15;

/// Whether `points` at the odometry's prediction `guess` lie on the field's known space at
/// least [`RECOVERY_OVERLAP`] as much as at `pose`: if not, the scan says nothing against the
/// odometry, however well it fits at `pose`.
fn overlaps_at_prediction(field: &LikelihoodField, points: &[[f64; 2]], guess: Pose2, pose: Pose2) -> bool {
    coverage(field, points, guess) >= RECOVERY_OVERLAP * coverage(field, points, pose)
}

/// The odometry's gate: χ² of three degrees of freedom at 99.9 %.
const ODOMETRY_GATE: f64 = 16.27;

/// Whether `pose` lies beyond [`ODOMETRY_GATE`] from the odometry's prediction `guess`, by
/// the odometry's information `h` over the interval.
fn beyond_odometry(guess: Pose2, pose: Pose2, h: &nalgebra::Matrix3<f64>) -> bool {
    let d = guess.between(&pose);
    let v = nalgebra::Vector3::new(d.x, d.y, d.theta);
    v.dot(&(h * v)) > ODOMETRY_GATE
}

/// Whether `before` (the scan before, in the world: [`Mapper::scan_before`]) fits `points` at
/// the odometry's prediction `guess` by more than `margin` better than at `pose`. The scan
/// before, alone, holds none of the map's look-alikes: where it overlaps this one, it tells
/// the motion between the two; a pose it prefers the odometry's to is a look-alike's.
fn before_prefers_prediction(
    before: &[[f64; 2]],
    points: &[[f64; 2]],
    guess: Pose2,
    pose: Pose2,
    margin: f64,
    o: &MapperOptions,
) -> bool {
    if before.len() < recovery_points(o) {
        return false;
    }
    let field = LikelihoodField::new(before, o.resolution, o.sigma, 1.0);
    score(&field, points, guess) > score(&field, points, pose) + margin
}

/// The fewest points a scan must have to be searched by [`recover`]: [`RECOVERY_POINTS`] at
/// cells of 5 cm or finer; at coarser ones, as much wall. A scan keeps one point per cell, so
/// at coarser cells the same walls are fewer points (at 10 cm, half: spins in small rooms were
/// never recovered). (At finer cells the beams' spacing, not the cells, decides how many
/// points a wall gives: as many points.)
fn recovery_points(o: &MapperOptions) -> usize {
    RECOVERY_POINTS.min((RECOVERY_POINTS as f64 * 0.05 / o.resolution).round() as usize)
}

/// A poor match `m`, or one whose heading is at the edge of its window, may be the odometry's
/// failure, not the scan's (a turn on the spot it missed, a wheel that slipped): search the
/// headings within
/// [`MapperOptions::recovery_turn`] of the odometry's, and take what fits well, not merely
/// better (a corridor's glass stretch fits nothing well; a scan of a few points, anywhere).
/// Not beyond: half-turned, a corridor or a rectangular room looks the same, and the search's
/// pull towards the odometry is too weak to tell a scan of new space from its mirror image on
/// the known half. With the heading found, the position is searched again about the
/// odometry's in the usual window (along a corridor the wide search's position is any): so a
/// heading is taken only where an error growing evenly along the interval (`travelled`
/// metres, by the odometry) would have left the position within that window. (The caller
/// asks the scan before too: [`before_prefers_prediction`].) Returns the new anchor (the odometry's position, the found heading) and its match.
#[allow(clippy::too_many_arguments)]
fn recover(
    field: &LikelihoodField,
    coarse: &LikelihoodField,
    points: &[[f64; 2]],
    guess: Pose2,
    travelled: f64,
    window: Window,
    m: &Match,
    o: &MapperOptions,
) -> Option<(Pose2, Match)> {
    let good = o.recovery_score;
    // A best heading at the window's edge is the top of a slope, not a peak: the odometry
    // may have erred by more than the window allows, however well the edge fits.
    let at_edge = normalize_angle(m.pose.theta - guess.theta).abs() >= 0.9 * window.angular;
    // A scan of a few points fits anywhere: too few to search a quarter turn with.
    if (m.score >= good && !at_edge) || points.len() < recovery_points(o) {
        return None;
    }
    let wide = Window { linear: window.linear.max(0.5), angular: o.recovery_turn };
    let r = correlative(field, coarse, points, guess, wide, 6);
    let margin = if at_edge { 0.0 } else { RECOVERY_MARGIN };
    if r.score < m.score + margin || r.score < good {
        return None;
    }
    // The heading found, the position the odometry's: where the odometry drove on, a heading
    // error that grew along the way would have moved the position too (by `heading_slip`). If
    // that is past the window, the position search about the odometry's cannot have found the
    // right place, and the turn is not a slip but a look-alike: in a building of right angles,
    // a quarter turn lays a scan of a corridor the map has not seen over one it has (a metre
    // of right odometry taken for a failure: the hospital with a scan every 3 s, 7.1 m off).
    // The Intel logs' missed turns happened on the spot (under 0.3 m of driving).
    if travelled * heading_slip(normalize_angle(r.pose.theta - guess.theta)) > window.linear {
        return None;
    }
    // Nor where the scan, at the odometry's prediction, lies almost wholly on space the map
    // has not seen (a hall the laser cannot reach across, a corridor turned into): it fits
    // nothing there, and says nothing against the odometry.
    if !overlaps_at_prediction(field, points, guess, r.pose) {
        return None;
    }
    let anchor = Pose2::new(guess.x, guess.y, r.pose.theta);
    Some((anchor, correlative(field, coarse, points, anchor, window, 6)))
}

/// `points` (robot frame) placed in the world at `pose`.
fn in_world(points: &[[f64; 2]], pose: Pose2) -> Vec<[f64; 2]> {
    let (s, c) = pose.theta.sin_cos();
    points.iter().map(|q| [pose.x + c * q[0] - s * q[1], pose.y + s * q[0] + c * q[1]]).collect()
}

/// How far a drive of unit length ends from where the odometry puts it when the odometry's
/// heading falls behind the true one evenly along the way, to `error` radians at the end:
/// `|∫₀¹ (e^{i·error·s} − 1) ds|` (a quarter turn: 0.73; small errors: about `error / 2`).
fn heading_slip(error: f64) -> f64 {
    if error.abs() < 1e-6 {
        return error.abs() / 2.0;
    }
    let (s, c) = error.sin_cos();
    (s / error - 1.0).hypot((1.0 - c) / error)
}

/// The ratio of the smallest to the largest eigenvalue of the translational (x, y) block of a
/// match's Hessian: 1 when the scan pins every direction alike, near 0 along a corridor.
fn translation_conditioning(h: &nalgebra::Matrix3<f64>) -> f64 {
    let (weakest, strongest) = translation_information(h);
    if strongest > 0.0 { weakest / strongest } else { 0.0 }
}

/// The smallest and the largest eigenvalue of the translational (x, y) block of a match's
/// Hessian: how firmly the scan pins its weakest and its strongest direction.
fn translation_information(h: &nalgebra::Matrix3<f64>) -> (f64, f64) {
    let (a, b, c) = (h[(0, 0)], h[(1, 1)], h[(0, 1)]);
    let half = (a + b) / 2.0;
    let root = ((a - b).powi(2) / 4.0 + c * c).sqrt();
    (half - root, half + root)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix3;

    #[test]
    fn a_heading_slip_moves_the_end_of_a_drive_as_the_arc_it_drove() {
        // A quarter turn grown evenly along a unit drive: the arc's chord ends at
        // (2/π, 2/π), 0.733 from (1, 0).
        let quarter = heading_slip(std::f64::consts::FRAC_PI_2);
        assert!(
            (quarter - (1.0 - 2.0 / std::f64::consts::PI).hypot(2.0 / std::f64::consts::PI)).abs() < 1e-12
        );
        assert_eq!(heading_slip(-0.7), heading_slip(0.7));
        // Small errors: about half the error (the end's sideways offset).
        assert!((heading_slip(1e-3) - 5e-4).abs() < 1e-9);
        assert_eq!(heading_slip(0.0), 0.0);
        // More the more the heading erred.
        assert!(heading_slip(0.2) < heading_slip(0.5) && heading_slip(0.5) < heading_slip(1.5));
    }

    #[test]
    fn a_chain_edge_is_never_surer_than_its_floor() {
        let huge = floored(&diagonal(1e12, 1e12, 1e12));
        assert!((huge - diagonal(1e5, 1e5, 1e6)).abs().max() < 1.0, "{huge}");
        // Far below the floor, unchanged (within a part in 10⁴).
        let small = floored(&diagonal(10.0, 20.0, 30.0));
        assert!((small - diagonal(10.0, 20.0, 30.0)).abs().max() < 0.01, "{small}");
        // Symmetric, and a weak direction stays weak.
        let corridor = floored(&Matrix3::new(1e6, 1e6 - 1.0, 0.0, 1e6 - 1.0, 1e6, 0.0, 0.0, 0.0, 5.0));
        assert_eq!(corridor, corridor.transpose());
        let along = nalgebra::Vector3::new(1.0, -1.0, 0.0).normalize();
        assert!(along.dot(&(corridor * along)) < 1.5, "{corridor}");
    }

    #[test]
    fn rays_are_dense_enough_to_know_a_wall_in_front_as_well_as_behind() {
        // Every other of a URG's 0.35° beams, every one of a SICK's 1°; nonsense, every one.
        let urg = std::f64::consts::TAU / 1024.0;
        assert_eq!(ray_step(urg, 0.05), 2);
        assert_eq!(ray_step(urg, 0.03), 1);
        assert_eq!(ray_step(1f64.to_radians(), 0.05), 1);
        assert_eq!(ray_step(0.0, 0.05), 1);
        assert_eq!(ray_step(f64::NAN, 0.05), 1);
        // A wall 3 m ahead seen through 1° beams: of the cells within 2σ of it, about as many
        // are seen in front (where the beams came from) as behind (the wall's shadow), at 3 cm
        // cells as many as beams 5 cm apart can see. With every other beam, 10 cm apart there:
        // 59 % at 5 cm, 32 % at 3 cm, and the Intel scans' front end mapped the worse for it.
        for (resolution, least) in [(0.03, 0.5), (0.05, 0.85), (0.1, 0.85)] {
            let o = MapperOptions { resolution, ..MapperOptions::default() };
            let mapper = Mapper::new(o.clone());
            let increment = 1f64.to_radians();
            let scan = LaserScan {
                angle_min: -90f64.to_radians(),
                angle_increment: increment,
                range_min: 0.1,
                range_max: 80.0,
                ranges: (0..181)
                    .map(|i| {
                        let a = -std::f64::consts::FRAC_PI_2 + i as f64 * increment;
                        // The wall x = 3, y within ±4 (the rest: no return).
                        let r = 3.0 / a.cos();
                        if a.cos() > 0.0 && (r * a.sin()).abs() < 4.0 { r as f32 } else { 0.0 }
                    })
                    .collect(),
                ..Default::default()
            };
            let g = mapper.scan_geometry(&scan);
            let field = LikelihoodField::new(&g.walls, o.resolution, o.sigma, 3.5);
            let geometry = field.geometry;
            let (_, seen, _) = field.with_unknown_mask(&g.seen);
            let count = |x0: f64, x1: f64| {
                let mut n = 0;
                let mut x = x0;
                while x <= x1 {
                    let mut y = -1.0;
                    while y <= 1.0 {
                        n += geometry.cell_of(x, y).is_some_and(|(cx, cy)| seen[geometry.index(cx, cy)])
                            as usize;
                        y += resolution;
                    }
                    x += resolution;
                }
                n
            };
            let band = 2.0 * o.sigma;
            let (front, behind) = (count(3.0 - band, 3.0 - resolution), count(3.0 + resolution, 3.0 + band));
            assert!(
                front as f64 >= least * behind as f64,
                "at {resolution} m: {front} seen in front, {behind} behind"
            );
        }
    }

    /// The room's field (every wall seen from `at`), its coarse field, the scan from `at`, and
    /// the default options it was built with.
    fn room_fields(at: Pose2) -> (LikelihoodField, LikelihoodField, Vec<[f64; 2]>, MapperOptions) {
        let (walls, scan) = room_seen_from(at);
        let o = MapperOptions::default();
        let rays: Vec<Segment> = walls.iter().map(|w| ([at.x, at.y], *w)).collect();
        let field = LikelihoodField::new(&walls, o.resolution, o.sigma, 1.5).with_unknown(&rays);
        let coarse = field.max_pooled(4);
        (field, coarse, scan, o)
    }

    /// Walls of an irregular room (every half cell), and the robot-frame view of them from `at`.
    fn room_seen_from(at: Pose2) -> (Vec<[f64; 2]>, Vec<[f64; 2]>) {
        let corners: [[f64; 2]; 7] =
            [[0.0, 0.0], [6.0, 0.0], [6.0, 2.0], [4.0, 2.0], [4.0, 4.5], [0.0, 4.5], [0.0, 0.0]];
        let mut walls = Vec::new();
        for pair in corners.windows(2) {
            let (a, b) = (pair[0], pair[1]);
            let n = ((b[0] - a[0]).hypot(b[1] - a[1]) / 0.025).ceil() as usize;
            walls.extend((0..n).map(|i| {
                let t = i as f64 / n as f64;
                [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]
            }));
        }
        let inverse = at.inverse();
        let seen = walls
            .iter()
            .step_by(2)
            .enumerate()
            .map(|(i, w)| {
                // Range noise of about a centimetre, the same every run.
                let jitter = 0.012 * (i as f64 * 2.7).sin();
                let p = inverse.compose(&Pose2::new(w[0], w[1], 0.0));
                let r = p.x.hypot(p.y);
                [p.x * (1.0 + jitter / r), p.y * (1.0 + jitter / r)]
            })
            .collect();
        (walls, seen)
    }

    /// Two old scans (a pass through the room) and two new ones the graph has 1.5 m and 3°
    /// off, as after a long stretch of odometry alone.
    fn a_pass_and_a_late_return(error: Pose2) -> (Mapper, Vec<[f64; 2]>, Vec<Segment>, [Pose2; 4]) {
        let truth = [
            Pose2::new(2.0, 1.5, 0.3),
            Pose2::new(3.0, 1.8, 0.2),
            Pose2::new(2.2, 1.6, 0.25),
            Pose2::new(3.1, 1.7, 0.35),
        ];
        let mut mapper = Mapper::new(MapperOptions::default());
        let (walls, _) = room_seen_from(truth[0]);
        let mut seen = Vec::new();
        for (i, t) in truth.iter().enumerate() {
            let (_, scan) = room_seen_from(*t);
            seen.extend(walls.iter().map(|w| ([t.x, t.y], *w)));
            let pose = if i < 2 { *t } else { error.compose(t) };
            let travel = [0.0, 3.0, 50.0, 53.0][i];
            mapper.nodes.push(Node {
                time: Time::from_secs_f64(i as f64),
                pose,
                odom: pose,
                points: scan,
                scan: LaserScan::default(),
                travel,
                matched: true,
            });
        }
        for i in 0..3 {
            let measurement = mapper.nodes[i].pose.between(&mapper.nodes[i + 1].pose);
            // Between the pass and the return, a long stretch of odometry: metres uncertain.
            let information = if i == 1 { diagonal(0.5, 0.5, 20.0) } else { diagonal(100.0, 100.0, 400.0) };
            mapper.push_edge(Edge { from: i, to: i + 1, measurement, information, robust: false });
        }
        (mapper, walls, seen, truth)
    }

    #[test]
    fn a_wide_closure_waits_for_a_second_that_agrees() {
        let error = Pose2::new(1.5, -0.4, 0.05);
        let wide = Window { linear: 3.0, angular: 0.3 };
        // Confirmed: both closures ask the same correction, against two stretches of the pass.
        let (mut m, walls, seen, truth) = a_pass_and_a_late_return(error);
        m.try_wide_closure(0, 2, &walls, &seen, wide);
        assert!(m.tentative.is_some() && m.edges.len() == 3, "held, not yet in the graph");
        m.try_wide_closure(1, 3, &walls, &seen, wide);
        assert_eq!(m.stats.loops_wide, 2);
        assert_eq!(m.edges.len(), 5);
        for k in [2, 3] {
            let p = m.nodes[k].pose;
            assert!(
                (p.x - truth[k].x).hypot(p.y - truth[k].y) < 0.1,
                "scan {k} at {p:?}, truly {:?}",
                truth[k]
            );
        }
        // Against the same stretch twice, it is one piece of evidence: no confirmation.
        let (mut m, walls, seen, _) = a_pass_and_a_late_return(error);
        m.try_wide_closure(0, 2, &walls, &seen, wide);
        m.try_wide_closure(0, 3, &walls, &seen, wide);
        assert_eq!((m.stats.loops_wide, m.edges.len()), (0, 3));
        // A second closure asking another correction does not confirm the first.
        let (mut m, walls, seen, _) = a_pass_and_a_late_return(error);
        m.try_wide_closure(0, 2, &walls, &seen, wide);
        m.nodes[3].pose = Pose2::new(0.8, 0.6, -0.04).compose(&m.nodes[3].pose);
        m.try_wide_closure(1, 3, &walls, &seen, wide);
        assert_eq!((m.stats.loops_wide, m.edges.len()), (0, 3));
    }

    #[test]
    fn a_closure_beyond_its_window_is_rejected() {
        let truth = Pose2::new(2.013, 1.537, 0.3);
        let (field, coarse, scan, o) = room_fields(truth);
        // The guess 0.55 m off: the search's grid (whole coarse cells) reaches the truth from a
        // 0.45 m window, but the truth is outside it.
        let guess = Pose2::new(truth.x - 0.55, truth.y, truth.theta);
        let inside = Window { linear: 0.7, angular: 0.2 };
        let (pose, _) =
            closure_search(&field, &coarse, &scan, guess, inside, true, 0.3, &o).expect("a clear match");
        assert!((pose.x - truth.x).hypot(pose.y - truth.y) < 0.03, "{pose:?}");
        let narrow = Window { linear: 0.45, angular: 0.2 };
        assert_eq!(closure_search(&field, &coarse, &scan, guess, narrow, true, 0.3, &o).ok(), None);
        // A window that does not bound the uncertainty (the final search's) takes it.
        assert!(closure_search(&field, &coarse, &scan, guess, narrow, false, 0.3, &o).ok().is_some());
    }

    #[test]
    fn a_match_at_the_edge_of_its_window_is_searched_beyond_it() {
        // The odometry missed a little more turn than the window allows: the window's edge
        // fits well (the score alone would accept it), but the truth is past it.
        let truth = Pose2::new(2.013, 1.537, 0.3);
        let (field, coarse, scan, o) = room_fields(truth);
        let window = Window { linear: 0.3, angular: 0.2 };
        let guess = Pose2::new(truth.x, truth.y, truth.theta - 0.215);
        let m = correlative(&field, &coarse, &scan, guess, window, 6);
        assert!(m.score >= o.recovery_score, "the edge fits well: {m:?}");
        assert!((m.pose.theta - guess.theta).abs() >= 0.9 * window.angular, "at the edge: {m:?}");
        let (anchor, found) =
            recover(&field, &coarse, &scan, guess, 0.0, window, &m, &o).expect("searched beyond");
        assert!((anchor.theta - truth.theta).abs() < 0.01, "{anchor:?}");
        assert!((found.pose.theta - truth.theta).abs() < 0.01 && found.score > m.score, "{found:?} {m:?}");
        // Well inside the window, a match that fits well is left alone.
        let near = Pose2::new(truth.x, truth.y, truth.theta - 0.1);
        let m = correlative(&field, &coarse, &scan, near, window, 6);
        assert_eq!(recover(&field, &coarse, &scan, near, 0.0, window, &m, &o), None);
    }

    #[test]
    fn at_coarse_cells_the_recovery_asks_for_as_much_wall_not_as_many_points() {
        // The odometry missed a third of a turn; the scan shows the room's walls as 40 points,
        // as many as a scan keeps of about 4 m of wall at 10 cm cells, of 2 m at 5 cm.
        let truth = Pose2::new(2.013, 1.537, 0.3);
        let (walls, scan) = room_seen_from(truth);
        let scan: Vec<[f64; 2]> = scan.iter().step_by(scan.len().div_ceil(40)).copied().collect();
        assert!((35..=40).contains(&scan.len()), "{}", scan.len());
        let guess = Pose2::new(truth.x, truth.y, truth.theta - 0.6);
        let rays: Vec<Segment> = walls.iter().map(|w| ([truth.x, truth.y], *w)).collect();
        let window = Window { linear: 0.3, angular: 0.2 };
        let recovered = |resolution: f64, travelled: f64| {
            let o = MapperOptions { resolution, ..MapperOptions::default() };
            let field = LikelihoodField::new(&walls, o.resolution, o.sigma, 1.5).with_unknown(&rays);
            let coarse = field.max_pooled(4);
            let m = correlative(&field, &coarse, &scan, guess, window, 6);
            assert!(m.score < o.recovery_score, "at {resolution}: {m:?}");
            recover(&field, &coarse, &scan, guess, travelled, window, &m, &o)
        };
        let (anchor, _) = recovered(0.1, 0.0).expect("at 10 cm cells, 40 points are enough wall");
        assert!((anchor.theta - truth.theta).abs() < 0.05, "{anchor:?}");
        assert_eq!(recovered(0.05, 0.0), None, "at 5 cm cells, 40 points are too few");
        // The same turn missed over a drive of 1.5 m would have put the position 0.45 m off
        // (`heading_slip`), past the window the position is searched in about the odometry's:
        // not taken for a slip. Over 0.5 m (0.15 m off), it is.
        assert!(recovered(0.1, 0.5).is_some());
        assert_eq!(recovered(0.1, 1.5), None, "0.45 m off, past a 0.3 m window");
    }

    #[test]
    fn a_turn_the_scan_before_contradicts_is_not_taken() {
        // The room above, a third of a turn missed, at 10 cm cells (where the map takes it).
        let truth = Pose2::new(2.013, 1.537, 0.3);
        let (walls, scan) = room_seen_from(truth);
        let scan: Vec<[f64; 2]> = scan.iter().step_by(scan.len().div_ceil(40)).copied().collect();
        let guess = Pose2::new(truth.x, truth.y, truth.theta - 0.6);
        let rays: Vec<Segment> = walls.iter().map(|w| ([truth.x, truth.y], *w)).collect();
        let window = Window { linear: 0.3, angular: 0.2 };
        let o = MapperOptions { resolution: 0.1, ..MapperOptions::default() };
        let field = LikelihoodField::new(&walls, o.resolution, o.sigma, 1.5).with_unknown(&rays);
        let coarse = field.max_pooled(4);
        let m = correlative(&field, &coarse, &scan, guess, window, 6);
        let (anchor, found) = recover(&field, &coarse, &scan, guess, 0.0, window, &m, &o).expect("the map");
        assert!((anchor.theta - truth.theta).abs() < 0.05, "{anchor:?}");
        // The scan before, seen from `at`, as the mapper holds it: in the world.
        let before = |at: Pose2| in_world(&scan, at);
        // Taken on the spot before the turn the odometry missed, it fits this scan turned.
        assert!(!before_prefers_prediction(&before(truth), &scan, guess, found.pose, RECOVERY_MARGIN, &o));
        // It fits this scan where the odometry has it: the map's fit a third of a turn away is
        // a look-alike, whatever its score.
        assert!(before_prefers_prediction(&before(guess), &scan, guess, found.pose, RECOVERY_MARGIN, &o));
        // Too few points before to tell.
        assert!(!before_prefers_prediction(&before(guess)[..10], &scan, guess, found.pose, 0.0, &o));
        // Where it fits both alike, only a margin tells.
        assert!(!before_prefers_prediction(&before(guess), &scan, guess, guess, 0.0, &o));
    }

    #[test]
    fn the_odometry_gate_is_its_noise_over_the_interval() {
        // A metre's drive: 0.12 m and 1.4° by the model.
        let h = odometry_information(&Pose2::new(1.0, 0.0, 0.0));
        let guess = Pose2::new(3.0, 4.0, 1.0);
        let off = |x: f64, y: f64, theta: f64| guess.compose(&Pose2::new(x, y, theta));
        assert!(!beyond_odometry(guess, off(0.0, 0.3, 0.0), &h), "2.5 σ aside");
        assert!(beyond_odometry(guess, off(0.0, 0.5, 0.0), &h), "4.2 σ aside");
        assert!(!beyond_odometry(guess, off(0.25, 0.0, 0.04), &h));
        assert!(beyond_odometry(guess, off(0.0, 0.0, 8f64.to_radians()), &h), "5.6 σ turned");
        // Over 5 m of driving, half a metre is within the odometry's reach.
        let h = odometry_information(&Pose2::new(5.0, 0.0, 0.0));
        assert!(!beyond_odometry(guess, off(0.0, 0.5, 0.0), &h));
    }

    #[test]
    fn only_a_matched_scan_before_is_asked() {
        let mut mapper = Mapper::new(MapperOptions::default());
        assert!(mapper.scan_before(0).is_empty());
        let points = vec![[1.0, 0.0], [0.0, 2.0]];
        for (i, matched) in [(0, false), (1, true)] {
            mapper.nodes.push(Node {
                time: Time::from_secs_f64(i as f64),
                pose: Pose2::new(1.0, 2.0, std::f64::consts::FRAC_PI_2),
                odom: Pose2::default(),
                points: points.clone(),
                scan: LaserScan::default(),
                travel: 0.0,
                matched,
            });
        }
        assert!(mapper.scan_before(1).is_empty(), "placed by the odometry alone");
        let placed = mapper.scan_before(2);
        let expected = [[1.0, 3.0], [-1.0, 2.0]];
        assert!(placed.iter().zip(expected).all(|(p, e)| (p[0] - e[0]).abs() + (p[1] - e[1]).abs() < 1e-12));
    }

    #[test]
    fn a_scan_of_new_space_is_not_turned_half_round_onto_the_map_by_the_recovery() {
        // A rectangular room, 8 m × 3 m, the same turned half round about its centre. The map
        // holds its left half (the robot looked that way); the robot, at the centre, now faces
        // right with a 180° laser: the scan sees only the unknown half, so its match scores low,
        // and turned half round it would lie exactly on the known half.
        let wall = |a: [f64; 2], b: [f64; 2]| {
            let n = ((b[0] - a[0]).hypot(b[1] - a[1]) / 0.025).ceil() as usize;
            (0..n).map(move |i| {
                let t = i as f64 / n as f64;
                [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]
            })
        };
        let room: Vec<[f64; 2]> = [
            ([-4.0, -1.5], [4.0, -1.5]),
            ([4.0, -1.5], [4.0, 1.5]),
            ([4.0, 1.5], [-4.0, 1.5]),
            ([-4.0, 1.5], [-4.0, -1.5]),
        ]
        .into_iter()
        .flat_map(|(a, b)| wall(a, b))
        .collect();
        let known: Vec<[f64; 2]> = room.iter().filter(|p| p[0] < 0.0).copied().collect();
        let rays: Vec<Segment> = known.iter().map(|w| ([0.0, 0.0], *w)).collect();
        let o = MapperOptions::default();
        let field = LikelihoodField::new(&known, o.resolution, o.sigma, 1.5).with_unknown(&rays);
        let coarse = field.max_pooled(4);
        let scan: Vec<[f64; 2]> = room.iter().filter(|p| p[0] > 0.05).step_by(2).copied().collect();
        let flipped = Pose2::new(0.0, 0.0, std::f64::consts::PI);
        assert!(
            crate::matcher::score(&field, &scan, flipped) > 0.9,
            "turned half round, the scan fits the map"
        );
        let guess = Pose2::default();
        let window = o.window.widened(&Pose2::new(0.1, 0.0, 0.2));
        let m = correlative(&field, &coarse, &scan, guess, window, 6);
        assert!(m.score < 0.3, "{m:?}");
        match recover(&field, &coarse, &scan, guess, 0.1, window, &m, &o) {
            None => {}
            Some((anchor, m)) => panic!("turned to {anchor:?} ({m:?}): the odometry's heading was right"),
        }
    }

    #[test]
    fn a_closure_is_as_sure_as_its_spread_where_its_scan_pins_best() {
        // A corridor along world x, the robot facing along it: pinned across.
        let h = Matrix3::new(2.0, 0.0, 0.0, 0.0, 200.0, 0.0, 0.0, 0.0, 9.0);
        let info = closure_information(&h, 0.1, 0.0);
        assert!((info[(1, 1)] - 100.0).abs() < 1e-9 && (info[(0, 0)] - 1.0).abs() < 1e-9, "{info}");
        assert_eq!(info[(2, 2)], 4000.0);
        // Facing across it (up world y), the same in the robot's frame is turned.
        let turned = closure_information(&h, 0.1, std::f64::consts::FRAC_PI_2);
        assert!((turned[(0, 0)] - 100.0).abs() < 1e-9 && (turned[(1, 1)] - 1.0).abs() < 1e-9, "{turned}");
        // A spread under 3 cm claims no more than 3 cm.
        assert!((closure_information(&h, 0.001, 0.0)[(1, 1)] - 1.0 / 0.0009).abs() < 1e-6);
    }

    #[test]
    fn conditioning_is_one_for_a_corner_and_near_zero_for_a_corridor() {
        let corner = Matrix3::new(50.0, 0.0, 0.0, 0.0, 50.0, 0.0, 0.0, 0.0, 9.0);
        assert!((translation_conditioning(&corner) - 1.0).abs() < 1e-12);
        // A corridor along a diagonal: strong across it, nothing along it.
        let (c, s) = (0.6f64, 0.8f64);
        let across = 80.0;
        let corridor = Matrix3::new(
            across * s * s,
            -across * s * c,
            0.0,
            -across * s * c,
            across * c * c,
            0.0,
            0.0,
            0.0,
            9.0,
        );
        assert!(translation_conditioning(&corridor) < 1e-9);
        assert_eq!(translation_conditioning(&Matrix3::zeros()), 0.0);
    }
}
