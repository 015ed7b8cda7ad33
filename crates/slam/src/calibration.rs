//! Online calibration of wheel odometry's systematic errors, learnt where the scans measure
//! the motion well and applied where they cannot (a featureless or glass-walled corridor,
//! where the odometry alone says how far the robot went).
//!
//! The model: the true distance is `scale` times the odometry's, and the true turn is
//! `turn_scale` times the odometry's plus `turn_per_metre` for every metre driven (a wheel
//! diameter error, a wheel base error, and unequal wheels, in Borenstein's terms). Samples
//! are gathered over segments of about [`SEGMENT_METRES`] or [`SEGMENT_RADIANS`], so the
//! estimate does not depend on how often scans come; a prior holds each term at its nominal
//! value until the segments outweigh it. Every estimate is a ratio of sums, not a regression
//! on the odometry: the odometry's own noise would pull a regression's slope towards zero
//! (errors in the variables), and turns from a noisy odometry would look smaller than they are.
//! The distance scale's sums leave out the segments that disagree with the rest by far more
//! than odometry errs (three robust standard deviations, and 15 cm at least): a wrong match
//! taken for a measurement.

use rfidbot_msgs::Pose2;

/// Travel per translation sample, metres.
pub const SEGMENT_METRES: f64 = 0.3;
/// Turn per rotation sample (or the travel above), radians.
pub const SEGMENT_RADIANS: f64 = 0.3;
/// A rotation sample that turned less than this is a straight one: it measures the drift.
pub const STRAIGHT_RADIANS: f64 = 0.15;

/// How strongly the nominal model is held.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Prior {
    /// Metres of travel the nominal distance scale counts as.
    pub metres: f64,
    /// Radians of turning the nominal turn scale counts as.
    pub radians: f64,
    /// Metres of straight travel the nominal zero turn per metre counts as.
    pub drift_metres: f64,
}

impl Default for Prior {
    fn default() -> Self {
        Prior { metres: 5.0, radians: 3.0, drift_metres: 5.0 }
    }
}

/// A segment being gathered: the odometry's and the measured motion summed.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Segment {
    /// The odometry's translation along the measured one.
    odom_metres: f64,
    odom_radians: f64,
    /// The measured path length.
    measured_metres: f64,
    measured_radians: f64,
}

/// The calibration and what it has learnt from.
#[derive(Clone, Debug, PartialEq)]
pub struct OdometryCalibration {
    prior: Prior,
    /// Each translation segment's odometry distance (along the measured motion) and measured
    /// distance.
    distances: Vec<(f64, f64)>,
    /// Σ measured distance and Σ odometry distance over those that agree ([`agreeing`]).
    measured_metres: f64,
    odom_metres: f64,
    /// Over the turning segments: Σ odometry turn and Σ measured turn, both the way the
    /// measured turn went, and their measured travel signed the same way.
    turned: f64,
    turned_measured: f64,
    turned_metres_signed: f64,
    /// Over the straight segments: Σ measured travel, and Σ (measured − scaled odometry turn).
    straight_metres: f64,
    straight_excess: f64,
    translation: Segment,
    rotation: Segment,
}

impl Default for OdometryCalibration {
    fn default() -> Self {
        OdometryCalibration::new(Prior::default())
    }
}

impl OdometryCalibration {
    /// No errors yet, held by `prior`.
    pub fn new(prior: Prior) -> OdometryCalibration {
        OdometryCalibration {
            prior,
            distances: Vec::new(),
            measured_metres: 0.0,
            odom_metres: 0.0,
            turned: 0.0,
            turned_measured: 0.0,
            turned_metres_signed: 0.0,
            straight_metres: 0.0,
            straight_excess: 0.0,
            translation: Segment::default(),
            rotation: Segment::default(),
        }
    }

    /// Distance the distance scale was learnt from (the segments that agree), metres.
    pub fn metres_learnt(&self) -> f64 {
        self.measured_metres
    }

    /// Distance measured over the segments left out as disagreeing with the rest, metres.
    pub fn metres_left_out(&self) -> f64 {
        self.distances.iter().map(|d| d.1).sum::<f64>() - self.measured_metres
    }

    /// Odometry turning the turn scale was learnt from, radians.
    pub fn radians_learnt(&self) -> f64 {
        self.turned
    }

    /// True distance per odometry distance.
    pub fn scale(&self) -> f64 {
        let p = self.prior.metres;
        ((self.measured_metres + p) / (self.odom_metres + p)).clamp(0.8, 1.25)
    }

    /// True turn per odometry turn, and radians of turn per metre driven.
    pub fn turn(&self) -> (f64, f64) {
        // The drift from the straight segments; the turn scale from the turning ones, their
        // drift taken out (each solved given the other, which barely moves it).
        let drift =
            (self.straight_excess / (self.straight_metres + self.prior.drift_metres)).clamp(-0.1, 0.1);
        let p = self.prior.radians;
        let scale = ((self.turned_measured - drift * self.turned_metres_signed + p) / (self.turned + p))
            .clamp(0.8, 1.25);
        (scale, drift)
    }

