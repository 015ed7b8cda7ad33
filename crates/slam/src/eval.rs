//! Trajectory scores.
//!
//! - The relations metric of Kümmerle et al. 2009 ("On Measuring the Accuracy of SLAM
//!   Algorithms"): for every ground-truth relation δ_ij (the pose at t_j in the frame of the pose
//!   at t_i) the estimate's relation δ*_ij = x_i⁻¹ ⊕ x_j; the error's translation (m) and
//!   rotation (deg), mean ± population standard deviation, and their squares. Poses are matched
//!   to relation times by the nearest timestamp within a tolerance. The numbers are those of
//!   `tools/relations_metric.py`.
//! - The absolute trajectory error against a ground truth after the best rigid alignment.
//! - The relative error against a ground truth: the relations metric over relations made from
//!   the truth, each pose to the first a given distance of true travel on.
//! - The corners: the turn between consecutive straight legs of the path, in the estimate
//!   against the truth (a map whose corridors meet at the wrong angle).

use rfidbot_msgs::Pose2;
use std::f64::consts::PI;

fn wrap(a: f64) -> f64 {
    let mut a = (a + PI) % (2.0 * PI);
    if a <= 0.0 {
        a += 2.0 * PI;
    }
    a - PI
}

/// A pose at a time: `(t, x, y, yaw)`.
pub type Stamped = (f64, f64, f64, f64);

/// A relation: `(t1, t2, x, y, yaw)`.
pub type Relation = (f64, f64, f64, f64, f64);

fn numbers(line: &str) -> Option<Vec<f64>> {
    let toks: Vec<&str> =
        line.split(|c: char| c.is_whitespace() || c == ',').filter(|t| !t.is_empty()).collect();
    let toks: &[&str] =
        if toks.first().is_some_and(|t| t.parse::<f64>().is_err()) { &toks[1..] } else { &toks };
    toks.iter().map(|t| t.parse().ok()).collect()
}

/// The numbers of every line that is not blank or a `#` comment, with its 1-based line number;
/// a line with fewer than 8 numbers is an error naming the line and `expected`.
fn rows(source: &str, text: &str, expected: &str) -> Result<Vec<Vec<f64>>, String> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let s = line.trim();
        if s.is_empty() || s.starts_with('#') {
            continue;
        }
        match numbers(s) {
            Some(v) if v.len() >= 8 => out.push(v),
            _ => return Err(format!("{source}:{}: expected \"{expected}\"", i + 1)),
        }
    }
    Ok(out)
}

/// Reads a relations file (`t1 t2 x y z roll pitch yaw`, an optional leading tag).
pub fn parse_relations(source: &str, text: &str) -> Result<Vec<Relation>, String> {
    Ok(rows(source, text, "t1 t2 x y z roll pitch yaw")?
        .into_iter()
        .map(|v| (v[0], v[1], v[2], v[3], v[7]))
        .collect())
}

/// Reads a TUM trajectory (`t x y z qx qy qz qw`), sorted by time.
pub fn parse_tum(source: &str, text: &str) -> Result<Vec<Stamped>, String> {
    let mut out: Vec<Stamped> = rows(source, text, "t x y z qx qy qz qw")?
        .into_iter()
        .map(|v| {
            let (qx, qy, qz, qw) = (v[4], v[5], v[6], v[7]);
            (v[0], v[1], v[2], (2.0 * (qw * qz + qx * qy)).atan2(1.0 - 2.0 * (qy * qy + qz * qz)))
        })
        .collect();
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    Ok(out)
}

/// The pose nearest `t` within `tolerance`.
pub fn lookup(traj: &[Stamped], t: f64, tolerance: f64) -> Option<(f64, f64, f64)> {
    let i = traj.partition_point(|p| p.0 < t);
    let mut best: Option<(f64, usize)> = None;
    for j in [i.wrapping_sub(1), i] {
        if j < traj.len() {
            let d = (traj[j].0 - t).abs();
            if best.is_none_or(|(bd, _)| d < bd) {
                best = Some((d, j));
            }
        }
    }
    best.filter(|(d, _)| *d <= tolerance).map(|(_, j)| (traj[j].1, traj[j].2, traj[j].3))
}

