//! Write → read → equal, for every format, on generated records in the precision each
//! format holds.

use proptest::prelude::*;
use rfidbot_logs::{Format, ReadOptions, WriteOptions, read_bytes, write_bytes};
use rfidbot_msgs::*;

fn time() -> impl Strategy<Value = Time> {
    (0i64..4_000_000_000_000_000_000).prop_map(Time::from_nanos)
}

fn finite() -> impl Strategy<Value = f64> {
    prop_oneof![-1e4..1e4f64, Just(0.0), Just(-0.0), any::<i16>().prop_map(f64::from)]
}

fn range() -> impl Strategy<Value = f32> {
    prop_oneof![(0.0f64..100.0).prop_map(|r| r as f32), Just(0.0), Just(81.83)]
}

fn pose() -> impl Strategy<Value = Pose2> {
    (finite(), finite(), -std::f64::consts::PI..std::f64::consts::PI)
        .prop_map(|(x, y, t)| Pose2::new(x, y, t))
}

fn epc() -> impl Strategy<Value = Epc> {
    "[0-9a-f]{1,32}".prop_map(|s| s.parse().unwrap())
}

fn tag_reads() -> impl Strategy<Value = TagReads> {
    prop::collection::vec((epc(), any::<i16>()), 0..8).prop_map(|v| TagReads {
        reads: v
            .into_iter()
            .map(|(epc, rssi_dbm)| TagRead { epc, rssi_dbm, antenna: 0, frequency_khz: None, read_count: 1 })
            .collect(),
    })
}

fn player_record() -> impl Strategy<Value = Record> {
    let scan = (
        time(),
        finite(),
        finite(),
        range(),
        prop::collection::vec((range(), 0u8..=255), 0..200),
        prop::option::of(pose()),
    )
        .prop_map(|(t, angle_min, angle_increment, range_max, readings, pose)| {
            let (ranges, intensities) = readings.into_iter().map(|(r, i)| (r, f32::from(i))).unzip();
            let scan = LaserScan {
                angle_min,
                angle_increment,
                range_min: 0.0,
                range_max,
                ranges,
                intensities: Some(intensities),
                odom: None,
                pose,
            };
            Record::new(t, topics::SCAN, Message::Scan(scan))
        });
    let odom = (time(), pose(), finite(), finite(), finite(), any::<bool>(), 0u32..3).prop_map(
        |(t, pose, vx, vy, omega, stall, index)| {
            let topic =
                if index == 0 { topics::ODOM.to_string() } else { format!("{}{index}", topics::ODOM) };
            Record::new(t, topic, Message::Odometry(Odometry { pose, vx, vy, omega, stall }))
        },
    );
    prop_oneof![scan, odom]
}

fn carmen_record() -> impl Strategy<Value = Record> {
    let flaser = (time(), prop::collection::vec(range(), 180), pose(), pose(), any::<bool>()).prop_map(
        |(t, ranges, p, o, front)| {
            let scan = LaserScan {
                angle_min: -std::f64::consts::FRAC_PI_2,
                angle_increment: std::f64::consts::PI / 180.0,
                range_min: 0.0,
                range_max: 81.83,
                ranges,
                intensities: None,
                odom: Some(o),
                pose: Some(p),
            };
            Record::new(t, if front { topics::SCAN } else { topics::REAR_SCAN }, Message::Scan(scan))
        },
    );
    let robotlaser = (
        time(),
        finite(),
        0.001f64..0.1,
        range(),
        prop::collection::vec((range(), range()), 1..50),
        any::<bool>(),
        pose(),
        pose(),
    )
        .prop_map(|(t, angle_min, angle_increment, range_max, readings, remissions, p, o)| {
            let (ranges, rem): (Vec<f32>, Vec<f32>) = readings.into_iter().unzip();
            let scan = LaserScan {
                angle_min,
                angle_increment,
                range_min: 0.0,
                range_max: range_max + 0.5,
                ranges,
                intensities: remissions.then_some(rem),
                odom: Some(o),
                pose: Some(p),
            };
            Record::new(t, topics::SCAN, Message::Scan(scan))
        });
    let odom = (time(), pose(), finite(), finite()).prop_map(|(t, pose, vx, omega)| {
        Record::new(t, topics::ODOM, Message::Odometry(Odometry { pose, vx, vy: 0.0, omega, stall: false }))
    });
    prop_oneof![flaser, robotlaser, odom]
}

