//! Telea inpainting (fast-marching fill), in two modes.
//!
//! - [`TeleaMode::OpenCv`] reproduces `cv2.inpaint(image, mask, radius, cv2.INPAINT_TELEA)` of OpenCV
//!   ≥ 4.10 operation for operation (SPEC §6): the same queue order, the same single- and double-precision
//!   steps, the same border quirks. Output is bit-identical on 8UC1, 16UC1 and 8UC3; on 32FC1 it was
//!   bit-identical to opencv-python-headless 5.1 in every tested case (the Python tests assert 1e-5
//!   relative for other OpenCV versions, whose float output differs slightly, SPEC §6).
//! - [`TeleaMode::Fast`] is the same fast-marching fill with a bucketed ("untidy") queue in place of the
//!   exact heap, one upwind solve per pixel in `f32`, no image-gradient "nudge" term (OpenCV adds a
//!   unit-size term whatever the data's scale, which biases float depth in metres by up to ±1.4), no border
//!   quirk and no `1e6` padding in the gradient of T. Not bit-exact with OpenCV; more accurate on depth.
//!
//! Details SPEC §6 leaves open, settled against cv2 5.1 on thousands of random cases (a one-ulp change in
//! any of them breaks float32 or uint8 parity somewhere):
//! - `lev = (float)(1.0 / (1.0 + (double)|T_q − T_p|))` with the difference and `fabs` in float;
//! - `dst = (float)(1.0 / (double)(L · sqrtf(L)))`, `L = |r⃗|²` in float, for one channel, and
//!   `(float)(1.0 / (L · sqrt((double)L)))` for three;
//! - integer stores are `cvRound((double)value + 0.5)`, the `+ 0.5` in double; float stores `value`;
//! - the border quirk shifts only the image-gradient reads of a sample `q` in row 0 / column 0 (to row 1
//!   / column 1) and collapses the far-side differences on the last row / column; the value `I_q` itself is
//!   read at `q`.
//!
//! Layout. Every grid (flags, arrival time T, working values) is padded by `R = radius` cells on each side,
//! so neighbour and sample offsets are plain index additions with no bounds tests: a padding cell is never
//! INSIDE (OpenCV's one-cell padding is KNOWN with T = 1e6) and never a sample. Only the padding ring at
//! distance 1 is ever read by the solver and the gradient of T, exactly as OpenCV's one-cell padding.
//! All buffers live in a [`TeleaWorkspace`] that can be reused across calls; nothing is allocated per pixel.

use crate::error::{check_len, Error, Result};

/// Largest radius OpenCV accepts (it clamps to `[1, 100]`).
pub const MAX_RADIUS: f64 = 100.0;

/// Arrival time of every cell before the march (and of the padding, forever), as in OpenCV.
const T_FAR: f32 = 1.0e6;

// Cell states of the main march. The numeric order matters: `< INSIDE` means "a valid sample" (known or
// band, inside the image), `!= INSIDE` means "known" in OpenCV's sense (padding included).
const KNOWN: u8 = 0;
const BAND: u8 = 1;
const INSIDE: u8 = 2;
const PAD: u8 = 3;

// States of the outward march over the ring of known pixels (OpenCV's second flag matrix).
const R_KNOWN: u8 = 0;
const R_BAND: u8 = 1;
const R_INSIDE: u8 = 2;
const R_CHANGE: u8 = 3;

/// Which Telea to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TeleaMode {
    /// Bit-for-bit OpenCV (`cv2.inpaint(..., cv2.INPAINT_TELEA)`, OpenCV ≥ 4.10).
    OpenCv,
    /// Bucketed queue, no nudge term: faster, unbiased on float depth.
    Fast,
}

/// Resolves a user radius the way OpenCV does (`cvRound`, i.e. half to even, then at least 1), after
/// refusing values OpenCV would silently clamp: NaN, ±inf, negative, or above [`MAX_RADIUS`].
pub fn resolve_radius(radius: f64) -> Result<usize> {
    if !(radius.is_finite() && (0.0..=MAX_RADIUS).contains(&radius)) {
        return Err(Error::invalid("radius", format!("must be a finite number in [0, {MAX_RADIUS}], got {radius}")));
    }
    Ok((radius.round_ties_even() as usize).max(1))
}

/// A pixel channel type the kernel accepts. Working values are held as `f32`, which is exact for `u8` and
/// `u16` and is OpenCV's own arithmetic type for all three.
pub trait TeleaSample: Copy + Send + Sync + 'static {
    fn to_f32(self) -> f32;
    /// The exact inverse of [`to_f32`](Self::to_f32) for values that came from [`store_opencv`](Self::store_opencv)
    /// or [`store_fast`](Self::store_fast).
    fn from_f32_exact(v: f32) -> Self;
    /// OpenCV's store of a computed value `v`: `saturate_cast<T>((double)v + 0.5)` for integers (`cvRound`,
    /// half to even; NaN or beyond `int` range become `INT_MIN` and so saturate to 0), `v` itself for float.
    /// The `+ 0.5` is in double: in float it would round e.g. 0.99999994 + 0.5 up to 1.5 and then to 2.
    fn store_opencv(v: f32) -> Self;
    /// Fast mode's store: nearest integer (saturating) for integers, `v` for float.
    fn store_fast(v: f32) -> Self;
    fn is_finite(self) -> bool;
}

/// `cvRound(double)` on x86: round half to even; NaN and values outside `i32` give `i32::MIN`.
#[inline(always)]
fn cv_round(v: f64) -> i32 {
    if v.abs() < 2_147_483_648.0 {
        v.round_ties_even() as i32
    } else {
        i32::MIN
    }
}

macro_rules! int_sample {
    ($t:ty) => {
        impl TeleaSample for $t {
            #[inline(always)]
            fn to_f32(self) -> f32 {
                self as f32
            }
            #[inline(always)]
            fn from_f32_exact(v: f32) -> Self {
                v as $t
            }
            #[inline(always)]
            fn store_opencv(v: f32) -> Self {
                cv_round(f64::from(v) + 0.5).clamp(0, <$t>::MAX as i32) as $t
            }
            #[inline(always)]
            fn store_fast(v: f32) -> Self {
                // `as` saturates and maps NaN to 0.
                v.round() as $t
            }
            #[inline(always)]
            fn is_finite(self) -> bool {
                true
            }
        }
    };
}
int_sample!(u8);
int_sample!(u16);

impl TeleaSample for f32 {
    #[inline(always)]
    fn to_f32(self) -> f32 {
        self
    }
    #[inline(always)]
    fn from_f32_exact(v: f32) -> Self {
        v
    }
    #[inline(always)]
    fn store_opencv(v: f32) -> Self {
        v
    }
    #[inline(always)]
    fn store_fast(v: f32) -> Self {
        v
    }
    #[inline(always)]
    fn is_finite(self) -> bool {
        self.is_finite()
    }
}

