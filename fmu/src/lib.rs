//! # beamtwin-fmu — the twin as a Functional Mock-up Unit
//!
//! The shared library `beamtwin fmu` packs as `binaries/<platform>/beamtwin.so`: the FMI 2.0
//! co-simulation C ABI (`fmi2`) and the FMI 3.0 one (`fmi3`) over one safe instance
//! (`instance`: resources, parameters, the FMI state machine) that runs
//! [`twin::runs::stepper::Stepper`], the same backend and tick loop as `beamtwin simulate`.
//! The variables, `modelDescription.xml` and the archive are `twin::fmu`'s. The only crate
//! beside `hw::comedi` with `unsafe` code: the host's raw pointers, read in `ffi`.

// The FMI C ABI: `extern "C"` functions over the host's pointers (the workspace denies it
// elsewhere).
#![allow(unsafe_code)]

pub mod error;
pub mod ffi;
pub mod fmi2;
pub mod fmi3;
pub mod instance;
