//! Integer arguments that the core takes as `usize` (radius, ROI bounds, grid and camera sizes).
//!
//! pyo3's own `usize` extraction raises `OverflowError` for a negative value and does not say which
//! argument was wrong. These helpers take the Python object and raise `fastobstacle.InvalidInputError`
//! naming the argument instead (or `TypeError` for something that is not an integer at all).

use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;

use crate::errors::invalid;

/// A non-negative integer (anything with `__index__`, NumPy integers included) as `usize`.
pub fn size_arg(py: Python<'_>, name: &str, v: &Bound<'_, PyAny>) -> PyResult<usize> {
    if let Ok(n) = v.extract::<usize>() {
        return Ok(n);
    }
    // The slow path runs only for a bad value: find out which kind of bad, to say so.
    let index = match py.import("operator")?.getattr("index")?.call1((v,)) {
        Ok(i) => i,
        Err(_) => {
            let ty = v.get_type().name().map(|n| n.to_string()).unwrap_or_else(|_| "?".into());
            return Err(PyTypeError::new_err(format!("{name}: expected an integer, got {ty}")));
        }
    };
    if index.lt(0)? {
        Err(invalid(py, format!("{name}: must be ≥ 0, got {index}")))
    } else {
        Err(invalid(py, format!("{name}: must be at most {}, got {index}", usize::MAX)))
    }
}

/// A tuple of `N` non-negative integers.
pub fn size_tuple<const N: usize>(py: Python<'_>, name: &str, v: &Bound<'_, PyAny>) -> PyResult<[usize; N]> {
    let bad_len = || PyTypeError::new_err(format!("{name}: expected a tuple of {N} integers"));
    let items: Vec<Bound<'_, PyAny>> = v.extract().map_err(|_| bad_len())?;
    if items.len() != N {
        return Err(bad_len());
    }
    let mut out = [0usize; N];
    for (o, item) in out.iter_mut().zip(&items) {
        *o = size_arg(py, name, item)?;
    }
    Ok(out)
}
