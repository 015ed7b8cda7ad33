//! MCAP logs with Foxglove's well-known JSON schemas where one exists (`foxglove.LaserScan`,
//! `foxglove.PoseInFrame`, `foxglove.FrameTransform`, `foxglove.CompressedImage`,
//! `foxglove.Grid`) and rfidbot's own JSON schemas for tag reads, robot state, velocity
//! commands and ground-truth tags. Schema encoding `jsonschema`, message encoding `json`.
//!
//! Fields Foxglove's schemas lack (a scan's range limits and increment, odometry velocities)
//! travel as extra properties, which Foxglove ignores, so every message reads back unchanged.

use std::collections::{BTreeMap, HashMap};
use std::io::{Read, Seek, Write};

use base64::Engine as _;
use base64::engine::general_purpose::STANDARD as BASE64;
use rfidbot_msgs::{
    CameraFrame, Diagnostics, GroundTruthTags, LaserScan, Message, OccupancyGrid, Odometry, Pose2,
    PoseStamped, Record, RobotState, TagReads, Time, Transform, VelocityCommand, topics,
};
use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::entry::{Decoder, Entry};
use crate::{Log, Next, ReadError, ReadOptions, ReadReport};

/// Frame names used in the Foxglove messages.
pub(crate) const ODOM_FRAME: &str = "odom";
pub(crate) const BASE_FRAME: &str = "base_link";
pub(crate) const LASER_FRAME: &str = "laser";
const CAMERA_FRAME: &str = "camera";
const MAP_FRAME: &str = "map";

#[derive(Serialize, Deserialize)]
struct Stamp {
    sec: i64,
    nsec: u32,
}

impl From<Time> for Stamp {
    fn from(t: Time) -> Self {
        let n = t.nanos();
        Stamp { sec: n.div_euclid(1_000_000_000), nsec: n.rem_euclid(1_000_000_000) as u32 }
    }
}

#[derive(Serialize, Deserialize, Default)]
struct Vec3 {
    x: f64,
    y: f64,
    #[serde(default)]
    z: f64,
}

#[derive(Serialize, Deserialize)]
struct Vec2 {
    x: f64,
    y: f64,
}

#[derive(Serialize, Deserialize)]
struct Quat {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}

#[derive(Serialize, Deserialize)]
struct FgPose {
    position: Vec3,
    orientation: Quat,
    /// rfidbot: the exact heading, so poses survive the quaternion round trip bit for bit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    yaw: Option<f64>,
}

impl From<Pose2> for FgPose {
    fn from(p: Pose2) -> Self {
        let [x, y, z, w] = p.quaternion();
        FgPose {
            position: Vec3 { x: p.x, y: p.y, z: 0.0 },
            orientation: Quat { x, y, z, w },
            yaw: Some(p.theta),
        }
    }
}

impl FgPose {
    fn pose2(&self) -> Pose2 {
        let q = &self.orientation;
        let yaw = self.yaw.unwrap_or_else(|| Pose2::yaw_of_quaternion([q.x, q.y, q.z, q.w]));
        Pose2::new(self.position.x, self.position.y, yaw)
    }
}

#[derive(Serialize, Deserialize)]
struct FgLaserScan {
    timestamp: Stamp,
    frame_id: String,
    pose: FgPose,
    start_angle: f64,
    end_angle: f64,
    /// Non-finite ranges (JSON has no NaN) are written as `null` and read back as NaN.
    ranges: Vec<Option<f32>>,
    #[serde(default)]
    intensities: Vec<Option<f32>>,
    #[serde(default)]
    angle_increment: Option<f64>,
    #[serde(default)]
    range_min: Option<f32>,
    #[serde(default)]
    range_max: Option<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    odom: Option<Pose2>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    logged_pose: Option<Pose2>,
}

#[derive(Serialize, Deserialize)]
struct Velocity {
    vx: f64,
    vy: f64,
    omega: f64,
}

#[derive(Serialize, Deserialize)]
struct FgPoseInFrame {
    timestamp: Stamp,
    frame_id: String,
    pose: FgPose,
    /// Present on odometry: the robot's velocities.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    velocity: Option<Velocity>,
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    stall: bool,
}

#[derive(Serialize, Deserialize)]
struct FgFrameTransform {
    timestamp: Stamp,
    parent_frame_id: String,
    child_frame_id: String,
    translation: Vec3,
    rotation: Quat,
    /// rfidbot: the exact heading.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    yaw: Option<f64>,
}

#[derive(Serialize, Deserialize)]
struct FgCompressedImage {
    timestamp: Stamp,
    frame_id: String,
    data: String,
    format: String,
}

#[derive(Serialize, Deserialize)]
struct FgGridField {
    name: String,
    offset: u32,
    /// Foxglove's NumericType: 1 = UINT8, 2 = INT8.
    r#type: u32,
}

#[derive(Serialize, Deserialize)]
struct FgGrid {
    timestamp: Stamp,
    frame_id: String,
    pose: FgPose,
    column_count: u32,
    cell_size: Vec2,
    row_stride: u32,
    cell_stride: u32,
    fields: Vec<FgGridField>,
    data: String,
}

#[derive(Serialize, Deserialize)]
struct Own<T> {
    timestamp: Stamp,
    #[serde(flatten)]
    body: T,
}

/// The schemas rfidbot writes: Foxglove's own for the well-known types (with rfidbot's extra
/// optional properties added), rfidbot's for the rest.
pub mod schemas {
    use serde_json::{Value, json};

    /// Foxglove's published schema text, from `@foxglove/schemas` 2.1.0.
    pub mod foxglove {
        /// `foxglove.LaserScan`.
        pub const LASER_SCAN: &str = include_str!("../schemas/foxglove/LaserScan.json");
        /// `foxglove.PoseInFrame`.
        pub const POSE_IN_FRAME: &str = include_str!("../schemas/foxglove/PoseInFrame.json");
        /// `foxglove.FrameTransform`.
        pub const FRAME_TRANSFORM: &str = include_str!("../schemas/foxglove/FrameTransform.json");
        /// `foxglove.CompressedImage`.
        pub const COMPRESSED_IMAGE: &str = include_str!("../schemas/foxglove/CompressedImage.json");
        /// `foxglove.Grid`.
        pub const GRID: &str = include_str!("../schemas/foxglove/Grid.json");
    }

