//! Open-loop experiments on the twin: a tip tap and its free decay, identified.

use crate::error::TwinError;
use crate::ident::fit::{decimate, matrix_pencil, spectral_peak, IdentifiedMode};
use crate::model::chain::{Beam, BeamOutputs};

/// Tap the tip with an impulse `impulse_ns` (a force held for one tick) and record
/// `duration_s` of free decay, one sample per tick.
pub fn tap_free_decay(beam: &mut Beam, impulse_ns: f64, duration_s: f64) -> Vec<BeamOutputs> {
    let tick = beam.config().twin.tick_s;
    let ticks = (duration_s / tick).round() as usize;
    let mut out = Vec::with_capacity(ticks);
    beam.set_tip_force(impulse_ns / tick);
    out.push(beam.step());
    beam.set_tip_force(0.0);
    for _ in 1..ticks {
        out.push(beam.step());
    }
    out
}

/// Modes 1 and 2 identified from a free decay of the tip acceleration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FreeDecayId {
    /// Matrix-pencil estimates (frequency and damping), modes 1 and 2.
    pub pencil: [IdentifiedMode; 2],
    /// Spectral-peak frequencies, modes 1 and 2.
    pub spectral: [IdentifiedMode; 2],
}

/// Identify modes 1–2 from tip-acceleration samples at period `dt_s`, skipping the first
/// `skip_s` (while the heavily damped higher modes die out). `f_split_hz` separates the
/// spectral search bands of modes 1 and 2.
pub fn identify_free_decay(
    accel: &[f64],
    dt_s: f64,
    skip_s: f64,
    f_split_hz: f64,
) -> Result<FreeDecayId, TwinError> {
    let skip = (skip_s / dt_s).round() as usize;
    let data = accel.get(skip..).unwrap_or(&[]);
    // Decimate to ~100 Hz: modes 1–2 stay well below Nyquist, the pencil stays small.
    let factor = ((0.01 / dt_s).round() as usize).max(1);
    let dec = decimate(data, factor);
    let modes = matrix_pencil(&dec, dt_s * factor as f64, 4)?;
    let pick = |lo: f64, hi: f64| -> Result<IdentifiedMode, TwinError> {
        modes
            .iter()
            .filter(|m| m.frequency_hz > lo && m.frequency_hz <= hi)
            .max_by(|a, b| a.amplitude.total_cmp(&b.amplitude))
            .copied()
            .ok_or(TwinError::Numerical {
                what: "free-decay identification",
                message: format!("no mode found between {lo} and {hi} Hz"),
            })
    };
    let nyq = 0.5 / (dt_s * factor as f64);
    Ok(FreeDecayId {
        pencil: [pick(0.05, f_split_hz)?, pick(f_split_hz, nyq)?],
        spectral: [
            spectral_peak(data, dt_s, 0.05, f_split_hz)?,
            spectral_peak(data, dt_s, f_split_hz, 0.5 / dt_s * 0.9)?,
        ],
    })
}