/// Mean and population standard deviation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeanStd {
    /// Mean.
    pub mean: f64,
    /// Population standard deviation.
    pub std: f64,
}

fn mean_std(v: &[f64]) -> MeanStd {
    let n = v.len() as f64;
    if v.is_empty() {
        return MeanStd { mean: f64::NAN, std: f64::NAN };
    }
    let m = v.iter().sum::<f64>() / n;
    MeanStd { mean: m, std: (v.iter().map(|a| (a - m).powi(2)).sum::<f64>() / n).max(0.0).sqrt() }
}

/// The relations metric's result.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RelationsScore {
    /// Relations in the file.
    pub total: usize,
    /// Relations whose both ends matched a pose.
    pub matched: usize,
    /// |translation error|, m.
    pub trans: MeanStd,
    /// |translation error|², m².
    pub trans_sq: MeanStd,
    /// |rotation error|, degrees.
    pub rot: MeanStd,
    /// |rotation error|², deg².
    pub rot_sq: MeanStd,
    /// The paper's ε: mean squared translation (m²) + mean squared rotation (rad²).
    pub epsilon: f64,
    /// The matched relations neither of whose ends has another relation time within twice the
    /// tolerance: a pose there cannot be either of two relation poses. (Where a log's clock
    /// is coarser than the relations', two relation times a few milliseconds apart may both
    /// match one scan; the relations then disagree with each other, and every trajectory
    /// pays for it.)
    pub unambiguous: Subset,
}

/// The score of a subset of the relations.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Subset {
    /// Relations in it that matched.
    pub matched: usize,
    /// |translation error|, m.
    pub trans: MeanStd,
    /// |rotation error|, degrees.
    pub rot: MeanStd,
}

/// The relation times that have another, different relation time within `window` seconds,
/// sorted.
fn crowded_times(rels: &[Relation], window: f64) -> Vec<f64> {
    let mut times: Vec<f64> = rels.iter().flat_map(|r| [r.0, r.1]).collect();
    times.sort_by(f64::total_cmp);
    times.dedup();
    (0..times.len())
        .filter(|&i| {
            (i > 0 && times[i] - times[i - 1] <= window)
                || (i + 1 < times.len() && times[i + 1] - times[i] <= window)
        })
        .map(|i| times[i])
        .collect()
}

/// Pose `b` in the frame of pose `a` (`x, y, yaw`).
fn seen_from(a: Xyt, b: Xyt) -> Xyt {
    let (c, s) = (a.2.cos(), a.2.sin());
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    (c * dx + s * dy, -s * dx + c * dy, wrap(b.2 - a.2))
}

/// Scores a trajectory against relations.
pub fn relations(rels: &[Relation], traj: &[Stamped], tolerance: f64) -> RelationsScore {
    let mut trans = Vec::new();
    let mut rot = Vec::new();
    let mut rot_rad_sq = Vec::new();
    let crowded = crowded_times(rels, 2.0 * tolerance);
    let is_crowded = |t: f64| crowded.binary_search_by(|c| c.total_cmp(&t)).is_ok();
    let (mut clear_trans, mut clear_rot) = (Vec::new(), Vec::new());
    for &(t1, t2, x, y, yaw) in rels {
        let (Some(p1), Some(p2)) = (lookup(traj, t1, tolerance), lookup(traj, t2, tolerance)) else {
            continue;
        };
        let est = seen_from(p1, p2);
        let et = (x - est.0).hypot(y - est.1);
        let er = wrap(yaw - est.2).abs();
        trans.push(et);
        rot.push(er.to_degrees());
        rot_rad_sq.push(er * er);
        if !is_crowded(t1) && !is_crowded(t2) {
            clear_trans.push(et);
            clear_rot.push(er.to_degrees());
        }
    }
    let sq = |v: &[f64]| v.iter().map(|a| a * a).collect::<Vec<_>>();
    let ts = mean_std(&sq(&trans));
    RelationsScore {
        total: rels.len(),
        matched: trans.len(),
        trans: mean_std(&trans),
        trans_sq: ts,
        rot: mean_std(&rot),
        rot_sq: mean_std(&sq(&rot)),
        epsilon: ts.mean + mean_std(&rot_rad_sq).mean,
        unambiguous: Subset {
            matched: clear_trans.len(),
            trans: mean_std(&clear_trans),
            rot: mean_std(&clear_rot),
        },
    }
}

