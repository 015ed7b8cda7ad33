//! Planar poses and transforms as plain numbers (no geometry library in logged types).

use serde::{Deserialize, Serialize};

/// A pose in the plane: position in metres, heading in radians (counter-clockwise from +x).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose2 {
    /// Metres.
    pub x: f64,
    /// Metres.
    pub y: f64,
    /// Radians, counter-clockwise.
    pub theta: f64,
}

impl Pose2 {
    /// A pose from its parts.
    pub const fn new(x: f64, y: f64, theta: f64) -> Self {
        Pose2 { x, y, theta }
    }

    /// `self ∘ other`: `other` (expressed in this pose's frame) expressed in the parent frame.
    pub fn compose(&self, other: &Pose2) -> Pose2 {
        let (s, c) = self.theta.sin_cos();
        Pose2 {
            x: self.x + c * other.x - s * other.y,
            y: self.y + s * other.x + c * other.y,
            theta: normalize_angle(self.theta + other.theta),
        }
    }

    /// The inverse transform.
    pub fn inverse(&self) -> Pose2 {
        let (s, c) = self.theta.sin_cos();
        Pose2 { x: -c * self.x - s * self.y, y: s * self.x - c * self.y, theta: normalize_angle(-self.theta) }
    }

    /// `other` expressed in this pose's frame (`self⁻¹ ∘ other`).
    pub fn between(&self, other: &Pose2) -> Pose2 {
        self.inverse().compose(other)
    }

    /// Quaternion `(qx, qy, qz, qw)` of the heading about +z.
    pub fn quaternion(&self) -> [f64; 4] {
        let (s, c) = (self.theta / 2.0).sin_cos();
        [0.0, 0.0, s, c]
    }

    /// Heading (yaw, radians) of a quaternion `(qx, qy, qz, qw)`.
    pub fn yaw_of_quaternion([x, y, z, w]: [f64; 4]) -> f64 {
        (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
    }
}

/// Wraps an angle into (−π, π].
pub fn normalize_angle(angle: f64) -> f64 {
    let mut a = angle % std::f64::consts::TAU;
    if a <= -std::f64::consts::PI {
        a += std::f64::consts::TAU;
    } else if a > std::f64::consts::PI {
        a -= std::f64::consts::TAU;
    }
    a
}

/// A pose in a named frame (`/localization/pose`, `/ground_truth/pose`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PoseStamped {
    /// The frame the pose is expressed in, e.g. `map`.
    pub frame_id: String,
    /// The robot's pose in that frame.
    pub pose: Pose2,
}

/// A transform between two frames (`/tf`): `child` expressed in `parent`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    /// The parent frame, e.g. `odom`.
    pub parent: String,
    /// The child frame, e.g. `base_link`.
    pub child: String,
    /// The child frame's origin and heading in the parent frame.
    pub pose: Pose2,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &Pose2, b: &Pose2) -> bool {
        (a.x - b.x).abs() < 1e-12
            && (a.y - b.y).abs() < 1e-12
            && normalize_angle(a.theta - b.theta).abs() < 1e-12
    }

    #[test]
    fn compose_then_between_is_identity() {
        let a = Pose2::new(1.0, 2.0, 0.7);
        let b = Pose2::new(-0.5, 0.25, -2.9);
        assert!(close(&a.between(&a.compose(&b)), &b));
        assert!(close(&a.compose(&a.inverse()), &Pose2::default()));
    }

    #[test]
    fn compose_rotates_the_offset() {
        let robot = Pose2::new(1.0, 1.0, std::f64::consts::FRAC_PI_2);
        let laser = robot.compose(&Pose2::new(0.13, 0.0, 0.0));
        assert!(close(&laser, &Pose2::new(1.0, 1.13, std::f64::consts::FRAC_PI_2)));
    }

    #[test]
    fn quaternion_round_trips_yaw() {
        for theta in [-3.1, -1.0, 0.0, 0.5, 3.0] {
            let q = Pose2::new(0.0, 0.0, theta).quaternion();
            assert!((Pose2::yaw_of_quaternion(q) - theta).abs() < 1e-12);
        }
    }

    #[test]
    fn normalizes_into_half_open_range() {
        use std::f64::consts::PI;
        assert!((normalize_angle(3.0 * PI) - PI).abs() < 1e-12);
        assert!((normalize_angle(-PI) - PI).abs() < 1e-12);
        assert!((normalize_angle(0.25 - 4.0 * PI) - 0.25).abs() < 1e-12);
    }
}
