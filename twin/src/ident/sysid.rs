//! System identification shared by `identify`, `compare` and `calibrate`:
//!
//! - [`era`]: the Eigensystem Realization Algorithm (Juang & Pappa 1985) on free-decay or impulse
//!   data, one or more output channels, with a stabilisation sweep over model orders: every mode
//!   comes with the fraction of lower orders in which it reappears (within 0.5 % in frequency and
//!   10 % in damping) as its quality indicator;
//! - [`welch`] / [`h1`]: Welch-averaged auto and cross spectra (Hann window, 50 % overlap) and the
//!   H1 frequency-response estimate Gxy/Gxx with its coherence, for sine, chirp and random runs;
//! - [`estimate_delay`]: the time offset between two records from the peak of their FFT
//!   cross-correlation, refined below one sample by a parabola through the peak.
//!
//! ```
//! use twin::ident::sysid::{era, EraOptions};
//! let dt = 0.002;
//! let y: Vec<f64> = (0..5000)
//!     .map(|k| {
//!         let t = k as f64 * dt;
//!         (-0.08 * t).exp() * (2.0 * std::f64::consts::PI * 2.5 * t).sin()
//!     })
//!     .collect();
//! let r = era(&[&y], dt, &EraOptions::default()).unwrap();
//! let m = r.stable_modes().next().unwrap();
//! assert!((m.frequency_hz - 2.5).abs() < 1e-3);
//! ```

use nalgebra::DMatrix;
use rustfft::{num_complex::Complex, FftPlanner};
use serde::{Deserialize, Serialize};

use crate::error::TwinError;
use crate::ident::fit::decimate;

fn numerical(what: &'static str, message: impl Into<String>) -> TwinError {
    TwinError::Numerical {
        what,
        message: message.into(),
    }
}

/// ERA settings.
#[derive(Debug, Clone, PartialEq)]
pub struct EraOptions {
    /// Lowest model order of the stabilisation sweep (even).
    pub min_order: usize,
    /// Highest model order (even); the reported poles are this order's.
    pub max_order: usize,
    /// Band of interest: poles outside it are dropped.
    pub f_min_hz: f64,
    /// Upper edge of the band; the data are decimated to about 5× this rate.
    pub f_max_hz: f64,
    /// Hankel columns at most (after decimation).
    pub max_columns: usize,
    /// Relative frequency tolerance of the stability check.
    pub frequency_tolerance: f64,
    /// Relative damping tolerance of the stability check.
    pub damping_tolerance: f64,
}

impl Default for EraOptions {
    fn default() -> Self {
        EraOptions {
            min_order: 4,
            max_order: 24,
            f_min_hz: 0.5,
            f_max_hz: 40.0,
            max_columns: 4000,
            frequency_tolerance: 0.005,
            damping_tolerance: 0.10,
        }
    }
}

/// One ERA mode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EraMode {
    /// Damped frequency Im(s)/2π.
    pub frequency_hz: f64,
    /// Damping ratio −Re(s)/|s|.
    pub damping_ratio: f64,
    /// Fraction of the sweep's lower orders in which this mode reappears (1 = in all).
    pub quality: f64,
    /// Orders (below the highest) in which it reappears.
    pub stable_orders: usize,
    /// Orders of the sweep below the highest.
    pub orders_tested: usize,
}

impl EraMode {
    /// A mode that reappears in at least half of the lower orders.
    pub fn is_stable(&self) -> bool {
        self.quality >= 0.5
    }
}

/// What [`era`] found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EraResult {
    /// Physical poles of the highest usable order in the band, by frequency.
    pub modes: Vec<EraMode>,
    /// The order the modes come from (the sweep's highest).
    pub order: usize,
    /// Leading Hankel singular values, normalised by the first.
    pub singular_values: Vec<f64>,
    /// Decimation factor applied before the Hankel matrix was built.
    pub decimation: usize,
}

