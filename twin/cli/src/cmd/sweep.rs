//! `beamtwin sweep`: a plan of runs (controller grids × rig perturbations, Monte-Carlo draws)
//! on every core, sharded, merged, or as a Slurm job array.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde::Serialize;
use twin::sweep::report::percent;
use twin::sweep::{Plan, Shard, SweepOptions};

use crate::args::{print_json_or, RigArg};

/// Run a sweep plan, merge shards, or write (and submit) a Slurm job array.
#[derive(clap::Args)]
#[command(
    args_conflicts_with_subcommands = true,
    subcommand_negates_reqs = true,
    after_help = "Examples:\n  beamtwin sweep assets/sweeps/apf_gain_delay_f2.toml -o sweeps/apf\n  beamtwin sweep PLAN.toml --shard 2/4 -o sweeps/apf/shard-2\n  beamtwin sweep merge sweeps/apf/shard-1 sweeps/apf/shard-2 sweeps/apf/shard-3 sweeps/apf/shard-4 -o sweeps/apf\n  beamtwin sweep slurm PLAN.toml -o /shared/sweeps/apf --array 16 --submit\n\nA killed sweep continues from what it finished: run the same command again.\nPlans: assets/sweeps/ (docs/sweeps.md)."
)]
pub struct Args {
    #[command(subcommand)]
    action: Option<Action>,
    /// The plan (TOML).
    #[arg(required = true)]
    plan: Option<PathBuf>,
    /// Output folder (rows, table, summary, maps, report).
    #[arg(short, long, required = true)]
    output: Option<PathBuf>,
    #[command(flatten)]
    rig: RigArg,
    /// Worker threads (0: one per core).
    #[arg(long, default_value_t = 0)]
    jobs: usize,
    /// Run one slice: K/N runs the runs with index mod N = K − 1.
    #[arg(long)]
    shard: Option<String>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Print the outcome as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(clap::Subcommand)]