fn any_record() -> impl Strategy<Value = Record> {
    let scan = (
        time(),
        finite(),
        finite(),
        range(),
        prop::collection::vec(prop_oneof![range(), Just(f32::NAN)], 0..50),
        any::<bool>(),
        prop::option::of(pose()),
        prop::option::of(pose()),
    )
        .prop_map(|(t, angle_min, angle_increment, range_max, ranges, intens, odom, pose)| {
            let intensities =
                (intens && !ranges.is_empty()).then(|| ranges.iter().map(|r| r * 2.0).collect());
            let scan = LaserScan {
                angle_min,
                angle_increment,
                range_min: 0.02,
                range_max,
                ranges,
                intensities,
                odom,
                pose,
            };
            Record::new(t, topics::SCAN, Message::Scan(scan))
        });
    let odom = (time(), pose(), finite(), finite(), finite(), any::<bool>()).prop_map(
        |(t, pose, vx, vy, omega, stall)| {
            Record::new(t, topics::ODOM, Message::Odometry(Odometry { pose, vx, vy, omega, stall }))
        },
    );
    let pose_rec = (time(), pose(), "[a-z_]{1,8}").prop_map(|(t, pose, frame_id)| {
        Record::new(t, topics::LOCALIZATION_POSE, Message::Pose(PoseStamped { frame_id, pose }))
    });
    let tf = (time(), pose()).prop_map(|(t, pose)| {
        Record::new(
            t,
            topics::TF,
            Message::Transform(Transform { parent: "odom".into(), child: "base_link".into(), pose }),
        )
    });
    let reads = (time(), tag_reads(), any::<u8>(), prop::option::of(any::<u32>()), 1u16..50).prop_map(
        |(t, mut r, antenna, f, n)| {
            for read in &mut r.reads {
                read.antenna = antenna;
                read.frequency_khz = f;
                read.read_count = n;
            }
            Record::new(t, topics::RFID_READS, Message::TagReads(r))
        },
    );
    let state = (time(), any::<[bool; 9]>(), any::<(u16, i16, i8, u16, u16)>(), 0u8..4).prop_map(
        |(t, b, (v, c, temp, ch, cap), mode)| {
            let state = RobotState {
                bumps: Bumps { left: b[0], right: b[1] },
                wheel_drops: WheelDrops { left: b[2], right: b[3], caster: b[4] },
                cliffs: Cliffs { left: b[5], front_left: b[6], front_right: b[7], right: b[8] },
                battery: Battery {
                    voltage_mv: v,
                    current_ma: c,
                    temperature_c: temp,
                    charge_mah: ch,
                    capacity_mah: cap,
                },
                oi_mode: [OiMode::Off, OiMode::Passive, OiMode::Safe, OiMode::Full][mode as usize],
            };
            Record::new(t, topics::ROBOT_STATE, Message::RobotState(state))
        },
    );
    let cmd = (time(), finite(), finite()).prop_map(|(t, linear, angular)| {
        Record::new(t, topics::CMD_VEL, Message::VelocityCommand(VelocityCommand { linear, angular }))
    });
    let image = (time(), prop::collection::vec(any::<u8>(), 0..300)).prop_map(|(t, data)| {
        Record::new(t, topics::CAMERA, Message::CameraFrame(CameraFrame { format: "jpeg".into(), data }))
    });
    let truth = (time(), prop::collection::vec((epc(), pose(), 0.0f64..2.0), 0..5)).prop_map(|(t, tags)| {
        let tags = tags
            .into_iter()
            .map(|(epc, p, z)| TagTruth { epc, x: p.x, y: p.y, z, facing: p.theta })
            .collect();
        Record::new(t, topics::GROUND_TRUTH_TAGS, Message::GroundTruthTags(GroundTruthTags { tags }))
    });
    let grid = (time(), 1u32..8, 1u32..8, 0.01f64..1.0, pose()).prop_flat_map(|(t, w, h, res, origin)| {
        prop::collection::vec(prop_oneof![Just(-1i8), 0i8..=100], (w * h) as usize).prop_map(move |data| {
            Record::new(
                t,
                topics::MAP,
                Message::Grid(OccupancyGrid { resolution: res, width: w, height: h, origin, data }),
            )
        })
    });
    let diag = (
        time(),
        "[a-z]{1,8}",
        "[a-z ]{0,20}",
        prop::collection::btree_map("[a-z_]{1,10}", any::<u64>(), 0..5),
    )
        .prop_map(|(t, device, message, counters)| {
            let d = Diagnostics { device, level: "ok".into(), message, counters };
            Record::new(t, topics::DIAGNOSTICS, Message::Diagnostics(d))
        });
    prop_oneof![scan, odom, pose_rec, tf, reads, state, cmd, image, truth, grid, diag]
}

