//! Twin → renderer: mode-shape animations and run videos from logs. The renderer knows nothing
//! of rapier; this module turns the twin's modes and the logs' `/twin/shape` channel into
//! `render::Frame`s, with captions, the analytic ghost and the trace inset.

use std::path::Path;
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use render::prelude::*;
use serde::{Deserialize, Serialize};

use hw::log::RunLog;

use anyhow::Result;
use twin::config::BeamConfig;
use twin::model::TwinMode;
use twin::reference::Cantilever;

/// On a machine with no display (neither `WAYLAND_DISPLAY` nor `DISPLAY`), turn off Mesa's
/// Vulkan device-select layer (`NODEVICE_SELECT=1`) unless the user set it. That implicit layer
/// asks libwayland for a display to rank GPUs by, and libwayland prints "error: XDG_RUNTIME_DIR
/// is invalid or not set" — twice, on every video step — which a new user reads as a failure
/// (#16 item 10). Without a display there is nothing for it to rank by; the adapter is still
/// chosen by power preference, and real errors still print. Called first thing in `main`,
/// before any thread exists (the environment is process-wide).
pub fn quiet_headless_vulkan() {
    let unset = |k: &str| std::env::var_os(k).is_none_or(|v| v.is_empty());
    if unset("WAYLAND_DISPLAY") && unset("DISPLAY") && std::env::var_os("NODEVICE_SELECT").is_none()
    {
        std::env::set_var("NODEVICE_SELECT", "1");
    }
}

/// The rig's geometry as the renderer draws it.
pub fn geometry(cfg: &BeamConfig) -> BeamGeometry {
    BeamGeometry {
        length_m: cfg.beam.length_m,
        width_m: cfg.beam.width_m,
        thickness_m: cfg.beam.thickness_m,
        actuator_x_m: (cfg.actuator.x1_m, cfg.actuator.x2_m),
        actuator_width_m: cfg.actuator.patch_width_m,
        patch_thickness_m: cfg.actuator.thickness_m,
        sensor_x_m: (cfg.sensor.x3_m, cfg.sensor.x4_m),
        sensor_width_m: cfg.sensor.width_m,
        accelerometer_x_m: cfg.accelerometer.position_m,
        accelerometer_size_m: 0.015,
    }
}

/// A logged `/twin/shape` message as the renderer's frame, with caption lines.
pub fn shape_frame(s: &hw::log::TwinShape, labels: Vec<String>) -> Frame {
    Frame {
        time_s: s.t_s,
        actuator_v: s.actuator_v,
        segment_length_m: s.segment_length_m,
        segments: s
            .poses
            .iter()
            .map(|p| SegmentPose {
                x_m: p.x_m,
                z_m: p.z_m,
                angle_rad: p.angle_rad,
            })
            .collect(),
        labels,
    }
}

/// Segment poses of a centreline given at N + 1 points (clamp … tip).
pub fn poses_from_points(x_m: &[f64], z_m: &[f64]) -> Vec<SegmentPose> {
    x_m.windows(2)
        .zip(z_m.windows(2))
        .map(|(x, z)| {
            let (dx, dz) = (x[1] - x[0], z[1] - z[0]);
            let ang = dz.atan2(dx);
            SegmentPose {
                x_m: 0.5 * (x[0] + x[1]),
                z_m: 0.5 * (z[0] + z[1]),
                angle_rad: ang,
            }
        })
        .collect()
}

/// Video settings shared by the render commands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VideoSpec {
    /// Frame width.
    pub width: u32,
    /// Frame height.
    pub height: u32,
    /// Encoder settings.
    pub video: VideoOptions,
    /// Camera.
    pub camera: CameraPreset,
    /// Show a progress bar on stderr.
    pub progress: bool,
    /// Video length: seconds per mode for mode videos (default [`MODE_SECONDS`]); for run
    /// videos the most video seconds to write (default: the whole log).
    pub duration_s: Option<f64>,
}

