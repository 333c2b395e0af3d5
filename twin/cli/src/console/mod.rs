//! The operator's terminal consoles (ratatui): `train` for a training session on the twin,
//! `desk` for any run (simulate, or a rig run on any backend), and the widgets they share.

pub mod desk;
pub mod train;
pub mod widgets;

pub use train::{cycle, draw, handle_key, run, Ui, HELP, KEYS};
