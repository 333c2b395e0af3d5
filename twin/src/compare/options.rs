//! What `compare` is asked: the alignment method, the thresholds (`METRIC=VALUE`) and the
//! options.

use serde::{Deserialize, Serialize};

use crate::error::TwinError;

/// How B is placed on A's time axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Align {
    /// Cross-correlation of the accelerometer channels.
    CrossCorrelation,
    /// A marker in both records: the first time the accelerometer's magnitude reaches half its
    /// peak (a tap, a release, a drive switched on), interpolated between samples.
    Onset,
    /// No shift.
    None,
    /// A given offset (s): b(t + offset) ≈ a(t).
    Fixed(f64),
}

impl Align {
    /// Parse `xcorr`, `onset`, `none` or a number of seconds.
    pub fn parse(s: &str) -> Result<Self, TwinError> {
        match s {
            "xcorr" => Ok(Align::CrossCorrelation),
            "onset" => Ok(Align::Onset),
            "none" => Ok(Align::None),
            v => v
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .map(Align::Fixed)
                .ok_or_else(|| TwinError::Argument {
                    name: "align",
                    message: format!("`{v}`: xcorr, onset, none or an offset in seconds"),
                }),
        }
    }
}

/// The metrics a threshold can name, with what they measure.
pub const METRICS: &[(&str, &str)] = &[
    ("accel_nrmse", "NRMSE of the accelerometer channel"),
    ("pzt_nrmse", "NRMSE of the PZT-sensor channel"),
    ("drive_nrmse", "NRMSE of the actuator drive"),
    (
        "accel_correlation_deficit",
        "1 − correlation of the accelerometer channels",
    ),
    ("offset_s", "time offset of B against A"),
    ("f1_diff_pct", "f1 of B − A, % of A"),
    ("f2_diff_pct", "f2 of B − A, % of A"),
    ("zeta1_diff_pct", "ζ1 of B − A, % of A"),
    ("zeta2_diff_pct", "ζ2 of B − A, % of A"),
    ("phi1_diff_deg", "φ1 of B − A"),
    ("phi2_diff_deg", "φ2 of B − A"),
    ("f3_diff_pct", "f3 of B − A, % of A"),
    ("zeta3_diff_pct", "ζ3 of B − A, % of A"),
    ("phi3_diff_deg", "φ3 of B − A"),
    (
        "mac1_deficit",
        "1 − MAC of mode 1's shapes (accelerometer, PZT) in A and B",
    ),
    ("mac2_deficit", "1 − MAC of mode 2's shapes"),
    ("mac3_deficit", "1 − MAC of mode 3's shapes"),
    ("settling_diff_s", "settling time of B − A"),
    ("peak_drive_diff_v", "peak drive of B − A"),
];

/// A `--fail-above METRIC=VALUE` threshold.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Threshold {
    /// One of [`METRICS`].
    pub metric: String,
    /// The largest magnitude that passes.
    pub limit: f64,
}

impl Threshold {
    /// Parse `METRIC=VALUE`.
    pub fn parse(spec: &str) -> Result<Self, TwinError> {
        let bad = |m: String| TwinError::Argument {
            name: "fail_above",
            message: m,
        };
        let (m, v) = spec
            .split_once('=')
            .ok_or_else(|| bad(format!("`{spec}`: expected METRIC=VALUE")))?;
        if !METRICS.iter().any(|(n, _)| *n == m) {
            let names: Vec<&str> = METRICS.iter().map(|(n, _)| *n).collect();
            return Err(bad(format!(
                "unknown metric `{m}` (metrics: {})",
                names.join(", ")
            )));
        }
        let limit = v
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite() && *x >= 0.0)
            .ok_or_else(|| bad(format!("`{m}`: `{v}` is not a limit >= 0")))?;
        Ok(Threshold {
            metric: m.into(),
            limit,
        })
    }
}

/// Comparison settings.
#[derive(Debug, Clone, PartialEq)]
pub struct CompareOptions {
    /// Alignment.
    pub align: Align,
    /// Largest offset the cross-correlation searches (s).
    pub max_offset_s: f64,
    /// Length of the records' beginnings the cross-correlation uses (s).
    pub align_window_s: f64,
    /// Frequency between modes 1 and 2 for identification (Hz).
    pub split_hz: f64,
    /// Channel metrics start this long after the overlap begins (s): e.g. 0.5 s to leave out a
    /// tap's first spike, which depends on the sample rate and the hammer more than on the beam.
    pub skip_s: f64,
    /// Thresholds.
    pub thresholds: Vec<Threshold>,
}

impl Default for CompareOptions {
    fn default() -> Self {
        CompareOptions {
            align: Align::CrossCorrelation,
            max_offset_s: 5.0,
            align_window_s: 120.0,
            split_hz: 8.0,
            skip_s: 0.0,
            thresholds: Vec::new(),
        }
    }
}
