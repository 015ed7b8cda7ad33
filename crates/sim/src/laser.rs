//! The Hokuyo URG-04LX as the simulator sees it: 682 steps from step 44 to 725 (AFRT 384,
//! ARES 1024, counter-clockwise), 20–5600 mm, one scan every 100 ms, mounted 0.13 m ahead of the
//! robot's centre.
//!
//! Noise follows the data sheet's accuracy (±10 mm under 1 m, ±1 % beyond), taken as two
//! standard deviations. A reading with no surface within range is the error code 0 ("no object
//! within range"); a grazing surface (beyond `grazing_deg` from the normal) returns nothing
//! half of the time (error code 7). Readings are whole millimetres, as the sensor reports them.
//!
//! [`LaserConfig::sick_lms200`] is the other scanner of the 2000s' building logs (the Intel lab's,
//! Freiburg's): 181 beams over 180°, 80 m, 5 scans a second, ±1 cm.

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use rfidbot_msgs::{LaserScan, Pose2};

use crate::scene::Scene;

/// The scanner's geometry and behaviour.
#[derive(Clone, Debug, PartialEq)]
pub struct LaserConfig {
    /// First measured step.
    pub first_step: u32,
    /// Last measured step.
    pub last_step: u32,
    /// The step pointing straight ahead.
    pub front_step: u32,
    /// Steps per full turn.
    pub steps_per_turn: u32,
    /// Shortest valid range, mm.
    pub min_mm: u32,
    /// Longest valid range, mm.
    pub max_mm: u32,
    /// Seconds per scan.
    pub period_s: f64,
    /// The laser's pose on the robot.
    pub mount: Pose2,
    /// Range noise: the standard deviation is the larger of this (metres) ...
    pub sigma_m: f64,
    /// ... and this fraction of the range.
    pub sigma_per_m: f64,
    /// Beyond this angle of incidence, returns drop out half of the time, degrees.
    pub grazing_deg: f64,
}

impl Default for LaserConfig {
    fn default() -> Self {
        LaserConfig {
            first_step: 44,
            last_step: 725,
            front_step: 384,
            steps_per_turn: 1024,
            min_mm: 20,
            max_mm: 5600,
            period_s: 0.1,
            mount: Pose2::new(0.13, 0.0, 0.0),
            sigma_m: 0.005,
            sigma_per_m: 0.005,
            grazing_deg: 82.0,
        }
    }
}

impl LaserConfig {
    /// A SICK LMS 200 as the Intel and Freiburg logs were recorded with it: 181 beams at 1°
    /// from −90° to +90°, 80 m (the 8/80 m mode), one scan every 200 ms, ±1 cm (one standard
    /// deviation), mounted where the URG is.
    pub fn sick_lms200() -> LaserConfig {
        LaserConfig {
            first_step: 90,
            last_step: 270,
            front_step: 180,
            steps_per_turn: 360,
            min_mm: 10,
            max_mm: 80_000,
            period_s: 0.2,
            sigma_m: 0.01,
            sigma_per_m: 0.0,
            ..LaserConfig::default()
        }
    }
}

/// Error code for "nothing within range".
pub const NO_RETURN: u32 = 0;
/// Error code for a return lost at a grazing angle.
pub const GRAZING: u32 = 7;

impl LaserConfig {
    /// Measured steps per scan.
    pub fn steps(&self) -> usize {
        (self.last_step - self.first_step + 1) as usize
    }

    /// Angle of a step in the laser frame, radians.
    pub fn angle_of_step(&self, step: u32) -> f64 {
        (f64::from(step) - f64::from(self.front_step)) * std::f64::consts::TAU
            / f64::from(self.steps_per_turn)
    }

    /// One scan's readings (mm, with error codes) from the robot at `robot` (true pose).
    pub fn scan_mm(&self, scene: &Scene, robot: Pose2, rng: &mut impl Rng) -> Vec<u32> {
        let origin = robot.compose(&self.mount);
        let max_m = f64::from(self.max_mm) / 1000.0;
        (self.first_step..=self.last_step)
            .map(|step| {
                let angle = origin.theta + self.angle_of_step(step);
                let Some(hit) = scene.cast([origin.x, origin.y], angle, max_m + 0.05) else {
                    return NO_RETURN;
                };
                if hit.incidence.to_degrees() > self.grazing_deg && rng.random::<bool>() {
                    return GRAZING;
                }
                let sigma = self.sigma_m.max(self.sigma_per_m * hit.range);
                let z: f64 = StandardNormal.sample(rng);
                let mm = ((hit.range + sigma * z) * 1000.0).round();
                if mm > f64::from(self.max_mm) { NO_RETURN } else { mm.max(f64::from(self.min_mm)) as u32 }
            })
            .collect()
    }

