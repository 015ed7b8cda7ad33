//! Where a tag is: the position that best explains every cycle near it, the reads *and* the
//! misses, under a detection model of range and beam (Hähnel et al. 2004 learned such a model
//! and localised tags by its likelihood; here the model is parametric and its range is fitted
//! to each tag's own data, so reader power, tag type and mounting need no calibration).

use rfidbot_msgs::{Epc, Pose2, normalize_angle};

use crate::cycles::Cycle;

/// The probability that a cycle reads a tag, from the tag's range and bearing off the
/// antenna's boresight.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DetectionModel {
    /// Range on the boresight where detection falls to half its best, metres.
    pub range_m: f64,
    /// How gradually it falls there, metres.
    pub softness_m: f64,
    /// Bearing off the boresight at which the reach shrinks to e^(−½) of it, radians.
    pub beam_rad: f64,
    /// Detection probability close in on the boresight.
    pub p_max: f64,
    /// Detection probability anywhere (reflections, a stray read).
    pub p_floor: f64,
}

impl DetectionModel {
    /// The probability of a read of a tag at `(x, y)` from `antenna`.
    pub fn probability(&self, antenna: Pose2, x: f64, y: f64) -> f64 {
        let (dx, dy) = (x - antenna.x, y - antenna.y);
        let r = dx.hypot(dy);
        let bearing = normalize_angle(dy.atan2(dx) - antenna.theta);
        let reach = self.range_m * (-0.5 * (bearing / self.beam_rad).powi(2)).exp();
        let s = 1.0 / (1.0 + ((r - reach) / self.softness_m).exp());
        self.p_floor + (self.p_max - self.p_floor) * s
    }
}

/// How to search.
#[derive(Clone, Debug, PartialEq)]
pub struct EstimateOptions {
    /// The ranges (metres) tried for each tag's model; the likeliest wins.
    pub ranges_m: Vec<f64>,
    /// The rest of the model.
    pub model: DetectionModel,
    /// The search's cell sizes, coarse to fine, metres: the first covers the whole region,
    /// each next one the cell of the one before around the best candidates.
    pub steps_m: Vec<f64>,
    /// Candidates of the coarse search refined further.
    pub keep: usize,
    /// Tags read in fewer cycles than this are not estimated.
    pub min_detections: usize,
}

impl Default for EstimateOptions {
    fn default() -> Self {
        EstimateOptions {
            ranges_m: vec![1.0, 1.5, 2.0, 3.0, 4.0, 5.5],
            model: DetectionModel {
                range_m: 2.0,
                softness_m: 0.3,
                beam_rad: 50f64.to_radians(),
                p_max: 0.95,
                p_floor: 0.002,
            },
            steps_m: vec![0.5, 0.1, 0.02],
            keep: 4,
            min_detections: 3,
        }
    }
}

/// A tag's estimated position.
#[derive(Clone, Debug, PartialEq)]
pub struct Estimate {
    /// The tag.
    pub epc: Epc,
    /// Position, metres, in the trajectory's frame.
    pub x: f64,
    /// Position, metres.
    pub y: f64,
    /// Cycles that read it.
    pub detections: usize,
    /// Cycles near enough to count (reads and misses).
    pub cycles: usize,
    /// The fitted model range, metres.
    pub range_m: f64,
    /// Log-likelihood of the cycles at the estimate.
    pub log_likelihood: f64,
    /// Standard deviation of the position over the coarse search's likelihood (its cells
    /// are the first search step), metres; cycles are treated as independent, so optimistic.
    pub spread_m: f64,
}

/// The cycles near a tag's candidates. Cycles from nearly the same antenna pose (within a
/// 5 cm cell and 3° of heading: at 20 cycles a second the robot makes many) are one entry
/// with their counts of reads and misses, and the entries are bucketed in square cells of the
/// model's reach, so that a candidate visits only the cycles that can tell: beyond the reach
/// the model is at its floor for every candidate.
struct Evidence {
    cells: std::collections::HashMap<(i64, i64), Vec<Entry>>,
    reads: u32,
    reach: f64,
    count: usize,
}

/// Cycles from one antenna pose: how many read the tag and how many missed it.
#[derive(Clone, Copy)]
struct Entry {
    antenna: Pose2,
    reads: u32,
    misses: u32,
}

