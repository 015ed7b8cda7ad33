//! End-to-end tests: run the `rfidbot` binary the way a user would.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn rfidbot(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rfidbot")).args(args).output().expect("rfidbot runs")
}

fn repo(path: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").join(path).display().to_string()
}

fn shared(name: &str) -> Option<String> {
    let p = PathBuf::from(repo("../shared/datasets/intel")).join(name);
    p.exists().then(|| p.display().to_string())
}

fn text(out: &[u8]) -> String {
    String::from_utf8_lossy(out).into_owned()
}

/// The number that follows `after` in `out` (up to the next space).
#[track_caller]
fn number_after(out: &str, after: &str) -> f64 {
    let rest = out.split(after).nth(1).unwrap_or_else(|| panic!("no {after:?} in:\n{out}"));
    rest.split(' ').next().unwrap().parse().unwrap()
}

#[track_caller]
fn ok(args: &[&str]) -> (String, String) {
    let out = rfidbot(args);
    assert!(out.status.success(), "rfidbot {args:?} failed:\n{}", text(&out.stderr));
    (text(&out.stdout), text(&out.stderr))
}

#[test]
fn player_and_rfid_logs_merge_into_one_mcap() {
    let dir = tempfile::tempdir().unwrap();
    let mcap = dir.path().join("run.mcap").display().to_string();
    let (_, err) =
        ok(&["convert", &repo("fixtures/report/rawdata.log"), &repo("fixtures/report/rfidtags.log"), &mcap]);
    assert!(err.contains("read 41 records") && err.contains("read 60 records"), "{err}");
    assert!(err.contains("skipped 1 × player camera type 1 subtype 1"), "{err}");
    let (info, _) = ok(&["info", &mcap]);
    assert!(
        info.contains("/scan")
            && info.contains("/odom")
            && info.contains("/rfid/reads")
            && info.contains("/tf"),
        "{info}"
    );
    assert!(info.contains("mcap, 122 records"), "{info}");
    let (tags, _) = ok(&["tags", &mcap]);
    let lines: Vec<&str> = tags.lines().collect();
    assert!(lines[1].contains("00000000000000000000001144"), "{tags}");
    assert!(lines[2].trim_start().starts_with("1  000000000000000000000000001170"), "{tags}");
    assert_eq!(lines.last(), Some(&"5 tags"));
}

