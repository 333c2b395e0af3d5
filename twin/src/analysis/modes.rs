//! The `beamtwin modes` report: paper values, analytic, FE, untuned and tuned twin side by side.

use serde::Serialize;

use crate::config::BeamConfig;
use crate::error::TwinError;
use crate::model::chain::Beam;
use crate::model::modal::{pair_by_mac, twin_modes};
use crate::model::{twin_params, StepPlacement};
use crate::reference::analytic::Cantilever;
use crate::reference::fe::{FeBeam, FeOptions};
use crate::reference::{Calibration, PhysicalModel};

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
    /// The twin's damping ratio (its step map's, placement included).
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
    /// Its rotary inertia about the bending axis at its position.
    pub tip_rotary_inertia_kgm2: f64,
    /// Clamp rotational stiffness (`null`: rigid clamp).
    pub clamp_rotational_stiffness_nm_per_rad: Option<f64>,
    /// Whether the PZT patches' mass is included.
    pub patch_mass: bool,
    /// Whether the PZT patches' stiffness is included.
    pub patch_stiffness: bool,
    /// The share of the perfectly bonded patches' stiffness included (calibration may fit it).
    pub patch_stiffness_factor: f64,
    /// FE elements (before the patch ends and the accelerometer become nodes).
    pub fe_elements: usize,
    /// The PZT actuator patches: x1, x2, width of one patch, patches per face (two faces),
    /// thickness, modulus, density.
    pub actuator_patches: PatchParams,
    /// The PZT sensor patch (one face).
    pub sensor_patch: PatchParams,
}

/// One set of PZT patches as the model includes them.
#[derive(Debug, Clone, Serialize)]
pub struct PatchParams {
    /// Start of the span.
    pub start_m: f64,
    /// End of the span.
    pub end_m: f64,
    /// Total width bonded on each face it covers.
    pub width_per_face_m: f64,
    /// Faces covered (2: both, 1: one).
    pub faces: u32,
    /// Thickness.
    pub thickness_m: f64,
    /// Young's modulus.
    pub youngs_modulus_pa: f64,
    /// Density.
    pub density_kg_m3: f64,
}

impl ModelParams {
    /// The parameters of `cfg`'s model (after calibration: pass the calibrated config).
    pub fn of(cfg: &BeamConfig) -> Self {
        let (a, s) = (&cfg.actuator, &cfg.sensor);
        ModelParams {
            length_m: cfg.beam.length_m,
            width_m: cfg.beam.width_m,
            thickness_m: cfg.beam.thickness_m,
            youngs_modulus_pa: cfg.beam.youngs_modulus_pa,
            density_kg_m3: cfg.beam.density_kg_m3,
            tip_mass_kg: cfg.accelerometer.mass_kg,
            tip_mass_position_m: cfg.accelerometer.position_m,
            tip_rotary_inertia_kgm2: cfg.accelerometer.rotary_inertia_kgm2,
            clamp_rotational_stiffness_nm_per_rad: cfg.beam.clamp_rotational_stiffness_nm_per_rad,
            patch_mass: cfg.model.patch_mass,
            patch_stiffness: cfg.model.patch_stiffness,
            patch_stiffness_factor: cfg.model.patch_stiffness_factor,
            fe_elements: cfg.model.fe_elements,
            actuator_patches: PatchParams {
                start_m: a.x1_m,
                end_m: a.x2_m,
                width_per_face_m: a.patch_width_m * f64::from(a.patches_per_side),
                faces: 2,
                thickness_m: a.thickness_m,
                youngs_modulus_pa: a.youngs_modulus_pa,
                density_kg_m3: a.density_kg_m3,
            },
            sensor_patch: PatchParams {
                start_m: s.x3_m,
                end_m: s.x4_m,
                width_per_face_m: s.width_m,
                faces: 1,
                thickness_m: s.thickness_m,
                youngs_modulus_pa: s.youngs_modulus_pa,
                density_kg_m3: s.density_kg_m3,
            },
        }
    }
}

/// How the twin was made from the physical model: the calibration and the placed modes.
#[derive(Debug, Clone, Serialize)]
pub struct TuningBlock {
    /// What calibration to `[targets]` fitted (`null` without targets).
    pub calibration: Option<Calibration>,
    /// The band modes whose step-map eigenvalues were placed: the integrator's own frequency
    /// and damping before, the model's after.
    pub placed_modes: Vec<PlacedModeBlock>,
}

/// One placed mode.
#[derive(Debug, Clone, Serialize)]
pub struct PlacedModeBlock {
    /// Mode number.
    pub mode: usize,
    /// The bare chain's frequency under the integrator.
    pub from_hz: f64,
    /// The bare chain's damping ratio (the integrator's numerical damping).
    pub from_damping_ratio: f64,
    /// The model's natural frequency.
    pub to_hz: f64,
    /// The model's damping ratio.
    pub to_damping_ratio: f64,
}

