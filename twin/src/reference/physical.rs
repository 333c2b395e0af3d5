//! The physical model the twin reproduces: the FE beam of a rig file with its patches, the
//! accelerometer's mass and rotary inertia and the clamp's stiffness, calibrated to `[targets]`
//! when the file has them, and a damping law for every mode.
//!
//! Calibration fits two parameters to f1 and f2 (both within 1e-7), by Newton's method:
//! - the beam's modulus E, which scales both frequencies, and
//! - for the ratio f2/f1 (with f1 held by E): the accelerometer's rotary inertia, upward from
//!   the configured value (it lowers f2 more than f1), when the model's ratio lies above the
//!   measured one; or else the patches' bond, `model.patch_stiffness_factor` downward from the
//!   configured value (a perfect bond, 1, stiffens the root most; less of it raises the ratio).
//!   A softer clamp would not do: with f1 held by E it lowers the ratio too.
//!
//! ζ1 and ζ2 are taken as measured; the other modes follow `model.damping_law`.

use serde::Serialize;

use crate::config::{BeamConfig, DampingLaw, ModalTargets, DEFAULT_DAMPING_RATIO};
use crate::error::TwinError;
use crate::reference::fe::{FeBeam, FeMode, FeOptions};

/// Relative tolerance calibration reaches on f1 and f2.
pub const CALIBRATION_TOLERANCE: f64 = 1e-7;

/// The parameters calibration may change.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FittedParams {
    /// The beam's Young's modulus E (Pa).
    pub youngs_modulus_pa: f64,
    /// The accelerometer's rotary inertia (kg·m²).
    pub tip_rotary_inertia_kgm2: f64,
    /// The clamp's rotational stiffness (N·m/rad; `None` = rigid).
    pub clamp_rotational_stiffness_nm_per_rad: Option<f64>,
    /// The share of the perfectly bonded patches' bending stiffness the model includes.
    pub patch_stiffness_factor: f64,
}

impl FittedParams {
    /// The values a config holds.
    pub fn of(cfg: &BeamConfig) -> Self {
        FittedParams {
            youngs_modulus_pa: cfg.beam.youngs_modulus_pa,
            tip_rotary_inertia_kgm2: cfg.accelerometer.rotary_inertia_kgm2,
            clamp_rotational_stiffness_nm_per_rad: cfg.beam.clamp_rotational_stiffness_nm_per_rad,
            patch_stiffness_factor: cfg.model.patch_stiffness_factor,
        }
    }

    /// `cfg` with these values written in.
    pub fn apply(&self, cfg: &BeamConfig) -> BeamConfig {
        let mut c = cfg.clone();
        c.beam.youngs_modulus_pa = self.youngs_modulus_pa;
        c.accelerometer.rotary_inertia_kgm2 = self.tip_rotary_inertia_kgm2;
        c.beam.clamp_rotational_stiffness_nm_per_rad = self.clamp_rotational_stiffness_nm_per_rad;
        c.model.patch_stiffness_factor = self.patch_stiffness_factor;
        c
    }
}

/// What calibration did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Calibration {
    /// The parameters fitted, by config key.
    pub fitted: Vec<String>,
    /// Their values before.
    pub before: FittedParams,
    /// Their values after.
    pub after: FittedParams,
    /// Values of the ratio parameter tried (each with E matched to f1).
    pub iterations: usize,
}

