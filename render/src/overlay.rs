//! 2D overlays drawn onto the read-back frame: caption lines (time, mode, frequency,
//! controller), the scale-bar label, an optional ghost curve (e.g. the analytic mode shape) and
//! an inset strip of time traces with a cursor.

use glam::Mat4;

use crate::frame::Frame;
use crate::image::RgbaImage;
use crate::scene::{colour, project, CameraPreset, View, SCALE_BAR_M};
use crate::text::{draw_text, text_width};

/// One time trace of the inset strip.
#[derive(Debug, Clone, PartialEq)]
pub struct Trace {
    /// Label (with unit).
    pub label: String,
    /// RGB colour.
    pub rgb: [u8; 3],
    /// Sample times.
    pub t_s: Vec<f64>,
    /// Values.
    pub values: Vec<f64>,
}

/// The inset strip: traces over a time window, a cursor at the frame's time.
#[derive(Debug, Clone, PartialEq)]
pub struct Inset {
    /// Traces, each in its own lane.
    pub traces: Vec<Trace>,
    /// Visible window (s) ending at the cursor.
    pub window_s: f64,
}

/// What to draw over the 3D scene.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Overlay {
    /// A ghost centreline in world (x, z) metres, unmagnified; drawn magnified like the beam.
    pub ghost: Option<Vec<[f64; 2]>>,
    /// Inset strip of traces.
    pub inset: Option<Inset>,
}

fn rgb8(c: [f32; 3]) -> [u8; 4] {
    [
        (c[0] * 255.0).round() as u8,
        (c[1] * 255.0).round() as u8,
        (c[2] * 255.0).round() as u8,
        255,
    ]
}

/// Draw the overlays.
pub fn apply(img: &mut RgbaImage, frame: &Frame, view: &View, vp: &Mat4, ov: &Overlay) {
    let (w, h) = (img.width, img.height);
    let px = (h as f32 / 720.0 * 26.0).max(10.0);
    let ink = [20, 20, 20, 255];
    for (i, line) in frame.labels.iter().enumerate() {
        draw_text(
            img,
            0.02 * w as f32,
            px * 1.3 * (i as f32 + 1.0),
            px,
            ink,
            line,
        );
    }
    let small = 0.75 * px;
    if view.scene.grid && view.camera != CameraPreset::Top {
        let (a, b) = SCALE_BAR_M;
        let pa = project(vp, a, w, h);
        let pb = project(vp, b, w, h);
        let label = "0.1 m";
        let tw = text_width(label, small) as f64;
        draw_text(
            img,
            (0.5 * (pa.0 + pb.0) - 0.5 * tw) as f32,
            (pa.1 + 1.6 * small as f64) as f32,
            small,
            ink,
            label,
        );
        let mag = view.scene.magnification;
        if (mag - 1.0).abs() > 1e-9 {
            let note = format!("deflection x{mag:.0}");
            let tw = text_width(&note, small);
            draw_text(
                img,
                w as f32 - tw - 0.02 * w as f32,
                px * 1.3,
                small,
                ink,
                &note,
            );
        }
    }
    if let Some(g) = &ov.ghost {
        let m = view.scene.magnification;
        let pts: Vec<(f64, f64)> = g
            .iter()
            .map(|p| project(vp, [p[0], 0.0, p[1] * m], w, h))
            .collect();
        let c = rgb8(colour::GHOST);
        for seg in pts.windows(2) {
            // Dashed: every other 12 px.
            let (a, b) = (seg[0], seg[1]);
            let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
            let n = (len / 6.0).ceil().max(1.0) as usize;
            for k in 0..n {
                if k % 2 == 0 {
                    let t0 = k as f64 / n as f64;
                    let t1 = ((k + 1) as f64 / n as f64).min(1.0);
                    let p0 = (a.0 + (b.0 - a.0) * t0, a.1 + (b.1 - a.1) * t0);
                    let p1 = (a.0 + (b.0 - a.0) * t1, a.1 + (b.1 - a.1) * t1);
                    img.line(p0, p1, c);
                    img.line((p0.0, p0.1 + 1.0), (p1.0, p1.1 + 1.0), c);
                }
            }
        }
    }
    if let Some(inset) = &ov.inset {
        draw_inset(img, inset, frame.time_s, small);
    }
}

fn draw_inset(img: &mut RgbaImage, inset: &Inset, t_now: f64, px: f32) {
    let (w, h) = (img.width as i64, img.height as i64);
    let lanes = inset.traces.len().max(1) as i64;
    let strip_h = h / 4;
    let top = h - strip_h - h / 40;
    let (left, right) = (w / 40, w - w / 40);
    img.fill_rect(left, top, right - left, strip_h, [255, 255, 255, 255], 0.85);
    let lane_h = strip_h / lanes;
    let t0 = t_now - inset.window_s;
    for (k, tr) in inset.traces.iter().enumerate() {
        let y0 = top + k as i64 * lane_h;
        let mid = y0 + lane_h / 2;
        for x in left..right {
            img.blend(x, mid, [180, 180, 180, 255], 1.0);
        }
        let lo_hi = tr
            .t_s
            .iter()
            .zip(&tr.values)
            .filter(|(t, _)| **t >= t0 && **t <= t_now)
            .fold(1e-12f64, |m, (_, v)| m.max(v.abs()));
        let scale = 0.45 * lane_h as f64 / lo_hi;
        let mut prev: Option<(f64, f64)> = None;
        for (t, v) in tr.t_s.iter().zip(&tr.values) {
            if *t < t0 || *t > t_now {
                continue;
            }
            let x = left as f64 + (t - t0) / inset.window_s * (right - left) as f64;
            let y = mid as f64 - v * scale;
            let c = [tr.rgb[0], tr.rgb[1], tr.rgb[2], 255];
            if let Some(p) = prev {
                img.line(p, (x, y), c);
            }
            prev = Some((x, y));
        }
        let label = format!("{}  (±{:.3})", tr.label, lo_hi);
        draw_text(
            img,
            (left + 6) as f32,
            (y0 as f32) + px + 2.0,
            px,
            [tr.rgb[0], tr.rgb[1], tr.rgb[2], 255],
            &label,
        );
    }
    // Cursor at "now" (the right edge).
    for y in top..top + strip_h {
        img.blend(right - 1, y, [0, 0, 0, 255], 1.0);
    }
}
