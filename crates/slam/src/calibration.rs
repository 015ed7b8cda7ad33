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
    /// Σ measured distance and Σ odometry distance along it over the translation segments.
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

    /// Distance the distance scale was learnt from, metres.
    pub fn metres_learnt(&self) -> f64 {
        self.measured_metres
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
                self.measured_metres += self.translation.measured_metres;
                self.odom_metres += self.translation.odom_metres;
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