impl Calibration {
    /// What calibration changed, in words: each fitted parameter before -> after (the ratio
    /// parameter named by its config key), then the calibration parameters it held.
    pub fn summary(&self) -> String {
        let (b, a) = (&self.before, &self.after);
        let clamp = |k: Option<f64>| k.map_or("rigid".to_string(), |k| format!("{k:.1} N·m/rad"));
        let mut fitted = Vec::new();
        let mut held = Vec::new();
        let mut say = |key: &str, text: String, held_text: String| {
            if self.fitted.iter().any(|f| f == key) {
                fitted.push(text);
            } else {
                held.push(held_text);
            }
        };
        say(
            "beam.youngs_modulus_pa",
            format!(
                "E {:.4} -> {:.4} GPa",
                b.youngs_modulus_pa / 1e9,
                a.youngs_modulus_pa / 1e9
            ),
            format!("E {:.4} GPa", a.youngs_modulus_pa / 1e9),
        );
        say(
            "accelerometer.rotary_inertia_kgm2",
            format!(
                "accelerometer rotary inertia {:.3e} -> {:.3e} kg·m² (accelerometer.rotary_inertia_kgm2)",
                b.tip_rotary_inertia_kgm2, a.tip_rotary_inertia_kgm2
            ),
            format!(
                "accelerometer rotary inertia {:.3e} kg·m²",
                a.tip_rotary_inertia_kgm2
            ),
        );
        say(
            "model.patch_stiffness_factor",
            format!(
                "patch bond factor {:.3} -> {:.3} (model.patch_stiffness_factor)",
                b.patch_stiffness_factor, a.patch_stiffness_factor
            ),
            format!("patch bond factor {:.3}", a.patch_stiffness_factor),
        );
        say(
            "beam.clamp_rotational_stiffness_nm_per_rad",
            format!(
                "clamp {} -> {}",
                clamp(b.clamp_rotational_stiffness_nm_per_rad),
                clamp(a.clamp_rotational_stiffness_nm_per_rad)
            ),
            format!("clamp {}", clamp(a.clamp_rotational_stiffness_nm_per_rad)),
        );
        let mut s = format!("fitted {}", fitted.join(", "));
        if !held.is_empty() {
            s.push_str(&format!("; held {}", held.join(", ")));
        }
        s
    }
}

/// The physical model of a rig: calibrated config, FE modes and damping.
#[derive(Debug, Clone)]
pub struct PhysicalModel {
    /// The config with the calibrated values written in (the one the twin is built from).
    pub cfg: BeamConfig,
    /// Calibration, when the config has `[targets]`.
    pub calibration: Option<Calibration>,
    /// The lowest FE modes (every mode below twice the sampling Nyquist frequency, at least 4).
    pub modes: Vec<FeMode>,
    damping: DampingModel,
}

#[derive(Debug, Clone, Copy)]
enum DampingModel {
    /// Measured ζ1, ζ2 (if any), one ζ above.
    Constant {
        measured: Option<[f64; 2]>,
        other: f64,
    },
    /// ζ(ω) = α/(2ω) + βω/2.
    Rayleigh { alpha_per_s: f64, beta_s: f64 },
}

/// f1, f2 of the physical FE model of `cfg`.
fn first_two(cfg: &BeamConfig) -> Result<[f64; 2], TwinError> {
    FeBeam::new(cfg, FeOptions::physical(cfg))?.first_two_hz()
}

fn unreachable(message: String) -> TwinError {
    TwinError::Config {
        key: "targets.frequencies_hz".into(),
        message,
    }
}

/// The ratio parameter: which one calibration moves for f2/f1. Its value q grows from the
/// configured one in the direction that moves the ratio.
#[derive(Debug, Clone, Copy, PartialEq)]
enum RatioKnob {
    /// q = the accelerometer's rotary inertia (lowers the ratio).
    RotaryInertia,
    /// q = 1 − `model.patch_stiffness_factor` (raises the ratio).
    PatchBond,
}

impl RatioKnob {
    fn get(self, p: &FittedParams) -> f64 {
        match self {
            RatioKnob::RotaryInertia => p.tip_rotary_inertia_kgm2,
            RatioKnob::PatchBond => 1.0 - p.patch_stiffness_factor,
        }
    }

    fn set(self, p: &mut FittedParams, q: f64) {
        match self {
            RatioKnob::RotaryInertia => p.tip_rotary_inertia_kgm2 = q,
            RatioKnob::PatchBond => p.patch_stiffness_factor = 1.0 - q,
        }
    }

    fn key(self) -> &'static str {
        match self {
            RatioKnob::RotaryInertia => "accelerometer.rotary_inertia_kgm2",
            RatioKnob::PatchBond => "model.patch_stiffness_factor",
        }
    }
}

