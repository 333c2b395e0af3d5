//! The package's one exception, `beamtwin.BeamtwinError` (a `ValueError`), and the mapping of
//! the library's errors onto it: the message is the error's chain, which names the key, argument
//! or file.

use pyo3::prelude::*;

pyo3::create_exception!(
    _beamtwin,
    BeamtwinError,
    pyo3::exceptions::PyValueError,
    "An error of the twin library: its message names the key, argument or file at fault."
);

/// The error `e` and its sources, joined with `: `.
pub fn chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut src = e.source();
    while let Some(c) = src {
        let m = c.to_string();
        if !s.contains(&m) {
            s += ": ";
            s += &m;
        }
        src = c.source();
    }
    s
}

/// A library error as the Python exception.
pub fn to_py(e: impl std::error::Error) -> PyErr {
    BeamtwinError::new_err(chain(&e))
}

/// An argument refused by the package itself, naming it.
pub fn argument(name: &str, message: impl std::fmt::Display) -> PyErr {
    BeamtwinError::new_err(format!("invalid {name}: {message}"))
}

/// A value turned into Python through `json.loads` of its serde JSON (what `--json` prints).
pub fn json_to_py<T: serde::Serialize>(py: Python<'_>, value: &T) -> PyResult<Py<PyAny>> {
    let text = serde_json::to_string(value).map_err(to_py)?;
    Ok(py.import("json")?.call_method1("loads", (text,))?.unbind())
}
