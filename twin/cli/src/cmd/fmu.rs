//! `beamtwin fmu`: the twin as an FMI co-simulation FMU (`twin::fmu` writes it; the library it
//! packs is the `beamtwin-fmu` crate's, found beside this executable).

use std::path::PathBuf;

use anyhow::{Context, Result};
use serde::Serialize;

use crate::args::{create_parent, print_json_or, refuse_overwrite, RigArg};
use twin::fmu::{package, FmiVersion, FmuFiles, FmuSettings};

/// Pack the twin as a co-simulation FMU for Linux x86-64 (FMI 2.0 or 3.0).
#[derive(clap::Args)]
#[command(
    after_help = "Examples:\n  beamtwin fmu -o beamtwin.fmu\n  beamtwin fmu --model linear --fmi 3 -o beamtwin_linear3.fmu\n\nInputs dac_v (V), tip_force_n (N); outputs accel_v, pzt_sensor_v (V, at the A/D),\ntip_deflection_m, tip_accel_mps2, amp_v, generator_v, dac_applied_v; parameters model,\nexcitation, seed, noise, quantise. A communication step is a whole number of ticks (2 ms)."
)]
pub struct Args {
    #[command(flatten)]
    rig: RigArg,
    /// Beam model the FMU starts with (its `model` parameter): `rapier`, `linear` or
    /// `linear:K`.
    #[arg(long, default_value = "rapier")]
    model: String,
    /// FMI version: 2 (what most tools import) or 3.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u8).range(2..=3))]
    fmi: u8,
    /// The shared library to pack (default: libbeamtwin_fmu.so beside this executable).
    #[arg(long)]
    library: Option<PathBuf>,
    /// The FMU to write.
    #[arg(short, long)]
    output: PathBuf,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Serialize)]
struct Summary {
    output: String,
    fmi_version: &'static str,
    model: String,
    guid: String,
    library: String,
    bytes: u64,
}

/// Run it.
pub fn run(a: Args) -> Result<()> {
    refuse_overwrite(
        &a.output,
        "-o",
        a.rig
            .beam
            .as_deref()
            .into_iter()
            .chain(a.library.as_deref()),
    )?;
    let version = FmiVersion::try_from(a.fmi).map_err(anyhow::Error::msg)?;
    let cfg = a.rig.load()?;
    let settings = FmuSettings::new(&cfg, version, &a.model)?;
    let files = FmuFiles::new(&cfg, &settings)?;
    let library = match a.library {
        Some(p) => p,
        None => package::library_beside(&std::env::current_exe()?)?,
    };
    let bytes =
        std::fs::read(&library).with_context(|| format!("reading {}", library.display()))?;
    create_parent(&a.output)?;
    package::write_fmu(&a.output, &files, &bytes)?;
    let s = Summary {
        output: a.output.display().to_string(),
        fmi_version: version.as_str(),
        model: settings.model.clone(),
        guid: twin::fmu::token(&files.fmu_toml, &files.rig_toml),
        library: library.display().to_string(),
        bytes: std::fs::metadata(&a.output)?.len(),
    };
    print_json_or(a.json, &s, || {
        format!(
            "{}: FMI {} co-simulation FMU, model {}, {} {} ({} bytes)\n",
            s.output, s.fmi_version, s.model, s.guid, s.library, s.bytes
        )
    })
}
