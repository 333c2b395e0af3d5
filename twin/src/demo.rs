//! `beamtwin demo`: the paper's experiment set on the default rig, end to end.
//!
//! 1. identification runs (§4.2): a tap for mode 1, a persistent sine at f₂ for mode 2, each
//!    logged and identified (f, ζ, φ, Δt), with spectrum and Lissajous plots;
//! 2. control runs (§4.3) from the same tap: open loop, APF, switching VSC, saturated VSC, the
//!    combined law, PPF, and APF with Δt = 0; each logged and plotted;
//! 3. one comparison table.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::config::BeamConfig;
use crate::error::TwinError;
use crate::excitation::Excitation;
use crate::log_identify::{combine, identify_log, Identification};
use crate::metrics::RunSummary;
use crate::run::{simulate, tuned_params, ControllerSpec, RunSpec};

/// The control runs of the demo: (run name, preset controller or `None` for open loop).
pub const CONTROL_RUNS: [(&str, Option<&str>); 7] = [
    ("open_loop", None),
    ("apf", Some("apf")),
    ("vsc_switching", Some("vsc_switching")),
    ("vsc_saturated", Some("vsc_saturated")),
    ("apf_vsc", Some("apf_vsc")),
    ("ppf", Some("ppf")),
    ("apf_no_delay", Some("apf_no_delay")),
];

/// Tap for the control runs (N·s) and their length.
pub const CONTROL_TAP_N_S: f64 = 0.01;
/// Control-run length.
pub const CONTROL_DURATION_S: f64 = 10.0;
/// Identification: a gentle tap (no clipping) and its record length.
pub const ID_TAP_N_S: f64 = 0.004;
/// Identification tap record.
pub const ID_TAP_DURATION_S: f64 = 20.0;
/// Identification sine record (the last 3 s are analysed).
pub const ID_SINE_DURATION_S: f64 = 8.0;

/// What the demo produced.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct DemoReport {
    /// Identification from the twin's logs.
    pub identification: Identification,
    /// One summary per control run, in [`CONTROL_RUNS`] order.
    pub runs: Vec<RunSummary>,
    /// Files written.
    pub files: Vec<PathBuf>,
    /// Why the videos were not made, when they were asked for but no graphics adapter exists.
    pub video_skipped: Option<String>,
}

fn controller_spec(name: Option<&str>) -> Result<Option<ControllerSpec>, TwinError> {
    match name {
        None => Ok(None),
        Some(n) => {
            let text = crate::presets::controller(n).ok_or_else(|| TwinError::Config {
                key: "controller".into(),
                message: format!("no shipped controller `{n}`"),
            })?;
            Ok(Some(ControllerSpec::from_toml(text)?))
        }
    }
}