/// Residuals [ln(f1/f1t), ln((f2/f1)/(f2t/f1t))] of the model of `p`.
fn residual(cfg: &BeamConfig, p: &FittedParams, t: [f64; 2]) -> Result<[f64; 2], TwinError> {
    let f = first_two(&p.apply(cfg))?;
    Ok([(f[0] / t[0]).ln(), (f[1] / f[0] / (t[1] / t[0])).ln()])
}

/// `p` with E moved so f1 is the target (Newton on ln f1 against ln E, its slope by secant;
/// ½ for a bare beam, a little less with the patches' own stiffness): the ratio residual there.
fn match_f1(
    cfg: &BeamConfig,
    mut p: FittedParams,
    ft: [f64; 2],
) -> Result<(FittedParams, f64), TwinError> {
    let mut r = residual(cfg, &p, ft)?;
    let mut slope = 0.5;
    for _ in 0..30 {
        if r[0].abs() < 0.2 * CALIBRATION_TOLERANCE {
            return Ok((p, r[1]));
        }
        let d = (-r[0] / slope).clamp(-2.0, 2.0);
        p.youngs_modulus_pa *= d.exp();
        let rn = residual(cfg, &p, ft)?;
        let s = (rn[0] - r[0]) / d;
        if s.is_finite() && s > 0.05 {
            slope = s;
        }
        r = rn;
    }
    Err(unreachable(format!(
        "E cannot bring f1 to {} Hz (last E = {} Pa)",
        ft[0], p.youngs_modulus_pa
    )))
}

/// Calibrate E and the ratio parameter so the model's f1, f2 are the targets: for each value of
/// the knob E matches f1 ([`match_f1`]), and the knob is solved for the ratio by bracketing and
/// Illinois false position.
///
/// The knob is chosen where E alone matches f1 (the patches' share of the stiffness makes the
/// ratio depend on E): the rotary inertia if the ratio is then above the target, else the
/// patches' bond.
fn calibrate(cfg: &BeamConfig, t: &ModalTargets) -> Result<(BeamConfig, Calibration), TwinError> {
    let ft = t.frequencies_hz;
    let ratio = ft[1] / ft[0];
    let before = FittedParams::of(cfg);
    let (p0, g0) = match_f1(cfg, before, ft)?;
    let knob = if g0 >= 0.0 {
        RatioKnob::RotaryInertia
    } else {
        RatioKnob::PatchBond
    };
    let l = cfg.beam.length_m;
    let floor = knob.get(&before);
    let mut evals = 0;
    let mut at = |q: f64| -> Result<(FittedParams, f64), TwinError> {
        evals += 1;
        let mut p = p0;
        knob.set(&mut p, q);
        match_f1(cfg, p, ft)
    };
    let done = |p: FittedParams, evals: usize| {
        Ok((
            p.apply(cfg),
            Calibration {
                fitted: vec!["beam.youngs_modulus_pa".into(), knob.key().into()],
                before,
                after: p,
                iterations: evals,
            },
        ))
    };
    if g0.abs() < 0.4 * CALIBRATION_TOLERANCE {
        return done(p0, 0);
    }
    // Bracket: g(floor) has the sign that chose the knob; step up until it changes.
    let (mut lo, mut g_lo) = (floor, g0);
    let (mut step, limit) = match knob {
        RatioKnob::RotaryInertia => (
            1e-5 * cfg.beam_mass_kg() * l * l,
            floor + cfg.beam_mass_kg() * l * l,
        ),
        RatioKnob::PatchBond => (0.01, 1.0),
    };
    let mut hi = (floor + step).min(limit);
    let (mut p_hi, mut g_hi) = at(hi)?;
    while g_hi.signum() == g0.signum() {
        if hi >= limit {
            return Err(unreachable(format!(
                "f2/f1 = {ratio:.4} cannot be reached by moving {} from {floor:e} to {hi:e}: \
                 the model's ratio stays at {:.4}",
                knob.key(),
                ratio * g_hi.exp()
            )));
        }
        (lo, g_lo) = (hi, g_hi);
        step *= 2.0;
        hi = (floor + step).min(limit);
        (p_hi, g_hi) = at(hi)?;
    }
    let mut side = 0;
    let mut best = p_hi;
    for _ in 0..80 {
        let q = (lo * g_hi - hi * g_lo) / (g_hi - g_lo);
        let (p, g) = at(q)?;
        best = p;
        if g.abs() < 0.4 * CALIBRATION_TOLERANCE {
            break;
        }
        if g.signum() == g_hi.signum() {
            (hi, g_hi) = (q, g);
            if side == 1 {
                g_lo *= 0.5;
            }
            side = 1;
        } else {
            (lo, g_lo) = (q, g);
            if side == -1 {
                g_hi *= 0.5;
            }
            side = -1;
        }
    }
    done(best, evals)
}

