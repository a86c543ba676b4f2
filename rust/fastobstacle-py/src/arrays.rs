//! Helpers for NumPy arrays crossing into the core: contiguous views in, fresh arrays out.

use numpy::ndarray::Dim;
use numpy::{Element, PyArray, PyArray2, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;

use crate::errors::invalid;

/// The row-major slice behind a C-contiguous 2-D array. The Python layer makes arrays contiguous first;
/// this is the last line of defence, so its message names the argument.
pub fn c_slice<'a, T: Element>(py: Python<'_>, name: &str, a: &'a PyReadonlyArray2<'_, T>) -> PyResult<&'a [T]> {
    a.as_slice().map_err(|_| invalid(py, format!("{name}: must be C-contiguous (use numpy.ascontiguousarray)")))
}

pub fn shape2<T: Element>(a: &PyReadonlyArray2<'_, T>) -> (usize, usize) {
    let s = a.shape();
    (s[0], s[1])
}

/// A new zero-filled C-contiguous `rows × cols` array.
pub fn zeros2<'py, T: Element>(py: Python<'py>, rows: usize, cols: usize) -> Bound<'py, PyArray<T, Dim<[usize; 2]>>> {
    PyArray2::<T>::zeros(py, [rows, cols], false)
}
