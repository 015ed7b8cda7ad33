//! The end of the log: the final search of every key scan against the submaps of the other
//! passes near it, and the last pass (`--polish`) that refines each key scan against its
//! neighbours at their final poses.

use std::sync::Arc;

use rayon::prelude::*;
use rfidbot_msgs::{Pose2, normalize_angle};

use super::closures::{Closure, Search, closure_search, landing};
use super::{Mapper, MapperOptions, ScanGeometry, Submap, match_information, translation_information};
use crate::graph::Edge;
use crate::likelihood::LikelihoodField;
use crate::matcher::{Window, refine, weak_prior};

impl Mapper {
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

    /// A round of the last pass: key scans
    /// [`polish_spacing`](MapperOptions::polish_spacing) apart, each refined (Gauss–Newton, a
    /// weak prior, no search) against its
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
        // Each one's correction, in the world frame about the scan (dx, dy, dθ): worked out in
        // parallel (the poses do not move until all are), a block of scans at a time, each
        // block's neighbours' geometries worked out once.
        let mut corrections: Vec<(usize, [f64; 3])> = Vec::new();
        for block in chosen.chunks(POLISH_BLOCK) {
            let neighbours: Vec<Vec<usize>> = block
                .iter()
                .map(|&c| {
                    let (mut before, after) = self.keys_about(
                        c,
                        self.keys.len(),
                        o.polish_neighbours,
                        o.polish_spacing,
                        f64::INFINITY,
                    );
                    before.extend(after);
                    before
                })
                .collect();
            let mut needed: Vec<usize> = neighbours.iter().flatten().copied().collect();
            needed.sort_unstable();
            needed.dedup();
            let geometries: foldhash::HashMap<usize, Arc<ScanGeometry>> =
                needed.par_iter().map(|&i| (i, Arc::new(self.scan_geometry(&self.nodes[i].scan)))).collect();
            let found: Vec<Option<(usize, [f64; 3])>> = block
                .par_iter()
                .zip(&neighbours)
                .map(|(&c, neighbours)| self.polished(self.keys[c], neighbours, &geometries, &o))
                .collect();
            corrections.extend(found.into_iter().flatten());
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

    /// Key scan `k` refined against the key scans `neighbours` (their geometries in
    /// `geometries`, or worked out): its correction, if the pass takes it.
    fn polished(
        &self,
        k: usize,
        neighbours: &[usize],
        geometries: &foldhash::HashMap<usize, Arc<ScanGeometry>>,
        o: &MapperOptions,
    ) -> Option<(usize, [f64; 3])> {
        if self.nodes[k].points.len() < 20 {
            return None;
        }
        let (map, seen) = self.world_map_from(neighbours, geometries);
        if map.len() < 50 {
            return None;
        }
        let (points, pose) = (&self.nodes[k].points, self.nodes[k].pose);
        // Only where the scan can land (the neighbours' maps reach far beyond it): the
        // whole field's cells there.
        let field = match landing(points, pose, POLISH_REACH) {
            Some(keep) => LikelihoodField::cropped(&map, o.resolution, o.sigma, 1.0, keep),
            None => LikelihoodField::new(&map, o.resolution, o.sigma, 1.0),
        }
        .with_seen(&seen)
        .with_laser([o.laser.x, o.laser.y]);
        let m = refine(&field, points, pose, pose, weak_prior(points.len()), 20);
        let d = [m.pose.x - pose.x, m.pose.y - pose.y, normalize_angle(m.pose.theta - pose.theta)];
        // With a weak prior the refinement slides freely along what the scan does not
        // pin (a corridor, a few points through glass): there the graph's pose, held by
        // the odometry, stays.
        let (weakest, strongest) = translation_information(&match_information(&field, points, m.pose));
        (m.score >= POLISH_SCORE
            && d[0].hypot(d[1]) <= POLISH_REACH.linear
            && d[2].abs() <= POLISH_REACH.angular
            && weakest >= POLISH_CONDITIONING * strongest
            && weakest >= POLISH_PIN.powi(-2))
        .then_some((k, d))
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
                    // Squared distances: the same order, without a root a scan.
                    let d2 = s
                        .nodes
                        .iter()
                        .map(|&j| {
                            (self.nodes[j].pose.x - me.x).powi(2) + (self.nodes[j].pose.y - me.y).powi(2)
                        })
                        .fold(f64::INFINITY, f64::min);
                    (d2 < (o.loop_radius / 2.0).powi(2)).then_some((d2, i))
                })
                .collect();
            near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            pairs.extend(near.iter().take(2).map(|&(_, si)| (si, k)));
        }
        // Submap by submap, in parallel (the graph does not move until all are matched, so
        // the order changes nothing): each field is built once.
        pairs.sort_unstable();
        let groups: Vec<&[(usize, usize)]> = pairs.chunk_by(|a, b| a.0 == b.0).collect();
        let none = foldhash::HashMap::default();
        let found: Vec<Vec<Option<Edge>>> = groups
            .par_iter()
            .map(|group| {
                let submap = &submaps[group[0].0];
                let (map, seen) = self.world_map_from(&submap.nodes, &none);
                let margin = o.final_window.linear + 1.0;
                let field = LikelihoodField::new(&map, o.resolution, o.sigma, margin)
                    .with_seen(&seen)
                    .with_laser([o.laser.x, o.laser.y]);
                let coarse = field.max_pooled(4);
                group.iter().map(|&(_, k)| self.final_closure(submap, k, &field, &coarse, &o)).collect()
            })
            .collect();
        let mut accepted = Vec::new();
        for edge in found.into_iter().flatten() {
            match edge {
                Some(edge) => {
                    self.stats.final_accepted += 1;
                    accepted.push(edge);
                }
                None => self.stats.final_rejected += 1,
            }
        }
        let n = accepted.len();
        self.edges.extend(accepted);
        n
    }

    /// Key scan `k` matched against `submap` (its field and coarse field) in the final
    /// window: the closure's edge, if one is found.
    fn final_closure(
        &self,
        submap: &Submap,
        k: usize,
        field: &LikelihoodField,
        coarse: &LikelihoodField,
        o: &MapperOptions,
    ) -> Option<Edge> {
        let points = &self.nodes[k].points;
        let guess = self.nodes[k].pose;
        let Closure { pose, information, .. } =
            closure_search(field, coarse, points, guess, o.final_window, Search::Final, o.loop_max_spread, o)
                .ok()?;
        // Measured from the submap's scan nearest the match: the submap's part the scan
        // overlaps most, and the shortest lever should the submap bend.
        let near_to = |j: &usize| {
            let p = self.nodes[*j].pose;
            (p.x - pose.x).hypot(p.y - pose.y)
        };
        let from = *submap
            .nodes
            .iter()
            .min_by(|a, b| near_to(a).total_cmp(&near_to(b)))
            .expect("a submap has a scan");
        Some(Edge {
            from,
            to: k,
            measurement: self.nodes[from].pose.between(&pose),
            information,
            robust: true,
        })
    }
}

/// The least score a polished scan's refinement must have to be taken ([`Mapper::finish`]):
/// the recovery's "fits well".
const POLISH_SCORE: f64 = 0.8;

/// The least [`translation_conditioning`](super::translation_conditioning) of a polished
/// scan's refinement ([`Mapper::finish`]): its weakest direction pinned at least a tenth as
/// firmly as its strongest.
const POLISH_CONDITIONING: f64 = 0.1;

/// The weakest standard deviation a polished scan's refinement may have in position (by its
/// [`match_information`]), metres: half of what the pass may move it.
const POLISH_PIN: f64 = 0.05;

/// The farthest a polish may move a scan from the graph's pose: it corrects centimetres.
const POLISH_REACH: Window = Window { linear: 0.1, angular: 0.02 };

/// Key scans polished at a time: their neighbours' geometries are held together.
const POLISH_BLOCK: usize = 256;
