//! The shadow's log channels, shared by the producer (the estimator on the writer thread) and
//! every reader (the live view, the console, `compare`, tests): `/shadow/state` (virtual
//! sensors), `/shadow/residual` (innovations, NIS), `/shadow/alarm` (what parted, with the
//! evidence). Schemas are generated from these structs (`hw::log::schema_of`): no type unions,
//! an absent value is an absent field.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// Topic names.
pub mod topic {
    /// Virtual sensors.
    pub const STATE: &str = "/shadow/state";
    /// Innovations and NIS.
    pub const RESIDUAL: &str = "/shadow/residual";
    /// Alarms.
    pub const ALARM: &str = "/shadow/alarm";
    /// The modal tracker's estimates.
    pub const MODES: &str = "/shadow/modes";
}

/// One mode's estimate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ModeEstimate {
    /// Mode number (1 = lowest).
    pub mode: u32,
    /// The model's frequency for it (Hz).
    pub frequency_hz: f64,
    /// Its deflection at the accelerometer now (m).
    pub deflection_m: f64,
    /// Its amplitude at the accelerometer, √(w² + (ẇ/ω)²) (m).
    pub amplitude_m: f64,
    /// The drive's share of its motion over the last second: the energy of the part the
    /// command explains (the model's response to the drive alone) over the whole, 0..1.
    pub drive_share: f64,
}

/// One `/shadow/state` message: what no sensor measures, estimated.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ShadowState {
    /// Sample time.
    pub t_s: f64,
    /// Deflection at the accelerometer (m), as `/daq/sample.tip_deflection_m` on a twin.
    pub tip_deflection_m: f64,
    /// Its rate (m/s).
    pub tip_velocity_mps: f64,
    /// Bending strain at the clamp's surface (m/m; positive: the top fibre stretched).
    pub clamp_strain: f64,
    /// Each band mode, lowest first.
    pub modes: Vec<ModeEstimate>,
}

/// One `/shadow/residual` message.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ShadowResidual {
    /// Sample time.
    pub t_s: f64,
    /// Accelerometer innovation, measured − predicted (V).
    pub accel_v: f64,
    /// PZT-sensor innovation (V).
    pub pzt_sensor_v: f64,
    /// Accelerometer innovation over its predicted standard deviation.
    pub accel_normalised: f64,
    /// PZT-sensor innovation over its predicted standard deviation.
    pub pzt_sensor_normalised: f64,
    /// Normalised innovation squared, eᵀS⁻¹e (χ² with 2 degrees of freedom when the model
    /// holds).
    pub nis: f64,
    /// The last complete detector window's mean NIS (2 when the model holds).
    pub window_mean_nis: f64,
}

/// What parted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AlarmKind {
    /// One channel's residual alone: a gain drift, a dropout, a stuck value.
    SensorFault,
    /// Both channels, not explained by a scaled drive: a mode moved.
    ModelMismatch,
    /// The response to the drive is scaled or gone.
    ActuatorFault,
}

impl AlarmKind {
    /// Its name (`sensor_fault`, `model_mismatch`, `actuator_fault`).
    pub fn name(self) -> &'static str {
        match self {
            AlarmKind::SensorFault => "sensor_fault",
            AlarmKind::ModelMismatch => "model_mismatch",
            AlarmKind::ActuatorFault => "actuator_fault",
        }
    }
}

/// One `/shadow/alarm` message: raised when a kind (and channel) first appears, not again while
/// it stays.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ShadowAlarm {
    /// When the window that raised it ended.
    pub t_s: f64,
    /// What parted: `sensor_fault`, `model_mismatch` or `actuator_fault` ([`AlarmKind::name`];
    /// a string, so the schema holds no `oneOf`).
    pub kind: String,
    /// A sensor fault's channel (`accel_v`, `pzt_sensor_v`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub channel: Option<String>,
    /// The window's NIS sum (both channels) and its threshold.
    pub statistic: f64,
    /// The threshold (χ² quantile at the stated false-alarm rate).
    pub threshold: f64,
    /// Each one-sensor filter's window sum: accelerometer only, then PZT sensor only; and the
    /// level (χ², 10⁻⁹) under which one counts as consistent.
    pub single_sensor: [f64; 2],
    /// The consistency level for the one-sensor sums.
    pub single_threshold: f64,
    /// An actuator fault's estimated gain ratio (drive response now / the model's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gain_ratio: Option<f64>,
    /// The window (s): the detector's, or the modal tracker's for its alarm.
    pub window_s: f64,
    /// The modal tracker's alarm: the mode that moved (1, 2). Its `statistic` is then
    /// |f − f_model| (Hz) and `threshold` the interval's half-width (Hz); the one-sensor sums
    /// are 0 (no window test).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mode: Option<u32>,
    /// The modal tracker's alarm: how much the mode moved, f / f_model − 1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frequency_shift: Option<f64>,
    /// The evidence in words.
    pub detail: String,
}

/// One mode as the modal tracker has it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct TrackedMode {
    /// Mode number (1, 2).
    pub mode: u32,
    /// Its damped frequency over the window (Hz).
    pub frequency_hz: f64,
    /// The 95 % interval's lower end (jackknife over the window's segments).
    pub frequency_hz_low: f64,
    /// Its upper end.
    pub frequency_hz_high: f64,
    /// Its damping ratio.
    pub damping_ratio: f64,
    /// The model's value: the loop as run (the run's law closed around the shadow's plant).
    pub model_frequency_hz: f64,
    /// f / f_model − 1.
    pub shift: f64,
    /// Whether the interval covers the model's value.
    pub covers_model: bool,
}

/// One `/shadow/modes` message: the modal tracker's estimate over the last `window_s`, made
/// every few seconds of data. A mode SSI did not find is absent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ShadowModes {
    /// The last sample's time.
    pub t_s: f64,
    /// The window (s).
    pub window_s: f64,
    /// Modes 1 and 2.
    pub modes: Vec<TrackedMode>,
}

impl ShadowAlarm {
    /// Its kind and, for a sensor fault, the channel: `sensor_fault: accel_v`.
    pub fn headline(&self) -> String {
        match &self.channel {
            Some(c) => format!("{}: {c}", self.kind),
            None => self.kind.clone(),
        }
    }
}

impl ShadowModes {
    /// The tracked modes on one line: ` f1 2.4981 Hz [2.4702, 2.5260] against the model's
    /// 2.4981 (+0.00 %)` for each (`, outside` when the interval misses the model's value).
    pub fn modes_text(&self) -> String {
        self.modes
            .iter()
            .map(|t| {
                format!(
                    " f{} {:.4} Hz [{:.4}, {:.4}] against the model's {:.4} ({:+.2} %{})",
                    t.mode,
                    t.frequency_hz,
                    t.frequency_hz_low,
                    t.frequency_hz_high,
                    t.model_frequency_hz,
                    100.0 * t.shift,
                    if t.covers_model { "" } else { ", outside" }
                )
            })
            .collect()
    }
}

hw::impl_message!(ShadowState, topic::STATE, "beamtwin.ShadowState");
hw::impl_message!(ShadowResidual, topic::RESIDUAL, "beamtwin.ShadowResidual");
hw::impl_message!(ShadowAlarm, topic::ALARM, "beamtwin.ShadowAlarm");
hw::impl_message!(ShadowModes, topic::MODES, "beamtwin.ShadowModes");
