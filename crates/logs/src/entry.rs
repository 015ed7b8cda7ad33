//! Records as a reader comes to them, before their messages are decoded.

use std::borrow::Cow;

use rfidbot_msgs::{Message, Record, Time};

use crate::{Next, ReadError, ReadOptions, ReadReport, mcap_log};

/// A record as the reader came to it, its message not yet decoded where decoding is the work
/// (an MCAP message's JSON; a text log's line is parsed to learn its topic, so it comes
/// decoded). A command that needs only some of a topic's records (the odometry at each laser
/// scan's time, of a log that has it 13 times as often) decodes those and passes over the rest
/// ([`crate::read_file_entries`]); a message never decoded is never checked.
#[derive(Clone, Debug)]
pub struct Entry<'a> {
    time: Time,
    topic: Cow<'a, str>,
    body: Body<'a>,
}

#[derive(Clone, Debug)]
enum Body<'a> {
    Decoded(Message),
    /// An MCAP message: its schema's name, its JSON, and which message of the file it is.
    Json {
        schema: Cow<'a, str>,
        data: Cow<'a, [u8]>,
        index: usize,
    },
}

impl<'a> Entry<'a> {
    /// A record already decoded.
    pub(crate) fn decoded(record: Record) -> Entry<'static> {
        Entry { time: record.time, topic: Cow::Owned(record.topic), body: Body::Decoded(record.message) }
    }

    /// The `index`th message of an MCAP file (counted from 1), JSON of a schema
    /// [`mcap_log::reads`].
    pub(crate) fn json(time: Time, topic: &'a str, schema: &'a str, data: &'a [u8], index: usize) -> Self {
        Entry {
            time,
            topic: Cow::Borrowed(topic),
            body: Body::Json { schema: Cow::Borrowed(schema), data: Cow::Borrowed(data), index },
        }
    }

    /// When it was recorded.
    pub fn time(&self) -> Time {
        self.time
    }

    /// Its topic.
    pub fn topic(&self) -> &str {
        &self.topic
    }

    /// The entry with its bytes copied out of the reader's buffer, to be decoded later.
    pub fn into_owned(self) -> Entry<'static> {
        let body = match self.body {
            Body::Decoded(m) => Body::Decoded(m),
            Body::Json { schema, data, index } => Body::Json {
                schema: Cow::Owned(schema.into_owned()),
                data: Cow::Owned(data.into_owned()),
                index,
            },
        };
        Entry { time: self.time, topic: Cow::Owned(self.topic.into_owned()), body }
    }

    /// The record; an error naming `source` and the message when it does not decode.
    pub fn decode(self, source: &str) -> Result<Record, ReadError> {
        let message = match self.body {
            Body::Decoded(m) => m,
            Body::Json { schema, data, index } => {
                mcap_log::decode(&schema, &data).map_err(|message| ReadError::Binary {
                    source_name: source.into(),
                    place: format!("message {index} on {}", self.topic),
                    message,
                })?
            }
        };
        Ok(Record::new(self.time, self.topic.into_owned(), message))
    }
}

/// Decodes every entry for a consumer of records, as the readers do: a message that does not
/// decode is counted ([`ReadOptions::lenient`]) or ends the reading with its error.
pub(crate) struct Decoder<'s, F> {
    source: &'s str,
    lenient: bool,
    bad: usize,
    first_bad: Option<ReadError>,
    failed: Option<ReadError>,
    each: F,
}

impl<'s, F: FnMut(Record) -> Next> Decoder<'s, F> {
    pub(crate) fn new(source: &'s str, options: ReadOptions, each: F) -> Self {
        Decoder { source, lenient: options.lenient, bad: 0, first_bad: None, failed: None, each }
    }

    /// Decodes `entry` and hands its record on.
    pub(crate) fn take(&mut self, entry: Entry<'_>) -> Next {
        match entry.decode(self.source) {
            Ok(r) => (self.each)(r),
            Err(e) if self.lenient => {
                self.bad += 1;
                self.first_bad.get_or_insert(e);
                Next::More
            }
            Err(e) => {
                self.failed = Some(e);
                Next::Stop
            }
        }
    }

    /// What the reading came to: `report` with the bad messages counted, or the error that
    /// ended it.
    pub(crate) fn finish(self, mut report: ReadReport) -> Result<ReadReport, ReadError> {
        if let Some(e) = self.failed {
            return Err(e);
        }
        report.bad += self.bad;
        if report.first_bad.is_none() {
            report.first_bad = self.first_bad;
        }
        Ok(report)
    }
}