/// The absolute trajectory error after the best rigid alignment of the estimate onto the truth.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrajectoryError {
    /// Poses matched by time.
    pub matched: usize,
    /// Root mean square of the position errors, m.
    pub rmse: f64,
    /// Largest position error, m.
    pub max: f64,
    /// Mean absolute heading error, degrees.
    pub heading_mean_deg: f64,
}

/// The rigid transform that best lays `estimate` onto `truth` (least squares over the poses
/// that match in time within `tolerance`): `truth ≈ T ∘ estimate`. `None` with fewer than two
/// matched poses.
pub fn rigid_alignment(truth: &[Stamped], estimate: &[Stamped], tolerance: f64) -> Option<Pose2> {
    let pairs = matched_pairs(truth, estimate, tolerance);
    if pairs.len() < 2 {
        return None;
    }
    let n = pairs.len() as f64;
    let (mex, mey) = pairs.iter().fold((0.0, 0.0), |a, (e, _)| (a.0 + e.0, a.1 + e.1));
    let (mtx, mty) = pairs.iter().fold((0.0, 0.0), |a, (_, t)| (a.0 + t.0, a.1 + t.1));
    let (mex, mey, mtx, mty) = (mex / n, mey / n, mtx / n, mty / n);
    let (mut sxx, mut sxy) = (0.0, 0.0);
    for (e, t) in &pairs {
        let (ex, ey, tx, ty) = (e.0 - mex, e.1 - mey, t.0 - mtx, t.1 - mty);
        sxx += ex * tx + ey * ty;
        sxy += ex * ty - ey * tx;
    }
    let rot = sxy.atan2(sxx);
    let (s, c) = rot.sin_cos();
    Some(Pose2::new(mtx - (c * mex - s * mey), mty - (s * mex + c * mey), rot))
}

type Xyt = (f64, f64, f64);

fn matched_pairs(truth: &[Stamped], estimate: &[Stamped], tolerance: f64) -> Vec<(Xyt, Xyt)> {
    estimate.iter().filter_map(|e| lookup(truth, e.0, tolerance).map(|t| ((e.1, e.2, e.3), t))).collect()
}

/// Aligns `estimate` onto `truth` ([`rigid_alignment`]) and measures what remains.
pub fn absolute_error(truth: &[Stamped], estimate: &[Stamped], tolerance: f64) -> Option<TrajectoryError> {
    let t = rigid_alignment(truth, estimate, tolerance)?;
    let pairs = matched_pairs(truth, estimate, tolerance);
    let n = pairs.len() as f64;
    let mut sq = 0.0;
    let mut max: f64 = 0.0;
    let mut heading = 0.0;
    for (e, truth) in &pairs {
        let a = t.compose(&Pose2::new(e.0, e.1, e.2));
        let d = (a.x - truth.0).hypot(a.y - truth.1);
        sq += d * d;
        max = max.max(d);
        heading += wrap(e.2 + t.theta - truth.2).abs().to_degrees();
    }
    Some(TrajectoryError { matched: pairs.len(), rmse: (sq / n).sqrt(), max, heading_mean_deg: heading / n })
}

