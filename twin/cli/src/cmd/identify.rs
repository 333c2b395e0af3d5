//! `beamtwin identify`: f, ζ, phase lags and Δt from logs.

use std::path::PathBuf;

use anyhow::{Context, Result};

use crate::args::{positive, print_json_or};

/// Identify f, ζ, the PZT→accelerometer phase lags (Eqs. 47–48) and Δt (Eqs. 49–51) from logs.
#[derive(clap::Args)]
#[command(
    after_help = "Example (the paper's two identification experiments):\n  beamtwin simulate --excite tap:0.004 --duration 20 -o tap.mcap\n  beamtwin simulate --excite sine:16.41 --duration 8 -o sine.mcap\n  beamtwin identify tap.mcap sine.mcap"
)]
pub struct Args {
    /// One or more MCAP logs.
    #[arg(required = true)]
    logs: Vec<PathBuf>,
    /// Frequency separating mode 1's band from mode 2's.
    #[arg(long, default_value_t = 6.4, value_parser = positive)]
    split_hz: f64,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

/// Run it.
pub fn run(a: Args) -> Result<()> {
    let mut all = Vec::new();
    let mut detected = Vec::new();
    for p in &a.logs {
        let log = crate::args::read_log(p)?;
        detected.push(twin::ident::detect_excitation(&log).kind);
        all.extend(
            twin::ident::identify_log(&log, a.split_hz)
                .with_context(|| format!("identifying {}", p.display()))?,
        );
    }
    let mut id = twin::ident::combine(all);
    id.excitation_detected = detected.join(", ");
    print_json_or(a.json, &id, || twin::text::identification_table(&id))
}
