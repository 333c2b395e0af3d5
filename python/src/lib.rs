//! The `beamtwin` Python package's extension module (`beamtwin._beamtwin`): thin PyO3 wrappers
//! over the twin library, no second implementation. [`stepper`] is the twin a tick at a time
//! (`Twin`, over `twin::runs::stepper::Stepper`; `TwinBatch`, several stepped in parallel) and a shipped law stepped from Python (`Law`);
//! [`runs`] the whole-run commands (`simulate`, `modes`, `identify`, `compare`); [`logs`] a run log as NumPy columns
//! (`read_log`, over `hw::log::read_log`); [`errors`] the one exception and its mapping.
//!
//! PyO3's macros expand to `unsafe` FFI glue, so this crate alone allows `unsafe_code` (the
//! workspace denies it; hw::comedi is the other exception). No hand-written `unsafe` lives here.
#![allow(unsafe_code)]

use pyo3::prelude::*;

pub mod errors;
pub mod logs;
pub mod runs;
pub mod stepper;

/// The extension module.
#[pymodule]
fn _beamtwin(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("BeamtwinError", m.py().get_type::<errors::BeamtwinError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<stepper::Twin>()?;
    m.add_class::<stepper::Law>()?;
    m.add_class::<stepper::TwinBatch>()?;
    m.add_function(wrap_pyfunction!(logs::read_log, m)?)?;
    m.add_function(wrap_pyfunction!(runs::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(runs::modes, m)?)?;
    m.add_function(wrap_pyfunction!(runs::identify, m)?)?;
    m.add_function(wrap_pyfunction!(runs::compare, m)?)?;
    Ok(())
}