    /// An odometry motion (in the frame of its start) corrected by what has been learnt.
    pub fn correct(&self, delta: &Pose2) -> Pose2 {
        let s = self.scale();
        let (turn_scale, per_metre) = self.turn();
        let metres = s * delta.x.hypot(delta.y);
        Pose2::new(delta.x * s, delta.y * s, turn_scale * delta.theta + per_metre * metres)
    }

    /// One interval: the odometry's motion and the motion the scans measured (both in the
    /// frame of its start), and whether the measurement pinned the distance driven and the
    /// turn. An interval the scans did not pin ends the segment under way unused.
    pub fn observe(&mut self, odom: &Pose2, measured: &Pose2, distance_pinned: bool, turn_pinned: bool) {
        // Everything that picks or weighs a sample is the measured motion's, never the
        // odometry's: picked by the odometry, the samples whose noise made the motion look
        // larger would be picked more often (an in-place turn's odometry may also claim a
        // translation of decimetres in a random direction), and the motion would look
        // smaller than it is. The odometry's noise then only adds zero-mean noise to sums.
        let metres = measured.x.hypot(measured.y);
        let (ux, uy) = if metres > 1e-9 { (measured.x / metres, measured.y / metres) } else { (0.0, 0.0) };
        let along = odom.x * ux + odom.y * uy;
        let add = |s: &mut Segment| {
            s.odom_metres += along;
            s.odom_radians += odom.theta;
            s.measured_metres += metres;
            s.measured_radians += measured.theta;
        };
        if distance_pinned {
            add(&mut self.translation);
            if self.translation.measured_metres >= SEGMENT_METRES {
                self.distances.push((self.translation.odom_metres, self.translation.measured_metres));
                (self.measured_metres, self.odom_metres) = agreeing(&self.distances);
                self.translation = Segment::default();
            }
        } else {
            self.translation = Segment::default();
        }
        if turn_pinned {
            add(&mut self.rotation);
            let r = self.rotation;
            if r.measured_radians.abs() >= SEGMENT_RADIANS || r.measured_metres >= SEGMENT_METRES {
                if r.measured_radians.abs() >= STRAIGHT_RADIANS {
                    let sign = r.measured_radians.signum();
                    self.turned += sign * r.odom_radians;
                    self.turned_measured += r.measured_radians.abs();
                    self.turned_metres_signed += sign * r.measured_metres;
                } else {
                    let (scale, _) = self.turn();
                    self.straight_metres += r.measured_metres;
                    self.straight_excess += r.measured_radians - scale * r.odom_radians;
                }
                self.rotation = Segment::default();
            }
        } else {
            self.rotation = Segment::default();
        }
    }
}

/// The least robust standard deviation of a segment's odometry distance about the median
/// scale that [`agreeing`] allows, metres: its band is at least three times this.
const LEAST_SPREAD: f64 = 0.05;

/// Σ measured and Σ odometry distance over the `segments` (odometry, measured distance) that
/// agree with the rest: whose odometry lies within three robust standard deviations (1.4826 ×
/// the median absolute deviation, at least [`LEAST_SPREAD`]) of their measured distance at the
/// median scale (weighed by measured distance). A wrong match the scans seemed to pin (with a
/// scan every 6 s, one slid 1.1 m along a corridor in 2.1 m driven) would otherwise move the
/// scale by several per cent, and every distance the odometry predicts after it.
fn agreeing(segments: &[(f64, f64)]) -> (f64, f64) {
    let median = weighted_median(segments.iter().map(|&(o, m)| (o / m, m)).collect());
    let residual = |&(o, m): &(f64, f64)| o - median * m;
    let deviation = weighted_median(segments.iter().map(|s| (residual(s).abs(), 1.0)).collect());
    let band = 3.0 * (1.4826 * deviation).max(LEAST_SPREAD);
    segments
        .iter()
        .filter(|s| residual(s).abs() <= band)
        .fold((0.0, 0.0), |(measured, odom), &(o, m)| (measured + m, odom + o))
}

