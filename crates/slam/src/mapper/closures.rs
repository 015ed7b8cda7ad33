//! Loop closures found online: each scan, once the robot has moved on, matched against the map
//! of the old scans nearest it, in a window the graph's uncertainty bounds (wider, to be
//! confirmed, when nothing fits and the graph is unsure by more).

use rfidbot_msgs::{Pose2, normalize_angle};

use super::{Mapper, MapperOptions, Tentative, translation_conditioning};
use crate::graph::{Edge, diagonal, in_frame};
use crate::likelihood::{Bounds, LikelihoodField, Seen};
use crate::matcher::{Window, contradicted, correlative, coverage, hessian, refine, total_score, weak_prior};
use crate::uncertainty::Uncertainty;

impl Mapper {
    /// The search window for a closure between two scans whose relative uncertainty is `u`
    /// (`None`: no path joins them): three standard deviations, within the options' bounds.
    fn loop_window(&self, u: Option<Uncertainty>, hi: Window) -> Window {
        let lo = self.options.loop_window_min;
        match u {
            Some(u) => {
                let (sp, sh) = u.sigma();
                Window {
                    linear: (3.0 * sp).clamp(lo.linear, hi.linear),
                    angular: (3.0 * sh).clamp(lo.angular, hi.angular),
                }
            }
            None => hi,
        }
    }

    pub(super) fn try_loop_closure(&mut self) {
        let o = self.options.clone();
        let k = self.nodes.len() - 1;
        // Search again only once the robot has moved on (a dense log's scans, 10 a second,
        // would search the same place over and over).
        let moved = self.nodes[k].travel - self.last_search_travel;
        if k < o.loop_min_gap
            || self.nodes[k].points.len() < 20
            || self.since_loop < 3
            || moved < o.loop_search_every
        {
            return;
        }
        self.last_search_travel = self.nodes[k].travel;
        let me = self.nodes[k].pose;
        // The nearest old scan (by squared distance: the same order, without a root a scan).
        let travel = self.nodes[k].travel;
        let candidate = (0..k - o.loop_min_gap)
            .filter(|&j| travel - self.nodes[j].travel >= o.loop_min_travel)
            .map(|j| (j, (self.nodes[j].pose.x - me.x).powi(2) + (self.nodes[j].pose.y - me.y).powi(2)))
            .filter(|(_, d2)| *d2 < o.loop_radius * o.loop_radius)
            .min_by(|a, b| a.1.total_cmp(&b.1));
        let Some((j, _)) = candidate else { return };
        // Its map: key scans about it along the path, up to `loop_map_travel` metres each
        // way, about evenly spaced (a dense log's key scans are centimetres apart; the map
        // must span metres to be told from a look-alike), none of the last few metres.
        let end = self.keys.partition_point(|&i| i < k - o.loop_min_gap / 2);
        let at = self.keys.partition_point(|&i| i < j);
        if at >= end {
            return;
        }
        let spacing = o.loop_map_travel / o.loop_map_scans.max(1) as f64;
        let (before, after) = self.keys_about(at, end, o.loop_map_scans, spacing, o.loop_map_travel);
        let mut keys: Vec<usize> = before.into_iter().rev().collect();
        keys.push(self.keys[at]);
        keys.extend(after);
        let keys = &keys[..];
        let (map, seen) = self.world_map(keys);
        if map.len() < 50 {
            return;
        }
        // One search of the graph for both windows (it visits most of the graph when `j` is a
        // loop back).
        let uncertainty = self.adjacency.between(j, k);
        let window = self.loop_window(uncertainty, o.loop_window);
        let reach = self.loop_window(uncertainty, o.loop_window_wide).linear;
        let Closure { pose, information, coverage, contradiction, across } =
            match self.search_map(k, &map, &seen, window, Search::Online) {
                Ok(found) => found,
                Err(why) => {
                    // Whatever the window says, a closure held to be confirmed may be right:
                    // where it puts this scan is searched too (`follow_held`), here and at each
                    // rejection below.
                    if why != Rejection::NotFound {
                        self.stats.loops_rejected += 1;
                        self.follow_held(j, k, &map, &seen, None);
                        return;
                    }
                    // Nothing fits in the window, and the graph is unsure by more than it: across a
                    // corridor, a little farther; else search wider (once per confirmation's
                    // spacing of travel), to be confirmed.
                    if let Some(across) = self.closure_across_beyond(k, &map, &seen, uncertainty, window) {
                        across
                    } else {
                        self.stats.loops_rejected += 1;
                        if self.follow_held(j, k, &map, &seen, None) {
                            return;
                        }
                        let due = self.nodes[k].travel - self.last_wide_travel >= o.loop_map_travel / 2.0;
                        let wide = self.loop_window(uncertainty, o.loop_window_wide);
                        if due && (wide.linear > window.linear || wide.angular > window.angular) {
                            self.last_wide_travel = self.nodes[k].travel;
                            self.try_wide_closure(j, k, &map, &seen, wide);
                        }
                        return;
                    }
                }
            };
        // A closure from little of the scan, where the graph is unsure by more than the window:
        // is it a look-alike of a fit farther away?
        if coverage <= LOOK_ALIKE_COVERAGE && reach > window.linear {
            let points = &self.nodes[k].points;
            match across {
                Some(Across { axis, fit }) => {
                    // One corridor over, the scan fits the map better: this closure is its
                    // look-alike, and the graph metres off. Held for a second to confirm it, as
                    // a wide closure.
                    if let Some(t) =
                        across_look_alike(points, &map, &seen, fit, axis, window.linear, reach, &o)
                    {
                        let pose = Pose2::new(pose.x - t * axis.sin(), pose.y + t * axis.cos(), pose.theta);
                        self.hold_for_confirmation(j, k, pose, information, Some(axis));
                        return;
                    }
                }
                None => {
                    // Metres away the scan fits the map better, in some direction: not a closure
                    // (where, that search at the closure's heading cannot say).
                    if far_look_alike(points, &map, &seen, pose, window.linear, reach, &o) {
                        self.stats.loops_rejected += 1;
                        self.follow_held(j, k, &map, &seen, Some(pose));
                        return;
                    }
                }
            }
        }
        // A closure that pins the scan, where the graph is unsure by more than the window: the
        // truth may lie beyond it. If the wide window has a fit elsewhere that scores more, the
        // place is ambiguous: this one is not taken, and that one is held to be confirmed, as a
        // wide closure. (Either may be the look-alike. Hall-ring's first lap back 1.55 m off:
        // the window's fit was, 2.4 m from the truth. Ring-420m seed 4's back 0.73 m off: the
        // wide window's was, and the closures after it waited until the held one lapsed: RMSE
        // 0.19 → 0.29 m.)
        if across.is_none()
            && reach > window.linear
            && let Some(other) = self.better_fit_beyond(k, &map, &seen, pose, uncertainty)
        {
            self.stats.loops_rejected += 1;
            self.hold_for_confirmation(j, k, other.pose, other.information, None);
            return;
        }
        // Nor, while the graph is that unsure, one that a closure held to be confirmed says is
        // not where the scan is: until that one is confirmed or lapses, they are rival places,
        // and neither is an edge. (Hall-ring: the window found its look-alike at the next five
        // searches, and the wide window another 3.4 m off that scored more still.)
        if reach > window.linear && self.tentative_disagrees(k, pose, across) {
            self.stats.loops_rejected += 1;
            self.follow_held(j, k, &map, &seen, Some(pose));
            return;
        }
        // A closure whose scan ends where the map saw through, where the graph is unsure by
        // more than the window: a look-alike, the truth beyond the window.
        if across.is_none() && reach > window.linear && contradiction > CONTRADICTED_MAX {
            self.stats.loops_rejected += 1;
            self.follow_held(j, k, &map, &seen, Some(pose));
            return;
        }
        self.stats.loops_accepted += 1;
        if across.is_some() {
            // It pins the scan across a corridor only: search on for one that pins it along.
            self.stats.loops_across += 1;
        } else {
            self.since_loop = 0;
        }
        // The edge: scan k seen from scan j, through the closure's pose of k.
        let measurement = self.nodes[j].pose.between(&pose);
        // How far the closure is from where the graph already has scan k: squared, in its own
        // standard deviations.
        let r = self.nodes[k].pose.between(&pose);
        let r = nalgebra::Vector3::new(r.x, r.y, r.theta);
        let disagreement = r.dot(&(information * r));
        self.push_edge(Edge { from: j, to: k, measurement, information, robust: true });
        if disagreement < o.loop_settled {
            self.stats.loops_settled += 1;
            return;
        }
        self.optimize_all(3);
    }

