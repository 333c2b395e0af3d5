//! `beamtwin analyse`: a law's small-signal loop on the twin (closed-loop modes from the
//! linearised tick map, [`crate::analysis::loop_model`], on every channel the law reads), the
//! gain range that keeps it stable (APF's K_a; a state-space law's output `gain`), and the
//! paper's own stability argument — the Hurwitz check of Eq. 20 on the single-mode model.

use serde::{Deserialize, Serialize};

use controller::analysis::{
    apf_single_mode_polynomial, hurwitz_stable, polynomial_roots, LawModel,
};
use controller::{Apf, ControllerConfig, Law, SensingPath};

use crate::analysis::loop_model::{
    closed_loop, closed_loop_model, law_model_of, plant_for, plant_model, Channel,
};
use crate::config::BeamConfig;
use crate::error::TwinError;
use crate::model::chain::Beam;
use crate::model::twin_params;
use crate::reference::analytic::Cantilever;
use crate::reference::PhysicalModel;

/// One beam mode, open and closed loop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModeChange {
    /// 1 or 2.
    pub mode: usize,
    /// Open-loop frequency.
    pub open_frequency_hz: f64,
    /// Open-loop damping ratio.
    pub open_damping_ratio: f64,
    /// Closed-loop frequency.
    pub closed_frequency_hz: f64,
    /// Closed-loop damping ratio (< 0: the loop drives the mode unstable).
    pub closed_damping_ratio: f64,
}

/// APF gain sweep on the twin's loop (same Δt and corners as the analysed law).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GainSweep {
    /// Gains tried (V/V).
    pub gains_v_per_v: Vec<f64>,
    /// Stable at each gain?
    pub stable: Vec<bool>,
    /// Closed-loop ζ of modes 1 and 2 at each gain.
    pub damping_ratios: Vec<[f64; 2]>,
    /// Largest gain of the contiguous stable range from the smallest gain (None: unstable at once).
    pub max_stable_gain_v_per_v: Option<f64>,
}

/// Eq. 20 on the single-mode model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HurwitzCheck {
    /// Ψ of Eq. 19–20 for this rig (per V/V of K_a, the chain's gains included).
    pub psi_per_v_per_v: f64,
    /// K_a values checked.
    pub gains_v_per_v: Vec<f64>,
    /// Hurwitz verdict per gain.
    pub hurwitz_stable: Vec<bool>,
    /// Independent check: all roots of Eq. 20 in the left half-plane.
    pub roots_stable: Vec<bool>,
}

/// The full analysis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AnalysisReport {
    /// Law name.
    pub law: String,
    /// Stable small-signal loop?
    pub stable: bool,
    /// Largest |λ| of the closed loop.
    pub spectral_radius: f64,
    /// Modes 1 and 2, open vs closed loop.
    pub modes: Vec<ModeChange>,
    /// APF laws: the gain sweep.
    pub apf_gain_sweep: Option<GainSweep>,
    /// State-space laws: the sweep of the output `gain` (same A, B, C, D; the `_v_per_v`
    /// fields hold `gain`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub state_space_gain_sweep: Option<GainSweep>,
    /// State-space laws: the spectral radius of A (≥ 1: the controller alone is unstable).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub controller_spectral_radius: Option<f64>,
    /// The paper's Eq. 20 check.
    pub hurwitz_eq20: HurwitzCheck,
    /// The closed loop's f and ζ for every mode below the sampling Nyquist frequency (the same
    /// modes as `beamtwin modes`' band): the pole nearest each of the twin's band modes.
    pub closed_loop_band: Vec<BandLoopMode>,
}

/// Ψ of Eq. 19–20 with the analytic mode 1 (Eq. 2) of the bare beam and the rig's chain gains:
/// K_a (V/V) · accelerometer V per m/s² · amplifier gain · Ψ_paper.
pub fn psi_mode1(cfg: &BeamConfig) -> Result<f64, TwinError> {
    let cant = Cantilever::bare(cfg);
    let beta = cant.betas(1)?[0];
    let l = cfg.accelerometer.position_m;
    let phi_l = cant.shape(beta, l)[0];
    let dphi = cant.slope_difference(beta, cfg.actuator.x1_m, cfg.actuator.x2_m);
    let n = 2000;
    let dx = cfg.beam.length_m / n as f64;
    let int: f64 = (0..n)
        .map(|i| cant.shape(beta, (i as f64 + 0.5) * dx)[0].powi(2) * dx)
        .sum();
    let modal_mass = cant.mass_per_length_kg_m * int;
    let tau = 2.0 * std::f64::consts::PI;
    let sc = &cfg.signal_chain;
    let chain = sc.accelerometer.sensitivity_c_per_mps2
        * sc.accelerometer.charge_amp_gain_v_per_c
        * sc.amplifier.gain;
    // ω_f² = ab with the paper's 35 / 20 Hz corners; Ψ > 0 for mode 1 (paper §3.1).
    let wf2 = tau * 35.0 * tau * 20.0;
    Ok(-phi_l * cfg.moment_per_volt() * dphi * wf2 / modal_mass * chain)
}

