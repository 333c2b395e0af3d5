//! `beamtwin import`: a DAQ logger's CSV to a run log.

use std::path::PathBuf;

use anyhow::{Context, Result};

/// A DAQ logger's CSV → a run log with the twin's MCAP schema (resampled to a uniform grid).
#[derive(clap::Args)]
#[command(
    after_help = "Example:\n  beamtwin import rig.csv -o rig.mcap --map time=t_s,accel_v=ai0,pzt_v=ai1,dac_v=ao0 --time-unit ms --scale pzt_v=counts:12:10 --excitation tap\n\n--scale CHANNEL=FACTOR or CHANNEL=counts:BITS:RANGE_V (bipolar offset-binary codes)."
)]
pub struct Args {
    /// The CSV (a header row, then numbers; `#` starts a comment).
    csv: PathBuf,
    /// MCAP log to write.
    #[arg(short, long)]
    output: PathBuf,
    /// Column map: time=COL,accel_v=COL,pzt_v=COL[,dac_v=COL], or an import TOML file
    /// ([map], time_unit, [scale], excitation) whose settings the other options override.
    #[arg(long)]
    map: String,
    /// Unit of the time column: s, ms or us (default s).
    #[arg(long)]
    time_unit: Option<String>,
    /// Channel scales (repeatable): accel_v=1.0 (m/s² at the charge amplifier's 1 V per
    /// m/s²), pzt_v=counts:12:10, dac_v=0.5.
    #[arg(long)]
    scale: Vec<String>,
    /// What excited the rig (`tap:0.01`, `sine:16.41`, `chirp:1:40:1`, …), for `identify`,
    /// `compare` and `calibrate` (default unknown).
    #[arg(long)]
    excitation: Option<String>,
}

/// Run it.
pub fn run(a: Args) -> Result<()> {
    crate::args::refuse_overwrite(&a.output, "-o", [a.csv.as_path()])?;
    let spec = twin::import::ImportSpec::from_args(
        &a.map,
        a.time_unit.as_deref(),
        &a.scale,
        a.excitation.as_deref(),
    )?;
    let r = twin::import::import_csv(&a.csv, &a.output, &spec)
        .with_context(|| format!("importing {}", a.csv.display()))?;
    println!(
        "imported {} rows → {} samples at {:.6} s (largest time-stamp offset {:.2e} s): {}",
        r.rows,
        r.samples,
        r.sample_period_s,
        r.max_time_jitter_s,
        a.output.display()
    );
    Ok(())
}