impl Evidence {
    fn new(near: &[(Pose2, bool)], reach: f64) -> Evidence {
        let mut poses: std::collections::BTreeMap<(i64, i64, i64), Entry> = Default::default();
        let heading_bin = 3f64.to_radians();
        for &(a, read) in near {
            let key = (
                (a.x / 0.05).floor() as i64,
                (a.y / 0.05).floor() as i64,
                (a.theta / heading_bin).floor() as i64,
            );
            let e = poses.entry(key).or_insert(Entry { antenna: a, reads: 0, misses: 0 });
            if read {
                e.reads += 1;
            } else {
                e.misses += 1;
            }
        }
        let mut cells: std::collections::HashMap<(i64, i64), Vec<Entry>> = Default::default();
        let mut reads = 0;
        for e in poses.into_values() {
            reads += e.reads;
            let key = ((e.antenna.x / reach).floor() as i64, (e.antenna.y / reach).floor() as i64);
            cells.entry(key).or_default().push(e);
        }
        Evidence { cells, reads, reach, count: near.len() }
    }

    /// The log-likelihood of the cycles for a tag at `(x, y)`. A read from beyond the reach
    /// counts at the model's floor; a miss from there adds ln(1 − floor) ≈ 0 to every
    /// candidate alike and is skipped.
    fn log_likelihood(&self, model: &DetectionModel, x: f64, y: f64) -> f64 {
        let (cx, cy) = ((x / self.reach).floor() as i64, (y / self.reach).floor() as i64);
        let reach2 = self.reach * self.reach;
        let (mut ll, mut close_reads) = (0.0, 0);
        for bx in cx - 1..=cx + 1 {
            for by in cy - 1..=cy + 1 {
                let Some(cell) = self.cells.get(&(bx, by)) else { continue };
                for e in cell {
                    if (e.antenna.x - x).powi(2) + (e.antenna.y - y).powi(2) >= reach2 {
                        continue;
                    }
                    let p = model.probability(e.antenna, x, y);
                    ll += f64::from(e.reads) * p.ln() + f64::from(e.misses) * (1.0 - p).ln();
                    close_reads += e.reads;
                }
            }
        }
        ll + f64::from(self.reads - close_reads) * model.p_floor.ln()
    }
}

