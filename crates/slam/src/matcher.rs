//! Scan matching against a likelihood field: a correlative search over a window (Olson 2009;
//! coarse on a max-pooled field, then fine around the best coarse candidates), then
//! Gauss–Newton on the bilinearly interpolated field (as Cartographer's Ceres matcher).

use rfidbot_msgs::{Pose2, normalize_angle};

use crate::likelihood::LikelihoodField;

/// Where to search around a guess.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Window {
    /// ± metres in x and y.
    pub linear: f64,
    /// ± radians.
    pub angular: f64,
}

/// A match: the pose and its score, the mean field value over the scan's points (0–1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Match {
    /// The scan's robot pose.
    pub pose: Pose2,
    /// Mean likelihood of its points.
    pub score: f64,
}

fn transform(points: &[[f64; 2]], pose: Pose2) -> impl Iterator<Item = [f64; 2]> + '_ {
    let (s, c) = pose.theta.sin_cos();
    points.iter().map(move |p| [pose.x + c * p[0] - s * p[1], pose.y + s * p[0] + c * p[1]])
}

/// Sum and count of the known field values at `points` (already placed in the world).
fn known_sum(field: &LikelihoodField, points: impl Iterator<Item = [f64; 2]>) -> (f64, usize) {
    points.fold((0.0, 0), |(s, n), p| {
        let v = field.nearest(p[0], p[1]);
        if v >= 0.0 { (s + f64::from(v), n + 1) } else { (s, n) }
    })
}

/// The score of known values: their mean, scaled down when few points fall on known space.
fn mean_known(sum: f64, known: usize, total: usize) -> f64 {
    if known == 0 || total == 0 {
        return 0.0;
    }
    let coverage = known as f64 / total as f64;
    sum / known as f64 * coverage.min(0.5) * 2.0
}

/// The mean field value of `points` (robot frame) at `pose`, over the points on known space.
pub fn score(field: &LikelihoodField, points: &[[f64; 2]], pose: Pose2) -> f64 {
    let (s, n) = known_sum(field, transform(points, pose));
    mean_known(s, n, points.len())
}

/// A small cost of straying from the prediction, so that where the scan cannot tell (along a
/// featureless corridor) the prediction wins instead of the search's first candidate.
fn penalty(dx: f64, dy: f64, dtheta: f64, window: Window) -> f64 {
    0.2 * ((dx * dx + dy * dy) / (window.linear * window.linear)
        + (dtheta * dtheta) / (window.angular * window.angular))
}

/// The correlative search: every rotation in the window (steps small enough that the farthest
/// point moves less than a fine cell), every translation on the coarse field, then the best
/// `keep` coarse candidates searched on the fine field.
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
    let n_rot = (window.angular / step).ceil() as i64;
    let n_lin = (window.linear / cr).ceil() as i64;
    let mut candidates: Vec<(f64, f64, f64, f64)> = Vec::new(); // (score, theta, x, y)
    let mut rotated = vec![[0.0; 2]; points.len()];
    for k in -n_rot..=n_rot {
        let theta = guess.theta + k as f64 * step;
        let (s, c) = theta.sin_cos();
        for (o, p) in rotated.iter_mut().zip(points) {
            *o = [c * p[0] - s * p[1], s * p[0] + c * p[1]];
        }
        for ix in -n_lin..=n_lin {
            for iy in -n_lin..=n_lin {
                let (x, y) = (guess.x + ix as f64 * cr, guess.y + iy as f64 * cr);
                let sum: f64 = rotated.iter().map(|p| f64::from(coarse.nearest(x + p[0], y + p[1]))).sum();
                candidates.push((sum, theta, x, y));
            }
        }
    }
    candidates.sort_by(|a, b| b.0.total_cmp(&a.0));
    candidates.truncate(keep.max(1));
    let mut best = Match { pose: guess, score: -1.0 };
    let mut best_ranked = f64::MIN;
    let n_fine = (cr / r / 2.0).ceil() as i64;
    for (_, theta, cx, cy) in candidates {
        for k in -1..=1 {
            let theta = theta + k as f64 * step / 2.0;
            let (s, c) = theta.sin_cos();
            for (o, p) in rotated.iter_mut().zip(points) {
                *o = [c * p[0] - s * p[1], s * p[0] + c * p[1]];
            }
            for ix in -n_fine..=n_fine {
                for iy in -n_fine..=n_fine {
                    let (x, y) = (cx + ix as f64 * r, cy + iy as f64 * r);
                    let (s, n) = known_sum(fine, rotated.iter().map(|p| [x + p[0], y + p[1]]));
                    let sc = mean_known(s, n, points.len());
                    let ranked = sc - penalty(x - guess.x, y - guess.y, theta - guess.theta, window);
                    if ranked > best_ranked {
                        best_ranked = ranked;
                        best = Match { pose: Pose2::new(x, y, normalize_angle(theta)), score: sc };
                    }
                }
            }
        }
    }
    best
}

