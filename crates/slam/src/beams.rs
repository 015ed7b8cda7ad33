//! Where a scan's readings lie: each beam's direction worked out once for all the scans laid
//! out alike (a log's scans all are), not a sine and a cosine for every reading of every scan.

use std::borrow::Cow;

use rfidbot_msgs::{LaserScan, Pose2};

/// How a scan's beams are laid out: the first one's angle and the step between them (their
/// bits), and their count.
pub(crate) type Layout = (u64, u64, usize);

/// `scan`'s [`Layout`].
pub(crate) fn layout(scan: &LaserScan) -> Layout {
    (scan.angle_min.to_bits(), scan.angle_increment.to_bits(), scan.ranges.len())
}

/// The cosine and sine of the angle of each beam of scans laid out alike.
#[derive(Clone, Debug, Default)]
pub(crate) struct BeamDirections {
    layout: Layout,
    directions: Vec<[f64; 2]>,
}

impl BeamDirections {
    /// The directions of `scan`'s beams.
    pub fn of(scan: &LaserScan) -> BeamDirections {
        let directions = (0..scan.ranges.len())
            .map(|i| {
                let a = scan.angle(i);
                [a.cos(), a.sin()]
            })
            .collect();
        BeamDirections { layout: layout(scan), directions }
    }

    /// Whether `scan`'s beams are these.
    pub fn fits(&self, scan: &LaserScan) -> bool {
        self.layout == layout(scan)
    }

    /// Beam by beam.
    pub fn directions(&self) -> &[[f64; 2]] {
        &self.directions
    }

    /// `scan`'s beam directions: these when they fit it, worked out otherwise.
    pub fn of_scan(&self, scan: &LaserScan) -> Cow<'_, [[f64; 2]]> {
        if self.fits(scan) {
            Cow::Borrowed(&self.directions)
        } else {
            Cow::Owned(BeamDirections::of(scan).directions)
        }
    }
}

/// A laser's pose (on the robot, or in the world), its sine and cosine worked out once.
#[derive(Clone, Copy, Debug)]
pub(crate) struct LaserFrame {
    x: f64,
    y: f64,
    sin: f64,
    cos: f64,
}

impl LaserFrame {
    /// The frame of a laser at `laser`.
    pub fn new(laser: &Pose2) -> LaserFrame {
        let (sin, cos) = laser.theta.sin_cos();
        LaserFrame { x: laser.x, y: laser.y, sin, cos }
    }

    /// The point `range` metres along the beam of direction `[cos, sin]`, in the frame the
    /// laser's pose is in: exactly where
    /// `laser.compose(&Pose2::new(range * cos, range * sin, 0.0))` puts it.
    #[inline]
    pub fn point(&self, range: f64, [cos, sin]: [f64; 2]) -> [f64; 2] {
        let (x, y) = (range * cos, range * sin);
        [self.x + self.cos * x - self.sin * y, self.y + self.sin * x + self.cos * y]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn scan(angle_min: f64, angle_increment: f64, n: usize) -> LaserScan {
        LaserScan { angle_min, angle_increment, ranges: vec![1.0; n], ..Default::default() }
    }

    proptest! {
        /// The point is the composed pose's, bit for bit, as are the directions each beam's.
        #[test]
        fn points_are_where_the_pose_composition_puts_them(
            (x, y, theta) in (-5.0f64..5.0, -5.0f64..5.0, -4.0f64..4.0),
            (angle_min, angle_increment) in (-3.2f64..0.0, 0.0001f64..0.05),
            n in 1usize..800,
            range in 0.0f64..80.0,
        ) {
            let laser = Pose2::new(x, y, theta);
            let s = scan(angle_min, angle_increment, n);
            let directions = BeamDirections::of(&s);
            prop_assert!(directions.fits(&s));
            let frame = LaserFrame::new(&laser);
            for i in [0, n / 2, n - 1] {
                let a = s.angle(i);
                let q = laser.compose(&Pose2::new(range * a.cos(), range * a.sin(), 0.0));
                let p = frame.point(range, directions.of_scan(&s)[i]);
                prop_assert_eq!((p[0].to_bits(), p[1].to_bits()), (q.x.to_bits(), q.y.to_bits()));
            }
        }
    }

    #[test]
    fn a_scan_laid_out_otherwise_gets_its_own_directions() {
        let directions = BeamDirections::of(&scan(-1.0, 0.01, 100));
        for other in [scan(-1.0, 0.01, 101), scan(-1.1, 0.01, 100), scan(-1.0, 0.02, 100)] {
            assert!(!directions.fits(&other));
            let own = directions.of_scan(&other);
            assert!(matches!(own, Cow::Owned(_)));
            assert_eq!(own.len(), other.ranges.len());
            assert_eq!(own[1], [other.angle(1).cos(), other.angle(1).sin()]);
        }
        assert!(matches!(directions.of_scan(&scan(-1.0, 0.01, 100)), Cow::Borrowed(_)));
    }
}