impl EraResult {
    /// The modes that pass the stabilisation check.
    pub fn stable_modes(&self) -> impl Iterator<Item = &EraMode> {
        self.modes.iter().filter(|m| m.is_stable())
    }

    /// The stable mode nearest `f_hz` within `rel` (relative).
    pub fn near(&self, f_hz: f64, rel: f64) -> Option<&EraMode> {
        self.stable_modes()
            .filter(|m| (m.frequency_hz / f_hz - 1.0).abs() < rel)
            .min_by(|a, b| {
                (a.frequency_hz - f_hz)
                    .abs()
                    .total_cmp(&(b.frequency_hz - f_hz).abs())
            })
    }
}

/// Poles (f, ζ) of the n-th order realisation.
fn poles(m: &DMatrix<f64>, sv: &[f64], n: usize, dt: f64, o: &EraOptions) -> Vec<(f64, f64)> {
    // Singular values are floored at 1e-12 of the largest: for exactly low-order (noise-free)
    // data the orders above its rank then only add decoupled spurious poles, and the true ones
    // stay put — so the stabilisation sweep works on synthetic data too.
    let floor = 1e-12 * sv[0];
    let w: Vec<f64> = sv[..n].iter().map(|s| 1.0 / s.max(floor).sqrt()).collect();
    let a = DMatrix::from_fn(n, n, |i, j| w[i] * m[(i, j)] * w[j]);
    let tau = 2.0 * std::f64::consts::PI;
    let mut out: Vec<(f64, f64)> = a
        .complex_eigenvalues()
        .iter()
        .filter(|l| l.im > 0.0)
        .filter_map(|l| {
            let s = Complex::new(l.norm().ln(), l.arg()) / dt;
            let (f, z) = (s.im / tau, -s.re / s.norm());
            (f >= o.f_min_hz && f <= o.f_max_hz && z > 0.0 && z < 0.3).then_some((f, z))
        })
        .collect();
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    out
}

