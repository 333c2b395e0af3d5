//! `beamtwin`: the command line. Parses with [`Cli`] (the grammar lives in the library,
//! `cli.rs`), runs the subcommand (one module per subcommand, `cmd/`), and
//! maps the outcome to the exit status: 0, 1 (error or bad input), 2 (malformed command line),
//! 3 (`compare` found a threshold exceeded).

use std::io::Write;
use std::process::ExitCode;

use beamtwin::{args, cli::Cli, cmd};
use clap::Parser;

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
    match cli.run() {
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