    /// The scan message for readings in mm: error codes stay as ranges below `range_min`.
    pub fn message(&self, mm: &[u32]) -> LaserScan {
        LaserScan {
            angle_min: self.angle_of_step(self.first_step),
            angle_increment: std::f64::consts::TAU / f64::from(self.steps_per_turn),
            range_min: self.min_mm as f32 / 1000.0,
            range_max: self.max_mm as f32 / 1000.0,
            ranges: mm.iter().map(|&v| v as f32 / 1000.0).collect(),
            intensities: None,
            odom: None,
            pose: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::World;
    use rand::SeedableRng;

    #[test]
    fn the_sick_sweeps_half_a_turn_in_degrees() {
        let l = LaserConfig::sick_lms200();
        assert_eq!(l.steps(), 181);
        assert!((l.angle_of_step(90).to_degrees() + 90.0).abs() < 1e-9);
        assert!((l.angle_of_step(270).to_degrees() - 90.0).abs() < 1e-9);
        let m = l.message(&vec![1000; 181]);
        assert!((m.angle_increment.to_degrees() - 1.0).abs() < 1e-12 && m.range_max == 80.0);
    }

    #[test]
    fn geometry_is_the_urg_04lx() {
        let l = LaserConfig::default();
        assert_eq!(l.steps(), 682);
        assert!((l.angle_of_step(44).to_degrees() + 119.53125).abs() < 1e-9);
        assert!((l.angle_of_step(725).to_degrees() - 119.8828125).abs() < 1e-9);
        assert_eq!(l.angle_of_step(384), 0.0);
    }

    #[test]
    fn ranges_match_hand_computed_geometry() {
        // A wall 2 m ahead of the laser (face at x = 2.13 + 0.13 - ... see below).
        let w = World::parse("t", "[[wall]]\nthickness = 0.1\npoints = [[2.18, -10], [2.18, 10]]\n", None)
            .unwrap();
        let scene = Scene::new(&w);
        let l = LaserConfig::default();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mm = l.scan_mm(&scene, Pose2::default(), &mut rng);
        // The laser sits at x = 0.13; the wall's face at x = 2.13: 2.000 m straight ahead.
        let ahead = mm[(384 - 44) as usize];
        assert!((ahead as i64 - 2000).abs() <= 40, "{ahead}");
        // At 60° the range is 2 / cos 60° = 4 m.
        let step60 = 384 + (60.0f64 / 360.0 * 1024.0).round() as u32;
        let expected = 2000.0 / l.angle_of_step(step60).cos();
        let got = f64::from(mm[(step60 - 44) as usize]);
        assert!((got - expected).abs() < 4.0 * 0.005 * expected + 1.0, "{got} vs {expected}");
        // Behind the robot nothing is in range.
        assert_eq!(mm[0], NO_RETURN);
        let msg = l.message(&mm);
        assert_eq!(msg.ranges.len(), 682);
        assert!(!msg.is_valid(msg.ranges[0]));
        assert!(msg.is_valid(msg.ranges[340]));
    }

    #[test]
    fn noise_is_one_percent_far_and_a_centimetre_near() {
        let l = LaserConfig::default();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        for (wall_x, range, sigma) in [(0.78, 0.6, 0.005), (4.18, 4.0, 0.02)] {
            let w =
                World::parse("t", &format!("[[wall]]\npoints = [[{wall_x}, -10], [{wall_x}, 10]]\n"), None)
                    .unwrap();
            let scene = Scene::new(&w);
            let samples: Vec<f64> = (0..400)
                .map(|_| f64::from(l.scan_mm(&scene, Pose2::default(), &mut rng)[340]) / 1000.0)
                .collect();
            let mean = samples.iter().sum::<f64>() / samples.len() as f64;
            let sd = (samples.iter().map(|s| (s - mean).powi(2)).sum::<f64>() / samples.len() as f64).sqrt();
            assert!((mean - range).abs() < 0.004, "{mean}");
            assert!((sd - sigma).abs() < 0.3 * sigma, "sd {sd} for σ {sigma}");
        }
    }
}