/// The relations metric ([`relations`]) of `estimate` over relations made from `truth`: each
/// estimate pose matched in time within `tolerance` (in time order) to the first matched one
/// at least `distance` metres of true travel on. What the absolute error hides: a trajectory
/// right on the whole but jittering from scan to scan (or locally right and bent on the whole).
/// By travel, not by scan: a log of a scan a second and one of ten a second compare alike.
/// `None` when no pose is `distance` from another.
pub fn relative_error(
    truth: &[Stamped],
    estimate: &[Stamped],
    tolerance: f64,
    distance: f64,
) -> Option<RelationsScore> {
    let mut ordered = estimate.to_vec();
    ordered.sort_by(|a, b| a.0.total_cmp(&b.0));
    let matched: Vec<(f64, Xyt)> =
        ordered.iter().filter_map(|e| lookup(truth, e.0, tolerance).map(|t| (e.0, t))).collect();
    // True travel up to each matched pose.
    let mut travel = vec![0.0; matched.len()];
    for i in 1..matched.len() {
        let (a, b) = (matched[i - 1].1, matched[i].1);
        travel[i] = travel[i - 1] + (b.0 - a.0).hypot(b.1 - a.1);
    }
    let mut rels: Vec<Relation> = Vec::new();
    let mut j = 0;
    for i in 0..matched.len() {
        j = j.max(i + 1);
        while j < matched.len() && travel[j] - travel[i] < distance {
            j += 1;
        }
        let Some(&(tj, b)) = matched.get(j) else { break };
        let (ti, a) = matched[i];
        let (x, y, yaw) = seen_from(a, b);
        rels.push((ti, tj, x, y, yaw));
    }
    (!rels.is_empty()).then(|| relations(&rels, &ordered, tolerance))
}

/// How long the estimate makes the path, window by window: the path is cut into stretches of
/// at least `window` metres of true travel, and each stretch's chord (start to end) is taken in
/// the estimate and in the truth. Chords, not the sums of steps: a pose's own error lengthens
/// every step it ends, but a chord only by as much as its ends err. Stretches that turned back
/// on themselves (a true chord under half the window) are left out.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathScale {
    /// Stretches measured.
    pub stretches: usize,
    /// Their chords summed in the truth, m.
    pub truth_metres: f64,
    /// ... and in the estimate, m.
    pub estimate_metres: f64,
}

impl PathScale {
    /// The estimate's chords over the truth's: under 1 when the map shrinks along the way.
    pub fn ratio(&self) -> f64 {
        self.estimate_metres / self.truth_metres
    }
}

/// [`PathScale`] of `estimate` against `truth` (poses matched within `tolerance`, in the
/// estimate's time order); `None` when no stretch of `window` metres was driven.
pub fn path_scale(truth: &[Stamped], estimate: &[Stamped], tolerance: f64, window: f64) -> Option<PathScale> {
    let mut ordered = estimate.to_vec();
    ordered.sort_by(|a, b| a.0.total_cmp(&b.0));
    let pairs = matched_pairs(truth, &ordered, tolerance);
    let mut out = PathScale { stretches: 0, truth_metres: 0.0, estimate_metres: 0.0 };
    let mut start = 0;
    let mut travel = 0.0;
    for i in 1..pairs.len() {
        let (a, b) = (pairs[i - 1].1, pairs[i].1);
        travel += (b.0 - a.0).hypot(b.1 - a.1);
        if travel >= window {
            let (e0, t0) = pairs[start];
            let (e1, t1) = pairs[i];
            let chord = (t1.0 - t0.0).hypot(t1.1 - t0.1);
            if chord >= 0.5 * window {
                out.stretches += 1;
                out.truth_metres += chord;
                out.estimate_metres += (e1.0 - e0.0).hypot(e1.1 - e0.1);
            }
            start = i;
            travel = 0.0;
        }
    }
    (out.stretches > 0).then_some(out)
}

/// The turns at a path's corners in the estimate against the truth ([`corner_turns`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CornerTurns {
    /// Corners measured.
    pub corners: usize,
    /// The largest difference between the estimate's turn and the truth's, degrees.
    pub max_error_deg: f64,
    /// Their mean, degrees.
    pub mean_error_deg: f64,
}

/// A straight leg: its true heading stays within this of its first pose's, radians (3°).
const LEG_STRAIGHT: f64 = 3.0 * PI / 180.0;
/// ... for at least this much true travel, metres.
const LEG_LENGTH: f64 = 2.0;
/// A corner: consecutive legs whose true directions differ by this much at least, radians (30°;
/// less is a leg broken by a wobble, or a gentle bend).
const CORNER_TURN: f64 = PI / 6.0;