/// ERA on free-decay data: `outputs` are channels of equal length sampled every `dt_s`, each
/// starting after the excitation has ended. Channels are scaled to unit RMS first.
pub fn era(outputs: &[&[f64]], dt_s: f64, o: &EraOptions) -> Result<EraResult, TwinError> {
    const WHAT: &str = "ERA";
    if outputs.is_empty() {
        return Err(numerical(WHAT, "no output channels"));
    }
    if !(dt_s.is_finite() && dt_s > 0.0) {
        return Err(numerical(WHAT, format!("sample period {dt_s} s")));
    }
    if o.min_order < 2 || o.max_order < o.min_order {
        return Err(numerical(WHAT, "orders: need 2 <= min_order <= max_order"));
    }
    let n_raw = outputs.iter().map(|c| c.len()).min().unwrap_or(0);
    let dec = ((1.0 / dt_s) / (5.0 * o.f_max_hz)).floor().max(1.0) as usize;
    let chans: Vec<Vec<f64>> = outputs
        .iter()
        .map(|c| {
            let d = decimate(&c[..n_raw], dec);
            let mean = d.iter().sum::<f64>() / d.len().max(1) as f64;
            let rms =
                (d.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / d.len().max(1) as f64).sqrt();
            let s = if rms > 0.0 { 1.0 / rms } else { 1.0 };
            d.iter().map(|v| (v - mean) * s).collect()
        })
        .collect();
    let p = chans.len();
    let n = chans[0].len();
    let dt = dt_s * dec as f64;
    let rows = (2 * o.max_order).div_ceil(p) + 20;
    if n < rows + 2 * o.max_order {
        return Err(numerical(
            WHAT,
            format!(
                "{n} samples after decimation by {dec}; need at least {}",
                rows + 2 * o.max_order
            ),
        ));
    }
    let cols = (n - rows - 1).min(o.max_columns);
    let h0 = DMatrix::from_fn(rows * p, cols, |r, c| chans[r % p][r / p + c]);
    let h1 = DMatrix::from_fn(rows * p, cols, |r, c| chans[r % p][r / p + c + 1]);
    let svd = h0.svd(true, true);
    let (u, vt) = match (svd.u, svd.v_t) {
        (Some(u), Some(vt)) => (u, vt),
        _ => return Err(numerical(WHAT, "SVD did not converge")),
    };
    // nalgebra does not sort the singular values: order them.
    let mut idx: Vec<usize> = (0..svd.singular_values.len()).collect();
    idx.sort_by(|&a, &b| svd.singular_values[b].total_cmp(&svd.singular_values[a]));
    let sv: Vec<f64> = idx.iter().map(|&i| svd.singular_values[i]).collect();
    let s0 = sv.first().copied().unwrap_or(0.0);
    if s0.is_nan() || s0 <= 0.0 {
        return Err(numerical(WHAT, "the data are all zero"));
    }
    let top = o.max_order.min(sv.len() - sv.len() % 2);
    let k = top;
    let uk = DMatrix::from_fn(rows * p, k, |r, c| u[(r, idx[c])]);
    let vk = DMatrix::from_fn(cols, k, |r, c| vt[(idx[c], r)]);
    let m = uk.transpose() * h1 * vk;
    let orders: Vec<usize> = (o.min_order.min(top)..=top)
        .filter(|n| n % 2 == 0)
        .collect();
    let sweep: Vec<Vec<(f64, f64)>> = orders.iter().map(|&n| poles(&m, &sv, n, dt, o)).collect();
    let last = sweep.last().cloned().unwrap_or_default();
    let lower = &sweep[..sweep.len().saturating_sub(1)];
    let modes = last
        .iter()
        .map(|&(f, z)| {
            let hits = lower
                .iter()
                .filter(|ps| {
                    ps.iter().any(|&(g, y)| {
                        (g / f - 1.0).abs() < o.frequency_tolerance
                            && (y / z - 1.0).abs() < o.damping_tolerance
                    })
                })
                .count();
            EraMode {
                frequency_hz: f,
                damping_ratio: z,
                quality: if lower.is_empty() {
                    0.0
                } else {
                    hits as f64 / lower.len() as f64
                },
                stable_orders: hits,
                orders_tested: lower.len(),
            }
        })
        .collect();
    Ok(EraResult {
        modes,
        order: top,
        singular_values: sv.iter().take(2 * o.max_order).map(|s| s / s0).collect(),
        decimation: dec,
    })
}

/// Welch-averaged spectra of two channels.
#[derive(Debug, Clone, PartialEq)]
pub struct Welch {
    /// Bin frequencies (0 … Nyquist).
    pub frequency_hz: Vec<f64>,
    /// One-sided auto spectral density of x (unit²/Hz).
    pub gxx: Vec<f64>,
    /// One-sided auto spectral density of y.
    pub gyy: Vec<f64>,
    /// One-sided cross spectral density conj(X)·Y.
    pub gxy: Vec<Complex<f64>>,
    /// Segments averaged.
    pub segments: usize,
}

