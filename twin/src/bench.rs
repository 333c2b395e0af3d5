//! `beamtwin bench`: the twin's real-time factor (simulated seconds per wall-clock second) for
//! each model (the rapier chain, once per rapier engine asked for, and the linear twin), twice
//! per segment count: the bare physics step (what the integrator costs, the number #13's
//! speed target is stated in) and the whole closed loop as `simulate` runs it — the twin
//! backend (signal chain, quantisers, amplifier), the APF law and the safety stage, driven by
//! the one tick loop `hw::run_loop` (no log written). The engines run side by side in one
//! run, each against stock rapier's row of the same N.

use std::time::Instant;

use serde::Serialize;

use crate::config::{BeamConfig, RapierEngine};
use crate::error::TwinError;
use crate::model::backend::TwinBackend;
use crate::model::beam_model::BeamModel;
use crate::model::choice::TwinModel;
use crate::model::excitation::Excitation;
use crate::model::tuning::tuned_params;
use crate::runs::simulate::loop_safety;

/// One benchmark run.
#[derive(Debug, Clone, Serialize)]
pub struct BenchRun {
    /// The beam model: `rapier` (the multibody chain) or `linear` (its linearisation).
    pub model: String,
    /// The rapier engine (`twin.engine`) of a `rapier` row; `None` for the linear twin (built
    /// from the config's engine).
    pub engine: Option<String>,
    /// Segments N.
    pub segments: usize,
    /// Physics substep h.
    pub substep_s: f64,
    /// Wall time per physics substep (µs): `tick_us` / substeps.
    pub substep_us: f64,
    /// Simulated seconds per wall second, stepping a tapped beam tick by tick.
    pub real_time_factor: f64,
    /// Wall time per control tick (µs).
    pub tick_us: f64,
    /// Simulated seconds per wall second of the closed loop (twin backend + APF + safety,
    /// through `hw::run_loop`, no log).
    pub loop_real_time_factor: f64,
    /// A `rapier` row's step speed over stock rapier's at the same N (when stock ran too).
    pub step_speedup_vs_stock: Option<f64>,
    /// The same for the closed loop.
    pub loop_speedup_vs_stock: Option<f64>,
}

/// The `bench --json` document.
#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    /// One entry per N.
    pub runs: Vec<BenchRun>,
    /// Render and encode rates (`--render-frames`), in the document's top level.
    #[serde(flatten)]
    pub render: RenderNumbers,
    /// `compare` of two long logs (`--compare-hours`).
    pub compare: Option<CompareBench>,
    /// A Monte-Carlo sweep on one and on two threads (`--sweep-runs`).
    pub sweep: Option<SweepBench>,
    /// A paced live run's tick timing with no viewer and with a stalled one (`--live-stall-s`).
    pub live: Option<LiveBench>,
    /// A paced run without and with shadow mode, side by side (`--shadow-s`).
    pub shadow: Option<ShadowBench>,
}

/// Render and encode rates at 1280×720, measured by the command line (the renderer is its).
#[derive(Debug, Clone, Default, Serialize)]
pub struct RenderNumbers {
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

/// The same paced, live-streamed APF run twice, side by side: no viewer, and a viewer that
/// subscribes to every channel and then reads nothing for `stall_s`.
#[derive(Debug, Clone, Serialize)]
pub struct LiveBench {
    /// How long the viewer read nothing (s); the runs last 2 s longer.
    pub stall_s: f64,
    /// The machine's floor, measured first: as many ticks paced at the same priority with
    /// nothing in them ([`hw::realtime::idle_loop`]); its missed ticks are the machine's.
    pub idle_loop: crate::runs::simulate::PacedTiming,
    /// The run with the live server up and no viewer.
    pub without_viewer: crate::runs::simulate::PacedTiming,
    /// The run with the stalled viewer.
    pub with_stalled_viewer: crate::runs::simulate::PacedTiming,
    /// p99 jitter with the stalled viewer over p99 jitter without.
    pub p99_jitter_ratio: f64,
    /// What the stalled viewer was sent and what it had once it read again.
    pub stalled_viewer: ViewerMessages,
}

/// Messages to one viewer.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct ViewerMessages {
    /// Published while it was subscribed (every channel, every tick).
    pub published: u64,
    /// Received (the server dropped the rest).
    pub received: u64,
}

/// The shipped 10 000-rig Monte-Carlo plan (`assets/sweeps/mc_10000.toml`).
const MC_PLAN: &str = include_str!("../../assets/sweeps/mc_10000.toml");

