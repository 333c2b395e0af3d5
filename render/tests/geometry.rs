//! Geometry from pixels, not goldens: render stills of Euler–Bernoulli mode shapes from the
//! side camera, extract the beam's centreline from the image, and compare it with the shape the
//! frame was built from (tolerances in pixels, stated per test).

#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

use render::prelude::*;
use render::scene::{camera, project};

const L: f64 = 0.62;
const N: usize = 40;

fn geometry() -> BeamGeometry {
    BeamGeometry {
        length_m: L,
        width_m: 0.16,
        thickness_m: 0.00178,
        actuator_x_m: (0.02, 0.07),
        actuator_width_m: 0.015,
        patch_thickness_m: 0.001,
        sensor_x_m: (0.05, 0.10),
        sensor_width_m: 0.015,
        accelerometer_x_m: 0.60,
        accelerometer_size_m: 0.015,
    }
}

/// Clamped-free Euler–Bernoulli mode (Eq. 2 of the paper), β the root of Eq. 3.
fn eb_shape(beta: f64, x: f64) -> f64 {
    let k = beta / L;
    let s = (beta.cosh() + beta.cos()) / (beta.sinh() + beta.sin());
    let z = k * x;
    z.cosh() - z.cos() - s * (z.sinh() - z.sin())
}

const BETA: [f64; 2] = [1.875_104_068_711_961, 4.694_091_132_974_175];

/// A frame whose segments follow `amp · Φ(x)/Φ(L)`.
fn mode_frame(beta: f64, amp: f64) -> Frame {
    let dx = L / N as f64;
    let w = |x: f64| amp * eb_shape(beta, x) / eb_shape(beta, L);
    let segments = (0..N)
        .map(|i| {
            let (xa, xb) = (i as f64 * dx, (i + 1) as f64 * dx);
            let (za, zb) = (w(xa), w(xb));
            let ang = (zb - za).atan2(dx);
            let half = 0.5 * (dx * dx + (zb - za).powi(2)).sqrt();
            SegmentPose {
                x_m: xa + half * ang.cos(),
                z_m: za + half * ang.sin(),
                angle_rad: ang,
            }
        })
        .collect();
    Frame {
        time_s: 0.0,
        actuator_v: 0.0,
        segment_length_m: dx,
        segments,
        labels: vec![],
    }
}

/// Row centroid of beam-coloured pixels in each column (None where the beam is absent).
fn centreline(img: &RgbaImage) -> Vec<Option<f64>> {
    (0..img.width)
        .map(|x| render::scene::beam_row(img, x))
        .collect()
}

fn render_still(frame: &Frame, w: u32, h: u32) -> (RgbaImage, glam::Mat4) {
    let mut r = Renderer::new(w, h, None).unwrap();
    let view = View {
        camera: CameraPreset::Side,
        scene: SceneOptions {
            grid: false,
            ..Default::default()
        },
    };
    let img = render_frame(&mut r, frame, &geometry(), &view, &Overlay::default()).unwrap();
    (img, camera(CameraPreset::Side, w as f64 / h as f64))
}

#[test]
fn side_view_centreline_of_modes_1_and_2_matches_the_euler_bernoulli_shape_in_pixels() {
    let (w, h) = (1280, 720);
    for (mode, beta) in BETA.iter().enumerate() {
        let amp = 0.15;
        let (img, vp) = render_still(&mode_frame(*beta, amp), w, h);
        let line = centreline(&img);
        // Compare over the free span, away from the clamp block, patches and accelerometer.
        let (px0, _) = project(&vp, [0.12, 0.0, 0.0], w, h);
        let (px1, _) = project(&vp, [0.57, 0.0, 0.0], w, h);
        let mut worst: f64 = 0.0;
        let mut checked = 0;
        for x in px0.ceil() as u32..px1.floor() as u32 {
            let Some(y) = line[x as usize] else { continue };
            // Invert the orthographic camera along this column: world x of the pixel centre.
            let (a, _) = project(&vp, [0.0, 0.0, 0.0], w, h);
            let (b, _) = project(&vp, [1.0, 0.0, 0.0], w, h);
            let xw = (x as f64 + 0.5 - a) / (b - a);
            let want = amp * eb_shape(*beta, xw) / eb_shape(*beta, L);
            let (_, yw) = project(&vp, [xw, 0.0, want], w, h);
            worst = worst.max((y + 0.5 - yw).abs());
            checked += 1;
        }
        assert!(
            checked > 500,
            "mode {}: only {checked} columns had beam pixels",
            mode + 1
        );
        // Tolerance 1.5 px: the beam is ~3 px thick and segments are straight chords.
        assert!(
            worst < 1.5,
            "mode {}: worst centreline error {worst:.2} px",
            mode + 1
        );
    }
}

