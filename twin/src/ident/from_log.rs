//! Identification from run logs, the paper's way (§4.2): modal frequencies from the
//! accelerometer spectrum, damping from the decay, and the phase lag between the PZT sensor and
//! the accelerometer per mode from a fit of the Lissajous curves' parametric form
//! (Eqs. 47–48), then the phase-shift times (Eqs. 49–51).
//!
//! The fit: both channels are modelled as sums of damped sinusoids,
//! y(t) = Σᵢ e^{−σᵢt}(aᵢ sin ωᵢt + bᵢ cos ωᵢt), whose per-mode phases atan2(bᵢ, aᵢ) are what
//! Eqs. 47–48 parametrise. (ωᵢ, σᵢ) are refined on the accelerometer channel by variable
//! projection (Levenberg–Marquardt steps on all (ωᵢ, σᵢ) together, the linear coefficients
//! solved by least squares at each trial); the PZT channel is then fitted with the same
//! (ωᵢ, σᵢ). The lag
//! φᵢ = phase(accelerometer) − phase(PZT), as a lag in (−360°, 0°].
//!
//! Every mode the record holds is found by subspace identification with a stabilisation diagram
//! ([`crate::ident::subspace`]), numbered by ascending frequency:
//! - a tap or release log (free decay): ERA on the decay window finds the modes; each is then
//!   refined by the damped-sinusoid fit (variable projection, Levenberg–Marquardt on (ω, σ) of
//!   all modes together), which gives f, ζ, φ and 95 % intervals from the fit's covariance
//!   (s²(JᵀJ)⁻¹, white residuals assumed);
//! - a persistent-sine log (`sine:F`) gives f = F and φ at F over its last 3 s;
//! - a stationary record (random or chirp drive, or ambient with no drive at all): covariance
//!   SSI on the accelerometer and PZT channels, output-only, with jackknife intervals; φ from
//!   the phase between the channels in each mode's shape.
//!
//! A log that does not say how it was excited is looked at first ([`detect_excitation`]), and
//! only a method that fits the record is applied. Several logs combine: per mode a
//! persistent-sine result wins over a decay result, which wins over a stationary one, as in the
//! paper; damping comes from a decay whenever one was given.

use nalgebra::{Complex, DMatrix, DVector};
use serde::{Deserialize, Serialize};

use hw::log::RunLog;

use crate::error::TwinError;
use crate::ident::fit::spectral_peak;
use crate::ident::subspace::{
    era_decay, ssi_cov_resampled, Diagram, SubspaceMode, SubspaceOptions,
};
use crate::ident::sysid::{h1, welch, Frf};

/// One identified mode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModeIdentification {
    /// Mode number: 1, 2, … by ascending frequency (a persistent sine: 1 below `split_hz`, 2
    /// above).
    pub mode: usize,
    /// Frequency.
    pub frequency_hz: f64,
    /// 95 % interval of the frequency, `[low, high]`, where the method gives one.
    pub frequency_hz_ci: Option<[f64; 2]>,
    /// Damping ratio (decay and stationary records).
    pub damping_ratio: Option<f64>,
    /// 95 % interval of the damping ratio.
    pub damping_ratio_ci: Option<[f64; 2]>,
    /// Phase of the accelerometer relative to the PZT sensor (Eqs. 47–48).
    pub phase_lag_deg: f64,
    /// Δtᵢ = φᵢ/360° · 1000/fᵢ (Eqs. 49–50), in ms.
    pub phase_time_ms: f64,
    /// Fitted accelerometer amplitude at the window start.
    pub accel_amplitude_v: f64,
    /// Fitted PZT amplitude at the window start.
    pub pzt_amplitude_v: f64,
    /// `decay`, `persistent` or `ssi-cov`.
    pub source: String,
    /// Fraction of the accelerometer window's variance the fit explains (decay, persistent);
    /// for `ssi-cov`, the share of model orders in which the mode is stable.
    pub fit_r2: f64,
    /// The subspace estimate of the same mode (ERA for decays, SSI-cov for stationary
    /// records), with its stabilisation quality and its shape over the two channels.
    pub era: Option<SubspaceMode>,
}

impl ModeIdentification {
    /// The mode's shape over the two channels, (accelerometer, PZT sensor): the amplitudes
    /// with the lag between them — what MAC compares between records.
    pub fn shape(&self) -> [Complex<f64>; 2] {
        [
            Complex::from_polar(self.accel_amplitude_v, self.phase_lag_deg.to_radians()),
            Complex::new(self.pzt_amplitude_v, 0.0),
        ]
    }

    /// The damping reported: the fit's for a decay (ERA's only when the fit has none), the
    /// subspace estimate's otherwise.
    pub fn best_damping_ratio(&self) -> Option<f64> {
        self.damping_ratio
            .or(self.era.as_ref().map(|e| e.damping_ratio))
    }
}

/// The actuator drive of a log: the amplifier input, D/A command plus signal generator (the twin
/// logs both; a rig or an import logs what it measured in `dac_v`).
pub fn drive_v(log: &RunLog) -> Vec<f64> {
    log.commands
        .iter()
        .map(|c| c.dac_v + c.generator_v.unwrap_or(0.0))
        .collect()
}

/// Welch segment length: about 4 s of data, a power of two.
fn segment_len(dt: f64) -> usize {
    ((4.0 / dt) as usize).next_power_of_two()
}

/// H1 from the actuator drive to the accelerometer channel, if the log has a drive with power.
pub fn drive_frf(log: &RunLog) -> Option<Frf> {
    let dt = log.sample_period_s()?;
    let x = drive_v(log);
    if x.len() < 64 || x.iter().all(|v| v.abs() < 1e-9) {
        return None;
    }
    let y: Vec<f64> = log.samples.iter().map(|s| s.accel_v).collect();
    let n = x.len().min(y.len());
    h1(&x[..n], &y[..n], dt, segment_len(dt)).ok()
}

