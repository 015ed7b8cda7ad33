//! `robot.toml`: where each device is, how the robot is built, where logs go, what it does.
//! Unknown keys and bad values are errors that name the key and the line.

use serde::Deserialize;

/// The commented default configuration (`rfidbot config --example`).
pub const EXAMPLE: &str = r#"# rfidbot robot configuration. Every key is optional; these are the defaults.

[create]
# The iRobot Create's serial port (57600 baud). `rfidbot udev` makes /dev/robot/* links.
port = "/dev/robot/create"
# Full mode turns off the firmware's own cliff and wheel-drop stops (rfidbot's stay on).
full_mode = false

[laser]
# The Hokuyo's serial port, or HOST:PORT for Ethernet models (port 10940).
port = "/dev/robot/laser"
# Serial rate (USB models ignore it; RS-232 ones are switched to it with SS).
baud = 115200
# Where the laser sits on the robot: metres ahead (x) and left (y) of the centre, heading.
mount = { x = 0.13, y = 0.0, theta_deg = 0.0 }

[rfid]
# The ThingMagic M5e's serial port.
port = "/dev/robot/rfidreader"
# Regulatory region: na, eu, kr, in, jp, prc, eu2, eu3, open.
region = "na"
# Read power, dBm (5 to 30).
power_dbm = 30.0
# Read Tag Multiple's search time per cycle, ms.
read_timeout_ms = 50
# Where the antenna sits on the robot (its boresight is theta_deg).
mount = { x = 0.05, y = 0.0, theta_deg = 0.0 }

# A USB camera (V4L2, MJPEG) recording to /camera/image/compressed: uncomment the section to
# use one. (Built in unless rfidbot was built with --no-default-features.)
# [camera]
# device = "/dev/video0"
# width = 640
# height = 480
# fps = 10

[log]
# Where `rfidbot run` writes its MCAP logs (one file per run, named by the start time).
dir = "logs"

[behavior]
# What the robot does: hallway (the centroid-of-free-space drive), teleop (the keyboard:
# arrows or WASD, space stops, t switches to hallway and back) or idle (record only).
mode = "hallway"

[run]
# Devices that must open for the run to go on ("laser", "create", "rfid", "camera"); the others are
# reported when they fail and retried while the run goes on.
require = []
"#;

/// A device's pose on the robot.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mount {
    /// Metres ahead of the centre.
    #[serde(default)]
    pub x: f64,
    /// Metres left of the centre.
    #[serde(default)]
    pub y: f64,
    /// Heading on the robot, degrees.
    #[serde(default)]
    pub theta_deg: f64,
}

/// The Create.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CreateConfig {
    /// Serial port.
    pub port: String,
    /// Use Full mode.
    pub full_mode: bool,
}

impl Default for CreateConfig {
    fn default() -> Self {
        CreateConfig { port: "/dev/robot/create".into(), full_mode: false }
    }
}

/// The laser.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LaserConfig {
    /// Serial port or HOST:PORT.
    pub port: String,
    /// Serial rate.
    pub baud: u32,
    /// Pose on the robot.
    pub mount: Mount,
}

impl Default for LaserConfig {
    fn default() -> Self {
        LaserConfig {
            port: "/dev/robot/laser".into(),
            baud: 115_200,
            mount: Mount { x: 0.13, y: 0.0, theta_deg: 0.0 },
        }
    }
}

/// The RFID reader.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RfidConfig {
    /// Serial port.
    pub port: String,
    /// Region name.
    pub region: String,
    /// Read power, dBm.
    pub power_dbm: f64,
    /// Search time per cycle, ms.
    pub read_timeout_ms: u16,
    /// Antenna pose on the robot.
    pub mount: Mount,
}

impl Default for RfidConfig {
    fn default() -> Self {
        RfidConfig {
            port: "/dev/robot/rfidreader".into(),
            region: "na".into(),
            power_dbm: 30.0,
            read_timeout_ms: 50,
            mount: Mount { x: 0.05, y: 0.0, theta_deg: 0.0 },
        }
    }
}

/// The camera (used when its section is present).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraConfig {
    /// The V4L2 device.
    pub device: String,
    /// Frame width asked for, pixels.
    pub width: u32,
    /// Frame height asked for, pixels.
    pub height: u32,
    /// Frames per second asked for.
    pub fps: u32,
}

impl Default for CameraConfig {
    fn default() -> Self {
        CameraConfig { device: "/dev/video0".into(), width: 640, height: 480, fps: 10 }
    }
}

/// Logs.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LogConfig {
    /// Directory for run logs.
    pub dir: String,
}

impl Default for LogConfig {
    fn default() -> Self {
        LogConfig { dir: "logs".into() }
    }
}