/// What a render produced, for the CLI and `bench`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RenderReport {
    /// Frames.
    pub frames: u64,
    /// Video duration.
    pub duration_s: f64,
    /// Wall time.
    pub wall_s: f64,
    /// Adapter name.
    pub adapter: String,
}

fn bar(n: u64, on: bool) -> ProgressBar {
    if !on {
        return ProgressBar::hidden();
    }
    let b = ProgressBar::new(n);
    if let Ok(s) =
        ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} frames, {per_sec}, eta {eta}")
    {
        b.set_style(s.progress_chars("=> "));
    }
    b
}

/// Physical tip amplitude of the mode animations (m): small, so the shapes stay linear and
/// the segments meet; drawn with [`MODE_MAGNIFICATION`].
pub const MODE_TIP_AMPLITUDE_M: f64 = 0.001;
/// Deflection magnification of the mode animations (0.12 m on screen at the tip).
pub const MODE_MAGNIFICATION: f64 = 120.0;
/// Each mode is shown for this long.
pub const MODE_SECONDS: f64 = 3.0;
/// Each mode is shown at one cycle per this many seconds of video.
pub const MODE_DISPLAY_PERIOD_S: f64 = 1.0;

/// Frames of one mode at video time `t` within its slot.
fn mode_frame(
    cfg: &BeamConfig,
    mode: &TwinMode,
    index: usize,
    ghost_beta: Option<f64>,
    t: f64,
) -> (Frame, Overlay) {
    let tip = mode.shape.last().copied().unwrap_or(1.0);
    let norm = if tip.abs() > 1e-12 { tip } else { 1.0 };
    let phase = (2.0 * std::f64::consts::PI * t / MODE_DISPLAY_PERIOD_S).sin();
    let amp = MODE_TIP_AMPLITUDE_M * phase;
    let mut xs = vec![0.0];
    xs.extend_from_slice(&mode.shape_x_m);
    let mut zs = vec![0.0];
    zs.extend(mode.shape.iter().map(|v| amp * v / norm));
    // Joint positions and the tip: the first joint sits at the clamp (x = 0).
    if mode.shape_x_m.first().copied() == Some(0.0) {
        xs.remove(0);
        zs.remove(0);
    }
    let n = xs.len().saturating_sub(1).max(1);
    let frame = Frame {
        time_s: t,
        actuator_v: 0.0,
        segment_length_m: cfg.beam.length_m / n as f64,
        segments: poses_from_points(&xs, &zs),
        labels: vec![
            format!(
                "mode {}: {:.2} Hz (twin, tuned), zeta = {:.4}",
                index + 1,
                mode.frequency_hz,
                mode.damping_ratio
            ),
            format!(
                "shown at 1 cycle per {:.0} s ({:.1}x slower); dashed: analytic Euler-Bernoulli",
                MODE_DISPLAY_PERIOD_S,
                mode.frequency_hz * MODE_DISPLAY_PERIOD_S
            ),
        ],
    };
    let ghost = ghost_beta.map(|beta| {
        let cant = Cantilever::with_tip_mass(cfg);
        let l = cfg.beam.length_m;
        let ref_tip = cant.shape(beta, l)[0];
        (0..=100)
            .map(|k| {
                let x = l * k as f64 / 100.0;
                [x, amp * cant.shape(beta, x)[0] / ref_tip]
            })
            .collect()
    });
    (frame, Overlay { ghost, inset: None })
}

