//! Spectra shared by `identify`, `compare` and `calibrate`:
//!
//! - [`welch`] / [`h1`]: Welch-averaged auto and cross spectra (Hann window, 50 % overlap) and the
//!   H1 frequency-response estimate Gxy/Gxx with its coherence, for sine, chirp and random runs;
//! - [`estimate_delay`]: the time offset between two records from the peak of their FFT
//!   cross-correlation, refined below one sample by a parabola through the peak.
//!
//! ```
//! use twin::ident::sysid::estimate_delay;
//! // A decay, and the same decay 7 samples (14 ms) later.
//! let a: Vec<f64> = (0..2000).map(|k| (-0.002 * k as f64).exp() * (0.3 * k as f64).sin()).collect();
//! let b: Vec<f64> = std::iter::repeat(0.0).take(7).chain(a.iter().copied()).collect();
//! let d = estimate_delay(&a, &b[..2000], 0.002, 0.02).unwrap();
//! assert!((d.offset_s - 0.014).abs() < 1e-4);
//! ```

use rustfft::{num_complex::Complex, FftPlanner};
use serde::{Deserialize, Serialize};

use crate::error::TwinError;

fn numerical(what: &'static str, message: impl Into<String>) -> TwinError {
    TwinError::Numerical {
        what,
        message: message.into(),
    }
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
        let two = if k == 0 || (len.is_multiple_of(2) && k == bins - 1) {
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
    use crate::ident::subspace::tests::two_modes;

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