/// A sweep's throughput, side by side on 1 and 2 threads.
#[derive(Debug, Clone, Serialize)]
pub struct SweepBench {
    /// Runs per measurement (the shipped 10 000-rig plan, cut to this many draws).
    pub runs: usize,
    /// Seconds per run (simulated).
    pub duration_s: f64,
    /// Runs per second with `--jobs 1` (the runs only: tuning and linearising excluded).
    pub jobs1_runs_per_s: f64,
    /// Runs per second with `--jobs 2`.
    pub jobs2_runs_per_s: f64,
    /// jobs2 / jobs1.
    pub speedup: f64,
    /// Wall time of the whole sweep with `--jobs 2`, report included.
    pub jobs2_total_s: f64,
    /// Whether the two runs gave the same rows, as written (they must: runs are pure in their
    /// index).
    pub same_rows: bool,
}

/// Time the Monte-Carlo plan cut to `runs` draws on 1 and 2 threads into `dir` (two folders).
pub fn sweep_bench(dir: &std::path::Path, runs: usize) -> Result<SweepBench, TwinError> {
    let text = MC_PLAN.replace("draws = 10000", &format!("draws = {}", runs.max(1)));
    let plan = crate::sweep::Plan::parse(&dir.join("mc.toml"), &text, None)?;
    let mut rates = Vec::new();
    let mut rows = Vec::new();
    let mut total = 0.0;
    for jobs in [1, 2] {
        let out = dir.join(format!("jobs{jobs}"));
        let _ = std::fs::remove_dir_all(&out);
        let t0 = Instant::now();
        let r = crate::sweep::run_sweep(
            &plan,
            &out,
            &crate::sweep::SweepOptions {
                jobs,
                shard: crate::sweep::Shard::ALL,
                stop: None,
                progress: None,
            },
        )?;
        total = t0.elapsed().as_secs_f64();
        rates.push(r.ran as f64 / r.runs_wall_s.max(1e-9));
        rows.push(r.rows.iter().map(|r| r.csv()).collect::<Vec<_>>());
    }
    Ok(SweepBench {
        runs: plan.runs(),
        duration_s: plan.duration_s,
        jobs1_runs_per_s: rates[0],
        jobs2_runs_per_s: rates[1],
        speedup: rates[1] / rates[0],
        jobs2_total_s: total,
        same_rows: rows[0] == rows[1],
    })
}

/// Time `sim_s` simulated seconds of a tapped, tuned beam for each N (tuning excluded): the
/// rapier chain once per engine in `engines` (in that order, side by side), then the linear
/// twin. The joint parameters are tuned once per N, with the config's engine, and shared.
pub fn run(
    cfg: &BeamConfig,
    segments: &[usize],
    engines: &[RapierEngine],
    sim_s: f64,
) -> Result<BenchReport, TwinError> {
    let mut runs = Vec::new();
    if let Some(n) = segments
        .iter()
        .find(|n| !crate::config::SEGMENTS.contains(n))
    {
        return Err(TwinError::Argument {
            name: "segments",
            message: format!(
                "{n} segments: must be in {}..={} (as twin.segments)",
                crate::config::SEGMENTS.start(),
                crate::config::SEGMENTS.end()
            ),
        });
    }
    // At least one tick, at most a simulated run's length (#24 item 14: `--sim-s 1e-9` printed
    // a factor over 0 ticks); the error names `sim_s`.
    let ticks =
        crate::runs::simulate::run_ticks(sim_s, cfg.twin.tick_s, crate::runs::simulate::MAX_RUN_S)
            .map_err(|e| match e {
            TwinError::Argument { message, .. } => TwinError::Argument {
                name: "sim_s",
                message,
            },
            other => other,
        })? as usize;
    for &n in segments {
        let mut c = cfg.clone();
        c.twin.segments = n;
        let params = tuned_params(&c)?;
        let first = runs.len();
        let models = engines
            .iter()
            .map(|e| (TwinModel::Rapier, Some(*e)))
            .chain([(TwinModel::Linear { modes: None }, None)]);
        for (model, engine) in models {
            let mut c = c.clone();
            if let Some(e) = engine {
                c.twin.engine = e;
            }
            // Built (and, for the linear twin, linearised) before the clock starts.
            let mut beam = model.build(&c, &params)?;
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
            let loop_wall = closed_loop_wall_s(&c, model.build(&c, &params)?, ticks)?;
            runs.push(BenchRun {
                model: model.label(),
                engine: engine.map(|e| e.name().to_string()),
                segments: n,
                substep_s: c.substep_s(),
                substep_us: wall / (ticks * c.twin.substeps) as f64 * 1e6,
                real_time_factor: ticks as f64 * c.twin.tick_s / wall,
                tick_us: wall / ticks as f64 * 1e6,
                loop_real_time_factor: ticks as f64 * c.twin.tick_s / loop_wall,
                step_speedup_vs_stock: None,
                loop_speedup_vs_stock: None,
            });
        }
        let stock = runs[first..]
            .iter()
            .find(|r| r.engine.as_deref() == Some(RapierEngine::Stock.name()))
            .map(|r| (r.real_time_factor, r.loop_real_time_factor));
        if let Some((step, whole)) = stock {
            for r in runs[first..].iter_mut().filter(|r| r.engine.is_some()) {
                r.step_speedup_vs_stock = Some(r.real_time_factor / step);
                r.loop_speedup_vs_stock = Some(r.loop_real_time_factor / whole);
            }
        }
    }
    Ok(BenchReport {
        runs,
        render: RenderNumbers::default(),
        compare: None,
        sweep: None,
        live: None,
        shadow: None,
    })
}

