//! `beamtwin tune`: tune the twin and write the config back with `[twin.tuning]`.

use std::path::PathBuf;

use anyhow::{Context, Result};

use crate::args::load_rig;

/// Tune the twin to the config's modal targets and write the config back with `[twin.tuning]`.
#[derive(clap::Args)]
#[command(after_help = "Example:\n  beamtwin tune -o my-rig-tuned.toml")]
pub struct Args {
    /// Rig config (TOML); default: the embedded rig.
    #[arg(long)]
    beam: Option<PathBuf>,
    /// Override N before tuning.
    #[arg(long)]
    segments: Option<usize>,
    /// Where to write the tuned config.
    #[arg(short, long)]
    output: PathBuf,
}

/// Run it.
pub fn run(a: Args) -> Result<()> {
    let mut cfg = load_rig(a.beam.as_deref(), a.segments)?;
    let r = twin::model::tune(&cfg)?;
    cfg.twin.tuning = Some(r.params.clone());
    let text = cfg.to_toml_string()?;
    std::fs::write(&a.output, text).with_context(|| format!("writing {}", a.output.display()))?;
    println!(
        "tuned in {} iterations: f = {:.4} / {:.4} Hz, zeta = {:.5} / {:.5}; wrote {}",
        r.iterations,
        r.modes[0].frequency_hz,
        r.modes[1].frequency_hz,
        r.modes[0].damping_ratio,
        r.modes[1].damping_ratio,
        a.output.display()
    );
    Ok(())
}
