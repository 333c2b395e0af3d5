//! The `beamtwin` command line as a library, so its parts can be tested: [`cmd`] (one module
//! per subcommand), [`args`] (what the commands share), [`console`] (the ratatui operator
//! console: state, drawing, keys, the paced loop), [`live`] (the Foxglove live view),
//! [`live_bench`] (its stalled-viewer benchmark) and [`video`] (the twin's modes and logs as
//! the renderer's frames). `main.rs` only parses and dispatches.

pub mod args;
pub mod cmd;
pub mod console;
pub mod live;
pub mod live_bench;
pub mod video;