/// Welch's method: Hann-windowed segments of `segment_len` samples, 50 % overlap, each segment's
/// mean removed. `segment_len` is cut to the data length.
pub fn welch(x: &[f64], y: &[f64], dt_s: f64, segment_len: usize) -> Result<Welch, TwinError> {
    const WHAT: &str = "Welch spectra";
    let n = x.len().min(y.len());
    let len = segment_len.min(n);
    if len < 16 {
        return Err(numerical(WHAT, format!("{n} samples; need at least 16")));
    }
    let hop = len / 2;
    let tau = 2.0 * std::f64::consts::PI;
    let win: Vec<f64> = (0..len)
        .map(|i| 0.5 - 0.5 * (tau * i as f64 / len as f64).cos())
        .collect();
    let wss: f64 = win.iter().map(|w| w * w).sum();
    let fft = FftPlanner::new().plan_fft_forward(len);
    let bins = len / 2 + 1;
    let (mut gxx, mut gyy) = (vec![0.0; bins], vec![0.0; bins]);
    let mut gxy = vec![Complex::new(0.0, 0.0); bins];
    let mut segments = 0;
    let mut bx = vec![Complex::new(0.0, 0.0); len];
    let mut by = bx.clone();
    let mut start = 0;
    while start + len <= n {
        let (sx, sy) = (&x[start..start + len], &y[start..start + len]);
        let (mx, my) = (
            sx.iter().sum::<f64>() / len as f64,
            sy.iter().sum::<f64>() / len as f64,
        );
        for i in 0..len {
            bx[i] = Complex::new((sx[i] - mx) * win[i], 0.0);
            by[i] = Complex::new((sy[i] - my) * win[i], 0.0);
        }
        fft.process(&mut bx);
        fft.process(&mut by);
        for k in 0..bins {
            gxx[k] += bx[k].norm_sqr();
            gyy[k] += by[k].norm_sqr();
            gxy[k] += bx[k].conj() * by[k];
        }
        segments += 1;
        start += hop.max(1);
    }
    // One-sided density: 2/(fs·Σw²) per segment (DC and Nyquist not doubled).
    let scale = dt_s / (wss * segments as f64);
    for k in 0..bins {
        let two = if k == 0 || (len % 2 == 0 && k == bins - 1) {
            1.0
        } else {
            2.0
        };
        gxx[k] *= two * scale;
        gyy[k] *= two * scale;
        gxy[k] *= two * scale;
    }
    Ok(Welch {
        frequency_hz: (0..bins).map(|k| k as f64 / (len as f64 * dt_s)).collect(),
        gxx,
        gyy,
        gxy,
        segments,
    })
}

/// A frequency-response estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct Frf {
    /// Bin frequencies.
    pub frequency_hz: Vec<f64>,
    /// H1 = Gxy/Gxx (output units per input unit).
    pub h: Vec<Complex<f64>>,
    /// Ordinary coherence |Gxy|²/(Gxx·Gyy), 0…1.
    pub coherence: Vec<f64>,
    /// Input auto spectrum (to see where the drive had power).
    pub gxx: Vec<f64>,
    /// Segments averaged.
    pub segments: usize,
}

impl Frf {
    /// Bins where the input had at least `rel_power` of its peak power and the coherence is at
    /// least `min_coherence`.
    pub fn reliable_bins(&self, rel_power: f64, min_coherence: f64) -> Vec<usize> {
        let peak = self.gxx.iter().copied().fold(0.0, f64::max);
        (1..self.h.len())
            .filter(|&k| self.gxx[k] >= rel_power * peak && self.coherence[k] >= min_coherence)
            .collect()
    }
}

/// H1 estimate from input `x` (the actuator drive) to output `y` (the accelerometer).
pub fn h1(x: &[f64], y: &[f64], dt_s: f64, segment_len: usize) -> Result<Frf, TwinError> {
    let w = welch(x, y, dt_s, segment_len)?;
    let h = w
        .gxy
        .iter()
        .zip(&w.gxx)
        .map(|(c, p)| {
            if *p > 0.0 {
                c / *p
            } else {
                Complex::new(0.0, 0.0)
            }
        })
        .collect();
    let coherence = w
        .gxy
        .iter()
        .zip(w.gxx.iter().zip(&w.gyy))
        .map(|(c, (a, b))| {
            if a * b > 0.0 {
                (c.norm_sqr() / (a * b)).min(1.0)
            } else {
                0.0
            }
        })
        .collect();
    Ok(Frf {
        frequency_hz: w.frequency_hz,
        h,
        coherence,
        gxx: w.gxx,
        segments: w.segments,
    })
}