/// What the robot does.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Behavior {
    /// The hallway drive.
    #[default]
    Hallway,
    /// Keyboard driving.
    Teleop,
    /// Record only.
    Idle,
}

#[derive(Clone, Debug, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
struct BehaviorSection {
    mode: Behavior,
}

/// Run options.
#[derive(Clone, Debug, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct RunSection {
    /// Devices that must open.
    pub require: Vec<String>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
struct File {
    create: CreateConfig,
    laser: LaserConfig,
    rfid: RfidConfig,
    camera: Option<CameraConfig>,
    log: LogConfig,
    behavior: BehaviorSection,
    run: RunSection,
}

/// The whole configuration.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotConfig {
    /// The Create.
    pub create: CreateConfig,
    /// The laser.
    pub laser: LaserConfig,
    /// The RFID reader.
    pub rfid: RfidConfig,
    /// The camera, when there is one.
    pub camera: Option<CameraConfig>,
    /// Logs.
    pub log: LogConfig,
    /// Behaviour.
    pub behavior: Behavior,
    /// Run options.
    pub run: RunSection,
}

impl Default for RobotConfig {
    fn default() -> Self {
        RobotConfig::parse("defaults", "").expect("the defaults are valid")
    }
}

/// Why a configuration is wrong.
#[derive(Debug, thiserror::Error)]
#[error("{source_name}:{line}: {message}")]
pub struct ConfigError {
    /// The file.
    pub source_name: String,
    /// 1-based line (1 when the whole file is concerned).
    pub line: usize,
    /// What was wrong, naming the key.
    pub message: String,
}

/// The devices a run knows.
pub const DEVICES: [&str; 4] = ["laser", "create", "rfid", "camera"];

impl RobotConfig {
    /// Parses `robot.toml`'s text.
    pub fn parse(source: &str, text: &str) -> Result<RobotConfig, ConfigError> {
        let line_of = |offset: usize| {
            text.as_bytes()[..offset.min(text.len())].iter().filter(|&&b| b == b'\n').count() + 1
        };
        let f: File = toml::from_str(text).map_err(|e| ConfigError {
            source_name: source.into(),
            line: e.span().map_or(1, |s| line_of(s.start)),
            message: e.message().trim().to_owned(),
        })?;
        let bad = |key: &str, message: String| {
            let line = text.find(&format!("{key} ")).or_else(|| text.find(key)).map_or(1, line_of);
            ConfigError { source_name: source.into(), line, message: format!("{key}: {message}") }
        };
        if m5e::Region::from_name(&f.rfid.region).is_none() {
            return Err(bad(
                "region",
                format!("unknown region {:?} (na, eu, kr, in, jp, prc, eu2, eu3, open)", f.rfid.region),
            ));
        }
        if !(5.0..=30.0).contains(&f.rfid.power_dbm) {
            return Err(bad("power_dbm", format!("{} dBm is outside 5..30", f.rfid.power_dbm)));
        }
        if !(10..=1000).contains(&f.rfid.read_timeout_ms) {
            return Err(bad("read_timeout_ms", format!("{} ms is outside 10..1000", f.rfid.read_timeout_ms)));
        }
        for d in &f.run.require {
            if !DEVICES.contains(&d.as_str()) {
                return Err(bad("require", format!("unknown device {d:?} (laser, create, rfid, camera)")));
            }
            if d == "camera" && f.camera.is_none() {
                return Err(bad("require", "camera is required but there is no [camera] section".into()));
            }
        }
        for (key, m) in [("mount", f.laser.mount), ("mount", f.rfid.mount)] {
            if ![m.x, m.y, m.theta_deg].iter().all(|v| v.is_finite() && v.abs() < 10.0 * 360.0) {
                return Err(bad(key, "mount values must be finite".into()));
            }
        }
        if let Some(c) = &f.camera {
            if !(16..=8192).contains(&c.width) || !(16..=8192).contains(&c.height) {
                return Err(bad("width", format!("{}×{} is not a camera frame size", c.width, c.height)));
            }
            if !(1..=120).contains(&c.fps) {
                return Err(bad("fps", format!("{} frames per second is outside 1..120", c.fps)));
            }
        }
        Ok(RobotConfig {
            create: f.create,
            laser: f.laser,
            rfid: f.rfid,
            camera: f.camera,
            log: f.log,
            behavior: f.behavior.mode,
            run: f.run,
        })
    }

    /// Reads a `robot.toml`.
    pub fn load(path: &std::path::Path) -> Result<RobotConfig, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError {
            source_name: path.display().to_string(),
            line: 1,
            message: e.to_string(),
        })?;
        RobotConfig::parse(&path.display().to_string(), &text)
    }
}