/// Everything `beamtwin identify` reports.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Identification {
    /// Modes found, by index.
    pub modes: Vec<ModeIdentification>,
    /// Eq. 51: the lag left on mode 1 once Δt compensates mode 2, Δφ₁ = (Δt₁ − Δt₂)/Δt₁ · φ₁.
    pub delta_phi1_deg: Option<f64>,
    /// The compensating phase-shift time the paper uses: |Δt₂| (ms).
    pub compensation_ms: Option<f64>,
    /// What each record looked like ([`detect_excitation`]: `decay`, `sine`, `broadband`,
    /// `quiet`), comma-separated in the order given; empty when not asked.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub excitation_detected: String,
    /// The stabilisation diagram of each record a subspace method ran on, in the order given.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub stabilisation: Vec<Diagram>,
}

/// What one log gave: its modes, the diagram they came from (if a subspace method ran) and what
/// the record looked like.
#[derive(Debug, Clone, PartialEq)]
pub struct LogIdentification {
    /// Modes by ascending frequency.
    pub modes: Vec<ModeIdentification>,
    /// The stabilisation diagram (ERA or SSI-cov), when a subspace method ran.
    pub diagram: Option<Diagram>,
    /// The record's excitation as detected.
    pub detected: ExcitationDetected,
}

/// What a record's accelerometer channel looks like, whatever its log says.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExcitationDetected {
    /// `decay` (a free response dying out), `sine` (a steady response at one frequency),
    /// `broadband` (a steady response over a band: random, chirp, ambient) or `quiet` (no signal
    /// above a few A/D steps).
    pub kind: String,
    /// RMS of the last quarter over the RMS of the quarter from the largest sample on (≪ 1 for
    /// a decay, ≈ 1 for a steady response); 1 when the largest sample comes late.
    pub envelope_ratio: f64,
    /// Share of the accelerometer's power within ±0.5 Hz of its spectral peak (→ 1 for a sine).
    pub spectral_concentration: f64,
    /// Whether the log has an actuator drive (D/A command or signal generator) above one D/A step.
    pub drive_present: bool,
}

impl ExcitationDetected {
    /// One line for messages.
    pub fn describe(&self) -> String {
        format!(
            "{} (envelope ratio {:.2}, spectral concentration {:.2}, drive {})",
            self.kind,
            self.envelope_ratio,
            self.spectral_concentration,
            if self.drive_present {
                "present"
            } else {
                "absent"
            }
        )
    }
}