/// One cell of the sampling disc `|p − q|² ≤ r²`, `q ≠ p`, in OpenCV's raster order.
#[derive(Debug, Clone, Copy)]
struct Offset {
    /// `q − p` in the padded grid.
    delta: isize,
    /// `r⃗ = p − q` (x = column, y = row), as OpenCV's `Point2f`.
    rx: f32,
    ry: f32,
    /// `1 / |r⃗|³` as the single-channel code computes it (`float` sqrt).
    dst1: f32,
    /// `1 / |r⃗|³` as the three-channel code computes it (`double` sqrt).
    dst3: f32,
}

/// Width, in units of T, of one bucket of both queues. It must not exceed 1/√2 for the exact queue's
/// argument below; 0.5 keeps three buckets ahead of the one being drained.
const BUCKET_WIDTH: f32 = 0.5;
/// Buckets in the ring: a push lands at most `1 / BUCKET_WIDTH + 1` buckets ahead, plus margin.
const N_BUCKETS: usize = 8;

/// OpenCV's queue order exactly: smallest T first, ties first-in first-out.
///
/// A key is one `u64`, T's bits (T ≥ 0 always, so the bit order is the numeric order) above a 32-bit
/// insertion counter that indexes `order`, which holds the cell. A T computed when a cell pops lies in
/// `[T_pop + 1/√2, T_pop + 1]`: every known neighbour of an INSIDE cell has T ≥ T_pop, the one-sided
/// update adds 1 and the two-sided one adds between 1/√2 and 1 to the smaller input. So with buckets of
/// width ≤ 1/√2 no push ever lands in the bucket being drained, and sorting each bucket once when it
/// comes up gives the exact heap order at a fraction of a binary heap's cost (the fronts hold ~10⁵
/// cells on a 640×640 frame with 5 % known pixels). A push into the current bucket, which the argument
/// rules out, would still be placed exactly, by a sorted insert.
#[derive(Default)]
struct ExactQueue {
    ring: [Vec<u64>; N_BUCKETS],
    /// The bucket being drained, sorted, and the read position in it.
    run: Vec<u64>,
    head: usize,
    /// Absolute number of the next bucket to load (`run` holds bucket `next − 1`).
    next: usize,
    len: usize,
    order: Vec<u32>,
}

impl ExactQueue {
    fn clear(&mut self) {
        self.ring.iter_mut().for_each(Vec::clear);
        self.run.clear();
        self.head = 0;
        self.next = 0;
        self.len = 0;
        self.order.clear();
    }

    /// Queues `cell` with arrival time `t`.
    ///
    /// Panics, in release builds too, if `t` is negative or NaN (its bits would not sort as numbers) or
    /// lands a full ring ahead of the bucket being drained (it would share a slot with an earlier bucket
    /// and leave out of order). The argument above rules both out; the checks are real `assert!`s rather
    /// than `debug_assert!`s so that a change in the solver cannot silently break the bit-exact order: the
    /// binding's `catch_unwind` turns the panic into `fastobstacle.InternalError`. Two compares per push.
    #[inline(always)]
    fn push(&mut self, cell: usize, t: f32) {
        assert!(t >= 0.0 && t.is_sign_positive(), "ExactQueue::push: arrival time {t} is negative or NaN");
        let b = (t * (1.0 / BUCKET_WIDTH)) as usize;
        assert!(
            b < self.next + N_BUCKETS - 1,
            "ExactQueue::push: arrival time {t} (bucket {b}) is too far ahead of bucket {}; the queue order would be wrong",
            self.next.saturating_sub(1)
        );
        let counter = self.order.len() as u64;
        self.order.push(cell as u32);
        let key = (u64::from(t.to_bits()) << 32) | counter;
        self.len += 1;
        if b < self.next {
            // Ruled out by the argument above, but still exact: a sorted insert into the bucket being drained.
            let pos = self.head + self.run[self.head..].partition_point(|&k| k < key);
            self.run.insert(pos, key);
        } else {
            self.ring[b % N_BUCKETS].push(key);
        }
    }

    #[inline(always)]
    fn pop(&mut self) -> Option<usize> {
        loop {
            if self.head < self.run.len() {
                let key = self.run[self.head];
                self.head += 1;
                self.len -= 1;
                return Some(self.order[(key & 0xffff_ffff) as usize] as usize);
            }
            if self.len == 0 {
                return None;
            }
            // Load the next bucket; the drained vector goes back into the ring to keep its capacity.
            let slot = self.next % N_BUCKETS;
            std::mem::swap(&mut self.run, &mut self.ring[slot]);
            self.ring[slot].clear();
            self.run.sort_unstable();
            self.head = 0;
            self.next += 1;
        }
    }
}

/// The untidy priority queue of the fast mode: the exact queue's buckets without the sort, each bucket a
/// FIFO. Cells whose T differ by less than [`BUCKET_WIDTH`] may leave in insertion order rather than by T.
/// Since the order is only approximate, a push may land in the bucket being drained (it is appended
/// there) or, by rounding, before it (it is treated as the current bucket).
#[derive(Default)]
struct BucketQueue {
    ring: [Vec<u32>; N_BUCKETS],
    run: Vec<u32>,
    head: usize,
    next: usize,
    len: usize,
}

impl BucketQueue {
    fn clear(&mut self) {
        self.ring.iter_mut().for_each(Vec::clear);
        self.run.clear();
        self.head = 0;
        self.next = 0;
        self.len = 0;
    }

    #[inline(always)]
    fn push(&mut self, cell: usize, t: f32) {
        let b = (t * (1.0 / BUCKET_WIDTH)) as usize;
        self.len += 1;
        if b < self.next {
            self.run.push(cell as u32);
        } else {
            self.ring[b.min(self.next + N_BUCKETS - 1) % N_BUCKETS].push(cell as u32);
        }
    }

    #[inline(always)]
    fn pop(&mut self) -> Option<usize> {
        loop {
            if self.head < self.run.len() {
                let cell = self.run[self.head];
                self.head += 1;
                self.len -= 1;
                return Some(cell as usize);
            }
            if self.len == 0 {
                return None;
            }
            let slot = self.next % N_BUCKETS;
            std::mem::swap(&mut self.run, &mut self.ring[slot]);
            self.ring[slot].clear();
            self.head = 0;
            self.next += 1;
        }
    }
}

/// Scratch memory of [`inpaint_telea`], reusable across calls of any size, type and mode.
#[derive(Default)]
pub struct TeleaWorkspace {
    flags: Vec<u8>,
    ring: Vec<u8>,
    hdil: Vec<u8>,
    t: Vec<f32>,
    vals: Vec<f32>,
    band: Vec<u32>,
    changed: Vec<u32>,
    offsets: Vec<Offset>,
    counts: Vec<u32>,
    exact: ExactQueue,
    buckets: BucketQueue,
}