#[test]
fn frames_writes_a_runs_camera_frames_and_their_index() {
    use rfidbot_msgs::{CameraFrame, Message, Odometry, Pose2, Record, Time, topics};
    let dir = tempfile::tempdir().unwrap();
    let frame = |i: u8| {
        let data = vec![0xFF, 0xD8, i, i, 0xFF, 0xD9];
        Record::new(
            Time::from_nanos(1_000_000_000 + 100_000_000 * i64::from(i)),
            topics::CAMERA,
            Message::CameraFrame(CameraFrame { format: "jpeg".into(), data }),
        )
    };
    let odom = Message::Odometry(Odometry {
        pose: Pose2::new(0.0, 0.0, 0.0),
        vx: 0.0,
        vy: 0.0,
        omega: 0.0,
        stall: false,
    });
    let records = vec![
        frame(0),
        Record::new(Time::from_nanos(1_050_000_000), topics::ODOM, odom.clone()),
        frame(1),
        frame(2),
    ];
    let log = dir.path().join("run.mcap");
    let options = rfidbot_logs::WriteOptions::default();
    rfidbot_logs::write_file(&log, &records, rfidbot_logs::Format::Mcap, &options).unwrap();
    let out = dir.path().join("frames");
    let (said, _) = ok(&["frames", log.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert!(said.contains("wrote 3 frames"), "{said}");
    for i in 0..3u8 {
        assert_eq!(
            std::fs::read(out.join(format!("00000{i}.jpg"))).unwrap(),
            vec![0xFF, 0xD8, i, i, 0xFF, 0xD9]
        );
    }
    let index = std::fs::read_to_string(out.join("index.txt")).unwrap();
    assert_eq!(index, "0 1.000000 000000.jpg\n1 1.100000 000001.jpg\n2 1.200000 000002.jpg\n");
    // A log without frames is an error, and says so.
    let bare = dir.path().join("bare.mcap");
    rfidbot_logs::write_file(&bare, &records[1..2], rfidbot_logs::Format::Mcap, &options).unwrap();
    let failed = rfidbot(&["frames", bare.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert_eq!(failed.status.code(), Some(1));
    assert!(text(&failed.stderr).contains("has no camera frames"), "{}", text(&failed.stderr));
}

/// An odometry record `ms` milliseconds after 1 000 000 s, its x the same in metres / 1000.
fn odom_at(ms: i64) -> rfidbot_msgs::Record {
    use rfidbot_msgs::{Message, Odometry, Pose2, Record, Time, topics};
    let o =
        Odometry { pose: Pose2::new(ms as f64 / 1e3, 0.0, 0.0), vx: 0.0, vy: 0.0, omega: 0.0, stall: false };
    Record::new(Time::from_nanos(1_000_000_000_000 + ms * 1_000_000), topics::ODOM, Message::Odometry(o))
}

#[test]
fn replay_rerecords_a_log_as_it_was_and_puts_a_clock_stepping_back_in_order() {
    use rfidbot_msgs::{Record, topics};
    let dir = tempfile::tempdir().unwrap();
    let path = |name: &str| dir.path().join(name).display().to_string();
    // A simulated run, as fast as possible: every record comes back, none doubled (the log
    // has its /tf already), though the bus holds only 65 536 for a recorder that falls behind.
    let run = path("run.mcap");
    ok(&["sim", "seed-test1", "-o", &run, "--duration", "240", "-q"]);
    let copy = path("copy.mcap");
    let (said, _) = ok(&["replay", &run, "--speed", "0", "-q", "-o", &copy]);
    let (original, replayed) = (read_mcap(Path::new(&run)), read_mcap(Path::new(&copy)));
    assert!(original.records.len() > 70_000, "{}", original.records.len());
    assert!(said.contains(&format!("wrote {} records", original.records.len())), "{said}");
    let mut sorted = original.records.clone();
    sorted.sort_by_key(|r| r.time);
    assert_eq!(replayed.records, sorted);

    // A clock that steps back by 0.8 s (as the Intel logs' laser clock does): published in
    // time order; a step back beyond the window comes late, and is said.
    let odom = odom_at;
    let stepping = path("stepping.mcap");
    let times = [0, 500, 1000, 200, 1500, 9000, 2000];
    let records: Vec<Record> = times.iter().map(|&t| odom(t)).collect();
    let options = rfidbot_logs::WriteOptions::default();
    rfidbot_logs::write_file(Path::new(&stepping), &records, rfidbot_logs::Format::Mcap, &options).unwrap();
    let again = path("again.mcap");
    let (said, warned) = ok(&["replay", &stepping, "--speed", "0", "-q", "-o", &again]);
    assert!(said.contains("replayed 7 records (9.0 s of log)"), "{said}");
    let got: Vec<i64> = read_mcap(Path::new(&again))
        .records
        .iter()
        .filter(|r| r.topic == topics::ODOM)
        .map(|r| (r.time.nanos() / 1_000_000) % 1_000_000)
        .collect();
    assert_eq!(got, [0, 200, 500, 1000, 1500, 2000, 9000]);
    assert!(!warned.contains("late"), "{warned}");
    let far = path("far.mcap");
    let records: Vec<Record> = [0, 1000, 7000, 500].iter().map(|&t| odom(t)).collect();
    rfidbot_logs::write_file(Path::new(&far), &records, rfidbot_logs::Format::Mcap, &options).unwrap();
    let (_, warned) = ok(&["replay", &far, "--speed", "0", "-q"]);
    assert!(warned.contains("1 records came more than 5 s after a later one"), "{warned}");

    // Ctrl-C stops a replay at its pace: the copy is finished (its summary written, nothing
    // damaged) with what was published, and the exit code says it was interrupted.
    let cut = path("cut.mcap");
    let child = Command::new(env!("CARGO_BIN_EXE_rfidbot"))
        .args(["replay", &run, "-q", "-o", &cut])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let started = std::time::Instant::now();
    while !Path::new(&cut).exists() {
        assert!(started.elapsed().as_secs() < 10, "the replay never started recording");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    std::thread::sleep(std::time::Duration::from_millis(1500));
    Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(130), "{}", text(&out.stdout));
    assert!(text(&out.stdout).contains("stopped after"), "{}", text(&out.stdout));
    let (kept, _) =
        rfidbot_logs::read_file(Path::new(&cut), None, rfidbot_logs::ReadOptions::default()).unwrap();
    assert!(kept.report.damage.is_none(), "{:?}", kept.report.damage);
    assert!(!kept.records.is_empty() && kept.records.len() < original.records.len() / 10);
    assert_eq!(kept.records[..], sorted[..kept.records.len()]);

    // A log that cannot be read fails, and writes nothing.
    let none = path("none.mcap");
    let failed = rfidbot(&["replay", &path("missing.mcap"), "-q", "-o", &none]);
    assert_eq!(failed.status.code(), Some(1));
    assert!(!Path::new(&none).exists());
}

#[test]
fn convert_merges_logs_in_time_order_as_they_stream_and_leaves_nothing_on_failure() {
    use rfidbot_msgs::{CameraFrame, Message, Record, Time, topics};
    let dir = tempfile::tempdir().unwrap();
    let path = |name: &str| dir.path().join(name).display().to_string();
    let at = |ms: i64| Time::from_nanos(1_000_000_000_000 + ms * 1_000_000);
    let odom = odom_at;
    let frame = |ms: i64| {
        let f = CameraFrame { format: "jpeg".into(), data: vec![0xFF, 0xD8, 0xFF, 0xD9] };
        Record::new(at(ms), topics::CAMERA, Message::CameraFrame(f))
    };
    let options = rfidbot_logs::WriteOptions::default();
    let write = |name: &str, records: &[Record]| {
        rfidbot_logs::write_file(Path::new(&path(name)), records, rfidbot_logs::Format::Mcap, &options)
            .unwrap();
    };
    // One log's clock steps back by 0.7 s; the other's frames fall between its records.
    write("a.mcap", &[odom(0), odom(1000), odom(300), odom(2000)]);
    write("b.mcap", &[frame(300), frame(1500), frame(2500)]);
    ok(&["convert", &path("a.mcap"), &path("b.mcap"), &path("ab.mcap"), "--no-tf"]);
    let merged = read_mcap(Path::new(&path("ab.mcap"))).records;
    let order: Vec<(i64, &str)> =
        merged.iter().map(|r| ((r.time.nanos() / 1_000_000) % 1_000_000, r.topic.as_str())).collect();
    assert_eq!(
        order,
        [
            (0, topics::ODOM),
            (300, topics::ODOM),
            (300, topics::CAMERA),
            (1000, topics::ODOM),
            (1500, topics::CAMERA),
            (2000, topics::ODOM),
            (2500, topics::CAMERA)
        ],
        "a stable sort of a's records then b's"
    );
    // A text log holds no frames: they are counted and said, the rest written.
    let (said, warned) = ok(&["convert", &path("ab.mcap"), &path("ab.clf")]);
    assert!(said.contains("wrote 4 records"), "{said}");
    assert!(
        warned.contains("3 records on /camera/image/compressed cannot be written to a carmen log"),
        "{warned}"
    );
    let failed = rfidbot(&["convert", &path("b.mcap"), &path("b.clf")]);
    assert_eq!(failed.status.code(), Some(1));
    assert!(text(&failed.stderr).contains("can hold none of the 3 records"), "{}", text(&failed.stderr));
    // An input that cannot be read: no output, not even a partial one beside it.
    let failed = rfidbot(&["convert", &path("a.mcap"), &path("missing.mcap"), &path("out.mcap")]);
    assert_eq!(failed.status.code(), Some(1));
    let left: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(!left.iter().any(|n| n.contains("out.mcap")), "{left:?}");
    assert!(!Path::new(&path("b.clf")).exists());
}

#[test]
fn tags_lists_the_report_log_in_first_seen_order() {
    let (out, _) = ok(&["tags", "--json", &repo("fixtures/report/rfidtags.log")]);
    let rows: serde_json::Value = serde_json::from_str(&out).unwrap();
    let epcs: Vec<&str> = rows.as_array().unwrap().iter().map(|r| r["epc"].as_str().unwrap()).collect();
    assert_eq!(
        epcs,
        [
            "00000000000000000000001144",
            "000000000000000000000000001170",
            "00000000000000000000001141",
            "00000000000000000000000001150",
            "0000000000000000000000114d"
        ]
    );
    assert_eq!(rows[0]["max_rssi"], 100);
    assert_eq!(rows[0]["reads"], 13);
}

#[test]
fn carmen_converts_to_mcap_tum_and_back() {
    let Some(drift) = shared("intel-drift.clf.gz") else { return };
    let dir = tempfile::tempdir().unwrap();
    let mcap = dir.path().join("d.mcap").display().to_string();
    let tum = dir.path().join("d.tum").display().to_string();
    let clf = dir.path().join("d.clf").display().to_string();
    ok(&["convert", &drift, &mcap]);
    let (_, err) = ok(&["convert", &mcap, &tum]);
    assert!(err.contains("trajectory from /odom"), "{err}");
    let traj = std::fs::read_to_string(&tum).unwrap();
    assert_eq!(traj.lines().count(), 910);
    assert!(traj.starts_with("976052890.244 0 0 0 0 0 0 1\n"), "{}", &traj[..80]);
    ok(&["convert", "--no-tf", &mcap, &clf]);
    let (info, _) = ok(&["info", &clf]);
    assert!(info.contains("carmen, 1820 records"), "{info}");
    assert!(info.contains("976052890.244 .. 976055541.107"), "{info}");
}

#[test]
fn info_describes_the_corrected_intel_log() {
    let Some(log) = shared("intel-corrected.log.gz") else { return };
    let (out, _) = ok(&["info", &log]);
    assert!(out.contains("carmen, 15451 records"), "{out}");
    assert!(out.contains("skipped 910 × carmen NEFF"), "{out}");
}

#[test]
fn bad_input_names_file_and_line_and_exits_1() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.log");
    std::fs::write(&bad, "1245349416.451 16777343 6665 position2d 00 001 001 +01.155 -00.971 -1.736\n1.0 1 1 position2d 00 001 001 x 0 0\n").unwrap();
    let out = rfidbot(&["info", bad.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    let err = text(&out.stderr);
    assert!(err.contains("bad.log:2: expected x as field 8, found \"x\""), "{err}");
    let (info, err) = ok(&["info", "--lenient", bad.to_str().unwrap()]);
    assert!(info.contains("1 records") && err.contains("skipped 1 bad line"), "{info}\n{err}");
}

#[test]
fn usage_errors_exit_2_and_missing_files_exit_1() {
    assert_eq!(rfidbot(&["convert", "only-one"]).status.code(), Some(2));
    assert_eq!(rfidbot(&["info", "--from", "nonsense", "x"]).status.code(), Some(2));
    let out = rfidbot(&["info", "/nonexistent/file.mcap"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(text(&out.stderr).contains("/nonexistent/file.mcap"));
    let dir = tempfile::tempdir().unwrap();
    let out = rfidbot(&[
        "convert",
        &repo("fixtures/report/rawdata.log"),
        dir.path().join("x.unknown").to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert!(text(&out.stderr).contains("--to"), "{}", text(&out.stderr));
    let out_dir = dir.path().join("m").display().to_string();
    for (flag, value) in
        [("--sigma", "0"), ("--sigma", "1.5"), ("--resolution", "2"), ("--match-resolution", "0")]
    {
        let out = rfidbot(&["map", &repo("fixtures/report/rawdata.log"), "-o", &out_dir, flag, value]);
        assert_eq!(out.status.code(), Some(1), "{flag} {value}");
        assert!(text(&out.stderr).contains(flag), "{}", text(&out.stderr));
    }
}

#[test]
fn a_format_that_cannot_hold_a_topic_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("tags.player").display().to_string();
    let res = rfidbot(&["convert", &repo("fixtures/report/rfidtags.log"), &out]);
    assert_eq!(res.status.code(), Some(1));
    let err = text(&res.stderr);
    assert!(err.contains("a player log can hold none of the 60 records (topics /rfid/reads)"), "{err}");
    assert!(!Path::new(&out).exists());
}

#[test]
fn sim_writes_a_log_with_ground_truth_and_the_same_bytes_for_the_same_seed() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a.mcap").display().to_string();
    let b = dir.path().join("b.mcap").display().to_string();
    let (out, _) = ok(&["sim", "seed-test1", "-o", &a, "--duration", "6", "--seed", "3", "-q"]);
    assert!(out.contains("simulated 6.0 s of seed-test1"), "{out}");
    ok(&["sim", "seed-test1", "-o", &b, "--duration", "6", "--seed", "3", "-q"]);
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    let (info, _) = ok(&["info", &a]);
    for topic in [
        "/scan",
        "/odom",
        "/tf",
        "/robot/state",
        "/rfid/reads",
        "/cmd_vel",
        "/ground_truth/pose",
        "/ground_truth/tags",
    ] {
        assert!(info.contains(topic), "{topic} missing:\n{info}");
    }
    let rate = |topic: &str| -> f64 {
        let line = info.lines().find(|l| l.trim_start().starts_with(&format!("{topic} "))).unwrap();
        line.split_whitespace().rev().nth(1).unwrap().parse().unwrap()
    };
    assert!((rate("/scan") - 10.0).abs() < 0.1, "{info}");
    assert!((rate("/odom") - 66.67).abs() < 0.1, "{info}");
    assert!(!dir.path().join("a.mcap.partial").exists());
    // The odometry started turned: any number of degrees, negative too; not a number, refused.
    let c = dir.path().join("c.mcap").display().to_string();
    ok(&["sim", "seed-test1", "-o", &c, "--duration", "2", "--odometry-turn", "-7", "-q"]);
    let bad = rfidbot(&["sim", "seed-test1", "-o", &b, "--duration", "2", "--odometry-turn", "nan", "-q"]);
    assert_eq!(bad.status.code(), Some(1));
    assert!(
        text(&bad.stderr).contains("--odometry-turn must be a number of degrees"),
        "{}",
        text(&bad.stderr)
    );
}

#[test]
fn sim_with_the_sick_records_its_beams_and_rate_and_maps() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("k.mcap").display().to_string();
    ok(&["sim", "seed-test1", "-o", &log, "--duration", "20", "--laser", "sick-lms200", "-q"]);
    let (info, _) = ok(&["info", &log]);
    let line = info.lines().find(|l| l.trim_start().starts_with("/scan ")).unwrap();
    let rate: f64 = line.split_whitespace().rev().nth(1).unwrap().parse().unwrap();
    assert!((rate - 5.0).abs() < 0.1, "{info}");
    let carmen = dir.path().join("k.log");
    ok(&["convert", &log, carmen.to_str().unwrap(), "--to", "carmen"]);
    let text = std::fs::read_to_string(&carmen).unwrap();
    let scan: Vec<&str> = text.lines().find(|l| l.starts_with("ROBOTLASER1")).unwrap().split(' ').collect();
    // ROBOTLASER1 type start_angle fov resolution max_range accuracy remission_mode count …
    assert_eq!((scan[5], scan[8]), ("80", "181"), "{scan:?}");
    let map = dir.path().join("map");
    let (out, _) = ok(&["map", &log, "-o", map.to_str().unwrap(), "-q"]);
    assert!(out.contains("mapped 101 scans") && out.contains("0 weak matches"), "{out}");
    assert!(out.contains(" 0 scans with too few points") && !out.contains("warning"), "{out}");
    // A range the walls lie beyond: every scan is the odometry's alone, and the summary says so.
    let (out, _) = ok(&["map", &log, "-o", map.to_str().unwrap(), "-q", "--max-range", "0.3"]);
    assert!(
        out.contains("warning: 100 of 101 scans (99 %) had too few points to match")
            && out.contains("--max-range 0.3 m"),
        "{out}"
    );
}

#[test]
fn perfect_odometry_is_the_truth_the_default_one_is_a_percent_long_and_a_factor_scales_it() {
    let dir = tempfile::tempdir().unwrap();
    // The path's length over 3 m stretches, in per cent, the ATE, the relative error over
    // 10 m of travel and the largest corner's error (degrees), of the log's odometry.
    let odometry = |name: &str, extra: &[&str]| -> (f64, f64, f64, f64) {
        let log = dir.path().join(format!("{name}.mcap")).display().to_string();
        let mut args = vec!["sim", "seed-test3", "-o", &log, "--duration", "60", "-q"];
        args.extend_from_slice(extra);
        ok(&args);
        let tum = dir.path().join(format!("{name}.tum")).display().to_string();
        ok(&["convert", &log, &tum, "--pose-topic", "/odom"]);
        let (out, _) = ok(&["eval", "truth", &log, &tum]);
        let relative = number_after(&out, "relative error over 10 m of travel: ");
        // The log's ground truth as a TUM trajectory is the same truth.
        let truth = dir.path().join(format!("{name}-truth.tum")).display().to_string();
        ok(&["convert", &log, &truth, "--pose-topic", "/ground_truth/pose"]);
        let (from_tum, _) = ok(&["eval", "truth", &truth, &tum]);
        assert_eq!(from_tum.lines().next(), out.lines().next(), "{from_tum}");
        for figure in ["ATE RMSE ", "relative error over 10 m of travel: ", " m ("] {
            let (a, b) = (number_after(&from_tum, figure), number_after(&out, figure));
            assert!((a - b).abs() <= 1e-4 * b.abs().max(1.0), "{figure}: {from_tum}\nagainst\n{out}");
        }
        // The same figures as JSON, for scripts.
        let (json, _) = ok(&["eval", "truth", &log, &tum, "--json"]);
        let v: serde_json::Value = serde_json::from_str(&json).unwrap();
        assert!(out.contains(&format!("poses matched: {}\n", v["poses_matched"])), "{json}");
        assert!(
            (v["ate"]["rmse_m"].as_f64().unwrap() - number_after(&out, "ATE RMSE ")).abs() < 5e-5,
            "{json}"
        );
        assert_eq!(v["relative"][1]["travel_m"].as_f64(), Some(10.0), "{json}");
        assert!((v["relative"][1]["trans_m"]["mean"].as_f64().unwrap() - relative).abs() < 5e-5, "{json}");
        assert!(v["path"]["ratio"].as_f64().unwrap() > 0.9, "{json}");
        // The first corner of the loop is turned in the first minute.
        assert!(out.contains("corners: 1 (turns of 30° or more"), "{out}");
        let corner = number_after(&out.replace('°', " "), "the estimate's within ");
        assert!((v["corners"]["max_error_deg"].as_f64().unwrap() - corner).abs() < 5e-4, "{json}");
        (number_after(&out, "ATE RMSE "), number_after(&out, " m ("), relative, corner)
    };
    let (rmse, percent, relative, corner) = odometry("perfect", &["--perfect-odometry"]);
    assert!(rmse < 0.005 && percent.abs() < 0.05 && relative < 0.005, "ATE {rmse} m, path {percent} %");
    assert!(corner < 0.01, "the corner turned {corner}° off");
    // The simulated Create's wheels measure 1 % long (and drift besides): 10 cm in 10 m at
    // least, and the corner turned by more or less than it was.
    let (rmse, percent, relative, corner) = odometry("drifting", &[]);
    assert!(rmse > 0.02 && (percent - 1.0).abs() < 0.3, "ATE {rmse} m, path {percent} %");
    assert!(relative > 0.1, "{relative} m over 10 m");
    assert!(corner > 0.1, "the corner turned {corner}° off");
    // Three times the drift, the same draws: three times as long and about three times as far
    // off over 10 m; none at all is the truth again.
    let (_, tripled, relative3, corner3) = odometry("tripled", &["--odometry-drift", "3"]);
    assert!((tripled - 3.0 * percent).abs() < 0.3, "path {tripled} % against {percent} %");
    assert!(relative3 > 2.5 * relative && relative3 < 3.5 * relative, "{relative3} against {relative}");
    assert!(corner3 > 2.5 * corner && corner3 < 3.5 * corner, "{corner3}° against {corner}°");
    let (rmse, percent, _, _) = odometry("none", &["--odometry-drift", "0"]);
    assert!(rmse < 0.005 && percent.abs() < 0.05, "ATE {rmse} m, path {percent} %");
    let log = dir.path().join("bad.mcap").display().to_string();
    let bad = rfidbot(&["sim", "seed-test1", "-o", &log, "--odometry-drift", "-1", "-q"]);
    assert_eq!(bad.status.code(), Some(1), "{}", text(&bad.stderr));
    assert!(
        text(&bad.stderr).contains("--odometry-drift must be a factor of 0 or more"),
        "{}",
        text(&bad.stderr)
    );
    let both = rfidbot(&["sim", "seed-test1", "-o", &log, "--odometry-drift", "2", "--perfect-odometry"]);
    assert_eq!(both.status.code(), Some(2), "{}", text(&both.stderr));
}

#[test]
fn sim_reports_world_file_errors_by_line() {
    let dir = tempfile::tempdir().unwrap();
    let world = dir.path().join("bad.toml");
    std::fs::write(
        &world,
        "[[wall]]\npoints = [[0, 0], [4, 0]]\n\n[[wall]]\nmaterial = \"lava\"\npoints = [[0, 1], [4, 1]]\n",
    )
    .unwrap();
    let out = rfidbot(&["sim", world.to_str().unwrap(), "-o", dir.path().join("x.mcap").to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    let err = text(&out.stderr);
    assert!(err.contains("bad.toml:5: unknown variant `lava`"), "{err}");
    let out = rfidbot(&["sim", "no-such-world", "-o", dir.path().join("x.mcap").to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        text(&out.stderr)
            .contains("shipped: seed-test1, seed-test2, seed-test3, hospital, ring-420m, hall-ring")
    );
}

#[test]
fn sim_follows_a_route_for_the_laps_asked() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("loop.mcap").display().to_string();
    let (out, _) = ok(&["sim", "seed-test3", "-o", &log, "--laps", "1", "-q"]);
    assert!(out.contains("route done") && out.contains(" 0 bumps"), "{out}");
}

/// A background `rfidbot mock ...`, stopped with SIGTERM when dropped.
struct Background(std::process::Child);

impl Drop for Background {
    fn drop(&mut self) {
        let _ = Command::new("kill").args(["-TERM", &self.0.id().to_string()]).status();
        let _ = self.0.wait();
    }
}

fn background(args: &[&str], link: &Path) -> Background {
    let child = Command::new(env!("CARGO_BIN_EXE_rfidbot"))
        .args(args)
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("rfidbot runs");
    let started = std::time::Instant::now();
    while !link.exists() {
        assert!(started.elapsed().as_secs() < 10, "the mock never made {}", link.display());
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    Background(child)
}

#[test]
fn probe_m5e_boots_a_mock_reader_and_lists_reads() {
    let dir = tempfile::tempdir().unwrap();
    let link = dir.path().join("rfid");
    let l = link.to_str().unwrap();
    let _mock = background(&["mock", "m5e", "--link", l, "--tag", "300833b2ddd9014000000001:-55"], &link);
    let (out, _) = ok(&["probe", "m5e", l, "--seconds", "1"]);
    assert!(out.contains("no answer at 230400 baud"), "{out}");
    assert!(out.contains("reader: M5e"), "{out}");
    assert!(out.contains("booted the application from the bootloader"), "{out}");
    assert!(out.contains("300833b2ddd9014000000001"), "{out}");
    assert!(out.contains("read cycles") && out.contains("0 restarts"), "{out}");
}

#[test]
fn probe_m5e_names_a_missing_port() {
    let out = rfidbot(&["probe", "m5e", "/dev/does-not-exist"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(text(&out.stderr).contains("no such port /dev/does-not-exist"), "{}", text(&out.stderr));
}

/// A Python with the third-party clients the tests use: `$RFIDBOT_PYTHON` if set (CI sets one
/// up), else a virtualenv made here on first use (needs PyPI).
fn third_party_python() -> PathBuf {
    static PYTHON: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    PYTHON
        .get_or_init(|| {
            if let Ok(p) = std::env::var("RFIDBOT_PYTHON") {
                return PathBuf::from(p);
            }
            let venv = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("pyenv");
            let python = venv.join("bin/python");
            if !python.exists() {
                let ok = Command::new("python3")
                    .args(["-m", "venv"])
                    .arg(&venv)
                    .status()
                    .is_ok_and(|s| s.success());
                assert!(ok, "python3 -m venv failed");
            }
            let installed = Command::new(&python)
                .args(["-c", "import pyroombaadapter, hokuyolx"])
                .status()
                .is_ok_and(|s| s.success());
            if !installed {
                let requirements = repo("tests/third_party/requirements.txt");
                let ok = Command::new(&python)
                    .args(["-m", "pip", "install", "--quiet", "-r", &requirements])
                    .status()
                    .is_ok_and(|s| s.success());
                assert!(ok, "pip install -r {requirements} failed");
            }
            python
        })
        .clone()
}

#[test]
fn pyroombaadapter_drives_the_simulated_create() {
    let python = third_party_python();
    let dir = tempfile::tempdir().unwrap();
    let link = dir.path().join("create");
    let _mock = background(&["mock", "create", "--link", link.to_str().unwrap()], &link);
    let out =
        Command::new(&python).arg(repo("tests/third_party/pyroomba_check.py")).arg(&link).output().unwrap();
    assert!(out.status.success(), "pyroombaadapter failed:\n{}\n{}", text(&out.stdout), text(&out.stderr));
    assert!(text(&out.stdout).contains("pyroombaadapter: ok"));
}

fn free_tcp_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// A background command that is ready when `ready` says so.
fn background_until(args: &[&str], ready: impl Fn() -> bool) -> Background {
    let child = Command::new(env!("CARGO_BIN_EXE_rfidbot"))
        .args(args)
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("rfidbot runs");
    let started = std::time::Instant::now();
    while !ready() {
        assert!(started.elapsed().as_secs() < 10, "rfidbot {args:?} never got ready");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    Background(child)
}

#[test]
fn hokuyolx_talks_to_the_simulated_urg_over_tcp() {
    let python = third_party_python();
    let port = free_tcp_port();
    let addr = format!("127.0.0.1:{port}");
    let _mock =
        background_until(&["mock", "urg", "--tcp", &addr], || std::net::TcpStream::connect(&addr).is_ok());
    // Let the mock accept and drop the readiness probe's connection.
    std::thread::sleep(std::time::Duration::from_millis(100));
    let out = Command::new(&python)
        .arg(repo("tests/third_party/hokuyolx_check.py"))
        .args(["127.0.0.1", &port.to_string()])
        .output()
        .unwrap();
    assert!(out.status.success(), "hokuyolx failed:\n{}\n{}", text(&out.stdout), text(&out.stderr));
    assert!(text(&out.stdout).contains("hokuyolx: ok"));
}

#[test]
fn probe_urg_prints_parameters_scans_and_bins() {
    let dir = tempfile::tempdir().unwrap();
    let link = dir.path().join("laser");
    let l = link.to_str().unwrap();
    let _mock = background(&["mock", "urg", "--link", l], &link);
    let (out, _) = ok(&["probe", "urg", l, "--scans", "5"]);
    assert!(out.contains("PROT: SCIP 2.0") && out.contains("AFRT: 384"), "{out}");
    assert!(out.contains("scan 5: 682 steps"), "{out}");
    assert!(out.contains("scans/s") && out.contains("181 bins"), "{out}");
}

#[test]
fn probe_create_reports_the_robot_and_turns() {
    let dir = tempfile::tempdir().unwrap();
    let link = dir.path().join("create");
    let l = link.to_str().unwrap();
    let _mock = background(&["mock", "create", "--link", l], &link);
    let (out, _) = ok(&["probe", "create", l, "--drive"]);
    assert!(out.contains("OI mode Safe"), "{out}");
    assert!(out.contains("battery ") && out.contains("mAh"), "{out}");
    assert!(out.contains("turned left") && out.contains("turned back"), "{out}");
}

fn read_mcap(path: &Path) -> rfidbot_logs::Log {
    rfidbot_logs::read_file(path, None, rfidbot_logs::ReadOptions::default()).unwrap().0
}

fn rate(log: &rfidbot_logs::Log, topic: &str) -> f64 {
    let s = rfidbot_logs::summary::topics(&log.records);
    s.iter().find(|t| t.topic == topic).map_or(0.0, |t| t.rate_hz())
}

#[test]
fn run_sim_drives_the_whole_stack_down_the_hallway() {
    use rfidbot_msgs::Message;
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("run.mcap");
    let (out, _) = ok(&["run", "--sim", "seed-test1", "--duration", "60", "-q", "-o", log.to_str().unwrap()]);
    assert!(out.contains("create: ok") && out.contains("laser: ok") && out.contains("rfid: ok"), "{out}");
    let log = read_mcap(&log);
    assert!((rate(&log, "/scan") - 10.0).abs() < 0.5, "scans at {} Hz", rate(&log, "/scan"));
    assert!((rate(&log, "/odom") - 66.7).abs() < 4.0, "odometry at {} Hz", rate(&log, "/odom"));
    assert!((rate(&log, "/robot/state") - 66.7).abs() < 4.0);
    assert!(rate(&log, "/ground_truth/pose") > 50.0);
    let reads: usize = log
        .records
        .iter()
        .map(|r| if let Message::TagReads(t) = &r.message { t.reads.len() } else { 0 })
        .sum();
    assert!(reads > 100, "{reads} tag reads");
    assert!(log.records.iter().any(|r| matches!(r.message, Message::GroundTruthTags(_))));
    let truth: Vec<_> = log
        .records
        .iter()
        .filter_map(|r| if let Message::Pose(p) = &r.message { Some(p.pose) } else { None })
        .collect();
    let furthest = truth.iter().map(|p| p.x).fold(f64::MIN, f64::max);
    assert!(furthest > 12.0, "only got to x = {furthest}");
    let bumped = log
        .records
        .iter()
        .any(|r| matches!(&r.message, Message::RobotState(s) if s.bumps.left || s.bumps.right));
    assert!(!bumped, "the robot bumped into something");
}

#[test]
fn run_sim_records_through_a_laser_stall_and_a_reader_reboot() {
    use rfidbot_msgs::{Message, topics};
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("faults.mcap");
    let args = [
        "run",
        "--sim",
        "seed-test1",
        "--duration",
        "25",
        "-q",
        "--laser-stall-after",
        "80",
        "--laser-stall-scans",
        "20",
        "--rfid-reboot-after",
        "300",
        "-o",
        path.to_str().unwrap(),
    ];
    ok(&args);
    let log = read_mcap(&path);
    let scans: Vec<_> = log.records.iter().filter(|r| r.topic == topics::SCAN).map(|r| r.time).collect();
    let gap = scans.windows(2).map(|w| w[1].secs_since(w[0])).fold(0.0, f64::max);
    assert!(gap > 1.5, "the laser never stalled (longest gap {gap} s)");
    let after = scans.iter().filter(|t| t.secs_since(scans[0]) > 15.0).count();
    assert!(after > 50, "the laser did not come back: {after} scans after 15 s");
    let last = |device: &str| {
        log.records.iter().rev().find_map(|r| match &r.message {
            Message::Diagnostics(d) if d.device == device => Some(d.clone()),
            _ => None,
        })
    };
    let laser = last("laser").unwrap();
    assert!(laser.counters["restarts"] >= 1, "{laser:?}");
    let rfid = last("rfid").unwrap();
    assert!(
        rfid.counters["restarts"] >= 1 || rfid.counters.get("restarts_seen").copied().unwrap_or(0) >= 1,
        "{rfid:?}"
    );
    let cycles_late = log
        .records
        .iter()
        .filter(|r| r.topic == topics::RFID_READS && r.time.secs_since(scans[0]) > 20.0)
        .count();
    assert!(cycles_late > 20, "the reader did not come back: {cycles_late} cycles after 20 s");
}

#[test]
fn a_run_killed_with_sigkill_leaves_a_readable_log() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("killed.mcap");
    let mut child = Command::new(env!("CARGO_BIN_EXE_rfidbot"))
        .args(["run", "--sim", "seed-test1", "-q", "-o", path.to_str().unwrap()])
        .stderr(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_secs(5));
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let log = read_mcap(&path);
    assert!(log.records.len() > 500, "only {} records survived", log.records.len());
    assert!(rate(&log, "/scan") > 8.0);
}

#[test]
fn eval_relations_gives_the_reference_scripts_numbers() {
    let (Some(drift), Some(rel)) = (shared("intel-drift.clf.gz"), shared("intel.relations")) else { return };
    let dir = tempfile::tempdir().unwrap();
    let tum = dir.path().join("odom.tum").display().to_string();
    ok(&["convert", &drift, &tum]);
    let (ours, _) = ok(&["eval", "relations", &rel, &tum, "--json"]);
    let ours: serde_json::Value = serde_json::from_str(&ours).unwrap();
    let script = repo("../shared/tools/relations_metric.py");
    let out = Command::new("python3")
        .args([&script, &rel, &tum, "--tolerance", "0.005", "--json"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", text(&out.stderr));
    let theirs: serde_json::Value = serde_json::from_str(&text(&out.stdout)).unwrap();
    assert_eq!(ours["relations_matched"], theirs["relations_matched"]);
    for key in ["abs_trans_m", "abs_rot_deg", "sqr_trans_m2", "sqr_rot_deg2"] {
        for stat in ["mean", "std"] {
            let (a, b) = (ours[key][stat].as_f64().unwrap(), theirs[key][stat].as_f64().unwrap());
            assert!((a - b).abs() <= 1e-9 * b.abs().max(1.0), "{key}.{stat}: {a} vs {b}");
        }
    }
    // 23 of the 118 touch a time another relation's lies within 10 ms of (the scans' clock
    // is 10 ms): scored apart too.
    assert_eq!(ours["unambiguous"]["relations_matched"], 95);
    let (text_out, _) = ok(&["eval", "relations", &rel, &tum]);
    assert!(
        text_out.contains("unambiguous: 95 of the 118 have no other relation time within 0.01 s"),
        "{text_out}"
    );
}

/// Maps `log` with `args`, and returns what the command said and the trajectory's mean
/// translational error over `relations`.
fn mapped_relations_error(log: &str, relations: &str, args: &[&str]) -> (String, f64) {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("m").display().to_string();
    let (said, _) = ok(&[&["map", log, "-o", &out_dir, "-q"], args].concat());
    let tum = dir.path().join("m/trajectory.tum").display().to_string();
    let (json, _) = ok(&["eval", "relations", relations, &tum, "--json"]);
    let score: serde_json::Value = serde_json::from_str(&json).unwrap();
    (said, score["abs_trans_m"]["mean"].as_f64().unwrap())
}

#[test]
fn the_hard_intel_log_maps_at_coarse_and_fine_cells_too() {
    // At 10 cm: its odometry misses turns on the spot by up to 55 degrees; the recovery finds
    // them by a score threshold, which 10 cm cells had put out of reach (a right match scores
    // about a tenth less there unless scores are scaled to the cell size): 2.95 m, then 0.15;
    // and asked for 50 points, which a small room's walls are not at 10 cm cells: 0.063. Then
    // 0.149 once walls seen through wide beams were joined: the recovery's coarse search, on
    // blocks of 4 × 4 cells, never refined a turn of 0.58 rad the odometry missed (scan 835);
    // on blocks of 2 × 2: 0.064.
    // At 3 cm it bent (0.27 m over the relations): its 1° beams, every other one marked as a
    // ray, left most cells in front of a wall unseen and the wall known only behind. Every
    // beam now: 0.066 (0.069 since a recovery and a match ask the scan to overlap the map at
    // the odometry's prediction; 0.066 on the recovery's 2 × 2 blocks).
    let (Some(hard), Some(rel)) = (shared("intel-drift-hard.clf.gz"), shared("intel.relations")) else {
        return;
    };
    for (cells, most) in [("0.1", 0.1), ("0.03", 0.1)] {
        let (_, mean) = mapped_relations_error(&hard, &rel, &["--match-resolution", cells]);
        assert!(mean < most, "at {cells} m: mean translational error {mean} m over the relations");
    }
}

#[test]
fn the_last_pass_refines_the_intel_scans_against_their_neighbours() {
    // Online, each scan was matched against the scans before it, where the graph had them
    // then; against its neighbours both sides at their final poses it sits better: 0.059 m
    // over the relations by default, 0.054 with the last pass.
    let (Some(drift), Some(rel)) = (shared("intel-drift.clf.gz"), shared("intel.relations")) else {
        return;
    };
    let (said, plain) = mapped_relations_error(&drift, &rel, &[]);
    assert!(!said.contains("last pass"), "{said}");
    let (said, polished) = mapped_relations_error(&drift, &rel, &["--polish"]);
    let refined = number_after(&said, "last pass: ");
    assert!(refined > 800.0, "most of the 909 key scans: {said}");
    assert!(
        polished < plain - 0.002 && polished < 0.057,
        "{plain} m without, {polished} m with the last pass"
    );
}

#[test]
fn the_maps_cell_size_leaves_the_trajectory_as_it_is() {
    // The hard log matched on 3 cm or 10 cm cells bends (0.27 and 0.17 m over the relations
    // against 0.065 at 5 cm): a finer or coarser map must not mean a worse one.
    let Some(hard) = shared("intel-drift-hard.clf.gz") else { return };
    let dir = tempfile::tempdir().unwrap();
    let mut trajectories = Vec::new();
    for (name, cells) in [("default", "0.05"), ("fine", "0.03"), ("coarse", "0.1")] {
        let out_dir = dir.path().join(name);
        let (said, _) = ok(&["map", &hard, "-o", out_dir.to_str().unwrap(), "-q", "--resolution", cells]);
        assert!(said.contains(&format!("cells of {cells} m")), "{said}");
        let yaml = std::fs::read_to_string(out_dir.join("map.yaml")).unwrap();
        assert!(yaml.contains(&format!("resolution: {cells}")), "{yaml}");
        trajectories.push((std::fs::read(out_dir.join("trajectory.tum")).unwrap(), said));
    }
    let columns = |said: &str| -> f64 {
        let size = said.split(" cells of").next().unwrap().rsplit(' ').next().unwrap();
        size.split('×').next().unwrap().parse().unwrap()
    };
    assert!(
        trajectories.iter().all(|(t, _)| *t == trajectories[0].0),
        "the same trajectory at every cell size"
    );
    // The same extent in more or fewer cells.
    let (w5, w3, w10) =
        (columns(&trajectories[0].1), columns(&trajectories[1].1), columns(&trajectories[2].1));
    assert!((w3 * 0.03 - w5 * 0.05).abs() < 0.2 && (w10 * 0.1 - w5 * 0.05).abs() < 0.2, "{w5} {w3} {w10}");
}

#[test]
fn a_learnt_odometry_noise_with_a_sharper_field_maps_the_hard_intel_log_better() {
    // Its odometry is far worse than the noise model says (a synthetic drift), and the real
    // scans like a sharp field: held as loosely as it proved, the matches lead.
    let (Some(hard), Some(rel)) = (shared("intel-drift-hard.clf.gz"), shared("intel.relations")) else {
        return;
    };
    let (said, mean) = mapped_relations_error(&hard, &rel, &["--sigma", "0.05", "--learn-odometry-noise"]);
    let held = said.lines().find(|l| l.starts_with("odometry held")).expect("the summary says how surely");
    let factors: Vec<f64> =
        held.split_whitespace().filter_map(|w| w.strip_suffix('×')).map(|f| f.parse().unwrap()).collect();
    assert!(factors.len() == 2 && factors.iter().all(|&f| f < 0.5), "{held}");
    // The defaults: 0.066 m.
    assert!(mean < 0.06, "mean translational error {mean} m over the relations");
}

#[test]
fn a_loop_closure_keeps_its_search_pose_when_the_refinement_walks_off() {
    // The Intel map (as mapped from the drift log) as a world, a simulated SICK driven with
    // perfect odometry for 150 s: the online closures are all that can err. Refined with only
    // a weak prior, two of them (from 3–4 m away) had walked 20 cm off the search's pose onto
    // one that left 40 % of the scan on unknown space: ATE 0.049 m; keeping the search's pose
    // when its refinement scores lower, 0.012 m.
    let Some(drift) = shared("intel-drift.clf.gz") else { return };
    let dir = tempfile::tempdir().unwrap();
    let path = |name: &str| dir.path().join(name).display().to_string();
    ok(&["map", &drift, "-o", &path("intel"), "-q"]);
    let log = path("k.mcap");
    let world = path("intel/map.yaml");
    ok(&[
        "sim",
        &world,
        "-o",
        &log,
        "--laser",
        "sick-lms200",
        "--duration",
        "150",
        "--perfect-odometry",
        "-q",
    ]);
    ok(&["map", &log, "-o", &path("m"), "-q", "--no-odometry-calibration", "--no-final-closures"]);
    let (truth, _) = ok(&["eval", "truth", &log, &path("m/trajectory.tum")]);
    let rmse = number_after(&truth, "ATE RMSE ");
    assert!(rmse < 0.025, "{truth}");
}

/// Hall-ring seed 9's first lap comes back into its first corridor 3.8 m across it from the
/// first pass (it crossed the open hall on odometry alone). The wide window finds the pass and
/// holds a closure across the corridor; the searches after it, in the window about where the
/// graph has the return, find look-alikes there, and the wide window's search is ambiguous
/// where the corridor opens into the hall: no second closure agreed, and the corridor was
/// mapped twice (over these 900 s, a scan every 2 s: 1.07 m RMSE, 4.2 m at worst). Each next
/// scan is also searched where the held closure puts it, and a fit there that agrees across
/// the corridor confirms it: 0.22 and 0.36 m.
#[test]
fn a_held_closure_is_confirmed_where_it_puts_the_scans_after_it() {
    let dir = tempfile::tempdir().unwrap();
    let path = |name: &str| dir.path().join(name).display().to_string();
    let log = path("h.mcap");
    ok(&["sim", "hall-ring", "--seed", "9", "-o", &log, "--duration", "900", "-q"]);
    let (out, err) = ok(&["map", &log, "-o", &path("m"), "--every", "2", "--every-offset", "1"]);
    let summary = format!("{out}{err}");
    assert!(summary.contains(" 2 found in a wide window and confirmed"), "{summary}");
    let (truth, _) = ok(&["eval", "truth", &log, &path("m/trajectory.tum")]);
    let (rmse, max) = (number_after(&truth, "ATE RMSE "), number_after(&truth, ", max "));
    assert!(rmse < 0.5 && max < 1.5, "{truth}");
}

/// A temporary folder holding `s.mcap`: `seconds` of `rfidbot sim seed-test1`.
fn simulated_hallway(seconds: &str) -> (tempfile::TempDir, String) {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("s.mcap").display().to_string();
    ok(&["sim", "seed-test1", "-o", &log, "--duration", seconds, "-q"]);
    (dir, log)
}

#[test]
fn the_map_is_the_same_on_one_thread_as_on_several() {
    let (dir, log) = simulated_hallway("60");
    let mapped = |threads: &str| {
        let out_dir = dir.path().join(format!("on{threads}"));
        ok(&["map", &log, "-o", out_dir.to_str().unwrap(), "-q", "--polish", "--threads", threads]);
        ["map.pgm", "trajectory.tum"].map(|f| std::fs::read(out_dir.join(f)).unwrap())
    };
    assert!(mapped("1") == mapped("3"), "the same map and trajectory on 1 and 3 threads");
    let none = dir.path().join("none").display().to_string();
    assert_eq!(rfidbot(&["map", &log, "-o", &none, "--threads", "0"]).status.code(), Some(2));
}

#[test]
fn map_writes_a_map_server_map_a_trajectory_and_a_preview() {
    // Out along the featureless hallway and back: the return leg looks like the way out
    // shifted, and a loop closure that believed it would bend the map by metres.
    let (dir, log) = simulated_hallway("60");
    let out_dir = dir.path().join("map");
    let (out, _) = ok(&["map", &log, "-o", out_dir.to_str().unwrap(), "-q", "--timings"]);
    assert!(out.contains("mapped 601 scans ("), "{out}");
    let keys: usize = out.split(" key scans").next().unwrap().rsplit('(').next().unwrap().parse().unwrap();
    assert!(keys > 100 && keys < 601, "a key scan every 0.1 m of the 20 m driven: {out}");
    // The hallway's walls hardly ever measure how far the robot went (only about its end,
    // where it turns back): the distance scale is learnt from a metre or two of segments at
    // most and stays within a per cent of nominal.
    let after = |key: &str| out.split(key).nth(1).and_then(|r| r.split([',', ' ']).next()).unwrap();
    let scale: f64 = after("odometry as measured by the scans: distance ×").parse().unwrap();
    let metres: f64 = out.split(" m and ").next().unwrap().rsplit('(').next().unwrap().parse().unwrap();
    assert!((scale - 1.0).abs() < 0.01 && metres <= 2.0, "×{scale} from {metres} m: {out}");
    // Out and back along one hallway: the return leg passes the way out's submaps.
    assert!(out.contains("final search against "), "{out}");
    // One timing row per scan, the graph growing by a node each.
    let timings = std::fs::read_to_string(out_dir.join("timings.csv")).unwrap();
    let rows: Vec<Vec<f64>> =
        timings.lines().skip(1).map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect();
    assert_eq!(rows.len(), 601);
    assert!(rows.iter().enumerate().all(|(k, r)| r[0] == k as f64 && r[2] == k as f64 + 1.0 && r[1] >= 0.0));
    let yaml = std::fs::read_to_string(out_dir.join("map.yaml")).unwrap();
    assert!(yaml.contains("image: map.pgm") && yaml.contains("resolution: 0.05"), "{yaml}");
    assert!(std::fs::read(out_dir.join("map.pgm")).unwrap().starts_with(b"P5"));
    assert!(out_dir.join("map.png").exists());
    let tum = out_dir.join("trajectory.tum");
    assert_eq!(std::fs::read_to_string(&tum).unwrap().lines().filter(|l| !l.starts_with('#')).count(), 601);
    let (truth, _) = ok(&["eval", "truth", &log, tum.to_str().unwrap()]);
    let rmse = number_after(&truth, "ATE RMSE ");
    assert!(rmse < 0.06, "{truth}");
    let plain = dir.path().join("plain");
    let (out, _) = ok(&[
        "map",
        &log,
        "-o",
        plain.to_str().unwrap(),
        "-q",
        "--no-odometry-calibration",
        "--no-final-closures",
    ]);
    assert!(!out.contains("odometry as measured") && !out.contains("final search"), "{out}");
    // The same log mapped as a sparse one: a scan a second, from half a second in.
    let sparse = dir.path().join("sparse");
    let (out, _) =
        ok(&["map", &log, "-o", sparse.to_str().unwrap(), "-q", "--every", "1", "--every-offset", "0.5"]);
    assert!(
        out.contains("kept 60 of 601 scans, one every 1 s") && out.contains("mapped 60 scans ("),
        "{out}"
    );
    let sparse_tum = sparse.join("trajectory.tum");
    let (truth, _) = ok(&["eval", "truth", &log, sparse_tum.to_str().unwrap()]);
    assert!(number_after(&truth, "ATE RMSE ") < 0.1, "{truth}");
    let times = |path: &std::path::Path| -> Vec<f64> {
        let text = std::fs::read_to_string(path).unwrap();
        text.lines().skip(1).map(|l| l.split(' ').next().unwrap().parse().unwrap()).collect()
    };
    let (all, kept) = (times(&tum), times(&sparse_tum));
    let due = all.iter().find(|&&t| t - all[0] >= 0.5).unwrap();
    assert_eq!(kept[0], *due, "the first scan kept is the first 0.5 s in");
    assert!(kept.windows(2).all(|w| w[1] - w[0] > 0.5 && w[1] - w[0] < 1.5), "{kept:?}");
    for (args, code, says) in [
        (&["--every", "0"][..], 1, "--every must be a number of seconds over 0"),
        (&["--every", "1", "--every-offset", "100"][..], 1, "no laser scans 100 s or more after its first"),
        (&["--every-offset", "1"][..], 2, "--every"),
    ] {
        let bad = rfidbot(&[&["map", &log, "-o", sparse.to_str().unwrap(), "-q"][..], args].concat());
        assert_eq!(bad.status.code(), Some(code), "{args:?}");
        assert!(text(&bad.stderr).contains(says), "{args:?}: {}", text(&bad.stderr));
    }
    let q = dir.path().join("q.pgm");
    let (qout, _) = ok(&["quantize", out_dir.join("map.pgm").to_str().unwrap(), "-o", q.to_str().unwrap()]);
    assert!(qout.contains("background 205"), "{qout}");
}

#[test]
fn the_laser_mount_survives_a_conversion_to_carmen() {
    // The simulated URG sits 0.13 m ahead of the robot's centre, on /tf in the MCAP log. A
    // CARMEN log has no /tf: its scans carry the laser's pose beside the odometry instead.
    let (dir, log) = simulated_hallway("20");
    let clf = dir.path().join("s.clf").display().to_string();
    ok(&["convert", &log, &clf]);
    let mount = "laser at x 0.130 m, y 0.000 m, 0.0° on the robot";
    let (out, _) = ok(&["map", &log, "-o", dir.path().join("a").to_str().unwrap(), "-q"]);
    assert!(out.contains(&format!("{mount} (the log's base_link → laser transform)")), "{out}");
    let (out, _) = ok(&["map", &clf, "-o", dir.path().join("b").to_str().unwrap(), "-q"]);
    assert!(out.contains(&format!("{mount} (the scans' laser poses in the log)")), "{out}");
    let (out, _) = ok(&["map", &clf, "-o", dir.path().join("c").to_str().unwrap(), "-q", "--laser-x", "0.2"]);
    assert!(out.contains("laser at x 0.200 m, y 0.000 m, 0.0° on the robot (--laser-x)"), "{out}");
}

#[test]
fn a_raw_laser_log_maps_as_its_twin_with_poses_and_reads_its_mount() {
    // The same 150 Intel scans as `FLASER` lines (the pose in each) and as `RAWLASER1` lines
    // (no pose: the odometry from the `ODOM` lines, at the same times).
    let Some(drift) = shared("intel-drift.clf.gz") else { return };
    let dir = tempfile::tempdir().unwrap();
    let clf = dir.path().join("all.clf");
    ok(&["convert", &drift, clf.to_str().unwrap()]);
    let all = std::fs::read_to_string(&clf).unwrap();
    let (mut flaser, mut raw) = (String::new(), String::new());
    for line in all.lines().filter(|l| !l.starts_with('#')).take(300) {
        flaser.push_str(line);
        flaser.push('\n');
        let f: Vec<&str> = line.split_whitespace().collect();
        if f[0] == "FLASER" {
            let n: usize = f[1].parse().unwrap();
            let (ranges, trailer) = (&f[2..2 + n], &f[2 + n + 6..]);
            // FLASER's geometry written out: 180 readings from −90° at 1°, the SICK's 81.83 m.
            raw.push_str(&format!(
                "RAWLASER1 0 {} {} {} 81.83 0.01 0 {n} {} 0 {}\n",
                -std::f64::consts::FRAC_PI_2,
                std::f64::consts::PI,
                std::f64::consts::PI / 180.0,
                ranges.join(" "),
                trailer.join(" ")
            ));
        } else {
            raw.push_str(line);
            raw.push('\n');
        }
    }
    assert_eq!(raw.matches("RAWLASER1").count(), 150);
    let write = |name: &str, text: &str| {
        let path = dir.path().join(name);
        std::fs::write(&path, text).unwrap();
        path.display().to_string()
    };
    let map = |log: &str, out: &str| {
        let out_dir = dir.path().join(out);
        let (stdout, _) = ok(&["map", log, "-o", out_dir.to_str().unwrap(), "-q"]);
        (stdout, std::fs::read_to_string(out_dir.join("trajectory.tum")).unwrap())
    };
    let (_, with_poses) = map(&write("flaser.clf", &flaser), "a");
    let (out, without) = map(&write("raw.log", &raw), "b");
    assert!(out.contains("mapped 150 scans"), "{out}");
    assert_eq!(with_poses, without, "the same scans and odometry, the same trajectory");
    // CARMEN's logger writes both for every scan: the posed ones are mapped, once each.
    let both = write("both.log", &format!("{flaser}{raw}"));
    let (out, twice) = map(&both, "c");
    assert!(out.contains("mapped 150 scans"), "{out}");
    assert_eq!(twice, with_poses);
    // Without poses, the mount comes from the PARAM lines.
    let param =
        "PARAM robot_frontlaser_offset 0.1 nohost 0\nPARAM robot_frontlaser_side_offset 0.02 nohost 0\n";
    let (out, _) = map(&write("param.log", &format!("{param}{raw}")), "d");
    assert!(
        out.contains(
            "laser at x 0.100 m, y 0.020 m, 0.0° on the robot (the log's base_link → laser transform)"
        ),
        "{out}"
    );
}

#[test]
fn heatmap_places_reads_on_the_path_and_locates_the_tags() {
    let (dir, log) = simulated_hallway("20");
    let out_dir = dir.path().join("hm");
    let (out, _) = ok(&["heatmap", &log, "-o", out_dir.to_str().unwrap()]);
    assert!(out.contains("from /ground_truth/pose"), "{out}");
    assert!(out.contains("tag position error against ground truth"), "{out}");
    let csv = std::fs::read_to_string(out_dir.join("tags.csv")).unwrap();
    let rows: Vec<Vec<&str>> = csv.lines().skip(1).map(|l| l.split(',').collect()).collect();
    assert!(!rows.is_empty(), "{csv}");
    for r in &rows {
        assert_eq!(r.len(), 10, "{r:?}");
        assert!(out_dir.join(format!("heatmap-{}.png", r[0])).exists());
    }
    // The tags hang on the hallway's wall at x = 3.0 … 7.9 m; in 20 s the robot drives past
    // the first four. Along the hallway those are placed within a metre, inside the hallway
    // (which side of it a forward-facing antenna driving straight cannot tell).
    let passed: Vec<&Vec<&str>> =
        rows.iter().filter(|r| !r[1].is_empty() && r[7].parse::<f64>().unwrap() < 6.5).collect();
    assert!(passed.len() >= 3, "{csv}");
    for r in passed {
        let (x, y, true_x): (f64, f64, f64) =
            (r[1].parse().unwrap(), r[2].parse().unwrap(), r[7].parse().unwrap());
        assert!((x - true_x).abs() < 1.0 && y.abs() < 1.1, "{r:?}");
    }
    // On the SLAM map: the poses from its trajectory, the map drawn under the heat.
    let map_dir = dir.path().join("map");
    ok(&["map", &log, "-o", map_dir.to_str().unwrap(), "-q"]);
    let on_map = dir.path().join("on-map");
    let (out, _) = ok(&[
        "heatmap",
        &log,
        "--trajectory",
        map_dir.join("trajectory.tum").to_str().unwrap(),
        "--map",
        map_dir.join("map.yaml").to_str().unwrap(),
        "-o",
        on_map.to_str().unwrap(),
    ]);
    assert!(out.contains("path aligned onto the true path"), "{out}");
    let png = image::open(on_map.join(format!("heatmap-{}.png", rows[0][0]))).unwrap().to_rgb8();
    assert!(png.pixels().any(|p| p.0 == [255, 255, 255]), "the map's free space is drawn");
    let out = rfidbot(&["heatmap", "/nonexistent.mcap", "-o", out_dir.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    assert!(text(&out.stderr).contains("/nonexistent.mcap"), "{}", text(&out.stderr));
}

#[test]
fn run_reports_a_configured_camera_that_is_missing_and_requiring_it_fails() {
    use rfidbot_msgs::Message;
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("robot.toml");
    std::fs::write(&config, "[camera]\ndevice = \"/nonexistent/video9\"\n").unwrap();
    let path = dir.path().join("cam.mcap");
    let base = ["run", "--sim", "seed-test1", "--duration", "3", "-q", "--config", config.to_str().unwrap()];
    // Not required: the run goes on and the camera's trouble is on /diagnostics.
    let (out, _) = ok(&[&base[..], &["-o", path.to_str().unwrap()]].concat());
    assert!(out.contains("camera: error no camera at /nonexistent/video9"), "{out}");
    let log = read_mcap(&path);
    assert!(log.records.iter().any(
        |r| matches!(&r.message, Message::Diagnostics(d) if d.device == "camera" && d.level == "error")
    ));
    // Required: the run fails, saying why.
    let path2 = dir.path().join("cam2.mcap");
    let out = rfidbot(&[&base[..], &["--require", "camera", "-o", path2.to_str().unwrap()]].concat());
    assert_eq!(out.status.code(), Some(1));
    assert!(
        text(&out.stderr).contains("required device failed: camera: no camera at"),
        "{}",
        text(&out.stderr)
    );
}
