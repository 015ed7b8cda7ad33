//! How well the odometry predicts, learnt where the scans measured the motion: the prior a
//! match is refined against holds the odometry as surely as it has proved to be, not as a
//! fixed noise model says (the chain's edges keep the model: one interval's error says little
//! of how a calibrated odometry's errors add up over many).
//!
//! A good odometry (or one the calibration has corrected) predicts far better than the model's
//! 10 % of the distance; held that loosely, a match's faint pull along a featureless corridor
//! moves the pose where the prediction was right. A poor one predicts worse, and held that
//! surely it would drag good matches off. Each measured interval gives the prediction's error
//! in the model's standard deviations; their mean square is how much worse (or better) the
//! odometry is than the model, per direction: the distance driven, and the turn.

use nalgebra::Matrix3;
use rfidbot_msgs::Pose2;

/// Intervals' worth of the model's own word (a mean square of 1) the learnt one starts from.
pub const PRIOR_INTERVALS: f64 = 20.0;
/// The most the odometry is held surer or looser than the model.
pub const MAX_FACTOR: f64 = 3.0;

/// The odometry's error relative to the model, learnt.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct OdometryNoise {
    distance: MeanSquare,
    turn: MeanSquare,
}

#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct MeanSquare {
    sum: f64,
    count: f64,
}

impl MeanSquare {
    fn add(&mut self, z2: f64) {
        if z2.is_finite() {
            self.sum += z2;
            self.count += 1.0;
        }
    }

    /// The information's factor: one over the mean square, the model's word counting as
    /// [`PRIOR_INTERVALS`] intervals of 1.
    fn factor(&self) -> f64 {
        ((PRIOR_INTERVALS + self.count) / (PRIOR_INTERVALS + self.sum)).clamp(1.0 / MAX_FACTOR, MAX_FACTOR)
    }
}

impl OdometryNoise {
    /// One interval: the prediction and the measured motion (both in the frame of its start),
    /// the model's information for it, and whether the scans pinned the distance driven and
    /// the turn (only a measured direction says anything of the prediction's error).
    pub fn observe(
        &mut self,
        predicted: &Pose2,
        measured: &Pose2,
        model: &Matrix3<f64>,
        distance_pinned: bool,
        turn_pinned: bool,
    ) {
        if distance_pinned {
            let metres = measured.x.hypot(measured.y);
            if metres > 1e-9 {
                let (ux, uy) = (measured.x / metres, measured.y / metres);
                let along = (predicted.x - measured.x) * ux + (predicted.y - measured.y) * uy;
                self.distance.add(along * along * model[(0, 0)]);
            }
        }
        if turn_pinned {
            let e = rfidbot_msgs::normalize_angle(predicted.theta - measured.theta);
            self.turn.add(e * e * model[(2, 2)]);
        }
    }

    /// The model's information scaled by what has been learnt.
    pub fn information(&self, model: &Matrix3<f64>) -> Matrix3<f64> {
        let (d, t) = (self.distance.factor(), self.turn.factor());
        let scale = Matrix3::from_diagonal(&nalgebra::Vector3::new(d.sqrt(), d.sqrt(), t.sqrt()));
        scale * model * scale
    }

    /// How much surer than the model the odometry is held: distance, turn.
    pub fn factors(&self) -> (f64, f64) {
        (self.distance.factor(), self.turn.factor())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> Matrix3<f64> {
        Matrix3::from_diagonal(&nalgebra::Vector3::new(100.0, 100.0, 400.0))
    }

    #[test]
    fn an_odometry_better_than_the_model_is_held_surer_and_a_worse_one_looser() {
        // The model says 0.1 m and 0.05 rad; one odometry errs by a tenth of that, one by half
        // as much again.
        for error in [0.1, 1.5] {
            let mut n = OdometryNoise::default();
            for i in 0..200 {
                let sign = if i % 2 == 0 { 1.0 } else { -1.0 };
                let measured = Pose2::new(0.5, 0.0, 0.2);
                let predicted = Pose2::new(0.5 + sign * 0.1 * error, 0.0, 0.2 + sign * 0.05 * error);
                n.observe(&predicted, &measured, &model(), true, true);
            }
            let (d, t) = n.factors();
            // (20 + 200) / (20 + 200 e²), held within MAX_FACTOR either way.
            let want = |e: f64| ((20.0 + 200.0) / (20.0 + 200.0 * e * e)).clamp(1.0 / MAX_FACTOR, MAX_FACTOR);
            assert!((d - want(error)).abs() < 1e-9 && (t - want(error)).abs() < 1e-9, "{d} {t}");
            assert!(if error < 1.0 { d == MAX_FACTOR } else { d > 1.0 / MAX_FACTOR && d < 0.5 }, "{d}");
            let info = n.information(&model());
            assert!((info[(0, 0)] - 100.0 * d).abs() < 1e-6 && (info[(2, 2)] - 400.0 * t).abs() < 1e-6);
        }
    }

    #[test]
    fn only_what_the_scans_pinned_is_learnt_from() {
        let mut n = OdometryNoise::default();
        for _ in 0..100 {
            // Far off across the motion (a corridor's unmeasured side) and in the turn, neither pinned.
            n.observe(&Pose2::new(0.5, 0.4, 0.9), &Pose2::new(0.5, 0.0, 0.1), &model(), true, false);
        }
        assert_eq!(n.factors(), ((120.0_f64 / 20.0).min(MAX_FACTOR), 1.0));
        let mut none = OdometryNoise::default();
        none.observe(&Pose2::new(0.3, 0.0, 0.0), &Pose2::default(), &model(), true, true);
        assert_eq!(none.factors().0, 1.0, "no motion measured, no distance sample");
    }
}