impl TeleaWorkspace {
    pub fn new() -> Self {
        Self::default()
    }

    /// Heap bytes this workspace holds (capacities, queues included), so a caller that keeps one between
    /// calls can decide to release it.
    pub fn capacity_bytes(&self) -> usize {
        fn bytes<T>(v: &Vec<T>) -> usize {
            v.capacity() * std::mem::size_of::<T>()
        }
        let e = &self.exact;
        let b = &self.buckets;
        bytes(&self.flags)
            + bytes(&self.ring)
            + bytes(&self.hdil)
            + bytes(&self.t)
            + bytes(&self.vals)
            + bytes(&self.band)
            + bytes(&self.changed)
            + bytes(&self.offsets)
            + bytes(&self.counts)
            + e.ring.iter().map(bytes).sum::<usize>()
            + bytes(&e.run)
            + bytes(&e.order)
            + b.ring.iter().map(bytes).sum::<usize>()
            + bytes(&b.run)
    }
}

/// Geometry of one call.
#[derive(Debug, Clone, Copy)]
struct Geom {
    rows: usize,
    cols: usize,
    /// Padding on each side (= radius) and the padded row length.
    pad: usize,
    stride: usize,
}

impl Geom {
    #[inline(always)]
    fn cell(&self, r: usize, c: usize) -> usize {
        (r + self.pad) * self.stride + c + self.pad
    }
}

/// Fills the pixels of `image` where `mask` is non-zero by Telea's method; writes the whole result to `out`.
///
/// `image` and `out` hold `rows × cols × channels` values, row-major with interleaved channels; `mask`
/// holds `rows × cols` bytes. `channels` is 1 or 3. Known pixels are copied unchanged. In
/// [`TeleaMode::OpenCv`] every image value must be finite (OpenCV's border quirk can read the input value
/// of a masked pixel); in [`TeleaMode::Fast`] only the known pixels must be, masked values are never read.
#[allow(clippy::too_many_arguments)]
pub fn inpaint_telea<S: TeleaSample>(
    image: &[S],
    mask: &[u8],
    rows: usize,
    cols: usize,
    channels: usize,
    radius: f64,
    mode: TeleaMode,
    ws: &mut TeleaWorkspace,
    out: &mut [S],
) -> Result<()> {
    let r = resolve_radius(radius)?;
    if channels != 1 && channels != 3 {
        return Err(Error::invalid("image", format!("must have 1 or 3 channels, got {channels}")));
    }
    if rows == 0 || cols == 0 {
        return Err(Error::shape("image", "at least 1×1 pixels", format!("{rows}×{cols}")));
    }
    check_len("mask", mask.len(), rows, cols)?;
    check_len("image", image.len(), rows, cols * channels)?;
    check_len("out", out.len(), rows, cols * channels)?;
    let padded = (rows + 2 * r).checked_mul(cols + 2 * r).filter(|&n| n < u32::MAX as usize);
    if padded.is_none() {
        return Err(Error::shape("image", "fewer than 2³² padded pixels", format!("{rows}×{cols} with radius {r}")));
    }
    for (i, v) in image.iter().enumerate() {
        if !v.is_finite() && (mode == TeleaMode::OpenCv || mask[i / channels] == 0) {
            return Err(Error::NonFinite { name: "image", index: i });
        }
    }
    out.copy_from_slice(image);
    if !mask.iter().any(|&m| m != 0) {
        return Ok(());
    }
    let g = Geom { rows, cols, pad: r, stride: cols + 2 * r };
    prepare(ws, image, mask, g, channels);
    set_offsets(ws, g, r);
    if r >= 2 {
        mark_ring(ws, mask, g, r);
        match mode {
            TeleaMode::OpenCv => outward_march_exact(ws, g),
            TeleaMode::Fast => outward_march_fast(ws, g),
        }
    } else {
        // With r = 1 the only samples are the four neighbours, all band or filled pixels, so the marched
        // T of the ring beyond the band is never read; only the band's T (0 → −0) would change.
        for &c in &ws.band {
            ws.t[c as usize] = -0.0;
        }
    }
    match (mode, channels) {
        (TeleaMode::OpenCv, 1) => fill_opencv::<S, 1>(ws, g),
        (TeleaMode::OpenCv, _) => fill_opencv::<S, 3>(ws, g),
        (TeleaMode::Fast, 1) => fill_fast::<S, 1>(ws, g),
        (TeleaMode::Fast, _) => fill_fast::<S, 3>(ws, g),
    }
    // Copy the filled pixels back; the working values of filled pixels are already stored values.
    for y in 0..rows {
        for x in 0..cols {
            if mask[y * cols + x] != 0 {
                let cell = g.cell(y, x);
                for ch in 0..channels {
                    out[(y * cols + x) * channels + ch] = S::from_f32_exact(ws.vals[cell * channels + ch]);
                }
            }
        }
    }
    Ok(())
}

/// Flags, T, the band (in raster order) and the working values.
fn prepare<S: TeleaSample>(ws: &mut TeleaWorkspace, image: &[S], mask: &[u8], g: Geom, channels: usize) {
    let n = g.stride * (g.rows + 2 * g.pad);
    ws.flags.clear();
    ws.flags.resize(n, PAD);
    ws.t.clear();
    ws.t.resize(n, T_FAR);
    ws.vals.clear();
    ws.vals.resize(n * channels, 0.0);
    for y in 0..g.rows {
        let row = g.cell(y, 0);
        for x in 0..g.cols {
            ws.flags[row + x] = if mask[y * g.cols + x] != 0 { INSIDE } else { KNOWN };
        }
        let src = &image[y * g.cols * channels..(y + 1) * g.cols * channels];
        for (d, s) in ws.vals[row * channels..(row + g.cols) * channels].iter_mut().zip(src) {
            *d = s.to_f32();
        }
    }
    // Band: known image pixels 4-adjacent to the mask (OpenCV: cross dilation minus mask, border cleared).
    ws.band.clear();
    let s = g.stride;
    for y in 0..g.rows {
        let row = g.cell(y, 0);
        for c in row..row + g.cols {
            if ws.flags[c] == KNOWN
                && (ws.flags[c - s] == INSIDE || ws.flags[c - 1] == INSIDE || ws.flags[c + 1] == INSIDE || ws.flags[c + s] == INSIDE)
            {
                ws.band.push(c as u32);
            }
        }
    }
    for &c in &ws.band {
        ws.flags[c as usize] = BAND;
        ws.t[c as usize] = 0.0;
    }
}