fn round_trip(records: &[Record], format: Format) -> Vec<Record> {
    let (bytes, report) = write_bytes(records, format, &WriteOptions::default()).unwrap();
    assert_eq!(report.written, records.len(), "{:?}", report.unrepresentable);
    let log = read_bytes("generated", &bytes, format, ReadOptions::default()).unwrap();
    assert!(log.report.damage.is_none(), "{:?}", log.report.damage);
    log.records
}

/// NaN never equals itself; compare scans with NaN ranges by their bits.
fn same(a: &[Record], b: &[Record]) -> bool {
    format!("{a:?}") == format!("{b:?}")
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn player_round_trips(records in prop::collection::vec(player_record(), 0..20)) {
        prop_assert_eq!(round_trip(&records, Format::Player), records);
    }

    #[test]
    fn rfid_log_round_trips(records in prop::collection::vec((time(), tag_reads()), 0..20)) {
        let records: Vec<Record> = records.into_iter().map(|(t, r)| Record::new(t, topics::RFID_READS, Message::TagReads(r))).collect();
        prop_assert_eq!(round_trip(&records, Format::RfidLog), records);
    }

    #[test]
    fn carmen_round_trips(records in prop::collection::vec(carmen_record(), 0..12)) {
        prop_assert_eq!(round_trip(&records, Format::Carmen), records);
    }

    #[test]
    fn mcap_round_trips(records in prop::collection::vec(any_record(), 0..30)) {
        let back = round_trip(&records, Format::Mcap);
        prop_assert!(same(&back, &records), "{back:?}\n!=\n{records:?}");
    }

    #[test]
    fn tum_round_trips(poses in prop::collection::vec((time(), pose()), 0..30)) {
        let records: Vec<Record> = poses
            .into_iter()
            .map(|(t, pose)| Record::new(t, topics::LOCALIZATION_POSE, Message::Pose(PoseStamped { frame_id: "map".into(), pose })))
            .collect();
        let back = round_trip(&records, Format::Tum);
        prop_assert_eq!(back.len(), records.len());
        for (a, b) in back.iter().zip(&records) {
            let (Message::Pose(pa), Message::Pose(pb)) = (&a.message, &b.message) else { panic!() };
            prop_assert_eq!(a.time, b.time);
            prop_assert_eq!((pa.pose.x, pa.pose.y), (pb.pose.x, pb.pose.y));
            prop_assert!(normalize_angle(pa.pose.theta - pb.pose.theta).abs() < 1e-12);
        }
    }
}