    /// Scan `k`'s closure across a corridor only with a map (`map`, `seen`) whose pose
    /// relative to it is as unsure as `uncertainty`, searched out to
    /// [`MapperOptions::loop_across_reach`] where the search in `window` found nothing: none
    /// if the graph is not unsure by more than `window`, or the match is not across a
    /// corridor only (a match that pins the scan along too, out there, is for the wide
    /// window's search and its confirmation).
    fn closure_across_beyond(
        &self,
        k: usize,
        map: &[[f64; 2]],
        seen: &Seen,
        uncertainty: Option<Uncertainty>,
        window: Window,
    ) -> Option<Closure> {
        let o = &self.options;
        let reach = Window { linear: o.loop_across_reach, angular: o.loop_window.angular };
        let across = self.loop_window(uncertainty, reach);
        if across.linear <= window.linear {
            return None;
        }
        self.search_map(k, map, seen, across, Search::Online).ok().filter(|c| c.across.is_some())
    }

    /// Scan `k` matched with `j`'s map (`map`, `seen`) where the closure held to be confirmed
    /// (if any, and still able to be) puts it: if it fits there, in the online window's bounds
    /// about that place, unambiguously and within agreement of the held one, and scores more,
    /// all its values together, than at `rival` (the window's fit near where the graph has it,
    /// turned down), it is held too ([`Mapper::hold_for_confirmation`]: it agrees, and
    /// confirms once far enough along). Whether it was.
    ///
    /// About where the graph has a return metres off, the window finds look-alikes or
    /// nothing, and the wide window can be ambiguous. Hall-ring seed 9, a scan every 2 s: its
    /// first corridor, come back 3.8 m across it, was held across it; then came look-alikes,
    /// and the wide window was ambiguous where the corridor opens into the hall. Asked
    /// directly, the held closure's place fitted three of the next ten scans, 1.1–1.2 m along
    /// the corridor from where the held one (across only) had them.
    fn follow_held(
        &mut self,
        j: usize,
        k: usize,
        map: &[[f64; 2]],
        seen: &Seen,
        rival: Option<Pose2>,
    ) -> bool {
        let o = &self.options;
        let Some(t) = self.tentative.as_ref().filter(|t| self.can_confirm(t, k)) else {
            return false;
        };
        let points = &self.nodes[k].points;
        let there = t.correction.compose(&self.nodes[k].pose);
        let window = o.loop_window;
        let apart = rival.map_or(0.0, |r| (r.x - there.x).hypot(r.y - there.y));
        let reach = Window { linear: window.linear.max(apart + 0.5), angular: window.angular };
        let field = closure_field(map, seen, points, there, reach, o);
        let coarse = field.max_pooled(4);
        let max_spread = max_spread(o, window);
        let Ok(found) = closure_search(&field, &coarse, points, there, window, Search::Wide, max_spread, o)
        else {
            return false;
        };
        let better =
            rival.is_none_or(|r| total_score(&field, points, found.pose) > total_score(&field, points, r));
        if !better || !self.agrees_with(t, k, found.pose, None) {
            return false;
        }
        self.hold_for_confirmation(j, k, found.pose, found.information, None);
        true
    }

    /// Whether the closure held to be confirmed (if any, and still able to be:
    /// [`Mapper::can_confirm`]) puts scan `k` elsewhere than a closure's `pose`
    /// ([`Mapper::agrees_with`]).
    fn tentative_disagrees(&self, k: usize, pose: Pose2, across: Option<Across>) -> bool {
        let axis = across.map(|a| a.axis);
        self.tentative.as_ref().is_some_and(|t| self.can_confirm(t, k) && !self.agrees_with(t, k, pose, axis))
    }

    /// Whether a held closure `t` can still be confirmed at scan `k`: the graph not optimised
    /// since it was found, and within [`MapperOptions::loop_confirm_travel`] of it.
    fn can_confirm(&self, t: &Tentative, k: usize) -> bool {
        t.generation == self.generation && self.nodes[k].travel - t.travel <= self.options.loop_confirm_travel
    }

    /// Whether a held closure `t` puts scan `k` where `pose` does, within
    /// [`MapperOptions::loop_confirm_agreement`]; for a closure across a corridor along `axis`
    /// (world, radians), across it only.
    fn agrees_with(&self, t: &Tentative, k: usize, pose: Pose2, axis: Option<f64>) -> bool {
        let axis = axis.or(t.axis);
        let agree = self.options.loop_confirm_agreement;
        let there = t.correction.compose(&self.nodes[k].pose);
        let (dx, dy) = (there.x - pose.x, there.y - pose.y);
        let apart = match axis {
            Some(axis) => (-dx * axis.sin() + dy * axis.cos()).abs(),
            None => dx.hypot(dy),
        };
        apart <= agree.linear && normalize_angle(there.theta - pose.theta).abs() <= agree.angular
    }

    /// Scan `k`'s match, in the wide window, with a map (`map`, `seen`) whose pose relative to
    /// it is as unsure as `uncertainty`, where it fits the map better than at `fit`, its
    /// closure in the online window: a pose that does not agree with `fit` (by
    /// [`MapperOptions::loop_confirm_agreement`]), where all the scan's values together score
    /// more, and inside the window's inner three quarters ([`within_wide_reach`]). None if the
    /// wide search finds no such pose. A closure at a corner, from a first lap 1.55 m off
    /// (hall-ring, the window 1.2 m): its match in the window lay 2.4 m from the truth and
    /// scored 0.53, the wide window's match 2 cm from the truth 0.60.
    fn better_fit_beyond(
        &self,
        k: usize,
        map: &[[f64; 2]],
        seen: &Seen,
        fit: Pose2,
        uncertainty: Option<Uncertainty>,
    ) -> Option<Closure> {
        let o = &self.options;
        let wide = self.loop_window(uncertainty, o.loop_window_wide);
        let (me, points) = (self.nodes[k].pose, &self.nodes[k].points);
        let field = closure_field(map, seen, points, me, wide, o);
        let here = total_score(&field, points, fit);
        if here >= DECISIVE_FIT {
            return None;
        }
        let coarse = field.max_pooled(4);
        let max_spread = max_spread(o, wide);
        let found = closure_search(&field, &coarse, points, me, wide, Search::Wide, max_spread, o).ok()?;
        let d = fit.between(&found.pose);
        let agree = o.loop_confirm_agreement;
        let apart = d.x.hypot(d.y) > agree.linear || d.theta.abs() > agree.angular;
        let better = total_score(&field, points, found.pose) > here;
        (apart && better && within_wide_reach(me, found.pose, wide)).then_some(found)
    }

    /// Scan `k` matched against a closure's map (`map`, `seen`) about where the graph has it,
    /// in `window`: [`closure_search`] on the map's field where the scan can land.
    fn search_map(
        &self,
        k: usize,
        map: &[[f64; 2]],
        seen: &Seen,
        window: Window,
        search: Search,
    ) -> Result<Closure, Rejection> {
        let o = &self.options;
        let (me, points) = (self.nodes[k].pose, &self.nodes[k].points);
        let field = closure_field(map, seen, points, me, window, o);
        let coarse = field.max_pooled(4);
        let max_spread = max_spread(o, window);
        closure_search(&field, &coarse, points, me, window, search, max_spread, o)
    }