fn set_offsets(ws: &mut TeleaWorkspace, g: Geom, r: usize) {
    ws.offsets.clear();
    let r = r as isize;
    for dk in -r..=r {
        for dl in -r..=r {
            if (dk, dl) == (0, 0) || dk * dk + dl * dl > r * r {
                continue;
            }
            let (rx, ry) = (-dl as f32, -dk as f32);
            let len2 = rx * rx + ry * ry;
            ws.offsets.push(Offset {
                delta: dk * g.stride as isize + dl,
                rx,
                ry,
                dst1: (1.0 / f64::from(len2 * len2.sqrt())) as f32,
                dst3: (1.0 / (f64::from(len2) * f64::from(len2).sqrt())) as f32,
            });
        }
    }
}

/// Ring of the outward march: known image pixels within Chebyshev distance `r` of the mask (OpenCV's
/// `(2r+1)²` rectangle dilation), minus the mask and the band. Two sliding-window passes, O(pixels).
fn mark_ring(ws: &mut TeleaWorkspace, mask: &[u8], g: Geom, r: usize) {
    let (rows, cols) = (g.rows, g.cols);
    // Horizontal pass: `hdil` = some mask pixel within r columns on the same row.
    ws.hdil.clear();
    ws.hdil.resize(rows * cols, 0);
    for y in 0..rows {
        let m = &mask[y * cols..(y + 1) * cols];
        let h = &mut ws.hdil[y * cols..(y + 1) * cols];
        let mut count = m[..r.min(cols)].iter().filter(|&&v| v != 0).count();
        for x in 0..cols {
            if x + r < cols && m[x + r] != 0 {
                count += 1;
            }
            h[x] = (count > 0) as u8;
            if x >= r && m[x - r] != 0 {
                count -= 1;
            }
        }
    }
    // Vertical pass with one running count per column, row by row for cache-friendly access.
    ws.ring.clear();
    ws.ring.resize(ws.flags.len(), R_KNOWN);
    ws.counts.clear();
    ws.counts.resize(cols, 0);
    for y in 0..r.min(rows) {
        for (c, &h) in ws.counts.iter_mut().zip(&ws.hdil[y * cols..(y + 1) * cols]) {
            *c += u32::from(h);
        }
    }
    for y in 0..rows {
        if y + r < rows {
            for (c, &h) in ws.counts.iter_mut().zip(&ws.hdil[(y + r) * cols..(y + r + 1) * cols]) {
                *c += u32::from(h);
            }
        }
        let row = g.cell(y, 0);
        for x in 0..cols {
            let c = row + x;
            ws.ring[c] = if ws.counts[x] > 0 && ws.flags[c] == KNOWN { R_INSIDE } else { R_KNOWN };
        }
        if y >= r {
            for (c, &h) in ws.counts.iter_mut().zip(&ws.hdil[(y - r) * cols..(y - r + 1) * cols]) {
                *c -= u32::from(h);
            }
        }
    }
}

/// OpenCV's `FastMarching_solve` for the pair of cells `a`, `b`: the Eikonal update in double, returned as
/// float. `known` is "flag is not INSIDE" in the flag grid that the march uses.
#[inline(always)]
fn solve_pair(flags: &[u8], t: &[f32], a: usize, b: usize) -> f32 {
    let (ta, tb) = (f64::from(t[a]), f64::from(t[b]));
    let m = if ta > tb { tb } else { ta };
    let sol = match (flags[a] != INSIDE, flags[b] != INSIDE) {
        (true, true) => {
            let d = ta - tb;
            if d.abs() >= 1.0 {
                1.0 + m
            } else {
                (ta + tb + (2.0 - d * d).sqrt()) * 0.5
            }
        }
        (true, false) => 1.0 + ta,
        (false, true) => 1.0 + tb,
        (false, false) => 1.0 + m,
    };
    sol as f32
}

#[inline(always)]
fn min_f(a: f32, b: f32) -> f32 {
    if a > b {
        b
    } else {
        a
    }
}

/// OpenCV's T at a cell: the minimum over the pairs (up, left), (down, left), (up, right), (down, right).
#[inline(always)]
fn solve_exact(flags: &[u8], t: &[f32], c: usize, s: usize) -> f32 {
    let a = solve_pair(flags, t, c - s, c - 1);
    let b = solve_pair(flags, t, c + s, c - 1);
    let d = solve_pair(flags, t, c - s, c + 1);
    let e = solve_pair(flags, t, c + s, c + 1);
    min_f(min_f(a, b), min_f(d, e))
}

/// The fast mode's T: one upwind solve in f32 from the smaller vertical and the smaller horizontal
/// neighbour (cells not yet reached, and the padding, hold T = 1e6 and so drop out).
#[inline(always)]
fn solve_fast(t: &[f32], c: usize, s: usize) -> f32 {
    let a = min_f(t[c - s], t[c + s]);
    let b = min_f(t[c - 1], t[c + 1]);
    let d = a - b;
    if d.abs() >= 1.0 {
        1.0 + min_f(a, b)
    } else {
        (a + b + (2.0 - d * d).sqrt()) * 0.5
    }
}

/// The outward march of OpenCV (`icvCalcFMM(..., negate = true)`): T from the band out into the ring, in
/// exact queue order, then negated, so that a sample's `|T_q − T_p|` grows with its distance on both sides.
fn outward_march_exact(ws: &mut TeleaWorkspace, g: Geom) {
    let s = g.stride;
    let TeleaWorkspace { ring, t, band, changed, exact, .. } = ws;
    exact.clear();
    changed.clear();
    for &c in band.iter() {
        exact.push(c as usize, 0.0);
    }
    while let Some(ii) = exact.pop() {
        ring[ii] = R_CHANGE;
        changed.push(ii as u32);
        for n in [ii - s, ii - 1, ii + s, ii + 1] {
            if ring[n] == R_INSIDE {
                let dist = solve_exact(ring, t, n, s);
                t[n] = dist;
                ring[n] = R_BAND;
                exact.push(n, dist);
            }
        }
    }
    for &c in changed.iter() {
        t[c as usize] = -t[c as usize];
    }
}

fn outward_march_fast(ws: &mut TeleaWorkspace, g: Geom) {
    let s = g.stride;
    let TeleaWorkspace { ring, t, band, changed, buckets, .. } = ws;
    buckets.clear();
    changed.clear();
    for &c in band.iter() {
        buckets.push(c as usize, 0.0);
    }
    // The mask's cells hold T = 1e6 here and act as known (as in OpenCV), so a one-pair solve over the
    // smaller neighbours is exact up to the queue order.
    while let Some(ii) = buckets.pop() {
        ring[ii] = R_CHANGE;
        changed.push(ii as u32);
        for n in [ii - s, ii - 1, ii + s, ii + 1] {
            if ring[n] == R_INSIDE {
                let dist = solve_fast(t, n, s);
                t[n] = dist;
                ring[n] = R_BAND;
                buckets.push(n, dist);
            }
        }
    }
    for &c in changed.iter() {
        t[c as usize] = -t[c as usize];
    }
}

