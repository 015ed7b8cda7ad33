//! Scan matching against a likelihood field: a correlative search over a window (Olson 2009;
//! coarse on a max-pooled field, then fine around the best coarse candidates), then
//! Gauss–Newton on the bilinearly interpolated field (as Cartographer's Ceres matcher).

use rfidbot_msgs::{Pose2, normalize_angle};

use rfidbot_gridmap::floor_index;

use crate::likelihood::LikelihoodField;

/// Where to search around a guess.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Window {
    /// ± metres in x and y.
    pub linear: f64,
    /// ± radians.
    pub angular: f64,
}

impl Window {
    /// This window widened for an interval whose odometry moved `delta`: odometry's error
    /// grows with the distance driven and the angle turned (wheel slip, scale and turn
    /// errors), so a fast turn between two scans needs a wider search than standing still.
    pub fn widened(self, delta: &Pose2) -> Window {
        let dist = delta.x.hypot(delta.y);
        let turn = delta.theta.abs();
        Window {
            linear: self.linear + 0.3 * dist + 0.1 * turn,
            angular: self.angular + 0.3 * turn + 0.1 * dist,
        }
    }
}

/// A match: the pose and its score, the mean field value over the scan's points (0–1 at the
/// reference resolution; see [`LikelihoodField::score_scale`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Match {
    /// The scan's robot pose.
    pub pose: Pose2,
    /// Mean likelihood of its points.
    pub score: f64,
    /// How far apart the translations scoring nearly as well as the best lie (Olson 2009's
    /// covariance of the response): wide along a featureless corridor, where the match cannot
    /// tell where along it the scan was taken. Zero when unknown.
    pub spread: Spread,
}

/// The spread of a correlative search's near-best translations: the standard deviations
/// along the principal axes of their covariance.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Spread {
    /// Along the axis they spread the most, metres.
    pub largest: f64,
    /// Across it, metres: how well the match pins the scan where it pins best.
    pub least: f64,
    /// That axis's direction in the world, radians.
    pub axis: f64,
}

impl Spread {
    /// The standard deviation along the world direction `direction` (radians), metres.
    pub fn along(&self, direction: f64) -> f64 {
        let (s, c) = (direction - self.axis).sin_cos();
        ((self.largest * c).powi(2) + (self.least * s).powi(2)).sqrt()
    }
}

/// The spread of the translations (whole coarse cells `(ix, iy)` of size `cell`) whose score
/// is within 10 % of the best, weighted by their score.
fn spread_of(candidates: &[(f64, f64, i64, i64)], cell: f64) -> Spread {
    let best = candidates.iter().map(|c| c.0).fold(f64::MIN, f64::max);
    if best <= 0.0 {
        return Spread::default();
    }
    let near = || candidates.iter().filter(|c| c.0 >= 0.9 * best);
    let w: f64 = near().map(|c| c.0).sum();
    let mx = near().map(|c| c.0 * c.2 as f64).sum::<f64>() / w;
    let my = near().map(|c| c.0 * c.3 as f64).sum::<f64>() / w;
    let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
    for c in near() {
        let (dx, dy) = (c.2 as f64 - mx, c.3 as f64 - my);
        sxx += c.0 * dx * dx / w;
        syy += c.0 * dy * dy / w;
        sxy += c.0 * dx * dy / w;
    }
    // The eigenvalues of the 2×2 covariance, and the larger's eigenvector.
    let half = (sxx + syy) / 2.0;
    let root = ((sxx - syy).powi(2) / 4.0 + sxy * sxy).sqrt();
    Spread {
        largest: (half + root).sqrt() * cell,
        least: (half - root).max(0.0).sqrt() * cell,
        axis: 0.5 * (2.0 * sxy).atan2(sxx - syy),
    }
}

/// `points` (robot frame) at `pose`, world frame: each as its offset from the robot and the
/// direction it was seen in, its ray from the field's laser ([`LikelihoodField::laser`]).
fn rays<'a>(
    field: &LikelihoodField,
    points: &'a [[f64; 2]],
    pose: Pose2,
) -> impl Iterator<Item = ([f64; 2], [f64; 2])> + 'a {
    let (s, c) = pose.theta.sin_cos();
    let laser = field.laser();
    points.iter().map(move |p| {
        let (x, y) = (p[0] - laser[0], p[1] - laser[1]);
        ([c * p[0] - s * p[1], s * p[0] + c * p[1]], [c * x - s * y, s * x + c * y])
    })
}

