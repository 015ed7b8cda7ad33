//! The robot's body: a differential drive like the iRobot Create's, that stops against walls.

use rfidbot_msgs::{Bumps, Pose2, VelocityCommand};

use crate::scene::Scene;

/// The base's geometry and limits.
#[derive(Clone, Debug, PartialEq)]
pub struct BodyConfig {
    /// Distance between the wheels, metres (Create: 0.258).
    pub wheel_base: f64,
    /// Body radius, metres (Create: about 0.17).
    pub radius: f64,
    /// Fastest wheel speed, m/s (Create: 0.5).
    pub max_wheel_speed: f64,
    /// Wheel acceleration limit, m/s².
    pub max_wheel_accel: f64,
}

impl Default for BodyConfig {
    fn default() -> Self {
        BodyConfig { wheel_base: 0.258, radius: 0.17, max_wheel_speed: 0.5, max_wheel_accel: 1.0 }
    }
}

/// What one step of the body did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Motion {
    /// How far the left wheel rolled, metres.
    pub left: f64,
    /// How far the right wheel rolled, metres.
    pub right: f64,
    /// Whether the bumper is pressed.
    pub bumps: Bumps,
}

/// The true state of the base.
#[derive(Clone, Debug)]
pub struct Body {
    config: BodyConfig,
    pose: Pose2,
    left_speed: f64,
    right_speed: f64,
}

impl Body {
    /// A body at rest at `pose`.
    pub fn new(config: BodyConfig, pose: Pose2) -> Body {
        Body { config, pose, left_speed: 0.0, right_speed: 0.0 }
    }

    /// The true pose.
    pub fn pose(&self) -> Pose2 {
        self.pose
    }

    /// Its geometry.
    pub fn config(&self) -> &BodyConfig {
        &self.config
    }

    /// Wheel speeds for a velocity command, each clamped to the wheels' limit (Drive Direct).
    pub fn wheel_speeds(&self, cmd: VelocityCommand) -> (f64, f64) {
        let half = self.config.wheel_base / 2.0;
        let max = self.config.max_wheel_speed;
        (
            (cmd.linear - cmd.angular * half).clamp(-max, max),
            (cmd.linear + cmd.angular * half).clamp(-max, max),
        )
    }

    /// Moves for `dt` seconds towards the commanded velocity. Blocked by an obstacle, the body
    /// stays where it is, its wheels stop and the bumper on that side reports.
    pub fn step(&mut self, cmd: VelocityCommand, dt: f64, scene: &Scene) -> Motion {
        let (want_l, want_r) = self.wheel_speeds(cmd);
        let dv = self.config.max_wheel_accel * dt;
        self.left_speed += (want_l - self.left_speed).clamp(-dv, dv);
        self.right_speed += (want_r - self.right_speed).clamp(-dv, dv);
        let (dl, dr) = (self.left_speed * dt, self.right_speed * dt);
        let next = advance(self.pose, dl, dr, self.config.wheel_base);
        let contact = scene.contact([next.x, next.y], self.config.radius);
        match contact {
            // Moving away from the contact is allowed (backing off a wall).
            Some(dir)
                if moves_towards(self.pose, next, dir)
                    || scene.contact([self.pose.x, self.pose.y], self.config.radius).is_none() =>
            {
                self.left_speed = 0.0;
                self.right_speed = 0.0;
                let bearing = rfidbot_msgs::normalize_angle(dir - self.pose.theta);
                let bumps = if bearing.abs() > std::f64::consts::FRAC_PI_2 {
                    Bumps::default()
                } else {
                    Bumps { left: bearing > -0.3, right: bearing < 0.3 }
                };
                Motion { left: 0.0, right: 0.0, bumps }
            }
            _ => {
                self.pose = next;
                Motion { left: dl, right: dr, bumps: Bumps::default() }
            }
        }
    }
}

fn moves_towards(from: Pose2, to: Pose2, dir: f64) -> bool {
    let (dx, dy) = (to.x - from.x, to.y - from.y);
    dx * dir.cos() + dy * dir.sin() > 0.0
}

/// The pose after the wheels roll `dl` and `dr` metres (exact arc).
pub fn advance(pose: Pose2, dl: f64, dr: f64, wheel_base: f64) -> Pose2 {
    let d = (dl + dr) / 2.0;
    let dtheta = (dr - dl) / wheel_base;
    let mid = pose.theta + dtheta / 2.0;
    // Chord length of the arc: d · sinc(dθ/2).
    let chord = if dtheta.abs() < 1e-9 { d } else { d * (dtheta / 2.0).sin() / (dtheta / 2.0) };
    Pose2::new(
        pose.x + chord * mid.cos(),
        pose.y + chord * mid.sin(),
        rfidbot_msgs::normalize_angle(pose.theta + dtheta),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::World;

    #[test]
    fn drives_straight_and_turns_on_the_spot() {
        let p = advance(Pose2::default(), 1.0, 1.0, 0.258);
        assert!((p.x - 1.0).abs() < 1e-12 && p.y.abs() < 1e-12);
        let quarter = std::f64::consts::FRAC_PI_2 * 0.129;
        let p = advance(Pose2::default(), -quarter, quarter, 0.258);
        assert!((p.theta - std::f64::consts::FRAC_PI_2).abs() < 1e-12 && p.x.abs() < 1e-12);
        // A quarter circle of radius 1 ends at (1, 1).
        let r = 1.0;
        let arc = std::f64::consts::FRAC_PI_2;
        let p = advance(Pose2::default(), arc * (r - 0.129), arc * (r + 0.129), 0.258);
        assert!((p.x - 1.0).abs() < 1e-9 && (p.y - 1.0).abs() < 1e-9, "{p:?}");
    }

    #[test]
    fn clamps_wheels_and_stops_at_a_wall() {
        let world = World::parse("t", "[[wall]]\npoints = [[1, -2], [1, 2]]\n", None).unwrap();
        let scene = Scene::new(&world);
        let mut body = Body::new(BodyConfig::default(), Pose2::default());
        assert_eq!(body.wheel_speeds(VelocityCommand { linear: 1.0, angular: 0.0 }), (0.5, 0.5));
        let mut bumped = None;
        for i in 0..400 {
            let m = body.step(VelocityCommand { linear: 0.5, angular: 0.0 }, 0.015, &scene);
            if m.bumps.left || m.bumps.right {
                bumped = Some((i, m));
                break;
            }
        }
        let (_, m) = bumped.expect("the wall stops the robot");
        assert!(m.bumps.left && m.bumps.right);
        assert!(body.pose().x < 1.0 - 0.05 - 0.17 + 1e-9 && body.pose().x > 0.7, "{:?}", body.pose());
        // Backing off is allowed.
        let before = body.pose().x;
        for _ in 0..20 {
            body.step(VelocityCommand { linear: -0.2, angular: 0.0 }, 0.015, &scene);
        }
        assert!(body.pose().x < before);
    }
}
