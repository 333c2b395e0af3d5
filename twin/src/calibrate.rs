//! `beamtwin calibrate LOG... -o my-rig.toml`: fit the twin to rig logs.
//!
//! From a free-decay log (tap or release) and a driven log (chirp, random or sine), in order:
//!
//! 1. **Modal targets.** The rig's f₁, f₂ (a persistent sine wins, else the decay) and ζ₁, ζ₂
//!    (from the decay: ERA when its stabilisation check passes, else the damped-sinusoid fit)
//!    become `[targets]`; the physical model is recalibrated to them (E and the patches' bond
//!    or the accelerometer's rotary inertia, `reference::physical`) and the twin's band modes
//!    placed on it. The report shows the model before and after: E, the fitted parameter, the
//!    static compliance at the accelerometer and the actuator → accelerometer modal couplings.
//! 2. **Sensor-chain lag.** Each rig log is replayed on the retuned twin (same excitation and
//!    duration) and identified the same way. A pure delay δ of the acceleration signal shifts
//!    every lag by −360°·f·δ, so the least-squares change of `signal_chain.accelerometer.lag_s`
//!    over the modes of the free-decay logs (of every log if none is a decay: in a driven log
//!    the PZT sensor also carries the actuator's direct strain) is δ = −Σ Δφᵢfᵢ / (360 Σ fᵢ²),
//!    Δφᵢ = φᵢ(rig) − φᵢ(twin).
//! 3. **Actuator gain.** For logs with an actuator drive, the ratio |H1_rig|/|H1_twin| of the
//!    drive → accelerometer responses over the bins where the drive had power and both
//!    coherences are ≥ 0.9; its median scales `actuator.moment_scale` (the PZT moment per volt
//!    times the amplifier gain enter the loop only as this product).
//! 4. **Validation.** Every rig log is replayed on the twin before and after and compared
//!    ([`crate::compare`]; free decays from [`DECAY_SKIP_S`] on); the report holds both sets of
//!    metrics.
//!
//! The output TOML is the base file edited in place (comments kept, `toml_edit`), with a header
//! saying what was fitted from which logs; any stored `[twin.tuning]` is dropped so the twin is
//! retuned to the new targets when loaded.

use serde::{Deserialize, Serialize};

use hw::log::RunLog;

use crate::compare::{compare_logs, CompareOptions};
use crate::config::ControllerSpec;
use crate::config::{BeamConfig, ModalTargets};
use crate::error::TwinError;
use crate::ident::from_log::{combine, drive_frf, identify_log, Identification};
use crate::model::excitation::Excitation;
use crate::model::params::JointParams;
use crate::model::tuned_params;
use crate::reference::PhysicalModel;
use crate::runs::simulate::{simulate, RunSpec};
use crate::text::{interval, opt};

fn fail(message: impl Into<String>) -> TwinError {
    TwinError::Numerical {
        what: "calibration",
        message: message.into(),
    }
}

/// The calibrated quantities.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TwinParameters {
    /// Mode 1 and 2 frequencies (targets).
    pub frequencies_hz: [f64; 2],
    /// Mode 1 and 2 damping ratios (targets).
    pub damping_ratios: [f64; 2],
    /// Multiplier on the PZT moment per volt.
    pub moment_scale: f64,
    /// Accelerometer-chain delay.
    pub lag_s: f64,
}

impl TwinParameters {
    /// The config's values; without `[targets]`, its physical model's modes 1–2.
    fn of(cfg: &BeamConfig) -> Result<Self, TwinError> {
        let (frequencies_hz, damping_ratios) = match &cfg.targets {
            Some(t) => (t.frequencies_hz, t.damping_ratios),
            None => {
                let m = PhysicalModel::of(cfg)?;
                (m.first_two_hz(), [m.damping_ratio(1), m.damping_ratio(2)])
            }
        };
        Ok(TwinParameters {
            frequencies_hz,
            damping_ratios,
            moment_scale: cfg.actuator.moment_scale,
            lag_s: cfg.signal_chain.accelerometer.lag_s,
        })
    }

