//! Which format a file is in, and reading or writing any of them.

use std::fmt;
use std::io::Read;
use std::path::Path;

use rfidbot_msgs::Record;

use crate::entry::{Decoder, Entry};
use crate::text::maybe_gunzip;
use crate::{
    Log, Next, ReadError, ReadOptions, ReadReport, WriteOptions, WriteReport, carmen, mcap_log, player,
    rfid_log, tum,
};

/// A log format rfidbot reads and writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// Player 2.x text log (`laser`, `position2d`).
    Player,
    /// The 2009 report's RFID log.
    RfidLog,
    /// CARMEN log.
    Carmen,
    /// MCAP with Foxglove JSON schemas.
    Mcap,
    /// TUM trajectory.
    Tum,
}

impl Format {
    /// Every format, in the order `--help` lists them.
    pub const ALL: [Format; 5] = [Format::Player, Format::RfidLog, Format::Carmen, Format::Mcap, Format::Tum];

    /// The name used on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Format::Player => "player",
            Format::RfidLog => "rfid",
            Format::Carmen => "carmen",
            Format::Mcap => "mcap",
            Format::Tum => "tum",
        }
    }

    /// The format of a command-line name.
    pub fn from_name(name: &str) -> Option<Format> {
        Format::ALL.into_iter().find(|f| f.name() == name)
    }

    /// The format a file name says, when its extension is unambiguous (`.mcap`, `.tum`,
    /// `.clf`, `.clf.gz`).
    pub fn from_path(path: &Path) -> Option<Format> {
        let name = path.file_name()?.to_str()?.to_ascii_lowercase();
        let name = name.strip_suffix(".gz").unwrap_or(&name);
        let ext = name.rsplit_once('.')?.1;
        match ext {
            "mcap" => Some(Format::Mcap),
            "tum" => Some(Format::Tum),
            "clf" | "carmen" => Some(Format::Carmen),
            "player" => Some(Format::Player),
            "rfid" => Some(Format::RfidLog),
            _ => None,
        }
    }

    /// Guesses the format from the content (for `.log`, `.txt` and other ambiguous names):
    /// the first lines that are not comments decide.
    pub fn sniff(bytes: &[u8]) -> Option<Format> {
        if bytes.starts_with(mcap::MAGIC) {
            return Some(Format::Mcap);
        }
        let head = &bytes[..bytes.len().min(1 << 20)];
        let (text, _) = maybe_gunzip(head);
        let text = String::from_utf8_lossy(&text[..text.len().min(1 << 20)]);
        let line = text.lines().map(str::trim).find(|l| !l.is_empty() && !l.starts_with('#'))?;
        let fields: Vec<&str> = line.split_whitespace().collect();
        let first = fields[0];
        if first.starts_with(|c: char| c.is_ascii_uppercase())
            && first.chars().all(|c| c.is_ascii_uppercase() || c.is_ascii_digit() || c == '_')
        {
            return Some(Format::Carmen);
        }
        let number = |s: &str| s.parse::<f64>().is_ok();
        if !number(first) {
            return None;
        }
        if fields.len() >= 7 && fields[3].chars().all(|c| c.is_ascii_alphanumeric()) && !number(fields[3]) {
            return Some(Format::Player);
        }
        if fields.len() == 8 && fields.iter().all(|f| number(f)) && fields[1].contains(['.', 'e', 'E']) {
            return Some(Format::Tum);
        }
        if fields.len() >= 2 && fields[1].parse::<usize>().is_ok() {
            return Some(Format::RfidLog);
        }
        None
    }
}