/// The field values (unknown: negative) of `points` (robot frame) at `pose`, each seen along
/// its ray ([`LikelihoodField::nearest_seen`]).
fn values<'a>(
    field: &'a LikelihoodField,
    points: &'a [[f64; 2]],
    pose: Pose2,
) -> impl Iterator<Item = f32> + 'a {
    rays(field, points, pose).map(move |(r, ray)| field.nearest_seen(pose.x + r[0], pose.y + r[1], ray))
}

/// Sum and count of the known field values of `points` (robot frame) at `pose`.
fn known_sum(field: &LikelihoodField, points: &[[f64; 2]], pose: Pose2) -> (f64, usize) {
    values(field, points, pose)
        .fold((0.0, 0), |(s, n), v| if v >= 0.0 { (s + f64::from(v), n + 1) } else { (s, n) })
}

/// The share of a scan on known space from which its score is the plain mean of its known
/// values; below it the mean is scaled down in proportion, so that a pose fitting a few points
/// well does not beat one fitting many. That scaling favours poses that put more of the scan on
/// known space: a match below it is drawn towards the map.
pub const FULL_COVERAGE: f64 = 0.5;

/// The score of known values: their mean, scaled down when few points fall on known space.
fn mean_known(sum: f64, known: usize, total: usize) -> f64 {
    if known == 0 || total == 0 {
        return 0.0;
    }
    let coverage = known as f64 / total as f64;
    sum / known as f64 * coverage.min(FULL_COVERAGE) / FULL_COVERAGE
}

/// The mean field value of `points` (robot frame) at `pose`, over the points on known space,
/// on the field's [`score_scale`](LikelihoodField::score_scale).
pub fn score(field: &LikelihoodField, points: &[[f64; 2]], pose: Pose2) -> f64 {
    let (s, n) = known_sum(field, points, pose);
    mean_known(s, n, points.len()) * field.score_scale()
}

/// The sum of the known values of `points` (robot frame) at `pose` over all the points (one on
/// unknown space counts 0), on the field's [`score_scale`](LikelihoodField::score_scale).
pub fn total_score(field: &LikelihoodField, points: &[[f64; 2]], pose: Pose2) -> f64 {
    let (s, _) = known_sum(field, points, pose);
    s / points.len().max(1) as f64 * field.score_scale()
}

/// The share of `points` (robot frame) at `pose` that fall on the field's known space.
pub fn coverage(field: &LikelihoodField, points: &[[f64; 2]], pose: Pose2) -> f64 {
    let (_, known) = known_sum(field, points, pose);
    known as f64 / points.len().max(1) as f64
}

/// The share of `points` (robot frame) at `pose` that fall on the field's known space where
/// it holds less than `floor`: where the map saw through, no wall near, but the scan ends.
pub fn contradicted(field: &LikelihoodField, points: &[[f64; 2]], pose: Pose2, floor: f32) -> f64 {
    let n = values(field, points, pose).filter(|v| (0.0..floor).contains(v)).count();
    n as f64 / points.len().max(1) as f64
}

/// A small cost of straying from the prediction, so that where the scan cannot tell (along a
/// featureless corridor) the prediction wins instead of the search's first candidate.
fn penalty(dx: f64, dy: f64, dtheta: f64, window: Window) -> f64 {
    0.2 * ((dx * dx + dy * dy) / (window.linear * window.linear)
        + (dtheta * dtheta) / (window.angular * window.angular))
}

/// A rotation's points placed in a field's cells, to be shifted by whole cells: the search's
/// inner loop. A point that stays on the grid for every shift to be tried (nearly all) is one
/// index into the field's values, and a shift one offset added to it. The few that leave the
/// grid for some shifts are looked up cell by cell, in their place among the others. Those off
/// the grid for every shift (a long-range scan's points beyond a local map) are left out: off
/// the grid a coarse field holds 0 and a fine field unknown, which add nothing to the sums
/// taken on each (any other sum is taken one point at a time from the cells).
#[derive(Default)]
struct Placed {
    /// Every point's cell.
    cells: Vec<(i64, i64)>,
    /// The points on the grid for some shift, in order, as row-major indices (meaningful for
    /// those on it for every shift).
    flat: Vec<i64>,
    /// The points off the grid for some shifts but not all, in order: their place in `flat`
    /// and their cell.
    edge: Vec<(usize, i64, i64)>,
    /// The points off the grid for every shift, left out.
    off: usize,
    /// The shifts placed for (the least and greatest in x, then in y).
    shifts: [i64; 4],
}

