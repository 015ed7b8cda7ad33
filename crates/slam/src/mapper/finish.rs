//! The end of the log: the final search of every key scan against the submaps of the other
//! passes near it, and the last pass (`--polish`) that refines each key scan against its
//! neighbours at their final poses.

use rfidbot_msgs::{Pose2, normalize_angle};

use super::closures::{closure_search, landing};
use super::{Mapper, Submap, match_information, translation_information};
use crate::graph::{Edge, optimize};
use crate::likelihood::LikelihoodField;
use crate::matcher::{Window, refine, weak_prior};

impl Mapper {
    /// The end of the log: the whole graph optimised, then (with
    /// [`MapperOptions::final_closures`](super::MapperOptions::final_closures)) every key scan a
    /// [`loop_search_every`](super::MapperOptions::loop_search_every) apart matched against the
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

    /// A round of the last pass: key scans [`polish_spacing`](super::MapperOptions::polish_spacing) apart,
    /// each refined (Gauss–Newton, a weak prior, no search) against its
    /// [`polish_neighbours`](super::MapperOptions::polish_neighbours) each side at their optimised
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

    /// The key scans cut into submaps of [`MapperOptions::submap_travel`](super::MapperOptions::submap_travel) metres of travel.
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

/// The least score a polished scan's refinement must have to be taken ([`Mapper::finish`]):
/// the recovery's "fits well".
const POLISH_SCORE: f64 = 0.8;

/// The least [`translation_conditioning`](super::translation_conditioning) of a polished scan's refinement ([`Mapper::finish`]):
/// its weakest direction pinned at least a tenth as firmly as its strongest.
const POLISH_CONDITIONING: f64 = 0.1;

/// The weakest standard deviation a polished scan's refinement may have in position (by its
/// [`match_information`]), metres: half of what the pass may move it.
const POLISH_PIN: f64 = 0.05;

/// The farthest a polish may move a scan from the graph's pose: it corrects centimetres.
const POLISH_REACH: Window = Window { linear: 0.1, angular: 0.02 };