    /// A closure of scan `k` with `j`'s map (`map`, `seen`) searched in a `wide` window, held
    /// for a second to confirm it ([`Mapper::hold_for_confirmation`]).
    fn try_wide_closure(&mut self, j: usize, k: usize, map: &[[f64; 2]], seen: &Seen, wide: Window) {
        let me = self.nodes[k].pose;
        let Ok(Closure { pose, information, .. }) = self.search_map(k, map, seen, wide, Search::Wide) else {
            return;
        };
        if within_wide_reach(me, pose, wide) {
            self.hold_for_confirmation(j, k, pose, information, None);
        }
    }

    /// A closure of scan `k` with old scan `j` at `pose` that moves the graph by metres (found
    /// in a wide window, or across a corridor one corridor over): held until another such one
    /// confirms it ([`MapperOptions::loop_window_wide`]), then both join the graph and it is
    /// optimised. Without the robust kernel: confirmed, they are trusted, and the kernel would
    /// all but ignore a closure metres from the graph's poses.
    ///
    /// The next one confirms it when it asks the same correction against old path half
    /// [`MapperOptions::loop_map_travel`] or more from the held one's. One that asks the same
    /// from nearer is the same evidence: the held one is kept, and from then on the run of
    /// agreeing holds confirms only once it spans the whole `loop_map_travel`, as their maps
    /// overlap. (Each such hold had replaced the one before it. A run of them, a scan's half
    /// metre along the old path at a time, was never confirmed: the hall-ring with three
    /// times the drift came back 3.8 m and 7.5° off along 10 m of its first pass, all asking
    /// the same correction, and that corridor was mapped twice.)
    ///
    /// A closure across a corridor only (`axis`, its axis in the world, radians) has the scan
    /// where the graph has it along the corridor: the others need agree with it across only.
    fn hold_for_confirmation(
        &mut self,
        j: usize,
        k: usize,
        pose: Pose2,
        information: nalgebra::Matrix3<f64>,
        axis: Option<f64>,
    ) {
        let me = self.nodes[k].pose;
        let o = &self.options;
        let edge = Edge {
            from: j,
            to: k,
            measurement: self.nodes[j].pose.between(&pose),
            information,
            robust: false,
        };
        let found = Tentative {
            edge,
            correction: pose.compose(&me.inverse()),
            travel: self.nodes[k].travel,
            candidate_travel: self.nodes[j].travel,
            generation: self.generation,
            agreed: 0,
            axis,
        };
        let held = self.tentative.take();
        let agrees =
            held.as_ref().is_some_and(|t| self.can_confirm(t, k) && self.agrees_with(t, k, pose, None));
        let confirms = |t: &Tentative| {
            let needed = if t.agreed == 0 { o.loop_map_travel / 2.0 } else { o.loop_map_travel };
            (found.candidate_travel - t.candidate_travel).abs() >= needed
        };
        match held {
            Some(mut t) if agrees && !confirms(&t) => {
                t.agreed += 1;
                self.tentative = Some(t);
            }
            Some(t) if agrees => {
                self.withdraw_contradicted(t.travel, found.correction);
                self.push_edge(t.edge);
                self.push_edge(found.edge);
                self.stats.loops_accepted += 2;
                self.stats.loops_wide += 2;
                self.since_loop = 0;
                self.optimize_all(10);
            }
            _ => self.tentative = Some(found),
        }
    }

    /// The closures that put their scans elsewhere than a confirmed wide closure's
    /// `correction` does, taken out of the graph before the confirmed pair joins it: those to
    /// scans of the return it corrects, up to twice [`MapperOptions::loop_confirm_travel`]
    /// before its first hold (at `held` metres of travel). They are matches in the online
    /// window, taken while the graph was as far off as the confirmation says, that agreed with
    /// it: look-alikes, each pinning the graph where it was, against the pair. Where they
    /// disagree is judged in the directions each measures (across a corridor only, for one
    /// across it), by [`MapperOptions::loop_confirm_agreement`].
    ///
    /// Ring-420m seed 1, the odometry turned 7°, a scan every 3 s: the lap came back down its
    /// last corridor 2 m long into the corner it began at, and two window closures there put it
    /// 2.4 m farther still, the corner's end wall on the wall one corridor over. The pair
    /// confirmed round the corner moved the return 2.4 m across the first corridor; against
    /// those two the optimisation slid the whole return 7.5 m along it, and that corridor was
    /// mapped twice (2.08 m RMSE; 0.23 m with them withdrawn). Hall-ring seed 8's look-alike
    /// at that corner came 13 m of travel before the pair's first hold.
    fn withdraw_contradicted(&mut self, held: f64, correction: Pose2) {
        let since = held - 2.0 * self.options.loop_confirm_travel;
        let agree = self.options.loop_confirm_agreement;
        let nodes = &self.nodes;
        let mut withdrawn = Vec::new();
        self.edges.retain(|e| {
            if !e.robust || nodes[e.to].travel < since {
                return true;
            }
            let implied = nodes[e.from].pose.compose(&e.measurement);
            let corrected = correction.compose(&nodes[e.to].pose);
            let r = implied.between(&corrected);
            let xy = e.information.fixed_view::<2, 2>(0, 0).into_owned();
            let strongest = xy.symmetric_eigenvalues().max();
            let v = nalgebra::Vector2::new(r.x, r.y);
            let apart = if strongest > 0.0 { (v.dot(&(xy * v)) / strongest).sqrt() } else { 0.0 };
            let keep = apart <= agree.linear && normalize_angle(r.theta).abs() <= agree.angular;
            if !keep {
                withdrawn.push(*e);
            }
            keep
        });
        for e in &withdrawn {
            self.adjacency.remove(e);
        }
        self.stats.loops_withdrawn += withdrawn.len();
    }
}

/// The widest spread a closure's match in `window` may have: the options' bound, or a quarter
/// of the window if less (the spread is measured within the window, so a narrow window asks for
/// a narrower one).
fn max_spread(o: &MapperOptions, window: Window) -> f64 {
    o.loop_max_spread.min(window.linear / 4.0)
}

/// Whether a wide window's match at `pose`, for a scan the graph has at `me`, lies in the
/// inner three quarters of the window `wide`: in its outer quarter a match is more likely the
/// top of a slope than a peak.
fn within_wide_reach(me: Pose2, pose: Pose2, wide: Window) -> bool {
    let d = me.between(&pose);
    (pose.x - me.x).abs().max((pose.y - me.y).abs()) <= 0.75 * wide.linear
        && d.theta.abs() <= 0.75 * wide.angular
}

/// Which search a closure's match is for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Search {
    /// Online, in the window the graph's uncertainty bounds.
    Online,
    /// Online, in the wide window, to be confirmed ([`MapperOptions::loop_window_wide`]).
    Wide,
    /// The final search, against submaps where the graph has them at the end.
    Final,
}

/// A closure's match: scan `k`'s pose, the edge's information in its frame, the share of the
/// scan on the map's known space where it fits, and, when it pins the scan only across a
/// corridor (no information along it), how.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Closure {
    pub pose: Pose2,
    pub information: nalgebra::Matrix3<f64>,
    pub coverage: f64,
    /// The share of the scan there that ends where the map saw through, no wall near
    /// ([`contradicted`]).
    pub contradiction: f64,
    pub across: Option<Across>,
}

/// A closure across a corridor only.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Across {
    /// The corridor's axis in the world, radians.
    pub axis: f64,
    /// Where the scan fits the map (the closure's pose is moved along the corridor to where
    /// the graph has the scan).
    pub fit: Pose2,
}

/// Why a loop closure's match was rejected.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Rejection {
    /// Nothing in the window fits well enough, or the best lies beyond it: the truth may be
    /// farther away than the window reaches.
    NotFound,
    /// Poses far apart fit nearly as well, or the match pins too little (a corridor).
    Ambiguous,
}

