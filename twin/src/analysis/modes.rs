//! The `beamtwin modes` report: paper values, analytic, FE, untuned and tuned twin side by side.

use serde::Serialize;

use crate::config::BeamConfig;
use crate::error::TwinError;
use crate::model::chain::Beam;
use crate::model::modal::twin_modes;
use crate::model::tuning;
use crate::reference::analytic::Cantilever;
use crate::reference::fe::{FeBeam, FeOptions};

/// Values printed in Qiu et al. 2009 §2.2 and §4.2 (for the report's "paper" column).
pub mod paper {
    /// β without tip mass.
    pub const BETA_NO_TIP: [f64; 2] = [1.875, 4.694];
    /// β with the accelerometer as tip mass.
    pub const BETA_TIP: [f64; 2] = [1.664, 4.320];
    /// Eq. 11 without tip mass (Hz).
    pub const HZ_NO_TIP: [f64; 2] = [3.22, 20.20];
    /// Eq. 11 with tip mass (Hz).
    pub const HZ_TIP: [f64; 2] = [2.54, 17.11];
    /// The paper's FEA (Hz).
    pub const HZ_FE: [f64; 2] = [2.55, 17.74];
    /// Measured on the rig (Hz), §4.2.
    pub const HZ_MEASURED: [f64; 2] = [2.50, 16.41];
    /// Measured ζ1 (ζ2 not reported).
    pub const ZETA1_MEASURED: f64 = 0.0052;
    /// Φ'(x2) − Φ'(x1) for modes 1 and 2 (tip-mass shapes, C = 1), §2.2.
    pub const SLOPE_DIFF: [f64; 2] = [0.655, 3.313];
}

/// Analytic block.
#[derive(Debug, Clone, Serialize)]
pub struct AnalyticBlock {
    /// β without tip mass.
    pub beta_no_tip: Vec<f64>,
    /// β with the accelerometer mass at the tip.
    pub beta_tip: Vec<f64>,
    /// Frequencies without tip mass.
    pub hz_no_tip: Vec<f64>,
    /// Frequencies with tip mass.
    pub hz_tip: Vec<f64>,
    /// Φ'(x2) − Φ'(x1) with tip mass, C = 1 (1/m).
    pub slope_difference_tip: Vec<f64>,
}

/// Frequencies only.
#[derive(Debug, Clone, Serialize)]
pub struct HzBlock {
    /// Frequencies (Hz).
    pub hz: Vec<f64>,
}

/// Frequencies and damping.
#[derive(Debug, Clone, Serialize)]
pub struct ModalBlock {
    /// Frequencies (Hz).
    pub hz: Vec<f64>,
    /// Damping ratios.
    pub damping_ratio: Vec<f64>,
}

/// The whole `modes` report (its JSON is the `--json` output).
#[derive(Debug, Clone, Serialize)]
pub struct ModesReport {
    /// Segments N of the twin.
    pub segments: usize,
    /// Physics substep h.
    pub substep_s: f64,
    /// Analytic Euler–Bernoulli.
    pub analytic: AnalyticBlock,
    /// FE model, accelerometer at its position.
    pub fe: HzBlock,
    /// Twin with k = EI/Δx, no damping terms (its damping is the integrator's).
    pub twin_untuned: ModalBlock,
    /// Twin after tuning.
    pub twin_tuned: ModalBlock,
    /// The config's targets.
    pub targets: ModalBlock,
    /// The tuning parameters used.
    pub tuning: crate::config::TuningParams,
}

impl ModesReport {
    /// Compute everything for `cfg` (its `twin.segments` and `twin.substeps` apply).
    pub fn compute(cfg: &BeamConfig) -> Result<Self, TwinError> {
        let n = cfg.twin.segments;
        let bare = Cantilever::bare(cfg).modes(3)?;
        let tipc = Cantilever::with_tip_mass(cfg);
        let tip = tipc.modes(3)?;
        let fe = FeBeam::new(cfg, FeOptions::paper(cfg))?.modes(3)?;
        let mut untuned = Beam::untuned(cfg, n)?;
        let um = twin_modes(&mut untuned, 3)?;
        // Tuning already analysed the tuned twin; only a stored tuning needs evaluating.
        let (tp, tm) = match &cfg.twin.tuning {
            Some(t) => (t.clone(), tuning::evaluate(cfg, t, 3)?),
            None => {
                let r = tuning::tune(cfg)?;
                (r.params, r.modes)
            }
        };
        Ok(ModesReport {
            segments: n,
            substep_s: cfg.substep_s(),
            analytic: AnalyticBlock {
                beta_no_tip: bare.iter().map(|m| m.beta).collect(),
                beta_tip: tip.iter().map(|m| m.beta).collect(),
                hz_no_tip: bare.iter().map(|m| m.frequency_hz).collect(),
                hz_tip: tip.iter().map(|m| m.frequency_hz).collect(),
                slope_difference_tip: tip
                    .iter()
                    .map(|m| tipc.slope_difference(m.beta, cfg.actuator.x1_m, cfg.actuator.x2_m))
                    .collect(),
            },
            fe: HzBlock {
                hz: fe.iter().map(|m| m.frequency_hz).collect(),
            },
            twin_untuned: ModalBlock {
                hz: um.iter().map(|m| m.frequency_hz).collect(),
                damping_ratio: um.iter().map(|m| m.damping_ratio).collect(),
            },
            twin_tuned: ModalBlock {
                hz: tm.iter().map(|m| m.frequency_hz).collect(),
                damping_ratio: tm.iter().map(|m| m.damping_ratio).collect(),
            },
            targets: ModalBlock {
                hz: cfg.targets.frequencies_hz.to_vec(),
                damping_ratio: cfg.targets.damping_ratios.to_vec(),
            },
            tuning: tp,
        })
    }