/// Estimates `epc`'s position from `cycles`; `None` when it was read too rarely.
pub fn estimate(cycles: &[Cycle], epc: &Epc, options: &EstimateOptions) -> Option<Estimate> {
    let reads: Vec<Pose2> = cycles.iter().filter(|c| c.rssi(epc).is_some()).map(|c| c.antenna).collect();
    if reads.len() < options.min_detections.max(1) {
        return None;
    }
    let far = options.ranges_m.iter().copied().fold(0.0, f64::max) + 3.0 * options.model.softness_m;
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for a in &reads {
        x0 = x0.min(a.x);
        y0 = y0.min(a.y);
        x1 = x1.max(a.x);
        y1 = y1.max(a.y);
    }
    // The tag is within reach of the reads; cycles further than reach from that region cannot
    // tell candidates apart.
    let (sx0, sy0, sx1, sy1) = (x0 - far, y0 - far, x1 + far, y1 + far);
    let reach = far + options.model.softness_m * 3.0;
    let near: Vec<(Pose2, bool)> = cycles
        .iter()
        .filter(|c| {
            c.antenna.x > sx0 - reach
                && c.antenna.x < sx1 + reach
                && c.antenna.y > sy0 - reach
                && c.antenna.y < sy1 + reach
        })
        .map(|c| (c.antenna, c.rssi(epc).is_some()))
        .collect();
    let evidence = Evidence::new(&near, reach);
    // Coarse to fine: the whole region on the first step for every range; then around the
    // best few of those, each finer step within the last one's cell.
    let step = options.steps_m.first().copied().unwrap_or(0.2).max(1e-3);
    let nx = ((sx1 - sx0) / step).ceil() as usize + 1;
    let ny = ((sy1 - sy0) / step).ceil() as usize + 1;
    let mut coarse: Vec<(f64, f64, f64, f64)> = Vec::new(); // (ll, x, y, range)
    for &range in &options.ranges_m {
        let model = DetectionModel { range_m: range, ..options.model };
        for iy in 0..ny {
            for ix in 0..nx {
                let (x, y) = (sx0 + ix as f64 * step, sy0 + iy as f64 * step);
                coarse.push((evidence.log_likelihood(&model, x, y), x, y, range));
            }
        }
    }
    coarse.sort_by(|a, b| {
        b.0.total_cmp(&a.0).then(a.3.total_cmp(&b.3)).then(a.1.total_cmp(&b.1)).then(a.2.total_cmp(&b.2))
    });
    let (ll_max, best_range) = (coarse[0].0, coarse[0].3);
    // The spread: the likelihood over the best range's coarse grid.
    let grid = || coarse.iter().filter(|g| g.3 == best_range);
    let total: f64 = grid().map(|g| (g.0 - ll_max).exp()).sum();
    let mx = grid().map(|g| g.1 * (g.0 - ll_max).exp()).sum::<f64>() / total;
    let my = grid().map(|g| g.2 * (g.0 - ll_max).exp()).sum::<f64>() / total;
    let var =
        grid().map(|g| ((g.1 - mx).powi(2) + (g.2 - my).powi(2)) * (g.0 - ll_max).exp()).sum::<f64>() / total;
    let mut kept: Vec<(f64, f64, f64, f64)> = coarse.into_iter().take(options.keep.max(1)).collect();
    let mut last = step;
    for &fine in options.steps_m.iter().skip(1) {
        let n = (last / fine).ceil() as i64;
        let mut refined = Vec::with_capacity(kept.len());
        for &(ll, cx, cy, range) in &kept {
            let model = DetectionModel { range_m: range, ..options.model };
            let mut best = (ll, cx, cy, range);
            for iy in -n..=n {
                for ix in -n..=n {
                    let (x, y) = (cx + ix as f64 * fine, cy + iy as f64 * fine);
                    let ll = evidence.log_likelihood(&model, x, y);
                    if ll > best.0 {
                        best = (ll, x, y, range);
                    }
                }
            }
            refined.push(best);
        }
        refined.sort_by(|a, b| b.0.total_cmp(&a.0));
        refined.truncate(1);
        kept = refined;
        last = fine;
    }
    let (ll, x, y, range) = kept[0];
    Some(Estimate {
        epc: epc.clone(),
        x,
        y,
        detections: reads.len(),
        cycles: evidence.count,
        range_m: range,
        log_likelihood: ll,
        spread_m: var.sqrt(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rfidbot_msgs::Time;

    /// A robot driving along y = 0 past a tag at (4, 1.2), reading it with `truth`'s
    /// probabilities (a fixed pseudo-random sequence, so the test is reproducible).
    fn drive_past(truth: &DetectionModel, antenna_theta: f64) -> (Vec<Cycle>, Epc) {
        let epc: Epc = "e2".parse().unwrap();
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut uniform = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let cycles = (0..400)
            .map(|k| {
                let antenna = Pose2::new(k as f64 * 0.02, 0.0, antenna_theta);
                let read = uniform() < truth.probability(antenna, 4.0, 1.2);
                let reads = if read { vec![(epc.clone(), -55.0)] } else { vec![] };
                Cycle { time: Time::from_nanos(k * 50_000_000), antenna, reads }
            })
            .collect();
        (cycles, epc)
    }

    #[test]
    fn finds_a_tag_beside_the_path_from_reads_and_misses() {
        let o = EstimateOptions::default();
        let truth = DetectionModel { range_m: 2.0, ..o.model };
        // The antenna looks left, towards the tag's wall.
        let (cycles, epc) = drive_past(&truth, std::f64::consts::FRAC_PI_2);
        let e = estimate(&cycles, &epc, &o).unwrap();
        assert!((e.x - 4.0).abs() < 0.3 && (e.y - 1.2).abs() < 0.6, "{e:?}");
        assert_eq!(e.range_m, 2.0, "the fitted range: {e:?}");
        assert!(e.detections > 20 && e.cycles == 400, "{e:?}");
    }

    #[test]
    fn a_forward_antenna_places_the_tag_ahead_of_where_reads_began() {
        let o = EstimateOptions::default();
        let truth = DetectionModel { range_m: 3.0, ..o.model };
        let (cycles, epc) = drive_past(&truth, 0.0);
        let first = cycles.iter().find(|c| !c.reads.is_empty()).unwrap().antenna.x;
        let e = estimate(&cycles, &epc, &o).unwrap();
        assert!((e.x - 4.0).abs() < 0.5, "{e:?}");
        assert!(e.x > first + 1.0, "reads began at {first}, the tag is ahead: {e:?}");
    }

    #[test]
    fn a_tag_read_too_rarely_has_no_estimate() {
        let epc: Epc = "01".parse().unwrap();
        let c = Cycle { time: Time::default(), antenna: Pose2::default(), reads: vec![(epc.clone(), -60.0)] };
        assert_eq!(estimate(&[c.clone(), c], &epc, &EstimateOptions::default()), None);
    }
}