/// The field of a closure's map (walls `map`, seen `seen`) for matching `points` about `guess`
/// in `window`: only where they can land (the whole map's field is a few times larger).
fn closure_field(
    map: &[[f64; 2]],
    seen: &Seen,
    points: &[[f64; 2]],
    guess: Pose2,
    window: Window,
    o: &MapperOptions,
) -> LikelihoodField {
    let margin = window.linear + 1.0;
    match landing(points, guess, window) {
        Some(keep) => LikelihoodField::cropped(map, o.resolution, o.sigma, margin, keep),
        None => LikelihoodField::new(map, o.resolution, o.sigma, margin),
    }
    .with_seen(seen)
    .with_laser([o.laser.x, o.laser.y])
}

/// Where `points` (robot frame) can land when matched about `guess` in `window`: the search
/// goes a coarse step past the window's edges (turns of up to 0.04 rad) and the refinement
/// moves on from its best, so turns 0.1 rad past it and shifts a metre past it are held.
pub(super) fn landing(points: &[[f64; 2]], guess: Pose2, window: Window) -> Option<Bounds> {
    let turn = window.angular + 0.1;
    let reach = points.iter().map(|p| p[0].hypot(p[1])).fold(0.0, f64::max);
    let at = |theta: f64| {
        let (s, c) = theta.sin_cos();
        points.iter().map(move |p| [guess.x + c * p[0] - s * p[1], guess.y + s * p[0] + c * p[1]])
    };
    let ends = at(guess.theta - turn).chain(at(guess.theta)).chain(at(guess.theta + turn));
    // Each point's arc bulges from the chords between those three by its sagitta at most.
    let sagitta = reach * (1.0 - (turn / 2.0).cos());
    Bounds::of(ends).map(|b| b.grown(window.linear + 1.0 + sagitta))
}

/// A loop-closure match of `points` about `guess` in `window` against `field`: the correlative
/// search, its refinement, and the gates. An ambiguous match (poses far apart score nearly as
/// well, a spread over `max_spread`: a featureless corridor, a row of identical doors) would
/// assert a place it cannot tell: not a closure; nor is one that scores under the loop score,
/// or whose scan pins one direction far less than the other (the weakest translational
/// information under [`MapperOptions::loop_min_conditioning`] of the strongest: only a
/// corridor's side walls on the map's known part); nor, when the window is the graph's
/// uncertainty (the online searches), one outside it. The Hessian only for a match that passed
/// the cheaper tests; the error says why a match was rejected.
///
/// Online, in the window the graph bounds, a match that spreads along one axis only (a
/// corridor: its near-best translations within half a coarse cell across it) is a closure
/// across the corridor: the pose where the graph has the scan along it, the match's across it
/// and its heading, with no information along it (the closure measures nothing there) and
/// across as much as half a coarse cell (the closures of one corridor, one every half metre,
/// are matches against the same stretch of the old pass, not independent). A corridor's walls
/// alone tell a return to it from a parallel corridor no better than the window does, so the
/// wide window's search (metres) and the final search do not take such closures.
///
/// The refinement is kept only when it scores about as well as the search's pose (within
/// [`REFINED_SLACK`]). With only a weak prior to hold it, Gauss–Newton can walk off the
/// search's peak onto a pose that fits part of the scan better and moves the rest onto
/// unknown space, which its cost (the mean over the points on known space) does not count
/// against it: from a few metres away, a closure in the Intel map fitted 110 of 172 points at
/// the truth, the refinement 22 cm off fitted 67 and was taken.
#[allow(clippy::too_many_arguments)]
pub(super) fn closure_search(
    field: &LikelihoodField,
    coarse: &LikelihoodField,
    points: &[[f64; 2]],
    guess: Pose2,
    window: Window,
    search: Search,
    max_spread: f64,
    o: &MapperOptions,
) -> Result<Closure, Rejection> {
    let found = correlative(field, coarse, points, guess, window, 8);
    let refined = refine(field, points, found.pose, found.pose, weak_prior(points.len()), 20);
    let mut m = if refined.score >= found.score - REFINED_SLACK { refined } else { found };
    let half_cell = coarse.geometry.resolution / 2.0;
    let across_only =
        search == Search::Online && found.spread.largest > max_spread && found.spread.least <= half_cell;
    let fit = m.pose;
    if across_only {
        // Along the corridor the match measures nothing: where the graph has the scan.
        let (ux, uy) = (found.spread.axis.cos(), found.spread.axis.sin());
        let along = (m.pose.x - guess.x) * ux + (m.pose.y - guess.y) * uy;
        m.pose = Pose2::new(m.pose.x - along * ux, m.pose.y - along * uy, m.pose.theta);
    }
    // The search's grid reaches a little past the window; when the window is the graph's
    // uncertainty, a best match out there is farther than it allows: the top of a slope
    // (along a corridor, towards where more of the scan overlaps the map), not a peak.
    let outside = search != Search::Final
        && ((m.pose.x - guess.x).abs() > window.linear
            || (m.pose.y - guess.y).abs() > window.linear
            || normalize_angle(m.pose.theta - guess.theta).abs() > window.angular);
    if m.score < o.loop_score || outside {
        return Err(Rejection::NotFound);
    }
    let coverage = coverage(field, points, fit);
    let contradiction = contradicted(field, points, fit, SEEN_THROUGH);
    if across_only {
        let information = across_information(found.spread.axis, half_cell, m.pose.theta);
        let across = Across { axis: found.spread.axis, fit };
        return Ok(Closure { pose: m.pose, information, coverage, contradiction, across: Some(across) });
    }
    if found.spread.largest > max_spread {
        return Err(Rejection::Ambiguous);
    }
    let h = hessian(field, points, m.pose);
    if translation_conditioning(&h) < o.loop_min_conditioning {
        return Err(Rejection::Ambiguous);
    }
    let information = closure_information(&h, found.spread.largest, m.pose.theta);
    Ok(Closure { pose: m.pose, information, coverage, contradiction, across: None })
}

/// Whether `points` (robot frame), matched at `fit` across a corridor along `axis` (world,
/// radians) with a map (`map`, `seen`) in a window `window` metres wide, fit the map better one
/// corridor over: the offset across the corridor (metres, along its left normal), past the
/// window and within `reach`, where all their values together score [`LOOK_ALIKE_MARGIN`]
/// times as much as at `fit`; the best of those. A corridor's look-alike one corridor over
/// lays the scan's near wall on the map's far one and its far wall on space the map never saw,
/// which scores nothing: about half of what the truth scores, where both walls fit. (The
/// match's own score, over the points on known space only, cannot tell the two apart.)
#[allow(clippy::too_many_arguments)]
fn across_look_alike(
    points: &[[f64; 2]],
    map: &[[f64; 2]],
    seen: &Seen,
    fit: Pose2,
    axis: f64,
    window: f64,
    reach: f64,
    o: &MapperOptions,
) -> Option<f64> {
    let (nx, ny) = (-axis.sin(), axis.cos());
    let steps = (reach / o.resolution).ceil() as i64;
    let offsets = (-steps..=steps)
        .map(|i| i as f64 * o.resolution)
        .filter(|t| t.abs() > window)
        .map(|t| (t, [t * nx, t * ny]));
    better_fit(points, map, seen, fit, reach, window, offsets, o)
}

