//! A pose graph over SE(2) optimised by Gauss–Newton (damped where a step would raise the
//! error) with a robust Cauchy kernel, the normal equations solved by faer's sparse Cholesky
//! under a fill-reducing (AMD) ordering, so each iteration stays near linear in the number of
//! poses for the sparse graphs SLAM makes, loop closures included.

use faer::linalg::solvers::SolveCore;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{Argsort, Pair, SparseColMat, SymbolicSparseColMat};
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

/// The weight edge `e`'s kernel gives its error `err`, and the error's cost: for a robust edge
/// the Cauchy kernel's (`cauchy` is its scale in standard deviations), else 1 and the squared
/// error in its information's units.
fn weighed(err: &[f64; 3], e: &Edge, cauchy: f64) -> (f64, f64) {
    let info = &e.information;
    let chi2: f64 = (0..3).map(|m| (0..3).map(|k| err[m] * info[(m, k)] * err[k]).sum::<f64>()).sum();
    if e.robust {
        let c2 = cauchy * cauchy;
        (1.0 / (1.0 + chi2 / c2), c2 * (1.0 + chi2 / c2).ln())
    } else {
        (1.0, chi2)
    }
}

/// The total (robust) weighted squared error of `edges` at `poses`.
fn cost(poses: &[Pose2], edges: &[Edge], cauchy: f64) -> f64 {
    edges.iter().map(|e| weighed(&linearize(poses[e.from], poses[e.to], e.measurement).0, e, cauchy).1).sum()
}

/// The normal equations H Δ = −b of a graph at its poses.
struct NormalEquations {
    /// The lower triangle of H: its entries' rows and columns (duplicates to be summed) and
    /// their values.
    entries: Vec<Pair<usize, usize>>,
    values: Vec<f64>,
    b: Vec<f64>,
    /// H's diagonal, for the damping.
    diagonal: Vec<f64>,
    /// The total (robust) weighted squared error at the poses.
    total: f64,
}

