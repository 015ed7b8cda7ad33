//! The SLAM front end and back end together: scans in, optimised poses out.
//!
//! Here: the options, the graph's nodes, and the front end (each scan matched against the local
//! map of the latest key scans, then chained to the one before). Its parts, one idea each:
//! `recovery` (what a match far from the odometry must pass: a missed turn, a look-alike),
//! `closures` (loop closures found online) and `finish` (the end of the log: the final search
//! against submaps, and the last pass).

use std::sync::Arc;

use rfidbot_gridmap::floor_index;
use rfidbot_msgs::{LaserScan, Pose2, Time};

use crate::beams::{BeamDirections, LaserFrame};
use crate::calibration::{OdometryCalibration, SEGMENT_METRES};
use crate::cell_means::{CellTable, cell_means};
use crate::corners::Corners;
use crate::graph::{Edge, diagonal, in_frame, optimize};
use crate::likelihood::{LikelihoodField, Seen, Segment, Shadow};
use crate::local_field::LocalField;
use crate::matcher::{FULL_COVERAGE, Window, correlative, coverage, hessian, refine, weak_prior};
use crate::odometry_noise::OdometryNoise;
use crate::uncertainty::{Adjacency, Drift};

mod closures;
mod finish;
mod recovery;
#[cfg(test)]
mod test_rooms;

use recovery::{
    RECOVERY_MARGIN, before_prefers_prediction, beyond_odometry, fits_shared_better, overlaps_at_prediction,
    recover,
};

/// Beams this far apart (radians, 0.45°) or more are wide: a SICK's 1° (0.5° in its fine modes)
/// against a URG's 0.35°. A wall seen through them is a row of readings 0.3–1 m apart from a
/// few metres on, along a corridor wherever it is more than 4 m away; through fine beams, only
/// where it is seen at under 6° (5 m away), along it from its end. There the straight joins,
/// a few dozen in a log, changed only which of two near-equal closures won.
const WIDE_BEAMS: f64 = 0.45 * std::f64::consts::PI / 180.0;

/// Options, with defaults that suit 2-D laser logs of buildings.
#[derive(Clone, Debug, PartialEq)]
pub struct MapperOptions {
    /// Cell size of the likelihood fields scans are matched on, metres (and of the points a
    /// scan keeps: one per cell, the mean of its endpoints there). Not the written map's:
    /// [`crate::occupancy::render`] takes its own, so a finer or coarser map does not change
    /// how the scans are matched.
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
    /// When nothing fits in [`loop_window`](Self::loop_window) and the graph is unsure by
    /// more, a closure across a corridor only (no information along it) is searched for out
    /// to this, metres: past the window's 1.2 m, within the corridor's own width and short of
    /// the next corridor over (dense hall-ring's second lap came back into its south corridor
    /// 1.13 m off across it, every search's best 1.30 m out, and stayed there).
    pub loop_across_reach: f64,
    /// When the graph's uncertainty is wider than [`loop_window`](Self::loop_window) (a long
    /// stretch of odometry alone: an open hall, a courtyard) and the search within it found
    /// nothing, the candidate is searched again in a window up to this wide. Such a closure
    /// is only taken when the next wide search, within
    /// [`loop_confirm_travel`](Self::loop_confirm_travel), finds one that moves the graph the
    /// same way: a wide window lets look-alikes in. Within it too the window is the graph's
    /// three standard deviations: this bounds the search's cost only where the graph is unsure
    /// by metres (7 m, as Cartographer's global search; hall-ring with a scan every 3 s came
    /// back from its 280 m loop 4.7 m off, past the 3 m a window of 4 m takes, its outer
    /// quarter refused: its map 2.4 m off, 0.48 m at 7 m).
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
    /// Consecutive readings farther apart than [`wall_gap`](Self::wall_gap), but closer than
    /// this, are one wall when the reading before or after them lies on their line (metres):
    /// a wall seen at a grazing angle. Farther apart than a doorway is wide, two readings on
    /// one line may be two walls either side of a doorway the beams passed between.
    pub wall_gap_straight: f64,
    /// How far off their line that reading may lie, as a share of its distance along it.
    pub wall_straightness: f64,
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
            loop_across_reach: 2.0,
            loop_window_wide: Window { linear: 7.0, angular: 0.45 },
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
            wall_gap_straight: 1.0,
            wall_straightness: 0.02,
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
    /// Scans with too few points to match (or before there was a map to match against): the
    /// odometry's prediction alone.
    pub unmeasured: usize,
    /// Loop closures accepted.
    pub loops_accepted: usize,
    /// Loop candidates tried and rejected.
    pub loops_rejected: usize,
    /// Of the closures accepted, those that agreed with the graph (no optimisation then).
    pub loops_settled: usize,
    /// Of the closures accepted, those found in a wide window and confirmed by a second.
    pub loops_wide: usize,
    /// Of the closures accepted, those across a corridor only (nothing along it to match).
    pub loops_across: usize,
    /// Of the closures accepted, those taken out again: a wide closure confirmed later put
    /// their scans elsewhere.
    pub loops_withdrawn: usize,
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

/// How far the correlative search's near-best translations may spread along the way the robot
/// went (standard deviation, in coarse cells: all but a few hundredths of their weight in one
/// cell) for an interval to teach the distance calibration.
const PINNED_SPREAD: f64 = 0.25;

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
    /// The scan's endpoints in the robot frame (thinned to one a cell: the mean of those in it).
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
    geometries: std::collections::VecDeque<(usize, Arc<ScanGeometry>)>,
    /// The same, of older scans.
    old_geometries: std::collections::VecDeque<(usize, Arc<ScanGeometry>)>,
    /// Where [`world_map`](Self::world_map) merges the walls' points.
    cells: CellTable,
    /// The directions of the latest scan's beams.
    beams: BeamDirections,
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
    /// How many holds since, from the same stretch of old path, agreed with it.
    agreed: usize,
    /// For a closure across a corridor only, the corridor's axis in the world (radians):
    /// along it the closure has the scan where the graph had it, which others need not agree
    /// with.
    axis: Option<f64>,
}

/// What a scan contributes to a likelihood field, in the robot frame.
#[derive(Clone, Debug, Default)]
struct ScanGeometry {
    /// Segments known to be seen from any side: beams and walls.
    seen: Vec<Segment>,
    /// The shadows behind the walls, each from a wall's sample along its normal away from the
    /// laser: seen only through the wall's face.
    shadows: Vec<Shadow>,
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

