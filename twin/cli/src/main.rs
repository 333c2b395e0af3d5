//! `beamtwin`: the command line. Parses, dispatches to one module per subcommand (`cmd/`), and
//! maps the outcome to the exit status: 0, 1 (error or bad input), 2 (malformed command line),
//! 3 (`compare` found a threshold exceeded).

use std::io::Write;
use std::process::ExitCode;

use beamtwin::{args, cmd};
use clap::{Parser, Subcommand};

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
    Modes(cmd::modes::Args),
    Tune(cmd::tune::Args),
    Demo(cmd::demo::Args),
    Simulate(cmd::simulate::Args),
    Identify(cmd::identify::Args),
    Analyse(cmd::analyse::Args),
    Render(cmd::render::Args),
    Serve(cmd::serve::Args),
    Keygen(cmd::keygen::Args),
    Run(cmd::run::Args),
    Import(cmd::import::Args),
    Compare(cmd::compare::Args),
    Calibrate(cmd::calibrate::Args),
    Train(cmd::train::Args),
    Bench(cmd::bench::Args),
    Soak(cmd::soak::Args),
    Sweep(cmd::sweep::Args),
}

fn main() -> ExitCode {
    beamtwin::video::quiet_headless_vulkan();
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        // A value out of its range is bad input (1); a malformed command line is usage (2).
        Err(e) if e.kind() == clap::error::ErrorKind::ValueValidation => {
            let _ = e.print();
            return ExitCode::FAILURE;
        }
        Err(e) => e.exit(),
    };
    let result = match cli.command {
        Command::Modes(a) => cmd::modes::run(a),
        Command::Tune(a) => cmd::tune::run(a),
        Command::Demo(a) => cmd::demo::run(a),
        Command::Simulate(a) => cmd::simulate::run(a),
        Command::Identify(a) => cmd::identify::run(a),
        Command::Analyse(a) => cmd::analyse::run(a),
        Command::Render(a) => cmd::render::run(a),
        Command::Serve(a) => cmd::serve::run(a),
        Command::Keygen(a) => cmd::keygen::run(a),
        Command::Run(a) => cmd::run::run(a),
        Command::Import(a) => cmd::import::run(a),
        Command::Compare(a) => cmd::compare::run(a),
        Command::Calibrate(a) => cmd::calibrate::run(a),
        Command::Train(a) => cmd::train::run(a),
        Command::Bench(a) => cmd::bench::run(a),
        Command::Soak(a) => cmd::soak::run(a),
        Command::Sweep(a) => cmd::sweep::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        // `let _ = writeln!`: a lost terminal or closed stderr must not turn an error to a panic.
        Err(e) if e.is::<cmd::compare::ThresholdsExceeded>() => {
            let _ = writeln!(std::io::stderr(), "{e}");
            ExitCode::from(3)
        }
        Err(e) => {
            let _ = writeln!(std::io::stderr(), "error: {}", args::report(&e));
            ExitCode::FAILURE
        }
    }
}