    /// An official schema with extra optional top-level properties (and an exact `yaw` in every
    /// `foxglove.Pose`).
    fn extend(official: &str, extra: Value) -> Value {
        let mut schema: Value = serde_json::from_str(official).expect("the bundled Foxglove schema is JSON");
        add_yaw(&mut schema);
        if let (Some(props), Value::Object(extra)) = (schema["properties"].as_object_mut(), extra) {
            props.extend(extra);
        }
        schema
    }

    fn add_yaw(v: &mut Value) {
        match v {
            Value::Object(map) => {
                let is_pose = map.get("title").and_then(Value::as_str) == Some("foxglove.Pose");
                if is_pose && let Some(Value::Object(props)) = map.get_mut("properties") {
                    props.insert("yaw".into(), yaw());
                }
                map.values_mut().for_each(add_yaw);
            }
            Value::Array(items) => items.iter_mut().for_each(add_yaw),
            _ => {}
        }
    }

    fn yaw() -> Value {
        json!({"type": "number", "description": "rfidbot: the exact heading, radians"})
    }

    fn time() -> Value {
        json!({"type": "object", "title": "time", "properties": {
            "sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}}})
    }
    fn pose2(what: &str) -> Value {
        json!({"type": "object", "description": format!("rfidbot: {what} (x, y in metres, theta in radians)"),
            "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "theta": {"type": "number"}}})
    }
    fn object(title: &str, description: &str, properties: Value) -> Value {
        json!({"title": title, "description": description, "type": "object", "properties": properties})
    }

    /// `foxglove.LaserScan`, with the scan's increment, range limits and logged poses.
    pub fn laser_scan() -> Value {
        extend(
            foxglove::LASER_SCAN,
            json!({
            "angle_increment": {"type": "number", "description": "rfidbot: radians between readings"},
            "range_min": {"type": "number", "description": "rfidbot: shortest valid range, m"},
            "range_max": {"type": "number", "description": "rfidbot: longest valid range, m"},
            "odom": pose2("the robot's odometry pose at this scan, from the source log"),
            "logged_pose": pose2("the laser's pose as the source log gave it")}),
        )
    }
    /// `foxglove.PoseInFrame`; odometry adds `velocity` and `stall`.
    pub fn pose_in_frame() -> Value {
        extend(
            foxglove::POSE_IN_FRAME,
            json!({
            "velocity": {"type": "object", "description": "rfidbot odometry: vx, vy (m/s), omega (rad/s)",
                "properties": {"vx": {"type": "number"}, "vy": {"type": "number"}, "omega": {"type": "number"}}},
            "stall": {"type": "boolean", "description": "rfidbot odometry: the motors report a stall"}}),
        )
    }
    /// `foxglove.FrameTransform`, with the exact heading.
    pub fn frame_transform() -> Value {
        extend(foxglove::FRAME_TRANSFORM, json!({"yaw": yaw()}))
    }
    /// `foxglove.CompressedImage`.
    pub fn compressed_image() -> Value {
        extend(foxglove::COMPRESSED_IMAGE, json!({}))
    }
    /// `foxglove.Grid`.
    pub fn grid() -> Value {
        extend(foxglove::GRID, json!({}))
    }
    /// `rfidbot.TagReads`: one RFID read cycle.
    pub fn tag_reads() -> Value {
        object(
            "rfidbot.TagReads",
            "All tags seen in one RFID read cycle",
            json!({
            "timestamp": time(),
            "reads": {"type": "array", "items": {"type": "object", "properties": {
                "epc": {"type": "string", "description": "EPC, hexadecimal"},
                "rssi_dbm": {"type": "integer"}, "antenna": {"type": "integer"},
                "frequency_khz": {"type": ["integer", "null"]}, "read_count": {"type": "integer"}}}}}),
        )
    }
    /// `rfidbot.RobotState`: bumpers, wheel drops, cliffs, battery, OI mode.
    pub fn robot_state() -> Value {
        let flags = |names: &[&str]| {
            let props: serde_json::Map<String, Value> =
                names.iter().map(|n| (n.to_string(), json!({"type": "boolean"}))).collect();
            json!({"type": "object", "properties": props})
        };
        object(
            "rfidbot.RobotState",
            "The base's own sensors",
            json!({
            "timestamp": time(),
            "bumps": flags(&["left", "right"]),
            "wheel_drops": flags(&["left", "right", "caster"]),
            "cliffs": flags(&["left", "front_left", "front_right", "right"]),
            "battery": {"type": "object", "properties": {
                "voltage_mv": {"type": "integer"}, "current_ma": {"type": "integer"},
                "temperature_c": {"type": "integer"}, "charge_mah": {"type": "integer"},
                "capacity_mah": {"type": "integer"}}},
            "oi_mode": {"type": "string", "enum": ["off", "passive", "safe", "full"]}}),
        )
    }
    /// `rfidbot.VelocityCommand`.
    pub fn velocity_command() -> Value {
        object(
            "rfidbot.VelocityCommand",
            "A velocity command for a differential drive",
            json!({
            "timestamp": time(), "linear": {"type": "number", "description": "m/s"},
            "angular": {"type": "number", "description": "rad/s, counter-clockwise"}}),
        )
    }
    /// `rfidbot.Diagnostics`: a device's health and counters.
    pub fn diagnostics() -> Value {
        object(
            "rfidbot.Diagnostics",
            "A device's state and counters",
            json!({
            "timestamp": time(), "device": {"type": "string"}, "level": {"type": "string"},
            "message": {"type": "string"},
            "counters": {"type": "object", "additionalProperties": {"type": "integer"}}}),
        )
    }
    /// `rfidbot.GroundTruthTags`: every tag of a simulated world.
    pub fn ground_truth_tags() -> Value {
        object(
            "rfidbot.GroundTruthTags",
            "True tag positions from the simulator",
            json!({
            "timestamp": time(),
            "tags": {"type": "array", "items": {"type": "object", "properties": {
                "epc": {"type": "string"}, "x": {"type": "number"}, "y": {"type": "number"},
                "z": {"type": "number"}, "facing": {"type": "number"}}}}}),
        )
    }
}

/// Which schema a record is written with.
#[derive(Clone, Copy, PartialEq, Eq, Hash, Debug)]
enum Schema {
    LaserScan,
    PoseInFrame,
    FrameTransform,
    CompressedImage,
    Grid,
    TagReads,
    RobotState,
    VelocityCommand,
    GroundTruthTags,
    Diagnostics,
}

impl Schema {
    fn of(message: &Message) -> Schema {
        match message {
            Message::Scan(_) => Schema::LaserScan,
            Message::Odometry(_) | Message::Pose(_) => Schema::PoseInFrame,
            Message::Transform(_) => Schema::FrameTransform,
            Message::CameraFrame(_) => Schema::CompressedImage,
            Message::Grid(_) => Schema::Grid,
            Message::TagReads(_) => Schema::TagReads,
            Message::RobotState(_) => Schema::RobotState,
            Message::VelocityCommand(_) => Schema::VelocityCommand,
            Message::GroundTruthTags(_) => Schema::GroundTruthTags,
            Message::Diagnostics(_) => Schema::Diagnostics,
        }
    }

    fn definition(self) -> Value {
        match self {
            Schema::LaserScan => schemas::laser_scan(),
            Schema::PoseInFrame => schemas::pose_in_frame(),
            Schema::FrameTransform => schemas::frame_transform(),
            Schema::CompressedImage => schemas::compressed_image(),
            Schema::Grid => schemas::grid(),
            Schema::TagReads => schemas::tag_reads(),
            Schema::RobotState => schemas::robot_state(),
            Schema::VelocityCommand => schemas::velocity_command(),
            Schema::GroundTruthTags => schemas::ground_truth_tags(),
            Schema::Diagnostics => schemas::diagnostics(),
        }
    }

    fn name(self) -> String {
        self.definition()["title"].as_str().unwrap_or_default().to_owned()
    }
}

/// Encodes one record's message as its schema's JSON.
fn encode(record: &Record) -> Result<Vec<u8>, serde_json::Error> {
    let timestamp = Stamp::from(record.time);
    match &record.message {
        Message::Scan(s) => serde_json::to_vec(&FgLaserScan {
            timestamp,
            frame_id: LASER_FRAME.into(),
            pose: Pose2::default().into(),
            start_angle: s.angle_min,
            end_angle: s.angle_max(),
            ranges: s.ranges.iter().map(|r| r.is_finite().then_some(*r)).collect(),
            intensities: s.intensities.iter().flatten().map(|v| v.is_finite().then_some(*v)).collect(),
            angle_increment: Some(s.angle_increment),
            range_min: Some(s.range_min),
            range_max: Some(s.range_max),
            odom: s.odom,
            logged_pose: s.pose,
        }),
        Message::Odometry(o) => serde_json::to_vec(&FgPoseInFrame {
            timestamp,
            frame_id: ODOM_FRAME.into(),
            pose: o.pose.into(),
            velocity: Some(Velocity { vx: o.vx, vy: o.vy, omega: o.omega }),
            stall: o.stall,
        }),
        Message::Pose(p) => serde_json::to_vec(&FgPoseInFrame {
            timestamp,
            frame_id: p.frame_id.clone(),
            pose: p.pose.into(),
            velocity: None,
            stall: false,
        }),
        Message::Transform(t) => {
            let FgPose { position, orientation, yaw } = t.pose.into();
            serde_json::to_vec(&FgFrameTransform {
                timestamp,
                parent_frame_id: t.parent.clone(),
                child_frame_id: t.child.clone(),
                translation: position,
                rotation: orientation,
                yaw,
            })
        }
        Message::CameraFrame(c) => serde_json::to_vec(&FgCompressedImage {
            timestamp,
            frame_id: CAMERA_FRAME.into(),
            data: BASE64.encode(&c.data),
            format: c.format.clone(),
        }),
        Message::Grid(g) => serde_json::to_vec(&FgGrid {
            timestamp,
            frame_id: MAP_FRAME.into(),
            pose: g.origin.into(),
            column_count: g.width,
            cell_size: Vec2 { x: g.resolution, y: g.resolution },
            row_stride: g.width,
            cell_stride: 1,
            fields: vec![FgGridField { name: "occupancy".into(), offset: 0, r#type: 2 }],
            data: BASE64.encode(g.data.iter().map(|&v| v as u8).collect::<Vec<u8>>()),
        }),
        Message::TagReads(m) => serde_json::to_vec(&Own { timestamp, body: m }),
        Message::RobotState(m) => serde_json::to_vec(&Own { timestamp, body: m }),
        Message::VelocityCommand(m) => serde_json::to_vec(&Own { timestamp, body: m }),
        Message::GroundTruthTags(m) => serde_json::to_vec(&Own { timestamp, body: m }),
        Message::Diagnostics(m) => serde_json::to_vec(&Own { timestamp, body: m }),
    }
}

/// Decodes a message of a known schema; `Ok(None)` for schemas rfidbot does not know.
/// The schemas whose messages rfidbot reads ([`decode`]); the others are passed over.
const READ_SCHEMAS: [&str; 10] = [
    "foxglove.LaserScan",
    "foxglove.PoseInFrame",
    "foxglove.FrameTransform",
    "foxglove.CompressedImage",
    "foxglove.Grid",
    "rfidbot.TagReads",
    "rfidbot.RobotState",
    "rfidbot.VelocityCommand",
    "rfidbot.GroundTruthTags",
    "rfidbot.Diagnostics",
];

/// Whether rfidbot reads messages of `schema`.
pub(crate) fn reads(schema: &str) -> bool {
    READ_SCHEMAS.contains(&schema)
}

/// The message a JSON `data` of `schema` holds (one of [`READ_SCHEMAS`]).
pub(crate) fn decode(schema: &str, data: &[u8]) -> Result<Message, String> {
    fn json<T: for<'de> Deserialize<'de>>(data: &[u8]) -> Result<T, String> {
        serde_json::from_slice(data).map_err(|e| format!("JSON does not fit the schema: {e}"))
    }
    let message = match schema {
        "foxglove.LaserScan" => {
            let s: FgLaserScan = json(data)?;
            let n = s.ranges.len();
            let increment = s.angle_increment.unwrap_or(if n > 1 {
                (s.end_angle - s.start_angle) / (n - 1) as f64
            } else {
                0.0
            });
            // Copied into vectors of their own size: collected in place, they would keep the
            // parsed vectors' allocations (twice the bytes, and up to twice the length).
            let exact = |values: &[Option<f32>]| -> Vec<f32> {
                let mut out = Vec::with_capacity(values.len());
                out.extend(values.iter().map(|v| v.unwrap_or(f32::NAN)));
                out
            };
            Message::Scan(LaserScan {
                angle_min: s.start_angle,
                angle_increment: increment,
                range_min: s.range_min.unwrap_or(0.0),
                range_max: s.range_max.unwrap_or(f32::INFINITY),
                ranges: exact(&s.ranges),
                intensities: (!s.intensities.is_empty()).then(|| exact(&s.intensities)),
                odom: s.odom,
                pose: s.logged_pose,
            })
        }
        "foxglove.PoseInFrame" => {
            let p: FgPoseInFrame = json(data)?;
            match p.velocity {
                Some(v) => Message::Odometry(Odometry {
                    pose: p.pose.pose2(),
                    vx: v.vx,
                    vy: v.vy,
                    omega: v.omega,
                    stall: p.stall,
                }),
                None => Message::Pose(PoseStamped { frame_id: p.frame_id, pose: p.pose.pose2() }),
            }
        }
        "foxglove.FrameTransform" => {
            let t: FgFrameTransform = json(data)?;
            let pose = FgPose { position: t.translation, orientation: t.rotation, yaw: t.yaw }.pose2();
            Message::Transform(Transform { parent: t.parent_frame_id, child: t.child_frame_id, pose })
        }
        "foxglove.CompressedImage" => {
            let c: FgCompressedImage = json(data)?;
            let data = BASE64.decode(&c.data).map_err(|e| format!("image data is not base64: {e}"))?;
            Message::CameraFrame(CameraFrame { format: c.format, data })
        }
        "foxglove.Grid" => {
            let g: FgGrid = json(data)?;
            let [field] = &g.fields[..] else {
                return Err(format!("a grid with {} fields is not an occupancy grid", g.fields.len()));
            };
            if !matches!(field.r#type, 1 | 2) || g.cell_stride != 1 || g.row_stride != g.column_count {
                return Err("only grids of one 8-bit cell per byte, rows packed, are occupancy grids".into());
            }
            let bytes = BASE64.decode(&g.data).map_err(|e| format!("grid data is not base64: {e}"))?;
            let width = g.column_count;
            if width == 0 || bytes.len() % width as usize != 0 {
                return Err(format!("{} cells do not fill rows of {width}", bytes.len()));
            }
            Message::Grid(OccupancyGrid {
                resolution: g.cell_size.x,
                width,
                height: (bytes.len() / width as usize) as u32,
                origin: g.pose.pose2(),
                data: bytes.into_iter().map(|b| b as i8).collect(),
            })
        }
        "rfidbot.TagReads" => Message::TagReads(json::<Own<TagReads>>(data)?.body),
        "rfidbot.RobotState" => Message::RobotState(json::<Own<RobotState>>(data)?.body),
        "rfidbot.VelocityCommand" => Message::VelocityCommand(json::<Own<VelocityCommand>>(data)?.body),
        "rfidbot.GroundTruthTags" => Message::GroundTruthTags(json::<Own<GroundTruthTags>>(data)?.body),
        "rfidbot.Diagnostics" => Message::Diagnostics(json::<Own<Diagnostics>>(data)?.body),
        other => return Err(format!("schema {other} is not one rfidbot reads")),
    };
    Ok(message)
}

/// Why a record could not be recorded.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The MCAP writer failed (usually the file's I/O).
    #[error("MCAP: {0}")]
    Mcap(#[from] mcap::McapError),
    /// MCAP times are unsigned nanoseconds since the epoch.
    #[error("a record at {0} s is before the epoch; MCAP cannot hold it")]
    BeforeEpoch(Time),
    /// The message could not be encoded.
    #[error("JSON: {0}")]
    Json(#[from] serde_json::Error),
}

/// Writes records to an MCAP file as they come: one channel per topic, zstd-compressed
/// chunks. [`McapRecorder::flush`] closes the current chunk so a reader gets everything written
/// so far even if the process dies; [`McapRecorder::finish`] writes the summary.
pub struct McapRecorder<W: Write + Seek> {
    writer: mcap::Writer<W>,
    schemas: HashMap<Schema, u16>,
    channels: HashMap<(String, Schema), u16>,
    sequence: u32,
    derive_tf: bool,
    /// The transform derived from the last `/odom`, written before the next record unless that
    /// is the log's own.
    derived: Option<Record>,
}

impl<W: Write + Seek> McapRecorder<W> {
    /// Starts an MCAP file on `w`.
    pub fn new(w: W) -> Result<Self, RecordError> {
        let writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile("")
            .library(concat!("rfidbot ", env!("CARGO_PKG_VERSION")))
            .chunk_size(Some(256 * 1024))
            .create(w)?;
        Ok(McapRecorder {
            writer,
            schemas: HashMap::new(),
            channels: HashMap::new(),
            sequence: 0,
            derive_tf: false,
            derived: None,
        })
    }

    /// With `on`, every `/odom` record is followed by a `/tf` transform `odom → base_link`, so
    /// Foxglove's 3D panel can place the scans, until the records bring such transforms of
    /// their own (a log recorded with them, replayed): from the first, none is derived, and
    /// one derived for the `/odom` just before it is left out.
    pub fn derive_tf(mut self, on: bool) -> Self {
        self.derive_tf = on;
        self
    }

    /// Writes one record (and its derived `/tf`, if enabled).
    pub fn write(&mut self, record: &Record) -> Result<(), RecordError> {
        if is_odometry_tf(record) {
            self.derive_tf = false;
            self.derived = None;
        }
        self.write_derived()?;
        self.write_one(record)?;
        self.derived = self.derive_tf.then(|| tf_for(record)).flatten();
        Ok(())
    }

    fn write_derived(&mut self) -> Result<(), RecordError> {
        match self.derived.take() {
            Some(tf) => self.write_one(&tf),
            None => Ok(()),
        }
    }

    fn write_one(&mut self, record: &Record) -> Result<(), RecordError> {
        let log_time =
            u64::try_from(record.time.nanos()).map_err(|_| RecordError::BeforeEpoch(record.time))?;
        let schema = Schema::of(&record.message);
        let key = (record.topic.clone(), schema);
        let channel_id = match self.channels.get(&key) {
            Some(&id) => id,
            None => {
                let schema_id = match self.schemas.get(&schema) {
                    Some(&id) => id,
                    None => {
                        let text = serde_json::to_vec(&schema.definition())?;
                        let id = self.writer.add_schema(&schema.name(), "jsonschema", &text)?;
                        self.schemas.insert(schema, id);
                        id
                    }
                };
                let id = self.writer.add_channel(schema_id, &record.topic, "json", &BTreeMap::new())?;
                self.channels.insert(key, id);
                id
            }
        };
        let data = encode(record)?;
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: self.sequence,
            log_time,
            publish_time: log_time,
        };
        self.sequence = self.sequence.wrapping_add(1);
        self.writer.write_to_known_channel(&header, &data)?;
        Ok(())
    }

    /// Ends the current chunk and flushes it to the file (all but the transform derived from
    /// the last `/odom`, which waits to see whether the records bring their own).
    pub fn flush(&mut self) -> Result<(), RecordError> {
        self.writer.flush()?;
        Ok(())
    }

    /// Writes the summary and returns the underlying writer.
    pub fn finish(mut self) -> Result<W, RecordError> {
        self.write_derived()?;
        self.writer.finish()?;
        Ok(self.writer.into_inner())
    }
}

/// Whether `record` is an `odom → base_link` transform on `/tf` (what [`tf_for`] derives).
pub(crate) fn is_odometry_tf(record: &Record) -> bool {
    record.topic == topics::TF
        && matches!(&record.message, Message::Transform(t) if t.parent == ODOM_FRAME && t.child == BASE_FRAME)
}

/// The `/tf` record `odom → base_link` for an odometry record.
fn tf_for(record: &Record) -> Option<Record> {
    match &record.message {
        Message::Odometry(o) if record.topic == topics::ODOM => Some(Record::new(
            record.time,
            topics::TF,
            Message::Transform(Transform {
                parent: ODOM_FRAME.into(),
                child: BASE_FRAME.into(),
                pose: o.pose,
            }),
        )),
        _ => None,
    }
}

pub(crate) fn read(source: &str, bytes: &[u8], options: ReadOptions) -> Result<Log, ReadError> {
    let mut records = Vec::new();
    let report = read_from(source, bytes, bytes.len() as u64, options, &mut |r| {
        records.push(r);
        Next::More
    })?;
    Ok(Log { records, report })
}

/// [`read_entries_from`], each entry decoded and its record handed to `each`: a message that
/// does not decode is counted ([`ReadOptions::lenient`]) or ends the reading with its error.
pub(crate) fn read_from(
    source: &str,
    input: impl Read,
    len: u64,
    options: ReadOptions,
    each: &mut dyn FnMut(Record) -> Next,
) -> Result<ReadReport, ReadError> {
    let mut decoder = Decoder::new(source, options, each);
    let report = read_entries_from(source, input, len, options, &mut |e| decoder.take(e))?;
    decoder.finish(report)
}

/// Fills as much of `buf` from `input` as there is, returning how much that was.
fn read_up_to(input: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut filled = 0;
    while filled < buf.len() {
        match input.read(&mut buf[filled..]) {
            Ok(0) => break,
            Ok(n) => filled += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(filled)
}

/// A stream of `len` bytes read as it comes, each message of a schema rfidbot reads handed
/// undecoded to `each`: a file is never held whole (a robot's run with camera frames is
/// gigabytes, most of them on topics a command passes over).
pub(crate) fn read_entries_from(
    source: &str,
    mut input: impl Read,
    len: u64,
    options: ReadOptions,
    each: &mut dyn FnMut(Entry<'_>) -> Next,
) -> Result<ReadReport, ReadError> {
    let io = |e: std::io::Error| ReadError::Io { path: source.into(), source: e };
    let mut magic = [0u8; 8];
    let got = read_up_to(&mut input, &mut magic[..mcap::MAGIC.len()]).map_err(io)?;
    if magic[..got] != *mcap::MAGIC {
        return Err(ReadError::Format {
            source_name: source.into(),
            message: "not an MCAP file (no MCAP magic at the start)".into(),
        });
    }
    let mut input = (&magic[..got]).chain(input);
    // Drive the sans-IO reader ourselves so a damaged length field cannot make it allocate
    // more than the limit (a record is never far larger than the file it is in).
    let limit = usize::try_from(len.saturating_mul(16)).unwrap_or(usize::MAX).clamp(16 << 20, 1 << 30);
    let mut reader = mcap::sans_io::MessageReader::new_with_options(
        mcap::sans_io::LinearReaderOptions::default()
            .with_skip_end_magic(true)
            .with_validate_chunk_crcs(true)
            .with_record_length_limit(limit),
    );
    let mut at = 0u64;
    let mut report = ReadReport::default();
    let mut index = 0usize;
    // The topics `each` is done with (a few at most).
    let mut done: Vec<String> = Vec::new();
    while let Some(event) = reader.next_event() {
        let message = match event {
            Ok(mcap::sans_io::MessageReadEvent::ReadRequest(need)) => {
                // No more than is left: a damaged length field asks for more than the file.
                let left = usize::try_from(len.saturating_sub(at)).unwrap_or(usize::MAX);
                let n = read_up_to(&mut input, reader.insert(need.min(left))).map_err(io)?;
                reader.notify_read(n);
                at += n as u64;
                continue;
            }
            Ok(mcap::sans_io::MessageReadEvent::Message(m)) => m,
            Err(e) => {
                report.damage = Some(format!("damaged after {index} messages (near byte {at}): {e}"));
                break;
            }
        };
        index += 1;
        if !options.wants(&message.channel.topic) || done.contains(&message.channel.topic) {
            continue;
        }
        let topic = &message.channel.topic;
        let Some(schema) = message.channel.schema.as_ref() else {
            report.skip(format!("mcap channel {topic} without a schema"));
            continue;
        };
        if message.channel.message_encoding != "json" {
            report.skip(format!("mcap {} messages on {topic}", message.channel.message_encoding));
            continue;
        }
        if !reads(&schema.name) {
            report.skip(format!("mcap schema {} on {topic}", schema.name));
            continue;
        }
        let time = Time::from_nanos(i64::try_from(message.log_time).unwrap_or(i64::MAX));
        match each(Entry::json(time, topic, &schema.name, &message.data, index)) {
            Next::More => {}
            Next::DoneWithTopic => done.push(topic.clone()),
            Next::Stop => break,
        }
    }
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Cursor;

    fn sample() -> Vec<Record> {
        let t = Time::from_nanos(1_245_349_397_275_000_000);
        vec![
            Record::new(
                t,
                topics::SCAN,
                Message::Scan(LaserScan {
                    angle_min: -1.5,
                    angle_increment: 0.5,
                    range_min: 0.02,
                    range_max: 5.6,
                    ranges: vec![1.0, 2.0, 0.0, 5.6, 3.25, 1.5, 0.5],
                    intensities: None,
                    odom: None,
                    pose: None,
                }),
            ),
            Record::new(
                t,
                topics::ODOM,
                Message::Odometry(Odometry {
                    pose: Pose2::new(1.0, 2.0, 0.5),
                    vx: 0.2,
                    vy: 0.0,
                    omega: 0.1,
                    stall: false,
                }),
            ),
        ]
    }

    fn write_all(records: &[Record]) -> Vec<u8> {
        let mut rec = McapRecorder::new(Cursor::new(Vec::new())).unwrap();
        for r in records {
            rec.write(r).unwrap();
        }
        rec.finish().unwrap().into_inner()
    }

    #[test]
    fn odometry_transforms_are_derived_until_the_records_bring_their_own() {
        let odom = |s: i64| {
            let o =
                Odometry { pose: Pose2::new(s as f64, 0.0, 0.0), vx: 0.0, vy: 0.0, omega: 0.0, stall: false };
            Record::new(Time::from_nanos(s * 1_000_000_000), topics::ODOM, Message::Odometry(o))
        };
        let own_tf = |s: i64| tf_for(&odom(s)).unwrap();
        let written = |records: &[Record]| {
            let mut rec = McapRecorder::new(Cursor::new(Vec::new())).unwrap().derive_tf(true);
            for r in records {
                rec.write(r).unwrap();
                // A recorder flushes once a second, between any two records.
                rec.flush().unwrap();
            }
            let bytes = rec.finish().unwrap().into_inner();
            read("x.mcap", &bytes, ReadOptions::default()).unwrap().records
        };
        let [scan, _] = <[Record; 2]>::try_from(sample()).unwrap();
        // Without transforms of their own: each /odom is followed by its own, the last one too.
        assert_eq!(
            written(&[odom(1), scan.clone(), odom(2)]),
            [odom(1), own_tf(1), scan.clone(), odom(2), own_tf(2)]
        );
        // A log recorded with them (a replay): written as it was, none derived twice.
        let recorded = [odom(1), own_tf(1), scan.clone(), odom(2), own_tf(2), odom(3), own_tf(3)];
        assert_eq!(written(&recorded), recorded);
        // Other transforms (the laser's mount) do not stop the derivation.
        let mount = Record::new(
            Time::from_nanos(0),
            topics::TF,
            Message::Transform(Transform {
                parent: BASE_FRAME.into(),
                child: "laser".into(),
                pose: Pose2::new(0.1, 0.0, 0.0),
            }),
        );
        assert_eq!(written(&[mount.clone(), odom(1)]), [mount, odom(1), own_tf(1)]);
    }

    #[test]
    fn writes_foxglove_schema_names_and_reads_back() {
        let bytes = write_all(&sample());
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        let mut names: Vec<_> =
            summary.schemas.values().map(|s| (s.name.clone(), s.encoding.clone())).collect();
        names.sort();
        assert_eq!(
            names,
            vec![
                ("foxglove.LaserScan".to_string(), "jsonschema".to_string()),
                ("foxglove.PoseInFrame".to_string(), "jsonschema".to_string())
            ]
        );
        let log = read("x.mcap", &bytes, ReadOptions::default()).unwrap();
        assert_eq!(log.records, sample());
        assert!(log.report.damage.is_none());
    }

    #[test]
    fn only_the_topics_asked_for_are_read_and_the_others_not_decoded() {
        // The sample, and a camera message that is not JSON at all.
        let mut w = mcap::Writer::new(Cursor::new(Vec::new())).unwrap();
        let schema = w.add_schema("foxglove.CompressedImage", "jsonschema", b"{}").unwrap();
        let camera = w.add_channel(schema, topics::CAMERA, "json", &BTreeMap::new()).unwrap();
        let header =
            mcap::records::MessageHeader { channel_id: camera, sequence: 0, log_time: 1, publish_time: 1 };
        w.write_to_known_channel(&header, b"\xff not json").unwrap();
        w.finish().unwrap();
        let camera_only = w.into_inner().into_inner();
        let err = read("c.mcap", &camera_only, ReadOptions::default()).unwrap_err().to_string();
        assert!(err.contains("message 1 on /camera/image/compressed"), "{err}");
        let wanted = ReadOptions { topics: Some(&[topics::SCAN]), ..ReadOptions::default() };
        let log = read("c.mcap", &camera_only, wanted).unwrap();
        assert!(log.records.is_empty() && log.report.skipped.is_empty() && log.report.bad == 0);

        let bytes = write_all(&sample());
        let log = read("x.mcap", &bytes, wanted).unwrap();
        assert_eq!(log.records, sample()[..1]);
        let both = ReadOptions { topics: Some(&[topics::ODOM, topics::SCAN]), ..ReadOptions::default() };
        assert_eq!(read("x.mcap", &bytes, both).unwrap().records, sample());
        // A topic the consumer is done with is not decoded either: odometry, then not JSON.
        let mut w = mcap::Writer::new(Cursor::new(Vec::new())).unwrap();
        let schema = w.add_schema("foxglove.PoseInFrame", "jsonschema", b"{}").unwrap();
        let odom = w.add_channel(schema, topics::ODOM, "json", &BTreeMap::new()).unwrap();
        for (n, data) in [encode(&sample()[1]).unwrap(), b"\xff not json".to_vec()].iter().enumerate() {
            let time = n as u64 + 1;
            let header = mcap::records::MessageHeader {
                channel_id: odom,
                sequence: 0,
                log_time: time,
                publish_time: time,
            };
            w.write_to_known_channel(&header, data).unwrap();
        }
        w.finish().unwrap();
        let bytes = w.into_inner().into_inner();
        let read_odom = |next: Next| {
            let mut n = 0;
            read_from("o.mcap", &bytes[..], bytes.len() as u64, ReadOptions::default(), &mut |_| {
                n += 1;
                next
            })
            .map(|_| n)
        };
        assert_eq!(read_odom(Next::DoneWithTopic).unwrap(), 1);
        assert_eq!(read_odom(Next::Stop).unwrap(), 1);
        assert!(read_odom(Next::More).unwrap_err().to_string().contains("message 2 on /odom"));
        // Handed over undecoded, a message is decoded when asked, now or later, and one never
        // decoded is never checked.
        let mut kept = Vec::new();
        let report =
            read_entries_from("o.mcap", &bytes[..], bytes.len() as u64, ReadOptions::default(), &mut |e| {
                kept.push(e.into_owned());
                Next::More
            })
            .unwrap();
        assert!(report.bad == 0 && report.skipped.is_empty());
        let [first, second] = <[Entry<'static>; 2]>::try_from(kept).unwrap();
        assert_eq!((second.time(), second.topic()), (Time::from_nanos(2), topics::ODOM));
        let odometry = Record { time: Time::from_nanos(1), ..sample()[1].clone() };
        assert_eq!(first.clone().decode("o.mcap").unwrap(), odometry);
        assert_eq!(first.decode("o.mcap").unwrap(), odometry);
        let err = second.decode("o.mcap").unwrap_err().to_string();
        assert!(err.starts_with("o.mcap: message 2 on /odom: JSON does not fit"), "{err}");
        // The text formats alike, through the one entry point.
        let text = crate::write_bytes(&sample(), crate::Format::Carmen, &Default::default()).unwrap().0;
        let all = crate::read_bytes("x.clf", &text, crate::Format::Carmen, ReadOptions::default()).unwrap();
        let odom = ReadOptions { topics: Some(&[topics::ODOM]), ..ReadOptions::default() };
        let some = crate::read_bytes("x.clf", &text, crate::Format::Carmen, odom).unwrap();
        assert!(all.records.iter().any(|r| r.topic == topics::SCAN));
        let expected: Vec<_> = all.records.into_iter().filter(|r| r.topic == topics::ODOM).collect();
        assert!(!expected.is_empty());
        assert_eq!(some.records, expected);
    }

    #[test]
    fn scan_json_is_what_foxglove_expects() {
        let json: Value = serde_json::from_slice(&encode(&sample()[0]).unwrap()).unwrap();
        assert_eq!(json["timestamp"]["sec"], 1_245_349_397);
        assert_eq!(json["timestamp"]["nsec"], 275_000_000);
        assert_eq!(json["start_angle"], -1.5);
        assert_eq!(json["end_angle"], 1.5);
        assert_eq!(json["ranges"][1], 2.0);
        assert_eq!(json["pose"]["orientation"]["w"], 1.0);
    }

    #[test]
    fn a_file_cut_short_reads_up_to_the_damage() {
        let mut rec = McapRecorder::new(Cursor::new(Vec::new())).unwrap();
        let records: Vec<Record> = (0..50)
            .map(|i| {
                let mut r = sample()[1].clone();
                r.time = Time::from_nanos(1_000_000_000 * (i + 1));
                r
            })
            .collect();
        for (i, r) in records.iter().enumerate() {
            rec.write(r).unwrap();
            if i == 29 {
                rec.flush().unwrap();
            }
        }
        rec.flush().unwrap();
        let full = rec.finish().unwrap().into_inner();
        let log = read("x", &full, ReadOptions::default()).unwrap();
        assert_eq!(log.records.len(), 50);
        // Every cut reads a prefix of what was written; a cut inside the second chunk keeps the
        // first chunk's 30 messages.
        let mut counts = std::collections::BTreeSet::new();
        for len in (8..full.len()).step_by(11) {
            let log = read("x", &full[..len], ReadOptions::default()).unwrap();
            assert_eq!(log.records, records[..log.records.len()], "cut at {len}");
            counts.insert(log.records.len());
        }
        assert!(counts.contains(&30), "{counts:?}");
    }

    /// A small JSON-schema checker covering what the Foxglove schemas use: `type`,
    /// `properties`, `required`, `items`, `minimum`, `maximum`, `oneOf` of `const`s, `enum`.
    fn conforms(schema: &Value, value: &Value, path: &str) -> Result<(), String> {
        if let Some(t) = schema.get("type") {
            let types: Vec<&str> = match t {
                Value::String(s) => vec![s.as_str()],
                Value::Array(a) => a.iter().filter_map(Value::as_str).collect(),
                _ => vec![],
            };
            let ok = types.iter().any(|t| match *t {
                "object" => value.is_object(),
                "array" => value.is_array(),
                "string" => value.is_string(),
                "number" => value.is_number(),
                "integer" => value.is_i64() || value.is_u64(),
                "boolean" => value.is_boolean(),
                "null" => value.is_null(),
                _ => false,
            });
            if !ok {
                return Err(format!("{path}: {value} is not {types:?}"));
            }
        }
        if let Some(min) = schema.get("minimum").and_then(Value::as_f64)
            && value.as_f64().is_some_and(|v| v < min)
        {
            return Err(format!("{path}: {value} < {min}"));
        }
        if let Some(max) = schema.get("maximum").and_then(Value::as_f64)
            && value.as_f64().is_some_and(|v| v > max)
        {
            return Err(format!("{path}: {value} > {max}"));
        }
        if let Some(options) = schema.get("oneOf").and_then(Value::as_array)
            && !options.iter().any(|o| o.get("const") == Some(value))
        {
            return Err(format!("{path}: {value} is none of the allowed values"));
        }
        if let Some(options) = schema.get("enum").and_then(Value::as_array)
            && !options.contains(value)
        {
            return Err(format!("{path}: {value} is not in the enum"));
        }
        for name in schema.get("required").and_then(Value::as_array).into_iter().flatten() {
            let name = name.as_str().unwrap_or_default();
            if value.get(name).is_none() {
                return Err(format!("{path}: required property {name} is missing"));
            }
        }
        if let (Some(props), Some(obj)) =
            (schema.get("properties").and_then(Value::as_object), value.as_object())
        {
            for (k, v) in obj {
                if let Some(sub) = props.get(k) {
                    conforms(sub, v, &format!("{path}.{k}"))?;
                }
            }
        }
        if let (Some(items), Some(arr)) = (schema.get("items"), value.as_array()) {
            for (i, v) in arr.iter().enumerate() {
                conforms(items, v, &format!("{path}[{i}]"))?;
            }
        }
        Ok(())
    }

    #[test]
    fn every_message_conforms_to_foxglove_and_own_schemas() {
        use rfidbot_msgs::*;
        let t = Time::from_nanos(1_700_000_000_123_456_789);
        let epc: Epc = "300833b2ddd9014000000001".parse().unwrap();
        let messages = vec![
            sample()[0].message.clone(),
            sample()[1].message.clone(),
            Message::Pose(PoseStamped { frame_id: "map".into(), pose: Pose2::new(1.0, 2.0, 3.0) }),
            Message::Transform(Transform {
                parent: "odom".into(),
                child: "base_link".into(),
                pose: Pose2::new(1.0, 0.0, -1.0),
            }),
            Message::CameraFrame(CameraFrame { format: "jpeg".into(), data: vec![0xff, 0xd8, 0xff, 0xd9] }),
            Message::Grid(OccupancyGrid {
                resolution: 0.05,
                width: 2,
                height: 2,
                origin: Pose2::default(),
                data: vec![-1, 0, 100, 50],
            }),
            Message::TagReads(TagReads {
                reads: vec![TagRead {
                    epc: epc.clone(),
                    rssi_dbm: -61,
                    antenna: 1,
                    frequency_khz: Some(915_250),
                    read_count: 3,
                }],
            }),
            Message::RobotState(RobotState::default()),
            Message::VelocityCommand(VelocityCommand { linear: 0.2, angular: -0.1 }),
            Message::GroundTruthTags(GroundTruthTags {
                tags: vec![TagTruth { epc, x: 1.0, y: 2.0, z: 0.5, facing: 0.0 }],
            }),
        ];
        for message in messages {
            let schema = Schema::of(&message);
            let json: Value =
                serde_json::from_slice(&encode(&Record::new(t, "/x", message)).unwrap()).unwrap();
            let official = match schema {
                Schema::LaserScan => Some(schemas::foxglove::LASER_SCAN),
                Schema::PoseInFrame => Some(schemas::foxglove::POSE_IN_FRAME),
                Schema::FrameTransform => Some(schemas::foxglove::FRAME_TRANSFORM),
                Schema::CompressedImage => Some(schemas::foxglove::COMPRESSED_IMAGE),
                Schema::Grid => Some(schemas::foxglove::GRID),
                _ => None,
            };
            if let Some(text) = official {
                let official: Value = serde_json::from_str(text).unwrap();
                assert_eq!(official["title"].as_str().unwrap(), schema.name());
                conforms(&official, &json, &schema.name()).unwrap();
            }
            conforms(&schema.definition(), &json, &schema.name()).unwrap();
        }
    }

    #[test]
    fn the_checker_catches_a_missing_field() {
        let official: Value = serde_json::from_str(schemas::foxglove::LASER_SCAN).unwrap();
        let mut json: Value = serde_json::from_slice(&encode(&sample()[0]).unwrap()).unwrap();
        json.as_object_mut().unwrap().remove("intensities");
        assert!(conforms(&official, &json, "scan").unwrap_err().contains("intensities"));
    }

    /// Reads at most `step` bytes a call, as a pipe or a slow disk may.
    struct Trickle<'a> {
        bytes: &'a [u8],
        step: usize,
    }

    impl Read for Trickle<'_> {
        fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
            let n = buf.len().min(self.step).min(self.bytes.len());
            buf[..n].copy_from_slice(&self.bytes[..n]);
            self.bytes = &self.bytes[n..];
            Ok(n)
        }
    }

    #[test]
    fn a_stream_read_a_few_bytes_at_a_time_gives_what_the_whole_file_gives() {
        let records: Vec<Record> = (0..40)
            .flat_map(|i| {
                sample().into_iter().map(move |mut r| {
                    r.time = Time::from_nanos(100_000_000 * (i + 1));
                    r
                })
            })
            .collect();
        let bytes = write_all(&records);
        let whole = read("x", &bytes, ReadOptions::default()).unwrap();
        assert_eq!(whole.records, records);
        for step in [1, 3, 7, 4096] {
            let input = Trickle { bytes: &bytes, step };
            let mut got = Vec::new();
            let report = read_from("x", input, bytes.len() as u64, ReadOptions::default(), &mut |r| {
                got.push(r);
                Next::More
            });
            assert_eq!(got, records, "{step} bytes a read");
            assert!(report.unwrap().damage.is_none());
        }
        // Cut short (in the summary after the messages' chunk), a stream reads up to the
        // damage and says where it is, as the bytes do.
        let cut = &bytes[..bytes.len() / 3];
        let input = Trickle { bytes: cut, step: 5 };
        let mut got = Vec::new();
        let report = read_from("x", input, cut.len() as u64, ReadOptions::default(), &mut |r| {
            got.push(r);
            Next::More
        })
        .unwrap();
        let from_bytes = read("x", cut, ReadOptions::default()).unwrap();
        assert_eq!(got, from_bytes.records);
        assert_eq!(report.damage, from_bytes.report.damage);
        assert!(report.damage.is_some());
    }

    #[test]
    fn a_file_is_read_as_a_stream_with_what_its_bytes_give() {
        let bytes = write_all(&sample());
        let dir = tempfile::tempdir().unwrap();
        // Told by its name, and by its magic alone.
        for name in ["run.mcap", "run.bin"] {
            let path = dir.path().join(name);
            std::fs::write(&path, &bytes).unwrap();
            let (log, format) = crate::read_file(&path, None, ReadOptions::default()).unwrap();
            assert_eq!(format, crate::Format::Mcap);
            assert_eq!(log.records, sample());
        }
        let path = dir.path().join("short.mcap");
        std::fs::write(&path, &bytes[..bytes.len() - 20]).unwrap();
        let (log, _) = crate::read_file(&path, None, ReadOptions::default()).unwrap();
        assert_eq!(
            log.report.damage,
            read("x", &bytes[..bytes.len() - 20], ReadOptions::default()).unwrap().report.damage
        );
        let missing =
            crate::read_file(&dir.path().join("none.mcap"), None, ReadOptions::default()).unwrap_err();
        assert!(matches!(missing, ReadError::Io { .. }), "{missing}");
    }

    #[test]
    fn not_mcap_is_a_format_error() {
        let err = read("a.mcap", b"hello", ReadOptions::default()).unwrap_err().to_string();
        assert_eq!(err, "a.mcap: not an MCAP file (no MCAP magic at the start)");
    }
}
