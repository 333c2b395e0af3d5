//! `beamtwin demo`: the paper's experiment set on the default rig, end to end.
//!
//! 1. identification runs (§4.2): a tap for mode 1, a persistent sine at f₂ for mode 2, each
//!    logged and identified (f, ζ, φ, Δt), with spectrum and Lissajous plots;
//! 2. control runs (§4.3) from the same tap: open loop, APF, switching VSC, saturated VSC, the
//!    combined law, PPF, and APF with Δt = 0; each logged and plotted;
//! 3. one comparison table.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::config::resolve;
use crate::config::BeamConfig;
use crate::error::TwinError;
use crate::ident::from_log::{combine, identify_log, Identification};
use crate::model::excitation::Excitation;
use crate::model::tuned_params;
use crate::runs::metrics::RunSummary;
use crate::runs::simulate::simulate_until;
use crate::runs::RunSpec;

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

/// Run the whole set, writing under `out`; `progress(step, total, what)` hears about each step,
/// counting `later_steps` more that the caller takes after this (the videos, drawn by the
/// command line).
///
/// `stop` (set by Ctrl-C/SIGTERM) ends the demo at once: the run in progress stops at its next
/// tick with its log finalised, and the demo returns an error naming what was written.
pub fn run_demo(
    cfg: &BeamConfig,
    out: &Path,
    later_steps: usize,
    stop: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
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
    // One logged run of the set; a signal ends the demo with the run's log finalised.
    let logged_run = |name: &str,
                      controller,
                      excitation,
                      duration_s|
     -> Result<(crate::runs::RunResult, PathBuf), TwinError> {
        let log_path = runs_dir.join(format!("{name}.mcap"));
        let spec = RunSpec {
            controller,
            excitation,
            duration_s,
            shape_rate_hz: 50.0,
            log_path: Some(log_path.clone()),
            model: Default::default(),
        };
        let r = simulate_until(cfg, &params, &spec, stop.clone(), None)?;
        if r.stopped_by_signal {
            return Err(TwinError::Argument {
                name: "signal",
                message: format!(
                    "demo stopped by a signal; {} finalised (the demo's earlier logs and plots are complete)",
                    log_path.display()
                ),
            });
        }
        Ok((r, log_path))
    };
    let total = 2 + CONTROL_RUNS.len() + later_steps;
    let mut files = Vec::new();
    let dt = cfg.twin.tick_s;
    let mode_hz = |k: usize| {
        params.model_hz(k).ok_or_else(|| {
            TwinError::Build(format!(
                "the twin has no mode {k} below the Nyquist frequency"
            ))
        })
    };
    let f2 = mode_hz(2)?;
    let split = (mode_hz(1)? * f2).sqrt();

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
                // At the twin's f2 to 0.1 mHz (its half-power band is 2ζf ≈ 0.16 Hz wide): the
                // label reads `sine:16.41:1`, not the calibration's last digits.
                frequency_hz: (f2 * 1e4).round() / 1e4,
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
        let (r, log_path) = logged_run(name, None, exc, dur)?;
        let log = hw::log::read_log(&log_path)?;
        let ids = identify_log(&log, split)?.modes;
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
        let (r, log_path) = logged_run(
            name,
            resolve(preset.unwrap_or("none"))?,
            Excitation::Tap {
                impulse_n_s: CONTROL_TAP_N_S,
            },
            CONTROL_DURATION_S,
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
    Ok(DemoReport {
        identification,
        runs,
        files,
        video_skipped: None,
    })
}
