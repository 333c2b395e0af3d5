//! The `beamtwin` command line as a library, so its parts can be tested: [`cli`] (the grammar:
//! every subcommand and flag, and the one list dispatching them), [`cmd`] (one module
//! per subcommand), [`args`] (what the commands share), [`console`] (the ratatui operator
//! consoles: training and any run), [`control`] (the operator's hand on a running law),
//! [`live`] (the Foxglove live view), [`watch`] (what watches a run: live view, console, control),
//! [`live_bench`] (the stalled-viewer benchmark), [`shadow`] (`--shadow`'s flags and report) and [`video`] (the twin's modes and logs as
//! the renderer's frames). `main.rs` only parses and dispatches.

pub mod args;
pub mod cli;
pub mod cmd;
pub mod console;
pub mod control;
pub mod live;
pub mod live_bench;
pub mod shadow;
pub mod video;
pub mod watch;
