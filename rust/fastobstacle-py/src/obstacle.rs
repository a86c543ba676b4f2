//! `_core.Algorithm1`: the whole of Algorithm 1 for one frame in one call, GIL released, with a scratch
//! workspace kept between frames.

use std::sync::Mutex;

use fastobstacle_core::dbscan::DbscanParams;
use fastobstacle_core::obstacle::{detect, Depth, FrameBuffers, FrameSummary, ObstacleParams, Workspace};
use fastobstacle_core::roi::Roi;
use numpy::{PyArray2, PyArrayMethods, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::args::size_tuple;
use crate::arrays::{c_slice, shape2, zeros2};
use crate::errors::{invalid, run_detached, to_py};
use crate::resize::parse_normalization;

#[pyclass(module = "fastobstacle._core", frozen)]
pub struct Algorithm1 {
    params: ObstacleParams,
    workspace: Mutex<Workspace>,
}

type FrameArrays<'py> = (Bound<'py, PyArray2<u8>>, Bound<'py, PyArray2<i32>>, Bound<'py, PyArray2<u8>>, Bound<'py, PyDict>);

fn summary_dict<'py>(py: Python<'py>, s: &FrameSummary) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("obstacle", s.obstacle)?;
    d.set_item("roi_fraction", s.roi_fraction)?;
    d.set_item("n_clusters", s.n_clusters)?;
    d.set_item("cluster_labels", s.clusters.iter().map(|c| c.label).collect::<Vec<_>>())?;
    d.set_item("cluster_sizes", s.clusters.iter().map(|c| c.size).collect::<Vec<_>>())?;
    d.set_item("cluster_means", s.clusters.iter().map(|c| c.mean_depth).collect::<Vec<_>>())?;
    d.set_item("cluster_foreground", s.clusters.iter().map(|c| c.foreground).collect::<Vec<_>>())?;
    d.set_item("depth_min", s.normalize.min)?;
    d.set_item("depth_max", s.normalize.max)?;
    d.set_item("constant_input", s.normalize.constant)?;
    let t = PyDict::new(py);
    t.set_item("normalize", s.timings.normalize_ms)?;
    t.set_item("resize", s.timings.resize_ms)?;
    t.set_item("dbscan", s.timings.dbscan_ms)?;
    t.set_item("select", s.timings.select_ms)?;
    d.set_item("timings_ms", t)?;
    Ok(d)
}

#[pymethods]
impl Algorithm1 {
    #[new]
    #[pyo3(signature = (*, grid_shape, eps, min_samples, coord_scale, cluster_fraction, max_mean_depth, pixel_max_depth, roi, roi_threshold, normalization="minmax", depth_range=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        grid_shape: &Bound<'_, PyAny>,
        eps: f64,
        min_samples: i64,
        coord_scale: (f64, f64),
        cluster_fraction: f64,
        max_mean_depth: f64,
        pixel_max_depth: f64,
        roi: &Bound<'_, PyAny>,
        roi_threshold: f64,
        normalization: &str,
        depth_range: Option<(f64, f64)>,
    ) -> PyResult<Self> {
        if min_samples < 1 {
            return Err(invalid(py, format!("min_samples: must be ≥ 1, got {min_samples}")));
        }
        let grid_shape = size_tuple::<2>(py, "grid_shape", grid_shape)?;
        let roi = size_tuple::<4>(py, "roi", roi)?;
        let params = ObstacleParams {
            grid_rows: grid_shape[0],
            grid_cols: grid_shape[1],
            normalization: parse_normalization(py, normalization, depth_range)?,
            dbscan: DbscanParams { eps, min_samples: min_samples as usize, coord_scale, value_scale: 1.0 },
            cluster_fraction,
            max_mean_depth,
            pixel_max_depth,
            roi: Roi { row_start: roi[0], row_stop: roi[1], col_start: roi[2], col_stop: roi[3] },
            roi_threshold,
        };
        params.validate().map_err(|e| to_py(py, e))?;
        Ok(Algorithm1 { params, workspace: Mutex::new(Workspace::new()) })
    }

    /// Runs the frame; returns `(grid, labels, foreground, summary)`.
    fn detect<'py>(&self, py: Python<'py>, depth: &Bound<'py, PyAny>) -> PyResult<FrameArrays<'py>> {
        let (gr, gc) = (self.params.grid_rows, self.params.grid_cols);
        let grid = zeros2::<u8>(py, gr, gc);
        let labels = zeros2::<i32>(py, gr, gc);
        let fg = zeros2::<u8>(py, gr, gc);
        let f32_view = depth.extract::<PyReadonlyArray2<'py, f32>>().ok();
        let f64_view = if f32_view.is_none() {
            Some(depth.extract::<PyReadonlyArray2<'py, f64>>().map_err(|_| invalid(py, "depth: expected a 2-D float32 or float64 array"))?)
        } else {
            None
        };
        let (view, rows, cols) = match (&f32_view, &f64_view) {
            (Some(a), _) => (Depth::F32(c_slice(py, "depth", a)?), shape2(a).0, shape2(a).1),
            (_, Some(a)) => (Depth::F64(c_slice(py, "depth", a)?), shape2(a).0, shape2(a).1),
            _ => unreachable!(),
        };
        let summary = {
            let mut g = grid.readwrite();
            let mut l = labels.readwrite();
            let mut f = fg.readwrite();
            let bufs = FrameBuffers {
                grid: g.as_slice_mut().expect("fresh"),
                labels: l.as_slice_mut().expect("fresh"),
                foreground: f.as_slice_mut().expect("fresh"),
            };
            let params = &self.params;
            let workspace = &self.workspace;
            run_detached(py, move || {
                // A poisoned lock only means an earlier frame panicked; the scratch buffer is still usable.
                let mut ws = workspace.lock().unwrap_or_else(|p| p.into_inner());
                detect(view, rows, cols, params, &mut ws, bufs)
            })?
        };
        Ok((grid, labels, fg, summary_dict(py, &summary)?))
    }
}