/// Render the twin's modes `which` (1-based) in sequence into `out` (`.mp4`, `.gif`, a
/// directory of PNGs), or one still at video time `still_s` when given (a `.png` path).
pub fn render_modes(
    cfg: &BeamConfig,
    modes: &[TwinMode],
    which: &[usize],
    out: &Path,
    spec: &VideoSpec,
    still_s: Option<f64>,
) -> Result<RenderReport> {
    for &m in which {
        if m == 0 || m > modes.len() {
            anyhow::bail!(
                "--modes: mode {m} is not among the {} computed (modes count from 1)",
                modes.len()
            );
        }
    }
    let per_mode_s = spec.duration_s.unwrap_or(MODE_SECONDS);
    if !(per_mode_s.is_finite() && per_mode_s > 0.0) {
        anyhow::bail!("--duration must be > 0 s, got {per_mode_s}");
    }
    let betas = Cantilever::with_tip_mass(cfg).betas(modes.len())?;
    let geo = geometry(cfg);
    let mut r = Renderer::new(spec.width, spec.height, None)?;
    let view = View {
        camera: spec.camera,
        scene: SceneOptions {
            magnification: MODE_MAGNIFICATION,
            ..Default::default()
        },
    };
    let t0 = Instant::now();
    let fps = spec.video.fps;
    if let Some(t) = still_s {
        let length_s = per_mode_s * which.len() as f64;
        if !(0.0..=length_s).contains(&t) {
            anyhow::bail!("--still {t}: the video of modes {which:?} runs 0 to {length_s} s");
        }
        let slot = ((t / per_mode_s).floor() as usize).min(which.len().saturating_sub(1));
        let m = which.get(slot).copied().unwrap_or(1) - 1;
        let (f, o) = mode_frame(
            cfg,
            &modes[m],
            m,
            betas.get(m).copied(),
            t - slot as f64 * per_mode_s,
        );
        render_frame(&mut r, &f, &geo, &view, &o)?.write_png(out)?;
        return Ok(still_report(t0, &r));
    }
    let per = (per_mode_s * fps).round().max(1.0) as u64;
    let total = per.saturating_mul(which.len() as u64);
    let adapter = r.adapter().name.clone();
    encode_video(spec, out, "modes", total, t0, adapter, |k| {
        let m = which[(k / per) as usize] - 1;
        let t = (k % per) as f64 / fps;
        let (f, o) = mode_frame(cfg, &modes[m], m, betas.get(m).copied(), t);
        Ok(render_frame(&mut r, &f, &geo, &view, &o)?)
    })
}

/// The report of a one-frame still.
fn still_report(t0: Instant, r: &Renderer) -> RenderReport {
    RenderReport {
        frames: 1,
        duration_s: 0.0,
        wall_s: t0.elapsed().as_secs_f64(),
        adapter: r.adapter().name.clone(),
    }
}

/// The most frames one video or folder of PNG frames gets.
pub const MAX_VIDEO_FRAMES: u64 = 54_000;

/// Refuse more than [`MAX_VIDEO_FRAMES`] (#24 item 10: `--speed 1e-12` wrote PNGs without
/// end), before a renderer is made.
fn check_frames(n: u64) -> Result<()> {
    if n > MAX_VIDEO_FRAMES {
        anyhow::bail!(
            "{n} frames to render: at most {MAX_VIDEO_FRAMES} (30 minutes at 30 fps); raise \
             --speed, or shorten with --duration, or lower --fps"
        );
    }
    Ok(())
}

/// Encode `n` frames made by `frame(k)` into `out` (encoder on its own thread), with a
/// progress bar labelled `label`.
fn encode_video(
    spec: &VideoSpec,
    out: &Path,
    label: &'static str,
    n: u64,
    t0: Instant,
    adapter: String,
    mut frame: impl FnMut(u64) -> Result<RgbaImage>,
) -> Result<RenderReport> {
    check_frames(n)?;
    let pb = bar(n, spec.progress);
    pb.set_message(label);
    let mut w: Box<dyn VideoWriter> = Box::new(render::video::BackgroundWriter::open(
        out,
        spec.width,
        spec.height,
        spec.video,
    )?);
    for k in 0..n {
        w.push(&frame(k)?)?;
        pb.inc(1);
    }
    pb.finish_and_clear();
    let stats = w.finish()?;
    Ok(RenderReport {
        frames: stats.frames,
        duration_s: stats.duration_s,
        wall_s: t0.elapsed().as_secs_f64(),
        adapter,
    })
}