fn rms(x: &[f64]) -> f64 {
    if x.is_empty() {
        return 0.0;
    }
    (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt()
}

/// Classify a record by its accelerometer channel: decay vs steady, and steady as a sine or a
/// band, so that a method that does not fit the record is not applied to it (#17: a random
/// record was fitted as a free decay, exit 0). Thresholds: a decay's envelope ratio is below
/// 0.6 (a 10 s open-loop tap of the paper beam gives ≈ 0.5, a stationary random record ≈ 1);
/// a sine puts over 80 % of its power within ±0.5 Hz of its peak and has a steady envelope
/// (kurtosis below 2.2: a sine's is 1.5, a narrow-band random response's 3).
pub fn detect_excitation(log: &RunLog) -> ExcitationDetected {
    let acc: Vec<f64> = log.samples.iter().map(|s| s.accel_v).collect();
    let n = acc.len();
    let mean = acc.iter().sum::<f64>() / n.max(1) as f64;
    let x: Vec<f64> = acc.iter().map(|v| v - mean).collect();
    let drive = drive_v(log);
    let drive_present = rms(&drive) > 5.0 / 2048.0;
    let quiet = ExcitationDetected {
        kind: "quiet".into(),
        envelope_ratio: 1.0,
        spectral_concentration: 0.0,
        drive_present,
    };
    // A few 12-bit steps of a ±10 V A/D: nothing to identify.
    if n < 16 || rms(&x) < 3.0 * 20.0 / 4096.0 {
        return quiet;
    }
    let q = n / 4;
    let peak = x
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
        .map_or(0, |(i, _)| i);
    let envelope_ratio = if peak + q <= n - q {
        rms(&x[n - q..]) / rms(&x[peak..peak + q]).max(1e-300)
    } else {
        1.0
    };
    let dt = log.sample_period_s().unwrap_or(0.002);
    let spectral_concentration =
        welch(&x, &x, dt, (n / 4).clamp(16, 1 << 14))
            .ok()
            .map_or(0.0, |w| {
                let p = &w.gxx;
                let total: f64 = p.iter().skip(1).sum();
                let k = (1..p.len())
                    .max_by(|&a, &b| p[a].total_cmp(&p[b]))
                    .unwrap_or(1);
                let df = w.frequency_hz.get(1).copied().unwrap_or(1.0);
                let half = (0.5 / df).ceil() as usize;
                let near: f64 = p[k.saturating_sub(half).max(1)..(k + half + 1).min(p.len())]
                    .iter()
                    .sum();
                near / total.max(1e-300)
            });
    // A lightly damped mode's random response is as narrow as a sine in the spectrum, but its
    // envelope fluctuates: kurtosis 3 (Gaussian) against a sine's 1.5.
    let m2 = x.iter().map(|v| v * v).sum::<f64>() / n as f64;
    let kurtosis = x.iter().map(|v| v.powi(4)).sum::<f64>() / n as f64 / (m2 * m2).max(1e-300);
    let kind = if envelope_ratio < 0.6 {
        "decay"
    } else if spectral_concentration > 0.8 && kurtosis < 2.2 {
        "sine"
    } else {
        "broadband"
    };
    ExcitationDetected {
        kind: kind.into(),
        envelope_ratio,
        spectral_concentration,
        drive_present,
    }
}

/// The samples' time stamps must span what their count at the sample period `dt_s` says
/// (within a factor of two): a log whose time stamps are all equal, or jump, is refused rather
/// than analysed on a time axis it does not have (#24 item 11: identify and calibrate took a
/// log of equal time stamps; the calibrated lag moved from 59 to 30 ms).
pub fn check_time_stamps(log: &RunLog, dt_s: f64) -> Result<(), String> {
    let n = log.samples.len();
    if n < 2 {
        return Ok(());
    }
    let (first, last) = (log.samples[0].t_s, log.samples[n - 1].t_s);
    let span = last - first;
    let expected = (n - 1) as f64 * dt_s;
    if !(dt_s.is_finite() && dt_s > 0.0) {
        return Err(format!("its sample period {dt_s} s is not a period"));
    }
    if !(span.is_finite() && span >= 0.5 * expected && span <= 2.0 * expected) {
        return Err(format!(
            "its {n} samples' time stamps span {span} s ({first} to {last} s), where {n} \
             samples at its {dt_s} s period span {expected} s: the time stamps are broken (all \
             equal, or jumping), so there is no time axis to identify on"
        ));
    }
    Ok(())
}

fn numerical(message: impl Into<String>) -> TwinError {
    TwinError::Numerical {
        what: "log identification",
        message: message.into(),
    }
}

/// Linear least squares of y on damped sinusoids with the given (f, σ); returns the
/// coefficients [a₁, b₁, a₂, b₂, …] and the residual sum of squares.
fn ls_fit(t: &[f64], y: &[f64], comps: &[(f64, f64)]) -> (Vec<f64>, f64) {
    let x = design(t, comps);
    let m = x.ncols();
    let yv = DVector::from_column_slice(y);
    let xtx = x.transpose() * &x;
    let xty = x.transpose() * &yv;
    let coef = xtx.lu().solve(&xty).unwrap_or_else(|| DVector::zeros(m));
    let r = &yv - &x * &coef;
    (coef.iter().copied().collect(), r.norm_squared())
}

/// The damped sines and cosines of `comps` at times `t` (from the first), as columns.
fn design(t: &[f64], comps: &[(f64, f64)]) -> DMatrix<f64> {
    let n = t.len();
    let m = 2 * comps.len();
    let tau = 2.0 * std::f64::consts::PI;
    let t0 = t.first().copied().unwrap_or(0.0);
    DMatrix::from_fn(n, m, |r, c| {
        let (f, s) = comps[c / 2];
        let tt = t[r] - t0;
        let e = (-s * tt).exp();
        if c % 2 == 0 {
            e * (tau * f * tt).sin()
        } else {
            e * (tau * f * tt).cos()
        }
    })
}

/// Residuals of the linear least-squares fit of `y` on damped sinusoids with the given (f, σ).
fn ls_residual(t: &[f64], y: &[f64], comps: &[(f64, f64)]) -> DVector<f64> {
    let x = design(t, comps);
    let yv = DVector::from_column_slice(y);
    let coef = (x.transpose() * &x)
        .lu()
        .solve(&(x.transpose() * &yv))
        .unwrap_or_else(|| DVector::zeros(x.ncols()));
    yv - x * coef
}

/// Refine (f, σ) of every component together to minimise the fit residual: variable
/// projection (the amplitudes solved linearly at every trial) with Levenberg–Marquardt steps on
/// a forward-difference Jacobian. `free_sigma[i] = false` keeps σᵢ = 0 (a steady sine); σ stays
/// within [−0.02, 1] × 0.2ω and a step moves f by at most one frequency bin of the window.
/// Returns the covariance s²(JᵀJ)⁻¹ of the parameters (f₁, σ₁ if free, f₂, …), s² the residual
/// variance, when it can be formed.
fn refine(
    t: &[f64],
    y: &[f64],
    comps: &mut [(f64, f64)],
    free_sigma: &[bool],
) -> Option<DMatrix<f64>> {
    let tau = 2.0 * std::f64::consts::PI;
    let span = t.last().copied().unwrap_or(1.0) - t.first().copied().unwrap_or(0.0);
    let df = 1.0 / span.max(1e-3);
    let params: Vec<(usize, bool)> = (0..comps.len())
        .flat_map(|i| std::iter::once((i, false)).chain(free_sigma[i].then_some((i, true))))
        .collect();
    let np = params.len();
    let clamp = |c: &mut [(f64, f64)]| {
        for (i, ci) in c.iter_mut().enumerate() {
            ci.0 = ci.0.max(1e-3);
            if free_sigma[i] {
                let wmax = 0.2 * tau * ci.0;
                ci.1 = ci.1.clamp(-0.02 * wmax, wmax);
            }
        }
    };
    let step = |c: &[(f64, f64)], (i, sig): (usize, bool)| {
        if sig {
            1e-6 * (c[i].1.abs() + 1e-3 * tau * c[i].0)
        } else {
            1e-8 * c[i].0.max(1.0)
        }
    };
    let jacobian = |c: &[(f64, f64)], r: &DVector<f64>| {
        let mut j = DMatrix::zeros(r.len(), np);
        for (col, &pr) in params.iter().enumerate() {
            let h = step(c, pr);
            let mut cp = c.to_vec();
            if pr.1 {
                cp[pr.0].1 += h;
            } else {
                cp[pr.0].0 += h;
            }
            let rp = ls_residual(t, y, &cp);
            j.set_column(col, &((rp - r) / h));
        }
        j
    };
    clamp(comps);
    let mut r = ls_residual(t, y, comps);
    let mut rss = r.norm_squared();
    let mut lambda = 1e-3;
    for _ in 0..40 {
        let j = jacobian(comps, &r);
        let jtj = j.transpose() * &j;
        let g = j.transpose() * &r;
        let mut improved = false;
        while lambda < 1e10 {
            let mut a = jtj.clone();
            for k in 0..np {
                a[(k, k)] += lambda * jtj[(k, k)].max(1e-300);
            }
            let Some(delta) = a.lu().solve(&(-&g)) else {
                lambda *= 10.0;
                continue;
            };
            let mut trial = comps.to_vec();
            for (k, &(i, sig)) in params.iter().enumerate() {
                if sig {
                    trial[i].1 += delta[k];
                } else {
                    trial[i].0 += delta[k].clamp(-df, df);
                }
            }
            clamp(&mut trial);
            let rt = ls_residual(t, y, &trial);
            let rss_t = rt.norm_squared();
            if rss_t < rss {
                let gain = (rss - rss_t) / rss.max(1e-300);
                comps.copy_from_slice(&trial);
                r = rt;
                rss = rss_t;
                lambda = (lambda / 3.0).max(1e-12);
                improved = gain > 1e-13;
                break;
            }
            lambda *= 4.0;
        }
        if !improved {
            break;
        }
    }
    let j = jacobian(comps, &r);
    let dof = t.len() as f64 - (np + 2 * comps.len()) as f64;
    (dof > 0.0)
        .then(|| (j.transpose() * &j).try_inverse())
        .flatten()
        .map(|inv| inv * (rss / dof))
}

/// A phase difference as a lag in (−360°, 0°], the paper's convention (φ₂ = −170.2°, not
/// +189.8°; a mode-2 lag past −180° stays a lag).
fn wrap_deg(d: f64) -> f64 {
    let w = d.rem_euclid(360.0);
    if w == 0.0 {
        0.0
    } else {
        w - 360.0
    }
}

fn variance(y: &[f64]) -> f64 {
    let n = y.len().max(1) as f64;
    let m = y.iter().sum::<f64>() / n;
    y.iter().map(|v| (v - m) * (v - m)).sum::<f64>()
}

/// Identify one log. `split_hz` numbers a persistent sine's mode (1 below it, 2 above) and
/// seeds the decay fit when ERA finds no mode.
pub fn identify_log(log: &RunLog, split_hz: f64) -> Result<LogIdentification, TwinError> {
    let dt = log
        .sample_period_s()
        .ok_or_else(|| numerical("the log holds fewer than two samples"))?;
    check_time_stamps(log, dt).map_err(numerical)?;
    let n = log.samples.len();
    if n < 500 {
        return Err(numerical(format!(
            "the log holds {n} samples; identification needs at least 1 s"
        )));
    }
    let t: Vec<f64> = log.samples.iter().map(|s| s.t_s).collect();
    let acc: Vec<f64> = log.samples.iter().map(|s| s.accel_v).collect();
    let pzt: Vec<f64> = log.samples.iter().map(|s| s.pzt_sensor_v).collect();
    let detected = detect_excitation(log);
    if detected.kind == "quiet" {
        return Err(numerical(format!(
            "the accelerometer channel is constant or within a few A/D steps ({}): nothing to \
             identify",
            detected.describe()
        )));
    }
    let spread = |x: &[f64]| {
        let (lo, hi) = x
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(*v), b.max(*v))
            });
        hi - lo
    };
    let pzt_spread = spread(&pzt);
    if pzt_spread.is_nan() || pzt_spread <= 0.0 {
        return Err(numerical(
            "the PZT sensor channel is constant: identification needs both channels (the phase \
             lags of Eqs. 47–48 are between the accelerometer and the PZT sensor)",
        ));
    }
    let excitation = log
        .meta
        .as_ref()
        .map(|m| m.excitation.clone())
        .unwrap_or_default();
    let nyq = 0.5 / dt;
    let mut sine_hz = excitation
        .strip_prefix("sine:")
        .and_then(|r| r.split(':').next())
        .and_then(|f| f.parse::<f64>().ok());
    let stationary = |detected: ExcitationDetected| {
        let (modes, diagram) = identify_stationary(&acc, &pzt, dt)?;
        Ok(LogIdentification {
            modes,
            diagram: Some(diagram),
            detected,
        })
    };
    if excitation.starts_with("chirp") || excitation.starts_with("random") {
        return stationary(detected);
    }
    // A log that does not say how it was excited (an import without --excitation, `none`):
    // look at the record, and apply only a method that fits it.
    let labelled = ["tap", "release", "sine:"]
        .iter()
        .any(|k| excitation.starts_with(k));
    if !labelled {
        match detected.kind.as_str() {
            "decay" => {}
            "sine" => {
                let start = n.saturating_sub((3.0 / dt) as usize);
                sine_hz = Some(spectral_peak(&acc[start..], dt, 0.3, 0.9 * nyq)?.frequency_hz);
            }
            _ => return stationary(detected),
        }
    }
    if let Some(fd) = sine_hz {
        refuse_clipped(&acc, &pzt)?;
        let modes = identify_sine(&t, &acc, &pzt, dt, fd, split_hz)?;
        return Ok(LogIdentification {
            modes,
            diagram: None,
            detected,
        });
    }
    let (modes, diagram) = identify_decay(&t, &acc, &pzt, dt, split_hz)?;
    Ok(LogIdentification {
        modes,
        diagram,
        detected,
    })
}

