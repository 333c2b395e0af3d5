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
    // The folder's two text files are claimed before any work (#24 item 6: a user's own
    // `identification.json` there is refused, not replaced); pictures as they are drawn.
    let mut claims = Vec::new();
    let mut text_claims = None;
    if let Some(dir) = &a.out {
        text_claims = Some((
            hw::files::claim_in_folder(dir, "identification.json", "--out")?,
            hw::files::claim_in_folder(dir, "summary.md", "--out")?,
        ));
    }
    let mut stems: Vec<String> = Vec::new();
    let mut shadows = Vec::new();
    for p in &a.logs {
        let log = crate::args::read_log(p)?;
        if let Some(s) = twin::shadow::log_summary(&log)? {
            shadows.push(twin::shadow::LogShadow {
                log: p.display().to_string(),
                shadow: s,
            });
        }
        let one = twin::ident::identify_log(&log, a.split_hz)
            .with_context(|| format!("identifying {}", p.display()))?;
        if let (Some(dir), Some(d)) = (&a.out, &one.diagram) {
            // Two logs of one file name (`a/run.mcap`, `b/run.mcap`) get two pictures.
            let base = p
                .file_stem()
                .map_or("log".into(), |s| s.to_string_lossy().into_owned());
            let mut stem = base.clone();
            let mut k = 1;
            while stems.contains(&stem) {
                k += 1;
                stem = format!("{base}_{k}");
            }
            stems.push(stem.clone());
            let name = format!("{stem}_stabilisation.png");
            let claim = hw::files::claim_in_folder(dir, &name, "--out")?;
            let png = dir.join(&name);
            let marks: Vec<f64> = one.modes.iter().map(|m| m.frequency_hz).collect();
            let title = format!(
                "{stem}: stabilisation diagram ({}, {:.1}-{:.0} Hz)",
                d.method, d.band_hz[0], d.band_hz[1]
            );
            twin::plots::stabilisation(claim.tmp_path(), &title, d, &marks)?;
            claims.push(claim);
            pictures.push(png);
        }
        detected.push(one.detected.kind);
        diagrams.extend(one.diagram);
        all.extend(one.modes);
    }
    let mut id = twin::ident::combine(all);
    id.excitation_detected = detected.join(", ");
    id.stabilisation = diagrams;
    if let Some((json, md)) = text_claims {
        for c in claims {
            c.commit()?;
        }
        json.write(serde_json::to_string_pretty(&id)?.as_bytes())?;
        md.write(twin::text::identification_markdown(&id, &a.logs, &pictures).as_bytes())?;
    }
    let out = Out {
        id: &id,
        shadow: &shadows,
    };
    print_json_or(a.json, &out, || {
        let mut s = twin::text::identification_table(&id);
        for l in &shadows {
            s += &twin::shadow::summary_text(&l.log, &l.shadow);
        }
        s
    })
}

/// What `identify --json` prints: the identification, and the shadow channels of the logs that
/// have them (`run --shadow`, `simulate --shadow`).
#[derive(serde::Serialize)]
struct Out<'a> {
    #[serde(flatten)]
    id: &'a twin::ident::Identification,
    #[serde(skip_serializing_if = "<[twin::shadow::LogShadow]>::is_empty")]
    shadow: &'a [twin::shadow::LogShadow],
}
