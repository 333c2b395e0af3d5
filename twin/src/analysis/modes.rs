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

/// One mode below the sampling Nyquist frequency: the tuned twin against the physical model.
#[derive(Debug, Clone, Serialize)]
pub struct BandMode {
    /// Mode number (1 = lowest).
    pub mode: usize,
    /// The twin's frequency (its step map's eigenvalue).
    pub twin_hz: f64,
    /// The twin's damping ratio (tuned joint damping plus the integrator's own).
    pub twin_damping_ratio: f64,
    /// The physical model's frequency (the FE beam of [`ModelParams`]).
    pub model_hz: f64,
    /// The physical model's damping ratio (its damping law, [`BandBlock::damping_law`]).
    pub model_damping_ratio: f64,
    /// Modal assurance criterion of the twin's deflection shape against the FE shape, at the
    /// twin's joints and tip.
    pub mac: f64,
}

/// Every mode the sampled loop can see (below 1/(2·tick)).
#[derive(Debug, Clone, Serialize)]
pub struct BandBlock {
    /// The sampling Nyquist frequency 1/(2·tick_s).
    pub nyquist_hz: f64,
    /// How the model damps modes without a measured ζ.
    pub damping_law: String,
    /// One entry per FE mode below `nyquist_hz`.
    pub modes: Vec<BandMode>,
}

/// The physical model's parameters, so anyone can rebuild it with their own FE.
#[derive(Debug, Clone, Serialize)]
pub struct ModelParams {
    /// Free length.
    pub length_m: f64,
    /// Width.
    pub width_m: f64,
    /// Thickness.
    pub thickness_m: f64,
    /// Young's modulus.
    pub youngs_modulus_pa: f64,
    /// Density.
    pub density_kg_m3: f64,
    /// The accelerometer's mass (a point mass).
    pub tip_mass_kg: f64,
    /// Where it sits.
    pub tip_mass_position_m: f64,
    /// Its rotary inertia (not modelled yet: 0).
    pub tip_rotary_inertia_kgm2: f64,
    /// Clamp rotational stiffness (`null`: rigid clamp).
    pub clamp_rotational_stiffness_nm_per_rad: Option<f64>,
    /// Whether the PZT patches' mass is included.
    pub patch_mass: bool,
    /// Whether the PZT patches' stiffness is included.
    pub patch_stiffness: bool,
    /// FE elements.
    pub fe_elements: usize,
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
    /// Every mode below the sampling Nyquist frequency, twin against the physical model.
    pub band: BandBlock,
    /// The physical model behind `band.modes[].model_*`.
    pub model_params: ModelParams,
}

/// The physical model's damping law: the measured ζ where the config has one (`[targets]`),
/// else the mean of the measured ones — a constant ζ, the usual assumption for a lightly
/// damped composite beam whose higher modes were not measured.
fn model_damping_ratio(cfg: &BeamConfig, mode: usize) -> f64 {
    let z = cfg.targets.damping_ratios;
    z.get(mode - 1)
        .copied()
        .unwrap_or(z.iter().sum::<f64>() / z.len() as f64)
}

/// MAC of two real shapes sampled at the same points.
fn mac(a: &[f64], b: &[f64]) -> f64 {
    let dot = |x: &[f64], y: &[f64]| x.iter().zip(y).map(|(p, q)| p * q).sum::<f64>();
    let d = dot(a, a) * dot(b, b);
    if d > 0.0 {
        dot(a, b).powi(2) / d
    } else {
        0.0
    }
}

/// `w` (sampled at `x_m`, increasing) interpolated linearly at `at_m`.
fn interpolate(x_m: &[f64], w: &[f64], at_m: f64) -> f64 {
    let i = x_m.partition_point(|x| *x < at_m).clamp(1, x_m.len() - 1);
    let (x0, x1) = (x_m[i - 1], x_m[i]);
    let f = if x1 > x0 {
        (at_m - x0) / (x1 - x0)
    } else {
        0.0
    };
    w[i - 1] + f * (w[i] - w[i - 1])
}

/// The band block: FE modes below Nyquist against the step-map modes of `beam` (the tuned
/// twin; left at rest).
pub fn band(beam: &mut Beam, fe_opt: FeOptions) -> Result<BandBlock, TwinError> {
    let cfg = &beam.config().clone();
    let nyquist_hz = 0.5 / cfg.twin.tick_s;
    let fe: Vec<_> = FeBeam::new(cfg, fe_opt)?
        .modes(cfg.twin.segments)?
        .into_iter()
        .filter(|m| m.frequency_hz < nyquist_hz)
        .collect();
    let twin = twin_modes(beam, fe.len())?;
    let modes = fe
        .iter()
        .zip(&twin)
        .enumerate()
        .map(|(i, (f, t))| {
            let fe_shape: Vec<f64> = t
                .shape_x_m
                .iter()
                .map(|x| interpolate(&f.x_m, &f.w, *x))
                .collect();
            BandMode {
                mode: i + 1,
                twin_hz: t.frequency_hz,
                twin_damping_ratio: t.damping_ratio,
                model_hz: f.frequency_hz,
                model_damping_ratio: model_damping_ratio(cfg, i + 1),
                mac: mac(&t.shape, &fe_shape),
            }
        })
        .collect();
    Ok(BandBlock {
        nyquist_hz,
        damping_law: "measured ζ ([targets]) for modes 1–2; their mean, constant, above".into(),
        modes,
    })
}

impl ModesReport {
    /// Compute everything for `cfg` (its `twin.segments` and `twin.substeps` apply).
    pub fn compute(cfg: &BeamConfig) -> Result<Self, TwinError> {
        let n = cfg.twin.segments;
        let bare = Cantilever::bare(cfg).modes(3)?;
        let tipc = Cantilever::with_tip_mass(cfg);
        let tip = tipc.modes(3)?;
        let fe_opt = FeOptions::paper(cfg);
        let fe = FeBeam::new(cfg, fe_opt)?.modes(3)?;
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
            band: band(&mut Beam::new(cfg)?, fe_opt)?,
            model_params: ModelParams {
                length_m: cfg.beam.length_m,
                width_m: cfg.beam.width_m,
                thickness_m: cfg.beam.thickness_m,
                youngs_modulus_pa: cfg.beam.youngs_modulus_pa,
                density_kg_m3: cfg.beam.density_kg_m3,
                tip_mass_kg: cfg.accelerometer.mass_kg,
                tip_mass_position_m: cfg.accelerometer.position_m,
                tip_rotary_inertia_kgm2: 0.0,
                clamp_rotational_stiffness_nm_per_rad: None,
                patch_mass: fe_opt.patch_mass,
                patch_stiffness: fe_opt.patch_stiffness,
                fe_elements: fe_opt.elements,
            },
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
            "\nband below Nyquist ({:.0} Hz): twin vs physical model (FE; damping: {})\n{:<6} {:>10} {:>10} {:>9} {:>10} {:>10} {:>7}\n",
            self.band.nyquist_hz, self.band.damping_law, "mode", "twin_Hz", "model_Hz", "error", "twin_zeta", "model_zeta", "MAC"
        ));
        for m in &self.band.modes {
            s.push_str(&format!(
                "{:<6} {:>10.3} {:>10.3} {:>8.2}% {:>10.5} {:>10.5} {:>7.4}\n",
                m.mode,
                m.twin_hz,
                m.model_hz,
                100.0 * (m.twin_hz / m.model_hz - 1.0),
                m.twin_damping_ratio,
                m.model_damping_ratio,
                m.mac
            ));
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