/// Whether `points` (robot frame), matched at `fit` with a map (`map`, `seen`) in a window
/// `window` metres wide, fit the map better farther away, in any direction within `reach`
/// (a grid of two cells): all their values together [`LOOK_ALIKE_MARGIN`] times as much as at
/// `fit`, at `fit`'s heading. A lap come back 2.4 m up the corridor from its corner (ring-420m
/// with a scan every 2 s): its closure at the corner, 1.05 m from the graph's pose and 2.4 m
/// from the truth, lay a third on known space; 2.7 m from it the scan scored 2.8 times as
/// much.
fn far_look_alike(
    points: &[[f64; 2]],
    map: &[[f64; 2]],
    seen: &Seen,
    fit: Pose2,
    window: f64,
    reach: f64,
    o: &MapperOptions,
) -> bool {
    let step = 2.0 * o.resolution;
    let steps = (reach / step).ceil() as i64;
    let offsets = (-steps..=steps)
        .flat_map(|i| (-steps..=steps).map(move |j| [i as f64 * step, j as f64 * step]))
        .filter(|d| d[0].abs().max(d[1].abs()) > window)
        .map(|d| (d, d));
    better_fit(points, map, seen, fit, reach, window, offsets, o).is_some()
}

/// Of `offsets` (each a key and its shift of `fit` in the world, metres), the key of the one
/// where `points` (robot frame) score, all their values together, [`LOOK_ALIKE_MARGIN`] times
/// as much as at `fit` against the map (`map`, `seen`), the best of those; none if `reach`
/// (how far the shifts go) is no wider than the `window` searched.
#[allow(clippy::too_many_arguments)]
fn better_fit<K>(
    points: &[[f64; 2]],
    map: &[[f64; 2]],
    seen: &Seen,
    fit: Pose2,
    reach: f64,
    window: f64,
    offsets: impl Iterator<Item = (K, [f64; 2])>,
    o: &MapperOptions,
) -> Option<K> {
    if reach <= window {
        return None;
    }
    let field = closure_field(map, seen, points, fit, Window { linear: reach, angular: 0.0 }, o);
    let at = |d: [f64; 2]| total_score(&field, points, Pose2::new(fit.x + d[0], fit.y + d[1], fit.theta));
    let here = at([0.0, 0.0]);
    offsets
        .map(|(key, d)| (key, at(d)))
        .filter(|(_, v)| *v > here * LOOK_ALIKE_MARGIN)
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(key, _)| key)
}

/// How much better a fit farther away must score for a closure to be its look-alike
/// ([`better_fit`]): the truth scores about twice the look-alike one corridor over. The 30
/// closures a fit elsewhere scored 1.6–3.0 times as much on 54 sparse simulated runs were all
/// 0.9–6.2 m from the truth (seen from their old scan); where the closures were right (dense
/// ring-420m, intel-drift), elsewhere scored at most 1.2 times as much.
const LOOK_ALIKE_MARGIN: f64 = 1.6;

/// A closure's fit that scores this much, all the scan's values together, is not asked whether
/// the wide window holds a better one ([`Mapper::better_fit_beyond`]: a search as wide as the
/// graph's uncertainty, up to 7 m each way): the closures that had a rival there scored
/// 0.44–0.65 (hall-ring, ring-420m, their first laps back), and those of 0.78 and more, on the
/// same runs, had none.
const DECISIVE_FIT: f64 = 0.8;

/// The most of a scan that may end where the map saw through ([`SEEN_THROUGH`]) for its
/// closure in the online window to be taken while the graph is unsure by more than the window.
/// Its look-alike along a corridor, come back metres off to a map that saw little of it, lays
/// more of the scan on the map than the truth does, and so scores more; but some of the scan
/// then ends in the open, where the map's beams passed. Of such closures on twelve simulated
/// runs, the 96 within 0.3 m of the truth had none of that but one (2.4 %); ten of the twelve
/// look-alikes, 2.7–6.5 m off (hall-ring seeds 8 and 10), 5.6–23 %. A person walking by, or
/// glass the map saw through, can make a right closure fail it: the next search, half a metre
/// on, tries again.
const CONTRADICTED_MAX: f64 = 0.02;

/// A field value under which a point on the map's known space has no wall near: farther than
/// about 3σ (21 cm at the default 7 cm) from every wall the map saw.
const SEEN_THROUGH: f32 = 0.01;

/// The most of a scan on the map's known space for its closure to be asked whether it is a
/// look-alike of a fit farther away: one corridor over lays about half the scan on space the
/// map never saw (those of the simulated logs, 39–54 %), one at a corner a third to a half.
/// Asking costs a field as wide as the graph's uncertainty.
const LOOK_ALIKE_COVERAGE: f64 = 0.6;

/// A closure across a corridor whose axis lies at `axis` (world frame): `sigma` metres across
/// it, nothing along it, about a degree in heading (as [`closure_information`]); in the frame
/// at heading `theta`.
fn across_information(axis: f64, sigma: f64, theta: f64) -> nalgebra::Matrix3<f64> {
    let n = nalgebra::Vector2::new(-axis.sin(), axis.cos());
    let mut world = diagonal(0.0, 0.0, 4000.0);
    world.fixed_view_mut::<2, 2>(0, 0).copy_from(&(n * n.transpose() / (sigma * sigma)));
    in_frame(&world, theta)
}

/// How much lower than the correlative search's pose a closure's refinement may score and be
/// kept: the refinement fits between cells, the score is taken at their centres, and a right
/// refinement scores within a few hundredths of its start (on the simulated logs within 0.01;
/// the ones that walked off, 0.06–0.41 lower).
const REFINED_SLACK: f64 = 0.05;