impl Placed {
    /// Places `rotated` translated by `(x, y)` in `field`'s cells, for shifts within
    /// `shifts` (the least and greatest in x, then in y).
    fn place(&mut self, field: &LikelihoodField, rotated: &[[f64; 2]], x: f64, y: f64, shifts: [i64; 4]) {
        let g = &field.geometry;
        self.cells.clear();
        self.cells.extend(rotated.iter().map(|p| {
            (
                floor_index((x + p[0] - g.origin_x) / g.resolution),
                floor_index((y + p[1] - g.origin_y) / g.resolution),
            )
        }));
        let (w, h) = (g.width as i64, g.height as i64);
        let [sx0, sx1, sy0, sy1] = shifts;
        self.shifts = shifts;
        self.flat.clear();
        self.edge.clear();
        self.off = 0;
        // On the grid for every shift: x in lo.0..hi.0, y in lo.1..hi.1.
        let (lo, hi) =
            ((sx0.saturating_neg(), sy0.saturating_neg()), (w.saturating_sub(sx1), h.saturating_sub(sy1)));
        for &(cx, cy) in &self.cells {
            if cx >= lo.0 && cx < hi.0 && cy >= lo.1 && cy < hi.1 {
                self.flat.push(cy * w + cx);
                continue;
            }
            let (xlo, xhi) = (cx.saturating_add(sx0), cx.saturating_add(sx1));
            let (ylo, yhi) = (cy.saturating_add(sy0), cy.saturating_add(sy1));
            if xhi < 0 || xlo >= w || yhi < 0 || ylo >= h {
                self.off += 1;
            } else {
                self.edge.push((self.flat.len(), cx, cy));
                self.flat.push(0);
            }
        }
    }

    /// The sum of the field's values at every point's cell shifted by `(dx, dy)`, and the sum
    /// and count of the known ones, taken one point at a time (what the sums below are equal
    /// to, to the bit).
    fn one_at_a_time(&self, field: &LikelihoodField, dx: i64, dy: i64) -> (f64, (f64, usize)) {
        let values = || self.cells.iter().map(|&(x, y)| field.cell(x + dx, y + dy));
        let known =
            values().fold((0.0, 0), |(s, n), v| if v >= 0.0 { (s + f64::from(v), n + 1) } else { (s, n) });
        (values().map(f64::from).sum(), known)
    }

    /// Adds to `acc[j]` each point's value `term(v)` at its cell shifted by `(dx + j, dy)`:
    /// point by point in order, `N` sums at a time (their additions not waiting on each
    /// other).
    #[inline(always)]
    fn add<const N: usize, A: Copy>(
        &self,
        field: &LikelihoodField,
        (dx, dy): (i64, i64),
        acc: &mut [A; N],
        term: impl Fn(A, f32) -> A,
    ) {
        debug_assert!(dx >= self.shifts[0] && dx + N as i64 - 1 <= self.shifts[1]);
        debug_assert!(dy >= self.shifts[2] && dy <= self.shifts[3]);
        let values = field.values();
        let w = field.geometry.width;
        let offset = dy * w as i64 + dx;
        let run = |acc: &mut [A; N], indices: &[i64]| {
            for &i in indices {
                let at = (i + offset) as usize;
                let row: &[f32; N] = values[at..at + N].try_into().expect("N values");
                for (a, &v) in acc.iter_mut().zip(row) {
                    *a = term(*a, v);
                }
            }
        };
        let mut from = 0;
        for &(k, cx, cy) in &self.edge {
            run(acc, &self.flat[from..k]);
            from = k + 1;
            for (j, a) in acc.iter_mut().enumerate() {
                *a = term(*a, field.cell(cx + dx + j as i64, cy + dy));
            }
        }
        run(acc, &self.flat[from..]);
    }

    /// `out[j]` for the shifts `(dx0 + j, dy)`: `start` and `term` of each point's value,
    /// up to eight shifts (neighbouring values in memory) to a pass over the points.
    fn row<A: Copy>(
        &self,
        field: &LikelihoodField,
        (dx0, dy): (i64, i64),
        start: A,
        out: &mut [A],
        term: impl Fn(A, f32) -> A + Copy,
    ) {
        fn pass<const N: usize, A: Copy>(
            placed: &Placed,
            field: &LikelihoodField,
            at: (i64, i64),
            start: A,
            out: &mut [A],
            term: impl Fn(A, f32) -> A,
        ) {
            let mut acc = [start; N];
            placed.add(field, at, &mut acc, term);
            out.copy_from_slice(&acc);
        }
        let mut dx = dx0;
        for chunk in out.chunks_mut(8) {
            let at = (dx, dy);
            match chunk.len() {
                1 => pass::<1, A>(self, field, at, start, chunk, term),
                2 => pass::<2, A>(self, field, at, start, chunk, term),
                3 => pass::<3, A>(self, field, at, start, chunk, term),
                4 => pass::<4, A>(self, field, at, start, chunk, term),
                5 => pass::<5, A>(self, field, at, start, chunk, term),
                6 => pass::<6, A>(self, field, at, start, chunk, term),
                7 => pass::<7, A>(self, field, at, start, chunk, term),
                _ => pass::<8, A>(self, field, at, start, chunk, term),
            }
            dx += chunk.len() as i64;
        }
    }

