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

/// `a + b` with the core's overflow checks. It exists so that the binding's tests can prove that a release
/// build of this crate panics on integer overflow (`overflow-checks = true` in the workspace's release
/// profile for this package) instead of wrapping silently; no kernel uses it.
#[doc(hidden)]
#[inline(never)] // compiled here, under this crate's profile, not inlined into the binding's
pub fn overflow_probe(a: usize, b: usize) -> usize {
    a + b
}

#[cfg(test)]
mod tests {
    #[test]
    fn overflow_probe_panics_on_overflow() {
        assert_eq!(super::overflow_probe(2, 3), 5);
        let r = std::panic::catch_unwind(|| super::overflow_probe(std::hint::black_box(usize::MAX), 1));
        assert!(r.is_err(), "overflow checks are off for fastobstacle-core in this profile");
    }
}
