//! The Python side of the core's error enum, and the guard every call into the core goes through.
//!
//! Hierarchy (all importable from `fastobstacle`):
//! `FastObstacleError(Exception)` ← `InvalidInputError(FastObstacleError, ValueError)` and
//! `InternalError(FastObstacleError, RuntimeError)`. `InvalidInputError` is a `ValueError`, so callers
//! that catch the builtin keep working. A Rust panic never crosses the boundary as pyo3's
//! `PanicException` (a `BaseException`); it becomes `InternalError`.

use std::panic::{catch_unwind, AssertUnwindSafe};

use fastobstacle_core::Error;
use pyo3::exceptions::{PyException, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyTuple, PyType};

static BASE: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static INVALID: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static INTERNAL: PyOnceLock<Py<PyType>> = PyOnceLock::new();

fn make_type<'py>(py: Python<'py>, name: &str, doc: &str, bases: Bound<'py, PyTuple>) -> PyResult<Py<PyType>> {
    let ns = PyDict::new(py);
    ns.set_item("__module__", "fastobstacle")?;
    ns.set_item("__doc__", doc)?;
    let ty = py.import("builtins")?.getattr("type")?.call1((name, bases, ns))?;
    Ok(ty.cast_into::<PyType>()?.unbind())
}

/// Creates the exception classes and adds them to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    let base = BASE.get_or_try_init(py, || {
        make_type(
            py,
            "FastObstacleError",
            "Base class of every error fastobstacle raises.",
            PyTuple::new(py, [py.get_type::<PyException>()])?,
        )
    })?;
    let invalid = INVALID.get_or_try_init(py, || {
        make_type(
            py,
            "InvalidInputError",
            "An argument has the wrong value, shape, dtype or contents. Also a ValueError.",
            PyTuple::new(py, [base.bind(py).clone(), py.get_type::<PyValueError>()])?,
        )
    })?;
    let internal = INTERNAL.get_or_try_init(py, || {
        make_type(
            py,
            "InternalError",
            "A bug in fastobstacle (a Rust panic caught at the boundary). Please report it.",
            PyTuple::new(py, [base.bind(py).clone(), py.get_type::<PyRuntimeError>()])?,
        )
    })?;
    m.add("FastObstacleError", base.bind(py))?;
    m.add("InvalidInputError", invalid.bind(py))?;
    m.add("InternalError", internal.bind(py))?;
    Ok(())
}

fn raise(py: Python<'_>, cell: &PyOnceLock<Py<PyType>>, msg: String) -> PyErr {
    match cell.get(py) {
        Some(ty) => PyErr::from_type(ty.bind(py).clone(), msg),
        None => PyRuntimeError::new_err(msg),
    }
}

/// Maps a core error onto `InvalidInputError`.
pub fn to_py(py: Python<'_>, e: Error) -> PyErr {
    raise(py, &INVALID, e.to_string())
}

/// `InvalidInputError` with a message of the binding's own.
pub fn invalid(py: Python<'_>, msg: impl Into<String>) -> PyErr {
    raise(py, &INVALID, msg.into())
}

/// Runs `f` without the GIL and turns both its error and any panic into Python exceptions.
pub fn run_detached<T, F>(py: Python<'_>, f: F) -> PyResult<T>
where
    T: Send,
    F: FnOnce() -> Result<T, Error> + Send,
{
    let outcome = py.detach(move || catch_unwind(AssertUnwindSafe(f)));
    match outcome {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(to_py(py, e)),
        Err(panic) => {
            let what = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            Err(raise(py, &INTERNAL, format!("internal error in fastobstacle's Rust core: {what}")))
        }
    }
}