impl fmt::Display for Format {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Reads a log held in memory. `source` names it in errors.
pub fn read_bytes(
    source: &str,
    bytes: &[u8],
    format: Format,
    options: ReadOptions,
) -> Result<Log, ReadError> {
    let mut log = match format {
        Format::Player => player::read(source, bytes, options),
        Format::RfidLog => rfid_log::read(source, bytes, options),
        Format::Carmen => carmen::read(source, bytes, options),
        // MCAP passes over the others' messages undecoded.
        Format::Mcap => return mcap_log::read(source, bytes, options),
        Format::Tum => tum::read(source, bytes, options),
    }?;
    // A text line is parsed to learn its topic; the records not asked for are let go.
    log.records.retain(|r| options.wants(&r.topic));
    Ok(log)
}

/// Reads a log file; `format` overrides the name and content checks.
pub fn read_file(
    path: &Path,
    format: Option<Format>,
    options: ReadOptions,
) -> Result<(Log, Format), ReadError> {
    let mut records = Vec::new();
    let (report, format) = read_file_each(path, format, options, |r| records.push(r))?;
    Ok((Log { records, report }, format))
}

/// [`read_file`], each record handed to `each` as it is read instead of kept: an MCAP file
/// is decoded as it streams in, so what a command does not keep is never in memory at once
/// (a text log is read whole, then handed over record by record).
pub fn read_file_each(
    path: &Path,
    format: Option<Format>,
    options: ReadOptions,
    mut each: impl FnMut(Record),
) -> Result<(ReadReport, Format), ReadError> {
    read_file_until(path, format, options, |r| {
        each(r);
        Next::More
    })
}

/// [`read_file_each`], `each` saying after each record whether it wants more of its topic:
/// the rest of a topic it is done with are passed over (in an MCAP file, not decoded).
pub fn read_file_until(
    path: &Path,
    format: Option<Format>,
    options: ReadOptions,
    each: impl FnMut(Record) -> Next,
) -> Result<(ReadReport, Format), ReadError> {
    let source = path.display().to_string();
    let mut decoder = Decoder::new(&source, options, each);
    let (report, format) = read_file_entries(path, format, options, |e| decoder.take(e))?;
    Ok((decoder.finish(report)?, format))
}

/// Reads a log file, handing each record to `each` as an [`Entry`] that it decodes or passes
/// over: in an MCAP file a message is decoded only when `each` asks. A text log is read whole
/// and parsed (its records come decoded, bad lines counted as [`ReadOptions::lenient`] says),
/// then handed over record by record. `each` says after each whether it wants more of its
/// topic, as for [`read_file_until`].
pub fn read_file_entries(
    path: &Path,
    format: Option<Format>,
    options: ReadOptions,
    mut each: impl FnMut(Entry<'_>) -> Next,
) -> Result<(ReadReport, Format), ReadError> {
    let io = |source| ReadError::Io { path: path.to_owned(), source };
    let source = path.display().to_string();
    let mut file = std::fs::File::open(path).map_err(io)?;
    let len = file.metadata().map_err(io)?.len();
    // What the name does not tell, the first megabyte does.
    let mut head = Vec::new();
    let named = format.or_else(|| Format::from_path(path));
    if named.is_none() {
        (&mut file).take(1 << 20).read_to_end(&mut head).map_err(io)?;
    }
    let Some(format) = named.or_else(|| Format::sniff(&head)) else {
        return Err(ReadError::Format {
            source_name: source,
            message: "cannot tell the log format from its name or first line; name it with --from".into(),
        });
    };
    if format == Format::Mcap {
        // Decoded as it is read: a run's camera frames need not fit in memory.
        let input = std::io::BufReader::with_capacity(1 << 16, std::io::Cursor::new(head).chain(file));
        return mcap_log::read_entries_from(&source, input, len, options, &mut each)
            .map(|report| (report, format));
    }
    let mut bytes = head;
    file.read_to_end(&mut bytes).map_err(io)?;
    let log = read_bytes(&source, &bytes, format, options)?;
    let mut done: Vec<String> = Vec::new();
    for r in log.records {
        if done.contains(&r.topic) {
            continue;
        }
        let topic = r.topic.clone();
        match each(Entry::decoded(r)) {
            Next::More => {}
            Next::DoneWithTopic => done.push(topic),
            Next::Stop => break,
        }
    }
    Ok((log.report, format))
}

/// Writes records in a format into memory.
pub fn write_bytes(
    records: &[Record],
    format: Format,
    options: &WriteOptions,
) -> Result<(Vec<u8>, WriteReport), String> {
    let mut text = String::new();
    let report = match format {
        Format::Player => player::write(records, &mut text),
        Format::RfidLog => rfid_log::write(records, &mut text),
        Format::Carmen => carmen::write(records, &mut text),
        Format::Tum => tum::write(records, options.pose_topic.as_deref(), &mut text),
        Format::Mcap => return write_mcap(records, options),
    };
    Ok((text.into_bytes(), report))
}

fn write_mcap(records: &[Record], options: &WriteOptions) -> Result<(Vec<u8>, WriteReport), String> {
    // Not when the records have the odometry's transforms already (a static one, the laser's
    // mount, leaves the scans still to be placed).
    let derive_tf = options.derive_tf && !records.iter().any(mcap_log::is_odometry_tf);
    let mut recorder = mcap_log::McapRecorder::new(std::io::Cursor::new(Vec::new()))
        .map_err(|e| e.to_string())?
        .derive_tf(derive_tf);
    let mut report = WriteReport::default();
    for record in records {
        recorder
            .write(record)
            .map_err(|e| format!("record at {} s on {}: {e}", record.time, record.topic))?;
        report.written += 1;
    }
    let bytes = recorder.finish().map_err(|e| e.to_string())?.into_inner();
    Ok((bytes, report))
}

/// Writes records to a file, via a temporary file beside it so a failure leaves no half file.
/// Fails, writing nothing, when there are records but the format can hold none of them.
pub fn write_file(
    path: &Path,
    records: &[Record],
    format: Format,
    options: &WriteOptions,
) -> Result<WriteReport, String> {
    let (bytes, report) = write_bytes(records, format, options)?;
    if report.written == 0 && !records.is_empty() {
        let topics: Vec<String> = report.unrepresentable.keys().cloned().collect();
        return Err(format!(
            "a {format} log can hold none of the {} records (topics {}); nothing was written",
            records.len(),
            topics.join(", ")
        ));
    }
    let gz = path.extension().is_some_and(|e| e == "gz");
    let bytes = if gz && format != Format::Mcap {
        use std::io::Write as _;
        let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
        enc.write_all(&bytes).and_then(|_| enc.finish()).map_err(|e| format!("{}: {e}", path.display()))?
    } else {
        bytes
    };
    let tmp = partial(path);
    std::fs::write(&tmp, &bytes).and_then(|_| std::fs::rename(&tmp, path)).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        format!("{}: {e}", path.display())
    })?;
    Ok(report)
}