/// The mode at a persistent sine's frequency `fd`, over the record's last 3 s (the paper's
/// record length), steady state; another mode seen in the window is fitted beside it.
fn identify_sine(
    t: &[f64],
    acc: &[f64],
    pzt: &[f64],
    dt: f64,
    fd: f64,
    split_hz: f64,
) -> Result<Vec<ModeIdentification>, TwinError> {
    let n = acc.len();
    let nyq = 0.5 / dt;
    let start = n.saturating_sub((3.0 / dt) as usize);
    let mut comps = vec![(fd, 0.0)];
    let other = if fd > split_hz {
        spectral_peak(&acc[start..], dt, 0.3, split_hz).ok()
    } else {
        spectral_peak(&acc[start..], dt, split_hz, 0.9 * nyq).ok()
    };
    if let Some(o) = other {
        comps.push((o.frequency_hz, 0.0));
    }
    let (tw, aw, pw) = (&t[start..], &acc[start..], &pzt[start..]);
    let free = vec![false; comps.len()];
    let cov = refine(tw, aw, &mut comps, &free);
    let (ca, ra) = ls_fit(tw, aw, &comps);
    let (cp, _) = ls_fit(tw, pw, &comps);
    let f = comps[0].0;
    let ci = cov.map(|c| {
        let h = 1.96 * c[(0, 0)].max(0.0).sqrt();
        [f - h, f + h]
    });
    // In a persistent run only the driven frequency is a measurement.
    Ok(vec![mode_from_fit(
        if f < split_hz { 1 } else { 2 },
        (f, 0.0),
        (ci, None),
        [ca[0], ca[1], cp[0], cp[1]],
        "persistent",
        1.0 - ra / variance(aw).max(1e-300),
        None,
        false,
    )])
}

