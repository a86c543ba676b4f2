//! `fastobstacle._core`: the thin pyo3 layer over `fastobstacle-core`. Validation that needs Python
//! (dtype dispatch, contiguity) happens in the `fastobstacle` package; everything here hands NumPy memory to
//! the core without copying and releases the GIL while the core works.

// No unsafe code in the binding; pyo3 and rust-numpy hold the FFI.
#![deny(unsafe_code)]

mod args;
mod arrays;
mod dbscan;
mod errors;
mod obstacle;
mod projection;
mod resize;
mod roi;
mod scratch;
mod telea;

use pyo3::prelude::*;

/// Panics inside the guarded, GIL-released section; lets the tests prove that a panic in the core reaches
/// Python as `fastobstacle.InternalError` and leaves the interpreter running.
#[pyfunction]
fn _panic_for_tests(py: Python<'_>) -> PyResult<()> {
    errors::run_detached(py, || -> Result<(), fastobstacle_core::Error> { panic!("deliberate test panic") })
}

/// `a + b` computed in the core, GIL released. Lets the tests prove that the core keeps its overflow checks
/// in release builds: an overflow panics there and reaches Python as `fastobstacle.InternalError`.
#[pyfunction]
fn _overflow_for_tests(py: Python<'_>, a: usize, b: usize) -> PyResult<usize> {
    errors::run_detached(py, move || -> Result<usize, fastobstacle_core::Error> { Ok(fastobstacle_core::overflow_probe(a, b)) })
}

/// Bytes of kernel scratch the calling thread keeps between calls: `(projection, telea)`. Each is at most
/// `SCRATCH_KEEP_BYTES` after any call; the tests check that bound.
#[pyfunction]
fn _scratch_bytes_for_tests() -> (usize, usize) {
    (projection::scratch_bytes(), telea::scratch_bytes())
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    errors::register(m)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("SCRATCH_KEEP_BYTES", scratch::SCRATCH_KEEP_BYTES)?;
    m.add_function(wrap_pyfunction!(dbscan::dbscan_grid_u8, m)?)?;
    m.add_function(wrap_pyfunction!(dbscan::dbscan_grid_u16, m)?)?;
    m.add_function(wrap_pyfunction!(dbscan::dbscan_grid_f32, m)?)?;
    m.add_function(wrap_pyfunction!(dbscan::dbscan_grid_f64, m)?)?;
    m.add_function(wrap_pyfunction!(roi::roi_fraction, m)?)?;
    m.add_function(wrap_pyfunction!(resize::normalize_depth, m)?)?;
    m.add_function(wrap_pyfunction!(resize::resize_bilinear_u8, m)?)?;
    m.add_function(wrap_pyfunction!(projection::project_points, m)?)?;
    m.add_function(wrap_pyfunction!(projection::near_samples_mask, m)?)?;
    m.add_function(wrap_pyfunction!(projection::keep_near_samples, m)?)?;
    m.add_function(wrap_pyfunction!(projection::nearest_fill, m)?)?;
    m.add_function(wrap_pyfunction!(telea::inpaint_telea_u8, m)?)?;
    m.add_function(wrap_pyfunction!(telea::inpaint_telea_u16, m)?)?;
    m.add_function(wrap_pyfunction!(telea::inpaint_telea_f32, m)?)?;
    m.add_function(wrap_pyfunction!(telea::inpaint_telea_u8c3, m)?)?;
    m.add_class::<obstacle::Algorithm1>()?;
    m.add_function(wrap_pyfunction!(_panic_for_tests, m)?)?;
    m.add_function(wrap_pyfunction!(_overflow_for_tests, m)?)?;
    m.add_function(wrap_pyfunction!(_scratch_bytes_for_tests, m)?)?;
    Ok(())
}