/// One band mode in closed loop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BandLoopMode {
    /// Mode number.
    pub mode: usize,
    /// Closed-loop frequency.
    pub hz: f64,
    /// Closed-loop damping ratio.
    pub damping_ratio: f64,
    /// The same mode's damping ratio in open loop (the twin's own).
    pub open_damping_ratio: f64,
}

/// Analyse `law` on the rig `cfg`.
pub fn analyse(cfg: &BeamConfig, law: &ControllerConfig) -> Result<AnalysisReport, TwinError> {
    let dt = cfg.twin.tick_s;
    let model = PhysicalModel::of(cfg)?;
    let params = twin_params(&model)?;
    let mut beam = Beam::with_params(cfg, cfg.twin.segments, params)?;
    let f12 = model.first_two_hz();
    let built = law.build(dt)?;
    // The plant on the law's own channels (PPF: the PZT sensor; a state-space law: either or
    // both); the open loop is the same plant with no control.
    let k = law_model_of(built.as_ref())?;
    let plant = plant_for(&mut beam, &k)?;
    let open = closed_loop_model(&plant, &LawModel::zero(&k.inputs), dt)?;
    let closed = closed_loop_model(&plant, &k, dt)?;
    let mut modes = Vec::new();
    for (i, f) in f12.iter().enumerate() {
        let (o, c) = (open.nearest(*f), closed.nearest(*f));
        if let (Some(o), Some(c)) = (o, c) {
            modes.push(ModeChange {
                mode: i + 1,
                open_frequency_hz: o.frequency_hz,
                open_damping_ratio: o.damping_ratio,
                closed_frequency_hz: c.frequency_hz,
                closed_damping_ratio: c.damping_ratio,
            });
        }
    }
    let band = super::modes::band(&mut beam, &model)?;
    let closed_loop_band = band
        .modes
        .iter()
        .filter_map(|m| {
            let (o, c) = (open.nearest(m.twin_hz)?, closed.nearest(m.twin_hz)?);
            Some(BandLoopMode {
                mode: m.mode,
                hz: c.frequency_hz,
                damping_ratio: c.damping_ratio,
                open_damping_ratio: o.damping_ratio,
            })
        })
        .collect();
    let apf_gain_sweep = match (&law.law, &law.apf) {
        (Law::Apf, Some(p)) => {
            let gains: Vec<f64> = (1..=40).map(|k| 0.5 * k as f64).collect();
            let mut stable = Vec::new();
            let mut zetas = Vec::new();
            let plant_a = plant_model(&mut beam, Channel::Accelerometer)?;
            for g in &gains {
                let path = SensingPath::new(p.delay_s, p.corner_a_hz, p.corner_b_hz, dt)?;
                let apf = Apf::new(*g, p.invert_sign, path, law.dac_limit_v)?;
                let l = closed_loop(&plant_a, &apf, dt)?;
                stable.push(l.stable());
                let z = |f: f64| l.nearest(f).map_or(f64::NAN, |m| m.damping_ratio);
                zetas.push([z(f12[0]), z(f12[1])]);
            }
            let run = stable.iter().take_while(|s| **s).count();
            Some(GainSweep {
                max_stable_gain_v_per_v: (run > 0).then(|| gains[run - 1]),
                gains_v_per_v: gains,
                stable,
                damping_ratios: zetas,
            })
        }
        _ => None,
    };
    let (state_space_gain_sweep, controller_spectral_radius) = match (&law.law, &law.state_space) {
        (Law::StateSpace, Some(p)) => {
            // The output gain from 0.1× to 4× the file's (0.1 to 4 for a zero gain).
            let base = if p.gain != 0.0 { p.gain } else { 1.0 };
            let gains: Vec<f64> = (1..=40).map(|i| 0.1 * i as f64 * base).collect();
            let (mut stable, mut zetas) = (Vec::new(), Vec::new());
            for g in &gains {
                let mut q = p.clone();
                q.gain = *g;
                let m = law_model_of(&q.build(dt, law.dac_limit_v)?)?;
                let l = closed_loop_model(&plant, &m, dt)?;
                stable.push(l.stable());
                let z = |f: f64| l.nearest(f).map_or(f64::NAN, |m| m.damping_ratio);
                zetas.push([z(f12[0]), z(f12[1])]);
            }
            let run = stable.iter().take_while(|s| **s).count();
            let radius = p.build(dt, law.dac_limit_v)?.spectral_radius();
            (
                Some(GainSweep {
                    max_stable_gain_v_per_v: (run > 0).then(|| gains[run - 1]),
                    gains_v_per_v: gains,
                    stable,
                    damping_ratios: zetas,
                }),
                Some(radius),
            )
        }
        _ => (None, None),
    };
    let psi = psi_mode1(cfg)?;
    let w1 = 2.0 * std::f64::consts::PI * f12[0];
    let z1 = model.damping_ratio(1);
    let gains: Vec<f64> = (-3..=4)
        .flat_map(|e| [1.0, 3.0].map(|m| m * 10f64.powi(e)))
        .collect();
    let polys: Vec<[f64; 5]> = gains
        .iter()
        .map(|g| apf_single_mode_polynomial(w1, z1, 35.0, 20.0, g * psi))
        .collect();
    Ok(AnalysisReport {
        law: built.name().to_string(),
        stable: closed.stable(),
        spectral_radius: closed.spectral_radius,
        modes,
        closed_loop_band,
        apf_gain_sweep,
        state_space_gain_sweep,
        controller_spectral_radius,
        hurwitz_eq20: HurwitzCheck {
            psi_per_v_per_v: psi,
            hurwitz_stable: polys.iter().map(|p| hurwitz_stable(p)).collect(),
            roots_stable: polys
                .iter()
                .map(|p| polynomial_roots(p).iter().all(|r| r.re < 0.0))
                .collect(),
            gains_v_per_v: gains,
        },
    })
}