/// Gauss–Newton on `Σ (1 − M(T·p))²` from `start`, with a weak pull towards `anchor` (the
/// odometry's prediction): where the scan cannot tell a direction (along a featureless
/// corridor), the prediction decides it.
pub fn refine(
    field: &LikelihoodField,
    points: &[[f64; 2]],
    start: Pose2,
    anchor: Pose2,
    iterations: usize,
) -> Match {
    let mut pose = start;
    let n = points.len().max(1) as f64;
    // The pull towards the search's answer: about a point's worth per 10 cm and per 3°.
    let prior = [n / 100.0 * 100.0 / 100.0 * 1.0, n / 100.0, n / 100.0 * 11.0];
    for _ in 0..iterations {
        let (s, c) = pose.theta.sin_cos();
        let mut h = nalgebra::Matrix3::<f64>::zeros();
        let mut g = nalgebra::Vector3::<f64>::zeros();
        for p in points {
            let wx = pose.x + c * p[0] - s * p[1];
            let wy = pose.y + s * p[0] + c * p[1];
            let Some((v, dx, dy)) = field.sample_known(wx, wy) else { continue };
            let r = 1.0 - v;
            let dtheta = dx * (-s * p[0] - c * p[1]) + dy * (c * p[0] - s * p[1]);
            // r = 1 − M: its Jacobian is −∇M.
            let j = nalgebra::Vector3::new(-dx, -dy, -dtheta);
            h += j * j.transpose();
            g += j * r;
        }
        let d = [pose.x - anchor.x, pose.y - anchor.y, normalize_angle(pose.theta - anchor.theta)];
        for i in 0..3 {
            h[(i, i)] += prior[i];
            g[i] += prior[i] * d[i];
        }
        let Some(step) = h.lu().solve(&(-g)) else { break };
        pose = Pose2::new(pose.x + step[0], pose.y + step[1], normalize_angle(pose.theta + step[2]));
        if step.norm() < 1e-5 {
            break;
        }
    }
    let refined = Match { pose, score: score(field, points, pose) };
    let original = Match { pose: start, score: score(field, points, start) };
    if refined.score >= original.score { refined } else { original }
}

/// The data term's Gauss–Newton Hessian `JᵀJ` at `pose` (x, y, θ): how sharply the field pins
/// each direction. Along a featureless corridor it is nearly zero.
pub fn hessian(field: &LikelihoodField, points: &[[f64; 2]], pose: Pose2) -> nalgebra::Matrix3<f64> {
    let (s, c) = pose.theta.sin_cos();
    let mut h = nalgebra::Matrix3::<f64>::zeros();
    for p in points {
        let wx = pose.x + c * p[0] - s * p[1];
        let wy = pose.y + s * p[0] + c * p[1];
        let Some((_, dx, dy)) = field.sample_known(wx, wy) else { continue };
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
        let m = refine(&field, &scan, m.pose, m.pose, 20);
        assert!(
            (m.pose.x - 0.3).abs() < 0.02
                && (m.pose.y + 0.2).abs() < 0.02
                && (m.pose.theta - 0.15).abs() < 0.01,
            "{m:?}"
        );
        assert!(m.score > 0.8, "{m:?}");
    }
}
