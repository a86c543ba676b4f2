//! fastobstacle-core: the pure-Rust kernels behind the `fastobstacle` Python package.
//!
//! No Python here: every kernel takes row-major slices plus a shape and writes into caller-owned buffers,
//! so the binding can hand NumPy memory straight in and out. Each module holds one kernel:
//!
//! - [`dbscan`]: DBSCAN over image grids, label-for-label equal to scikit-learn's.
//! - [`normalize`]: depth → uint8 (Algorithm 1, step 1).
//! - [`resize`]: bilinear downscaling, bit-exact with OpenCV's `INTER_LINEAR` on uint8.
//! - [`roi`]: the share of a region of interest that a mask covers.
//! - [`obstacle`]: Algorithm 1 end to end, one frame per call.
//! - [`projection`]: LiDAR points → sparse depth through a pinhole camera, with a z-buffer.
//! - [`near_filter`]: the near-sample filter and the nearest-sample fill of sparse depth.
//! - [`telea`]: Telea inpainting, bit-exact with `cv2.inpaint(..., INPAINT_TELEA)` or in a faster mode.

// The one exception is the AVX2 copy of the projection's first pass, allowed locally (projection.rs).
#![deny(unsafe_code)]

pub mod dbscan;
pub mod error;
pub mod near_filter;
pub mod normalize;
pub mod obstacle;
pub mod projection;
pub mod resize;
pub mod roi;
pub mod telea;
pub mod value;

pub use error::{Error, Result};
