//! `beamtwin bench`: real-time factor of the twin, render/encode rates, compare's time.

use anyhow::Result;

use crate::args::{non_negative, positive, print_json_or, RigArg};

/// Real-time factor of the twin for N = 10, 20, 40, 80 with the default physics settings: the
/// rapier chain on stock rapier and on the rig's engine side by side, and the linear twin.
#[derive(clap::Args)]
#[command(
    after_help = "Examples:\n  beamtwin bench --json\n  beamtwin bench --engines stock,columns,merged,explicit,reuse --sim-s 2 --render-frames 0 --compare-hours 0 --sweep-runs 0"
)]
pub struct Args {
    #[command(flatten)]
    rig: RigArg,
    /// Simulated seconds per run.
    #[arg(long, default_value_t = 10.0, value_parser = positive)]
    sim_s: f64,
    /// Segment counts to time.
    #[arg(long, value_delimiter = ',', default_values_t = vec![10, 20, 40, 80])]
    segments: Vec<usize>,
    /// rapier engines to time the chain on, side by side (stock, columns, merged, explicit,
    /// reuse: each step of the vendored patch on top of the one before); default: stock and
    /// the rig's `twin.engine`.
    #[arg(long, value_delimiter = ',', value_parser = twin::config::RapierEngine::parse)]
    engines: Vec<twin::config::RapierEngine>,
    /// Frames for the render/encode measurement at 1280x720 (0 skips it).
    #[arg(long, default_value_t = 120)]
    render_frames: u64,
    /// Length of the two synthetic 500 Hz logs `compare` is timed on (hours; 0 skips it).
    #[arg(long, default_value_t = 1.0, value_parser = non_negative)]
    compare_hours: f64,
    /// Runs of the Monte-Carlo sweep timed on 1 and on 2 threads (0 skips it).
    #[arg(long, default_value_t = 2000)]
    sweep_runs: usize,
    /// A paced, live-streamed run with no viewer and with a viewer that reads nothing for
    /// this long (s), side by side: the loop's tick jitter and missed ticks (0 skips it).
    #[arg(long, default_value_t = 0.0, value_parser = crate::args::ranged(0.0, crate::args::MAX_WAIT_S))]
    live_stall_s: f64,
    /// A paced APF run on the linear twin under the random drive, this long (s), without and
    /// with --shadow side by side: the loop's tick jitter and missed ticks, and the shadow's
    /// cost per tick (0 skips it).
    #[arg(long, default_value_t = 0.0, value_parser = crate::args::ranged(0.0, twin::runs::simulate::MAX_RUN_S))]
    shadow_s: f64,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

/// Run it.
pub fn run(a: Args) -> Result<()> {
    // Bounds before any work (#24 item 10: `--compare-hours 1e9` was taken).
    if a.compare_hours > twin::bench::MAX_COMPARE_HOURS {
        anyhow::bail!(
            "invalid --compare-hours: {} h: at most {} h (two synthetic logs of 1.8 M samples per hour)",
            a.compare_hours,
            twin::bench::MAX_COMPARE_HOURS
        );
    }
    let cfg = a.rig.load()?;
    let engines = if a.engines.is_empty() {
        let mut e = vec![twin::config::RapierEngine::Stock];
        if cfg.twin.engine != twin::config::RapierEngine::Stock {
            e.push(cfg.twin.engine);
        }
        e
    } else {
        a.engines.clone()
    };
    let mut report = twin::bench::run(&cfg, &a.segments, &engines, a.sim_s)?;
    if a.render_frames > 0 {
        match crate::video::bench_render(&cfg, 1280, 720, a.render_frames) {
            Ok(b) => {
                report.render.render_fps = Some(b.render_fps);
                report.render.encode_fps = Some(b.encode_fps);
                report.render.render_encode_fps = Some(b.render_encode_fps);
                report.render.render_adapter = Some(b.adapter);
            }
            Err(e) => report.render.render_error = Some(e.to_string()),
        }
    }
    if a.compare_hours > 0.0 {
        let dir = std::env::temp_dir().join(format!("beamtwin-bench-{}", std::process::id()));
        let r = twin::bench::compare_bench(&dir, a.compare_hours);
        std::fs::remove_dir_all(&dir).ok();
        report.compare = Some(r?);
    }
    if a.sweep_runs > 0 {
        let dir = std::env::temp_dir().join(format!("beamtwin-bench-sweep-{}", std::process::id()));
        let r = twin::bench::sweep_bench(&dir, a.sweep_runs);
        std::fs::remove_dir_all(&dir).ok();
        report.sweep = Some(r?);
    }
    if a.live_stall_s > 0.0 {
        report.live = Some(crate::live_bench::bench(&cfg, a.live_stall_s)?);
    }
    if a.shadow_s > 0.0 {
        let dir =
            std::env::temp_dir().join(format!("beamtwin-bench-shadow-{}", std::process::id()));
        let r = twin::bench::shadow_bench(&cfg, a.shadow_s, &dir);
        std::fs::remove_dir_all(&dir).ok();
        report.shadow = Some(r?);
    }
    print_json_or(a.json, &report, || {
        let mut s = format!(
            "{:>8} {:>9} {:>8} {:>10} {:>11} {:>12} {:>10} {:>10} {:>10} {:>10}\n",
            "model",
            "engine",
            "segments",
            "substep_s",
            "substep_us",
            "real_time_x",
            "tick_us",
            "loop_rt_x",
            "step_vs_st",
            "loop_vs_st"
        );
        let ratio = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{v:.2}x"));
        for r in &report.runs {
            s += &format!(
                "{:>8} {:>9} {:>8} {:>10} {:>11.2} {:>12.2} {:>10.2} {:>10.2} {:>10} {:>10}\n",
                r.model,
                r.engine.as_deref().unwrap_or("-"),
                r.segments,
                r.substep_s,
                r.substep_us,
                r.real_time_factor,
                r.tick_us,
                r.loop_real_time_factor,
                ratio(r.step_speedup_vs_stock),
                ratio(r.loop_speedup_vs_stock)
            );
        }
        match (&report.render.render_adapter, &report.render.render_error) {
            (Some(ad), _) => s += &format!(
                "render 1280x720 on {ad}: render {:.1} fps, encode {:.1} fps, render+encode {:.1} fps\n",
                report.render.render_fps.unwrap_or(0.0),
                report.render.encode_fps.unwrap_or(0.0),
                report.render.render_encode_fps.unwrap_or(0.0)
            ),
            (None, Some(e)) => s += &format!("render: not measured: {e}\n"),
            _ => {}
        }
        if let Some(c) = &report.compare {
            s += &format!(
                "compare of two {} h 500 Hz logs ({} samples each): {:.2} s (read {:.2} s, analyse {:.2} s, report {:.2} s)\n",
                c.hours, c.samples, c.total_s, c.read_s, c.analyse_s, c.report_s
            );
        }
        if let Some(w) = &report.sweep {
            s += &format!(
                "sweep of {} linear-twin runs ({} s each): {:.0} runs/s on 1 thread, {:.0} on 2 ({:.2}×); same rows: {}\n",
                w.runs, w.duration_s, w.jobs1_runs_per_s, w.jobs2_runs_per_s, w.speedup, w.same_rows
            );
        }
        let row = |what: &str, t: &twin::runs::simulate::PacedTiming| {
            format!(
                "  {what:<22} jitter p50/p99/max {:.0}/{:.0}/{:.0} us, latency p99 {:.0} us, missed {}\n",
                t.jitter.p50_us, t.jitter.p99_us, t.jitter.max_us, t.latency.p99_us, t.missed_ticks
            )
        };
        if let Some(l) = &report.live {
            s += &format!(
                "live run, {} ticks paced, viewer stalled {} s: p99 jitter ratio {:.2}; the stalled viewer got {} of {} messages\n",
                l.without_viewer.ticks, l.stall_s, l.p99_jitter_ratio, l.stalled_viewer.received, l.stalled_viewer.published
            );
            s += &row("idle loop (the floor)", &l.idle_loop);
            s += &row("no viewer", &l.without_viewer);
            s += &row("stalled viewer", &l.with_stalled_viewer);
        }
        if let Some(b) = &report.shadow {
            s += &format!(
                "shadow, {} s paced (APF, linear twin, random drive): p99 jitter ratio {:.2}, missed ticks added {}; filter {:.1} us/tick ({} states), tracker {:.1} us/tick ({} estimates over 50 s, {} ms each); {} alarms\n",
                b.duration_s, b.p99_jitter_ratio, b.missed_ticks_added, b.filter_us_per_tick, b.shadow_states, b.tracker_us_per_tick,
                b.tracker_estimates, b.tracker_ms_per_estimate.map_or("-".to_string(), |m| format!("{m:.0}")), b.alarms
            );
            s += &row("idle loop (the floor)", &b.idle_loop);
            s += &row("without shadow", &b.without_shadow);
            s += &row("with shadow", &b.with_shadow);
        }
        s
    })
}
