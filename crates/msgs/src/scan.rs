//! Planar laser scans.

use serde::{Deserialize, Serialize};

use crate::Pose2;

/// One sweep of a planar laser, counter-clockwise, in the laser's own frame.
///
/// A reading is valid when it lies within `[range_min, range_max]`; anything else (the
/// Hokuyo's error codes are stored as `0.0`, a "no return" as the sensor's saturation value)
/// is an invalid reading, not a distance.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LaserScan {
    /// Angle of the first reading, radians (0 = straight ahead).
    pub angle_min: f64,
    /// Angle between consecutive readings, radians.
    pub angle_increment: f64,
    /// Shortest valid range, metres.
    pub range_min: f32,
    /// Longest valid range, metres.
    pub range_max: f32,
    /// Ranges, metres.
    pub ranges: Vec<f32>,
    /// Intensities or remissions, one per range, when the sensor reports them.
    pub intensities: Option<Vec<f32>>,
    /// The robot's odometry pose at this scan, when the source log attaches one (CARMEN).
    pub odom: Option<Pose2>,
    /// The laser's pose as the source log attaches it (CARMEN's laser pose), if any.
    pub pose: Option<Pose2>,
}

impl LaserScan {
    /// Angle of reading `i`, radians.
    pub fn angle(&self, i: usize) -> f64 {
        self.angle_min + self.angle_increment * i as f64
    }

    /// Angle of the last reading, radians.
    pub fn angle_max(&self) -> f64 {
        self.angle(self.ranges.len().saturating_sub(1))
    }

    /// Whether reading `r` is a distance rather than an error or "no return".
    pub fn is_valid(&self, r: f32) -> bool {
        r.is_finite() && r >= self.range_min && r <= self.range_max
    }

    /// `(angle, range)` of every valid reading.
    pub fn valid_readings(&self) -> impl Iterator<Item = (f64, f32)> + '_ {
        self.ranges.iter().enumerate().filter(|(_, r)| self.is_valid(**r)).map(|(i, r)| (self.angle(i), *r))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angles_and_validity() {
        let scan = LaserScan {
            angle_min: -1.0,
            angle_increment: 0.5,
            range_min: 0.02,
            range_max: 5.6,
            ranges: vec![0.0, 1.0, 5.6, 7.0, f32::NAN],
            ..Default::default()
        };
        assert_eq!(scan.angle_max(), 1.0);
        let valid: Vec<_> = scan.valid_readings().collect();
        assert_eq!(valid, vec![(-0.5, 1.0), (0.0, 5.6)]);
    }
}
