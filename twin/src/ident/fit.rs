//! Identification of modal frequency and damping from a sampled free decay: a windowed FFT
//! peak with interpolation (spectral estimate), and the matrix-pencil method (Hua & Sarkar
//! 1990) for frequency and damping together.

use nalgebra::{Complex, DMatrix};
use rustfft::FftPlanner;

use crate::error::TwinError;

/// A mode found in a signal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IdentifiedMode {
    /// Damped natural frequency.
    pub frequency_hz: f64,
    /// Damping ratio (0 for the spectral estimate, which does not give one).
    pub damping_ratio: f64,
    /// Amplitude at the start of the analysed window (matrix pencil) or spectral magnitude.
    pub amplitude: f64,
}

/// Frequency of the largest spectral peak between `f_lo_hz` and `f_hi_hz`: Hann window,
/// 8× zero padding, quadratic interpolation of the log magnitude around the peak bin.
pub fn spectral_peak(
    signal: &[f64],
    dt_s: f64,
    f_lo_hz: f64,
    f_hi_hz: f64,
) -> Result<IdentifiedMode, TwinError> {
    let n = signal.len();
    if n < 16 {
        return Err(TwinError::Numerical {
            what: "spectral peak",
            message: format!("needs at least 16 samples, got {n}"),
        });
    }
    let nfft = (n * 8).next_power_of_two();
    let mean = signal.iter().sum::<f64>() / n as f64;
    let mut buf: Vec<rustfft::num_complex::Complex<f64>> = signal
        .iter()
        .enumerate()
        .map(|(i, x)| {
            let w = 0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / (n - 1) as f64).cos();
            rustfft::num_complex::Complex::new((x - mean) * w, 0.0)
        })
        .collect();
    buf.resize(nfft, rustfft::num_complex::Complex::new(0.0, 0.0));
    FftPlanner::new().plan_fft_forward(nfft).process(&mut buf);
    let df = 1.0 / (nfft as f64 * dt_s);
    let lo = ((f_lo_hz / df).ceil() as usize).max(1);
    let hi = ((f_hi_hz / df).floor() as usize).min(nfft / 2 - 1);
    if hi <= lo + 1 {
        return Err(TwinError::Numerical {
            what: "spectral peak",
            message: format!("band {f_lo_hz}..{f_hi_hz} Hz holds no bins"),
        });
    }
    let mag: Vec<f64> = buf.iter().map(|c| c.norm()).collect();
    let k = (lo..=hi)
        .max_by(|a, b| mag[*a].total_cmp(&mag[*b]))
        .unwrap_or(lo);
    let (a, b, c) = (
        mag[k - 1].max(1e-300).ln(),
        mag[k].max(1e-300).ln(),
        mag[k + 1].max(1e-300).ln(),
    );
    let denom = a - 2.0 * b + c;
    let delta = if denom.abs() > 0.0 {
        0.5 * (a - c) / denom
    } else {
        0.0
    };
    Ok(IdentifiedMode {
        frequency_hz: (k as f64 + delta.clamp(-0.5, 0.5)) * df,
        damping_ratio: 0.0,
        amplitude: mag[k],
    })
}

/// Matrix-pencil estimate of `order` complex exponentials in `signal` (sample period `dt_s`):
/// returns the oscillatory modes (one per conjugate pair), sorted by frequency.
pub fn matrix_pencil(
    signal: &[f64],
    dt_s: f64,
    order: usize,
) -> Result<Vec<IdentifiedMode>, TwinError> {
    let n = signal.len();
    let l = (n / 3).clamp(order + 1, 400);
    if n < 3 * order + 3 || l + 1 >= n {
        return Err(TwinError::Numerical {
            what: "matrix pencil",
            message: format!("{n} samples are too few for model order {order}"),
        });
    }
    let rows = n - l;
    let y = DMatrix::<f64>::from_fn(rows, l + 1, |r, c| signal[r + c]);
    let svd = y.svd(false, true);
    let vt = svd.v_t.ok_or(TwinError::Numerical {
        what: "matrix pencil",
        message: "SVD gave no right singular vectors".into(),
    })?;
    // Singular values come sorted in decreasing order; keep the dominant `order` subspace.
    let mut idx: Vec<usize> = (0..svd.singular_values.len()).collect();
    idx.sort_by(|a, b| svd.singular_values[*b].total_cmp(&svd.singular_values[*a]));
    let v = DMatrix::<f64>::from_fn(l + 1, order, |r, c| vt[(idx[c], r)]);
    let v1 = v.rows(0, l).into_owned();
    let v2 = v.rows(1, l).into_owned();
    let pinv = v1.pseudo_inverse(1e-12).map_err(|e| TwinError::Numerical {
        what: "matrix pencil",
        message: e.to_string(),
    })?;
    let a = pinv * v2;
    let z = a.complex_eigenvalues();
    // Amplitudes by least squares on the Vandermonde system.
    let zs: Vec<Complex<f64>> = z.iter().copied().collect();
    let vand = DMatrix::<Complex<f64>>::from_fn(n, order, |r, c| zs[c].powi(r as i32));
    let yc = DMatrix::<Complex<f64>>::from_fn(n, 1, |r, _| Complex::new(signal[r], 0.0));
    let vh = vand.adjoint();
    let amps = (&vh * &vand)
        .lu()
        .solve(&(&vh * yc))
        .unwrap_or_else(|| DMatrix::zeros(order, 1));
    let mut out: Vec<IdentifiedMode> = zs
        .iter()
        .enumerate()
        .filter(|(_, zi)| zi.im > 1e-12)
        .map(|(i, zi)| {
            let s = zi.ln() / dt_s;
            let wn = s.norm();
            IdentifiedMode {
                frequency_hz: s.im / (2.0 * std::f64::consts::PI),
                damping_ratio: -s.re / wn,
                amplitude: 2.0 * amps[(i, 0)].norm(),
            }
        })
        .collect();
    out.sort_by(|a, b| a.frequency_hz.total_cmp(&b.frequency_hz));
    Ok(out)
}

/// Average every `factor` samples (a boxcar anti-alias filter) and keep one in `factor`.
pub fn decimate(signal: &[f64], factor: usize) -> Vec<f64> {
    let f = factor.max(1);
    signal
        .chunks_exact(f)
        .map(|c| c.iter().sum::<f64>() / f as f64)
        .collect()
}
