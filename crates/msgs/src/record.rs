//! One timestamped message on one topic.

use serde::{Deserialize, Serialize};

use crate::{
    CameraFrame, Diagnostics, GroundTruthTags, LaserScan, OccupancyGrid, Odometry, PoseStamped, RobotState,
    TagReads, Time, Transform, VelocityCommand,
};

/// Any message a run records.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Message {
    /// A laser scan.
    Scan(LaserScan),
    /// Wheel odometry.
    Odometry(Odometry),
    /// A frame transform.
    Transform(Transform),
    /// A pose in a frame (localization, ground truth).
    Pose(PoseStamped),
    /// One RFID read cycle.
    TagReads(TagReads),
    /// The base's sensor state.
    RobotState(RobotState),
    /// A velocity command.
    VelocityCommand(VelocityCommand),
    /// A camera frame.
    CameraFrame(CameraFrame),
    /// The simulator's true tag positions.
    GroundTruthTags(GroundTruthTags),
    /// An occupancy grid.
    Grid(OccupancyGrid),
    /// Device health.
    Diagnostics(Diagnostics),
}

/// The kind of a [`Message`], without its data.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum MessageKind {
    /// [`Message::Scan`].
    Scan,
    /// [`Message::Odometry`].
    Odometry,
    /// [`Message::Transform`].
    Transform,
    /// [`Message::Pose`].
    Pose,
    /// [`Message::TagReads`].
    TagReads,
    /// [`Message::RobotState`].
    RobotState,
    /// [`Message::VelocityCommand`].
    VelocityCommand,
    /// [`Message::CameraFrame`].
    CameraFrame,
    /// [`Message::GroundTruthTags`].
    GroundTruthTags,
    /// [`Message::Grid`].
    Grid,
    /// [`Message::Diagnostics`].
    Diagnostics,
}

impl Message {
    /// This message's kind.
    pub fn kind(&self) -> MessageKind {
        match self {
            Message::Scan(_) => MessageKind::Scan,
            Message::Odometry(_) => MessageKind::Odometry,
            Message::Transform(_) => MessageKind::Transform,
            Message::Pose(_) => MessageKind::Pose,
            Message::TagReads(_) => MessageKind::TagReads,
            Message::RobotState(_) => MessageKind::RobotState,
            Message::VelocityCommand(_) => MessageKind::VelocityCommand,
            Message::CameraFrame(_) => MessageKind::CameraFrame,
            Message::GroundTruthTags(_) => MessageKind::GroundTruthTags,
            Message::Grid(_) => MessageKind::Grid,
            Message::Diagnostics(_) => MessageKind::Diagnostics,
        }
    }
}

/// A message with its time and topic.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Record {
    /// When the message was taken.
    pub time: Time,
    /// The topic, e.g. [`crate::topics::SCAN`].
    pub topic: String,
    /// The message.
    pub message: Message,
}

impl Record {
    /// A record from its parts.
    pub fn new(time: Time, topic: impl Into<String>, message: Message) -> Self {
        Record { time, topic: topic.into(), message }
    }
}
