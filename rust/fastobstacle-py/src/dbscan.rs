//! `_core.dbscan_grid_<dtype>`: one entry point per accepted dtype; `fastobstacle.dbscan_grid` dispatches.

use fastobstacle_core::dbscan::{dbscan_grid, DbscanParams};
use numpy::{PyArray2, PyArrayMethods, PyReadonlyArray2};
use pyo3::prelude::*;

use crate::arrays::{c_slice, shape2, zeros2};
use crate::errors::{invalid, run_detached};

macro_rules! dbscan_entry {
    ($fname:ident, $t:ty) => {
        #[pyfunction]
        #[pyo3(signature = (grid, eps, min_samples, coord_scale=(1.0, 1.0), value_scale=1.0))]
        pub fn $fname<'py>(
            py: Python<'py>,
            grid: PyReadonlyArray2<'py, $t>,
            eps: f64,
            min_samples: i64,
            coord_scale: (f64, f64),
            value_scale: f64,
        ) -> PyResult<Bound<'py, PyArray2<i32>>> {
            if min_samples < 1 {
                return Err(invalid(py, format!("min_samples: must be ≥ 1, got {min_samples}")));
            }
            let (rows, cols) = shape2(&grid);
            let values = c_slice(py, "grid", &grid)?;
            let params = DbscanParams { eps, min_samples: min_samples as usize, coord_scale, value_scale };
            let labels = zeros2::<i32>(py, rows, cols);
            {
                let mut rw = labels.readwrite();
                let out = rw.as_slice_mut().expect("a fresh array is contiguous");
                run_detached(py, move || dbscan_grid(values, rows, cols, &params, out))?;
            }
            Ok(labels)
        }
    };
}

dbscan_entry!(dbscan_grid_u8, u8);
dbscan_entry!(dbscan_grid_u16, u16);
dbscan_entry!(dbscan_grid_f32, f32);
dbscan_entry!(dbscan_grid_f64, f64);