/// Run the whole set, writing under `out`; `progress` hears about each step. With `video`,
/// also render the mode-shape video and the saturated-VSC run's video into `out/videos/`.
pub fn run_demo(
    cfg: &BeamConfig,
    out: &Path,
    video: bool,
    mut progress: impl FnMut(usize, usize, &str),
) -> Result<DemoReport, TwinError> {
    let params = tuned_params(cfg)?;
    let runs_dir = out.join("runs");
    let plots_dir = out.join("plots");
    for d in [&runs_dir, &plots_dir] {
        std::fs::create_dir_all(d).map_err(|e| TwinError::Io {
            path: d.display().to_string(),
            source: e,
        })?;
    }
    let total = 2 + CONTROL_RUNS.len() + if video { 2 } else { 0 };
    let mut files = Vec::new();
    let dt = cfg.twin.tick_s;
    let f2 = cfg.targets.frequencies_hz[1];
    let split = (cfg.targets.frequencies_hz[0] * f2).sqrt();

    // §4.2 identification runs.
    let mut id_results = Vec::new();
    for (i, (name, exc, dur)) in [
        (
            "id_tap",
            Excitation::Tap {
                impulse_n_s: ID_TAP_N_S,
            },
            ID_TAP_DURATION_S,
        ),
        (
            "id_sine_f2",
            Excitation::Sine {
                frequency_hz: f2,
                amplitude_v: cfg.excitation.sine_amplitude_v,
                ramp_s: cfg.excitation.sine_ramp_s,
            },
            ID_SINE_DURATION_S,
        ),
    ]
    .into_iter()
    .enumerate()
    {
        progress(
            i + 1,
            total,
            &format!("identification run {name} ({})", exc.label()),
        );
        let log_path = runs_dir.join(format!("{name}.mcap"));
        let r = simulate(
            cfg,
            &params,
            &RunSpec {
                controller: None,
                excitation: exc,
                duration_s: dur,
                shape_rate_hz: 50.0,
                log_path: Some(log_path.clone()),
            },
        )?;
        let log = hw::log::read_log(&log_path)?;
        let ids = identify_log(&log, split)?;
        let tr = &r.trace;
        let spec_png = plots_dir.join(format!("{name}_spectrum.png"));
        let marks: Vec<f64> = ids.iter().map(|m| m.frequency_hz).collect();
        crate::plots::spectrum(
            &spec_png,
            &format!("{name}: accelerometer spectrum (Fig. 7b)"),
            &tr.accel_v,
            dt,
            50.0,
            &marks,
        )?;
        // Lissajous over the analysed stretch: after the tap's first second, or the sine's last 3 s.
        let n = tr.t_s.len();
        let (a, b) = if name == "id_tap" {
            let s = (1.0 / dt) as usize;
            (s.min(n), (s + (4.0 / dt) as usize).min(n))
        } else {
            (n.saturating_sub((3.0 / dt) as usize), n)
        };
        let lis_png = plots_dir.join(format!("{name}_lissajous.png"));
        let label = ids
            .iter()
            .map(|m| format!("mode {}: phi = {:.1} deg", m.mode, m.phase_lag_deg))
            .collect::<Vec<_>>()
            .join(", ");
        crate::plots::lissajous(
            &lis_png,
            &format!("{name}: Lissajous ({label})"),
            &tr.pzt_sensor_v[a..b],
            &tr.accel_v[a..b],
        )?;
        files.extend([log_path, spec_png, lis_png]);
        id_results.extend(ids);
    }
    let identification = combine(id_results);

    // §4.3 control runs from the same tap.
    let mut runs = Vec::new();
    for (i, (name, preset)) in CONTROL_RUNS.iter().enumerate() {
        progress(3 + i, total, &format!("control run {name}"));
        let log_path = runs_dir.join(format!("{name}.mcap"));
        let r = simulate(
            cfg,
            &params,
            &RunSpec {
                controller: controller_spec(*preset)?,
                excitation: Excitation::Tap {
                    impulse_n_s: CONTROL_TAP_N_S,
                },
                duration_s: CONTROL_DURATION_S,
                shape_rate_hz: 50.0,
                log_path: Some(log_path.clone()),
            },
        )?;
        let png = plots_dir.join(format!("{name}.png"));
        crate::plots::time_response(
            &png,
            &format!("{name}: tip response and control voltage"),
            &r.trace.t_s,
            &r.trace.accel_v,
            &r.trace.amp_v,
        )?;
        files.extend([log_path, png]);
        runs.push(RunSummary {
            law: name.to_string(),
            ..r.summary
        });
    }
    let mut video_skipped = None;
    if video {
        match render_videos(cfg, &params, out, &runs_dir, total, &mut progress) {
            Ok(v) => files.extend(v),
            // No adapter is the machine, not the run: everything else is written; say so.
            Err(TwinError::Render(e @ render::RenderError::NoAdapter { .. })) => {
                video_skipped = Some(e.to_string())
            }
            Err(e) => return Err(e),
        }
    }
    Ok(DemoReport {
        identification,
        runs,
        files,
        video_skipped,
    })
}