    /// The sums of the field's values at the cells shifted by `(dx0, dy)`, `(dx0 + 1, dy)`,
    /// … into each of `out`, for shifts within those placed: each the sum taken point by point
    /// in order (the same value to the bit).
    fn sums(&self, field: &LikelihoodField, dx0: i64, dy: i64, out: &mut [f64]) {
        let zero: f64 = std::iter::empty::<f64>().sum();
        let start = if self.off == 0 {
            zero
        } else if field.off_grid().to_bits() == 0 {
            // The points left out add +0: nothing, but that the sum of +0 and no value at all
            // is +0 (the empty sum is −0). A coarse field's values are never −0 (they are
            // maxima with +0), so after the first term +0 changes no sum.
            zero + 0.0
        } else {
            for (j, o) in out.iter_mut().enumerate() {
                *o = self.one_at_a_time(field, dx0 + j as i64, dy).0;
            }
            return;
        };
        self.row(field, (dx0, dy), start, out, |a: f64, v: f32| a + f64::from(v));
    }

    /// The sums and counts of the known values at the cells shifted by `(dx0, dy)`,
    /// `(dx0 + 1, dy)`, … into each of `out`, as [`sums`](Self::sums) takes them.
    fn known_sums(&self, field: &LikelihoodField, dx0: i64, dy: i64, out: &mut [(f64, usize)]) {
        // The points left out are unknown where the field holds unknown off the grid.
        if self.off > 0 && field.off_grid() >= 0.0 {
            for (j, o) in out.iter_mut().enumerate() {
                *o = self.one_at_a_time(field, dx0 + j as i64, dy).1;
            }
            return;
        }
        // Without a branch: an unknown (negative) value adds +0, which changes no sum of
        // values that are never −0, from +0.
        let term = |(s, n): (f64, usize), v: f32| (s + f64::from(v.max(0.0)), n + usize::from(v >= 0.0));
        self.row(field, (dx0, dy), (0.0, 0), out, term);
    }
}

fn rotate(points: &[[f64; 2]], theta: f64, out: &mut [[f64; 2]]) {
    let (s, c) = theta.sin_cos();
    for (o, p) in out.iter_mut().zip(points) {
        *o = [c * p[0] - s * p[1], s * p[0] + c * p[1]];
    }
}