/// A "nice" magnification (1, 2, 5 × 10ⁿ) showing `max_deflection_m` as about 0.12 m.
pub fn auto_magnification(max_deflection_m: f64) -> f64 {
    if max_deflection_m <= 0.0 || !max_deflection_m.is_finite() {
        return 1.0;
    }
    let raw = (0.12 / max_deflection_m).max(1.0);
    let e = raw.log10().floor();
    let base = 10f64.powf(e);
    let m = raw / base;
    let nice = if m >= 5.0 {
        5.0
    } else if m >= 2.0 {
        2.0
    } else {
        1.0
    };
    nice * base
}

/// Render a run log's `/twin/shape` channel at `speed` (video seconds per simulated second:
/// 0.25 = four times slower) into `out`, or one still at simulated time `still_s`.
pub fn render_log(
    log: &RunLog,
    cfg: &BeamConfig,
    out: &Path,
    spec: &VideoSpec,
    speed: f64,
    still_s: Option<f64>,
) -> Result<RenderReport> {
    if !(speed.is_finite() && speed > 0.0) {
        anyhow::bail!("--speed must be > 0, got {speed}");
    }
    if log.shapes.is_empty() {
        anyhow::bail!(
            "the log has no /twin/shape channel, so there is no beam to draw (a rig log without \
             the twin's shape, or a run with --shape-rate-hz 0)"
        );
    }
    let geo = geometry(cfg);
    let max_z = log
        .shapes
        .iter()
        .flat_map(|s| s.poses.iter().map(|p| p.z_m.abs()))
        .fold(0.0, f64::max);
    let mag = auto_magnification(max_z);
    let law = log.meta.as_ref().map_or("?".to_string(), |m| m.law.clone());
    let exc = log
        .meta
        .as_ref()
        .map_or(String::new(), |m| m.excitation.clone());
    let inset = Inset {
        traces: vec![
            Trace {
                label: "accelerometer (V)".into(),
                rgb: [30, 80, 200],
                t_s: log.samples.iter().map(|s| s.t_s).collect(),
                values: log.samples.iter().map(|s| s.accel_v).collect(),
            },
            Trace {
                label: "actuator (V)".into(),
                rgb: [200, 40, 40],
                t_s: log.commands.iter().map(|c| c.t_s).collect(),
                values: log
                    .commands
                    .iter()
                    .map(|c| c.amp_v.unwrap_or(c.dac_v))
                    .collect(),
            },
        ],
        window_s: 2.0,
    };
    let overlay = Overlay {
        ghost: None,
        inset: Some(inset),
    };
    let view = View {
        camera: spec.camera,
        scene: SceneOptions {
            magnification: mag,
            ..Default::default()
        },
    };
    let frame_at = |t: f64| -> Frame {
        // Nearest logged shape at or before t.
        let i = log
            .shapes
            .partition_point(|s| s.t_s <= t)
            .saturating_sub(1)
            .min(log.shapes.len() - 1);
        let s = &log.shapes[i];
        shape_frame(
            s,
            vec![
                format!("t = {:.3} s   controller: {law}   excitation: {exc}", s.t_s),
                format!("actuator {:+.0} V   playback x{speed}", s.actuator_v),
            ],
        )
    };
    let t_end = log.shapes.last().map_or(0.0, |s| s.t_s);
    let fps = spec.video.fps;
    // Saturating: `--speed 1e-12` gives u64::MAX frames, refused by the bound below.
    let mut n = (((t_end / speed) * fps).floor() as u64).saturating_add(1);
    if let Some(d) = spec.duration_s {
        if !(d.is_finite() && d > 0.0) {
            anyhow::bail!("--duration must be > 0 s, got {d}");
        }
        n = n.min((d * fps).round().max(1.0) as u64);
    }
    if still_s.is_none() {
        check_frames(n)?;
    }
    let mut r = Renderer::new(spec.width, spec.height, None)?;
    let t0 = Instant::now();
    if let Some(t) = still_s {
        let (first, last) = (
            log.shapes.first().map_or(0.0, |s| s.t_s),
            log.shapes.last().map_or(0.0, |s| s.t_s),
        );
        if !(first..=last).contains(&t) {
            anyhow::bail!("--still {t}: the log's /twin/shape runs {first} to {last} s");
        }
        render_frame(&mut r, &frame_at(t), &geo, &view, &overlay)?.write_png(out)?;
        return Ok(still_report(t0, &r));
    }
    let adapter = r.adapter().name.clone();
    encode_video(spec, out, "run", n, t0, adapter, |k| {
        let t = k as f64 / fps * speed;
        Ok(render_frame(&mut r, &frame_at(t), &geo, &view, &overlay)?)
    })
}

