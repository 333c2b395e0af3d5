//! What `compare` finds: per-log summaries, channel metrics, the alignment, threshold results.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::ident::from_log::ModeIdentification;

/// One log's own numbers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LogSummary {
    /// Where it came from.
    pub path: String,
    /// Backend recorded in the log (`twin`, `udp://…`, `import:…`).
    pub backend: String,
    /// Control law recorded.
    pub law: String,
    /// Excitation recorded.
    pub excitation: String,
    /// Sample rate.
    pub sample_rate_hz: f64,
    /// Samples in the log.
    pub samples: usize,
    /// Identified modes (empty if identification failed).
    pub modes: Vec<ModeIdentification>,
    /// Why identification failed, if it did.
    pub identification_error: Option<String>,
    /// Settling to 5 % of the first 0.4 s peak, on the overlap.
    pub settling_time_s: Option<f64>,
    /// Largest |drive| (amplifier input) on the overlap.
    pub peak_drive_v: f64,
    /// Largest |actuator voltage| where the log has it.
    pub peak_amp_v: Option<f64>,
    /// RMS of the accelerometer channel on the overlap.
    pub rms_accel_v: f64,
}

impl LogSummary {
    pub(super) fn mode(&self, i: usize) -> Option<&ModeIdentification> {
        self.modes.iter().find(|m| m.mode == i)
    }
}

/// Agreement of one channel.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChannelMetrics {
    /// `accel`, `pzt` or `drive`.
    pub channel: String,
    /// ‖b − a‖/‖a − ā‖ (None when A is constant).
    pub nrmse: Option<f64>,
    /// Pearson correlation (None when either is constant).
    pub correlation: Option<f64>,
    /// RMS of A.
    pub rms_a: f64,
    /// RMS of B.
    pub rms_b: f64,
}

/// How the logs were put on one time axis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Alignment {
    /// `xcorr`, `none` or `fixed`.
    pub method: String,
    /// b(t + offset) ≈ a(t).
    pub offset_s: f64,
    /// Normalised cross-correlation at the offset (xcorr only).
    pub correlation: Option<f64>,
    /// The common sample rate.
    pub common_rate_hz: f64,
    /// Length of the overlap.
    pub overlap_s: f64,
    /// Channel metrics start this long into the overlap.
    pub skip_s: f64,
}

/// A threshold and its outcome.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ThresholdResult {
    /// Metric name.
    pub metric: String,
    /// Limit on its magnitude.
    pub limit: f64,
    /// Its value (None: not available for these logs, which fails the threshold).
    pub value: Option<f64>,
    /// Whether it failed.
    pub exceeded: bool,
}

/// Everything `compare` reports.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Comparison {
    /// Log A.
    pub a: LogSummary,
    /// Log B.
    pub b: LogSummary,
    /// Alignment.
    pub alignment: Alignment,
    /// Per-channel agreement.
    pub channels: Vec<ChannelMetrics>,
    /// Every metric of [`METRICS`] that is available.
    pub metrics: BTreeMap<String, f64>,
    /// Threshold outcomes.
    pub thresholds: Vec<ThresholdResult>,
    /// No threshold exceeded.
    pub passed: bool,
}

/// The two logs on the common grid (for pictures).
#[derive(Debug, Clone, Default)]
pub struct Aligned {
    /// Time on A's axis.
    pub t_s: Vec<f64>,
    /// A: accel, pzt, drive.
    pub a: [Vec<f64>; 3],
    /// B: accel, pzt, drive, shifted by the offset.
    pub b: [Vec<f64>; 3],
    /// Sample period of the grid.
    pub dt_s: f64,
}
