//! How uncertain one pose of the graph is relative to another: the search window a loop
//! closure between them needs.
//!
//! Along the path the front end's errors add up as a random walk (the variance grows with
//! the distance driven and the angle turned, not with the number of scans it was cut into),
//! and a heading error turns into a position error as the path goes on. Through a loop
//! closure the uncertainty is the closure's own. The bound is the least uncertain path
//! through the graph (a Dijkstra search), an upper bound of what the optimiser's marginals
//! would say, without inverting anything.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use crate::graph::Edge;

/// The front end's drift: variance per metre driven and per radian turned, and a systematic
/// part that grows with the distance itself (a scale error: along a featureless corridor the
/// odometry measures the distance, and its error does not average out).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Drift {
    /// Systematic position error per metre driven (a fraction).
    pub scale: f64,
    /// Position variance per metre, m²/m.
    pub position: f64,
    /// Heading variance per metre, rad²/m.
    pub heading_per_metre: f64,
    /// Heading variance per radian turned, rad²/rad.
    pub heading_per_turn: f64,
}

impl Default for Drift {
    /// 2 % of the distance (an odometry's scale error, where the scans cannot measure it), 3 cm
    /// and 0.6° of standard deviation after a metre, 1 % of a turn: a bound, not an estimate.
    fn default() -> Self {
        Drift {
            scale: 0.02,
            position: 0.03f64.powi(2),
            heading_per_metre: 0.01f64.powi(2),
            heading_per_turn: 0.01f64.powi(2),
        }
    }
}

/// Position and heading variance of one pose relative to another (m², rad²), and their
/// covariance (m·rad): a heading error now moves every position further on.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Uncertainty {
    /// Position variance (across the path), m².
    pub position: f64,
    /// Covariance of that position and the heading, m·rad.
    pub cross: f64,
    /// Heading variance, rad².
    pub heading: f64,
    /// The systematic part of the position error, metres (added, not in quadrature).
    pub systematic: f64,
}

impl Uncertainty {
    /// The position variance with the systematic part, m².
    pub fn total(&self) -> f64 {
        self.position + self.systematic * self.systematic
    }

    /// After `length` metres more, with the step's own `noise` added: the position moves by
    /// `length × heading error` (the lateral error of a path, linearised), the step's heading
    /// noise arising evenly along it (so that one step of 1 m and ten of 0.1 m agree).
    fn then(&self, noise: &Uncertainty, length: f64) -> Uncertainty {
        let l2 = length * length;
        Uncertainty {
            position: self.position
                + 2.0 * length * self.cross
                + l2 * self.heading
                + noise.position
                + l2 * noise.heading / 3.0,
            cross: self.cross + length * self.heading + length * noise.heading / 2.0,
            heading: self.heading + noise.heading,
            systematic: self.systematic + noise.systematic,
        }
    }
}

impl Uncertainty {
    /// Standard deviations: metres (both parts), radians.
    pub fn sigma(&self) -> (f64, f64) {
        (self.total().sqrt(), self.heading.sqrt())
    }
}

/// The graph's edges by node, for the search: the chain's steps in one array (walked in
/// order, most of a search), the other edges by node.
#[derive(Clone, Debug, Default)]
pub struct Adjacency {
    /// The edge between nodes `i` and `i + 1`, with its length, metres.
    steps: Vec<Option<(Uncertainty, f64)>>,
    /// Every other edge, at both its nodes: the node at its other end, its uncertainty, its
    /// length.
    others: Vec<Vec<(usize, Uncertainty, f64)>>,
}

impl Adjacency {
    /// Adds an edge: a chain edge (not robust) by the drift over its motion, a closure by its
    /// own information (its weakest direction).
    pub fn add(&mut self, edge: &Edge, drift: &Drift) {
        let z = edge.measurement;
        let length = z.x.hypot(z.y);
        let u = if edge.robust {
            let xy = edge.information.fixed_view::<2, 2>(0, 0).into_owned();
            let weakest = xy.symmetric_eigenvalues().min().max(1e-9);
            Uncertainty {
                position: 1.0 / weakest,
                cross: 0.0,
                heading: 1.0 / edge.information[(2, 2)].max(1e-9),
                systematic: 0.0,
            }
        } else {
            Uncertainty {
                position: drift.position * length,
                cross: 0.0,
                heading: drift.heading_per_metre * length + drift.heading_per_turn * z.theta.abs(),
                systematic: drift.scale * length,
            }
        };
        let n = edge.from.max(edge.to) + 1;
        if self.others.len() < n {
            self.others.resize(n, Vec::new());
            self.steps.resize(n, None);
        }
        let low = edge.from.min(edge.to);
        if edge.from.abs_diff(edge.to) == 1 && self.steps[low].is_none() {
            self.steps[low] = Some((u, length));
        } else {
            self.others[edge.from].push((edge.to, u, length));
            self.others[edge.to].push((edge.from, u, length));
        }
    }

