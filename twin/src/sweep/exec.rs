//! Running a plan: the runs of one shard on a pool of threads (rayon), each a pure function of
//! the plan and its index, appended to the journal as it finishes; a rerun on the same folder
//! skips what the journal holds. A complete shard writes its table and report.

use std::collections::HashSet;
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

use rayon::prelude::*;

use crate::analysis::loop_model::{closed_loop_model, linear_plant_for};
use crate::error::TwinError;
use crate::model::beam_model::BeamModel;
use crate::model::choice::TwinModel;
use crate::model::excitation::Excitation;
use crate::model::linear_twin::{LinearBeam, LinearModel, ModalPerturbation};
use crate::model::params::JointParams;
use crate::model::tuning::tuned_params;
use crate::runs::simulate::{simulate_on, RunSpec};
use crate::sweep::plan::{by_name, run_seed, Plan, Shard};
use crate::sweep::report::{write_outputs, Summary, SweepInfo};
use crate::sweep::table::{read_rows, Journal, Row};

/// How to run.
pub struct SweepOptions<'a> {
    /// Worker threads (0: one per core).
    pub jobs: usize,
    /// The slice to run.
    pub shard: Shard,
    /// Set to stop after the runs in flight (their rows are kept).
    pub stop: Option<Arc<AtomicBool>>,
    /// Called after each run with (runs of the shard finished, runs of the shard).
    pub progress: Option<&'a (dyn Fn(usize, usize) + Sync)>,
}

/// What a call did.
#[derive(Debug, Clone)]
pub struct SweepOutcome {
    /// The shard's rows so far, by index.
    pub rows: Vec<Row>,
    /// Runs done by this call.
    pub ran: usize,
    /// Runs found done in the journal.
    pub resumed: usize,
    /// Whether every run of the shard is done (then the table and report are written).
    pub complete: bool,
    /// Worker threads used.
    pub jobs: usize,
    /// Wall time of the runs themselves (after tuning and linearising once, before the report).
    pub runs_wall_s: f64,
    /// Runs in the shard.
    pub shard_runs: usize,
    /// The summary written when the shard is complete.
    pub summary: Option<Summary>,
}

/// Everything a run needs that is the same for every run.
struct Shared<'a> {
    plan: &'a Plan,
    params: JointParams,
    linear: Option<Arc<LinearModel>>,
}

fn run_one(s: &Shared, index: usize) -> Result<Row, TwinError> {
    let plan = s.plan;
    let values = plan.point(index);
    let named = by_name(plan, &values);
    let get = |k: &str| named.get(k).copied();
    let mut cfg = plan.rig.clone();
    let seed = run_seed(plan.seed, index as u64);
    cfg.signal_chain.seed = seed;
    if let Some(d) = get("lag_delta_s") {
        // A draw below zero lag is no lag.
        let a = &mut cfg.signal_chain.accelerometer;
        a.lag_s = (a.lag_s + d).max(0.0);
    }
    if let Some(k) = get("noise_scale") {
        // Plan values and draws lie in the perturbation ranges (`plan::perturbation_range`).
        cfg.signal_chain.accelerometer.noise_rms_v *= k;
        cfg.signal_chain.pzt_sensor.noise_rms_v *= k;
    }
    let controls: Vec<(&str, f64)> = plan
        .axes
        .iter()
        .zip(&values)
        .filter(|(a, _)| a.controller)
        .map(|(a, v)| (a.key.as_str(), *v))
        .collect();
    let controller = plan
        .controller_with(&controls)
        .map_err(|e| TwinError::Context {
            context: format!("run {index}"),
            source: Box::new(e),
        })?;
    let excitation = match plan.excitation.clone() {
        Excitation::Random { rms_v, .. } => Excitation::Random {
            rms_v,
            seed: seed ^ 0x5eed,
        },
        e => e,
    };
    let mut cl_zeta = [f64::NAN; 2];
    let beam: Box<dyn BeamModel> = match &s.linear {
        Some(base) => {
            let p = ModalPerturbation {
                frequency_scale: ["f1_scale", "f2_scale", "f3_scale"]
                    .iter()
                    .map(|k| get(k).unwrap_or(1.0))
                    .collect(),
                damping_scale: get("zeta_scale").unwrap_or(1.0),
                actuator_gain_scale: get("actuator_gain_scale").unwrap_or(1.0),
            };
            let model = if p.frequency_scale.iter().all(|f| *f == 1.0)
                && p.damping_scale == 1.0
                && p.actuator_gain_scale == 1.0
            {
                base.clone()
            } else {
                Arc::new(base.perturbed(&p)?)
            };
            cl_zeta = closed_loop_zeta(&cfg, &model, &controller.config)?;
            Box::new(LinearBeam::new(model))
        }
        None => TwinModel::Rapier.build(&cfg, &s.params)?,
    };
    let spec = RunSpec {
        controller: Some(controller),
        excitation,
        duration_s: plan.duration_s,
        shape_rate_hz: 0.0,
        log_path: None,
        model: plan.model,
    };
    let r = simulate_on(&cfg, &spec, beam)?;
    Ok(Row {
        index,
        values,
        metrics: Row::metrics_of(
            &r.summary,
            &r.trace.accel_v,
            cfg.twin.tick_s,
            &r.trace.tip_deflection_m,
            cl_zeta,
        ),
    })
}