/// The correlative search: every rotation in the window (steps small enough that the farthest
/// point moves less than a fine cell), every translation on the coarse field, then the best
/// `keep` coarse candidates searched on the fine field. Translations move by whole cells, so
/// each rotation's points are placed in cells once and every translation is an index shift.
pub fn correlative(
    fine: &LikelihoodField,
    coarse: &LikelihoodField,
    points: &[[f64; 2]],
    guess: Pose2,
    window: Window,
    keep: usize,
) -> Match {
    let r = fine.geometry.resolution;
    let cr = coarse.geometry.resolution;
    // Rotation steps that move a point at the 90th-percentile range by about a cell (the
    // farthest few would ask for needlessly fine steps), the fine search then halves them.
    let mut ranges: Vec<f64> = points.iter().map(|p| p[0].hypot(p[1])).collect();
    ranges.sort_by(f64::total_cmp);
    let far = ranges.get(ranges.len() * 9 / 10).copied().unwrap_or(1.0).max(1.0);
    let step = (r / far).clamp(0.004, 0.02);
    // The coarse search turns by twice that (its cells are coarser too); the fine search
    // covers the half-step either side of each coarse candidate.
    let coarse_step = 2.0 * step;
    let n_rot = (window.angular / coarse_step).ceil() as i64;
    let n_lin = (window.linear / cr).ceil() as i64;
    let mut candidates: Vec<(f64, f64, i64, i64)> = Vec::new(); // (score, theta, ix, iy)
    let mut rotated = vec![[0.0; 2]; points.len()];
    let mut placed = Placed::default();
    // The sums of one rotation, row by row: `block[(iy + n) * side + ix + n]`.
    let side = (2 * n_lin + 1) as usize;
    let mut block = vec![0.0; side * side];
    for k in -n_rot..=n_rot {
        let theta = guess.theta + k as f64 * coarse_step;
        rotate(points, theta, &mut rotated);
        placed.place(coarse, &rotated, guess.x, guess.y, [-n_lin, n_lin, -n_lin, n_lin]);
        for (iy, row) in (-n_lin..=n_lin).zip(block.chunks_exact_mut(side)) {
            placed.sums(coarse, -n_lin, iy, row);
        }
        for (c, ix) in (-n_lin..=n_lin).enumerate() {
            for (j, iy) in (-n_lin..=n_lin).enumerate() {
                candidates.push((block[j * side + c], theta, ix, iy));
            }
        }
    }
    let spread = spread_of(&candidates, cr);
    // The best `keep`, in order; ties go to the smaller rotation, then translation, so the
    // result does not depend on the selection algorithm.
    let keep = keep.max(1).min(candidates.len());
    let by_score = |a: &(f64, f64, i64, i64), b: &(f64, f64, i64, i64)| {
        b.0.total_cmp(&a.0).then(a.1.total_cmp(&b.1)).then(a.2.cmp(&b.2)).then(a.3.cmp(&b.3))
    };
    if keep < candidates.len() {
        candidates.select_nth_unstable_by(keep - 1, by_score);
        candidates.truncate(keep);
    }
    candidates.sort_by(by_score);
    // The prediction itself is always searched finely: the coarse sums favour poses that put
    // more points on the map's known part, and where the scan cannot tell (a featureless
    // corridor) the fine score ties and the penalty must be able to choose the prediction.
    if !candidates.iter().any(|c| c.2 == 0 && c.3 == 0 && c.1 == guess.theta) {
        candidates.push((0.0, guess.theta, 0, 0));
    }
    let mut best = Match { pose: guess, score: -1.0, spread };
    let mut best_ranked = f64::MIN;
    let factor = (cr / r).round() as i64;
    let n_fine = (cr / r / 2.0).ceil() as i64;
    let fine_side = (2 * n_fine + 1) as usize;
    let mut fine_block = vec![(0.0, 0); fine_side * fine_side];
    for (_, theta, cx, cy) in candidates {
        for k in -2..=2 {
            let theta = theta + k as f64 * step / 2.0;
            rotate(points, theta, &mut rotated);
            let (x0, y0) = (cx * factor, cy * factor);
            placed.place(
                fine,
                &rotated,
                guess.x,
                guess.y,
                [x0 - n_fine, x0 + n_fine, y0 - n_fine, y0 + n_fine],
            );
            for (iy, row) in (-n_fine..=n_fine).zip(fine_block.chunks_exact_mut(fine_side)) {
                placed.known_sums(fine, x0 - n_fine, y0 + iy, row);
            }
            for (c, ix) in (-n_fine..=n_fine).enumerate() {
                let dx = cx * factor + ix;
                for (j, iy) in (-n_fine..=n_fine).enumerate() {
                    let (s, n) = fine_block[j * fine_side + c];
                    let dy = cy * factor + iy;
                    let sc = mean_known(s, n, points.len()) * fine.score_scale();
                    let (x, y) = (guess.x + dx as f64 * r, guess.y + dy as f64 * r);
                    let ranked = sc - penalty(x - guess.x, y - guess.y, theta - guess.theta, window);
                    if ranked > best_ranked {
                        best_ranked = ranked;
                        best = Match { pose: Pose2::new(x, y, normalize_angle(theta)), score: sc, spread };
                    }
                }
            }
        }
    }
    // The search sums the cells as they are; where some are seen only through shadows, its
    // best scores as the refinement would score it (each point along its ray), so that the
    // two compare.
    if fine.has_faces() && best.score >= 0.0 {
        best.score = score(fine, points, best.pose);
    }
    best
}

/// The information a pose prior carries in [`refine`]: a weak pull of about a point's worth
/// per 10 cm and per 3°, for `points` scan points (enough to decide a direction the scan cannot
/// tell, too weak to overrule it anywhere else).
pub fn weak_prior(points: usize) -> nalgebra::Matrix3<f64> {
    let n = points.max(1) as f64;
    nalgebra::Matrix3::from_diagonal(&nalgebra::Vector3::new(n / 100.0, n / 100.0, n / 100.0 * 11.0))
}

