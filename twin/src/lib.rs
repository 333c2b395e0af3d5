//! beamtwin's physics twin.
pub mod chain;
pub mod config;
pub mod error;
pub mod tuning;
