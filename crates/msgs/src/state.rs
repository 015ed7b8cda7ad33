//! The base's own sensors: bumpers, wheel drops, cliffs, battery, OI mode.

use serde::{Deserialize, Serialize};

/// Bumpers.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Bumps {
    /// Left bumper pressed.
    pub left: bool,
    /// Right bumper pressed.
    pub right: bool,
}

/// Wheel-drop switches.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct WheelDrops {
    /// Left wheel dropped.
    pub left: bool,
    /// Right wheel dropped.
    pub right: bool,
    /// Caster dropped.
    pub caster: bool,
}

/// Cliff sensors.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Cliffs {
    /// Left cliff sensor.
    pub left: bool,
    /// Front-left cliff sensor.
    pub front_left: bool,
    /// Front-right cliff sensor.
    pub front_right: bool,
    /// Right cliff sensor.
    pub right: bool,
}

/// Battery readings, in the units the Create reports.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Battery {
    /// Voltage, mV.
    pub voltage_mv: u16,
    /// Current, mA (negative while discharging).
    pub current_ma: i16,
    /// Temperature, °C.
    pub temperature_c: i8,
    /// Remaining charge, mAh.
    pub charge_mah: u16,
    /// Capacity, mAh.
    pub capacity_mah: u16,
}

impl Battery {
    /// Remaining charge as a percentage of capacity (0 when the capacity is unknown).
    pub fn percent(&self) -> f64 {
        if self.capacity_mah == 0 {
            0.0
        } else {
            100.0 * f64::from(self.charge_mah) / f64::from(self.capacity_mah)
        }
    }
}

/// The iRobot Open Interface mode.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OiMode {
    /// Powered, OI not started.
    #[default]
    Off,
    /// Sensors only; drive commands are ignored.
    Passive,
    /// Drives, but stops on cliffs, wheel drops and the charger.
    Safe,
    /// Drives with no safety stops.
    Full,
}

/// The base's sensor state (`/robot/state`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RobotState {
    /// Bumpers.
    pub bumps: Bumps,
    /// Wheel drops.
    pub wheel_drops: WheelDrops,
    /// Cliff sensors.
    pub cliffs: Cliffs,
    /// Battery.
    pub battery: Battery,
    /// OI mode.
    pub oi_mode: OiMode,
}

impl RobotState {
    /// Whether anything demands an immediate stop (a bump, wheel drop or cliff).
    pub fn must_stop(&self) -> bool {
        let b = self.bumps;
        let w = self.wheel_drops;
        let c = self.cliffs;
        b.left
            || b.right
            || w.left
            || w.right
            || w.caster
            || c.left
            || c.front_left
            || c.front_right
            || c.right
    }
}