    fn apply(&self, cfg: &mut BeamConfig) {
        cfg.targets = Some(ModalTargets {
            frequencies_hz: self.frequencies_hz,
            damping_ratios: self.damping_ratios,
        });
        cfg.actuator.moment_scale = self.moment_scale;
        cfg.signal_chain.accelerometer.lag_s = self.lag_s;
    }
}

/// A physical model's fitted values and what they mean for the loop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelSummary {
    /// The beam's E after calibration to the targets (Pa).
    pub youngs_modulus_pa: f64,
    /// The accelerometer's rotary inertia (kg·m²).
    pub tip_rotary_inertia_kgm2: f64,
    /// The patches' bond factor.
    pub patch_stiffness_factor: f64,
    /// Deflection at the accelerometer per newton there (m/N).
    pub static_tip_compliance_m_per_n: f64,
    /// Actuator → accelerometer modal residues of modes 1 and 2, c·Δφ′·φ(x_a) (m/(V·s²)).
    pub modal_coupling: [Option<f64>; 2],
}

impl ModelSummary {
    fn of(cfg: &BeamConfig) -> Result<Self, TwinError> {
        let m = PhysicalModel::of(cfg)?;
        Ok(ModelSummary {
            youngs_modulus_pa: m.cfg.beam.youngs_modulus_pa,
            tip_rotary_inertia_kgm2: m.cfg.accelerometer.rotary_inertia_kgm2,
            patch_stiffness_factor: m.cfg.model.patch_stiffness_factor,
            static_tip_compliance_m_per_n: m.static_tip_compliance_m_per_n()?,
            modal_coupling: [m.modal_coupling(1), m.modal_coupling(2)],
        })
    }
}

/// Twin-against-rig agreement for one log.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Agreement {
    /// NRMSE of the accelerometer channel.
    pub accel_nrmse: Option<f64>,
    /// NRMSE of the PZT channel.
    pub pzt_nrmse: Option<f64>,
    /// Offset of the rig against the twin (s).
    pub offset_s: f64,
    /// f₁, f₂ of the rig − twin, % of the twin's.
    pub f_diff_pct: [Option<f64>; 2],
    /// ζ₁, ζ₂ of the rig − twin, %.
    pub zeta_diff_pct: [Option<f64>; 2],
    /// φ₁, φ₂ of the rig − twin (deg).
    pub phi_diff_deg: [Option<f64>; 2],
}

/// One rig log's before/after comparison.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LogValidation {
    /// The log.
    pub log: String,
    /// Its excitation.
    pub excitation: String,
    /// The base twin against the rig.
    pub before: Agreement,
    /// The calibrated twin against the rig.
    pub after: Agreement,
}

/// What `calibrate` did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationReport {
    /// The rig logs used.
    pub logs: Vec<String>,
    /// The rig's identification (all logs combined).
    pub rig: Identification,
    /// The base twin's parameters.
    pub before: TwinParameters,
    /// The calibrated parameters.
    pub after: TwinParameters,
    /// The base twin's physical model.
    pub model_before: ModelSummary,
    /// The calibrated twin's physical model.
    pub model_after: ModelSummary,
    /// Lag residuals per mode after the lag fit, predicted (deg): rig − twin.
    pub lag_residual_deg: Vec<f64>,
    /// Bins the gain ratio was taken over (0: no driven log, gain kept).
    pub gain_bins: usize,
    /// The median |H1_rig|/|H1_twin| (1 when no driven log).
    pub gain_ratio: f64,
    /// Before/after agreement per log.
    pub validation: Vec<LogValidation>,
    /// Things the user should know (skipped logs, kept parameters).
    pub notes: Vec<String>,
}

/// Calibration settings.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationOptions {
    /// Frequency between modes 1 and 2 (Hz).
    pub split_hz: f64,
}

impl Default for CalibrationOptions {
    fn default() -> Self {
        CalibrationOptions { split_hz: 8.0 }
    }
}