/// Wall seconds of `ticks` ticks of the tapped beam under APF through the one tick loop.
fn closed_loop_wall_s(
    cfg: &BeamConfig,
    beam: Box<dyn BeamModel>,
    ticks: usize,
) -> Result<f64, TwinError> {
    // "apf" is a shipped preset: `resolve` gives `None` only for "none".
    let spec = crate::config::resolve("apf")?;
    let mut law: Box<dyn controller::Controller> = match &spec {
        Some(s) => s.config.build(cfg.twin.tick_s)?,
        None => Box::new(controller::OpenLoop),
    };
    let excitation = Excitation::parse("tap", &cfg.excitation)?;
    let mut backend = TwinBackend::with_model(beam, &cfg.signal_chain, excitation)?;
    let opts = hw::LoopOptions {
        ticks: ticks as u64,
        safety: loop_safety(cfg, spec.as_ref(), f64::INFINITY),
        stop: None,
        pace: None,
    };
    let t0 = Instant::now();
    let mut sink = 0.0;
    hw::run_loop(&mut backend, law.as_mut(), &opts, |_, _, tick| {
        sink += tick.sample.accel_v;
    })?;
    let wall = t0.elapsed().as_secs_f64();
    std::hint::black_box(sink);
    Ok(wall)
}

/// `compare` of two long logs: where the time goes.
#[derive(Debug, Clone, Serialize)]
pub struct CompareBench {
    /// Length of each log.
    pub hours: f64,
    /// Samples per log.
    pub samples: usize,
    /// Reading and decoding both logs (two threads).
    pub read_s: f64,
    /// Alignment, metrics, identification of both.
    pub analyse_s: f64,
    /// Pictures, HTML, Markdown, JSON.
    pub report_s: f64,
    /// All of it: what `beamtwin compare A B --out DIR` costs.
    pub total_s: f64,
}

/// The longest synthetic logs `compare_bench` writes (h; #24 item 10: `--compare-hours 1e9`).
pub const MAX_COMPARE_HOURS: f64 = 4.0;

