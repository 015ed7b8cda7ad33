//! What is in a log: per-topic counts and rates (`rfidbot info`) and the unique tags in the
//! order first seen (`rfidbot tags`, the report's QuickRFIDView).

use std::collections::BTreeMap;
use std::collections::HashMap;

use rfidbot_msgs::{Epc, Message, MessageKind, Record, Time};

/// One topic of a log.
#[derive(Clone, Debug, PartialEq)]
pub struct TopicSummary {
    /// The topic.
    pub topic: String,
    /// The kind of its messages (the first one's, if mixed).
    pub kind: MessageKind,
    /// How many records.
    pub count: usize,
    /// First record's time.
    pub first: Time,
    /// Last record's time.
    pub last: Time,
}

impl TopicSummary {
    /// Mean rate over the topic's own span, Hz (0 with fewer than two records).
    pub fn rate_hz(&self) -> f64 {
        let span = self.last.secs_since(self.first);
        if self.count < 2 || span <= 0.0 { 0.0 } else { (self.count - 1) as f64 / span }
    }
}

/// Per-topic summaries, sorted by topic name.
pub fn topics(records: &[Record]) -> Vec<TopicSummary> {
    let mut tally = TopicTally::default();
    records.iter().for_each(|r| tally.add(r));
    tally.finish()
}

/// [`topics`] taken a record at a time, for a log too large to hold.
#[derive(Debug, Default)]
pub struct TopicTally {
    by_topic: BTreeMap<String, TopicSummary>,
}

impl TopicTally {
    /// Counts one record.
    pub fn add(&mut self, r: &Record) {
        let s = match self.by_topic.get_mut(&r.topic) {
            Some(s) => s,
            None => self.by_topic.entry(r.topic.clone()).or_insert(TopicSummary {
                topic: r.topic.clone(),
                kind: r.message.kind(),
                count: 0,
                first: r.time,
                last: r.time,
            }),
        };
        s.count += 1;
        s.first = s.first.min(r.time);
        s.last = s.last.max(r.time);
    }

    /// The summaries, sorted by topic name.
    pub fn finish(self) -> Vec<TopicSummary> {
        self.by_topic.into_values().collect()
    }
}

/// One unique tag.
#[derive(Clone, Debug, PartialEq)]
pub struct TagSummary {
    /// Integer id: the order in which the tag was first seen, from 0.
    pub id: usize,
    /// The EPC.
    pub epc: Epc,
    /// Reads of the tag (summing each cycle's read count).
    pub reads: u64,
    /// Cycles in which the tag was seen.
    pub cycles: usize,
    /// Strongest RSSI seen.
    pub max_rssi: i16,
    /// When it was first seen.
    pub first_seen: Time,
}

/// Every tag of the log's read cycles, in the order first seen.
pub fn tags(records: &[Record]) -> Vec<TagSummary> {
    let mut order: Vec<TagSummary> = Vec::new();
    let mut index: HashMap<Epc, usize> = HashMap::new();
    for r in records {
        let Message::TagReads(cycle) = &r.message else { continue };
        for read in &cycle.reads {
            let i = *index.entry(read.epc.clone()).or_insert_with(|| {
                order.push(TagSummary {
                    id: order.len(),
                    epc: read.epc.clone(),
                    reads: 0,
                    cycles: 0,
                    max_rssi: read.rssi_dbm,
                    first_seen: r.time,
                });
                order.len() - 1
            });
            let t = &mut order[i];
            t.reads += u64::from(read.read_count.max(1));
            t.cycles += 1;
            t.max_rssi = t.max_rssi.max(read.rssi_dbm);
        }
    }
    order
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Format, ReadOptions, read_bytes};

    #[test]
    fn tags_in_first_seen_order_with_counts() {
        // Test 1 of the report: the third tag was seen before the second.
        let text = "10.0 1 1144 90\n10.1 2 1144 100 1170 97\n10.2 2 1141 94 1170 100\n10.3 0\n";
        let log = read_bytes("t", text.as_bytes(), Format::RfidLog, ReadOptions::default()).unwrap();
        let t = tags(&log.records);
        let ids: Vec<_> = t.iter().map(|t| (t.id, t.epc.as_str(), t.reads, t.max_rssi)).collect();
        assert_eq!(ids, vec![(0, "1144", 2, 100), (1, "1170", 2, 100), (2, "1141", 1, 94)]);
        assert_eq!(t[1].first_seen, Time::from_nanos(10_100_000_000));
    }

    #[test]
    fn topic_rates() {
        let text = "10.0 0\n10.5 0\n11.0 0\n";
        let log = read_bytes("t", text.as_bytes(), Format::RfidLog, ReadOptions::default()).unwrap();
        let s = topics(&log.records);
        assert_eq!(s.len(), 1);
        assert_eq!((s[0].count, s[0].rate_hz()), (3, 2.0));
    }
}