/// The offset between two records.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Delay {
    /// `b` is `a` delayed by this much: b(t + offset) ≈ a(t).
    pub offset_s: f64,
    /// Normalised cross-correlation at the peak (−1…1).
    pub correlation: f64,
}

/// Offset of `b` against `a` (same sample period `dt_s`) within ±`max_offset_s`: the peak of the
/// cross-correlation of the mean-removed records (by FFT), refined with a parabola through the
/// peak and its neighbours.
pub fn estimate_delay(
    a: &[f64],
    b: &[f64],
    dt_s: f64,
    max_offset_s: f64,
) -> Result<Delay, TwinError> {
    const WHAT: &str = "alignment";
    if a.len() < 4 || b.len() < 4 {
        return Err(numerical(WHAT, "a record has fewer than 4 samples"));
    }
    let centred = |v: &[f64]| {
        let m = v.iter().sum::<f64>() / v.len() as f64;
        v.iter().map(|x| x - m).collect::<Vec<f64>>()
    };
    let (a, b) = (centred(a), centred(b));
    let ea = a.iter().map(|v| v * v).sum::<f64>();
    let eb = b.iter().map(|v| v * v).sum::<f64>();
    if !(ea > 0.0 && eb > 0.0) {
        return Err(numerical(WHAT, "a record is constant: nothing to align on"));
    }
    let n = (a.len() + b.len()).next_power_of_two();
    let mut planner = FftPlanner::new();
    let fwd = planner.plan_fft_forward(n);
    let inv = planner.plan_fft_inverse(n);
    let pad = |v: &[f64]| {
        let mut out = vec![Complex::new(0.0, 0.0); n];
        for (o, x) in out.iter_mut().zip(v) {
            o.re = *x;
        }
        out
    };
    let (mut fa, mut fb) = (pad(&a), pad(&b));
    fwd.process(&mut fa);
    fwd.process(&mut fb);
    // c[k] = Σ a[i]·b[i+k]: IFFT(conj(A)·B).
    let mut c: Vec<Complex<f64>> = fa.iter().zip(&fb).map(|(x, y)| x.conj() * y).collect();
    inv.process(&mut c);
    let norm = 1.0 / (n as f64 * (ea * eb).sqrt());
    let max_lag = ((max_offset_s / dt_s).round() as isize)
        .max(1)
        .min(n as isize / 2 - 1);
    let at = |k: isize| c[k.rem_euclid(n as isize) as usize].re * norm;
    let best = (-max_lag..=max_lag)
        .max_by(|&x, &y| at(x).total_cmp(&at(y)))
        .unwrap_or(0);
    let (ym, y0, yp) = (at(best - 1), at(best), at(best + 1));
    let den = ym - 2.0 * y0 + yp;
    let frac = if den < 0.0 {
        (0.5 * (ym - yp) / den).clamp(-0.5, 0.5)
    } else {
        0.0
    };
    Ok(Delay {
        offset_s: (best as f64 + frac) * dt_s,
        correlation: y0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const TAU: f64 = 2.0 * std::f64::consts::PI;

    fn two_modes(dt: f64, n: usize, noise: f64) -> Vec<f64> {
        let (f1, z1, f2, z2) = (2.5, 0.0052, 16.41, 0.0050);
        let s1 = z1 * TAU * f1 / (1.0 - z1 * z1).sqrt();
        let s2 = z2 * TAU * f2 / (1.0 - z2 * z2).sqrt();
        // A deterministic pseudo-noise (no RNG needed in a unit test).
        let mut state: u64 = 12345;
        (0..n)
            .map(|k| {
                let t = k as f64 * dt;
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let u = (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
                8.0 * (-s1 * t).exp() * (TAU * f1 * t + 0.3).sin()
                    + 3.0 * (-s2 * t).exp() * (TAU * f2 * t - 1.1).sin()
                    + noise * u
            })
            .collect()
    }

    /// The two modes of [`two_modes`] (2.5 Hz ζ 0.0052, 16.41 Hz ζ 0.0050) found by `r`, with
    /// frequencies within `f_rel` and damping ratios within `zeta_rel` (relative).
    fn two_modes_found(r: &EraResult, f_rel: f64, zeta_rel: f64) -> [&EraMode; 2] {
        [(2.5, 0.0052), (16.41, 0.0050)].map(|(f, z)| {
            let m = r.near(f, 0.05).expect("the mode is found");
            assert!((m.frequency_hz / f - 1.0).abs() < f_rel, "{m:?}");
            assert!((m.damping_ratio / z - 1.0).abs() < zeta_rel, "{m:?}");
            m
        })
    }

    #[test]
    fn era_recovers_a_closed_form_two_mode_decay_to_a_tenth_of_a_percent_and_two_percent() {
        let y = two_modes(0.002, 10_000, 0.0);
        let r = era(&[&y], 0.002, &EraOptions::default()).unwrap();
        let [m1, m2] = two_modes_found(&r, 1e-3, 0.02);
        assert!(m1.quality > 0.9 && m2.quality > 0.9);
        assert_eq!(r.stable_modes().count(), 2, "{:?}", r.modes);
    }

    #[test]
    fn era_with_noise_keeps_the_two_modes_stable_and_flags_noise_poles() {
        let y = two_modes(0.002, 10_000, 0.5);
        let r = era(&[&y], 0.002, &EraOptions::default()).unwrap();
        two_modes_found(&r, 2e-3, 0.15);
        // Whatever else the highest order fits to the noise does not survive the sweep.
        assert!(r.stable_modes().count() <= 3, "{:?}", r.modes);
    }

    #[test]
    fn h1_of_a_known_fir_filter_gives_its_gain_and_phase_with_unit_coherence() {
        // y[k] = 0.5 x[k] + 0.5 x[k−1]: H(f) = cos(πf dt)·e^{−iπf dt}.
        let dt = 0.002;
        let mut state: u64 = 99;
        let x: Vec<f64> = (0..40_000)
            .map(|_| {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
            })
            .collect();
        let y: Vec<f64> = (0..x.len())
            .map(|k| 0.5 * x[k] + 0.5 * x[k.saturating_sub(1)])
            .collect();
        let frf = h1(&x, &y, dt, 1024).unwrap();
        for (k, &f) in frf.frequency_hz.iter().enumerate().skip(5).step_by(37) {
            if f > 200.0 {
                break;
            }
            let want = Complex::from_polar(
                (std::f64::consts::PI * f * dt).cos(),
                -std::f64::consts::PI * f * dt,
            );
            assert!(
                (frf.h[k] - want).norm() < 0.01,
                "{f} Hz: {} vs {want}",
                frf.h[k]
            );
            assert!(frf.coherence[k] > 0.99);
        }
    }

    #[test]
    fn delay_of_a_shifted_decay_is_found_below_one_sample() {
        let dt = 0.002;
        let a = two_modes(dt, 5000, 0.0);
        // b = a delayed by 37 ms = 18.5 samples (linear interpolation between samples).
        let shift = 0.037 / dt;
        let b: Vec<f64> = (0..5000)
            .map(|k| {
                let x = k as f64 - shift;
                if x < 0.0 {
                    0.0
                } else {
                    let i = x.floor() as usize;
                    let f = x - i as f64;
                    a[i] * (1.0 - f) + a[(i + 1).min(4999)] * f
                }
            })
            .collect();
        let d = estimate_delay(&a, &b, dt, 1.0).unwrap();
        assert!((d.offset_s - 0.037).abs() < 0.25 * dt, "{d:?}");
        assert!(d.correlation > 0.95);
        let back = estimate_delay(&b, &a, dt, 1.0).unwrap();
        assert!((back.offset_s + 0.037).abs() < 0.25 * dt, "{back:?}");
        assert!(estimate_delay(&a, &vec![1.0; 100], dt, 1.0).is_err());
    }
}
