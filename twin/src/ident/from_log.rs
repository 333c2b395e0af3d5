//! Identification from run logs, the paper's way (§4.2): modal frequencies from the
//! accelerometer spectrum, damping from the decay, and the phase lag between the PZT sensor and
//! the accelerometer per mode from a fit of the Lissajous curves' parametric form
//! (Eqs. 47–48), then the phase-shift times (Eqs. 49–51).
//!
//! The fit: both channels are modelled as sums of damped sinusoids,
//! y(t) = Σᵢ e^{−σᵢt}(aᵢ sin ωᵢt + bᵢ cos ωᵢt), whose per-mode phases atan2(bᵢ, aᵢ) are what
//! Eqs. 47–48 parametrise. (ωᵢ, σᵢ) are refined on the accelerometer channel by variable
//! projection (coordinate-wise golden-section search, the linear coefficients solved by least
//! squares at each trial); the PZT channel is then fitted with the same (ωᵢ, σᵢ). The lag
//! φᵢ = phase(accelerometer) − phase(PZT), as a lag in (−360°, 0°].
//!
//! A tap or release log (free decay) gives f, ζ and φ for every mode in it, and beside the fit an
//! independent ERA estimate of f and ζ with its stabilisation quality ([`crate::ident::sysid::era`]); a
//! persistent-sine log (`sine:F`) gives f = F and φ at F over its last 3 s; a chirp or random log
//! gives f at the peaks of the H1 estimate from the actuator drive to the accelerometer, ζ from
//! the half-power bandwidth and φ from the PZT→accelerometer cross spectrum. Several logs
//! combine: per mode a persistent-sine result wins over a decay result, which wins over a
//! broadband (H1) one, as in the paper; damping comes from a decay whenever one was given.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use hw::log::RunLog;

use crate::error::TwinError;
use crate::ident::fit::spectral_peak;
use crate::ident::sysid::{era, h1, welch, EraMode, EraOptions, Frf};

/// One identified mode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModeIdentification {
    /// 1 or 2.
    pub mode: usize,
    /// Frequency.
    pub frequency_hz: f64,
    /// Damping ratio (free-decay logs only).
    pub damping_ratio: Option<f64>,
    /// Phase of the accelerometer relative to the PZT sensor (Eqs. 47–48).
    pub phase_lag_deg: f64,
    /// Δtᵢ = φᵢ/360° · 1000/fᵢ (Eqs. 49–50), in ms.
    pub phase_time_ms: f64,
    /// Fitted accelerometer amplitude at the window start.
    pub accel_amplitude_v: f64,
    /// Fitted PZT amplitude at the window start.
    pub pzt_amplitude_v: f64,
    /// `decay`, `persistent` or `frf`.
    pub source: String,
    /// Fraction of the accelerometer window's variance the fit explains.
    pub fit_r2: f64,
    /// The ERA estimate of the same mode (decay logs), with its stabilisation quality.
    #[serde(default)]
    pub era: Option<EraMode>,
}