impl PhysicalModel {
    /// The physical model of `cfg`: calibrated to `[targets]` if present, else as configured.
    /// A pure function of the config, remembered for the last few configs (a command builds
    /// several twins of one rig).
    pub fn of(cfg: &BeamConfig) -> Result<Self, TwinError> {
        static MEMO: std::sync::Mutex<Vec<(BeamConfig, PhysicalModel)>> =
            std::sync::Mutex::new(Vec::new());
        if let Ok(memo) = MEMO.lock() {
            if let Some((_, m)) = memo.iter().find(|(c, _)| c == cfg) {
                return Ok(m.clone());
            }
        }
        let model = Self::compute(cfg)?;
        if let Ok(mut memo) = MEMO.lock() {
            if memo.len() >= 16 {
                memo.remove(0);
            }
            memo.push((cfg.clone(), model.clone()));
        }
        Ok(model)
    }

    fn compute(cfg: &BeamConfig) -> Result<Self, TwinError> {
        let (model_cfg, calibration) = match &cfg.targets {
            Some(t) => {
                let (c, cal) = calibrate(cfg, t)?;
                (c, Some(cal))
            }
            None => (cfg.clone(), None),
        };
        let nyquist = 0.5 / model_cfg.twin.tick_s;
        let fe = FeBeam::new(&model_cfg, FeOptions::physical(&model_cfg))?;
        let all = fe.modes(fe.k.nrows())?;
        let keep = all
            .iter()
            .take_while(|m| m.frequency_hz < 2.0 * nyquist)
            .count()
            .max(4)
            .min(all.len());
        let modes: Vec<FeMode> = all.into_iter().take(keep).collect();
        let measured = cfg.targets.as_ref().map(|t| t.damping_ratios);
        let damping = match cfg.model.damping_law {
            DampingLaw::Constant => DampingModel::Constant {
                measured,
                other: cfg
                    .model
                    .damping_ratio
                    .unwrap_or(measured.map_or(DEFAULT_DAMPING_RATIO, |z| 0.5 * (z[0] + z[1]))),
            },
            DampingLaw::Rayleigh => {
                let (t, z) = match &cfg.targets {
                    Some(t) => (t.frequencies_hz, t.damping_ratios),
                    None => {
                        return Err(TwinError::Config {
                            key: "model.damping_law".into(),
                            message: "\"rayleigh\" needs [targets]".into(),
                        })
                    }
                };
                let w = t.map(|f| 2.0 * std::f64::consts::PI * f);
                // [1/(2ω1) ω1/2; 1/(2ω2) ω2/2] [α β]ᵀ = [ζ1 ζ2]ᵀ
                let det = 0.5 / w[0] * 0.5 * w[1] - 0.5 / w[1] * 0.5 * w[0];
                let alpha = (z[0] * 0.5 * w[1] - z[1] * 0.5 * w[0]) / det;
                let beta = (0.5 / w[0] * z[1] - 0.5 / w[1] * z[0]) / det;
                DampingModel::Rayleigh {
                    alpha_per_s: alpha,
                    beta_s: beta,
                }
            }
        };
        Ok(PhysicalModel {
            cfg: model_cfg,
            calibration,
            modes,
            damping,
        })
    }