/// The normal equations of `edges` at `poses`.
#[allow(clippy::needless_range_loop, reason = "3×3 block products read clearest as index loops")]
fn normal_equations(poses: &[Pose2], edges: &[Edge], cauchy: f64) -> NormalEquations {
    let n = poses.len();
    let mut entries = Vec::with_capacity(edges.len() * 21 + 6 * n);
    let mut values = Vec::with_capacity(edges.len() * 21 + 6 * n);
    let mut b = vec![0.0; 3 * n];
    let mut diagonal = vec![0.0; 3 * n];
    let mut total = 0.0;
    for e in edges {
        let (err, ja, jb) = linearize(poses[e.from], poses[e.to], e.measurement);
        let info = &e.information;
        let (w, rho) = weighed(&err, e, cauchy);
        total += rho;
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
                            entries.push(Pair { row, col: column });
                            values.push(v);
                            if row == column {
                                diagonal[row] += v;
                            }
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
    for (k, v) in (0..3).map(|k| (k, 1e9)).chain((0..3 * n).map(|k| (k, 1e-6))) {
        entries.push(Pair { row: k, col: k });
        values.push(v);
    }
    NormalEquations { entries, values, b, diagonal, total }
}

/// Optimises `poses` (pose 0 held fixed) for `iterations` at most; `cauchy` is the robust
/// kernel's scale in units of the error's standard deviations. Returns the final total
/// (robust) weighted squared error.
///
/// Each iteration takes the Gauss–Newton step if it lowers the error, as it nearly always
/// does. Where it does not (a graph pinned weakly in some direction, a corridor's chain of
/// matches along it, given a closure metres off: the linearisation's step overshoots, and
/// undamped the steps grow until the graph is torn apart), the step is damped, Levenberg–
/// Marquardt's way, until one does; the damping eases off again with each step taken.
pub fn optimize(poses: &mut [Pose2], edges: &[Edge], iterations: usize, cauchy: f64) -> f64 {
    let n = poses.len();
    if n < 2 || edges.is_empty() {
        return 0.0;
    }
    let mut last = f64::INFINITY;
    // Marquardt's λ, in units of H's diagonal: 0 is the Gauss–Newton step.
    let mut damping = 0.0;
    // The symbolic factorisation (the fill-reducing ordering and the factor's pattern) depends
    // on the matrix's pattern alone: an iteration whose pattern is the last one's reuses it
    // (damping adds to the diagonal, which the pattern has already).
    let mut symbolic: Option<(Vec<usize>, Vec<usize>, SymbolicLlt<usize>)> = None;
    // Likewise the order faer sums the entries in, undamped and damped.
    let (mut undamped, mut damped) = (Assembly::default(), Assembly::default());
    for _ in 0..iterations {
        let NormalEquations { entries, values, b, diagonal, total } = normal_equations(poses, edges, cauchy);
        let mut solve = |damping: f64| -> Option<Vec<f64>> {
            let h = if damping > 0.0 {
                // The damping: one more entry on each of the diagonal's.
                let diagonal_entries = (0..3 * n).map(|k| Pair { row: k, col: k });
                let entries: Vec<_> = entries.iter().copied().chain(diagonal_entries).collect();
                let values: Vec<_> =
                    values.iter().copied().chain(diagonal.iter().map(|d| damping * d)).collect();
                damped.matrix(3 * n, &entries, &values)?
            } else {
                undamped.matrix(3 * n, &entries, &values)?
            };
            let pattern = h.symbolic();
            let analysed = match &symbolic {
                Some((c, r, s)) if c == pattern.col_ptr() && r == pattern.row_idx() => s.clone(),
                _ => {
                    let s = SymbolicLlt::try_new(pattern, Side::Lower).ok()?;
                    symbolic = Some((pattern.col_ptr().to_vec(), pattern.row_idx().to_vec(), s.clone()));
                    s
                }
            };
            let llt = Llt::try_new_with_symbolic(analysed, h.as_ref(), Side::Lower).ok()?;
            let mut dx = Mat::<f64>::from_fn(3 * n, 1, |i, _| -b[i]);
            llt.solve_in_place_with_conj(Conj::No, dx.as_mut());
            Some((0..3 * n).map(|i| dx[(i, 0)]).collect())
        };
        let stepped = |dx: &[f64]| -> Vec<Pose2> {
            poses
                .iter()
                .enumerate()
                .map(|(i, p)| {
                    Pose2::new(p.x + dx[3 * i], p.y + dx[3 * i + 1], normalize_angle(p.theta + dx[3 * i + 2]))
                })
                .collect()
        };
        // The step, damped until it lowers the error (or no step that does is left).
        let mut taken = None;
        while damping <= MAX_DAMPING {
            let Some(dx) = solve(damping) else { break };
            let next = stepped(&dx);
            // (A rise within rounding is no overshoot: near the minimum the step is tiny.)
            if cost(&next, edges, cauchy) <= total + 1e-9 * total.max(1.0) {
                taken = Some((dx, next));
                break;
            }
            damping = if damping == 0.0 { MIN_DAMPING } else { damping * 10.0 };
        }
        let Some((dx, next)) = taken else {
            last = total;
            break;
        };
        poses.copy_from_slice(&next);
        damping = if damping > MIN_DAMPING { damping / 10.0 } else { 0.0 };
        let step = dx.iter().map(|v| v * v).sum::<f64>().sqrt();
        let done = step < 1e-6 || (last - total).abs() < 1e-9 * last.max(1.0);
        last = total;
        if done {
            break;
        }
    }
    last
}

/// Symmetric matrices assembled again and again from entries in one pattern: the pattern's
/// structure and the order in which the entries are summed (faer's, as
/// [`SparseColMat::try_new_from_triplets`] would work them out) kept for the next matrix
/// whose entries lie where this one's did.
#[derive(Default)]
struct Assembly {
    entries: Vec<Pair<usize, usize>>,
    order: Option<(SymbolicSparseColMat<usize>, Argsort<usize>)>,
}

impl Assembly {
    /// The `n × n` matrix of `entries` (duplicates summed) holding `values`.
    fn matrix(
        &mut self,
        n: usize,
        entries: &[Pair<usize, usize>],
        values: &[f64],
    ) -> Option<SparseColMat<usize, f64>> {
        let kept = self.order.as_ref().is_some_and(|(s, _)| s.nrows() == n) && self.entries == entries;
        if !kept {
            self.order = SymbolicSparseColMat::try_new_from_indices(n, n, entries).ok();
            self.entries = entries.to_vec();
        }
        let (symbolic, order) = self.order.as_ref()?;
        SparseColMat::new_from_argsort(symbolic.clone(), order, values).ok()
    }
}

/// The first damping tried when the Gauss–Newton step does not lower the error.
const MIN_DAMPING: f64 = 1e-4;
/// The damping past which no step is tried: the graph is where it settles.
const MAX_DAMPING: f64 = 1e8;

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

    /// A graph in the text form of `fixtures/graphs/` (a line a pose, `P x y θ`, then a line an
    /// edge, `E from to x y θ`, the information's upper triangle row by row, `robust` 0 or 1).
    fn parse_graph(text: &str) -> (Vec<Pose2>, Vec<Edge>) {
        let (mut poses, mut edges) = (Vec::new(), Vec::new());
        for line in text.lines() {
            let mut words = line.split_whitespace();
            let kind = words.next();
            let v: Vec<f64> = words.map(|w| w.parse().unwrap()).collect();
            match kind {
                Some("P") => poses.push(Pose2::new(v[0], v[1], v[2])),
                Some("E") => {
                    let information = Matrix3::new(v[5], v[6], v[7], v[6], v[8], v[9], v[7], v[9], v[10]);
                    let measurement = Pose2::new(v[2], v[3], v[4]);
                    let (from, to, robust) = (v[0] as usize, v[1] as usize, v[11] != 0.0);
                    edges.push(Edge { from, to, measurement, information, robust });
                }
                _ => panic!("bad line {line:?}"),
            }
        }
        (poses, edges)
    }

    /// ring-420m (seed 2, a scan every 6 s) at the end of its first lap, when two closures
    /// one corridor over are confirmed: they ask for the lap's end 2.4 m across the corridor,
    /// against a robust closure of the scan before that holds it where it is, on a chain of
    /// matches that pins each step along its corridor hardly at all. Undamped, the
    /// Gauss–Newton steps grew from 14 m to 700 m and the error rose tenfold.
    #[test]
    fn a_confirmed_closure_across_a_corridor_lowers_the_error_and_tears_nothing() {
        let (mut poses, edges) =
            parse_graph(include_str!("../../../fixtures/graphs/ring-420m-lap-confirmed.txt"));
        let before = cost(&poses, &edges, 3.0);
        optimize(&mut poses, &edges, 10, 3.0);
        let after = cost(&poses, &edges, 3.0);
        assert!(after < before / 3.0, "{before} -> {after}");
        // Every step of the chain as long as its match says, to a metre.
        for e in edges.iter().filter(|e| e.to == e.from + 1) {
            let step = poses[e.from].between(&poses[e.to]);
            let (got, asked) = (step.x.hypot(step.y), e.measurement.x.hypot(e.measurement.y));
            assert!((got - asked).abs() < 1.0, "step {} -> {}: {got} m, its match {asked} m", e.from, e.to);
        }
    }
}