/// One mode from the fitted coefficients [a_acc, b_acc, a_pzt, b_pzt] of its component.
#[allow(clippy::too_many_arguments)]
fn mode_from_fit(
    mode: usize,
    (f, sigma): (f64, f64),
    (f_ci, z_ci): (Option<[f64; 2]>, Option<[f64; 2]>),
    [a1, b1, a2, b2]: [f64; 4],
    source: &str,
    fit_r2: f64,
    era: Option<SubspaceMode>,
    damped: bool,
) -> ModeIdentification {
    let phase = wrap_deg((b1.atan2(a1) - b2.atan2(a2)).to_degrees());
    let wd = 2.0 * std::f64::consts::PI * f;
    ModeIdentification {
        mode,
        frequency_hz: f,
        frequency_hz_ci: f_ci,
        damping_ratio: damped.then(|| sigma / (sigma * sigma + wd * wd).sqrt()),
        damping_ratio_ci: z_ci,
        phase_lag_deg: phase,
        phase_time_ms: phase / 360.0 * 1000.0 / f,
        accel_amplitude_v: a1.hypot(b1),
        pzt_amplitude_v: a2.hypot(b2),
        source: source.into(),
        fit_r2,
        era,
    }
}

/// Free decay: skip the tap and any clipping, then 0.5 s; ERA on both channels finds the modes
/// (every one in the band that is stable in the diagram), and the damped-sinusoid fit refines
/// them all together.
fn identify_decay(
    t: &[f64],
    acc: &[f64],
    pzt: &[f64],
    dt: f64,
    split_hz: f64,
) -> Result<(Vec<ModeIdentification>, Option<Diagram>), TwinError> {
    let n = acc.len();
    let nyq = 0.5 / dt;
    let tau = 2.0 * std::f64::consts::PI;
    let peak = acc.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let last_clip = acc
        .iter()
        .rposition(|v| v.abs() >= 0.98 * peak)
        .unwrap_or(0);
    let start = last_clip + (0.5 / dt) as usize;
    let end = n.min(start + (30.0 / dt) as usize);
    if end <= start + (1.0 / dt) as usize {
        return Err(numerical("less than 1 s of decay after the excitation"));
    }
    let (tw, aw, pw) = (&t[start..end], &acc[start..end], &pzt[start..end]);
    let window_s = (end - start) as f64 * dt;
    let era = era_decay(&[aw, pw], dt, &SubspaceOptions::default()).ok();
    // Persistent tones (mains hum, a drive left on) are not decaying modes.
    let found: Vec<&SubspaceMode> = era
        .as_ref()
        .map(|e| e.modes.iter().filter(|m| m.damping_ratio > 2e-4).collect())
        .unwrap_or_default();
    let mut comps: Vec<(f64, f64)> = found
        .iter()
        .map(|m| {
            let z = m.damping_ratio;
            (
                m.frequency_hz,
                z * tau * m.frequency_hz / (1.0 - z * z).sqrt(),
            )
        })
        .collect();
    if comps.is_empty() {
        let m1 = spectral_peak(aw, dt, 0.3, split_hz)?;
        let m2 = spectral_peak(aw, dt, split_hz, 0.9 * nyq)?;
        comps = vec![(m1.frequency_hz, 0.05), (m2.frequency_hz, 0.5)];
    }
    let free = vec![true; comps.len()];
    let mut cov = refine(tw, aw, &mut comps, &free);
    // Keep the components `keep` accepts and, when any went, fit the rest again.
    let mut prune = |comps: &mut Vec<(f64, f64)>,
                     keep: &dyn Fn(&(f64, f64)) -> bool,
                     none_left: &str|
     -> Result<(), TwinError> {
        let before = comps.len();
        comps.retain(keep);
        if comps.is_empty() {
            return Err(numerical(none_left.to_string()));
        }
        if comps.len() < before {
            let free = vec![true; comps.len()];
            cov = refine(tw, aw, comps, &free);
        }
        Ok(())
    };
    // A damping that ran to its bound is not a mode (#17: a "mode 2" at 100 Hz with ζ 0.196,
    // the bound, was reported with exit 0).
    prune(
        &mut comps,
        &|&(f, s)| {
            let wmax = 0.2 * tau * f;
            s < 0.99 * wmax && s > -0.0199 * wmax
        },
        "no lightly damped mode in the decay: every fit ran to its damping bound",
    )?;
    // A mode ERA found must be one the fit finds too: the same frequency within 0.5 % and a
    // damping within a factor of 2 (a noise cluster fits to something else).
    if !found.is_empty() {
        prune(
            &mut comps,
            &|&(f, s)| {
                let z = s / s.hypot(tau * f);
                found.iter().any(|m| {
                    (f / m.frequency_hz - 1.0).abs() < 5e-3
                        && z > 0.5 * m.damping_ratio
                        && z < 2.0 * m.damping_ratio
                })
            },
            "the decay fit agrees with none of the modes ERA found: not a free decay",
        )?;
    }
    let mut order: Vec<usize> = (0..comps.len()).collect();
    order.sort_by(|&a, &b| comps[a].0.total_cmp(&comps[b].0));
    if comps[order[0]].0 * window_s < 5.0 {
        return Err(numerical(format!(
            "the decay window of {window_s:.1} s holds {:.1} cycles of the lowest mode ({:.2} Hz); \
             identification needs at least 5: record a longer decay",
            comps[order[0]].0 * window_s,
            comps[order[0]].0
        )));
    }
    let (ca, ra) = ls_fit(tw, aw, &comps);
    let (cp, _) = ls_fit(tw, pw, &comps);
    let r2 = 1.0 - ra / variance(aw).max(1e-300);
    let out = order
        .iter()
        .enumerate()
        .map(|(rank, &i)| {
            let (f, s) = comps[i];
            // The parameter index of fᵢ (every component has f and σ here).
            let (fi, si) = (2 * i, 2 * i + 1);
            let cis = cov.as_ref().map(|c| {
                let w = tau * f;
                let r3 = (s * s + w * w).powf(1.5);
                let z = s / (s * s + w * w).sqrt();
                // ζ = σ/√(σ²+ω²): its gradient in (f, σ).
                let (gf, gs) = (-s * w * tau / r3, w * w / r3);
                let vz =
                    gf * gf * c[(fi, fi)] + 2.0 * gf * gs * c[(fi, si)] + gs * gs * c[(si, si)];
                let (hf, hz) = (
                    1.96 * c[(fi, fi)].max(0.0).sqrt(),
                    1.96 * vz.max(0.0).sqrt(),
                );
                ([f - hf, f + hf], [(z - hz).max(0.0), z + hz])
            });
            let era = era
                .as_ref()
                .and_then(|e| {
                    e.modes
                        .iter()
                        .filter(|m| (m.frequency_hz / f - 1.0).abs() < 0.05)
                        .min_by(|a, b| {
                            (a.frequency_hz - f)
                                .abs()
                                .total_cmp(&(b.frequency_hz - f).abs())
                        })
                })
                .cloned();
            mode_from_fit(
                rank + 1,
                (f, s),
                (cis.map(|c| c.0), cis.map(|c| c.1)),
                [ca[2 * i], ca[2 * i + 1], cp[2 * i], cp[2 * i + 1]],
                "decay",
                r2,
                era,
                true,
            )
        })
        .collect();
    Ok((out, era.map(|e| e.diagram)))
}