/// The weighted median of `values` (value, weight): the least value whose weight and that of
/// all smaller ones reach half the total.
fn weighted_median(mut values: Vec<(f64, f64)>) -> f64 {
    values.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
    let half = values.iter().map(|v| v.1).sum::<f64>() / 2.0;
    let mut sum = 0.0;
    for &(v, w) in &values {
        sum += w;
        if sum >= half {
            return v;
        }
    }
    values.last().map_or(0.0, |v| v.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Odometry of a robot whose wheels are 3 % small, turning 2 % short and drifting
    /// 0.01 rad a metre, driving squares; the truth is what the scans measure.
    fn drive(calibration: &mut OdometryCalibration, pinned: impl Fn(usize) -> bool) {
        for i in 0..2000 {
            // 0.05 m straight steps, with a quarter turn every 60 steps.
            let (metres, turn) =
                if i % 60 < 50 { (0.05, 0.0) } else { (0.0, std::f64::consts::FRAC_PI_2 / 10.0) };
            let truth = Pose2::new(metres, 0.0, turn);
            let odom = Pose2::new(metres * 1.03, 0.0, (turn - 0.01 * metres) / 0.98);
            calibration.observe(&odom, &truth, pinned(i), pinned(i));
        }
    }

    #[test]
    fn learns_the_scale_the_turn_and_the_drift() {
        let mut c = OdometryCalibration::default();
        drive(&mut c, |_| true);
        assert!((c.scale() - 1.0 / 1.03).abs() < 0.002, "{}", c.scale());
        let (turn, drift) = c.turn();
        assert!((turn - 0.98).abs() < 0.005 && (drift - 0.01).abs() < 0.002, "{turn} {drift}");
        // And corrects with them: a metre of odometry is 0.971 m and bends back its drift.
        let d = c.correct(&Pose2::new(1.03, 0.0, -0.01 / 0.98));
        assert!((d.x - 1.0).abs() < 0.003 && d.theta.abs() < 0.003, "{d:?}");
    }

    #[test]
    fn a_few_wrong_matches_do_not_pull_the_scale() {
        // A scan every few seconds, 2 m driven between two, wheels 1 % large: the scans
        // measure 2 m where the odometry says 2.02 m, give or take 2 cm.
        let mut c = OdometryCalibration::default();
        let (mut measured, mut odom) = (0.0, 0.0);
        let mut seed = 11u64;
        for i in 0..60 {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let noise = ((seed >> 33) as f64 / (1u64 << 31) as f64 - 0.5) * 0.04;
            // Every tenth, a match slid back along a corridor: 1.1 m short of the truth.
            let truth = if i % 10 == 9 { 0.9 } else { 2.0 };
            let o = 2.02 + noise;
            c.observe(&Pose2::new(o, 0.0, 0.0), &Pose2::new(truth, 0.0, 0.0), true, false);
            (measured, odom) = (measured + truth, odom + o);
        }
        // All of them summed, the scale would be 7 % short; the six are left out.
        assert!((measured + 5.0) / (odom + 5.0) < 0.95);
        assert!((c.scale() - 1.0 / 1.01).abs() < 0.002, "{}", c.scale());
        assert!((c.metres_learnt() - 108.0).abs() < 1e-9, "{}", c.metres_learnt());
        assert!((c.metres_left_out() - 5.4).abs() < 1e-9, "{}", c.metres_left_out());
        // Nor does a run of good ones drop, however tightly they agree: within 15 cm.
        let mut tight = OdometryCalibration::default();
        for i in 0..20 {
            let o = if i % 2 == 0 { 2.02 } else { 2.12 };
            tight.observe(&Pose2::new(o, 0.0, 0.0), &Pose2::new(2.0, 0.0, 0.0), true, false);
        }
        assert!((tight.metres_learnt() - 40.0).abs() < 1e-9, "{}", tight.metres_learnt());
        assert!(tight.metres_left_out().abs() < 1e-9);
    }

    #[test]
    fn noisy_odometry_does_not_shrink_the_turns() {
        // Turns of 0.4 rad whose odometry has ±15 % zero-mean noise (about the Intel drift
        // logs'): a regression on them would find 0.99 instead of 1, and choosing the
        // turning samples by the odometry's turn would shrink it further.
        let mut c = OdometryCalibration::default();
        let mut seed = 7u64;
        for _ in 0..400 {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let noise = ((seed >> 33) as f64 / (1u64 << 31) as f64 - 0.5) * 0.3;
            let truth = Pose2::new(0.0, 0.0, 0.4);
            let odom = Pose2::new(0.0, 0.0, 0.4 * (1.0 + noise));
            c.observe(&odom, &truth, true, true);
        }
        let (turn, drift) = c.turn();
        assert!((turn - 1.0).abs() < 0.01 && drift == 0.0, "{turn} {drift}");
    }

    #[test]
    fn without_pinned_motion_stays_nominal() {
        let mut c = OdometryCalibration::default();
        drive(&mut c, |_| false);
        assert_eq!(c.scale(), 1.0);
        assert_eq!(c.turn(), (1.0, 0.0));
        // Pinned every other interval: no segment is ever complete.
        drive(&mut c, |i| i % 2 == 0);
        assert_eq!(c.scale(), 1.0);
        let d = Pose2::new(0.3, 0.1, 0.2);
        assert_eq!(c.correct(&d), d);
    }
}
