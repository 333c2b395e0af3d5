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

/// One variant per subcommand, each dispatched to its module's `run` (one list, no second match).
macro_rules! commands {
    ($($variant:ident => $module:ident),* $(,)?) => {
        #[derive(Subcommand)]
        enum Command { $($variant(cmd::$module::Args),)* }
        impl Command {
            fn run(self) -> anyhow::Result<()> {
                match self { $(Command::$variant(a) => cmd::$module::run(a),)* }
            }
        }
    };
}

commands! {
    Modes => modes, Tune => tune, Demo => demo, Simulate => simulate, Identify => identify,
    Analyse => analyse, Linearize => linearize, Design => design, Render => render,
    Serve => serve, Keygen => keygen, Run => run, Import => import, Compare => compare,
    Calibrate => calibrate, Train => train, Bench => bench, Soak => soak, Sweep => sweep,
}

fn main() -> ExitCode {
    beamtwin::video::quiet_headless_vulkan();
    hw::files::remember_inputs(); // no output of this command over any file it read (#24)
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        // A value out of its range is bad input (1); a malformed command line is usage (2).
        Err(e) if e.kind() == clap::error::ErrorKind::ValueValidation => {
            let _ = e.print();
            return ExitCode::FAILURE;
        }
        Err(e) => e.exit(),
    };
    match cli.command.run() {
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