/// OpenCV's gradient of T at `c`: central difference / 2 where both neighbours are known (padding
/// included, with its 1e6), one-sided where one is, 0 where neither is.
#[inline(always)]
fn grad_t_opencv(flags: &[u8], t: &[f32], c: usize, s: usize) -> (f32, f32) {
    let axis = |lo: usize, hi: usize| -> f32 {
        match (flags[lo] != INSIDE, flags[hi] != INSIDE) {
            (true, true) => (t[hi] - t[lo]) * 0.5,
            (false, true) => t[hi] - t[c],
            (true, false) => t[c] - t[lo],
            (false, false) => 0.0,
        }
    };
    (axis(c - 1, c + 1), axis(c - s, c + s))
}

/// The fast mode's gradient of T: as OpenCV's but only from cells inside the image.
#[inline(always)]
fn grad_t_fast(flags: &[u8], t: &[f32], c: usize, s: usize) -> (f32, f32) {
    let axis = |lo: usize, hi: usize| -> f32 {
        match (flags[lo] < INSIDE, flags[hi] < INSIDE) {
            (true, true) => (t[hi] - t[lo]) * 0.5,
            (false, true) => t[hi] - t[c],
            (true, false) => t[c] - t[lo],
            (false, false) => 0.0,
        }
    };
    (axis(c - 1, c + 1), axis(c - s, c + s))
}

/// The main march of OpenCV's `icvTeleaInpaintFMM`, channel count `C`.
fn fill_opencv<S: TeleaSample, const C: usize>(ws: &mut TeleaWorkspace, g: Geom) {
    let s = g.stride;
    let si = s as isize;
    let TeleaWorkspace { flags, t, vals, band, offsets, exact, .. } = ws;
    exact.clear();
    for &c in band.iter() {
        exact.push(c as usize, 0.0);
    }
    while let Some(ii) = exact.pop() {
        flags[ii] = KNOWN;
        for n in [ii - s, ii - 1, ii + s, ii + 1] {
            if flags[n] != INSIDE {
                continue;
            }
            let dist = solve_exact(flags, t, n, s);
            t[n] = dist;
            let (gx, gy) = grad_t_opencv(flags, t, n, s);
            let mut ia = [0.0f32; C];
            let mut jx = [0.0f32; C];
            let mut jy = [0.0f32; C];
            let mut sw = 1.0e-20f32;
            for o in offsets.iter() {
                let q = (n as isize + o.delta) as usize;
                if flags[q] >= INSIDE {
                    continue;
                }
                let lev = (1.0 / (1.0 + f64::from((t[q] - dist).abs()))) as f32;
                let mut dir = o.rx * gx + o.ry * gy;
                if f64::from(dir.abs()) <= 0.01 {
                    dir = 1.0e-6;
                }
                let dst = if C == 1 { o.dst1 } else { o.dst3 };
                let w = (dst * lev * dir).abs();
                // OpenCV reads q's value and image gradient at shifted places when q is on the image
                // border (its `km`, `kp`, `lm`, `lp`): row 0 reads row 1, column 0 reads column 1, and the
                // far-side differences collapse onto q's own row or column.
                let (up, dn, lf, rt) = (flags[q - s], flags[q + s], flags[q - 1], flags[q + 1]);
                let row_v = if up == PAD { si } else { 0 };
                let row_up = if up == PAD { 0 } else { -si };
                let row_dn = if dn == PAD { 0 } else { si };
                let row_dn0 = if dn == PAD { -si } else { 0 };
                let col_v = if lf == PAD { 1 } else { 0 };
                let col_l = if lf == PAD { 0 } else { -1 };
                let col_r = if rt == PAD { 0 } else { 1 };
                let col_r0 = if rt == PAD { -1 } else { 0 };
                let qi = q as isize;
                let at = |dr: isize, dc: isize, ch: usize| vals[(qi + dr + dc) as usize * C + ch];
                let (kx_r, kx_l) = (rt != INSIDE, lf != INSIDE);
                let (ky_d, ky_u) = (dn != INSIDE, up != INSIDE);
                // OpenCV's four cases per axis, without branches on the (unpredictable) neighbour states:
                // both known → (hi − lo)·2, one known → that one-sided difference, none → 0.
                let (x_hi, x_lo) = (if kx_r { col_r } else { col_r0 }, if kx_l { col_l } else { col_v });
                let (y_hi, y_lo) = (if ky_d { row_dn } else { row_dn0 }, if ky_u { row_up } else { row_v });
                let fx = f32::from(u8::from(kx_r) + u8::from(kx_l));
                let fy = f32::from(u8::from(ky_d) + u8::from(ky_u));
                for ch in 0..C {
                    let v = at(0, 0, ch);
                    let dx = at(row_v, x_hi, ch) - at(row_v, x_lo, ch);
                    let dy = at(y_hi, col_v, ch) - at(y_lo, col_v, ch);
                    let gix = if fx == 0.0 { 0.0 } else { dx * fx };
                    let giy = if fy == 0.0 { 0.0 } else { dy * fy };
                    ia[ch] += w * v;
                    jx[ch] -= w * (gix * o.rx);
                    jy[ch] -= w * (giy * o.ry);
                }
                sw += w;
            }
            for ch in 0..C {
                let nudge = (jx[ch] + jy[ch]) / ((jx[ch] * jx[ch] + jy[ch] * jy[ch]).sqrt() + 1.0e-20);
                let sat = ia[ch] / sw + nudge;
                vals[n * C + ch] = S::store_opencv(sat).to_f32();
            }
            flags[n] = BAND;
            exact.push(n, dist);
        }
    }
}

