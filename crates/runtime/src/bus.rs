//! One bus for every record: a broadcast channel. A slow subscriber never stalls a device; it
//! misses the oldest records instead, and counts them.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use rfidbot_msgs::Record;
use tokio::sync::broadcast;

/// The bus.
#[derive(Clone, Debug)]
pub struct Bus {
    tx: broadcast::Sender<Arc<Record>>,
    capacity: usize,
    published: Arc<AtomicU64>,
}

impl Bus {
    /// A bus that holds up to `capacity` records for its slowest subscriber.
    pub fn new(capacity: usize) -> Bus {
        let capacity = capacity.max(1);
        let (tx, _) = broadcast::channel(capacity);
        Bus { tx, capacity, published: Arc::new(AtomicU64::new(0)) }
    }

    /// Publishes a record to every subscriber (none listening is fine).
    pub fn publish(&self, record: Record) {
        self.published.fetch_add(1, Ordering::Relaxed);
        let _ = self.tx.send(Arc::new(record));
    }

    /// Records published so far.
    pub fn published(&self) -> u64 {
        self.published.load(Ordering::Relaxed)
    }

    /// Records published that the slowest subscriber has not taken yet.
    pub fn backlog(&self) -> usize {
        self.tx.len()
    }

    /// The most records the bus holds for a subscriber before it misses the oldest.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// A new subscriber, receiving what is published from now on.
    pub fn subscribe(&self) -> Subscriber {
        Subscriber { rx: self.tx.subscribe(), dropped: 0 }
    }
}

/// One subscriber's end.
#[derive(Debug)]
pub struct Subscriber {
    rx: broadcast::Receiver<Arc<Record>>,
    dropped: u64,
}

impl Subscriber {
    /// The next record; `None` once every publisher is gone. Records missed because this
    /// subscriber fell behind are skipped and counted in [`Subscriber::dropped`].
    pub async fn recv(&mut self) -> Option<Arc<Record>> {
        loop {
            match self.rx.recv().await {
                Ok(r) => return Some(r),
                Err(broadcast::error::RecvError::Lagged(n)) => self.dropped += n,
                Err(broadcast::error::RecvError::Closed) => return None,
            }
        }
    }

    /// Records this subscriber missed.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rfidbot_msgs::{Message, Time, VelocityCommand};

    fn rec(i: i64) -> Record {
        Record::new(Time::from_nanos(i), "/x", Message::VelocityCommand(VelocityCommand::default()))
    }

    #[tokio::test]
    async fn a_slow_subscriber_drops_and_counts_without_stalling_the_publisher() {
        let bus = Bus::new(8);
        let mut fast = bus.subscribe();
        let mut slow = bus.subscribe();
        for i in 0..20 {
            bus.publish(rec(i));
            assert_eq!(fast.recv().await.unwrap().time.nanos(), i);
        }
        let first = slow.recv().await.unwrap();
        assert_eq!(first.time.nanos(), 12, "the 12 oldest were overwritten");
        assert_eq!(slow.dropped(), 12);
        assert_eq!(bus.published(), 20);
        assert_eq!(bus.backlog(), 7, "the slow one has 7 of the 8 held still to take");
    }
}