/// The temporary file a file is written as, beside it, until it is whole.
fn partial(path: &Path) -> std::path::PathBuf {
    path.with_file_name(format!(
        ".{}.partial",
        path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
    ))
}

/// An MCAP file written record by record as they come (a log too large to hold), via a
/// temporary file beside it: [`McapFile::finish`] puts it in place; dropped unfinished (an
/// error on the way), it leaves nothing.
pub struct McapFile {
    path: std::path::PathBuf,
    tmp: std::path::PathBuf,
    recorder: Option<mcap_log::McapRecorder<std::io::BufWriter<std::fs::File>>>,
    report: WriteReport,
}

impl McapFile {
    /// Starts writing `path`; with `options.derive_tf`, `/odom` records get their `/tf` until
    /// the records bring their own ([`mcap_log::McapRecorder::derive_tf`]).
    pub fn create(path: &Path, options: &WriteOptions) -> Result<Self, String> {
        let tmp = partial(path);
        let file = std::fs::File::create(&tmp).map_err(|e| format!("{}: {e}", path.display()))?;
        let recorder = mcap_log::McapRecorder::new(std::io::BufWriter::with_capacity(1 << 16, file))
            .map_err(|e| format!("{}: {e}", path.display()))?
            .derive_tf(options.derive_tf);
        Ok(McapFile { path: path.to_owned(), tmp, recorder: Some(recorder), report: WriteReport::default() })
    }

    /// Writes one record.
    pub fn write(&mut self, record: &Record) -> Result<(), String> {
        let recorder = self.recorder.as_mut().expect("only finish takes the recorder, and self with it");
        recorder.write(record).map_err(|e| {
            format!("{}: record at {} s on {}: {e}", self.path.display(), record.time, record.topic)
        })?;
        self.report.written += 1;
        Ok(())
    }

    /// Finishes the file and puts it in place.
    pub fn finish(mut self) -> Result<WriteReport, String> {
        let recorder = self.recorder.take().expect("only finish takes the recorder");
        let done = (|| -> Result<(), String> {
            let writer = recorder.finish().map_err(|e| e.to_string())?;
            let file = writer.into_inner().map_err(|e| e.error().to_string())?;
            file.sync_all().and_then(|_| std::fs::rename(&self.tmp, &self.path)).map_err(|e| e.to_string())
        })();
        if let Err(e) = done {
            let _ = std::fs::remove_file(&self.tmp);
            return Err(format!("{}: {e}", self.path.display()));
        }
        Ok(std::mem::take(&mut self.report))
    }
}