enum Action {
    /// Join shard folders of one plan into the outputs of an unsharded run.
    Merge {
        /// The shard folders.
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// Output folder.
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Write a Slurm job array (one task per shard) and a dependent merge job.
    Slurm {
        /// The plan (TOML).
        plan: PathBuf,
        /// Output folder (on a file system the nodes share).
        #[arg(short, long)]
        output: PathBuf,
        #[command(flatten)]
        rig: RigArg,
        /// Array tasks (shards).
        #[arg(long)]
        array: usize,
        /// Cores per task.
        #[arg(long, default_value_t = 1)]
        cpus_per_task: usize,
        /// Partition (default: the cluster's).
        #[arg(long)]
        partition: Option<String>,
        /// Wall-time limit per task (Slurm's --time, e.g. 01:00:00).
        #[arg(long)]
        time: Option<String>,
        /// Submit with sbatch (else only write the scripts).
        #[arg(long)]
        submit: bool,
    },
}

/// What `sweep PLAN` prints with `--json`.
#[derive(Serialize)]
struct Outcome {
    plan: String,
    output: String,
    runs_in_shard: usize,
    ran: usize,
    resumed: usize,
    complete: bool,
    jobs: usize,
    wall_s: f64,
    runs_per_s: f64,
    /// `null` over no runs (an empty shard).
    stable_fraction: Option<f64>,
    /// `null` over no runs.
    settled_fraction: Option<f64>,
}

fn load_plan(path: &std::path::Path, rig: &RigArg) -> Result<Plan> {
    let base = match &rig.beam {
        Some(_) => Some(rig.load()?),
        None => None,
    };
    Plan::load(path, base).with_context(|| format!("plan {}", path.display()))
}

/// Run it.
pub fn run(a: Args) -> Result<()> {
    match a.action {
        Some(Action::Merge { dirs, output }) => {
            let s = twin::sweep::merge(&dirs, &output)?;
            println!(
                "merged {} shards: {} runs into {} (stable {}, settled {})",
                dirs.len(),
                s.rows,
                output.display(),
                percent(s.stable_fraction),
                percent(s.settled_fraction)
            );
            Ok(())
        }
        Some(Action::Slurm {
            plan,
            output,
            rig,
            array,
            cpus_per_task,
            partition,
            time,
            submit,
        }) => {
            let p = load_plan(&plan, &rig)?;
            if array == 0 || array > p.runs() {
                anyhow::bail!(
                    "invalid --array: {array} tasks for {} runs (1..={})",
                    p.runs(),
                    p.runs()
                );
            }
            let abs = |x: &std::path::Path| -> Result<PathBuf> {
                std::path::absolute(x).with_context(|| x.display().to_string())
            };
            std::fs::create_dir_all(&output).with_context(|| output.display().to_string())?;
            let job = twin::sweep::slurm::SlurmJob {
                exe: std::env::current_exe()?,
                plan: abs(&plan)?,
                beam: rig.beam.as_deref().map(abs).transpose()?,
                out: abs(&output)?,
                array,
                cpus_per_task,
                partition,
                time_limit: time,
            };
            let (sa, sm) = job.write()?;
            println!("wrote {} and {}", sa.display(), sm.display());
            if submit {
                let (ja, jm) = twin::sweep::slurm::submit(&sa, &sm)?;
                println!("submitted array job {ja} ({array} tasks) and merge job {jm} (after it)");
            }
            Ok(())
        }
        None => run_plan(a),
    }
}

fn run_plan(a: Args) -> Result<()> {
    let stop = crate::args::stop_flag()?;
    let (Some(plan_path), Some(out)) = (a.plan, a.output) else {
        anyhow::bail!("sweep needs a PLAN and -o DIR");
    };
    let plan = load_plan(&plan_path, &a.rig)?;
    let shard = match &a.shard {
        Some(s) => Shard::parse(s)?,
        None => Shard::ALL,
    };
    let bar = ProgressBar::new(0);
    if a.quiet || a.json {
        bar.set_draw_target(ProgressDrawTarget::hidden());
    }
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} runs, {per_sec}, ETA {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let progress = |done: usize, total: usize| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    };
    let t0 = Instant::now();
    let phase = crate::args::run_phase()?;
    let r = twin::sweep::run_sweep(
        &plan,
        &out,
        &SweepOptions {
            jobs: a.jobs,
            shard,
            stop: Some(stop),
            progress: Some(&progress),
        },
    )?;
    drop(phase);
    bar.finish_and_clear();
    let wall_s = t0.elapsed().as_secs_f64();
    let Some(summary) = r.summary.as_ref().filter(|_| r.complete) else {
        anyhow::bail!(
            "stopped after {} of {} runs; run the same command again to continue",
            r.rows.len(),
            r.shard_runs
        );
    };
    let o = Outcome {
        plan: plan.name.clone(),
        output: out.display().to_string(),
        runs_in_shard: r.rows.len(),
        ran: r.ran,
        resumed: r.resumed,
        complete: r.complete,
        jobs: r.jobs,
        wall_s,
        runs_per_s: r.ran as f64 / wall_s.max(1e-9),
        stable_fraction: summary.stable_fraction,
        settled_fraction: summary.settled_fraction,
    };
    print_json_or(a.json, &o, || {
        if o.runs_in_shard == 0 {
            return format!(
                "sweep {}: shard {}/{} holds no runs (the plan has {}): nothing to judge\nout: {}/sweep.csv, summary.json, report.html (empty, for the merge)\n",
                o.plan,
                shard.number,
                shard.count,
                plan.runs(),
                o.output
            );
        }
        format!(
            "sweep {}: {} runs ({} now, {} resumed) on {} threads in {:.1} s ({:.0} runs/s); stable {}, settled within {} s {}\nout: {}/sweep.csv, summary.json, report.html\n",
            o.plan,
            o.runs_in_shard,
            o.ran,
            o.resumed,
            o.jobs,
            o.wall_s,
            o.runs_per_s,
            percent(o.stable_fraction),
            plan.settle_within_s,
            percent(o.settled_fraction),
            o.output
        )
    })
}
