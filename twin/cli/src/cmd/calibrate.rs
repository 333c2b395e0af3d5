//! `beamtwin calibrate`: fit the twin to rig logs.

use std::path::PathBuf;

use anyhow::{Context, Result};
use twin::config::BeamConfig;

use crate::args::{positive, print_json_or};

/// Fit the twin to rig logs (a tap or release log and a chirp, random or sine log): modal
/// targets f and ζ of modes 1–2, actuator gain, accelerometer-chain lag; writes the base rig file
/// with the new values and prints the twin-vs-rig metrics before and after.
#[derive(clap::Args)]
#[command(
    after_help = "Example:\n  beamtwin calibrate rig-tap.mcap rig-chirp.mcap --beam assets/beams/qiu2009.toml -o my-rig.toml\n  beamtwin simulate --beam my-rig.toml --controller apf -o calibrated.mcap"
)]
pub struct Args {
    /// Rig logs (MCAP; CSV logs go through `beamtwin import` first).
    #[arg(required = true)]
    logs: Vec<PathBuf>,
    /// Base rig config (TOML); default: the embedded rig.
    #[arg(long)]
    beam: Option<PathBuf>,
    /// Where to write the calibrated rig config.
    #[arg(short, long)]
    output: PathBuf,
    /// Frequency between modes 1 and 2 (Hz).
    #[arg(long, default_value_t = 8.0, value_parser = positive)]
    split_hz: f64,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
}

/// Run it.
pub fn run(a: Args) -> Result<()> {
    // Before any work (#16 item 6: `-o DIR` failed only after 29 s of calibration).
    if a.output.is_dir() {
        anyhow::bail!(
            "-o {} is a directory: name the calibrated rig file to write",
            a.output.display()
        );
    }
    crate::args::create_parent(&a.output)?;
    crate::args::refuse_overwrite(
        &a.output,
        "-o",
        a.beam
            .iter()
            .map(|p| p.as_path())
            .chain(a.logs.iter().map(|p| p.as_path())),
    )?;
    let base_text = match &a.beam {
        Some(p) => hw::files::read_input_text(p, hw::files::InputKind::Toml)
            .with_context(|| format!("--beam {}", p.display()))?,
        None => twin::config::QIU2009_TOML.to_string(),
    };
    let base = BeamConfig::from_toml_str(&base_text).with_context(|| {
        format!(
            "loading {}",
            a.beam
                .as_ref()
                .map_or("the embedded rig".into(), |p| p.display().to_string())
        )
    })?;
    let mut rig_logs = Vec::new();
    for p in &a.logs {
        let log = crate::args::read_log(p).with_context(|| format!("reading {}", p.display()))?;
        rig_logs.push((p.display().to_string(), log));
    }
    let (report, _) = twin::calibrate::calibrate(
        &base,
        &rig_logs,
        &twin::calibrate::CalibrationOptions {
            split_hz: a.split_hz,
        },
    )?;
    let text = twin::calibrate::calibrated_toml(&base_text, &report)?;
    hw::files::write_output(&a.output, text.as_bytes())?;
    print_json_or(a.json, &report, || {
        format!("{}wrote {}\n", report.table(), a.output.display())
    })
}
