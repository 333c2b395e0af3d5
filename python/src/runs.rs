//! The whole-run commands from Python: `simulate` (`twin::runs::simulate`, as `beamtwin
//! simulate`) and `modes` (the band table, as `beamtwin modes`).

use std::path::PathBuf;

use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use twin::model::excitation::Excitation;
use twin::model::TwinModel;
use twin::runs::RunSpec;

use crate::errors::{argument, json_to_py, to_py};
use crate::stepper::load_rig;

/// One closed-loop run on the twin, as `beamtwin simulate` runs it: `controller` a preset name,
/// a controller TOML file or `none`; `excite` as `--excite`; `seed` the noise seed (default: the
/// rig's); `log_path` where to write the MCAP log (default: none). Returns a dict: `summary`
/// (what `simulate --json` prints), `warnings`, and `trace` (the run's time series as arrays).
#[pyfunction]
#[pyo3(signature = (controller="none", excite="tap", duration_s=10.0, seed=None, model="rapier", rig=None, log_path=None, shape_rate_hz=0.0))]
#[allow(clippy::too_many_arguments)]
pub fn simulate<'py>(
    py: Python<'py>,
    controller: &str,
    excite: &str,
    duration_s: f64,
    seed: Option<u64>,
    model: &str,
    rig: Option<PathBuf>,
    log_path: Option<PathBuf>,
    shape_rate_hz: f64,
) -> PyResult<Bound<'py, PyDict>> {
    if !(duration_s.is_finite() && duration_s > 0.0) {
        return Err(argument(
            "duration_s",
            format!("must be > 0, got {duration_s}"),
        ));
    }
    if !(shape_rate_hz.is_finite() && shape_rate_hz >= 0.0) {
        return Err(argument(
            "shape_rate_hz",
            format!("must be ≥ 0, got {shape_rate_hz}"),
        ));
    }
    let mut cfg = load_rig(rig, None)?;
    if let Some(s) = seed {
        cfg.signal_chain.seed = s;
    }
    let spec = RunSpec {
        controller: twin::config::resolve(controller).map_err(to_py)?,
        excitation: Excitation::parse(excite, &cfg.excitation).map_err(to_py)?,
        duration_s,
        shape_rate_hz,
        log_path,
        model: TwinModel::parse(model).map_err(to_py)?,
    };
    let run = py
        .detach(|| {
            let params = twin::model::tuned_params(&cfg)?;
            twin::runs::simulate(&cfg, &params, &spec)
        })
        .map_err(to_py)?;
    let d = PyDict::new(py);
    d.set_item("summary", json_to_py(py, &run.summary)?)?;
    d.set_item("warnings", run.warnings.clone())?;
    let t = PyDict::new(py);
    let tr = run.trace;
    for (k, v) in [
        ("t_s", tr.t_s),
        ("accel_v", tr.accel_v),
        ("pzt_sensor_v", tr.pzt_sensor_v),
        ("dac_v", tr.dac_v),
        ("amp_v", tr.amp_v),
        ("generator_v", tr.generator_v),
        ("tip_accel_mps2", tr.tip_accel_mps2),
        ("tip_deflection_m", tr.tip_deflection_m),
    ] {
        t.set_item(k, PyArray1::from_vec(py, v))?;
    }
    d.set_item("trace", t)?;
    Ok(d)
}

/// The band table of a rig, as `beamtwin modes --json` prints it (a dict).
#[pyfunction]
#[pyo3(signature = (rig=None, segments=None))]
pub fn modes(py: Python<'_>, rig: Option<PathBuf>, segments: Option<usize>) -> PyResult<Py<PyAny>> {
    let cfg = load_rig(rig, segments)?;
    let report = py
        .detach(|| twin::analysis::ModesReport::compute(&cfg))
        .map_err(to_py)?;
    json_to_py(py, &report)
}