    /// Human-readable table.
    pub fn table(&self) -> String {
        let mut s = String::new();
        s.push_str(&format!(
            "beamtwin modes — twin N = {} segments, substep h = {} s\n",
            self.segments, self.substep_s
        ));
        let some = |v: &[f64]| v.iter().map(|x| Some(*x)).collect::<Vec<_>>();
        let p2 = |v: [f64; 2]| vec![Some(v[0]), Some(v[1]), None];
        let frequency_rows = [
            ("paper: measured", p2(paper::HZ_MEASURED)),
            ("paper: Eq. 11, no tip mass", p2(paper::HZ_NO_TIP)),
            ("paper: Eq. 11, tip mass", p2(paper::HZ_TIP)),
            ("paper: FEA", p2(paper::HZ_FE)),
            ("analytic EB, no tip mass", some(&self.analytic.hz_no_tip)),
            ("analytic EB, tip mass at tip", some(&self.analytic.hz_tip)),
            ("FE, accelerometer at its position", some(&self.fe.hz)),
            ("twin untuned (EI/dx springs)", some(&self.twin_untuned.hz)),
            ("twin tuned", some(&self.twin_tuned.hz)),
            ("targets", some(&self.targets.hz)),
        ];
        let damping_rows = [
            (
                "paper: measured",
                vec![Some(paper::ZETA1_MEASURED), None, None],
            ),
            (
                "twin untuned (integrator only)",
                some(&self.twin_untuned.damping_ratio),
            ),
            ("twin tuned", some(&self.twin_tuned.damping_ratio)),
            ("targets", some(&self.targets.damping_ratio)),
        ];
        for (title, rows, digits) in [
            ("frequency (Hz)", &frequency_rows[..], 3),
            ("damping ratio", &damping_rows[..], 5),
        ] {
            s.push_str(&format!(
                "\n{title:<34} {:>10} {:>10} {:>10}\n",
                "mode 1", "mode 2", "mode 3"
            ));
            for (name, values) in rows {
                s.push_str(&format!("{name:<34}"));
                for i in 0..3 {
                    let cell = values
                        .get(i)
                        .copied()
                        .flatten()
                        .map_or("—".to_string(), |x| format!("{x:.digits$}"));
                    s.push_str(&format!(" {cell:>10}"));
                }
                s.push('\n');
            }
        }
        s.push_str(&format!(
            "\nbeta (Eq. 3)        no tip mass: {:.4} {:.4} {:.4}   tip mass: {:.4} {:.4} {:.4}\n",
            self.analytic.beta_no_tip[0],
            self.analytic.beta_no_tip[1],
            self.analytic.beta_no_tip[2],
            self.analytic.beta_tip[0],
            self.analytic.beta_tip[1],
            self.analytic.beta_tip[2]
        ));
        s.push_str(&format!(
            "Phi'(x2) - Phi'(x1)  mode 1: {:.3}  mode 2: {:.3}  (paper: {} / {})\n",
            self.analytic.slope_difference_tip[0],
            self.analytic.slope_difference_tip[1],
            paper::SLOPE_DIFF[0],
            paper::SLOPE_DIFF[1]
        ));
        s.push_str(&format!(
            "tuning: stiffness_scale {:.6}, stiffness_tilt {:.6}, modal_damping_per_s [{:.6}, {:.6}]\n",
            self.tuning.stiffness_scale,
            self.tuning.stiffness_tilt,
            self.tuning.modal_damping_per_s[0],
            self.tuning.modal_damping_per_s[1]
        ));
        s
    }
}
