//! beamtwin's physics twin.
pub mod analytic;
pub mod bench;
pub mod chain;
pub mod config;
pub mod error;
pub mod experiment;
pub mod fe;
pub mod identify;
pub mod modal;
pub mod report;
pub mod tuning;