/// Samples piled at a channel's extreme: a clipped record (the A/D's rails, the amplifier's
/// limit). A sine's quantised peak holds about 2.4× the samples of the code below it (the
/// arcsine density), a Gaussian's only a few: a clipped channel holds more than 0.1 % of its
/// samples at the extreme and over 8× the code below.
fn refuse_clipped(acc: &[f64], pzt: &[f64]) -> Result<(), TwinError> {
    for (name, x) in [("accelerometer", acc), ("PZT sensor", pzt)] {
        let peak = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let mut top: Vec<f64> = x
            .iter()
            .map(|v| v.abs())
            .filter(|v| *v >= 0.9 * peak)
            .collect();
        top.sort_by(f64::total_cmp);
        top.dedup();
        let q = top
            .windows(2)
            .map(|w| w[1] - w[0])
            .filter(|d| *d > 1e-12 * peak)
            .fold(f64::INFINITY, f64::min);
        let q = if q.is_finite() { q } else { 1e-9 * peak };
        let at_peak = x.iter().filter(|v| v.abs() >= peak - 0.5 * q).count();
        let below = x
            .iter()
            .filter(|v| v.abs() >= peak - 1.5 * q && v.abs() < peak - 0.5 * q)
            .count();
        if at_peak > (x.len() / 1000).max(10) && at_peak > 8 * below.max(1) {
            return Err(numerical(format!(
                "the {name} channel is clipped: {at_peak} samples ({:.2} %) sit at its extreme \
                 {peak:.4} V; a clipped record is not the beam's response (lower the excitation or \
                 the gain)",
                100.0 * at_peak as f64 / x.len() as f64
            )));
        }
    }
    Ok(())
}

