//! When the odometry fails (a turn on the spot it missed, a wheel that slipped) and when a
//! look-alike fits better than the truth: the checks the scan matcher makes before it takes a
//! match far from the odometry's prediction.

use rfidbot_msgs::{Pose2, normalize_angle};

use super::{Mapper, MapperOptions, in_world};
use crate::likelihood::LikelihoodField;
use crate::matcher::{Match, Window, correlative, coverage, score};

impl Mapper {
    /// The scan before scan `k` in the world, for [`before_prefers_prediction`] to ask; none
    /// if the odometry alone placed it: after a turn the odometry missed there, it would vouch
    /// for the wrong heading at every scan after.
    pub(super) fn scan_before(&self, k: usize) -> Vec<[f64; 2]> {
        match k.checked_sub(1).map(|j| &self.nodes[j]) {
            Some(n) if n.matched => in_world(&n.points, n.pose),
            _ => Vec::new(),
        }
    }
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
pub(super) const RECOVERY_MARGIN: f64 = 0.15;

/// Whether `points` at the odometry's prediction `guess` lie on the field's known space at
/// least [`RECOVERY_OVERLAP`] as much as at `pose`: if not, the scan says nothing against the
/// odometry, however well it fits at `pose`.
pub(super) fn overlaps_at_prediction(
    field: &LikelihoodField,
    points: &[[f64; 2]],
    guess: Pose2,
    pose: Pose2,
) -> bool {
    coverage(field, points, guess) >= RECOVERY_OVERLAP * coverage(field, points, pose)
}

/// How much better (in mean field value, 0–1) the refinement from the prediction must fit
/// the points that both it and the search's match put on known space, for
/// [`fits_shared_better`] to prefer it. Where both are right the two fits differ by a few
/// hundredths at most (0.05 or less in 3 000 such pairs on the 54 sparse runs).
const SHARED_MARGIN: f64 = 0.1;

/// The fewest points on known space at both poses for [`fits_shared_better`] to compare them.
const SHARED_POINTS: usize = 10;

/// Whether `points` at `prediction` (the scan refined from the odometry's prediction) fit
/// the field better than at `found` (the search's match, refined) by more than
/// [`SHARED_MARGIN`], on the points known at both. The search's score counts how much of the
/// scan lies on known space as well as how well it fits there, so a pose that turns a scan
/// of mostly new space onto the map's look-alike (at a corner, with a scan every few
/// seconds: the new corridor's walls onto the corridor behind) may outscore the truth while
/// it moves the part of the scan the map does know off its walls: the shared points tell.
pub(super) fn fits_shared_better(
    field: &LikelihoodField,
    points: &[[f64; 2]],
    prediction: Pose2,
    found: Pose2,
) -> bool {
    let (mut sum_prediction, mut sum_found, mut shared) = (0.0, 0.0, 0usize);
    // Each point's ray from the laser ([`LikelihoodField::laser`]), there in the world.
    let laser = |at: Pose2| in_world(&[field.laser()], at)[0];
    let (from_prediction, from_found) = (laser(prediction), laser(found));
    let ray = |w: [f64; 2], l: [f64; 2]| [w[0] - l[0], w[1] - l[1]];
    for (p, q) in in_world(points, prediction).into_iter().zip(in_world(points, found)) {
        let a = field.nearest_seen(p[0], p[1], ray(p, from_prediction));
        let b = field.nearest_seen(q[0], q[1], ray(q, from_found));
        if a >= 0.0 && b >= 0.0 {
            sum_prediction += f64::from(a);
            sum_found += f64::from(b);
            shared += 1;
        }
    }
    shared >= SHARED_POINTS && (sum_prediction - sum_found) / shared as f64 > SHARED_MARGIN
}

/// The blocks of fine cells (a side) whose maxima the recovery's coarse search sums. The local
/// map's own coarse field pools 4 × 4 for a window of a few tenths of a radian; over a quarter
/// turn either way, on blocks that wide, headings tenths of a radian wrong lay as many points
/// near some wall as the right one lays on them. On intel-drift-hard (at 3, 5 and 10 cm cells,
/// about 100 recoveries searched each), the coarse candidate that leads to the best fine pose
/// of the whole search was among the 6 refined in 91–93 of the searches on blocks of 4 × 4,
/// in 95–97 on blocks of 2 × 2; at 10 cm cells, a turn on the spot of 0.58 rad the odometry
/// missed (scan 835) was refined only on the smaller blocks, and missed it turned the map.
const RECOVERY_POOL: usize = 2;

/// The odometry's gate: χ² of three degrees of freedom at 99.9 %.
const ODOMETRY_GATE: f64 = 16.27;

/// Whether `pose` lies beyond [`ODOMETRY_GATE`] from the odometry's prediction `guess`, by
/// the odometry's information `h` over the interval.
pub(super) fn beyond_odometry(guess: Pose2, pose: Pose2, h: &nalgebra::Matrix3<f64>) -> bool {
    let d = guess.between(&pose);
    let v = nalgebra::Vector3::new(d.x, d.y, d.theta);
    v.dot(&(h * v)) > ODOMETRY_GATE
}

/// Whether `before` (the scan before, in the world: [`Mapper::scan_before`]) fits `points` at
/// the odometry's prediction `guess` by more than `margin` better than at `pose`. The scan
/// before, alone, holds none of the map's look-alikes: where it overlaps this one, it tells
/// the motion between the two; a pose it prefers the odometry's to is a look-alike's.
pub(super) fn before_prefers_prediction(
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
pub(super) fn recovery_points(o: &MapperOptions) -> usize {
    RECOVERY_POINTS.min((RECOVERY_POINTS as f64 * 0.05 / o.resolution).round() as usize)
}

/// A poor match `m`, or one whose heading is at the edge of its window, may be the odometry's
/// failure, not the scan's (a turn on the spot it missed, a wheel that slipped): search the
/// headings within
/// [`MapperOptions::recovery_turn`] of the odometry's, and take what fits well, not merely
/// better (a corridor's glass stretch fits nothing well; a scan of a few points, anywhere).
/// Not beyond, nor at that search's edge (the top of a slope that may go on past it):
/// half-turned, a corridor or a rectangular room looks the same, and the search's pull
/// towards the odometry is too weak to tell a scan of new space from its mirror image on the
/// known half (`seed-test3` with a scan every 4 s: a corner turned, 88° by the odometry, taken
/// for 180° onto the corridor behind, 92° from the odometry's heading and 0.87 against 0.21;
/// the map 8 m off). With the heading found, the position is searched again about the
/// odometry's in the usual window (along a corridor the wide search's position is any): so a
/// heading is taken only where an error growing evenly along the interval (`travelled`
/// metres, by the odometry) would have left the position within that window. (The caller
/// asks the scan before too: [`before_prefers_prediction`].) Returns the new anchor (the
/// odometry's position, the found heading) and its match.
#[allow(clippy::too_many_arguments)]
pub(super) fn recover(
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
    let r = correlative(field, &field.max_pooled(RECOVERY_POOL), points, guess, wide, 6);
    let margin = if at_edge { 0.0 } else { RECOVERY_MARGIN };
    if r.score < m.score + margin || r.score < good {
        return None;
    }
    // Nor, the match not at the window's edge, a heading inside the window: the search had
    // it, and a better fit there is a fit the search missed, not the odometry's failure.
    // (Hall-ring with a scan every 3 s: "recovered" headings 0.01–0.04 rad from the match's,
    // which then left the odometry's heading out of the interval's edge.)
    if !at_edge && normalize_angle(r.pose.theta - guess.theta).abs() < 0.9 * window.angular {
        return None;
    }
    // Nor a heading at the edge of this search's own window, for the same reason: the truth
    // may lie past it, where the recovery does not look (half-turned, the look-alike).
    if normalize_angle(r.pose.theta - guess.theta).abs() >= 0.9 * wide.angular {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::likelihood::Segment;
    use crate::mapper::test_rooms::{fields_seen_from, room_fields, room_seen_from, view_from};
    use crate::mapper::{Node, odometry_information};
    use rfidbot_msgs::{LaserScan, Time};

    #[test]
    fn a_match_that_moves_the_known_part_of_a_scan_off_its_walls_loses_to_the_prediction() {
        // The room seen from its middle. The scan sees its west wall and, off the map, space
        // the map has never seen (unknown wherever the scan is put: no say either way).
        let at = Pose2::new(2.0, 2.0, 0.0);
        let (walls, _) = room_seen_from(at);
        let (field, _) = fields_seen_from(&walls, at, &MapperOptions::default());
        let wall = walls.iter().filter(|w| w[0] == 0.0 && w[1] > 0.5 && w[1] < 4.0).copied();
        let beyond = (0..60).map(|i| [1.0 + 0.05 * i as f64, -4.0]);
        let scan = view_from(at, wall.chain(beyond));
        // A match a quarter metre east has the wall's points in the middle of the room.
        let east = Pose2::new(at.x + 0.25, at.y, at.theta);
        assert!(fits_shared_better(&field, &scan, at, east));
        assert!(!fits_shared_better(&field, &scan, east, at));
        // Along the wall the two fit alike: no reason to prefer either.
        let along = Pose2::new(at.x, at.y + 0.04, at.theta);
        assert!(
            !fits_shared_better(&field, &scan, at, along) && !fits_shared_better(&field, &scan, along, at)
        );
        // Nor is a handful of points on known space a test.
        let few = view_from(at, walls.iter().filter(|w| w[0] == 0.0).take(SHARED_POINTS - 1).copied());
        assert!(!fits_shared_better(&field, &few, at, east));
    }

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
    fn a_better_fit_inside_the_window_is_the_searchs_miss_not_a_failed_odometry() {
        // The odometry is right, and the window's search returned a poor fit 20 cm off the
        // truth, well inside its window: the recovery's search finds the truth, at the
        // odometry's heading, but nothing recovers the odometry there.
        let truth = Pose2::new(2.013, 1.537, 0.3);
        let (field, coarse, scan, o) = room_fields(truth);
        let window = Window { linear: 0.3, angular: 0.2 };
        let off = Pose2::new(truth.x + 0.2, truth.y, truth.theta);
        let missed = Match { pose: off, score: score(&field, &scan, off), spread: Default::default() };
        let fits = score(&field, &scan, truth);
        assert!(
            missed.score < o.recovery_score && fits > missed.score + RECOVERY_MARGIN,
            "{missed:?} {fits}"
        );
        assert_eq!(recover(&field, &coarse, &scan, truth, 0.0, window, &missed, &o), None);
        // The same fit with the odometry's heading 0.4 rad out: the turn is recovered.
        let turned = Pose2::new(truth.x, truth.y, truth.theta - 0.4);
        let missed = Match { pose: Pose2::new(off.x, off.y, turned.theta), ..missed };
        let (anchor, _) = recover(&field, &coarse, &scan, turned, 0.0, window, &missed, &o).expect("turned");
        assert!((anchor.theta - truth.theta).abs() < 0.02, "{anchor:?}");
    }

    #[test]
    fn a_turn_at_the_edge_of_the_recoverys_own_window_is_not_taken() {
        // The odometry missed a turn of 1.2 rad on the spot: recovered. Missed by 1.5 rad (past
        // nine tenths of the recovery's quarter turn), the best heading is at the edge of the
        // search: the truth might lie past it, where the half-turned look-alike would.
        let truth = Pose2::new(2.013, 1.537, 0.3);
        let (field, coarse, scan, o) = room_fields(truth);
        let window = Window { linear: 0.3, angular: 0.2 };
        let recovered = |missed: f64| {
            let guess = Pose2::new(truth.x, truth.y, truth.theta - missed);
            let m = correlative(&field, &coarse, &scan, guess, window, 6);
            assert!(m.score < o.recovery_score, "{missed}: {m:?}");
            recover(&field, &coarse, &scan, guess, 0.0, window, &m, &o)
        };
        let (anchor, _) = recovered(1.2).expect("well inside the recovery's window");
        assert!((anchor.theta - truth.theta).abs() < 0.02, "{anchor:?}");
        assert_eq!(recovered(1.5), None);
        assert!(1.5 >= 0.9 * o.recovery_turn && 1.5 < o.recovery_turn, "inside the window, at its edge");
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
}
