//! A pose graph over SE(2) optimised by Gauss–Newton with a robust Cauchy kernel, the normal
//! equations solved by faer's sparse Cholesky under a fill-reducing (AMD) ordering, so each
//! iteration stays near linear in the number of poses for the sparse graphs SLAM makes, loop
//! closures included.

use faer::linalg::solvers::SolveCore;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{SparseColMat, Triplet};
use faer::{Conj, Mat, Side};
use nalgebra::{Matrix2, Matrix3, Vector2};
use rfidbot_msgs::{Pose2, normalize_angle};

/// A constraint: pose `to` seen from pose `from` is `measurement`, with the information (the
/// inverse covariance) of its error: x, y in the frame of `to` as measured, and θ.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Edge {
    /// The observing pose.
    pub from: usize,
    /// The observed pose.
    pub to: usize,
    /// `to` in `from`'s frame.
    pub measurement: Pose2,
    /// Information of x, y (m⁻²) and θ (rad⁻²), symmetric; [`in_frame`] turns a world-frame
    /// one (a scan match's Hessian) into this.
    pub information: Matrix3<f64>,
    /// Whether the robust kernel applies (loop closures; not the chain of matches).
    pub robust: bool,
}

/// The information of a pose's (x, y, θ) in the world frame as that of an edge's error in the
/// frame at heading `theta` (its `to` pose's): a corridor's weak direction stays along the
/// corridor whichever way the robot faces.
pub fn in_frame(world: &Matrix3<f64>, theta: f64) -> Matrix3<f64> {
    let (s, c) = theta.sin_cos();
    let t = Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0);
    let m = t.transpose() * world * t;
    (m + m.transpose()) / 2.0
}

/// A diagonal information: x, y, θ.
pub fn diagonal(x: f64, y: f64, theta: f64) -> Matrix3<f64> {
    Matrix3::from_diagonal(&nalgebra::Vector3::new(x, y, theta))
}

fn rot_t(theta: f64) -> Matrix2<f64> {
    let (s, c) = theta.sin_cos();
    Matrix2::new(c, s, -s, c)
}

/// The error of an edge and its Jacobians with respect to the two poses.
fn linearize(xi: Pose2, xj: Pose2, z: Pose2) -> ([f64; 3], [[f64; 3]; 3], [[f64; 3]; 3]) {
    let ti = Vector2::new(xi.x, xi.y);
    let tj = Vector2::new(xj.x, xj.y);
    let rzt = rot_t(z.theta);
    let rit = rot_t(xi.theta);
    let d = tj - ti;
    let et = rzt * (rit * d - Vector2::new(z.x, z.y));
    let eth = normalize_angle(xj.theta - xi.theta - z.theta);
    let (s, c) = xi.theta.sin_cos();
    let drit = Matrix2::new(-s, c, -c, -s);
    let a_t = -(rzt * rit);
    let a_th = rzt * drit * d;
    let b_t = rzt * rit;
    let a = [[a_t[(0, 0)], a_t[(0, 1)], a_th[0]], [a_t[(1, 0)], a_t[(1, 1)], a_th[1]], [0.0, 0.0, -1.0]];
    let b = [[b_t[(0, 0)], b_t[(0, 1)], 0.0], [b_t[(1, 0)], b_t[(1, 1)], 0.0], [0.0, 0.0, 1.0]];
    ([et[0], et[1], eth], a, b)
}

