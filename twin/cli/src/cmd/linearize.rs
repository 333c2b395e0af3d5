//! `beamtwin linearize`: the twin's discrete plant for a design tool (JSON or `.npz`).

use std::path::PathBuf;

use anyhow::{Context, Result};
use serde::Serialize;

use crate::args::{create_parent, print_json_or, refuse_overwrite, RigArg};
use twin::analysis::plant::{linearize, parse_inputs, parse_outputs, ModeChoice, PlantMode};

/// The discrete plant at the tick rate as a controller sees it (D/A, amplifier, beam modes,
/// sensors, lag as delay states, high-pass filters, A/D volts), from the linear twin.
#[derive(clap::Args)]
#[command(
    after_help = "Example:\n  beamtwin linearize -o plant.npz\n  beamtwin linearize --modes 2 --inputs dac_v --outputs accel_v,pzt_sensor_v -o plant.json\n\nx[k+1] = A x[k] + B u[k], y[k] = C x[k] (D = 0): y[k] is the sample the law reads at tick k, u[k]\nwhat it writes then. `--modes all` equals `simulate --model linear`, `--modes K` `--model linear:K`.\nLeft out: quantisation, noise, clipping, the amplifier's saturation and dead zone."
)]
pub struct Args {
    #[command(flatten)]
    rig: RigArg,
    /// Beam modes kept: `all` (the linear twin's every mode: `simulate --model linear`), `band`
    /// (only the modes placed on the physical model below the sampling Nyquist frequency), or K
    /// (the lowest K: `--model linear:K`).
    #[arg(long, default_value = "all")]
    modes: String,
    /// Inputs, comma-separated: dac_v, tip_force_n.
    #[arg(long, default_value = "dac_v,tip_force_n")]
    inputs: String,
    /// Outputs, comma-separated: accel_v, pzt_sensor_v, tip_deflection_m, tip_accel_mps2.
    #[arg(long, default_value = "accel_v,pzt_sensor_v")]
    outputs: String,
    /// The plant file: .json (MATLAB jsondecode, Python json) or .npz (NumPy np.load).
    #[arg(short, long)]
    output: PathBuf,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Serialize)]
struct Summary {
    output: String,
    states: usize,
    inputs: Vec<&'static str>,
    outputs: Vec<&'static str>,
    ts_s: f64,
    model: String,
    modes: Vec<PlantMode>,
}

/// Run it.
pub fn run(a: Args) -> Result<()> {
    let modes = ModeChoice::parse(&a.modes)?;
    let inputs = parse_inputs(&a.inputs)?;
    let outputs = parse_outputs(&a.outputs)?;
    twin::analysis::plant::PlantFormat::of(&a.output)?;
    refuse_overwrite(&a.output, "-o", a.rig.beam.as_deref())?;
    let cfg = a.rig.load()?;
    let plant = linearize(&cfg, modes, &inputs, &outputs)?;
    create_parent(&a.output)?;
    plant
        .write(&a.output)
        .with_context(|| format!("writing {}", a.output.display()))?;
    let s = Summary {
        output: a.output.display().to_string(),
        states: plant.order(),
        inputs: plant.inputs.iter().map(|i| i.name()).collect(),
        outputs: plant.outputs.iter().map(|o| o.name()).collect(),
        ts_s: plant.ts_s,
        model: plant.model.clone(),
        modes: plant.modes.clone(),
    };
    print_json_or(a.json, &s, || {
        let mut t = format!(
            "{}: {} states, inputs {}, outputs {}, Ts {} s (equals simulate --model {})\n",
            s.output,
            s.states,
            s.inputs.join(","),
            s.outputs.join(","),
            s.ts_s,
            s.model
        );
        for m in &s.modes {
            t += &format!(
                "  mode {:>2}  {:>8.3} Hz  zeta {:.5}\n",
                m.mode, m.frequency_hz, m.damping_ratio
            );
        }
        t
    })
}
