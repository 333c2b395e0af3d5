//! `[twin.tuning]`: the stored parameters of the tuning law (written by `beamtwin tune`), and
//! their validation. The tuner is `model::tuning`.

use serde::{Deserialize, Serialize};

use crate::error::TwinError;

/// The tuning law's parameters (written back to `[twin.tuning]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TuningParams {
    /// Multiplier on every joint's EI-derived stiffness.
    pub stiffness_scale: f64,
    /// Linear stiffness taper: k_j ∝ 1 + tilt·(x_j/L − ½).
    pub stiffness_tilt: f64,
    /// Added modal damping c_i = 2Δζ_i ω_i for modes 1 and 2 (1/s), applied as explicit
    /// rank-one joint-torque terms; negative values remove the integrator's numerical damping.
    pub modal_damping_per_s: [f64; 2],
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
            return Err(bad(
                "stiffness_tilt",
                "must be finite with |tilt| < 1.9 (stiffness stays positive)",
            ));
        }
        if self.modal_damping_per_s.iter().any(|c| !c.is_finite()) {
            return Err(bad("modal_damping_per_s", "must be finite"));
        }
        Ok(())
    }
}

impl TuningParams {
    /// No tuning: EI/Δx springs, no modal correction.
    pub fn identity() -> Self {
        TuningParams {
            stiffness_scale: 1.0,
            stiffness_tilt: 0.0,
            modal_damping_per_s: [0.0, 0.0],
        }
    }
}
