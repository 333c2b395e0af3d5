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
    Ok(BenchReport { runs })
}