/// Gauss–Newton on `Σ (1 − M(T·p))² + dᵀ P d` from `start`, where `d` is the pose's
/// difference from `anchor` (a prediction) and `P` its information `prior` in the data term's
/// units. Where the scan cannot tell a direction (along a featureless corridor) the prior
/// decides it, and a gradient from a few points at the map's edge cannot drag the pose further
/// than the prediction's uncertainty allows. The result is the start itself unless it lowers
/// that cost (the data term as the mean over the points on known space).
pub fn refine(
    field: &LikelihoodField,
    points: &[[f64; 2]],
    start: Pose2,
    anchor: Pose2,
    prior: nalgebra::Matrix3<f64>,
    iterations: usize,
) -> Match {
    let offset = |pose: Pose2| {
        nalgebra::Vector3::new(
            pose.x - anchor.x,
            pose.y - anchor.y,
            normalize_angle(pose.theta - anchor.theta),
        )
    };
    let mut pose = start;
    for _ in 0..iterations {
        let (s, c) = pose.theta.sin_cos();
        let mut h = prior;
        let mut g = prior * offset(pose);
        for (p, (w, ray)) in points.iter().zip(rays(field, points, pose)) {
            let Some((v, dx, dy)) = field.sample_seen(pose.x + w[0], pose.y + w[1], ray) else {
                continue;
            };
            let r = 1.0 - v;
            let dtheta = dx * (-s * p[0] - c * p[1]) + dy * (c * p[0] - s * p[1]);
            // r = 1 − M: its Jacobian is −∇M.
            let j = nalgebra::Vector3::new(-dx, -dy, -dtheta);
            h += j * j.transpose();
            g += j * r;
        }
        let Some(step) = h.lu().solve(&(-g)) else { break };
        pose = Pose2::new(pose.x + step[0], pose.y + step[1], normalize_angle(pose.theta + step[2]));
        if step.norm() < 1e-5 {
            break;
        }
    }
    let cost = |pose: Pose2| {
        let (mut sum, mut n) = (0.0, 0usize);
        for (r, ray) in rays(field, points, pose) {
            if let Some((v, _, _)) = field.sample_seen(pose.x + r[0], pose.y + r[1], ray) {
                sum += (1.0 - v).powi(2);
                n += 1;
            }
        }
        let data = if n == 0 { points.len() as f64 } else { sum / n as f64 * points.len() as f64 };
        let d = offset(pose);
        data + d.dot(&(prior * d))
    };
    let best = if cost(pose) <= cost(start) { pose } else { start };
    Match { pose: best, score: score(field, points, best), spread: Spread::default() }
}