impl AnalysisReport {
    /// Text table.
    pub fn table(&self) -> String {
        let mut s = format!(
            "law {}: small-signal loop {} (spectral radius {:.5})\n",
            self.law,
            if self.stable { "STABLE" } else { "UNSTABLE" },
            self.spectral_radius
        );
        s += &format!(
            "{:<5} {:>10} {:>10} {:>12} {:>12}\n",
            "mode", "open_Hz", "open_zeta", "closed_Hz", "closed_zeta"
        );
        for m in &self.modes {
            s += &format!(
                "{:<5} {:>10.3} {:>10.5} {:>12.3} {:>12.5}\n",
                m.mode,
                m.open_frequency_hz,
                m.open_damping_ratio,
                m.closed_frequency_hz,
                m.closed_damping_ratio
            );
        }
        s += &format!(
            "every mode below Nyquist:\n{:<5} {:>10} {:>10} {:>12}\n",
            "mode", "open_zeta", "closed_Hz", "closed_zeta"
        );
        for m in &self.closed_loop_band {
            s += &format!(
                "{:<5} {:>10.5} {:>10.3} {:>12.5}\n",
                m.mode, m.open_damping_ratio, m.hz, m.damping_ratio
            );
        }
        if let Some(g) = &self.apf_gain_sweep {
            s += &match g.max_stable_gain_v_per_v {
                Some(k) => format!(
                    "APF gain sweep (same dt and corners): stable for Ka up to {k:.2} V/V of {:.2}..{:.2}\n",
                    g.gains_v_per_v[0],
                    g.gains_v_per_v[g.gains_v_per_v.len() - 1]
                ),
                None => "APF gain sweep: unstable already at the smallest gain\n".into(),
            };
        }
        if let Some(r) = self.controller_spectral_radius {
            s += &if r >= 1.0 {
                format!(
                    "warning: the state-space controller is unstable on its own (spectral radius of A {r:.6} >= 1)\n"
                )
            } else {
                format!("state-space controller: spectral radius of A {r:.6} (stable on its own)\n")
            };
        }
        if let Some(g) = &self.state_space_gain_sweep {
            let (lo, hi) = (
                g.gains_v_per_v[0],
                g.gains_v_per_v[g.gains_v_per_v.len() - 1],
            );
            s += &match g.max_stable_gain_v_per_v {
                Some(k) => format!(
                    "state-space gain sweep (same A, B, C, D): stable for gain up to {k:.3} of {lo:.3}..{hi:.3}\n"
                ),
                None => format!(
                    "state-space gain sweep: unstable already at the smallest gain ({lo:.3})\n"
                ),
            };
        }
        let h = &self.hurwitz_eq20;
        s += &format!(
            "Eq. 20 (single mode, Psi = {:.4e}): Hurwitz-stable for all {} gains 1e-3..3e4: {}\n",
            h.psi_per_v_per_v,
            h.gains_v_per_v.len(),
            h.hurwitz_stable.iter().all(|b| *b)
        );
        s
    }
}
