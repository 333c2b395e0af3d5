//! Tuning the joint springs and damping so the twin's modes 1–2 hit the measured targets.

use serde::{Deserialize, Serialize};

use crate::chain::{Beam, ChainLayout, JointParams};
use crate::config::BeamConfig;
use crate::error::TwinError;
use crate::modal::{twin_modes, TwinMode};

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

/// Result of a tuning run.
#[derive(Debug, Clone)]
pub struct TuningResult {
    /// The parameters found.
    pub params: TuningParams,
    /// The tuned twin's lowest three modes, by its own step-map eigen-analysis.
    pub modes: Vec<TwinMode>,
    /// Outer iterations used.
    pub iterations: usize,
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

/// Relative frequency tolerance the tuner converges to (well inside the 0.2 % requirement).
pub const FREQUENCY_TOLERANCE: f64 = 2e-5;
/// Relative damping tolerance the tuner converges to (well inside the 5 % requirement).
pub const DAMPING_TOLERANCE: f64 = 1e-3;

/// Modes of the twin built with `p`, by linearising its own substep map.
pub fn evaluate(
    cfg: &BeamConfig,
    p: &TuningParams,
    count: usize,
) -> Result<Vec<TwinMode>, TwinError> {
    let n = cfg.twin.segments;
    let layout = ChainLayout::new(cfg, n);
    let jp = JointParams::tuned(&layout, p, cfg.beam.length_m)?;
    let mut beam = Beam::with_params(cfg, n, jp)?;
    twin_modes(&mut beam, count)
}

/// Tune stiffness scale and tilt (Newton on log-frequencies, finite-difference Jacobian) and
/// the two modal damping terms (secant on ζ) until modes 1–2 of the twin's *own discrete step
/// map* hit `cfg.targets`. Deterministic: the same config always gives the same parameters.
pub fn tune(cfg: &BeamConfig) -> Result<TuningResult, TwinError> {
    let ft = cfg.targets.frequencies_hz;
    let zt = cfg.targets.damping_ratios;
    let mut p = TuningParams::identity();
    let fz = |m: &[TwinMode]| -> Result<([f64; 2], [f64; 2]), TwinError> {
        if m.len() < 2 {
            return Err(TwinError::Tuning(
                "twin has fewer than two oscillatory modes".into(),
            ));
        }
        Ok((
            [m[0].frequency_hz, m[1].frequency_hz],
            [m[0].damping_ratio, m[1].damping_ratio],
        ))
    };
    for it in 0..40 {
        let modes = evaluate(cfg, &p, 3)?;
        let (f, z) = fz(&modes)?;
        let ferr = [f[0] / ft[0] - 1.0, f[1] / ft[1] - 1.0];
        let zerr = [z[0] / zt[0] - 1.0, z[1] / zt[1] - 1.0];
        if ferr.iter().all(|e| e.abs() < FREQUENCY_TOLERANCE)
            && zerr.iter().all(|e| e.abs() < DAMPING_TOLERANCE)
        {
            return Ok(TuningResult {
                params: p,
                modes,
                iterations: it,
            });
        }
        // Frequencies: Newton in (ln scale, tilt) on ln f.
        let delta: f64 = 1e-4;
        let mut jac = [[0.0; 2]; 2];
        for (col, bump) in [(0usize, 0usize), (1, 1)] {
            let mut q = p.clone();
            if bump == 0 {
                q.stiffness_scale *= (delta).exp();
            } else {
                q.stiffness_tilt += delta;
            }
            let (fq, _) = fz(&evaluate(cfg, &q, 2)?)?;
            for row in 0..2 {
                jac[row][col] = ((fq[row] / f[row]).ln()) / delta;
            }
        }
        let r = [(ft[0] / f[0]).ln(), (ft[1] / f[1]).ln()];
        let det = jac[0][0] * jac[1][1] - jac[0][1] * jac[1][0];
        if det.abs() < 1e-12 {
            return Err(TwinError::Tuning(
                "stiffness scale and tilt do not move modes 1 and 2 independently".into(),
            ));
        }
        let du0 = (r[0] * jac[1][1] - jac[0][1] * r[1]) / det;
        let du1 = (jac[0][0] * r[1] - jac[1][0] * r[0]) / det;
        p.stiffness_scale *= du0.clamp(-0.5, 0.5).exp();
        p.stiffness_tilt = (p.stiffness_tilt + du1.clamp(-0.3, 0.3)).clamp(-1.5, 1.5);
        // Damping: each modal term shifts its own mode's decay rate by c/2.
        for i in 0..2 {
            let omega = 2.0 * std::f64::consts::PI * f[i];
            p.modal_damping_per_s[i] += 2.0 * (zt[i] - z[i]) * omega;
        }
    }
    Err(TwinError::Tuning(format!(
        "no convergence in 40 iterations (last parameters {p:?})"
    )))
}
