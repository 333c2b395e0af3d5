//! # twin — beamtwin's physics
//!
//! The Qiu et al. 2009 smart cantilever as a **rapier3d-f64 multibody chain**: N rigid segments,
//! revolute joints with implicit springs, PZT moments as joint torques, the tip accelerometer as a
//! point mass. Beside it, independent references (analytic Euler–Bernoulli, a Hermite FE beam),
//! the modal analysis of the twin's own discrete step map, and the tuning that makes the twin's
//! modes 1–2 hit the rig's measured frequency and damping.
//!
//! ```
//! use twin::prelude::*;
//!
//! let cfg = BeamConfig::qiu2009();            // the embedded default rig
//! let mut beam = Beam::new(&cfg).unwrap();    // tuned to f = 2.50 / 16.41 Hz
//! beam.set_actuator_voltage(100.0);           // PZT moment M = −c·V over x1..x2
//! let out = beam.step();                      // one 2 ms tick
//! assert!(out.time_s > 0.0);
//!
//! let modes = twin_modes(&mut beam, 2).unwrap();
//! assert!((modes[0].frequency_hz - 2.50).abs() < 0.005);
//! ```
//!
//! Modules: [`config`] (rig TOML and validation), [`chain`] (the rapier twin), [`analytic`] and
//! [`fe`] (references), [`modal`] (step-map eigen-analysis), [`tuning`], [`identify`] and
//! [`experiment`] (free decay), [`signal_chain`] (sensors, charge amplifiers, A/D, D/A, HV
//! amplifier), [`excitation`], [`backend`] (the twin behind `hw::Backend`), [`run`] (one logged
//! closed-loop run) and [`metrics`], [`log_identify`] (f, ζ, Lissajous lags from logs),
//! [`sysid`] (ERA with stabilisation, Welch/H1, cross-correlation delay), [`import`] (a DAQ
//! logger's CSV to a run log), [`compare`] (twin against rig: alignment, metrics, reports),
//! [`calibrate`] (fit modal targets, actuator gain and sensor lag to rig logs), [`train`] and
//! [`train_console`] (operator training: scenarios, faults, scoring, the live console),
//! [`loop_analysis`] and [`analysis_report`] (the law's loop on the twin's linearised tick map),
//! [`plots`], [`presets`] (the shipped controllers), [`demo`], [`report`] (`beamtwin modes`),
//! [`bench`](mod@bench).

pub mod analysis_report;
pub mod analytic;
pub mod backend;
pub mod bench;
pub mod calibrate;
pub mod chain;
pub mod comedi_backend;
pub mod compare;
pub mod config;
pub mod demo;
pub mod error;
pub mod excitation;
pub mod experiment;
pub mod fe;
pub mod identify;
pub mod import;
pub mod log_identify;
pub mod loop_analysis;
pub mod metrics;
pub mod modal;
pub mod plots;
pub mod presets;
pub mod report;
pub mod rig_run;
pub mod run;
pub mod serve;
pub mod signal_chain;
pub mod sysid;
pub mod train;
pub mod train_console;
pub mod tuning;
pub mod video;

/// The usual imports.
pub mod prelude {
    pub use crate::analytic::Cantilever;
    pub use crate::backend::TwinBackend;
    pub use crate::chain::{Beam, BeamOutputs, ChainLayout, ChainState, JointParams};
    pub use crate::config::BeamConfig;
    pub use crate::error::TwinError;
    pub use crate::excitation::Excitation;
    pub use crate::fe::{FeBeam, FeOptions};
    pub use crate::modal::{twin_modes, TwinMode};
    pub use crate::signal_chain::SignalChain;
    pub use crate::tuning::{tune, TuningParams};
}
