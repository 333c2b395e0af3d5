//! `beamtwin analyse`: a law's small-signal loop on the twin.

use anyhow::Result;

use crate::args::{print_json_or, RigArg};

/// Linear analysis of a law on the twin: closed-loop modes, the stable gain range (APF, state-space), and the
/// Hurwitz check of Eq. 20.
#[derive(clap::Args)]
#[command(
    after_help = "Example:\n  beamtwin analyse --controller apf\n  beamtwin analyse --controller assets/controllers/vsc_saturated.toml --json"
)]
pub struct Args {
    #[command(flatten)]
    rig: RigArg,
    /// Controller file or preset name.
    #[arg(long, default_value = "apf")]
    controller: String,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

/// Run it.
pub fn run(a: Args) -> Result<()> {
    let cfg = a.rig.load()?;
    let spec = crate::args::resolve_controller(&a.controller, cfg.twin.tick_s)?
        .ok_or_else(|| anyhow::anyhow!("--controller none has nothing to analyse"))?;
    let r = twin::analysis::analyse(&cfg, &spec.config)?;
    print_json_or(a.json, &r, || r.table())
}