    /// Takes out a closure [`add`](Self::add)ed before (one of them, if it was added twice).
    pub fn remove(&mut self, edge: &Edge) {
        let length = edge.measurement.x.hypot(edge.measurement.y);
        for (at, other) in [(edge.from, edge.to), (edge.to, edge.from)] {
            if let Some(list) = self.others.get_mut(at)
                && let Some(i) = list.iter().position(|&(j, _, l)| j == other && l == length)
            {
                list.remove(i);
            }
        }
    }

    /// Node `i`'s edges: the node at the other end, its uncertainty and length, and whether
    /// it is a step of the chain.
    fn edges(&self, i: usize) -> impl Iterator<Item = (usize, Uncertainty, f64, bool)> + '_ {
        let back = i.checked_sub(1).and_then(|j| self.steps[j].map(|(u, l)| (j, u, l, true)));
        let ahead = self.steps[i].map(|(u, l)| (i + 1, u, l, true));
        let others = self.others[i].iter().map(|&(j, u, l)| (j, u, l, false));
        back.into_iter().chain(ahead).chain(others)
    }

    /// The uncertainty of `to` relative to `from` along the least uncertain path (by position),
    /// `None` when no path joins them.
    ///
    /// A Dijkstra search whose states are the graph's junctions (nodes with an edge besides
    /// the two to their neighbours in the chain, and the two ends): between junctions the
    /// path can only follow the chain, so it is walked, step by step as a node-by-node search
    /// would take it, without a heap or a best value per node. A dense log's graph is
    /// thousands of chain nodes between a few closures.
    pub fn between(&self, from: usize, to: usize) -> Option<Uncertainty> {
        if from == to {
            return Some(Uncertainty::default());
        }
        let n = self.others.len();
        if from >= n || to >= n {
            return None;
        }
        // A chain node: its only edges are the steps to its neighbours.
        let plain = |i: usize| i != from && i != to && self.others[i].is_empty();
        let mut best = vec![f64::INFINITY; n];
        let mut heap = BinaryHeap::new();
        best[from] = 0.0;
        heap.push(State { u: Uncertainty::default(), node: from });
        while let Some(State { u, node }) = heap.pop() {
            if node == to {
                return Some(u);
            }
            if u.total() > best[node] {
                continue;
            }
            for (first, e, length, step) in self.edges(node) {
                let mut v = u.then(&e, length);
                let mut at = first;
                // Along the chain to the next junction, the way the step went (a walk no
                // better than what `to` already has cannot become better).
                let ahead = first > node;
                while step && plain(at) && v.total() < best[to] {
                    let next =
                        if ahead { self.steps[at] } else { at.checked_sub(1).and_then(|j| self.steps[j]) };
                    let Some((e, length)) = next else { break };
                    v = v.then(&e, length);
                    at = if ahead { at + 1 } else { at - 1 };
                }
                if v.total() < best[at] {
                    best[at] = v.total();
                    heap.push(State { u: v, node: at });
                }
            }
        }
        None
    }
}

/// A search state, least position variance first (ties by node, for determinism).
#[derive(Clone, Copy, Debug, PartialEq)]
struct State {
    u: Uncertainty,
    node: usize,
}

impl Eq for State {}

impl Ord for State {
    fn cmp(&self, other: &Self) -> Ordering {
        other.u.total().total_cmp(&self.u.total()).then(other.node.cmp(&self.node))
    }
}

impl PartialOrd for State {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::diagonal;
    use rfidbot_msgs::Pose2;

    fn chain(steps: usize, step: Pose2) -> Vec<Edge> {
        (0..steps)
            .map(|i| Edge {
                from: i,
                to: i + 1,
                measurement: step,
                information: diagonal(1e5, 1e5, 1e6),
                robust: false,
            })
            .collect()
    }

    /// The node-by-node Dijkstra search [`Adjacency::between`] replaced.
    fn between_node_by_node(graph: &Adjacency, from: usize, to: usize) -> Option<Uncertainty> {
        if from == to {
            return Some(Uncertainty::default());
        }
        let n = graph.others.len();
        if from >= n || to >= n {
            return None;
        }
        let mut best = vec![f64::INFINITY; n];
        let mut heap = BinaryHeap::new();
        best[from] = 0.0;
        heap.push(State { u: Uncertainty::default(), node: from });
        while let Some(State { u, node }) = heap.pop() {
            if node == to {
                return Some(u);
            }
            if u.total() > best[node] {
                continue;
            }
            for (next, e, length, _) in graph.edges(node) {
                let v = u.then(&e, length);
                if v.total() < best[next] {
                    best[next] = v.total();
                    heap.push(State { u: v, node: next });
                }
            }
        }
        None
    }