/// A stationary record (random or chirp drive, or ambient): covariance SSI on both channels.
fn identify_stationary(
    acc: &[f64],
    pzt: &[f64],
    dt: f64,
) -> Result<(Vec<ModeIdentification>, Diagram), TwinError> {
    let record_s = acc.len() as f64 * dt;
    refuse_clipped(acc, pzt)?;
    let r = ssi_cov_resampled(&[acc, pzt], dt, &SubspaceOptions::default())?;
    if r.modes.is_empty() {
        return Err(numerical(format!(
            "no mode is stable in the stabilisation diagram of the {record_s:.0} s record \
             (orders {}–{}): too short or too noisy",
            r.diagram.orders.first().copied().unwrap_or(0),
            r.diagram.orders.last().copied().unwrap_or(0)
        )));
    }
    let lowest = r.modes[0].frequency_hz;
    if lowest * record_s < 50.0 {
        return Err(numerical(format!(
            "the {record_s:.1} s record holds {:.0} cycles of its lowest mode ({lowest:.2} Hz); a \
             stationary record needs at least 50 for its damping",
            lowest * record_s
        )));
    }
    let modes = r
        .modes
        .iter()
        .enumerate()
        .map(|(i, m)| {
            let sh = m.shape_complex();
            let (a, p) = (sh[0], sh.get(1).copied().unwrap_or(sh[0]));
            let phase = wrap_deg((a.arg() - p.arg()).to_degrees());
            ModeIdentification {
                mode: i + 1,
                frequency_hz: m.frequency_hz,
                frequency_hz_ci: m.frequency_hz_ci,
                damping_ratio: Some(m.damping_ratio),
                damping_ratio_ci: m.damping_ratio_ci,
                phase_lag_deg: phase,
                phase_time_ms: phase / 360.0 * 1000.0 / m.frequency_hz,
                accel_amplitude_v: a.norm(),
                pzt_amplitude_v: p.norm(),
                source: "ssi-cov".into(),
                fit_r2: m.quality(),
                era: Some(m.clone()),
            }
        })
        .collect();
    Ok((modes, r.diagram))
}

fn rank(source: &str) -> u8 {
    match source {
        "persistent" => 2,
        "decay" => 1,
        _ => 0,
    }
}