/// The small-signal closed-loop ζ of modes 1 and 2 of `law` on the (perturbed) linear twin,
/// NaN for a law without a linear model (sgn).
fn closed_loop_zeta(
    cfg: &crate::config::BeamConfig,
    model: &Arc<LinearModel>,
    law: &controller::ControllerConfig,
) -> Result<[f64; 2], TwinError> {
    let built = law.build(cfg.twin.tick_s)?;
    // On the law's own channels (PPF's PZT sensor; a state-space law's one or two).
    let Some(k) = built.law_model() else {
        return Ok([f64::NAN; 2]);
    };
    let plant = linear_plant_for(cfg, model, &k)?;
    let modes = closed_loop_model(&plant, &k, cfg.twin.tick_s)?;
    let f: Vec<f64> = model
        .blocks()
        .iter()
        .filter(|b| b.dim == 2)
        .map(|b| b.frequency_hz)
        .collect();
    Ok(std::array::from_fn(|k| {
        f.get(k)
            .and_then(|f| modes.nearest(*f))
            .map_or(f64::NAN, |m| m.damping_ratio)
    }))
}

/// Run `plan`'s shard into `dir` (created): `journal.csv` as runs finish; when the shard is
/// complete, `sweep.csv`, `summary.json`, the maps and `report.html`. A folder holding another
/// plan's (or shard's) rows is refused.
pub fn run_sweep(plan: &Plan, dir: &Path, opts: &SweepOptions) -> Result<SweepOutcome, TwinError> {
    std::fs::create_dir_all(dir).map_err(|e| TwinError::Io {
        path: dir.display().to_string(),
        source: e,
    })?;
    let info = SweepInfo::of(plan, opts.shard)?;
    info.claim(dir)?;
    let columns = plan.columns();
    let journal_path = dir.join("journal.csv");
    let mut rows = read_rows(&journal_path, &columns)?;
    let mine: Vec<usize> = (0..plan.runs()).filter(|&i| opts.shard.holds(i)).collect();
    let done: HashSet<usize> = rows.iter().map(|r| r.index).collect();
    if let Some(r) = rows.iter().find(|r| !opts.shard.holds(r.index)) {
        return Err(TwinError::Argument {
            name: "output",
            message: format!(
                "{}: run {} is not in this shard",
                journal_path.display(),
                r.index
            ),
        });
    }
    // A resumed row must be the plan's own: its axis values those of its run index.
    let same = |a: &[f64], b: &[f64]| {
        a.len() == b.len()
            && a.iter()
                .zip(b)
                .all(|(x, y)| x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan()))
    };
    if let Some(r) = rows
        .iter()
        .find(|r| r.index >= plan.runs() || !same(&r.values, &plan.point(r.index)))
    {
        return Err(TwinError::Argument {
            name: "output",
            message: format!(
                "{}: run {}'s axis values are not the plan's: the journal was edited or is another plan's",
                journal_path.display(),
                r.index
            ),
        });
    }
    let todo: Vec<usize> = mine.iter().copied().filter(|i| !done.contains(i)).collect();
    let resumed = mine.len() - todo.len();
    let params = tuned_params(&plan.rig)?;
    let linear = match plan.model {
        TwinModel::Rapier => None,
        TwinModel::Linear { modes } => {
            let m = LinearModel::of(&plan.rig, &params)?;
            Some(match modes {
                Some(k) => Arc::new(m.truncated(k)?),
                None => m,
            })
        }
    };
    let shared = Shared {
        plan,
        params,
        linear,
    };
    let jobs = if opts.jobs == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else if opts.jobs > 256 {
        return Err(TwinError::Argument {
            name: "jobs",
            message: format!("{}: at most 256 threads", opts.jobs),
        });
    } else {
        opts.jobs
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(|e| TwinError::Argument {
            name: "jobs",
            message: e.to_string(),
        })?;
    let journal = Mutex::new(Journal::open(&journal_path, &columns)?);
    let finished = AtomicUsize::new(resumed);
    let fresh = Mutex::new(Vec::with_capacity(todo.len()));
    let total = mine.len();
    if let Some(p) = opts.progress {
        p(resumed, total);
    }
    let t0 = std::time::Instant::now();
    pool.install(|| {
        todo.par_iter().try_for_each(|&i| -> Result<(), TwinError> {
            if opts
                .stop
                .as_ref()
                .is_some_and(|s| s.load(Ordering::Relaxed))
            {
                return Ok(());
            }
            let row = run_one(&shared, i)?;
            journal
                .lock()
                .map_err(|_| TwinError::Build("journal lock poisoned".into()))?
                .append(&row)?;
            if let Ok(mut f) = fresh.lock() {
                f.push(row);
            }
            let n = finished.fetch_add(1, Ordering::Relaxed) + 1;
            if let Some(p) = opts.progress {
                p(n, total);
            }
            Ok(())
        })
    })?;
    let runs_wall_s = t0.elapsed().as_secs_f64();
    let fresh = fresh.into_inner().unwrap_or_default();
    let ran = fresh.len();
    rows.extend(fresh);
    rows.sort_by_key(|r| r.index);
    let complete = rows.len() == total;
    let summary = if complete {
        Some(write_outputs(&info, dir, &rows)?)
    } else {
        None
    };
    Ok(SweepOutcome {
        rows,
        ran,
        resumed,
        complete,
        jobs,
        runs_wall_s,
        shard_runs: total,
        summary,
    })
}