/// The direction (radians) of the line fitted to `points` (their principal axis), pointing
/// from the first towards the last.
fn leg_direction(points: &[(f64, f64)]) -> f64 {
    let n = points.len() as f64;
    let (mx, my) = points.iter().fold((0.0, 0.0), |(x, y), p| (x + p.0 / n, y + p.1 / n));
    let (sxx, syy, sxy) = points.iter().fold((0.0, 0.0, 0.0), |(a, b, c), p| {
        let (dx, dy) = (p.0 - mx, p.1 - my);
        (a + dx * dx, b + dy * dy, c + dx * dy)
    });
    let axis = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let (first, last) = (points[0], points[points.len() - 1]);
    let along = (last.0 - first.0) * axis.cos() + (last.1 - first.1) * axis.sin();
    if along < 0.0 { wrap(axis + PI) } else { axis }
}

/// The corners of `estimate` against `truth` (poses matched within `tolerance`, in the
/// estimate's time order). The path is cut into straight legs, where the true heading stays
/// within 3° of the leg's first for 2 m or more of true travel; a line is fitted to each leg's
/// positions, in the truth and in the estimate, and at each pair of consecutive legs that turn
/// 30° or more the estimate's turn is compared with the truth's. Frame-free: no alignment is
/// needed. `None` when the path has no such corner.
pub fn corner_turns(truth: &[Stamped], estimate: &[Stamped], tolerance: f64) -> Option<CornerTurns> {
    let mut ordered = estimate.to_vec();
    ordered.sort_by(|a, b| a.0.total_cmp(&b.0));
    let pairs = matched_pairs(truth, &ordered, tolerance);
    // Each leg's directions: (truth, estimate).
    let mut legs: Vec<(f64, f64)> = Vec::new();
    let mut start = 0;
    while start < pairs.len() {
        let heading = pairs[start].1.2;
        let mut end = start + 1;
        let mut travel = 0.0;
        while end < pairs.len() && wrap(pairs[end].1.2 - heading).abs() <= LEG_STRAIGHT {
            let (a, b) = (pairs[end - 1].1, pairs[end].1);
            travel += (b.0 - a.0).hypot(b.1 - a.1);
            end += 1;
        }
        if travel >= LEG_LENGTH {
            let truth: Vec<(f64, f64)> = pairs[start..end].iter().map(|(_, t)| (t.0, t.1)).collect();
            let est: Vec<(f64, f64)> = pairs[start..end].iter().map(|(e, _)| (e.0, e.1)).collect();
            legs.push((leg_direction(&truth), leg_direction(&est)));
        }
        start = end;
    }
    let errors: Vec<f64> = legs
        .windows(2)
        .filter_map(|w| {
            let true_turn = wrap(w[1].0 - w[0].0);
            let turn = wrap(w[1].1 - w[0].1);
            (true_turn.abs() >= CORNER_TURN).then(|| wrap(turn - true_turn).abs().to_degrees())
        })
        .collect();
    (!errors.is_empty()).then(|| CornerTurns {
        corners: errors.len(),
        max_error_deg: errors.iter().copied().fold(0.0, f64::max),
        mean_error_deg: errors.iter().sum::<f64>() / errors.len() as f64,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Around a 6 m × 4 m rectangle `laps` times, a pose every 5 cm (the corners turned on the
    /// spot), the heading along each side.
    fn rectangle(laps: usize) -> Vec<Stamped> {
        let corners = [(0.0, 0.0), (6.0, 0.0), (6.0, 4.0), (0.0, 4.0)];
        let mut out = Vec::new();
        for side in 0..4 * laps {
            let (a, b) = (corners[side % 4], corners[(side + 1) % 4]);
            let (dx, dy): (f64, f64) = (b.0 - a.0, b.1 - a.1);
            let steps = (dx.hypot(dy) / 0.05).round() as usize;
            for i in 0..steps {
                let f = i as f64 / steps as f64;
                out.push((out.len() as f64 * 0.1, a.0 + f * dx, a.1 + f * dy, dy.atan2(dx)));
            }
        }
        out
    }

    #[test]
    fn the_corners_of_a_moved_copy_are_right_and_a_bent_one_is_measured() {
        let truth = rectangle(2);
        // Turned and shifted as a whole: every corner as true.
        let moved = Pose2::new(3.0, -1.0, 0.4);
        let copy: Vec<Stamped> = truth
            .iter()
            .map(|&(t, x, y, yaw)| {
                let p = moved.compose(&Pose2::new(x, y, yaw));
                (t, p.x, p.y, p.theta)
            })
            .collect();
        let c = corner_turns(&truth, &copy, 0.01).unwrap();
        assert_eq!(c.corners, 7, "4 corners a lap, the last side's end not one");
        assert!(c.max_error_deg < 1e-6, "{c:?}");
        // The second lap's positions turned 2° about the start: the corner between the laps
        // turns 2° more, every other as true.
        let half = truth.len() / 2;
        let bend = Pose2::new(0.0, 0.0, 2f64.to_radians());
        let bent: Vec<Stamped> = truth
            .iter()
            .enumerate()
            .map(|(i, &(t, x, y, yaw))| {
                let p = if i >= half { bend.compose(&Pose2::new(x, y, yaw)) } else { Pose2::new(x, y, yaw) };
                (t, p.x, p.y, p.theta)
            })
            .collect();
        let c = corner_turns(&truth, &bent, 0.01).unwrap();
        assert!((c.max_error_deg - 2.0).abs() < 1e-6, "{c:?}");
        assert!((c.mean_error_deg - 2.0 / 7.0).abs() < 1e-6, "{c:?}");
        // A straight path has no corner; nothing matched in time, nothing measured.
        let line: Vec<Stamped> = (0..100).map(|i| (i as f64, i as f64 * 0.1, 0.0, 0.0)).collect();
        assert_eq!(corner_turns(&line, &line, 0.01), None);
        let late: Vec<Stamped> = truth.iter().map(|p| (p.0 + 1000.0, p.1, p.2, p.3)).collect();
        assert_eq!(corner_turns(&truth, &late, 0.01), None);
    }

    #[test]
    fn a_perfect_trajectory_scores_zero_and_an_offset_one_does_not() {
        let traj: Vec<Stamped> = (0..10).map(|i| (i as f64, i as f64 * 0.5, 0.0, 0.1 * i as f64)).collect();
        let rel = |i: usize, j: usize| {
            let (a, b) = (traj[i], traj[j]);
            let (c, s) = (a.3.cos(), a.3.sin());
            let (dx, dy) = (b.1 - a.1, b.2 - a.2);
            (a.0, b.0, c * dx + s * dy, -s * dx + c * dy, wrap(b.3 - a.3))
        };
        let rels = vec![rel(0, 1), rel(2, 5), rel(3, 9)];
        let r = relations(&rels, &traj, 0.005);
        assert_eq!((r.total, r.matched), (3, 3));
        assert!(r.trans.mean < 1e-12 && r.rot.mean < 1e-12);
        let mut bent = traj.clone();
        bent[9].1 += 0.3;
        let r = relations(&rels, &bent, 0.005);
        assert!((r.trans.mean - 0.1).abs() < 1e-9, "{r:?}");
        // A tolerance too tight matches nothing.
        let shifted: Vec<Stamped> = traj.iter().map(|p| (p.0 + 0.01, p.1, p.2, p.3)).collect();
        assert_eq!(relations(&rels, &shifted, 0.005).matched, 0);
    }

    #[test]
    fn relations_whose_ends_one_pose_could_be_either_are_scored_apart() {
        let traj: Vec<Stamped> = (0..10).map(|i| (i as f64, i as f64 * 0.5, 0.0, 0.0)).collect();
        // Two relation times 4 ms apart, 0.3 m apart: one pose matches both (tolerance 5 ms),
        // so one of the two relations ending there must be off by 0.3 m.
        let rels = vec![(0.0, 3.0, 1.5, 0.0, 0.0), (1.0, 3.004, 1.3, 0.0, 0.0), (4.0, 6.0, 1.0, 0.0, 0.0)];
        let r = relations(&rels, &traj, 0.005);
        assert_eq!(r.matched, 3);
        assert!((r.trans.mean - 0.1).abs() < 1e-9, "{r:?}");
        assert_eq!(r.unambiguous.matched, 1);
        assert!(r.unambiguous.trans.mean < 1e-12, "{r:?}");
        // With a tolerance under half the gap, nothing is crowded (and the 3.004 end matches nothing).
        let tight = relations(&rels, &traj, 0.001);
        assert_eq!((tight.matched, tight.unambiguous.matched), (2, 2));
    }

    #[test]
    fn alignment_removes_a_rigid_offset() {
        let truth: Vec<Stamped> = (0..20)
            .map(|i| (i as f64, (i as f64 * 0.3).cos() * 3.0, (i as f64 * 0.3).sin() * 3.0, 0.0))
            .collect();
        let (s, c) = 0.7f64.sin_cos();
        let est: Vec<Stamped> = truth
            .iter()
            .map(|p| (p.0, c * p.1 - s * p.2 + 5.0, s * p.1 + c * p.2 - 2.0, p.3 + 0.7))
            .collect();
        let e = absolute_error(&truth, &est, 0.01).unwrap();
        assert!(e.rmse < 1e-9 && e.heading_mean_deg < 1e-6, "{e:?}");
    }

    #[test]
    fn bad_lines_name_the_line() {
        assert_eq!(
            parse_relations("r", "1 2 3\n").unwrap_err(),
            "r:1: expected \"t1 t2 x y z roll pitch yaw\""
        );
        assert!(parse_relations("r", "FLASER 1 2 0 0 0 0 0 0.5\n").is_ok());
        assert!(parse_tum("t", "# c\n1 0 0 0 0 0 0 1\nx\n").unwrap_err().starts_with("t:3:"));
    }

    proptest::proptest! {
        #[test]
        fn the_relative_error_of_a_moved_copy_is_nothing(
            steps in proptest::collection::vec((0.0f64..0.5, -0.3f64..0.3), 2..80),
            (tx, ty, rot) in (-50.0f64..50.0, -50.0f64..50.0, -3.0f64..3.0),
            distance in 0.1f64..5.0,
        ) {
            let mut truth: Vec<Stamped> = vec![(0.0, 0.0, 0.0, 0.0)];
            for (i, (forward, turn)) in steps.iter().enumerate() {
                let p = truth[i];
                let yaw = wrap(p.3 + turn);
                truth.push(((i + 1) as f64, p.1 + forward * yaw.cos(), p.2 + forward * yaw.sin(), yaw));
            }
            let (s, c) = rot.sin_cos();
            let moved: Vec<Stamped> =
                truth.iter().map(|p| (p.0, c * p.1 - s * p.2 + tx, s * p.1 + c * p.2 + ty, wrap(p.3 + rot))).collect();
            if let Some(r) = relative_error(&truth, &moved, 0.01, distance) {
                proptest::prop_assert!(r.matched > 0 && r.trans.mean < 1e-6 && r.rot.mean < 1e-6, "{:?}", r);
            }
        }

        #[test]
        fn the_relative_error_of_anything_is_a_figure_or_none(
            truth in proptest::collection::vec(proptest::array::uniform4(proptest::num::f64::ANY), 0..40),
            estimate in proptest::collection::vec(proptest::array::uniform4(proptest::num::f64::ANY), 0..40),
            distance in proptest::num::f64::ANY,
        ) {
            let stamped = |v: &[[f64; 4]]| -> Vec<Stamped> {
                let mut out: Vec<Stamped> = v.iter().map(|a| (a[0], a[1], a[2], a[3])).collect();
                out.sort_by(|a, b| a.0.total_cmp(&b.0));
                out
            };
            let _ = relative_error(&stamped(&truth), &stamped(&estimate), 0.01, distance);
        }
    }

    #[test]
    fn the_relative_error_sees_jitter_and_not_a_rigid_offset() {
        // Along a 20 m line, a pose every 5 cm.
        let truth: Vec<Stamped> = (0..400).map(|i| (i as f64 * 0.1, i as f64 * 0.05, 0.0, 0.0)).collect();
        let (s, c) = 0.7f64.sin_cos();
        let moved: Vec<Stamped> = truth
            .iter()
            .map(|p| (p.0, c * p.1 - s * p.2 + 5.0, s * p.1 + c * p.2 - 2.0, p.3 + 0.7))
            .collect();
        let r = relative_error(&truth, &moved, 0.01, 1.0).unwrap();
        assert_eq!(r.matched, 380, "every pose but the last metre's");
        assert!(r.trans.mean < 1e-9 && r.rot.mean < 1e-6, "{r:?}");
        // Every other pose 2 cm to the side: a relation over 21 steps (1.05 m) joins one of
        // them to one of the others, 2 cm off.
        let jitter: Vec<Stamped> =
            truth.iter().enumerate().map(|(i, p)| (p.0, p.1, p.2 + 0.02 * (i % 2) as f64, p.3)).collect();
        let r = relative_error(&truth, &jitter, 0.01, 1.02).unwrap();
        assert_eq!(r.matched, 379);
        assert!((r.trans.mean - 0.02).abs() < 1e-9, "{r:?}");
        // Its absolute error after alignment is half that: the offset's mean is taken out.
        let a = absolute_error(&truth, &jitter, 0.01).unwrap();
        assert!((a.rmse - 0.01).abs() < 1e-4, "{a:?}");
        // Too short a drive, or nothing matched in time: no figure.
        assert_eq!(relative_error(&truth[..10], &truth[..10], 0.01, 1.0), None);
        let later: Vec<Stamped> = truth.iter().map(|p| (p.0 + 1000.0, p.1, p.2, p.3)).collect();
        assert_eq!(relative_error(&truth, &later, 0.01, 1.0), None);
    }

    #[test]
    fn the_path_scale_finds_a_shrunk_map_and_not_a_noisy_one() {
        // A lap of a 10 m × 6 m rectangle, a pose every 2 cm.
        let mut truth: Vec<Stamped> = Vec::new();
        let corners = [(0.0, 0.0), (10.0, 0.0), (10.0, 6.0), (0.0, 6.0), (0.0, 0.0)];
        for w in corners.windows(2) {
            let ((x0, y0), (x1, y1)): ((f64, f64), (f64, f64)) = (w[0], w[1]);
            let n = ((x1 - x0).hypot(y1 - y0) / 0.02).round() as usize;
            for k in 0..n {
                let f = k as f64 / n as f64;
                let t = truth.len() as f64 * 0.1;
                truth.push((t, x0 + f * (x1 - x0), y0 + f * (y1 - y0), (y1 - y0).atan2(x1 - x0)));
            }
        }
        let same = path_scale(&truth, &truth, 0.01, 3.0).unwrap();
        assert!(same.stretches >= 9 && (same.ratio() - 1.0).abs() < 1e-12, "{same:?}");
        // Shrunk by 1 % (and moved: a chord does not care where).
        let shrunk: Vec<Stamped> =
            truth.iter().map(|p| (p.0, 0.99 * p.1 + 4.0, 0.99 * p.2 - 1.0, p.3)).collect();
        let r = path_scale(&truth, &shrunk, 0.01, 3.0).unwrap().ratio();
        assert!((r - 0.99).abs() < 1e-9, "{r}");
        // Every pose off by up to ±1 cm: each step's length would grow by about 8 %, the
        // chords by nothing to speak of.
        let mut seed = 1u64;
        let mut noise = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.02
        };
        let noisy: Vec<Stamped> = truth.iter().map(|p| (p.0, p.1 + noise(), p.2 + noise(), p.3)).collect();
        let r = path_scale(&truth, &noisy, 0.01, 3.0).unwrap().ratio();
        assert!((r - 1.0).abs() < 0.002, "{r}");
        // Nothing matched in time, or too short a drive: no figure.
        let later: Vec<Stamped> = truth.iter().map(|p| (p.0 + 1000.0, p.1, p.2, p.3)).collect();
        assert_eq!(path_scale(&truth, &later, 0.01, 3.0), None);
        assert_eq!(path_scale(&truth[..100], &truth[..100], 0.01, 3.0), None);
    }
}
