//! `beamtwin render` end to end: mode-shape stills whose pixels follow the twin's own modes,
//! run videos from logs, and the errors a user meets.

#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

use anyhow::Result;
use beamtwin_tests::{beamtwin_command, beamtwin_line, beamtwin_ok, simulate_log, stderr};
use render::scene::{beam_row, camera, project, CameraPreset};
use render::RgbaImage;

/// A `BEAMTWIN_WGPU_BACKEND` that this OS has no adapter for, so rendering finds none.
const NO_ADAPTER_BACKEND: &str = if cfg!(target_os = "macos") {
    "dx12"
} else {
    "metal"
};

#[test]
fn mode_stills_follow_the_twins_own_mode_shapes_in_pixels() -> Result<()> {
    use twin::config::BeamConfig;
    let cfg = BeamConfig::qiu2009();
    let params = twin::model::tuned_params(&cfg)?;
    let mut beam = twin::model::chain::Beam::with_params(&cfg, cfg.twin.segments, params)?;
    let modes = twin::model::modal::twin_modes(&mut beam, 2)?;
    let d = beamtwin_tests::tmp_dir("render-modes");
    let (w, h) = (1280u32, 720u32);
    let vp = camera(CameraPreset::Side, w as f64 / h as f64);
    for (k, mode) in modes.iter().enumerate() {
        // At video time 0.25 s the animation is at its positive peak (one cycle per second).
        let png = d.join(format!("mode{}.png", k + 1));
        let mode_k = (k + 1).to_string();
        let png_s = png.to_str().unwrap();
        beamtwin_ok(
            "render modes --still 0.25 --quiet",
            &["--modes", &mode_k, "-o", png_s],
        );
        let img = RgbaImage::read_png(&png)?;
        assert_eq!((img.width, img.height), (w, h));
        // Expected: tip amplitude 1 mm × 120, shape normalised at the tip, piecewise linear
        // between the twin's joints. Tolerance 1.5 px over the free span.
        let tip = *mode.shape.last().unwrap();
        let z_at = |x: f64| {
            let xs = &mode.shape_x_m;
            let i = xs.partition_point(|v| *v <= x).clamp(1, xs.len() - 1);
            let f = (x - xs[i - 1]) / (xs[i] - xs[i - 1]);
            let s = mode.shape[i - 1] + f * (mode.shape[i] - mode.shape[i - 1]);
            0.001 * 120.0 * s / tip
        };
        let (a, _) = project(&vp, [0.0, 0.0, 0.0], w, h);
        let (b, _) = project(&vp, [1.0, 0.0, 0.0], w, h);
        let mut worst: f64 = 0.0;
        let mut n = 0;
        for x in (project(&vp, [0.12, 0.0, 0.0], w, h).0 as u32)
            ..(project(&vp, [0.57, 0.0, 0.0], w, h).0 as u32)
        {
            let Some(y) = beam_row(&img, x) else { continue };
            let xw = (x as f64 + 0.5 - a) / (b - a);
            let (_, yw) = project(&vp, [xw, 0.0, z_at(xw)], w, h);
            worst = worst.max((y + 0.5 - yw).abs());
            n += 1;
        }
        // The dashed analytic ghost covers the beam where the two agree; those columns drop out.
        assert!(n > 300, "mode {}: {n} columns", k + 1);
        assert!(worst < 1.5, "mode {}: worst {worst:.2} px", k + 1);
    }
    Ok(())
}

#[test]
fn a_run_log_renders_to_an_mp4_and_a_still_and_bad_requests_fail_clearly() -> Result<()> {
    let d = beamtwin_tests::tmp_dir("render-run");
    let log = simulate_log(&d, "run.mcap", "--controller apf --duration 1");
    let log_s = log.to_str().unwrap();
    let mp4 = d.join("run.mp4");
    let o = beamtwin_ok(
        "render --speed 1 --fps 20 --width 640 --height 360 --quiet",
        &[log_s, "-o", mp4.to_str().unwrap()],
    );
    // 1 s of shapes at 50 Hz, played at ×1 and 20 fps: 20 frames (0 … 0.98 s → 19.6 → 20).
    assert!(stderr(&o).contains("20 frames"), "{}", stderr(&o));
    let b = std::fs::read(&mp4)?;
    assert_eq!(&b[4..8], b"ftyp", "an MP4");
    let png = d.join("still.png");
    let png_s = png.to_str().unwrap();
    beamtwin_ok(
        "render --still 0.5 --camera 3/4 --quiet",
        &[log_s, "-o", png_s],
    );
    assert_eq!(RgbaImage::read_png(&png)?.width, 1280);
    // Errors: an unknown camera names the option; no adapter says what to install.
    let o = beamtwin_line("render modes --camera fish -o", &[png_s])?;
    assert!(!o.status.success());
    assert!(stderr(&o).contains("camera"), "{}", stderr(&o));
    // #16 item 10: headless, the Vulkan probe printed "error: XDG_RUNTIME_DIR is invalid or
    // not set" twice per video step. It says nothing now, and the frame is still drawn.
    let o = beamtwin_command("render modes --still 0 --quiet -o", &[png_s])?
        .env_remove("XDG_RUNTIME_DIR")
        .env_remove("WAYLAND_DISPLAY")
        .env_remove("DISPLAY")
        .output()?;
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!stderr(&o).contains("XDG_RUNTIME_DIR"), "{}", stderr(&o));
    let o = beamtwin_command("render modes --still 0 -o", &[png_s])?
        .env("BEAMTWIN_WGPU_BACKEND", NO_ADAPTER_BACKEND)
        .output()?;
    assert!(!o.status.success());
    assert!(stderr(&o).contains("mesa-vulkan-drivers"), "{}", stderr(&o));
    Ok(())
}

#[test]
fn demo_on_a_machine_without_an_adapter_writes_everything_else_and_says_why_videos_are_missing(
) -> Result<()> {
    let d = beamtwin_tests::tmp_dir("render-demo-noadapter");
    let o = beamtwin_command("demo --out", &[d.to_str().unwrap()])?
        .env("BEAMTWIN_WGPU_BACKEND", NO_ADAPTER_BACKEND)
        .output()?;
    assert!(o.status.success(), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains("videos skipped") && e.contains("mesa-vulkan-drivers"),
        "{e}"
    );
    assert!(d.join("runs/vsc_saturated.mcap").exists());
    assert!(!d.join("videos/modes.mp4").exists());
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(d.join("summary.json"))?)?;
    assert!(v["video_skipped"]
        .as_str()
        .unwrap()
        .contains("no graphics adapter"));
    Ok(())
}

#[test]
fn a_still_outside_the_video_or_the_log_is_refused() -> Result<()> {
    // #16 item 9: `render --still nan|-1|1000` wrote a frame anyway.
    let dir = beamtwin_tests::tmp_dir("render-still");
    let png = dir.join("x.png");
    let log = simulate_log(&dir, "run.mcap", "--excite tap --duration 1");
    for v in ["nan", "-1", "1000"] {
        for target in ["modes", log.to_str().unwrap()] {
            let o = beamtwin_line(
                &format!("render {target} --still={v} -o"),
                &[png.to_str().unwrap()],
            )?;
            assert_eq!(o.status.code(), Some(1), "render {target} --still {v}");
            assert!(stderr(&o).contains("--still"), "{}", stderr(&o));
        }
    }
    assert!(!png.exists());
    Ok(())
}
