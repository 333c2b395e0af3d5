//! `beamtwin bench`: the twin's real-time factor (simulated seconds per wall-clock second).

use std::time::Instant;

use serde::Serialize;

use crate::chain::Beam;
use crate::config::BeamConfig;
use crate::error::TwinError;

/// One benchmark run.
#[derive(Debug, Clone, Serialize)]
pub struct BenchRun {
    /// Segments N.
    pub segments: usize,
    /// Physics substep h.
    pub substep_s: f64,
    /// Simulated seconds per wall second, stepping a tapped beam tick by tick.
    pub real_time_factor: f64,
    /// Wall time per control tick (µs).
    pub tick_us: f64,
}

/// The `bench --json` document.
#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    /// One entry per N.
    pub runs: Vec<BenchRun>,
    /// Frames rendered per second at 1280×720 (`None` without an adapter; see `render_error`).
    pub render_fps: Option<f64>,
    /// Frames encoded (H.264/MP4) per second at 1280×720.
    pub encode_fps: Option<f64>,
    /// Frames rendered and encoded per second, end to end.
    pub render_encode_fps: Option<f64>,
    /// The adapter that rendered.
    pub render_adapter: Option<String>,
    /// Why the render numbers are missing, if they are.
    pub render_error: Option<String>,
}

/// Time `sim_s` simulated seconds of a tapped, tuned beam for each N (tuning excluded).
pub fn run(cfg: &BeamConfig, segments: &[usize], sim_s: f64) -> Result<BenchReport, TwinError> {
    let mut runs = Vec::new();
    for &n in segments {
        let mut c = cfg.clone();
        if c.twin.segments != n {
            c.twin.segments = n;
            c.twin.tuning = None;
        }
        let mut beam = Beam::new(&c)?;
        let ticks = (sim_s / c.twin.tick_s).round().max(1.0) as usize;
        beam.set_tip_force(0.01 / c.twin.tick_s);
        beam.step();
        beam.set_tip_force(0.0);
        let t0 = Instant::now();
        let mut sink = 0.0;
        for _ in 0..ticks {
            sink += beam.step().tip_accel_mps2;
        }
        let wall = t0.elapsed().as_secs_f64();
        std::hint::black_box(sink);
        runs.push(BenchRun {
            segments: n,
            substep_s: c.substep_s(),
            real_time_factor: ticks as f64 * c.twin.tick_s / wall,
            tick_us: wall / ticks as f64 * 1e6,
        });
    }
    Ok(BenchReport {
        runs,
        render_fps: None,
        encode_fps: None,
        render_encode_fps: None,
        render_adapter: None,
        render_error: None,
    })
}

/// Add the render/encode numbers (`frames` frames at 1280×720) to a report.
pub fn add_render(report: &mut BenchReport, cfg: &BeamConfig, frames: u64) {
    match crate::video::bench_render(cfg, 1280, 720, frames) {
        Ok(b) => {
            report.render_fps = Some(b.render_fps);
            report.encode_fps = Some(b.encode_fps);
            report.render_encode_fps = Some(b.render_encode_fps);
            report.render_adapter = Some(b.adapter);
        }
        Err(e) => report.render_error = Some(e.to_string()),
    }
}