fn render_videos(
    cfg: &BeamConfig,
    params: &crate::chain::JointParams,
    out: &Path,
    runs_dir: &Path,
    total: usize,
    progress: &mut impl FnMut(usize, usize, &str),
) -> Result<Vec<PathBuf>, TwinError> {
    let mut files = Vec::new();
    {
        let dir = out.join("videos");
        std::fs::create_dir_all(&dir).map_err(|e| TwinError::Io {
            path: dir.display().to_string(),
            source: e,
        })?;
        let spec = crate::video::VideoSpec {
            width: 1280,
            height: 720,
            video: render::video::VideoOptions::default(),
            camera: render::CameraPreset::Side,
            progress: false,
            duration_s: None,
        };
        progress(total - 1, total, "video: mode shapes 1-3");
        let mut beam = crate::chain::Beam::with_params(cfg, cfg.twin.segments, params.clone())?;
        let modes = crate::modal::twin_modes(&mut beam, 3)?;
        let p = dir.join("modes.mp4");
        crate::video::render_modes(cfg, &modes, &[1, 2, 3], &p, &spec, None)?;
        files.push(p);
        progress(total, total, "video: saturated VSC run at half speed");
        let log = hw::log::read_log(&runs_dir.join("vsc_saturated.mcap"))?;
        let p = dir.join("vsc_saturated.mp4");
        crate::video::render_log(&log, cfg, &p, &spec, DEMO_VIDEO_SPEED, None)?;
        files.push(p);
    }
    Ok(files)
}

/// Playback speed of the demo's run video.
pub const DEMO_VIDEO_SPEED: f64 = 0.5;

/// A number to `prec` decimals, or `-` when there is none (every table's missing value).
pub(crate) fn opt(v: Option<f64>, prec: usize) -> String {
    v.map_or_else(|| "-".to_string(), |x| format!("{x:.prec$}"))
}

/// The comparison table.
pub fn table(runs: &[RunSummary]) -> String {
    let mut s = format!(
        "{:<14} {:>11} {:>13} {:>10} {:>10} {:>11} {:>7}\n",
        "run", "settle_5%_s", "resid_5s_V", "peak_V", "rms_V", "chattering", "stable"
    );
    for r in runs {
        s += &format!(
            "{:<14} {:>11} {:>13} {:>10} {:>10} {:>11.4} {:>7}\n",
            r.law,
            r.settling_time_s
                .map_or_else(|| format!(">{:.0}", r.duration_s), |t| format!("{t:.2}")),
            opt(r.residual_after_5s_v, 4),
            opt(r.peak_amp_v, 1),
            opt(r.rms_amp_v, 1),
            r.chattering_index,
            if r.stable { "yes" } else { "NO" }
        );
    }
    s
}

/// The identification table.
pub fn identification_table(id: &Identification) -> String {
    let mut s = format!(
        "{:<5} {:>10} {:>9} {:>12} {:>11} {:>11} {:>11} {:>9} {:>8}\n",
        "mode", "f_Hz", "zeta", "phi_deg", "dt_ms", "source", "ERA_f_Hz", "ERA_zeta", "ERA_q"
    );
    for m in &id.modes {
        let (ef, ez, eq) = match &m.era {
            Some(e) => (
                format!("{:.4}", e.frequency_hz),
                format!("{:.5}", e.damping_ratio),
                format!("{:.2}", e.quality),
            ),
            None => ("-".into(), "-".into(), "-".into()),
        };
        s += &format!(
            "{:<5} {:>10.4} {:>9} {:>12.2} {:>11.2} {:>11} {:>11} {:>9} {:>8}\n",
            m.mode,
            m.frequency_hz,
            opt(m.damping_ratio, 5),
            m.phase_lag_deg,
            m.phase_time_ms,
            m.source,
            ef,
            ez,
            eq
        );
    }
    if let Some(d) = id.delta_phi1_deg {
        s += &format!("Eq. 51: residual mode-1 lag after compensation = {d:.2} deg\n");
    }
    if let Some(c) = id.compensation_ms {
        s += &format!("phase-shift time to compensate mode 2: dt = {c:.1} ms\n");
    }
    s
}