impl TuningBlock {
    fn new(calibration: Option<Calibration>, placement: Option<&StepPlacement>) -> Self {
        TuningBlock {
            calibration,
            placed_modes: placement
                .map(|p| {
                    p.modes
                        .iter()
                        .enumerate()
                        .map(|(i, m)| PlacedModeBlock {
                            mode: i + 1,
                            from_hz: m.from_hz,
                            from_damping_ratio: m.from_damping_ratio,
                            to_hz: m.to_hz,
                            to_damping_ratio: m.to_damping_ratio,
                        })
                        .collect()
                })
                .unwrap_or_default(),
        }
    }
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
    /// The bare chain of the config as written: k = EI/Δx, no placement (its damping is the
    /// integrator's).
    pub twin_untuned: ModalBlock,
    /// The twin: the chain of the calibrated model with its band modes placed.
    pub twin_tuned: ModalBlock,
    /// The config's targets (empty without `[targets]`).
    pub targets: ModalBlock,
    /// How the twin was made: calibration and placement.
    pub tuning: TuningBlock,
    /// Every mode below the sampling Nyquist frequency, twin against the physical model.
    pub band: BandBlock,
    /// The physical model behind `band.modes[].model_*`.
    pub model_params: ModelParams,
}

/// The band block: the physical model's modes below Nyquist against the step-map modes of
/// `beam` (the twin; left at rest).
pub fn band(beam: &mut Beam, model: &PhysicalModel) -> Result<BandBlock, TwinError> {
    let nyquist_hz = 0.5 / beam.config().twin.tick_s;
    let fe: Vec<_> = model.modes_below(nyquist_hz).collect();
    // Every oscillatory mode of the step map, each FE mode paired with the twin's of best MAC.
    let twin = twin_modes(beam, usize::MAX)?;
    let modes = pair_by_mac(&twin, fe.iter().copied(), 0.0)
        .into_iter()
        .enumerate()
        .filter_map(|(i, p)| {
            let (j, m) = p?;
            let (t, f) = (&twin[j], fe[i]);
            Some(BandMode {
                mode: i + 1,
                twin_hz: t.frequency_hz,
                twin_damping_ratio: t.damping_ratio,
                model_hz: f.frequency_hz,
                model_damping_ratio: model.damping_ratio(i + 1),
                mac: m,
            })
        })
        .collect();
    Ok(BandBlock {
        nyquist_hz,
        damping_law: model.damping_law(),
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
        let fe = FeBeam::new(cfg, FeOptions::paper(cfg))?.modes(3)?;
        let mut untuned = Beam::untuned(cfg, n)?;
        let um = twin_modes(&mut untuned, 3)?;
        let model = PhysicalModel::of(cfg)?;
        let params = twin_params(&model)?;
        let tuning = TuningBlock::new(model.calibration.clone(), params.placement.as_ref());
        let mut beam = Beam::with_params(&model.cfg, n, params)?;
        let tm = twin_modes(&mut beam, 3)?;
        let band = band(&mut beam, &model)?;
        let block = |m: &[crate::model::TwinMode]| ModalBlock {
            hz: m.iter().map(|m| m.frequency_hz).collect(),
            damping_ratio: m.iter().map(|m| m.damping_ratio).collect(),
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
            twin_untuned: block(&um),
            twin_tuned: block(&tm),
            targets: ModalBlock {
                hz: cfg
                    .targets
                    .as_ref()
                    .map_or(Vec::new(), |t| t.frequencies_hz.to_vec()),
                damping_ratio: cfg
                    .targets
                    .as_ref()
                    .map_or(Vec::new(), |t| t.damping_ratios.to_vec()),
            },
            tuning,
            band,
            model_params: ModelParams::of(&model.cfg),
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
            ("bare chain (EI/dx springs)", some(&self.twin_untuned.hz)),
            ("twin (placed on the model)", some(&self.twin_tuned.hz)),
            ("targets", some(&self.targets.hz)),
        ];
        let damping_rows = [
            (
                "paper: measured",
                vec![Some(paper::ZETA1_MEASURED), None, None],
            ),
            (
                "bare chain (integrator only)",
                some(&self.twin_untuned.damping_ratio),
            ),
            (
                "twin (placed on the model)",
                some(&self.twin_tuned.damping_ratio),
            ),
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
        match &self.tuning.calibration {
            Some(c) => s.push_str(&format!(
                "calibrated to [targets] in {} passes: {}\n",
                c.iterations,
                c.summary()
            )),
            None => s.push_str(
                "no [targets]: the model predicts from the rig file's parameters alone\n",
            ),
        }
        s
    }
}