/// A rig log replayed on a twin.
struct Replay {
    log: RunLog,
}

fn replay(
    cfg: &BeamConfig,
    params: &JointParams,
    rig: &RunLog,
) -> Result<Option<Replay>, TwinError> {
    let Some(meta) = &rig.meta else {
        return Ok(None);
    };
    let Ok(excitation) = Excitation::parse(&meta.excitation, &cfg.excitation) else {
        return Ok(None);
    };
    let duration_s = rig.samples.len() as f64 * meta.sample_period_s;
    let controller = if meta.controller_toml.trim().is_empty() {
        None
    } else {
        Some(ControllerSpec::from_toml(&meta.controller_toml)?)
    };
    let r = simulate(
        cfg,
        params,
        &RunSpec {
            controller,
            excitation,
            duration_s,
            shape_rate_hz: 0.0,
            log_path: None,
            model: Default::default(),
        },
    )?;
    Ok(Some(Replay {
        log: r.trace.to_log(r.meta),
    }))
}

/// Metrics of a free decay start this long into the record (the tap's first spike depends on
/// the sample rate and the hammer more than on the beam; identification skips it too).
pub const DECAY_SKIP_S: f64 = 0.5;

fn agreement(twin: &RunLog, rig: &RunLog, split_hz: f64) -> Result<Agreement, TwinError> {
    let decay = rig
        .meta
        .as_ref()
        .is_some_and(|m| m.excitation.starts_with("tap") || m.excitation.starts_with("release"));
    let o = CompareOptions {
        split_hz,
        skip_s: if decay { DECAY_SKIP_S } else { 0.0 },
        ..CompareOptions::default()
    };
    let (c, _) = compare_logs(twin, "twin", rig, "rig", &o)?;
    let m = |k: String| c.metrics.get(&k).copied();
    Ok(Agreement {
        accel_nrmse: c.channels[0].nrmse,
        pzt_nrmse: c.channels[1].nrmse,
        offset_s: c.alignment.offset_s,
        f_diff_pct: [m("f1_diff_pct".into()), m("f2_diff_pct".into())],
        zeta_diff_pct: [m("zeta1_diff_pct".into()), m("zeta2_diff_pct".into())],
        phi_diff_deg: [m("phi1_diff_deg".into()), m("phi2_diff_deg".into())],
    })
}