#[test]
fn mode_2_shows_its_node_where_euler_bernoulli_puts_it() {
    let (w, h) = (1280, 720);
    let beta = BETA[1];
    // Node of Φ2 by bisection between 0.6 L and 0.9 L.
    let (mut a, mut b) = (0.6 * L, 0.9 * L);
    for _ in 0..60 {
        let m = 0.5 * (a + b);
        if eb_shape(beta, a) * eb_shape(beta, m) <= 0.0 {
            b = m;
        } else {
            a = m;
        }
    }
    let node_m = 0.5 * (a + b);
    assert!(
        (node_m / L - 0.7834).abs() < 1e-3,
        "textbook node at 0.783 L"
    );
    let (img, vp) = render_still(&mode_frame(beta, 0.15), w, h);
    let line = centreline(&img);
    let (_, y0) = project(&vp, [0.3, 0.0, 0.0], w, h);
    let (p0, _) = project(&vp, [0.40, 0.0, 0.0], w, h);
    let (p1, _) = project(&vp, [0.58, 0.0, 0.0], w, h);
    // The pixel column where the centreline crosses the undeformed axis.
    let mut crossing = None;
    let mut prev: Option<(u32, f64)> = None;
    for x in p0 as u32..p1 as u32 {
        if let Some(y) = line[x as usize] {
            let d = y + 0.5 - y0;
            if let Some((px, pd)) = prev {
                if pd * d <= 0.0 && pd != d {
                    crossing = Some(px as f64 + pd / (pd - d) * (x - px) as f64 + 0.5);
                    break;
                }
            }
            prev = Some((x, d));
        }
    }
    let crossing = crossing.expect("the mode-2 centreline crosses the axis");
    let (want, _) = project(&vp, [node_m, 0.0, 0.0], w, h);
    assert!(
        (crossing - want).abs() < 2.0,
        "node at {crossing:.1} px, want {want:.1} px"
    );
}

#[test]
fn actuator_patches_are_coloured_by_voltage() {
    // Top view, +260 V: the actuator patches must be the full-scale red; −260 V blue; 0 V grey.
    let (w, h) = (640, 360);
    let mut r = Renderer::new(w, h, None).unwrap();
    let vp = camera(CameraPreset::Top, w as f64 / h as f64);
    let geo = geometry();
    // Centre of one actuator patch (the one at −y).
    let y = -0.5 * geo.width_m + 0.5 * geo.actuator_width_m + 0.01;
    let (px, py) = project(&vp, [0.045, y, 0.0], w, h);
    for (volts, want) in [
        (260.0, render::scene::patch_colour(260.0, 260.0)),
        (-260.0, render::scene::patch_colour(-260.0, 260.0)),
        (0.0, render::scene::patch_colour(0.0, 260.0)),
    ] {
        let mut f = mode_frame(BETA[0], 0.0);
        f.actuator_v = volts;
        let view = View {
            camera: CameraPreset::Top,
            scene: SceneOptions::default(),
        };
        let img = render_frame(&mut r, &f, &geo, &view, &Overlay::default()).unwrap();
        let p = img.pixel(px as u32, py as u32);
        // Lit from above at |n·l| = 0.75/|l|: shade 0.45 + 0.55·0.75/1.0062 = 0.86.
        let shade = 0.45 + 0.55 * (0.75 / (0.3f32 * 0.3 + 0.6 * 0.6 + 0.75 * 0.75).sqrt());
        for c in 0..3 {
            let expect = (want[c] * shade * 255.0).round() as i32;
            assert!(
                (p[c] as i32 - expect).abs() <= 3,
                "{volts} V: channel {c} = {} want {expect} ({p:?})",
                p[c]
            );
        }
    }
    assert!(render::scene::patch_colour(260.0, 260.0)[0] > 0.8);
    assert!(render::scene::patch_colour(-260.0, 260.0)[2] > 0.8);
}

#[test]
fn readback_strips_row_padding_to_256_bytes() {
    use render::gpu::{padded_bytes_per_row, readback};
    assert_eq!(padded_bytes_per_row(64), 256);
    assert_eq!(padded_bytes_per_row(65), 512);
    assert_eq!(padded_bytes_per_row(1280), 5120);
    let (w, h) = (65u32, 3u32);
    let stride = padded_bytes_per_row(w) as usize;
    let mut padded = vec![0xEEu8; stride * h as usize];
    for y in 0..h as usize {
        for x in 0..(4 * w) as usize {
            padded[y * stride + x] = (y * 7 + x) as u8;
        }
    }
    let out = readback(&padded, w, h);
    assert_eq!(out.len(), (4 * w * h) as usize);
    for y in 0..h as usize {
        for x in 0..(4 * w) as usize {
            assert_eq!(out[y * 4 * w as usize + x], (y * 7 + x) as u8, "({x}, {y})");
        }
    }
}

#[test]
fn an_unknown_backend_is_a_clear_error_not_a_panic() {
    let e = Renderer::new(64, 64, Some("nosuch"))
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("BEAMTWIN_WGPU_BACKEND"), "{e}");
    // A backend with no adapter on this machine (Metal on Linux, Vulkan-less elsewhere) must
    // say what to install.
    let missing = if cfg!(target_os = "macos") {
        "dx12"
    } else {
        "metal"
    };
    let e = Renderer::new(64, 64, Some(missing))
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains("no graphics adapter") && e.contains("mesa-vulkan-drivers"),
        "{e}"
    );
    assert!(Renderer::new(0, 64, None).is_err());
}
