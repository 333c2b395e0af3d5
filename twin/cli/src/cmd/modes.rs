//! `beamtwin modes`: the modal table.

use std::path::PathBuf;

use anyhow::Result;

use crate::args::{load_rig, print_json_or};

/// Modal table: paper values, analytic Euler–Bernoulli, FE, untuned and tuned twin.
#[derive(clap::Args)]
#[command(after_help = "Example:\n  beamtwin modes\n  beamtwin modes --segments 40 --json")]
pub struct Args {
    /// Rig config (TOML); default: the embedded Qiu et al. 2009 rig.
    #[arg(long)]
    beam: Option<PathBuf>,
    /// Override the number of segments N.
    #[arg(long)]
    segments: Option<usize>,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
}

/// Run it.
pub fn run(a: Args) -> Result<()> {
    let cfg = load_rig(a.beam.as_deref(), a.segments)?;
    let report = twin::analysis::ModesReport::compute(&cfg)?;
    print_json_or(a.json, &report, || report.table())
}
