//! `[excitation]`: the rig file's default amplitudes for each excitation kind, and their
//! validation. The excitations themselves are `model::excitation`.

use serde::{Deserialize, Serialize};

use crate::error::TwinError;

/// `[excitation]`: default amplitudes for each kind.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExcitationDefaults {
    /// Tip tap: force impulse at the accelerometer (N·s), delivered within the first tick.
    pub tap_impulse_n_s: f64,
    /// Release: initial static tip deflection (m) under a tip load, released at t = 0.
    pub release_tip_deflection_m: f64,
    /// Sine: signal-generator amplitude at the amplifier input (V).
    pub sine_amplitude_v: f64,
    /// Sine: linear amplitude ramp-in time (s), so the start does not ring mode 1.
    pub sine_ramp_s: f64,
    /// Chirp: start frequency.
    pub chirp_start_hz: f64,
    /// Chirp: end frequency.
    pub chirp_end_hz: f64,
    /// Chirp: sweep time (linear sweep; repeats after).
    pub chirp_sweep_s: f64,
    /// Chirp: amplitude at the amplifier input (V).
    pub chirp_amplitude_v: f64,
    /// Random: RMS of the white (per-sample) generator voltage (V).
    pub random_rms_v: f64,
    /// Random: generator seed.
    pub random_seed: u64,
}

impl ExcitationDefaults {
    /// Check the numbers; errors name `excitation.…` keys.
    pub fn validate(&self) -> Result<(), TwinError> {
        for (k, v) in [
            ("tap_impulse_n_s", self.tap_impulse_n_s),
            ("release_tip_deflection_m", self.release_tip_deflection_m),
            ("sine_amplitude_v", self.sine_amplitude_v),
            ("chirp_amplitude_v", self.chirp_amplitude_v),
            ("random_rms_v", self.random_rms_v),
            ("sine_ramp_s", self.sine_ramp_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(TwinError::Config {
                    key: format!("excitation.{k}"),
                    message: format!("must be finite and >= 0, got {v}"),
                });
            }
        }
        for (k, v) in [
            ("chirp_start_hz", self.chirp_start_hz),
            ("chirp_end_hz", self.chirp_end_hz),
            ("chirp_sweep_s", self.chirp_sweep_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(TwinError::Config {
                    key: format!("excitation.{k}"),
                    message: format!("must be finite and > 0, got {v}"),
                });
            }
        }
        Ok(())
    }
}
