//! `fastobstacle._core`: the thin pyo3 layer over `fastobstacle-core`. Validation that needs Python
//! (dtype dispatch, contiguity) happens in the `fastobstacle` package; everything here hands NumPy memory to
//! the core without copying and releases the GIL while the core works.

mod arrays;
mod dbscan;
mod errors;
mod obstacle;
mod projection;
mod resize;
mod roi;
mod telea;

use pyo3::prelude::*;

/// Panics inside the guarded, GIL-released section; lets the tests prove that a panic in the core reaches
/// Python as `fastobstacle.InternalError` and leaves the interpreter running.
#[pyfunction]
fn _panic_for_tests(py: Python<'_>) -> PyResult<()> {
    errors::run_detached(py, || -> Result<(), fastobstacle_core::Error> { panic!("deliberate test panic") })
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    errors::register(m)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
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
    Ok(())
}