/// Optimises `poses` (pose 0 held fixed) for `iterations` at most; `cauchy` is the robust
/// kernel's scale in units of the error's standard deviations. Returns the final total
/// (robust) weighted squared error.
#[allow(clippy::needless_range_loop, reason = "3×3 block products read clearest as index loops")]
pub fn optimize(poses: &mut [Pose2], edges: &[Edge], iterations: usize, cauchy: f64) -> f64 {
    let n = poses.len();
    if n < 2 || edges.is_empty() {
        return 0.0;
    }
    let mut last = f64::INFINITY;
    // The symbolic factorisation (the fill-reducing ordering and the factor's pattern) depends
    // on the matrix's pattern alone: an iteration whose pattern is the last one's reuses it.
    let mut symbolic: Option<(Vec<usize>, Vec<usize>, SymbolicLlt<usize>)> = None;
    for _ in 0..iterations {
        // The lower triangle of H (duplicates are summed) and b.
        let mut triplets: Vec<Triplet<usize, usize, f64>> = Vec::with_capacity(edges.len() * 27 + 6 * n);
        let mut b = vec![0.0; 3 * n];
        let mut total = 0.0;
        for e in edges {
            let (err, ja, jb) = linearize(poses[e.from], poses[e.to], e.measurement);
            let info = &e.information;
            let chi2: f64 = (0..3).map(|m| (0..3).map(|k| err[m] * info[(m, k)] * err[k]).sum::<f64>()).sum();
            let w = if e.robust { 1.0 / (1.0 + chi2 / (cauchy * cauchy)) } else { 1.0 };
            total += if e.robust { cauchy * cauchy * (1.0 + chi2 / (cauchy * cauchy)).ln() } else { chi2 };
            let blocks = [(e.from, &ja), (e.to, &jb)];
            for (pi, ji) in blocks {
                for (pk, jk) in blocks {
                    for r in 0..3 {
                        for col in 0..3 {
                            let (row, column) = (3 * pi + r, 3 * pk + col);
                            if row < column {
                                continue;
                            }
                            let v: f64 = (0..3)
                                .map(|m| (0..3).map(|q| ji[m][r] * info[(m, q)] * jk[q][col]).sum::<f64>())
                                .sum::<f64>()
                                * w;
                            if v != 0.0 {
                                triplets.push(Triplet::new(row, column, v));
                            }
                        }
                    }
                }
                for r in 0..3 {
                    let v: f64 = (0..3)
                        .map(|m| (0..3).map(|q| ji[m][r] * info[(m, q)] * err[q]).sum::<f64>())
                        .sum::<f64>()
                        * w;
                    b[3 * pi + r] += v;
                }
            }
        }
        // Hold pose 0 where it is; a tiny damping keeps the system well posed.
        for k in 0..3 {
            triplets.push(Triplet::new(k, k, 1e9));
        }
        for k in 0..3 * n {
            triplets.push(Triplet::new(k, k, 1e-6));
        }
        let Ok(h) = SparseColMat::<usize, f64>::try_new_from_triplets(3 * n, 3 * n, &triplets) else { break };
        let pattern = h.symbolic();
        let analysed = match &symbolic {
            Some((c, r, s)) if c == pattern.col_ptr() && r == pattern.row_idx() => s.clone(),
            _ => {
                let Ok(s) = SymbolicLlt::try_new(pattern, Side::Lower) else { break };
                symbolic = Some((pattern.col_ptr().to_vec(), pattern.row_idx().to_vec(), s.clone()));
                s
            }
        };
        let Ok(llt) = Llt::try_new_with_symbolic(analysed, h.as_ref(), Side::Lower) else { break };
        let mut dx = Mat::<f64>::from_fn(3 * n, 1, |i, _| -b[i]);
        llt.solve_in_place_with_conj(Conj::No, dx.as_mut());
        let dx: Vec<f64> = (0..3 * n).map(|i| dx[(i, 0)]).collect();
        for (i, p) in poses.iter_mut().enumerate() {
            *p = Pose2::new(p.x + dx[3 * i], p.y + dx[3 * i + 1], normalize_angle(p.theta + dx[3 * i + 2]));
        }
        let step = dx.iter().map(|v| v * v).sum::<f64>().sqrt();
        let done = step < 1e-6 || (last - total).abs() < 1e-9 * last.max(1.0);
        last = total;
        if done {
            break;
        }
    }
    last
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A corridor along the world's y axis, driven facing up it: pinned across (world x), free
    /// along (world y). In the edges' frame (the robot's) that is pinned in y, free in x.
    #[test]
    fn a_world_information_turns_into_the_robots_frame() {
        let world = diagonal(1e4, 1.0, 50.0);
        let robot = in_frame(&world, std::f64::consts::FRAC_PI_2);
        assert!((robot - diagonal(1.0, 1e4, 50.0)).abs().max() < 1e-9, "{robot}");
        // Facing along x nothing turns; at 45° the weak direction is the diagonal.
        assert!((in_frame(&world, 0.0) - world).abs().max() < 1e-12);
        let d = in_frame(&world, std::f64::consts::FRAC_PI_4);
        let along = nalgebra::Vector3::new(1.0, 1.0, 0.0).normalize();
        let along_world = nalgebra::Vector3::new(0.0, 1.0, 0.0);
        assert!((along.dot(&(d * along)) - along_world.dot(&(world * along_world))).abs() < 1e-9);
    }

    /// The chain's matches measured 1 m a step along a corridor (they cannot tell the distance
    /// along it); a closure says the robot went 9.45 m. The chain gives way along the
    /// corridor and stays straight across it.
    #[test]
    fn a_corridor_gives_way_along_itself_not_across() {
        let up = std::f64::consts::FRAC_PI_2;
        let info = in_frame(&diagonal(1e4, 1.0, 1e4), up);
        let mut poses: Vec<Pose2> = (0..10).map(|i| Pose2::new(0.0, i as f64, up)).collect();
        let step = Pose2::new(1.0, 0.0, 0.0);
        let mut edges: Vec<Edge> = (0..9)
            .map(|i| Edge { from: i, to: i + 1, measurement: step, information: info, robust: false })
            .collect();
        edges.push(Edge {
            from: 0,
            to: 9,
            measurement: Pose2::new(9.45, 0.0, 0.0),
            information: diagonal(1e3, 1e3, 1e3),
            robust: false,
        });
        optimize(&mut poses, &edges, 10, 3.0);
        assert!((poses[9].y - 9.45).abs() < 0.01, "{:?}", poses[9]);
        for p in &poses {
            assert!(p.x.abs() < 1e-3 && (p.theta - up).abs() < 1e-3, "{p:?}");
        }
    }

    #[test]
    fn closes_a_square_loop_and_ignores_a_false_closure() {
        let truth = [
            Pose2::new(0.0, 0.0, 0.0),
            Pose2::new(2.0, 0.0, std::f64::consts::FRAC_PI_2),
            Pose2::new(2.0, 2.0, std::f64::consts::PI),
            Pose2::new(0.0, 2.0, -std::f64::consts::FRAC_PI_2),
        ];
        let info = diagonal(100.0, 100.0, 400.0);
        let mut edges = vec![];
        let mut poses = vec![Pose2::default()];
        for i in 0..3 {
            let mut z = truth[i].between(&truth[i + 1]);
            z.theta += 0.05;
            edges.push(Edge { from: i, to: i + 1, measurement: z, information: info, robust: false });
            let last = *poses.last().unwrap();
            poses.push(last.compose(&z));
        }
        edges.push(Edge {
            from: 3,
            to: 0,
            measurement: truth[3].between(&truth[0]),
            information: diagonal(1000.0, 1000.0, 4000.0),
            robust: true,
        });
        // A false closure: "pose 2 is at pose 0".
        edges.push(Edge {
            from: 2,
            to: 0,
            measurement: Pose2::default(),
            information: diagonal(1000.0, 1000.0, 4000.0),
            robust: true,
        });
        let before = poses[3];
        optimize(&mut poses, &edges, 30, 3.0);
        let err = |p: Pose2, t: Pose2| (p.x - t.x).hypot(p.y - t.y);
        assert!(err(poses[3], truth[3]) < err(before, truth[3]), "{:?}", poses[3]);
        assert!(err(poses[2], truth[2]) < 0.5, "the false closure dragged pose 2: {:?}", poses[2]);
    }
}
