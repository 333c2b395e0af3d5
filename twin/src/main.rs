//! `beamtwin`: the command-line application of the beam twin.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};

use twin::config::BeamConfig;

#[derive(Parser)]
#[command(
    name = "beamtwin",
    version,
    about = "Digital twin of the Qiu et al. 2009 piezo-actuated cantilever (rapier3d multibody chain)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Modal table: paper values, analytic Euler–Bernoulli, FE, untuned and tuned twin.
    #[command(after_help = "Example:\n  beamtwin modes\n  beamtwin modes --segments 40 --json")]
    Modes {
        /// Rig config (TOML); default: the embedded Qiu et al. 2009 rig.
        #[arg(long)]
        beam: Option<PathBuf>,
        /// Override the number of segments N (any stored tuning is then redone).
        #[arg(long)]
        segments: Option<usize>,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Tune the twin to the config's modal targets and write the config back with `[twin.tuning]`.
    #[command(after_help = "Example:\n  beamtwin tune -o my-rig-tuned.toml")]
    Tune {
        /// Rig config (TOML); default: the embedded rig.
        #[arg(long)]
        beam: Option<PathBuf>,
        /// Override N before tuning.
        #[arg(long)]
        segments: Option<usize>,
        /// Where to write the tuned config.
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Real-time factor of the twin for N = 10, 20, 40 with the default physics settings.
    #[command(after_help = "Example:\n  beamtwin bench --json")]
    Bench {
        /// Rig config (TOML); default: the embedded rig.
        #[arg(long)]
        beam: Option<PathBuf>,
        /// Simulated seconds per run.
        #[arg(long, default_value_t = 10.0)]
        sim_s: f64,
        /// Segment counts to time.
        #[arg(long, value_delimiter = ',', default_values_t = vec![10, 20, 40])]
        segments: Vec<usize>,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
}

fn load(beam: &Option<PathBuf>, segments: Option<usize>) -> Result<BeamConfig> {
    let mut cfg = match beam {
        Some(p) => BeamConfig::from_file(p).with_context(|| format!("loading {}", p.display()))?,
        None => BeamConfig::qiu2009(),
    };
    if let Some(n) = segments {
        if n != cfg.twin.segments {
            cfg.twin.segments = n;
            cfg.twin.tuning = None;
        }
        cfg.validate()
            .with_context(|| "--segments gives an invalid twin.segments".to_string())?;
    }
    Ok(cfg)
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Modes {
            beam,
            segments,
            json,
        } => {
            let cfg = load(&beam, segments)?;
            let report = twin::report::ModesReport::compute(&cfg)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                print!("{}", report.table());
            }
        }
        Command::Tune {
            beam,
            segments,
            output,
        } => {
            let mut cfg = load(&beam, segments)?;
            let r = twin::tuning::tune(&cfg)?;
            cfg.twin.tuning = Some(r.params.clone());
            let text = cfg.to_toml_string()?;
            std::fs::write(&output, text)
                .with_context(|| format!("writing {}", output.display()))?;
            println!(
                "tuned in {} iterations: f = {:.4} / {:.4} Hz, zeta = {:.5} / {:.5}; wrote {}",
                r.iterations,
                r.modes[0].frequency_hz,
                r.modes[1].frequency_hz,
                r.modes[0].damping_ratio,
                r.modes[1].damping_ratio,
                output.display()
            );
        }
        Command::Bench {
            beam,
            sim_s,
            segments,
            json,
        } => {
            if !(sim_s.is_finite() && sim_s > 0.0) {
                anyhow::bail!("--sim-s must be a positive number of seconds, got {sim_s}");
            }
            let cfg = load(&beam, None)?;
            let report = twin::bench::run(&cfg, &segments, sim_s)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                println!(
                    "{:>8} {:>12} {:>12} {:>10}",
                    "segments", "substep_s", "real_time_x", "tick_us"
                );
                for r in &report.runs {
                    println!(
                        "{:>8} {:>12} {:>12.2} {:>10.1}",
                        r.segments, r.substep_s, r.real_time_factor, r.tick_us
                    );
                }
            }
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