/// The fast mode's main march: bucketed queue, weighted mean of the samples without the nudge term.
fn fill_fast<S: TeleaSample, const C: usize>(ws: &mut TeleaWorkspace, g: Geom) {
    let s = g.stride;
    let TeleaWorkspace { flags, t, vals, band, offsets, buckets, .. } = ws;
    buckets.clear();
    for &c in band.iter() {
        buckets.push(c as usize, 0.0);
    }
    while let Some(ii) = buckets.pop() {
        flags[ii] = KNOWN;
        for n in [ii - s, ii - 1, ii + s, ii + 1] {
            if flags[n] != INSIDE {
                continue;
            }
            let dist = solve_fast(t, n, s);
            t[n] = dist;
            let (gx, gy) = grad_t_fast(flags, t, n, s);
            // The mean is accumulated relative to the popped neighbour's value (always a sample), so that a
            // constant neighbourhood gives exactly its value and large offsets (depth in mm) lose no digits.
            let mut base = [0.0f32; C];
            base.copy_from_slice(&vals[ii * C..ii * C + C]);
            let mut acc = [0.0f32; C];
            let mut sw = 0.0f32;
            for o in offsets.iter() {
                let q = (n as isize + o.delta) as usize;
                if flags[q] >= INSIDE {
                    continue;
                }
                let lev = 1.0 / (1.0 + (t[q] - dist).abs());
                let mut dir = o.rx * gx + o.ry * gy;
                if dir.abs() <= 0.01 {
                    dir = 1.0e-6;
                }
                let w = (o.dst1 * lev * dir).abs();
                for ch in 0..C {
                    acc[ch] += w * (vals[q * C + ch] - base[ch]);
                }
                sw += w;
            }
            for ch in 0..C {
                vals[n * C + ch] = S::store_fast(base[ch] + acc[ch] / sw).to_f32();
            }
            flags[n] = BAND;
            buckets.push(n, dist);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // A 6×7 case with corners masked, and cv2.inpaint(..., INPAINT_TELEA) outputs of opencv-python-headless
    // 5.1 for it (generated once with NumPy's default_rng(42)).
    const IMG: [u8; 42] = [
        22, 198, 167, 112, 110, 219, 22, 178, 51, 24, 134, 249, 188, 194, 183, 201, 131, 32, 214, 115, 128, 94, 46, 237, 200, 164, 103,
        210, 139, 113, 115, 58, 23, 141, 227, 16, 219, 211, 70, 161, 42, 194,
    ];
    const MASK: [u8; 42] =
        [1, 0, 0, 0, 1, 0, 1, 1, 0, 0, 0, 1, 1, 0, 1, 1, 0, 1, 0, 0, 0, 0, 1, 0, 0, 1, 1, 0, 1, 1, 1, 0, 0, 0, 0, 0, 0, 1, 1, 0, 0, 1];
    const CV2_U8_R1: [u8; 42] = [
        198, 198, 167, 112, 165, 219, 207, 50, 51, 24, 134, 179, 194, 194, 93, 92, 131, 169, 214, 115, 128, 94, 92, 237, 200, 201, 204,
        210, 56, 124, 147, 58, 23, 141, 227, 16, 219, 148, 60, 161, 42, 136,
    ];
    const CV2_U8_R2: [u8; 42] = [
        125, 198, 167, 112, 167, 219, 189, 82, 51, 24, 134, 172, 178, 194, 91, 91, 131, 158, 214, 115, 128, 94, 125, 237, 200, 164, 174,
        210, 220, 149, 165, 58, 23, 141, 227, 16, 219, 154, 100, 161, 42, 144,
    ];
    /// Input `IMG as u16 * 257`, radius 4.
    const CV2_U16_R4: [u16; 42] = [
        31271, 50886, 42919, 28784, 38489, 56283, 45989, 26706, 13107, 6168, 34438, 41555, 42082, 49858, 30139, 26756, 33667, 40048, 54998,
        29555, 32896, 24158, 30430, 60909, 51400, 40070, 42004, 53970, 41140, 34927, 38371, 14906, 5911, 36237, 58339, 4112, 56283, 35719,
        31171, 41377, 10794, 35790,
    ];
    /// Bits of the output for input `IMG as f32 / 7`, radius 3.
    const CV2_F32_R3_BITS: [u32; 42] = [
        0x418d7d0f, 0x41e24925, 0x41bedb6e, 0x41800000, 0x41a70c9a, 0x41fa4925, 0x41c2a1aa, 0x4175652b, 0x40e92492, 0x405b6db7, 0x41992492,
        0x41b93f06, 0x41b7d7ff, 0x41ddb6db, 0x4191a835, 0x4183941a, 0x4195b6db, 0x41a8d9a6, 0x41f49249, 0x41836db7, 0x41924925, 0x4156db6e,
        0x41978679, 0x42076db7, 0x41e49249, 0x41af0840, 0x41be9fd8, 0x41f00000, 0x41c69d7b, 0x41996868, 0x41a2e393, 0x41049249, 0x40524925,
        0x41a12492, 0x4201b6db, 0x40124925, 0x41fa4925, 0x4198a0ee, 0x418d2a05, 0x41b80000, 0x40c00000, 0x419ed3d0,
    ];
    /// Channels (IMG, IMG upside down, 255 − IMG), radius 2.
    const CV2_U8C3_R2: [u8; 126] = [
        125, 167, 131, 198, 219, 57, 167, 211, 88, 112, 70, 143, 167, 103, 89, 219, 42, 36, 189, 147, 67, 82, 138, 174, 51, 113, 204, 24,
        115, 231, 134, 58, 121, 172, 122, 84, 178, 172, 79, 194, 227, 61, 91, 172, 166, 91, 172, 165, 131, 237, 124, 158, 124, 98, 214,
        164, 41, 115, 103, 140, 128, 210, 127, 94, 183, 161, 125, 180, 132, 237, 131, 18, 200, 32, 55, 164, 104, 93, 174, 137, 83, 210,
        128, 45, 220, 200, 36, 149, 173, 108, 165, 147, 91, 58, 134, 197, 23, 249, 232, 141, 188, 114, 227, 194, 28, 16, 22, 239, 219, 198,
        36, 154, 152, 102, 100, 144, 157, 161, 110, 94, 42, 219, 213, 144, 188, 112,
    ];

    fn run<S: TeleaSample + Default>(img: &[S], mask: &[u8], rows: usize, cols: usize, ch: usize, r: f64, mode: TeleaMode) -> Vec<S> {
        let mut out = vec![S::default(); img.len()];
        inpaint_telea(img, mask, rows, cols, ch, r, mode, &mut TeleaWorkspace::new(), &mut out).unwrap();
        out
    }

    #[test]
    fn opencv_mode_reproduces_cv2_outputs() {
        assert_eq!(run(&IMG, &MASK, 6, 7, 1, 1.0, TeleaMode::OpenCv), CV2_U8_R1);
        assert_eq!(run(&IMG, &MASK, 6, 7, 1, 2.0, TeleaMode::OpenCv), CV2_U8_R2);
        let u16s: Vec<u16> = IMG.iter().map(|&v| u16::from(v) * 257).collect();
        assert_eq!(run(&u16s, &MASK, 6, 7, 1, 4.0, TeleaMode::OpenCv), CV2_U16_R4);
        let f: Vec<f32> = IMG.iter().map(|&v| f32::from(v) / 7.0).collect();
        let bits: Vec<u32> = run(&f, &MASK, 6, 7, 1, 3.0, TeleaMode::OpenCv).iter().map(|v| v.to_bits()).collect();
        assert_eq!(bits, CV2_F32_R3_BITS);
        let mut c3 = Vec::new();
        for y in 0..6 {
            for x in 0..7 {
                c3.extend([IMG[y * 7 + x], IMG[(5 - y) * 7 + x], 255 - IMG[y * 7 + x]]);
            }
        }
        assert_eq!(run(&c3, &MASK, 6, 7, 3, 2.0, TeleaMode::OpenCv), CV2_U8C3_R2);
    }

    #[test]
    fn a_reused_workspace_gives_the_same_results() {
        let mut ws = TeleaWorkspace::new();
        let mut out = [0u8; 42];
        for (r, want) in [(2.0, CV2_U8_R2), (1.0, CV2_U8_R1), (2.0, CV2_U8_R2)] {
            inpaint_telea(&IMG, &MASK, 6, 7, 1, r, TeleaMode::OpenCv, &mut ws, &mut out).unwrap();
            assert_eq!(out, want);
            // A different size in between must not leave anything behind.
            let mut big = vec![0.0f32; 30 * 20];
            inpaint_telea(&vec![1.5f32; 600], &vec![1u8; 600], 30, 20, 1, 5.0, TeleaMode::Fast, &mut ws, &mut big).unwrap();
        }
    }

    #[test]
    fn capacity_bytes_counts_what_a_call_leaves_behind() {
        let mut ws = TeleaWorkspace::new();
        assert_eq!(ws.capacity_bytes(), 0);
        let mut out = vec![0.0f32; 30 * 20];
        inpaint_telea(&vec![1.5f32; 600], &vec![1u8; 600], 30, 20, 1, 5.0, TeleaMode::Fast, &mut ws, &mut out).unwrap();
        // At least the flags (1 B), T (4 B) and working values (4 B) of every padded cell.
        let padded = (30 + 10) * (20 + 10);
        assert!(ws.capacity_bytes() >= 9 * padded, "{}", ws.capacity_bytes());
    }

    #[test]
    fn radius_is_rounded_half_to_even_and_at_least_one() {
        assert_eq!(resolve_radius(0.0), Ok(1));
        assert_eq!(resolve_radius(1.5), Ok(2));
        assert_eq!(resolve_radius(2.5), Ok(2));
        assert_eq!(resolve_radius(3.5), Ok(4));
        assert_eq!(resolve_radius(100.0), Ok(100));
        for bad in [-0.5, f64::NAN, f64::INFINITY, 100.01] {
            assert!(matches!(resolve_radius(bad), Err(Error::InvalidArgument { name: "radius", .. })), "{bad}");
        }
        // OpenCV (cvRound) treats 2.5 as 2: the results of 2.5 and 2 agree.
        assert_eq!(run(&IMG, &MASK, 6, 7, 1, 2.5, TeleaMode::OpenCv), CV2_U8_R2);
    }

    #[test]
    fn known_pixels_are_kept_and_constant_images_stay_constant_in_fast_mode() {
        let mask: Vec<u8> = (0..15 * 11).map(|i| ((i * 7919) % 13 < 9) as u8).collect();
        for mode in [TeleaMode::OpenCv, TeleaMode::Fast] {
            for r in [1.0, 3.0, 6.0] {
                // OpenCV does not keep a constant uint8 image constant (its nudge turns the first rounding
                // residue into ±1 steps, cv2 gives 76..81 here); the fast mode does.
                if mode == TeleaMode::Fast {
                    assert!(run(&[77u8; 165], &mask, 15, 11, 1, r, mode).iter().all(|&v| v == 77));
                    assert!(run(&[4321u16; 165], &mask, 15, 11, 1, r, mode).iter().all(|&v| v == 4321));
                    assert!(run(&[2.25f32; 165], &mask, 15, 11, 1, r, mode).iter().all(|&v| v == 2.25));
                }
                let ramp: Vec<f32> = (0..165).map(|i| i as f32).collect();
                let out = run(&ramp, &mask, 15, 11, 1, r, mode);
                for i in 0..165 {
                    if mask[i] == 0 {
                        assert_eq!(out[i], ramp[i]);
                    }
                }
            }
        }
    }

    #[test]
    fn empty_and_full_masks_leave_the_image_unchanged() {
        for mode in [TeleaMode::OpenCv, TeleaMode::Fast] {
            assert_eq!(run(&IMG, &[0u8; 42], 6, 7, 1, 3.0, mode), IMG);
            assert_eq!(run(&IMG, &[255u8; 42], 6, 7, 1, 3.0, mode), IMG);
        }
    }

    #[test]
    fn opencv_mode_adds_a_unit_nudge_and_fast_mode_does_not() {
        // A ramp of slope 10 per column with one hole next to the right edge, where the image gradients of the
        // samples do not cancel: cv2 gives 49 (the weighted mean 50 moved by a unit nudge); the fast mode
        // gives the weighted mean, the ramp's own value.
        let ramp: Vec<f32> = (0..49).map(|i| 10.0 * (i % 7) as f32).collect();
        let mut mask = [0u8; 49];
        mask[3 * 7 + 5] = 1;
        let cv = run(&ramp, &mask, 7, 7, 1, 1.0, TeleaMode::OpenCv)[26];
        let fast = run(&ramp, &mask, 7, 7, 1, 1.0, TeleaMode::Fast)[26];
        assert!((fast - 50.0).abs() < 1e-4, "{fast}");
        assert!((cv - 49.0).abs() < 1e-4, "{cv}");
    }

    #[test]
    fn fast_mode_reconstructs_a_smooth_field() {
        let (rows, cols) = (60, 80);
        let truth: Vec<f32> = (0..rows * cols).map(|i| 3.0 + 0.05 * (i / cols) as f32 + 0.02 * (i % cols) as f32).collect();
        // Every 4th pixel of every 4th row known (~6 %).
        let mask: Vec<u8> = (0..rows * cols).map(|i| !((i / cols) % 4 == 0 && (i % cols) % 4 == 0) as u8).collect();
        let sparse: Vec<f32> = truth.iter().zip(&mask).map(|(&t, &m)| if m == 0 { t } else { f32::NAN }).collect();
        let mae = |out: Vec<f32>| out.iter().zip(&truth).map(|(a, b)| f64::from((a - b).abs())).sum::<f64>() / (rows * cols) as f64;
        let fast = mae(run(&sparse, &mask, rows, cols, 1, 2.0, TeleaMode::Fast));
        let zeros: Vec<f32> = sparse.iter().map(|v| if v.is_nan() { 0.0 } else { *v }).collect();
        let cv = mae(run(&zeros, &mask, rows, cols, 1, 2.0, TeleaMode::OpenCv));
        // Samples are 4 px apart and the field rises 0.05 per row: a weighted mean of nearby samples is off
        // by well under one sample step (0.2); OpenCV's unit nudge costs it far more.
        assert!(fast < 0.1, "fast MAE {fast}");
        assert!(cv > 3.0 * fast, "opencv MAE {cv} vs fast {fast}");
    }

    #[test]
    fn bad_arguments_are_errors() {
        let mut ws = TeleaWorkspace::new();
        let mut out = [0u8; 42];
        let e = |r: Result<()>| r.unwrap_err();
        assert!(matches!(
            e(inpaint_telea(&IMG, &MASK[..41], 6, 7, 1, 1.0, TeleaMode::OpenCv, &mut ws, &mut out)),
            Error::Shape { name: "mask", .. }
        ));
        assert!(matches!(
            e(inpaint_telea(&IMG[..40], &MASK, 6, 7, 1, 1.0, TeleaMode::OpenCv, &mut ws, &mut out)),
            Error::Shape { name: "image", .. }
        ));
        assert!(matches!(
            e(inpaint_telea(&IMG, &MASK, 6, 7, 1, 1.0, TeleaMode::OpenCv, &mut ws, &mut out[..41])),
            Error::Shape { name: "out", .. }
        ));
        assert!(matches!(
            e(inpaint_telea(&IMG, &MASK, 6, 7, 2, 1.0, TeleaMode::OpenCv, &mut ws, &mut out)),
            Error::InvalidArgument { name: "image", .. }
        ));
        assert!(matches!(
            e(inpaint_telea(&IMG, &MASK, 6, 7, 1, -1.0, TeleaMode::Fast, &mut ws, &mut out)),
            Error::InvalidArgument { name: "radius", .. }
        ));
        assert!(matches!(
            e(inpaint_telea::<u8>(&[], &[], 0, 7, 1, 1.0, TeleaMode::Fast, &mut ws, &mut [])),
            Error::Shape { name: "image", .. }
        ));
    }

    #[test]
    fn non_finite_values_are_refused_where_they_could_be_read() {
        let mut img = vec![1.0f32; 42];
        let mut out = vec![0.0f32; 42];
        let mut ws = TeleaWorkspace::new();
        // Under the mask: opencv mode refuses (its border quirk may read it), fast mode never reads it.
        img[0] = f32::NAN;
        let r = inpaint_telea(&img, &MASK, 6, 7, 1, 1.0, TeleaMode::OpenCv, &mut ws, &mut out);
        assert_eq!(r, Err(Error::NonFinite { name: "image", index: 0 }));
        inpaint_telea(&img, &MASK, 6, 7, 1, 1.0, TeleaMode::Fast, &mut ws, &mut out).unwrap();
        assert!(out.iter().all(|&v| v == 1.0));
        // At a known pixel: both refuse.
        img[1] = f32::INFINITY;
        for mode in [TeleaMode::OpenCv, TeleaMode::Fast] {
            let r = inpaint_telea(&img, &MASK, 6, 7, 1, 1.0, mode, &mut ws, &mut out);
            assert_eq!(r, Err(Error::NonFinite { name: "image", index: if mode == TeleaMode::OpenCv { 0 } else { 1 } }));
        }
    }

    #[test]
    fn exact_queue_pops_by_t_then_first_in_first_out() {
        // Drive the queue as the march does (pushes between T_pop + 1/√2 and T_pop + 1, many exact ties)
        // and check every pop against a binary heap on (T, insertion counter).
        use std::cmp::Reverse;
        use std::collections::BinaryHeap;
        let mut q = ExactQueue::default();
        let mut reference = BinaryHeap::new();
        let mut counter = 0u64;
        let mut rng = 0x2545_f491_4f6c_dd1du64;
        let mut next_rand = move || {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            rng
        };
        for cell in 0..50 {
            q.push(cell, 0.0);
            reference.push(Reverse((0u32, counter, cell)));
            counter += 1;
        }
        let steps = [std::f32::consts::FRAC_1_SQRT_2, 1.0, 0.75, 0.9];
        let mut popped = 0;
        while let Some(cell) = q.pop() {
            let Reverse((tbits, _, want)) = reference.pop().unwrap();
            assert_eq!(cell, want, "pop {popped}");
            popped += 1;
            if popped < 5000 {
                for _ in 0..(1 + next_rand() % 2) {
                    let t = f32::from_bits(tbits) + steps[(next_rand() % 4) as usize];
                    let c = (next_rand() % 1_000_000) as usize;
                    q.push(c, t);
                    reference.push(Reverse((t.to_bits(), counter, c)));
                    counter += 1;
                }
            }
        }
        assert!(reference.is_empty());
        assert!(popped > 1000);
    }

    #[test]
    fn exact_queue_refuses_a_push_too_far_ahead_in_every_build() {
        // Before, only a `debug_assert!` guarded this; a release build clamped the key into the last
        // bucket and popped it out of order. Run with `cargo test --release` too.
        let mut q = ExactQueue::default();
        q.push(0, 0.0);
        q.push(1, 0.5);
        assert_eq!(q.pop(), Some(0));
        let far = (N_BUCKETS as f32) * BUCKET_WIDTH;
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| q.push(2, far)));
        let msg = r.expect_err("a push a full ring ahead must panic");
        assert!(
            msg.downcast_ref::<String>().is_some_and(|m| m.contains("the queue order would be wrong")),
            "{:?}",
            msg.downcast_ref::<String>()
        );
        let mut q = ExactQueue::default();
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| q.push(0, -1.0)));
        assert!(r.is_err(), "a negative arrival time must panic");
        // The last bucket that fits is accepted and popped in order.
        let mut q = ExactQueue::default();
        q.push(7, (N_BUCKETS as f32 - 1.5) * BUCKET_WIDTH);
        q.push(8, 0.25);
        assert_eq!((q.pop(), q.pop(), q.pop()), (Some(8), Some(7), None));
    }

    #[test]
    fn bucket_queue_returns_everything_in_bucket_order() {
        let mut q = BucketQueue::default();
        let ts = [0.0f32, 0.2, 1.3, 0.7, 0.4, 1.0, 1.9, 0.1];
        for (i, &t) in ts.iter().enumerate() {
            q.push(i, t);
        }
        let mut popped = Vec::new();
        while let Some(c) = q.pop() {
            popped.push(c);
            // A push below the bucket being drained goes into the current bucket, not a past one.
            if c == 6 {
                q.push(100, 0.0);
            }
        }
        let buckets: Vec<usize> = popped.iter().filter(|&&c| c < 100).map(|&c| (ts[c] / BUCKET_WIDTH) as usize).collect();
        assert!(buckets.windows(2).all(|w| w[0] <= w[1]), "{popped:?}");
        assert_eq!(popped.len(), ts.len() + 1);
        assert_eq!(*popped.last().unwrap(), 100);
    }
}