    /// Endpoints of a scan's usable readings in the robot frame, thinned to one per cell: the
    /// mean of the endpoints that fall in it, cells in the order the beams first reach them.
    ///
    /// The mean, not the first endpoint in beam order: which of a wall's noisy readings reaches
    /// a cell first depends on the direction of the sweep, so first-come points lean the walls
    /// round one way, more with range, and each scan matches a little turned, a bias that adds
    /// up along a corridor not aligned with the grid (the scans' order reversed, it turns the
    /// other way).
    pub fn scan_points(&self, scan: &LaserScan) -> Vec<[f64; 2]> {
        let o = &self.options;
        let usable = self.usable(scan);
        let mut cells = foldhash::HashMap::default();
        // Per cell: the sums of x and y, and the count.
        let mut sums: Vec<(f64, f64, f64)> = Vec::new();
        let (laser, directions) = (LaserFrame::new(&o.laser), self.beams.of_scan(scan));
        for (i, &r) in scan.ranges.iter().enumerate() {
            if !usable[i] {
                continue;
            }
            let [x, y] = laser.point(f64::from(r), directions[i]);
            let key = (floor_index(x / o.resolution), floor_index(y / o.resolution));
            let j = *cells.entry(key).or_insert_with(|| {
                sums.push((0.0, 0.0, 0.0));
                sums.len() - 1
            });
            let s = &mut sums[j];
            *s = (s.0 + x, s.1 + y, s.2 + 1.0);
        }
        // Every scan's points are kept to the end: collected into a vector of their own size.
        sums.iter().map(|&(x, y, n)| [x / n, y / n]).collect()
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
    /// range, or a dark, shiny or glass surface well within it). The walls between the beams'
    /// ends were seen too, and so, as far as the field reaches, is the space just behind them:
    /// a point that lands there went through a wall and is scored as such (were it unknown,
    /// only the points short of a wall would count, and each would pull the scan onto the
    /// wall: forwards, approaching one).
    /// Behind a wall, not past its end: the shadow falls along the wall's normal. Next to a
    /// door jamb's base (a corner that opens towards the laser, a short face beside it), it is
    /// no deeper than the sample is from that corner (but half a cell): behind a jamb is the
    /// corridor beyond it, not wall (see `corners`). A shadow is known only from the face's
    /// side: a scan from the other side sees the wall's far face in it, a wall's thickness from
    /// the face the map saw, and scored there each match was pulled back by it (office-grid's
    /// map came out 0.31 % short with perfect odometry). So a shadow keeps the normal of its
    /// face, measured along the run of joined wall about it ([`face_chords`]), and is scored
    /// only by rays through that face (see `faces`).
    ///
    /// Walls: the [`wall_segments`](Self::wall_segments) sampled every half cell. A wall seen
    /// far away or at a grazing angle is a row of dots 10 cm to metres apart; a field of dots
    /// dips between them, and those dips pull a scan along the wall (along a corridor, back
    /// towards where the map is dense, or, where a wide-beamed laser's dots lie metres apart,
    /// a few centimetres either way with each scan).
    fn scan_geometry(&self, scan: &LaserScan) -> ScanGeometry {
        let o = &self.options;
        let shadow = 3.0 * o.sigma;
        let half = o.resolution / 2.0;
        let laser = o.laser;
        let usable = self.usable(scan);
        let nothing_within = f64::from(scan.range_max).min(o.max_range) * (1.0 - 2.0 * o.range_margin);
        let step = ray_step(scan.angle_increment, o.resolution);
        let (frame, directions) = (LaserFrame::new(&laser), self.beams.of_scan(scan));
        // Each wall segment with the half cells it is sampled in.
        let wall_segments = self.wall_segments(scan, &usable);
        let corners = Corners::of(&wall_segments, [laser.x, laser.y]);
        let segments: Vec<(Segment, f64, usize)> = wall_segments
            .into_iter()
            .map(|(a, b)| {
                let length = (b[0] - a[0]).hypot(b[1] - a[1]);
                ((a, b), length, (length / half).ceil().max(1.0) as usize)
            })
            .collect();
        // Allocated at their final size (grown a push at a time, their reallocations and
        // copying were a third of the work).
        let samples: usize = segments.iter().map(|(_, _, steps)| steps + 1).sum();
        let mut seen = Vec::with_capacity(scan.ranges.len().div_ceil(step) + segments.len());
        let (mut shadows, mut walls) = (Vec::with_capacity(samples), Vec::with_capacity(samples));
        for (i, &r) in scan.ranges.iter().enumerate().step_by(step) {
            let length = if usable[i] {
                f64::from(r)
            } else if r == 0.0 {
                nothing_within
            } else {
                continue;
            };
            seen.push(([laser.x, laser.y], frame.point(length, directions[i])));
        }
        let chords = face_chords(&segments, FACE_SPAN * o.sigma);
        for (k, (((a, b), length, steps), chord)) in segments.into_iter().zip(chords).enumerate() {
            seen.push((a, b));
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            // Away from the laser: the normal of `[ux, uy]`, or the beam for a lone reading.
            let away = |ux: f64, uy: f64, length: f64| {
                let (mut nx, mut ny) = if length > 1e-9 {
                    (-uy / length, ux / length)
                } else {
                    let (bx, by) = (a[0] - laser.x, a[1] - laser.y);
                    let r = bx.hypot(by).max(1e-9);
                    (bx / r, by / r)
                };
                if nx * (a[0] - laser.x) + ny * (a[1] - laser.y) < 0.0 {
                    (nx, ny) = (-nx, -ny);
                }
                [nx, ny]
            };
            // The shadow falls along the segment's own normal; the face it is seen through
            // is the run's (one segment's direction is mostly the readings' noise).
            let [nx, ny] = away(dx, dy, length);
            let face = away(chord[0], chord[1], chord[0].hypot(chord[1]));
            for i in 0..=steps {
                let t = i as f64 / steps as f64;
                let p = [a[0] + t * dx, a[1] + t * dy];
                let depth = shadow.min(corners.distance(k, p).max(half));
                shadows.push(((p, [p[0] + nx * depth, p[1] + ny * depth]), face));
                walls.push(p);
            }
        }
        ScanGeometry { seen, shadows, walls }
    }

    /// Node `i`'s [`ScanGeometry`], from the cache of the latest ones when it is there.
    ///
    /// Two caches: one of the scans the local map is built from, one of older scans (the loop
    /// closures' maps), so that a loop search does not push the local map's scans out.
    fn geometry(&mut self, i: usize) -> Arc<ScanGeometry> {
        let o = &self.options;
        let first_local = self.keys.len().saturating_sub(o.local_scans + o.local_rebuild + 1);
        let local = self.keys.get(first_local).is_none_or(|&k| i >= k);
        let capacity = if local { 2 * o.local_scans + 2 } else { 4 * o.loop_map_scans + 4 };
        let cache = if local { &self.geometries } else { &self.old_geometries };
        if let Some((_, g)) = cache.iter().find(|(j, _)| *j == i) {
            return g.clone();
        }
        let g = Arc::new(self.scan_geometry(&self.nodes[i].scan));
        let cache = if local { &mut self.geometries } else { &mut self.old_geometries };
        if cache.len() >= capacity {
            cache.pop_front();
        }
        cache.push_back((i, g.clone()));
        g
    }

    /// The field's material for scans `nodes` in the world: the seen segments, and the walls
    /// as one point (their mean) per half cell.
    fn world_map(&mut self, nodes: &[usize]) -> (Vec<[f64; 2]>, Seen) {
        let geometries: Vec<_> = nodes.iter().map(|&i| self.geometry(i)).collect();
        let mut cells = std::mem::take(&mut self.cells);
        let map = self.assemble(nodes, &geometries, Some(&mut cells));
        self.cells = cells;
        map
    }

    /// [`world_map`](Self::world_map) from scan geometries looked up in `geometries` (each
    /// worked out if it is not there): for work done in parallel, where the caches cannot be
    /// shared. The same map.
    fn world_map_from(
        &self,
        nodes: &[usize],
        geometries: &foldhash::HashMap<usize, Arc<ScanGeometry>>,
    ) -> (Vec<[f64; 2]>, Seen) {
        let found: Vec<_> = nodes
            .iter()
            .map(|i| {
                geometries
                    .get(i)
                    .cloned()
                    .unwrap_or_else(|| Arc::new(self.scan_geometry(&self.nodes[*i].scan)))
            })
            .collect();
        self.assemble(nodes, &found, None)
    }

    /// [`world_map`](Self::world_map) of scans `nodes` whose geometries are `geometries`, the
    /// walls' points merged in `cells` ([`cell_means`]).
    fn assemble(
        &self,
        nodes: &[usize],
        geometries: &[Arc<ScanGeometry>],
        cells: Option<&mut CellTable>,
    ) -> (Vec<[f64; 2]>, Seen) {
        let half = self.options.resolution / 2.0;
        let mut walls: Vec<[f64; 2]> = Vec::with_capacity(geometries.iter().map(|g| g.walls.len()).sum());
        let mut seen = Seen {
            rays: Vec::with_capacity(geometries.iter().map(|g| g.seen.len()).sum()),
            shadows: Vec::with_capacity(geometries.iter().map(|g| g.shadows.len()).sum()),
        };
        for (&i, g) in nodes.iter().zip(geometries) {
            let pose = self.nodes[i].pose;
            let (s, c) = pose.theta.sin_cos();
            let world = |p: &[f64; 2]| [pose.x + c * p[0] - s * p[1], pose.y + s * p[0] + c * p[1]];
            seen.rays.extend(g.seen.iter().map(|(a, b)| (world(a), world(b))));
            let turn = |n: &[f64; 2]| [c * n[0] - s * n[1], s * n[0] + c * n[1]];
            seen.shadows.extend(g.shadows.iter().map(|((a, b), n)| ((world(a), world(b)), turn(n))));
            walls.extend(g.walls.iter().map(world));
        }
        (cell_means(&walls, half, cells), seen)
    }

    /// A scan's usable readings as wall segments in the robot frame: consecutive readings less
    /// than [`MapperOptions::wall_gap`] apart are joined (the surface between them was seen,
    /// the beams merely missed it), and so are consecutive readings up to
    /// [`MapperOptions::wall_gap_straight`] apart that lie on one straight line with the
    /// reading before or after them (a wall seen at a grazing angle, its readings spread along
    /// it), when the beams are [`WIDE_BEAMS`] apart or more; a reading with no such neighbour
    /// is a segment of length zero. `usable`: [`usable`](Self::usable) of the scan.
    fn wall_segments(&self, scan: &LaserScan, usable: &[bool]) -> Vec<Segment> {
        let o = &self.options;
        let straight = if scan.angle_increment.abs() >= WIDE_BEAMS { o.wall_gap_straight } else { 0.0 };
        // The usable readings in beam order: their beam and endpoint.
        let (laser, directions) = (LaserFrame::new(&o.laser), self.beams.of_scan(scan));
        let hits: Vec<(usize, [f64; 2])> = scan
            .ranges
            .iter()
            .enumerate()
            .filter(|&(i, _)| usable[i])
            .map(|(i, &r)| (i, laser.point(f64::from(r), directions[i])))
            .collect();
        // Whether hits `a` and `b` (consecutive beams) are joined.
        let adjacent = |a: usize, b: usize| hits[a].0 + 1 == hits[b].0;
        let joined = |a: usize, b: usize| {
            let (p, q) = (hits[a].1, hits[b].1);
            let gap = (q[0] - p[0]).hypot(q[1] - p[1]);
            if gap < o.wall_gap {
                return true;
            }
            if gap >= straight {
                return false;
            }
            // The hit beyond either end, on the line through these two, past its end and about
            // as far from it as they are apart (a grazing wall's readings spread out steadily).
            let (ux, uy) = ((q[0] - p[0]) / gap, (q[1] - p[1]) / gap);
            let on_line = |c: [f64; 2], from: [f64; 2]| {
                let (dx, dy) = (c[0] - from[0], c[1] - from[1]);
                let along = (dx * ux + dy * uy).abs();
                along >= gap / 2.0 && (ux * dy - uy * dx).abs() <= o.wall_straightness * along
            };
            let before = a.checked_sub(1).filter(|&z| adjacent(z, a)).is_some_and(|z| {
                let c = hits[z].1;
                ((c[0] - p[0]) * (q[0] - p[0]) + (c[1] - p[1]) * (q[1] - p[1])) < 0.0 && on_line(c, p)
            });
            let after = (b + 1 < hits.len() && adjacent(b, b + 1)) && {
                let c = hits[b + 1].1;
                ((c[0] - q[0]) * (q[0] - p[0]) + (c[1] - q[1]) * (q[1] - p[1])) > 0.0 && on_line(c, q)
            };
            before || after
        };
        let mut out = Vec::new();
        let mut last_joined = false;
        for b in 1..hits.len() {
            let a = b - 1;
            if adjacent(a, b) && joined(a, b) {
                out.push((hits[a].1, hits[b].1));
                last_joined = true;
            } else {
                if !last_joined {
                    out.push((hits[a].1, hits[a].1));
                }
                last_joined = false;
            }
        }
        if let (Some(&(_, p)), false) = (hits.last(), last_joined) {
            out.push((p, p));
        }
        out
    }

    /// Brings the local map up to date: the key scans since it was built are inserted, or,
    /// when the graph has moved, [`MapperOptions::local_rebuild`] scans have been inserted or
    /// a new one's walls reach off its grid, it is built again from the latest
    /// [`MapperOptions::local_scans`]; false when the map is too small to match against.
    fn local_map(&mut self) -> bool {
        let keys = self.keys.len();
        let mut rebuild = match &self.local {
            None => true,
            Some(m) => {
                m.generation != self.generation || m.inserted + (keys - m.keys) > self.options.local_rebuild
            }
        };
        // The new key scans, to be inserted. But an insertion leaves out the walls that fall
        // off the grid, which reaches only a window past the scans it was built from, while a
        // sparse log's next scan sees metres past the last: the scans after it were matched
        // against a map without most of what it saw (ring-420m every 3 s: 0.57 m ATE RMSE, its
        // first lap's start 1.8 m off along a corridor). So where more than [`MOST_OFF_GRID`]
        // of a new scan's walls would be left out, the map is built again instead.
        let mut inserts = Vec::new();
        if let Some(m) = self.local.as_ref().filter(|m| !rebuild && m.keys < keys) {
            let (from, g) = (m.keys, m.field.fine.geometry);
            for i in from..keys {
                let (points, seen) = self.world_map(&[self.keys[i]]);
                let off = points.iter().filter(|p| g.cell_of(p[0], p[1]).is_none()).count();
                if off as f64 > MOST_OFF_GRID * points.len() as f64 {
                    rebuild = true;
                    break;
                }
                inserts.push((points, seen));
            }
        }
        if rebuild {
            let from = keys.saturating_sub(self.options.local_scans);
            let nodes = self.keys[from..].to_vec();
            let (points, seen) = self.world_map(&nodes);
            let o = &self.options;
            // Margin for the search window; points past it land on unknown space anyway.
            let margin = o.window.linear + 3.0 * o.sigma;
            let mut field = LocalField::build(&points, &seen, o.resolution, o.sigma, margin);
            field.fine = field.fine.with_laser([o.laser.x, o.laser.y]).with_strict_faces();
            self.local = Some(LocalMap { keys, generation: self.generation, inserted: 0, field });
        } else if let Some(m) = self.local.as_mut() {
            for (points, seen) in inserts {
                m.field.insert(&points, &seen);
                m.inserted += 1;
                m.keys += 1;
            }
        }
        self.local.as_ref().is_some_and(|m| m.field.points() >= 20)
    }

    /// Adds a scan taken at `time` with the odometry pose `odom`.
    pub fn add(&mut self, time: Time, odom: Pose2, scan: &LaserScan) {
        if !self.beams.fits(scan) {
            self.beams = BeamDirections::of(scan);
        }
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
        let jumped = !finite(&odom) || !finite(&delta) || delta.x.hypot(delta.y) > self.options.odometry_jump;
        if jumped {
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
        // An interval the scan cannot measure (too few points, no map yet) is the odometry's
        // alone, held as surely as the odometry model says: the odometry's share of a matched
        // interval's information. (A fixed hold of a few decimetres and degrees had let the
        // graph bend a stretch the laser saw nothing of, `seed-test3`'s glass walkway, wherever
        // the closures there pulled it: 0.13 m along it on every lap.) Where the odometry
        // jumped, its "no motion" is a guess: held loosely.
        let nominal = odometry_information(&delta);
        let loose = diagonal(25.0, 25.0, 100.0);
        let mut info = if jumped { loose } else { floored(&nominal) };
        let mut pinned = (false, false);
        // Whether the match pins the turn well enough for the calibration's segment (below).
        let mut turn_on_segment = false;
        let mut matched = false;
        if points.len() >= 10 && self.local_map() {
            let window = o.window.widened(&delta);
            let local = self.local.as_ref().expect("just built");
            let (field, coarse) = (&local.field.fine, &local.field.coarse);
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
                    let mut refined = refine(field, &points, m.pose, anchor, h_prior / 10.0, 15);
                    // Refined from the prediction instead, does the scan fit the part of it
                    // the map knows at both poses much better? Then the search's match bought
                    // its score with more of the scan on known space: a look-alike's.
                    if !recovered && apart(guess, refined.pose) {
                        let from_prediction = refine(field, &points, guess, guess, h_prior / 10.0, 15);
                        if apart(from_prediction.pose, refined.pose)
                            && fits_shared_better(field, &points, from_prediction.pose, refined.pose)
                        {
                            refined = from_prediction;
                        }
                    }
                    // What the search could tell, for the calibration (below).
                    refined.spread = m.spread;
                    (refined, recovered)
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
                // (The bar is the measured motion's: see `pins_motion`.) And only where the
                // search itself could tell how far along the way the robot went the scan lies
                // (a quick match had no search: as its Hessian says): along a corridor the
                // Hessian may feel a door jamb while the search's near-best poses spread along
                // it, and the match then mostly repeats the prediction (on ring-420m and
                // hall-ring with a scan every second, such intervals' errors followed the
                // odometry's with a slope of 0.59): the calibration would learn from itself
                // and wander.
                let heading = self.nodes[k - 1].pose.theta;
                let motion = self.nodes[k - 1].pose.between(&m.pose);
                let (distance_pinned, turn_pinned) = pins_motion(&h_match, &motion, heading);
                let told = way_in_world(&motion, heading).is_some_and(|u| {
                    m.spread.along(u[1].atan2(u[0])) <= PINNED_SPREAD * coarse.geometry.resolution
                });
                // Nor where less of the scan than FULL_COVERAGE lay on known space: there the
                // score favours poses that put more of it there, and the match is drawn towards
                // the map (a scan every 3 s in hall-ring's corridors, a URG seeing 5.6 m, the map
                // behind: the calibration learnt distance ×0.962–0.986 where the truth is ×0.990,
                // and 40 m of the hall, crossed on the odometry alone, came out up to a metre
                // short).
                pinned = (
                    !recovered
                        && distance_pinned
                        && told
                        && coverage(field, &points, m.pose) >= FULL_COVERAGE,
                    !recovered && turn_pinned,
                );
                // The calibration sums a segment's intervals, whose measured turns add up to
                // the turn between its ends: what the scans must pin several times better
                // than the odometry can is the turn over a segment, not each interval's. A
                // scan 2 cm on is turned by the odometry more surely than most matches can
                // tell, and asked that, only the matches the grid favoured passed (the
                // Hessian is larger where the walls lie along its axes: on hall-ring 18 % of
                // the intervals, turned 7° off them 1.5 %, and never a whole segment). Passed
                // only on that lower bar, the interval's turn must also be one the odometry
                // could have made over a segment (within three of its standard deviations):
                // the bar is lowered for the match's noise, not for a turn the match alone
                // claims.
                turn_on_segment = !recovered && h_match[(2, 2)] >= 4.0 * segment_turn_information();
            } else {
                // The scan fits poorly, or contradicts the prediction: the odometry may have
                // slipped. A few decimetres, a few degrees.
                info = loose;
                self.stats.weak_matches += 1;
            }
        } else {
            self.stats.unmeasured += 1;
        }
        let measured = self.nodes[k - 1].pose.between(&pose);
        let turn_measured = pinned.1
            || (turn_on_segment
                && (measured.theta - delta.theta).abs() <= 3.0 / segment_turn_information().sqrt());
        self.calibration.observe(&delta, &measured, pinned.0, turn_measured);
        self.odometry_noise.observe(&predicted, &measured, &nominal, pinned.0, pinned.1);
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

    /// The graph optimised (up to `iterations` of Gauss–Newton, the robust kernel's scale 3
    /// standard deviations), its poses taken: every pose may have moved.
    fn optimize_all(&mut self, iterations: usize) {
        let mut poses: Vec<Pose2> = self.nodes.iter().map(|n| n.pose).collect();
        optimize(&mut poses, &self.edges, iterations, 3.0);
        self.stats.optimizations += 1;
        self.generation += 1;
        for (n, p) in self.nodes.iter_mut().zip(poses) {
            n.pose = p;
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
}

/// Whether two poses of a scan differ by more than its refinement settles to (5 cm, 0.01 rad).
fn apart(a: Pose2, b: Pose2) -> bool {
    let d = a.between(&b);
    d.x.hypot(d.y) > 0.05 || d.theta.abs() > 0.01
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

/// The way a motion (in the frame of its start, which heads `heading` in the world) went, as
/// a unit vector in the world (x, y, 0: where a match's Hessian is); none for a turn on the
/// spot.
fn way_in_world(motion: &Pose2, heading: f64) -> Option<nalgebra::Vector3<f64>> {
    let dist = motion.x.hypot(motion.y);
    (dist > 1e-6).then(|| {
        let (s, c) = heading.sin_cos();
        let (ux, uy) = (motion.x / dist, motion.y / dist);
        nalgebra::Vector3::new(c * ux - s * uy, s * ux + c * uy, 0.0)
    })
}

/// Whether a match whose information is `h` (world frame) measured the interval's motion
/// several times better than the odometry could: its distance along the way the robot went,
/// and its turn. The odometry model's information is asked for the motion the scans
/// measured (`motion`, in the frame of the interval's start, which heads `heading`), never
/// for the odometry's own claim: an interval the odometry overstated claims a larger motion,
/// which the model holds less surely, so asked by its claim the bar is lower exactly where
/// the odometry erred long, and the intervals that teach the calibration are picked by the
/// odometry's error (simulated ring-420m with the Intel logs' hard drift model, a scan every
/// 1.8 s: the intervals the Hessian passed had 2.4 % less true motion per odometry metre than
/// the run's matched intervals as a whole; 0.9 % on average over ten such runs).
///
/// The distance of an interval shorter than a calibration segment ([`SEGMENT_METRES`]) is
/// asked as a segment's: the calibration sums a segment's intervals, so what the scans must
/// pin several times better than the odometry can is the distance over a segment, not each
/// interval's (a scan 2 cm on is placed by the odometry more surely than most matches can
/// tell, and asked that, only the matches the grid favoured passed: a dense log whose walls
/// lie off the grid's axes learnt its distance from no segment at all).
fn pins_motion(h: &nalgebra::Matrix3<f64>, motion: &Pose2, heading: f64) -> (bool, bool) {
    let bar = odometry_information(motion) * 4.0;
    let distance_bar = if motion.x.hypot(motion.y) < SEGMENT_METRES {
        4.0 * segment_information()[(0, 0)]
    } else {
        bar[(0, 0)]
    };
    let distance = way_in_world(motion, heading).is_some_and(|u| u.dot(&(h * u)) >= distance_bar);
    (distance, h[(2, 2)] >= bar[(2, 2)])
}

/// The odometry's information over a calibration segment ([`SEGMENT_METRES`] straight), in
/// [`odometry_information`]'s units.
fn segment_information() -> nalgebra::Matrix3<f64> {
    odometry_information(&Pose2::new(SEGMENT_METRES, 0.0, 0.0))
}

/// [`segment_information`]'s on the turn.
fn segment_turn_information() -> f64 {
    segment_information()[(2, 2)]
}

/// The largest share of a new key scan's walls that may fall off the local map's grid for
/// the scan to be inserted into it ([`Mapper::local_map`]); past it the map is built again.
/// Built again whenever any fell off, a dense log's turns (each new view reaches past the grid
/// a little) rebuilt it far more often, and the dense runs got worse: 71 simulated runs summed
/// 23.0 m against 20.3 m with a quarter, and 25.5 m with a tenth (docs/BENCHMARKS.md).
const MOST_OFF_GRID: f64 = 0.25;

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

/// The span, in spreads, over which a wall's face direction is measured ([`face_chords`]).
const FACE_SPAN: f64 = 4.0;

/// The direction of the face of each of `segments` (wall segments in beam order, with their
/// lengths and samples): the chord of the run of joined segments about it, at least `span`
/// long where the run is (a lone reading's is none). One segment's own direction is the
/// readings' noise: a URG's readings 2 m out are 1.2 cm apart and 2 cm noisy.
fn face_chords(segments: &[(Segment, f64, usize)], span: f64) -> Vec<[f64; 2]> {
    let joined = |k: usize| {
        let (b, a) = (segments[k].0.1, segments[k + 1].0.0);
        b.map(f64::to_bits) == a.map(f64::to_bits)
    };
    let chord = |lo: usize, hi: usize| {
        let (a, b) = (segments[lo].0.0, segments[hi].0.1);
        [b[0] - a[0], b[1] - a[1]]
    };
    (0..segments.len())
        .map(|k| {
            let (mut lo, mut hi) = (k, k);
            loop {
                let c = chord(lo, hi);
                let left = lo > 0 && joined(lo - 1);
                let right = hi + 1 < segments.len() && joined(hi);
                if c[0] * c[0] + c[1] * c[1] >= span * span || !(left || right) {
                    return c;
                }
                lo -= usize::from(left);
                hi += usize::from(right);
            }
        })
        .collect()
}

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

/// `points` (robot frame) placed in the world at `pose`.
fn in_world(points: &[[f64; 2]], pose: Pose2) -> Vec<[f64; 2]> {
    let (s, c) = pose.theta.sin_cos();
    points.iter().map(|q| [pose.x + c * q[0] - s * q[1], pose.y + s * q[0] + c * q[1]]).collect()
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
    fn the_intervals_that_teach_the_calibration_are_not_picked_by_the_odometrys_error() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        // Intervals of 0.2–1 m heading 30° in the world, measured by their matches exactly;
        // the odometry's distance off by 15 % (one standard deviation, no bias), and each
        // match's information along the way about the odometry's bar for the true motion.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let (noise, spread) = (Normal::<f64>::new(0.0, 0.15).unwrap(), Normal::<f64>::new(0.0, 0.5).unwrap());
        let heading = 30f64.to_radians();
        let (mut all, mut passed, mut by_claim) = ((0.0, 0.0), (0.0, 0.0), (0.0, 0.0));
        let mut count = 0;
        for _ in 0..8000 {
            let metres = rand::Rng::random_range(&mut rng, 0.2..1.0);
            let odometry = metres * (1.0 + noise.sample(&mut rng));
            let measured = Pose2::new(metres, 0.0, 0.0);
            let u = way_in_world(&measured, heading).expect("it moved");
            let along = 4.0 * odometry_information(&measured)[(0, 0)] * spread.sample(&mut rng).exp();
            let h = u * u.transpose() * along + diagonal(0.0, 0.0, 1.0);
            all = (all.0 + metres, all.1 + odometry);
            if pins_motion(&h, &measured, heading).0 {
                passed = (passed.0 + metres, passed.1 + odometry);
                count += 1;
            }
            // The bar the odometry's own claim would set, for comparison.
            if pins_motion(&h, &Pose2::new(odometry, 0.0, 0.0), heading).0 {
                by_claim = (by_claim.0 + metres, by_claim.1 + odometry);
            }
        }
        let ratio = |s: (f64, f64)| s.0 / s.1;
        assert!((3200..4800).contains(&count), "about half pass: {count}");
        assert!((ratio(passed) - ratio(all)).abs() < 0.01, "{} against {}", ratio(passed), ratio(all));
        // Asked by the claim, the intervals the odometry overstated pass more often.
        assert!(ratio(by_claim) < ratio(all) - 0.03, "{} against {}", ratio(by_claim), ratio(all));
        // A turn on the spot has no way to pin; its turn is asked by the turn it made.
        let spin = Pose2::new(0.0, 0.0, 0.5);
        let bar = 4.0 * odometry_information(&spin)[(2, 2)];
        assert_eq!(pins_motion(&diagonal(1e9, 1e9, bar * 1.01), &spin, 0.0), (false, true));
        assert_eq!(pins_motion(&diagonal(1e9, 1e9, bar * 0.99), &spin, 0.0), (false, false));
    }

    /// The field of [`wall_ahead`] as the mapper's default options see it: rays, shadows and
    /// faces (the wall x = 3 seen from the origin).
    fn field_of_wall_ahead() -> LikelihoodField {
        let o = MapperOptions::default();
        let g = Mapper::new(o.clone()).scan_geometry(&wall_ahead());
        let seen = Seen { rays: g.seen.clone(), shadows: g.shadows.clone() };
        LikelihoodField::new(&g.walls, o.resolution, o.sigma, 3.5).with_seen(&seen)
    }

    /// A noise-free scan through 1° beams of the wall x = 3 ahead, y within ±4 (the rest: no
    /// return).
    fn wall_ahead() -> LaserScan {
        let increment = 1f64.to_radians();
        LaserScan {
            angle_min: -90f64.to_radians(),
            angle_increment: increment,
            range_min: 0.1,
            range_max: 80.0,
            ranges: (0..181)
                .map(|i| {
                    let a = -std::f64::consts::FRAC_PI_2 + i as f64 * increment;
                    let r = 3.0 / a.cos();
                    if a.cos() > 0.0 && (r * a.sin()).abs() < 4.0 { r as f32 } else { 0.0 }
                })
                .collect(),
            ..Default::default()
        }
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
            let g = mapper.scan_geometry(&wall_ahead());
            let field = LikelihoodField::new(&g.walls, o.resolution, o.sigma, 3.5);
            let geometry = field.geometry;
            let (_, seen, _) = field.with_unknown_mask(&g.seen, &g.shadows);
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

    #[test]
    fn a_walls_far_face_is_not_scored_against_the_face_the_map_saw() {
        // The map saw the wall x = 3 from the origin; the wall is 10 cm thick.
        let field = field_of_wall_ahead();
        let ys: Vec<f64> = (-20..=20).map(|i| f64::from(i) * 0.05).collect();
        // Its far face, 10 cm behind: in the shadow (known to a ray from the map's side) ...
        let far = |y: f64| [3.11, y];
        let from = |at: [f64; 2], p: [f64; 2]| [p[0] - at[0], p[1] - at[1]];
        assert!(ys.iter().all(|&y| field.nearest_seen(far(y)[0], y, from([0.0, y], far(y))) >= 0.0));
        // ... but not to a scan from the other side, head-on or grazing.
        for at in [[6.0, 0.0], [4.5, 3.0], [4.0, -3.0]] {
            let known: Vec<f64> = ys
                .iter()
                .filter(|&&y| {
                    let (p, ray) = (far(y), from(at, far(y)));
                    field.nearest_seen(p[0], p[1], ray) >= 0.0 || field.sample_seen(p[0], p[1], ray).is_some()
                })
                .copied()
                .collect();
            assert!(known.is_empty(), "from {at:?} the far face is known at y = {known:?}");
        }
        // A reading whose noise carried it 4 cm through the face the map saw is scored, the
        // whole of the shadow's depth that is vouched for, from head-on to 60° off.
        for at in [[0.0, 0.0], [1.0, 1.0], [1.5, -1.5]] {
            for &y in &ys {
                let p = [3.04, y];
                let v = field.sample_seen(p[0], p[1], from(at, p));
                assert!(v.is_some_and(|(v, _, _)| v > 0.75), "from {at:?}, y = {y}: {v:?}");
            }
        }
    }

    #[test]
    fn the_local_maps_field_does_not_score_a_walls_far_face_just_past_grazing() {
        // The map saw the wall x = 3 from the origin; its far face, 10 cm behind, is in the
        // shadow. A ray 95° off the face's normal (5° past grazing, from beyond the wall)
        // reads the far face there: the sectors' slack scores it, the strict rule does not.
        let lenient = field_of_wall_ahead();
        let strict = lenient.clone().with_strict_faces();
        let ys: Vec<f64> = (-10..=10).map(|i| f64::from(i) * 0.05).collect();
        let ray = |degrees: f64| [degrees.to_radians().cos(), degrees.to_radians().sin()];
        let known = |field: &LikelihoodField, p: [f64; 2], ray: [f64; 2]| {
            field.nearest_seen(p[0], p[1], ray) >= 0.0 || field.sample_seen(p[0], p[1], ray).is_some()
        };
        for &y in &ys {
            // The face's normal lies at one edge of a sector or the other (its chord is the
            // wall's, give or take rounding): the slack lets the rays on that side through.
            let slack = known(&lenient, [3.11, y], ray(95.0)) || known(&lenient, [3.11, y], ray(-95.0));
            assert!(slack, "y = {y}: the slack no longer scores it");
            assert!(!known(&strict, [3.11, y], ray(95.0)), "y = {y}: scored 5° past grazing");
            assert!(!known(&strict, [3.11, y], ray(-95.0)), "y = {y}: scored 5° past grazing");
        }
        // A reading 4 cm through the face, on a ray 75° off its normal from the map's side,
        // is scored by both.
        for &y in &ys {
            for degrees in [75.0, -75.0, 0.0] {
                let p = [3.04, y];
                assert!(lenient.sample_seen(p[0], p[1], ray(degrees)).is_some(), "y = {y}, {degrees}°");
                assert!(strict.sample_seen(p[0], p[1], ray(degrees)).is_some(), "y = {y}, {degrees}°");
            }
        }
    }

    #[test]
    fn a_point_is_scored_along_its_ray_from_the_laser() {
        // The map saw the wall x = 3 from the origin (its far face 10 cm behind, as above).
        let field = field_of_wall_ahead();
        // A robot on the map's side, heading along the wall (+y) at x = 1.5, whose laser is
        // mounted 3 m to its right (made that far to make the point): the laser is beyond
        // the wall, and what it reads at x = 3.11 is the far face.
        let pose = Pose2::new(1.5, 0.0, std::f64::consts::FRAC_PI_2);
        let points: Vec<[f64; 2]> = (-10..=10).map(|i| [f64::from(i) * 0.1, -1.61]).collect();
        assert!(in_world(&points, pose).iter().all(|w| (w[0] - 3.11).abs() < 1e-9));
        // Taken along rays from the robot's centre, the far face's points cross the face the
        // map saw and are scored against it; from the laser, they are not.
        assert_eq!(coverage(&field, &points, pose), 1.0);
        assert_eq!(coverage(&field.clone().with_laser([0.0, -3.0]), &points, pose), 0.0);
    }

    /// A SICK scan (181 beams at 1°, noise-free, no return past 80 m) from the origin of a
    /// world of wall segments.
    fn sick_scan(walls: &[([f64; 2], [f64; 2])]) -> LaserScan {
        let increment = 1f64.to_radians();
        let ranges = (0..181)
            .map(|i| {
                let (s, c) = (-std::f64::consts::FRAC_PI_2 + i as f64 * increment).sin_cos();
                walls
                    .iter()
                    .filter_map(|&(a, b)| {
                        // The ray t·(c, s) meets a + u·(b − a), u in [0, 1].
                        let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
                        let det = ex * s - ey * c;
                        if det.abs() < 1e-12 {
                            return None;
                        }
                        let t = (ex * a[1] - ey * a[0]) / det;
                        let u = (c * a[1] - s * a[0]) / det;
                        (t > 0.0 && (0.0..=1.0).contains(&u)).then_some(t)
                    })
                    .fold(f64::INFINITY, f64::min)
            })
            .map(|r| if r < 80.0 { r as f32 } else { 0.0 })
            .collect();
        LaserScan {
            angle_min: -std::f64::consts::FRAC_PI_2,
            angle_increment: increment,
            range_min: 0.1,
            range_max: 80.0,
            ranges,
            ..Default::default()
        }
    }

    /// The longest stretch of `x` within `[from, to]` along the wall `y` that the scan's wall
    /// points (every half cell where a wall was seen) leave empty.
    fn widest_gap(walls: &[[f64; 2]], y: f64, from: f64, to: f64) -> f64 {
        let mut xs: Vec<f64> = walls
            .iter()
            .filter(|p| (p[1] - y).abs() < 0.01 && p[0] >= from && p[0] <= to)
            .map(|p| p[0])
            .collect();
        xs.push(from);
        xs.push(to);
        xs.sort_by(f64::total_cmp);
        xs.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max)
    }

    /// A corridor 2 m wide seen through 1° beams: from about 4 m on, its side walls' readings
    /// lie 0.3–1 m apart along them, each a dot in a map of dots whose dips pull a scan along the
    /// corridor (ring-420m with perfect odometry and a scan a second: 0.5 % too long). They
    /// lie on one line, so they are one wall. A doorway the beams saw through, and the wall
    /// behind a pillar's shadow, are not joined to the wall before them.
    #[test]
    fn a_wall_seen_at_a_grazing_angle_is_one_wall_and_a_doorway_a_gap() {
        let mapper = Mapper::new(MapperOptions::default());
        let w = |x0: f64, y0: f64, x1: f64, y1: f64| ([x0, y0], [x1, y1]);
        let corridor = [w(-50.0, 1.0, 50.0, 1.0), w(-50.0, -1.0, 50.0, -1.0), w(50.0, -1.0, 50.0, 1.0)];
        let g = mapper.scan_geometry(&sick_scan(&corridor));
        for y in [1.0, -1.0] {
            // Readings 1° apart at 7 m, a metre off: 0.86 m apart along the wall.
            let gap = widest_gap(&g.walls, y, 1.0, 7.0);
            assert!(gap <= 0.03, "the wall at y = {y} has a gap of {gap:.2} m");
        }
        // With a doorway 1.2 m wide at x 4–5.2 on the left, a room 3 m deep behind it: the
        // beams through it reach the room, and the wall is not drawn across it.
        let mut with_door = vec![w(-50.0, 1.0, 4.0, 1.0), w(5.2, 1.0, 50.0, 1.0), w(4.0, 4.0, 5.2, 4.0)];
        with_door.extend([w(-50.0, -1.0, 50.0, -1.0), w(50.0, -1.0, 50.0, 1.0)]);
        let scan = sick_scan(&with_door);
        let through = scan.ranges.iter().filter(|&&r| r > 3.0 && r < 6.0).count();
        assert!(through >= 2, "the beams see the room through the doorway");
        let g = mapper.scan_geometry(&scan);
        let gap = widest_gap(&g.walls, 1.0, 3.0, 6.0);
        assert!(gap >= 1.0, "the doorway is {gap:.2} m wide in the map");
        // A pillar 0.25 m deep on the right wall at x = 3: the wall hit past its shadow
        // (nearly in line with the pillar's face before it) is not the pillar's.
        let mut with_pillar = corridor.to_vec();
        with_pillar.extend([
            w(3.0, -1.0, 3.0, -0.75),
            w(3.0, -0.75, 3.25, -0.75),
            w(3.25, -0.75, 3.25, -1.0),
        ]);
        let g = mapper.scan_geometry(&sick_scan(&with_pillar));
        let shadow = widest_gap(&g.walls, -1.0, 3.3, 7.0);
        assert!(shadow >= 1.0, "the pillar's shadow ({shadow:.2} m) is not drawn as wall");
    }

    /// `walls` (world) as [`sick_scan`] sees them from `at`.
    fn sick_scan_from(at: Pose2, walls: &[([f64; 2], [f64; 2])]) -> LaserScan {
        let inverse = at.inverse();
        let local = |p: [f64; 2]| {
            let q = inverse.compose(&Pose2::new(p[0], p[1], 0.0));
            [q.x, q.y]
        };
        let walls: Vec<_> = walls.iter().map(|&(a, b)| (local(a), local(b))).collect();
        sick_scan(&walls)
    }

    #[test]
    fn the_local_map_holds_every_wall_the_last_key_scan_saw() {
        // A corridor 2 m wide with door jambs every 3 m, scans 1.5 m apart seeing 8 m: each
        // sees a metre and a half past the last, beyond the grid the local map was built on.
        let w = |x0: f64, y0: f64, x1: f64, y1: f64| ([x0, y0], [x1, y1]);
        let mut world = vec![w(-10.0, 1.0, 60.0, 1.0), w(-10.0, -1.0, 60.0, -1.0)];
        for i in 0..20 {
            let x = 3.0 * i as f64;
            world.extend([w(x, 1.0, x, 0.85), w(x + 1.0, -1.0, x + 1.0, -0.85)]);
        }
        let o = MapperOptions { max_range: 8.0, ..MapperOptions::default() };
        let mut mapper = Mapper::new(o);
        for i in 0..12 {
            let at = Pose2::new(1.5 * i as f64, 0.0, 0.0);
            mapper.add(Time::from_secs_f64(3.0 * i as f64), at, &sick_scan_from(at, &world));
        }
        assert!(mapper.local_map());
        let last = *mapper.keys.last().expect("a key scan");
        assert_eq!(last, 11, "every scan is a key scan");
        let (walls, _) = mapper.world_map(&[last]);
        let field = &mapper.local.as_ref().expect("built").field.fine;
        // Inserted into the grid the map was last built on, 407 of its 432 wall points fell
        // off it: the next scan was matched against a map without most of what this one saw.
        let off = walls.iter().filter(|p| field.geometry.cell_of(p[0], p[1]).is_none()).count();
        assert!(
            off as f64 <= MOST_OFF_GRID * walls.len() as f64,
            "{off} of the last scan's {} wall points are off the map's grid",
            walls.len()
        );
        // And of those on it, all but the far ones along the walls (where the cells in front
        // of a wall seen at a grazing angle lie between beams, unseen) are known: two thirds of
        // the scan at least, where 411 of its 432 were not before.
        let known = |p: &&[f64; 2]| field.sample_known(p[0], p[1]).is_some_and(|(v, _, _)| v >= 0.5);
        let missing = walls.len() - walls.iter().filter(known).count();
        assert!(
            missing * 3 <= walls.len(),
            "{missing} of the last scan's {} wall points are not in the map",
            walls.len()
        );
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

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]

        /// A scan's thinned points do not depend on the direction of its sweep: the scan
        /// mirrored (its readings in the other order, so angle `a`'s reading at `−a`) thins
        /// to the mirror image of its points. Keeping the first point in each cell kept the
        /// readings the sweep reached first, and those lean a wall one way round.
        #[test]
        fn thinning_does_not_depend_on_the_direction_of_the_sweep(
            alpha in -0.5f64..0.5,
            half_width in 0.6f64..1.6,
            offset in -0.4f64..0.4,
            noise in proptest::collection::vec(-0.03f64..0.03, 682),
        ) {
            let laser = Pose2::new(0.13, 0.0, 0.0);
            let mapper = Mapper::new(MapperOptions { laser, ..MapperOptions::default() });
            let (n, reach) = (682, 2.09);
            let increment = 2.0 * reach / (n - 1) as f64;
            // A corridor along `alpha`, its walls `half_width` either side of a line `offset`
            // off the laser; ranges with noise, no return past the URG's 5.6 m.
            let normal = [-alpha.sin(), alpha.cos()];
            let ranges: Vec<f32> = (0..n)
                .map(|i| {
                    let a = -reach + i as f64 * increment;
                    let towards = normal[0] * a.cos() + normal[1] * a.sin();
                    let across = normal[0] * laser.x + normal[1] * laser.y;
                    let r = [offset + half_width, offset - half_width]
                        .into_iter()
                        .map(|c| (c - across) / towards)
                        .filter(|&t| t > 0.0)
                        .fold(f64::INFINITY, f64::min)
                        + noise[i];
                    if r < 5.6 { r as f32 } else { 0.0 }
                })
                .collect();
            let scan = LaserScan {
                angle_min: -reach,
                angle_increment: increment,
                range_min: 0.02,
                range_max: 5.6,
                ranges: ranges.clone(),
                ..Default::default()
            };
            let mirrored = LaserScan { ranges: ranges.into_iter().rev().collect(), ..scan.clone() };
            let sorted = |mut v: Vec<[f64; 2]>| {
                v.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
                v
            };
            let points = sorted(mapper.scan_points(&scan));
            let mirror = sorted(mapper.scan_points(&mirrored).into_iter().map(|[x, y]| [x, -y]).collect());
            proptest::prop_assert!(points.len() > 100);
            proptest::prop_assert_eq!(points.len(), mirror.len());
            for (p, q) in points.iter().zip(&mirror) {
                proptest::prop_assert!((p[0] - q[0]).abs() < 1e-9 && (p[1] - q[1]).abs() < 1e-9, "{p:?} {q:?}");
            }
        }
    }
}
