//! # twin — beamtwin's physics and analysis, as a library
//!
//! The Qiu et al. 2009 smart cantilever as a **rapier3d-f64 multibody chain**: N rigid segments,
//! revolute joints with implicit springs, PZT moments as joint torques, the tip accelerometer as a
//! point mass. Beside it, independent references (analytic Euler–Bernoulli, a Hermite FE beam),
//! the physical model (that FE beam with the patches, the accelerometer's rotary inertia and the
//! clamp, calibrated to the rig's measured f1, f2), the modal analysis of the twin's own discrete
//! step map, and the placement of its eigenvalues that makes the twin reproduce the model in
//! every mode below the sampling Nyquist frequency; runs on the twin and on a rig, the
//! identification, comparison and calibration of their logs, and operator training.
//! The command-line program is the `beamtwin` package (`twin/cli`).
//!
//! ```
//! use twin::prelude::*;
//!
//! let cfg = BeamConfig::qiu2009();            // the embedded default rig
//! let mut beam = Beam::new(&cfg).unwrap();    // on the model calibrated to 2.50 / 16.41 Hz
//! beam.set_actuator_voltage(100.0);           // PZT moment M = −c·V over x1..x2
//! let out = beam.step();                      // one 2 ms tick
//! assert!(out.time_s > 0.0);
//!
//! let modes = twin_modes(&mut beam, 2).unwrap();
//! assert!((modes[0].frequency_hz - 2.50).abs() < 0.005);
//! ```
//!
//! Floors, bottom up (a module imports only from its own floor's files below it and from lower
//! floors; `ARCHITECTURE.md` has the map):
//! 1. [`error`], [`config`] — data and validation;
//! 2. [`reference`] — analytic and FE references, the calibrated physical model;
//! 3. [`model`] — the rapier twin, its linear model, modal analysis, placement, signal chain,
//!    excitations, the twin backend;
//! 4. [`ident`], [`runs`], [`analysis`] — identification, runs (simulate, rig, emulator,
//!    metrics), loop analysis;
//! 5. [`text`], [`plots`], [`import`] — tables, pictures, CSV import; [`shadow`] — the
//!    Kalman filter that runs beside a run, its virtual sensors and fault detector;
//! 6. [`compare`], [`calibrate`], [`train`], [`demo`], [`bench`](mod@bench), [`fmu`] (the
//!    FMU's variables, description and archive) — what the commands do.

pub mod analysis;
pub mod bench;
pub mod calibrate;
pub mod compare;
pub mod config;
pub mod demo;
pub mod error;
pub mod fmu;
pub mod ident;
pub mod import;
pub mod model;
pub mod plots;
pub mod reference;
pub mod runs;
pub mod shadow;
pub mod sweep;
pub mod text;
pub mod train;

/// The usual imports.
pub mod prelude {
    pub use crate::config::BeamConfig;
    pub use crate::error::TwinError;
    pub use crate::model::{
        twin_modes, Beam, BeamOutputs, ChainLayout, ChainState, Excitation, JointParams,
        SignalChain, TwinBackend, TwinMode,
    };
    pub use crate::reference::{Cantilever, FeBeam, FeOptions};
}
