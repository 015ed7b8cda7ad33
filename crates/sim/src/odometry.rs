//! Wheel odometry that drifts as a real Create's does.
//!
//! Each step's true wheel travel becomes a measured travel `d` and turn `dθ`:
//!
//! * `d_measured = d · (1 + scale_error) + N(0, σ_d²)`, `σ_d = trans_noise · √|d|`
//! * `dθ_measured = dθ · (1 + turn_scale_error) + turn_bias · |d| + N(0, σ_θ²)`,
//!   `σ_θ = rot_noise · √|dθ| + rot_noise_per_metre · √|d|`
//!
//! so a systematic scale error stretches distances, a turn-scale error makes every corner a
//! little more or less than it was, a bias bends straight lines, and noise grows with motion.
//! The defaults bend a 50 m loop by several degrees a lap.

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use rfidbot_msgs::Pose2;

use crate::body::Motion;

/// Drift parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct OdometryConfig {
    /// Measured distance over true distance, minus one.
    pub scale_error: f64,
    /// Measured turn over true turn, minus one.
    pub turn_scale_error: f64,
    /// Heading drift per metre driven, rad/m.
    pub turn_bias: f64,
    /// Distance noise, m per √m.
    pub trans_noise: f64,
    /// Turn noise, rad per √rad.
    pub rot_noise: f64,
    /// Turn noise from driving, rad per √m.
    pub rot_noise_per_metre: f64,
}

impl Default for OdometryConfig {
    fn default() -> Self {
        OdometryConfig {
            scale_error: 0.01,
            turn_scale_error: -0.02,
            turn_bias: 0.004,
            trans_noise: 0.01,
            rot_noise: 0.02,
            rot_noise_per_metre: 0.004,
        }
    }
}

impl OdometryConfig {
    /// No drift and no noise: the wheels' true motion.
    pub fn perfect() -> Self {
        OdometryConfig {
            scale_error: 0.0,
            turn_scale_error: 0.0,
            turn_bias: 0.0,
            trans_noise: 0.0,
            rot_noise: 0.0,
            rot_noise_per_metre: 0.0,
        }
    }

    /// Every error and noise term times `factor`: 0 is [`perfect`](Self::perfect), 2 drifts
    /// twice as much (a worse robot's wheels). The random draws stay the same, so with one
    /// seed the errors scale by the factor.
    pub fn scaled(&self, factor: f64) -> Self {
        OdometryConfig {
            scale_error: self.scale_error * factor,
            turn_scale_error: self.turn_scale_error * factor,
            turn_bias: self.turn_bias * factor,
            trans_noise: self.trans_noise * factor,
            rot_noise: self.rot_noise * factor,
            rot_noise_per_metre: self.rot_noise_per_metre * factor,
        }
    }
}

/// One step's measured motion: what the Create reports as distance and angle.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Increment {
    /// Distance travelled, metres.
    pub distance: f64,
    /// Turn, radians, counter-clockwise.
    pub angle: f64,
}

impl OdometryConfig {
    /// The measured increment of one step of true wheel motion.
    pub fn measure(&self, motion: &Motion, wheel_base: f64, rng: &mut impl Rng) -> Increment {
        let d = (motion.left + motion.right) / 2.0;
        let dtheta = (motion.right - motion.left) / wheel_base;
        if d == 0.0 && dtheta == 0.0 {
            return Increment::default();
        }
        let n1: f64 = StandardNormal.sample(rng);
        let n2: f64 = StandardNormal.sample(rng);
        let distance = d * (1.0 + self.scale_error) + n1 * self.trans_noise * d.abs().sqrt();
        let angle = dtheta * (1.0 + self.turn_scale_error)
            + self.turn_bias * d.abs()
            + n2 * (self.rot_noise * dtheta.abs().sqrt() + self.rot_noise_per_metre * d.abs().sqrt());
        Increment { distance, angle }
    }
}

