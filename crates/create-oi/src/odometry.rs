//! Odometry from the Create 1's distance (mm) and angle (whole degrees) packets.
//!
//! The Create 1 firmware truncates each angle report to whole degrees and drops the remainder
//! ("all Creates have an issue with rounding of the angle field"), so polled every 15 ms a slow
//! turn reports nothing at all. Truncation only tells that the true turn θ since the last
//! report lies in `[a, a+1)` degrees for a report `a > 0`, `(a−1, a]` for `a < 0`, and `(−1, 1)`
//! for `a = 0`. The integrator estimates θ from the wheel speeds the Create itself reports as
//! requested (packets 41 and 42), passed through the wheels' acceleration ramp (the wheels
//! reach a new speed only gradually), over the report's interval, and clamps that estimate
//! into the interval the report allows: the report bounds the error to under a degree a report,
//! the wheel speeds fill in what truncation dropped. Without requested speeds it uses the
//! report.

use rfidbot_msgs::{Pose2, normalize_angle};

/// How the turn of each report is taken.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AngleMode {
    /// The reported whole degrees, as most drivers do (loses slow turns).
    Reported,
    /// The requested wheel speeds, clamped into what the truncated report allows.
    Fused,
}

/// Integrates distance and angle reports into a pose.
#[derive(Clone, Debug)]
pub struct OdometryIntegrator {
    pose: Pose2,
    wheel_base_m: f64,
    mode: AngleMode,
    /// The wheels' acceleration limit, m/s², for the ramp model.
    wheel_accel: f64,
    /// Modelled actual wheel speeds (right, left), m/s.
    wheels: (f64, f64),
}

impl OdometryIntegrator {
    /// Starts at the origin.
    pub fn new(wheel_base_m: f64, mode: AngleMode) -> Self {
        OdometryIntegrator {
            pose: Pose2::default(),
            wheel_base_m,
            mode,
            wheel_accel: 1.0,
            wheels: (0.0, 0.0),
        }
    }

    /// Sets the wheels' acceleration limit used by the ramp model, m/s² (default 1.0).
    pub fn with_wheel_accel(mut self, accel: f64) -> Self {
        self.wheel_accel = accel;
        self
    }

    /// The pose so far.
    pub fn pose(&self) -> Pose2 {
        self.pose
    }

    /// The turn (radians) a report stands for; advances the wheel-ramp model.
    pub fn turn(&mut self, angle_deg: i16, requested: Option<(i16, i16)>, dt_s: f64) -> f64 {
        let reported = f64::from(angle_deg);
        let degrees = match (self.mode, requested) {
            (AngleMode::Fused, Some((right, left))) => {
                let dv = self.wheel_accel * dt_s;
                let ramp = |now: f64, want: i16| {
                    let want = f64::from(want) / 1000.0;
                    let next = now + (want - now).clamp(-dv, dv);
                    // The mean speed over the interval.
                    (next, (now + next) / 2.0)
                };
                let (r, r_mean) = ramp(self.wheels.0, right);
                let (l, l_mean) = ramp(self.wheels.1, left);
                self.wheels = (r, l);
                let estimate = (r_mean - l_mean) / self.wheel_base_m * dt_s;
                let estimate = estimate.to_degrees();
                let (lo, hi) = match angle_deg {
                    a if a > 0 => (reported, reported + 0.999),
                    a if a < 0 => (reported - 0.999, reported),
                    _ => (-0.999, 0.999),
                };
                estimate.clamp(lo, hi)
            }
            _ => reported,
        };
        degrees.to_radians()
    }

    /// Adds one report: `distance_mm` and `angle_deg` since the last one, the requested wheel
    /// speeds `(right, left)` in mm/s if known, over `dt_s` seconds. Returns the turn used.
    pub fn update(
        &mut self,
        distance_mm: i16,
        angle_deg: i16,
        requested: Option<(i16, i16)>,
        dt_s: f64,
    ) -> f64 {
        let turn = self.turn(angle_deg, requested, dt_s);
        let d = f64::from(distance_mm) / 1000.0;
        let mid = self.pose.theta + turn / 2.0;
        self.pose = Pose2::new(
            self.pose.x + d * mid.cos(),
            self.pose.y + d * mid.sin(),
            normalize_angle(self.pose.theta + turn),
        );
        turn
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_slow_turn_reported_as_zero_is_recovered_from_the_wheel_speeds() {
        // 20°/s for 2 s in 15 ms reports: 0.3° each, every report truncates to 0.
        let (right, left) = (45, -45); // (90 mm/s)/0.258 m = 0.349 rad/s = 20°/s
        let mut plain = OdometryIntegrator::new(0.258, AngleMode::Reported);
        let mut fused = OdometryIntegrator::new(0.258, AngleMode::Fused).with_wheel_accel(1e6);
        for _ in 0..133 {
            plain.update(0, 0, Some((right, left)), 0.015);
            fused.update(0, 0, Some((right, left)), 0.015);
        }
        assert_eq!(plain.pose().theta, 0.0);
        assert!((fused.pose().theta.to_degrees() - 39.9).abs() < 0.2, "{}", fused.pose().theta.to_degrees());
    }

    #[test]
    fn the_report_bounds_a_wrong_speed_estimate() {
        let mut fused = OdometryIntegrator::new(0.258, AngleMode::Fused).with_wheel_accel(1e6);
        // The wheels say 10° but the robot reports 2 (it was blocked): at most 2.999°.
        let turn = fused.update(0, 2, Some((300, -300)), 0.075);
        assert!((turn.to_degrees() - 2.999).abs() < 1e-9);
        // Without speeds the report is all there is.
        let turn = fused.update(0, -3, None, 0.015);
        assert!((turn.to_degrees() + 3.0).abs() < 1e-12);
    }

    #[test]
    fn integrates_distance_along_the_heading() {
        let mut o = OdometryIntegrator::new(0.258, AngleMode::Reported);
        o.update(0, 90, None, 0.015);
        o.update(1000, 0, None, 0.015);
        assert!(o.pose().x.abs() < 1e-9 && (o.pose().y - 1.0).abs() < 1e-9);
    }
}
