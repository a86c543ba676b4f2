//! `_core.normalize_depth` and `_core.resize_bilinear_u8`: Algorithm 1's first two steps on their own, so
//! that each can be checked against NumPy and OpenCV separately.

use fastobstacle_core::normalize::{normalize_f32, normalize_f64, Normalization};
use fastobstacle_core::resize::resize_bilinear_u8 as core_resize;
use numpy::{PyArray2, PyArrayMethods, PyReadonlyArray2};
use pyo3::prelude::*;

use crate::args::size_arg;
use crate::arrays::{c_slice, shape2, zeros2};
use crate::errors::{invalid, run_detached};

pub fn parse_normalization(py: Python<'_>, mode: &str, depth_range: Option<(f64, f64)>) -> PyResult<Normalization> {
    match (mode, depth_range) {
        ("minmax", _) => Ok(Normalization::MinMax),
        ("fixed", Some((near, far))) => Ok(Normalization::Fixed { near, far }),
        ("fixed", None) => Err(invalid(py, "depth_range: normalization 'fixed' needs depth_range=(near, far)")),
        (other, _) => Err(invalid(py, format!("normalization: expected 'minmax' or 'fixed', got {other:?}"))),
    }
}

/// Depth (float32 or float64, 2-D, C-contiguous) → uint8 as Algorithm 1's step 1.
#[pyfunction]
#[pyo3(signature = (depth, normalization="minmax", depth_range=None))]
pub fn normalize_depth<'py>(
    py: Python<'py>,
    depth: &Bound<'py, PyAny>,
    normalization: &str,
    depth_range: Option<(f64, f64)>,
) -> PyResult<Bound<'py, PyArray2<u8>>> {
    let mode = parse_normalization(py, normalization, depth_range)?;
    if let Ok(d) = depth.extract::<PyReadonlyArray2<'py, f32>>() {
        let (rows, cols) = shape2(&d);
        let src = c_slice(py, "depth", &d)?;
        let out = zeros2::<u8>(py, rows, cols);
        {
            let mut rw = out.readwrite();
            let o = rw.as_slice_mut().expect("a fresh array is contiguous");
            run_detached(py, move || normalize_f32(src, rows, cols, mode, o))?;
        }
        return Ok(out);
    }
    let d = depth.extract::<PyReadonlyArray2<'py, f64>>().map_err(|_| invalid(py, "depth: expected a 2-D float32 or float64 array"))?;
    let (rows, cols) = shape2(&d);
    let src = c_slice(py, "depth", &d)?;
    let out = zeros2::<u8>(py, rows, cols);
    {
        let mut rw = out.readwrite();
        let o = rw.as_slice_mut().expect("a fresh array is contiguous");
        run_detached(py, move || normalize_f64(src, rows, cols, mode, o))?;
    }
    Ok(out)
}

/// uint8 bilinear resize, bit-exact with `cv2.resize(src, (out_cols, out_rows), INTER_LINEAR)`.
#[pyfunction]
pub fn resize_bilinear_u8<'py>(
    py: Python<'py>,
    src: PyReadonlyArray2<'py, u8>,
    out_rows: &Bound<'py, PyAny>,
    out_cols: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray2<u8>>> {
    let (out_rows, out_cols) = (size_arg(py, "out_rows", out_rows)?, size_arg(py, "out_cols", out_cols)?);
    let (rows, cols) = shape2(&src);
    let s = c_slice(py, "src", &src)?;
    let out = zeros2::<u8>(py, out_rows, out_cols);
    {
        let mut rw = out.readwrite();
        let o = rw.as_slice_mut().expect("a fresh array is contiguous");
        run_detached(py, move || core_resize(s, rows, cols, o, out_rows, out_cols))?;
    }
    Ok(out)
}
