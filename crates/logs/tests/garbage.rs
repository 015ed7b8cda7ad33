//! Random bytes and truncations into every reader: errors or partial logs, never panics.

use proptest::prelude::*;
use rfidbot_logs::{Format, ReadOptions, WriteOptions, read_bytes, write_bytes};
use rfidbot_msgs::{LaserScan, Message, Odometry, Pose2, Record, TagRead, TagReads, Time, topics};

fn sample_records() -> Vec<Record> {
    let mut out = Vec::new();
    for i in 0..20i64 {
        let t = Time::from_nanos(1_245_349_397_000_000_000 + i * 100_000_000);
        let scan = LaserScan {
            angle_min: -std::f64::consts::FRAC_PI_2,
            angle_increment: std::f64::consts::PI / 180.0,
            range_min: 0.0,
            range_max: 81.83,
            ranges: (0..180).map(|k| 1.0 + k as f32 * 0.01).collect(),
            intensities: None,
            odom: Some(Pose2::new(i as f64 * 0.1, 0.0, 0.0)),
            pose: Some(Pose2::new(i as f64 * 0.1, 0.0, 0.0)),
        };
        out.push(Record::new(t, topics::SCAN, Message::Scan(scan)));
        let odom = Odometry { pose: Pose2::new(i as f64 * 0.1, 0.0, 0.01 * i as f64), ..Default::default() };
        out.push(Record::new(t, topics::ODOM, Message::Odometry(odom)));
        let read = TagRead {
            epc: "300833b2ddd9014000000001".parse().unwrap(),
            rssi_dbm: -60,
            antenna: 1,
            frequency_khz: Some(915_250),
            read_count: 2,
        };
        out.push(Record::new(t, topics::RFID_READS, Message::TagReads(TagReads { reads: vec![read] })));
    }
    out
}

fn valid_file(format: Format) -> Vec<u8> {
    write_bytes(&sample_records(), format, &WriteOptions::default()).unwrap().0
}

#[test]
fn every_truncation_reads_a_prefix_or_fails_cleanly() {
    for format in Format::ALL {
        let bytes = valid_file(format);
        let full = read_bytes("full", &bytes, format, ReadOptions::default()).unwrap().records;
        assert!(!full.is_empty(), "{format}");
        for len in (0..bytes.len()).step_by(97) {
            match read_bytes("cut", &bytes[..len], format, ReadOptions::default()) {
                Ok(log) => {
                    // A text line without its line end is read but flagged: its last field
                    // may be cut.
                    let sure = if format != Format::Mcap && log.report.damage.is_some() {
                        log.records.len().saturating_sub(1)
                    } else {
                        log.records.len()
                    };
                    assert_eq!(log.records[..sure], full[..sure], "{format} cut at {len}");
                    assert!(
                        len == 0
                            || log.report.damage.is_some()
                            || log.records.len() == full.len()
                            || format == Format::Mcap
                    );
                }
                Err(e) => assert!(format == Format::Mcap && len < 8, "{format} cut at {len}: {e}"),
            }
        }
    }
}

#[test]
fn gzipped_text_cut_short_reads_up_to_the_damage() {
    use std::io::Write;
    let text = valid_file(Format::Carmen);
    let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    enc.write_all(&text).unwrap();
    let gz = enc.finish().unwrap();
    let whole = read_bytes("x.gz", &gz, Format::Carmen, ReadOptions::default()).unwrap();
    assert_eq!(whole.records.len(), 60 - 20);
    let cut = read_bytes("x.gz", &gz[..gz.len() / 2], Format::Carmen, ReadOptions::default()).unwrap();
    assert!(cut.records.len() < whole.records.len());
    assert!(cut.report.damage.unwrap().contains("gzip"));
}

/// One valid line of every CARMEN message the reader understands.
const CARMEN_LINES: &[&str] = &[
    "PARAM robot_frontlaser_offset 0.12 nohost 0",
    "ODOM 1 2 0.5 0.1 0.2 0 100.0 h 0.0",
    "FLASER 3 1.5 2.5 3.5 1 2 0.5 1 2 0.5 100.1 h 0.1",
    "RAWLASER1 0 -1.57 3.14 0.0174 80.95 0.05 0 3 1.5 2.5 3.5 2 7 8 100.2 h 0.2",
    "RAWLASER2 0 -1.57 3.14 0.0174 80.95 0.05 0 2 4.0 5.0 0 100.3 h 0.3",
    "ROBOTLASER1 0 -1.5 3.0 1.5 30.0 0.01 0 3 1.0 2.0 3.0 0 1.1 2.0 0.5 1 2 0.5 0 0 0 0 0 100.4 h 0.4",
    "TRUEPOS 1 2 0.5 1 2 0.5 100.5 h 0.5",
];
proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn random_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..2000), lenient in any::<bool>()) {
        for format in Format::ALL {
            let _ = read_bytes("random", &bytes, format, ReadOptions { lenient, ..ReadOptions::default() });
        }
        let _ = Format::sniff(&bytes);
    }

    #[test]
    fn random_text_never_panics(text in "[0-9a-zA-Z .+\\-#\n]{0,600}", lenient in any::<bool>()) {
        for format in Format::ALL {
            let _ = read_bytes("random", text.as_bytes(), format, ReadOptions { lenient, ..ReadOptions::default() });
        }
    }

    #[test]
    fn flipped_bytes_in_valid_files_never_panic(pos in any::<prop::sample::Index>(), byte in any::<u8>(), which in 0usize..5) {
        let format = Format::ALL[which];
        let mut bytes = valid_file(format);
        let i = pos.index(bytes.len());
        bytes[i] = byte;
        let _ = read_bytes("flipped", &bytes, format, ReadOptions::default());
        let _ = read_bytes("flipped", &bytes, format, ReadOptions { lenient: true, ..ReadOptions::default() });
    }

    #[test]
    fn carmen_lines_with_a_field_dropped_or_garbled_fail_cleanly(
        which in 0..CARMEN_LINES.len(),
        at in any::<prop::sample::Index>(),
        with in prop::sample::select(vec!["", "nan", "-1", "1e400", "x", "99999999999", "0", "3.5"]),
    ) {
        let valid = CARMEN_LINES.join("\n");
        let log = read_bytes("valid", valid.as_bytes(), Format::Carmen, ReadOptions::default()).unwrap();
        // All but the PARAM (the scans have laser poses) and the RAWLASER1 (the FLASER and
        // ROBOTLASER1 are the front laser's scans with poses).
        prop_assert_eq!(log.records.len(), CARMEN_LINES.len() - 2);
        let mut fields: Vec<&str> = CARMEN_LINES[which].split(' ').collect();
        let i = at.index(fields.len());
        if with.is_empty() { fields.remove(i); } else { fields[i] = with; }
        let text = format!("{}\n{}\n", CARMEN_LINES.join("\n"), fields.join(" "));
        for lenient in [false, true] {
            if let Ok(log) = read_bytes("garbled", text.as_bytes(), Format::Carmen, ReadOptions { lenient, ..ReadOptions::default() }) {
                for r in &log.records {
                    if let Message::Scan(s) = &r.message {
                        prop_assert!(s.ranges.len() <= 3);
                    }
                }
            }
        }
    }
}
