//! The whole-run commands from Python: `simulate` (`twin::runs::simulate`, as `beamtwin
//! simulate`) and `modes` (the band table, as `beamtwin modes`).

use std::path::PathBuf;

use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use twin::model::excitation::Excitation;
use twin::model::TwinModel;
use twin::runs::RunSpec;

use crate::errors::{argument, chain, json_to_py, to_py};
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

/// A number given from Python that must be finite and > 0 (≥ 0 with `zero_ok`).
fn check(name: &str, v: f64, zero_ok: bool) -> PyResult<()> {
    if v.is_finite() && (v > 0.0 || (zero_ok && v == 0.0)) {
        Ok(())
    } else {
        let want = if zero_ok { "≥ 0" } else { "> 0" };
        Err(argument(name, format!("must be {want}, got {v}")))
    }
}

/// Say a reader's warning (a truncated log read up to its damage) as a Python `UserWarning`.
fn warn_all(py: Python<'_>, warnings: &[String]) -> PyResult<()> {
    let category = py.get_type::<pyo3::exceptions::PyUserWarning>();
    for w in warnings {
        let msg = std::ffi::CString::new(w.replace('\0', " ")).map_err(to_py)?;
        PyErr::warn(py, &category, &msg, 1)?;
    }
    Ok(())
}

/// f, ζ with intervals, phase lags and Δt from one or more run logs, as `beamtwin identify
/// --json` prints it (a dict). A truncated log is read up to its damage, with a warning.
#[pyfunction]
#[pyo3(signature = (logs, split_hz=6.4))]
pub fn identify(py: Python<'_>, logs: Vec<PathBuf>, split_hz: f64) -> PyResult<Py<PyAny>> {
    check("split_hz", split_hz, false)?;
    if logs.is_empty() {
        return Err(argument("logs", "name at least one log"));
    }
    let (id, warnings) = py
        .detach(|| -> Result<_, String> {
            let mut all = Vec::new();
            let mut detected = Vec::new();
            let mut diagrams = Vec::new();
            let mut warnings = Vec::new();
            for p in &logs {
                let (log, w) = hw::log::read_log_recovering(p).map_err(|e| chain(&e))?;
                warnings.extend(w);
                let one = twin::ident::identify_log(&log, split_hz)
                    .map_err(|e| format!("identifying {}: {}", p.display(), chain(&e)))?;
                detected.push(one.detected.kind);
                diagrams.extend(one.diagram);
                all.extend(one.modes);
            }
            let mut id = twin::ident::combine(all);
            id.excitation_detected = detected.join(", ");
            id.stabilisation = diagrams;
            Ok((id, warnings))
        })
        .map_err(crate::errors::BeamtwinError::new_err)?;
    warn_all(py, &warnings)?;
    json_to_py(py, &id)
}

/// How far two runs are apart (twin against rig: NRMSE, identified modes, offsets), as
/// `beamtwin compare a b --json` prints it (a dict).
#[pyfunction]
#[pyo3(signature = (a, b, align="xcorr", max_offset_s=5.0, split_hz=8.0, skip_s=0.0))]
pub fn compare(
    py: Python<'_>,
    a: PathBuf,
    b: PathBuf,
    align: &str,
    max_offset_s: f64,
    split_hz: f64,
    skip_s: f64,
) -> PyResult<Py<PyAny>> {
    use twin::compare::{compare_logs, read_pair, Align, CompareOptions};
    check("max_offset_s", max_offset_s, false)?;
    check("split_hz", split_hz, false)?;
    check("skip_s", skip_s, true)?;
    let opts = CompareOptions {
        align: Align::parse(align).map_err(to_py)?,
        max_offset_s,
        split_hz,
        skip_s,
        ..CompareOptions::default()
    };
    let (cmp, warnings) = py
        .detach(|| -> Result<_, twin::error::TwinError> {
            let (la, lb, warnings) = read_pair(&a, &b)?;
            let (an, bn) = (a.display().to_string(), b.display().to_string());
            let (cmp, _) = compare_logs(&la, &an, &lb, &bn, &opts)?;
            Ok((cmp, warnings))
        })
        .map_err(to_py)?;
    warn_all(py, &warnings)?;
    json_to_py(py, &cmp)
}