/// `bench` numbers for rendering and encoding at one size.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RenderBench {
    /// Adapter name and backend.
    pub adapter: String,
    /// Frame size.
    pub width: u32,
    /// Frame size.
    pub height: u32,
    /// Frames per measurement.
    pub frames: u64,
    /// Frames rendered (3D + overlays + readback) per second.
    pub render_fps: f64,
    /// Frames encoded to H.264/MP4 per second (pre-rendered frames).
    pub encode_fps: f64,
    /// Frames rendered and encoded per second, end to end (encoder on its own thread).
    pub render_encode_fps: f64,
}

/// Time `frames` frames of a tapped-beam run with the inset at `width` × `height`.
pub fn bench_render(cfg: &BeamConfig, width: u32, height: u32, frames: u64) -> Result<RenderBench> {
    let params = twin::model::tuned_params(cfg)?;
    let dir = std::env::temp_dir().join(format!("beamtwin-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let log_path = dir.join("run.mcap");
    let fps = 30.0;
    twin::runs::simulate(
        cfg,
        &params,
        &twin::runs::RunSpec {
            controller: None,
            excitation: twin::model::Excitation::Tap { impulse_n_s: 0.01 },
            duration_s: frames as f64 / fps * 0.25 + 0.1,
            shape_rate_hz: 125.0,
            log_path: Some(log_path.clone()),
            model: Default::default(),
        },
    )?;
    let log = hw::log::read_log(&log_path)?;
    let spec = VideoSpec {
        width,
        height,
        video: VideoOptions {
            fps,
            bitrate_bps: 4_000_000,
        },
        camera: CameraPreset::Side,
        progress: false,
        duration_s: None,
    };
    // Render only (frames kept for the encode-only pass).
    let geo = geometry(cfg);
    let mut r = Renderer::new(width, height, None)?;
    let adapter = format!("{} ({})", r.adapter().name, r.adapter().backend);
    let view = View {
        camera: CameraPreset::Side,
        scene: SceneOptions {
            magnification: 20.0,
            ..Default::default()
        },
    };
    let overlay = Overlay::default();
    let mut imgs = Vec::with_capacity(frames as usize);
    let t0 = Instant::now();
    for k in 0..frames {
        let s = &log.shapes[(k as usize).min(log.shapes.len() - 1)];
        let f = shape_frame(s, vec![format!("t = {:.3} s", s.t_s)]);
        imgs.push(render_frame(&mut r, &f, &geo, &view, &overlay)?);
    }
    let render_s = t0.elapsed().as_secs_f64();
    drop(r);
    let mp4 = dir.join("encode.mp4");
    let t1 = Instant::now();
    let mut w = open_writer(&mp4, width, height, spec.video)?;
    for img in &imgs {
        w.push(img)?;
    }
    w.finish()?;
    let encode_s = t1.elapsed().as_secs_f64();
    drop(imgs);
    let e2e = render_log(
        &log,
        cfg,
        &dir.join("e2e.mp4"),
        &spec,
        (log.shapes.last().map_or(1.0, |s| s.t_s) * fps / frames as f64).max(1e-3),
        None,
    )?;
    std::fs::remove_dir_all(&dir).ok();
    Ok(RenderBench {
        adapter,
        width,
        height,
        frames,
        render_fps: frames as f64 / render_s,
        encode_fps: frames as f64 / encode_s,
        render_encode_fps: e2e.frames as f64 / e2e.wall_s,
    })
}