/// udev rules that give the robot's USB devices stable names under /dev/robot/, as the 2009
/// robot had.
pub const UDEV_RULES: &str = r#"# /etc/udev/rules.d/99-rfidbot.rules: stable names for the robot's devices.
# Install:  rfidbot udev | sudo tee /etc/udev/rules.d/99-rfidbot.rules
#           sudo udevadm control --reload-rules && sudo udevadm trigger
# Check the ids of your own adapters with `udevadm info -a -n /dev/ttyUSB0` (or ttyACM0) and
# add ATTRS{serial}=="..." where two devices share a vendor and product id.

# iRobot Create: its FTDI FT232R USB-serial cable.
SUBSYSTEM=="tty", ATTRS{idVendor}=="0403", ATTRS{idProduct}=="6001", SYMLINK+="robot/create", GROUP="dialout", MODE="0660"
# Hokuyo URG-04LX: USB CDC-ACM.
SUBSYSTEM=="tty", ATTRS{idVendor}=="15d1", ATTRS{idProduct}=="0000", SYMLINK+="robot/laser", GROUP="dialout", MODE="0660"
# ThingMagic Mercury M5e development kit: FTDI FT232BL/R with ThingMagic's product id.
SUBSYSTEM=="tty", ATTRS{idVendor}=="0403", ATTRS{idProduct}=="6010", SYMLINK+="robot/rfidreader", GROUP="dialout", MODE="0660"
# A UVC webcam.
SUBSYSTEM=="video4linux", ATTRS{bInterfaceClass}=="0e", ATTR{index}=="0", SYMLINK+="robot/webcam", GROUP="video", MODE="0660"
"#;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_example_is_the_default() {
        assert_eq!(RobotConfig::parse("example", EXAMPLE).unwrap(), RobotConfig::default());
        let d = RobotConfig::default();
        assert_eq!(d.laser.mount.x, 0.13);
        assert_eq!(d.create.port, "/dev/robot/create");
        assert_eq!(d.behavior, Behavior::Hallway);
    }

    #[test]
    fn unknown_keys_and_bad_values_name_the_key_and_line() {
        let e = RobotConfig::parse("robot.toml", "[laser]\nprot = \"/dev/x\"\n").unwrap_err().to_string();
        assert!(e.starts_with("robot.toml:2: unknown field `prot`"), "{e}");
        let e = RobotConfig::parse("robot.toml", "[rfid]\nregion = \"mars\"\n").unwrap_err().to_string();
        assert!(e.starts_with("robot.toml:2: region: unknown region \"mars\""), "{e}");
        let e = RobotConfig::parse("robot.toml", "\n[rfid]\npower_dbm = 40\n").unwrap_err().to_string();
        assert_eq!(e, "robot.toml:3: power_dbm: 40 dBm is outside 5..30");
        let e = RobotConfig::parse("robot.toml", "[behavior]\nmode = \"dance\"\n").unwrap_err().to_string();
        assert!(e.starts_with("robot.toml:2: unknown variant `dance`"), "{e}");
        let e = RobotConfig::parse("robot.toml", "[run]\nrequire = [\"radar\"]\n").unwrap_err().to_string();
        assert!(e.contains("require: unknown device \"radar\""), "{e}");
        let e = RobotConfig::parse("robot.toml", "[laser]\nbaud = \"fast\"\n").unwrap_err().to_string();
        assert!(e.starts_with("robot.toml:2: invalid type"), "{e}");
        let e = RobotConfig::parse("robot.toml", "[camera]\nfps = 500\n").unwrap_err().to_string();
        assert_eq!(e, "robot.toml:2: fps: 500 frames per second is outside 1..120");
        let e = RobotConfig::parse("robot.toml", "[run]\nrequire = [\"camera\"]\n").unwrap_err().to_string();
        assert!(e.contains("no [camera] section"), "{e}");
    }

    #[test]
    fn a_camera_section_turns_the_camera_on_with_defaults() {
        assert_eq!(RobotConfig::default().camera, None);
        let c = RobotConfig::parse("robot.toml", "[camera]\ndevice = \"/dev/video2\"\n").unwrap();
        assert_eq!(c.camera, Some(CameraConfig { device: "/dev/video2".into(), ..CameraConfig::default() }));
        // The example's commented section, uncommented, is valid.
        let uncommented = EXAMPLE
            .replace("# [camera]", "[camera]")
            .replace("# device", "device")
            .replace("# width", "width")
            .replace("# height", "height")
            .replace("# fps", "fps");
        assert_eq!(
            RobotConfig::parse("example", &uncommented).unwrap().camera,
            Some(CameraConfig::default())
        );
    }
}
