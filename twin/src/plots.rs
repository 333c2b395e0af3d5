//! PNG plots of runs, in the paper's figure styles: time response and control voltage
//! (Figs. 13–17), the accelerometer spectrum (Fig. 7b) and PZT-vs-accelerometer Lissajous
//! figures (Figs. 10, 12). Drawn with `plotters` (bitmap backend); text with the embedded
//! DejaVu Sans through plotters' `ab_glyph` rasteriser, so no system fonts are needed.

use std::path::Path;
use std::sync::Once;

use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};
use rustfft::{num_complex::Complex, FftPlanner};

use crate::error::TwinError;

const FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
static FONT_ONCE: Once = Once::new();

fn font() {
    FONT_ONCE.call_once(|| {
        // The embedded font is a valid TTF (a build asset); a failure leaves text undrawn.
        let _ = register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

fn plot_err(path: &Path, e: impl std::fmt::Display) -> TwinError {
    TwinError::Io {
        path: path.display().to_string(),
        source: std::io::Error::other(e.to_string()),
    }
}

fn range(v: &[f64]) -> (f64, f64) {
    let (lo, hi) = v
        .iter()
        .filter(|x| x.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    if !lo.is_finite() || hi - lo < 1e-12 {
        let c = if lo.is_finite() { lo } else { 0.0 };
        return (c - 1.0, c + 1.0);
    }
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

/// Keep at most ~4000 points per series (min/max per bucket, so peaks survive).
fn thin(t: &[f64], y: &[f64]) -> Vec<(f64, f64)> {
    let n = t.len().min(y.len());
    let bucket = (n / 2000).max(1);
    if bucket == 1 {
        return t.iter().zip(y).map(|(a, b)| (*a, *b)).collect();
    }
    let mut out = Vec::with_capacity(2 * n / bucket + 2);
    for k in (0..n).step_by(bucket) {
        let e = (k + bucket).min(n);
        let (mut imin, mut imax) = (k, k);
        for i in k..e {
            if y[i] < y[imin] {
                imin = i;
            }
            if y[i] > y[imax] {
                imax = i;
            }
        }
        let (a, b) = if imin < imax {
            (imin, imax)
        } else {
            (imax, imin)
        };
        out.push((t[a], y[a]));
        out.push((t[b], y[b]));
    }
    out
}

/// Time response (accelerometer channel) above the actuator voltage, one run.
pub fn time_response(
    path: &Path,
    title: &str,
    t_s: &[f64],
    accel_v: &[f64],
    actuator_v: &[f64],
) -> Result<(), TwinError> {
    font();
    let root = BitMapBackend::new(path, (1200, 800)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| plot_err(path, e))?;
    let root = root
        .titled(title, ("sans-serif", 26))
        .map_err(|e| plot_err(path, e))?;
    let (top, bottom) = root.split_vertically(390);
    let (t0, t1) = (
        t_s.first().copied().unwrap_or(0.0),
        t_s.last().copied().unwrap_or(1.0),
    );
    for (area, y, label, colour) in [
        (&top, accel_v, "accelerometer (V)", BLUE),
        (&bottom, actuator_v, "actuator voltage (V)", RED),
    ] {
        let (lo, hi) = range(y);
        let mut chart = ChartBuilder::on(area)
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(t0..t1.max(t0 + 1e-6), lo..hi)
            .map_err(|e| plot_err(path, e))?;
        chart
            .configure_mesh()
            .x_desc("time (s)")
            .y_desc(label)
            .label_style(("sans-serif", 16))
            .axis_desc_style(("sans-serif", 18))
            .draw()
            .map_err(|e| plot_err(path, e))?;
        chart
            .draw_series(LineSeries::new(thin(t_s, y), colour.stroke_width(1)))
            .map_err(|e| plot_err(path, e))?;
    }
    root.present().map_err(|e| plot_err(path, e))
}

/// One-sided amplitude spectrum of `y` (Hann window), 0..`f_max_hz`.
pub fn amplitude_spectrum(y: &[f64], dt_s: f64) -> (Vec<f64>, Vec<f64>) {
    let n = y.len();
    if n < 4 {
        return (Vec::new(), Vec::new());
    }
    let mean = y.iter().sum::<f64>() / n as f64;
    let mut buf: Vec<Complex<f64>> = y
        .iter()
        .enumerate()
        .map(|(i, v)| {
            let w = 0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / (n - 1) as f64).cos();
            Complex::new((v - mean) * w, 0.0)
        })
        .collect();
    FftPlanner::new().plan_fft_forward(n).process(&mut buf);
    let df = 1.0 / (n as f64 * dt_s);
    let f: Vec<f64> = (0..n / 2).map(|k| k as f64 * df).collect();
    // ×4/n: Hann's coherent gain ½ and the one-sided doubling.
    let a: Vec<f64> = buf[..n / 2]
        .iter()
        .map(|c| 4.0 * c.norm() / n as f64)
        .collect();
    (f, a)
}

/// Accelerometer spectrum with the identified modes marked (Fig. 7b).
pub fn spectrum(
    path: &Path,
    title: &str,
    accel_v: &[f64],
    dt_s: f64,
    f_max_hz: f64,
    marks_hz: &[f64],
) -> Result<(), TwinError> {
    font();
    let (f, a) = amplitude_spectrum(accel_v, dt_s);
    let keep: Vec<(f64, f64)> = f
        .iter()
        .zip(&a)
        .filter(|(f, _)| **f <= f_max_hz)
        .map(|(f, a)| (*f, a.max(1e-6)))
        .collect();
    let hi = keep.iter().fold(1e-6f64, |m, p| m.max(p.1)) * 2.0;
    let root = BitMapBackend::new(path, (1200, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| plot_err(path, e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 24))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(80)
        .build_cartesian_2d(0.0..f_max_hz, (1e-5f64..hi).log_scale())
        .map_err(|e| plot_err(path, e))?;
    chart
        .configure_mesh()
        .x_desc("frequency (Hz)")
        .y_desc("amplitude (V)")
        .label_style(("sans-serif", 16))
        .axis_desc_style(("sans-serif", 18))
        .draw()
        .map_err(|e| plot_err(path, e))?;
    chart
        .draw_series(LineSeries::new(keep, BLUE.stroke_width(2)))
        .map_err(|e| plot_err(path, e))?;
    for m in marks_hz {
        chart
            .draw_series(LineSeries::new(
                vec![(*m, 1e-5), (*m, hi)],
                RED.mix(0.6).stroke_width(1),
            ))
            .map_err(|e| plot_err(path, e))?
            .label(format!("{m:.2} Hz"))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED));
    }
    if !marks_hz.is_empty() {
        chart
            .configure_series_labels()
            .label_font(("sans-serif", 16))
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| plot_err(path, e))?;
    }
    root.present().map_err(|e| plot_err(path, e))
}

/// Lissajous figure: PZT sensor (x) against accelerometer (y) (Figs. 10, 12).
pub fn lissajous(
    path: &Path,
    title: &str,
    pzt_v: &[f64],
    accel_v: &[f64],
) -> Result<(), TwinError> {
    font();
    let (xl, xh) = range(pzt_v);
    let (yl, yh) = range(accel_v);
    let m = xl.abs().max(xh.abs()).max(yl.abs()).max(yh.abs());
    let root = BitMapBackend::new(path, (800, 800)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| plot_err(path, e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(-m..m, -m..m)
        .map_err(|e| plot_err(path, e))?;
    chart
        .configure_mesh()
        .x_desc("PZT sensor (V)")
        .y_desc("accelerometer (V)")
        .label_style(("sans-serif", 16))
        .axis_desc_style(("sans-serif", 18))
        .draw()
        .map_err(|e| plot_err(path, e))?;
    let pts: Vec<(f64, f64)> = pzt_v.iter().zip(accel_v).map(|(x, y)| (*x, *y)).collect();
    chart
        .draw_series(LineSeries::new(pts, BLUE.mix(0.7).stroke_width(1)))
        .map_err(|e| plot_err(path, e))?;
    root.present().map_err(|e| plot_err(path, e))
}