impl ModeIdentification {
    /// Damping from ERA when its stabilisation check passed, otherwise the fit's.
    pub fn best_damping_ratio(&self) -> Option<f64> {
        match &self.era {
            Some(e) if e.is_stable() => Some(e.damping_ratio),
            _ => self.damping_ratio,
        }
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
/// a sine puts over 80 % of its power within ±0.5 Hz of its peak.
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
    let kind = if envelope_ratio < 0.6 {
        "decay"
    } else if spectral_concentration > 0.8 {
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

fn numerical(message: impl Into<String>) -> TwinError {
    TwinError::Numerical {
        what: "log identification",
        message: message.into(),
    }
}

/// Linear least squares of y on damped sinusoids with the given (f, σ); returns the
/// coefficients [a₁, b₁, a₂, b₂, …] and the residual sum of squares.
fn ls_fit(t: &[f64], y: &[f64], comps: &[(f64, f64)]) -> (Vec<f64>, f64) {
    let n = t.len();
    let m = 2 * comps.len();
    let tau = 2.0 * std::f64::consts::PI;
    let t0 = t.first().copied().unwrap_or(0.0);
    let x = DMatrix::from_fn(n, m, |r, c| {
        let (f, s) = comps[c / 2];
        let tt = t[r] - t0;
        let e = (-s * tt).exp();
        if c % 2 == 0 {
            e * (tau * f * tt).sin()
        } else {
            e * (tau * f * tt).cos()
        }
    });
    let yv = DVector::from_column_slice(y);
    let xtx = x.transpose() * &x;
    let xty = x.transpose() * &yv;
    let coef = xtx.lu().solve(&xty).unwrap_or_else(|| DVector::zeros(m));
    let r = &yv - &x * &coef;
    (coef.iter().copied().collect(), r.norm_squared())
}

fn golden(mut lo: f64, mut hi: f64, f: impl Fn(f64) -> f64) -> f64 {
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let (mut a, mut b) = (hi - g * (hi - lo), lo + g * (hi - lo));
    let (mut fa, mut fb) = (f(a), f(b));
    for _ in 0..40 {
        if fa < fb {
            hi = b;
            b = a;
            fb = fa;
            a = hi - g * (hi - lo);
            fa = f(a);
        } else {
            lo = a;
            a = b;
            fa = fb;
            b = lo + g * (hi - lo);
            fb = f(b);
        }
    }
    0.5 * (lo + hi)
}

/// Refine each component's (f, σ) to minimise the fit residual (variable projection).
/// `free_sigma[i] = false` keeps σᵢ = 0 (a steady sine).
fn refine(t: &[f64], y: &[f64], comps: &mut [(f64, f64)], free_sigma: &[bool]) {
    let span = t.last().copied().unwrap_or(1.0) - t.first().copied().unwrap_or(0.0);
    let df = 1.0 / span.max(1e-3);
    for _round in 0..3 {
        for i in 0..comps.len() {
            let f0 = comps[i].0;
            let best_f = golden(f0 - df, f0 + df, |f| {
                let mut c = comps.to_vec();
                c[i].0 = f;
                ls_fit(t, y, &c).1
            });
            comps[i].0 = best_f;
            if free_sigma[i] {
                let wmax = 0.2 * 2.0 * std::f64::consts::PI * comps[i].0;
                let best_s = golden(-0.02 * wmax, wmax, |s| {
                    let mut c = comps.to_vec();
                    c[i].1 = s;
                    ls_fit(t, y, &c).1
                });
                comps[i].1 = best_s;
            }
        }
    }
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

/// Identify one log. `split_hz` separates mode 1's band from mode 2's.
pub fn identify_log(log: &RunLog, split_hz: f64) -> Result<Vec<ModeIdentification>, TwinError> {
    let dt = log
        .sample_period_s()
        .ok_or_else(|| numerical("the log holds fewer than two samples"))?;
    let n = log.samples.len();
    if n < 500 {
        return Err(numerical(format!(
            "the log holds {n} samples; identification needs at least 1 s"
        )));
    }
    let t: Vec<f64> = log.samples.iter().map(|s| s.t_s).collect();
    let acc: Vec<f64> = log.samples.iter().map(|s| s.accel_v).collect();
    let pzt: Vec<f64> = log.samples.iter().map(|s| s.pzt_sensor_v).collect();
    let excitation = log
        .meta
        .as_ref()
        .map(|m| m.excitation.clone())
        .unwrap_or_default();
    let nyq = 0.5 / dt;
    let sine_hz = excitation
        .strip_prefix("sine:")
        .and_then(|r| r.split(':').next())
        .and_then(|f| f.parse::<f64>().ok());

    if excitation.starts_with("chirp") || excitation.starts_with("random") {
        return identify_broadband(log, &acc, &pzt, dt, split_hz);
    }
    // A log that does not say how it was excited (an import without --excitation, `none`):
    // look at the record, and apply only a method that fits it.
    let labelled = ["tap", "release", "sine:"]
        .iter()
        .any(|k| excitation.starts_with(k));
    let mut sine_hz = sine_hz;
    if !labelled {
        let d = detect_excitation(log);
        match d.kind.as_str() {
            "decay" => {}
            "broadband" if d.drive_present => {
                return identify_broadband(log, &acc, &pzt, dt, split_hz)
            }
            "sine" => {
                let start = n.saturating_sub((3.0 / dt) as usize);
                sine_hz = Some(spectral_peak(&acc[start..], dt, 0.3, 0.9 * nyq)?.frequency_hz);
            }
            _ => {
                return Err(numerical(format!(
                    "the log's excitation is `{}` and the record looks {}: not a free decay, and a \
                     broadband record needs the actuator drive (output-only identification is not \
                     available yet). Give `import` the drive column and --excitation random, or \
                     --excitation tap for a decay",
                    if excitation.is_empty() { "unknown" } else { &excitation },
                    d.describe()
                )))
            }
        }
    }
    let (start, comps, free, persistent): (usize, Vec<(f64, f64)>, Vec<bool>, bool) =
        if let Some(fd) = sine_hz {
            // Persistent excitation: the last 3 s (the paper's record length), steady state.
            let start = n.saturating_sub((3.0 / dt) as usize);
            let mut comps = vec![(fd, 0.0)];
            let mut free = vec![false];
            let other = if fd > split_hz {
                spectral_peak(&acc[start..], dt, 0.3, split_hz).ok()
            } else {
                spectral_peak(&acc[start..], dt, split_hz, 0.9 * nyq).ok()
            };
            if let Some(o) = other {
                comps.push((o.frequency_hz, 0.0));
                free.push(false);
            }
            (start, comps, free, true)
        } else {
            // Free decay: skip the tap and any clipping, then 0.5 s for the higher modes.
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
            let w = &acc[start..end];
            let m1 = spectral_peak(w, dt, 0.3, split_hz)?;
            let m2 = spectral_peak(w, dt, split_hz, 0.9 * nyq)?;
            let comps = vec![(m1.frequency_hz, 0.05), (m2.frequency_hz, 0.5)];
            (start, comps, vec![true, true], false)
        };
    let end = if persistent {
        n
    } else {
        n.min(start + (30.0 / dt) as usize)
    };
    let (tw, aw, pw) = (&t[start..end], &acc[start..end], &pzt[start..end]);
    let mut comps = comps;
    refine(tw, aw, &mut comps, &free);
    // A damping that ran to the search's bound is not a mode (#17: `--split-hz 30` reported a
    // "mode 2" at 100 Hz with ζ 0.196, the bound, and exit 0).
    for (i, &(f, sigma)) in comps.iter().enumerate() {
        let wmax = 0.2 * 2.0 * std::f64::consts::PI * f;
        if free[i] && (sigma >= 0.99 * wmax || sigma <= -0.0199 * wmax) {
            let band = if f < split_hz {
                format!("below --split-hz {split_hz}")
            } else {
                format!("above --split-hz {split_hz}")
            };
            return Err(numerical(format!(
                "no lightly damped mode {band}: the fit at {f:.2} Hz ran to its damping bound \
                 (ζ {:.3}); put --split-hz between the two lowest modes (found near {:.2} and {:.2} Hz)",
                sigma / sigma.hypot(2.0 * std::f64::consts::PI * f),
                comps[0].0,
                comps.get(1).map_or(f64::NAN, |c| c.0),
            )));
        }
    }
    let (ca, ra) = ls_fit(tw, aw, &comps);
    let (cp, _) = ls_fit(tw, pw, &comps);
    let r2 = 1.0 - ra / variance(aw).max(1e-300);
    let era_result = if persistent {
        None
    } else {
        let o = EraOptions {
            f_min_hz: 0.3,
            f_max_hz: (0.4 * nyq).min(40.0),
            ..EraOptions::default()
        };
        era(&[aw, pw], dt, &o).ok()
    };
    let tau = 2.0 * std::f64::consts::PI;
    let mut out = Vec::new();
    for (i, &(f, s)) in comps.iter().enumerate() {
        // In a persistent run only the driven frequency is a measurement.
        if persistent && i > 0 {
            continue;
        }
        let (a1, b1, a2, b2) = (ca[2 * i], ca[2 * i + 1], cp[2 * i], cp[2 * i + 1]);
        let phase = wrap_deg((b1.atan2(a1) - b2.atan2(a2)).to_degrees());
        let mode = if f < split_hz { 1 } else { 2 };
        let wd = tau * f;
        out.push(ModeIdentification {
            mode,
            frequency_hz: f,
            damping_ratio: (!persistent).then(|| s / (s * s + wd * wd).sqrt()),
            phase_lag_deg: phase,
            phase_time_ms: phase / 360.0 * 1000.0 / f,
            accel_amplitude_v: a1.hypot(b1),
            pzt_amplitude_v: a2.hypot(b2),
            source: if persistent { "persistent" } else { "decay" }.into(),
            fit_r2: r2,
            era: era_result.as_ref().and_then(|e| e.near(f, 0.05)).copied(),
        });
    }
    Ok(out)
}

/// Chirp or random drive: modes at the peaks of |H1| (drive → accelerometer) in each band, ζ
/// from the half-power bandwidth, φ from the phase of the PZT → accelerometer cross spectrum.
fn identify_broadband(
    log: &RunLog,
    acc: &[f64],
    pzt: &[f64],
    dt: f64,
    split_hz: f64,
) -> Result<Vec<ModeIdentification>, TwinError> {
    let frf = drive_frf(log).ok_or_else(|| {
        numerical("a chirp or random log needs the actuator drive in /daq/command")
    })?;
    let cross = welch(pzt, acc, dt, segment_len(dt))?;
    let nyq = 0.5 / dt;
    let mut out = Vec::new();
    for (mode, lo, hi) in [(1, 0.3, split_hz), (2, split_hz, (0.9 * nyq).min(45.0))] {
        let band: Vec<usize> = (1..frf.h.len())
            .filter(|&k| frf.frequency_hz[k] >= lo && frf.frequency_hz[k] < hi)
            .collect();
        let Some(&kp) = band
            .iter()
            .max_by(|&&a, &&b| frf.h[a].norm().total_cmp(&frf.h[b].norm()))
        else {
            continue;
        };
        let mag = |k: usize| frf.h[k].norm();
        // Peak frequency by a parabola through log |H| at the peak bin and its neighbours.
        let df = frf.frequency_hz[1] - frf.frequency_hz[0];
        let (a, b, c) = (
            mag(kp.saturating_sub(1)).ln(),
            mag(kp).ln(),
            mag((kp + 1).min(frf.h.len() - 1)).ln(),
        );
        let den = a - 2.0 * b + c;
        let delta = if den < 0.0 {
            (0.5 * (a - c) / den).clamp(-0.5, 0.5)
        } else {
            0.0
        };
        let fp = frf.frequency_hz[kp] + delta * df;
        // Half-power points by linear interpolation of |H|.
        let half = mag(kp) / 2f64.sqrt();
        let cross_at = |range: &mut dyn Iterator<Item = usize>| -> Option<f64> {
            let mut prev = kp;
            for k in range {
                if mag(k) < half {
                    let (f0, f1) = (frf.frequency_hz[prev], frf.frequency_hz[k]);
                    let (m0, m1) = (mag(prev), mag(k));
                    return Some(f0 + (half - m0) * (f1 - f0) / (m1 - m0));
                }
                prev = k;
            }
            None
        };
        let lo_f = cross_at(&mut (0..kp).rev());
        let hi_f = cross_at(&mut (kp + 1..frf.h.len()));
        // A bandwidth narrower than three bins is not resolved: no damping then.
        let damping = match (lo_f, hi_f) {
            (Some(l), Some(h)) if h - l > 3.0 * df => Some((h - l) / (2.0 * fp)),
            _ => None,
        };
        let phase = wrap_deg(cross.gxy[kp].arg().to_degrees());
        out.push(ModeIdentification {
            mode,
            frequency_hz: fp,
            damping_ratio: damping,
            phase_lag_deg: phase,
            phase_time_ms: phase / 360.0 * 1000.0 / fp,
            accel_amplitude_v: mag(kp),
            pzt_amplitude_v: (cross.gxx[kp] / frf.gxx[kp].max(1e-300)).sqrt(),
            source: "frf".into(),
            fit_r2: frf.coherence[kp],
            era: None,
        });
    }
    if out.is_empty() {
        return Err(numerical("no H1 peak in either band"));
    }
    Ok(out)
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
                let (damping, era) = if decay(m) || !decay(&r) {
                    (m.damping_ratio.or(r.damping_ratio), m.era.or(r.era))
                } else {
                    (r.damping_ratio.or(m.damping_ratio), r.era.or(m.era))
                };
                if better {
                    *m = r;
                }
                m.damping_ratio = damping;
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
        let id = combine(identify_log(&log, 8.0).unwrap());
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
        let id = identify_log(&log, 8.0).unwrap();
        assert_eq!(id.len(), 1);
        assert_eq!(id[0].source, "persistent");
        assert!((id[0].phase_lag_deg + 170.2).abs() < 0.05);
        assert!((id[0].accel_amplitude_v - 7.0).abs() < 0.01);
    }

    /// A log of `accel(t)` at 2 ms with an unknown excitation and no drive.
    fn record(seconds: f64, accel: impl Fn(f64) -> f64) -> RunLog {
        let mut log = RunLog::default();
        let n = (seconds / 0.002) as usize;
        for k in 0..n {
            let t = k as f64 * 0.002;
            log.samples.push(hw::log::DaqSample {
                t_s: t,
                accel_v: accel(t),
                pzt_sensor_v: 0.0,
                tip_accel_mps2: None,
                tip_deflection_m: None,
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
        // Without a drive, a broadband record is refused, saying what it looks like.
        let e = identify_log(&band, 6.4).unwrap_err().to_string();
        assert!(e.contains("looks broadband"), "{e}");
    }

    #[test]
    fn a_fit_that_runs_to_its_damping_bound_is_refused_not_reported() {
        use std::f64::consts::PI;
        // #17: with --split-hz above both modes, "mode 2" was noise at a fit bound, exit 0.
        let mut log = record(12.0, |t| {
            let d = |f: f64, z: f64| (-z * 2.0 * PI * f * t).exp() * (2.0 * PI * f * t).sin();
            d(2.5, 0.005)
                + 0.3 * d(16.41, 0.005)
                + 1e-3 * (2.0 * PI * 97.0 * t).sin() * (1.0 + (t * 37.0).sin())
        });
        log.meta = None;
        let ok = identify_log(&log, 6.4).unwrap();
        assert_eq!(ok.len(), 2);
        let e = identify_log(&log, 30.0).unwrap_err().to_string();
        assert!(
            e.contains("damping bound") && e.contains("--split-hz"),
            "{e}"
        );
    }
}