/// Fit `base` to the rig `logs` (name, log). Returns the report and the calibrated config.
pub fn calibrate(
    base: &BeamConfig,
    logs: &[(String, RunLog)],
    o: &CalibrationOptions,
) -> Result<(CalibrationReport, BeamConfig), TwinError> {
    if logs.is_empty() {
        return Err(fail("no logs given"));
    }
    for (name, log) in logs {
        if let Some(dt) = log.sample_period_s() {
            crate::ident::from_log::check_time_stamps(log, dt)
                .map_err(|m| fail(format!("{name}: {m}")))?;
        }
    }
    let mut notes = Vec::new();
    // 1. The rig's modes.
    // A log no method identifies (a 12 s chirp is too short for covariance SSI) still gives the
    // gain through H1, so it is a note; when no log identifies, the first reason is the error.
    let mut per_log = Vec::new();
    let mut first_error = None;
    for (name, log) in logs {
        match identify_log(log, o.split_hz) {
            Ok(id) => per_log.push(id.modes),
            Err(e) => {
                notes.push(format!(
                    "{name}: not identified ({e}); used for the gain only"
                ));
                first_error.get_or_insert_with(|| {
                    fail(format!(
                        "{name}: {e}; give a tap or release log (free decay), or a longer \
                         stationary record"
                    ))
                });
                per_log.push(Vec::new());
            }
        }
    }
    if per_log.iter().all(Vec::is_empty) {
        return Err(first_error.unwrap_or_else(|| fail("no log identified")));
    }
    let rig = combine(per_log.iter().flatten().cloned().collect());
    let mode = |i: usize| rig.modes.iter().find(|m| m.mode == i);
    let mut after = TwinParameters::of(base)?;
    for i in 0..2 {
        let m = mode(i + 1).ok_or_else(|| {
            fail(format!(
                "no log shows mode {}: give a tap or release log (free decay)",
                i + 1
            ))
        })?;
        after.frequencies_hz[i] = m.frequency_hz;
        after.damping_ratios[i] = m.best_damping_ratio().ok_or_else(|| {
            fail(format!(
                "no damping for mode {}: give a tap or release log (free decay)",
                i + 1
            ))
        })?;
    }
    if after.frequencies_hz[1] <= after.frequencies_hz[0] {
        return Err(fail(format!(
            "identified f2 = {:.3} Hz is not above f1 = {:.3} Hz (check --split-hz)",
            after.frequencies_hz[1], after.frequencies_hz[0]
        )));
    }
    let mut cfg = base.clone();
    after.apply(&mut cfg);
    cfg.validate()?;
    // The joint parameters depend on the modal targets only (not on the gain or the lag).
    let params = tuned_params(&cfg)?;

    // 2–3. Replay on the retuned twin: lags and gain.
    let (mut num, mut den) = (0.0, 0.0);
    let mut dphi = Vec::new();
    let mut ratios = Vec::new();
    for ((name, log), rig_modes) in logs.iter().zip(&per_log) {
        let Some(r) = replay(&cfg, &params, log)? else {
            notes.push(format!(
                "{name}: excitation `{}` cannot be replayed on the twin; used for identification only",
                log.meta.as_ref().map_or("?", |m| m.excitation.as_str())
            ));
            continue;
        };
        let twin_modes = if rig_modes.is_empty() {
            Vec::new()
        } else {
            identify_log(&r.log, o.split_hz)?.modes
        };
        // Modes 1 and 2, whose lags the paper's phase-shift times are made of (the higher
        // modes' phases depend on what the twin does not calibrate).
        for rm in rig_modes.iter().filter(|m| m.mode <= 2) {
            if let Some(tm) = twin_modes
                .iter()
                .find(|t| t.mode == rm.mode && t.source == rm.source)
            {
                let d = (rm.phase_lag_deg - tm.phase_lag_deg + 180.0).rem_euclid(360.0) - 180.0;
                dphi.push((d, rm.frequency_hz, rm.source == "decay"));
            }
        }
        if let (Some(hr), Some(ht)) = (drive_frf(log), drive_frf(&r.log)) {
            for k in hr.reliable_bins(0.01, 0.9) {
                // Match bins by frequency (the logs may have different rates).
                let f = hr.frequency_hz[k];
                let df = ht.frequency_hz[1] - ht.frequency_hz[0];
                let j = (f / df).round() as usize;
                if j < ht.h.len()
                    && (ht.frequency_hz[j] - f).abs() < 0.25 * df
                    && ht.coherence[j] >= 0.9
                    && ht.h[j].norm() > 0.0
                {
                    ratios.push(hr.h[k].norm() / ht.h[j].norm());
                }
            }
        }
    }
    // The lag from free decays where there are any: there the accelerometer–PZT phase is the
    // modes' and the sensor chain's alone. In a driven log the PZT sensor also carries the
    // actuator's direct strain (the patches overlap at 0.05–0.07 m), whose share at each mode
    // depends on that mode's damping, so its phase is not the lag's.
    let any_decay = dphi.iter().any(|(_, _, decay)| *decay);
    for (d, f, decay) in &dphi {
        if *decay || !any_decay {
            num += d * f;
            den += f * f;
        }
    }
    let dphi: Vec<(f64, f64)> = dphi.into_iter().map(|(d, f, _)| (d, f)).collect();
    if den > 0.0 {
        let delta = -num / (360.0 * den);
        after.lag_s = (after.lag_s + delta).max(0.0);
    } else {
        notes.push("no lag could be compared: signal_chain.accelerometer.lag_s kept".into());
    }
    let applied = after.lag_s - cfg.signal_chain.accelerometer.lag_s;
    let lag_residual_deg = dphi.iter().map(|(d, f)| d + 360.0 * f * applied).collect();
    let gain_ratio = if ratios.is_empty() {
        notes.push(
            "no driven log (chirp, random or sine with its drive logged): actuator.moment_scale kept"
                .into(),
        );
        1.0
    } else {
        ratios.sort_by(f64::total_cmp);
        ratios[ratios.len() / 2]
    };
    after.moment_scale *= gain_ratio;
    after.apply(&mut cfg);
    cfg.validate()?;

    // 4. Validation: base and calibrated twins against each rig log.
    let base_params = tuned_params(base)?;
    let mut validation = Vec::new();
    for (name, log) in logs {
        let (Some(b), Some(a)) = (
            replay(base, &base_params, log)?,
            replay(&cfg, &params, log)?,
        ) else {
            continue;
        };
        validation.push(LogValidation {
            log: name.clone(),
            excitation: log
                .meta
                .as_ref()
                .map_or(String::new(), |m| m.excitation.clone()),
            before: agreement(&b.log, log, o.split_hz)?,
            after: agreement(&a.log, log, o.split_hz)?,
        });
    }
    Ok((
        CalibrationReport {
            logs: logs.iter().map(|(n, _)| n.clone()).collect(),
            rig,
            before: TwinParameters::of(base)?,
            model_before: ModelSummary::of(base)?,
            model_after: ModelSummary::of(&cfg)?,
            after,
            lag_residual_deg,
            gain_bins: ratios.len(),
            gain_ratio,
            validation,
            notes,
        },
        cfg,
    ))
}

