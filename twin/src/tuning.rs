//! Tuning the joint springs and damping so the twin's modes 1–2 hit the measured targets.

use serde::{Deserialize, Serialize};

use crate::config::BeamConfig;
use crate::error::TwinError;

/// The tuning law's parameters (written back to `[twin.tuning]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TuningParams {
    /// Multiplier on every joint's EI-derived stiffness.
    pub stiffness_scale: f64,
    /// Linear stiffness taper: k_j ∝ 1 + tilt·(x_j/L − ½).
    pub stiffness_tilt: f64,
    /// Stiffness-proportional joint damping d_j = β·k_j (s).
    pub damping_per_stiffness_s: f64,
}

impl TuningParams {
    /// Validate (keys under `twin.tuning`).
    pub fn validate(&self) -> Result<(), TwinError> {
        let bad = |key: &str, m: &str| TwinError::Config {
            key: format!("twin.tuning.{key}"),
            message: m.to_string(),
        };
        if !(self.stiffness_scale.is_finite() && self.stiffness_scale > 0.0) {
            return Err(bad("stiffness_scale", "must be finite and > 0"));
        }
        if !(self.stiffness_tilt.is_finite() && self.stiffness_tilt.abs() < 1.9) {
            return Err(bad("stiffness_tilt", "must be finite with |tilt| < 1.9 (stiffness stays positive)"));
        }
        if !self.damping_per_stiffness_s.is_finite() {
            return Err(bad("damping_per_stiffness_s", "must be finite"));
        }
        Ok(())
    }
}

/// Result of a tuning run.
#[derive(Debug, Clone)]
pub struct TuningResult {
    /// The parameters found.
    pub params: TuningParams,
}

/// Tune the config's twin (placeholder until the modal analysis lands).
pub fn tune(_cfg: &BeamConfig) -> Result<TuningResult, TwinError> {
    Err(TwinError::Tuning("not yet".into()))
}
