//! A log in memory, and what reading or writing it reported.

use std::collections::BTreeMap;

use rfidbot_msgs::{Message, Pose2, Record};

use crate::ReadError;
use crate::mcap_log::{BASE_FRAME, LASER_FRAME};

/// The laser's mount on the robot as the records give it: the first base_link → laser
/// transform among them.
pub fn laser_mount(records: &[Record]) -> Option<Pose2> {
    records.iter().find_map(|r| match &r.message {
        Message::Transform(t) if t.parent == BASE_FRAME && t.child == LASER_FRAME => Some(t.pose),
        _ => None,
    })
}

/// How to read.
#[derive(Clone, Copy, Debug, Default)]
pub struct ReadOptions {
    /// Skip bad lines (or undecodable messages) and count them instead of failing.
    pub lenient: bool,
    /// Read only the records on these topics; `None` reads all. The others are passed over
    /// unread (an MCAP message is not decoded), neither counted nor checked: a command that
    /// maps scans need not decode a run's camera frames.
    pub topics: Option<&'static [&'static str]>,
}

impl ReadOptions {
    /// Whether records on `topic` are to be read.
    pub fn wants(&self, topic: &str) -> bool {
        self.topics.is_none_or(|t| t.contains(&topic))
    }
}

/// What the consumer of records handed over one by one ([`crate::read_file_until`],
/// [`crate::read_file_entries`]) wants after each.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Next {
    /// The next record.
    More,
    /// No more on this record's topic: the rest of them are passed over unread (an MCAP
    /// message not decoded), as a topic not asked for (a command that wanted a run's first
    /// laser mount from /tf need not decode a transform for every odometry reading).
    DoneWithTopic,
    /// Nothing more: the reading ends here, with what was read so far reported.
    Stop,
}

/// What a reader noticed besides the records.
#[derive(Debug, Default)]
pub struct ReadReport {
    /// Lines or messages skipped on purpose (other interfaces, unknown types), by what they were.
    pub skipped: BTreeMap<String, usize>,
    /// Lines or messages skipped because they were bad (only with [`ReadOptions::lenient`]).
    pub bad: usize,
    /// The first bad line's error, when `bad > 0`.
    pub first_bad: Option<ReadError>,
    /// Where the input was cut short, if it was; everything before it was read.
    pub damage: Option<String>,
}

impl ReadReport {
    /// Counts one skipped item of the given kind.
    pub fn skip(&mut self, what: impl Into<String>) {
        *self.skipped.entry(what.into()).or_default() += 1;
    }
}

/// Records read from one source, in the order the source holds them.
#[derive(Debug, Default)]
pub struct Log {
    /// The records.
    pub records: Vec<Record>,
    /// What the reader noticed.
    pub report: ReadReport,
}

/// How to write.
#[derive(Clone, Debug, Default)]
pub struct WriteOptions {
    /// MCAP: add a `/tf` transform `odom → base_link` for every odometry record, so Foxglove's 3D
    /// panel can place the scans (skipped when the records already carry `odom → base_link`).
    pub derive_tf: bool,
    /// TUM: the topic whose poses make the trajectory (default: the first of
    /// `/localization/pose`, `/ground_truth/pose`, `/odom`, `/scan` present).
    pub pose_topic: Option<String>,
}

/// What a writer did.
#[derive(Debug, Default)]
pub struct WriteReport {
    /// Records written.
    pub written: usize,
    /// Records the format cannot hold, by topic.
    pub unrepresentable: BTreeMap<String, usize>,
}

impl WriteReport {
    /// Counts one record the format cannot hold.
    pub fn cannot_hold(&mut self, topic: &str) {
        *self.unrepresentable.entry(topic.to_owned()).or_default() += 1;
    }
}
