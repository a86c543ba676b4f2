//! Per-thread scratch memory of the free functions `project_points` and `inpaint_telea_*`, bounded.
//!
//! Each kernel keeps one scratch per thread (the GIL is released, but the work stays on the calling
//! thread), so a stream of frames of one size allocates nothing after the first. Before, the scratch grew
//! to the largest frame the thread had ever seen and stayed there (in a thread pool: threads × largest
//! frame). Now a scratch that holds more than [`SCRATCH_KEEP_BYTES`] after a call is released at the end
//! of that call: ordinary frames (a 640×640 Telea, ~10 MB; 10⁵-10⁶ LiDAR points, ≤ 16 MB) keep their
//! reuse, and an occasional huge frame costs its memory only while it runs. The bound is per thread and
//! per kernel; `_core._scratch_bytes_for_tests()` reports what the calling thread keeps.

use std::cell::RefCell;
use std::thread::LocalKey;

/// Most bytes of scratch one kernel keeps per thread between calls (32 MiB).
pub const SCRATCH_KEEP_BYTES: usize = 32 << 20;

/// Scratch that can say how much heap it holds.
pub trait Scratch: Default {
    fn capacity_bytes(&self) -> usize;
}

impl Scratch for fastobstacle_core::projection::ProjectionScratch {
    fn capacity_bytes(&self) -> usize {
        self.capacity_bytes()
    }
}

impl Scratch for fastobstacle_core::telea::TeleaWorkspace {
    fn capacity_bytes(&self) -> usize {
        self.capacity_bytes()
    }
}

/// Releases the scratch at the end of a call if it holds more than [`SCRATCH_KEEP_BYTES`].
struct TrimOnDrop<'a, S: Scratch>(&'a RefCell<S>);

impl<S: Scratch> Drop for TrimOnDrop<'_, S> {
    fn drop(&mut self) {
        if let Ok(mut s) = self.0.try_borrow_mut() {
            if s.capacity_bytes() > SCRATCH_KEEP_BYTES {
                *s = S::default();
            }
        }
    }
}

/// Runs `f` with this thread's scratch from `key`, then releases the scratch if it ends up above
/// [`SCRATCH_KEEP_BYTES`]. The release runs when `f` panics too (the caller's `catch_unwind` sits
/// outside), so a huge frame that failed does not pin its memory either.
pub fn with_bounded<S: Scratch + 'static, R>(key: &'static LocalKey<RefCell<S>>, f: impl FnOnce(&mut S) -> R) -> R {
    key.with(|cell| {
        // Declared first, so dropped last: after the borrow below has ended, on return and on unwind.
        let _trim = TrimOnDrop(cell);
        let mut s = cell.borrow_mut();
        f(&mut s)
    })
}

/// Bytes the calling thread's scratch in `key` holds now.
pub fn kept_bytes<S: Scratch + 'static>(key: &'static LocalKey<RefCell<S>>) -> usize {
    key.with(|cell| cell.try_borrow().map(|s| s.capacity_bytes()).unwrap_or(0))
}
