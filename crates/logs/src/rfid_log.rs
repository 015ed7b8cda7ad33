//! The 2009 report's RFID log (§VII, `rfid.cpp`): one line per read cycle,
//! `<unix epoch> <n tags> <hex id> <strength> ...`.

use std::fmt::Write as _;

use rfidbot_msgs::{Epc, Message, Record, TagRead, TagReads, topics};

use crate::text::{Fields, Line, exact_time, read_lines};
use crate::{Log, ReadError, ReadOptions, WriteReport};

pub(crate) fn read(source: &str, bytes: &[u8], options: ReadOptions) -> Result<Log, ReadError> {
    read_lines(source, bytes, options, parse_line)
}

fn parse_line(line: &str, out: &mut Vec<Record>) -> Result<Line, String> {
    let mut f = Fields::new(line);
    let time = f.time("the time")?;
    let count: usize = f.parse("the number of tags")?;
    if f.remaining() != 2 * count {
        return Err(format!(
            "the line says {count} tags (id and strength each), but {} fields follow",
            f.remaining()
        ));
    }
    let mut reads = Vec::with_capacity(count);
    for _ in 0..count {
        let id = f.text("a tag id")?;
        let epc: Epc = id.parse().map_err(|e| format!("tag id {id:?}: {e}"))?;
        let strength = f.text("a strength")?;
        let rssi_dbm = match strength.parse::<i16>() {
            Ok(v) => v,
            Err(_) => strength
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite() && v.abs() <= f64::from(i16::MAX))
                .map(|v| v.round() as i16)
                .ok_or_else(|| format!("expected a strength after tag {id}, found {strength:?}"))?,
        };
        reads.push(TagRead { epc, rssi_dbm, antenna: 0, frequency_khz: None, read_count: 1 });
    }
    out.push(Record::new(time, topics::RFID_READS, Message::TagReads(TagReads { reads })));
    Ok(Line::Records)
}

pub(crate) fn write(records: &[Record], out: &mut String) -> WriteReport {
    let mut report = WriteReport::default();
    for record in records {
        match &record.message {
            Message::TagReads(cycle) => {
                write!(out, "{} {}", exact_time(record.time), cycle.reads.len())
                    .expect("writing to a String");
                for read in &cycle.reads {
                    write!(out, " {} {}", read.epc, read.rssi_dbm).expect("writing to a String");
                }
                out.push('\n');
                report.written += 1;
            }
            _ => report.cannot_hold(&record.topic),
        }
    }
    report
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_a_cycle_and_an_empty_one() {
        let text = "1245349397.312 2 00000000000000000000001144 100 0000000000000000000000114d 99\n\
                    1245349397.362 0\n";
        let log = read("tags.log", text.as_bytes(), ReadOptions::default()).unwrap();
        assert_eq!(log.records.len(), 2);
        let Message::TagReads(c) = &log.records[0].message else { panic!() };
        assert_eq!(c.reads[1].epc.as_str(), "0000000000000000000000114d");
        assert_eq!(c.reads[1].rssi_dbm, 99);
        let Message::TagReads(c) = &log.records[1].message else { panic!() };
        assert!(c.reads.is_empty());
    }

    #[test]
    fn bad_lines_say_what_is_wrong() {
        let cases = [
            ("1.0 2 aa 5\n", "says 2 tags"),
            ("1.0 1 xyz 5\n", "non-hexadecimal"),
            ("1.0 1 aa strong\n", "expected a strength after tag aa"),
            ("now 0\n", "expected the time in seconds"),
        ];
        for (text, want) in cases {
            let err = read("t", text.as_bytes(), ReadOptions::default()).unwrap_err().to_string();
            assert!(err.starts_with("t:1: ") && err.contains(want), "{text:?}: {err}");
        }
    }
}
