//! Running a simulation under a controller until a duration passes or the behaviour is done.

use rfidbot_control::{ControlInput, Controller};
use rfidbot_msgs::{Message, Record, RobotState, VelocityCommand, topics};

use crate::simulator::Simulator;

/// How to run.
#[derive(Clone, Debug, PartialEq)]
pub struct RunOptions {
    /// Simulated seconds at most.
    pub duration_s: f64,
    /// Give the controller the true pose (route following); otherwise no pose.
    pub give_true_pose: bool,
}

/// What a run did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunSummary {
    /// Simulated seconds.
    pub seconds: f64,
    /// Records produced.
    pub records: u64,
    /// Laser scans.
    pub scans: u64,
    /// Read cycles with at least one tag.
    pub cycles_with_tags: u64,
    /// Tag reads (one per tag per cycle).
    pub tag_reads: u64,
    /// Metres the robot really drove.
    pub distance_m: f64,
    /// Times the bumper was pressed.
    pub bumps: u64,
    /// Whether the behaviour finished before the duration ran out.
    pub finished: bool,
}

/// Runs the simulator under `controller`, handing every record to `sink` in time order, and
/// `progress` the fraction of the duration done (about once per simulated second).
pub fn run<E>(
    sim: &mut Simulator,
    controller: &mut dyn Controller,
    options: &RunOptions,
    sink: &mut dyn FnMut(&Record) -> Result<(), E>,
    progress: &mut dyn FnMut(f64),
) -> Result<RunSummary, E> {
    let mut summary = RunSummary::default();
    let start = sim.time();
    sink(&sim.ground_truth_tags())?;
    summary.records += 1;
    let mut cmd = VelocityCommand::default();
    let mut state = RobotState::default();
    let mut buf = Vec::new();
    let mut last_pose = sim.truth();
    let mut was_bumped = false;
    let mut next_progress = 1.0;
    while sim.time().secs_since(start) < options.duration_s {
        buf.clear();
        let scanned = sim.step(cmd, &mut buf);
        let pose = sim.truth();
        summary.distance_m += ((pose.x - last_pose.x).powi(2) + (pose.y - last_pose.y).powi(2)).sqrt();
        last_pose = pose;
        for r in &buf {
            match &r.message {
                Message::RobotState(s) => {
                    state = *s;
                    let bumped = s.bumps.left || s.bumps.right;
                    if bumped && !was_bumped {
                        summary.bumps += 1;
                    }
                    was_bumped = bumped;
                }
                Message::TagReads(t) => {
                    summary.tag_reads += t.reads.len() as u64;
                    summary.cycles_with_tags += u64::from(!t.reads.is_empty());
                }
                Message::Scan(_) => summary.scans += 1,
                _ => {}
            }
            sink(r)?;
            summary.records += 1;
        }
        if scanned {
            let Some(Message::Scan(scan)) = buf.iter().find(|r| r.topic == topics::SCAN).map(|r| &r.message)
            else {
                unreachable!("a step that scanned has a scan record")
            };
            let input = ControlInput {
                time: sim.time(),
                scan,
                laser_mount: sim.config().laser.mount,
                state,
                pose: options.give_true_pose.then_some(pose),
            };
            cmd = controller.command(&input);
            let rec = Record::new(sim.time(), topics::CMD_VEL, Message::VelocityCommand(cmd));
            sink(&rec)?;
            summary.records += 1;
            if controller.finished() {
                summary.finished = true;
                break;
            }
        }
        let done = sim.time().secs_since(start);
        if done >= next_progress {
            progress((done / options.duration_s).min(1.0));
            next_progress += 1.0;
        }
    }
    summary.seconds = sim.time().secs_since(start);
    Ok(summary)
}