/// A loop closure's information in its edge's frame: as sure of the position as the match's
/// spread allows (a corridor's closure pins little) in the direction its Hessian pins best,
/// less in the others in proportion (along a corridor, as little as the conditioning gate
/// lets through); about a degree in heading.
fn closure_information(h: &nalgebra::Matrix3<f64>, spread: f64, theta: f64) -> nalgebra::Matrix3<f64> {
    let best = 1.0 / spread.max(0.03).powi(2);
    let xy = h.fixed_view::<2, 2>(0, 0).into_owned();
    let strongest = xy.symmetric_eigenvalues().max();
    let shape = if strongest > 0.0 { xy / strongest } else { nalgebra::Matrix2::identity() };
    let mut world = diagonal(0.0, 0.0, 4000.0);
    world.fixed_view_mut::<2, 2>(0, 0).copy_from(&(shape * best));
    in_frame(&world, theta)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::diagonal;
    use crate::mapper::Node;
    use crate::mapper::test_rooms::{fields_seen_from, room_fields, room_seen_from, view_from};
    use nalgebra::Matrix3;
    use rfidbot_msgs::{LaserScan, Time};

    /// Two old scans (a pass through the room) and two new ones the graph has 1.5 m and 3°
    /// off, as after a long stretch of odometry alone.
    fn a_pass_and_a_late_return(error: Pose2) -> (Mapper, Vec<[f64; 2]>, Seen, [Pose2; 4]) {
        let truth = [
            Pose2::new(2.0, 1.5, 0.3),
            Pose2::new(3.0, 1.8, 0.2),
            Pose2::new(2.2, 1.6, 0.25),
            Pose2::new(3.1, 1.7, 0.35),
        ];
        let mut mapper = Mapper::new(MapperOptions::default());
        let (walls, _) = room_seen_from(truth[0]);
        let mut seen = Seen::default();
        for (i, t) in truth.iter().enumerate() {
            let (_, scan) = room_seen_from(*t);
            seen.rays.extend(walls.iter().map(|w| ([t.x, t.y], *w)));
            let pose = if i < 2 { *t } else { error.compose(t) };
            let travel = [0.0, 3.0, 50.0, 53.0][i];
            mapper.nodes.push(Node {
                time: Time::from_secs_f64(i as f64),
                pose,
                odom: pose,
                points: scan,
                scan: LaserScan::default(),
                travel,
                matched: true,
            });
        }
        for i in 0..3 {
            let measurement = mapper.nodes[i].pose.between(&mapper.nodes[i + 1].pose);
            // Between the pass and the return, a long stretch of odometry: metres uncertain.
            let information = if i == 1 { diagonal(0.5, 0.5, 20.0) } else { diagonal(100.0, 100.0, 400.0) };
            mapper.push_edge(Edge { from: i, to: i + 1, measurement, information, robust: false });
        }
        (mapper, walls, seen, truth)
    }

    #[test]
    fn a_wide_closure_waits_for_a_second_that_agrees() {
        let error = Pose2::new(1.5, -0.4, 0.05);
        let wide = Window { linear: 3.0, angular: 0.3 };
        // Confirmed: both closures ask the same correction, against two stretches of the pass.
        let (mut m, walls, seen, truth) = a_pass_and_a_late_return(error);
        m.try_wide_closure(0, 2, &walls, &seen, wide);
        assert!(m.tentative.is_some() && m.edges.len() == 3, "held, not yet in the graph");
        m.try_wide_closure(1, 3, &walls, &seen, wide);
        assert_eq!(m.edges.len(), 5);
        assert_confirmed_at_the_truth(&m, &truth);
        // Against the same stretch twice, it is one piece of evidence: no confirmation.
        let (mut m, walls, seen, _) = a_pass_and_a_late_return(error);
        m.try_wide_closure(0, 2, &walls, &seen, wide);
        m.try_wide_closure(0, 3, &walls, &seen, wide);
        assert_eq!((m.stats.loops_wide, m.edges.len()), (0, 3));
        // A second closure asking another correction does not confirm the first.
        let (mut m, walls, seen, _) = a_pass_and_a_late_return(error);
        m.try_wide_closure(0, 2, &walls, &seen, wide);
        m.nodes[3].pose = Pose2::new(0.8, 0.6, -0.04).compose(&m.nodes[3].pose);
        m.try_wide_closure(1, 3, &walls, &seen, wide);
        assert_eq!((m.stats.loops_wide, m.edges.len()), (0, 3));
    }

    /// Old scans a metre apart along a straight pass (travel 0–6 m) and as many of a return
    /// 50 m later that the graph has `error` off, joined by a chain: the holds' arithmetic
    /// alone, no scans.
    fn a_straight_pass_and_its_return(error: Pose2) -> Mapper {
        let mut m = Mapper::new(MapperOptions::default());
        for i in 0..14 {
            let truth = Pose2::new((i % 7) as f64, 0.2, 0.0);
            let pose = if i < 7 { truth } else { error.compose(&truth) };
            let travel = if i < 7 { i as f64 } else { 43.0 + i as f64 };
            let time = Time::from_secs_f64(i as f64);
            let scan = LaserScan::default();
            m.nodes.push(Node { time, pose, odom: pose, points: Vec::new(), scan, travel, matched: true });
        }
        for i in 0..13 {
            let measurement = m.nodes[i].pose.between(&m.nodes[i + 1].pose);
            let information = if i == 6 { diagonal(0.5, 0.5, 20.0) } else { diagonal(100.0, 100.0, 400.0) };
            m.push_edge(Edge { from: i, to: i + 1, measurement, information, robust: false });
        }
        m
    }

    #[test]
    fn holds_that_agree_from_one_stretch_confirm_once_they_span_twice_the_spacing() {
        let error = Pose2::new(0.3, 3.8, 0.13);
        let info = diagonal(400.0, 400.0, 4000.0);
        // Scan k held where the truth has it, against old scan j.
        let hold = |m: &mut Mapper, j: usize, k: usize| {
            let truth = Pose2::new((k % 7) as f64, 0.2, 0.0);
            m.hold_for_confirmation(j, k, truth, info, None);
        };
        // One held, then one 2 m along the pass agreeing with it: confirmed at once.
        let mut m = a_straight_pass_and_its_return(error);
        hold(&mut m, 0, 7);
        hold(&mut m, 2, 8);
        assert_eq!((m.stats.loops_wide, m.edges.len()), (2, 15));
        // A hold a scan's metre along the same stretch, agreeing, is one piece of evidence with
        // it: the first is kept, and the run confirms only once it spans 4 m of the pass (the
        // closures' maps, 4 m each way, overlap the more).
        let mut m = a_straight_pass_and_its_return(error);
        hold(&mut m, 0, 7);
        hold(&mut m, 1, 8);
        hold(&mut m, 2, 9);
        hold(&mut m, 3, 10);
        assert_eq!((m.stats.loops_wide, m.tentative.as_ref().map(|t| t.agreed)), (0, Some(3)));
        hold(&mut m, 4, 11);
        assert_eq!((m.stats.loops_wide, m.edges.len()), (2, 15));
        assert!(m.tentative.is_none());
        let p = m.nodes[11].pose;
        assert!((p.x - 4.0).hypot(p.y - 0.2) < 0.1, "the return moved onto the pass: {p:?}");
        // A hold that does not agree ends the run: it is held instead, alone.
        let mut m = a_straight_pass_and_its_return(error);
        hold(&mut m, 0, 7);
        hold(&mut m, 1, 8);
        m.nodes[9].pose = Pose2::new(0.0, 1.0, 0.0).compose(&m.nodes[9].pose);
        hold(&mut m, 2, 9);
        assert_eq!(m.tentative.as_ref().map(|t| (t.agreed, t.edge.from)), Some((0, 2)));
        assert_eq!(m.stats.loops_wide, 0);
    }

    #[test]
    fn a_hold_across_a_corridor_is_confirmed_by_a_fit_that_agrees_across_it() {
        // The return is 3.8 m across the pass and 1 m along it in the graph. The first hold is
        // across the corridor only: along it, where the graph has the scan.
        let error = Pose2::new(1.0, 3.8, 0.0);
        let info = diagonal(400.0, 400.0, 4000.0);
        let across = |m: &Mapper, k: usize| Pose2::new(m.nodes[k].pose.x, 0.2, 0.0);
        let pinned = |k: usize| Pose2::new((k % 7) as f64, 0.2, 0.0);
        let mut m = a_straight_pass_and_its_return(error);
        let pose = across(&m, 7);
        m.hold_for_confirmation(0, 7, pose, info, Some(0.0));
        // A fit 2 m along the pass that pins the scan where the truth has it, a metre from
        // where the first hold has it along the corridor: it agrees across, and confirms.
        m.hold_for_confirmation(2, 9, pinned(9), info, None);
        assert_eq!(m.stats.loops_wide, 2);
        // Held as if the first pinned its scan, the metre along is a disagreement.
        let mut m = a_straight_pass_and_its_return(error);
        let pose = across(&m, 7);
        m.hold_for_confirmation(0, 7, pose, info, None);
        m.hold_for_confirmation(2, 9, pinned(9), info, None);
        assert_eq!((m.stats.loops_wide, m.tentative.as_ref().map(|t| t.edge.to)), (0, Some(9)));
        // Across, it must agree: 0.5 m across is not the same place.
        let mut m = a_straight_pass_and_its_return(error);
        let pose = across(&m, 7);
        m.hold_for_confirmation(0, 7, pose, info, Some(0.0));
        m.hold_for_confirmation(2, 9, Pose2::new(2.0, 0.7, 0.0), info, None);
        assert_eq!(m.stats.loops_wide, 0);
    }

    #[test]
    fn a_held_closure_is_followed_where_it_puts_the_next_scan() {
        // The return 4 m off: beyond the online window, within the wide one.
        let error = Pose2::new(3.0, -2.5, 0.05);
        let wide = MapperOptions::default().loop_window_wide;
        let (mut m, walls, seen, truth) = a_pass_and_a_late_return(error);
        m.try_wide_closure(0, 2, &walls, &seen, wide);
        assert!(m.tentative.is_some());
        // The next scan searched about where the held closure puts it (not in the wide window):
        // it fits there, better than where the graph has it, and confirms.
        let graph = m.nodes[3].pose;
        assert!(m.follow_held(1, 3, &walls, &seen, Some(graph)));
        assert_confirmed_at_the_truth(&m, &truth);
        // A held closure 1.5 m from the truth puts the next scan where it does not fit: nothing
        // held, nothing confirmed.
        let (mut m, walls, seen, _) = a_pass_and_a_late_return(error);
        let off = Pose2::new(truth[2].x + 1.5, truth[2].y, truth[2].theta);
        m.hold_for_confirmation(0, 2, off, diagonal(400.0, 400.0, 4000.0), None);
        assert!(!m.follow_held(1, 3, &walls, &seen, None));
        assert_eq!((m.stats.loops_wide, m.tentative.as_ref().map(|t| t.edge.to)), (0, Some(2)));
        // Nothing held: nothing to follow.
        let (mut m, walls, seen, _) = a_pass_and_a_late_return(error);
        assert!(!m.follow_held(1, 3, &walls, &seen, None));
    }

    #[test]
    fn a_confirmed_pair_withdraws_the_window_closures_it_contradicts() {
        // The return is one corridor over (2.4 m across the pass) in the graph, and three
        // closures agreeing with the graph were taken there: one that pins its scan (0 → 7), one
        // across the corridor (1 → 8), one that measures along it only (2 → 9); and one on the
        // pass itself, long before (0 → 3).
        let error = Pose2::new(0.0, 2.4, 0.0);
        let mut m = a_straight_pass_and_its_return(error);
        let agreeing = |m: &Mapper, from: usize, to: usize, information| Edge {
            from,
            to,
            measurement: m.nodes[from].pose.between(&m.nodes[to].pose),
            information,
            robust: true,
        };
        let closures = [
            agreeing(&m, 0, 7, diagonal(100.0, 100.0, 4000.0)),
            agreeing(&m, 1, 8, diagonal(0.0, 100.0, 4000.0)),
            agreeing(&m, 2, 9, diagonal(100.0, 0.0, 4000.0)),
            agreeing(&m, 0, 3, diagonal(100.0, 100.0, 4000.0)),
        ];
        for e in closures {
            m.push_edge(e);
        }
        // Two holds 2 m apart on the pass put the return where the truth has it.
        let info = diagonal(400.0, 400.0, 4000.0);
        for (j, k) in [(0, 10), (2, 11)] {
            m.hold_for_confirmation(j, k, Pose2::new((k % 7) as f64, 0.2, 0.0), info, None);
        }
        assert_eq!((m.stats.loops_wide, m.stats.loops_withdrawn), (2, 2));
        let closures: Vec<(usize, usize)> =
            m.edges.iter().filter(|e| e.robust).map(|e| (e.from, e.to)).collect();
        assert_eq!(closures, [(2, 9), (0, 3)], "the pinning and the across closures are withdrawn");
        for k in 7..14 {
            let p = m.nodes[k].pose;
            assert!((p.x - (k % 7) as f64).hypot(p.y - 0.2) < 0.1, "scan {k} on the pass: {p:?}");
        }
    }

    #[test]
    fn a_return_metres_off_is_found_in_the_default_wide_window() {
        // After a long loop the graph has the robot 5 m and 3° off (it is unsure by more): the
        // default wide window reaches the truth, the two closures confirm each other.
        let error = Pose2::new(4.0, -3.0, 0.05);
        let wide = MapperOptions::default().loop_window_wide;
        let (mut m, walls, seen, truth) = a_pass_and_a_late_return(error);
        m.try_wide_closure(0, 2, &walls, &seen, wide);
        m.try_wide_closure(1, 3, &walls, &seen, wide);
        assert_confirmed_at_the_truth(&m, &truth);
    }

    /// Both wide closures of the late return taken, its two scans within 0.1 m of the truth.
    fn assert_confirmed_at_the_truth(m: &Mapper, truth: &[Pose2; 4]) {
        assert_eq!(m.stats.loops_wide, 2);
        for k in [2, 3] {
            let p = m.nodes[k].pose;
            assert!(
                (p.x - truth[k].x).hypot(p.y - truth[k].y) < 0.1,
                "scan {k} at {p:?}, truly {:?}",
                truth[k]
            );
        }
    }

    #[test]
    fn a_closure_beyond_its_window_is_rejected() {
        let truth = Pose2::new(2.013, 1.537, 0.3);
        let (field, coarse, scan, o) = room_fields(truth);
        // The guess 0.55 m off: the search's grid (whole coarse cells) reaches the truth from a
        // 0.45 m window, but the truth is outside it.
        let guess = Pose2::new(truth.x - 0.55, truth.y, truth.theta);
        let inside = Window { linear: 0.7, angular: 0.2 };
        let Closure { pose, .. } =
            closure_search(&field, &coarse, &scan, guess, inside, Search::Online, 0.3, &o)
                .expect("a clear match");
        assert!((pose.x - truth.x).hypot(pose.y - truth.y) < 0.03, "{pose:?}");
        let narrow = Window { linear: 0.45, angular: 0.2 };
        assert_eq!(closure_search(&field, &coarse, &scan, guess, narrow, Search::Online, 0.3, &o).ok(), None);
        // A window that does not bound the uncertainty (the final search's) takes it.
        assert!(closure_search(&field, &coarse, &scan, guess, narrow, Search::Final, 0.3, &o).ok().is_some());
    }

    /// A corridor 2 m wide along world x, 30 m long (walls every 2.5 cm, off the cells'
    /// edges), seen from `at` within 5 m with a centimetre of range noise: its field, coarse
    /// field, and the scan in the robot frame.
    fn corridor_seen_from(at: Pose2) -> (LikelihoodField, LikelihoodField, Vec<[f64; 2]>) {
        let walls = corridor_walls();
        let (field, coarse) = fields_seen_from(&walls, at, &MapperOptions::default());
        let scan = view_from(at, walls.iter().step_by(2).filter(|w| (w[0] - at.x).abs() < 5.0).copied());
        (field, coarse, scan)
    }

    /// The corridor's walls (above).
    fn corridor_walls() -> Vec<[f64; 2]> {
        (0..1200)
            .flat_map(|i| [[-15.0 + i as f64 * 0.025, 1.013], [-15.0 + i as f64 * 0.025, -0.987]])
            .collect()
    }

    #[test]
    fn a_return_across_a_corridor_past_the_window_is_found_a_little_farther() {
        let truth = Pose2::new(0.31, 0.137, 0.0);
        let (_, _, scan) = corridor_seen_from(truth);
        let walls = corridor_walls();
        let seen =
            Seen { rays: walls.iter().map(|w| ([truth.x, truth.y], *w)).collect(), shadows: Vec::new() };
        // The graph has the scan `across` metres off across the corridor, unsure by a metre.
        let returned = |across: f64, sigma: f64| {
            let guess = Pose2::new(truth.x + 0.5, truth.y + across, truth.theta);
            let mut m = Mapper::new(MapperOptions::default());
            m.nodes.push(Node {
                time: Time::from_secs_f64(0.0),
                pose: guess,
                odom: guess,
                points: scan.clone(),
                scan: LaserScan::default(),
                travel: 0.0,
                matched: true,
            });
            let u = Uncertainty { position: sigma * sigma, heading: 0.01, ..Uncertainty::default() };
            let window = m.loop_window(Some(u), m.options.loop_window);
            (m.closure_across_beyond(0, &walls, &seen, Some(u), window), guess, window)
        };
        let (found, guess, window) = returned(1.6, 1.0);
        assert_eq!(window.linear, 1.2);
        let (field, coarse, _) = corridor_seen_from(truth);
        let o = MapperOptions::default();
        let searched = closure_search(&field, &coarse, &scan, guess, window, Search::Online, 0.3, &o);
        assert_eq!(searched.err(), Some(Rejection::NotFound), "past the window");
        let c = found.expect("across the corridor, a little farther");
        assert!(c.across.is_some() && (c.pose.y - truth.y).abs() < 0.05, "{c:?}");
        assert!((c.pose.x - guess.x).abs() < 1e-9, "along, the graph's pose stands: {c:?}");
        // Not past the reach (the next corridor over), nor where the graph is sure to the window.
        assert!(returned(2.6, 1.0).0.is_none());
        assert!(returned(1.6, 0.3).0.is_none());
    }

    /// The corridor's walls, a scan of both walls within 5 m of `at` (the pairs alternate:
    /// every third point takes from both), and the rays that saw the walls from `at`.
    fn both_walls_seen_from(at: Pose2) -> (Vec<[f64; 2]>, Vec<[f64; 2]>, Seen) {
        let walls = corridor_walls();
        let scan = view_from(at, walls.iter().step_by(3).filter(|w| (w[0] - at.x).abs() < 5.0).copied());
        let seen = Seen { rays: walls.iter().map(|w| ([at.x, at.y], *w)).collect(), shadows: Vec::new() };
        (walls, scan, seen)
    }

    #[test]
    fn a_closure_one_corridor_over_is_taken_for_its_look_alike() {
        let truth = Pose2::new(0.31, 0.137, 0.0);
        let (walls, scan, seen) = both_walls_seen_from(truth);
        let o = MapperOptions::default();
        let window = o.loop_window;
        let closure = |guess: Pose2| {
            let field = closure_field(&walls, &seen, &scan, guess, window, &o);
            let coarse = field.max_pooled(4);
            closure_search(&field, &coarse, &scan, guess, window, Search::Online, 0.3, &o).expect("a fit")
        };
        // The graph has the scan one corridor over, 2 m up: in its window the search finds only
        // the look-alike (the scan's lower wall on the map's upper one), across the corridor.
        let a = closure(Pose2::new(truth.x + 0.5, truth.y + 2.0, truth.theta)).across.expect("across");
        assert!((a.fit.y - truth.y - 2.0).abs() < 0.05, "{a:?}");
        let t = across_look_alike(&scan, &walls, &seen, a.fit, a.axis, window.linear, 3.0, &o)
            .expect("the truth one corridor over");
        let y = a.fit.y + t * a.axis.cos();
        assert!((y - truth.y).abs() < 0.05, "moved to {y}, truly {}", truth.y);
        // Not past a reach no wider than the window.
        assert_eq!(across_look_alike(&scan, &walls, &seen, a.fit, a.axis, window.linear, 1.2, &o), None);
        // A closure at the truth has no better fit across.
        let a = closure(Pose2::new(truth.x + 0.5, truth.y + 0.4, truth.theta)).across.expect("across");
        assert!((a.fit.y - truth.y).abs() < 0.05, "{a:?}");
        assert_eq!(across_look_alike(&scan, &walls, &seen, a.fit, a.axis, window.linear, 3.0, &o), None);
    }

    #[test]
    fn a_closure_that_fits_better_metres_away_is_a_look_alike() {
        let truth = Pose2::new(0.31, 0.137, 0.0);
        let (walls, scan, seen) = both_walls_seen_from(truth);
        let o = MapperOptions::default();
        let window = o.loop_window.linear;
        let at = |dx: f64, dy: f64| Pose2::new(truth.x + dx, truth.y + dy, truth.theta);
        let look_alike =
            |fit: Pose2, reach: f64| far_look_alike(&scan, &walls, &seen, fit, window, reach, &o);
        // The scan's lower wall on the map's upper one: half the scan fits, the truth 2 m away
        // twice as well.
        assert!(look_alike(at(0.0, 2.0), 3.0));
        assert!(!look_alike(at(0.0, 2.0), window), "not past a reach no wider than the window");
        // At the truth, or slid along the corridor (where it fits as well), it is no look-alike.
        assert!(!look_alike(at(0.0, 0.0), 3.0));
        assert!(!look_alike(at(1.5, 0.0), 3.0));
    }

    #[test]
    fn a_corridor_closure_pins_the_scan_across_it_only() {
        let truth = Pose2::new(0.31, 0.137, 0.02);
        let (field, coarse, scan) = corridor_seen_from(truth);
        let o = MapperOptions::default();
        // The graph has the scan 0.4 m off across the corridor, 0.5 m along it, 0.05 rad turned.
        let guess = Pose2::new(truth.x + 0.5, truth.y + 0.4, truth.theta - 0.05);
        let window = Window { linear: 1.2, angular: 0.3 };
        let c = closure_search(&field, &coarse, &scan, guess, window, Search::Online, 0.3, &o)
            .expect("a closure across the corridor");
        assert!(c.across.is_some(), "{c:?}");
        assert!((c.pose.y - truth.y).abs() < 0.05, "across, the walls decide: {c:?}");
        assert!((c.pose.theta - truth.theta).abs() < 0.015, "and the heading: {c:?}");
        assert!((c.pose.x - guess.x).abs() < 1e-9, "along, the graph's pose stands: {c:?}");
        // In the edge's frame (the scan's heading), nothing along the corridor's axis.
        let along = nalgebra::Vector3::new(c.pose.theta.cos(), -c.pose.theta.sin(), 0.0);
        assert!((along.transpose() * c.information * along)[0].abs() < 1e-6, "{}", c.information);
        assert!((c.information.fixed_view::<2, 2>(0, 0).trace() - 100.0).abs() < 1e-6, "{}", c.information);
        // The wide window's search and the final search do not take it: one corridor's walls
        // from another's cannot be told there.
        for search in [Search::Wide, Search::Final] {
            let found = closure_search(&field, &coarse, &scan, guess, window, search, 0.3, &o);
            assert!(found.is_err(), "{search:?}: {found:?}");
        }
    }

    #[test]
    fn a_corridor_closure_is_a_closure_once_the_graph_has_it() {
        // The scan at the truth, the graph 0.4 m off across the corridor: the closure pulls it
        // across and leaves it where it was along.
        let truth = Pose2::new(0.31, 0.137, 0.0);
        let (field, coarse, scan) = corridor_seen_from(truth);
        let o = MapperOptions::default();
        let guess = Pose2::new(truth.x + 0.5, truth.y + 0.4, truth.theta);
        let window = Window { linear: 1.2, angular: 0.3 };
        let c = closure_search(&field, &coarse, &scan, guess, window, Search::Online, 0.3, &o).unwrap();
        let mut poses = vec![Pose2::new(0.0, 0.0, 0.0), guess];
        let edges = [
            // The chain: the old pass's scan at the origin, the new scan where the graph has it,
            // weakly held.
            Edge { from: 0, to: 1, measurement: guess, information: diagonal(1.0, 1.0, 10.0), robust: false },
            Edge { from: 0, to: 1, measurement: c.pose, information: c.information, robust: true },
        ];
        crate::graph::optimize(&mut poses, &edges, 10, 3.0);
        assert!((poses[1].y - truth.y).abs() < 0.05, "{:?}", poses[1]);
        assert!((poses[1].x - guess.x).abs() < 0.01, "{:?}", poses[1]);
    }

    #[test]
    fn a_closure_is_as_sure_as_its_spread_where_its_scan_pins_best() {
        // A corridor along world x, the robot facing along it: pinned across.
        let h = Matrix3::new(2.0, 0.0, 0.0, 0.0, 200.0, 0.0, 0.0, 0.0, 9.0);
        let info = closure_information(&h, 0.1, 0.0);
        assert!((info[(1, 1)] - 100.0).abs() < 1e-9 && (info[(0, 0)] - 1.0).abs() < 1e-9, "{info}");
        assert_eq!(info[(2, 2)], 4000.0);
        // Facing across it (up world y), the same in the robot's frame is turned.
        let turned = closure_information(&h, 0.1, std::f64::consts::FRAC_PI_2);
        assert!((turned[(0, 0)] - 100.0).abs() < 1e-9 && (turned[(1, 1)] - 1.0).abs() < 1e-9, "{turned}");
        // A spread under 3 cm claims no more than 3 cm.
        assert!((closure_information(&h, 0.001, 0.0)[(1, 1)] - 1.0 / 0.0009).abs() < 1e-6);
    }
}
