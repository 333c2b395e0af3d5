//! Tuning the joint springs and damping so the twin's modes 1–2 hit the measured targets.

use crate::config::{BeamConfig, TuningParams};
use crate::error::TwinError;
use crate::model::chain::Beam;
use crate::model::layout::ChainLayout;
use crate::model::modal::{twin_modes, TwinMode};
use crate::model::params::JointParams;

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

/// The joint parameters a twin of `cfg` uses: the config's stored `[twin.tuning]`, or tuned now.
/// The one place that decides between the two.
pub fn tuned_params(cfg: &BeamConfig) -> Result<JointParams, TwinError> {
    let tuning = match &cfg.twin.tuning {
        Some(t) => t.clone(),
        None => tune(cfg)?.params,
    };
    let layout = ChainLayout::new(cfg, cfg.twin.segments);
    JointParams::tuned(&layout, &tuning, cfg.beam.length_m)
}

impl Beam {
    /// Build the chain with tuned parameters ([`tuned_params`]: the config's `[twin.tuning]`,
    /// or tune now).
    pub fn new(cfg: &BeamConfig) -> Result<Self, TwinError> {
        Self::with_params(cfg, cfg.twin.segments, tuned_params(cfg)?)
    }
}