/// The base TOML text with the calibrated values written in (comments kept) and a header.
pub fn calibrated_toml(base_toml: &str, r: &CalibrationReport) -> Result<String, TwinError> {
    let mut doc: toml_edit::DocumentMut =
        base_toml.parse().map_err(|e: toml_edit::TomlError| {
            crate::config::parse_error(base_toml, e.span(), e.message().to_string())
        })?;
    let p = &r.after;
    let arr = |v: [f64; 2]| {
        let mut a = toml_edit::Array::new();
        a.push(v[0]);
        a.push(v[1]);
        toml_edit::value(a)
    };
    doc["targets"]["frequencies_hz"] =
        arr([round(p.frequencies_hz[0], 6), round(p.frequencies_hz[1], 6)]);
    doc["targets"]["damping_ratios"] =
        arr([round(p.damping_ratios[0], 7), round(p.damping_ratios[1], 7)]);
    doc["actuator"]["moment_scale"] = toml_edit::value(round(p.moment_scale, 6));
    doc["signal_chain"]["accelerometer"]["lag_s"] = toml_edit::value(round(p.lag_s, 7));
    let mut head = String::from("# Calibrated by `beamtwin calibrate` from:\n");
    for l in &r.logs {
        head += &format!("#   {l}\n");
    }
    let b = &r.before;
    head += &format!(
        "# f {:.4}/{:.4} -> {:.4}/{:.4} Hz, zeta {:.5}/{:.5} -> {:.5}/{:.5},\n# moment_scale {:.4} -> {:.4}, accelerometer lag {:.2} -> {:.2} ms.\n\n",
        b.frequencies_hz[0],
        b.frequencies_hz[1],
        p.frequencies_hz[0],
        p.frequencies_hz[1],
        b.damping_ratios[0],
        b.damping_ratios[1],
        p.damping_ratios[0],
        p.damping_ratios[1],
        b.moment_scale,
        p.moment_scale,
        1e3 * b.lag_s,
        1e3 * p.lag_s
    );
    let text = head + &doc.to_string();
    // What we write must load.
    BeamConfig::from_toml_str(&text)?;
    Ok(text)
}

fn round(x: f64, digits: i32) -> f64 {
    if x == 0.0 {
        return 0.0;
    }
    let m = 10f64.powi(digits - 1 - x.abs().log10().floor() as i32);
    (x * m).round() / m
}

