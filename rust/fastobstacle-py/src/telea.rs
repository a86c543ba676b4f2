//! `_core.inpaint_telea_<dtype>`: one entry point per accepted image type; `fastobstacle.inpaint_telea`
//! validates and dispatches. Each call reuses a per-thread workspace, so repeated frames of one size
//! allocate nothing but the output array; a workspace above `SCRATCH_KEEP_BYTES` is released after the
//! call (scratch.rs).

use std::cell::RefCell;

use fastobstacle_core::telea::{inpaint_telea, TeleaMode, TeleaWorkspace};
use numpy::{PyArray2, PyArray3, PyArrayMethods, PyReadonlyArray2, PyReadonlyArray3, PyUntypedArrayMethods};
use pyo3::prelude::*;

use crate::arrays::{c_slice, shape2, zeros2};
use crate::errors::{invalid, run_detached};
use crate::scratch;

thread_local! {
    // One workspace per thread, reused across calls and bounded by `scratch::SCRATCH_KEEP_BYTES` (see scratch.rs).
    static WORKSPACE: RefCell<TeleaWorkspace> = RefCell::new(TeleaWorkspace::new());
}

/// Bytes of Telea workspace the calling thread keeps.
pub fn scratch_bytes() -> usize {
    scratch::kept_bytes(&WORKSPACE)
}

fn parse_mode(py: Python<'_>, mode: &str) -> PyResult<TeleaMode> {
    match mode {
        "opencv" => Ok(TeleaMode::OpenCv),
        "fast" => Ok(TeleaMode::Fast),
        other => Err(invalid(py, format!("mode: expected 'opencv' or 'fast', got {other:?}"))),
    }
}

fn check_mask_shape(py: Python<'_>, mask: (usize, usize), image: (usize, usize)) -> PyResult<()> {
    if mask != image {
        return Err(invalid(py, format!("mask: shape {mask:?} differs from the image's {image:?}")));
    }
    Ok(())
}

/// Runs the core on the calling thread without the GIL, with this thread's workspace.
fn run<S: fastobstacle_core::telea::TeleaSample>(
    py: Python<'_>,
    image: &[S],
    mask: &[u8],
    shape: (usize, usize, usize),
    radius: f64,
    mode: TeleaMode,
    out: &mut [S],
) -> PyResult<()> {
    let (rows, cols, channels) = shape;
    // The borrow of the workspace ends with the closure, on unwind too, so it is never found borrowed.
    run_detached(py, move || scratch::with_bounded(&WORKSPACE, |w| inpaint_telea(image, mask, rows, cols, channels, radius, mode, w, out)))
}

macro_rules! telea_entry_2d {
    ($fname:ident, $t:ty) => {
        #[pyfunction]
        #[pyo3(signature = (image, mask, radius, mode))]
        pub fn $fname<'py>(
            py: Python<'py>,
            image: PyReadonlyArray2<'py, $t>,
            mask: PyReadonlyArray2<'py, u8>,
            radius: f64,
            mode: &str,
        ) -> PyResult<Bound<'py, PyArray2<$t>>> {
            let mode = parse_mode(py, mode)?;
            let (rows, cols) = shape2(&image);
            check_mask_shape(py, shape2(&mask), (rows, cols))?;
            let src = c_slice(py, "image", &image)?;
            let m = c_slice(py, "mask", &mask)?;
            let out = zeros2::<$t>(py, rows, cols);
            {
                let mut rw = out.readwrite();
                let o = rw.as_slice_mut().expect("a fresh array is contiguous");
                run(py, src, m, (rows, cols, 1), radius, mode, o)?;
            }
            Ok(out)
        }
    };
}

telea_entry_2d!(inpaint_telea_u8, u8);
telea_entry_2d!(inpaint_telea_u16, u16);
telea_entry_2d!(inpaint_telea_f32, f32);

/// (H, W, 3) uint8, as OpenCV's 8UC3.
#[pyfunction]
#[pyo3(signature = (image, mask, radius, mode))]
pub fn inpaint_telea_u8c3<'py>(
    py: Python<'py>,
    image: PyReadonlyArray3<'py, u8>,
    mask: PyReadonlyArray2<'py, u8>,
    radius: f64,
    mode: &str,
) -> PyResult<Bound<'py, PyArray3<u8>>> {
    let mode = parse_mode(py, mode)?;
    let sh = image.shape();
    let (rows, cols, channels) = (sh[0], sh[1], sh[2]);
    if channels != 3 {
        return Err(invalid(py, format!("image: expected shape (H, W, 3), got {:?}", (rows, cols, channels))));
    }
    check_mask_shape(py, shape2(&mask), (rows, cols))?;
    let src = image.as_slice().map_err(|_| invalid(py, "image: must be C-contiguous (use numpy.ascontiguousarray)"))?;
    let m = c_slice(py, "mask", &mask)?;
    let out = PyArray3::<u8>::zeros(py, [rows, cols, 3], false);
    {
        let mut rw = out.readwrite();
        let o = rw.as_slice_mut().expect("a fresh array is contiguous");
        run(py, src, m, (rows, cols, 3), radius, mode, o)?;
    }
    Ok(out)
}