    proptest::proptest! {
        /// A chain of random steps, some gaps in it, and random closures: the junction search
        /// finds what the node-by-node search finds, to the bit.
        #[test]
        fn the_junction_search_is_the_node_by_node_search(
            steps in proptest::collection::vec((0.0f64..1.0, -0.5f64..0.5, proptest::bool::weighted(0.03)), 2..120),
            closures in proptest::collection::vec((0usize..120, 0usize..120, 1.0f64..1e4, 1.0f64..1e5), 0..8),
            ends in (0usize..125, 0usize..125),
        ) {
            let drift = Drift::default();
            let mut graph = Adjacency::default();
            for (i, &(x, theta, gap)) in steps.iter().enumerate() {
                if !gap {
                    graph.add(
                        &Edge { from: i, to: i + 1, measurement: Pose2::new(x, 0.0, theta), information: diagonal(1e4, 1e4, 1e5), robust: false },
                        &drift,
                    );
                }
            }
            let n = steps.len() + 1;
            for &(a, b, xy, th) in &closures {
                let (a, b) = (a % n, b % n);
                if a != b {
                    graph.add(
                        &Edge { from: a, to: b, measurement: Pose2::new(0.1, 0.0, 0.0), information: diagonal(xy, xy * 2.0, th), robust: true },
                        &drift,
                    );
                }
            }
            for (from, to) in [ends, (ends.1, ends.0), (0, n - 1), (n - 1, ends.0 % n)] {
                proptest::prop_assert_eq!(graph.between(from, to), between_node_by_node(&graph, from, to));
            }
        }
    }

    #[test]
    fn grows_with_the_distance_not_the_number_of_scans() {
        let drift = Drift::default();
        let (mut coarse, mut fine) = (Adjacency::default(), Adjacency::default());
        chain(10, Pose2::new(1.0, 0.0, 0.0)).iter().for_each(|e| coarse.add(e, &drift));
        chain(100, Pose2::new(0.1, 0.0, 0.0)).iter().for_each(|e| fine.add(e, &drift));
        let (a, b) = (coarse.between(0, 10).unwrap(), fine.between(0, 100).unwrap());
        assert!((a.heading - b.heading).abs() < 1e-12);
        assert!((a.position - b.position).abs() < 1e-9, "{a:?} vs {b:?}");
        // 10 m: the random walk's 3 cm × √10 and the heading's swing, q L³ / 3.
        let expected = drift.position * 10.0 + drift.heading_per_metre * 1000.0 / 3.0;
        assert!((b.position - expected).abs() < 1e-9, "{b:?}, {expected}");
        // The systematic part adds up along the path, whatever the steps.
        assert!((a.systematic - 0.2).abs() < 1e-12 && (b.systematic - 0.2).abs() < 1e-9, "{a:?} {b:?}");
        assert!((a.sigma().0.powi(2) - a.position - 0.04).abs() < 1e-12);
        // Farther is less certain; symmetric; nothing to itself.
        assert!(coarse.between(0, 5).unwrap().position < a.position);
        assert_eq!(coarse.between(10, 0), coarse.between(0, 10));
        assert_eq!(coarse.between(3, 3), Some(Uncertainty::default()));
        assert_eq!(coarse.between(0, 11), None);
    }

    #[test]
    fn a_closure_makes_the_far_end_of_a_loop_near() {
        let drift = Drift::default();
        let mut graph = Adjacency::default();
        let edges = chain(100, Pose2::new(1.0, 0.0, 0.0));
        edges.iter().for_each(|e| graph.add(e, &drift));
        let open = graph.between(0, 100).unwrap();
        graph.add(
            &Edge {
                from: 0,
                to: 99,
                measurement: Pose2::new(0.5, 0.0, 0.0),
                information: diagonal(100.0, 400.0, 4000.0),
                robust: true,
            },
            &drift,
        );
        let closed = graph.between(0, 100).unwrap();
        assert!(closed.position < 0.05 * open.position, "{closed:?} vs {open:?}");
        // Through the closure: its weakest direction (10 cm) and one more step.
        assert!(closed.sigma().0 > 0.1 && closed.sigma().0 < 0.12, "{closed:?}");
    }

    #[test]
    fn a_closure_taken_out_leaves_the_loop_open() {
        let drift = Drift::default();
        let mut graph = Adjacency::default();
        chain(100, Pose2::new(1.0, 0.0, 0.0)).iter().for_each(|e| graph.add(e, &drift));
        let open = graph.between(0, 100);
        let closure = |to, x| Edge {
            from: 0,
            to,
            measurement: Pose2::new(x, 0.0, 0.0),
            information: diagonal(100.0, 400.0, 4000.0),
            robust: true,
        };
        // Two closures between the same scans, and one elsewhere: taking one out leaves the
        // other two.
        graph.add(&closure(99, 0.5), &drift);
        graph.add(&closure(99, 0.7), &drift);
        graph.add(&closure(50, 0.2), &drift);
        let closed = graph.between(0, 100).unwrap();
        graph.remove(&closure(99, 0.5));
        // The other, 0.2 m longer, is a little less sure.
        let still = graph.between(0, 100).unwrap();
        assert!(
            still.position > closed.position && still.position < 1.01 * closed.position,
            "{still:?} vs {closed:?}"
        );
        graph.remove(&closure(99, 0.7));
        let halfway = graph.between(0, 100).unwrap();
        assert!(halfway.position > 10.0 * closed.position, "{halfway:?} vs {closed:?}");
        graph.remove(&closure(50, 0.2));
        assert_eq!(graph.between(0, 100), open);
        // One never added: nothing changes.
        graph.remove(&closure(20, 0.3));
        assert_eq!(graph.between(0, 100), open);
    }
}