impl CalibrationReport {
    /// A plain-text report.
    pub fn table(&self) -> String {
        let (b, a) = (&self.before, &self.after);
        let mut s = format!(
            "{:<22} {:>12} {:>12}\n",
            "parameter", "before", "calibrated"
        );
        for (name, x, y) in [
            ("f1 (Hz)", b.frequencies_hz[0], a.frequencies_hz[0]),
            ("f2 (Hz)", b.frequencies_hz[1], a.frequencies_hz[1]),
            ("zeta1", b.damping_ratios[0], a.damping_ratios[0]),
            ("zeta2", b.damping_ratios[1], a.damping_ratios[1]),
            ("actuator moment_scale", b.moment_scale, a.moment_scale),
            ("accel lag (ms)", 1e3 * b.lag_s, 1e3 * a.lag_s),
        ] {
            s += &format!("{name:<22} {x:>12.5} {y:>12.5}\n");
        }
        let (mb, ma) = (&self.model_before, &self.model_after);
        let c = |m: &ModelSummary, k: usize| m.modal_coupling[k].unwrap_or(f64::NAN);
        for (name, x, y) in [
            (
                "model E (GPa)",
                mb.youngs_modulus_pa / 1e9,
                ma.youngs_modulus_pa / 1e9,
            ),
            (
                "patch bond factor",
                mb.patch_stiffness_factor,
                ma.patch_stiffness_factor,
            ),
            (
                "accel rotary inertia",
                mb.tip_rotary_inertia_kgm2,
                ma.tip_rotary_inertia_kgm2,
            ),
            (
                "static compliance (mm/N)",
                1e3 * mb.static_tip_compliance_m_per_n,
                1e3 * ma.static_tip_compliance_m_per_n,
            ),
            ("coupling 1 (m/(V·s²))", c(mb, 0), c(ma, 0)),
            ("coupling 2 (m/(V·s²))", c(mb, 1), c(ma, 1)),
        ] {
            s += &format!("{name:<22} {x:>12.5e} {y:>12.5e}\n");
        }
        s += &format!(
            "gain ratio {:.4} over {} bins; lag residuals {}\n\n",
            self.gain_ratio,
            self.gain_bins,
            self.lag_residual_deg
                .iter()
                .map(|d| format!("{d:+.2}°"))
                .collect::<Vec<_>>()
                .join(" ")
        );
        s += &format!(
            "{:<28} {:<7} {:>9} {:>9} {:>8} {:>8} {:>8} {:>8} {:>8}\n",
            "twin vs rig log",
            "",
            "accelNRMSE",
            "offset_s",
            "df1_%",
            "df2_%",
            "dz1_%",
            "dphi1",
            "dphi2"
        );
        for v in &self.validation {
            for (when, g) in [("before", &v.before), ("after", &v.after)] {
                s += &format!(
                    "{:<28} {:<7} {:>9} {:>9.4} {:>8} {:>8} {:>8} {:>8} {:>8}\n",
                    v.log
                        .chars()
                        .rev()
                        .take(28)
                        .collect::<Vec<_>>()
                        .into_iter()
                        .rev()
                        .collect::<String>(),
                    when,
                    opt(g.accel_nrmse, 3),
                    g.offset_s,
                    opt(g.f_diff_pct[0], 3),
                    opt(g.f_diff_pct[1], 3),
                    opt(g.zeta_diff_pct[0], 1),
                    opt(g.phi_diff_deg[0], 2),
                    opt(g.phi_diff_deg[1], 2)
                );
            }
        }
        s += "\nrig's modes (95 % intervals)\n";
        for m in &self.rig.modes {
            s += &format!(
                "mode {} {:<10} f {:.4} Hz {:<22} zeta {} {}\n",
                m.mode,
                m.source,
                m.frequency_hz,
                interval(m.frequency_hz_ci, 4),
                opt(m.best_damping_ratio(), 5),
                interval(m.damping_ratio_ci, 5)
            );
        }
        for n in &self.notes {
            s += &format!("note: {n}\n");
        }
        s
    }
}
