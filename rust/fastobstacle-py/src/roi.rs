//! `_core.roi_fraction`: the ROI thresholding kernel on its own.

use fastobstacle_core::roi::{roi_fraction as core_roi_fraction, Roi};
use numpy::PyReadonlyArray2;
use pyo3::prelude::*;

use crate::args::size_tuple;
use crate::arrays::{c_slice, shape2};
use crate::errors::run_detached;

/// Share of non-zero cells of a uint8 mask inside rows `r0..r1`, columns `c0..c1`.
#[pyfunction]
pub fn roi_fraction(py: Python<'_>, mask: PyReadonlyArray2<'_, u8>, roi: &Bound<'_, PyAny>) -> PyResult<f64> {
    let [r0, r1, c0, c1] = size_tuple::<4>(py, "roi", roi)?;
    let (rows, cols) = shape2(&mask);
    let m = c_slice(py, "mask", &mask)?;
    let roi = Roi { row_start: r0, row_stop: r1, col_start: c0, col_stop: c1 };
    run_detached(py, move || core_roi_fraction(m, rows, cols, &roi))
}