/// Write two synthetic `hours`-long 500 Hz logs of a randomly driven two-mode beam (B: 37 ms
/// later, 0.5 % stiffer), quantised as the rig's 12-bit A/D and D/A cards deliver them, into
/// `dir` and time `compare` with a full report on them.
pub fn compare_bench(dir: &std::path::Path, hours: f64) -> Result<CompareBench, TwinError> {
    use hw::log::{DaqCommand, DaqSample, Recorder, RunMeta};
    if !(hours > 0.0 && hours <= MAX_COMPARE_HOURS) {
        return Err(TwinError::Argument {
            name: "compare_hours",
            message: format!(
                "{hours} h: must be in (0, {MAX_COMPARE_HOURS}] h (two logs of 1.8 M samples per hour)"
            ),
        });
    }
    let dt = 0.002;
    let n = (hours * 3600.0 / dt).round() as usize;
    std::fs::create_dir_all(dir).map_err(|e| TwinError::Io {
        path: dir.display().to_string(),
        source: e,
    })?;
    let write = |path: &std::path::Path, delay: usize, stiff: f64| -> Result<(), TwinError> {
        let meta = RunMeta {
            beamtwin_version: env!("CARGO_PKG_VERSION").into(),
            backend: "synthetic".into(),
            law: "open-loop".into(),
            excitation: "random:0.5".into(),
            sample_period_s: dt,
            seed: 7,
            rig_toml: String::new(),
            controller_toml: String::new(),
        };
        let mut rec = Recorder::create(path, &meta)?;
        // Two resonators (2.5 and 16.41 Hz) driven by the same pseudo-random sequence, scaled to
        // about 2.5 V and 1 V RMS: within the A/D's ±10 V (a clipped record is refused).
        let tau = 2.0 * std::f64::consts::PI;
        let modes = [(2.5 * stiff, 0.0052, 0.004), (16.41 * stiff, 0.005, 0.03)];
        let coef: Vec<(f64, f64, f64)> = modes
            .iter()
            .map(|&(f, z, g)| {
                let r = (-z * tau * f * dt).exp();
                (2.0 * r * (tau * f * dt).cos(), -r * r, g)
            })
            .collect();
        let mut y = [[0.0f64; 2]; 2];
        let mut state: u64 = 0x9e37_79b9_7f4a_7c15;
        let mut drive = vec![0.0; delay];
        for k in 0..n + delay {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let u = ((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 1.7;
            drive.push(u);
            if k < delay {
                continue;
            }
            let x = drive[k - delay];
            let mut acc = 0.0;
            for (m, c) in coef.iter().enumerate() {
                let v = c.0 * y[m][0] + c.1 * y[m][1] + c.2 * x;
                y[m] = [v, y[m][0]];
                acc += v;
            }
            let t = (k - delay) as f64 * dt;
            // What the rig's 12-bit cards deliver: codes on ±10 V (A/D) and ±5 V (D/A).
            let adc = |v: f64| ((v.clamp(-10.0, 10.0) / 20.0 * 4096.0).round()) * 20.0 / 4096.0;
            let dac = |v: f64| ((v.clamp(-5.0, 5.0) / 10.0 * 4096.0).round()) * 10.0 / 4096.0;
            rec.sample(&DaqSample {
                t_s: t,
                accel_v: adc(acc),
                pzt_sensor_v: adc(0.7 * y[0][0] - 0.2 * y[1][0]),
                tip_accel_mps2: None,
                tip_deflection_m: None,
                dac_held_v: None,
                device_seq: None,
            })?;
            rec.command(&DaqCommand {
                t_s: t,
                dac_v: dac(drive[k]),
                amp_v: None,
                generator_v: None,
            })?;
        }
        rec.finish()?;
        Ok(())
    };
    let (pa, pb) = (dir.join("bench_a.mcap"), dir.join("bench_b.mcap"));
    write(&pa, 0, 1.0)?;
    write(&pb, 18, 1.005)?;
    let t0 = Instant::now();
    let (a, b, _) = crate::compare::read_pair(&pa, &pb)?;
    let t1 = Instant::now();
    let (cmp, aligned) = crate::compare::compare_logs(
        &a,
        "bench_a",
        &b,
        "bench_b",
        &crate::compare::CompareOptions::default(),
    )?;
    let t2 = Instant::now();
    crate::compare::write_report(&dir.join("report"), &cmp, &aligned, &a, &b)?;
    let t3 = Instant::now();
    std::hint::black_box(&cmp);
    Ok(CompareBench {
        hours,
        samples: n,
        read_s: (t1 - t0).as_secs_f64(),
        analyse_s: (t2 - t1).as_secs_f64(),
        report_s: (t3 - t2).as_secs_f64(),
        total_s: (t3 - t0).as_secs_f64(),
    })
}

/// The same paced run twice, side by side — without and with shadow mode (`bench
/// --shadow-s`): APF on the linear twin under the random drive (the shadow's use case; the
/// linear twin so the loop's own cost stays far below a tick in any build), logged to MCAP, at
/// real-time priority when the machine grants it, the machine's floor measured first.
#[derive(Debug, Clone, Serialize)]
pub struct ShadowBench {
    /// Length of each run (s).
    pub duration_s: f64,
    /// The machine's floor: as many ticks paced with nothing in them.
    pub idle_loop: crate::runs::simulate::PacedTiming,
    /// The run without the shadow.
    pub without_shadow: crate::runs::simulate::PacedTiming,
    /// The run with it (the estimator and the modal tracker on the log writer thread).
    pub with_shadow: crate::runs::simulate::PacedTiming,
    /// p99 jitter with the shadow over p99 jitter without.
    pub p99_jitter_ratio: f64,
    /// Missed ticks with the shadow minus missed ticks without (the shadow must add none).
    pub missed_ticks_added: i64,
    /// The shadow's order (states of the plant its filters run on).
    pub shadow_states: usize,
    /// The filter bank's and detector's mean cost per tick on the writer thread (µs).
    pub filter_us_per_tick: f64,
    /// The modal tracker's cost per tick, averaged over every tick (µs; its identifications
    /// run every few seconds, so a tick that runs one costs much more).
    pub tracker_us_per_tick: f64,
    /// The tracker's estimates in the run (its window is the shortest, 50 s, so a run of 55 s
    /// or more makes some).
    pub tracker_estimates: u64,
    /// Wall time per tracker estimate (ms): SSI over the window with its jackknife.
    pub tracker_ms_per_estimate: Option<f64>,
    /// Alarms the shadow raised on this clean run (0 expected).
    pub alarms: usize,
}

/// Run [`ShadowBench`]'s two paced runs of `duration_s` on `cfg`'s rig, their logs in `dir`.
pub fn shadow_bench(
    cfg: &BeamConfig,
    duration_s: f64,
    dir: &std::path::Path,
) -> Result<ShadowBench, TwinError> {
    use crate::runs::simulate::{PacedTiming, RunExtras, Watch};
    let ticks = crate::runs::simulate::run_ticks(
        duration_s,
        cfg.twin.tick_s,
        crate::runs::simulate::MAX_RUN_S,
    )
    .map_err(|e| match e {
        TwinError::Argument { message, .. } => TwinError::Argument {
            name: "shadow_s",
            message,
        },
        other => other,
    })?;
    std::fs::create_dir_all(dir).map_err(|e| TwinError::Io {
        path: dir.display().to_string(),
        source: e,
    })?;
    let params = tuned_params(cfg)?;
    let mut spec = crate::runs::RunSpec {
        controller: crate::config::resolve("apf")?,
        excitation: Excitation::parse("random", &cfg.excitation)?,
        duration_s,
        shape_rate_hz: 0.0,
        log_path: None,
        model: TwinModel::Linear { modes: None },
    };
    let period = std::time::Duration::from_secs_f64(cfg.twin.tick_s);
    let idle = std::thread::scope(|s| {
        s.spawn(|| {
            hw::realtime::try_realtime(80);
            hw::realtime::idle_loop(period, ticks)
        })
        .join()
    })
    .map_err(|_| panicked("the idle loop"))?;
    let mut timings = Vec::new();
    let mut report = None;
    for with_shadow in [false, true] {
        spec.log_path = Some(dir.join(format!("shadow-{with_shadow}.mcap")));
        let (stage, rep) = match with_shadow {
            true => {
                let spec = crate::shadow::ShadowSpec {
                    tracker: crate::shadow::TrackerSpec {
                        window_s: crate::shadow::tracker::MIN_WINDOW_S,
                        ..Default::default()
                    },
                    ..Default::default()
                };
                let (f, r) = crate::shadow::ShadowStage::factory(cfg, &spec);
                (Some(f), Some(r))
            }
            false => (None, None),
        };
        let watch = Watch {
            pace: Some(1.0),
            law_slot: None,
            on_tick: hw::writer::on_tick(|_, _| {}),
        };
        let extras = RunExtras {
            faults: Vec::new(),
            stage,
        };
        let (params, spec) = (&params, &spec);
        let r = std::thread::scope(|s| {
            s.spawn(move || {
                hw::realtime::try_realtime(80);
                crate::runs::simulate::simulate_with(cfg, params, spec, None, Some(watch), extras)
            })
            .join()
        })
        .map_err(|_| panicked("the paced run"))??;
        timings.push(r.paced.ok_or_else(|| panicked("a paced run's timing"))?);
        report = rep.and_then(|r| r.lock().ok().map(|r| r.clone()));
    }
    let rep = report.unwrap_or_default();
    Ok(ShadowBench {
        duration_s,
        idle_loop: PacedTiming {
            jitter: idle.jitter(),
            latency: idle.latency(),
            ticks,
            missed_ticks: idle.missed,
        },
        without_shadow: timings[0],
        with_shadow: timings[1],
        p99_jitter_ratio: timings[1].jitter.p99_us / timings[0].jitter.p99_us.max(1e-9),
        missed_ticks_added: timings[1].missed_ticks as i64 - timings[0].missed_ticks as i64,
        shadow_states: rep.states,
        filter_us_per_tick: rep.cost_us_per_tick,
        tracker_us_per_tick: rep.tracker_cost_us_per_tick,
        tracker_estimates: rep.tracker_estimates,
        tracker_ms_per_estimate: (rep.tracker_estimates > 0).then(|| {
            rep.tracker_cost_us_per_tick * rep.ticks as f64
                / 1e3
                / (rep.tracker_estimates + rep.tracker_failed) as f64
        }),
        alarms: rep.alarms.len(),
    })
}

fn panicked(what: &str) -> TwinError {
    TwinError::Numerical {
        what: "bench",
        message: format!("{what} failed (a thread panicked or gave no timing)"),
    }
}