impl Drop for McapFile {
    fn drop(&mut self) {
        if self.recorder.is_some() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_mcap_file_is_in_place_only_once_finished() {
        use rfidbot_msgs::{Message, Pose2, PoseStamped, Time};
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("run.mcap");
        let pose = |n: i64| {
            let p = PoseStamped { frame_id: "map".into(), pose: Pose2::new(n as f64, 0.0, 0.0) };
            Record::new(Time::from_nanos(n), "/pose", Message::Pose(p))
        };
        let names = || -> Vec<String> {
            std::fs::read_dir(dir.path())
                .unwrap()
                .map(|e| e.unwrap().file_name().to_string_lossy().into())
                .collect()
        };
        let mut file = McapFile::create(&path, &WriteOptions::default()).unwrap();
        file.write(&pose(1)).unwrap();
        file.write(&pose(2)).unwrap();
        assert_eq!(names(), [".run.mcap.partial"]);
        assert_eq!(file.finish().unwrap().written, 2);
        assert_eq!(names(), ["run.mcap"]);
        let (log, _) = read_file(&path, None, ReadOptions::default()).unwrap();
        assert_eq!(log.records, [pose(1), pose(2)]);
        // Dropped unfinished (an error on the way): the file before it stays, nothing beside it.
        let mut file = McapFile::create(&path, &WriteOptions::default()).unwrap();
        file.write(&pose(3)).unwrap();
        drop(file);
        assert_eq!(names(), ["run.mcap"]);
        assert_eq!(read_file(&path, None, ReadOptions::default()).unwrap().0.records.len(), 2);
        let bad = McapFile::create(&dir.path().join("no-such-dir/x.mcap"), &WriteOptions::default());
        assert!(bad.err().unwrap().contains("no-such-dir"));
    }

    #[test]
    fn a_topic_the_reader_is_done_with_is_passed_over_in_every_format() {
        use rfidbot_msgs::{Message, Odometry, Pose2, PoseStamped, Time, topics};
        // Odometry and poses, interleaved; the consumer is done with /odom after its first.
        let records: Vec<Record> = (1..=6)
            .map(|n| {
                let t = Time::from_secs_f64(n as f64);
                let pose = Pose2::new(n as f64, 0.0, 0.0);
                if n % 2 == 1 {
                    Record::new(t, topics::ODOM, Message::Odometry(Odometry { pose, ..Odometry::default() }))
                } else {
                    Record::new(t, "/pose", Message::Pose(PoseStamped { frame_id: "map".into(), pose }))
                }
            })
            .collect();
        let dir = tempfile::tempdir().unwrap();
        for (name, format, expected) in [
            (
                "run.mcap",
                Format::Mcap,
                vec![records[0].clone(), records[1].clone(), records[3].clone(), records[5].clone()],
            ),
            // CARMEN keeps the odometry only: the first of it.
            ("run.clf", Format::Carmen, vec![records[0].clone()]),
        ] {
            let path = dir.path().join(name);
            write_file(&path, &records, format, &WriteOptions::default()).unwrap();
            let mut seen = Vec::new();
            read_file_until(&path, None, ReadOptions::default(), |r| {
                let done = if r.topic == topics::ODOM { Next::DoneWithTopic } else { Next::More };
                seen.push(r);
                done
            })
            .unwrap();
            assert_eq!(seen, expected, "{name}");
            // And all of it when the consumer wants more.
            let mut all = 0;
            read_file_each(&path, None, ReadOptions::default(), |_| all += 1).unwrap();
            assert_eq!(all, if format == Format::Mcap { 6 } else { 3 }, "{name}");
        }
    }

    #[test]
    fn tells_formats_apart() {
        let cases: [(&str, Option<Format>); 7] = [
            (
                "1245349416.451 16777343 6665 position2d 00 001 001 +01.155 -00.971 -1.736\n",
                Some(Format::Player),
            ),
            ("# comment\nODOM 0 0 0 0 0 0 1.0 h 1.0\n", Some(Format::Carmen)),
            ("1245349397.3 2 00a1 100 00b2 99\n", Some(Format::RfidLog)),
            ("1245349397.3 3 00a1 100 00b2 99 00c3 98\n", Some(Format::RfidLog)),
            ("1.5 0.25 0.5 0 0 0 0 1\n", Some(Format::Tum)),
            ("hello world\n", None),
            ("", None),
        ];
        for (text, want) in cases {
            assert_eq!(Format::sniff(text.as_bytes()), want, "{text:?}");
        }
        assert_eq!(Format::from_path(Path::new("intel-drift.clf.gz")), Some(Format::Carmen));
        assert_eq!(Format::from_path(Path::new("run.MCAP")), Some(Format::Mcap));
        assert_eq!(Format::from_path(Path::new("rawdata.log")), None);
    }

    #[test]
    fn odometry_transforms_are_derived_unless_the_records_have_them() {
        use rfidbot_msgs::{Message, Odometry, Pose2, Time, Transform, topics};
        let tf = |parent: &str, child: &str| {
            let t = Transform { parent: parent.into(), child: child.into(), pose: Pose2::new(0.1, 0.0, 0.0) };
            Record::new(Time::from_secs_f64(1.0), topics::TF, Message::Transform(t))
        };
        let odom =
            Record::new(Time::from_secs_f64(1.0), topics::ODOM, Message::Odometry(Odometry::default()));
        let options = WriteOptions { derive_tf: true, ..WriteOptions::default() };
        let transforms = |records: &[Record]| {
            let (bytes, _) = write_bytes(records, Format::Mcap, &options).unwrap();
            let log = read_bytes("x.mcap", &bytes, Format::Mcap, ReadOptions::default()).unwrap();
            log.records.iter().filter(|r| r.topic == topics::TF).count()
        };
        // The laser's mount alone: the odometry's transform is still added.
        assert_eq!(transforms(&[tf("base_link", "laser"), odom.clone()]), 2);
        // The odometry's own transform is there: nothing is added.
        assert_eq!(transforms(&[tf("odom", "base_link"), odom.clone()]), 1);
        assert_eq!(transforms(&[odom]), 1);
    }
}