    /// The damping ratio of mode `mode` (1 = lowest).
    pub fn damping_ratio(&self, mode: usize) -> f64 {
        match self.damping {
            DampingModel::Constant { measured, other } => measured
                .and_then(|z| z.get(mode.wrapping_sub(1)).copied())
                .unwrap_or(other),
            DampingModel::Rayleigh {
                alpha_per_s,
                beta_s,
            } => {
                let w = self
                    .modes
                    .get(mode.wrapping_sub(1))
                    .map_or(0.0, |m| 2.0 * std::f64::consts::PI * m.frequency_hz);
                if w > 0.0 {
                    // Rayleigh through two light modes stays light below a few times f2; an
                    // overdamped mode is reported at 1.
                    (alpha_per_s / (2.0 * w) + beta_s * w / 2.0).clamp(1e-6, 1.0)
                } else {
                    1.0
                }
            }
        }
    }

    /// The damping law in words (for reports).
    pub fn damping_law(&self) -> String {
        match self.damping {
            DampingModel::Constant { measured, other } => match measured {
                Some(_) => format!("constant: measured ζ1, ζ2 ([targets]), ζ = {other} above"),
                None => format!("constant: ζ = {other} for every mode"),
            },
            DampingModel::Rayleigh {
                alpha_per_s,
                beta_s,
            } => format!("rayleigh through ζ1, ζ2: α = {alpha_per_s:.4e} 1/s, β = {beta_s:.4e} s"),
        }
    }

    /// The FE modes below `below_hz`.
    pub fn modes_below(&self, below_hz: f64) -> impl Iterator<Item = &FeMode> {
        self.modes.iter().filter(move |m| m.frequency_hz < below_hz)
    }

    /// Static compliance at the accelerometer: its deflection per newton applied there (m/N).
    pub fn static_tip_compliance_m_per_n(&self) -> Result<f64, TwinError> {
        let cfg = &self.cfg;
        let fe = FeBeam::new(cfg, FeOptions::physical(cfg))?;
        let xa = cfg.accelerometer.position_m;
        let node = fe
            .nodes_m
            .iter()
            .position(|x| (x - xa).abs() < 1e-12)
            .ok_or(TwinError::Numerical {
                what: "static compliance",
                message: "the accelerometer is not an FE node".into(),
            })?;
        let skipped = 2 * fe.nodes_m.len() - fe.k.nrows();
        let mut f = nalgebra::DVector::<f64>::zeros(fe.k.nrows());
        f[2 * node - skipped] = 1.0;
        let u =
            fe.k.clone()
                .cholesky()
                .map(|c| c.solve(&f))
                .ok_or(TwinError::Numerical {
                    what: "static compliance",
                    message: "stiffness matrix is not positive definite".into(),
                })?;
        Ok(u[2 * node - skipped])
    }

    /// Actuator → accelerometer modal coupling of mode `mode` (1 = lowest): the residue
    /// r = c·(φ′(x2) − φ′(x1))·φ(x_a) of the voltage → deflection transfer function
    /// Σ r_k / (s² + 2ζ_kω_k s + ω_k²) for mass-normalised φ (m/(V·s²)).
    pub fn modal_coupling(&self, mode: usize) -> Option<f64> {
        let m = self.modes.get(mode.checked_sub(1)?)?;
        let at = |x: f64| m.x_m.iter().position(|n| (n - x).abs() < 1e-12);
        let (i1, i2, ia) = (
            at(self.cfg.actuator.x1_m)?,
            at(self.cfg.actuator.x2_m)?,
            at(self.cfg.accelerometer.position_m)?,
        );
        Some(self.cfg.moment_per_volt() * (m.slope[i2] - m.slope[i1]) * m.w[ia])
    }

    /// The model's f1, f2 (Hz).
    pub fn first_two_hz(&self) -> [f64; 2] {
        [self.modes[0].frequency_hz, self.modes[1].frequency_hz]
    }
}
