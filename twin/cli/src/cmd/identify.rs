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
    /// A persistent sine's mode number: 1 below this frequency, 2 above (other records number
    /// their modes by ascending frequency).
    #[arg(long, default_value_t = 6.4, value_parser = positive)]
    split_hz: f64,
    /// Print JSON.
    #[arg(long)]
    json: bool,
    /// Also write, into this folder, each record's stabilisation diagram (PNG), the result
    /// (`identification.json`) and a Markdown summary (`summary.md`).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
}

/// Run it.
pub fn run(a: Args) -> Result<()> {
    let mut all = Vec::new();
    let mut detected = Vec::new();
    let mut diagrams = Vec::new();
    let mut pictures = Vec::new();
    if let Some(dir) = &a.out {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    for p in &a.logs {
        let log = crate::args::read_log(p)?;
        let one = twin::ident::identify_log(&log, a.split_hz)
            .with_context(|| format!("identifying {}", p.display()))?;
        if let (Some(dir), Some(d)) = (&a.out, &one.diagram) {
            let stem = p.file_stem().map_or("log".into(), |s| s.to_string_lossy());
            let png = dir.join(format!("{stem}_stabilisation.png"));
            let marks: Vec<f64> = one.modes.iter().map(|m| m.frequency_hz).collect();
            let title = format!(
                "{stem}: stabilisation diagram ({}, {:.1}-{:.0} Hz)",
                d.method, d.band_hz[0], d.band_hz[1]
            );
            twin::plots::stabilisation(&png, &title, d, &marks)?;
            pictures.push(png);
        }
        detected.push(one.detected.kind);
        diagrams.extend(one.diagram);
        all.extend(one.modes);
    }
    let mut id = twin::ident::combine(all);
    id.excitation_detected = detected.join(", ");
    id.stabilisation = diagrams;
    if let Some(dir) = &a.out {
        let json = dir.join("identification.json");
        std::fs::write(&json, serde_json::to_string_pretty(&id)?)
            .with_context(|| format!("writing {}", json.display()))?;
        let md = dir.join("summary.md");
        std::fs::write(
            &md,
            twin::text::identification_markdown(&id, &a.logs, &pictures),
        )
        .with_context(|| format!("writing {}", md.display()))?;
    }
    print_json_or(a.json, &id, || twin::text::identification_table(&id))
}
