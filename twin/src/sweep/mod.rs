//! Sweeps: a plan (controller-parameter grids, rig perturbations as grids or Monte-Carlo draws)
//! run on every core, deterministic per run index, resumable, shardable and mergeable, with a
//! table (CSV), `summary.json`, PNG maps and an HTML report; a folder is locked while a sweep
//! writes it; and the Slurm job-array script.

pub mod exec;
pub mod lock;
pub mod plan;
pub mod report;
pub mod slurm;
pub mod table;

pub use exec::{run_sweep, SweepOptions, SweepOutcome};
pub use plan::{Plan, Shard, PERTURBATIONS};
pub use report::merge;
pub use table::Row;
