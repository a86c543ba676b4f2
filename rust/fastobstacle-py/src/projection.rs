//! `_core.project_points`, `_core.near_samples_mask`, `_core.keep_near_samples`, `_core.nearest_fill`:
//! LiDAR projection and the sparse-depth filters. The `fastobstacle` package checks dtypes and shapes
//! first; the checks here are the last line of defence and name the argument too.

use fastobstacle_core::near_filter::{self, Shape};
use std::cell::RefCell;

use fastobstacle_core::projection::{self, Camera, ProjectionOut, ProjectionScratch, ProjectionStats, Rounding};
use numpy::{PyArray2, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::args::size_arg;
use crate::arrays::{c_slice, shape2, zeros2};
use crate::errors::{invalid, run_detached};
use crate::scratch;

fn parse_rounding(py: Python<'_>, s: &str) -> PyResult<Rounding> {
    match s {
        "nearest" => Ok(Rounding::Nearest),
        "floor" => Ok(Rounding::Floor),
        "kitti" => Ok(Rounding::Kitti),
        other => Err(invalid(py, format!("rounding: expected 'nearest', 'floor' or 'kitti', got {other:?}"))),
    }
}

fn parse_shape(py: Python<'_>, s: &str) -> PyResult<Shape> {
    match s {
        "square" => Ok(Shape::Square),
        "disc" => Ok(Shape::Disc),
        other => Err(invalid(py, format!("shape: expected 'square' or 'disc', got {other:?}"))),
    }
}

fn stats_dict<'py>(py: Python<'py>, s: &ProjectionStats) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("n_points", s.n_points)?;
    d.set_item("n_nonfinite", s.n_nonfinite)?;
    d.set_item("n_behind", s.n_behind)?;
    d.set_item("n_outside", s.n_outside)?;
    d.set_item("n_in_image", s.n_in_image)?;
    d.set_item("n_pixels", s.n_pixels)?;
    Ok(d)
}

thread_local! {
    // One scratch per thread, reused across calls and bounded by `scratch::SCRATCH_KEEP_BYTES` (see scratch.rs).
    static SCRATCH: RefCell<ProjectionScratch> = RefCell::new(ProjectionScratch::default());
}

/// Bytes of projection scratch the calling thread keeps.
pub fn scratch_bytes() -> usize {
    scratch::kept_bytes(&SCRATCH)
}

type Projected<'py> = (Bound<'py, PyArray2<f32>>, Option<Bound<'py, PyArray2<i64>>>, Bound<'py, PyDict>);

/// Projects (N, 3|4) float32/float64 points. `camera` = (fx, fy, cx, cy, width, height). `out`, if given,
/// must be a C-contiguous writable float32 (height, width) array; it is filled and returned.
#[pyfunction]
#[pyo3(signature = (points, transform, camera, rounding="nearest", min_depth=0.0, out=None, return_index=false))]
#[allow(clippy::too_many_arguments)]
pub fn project_points<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    transform: PyReadonlyArray2<'py, f64>,
    camera: (f64, f64, f64, f64, Bound<'py, PyAny>, Bound<'py, PyAny>),
    rounding: &str,
    min_depth: f64,
    out: Option<Bound<'py, PyArray2<f32>>>,
    return_index: bool,
) -> PyResult<Projected<'py>> {
    let rounding = parse_rounding(py, rounding)?;
    let (fx, fy, cx, cy, width, height) = camera;
    let (width, height) = (size_arg(py, "camera width", &width)?, size_arg(py, "camera height", &height)?);
    let cam = Camera { fx, fy, cx, cy, width, height };
    if shape2(&transform) != (4, 4) {
        return Err(invalid(py, format!("T_cam_from_points: expected a 4×4 matrix, got {:?}", transform.shape())));
    }
    let t: [f64; 16] = c_slice(py, "T_cam_from_points", &transform)?.try_into().expect("checked 4×4");
    // Validate before allocating H×W buffers, so a zero-size or absurd camera fails cleanly.
    cam.validate().map_err(|e| crate::errors::to_py(py, e))?;

    let depth = match out {
        Some(o) => {
            if o.shape() != [height, width] {
                return Err(invalid(py, format!("out: expected shape ({height}, {width}), got {:?}", o.shape())));
            }
            if !o.is_c_contiguous() {
                return Err(invalid(py, "out: must be C-contiguous"));
            }
            o
        }
        None => zeros2::<f32>(py, height, width),
    };
    let index = return_index.then(|| zeros2::<i64>(py, height, width));

    macro_rules! go {
        ($arr:expr) => {{
            let a = $arr;
            let (_, stride) = shape2(&a);
            let pts = c_slice(py, "points", &a)?;
            let mut dw = depth.try_readwrite().map_err(|_| invalid(py, "out: is not writable or is in use (e.g. it aliases points)"))?;
            let d = dw.as_slice_mut().map_err(|_| invalid(py, "out: must be C-contiguous"))?;
            let mut iw = index.as_ref().map(|i| i.readwrite());
            let idx = iw.as_mut().map(|i| i.as_slice_mut().expect("a fresh array is contiguous"));
            run_detached(py, move || {
                scratch::with_bounded(&SCRATCH, |scratch| {
                    projection::project_points(pts, stride, &t, &cam, rounding, min_depth, scratch, ProjectionOut { depth: d, index: idx })
                })
            })?
        }};
    }
    let stats = if let Ok(a) = points.extract::<PyReadonlyArray2<'py, f32>>() {
        go!(a)
    } else if let Ok(a) = points.extract::<PyReadonlyArray2<'py, f64>>() {
        go!(a)
    } else {
        return Err(invalid(py, "points: expected a 2-D float32 or float64 array"));
    };
    let stats = stats_dict(py, &stats)?;
    Ok((depth, index, stats))
}

