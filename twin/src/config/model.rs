//! `[model]`: what the physical model (the FE reference the twin reproduces) includes, and the
//! damping law for modes without a measured ζ. Validation only; the model is `reference::physical`.

use serde::{Deserialize, Serialize};

use crate::error::TwinError;

/// How modes without a measured damping ratio are damped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum DampingLaw {
    /// One ζ for every mode without a measured one (`model.damping_ratio`, else the mean of
    /// the measured ζ, else 0.005). The default: glass-fibre/epoxy has a loss factor nearly
    /// independent of frequency, so a constant ζ is the physical assumption, and it does not
    /// hide the higher modes behind damping that grows with frequency.
    #[default]
    Constant,
    /// ζ(ω) = α/(2ω) + βω/2 through the measured ζ1, ζ2 (needs `[targets]`). Grows linearly
    /// with frequency above mode 2.
    Rayleigh,
}

impl DampingLaw {
    /// The law's name as written in the rig file.
    pub fn name(self) -> &'static str {
        match self {
            DampingLaw::Constant => "constant",
            DampingLaw::Rayleigh => "rayleigh",
        }
    }
}

/// ζ of a mode without a measured one when neither `model.damping_ratio` nor `[targets]` says.
pub const DEFAULT_DAMPING_RATIO: f64 = 0.005;

/// `[model]`: what the physical model includes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelSettings {
    /// Include the PZT patches' mass (they are on the beam: default true).
    #[serde(default = "yes")]
    pub patch_mass: bool,
    /// Include the PZT patches' bending stiffness (perfect bond; default true).
    #[serde(default = "yes")]
    pub patch_stiffness: bool,
    /// The share of the perfectly bonded patches' bending stiffness that the bond transmits
    /// (0..=1; 1 = perfect bond). Calibration may lower it (see `reference::physical`).
    #[serde(default = "one")]
    pub patch_stiffness_factor: f64,
    /// Damping law for modes without a measured ζ.
    #[serde(default)]
    pub damping_law: DampingLaw,
    /// ζ of every mode without a measured one under the constant law (default: the mean of
    /// the measured ζ, or 0.005 without `[targets]`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub damping_ratio: Option<f64>,
    /// Hermite elements of the FE model (patch ends and the accelerometer become nodes too).
    #[serde(default = "sixty")]
    pub fe_elements: usize,
}

fn yes() -> bool {
    true
}

fn one() -> f64 {
    1.0
}

fn sixty() -> usize {
    60
}

impl Default for ModelSettings {
    fn default() -> Self {
        ModelSettings {
            patch_mass: true,
            patch_stiffness: true,
            patch_stiffness_factor: 1.0,
            damping_law: DampingLaw::Constant,
            damping_ratio: None,
            fe_elements: sixty(),
        }
    }
}

impl ModelSettings {
    /// Validate (keys under `model`); `has_targets` says whether `[targets]` is present.
    pub fn validate(&self, has_targets: bool) -> Result<(), TwinError> {
        let bad = |key: &str, m: String| TwinError::Config {
            key: format!("model.{key}"),
            message: m,
        };
        let f = self.patch_stiffness_factor;
        if !(f.is_finite() && (0.0..=1.0).contains(&f)) {
            return Err(bad(
                "patch_stiffness_factor",
                format!("must lie in [0, 1] (1 = a perfect bond), got {f}"),
            ));
        }
        if let Some(z) = self.damping_ratio {
            if !(z.is_finite() && z > 0.0 && z < 0.2) {
                return Err(bad(
                    "damping_ratio",
                    format!("must be a light damping ratio in (0, 0.2), got {z}"),
                ));
            }
            if self.damping_law == DampingLaw::Rayleigh {
                return Err(bad(
                    "damping_ratio",
                    "is for the constant law; the rayleigh law runs through [targets]".into(),
                ));
            }
        }
        if self.damping_law == DampingLaw::Rayleigh && !has_targets {
            return Err(bad(
                "damping_law",
                "\"rayleigh\" runs through the measured ζ1, ζ2 and needs [targets]".into(),
            ));
        }
        if !(8..=1000).contains(&self.fe_elements) {
            return Err(bad(
                "fe_elements",
                format!("must be in 8..=1000, got {}", self.fe_elements),
            ));
        }
        Ok(())
    }
}