/// The data term's Gauss–Newton Hessian `JᵀJ` at `pose` (x, y, θ): how sharply the field pins
/// each direction. Along a featureless corridor it is nearly zero.
pub fn hessian(field: &LikelihoodField, points: &[[f64; 2]], pose: Pose2) -> nalgebra::Matrix3<f64> {
    let (s, c) = pose.theta.sin_cos();
    let mut h = nalgebra::Matrix3::<f64>::zeros();
    for (p, (r, ray)) in points.iter().zip(rays(field, points, pose)) {
        let Some((_, dx, dy)) = field.sample_seen(pose.x + r[0], pose.y + r[1], ray) else { continue };
        let dtheta = dx * (-s * p[0] - c * p[1]) + dy * (c * p[0] - s * p[1]);
        let j = nalgebra::Vector3::new(dx, dy, dtheta);
        h += j * j.transpose();
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An L-shaped corner of walls, as points in the world frame.
    fn corner() -> Vec<[f64; 2]> {
        let mut pts = vec![];
        for i in 0..80 {
            let t = i as f64 * 0.05;
            pts.push([t, 2.0]);
            pts.push([4.0, -2.0 + t]);
            pts.push([t, -2.0 + t * 0.25]);
        }
        pts
    }

    /// Two parallel walls 2 m apart and 30 m long: nothing tells where along them a scan is.
    fn corridor() -> Vec<[f64; 2]> {
        (0..600).flat_map(|i| [[-15.0 + i as f64 * 0.05, 1.0], [-15.0 + i as f64 * 0.05, -1.0]]).collect()
    }

    #[test]
    fn a_featureless_corridor_keeps_the_prediction_and_says_it_is_ambiguous() {
        let world = corridor();
        let field = LikelihoodField::new(&world, 0.05, 0.06, 1.0);
        let coarse = field.max_pooled(4);
        // The scan: the walls within 5 m, seen from the origin.
        let scan: Vec<[f64; 2]> = world.iter().filter(|p| p[0].abs() < 5.0).copied().collect();
        let guess = Pose2::new(0.3, 0.05, 0.02);
        let window = Window { linear: 1.0, angular: 0.3 };
        let m = correlative(&field, &coarse, &scan, guess, window, 8);
        assert!((m.pose.x - 0.3).abs() < 0.06, "along the corridor the prediction stands: {m:?}");
        assert!(m.pose.y.abs() < 0.03 && m.pose.theta.abs() < 0.01, "across it the walls decide: {m:?}");
        assert!(m.spread.largest > 0.4, "{m:?}");
        // ... along it only: across it the near-best translations are one row of cells.
        assert!(m.spread.least < 0.1, "{m:?}");
        assert!(m.spread.axis.sin().abs() < 0.05, "the spread lies along the corridor: {m:?}");
        let (along, across) = (m.spread.along(0.0), m.spread.along(std::f64::consts::FRAC_PI_2));
        assert!((along - m.spread.largest).abs() < 0.01 && (across - m.spread.least).abs() < 0.01, "{m:?}");
        assert!(m.spread.along(std::f64::consts::PI) > 0.4, "either way along it: {m:?}");
        let corner = corner();
        let field = LikelihoodField::new(&corner, 0.05, 0.06, 1.0);
        let coarse = field.max_pooled(4);
        let m = correlative(&field, &coarse, &corner, Pose2::new(0.2, 0.1, 0.0), window, 8);
        assert!(m.spread.largest < 0.2, "a corner pins the scan: {m:?}");
        assert!(m.spread.least <= m.spread.largest, "{m:?}");
    }

    proptest::proptest! {
        /// The shifted sums, several at a time and with the points off the grid left out, are
        /// the one-at-a-time sums to the bit: on the grid, partly off it or all off it, on a
        /// field with unknown space (off the grid unknown), its coarse field (off the grid 0)
        /// and one without (off the grid 0, and known).
        #[test]
        fn shifted_sums_equal_one_at_a_time(
            walls in proptest::collection::vec((-3.0f64..3.0, -3.0f64..3.0), 1..40),
            scan in proptest::collection::vec((-6.0f64..6.0, -6.0f64..6.0), 1..60),
            (x0, x1) in (-100i64..100, 0i64..12),
            (y0, y1) in (-100i64..100, 0i64..12),
            at in (0.0f64..1.0, 0.0f64..1.0),
            n in 1usize..11,
        ) {
            let walls: Vec<[f64; 2]> =
                walls.iter().map(|&(x, y)| [x, y]).chain([[-3.0, -3.0], [3.0, 3.0]]).collect();
            let scan: Vec<[f64; 2]> = scan.iter().map(|&(x, y)| [x, y]).collect();
            let rays: Vec<_> = walls.iter().map(|&w| ([0.0, 0.0], w)).collect();
            let bare = LikelihoodField::new(&walls, 0.05, 0.06, 1.0);
            let field = bare.clone().with_unknown(&rays);
            let coarse = field.max_pooled(4);
            let (n, x1) = (n as i64, x1.max(n as i64 - 1));
            let shifts = [x0, x0 + x1, y0, y0 + y1];
            // A shift within those placed for, and a row of `n` from it.
            let dy = y0 + (at.1 * y1 as f64) as i64;
            let dx0 = x0 + (at.0 * (x1 - n + 1) as f64) as i64;
            let mut placed = Placed::default();
            for f in [&field, &coarse, &bare] {
                placed.place(f, &scan, 0.0, 0.0, shifts);
                let mut sums = vec![0.0; n as usize];
                let mut known = vec![(0.0, 0); n as usize];
                placed.sums(f, dx0, dy, &mut sums);
                placed.known_sums(f, dx0, dy, &mut known);
                for j in 0..n {
                    let (sum, (s, k)) = placed.one_at_a_time(f, dx0 + j, dy);
                    proptest::prop_assert_eq!(sums[j as usize].to_bits(), sum.to_bits());
                    proptest::prop_assert_eq!((known[j as usize].0.to_bits(), known[j as usize].1), (s.to_bits(), k));
                }
            }
        }
    }

    #[test]
    fn a_scan_ending_where_the_map_saw_through_is_contradicted() {
        // A wall 3 m ahead, 10 m long, seen from the origin (a beam every centimetre along it):
        // the space before it is known.
        let wall: Vec<[f64; 2]> = (0..200).map(|i| [3.0, -5.0 + i as f64 * 0.05]).collect();
        let rays: Vec<_> = (0..1000).map(|i| ([0.0, 0.0], [3.0, -5.0 + i as f64 * 0.01])).collect();
        let field = LikelihoodField::new(&wall, 0.05, 0.07, 3.5).with_unknown(&rays);
        let floor = (-4.5f32).exp();
        // A scan of its middle 2 m.
        let scan: Vec<[f64; 2]> = wall.iter().skip(80).take(40).copied().collect();
        let at = |x: f64| contradicted(&field, &scan, Pose2::new(x, 0.0, 0.0), floor);
        // On the wall, or 10 cm off it (1.4 σ): near it, nothing contradicted.
        assert_eq!((at(0.0), at(-0.1)), (0.0, 0.0));
        // 30 cm or half a metre nearer, where the map saw through: all of it.
        assert_eq!((at(-0.3), at(-0.5)), (1.0, 1.0));
        // A metre past the wall, where the map never saw: unknown, not contradicted.
        assert_eq!(at(1.0), 0.0);
        // Turned a little about the laser, its ends stray off the wall: some of it.
        let turned = contradicted(&field, &scan, Pose2::new(-0.3, 0.0, 0.3), floor);
        assert!(turned > 0.0 && turned < 1.0, "{turned}");
    }

    proptest::proptest! {
        /// What a scan contradicts is a share of what it lays on known space, for any map and
        /// scan, however far off the grid.
        #[test]
        fn contradicted_is_a_share_of_the_covered(
            walls in proptest::collection::vec((-3.0f64..3.0, -3.0f64..3.0), 1..40),
            scan in proptest::collection::vec((-9.0f64..9.0, -9.0f64..9.0), 0..60),
            (x, y, theta) in (-5.0f64..5.0, -5.0f64..5.0, -4.0f64..4.0),
            floor in 0.0f32..1.0,
        ) {
            let walls: Vec<[f64; 2]> = walls.iter().map(|&(x, y)| [x, y]).collect();
            let scan: Vec<[f64; 2]> = scan.iter().map(|&(x, y)| [x, y]).collect();
            let rays: Vec<_> = walls.iter().map(|&w| ([0.0, 0.0], w)).collect();
            let field = LikelihoodField::new(&walls, 0.05, 0.07, 1.0).with_unknown(&rays);
            let pose = Pose2::new(x, y, theta);
            let share = contradicted(&field, &scan, pose, floor);
            proptest::prop_assert!((0.0..=1.0).contains(&share));
            proptest::prop_assert!(share <= coverage(&field, &scan, pose));
        }
    }

    #[test]
    fn points_off_the_grid_for_every_shift_are_told_apart() {
        let walls = corner();
        let field = LikelihoodField::new(&walls, 0.05, 0.06, 0.5);
        let (w, h) = (field.geometry.width as f64 * 0.05, field.geometry.height as f64 * 0.05);
        let (ox, oy) = (field.geometry.origin_x, field.geometry.origin_y);
        // One point in the middle, one a cell inside the edge, one 2 m beyond it.
        let scan = [[ox + w / 2.0, oy + h / 2.0], [ox + 0.07, oy + h / 2.0], [ox - 2.0, oy + h / 2.0]];
        let mut placed = Placed::default();
        placed.place(&field, &scan, 0.0, 0.0, [-3, 3, -3, 3]);
        assert_eq!((placed.flat.len(), placed.edge.len(), placed.off), (2, 1, 1));
        assert_eq!(placed.edge[0].0, 1, "the edge point keeps its place among the others");
        placed.place(&field, &scan[..1], 0.0, 0.0, [-3, 3, -3, 3]);
        assert!(placed.edge.is_empty() && placed.off == 0);
    }

    #[test]
    fn recovers_a_known_offset() {
        let world = corner();
        let field = LikelihoodField::new(&world, 0.05, 0.06, 1.0);
        let coarse = field.max_pooled(4);
        let truth = Pose2::new(0.3, -0.2, 0.15);
        // The scan: the world seen from `truth`.
        let inv = truth.inverse();
        let scan: Vec<[f64; 2]> = world
            .iter()
            .map(|p| {
                let q = inv.compose(&Pose2::new(p[0], p[1], 0.0));
                [q.x, q.y]
            })
            .collect();
        let guess = Pose2::new(0.0, 0.0, 0.0);
        let m = correlative(&field, &coarse, &scan, guess, Window { linear: 0.6, angular: 0.3 }, 8);
        assert!((m.pose.x - 0.3).abs() < 0.06 && (m.pose.y + 0.2).abs() < 0.06, "{m:?}");
        let m = refine(&field, &scan, m.pose, m.pose, weak_prior(scan.len()), 20);
        assert!(
            (m.pose.x - 0.3).abs() < 0.02
                && (m.pose.y + 0.2).abs() < 0.02
                && (m.pose.theta - 0.15).abs() < 0.01,
            "{m:?}"
        );
        assert!(m.score > 0.8, "{m:?}");
    }
}
