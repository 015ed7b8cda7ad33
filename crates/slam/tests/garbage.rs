//! The mapper fed garbage: readings of every kind (NaN, infinite, negative, beyond the sensor's
//! range), scans of any size and geometry, odometry that jumps or is not a number, with and
//! without the last pass. It must never panic, and its poses must stay finite.

use proptest::prelude::*;
use rfidbot_msgs::{LaserScan, Pose2, Time};
use rfidbot_slam::{Mapper, MapperOptions};

fn reading() -> impl Strategy<Value = f32> {
    prop_oneof![
        4 => (0.05f64..30.0).prop_map(|r| r as f32),
        1 => Just(f32::NAN),
        1 => Just(f32::INFINITY),
        1 => Just(-1.0f32),
        1 => Just(0.0f32),
        1 => Just(81.83f32),
        1 => proptest::num::f32::ANY,
    ]
}

fn scan() -> impl Strategy<Value = LaserScan> {
    (
        proptest::collection::vec(reading(), 0..200),
        prop_oneof![Just(-std::f64::consts::FRAC_PI_2), -4.0f64..4.0, Just(f64::NAN)],
        prop_oneof![Just(std::f64::consts::PI / 180.0), -0.1f64..0.1, Just(0.0)],
        prop_oneof![Just(25.0f32), (0.0f64..100.0).prop_map(|r| r as f32), Just(f32::NAN)],
    )
        .prop_map(|(ranges, angle_min, angle_increment, range_max)| LaserScan {
            angle_min,
            angle_increment,
            range_min: 0.02,
            range_max,
            ranges,
            ..LaserScan::default()
        })
}

fn odometry() -> impl Strategy<Value = (f64, f64, f64)> {
    prop_oneof![
        8 => (-0.3f64..0.3, -0.1f64..0.1, -0.5f64..0.5),
        1 => (-1e6f64..1e6, -1e6f64..1e6, -100.0f64..100.0),
        1 => Just((f64::NAN, 0.0, f64::INFINITY)),
    ]
}

/// A room 6 × 4 m seen from the middle, so that some scans match.
fn room_scan() -> LaserScan {
    let n = 181;
    let ranges = (0..n)
        .map(|i| {
            let a = -std::f64::consts::FRAC_PI_2 + i as f64 * std::f64::consts::PI / 180.0;
            let (c, s) = (a.cos(), a.sin());
            let tx = if c.abs() > 1e-9 { 3.0 / c.abs() } else { f64::INFINITY };
            let ty = if s.abs() > 1e-9 { 2.0 / s.abs() } else { f64::INFINITY };
            tx.min(ty) as f32
        })
        .collect();
    LaserScan {
        angle_min: -std::f64::consts::FRAC_PI_2,
        angle_increment: std::f64::consts::PI / 180.0,
        range_min: 0.02,
        range_max: 25.0,
        ranges,
        ..LaserScan::default()
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn garbage_scans_and_odometry_never_panic(
        steps in proptest::collection::vec((odometry(), prop_oneof![3 => Just(None), 1 => scan().prop_map(Some)]), 1..60),
        polish in any::<bool>(),
    ) {
        let options = MapperOptions { loop_min_gap: 5, loop_min_travel: 0.5, polish, ..MapperOptions::default() };
        let mut mapper = Mapper::new(options);
        let mut odom = Pose2::default();
        for (i, ((dx, dy, dt), scan)) in steps.iter().enumerate() {
            odom = odom.compose(&Pose2::new(*dx, *dy, *dt));
            let scan = scan.clone().unwrap_or_else(room_scan);
            mapper.add(Time::from_secs_f64(i as f64 * 0.2), odom, &scan);
        }
        mapper.finish();
        prop_assert_eq!(mapper.nodes().len(), mapper.stats().scans);
        for n in mapper.nodes() {
            prop_assert!(n.pose.x.is_finite() && n.pose.y.is_finite() && n.pose.theta.is_finite(), "{:?}", n.pose);
        }
    }
}