/// Integrates increments into a pose (midpoint rule), as an odometry driver does.
pub fn integrate(pose: Pose2, inc: Increment) -> Pose2 {
    let mid = pose.theta + inc.angle / 2.0;
    Pose2::new(
        pose.x + inc.distance * mid.cos(),
        pose.y + inc.distance * mid.sin(),
        rfidbot_msgs::normalize_angle(pose.theta + inc.angle),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn drift_statistics_match_the_configuration() {
        let cfg = OdometryConfig::default();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        // 10 000 straight steps of 1 cm: 100 m.
        let step = Motion { left: 0.01, right: 0.01, ..Default::default() };
        let (mut dist, mut turn) = (0.0, 0.0);
        let n = 10_000;
        for _ in 0..n {
            let inc = cfg.measure(&step, 0.258, &mut rng);
            dist += inc.distance;
            turn += inc.angle;
        }
        // Mean: scale error and bias; spread: σ·√(n·|d|) summed over steps.
        let sd_dist = cfg.trans_noise * (n as f64 * 0.01).sqrt();
        assert!((dist - 100.0 * (1.0 + cfg.scale_error)).abs() < 4.0 * sd_dist, "{dist}");
        let sd_turn = cfg.rot_noise_per_metre * (n as f64 * 0.01).sqrt();
        assert!((turn - cfg.turn_bias * 100.0).abs() < 4.0 * sd_turn, "{turn}");
        // Turning on the spot: a full turn measures (1 + turn_scale_error) turns.
        let spin = Motion { left: -0.001, right: 0.001, ..Default::default() };
        let per_step = 0.002 / 0.258;
        let steps = (std::f64::consts::TAU / per_step).round() as usize;
        let total: f64 = (0..steps).map(|_| cfg.measure(&spin, 0.258, &mut rng).angle).sum();
        let sd = cfg.rot_noise * (steps as f64 * per_step).sqrt();
        let expected = steps as f64 * per_step * (1.0 + cfg.turn_scale_error);
        assert!((total - expected).abs() < 4.0 * sd, "{total} vs {expected}");
    }

    #[test]
    fn scaled_drift_scales_every_error_with_the_same_draws() {
        let cfg = OdometryConfig::default();
        assert_eq!(cfg.scaled(0.0), OdometryConfig::perfect());
        assert_eq!(cfg.scaled(1.0), cfg);
        // The same seed, a mixed motion: the measured error of each step doubles.
        let step = Motion { left: 0.008, right: 0.012, ..Default::default() };
        let (mut a, mut b) =
            (rand_chacha::ChaCha8Rng::seed_from_u64(5), rand_chacha::ChaCha8Rng::seed_from_u64(5));
        let truth =
            OdometryConfig::perfect().measure(&step, 0.258, &mut rand_chacha::ChaCha8Rng::seed_from_u64(0));
        for _ in 0..100 {
            let one = cfg.measure(&step, 0.258, &mut a);
            let two = cfg.scaled(2.0).measure(&step, 0.258, &mut b);
            assert!((two.distance - truth.distance - 2.0 * (one.distance - truth.distance)).abs() < 1e-12);
            assert!((two.angle - truth.angle - 2.0 * (one.angle - truth.angle)).abs() < 1e-12);
            assert!((one.angle - truth.angle).abs() > 1e-6, "the default drifts");
        }
    }

    #[test]
    fn no_motion_no_drift() {
        let cfg = OdometryConfig::default();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        assert_eq!(cfg.measure(&Motion::default(), 0.258, &mut rng), Increment::default());
    }

    #[test]
    fn integrates_a_straight_line() {
        let p = integrate(
            Pose2::new(1.0, 1.0, std::f64::consts::FRAC_PI_2),
            Increment { distance: 2.0, angle: 0.0 },
        );
        assert!((p.x - 1.0).abs() < 1e-12 && (p.y - 3.0).abs() < 1e-12);
    }
}