/// Combine several logs' results (persistent excitation wins per mode) and add Eq. 51.
pub fn combine(results: Vec<ModeIdentification>) -> Identification {
    let mut modes: Vec<ModeIdentification> = Vec::new();
    for r in results {
        match modes.iter_mut().find(|m| m.mode == r.mode) {
            Some(m) => {
                let better = rank(&r.source) > rank(&m.source);
                // Damping from a decay beats a half-power estimate.
                let decay = |x: &ModeIdentification| x.source == "decay";
                let (keep, other) = if decay(m) || !decay(&r) {
                    (&*m, &r)
                } else {
                    (&r, &*m)
                };
                let (damping, damping_ci, era) = if keep.damping_ratio.is_some() {
                    (keep.damping_ratio, keep.damping_ratio_ci, keep.era.clone())
                } else {
                    (
                        other.damping_ratio,
                        other.damping_ratio_ci,
                        other.era.clone(),
                    )
                };
                let era = era
                    .or_else(|| keep.era.clone())
                    .or_else(|| other.era.clone());
                if better {
                    *m = r;
                }
                m.damping_ratio = damping;
                m.damping_ratio_ci = damping_ci;
                m.era = era;
            }
            None => modes.push(r),
        }
    }
    modes.sort_by_key(|m| m.mode);
    let m1 = modes.iter().find(|m| m.mode == 1);
    let m2 = modes.iter().find(|m| m.mode == 2);
    let (delta_phi1_deg, compensation_ms) = match (m1, m2) {
        (Some(a), Some(b)) if a.phase_time_ms != 0.0 => (
            Some((a.phase_time_ms - b.phase_time_ms) / a.phase_time_ms * a.phase_lag_deg),
            Some(b.phase_time_ms.abs()),
        ),
        (_, Some(b)) => (None, Some(b.phase_time_ms.abs())),
        _ => (None, None),
    };
    Identification {
        modes,
        delta_phi1_deg,
        compensation_ms,
        excitation_detected: String::new(),
        stabilisation: Vec::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hw::log::{DaqSample, RunMeta};

    fn log_of(excitation: &str, f: impl Fn(f64) -> (f64, f64)) -> RunLog {
        let samples = (0..10_000)
            .map(|k| {
                let t = k as f64 * 0.002;
                let (a, p) = f(t);
                DaqSample {
                    t_s: t,
                    accel_v: a,
                    pzt_sensor_v: p,
                    tip_accel_mps2: None,
                    tip_deflection_m: None,
                    dac_held_v: None,
                    device_seq: None,
                }
            })
            .collect();
        RunLog {
            meta: Some(RunMeta {
                beamtwin_version: "t".into(),
                backend: "synthetic".into(),
                law: "open-loop".into(),
                excitation: excitation.into(),
                sample_period_s: 0.002,
                seed: 0,
                rig_toml: String::new(),
                controller_toml: String::new(),
            }),
            samples,
            ..RunLog::default()
        }
    }

    #[test]
    fn closed_form_two_mode_decay_gives_back_its_frequencies_dampings_and_lags() {
        let tau = 2.0 * std::f64::consts::PI;
        let (f1, z1, p1) = (2.5, 0.0052, -53.28f64.to_radians());
        let (f2, z2, p2) = (16.41, 0.005, -170.2f64.to_radians());
        let s1 = z1 * tau * f1 / (1.0 - z1 * z1).sqrt();
        let s2 = z2 * tau * f2 / (1.0 - z2 * z2).sqrt();
        let log = log_of("tap:0.01", |t| {
            let e1 = 8.0 * (-s1 * t).exp();
            let e2 = 3.0 * (-s2 * t).exp();
            let pzt = e1 * (tau * f1 * t).sin() + e2 * (tau * f2 * t).sin();
            let acc = e1 * (tau * f1 * t + p1).sin() + e2 * (tau * f2 * t + p2).sin();
            (acc, pzt)
        });
        let id = combine(identify_log(&log, 8.0).unwrap().modes);
        let (m1, m2) = (&id.modes[0], &id.modes[1]);
        assert!((m1.frequency_hz - f1).abs() < 1e-3, "{}", m1.frequency_hz);
        assert!((m2.frequency_hz - f2).abs() < 1e-3, "{}", m2.frequency_hz);
        assert!((m1.damping_ratio.unwrap() / z1 - 1.0).abs() < 0.02);
        assert!((m2.damping_ratio.unwrap() / z2 - 1.0).abs() < 0.02);
        assert!(
            (m1.phase_lag_deg + 53.28).abs() < 0.1,
            "{}",
            m1.phase_lag_deg
        );
        assert!(
            (m2.phase_lag_deg + 170.2).abs() < 0.1,
            "{}",
            m2.phase_lag_deg
        );
        // Eqs. 49–51 with the paper's numbers.
        assert!((m1.phase_time_ms + 59.2).abs() < 0.1);
        assert!((m2.phase_time_ms + 28.81).abs() < 0.1);
        assert!((id.delta_phi1_deg.unwrap() + 27.36).abs() < 0.2);
    }

    #[test]
    fn persistent_sine_lag_is_read_at_the_driven_frequency() {
        let tau = 2.0 * std::f64::consts::PI;
        let log = log_of("sine:16.41:1", |t| {
            (
                7.0 * (tau * 16.41 * t - 170.2f64.to_radians()).sin(),
                7.0 * (tau * 16.41 * t).sin(),
            )
        });
        let id = identify_log(&log, 8.0).unwrap().modes;
        assert_eq!(id.len(), 1);
        assert_eq!(id[0].source, "persistent");
        assert!((id[0].phase_lag_deg + 170.2).abs() < 0.05);
        assert!((id[0].accel_amplitude_v - 7.0).abs() < 0.01);
    }

    /// A log of `accel(t)` at 2 ms with an unknown excitation and no drive; the PZT channel
    /// reads half the accelerometer 3 ms earlier.
    fn record(seconds: f64, accel: impl Fn(f64) -> f64) -> RunLog {
        let mut log = RunLog::default();
        let n = (seconds / 0.002) as usize;
        for k in 0..n {
            let t = k as f64 * 0.002;
            log.samples.push(hw::log::DaqSample {
                t_s: t,
                accel_v: accel(t),
                pzt_sensor_v: 0.5 * accel(t - 0.003),
                tip_accel_mps2: None,
                tip_deflection_m: None,
                dac_held_v: None,
                device_seq: None,
            });
        }
        log
    }

    #[test]
    fn a_record_is_classified_as_decay_sine_broadband_or_quiet() {
        use std::f64::consts::PI;
        // The paper beam's mode 1 tapped and left for 10 s (ζ 0.0052): a decay.
        let decay = record(10.0, |t| {
            (-0.0052 * 2.0 * PI * 2.5 * t).exp() * (2.0 * PI * 2.5 * t).sin()
        });
        assert_eq!(detect_excitation(&decay).kind, "decay");
        let sine = record(10.0, |t| (2.0 * PI * 16.41 * t).sin());
        assert_eq!(detect_excitation(&sine).kind, "sine");
        // Forty incommensurate tones with scattered phases: a band, steady.
        let band = record(20.0, |t| {
            (1..=40)
                .map(|k| (2.0 * PI * (0.9 * k as f64 + 0.37) * t + (k * k) as f64).sin())
                .sum::<f64>()
                / 6.0
        });
        let d = detect_excitation(&band);
        assert_eq!(d.kind, "broadband", "{}", d.describe());
        assert!(!d.drive_present);
        assert_eq!(detect_excitation(&record(10.0, |_| 0.001)).kind, "quiet");
        // A broadband record goes to covariance SSI; forty steady tones are no structure's
        // response, and nothing in them is a stable, decaying mode.
        let e = identify_log(&band, 6.4).unwrap_err().to_string();
        assert!(
            e.contains("SSI-cov") || e.contains("stabilisation diagram"),
            "{e}"
        );
        let e = identify_log(&record(10.0, |_| 0.001), 6.4)
            .unwrap_err()
            .to_string();
        assert!(e.contains("constant"), "{e}");
    }

    #[test]
    fn every_decaying_mode_is_found_whatever_the_split_and_a_persistent_tone_is_not_a_mode() {
        use std::f64::consts::PI;
        // #17: with --split-hz above both modes, "mode 2" was noise at a fit bound, exit 0.
        // Now ERA finds the modes; the amplitude-modulated 97 Hz tone does not decay.
        let mut log = record(12.0, |t| {
            let d = |f: f64, z: f64| (-z * 2.0 * PI * f * t).exp() * (2.0 * PI * f * t).sin();
            d(2.5, 0.005)
                + 0.3 * d(16.41, 0.005)
                + 1e-3 * (2.0 * PI * 97.0 * t).sin() * (1.0 + (t * 37.0).sin())
        });
        log.meta = None;
        for split in [6.4, 30.0] {
            let id = identify_log(&log, split).unwrap();
            let f: Vec<f64> = id.modes.iter().map(|m| m.frequency_hz).collect();
            assert_eq!(f.len(), 2, "{f:?}");
            assert!(
                (f[0] / 2.5 - 1.0).abs() < 1e-4 && (f[1] / 16.41 - 1.0).abs() < 1e-4,
                "{f:?}"
            );
            for m in &id.modes {
                let z = m.damping_ratio.unwrap();
                let [lo, hi] = m.damping_ratio_ci.unwrap();
                assert!(
                    (z / 0.005 - 1.0).abs() < 0.01 && lo < z && z < hi,
                    "{z}: {lo}..{hi}"
                );
            }
            assert_eq!(id.diagram.unwrap().method, "ERA");
        }
    }
}
