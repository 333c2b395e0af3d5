//! `beamtwin tune`: calibrate the physical model to `[targets]`, place the twin's band modes on
//! it, and write the config back with the calibrated values.

use std::path::PathBuf;

use anyhow::Result;

use crate::args::load_rig;

/// Calibrate the physical model to the config's `[targets]` f1 and f2 (the beam's modulus E, and
/// for f2/f1 the accelerometer's rotary inertia or the patches' bond factor), show the twin's
/// placed band modes, and write the config with the calibrated values (loading it again
/// calibrates in one pass).
#[derive(clap::Args)]
#[command(after_help = "Example:\n  beamtwin tune -o my-rig-calibrated.toml")]
pub struct Args {
    /// Rig config (TOML); default: the embedded rig.
    #[arg(long)]
    beam: Option<PathBuf>,
    /// Override N.
    #[arg(long)]
    segments: Option<usize>,
    /// Where to write the calibrated config.
    #[arg(short, long)]
    output: PathBuf,
}

/// Run it.
pub fn run(a: Args) -> Result<()> {
    crate::args::refuse_overwrite(&a.output, "-o", a.beam.as_deref())?;
    let cfg = load_rig(a.beam.as_deref(), a.segments)?;
    let model = twin::reference::PhysicalModel::of(&cfg)?;
    let params = twin::model::twin_params(&model)?;
    let text = model.cfg.to_toml_string()?;
    hw::files::write_output(&a.output, text.as_bytes())?;
    match &model.calibration {
        Some(c) => println!("calibrated in {} passes: {}", c.iterations, c.summary()),
        None => println!("no [targets]: the model is the rig file's parameters"),
    }
    for (i, m) in params.placement.iter().flat_map(|p| &p.modes).enumerate() {
        println!(
            "mode {}: integrator {:.3} Hz, zeta {:.4} -> model {:.3} Hz, zeta {:.4}",
            i + 1,
            m.from_hz,
            m.from_damping_ratio,
            m.to_hz,
            m.to_damping_ratio
        );
    }
    println!("wrote {}", a.output.display());
    Ok(())
}