/// uint8 (H, W): 1 where a sample (non-zero `sample_mask`) lies within `radius` in `shape`, else 0.
#[pyfunction]
#[pyo3(signature = (sample_mask, radius, shape="square"))]
pub fn near_samples_mask<'py>(
    py: Python<'py>,
    sample_mask: PyReadonlyArray2<'py, u8>,
    radius: &Bound<'py, PyAny>,
    shape: &str,
) -> PyResult<Bound<'py, PyArray2<u8>>> {
    let radius = size_arg(py, "radius", radius)?;
    let shape = parse_shape(py, shape)?;
    let (rows, cols) = shape2(&sample_mask);
    let m = c_slice(py, "sample_mask", &sample_mask)?;
    let out = zeros2::<u8>(py, rows, cols);
    {
        let mut rw = out.readwrite();
        let o = rw.as_slice_mut().expect("a fresh array is contiguous");
        run_detached(py, move || near_filter::near_samples_mask(m, rows, cols, radius, shape, o))?;
    }
    Ok(out)
}

macro_rules! float_dispatch {
    ($py:expr, $arr:expr, $name:literal, |$a:ident : $t:ident| $body:block) => {{
        if let Ok($a) = $arr.extract::<PyReadonlyArray2<'_, f32>>() {
            type $t = f32;
            $body
        } else if let Ok($a) = $arr.extract::<PyReadonlyArray2<'_, f64>>() {
            type $t = f64;
            $body
        } else {
            Err(invalid($py, concat!($name, ": expected a 2-D float32 or float64 array")))
        }
    }};
}

/// `dense` where a sample lies within `radius`, else `fill`; same dtype as `dense`.
#[pyfunction]
#[pyo3(signature = (dense, sample_mask, radius, shape="square", fill=-1.0), text_signature = "(dense, sample_mask, radius, shape='square', fill=-1.0)")]
pub fn keep_near_samples<'py>(
    py: Python<'py>,
    dense: &Bound<'py, PyAny>,
    sample_mask: PyReadonlyArray2<'py, u8>,
    radius: &Bound<'py, PyAny>,
    shape: &str,
    fill: f64,
) -> PyResult<Bound<'py, PyAny>> {
    let radius = size_arg(py, "radius", radius)?;
    let shape = parse_shape(py, shape)?;
    let m = c_slice(py, "sample_mask", &sample_mask)?;
    if shape2(&sample_mask) != (dense.getattr("shape")?.extract::<(usize, usize)>().unwrap_or((usize::MAX, 0))) {
        return Err(invalid(py, "sample_mask: must have the shape of dense"));
    }
    float_dispatch!(py, dense, "dense", |a: T| {
        let (rows, cols) = shape2(&a);
        let v = c_slice(py, "dense", &a)?;
        let out = zeros2::<T>(py, rows, cols);
        {
            let mut rw = out.readwrite();
            let o = rw.as_slice_mut().expect("a fresh array is contiguous");
            let fill = fill as T;
            run_detached(py, move || near_filter::keep_near_samples(v, m, rows, cols, radius, shape, fill, o))?;
        }
        Ok(out.into_any())
    })
}

/// Nearest-sample fill of `sparse` where `sample_mask` marks the samples; `empty` everywhere if none.
#[pyfunction]
#[pyo3(signature = (sparse, sample_mask, empty=0.0))]
pub fn nearest_fill<'py>(
    py: Python<'py>,
    sparse: &Bound<'py, PyAny>,
    sample_mask: PyReadonlyArray2<'py, u8>,
    empty: f64,
) -> PyResult<Bound<'py, PyAny>> {
    let m = c_slice(py, "sample_mask", &sample_mask)?;
    if shape2(&sample_mask) != (sparse.getattr("shape")?.extract::<(usize, usize)>().unwrap_or((usize::MAX, 0))) {
        return Err(invalid(py, "sample_mask: must have the shape of sparse"));
    }
    float_dispatch!(py, sparse, "sparse", |a: T| {
        let (rows, cols) = shape2(&a);
        let v = c_slice(py, "sparse", &a)?;
        let out = zeros2::<T>(py, rows, cols);
        {
            let mut rw = out.readwrite();
            let o = rw.as_slice_mut().expect("a fresh array is contiguous");
            let empty = empty as T;
            run_detached(py, move || near_filter::nearest_sample_fill(v, m, rows, cols, empty, o))?;
        }
        Ok(out.into_any())
    })
}
