//! The live status line: what each device delivers, where the robot thinks it is, its
//! battery and mode, the log's size, and each device's errors.

use std::collections::BTreeMap;

use rfidbot_msgs::{Diagnostics, Message, OiMode, Pose2, Record, topics};

/// What the status line shows, updated from the bus.
#[derive(Clone, Debug, Default)]
pub struct Status {
    counts: BTreeMap<String, u64>,
    last_counts: BTreeMap<String, u64>,
    tag_reads: u64,
    last_tag_reads: u64,
    odom: Option<Pose2>,
    battery_v: f64,
    battery_pct: f64,
    mode: Option<OiMode>,
    devices: BTreeMap<String, Diagnostics>,
}

impl Status {
    /// Takes one record into account.
    pub fn update(&mut self, r: &Record) {
        *self.counts.entry(r.topic.clone()).or_default() += 1;
        match &r.message {
            Message::Odometry(o) => self.odom = Some(o.pose),
            Message::RobotState(s) => {
                self.battery_v = f64::from(s.battery.voltage_mv) / 1000.0;
                self.battery_pct = s.battery.percent();
                self.mode = Some(s.oi_mode);
            }
            Message::TagReads(t) => self.tag_reads += t.reads.len() as u64,
            Message::Diagnostics(d) => {
                self.devices.insert(d.device.clone(), d.clone());
            }
            _ => {}
        }
    }

    /// Records seen on a topic.
    pub fn count(&self, topic: &str) -> u64 {
        self.counts.get(topic).copied().unwrap_or(0)
    }

    /// The latest diagnostics of each device.
    pub fn devices(&self) -> &BTreeMap<String, Diagnostics> {
        &self.devices
    }

    /// The line for the last `secs` seconds (rates since the previous line), then starts a new
    /// interval.
    pub fn line(&mut self, secs: f64, log_bytes: u64) -> String {
        let rate =
            |s: &Self, t: &str| (s.count(t) - s.last_counts.get(t).copied().unwrap_or(0)) as f64 / secs;
        let scans = rate(self, topics::SCAN);
        let odom_hz = rate(self, topics::ODOM);
        let reads = (self.tag_reads - self.last_tag_reads) as f64 / secs;
        let pose = self
            .odom
            .map_or("-".into(), |p| format!("({:.2}, {:.2}, {:.0}°)", p.x, p.y, p.theta.to_degrees()));
        let mode = self.mode.map_or("-".into(), |m| format!("{m:?}"));
        let devices: Vec<String> = self
            .devices
            .values()
            .map(|d| {
                let errors: u64 = d
                    .counters
                    .iter()
                    .filter(|(k, _)| k.contains("error") || k.contains("timeout") || k.contains("bad"))
                    .map(|(_, v)| v)
                    .sum();
                format!("{} {} {errors} err", d.device, d.level)
            })
            .collect();
        self.last_counts = self.counts.clone();
        self.last_tag_reads = self.tag_reads;
        format!(
            "scans {scans:.1}/s  tags {reads:.1}/s  odom {odom_hz:.0} Hz {pose}  battery {:.2} V {:.0}%  {mode}  log {:.1} MB  [{}]",
            self.battery_v,
            self.battery_pct,
            log_bytes as f64 / 1e6,
            devices.join(", ")
        )
    }
}
