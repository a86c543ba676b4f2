//! Telea inpainting (fast-marching fill), in two modes.
//!
//! - [`TeleaMode::OpenCv`] reproduces `cv2.inpaint(image, mask, radius, cv2.INPAINT_TELEA)` of OpenCV
//!   ≥ 4.10 operation for operation (SPEC §6): the same queue order, the same single- and double-precision
//!   steps, the same border quirks. Output is bit-identical on 8UC1, 16UC1 and 8UC3 and equal to within a
//!   few float32 ulps on 32FC1 (see the Python docstring for the measured bound).
//! - [`TeleaMode::Fast`] is the same fast-marching fill with a bucketed ("untidy") queue in place of the
//!   exact heap, one upwind solve per pixel in `f32`, no image-gradient "nudge" term (OpenCV adds a
//!   unit-size term whatever the data's scale, which biases float depth in metres by up to ±1.4), no border
//!   quirk and no `1e6` padding in the gradient of T. Not bit-exact with OpenCV; more accurate on depth.
//!
//! Layout. Every grid (flags, arrival time T, working values) is padded by `R = radius` cells on each side,
//! so neighbour and sample offsets are plain index additions with no bounds tests: a padding cell is never
//! INSIDE (OpenCV's one-cell padding is KNOWN with T = 1e6) and never a sample. Only the padding ring at
//! distance 1 is ever read by the solver and the gradient of T, exactly as OpenCV's one-cell padding.
//! All buffers live in a [`TeleaWorkspace`] that can be reused across calls; nothing is allocated per pixel.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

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

/// Width, in units of T (pixels), of one bucket of the fast mode's untidy queue. Pixels whose arrival
/// times differ by less than this may leave in insertion order rather than by T.
pub const FAST_BUCKET_WIDTH: f32 = 0.5;

/// Resolves a user radius the way OpenCV does (`cvRound`, i.e. half to even, then at least 1), after
/// refusing values OpenCV would silently clamp: NaN, ±inf, negative, or above [`MAX_RADIUS`].
pub fn resolve_radius(radius: f64) -> Result<usize> {
    if !radius.is_finite() || radius < 0.0 || radius > MAX_RADIUS {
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

/// OpenCV's queue order exactly: smallest T first, ties first-in first-out. The key packs T's bits
/// (T ≥ 0 always, so the bit order is the numeric order) above a 32-bit insertion counter; the counter
/// indexes `order`, which holds the cell.
#[derive(Default)]
struct ExactQueue {
    heap: BinaryHeap<Reverse<u64>>,
    order: Vec<u32>,
}

impl ExactQueue {
    fn clear(&mut self) {
        self.heap.clear();
        self.order.clear();
    }

    #[inline(always)]
    fn push(&mut self, cell: usize, t: f32) {
        debug_assert!(t >= 0.0 && t.is_sign_positive());
        let counter = self.order.len() as u64;
        self.order.push(cell as u32);
        self.heap.push(Reverse((u64::from(t.to_bits()) << 32) | counter));
    }

    #[inline(always)]
    fn pop(&mut self) -> Option<usize> {
        self.heap.pop().map(|Reverse(key)| self.order[(key & 0xffff_ffff) as usize] as usize)
    }
}

/// The untidy priority queue of the fast mode: buckets of width [`FAST_BUCKET_WIDTH`] in T, each a FIFO.
/// A push never lands in a bucket before the one being drained; since a new T is at most 1 above the T
/// that produced it, a ring of `ceil(1 / width) + 2` buckets is enough.
struct BucketQueue {
    buckets: Vec<Vec<u32>>,
    /// Absolute number of the bucket being drained, and the read position in it.
    current: usize,
    head: usize,
    len: usize,
    inv_width: f32,
}

impl Default for BucketQueue {
    fn default() -> Self {
        let n = (1.0 / FAST_BUCKET_WIDTH).ceil() as usize + 2;
        BucketQueue { buckets: (0..n).map(|_| Vec::new()).collect(), current: 0, head: 0, len: 0, inv_width: 1.0 / FAST_BUCKET_WIDTH }
    }
}

impl BucketQueue {
    fn clear(&mut self) {
        self.buckets.iter_mut().for_each(Vec::clear);
        self.current = 0;
        self.head = 0;
        self.len = 0;
    }

    #[inline(always)]
    fn push(&mut self, cell: usize, t: f32) {
        let n = self.buckets.len();
        let natural = (t * self.inv_width) as usize;
        let b = natural.clamp(self.current, self.current + n - 1);
        self.buckets[b % n].push(cell as u32);
        self.len += 1;
    }

    #[inline(always)]
    fn pop(&mut self) -> Option<usize> {
        let n = self.buckets.len();
        loop {
            let bucket = &mut self.buckets[self.current % n];
            if self.head < bucket.len() {
                let cell = bucket[self.head];
                self.head += 1;
                self.len -= 1;
                return Some(cell as usize);
            }
            if self.len == 0 {
                return None;
            }
            bucket.clear();
            self.head = 0;
            self.current += 1;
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
            if ws.flags[c] == KNOWN && (ws.flags[c - s] == INSIDE || ws.flags[c - 1] == INSIDE || ws.flags[c + 1] == INSIDE || ws.flags[c + s] == INSIDE) {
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
                for ch in 0..C {
                    let v = at(0, 0, ch);
                    let cen = at(row_v, col_v, ch);
                    let gix = match (kx_r, kx_l) {
                        (true, true) => (at(row_v, col_r, ch) - at(row_v, col_l, ch)) * 2.0,
                        (true, false) => at(row_v, col_r, ch) - cen,
                        (false, true) => at(row_v, col_r0, ch) - at(row_v, col_l, ch),
                        (false, false) => 0.0,
                    };
                    let giy = match (ky_d, ky_u) {
                        (true, true) => (at(row_dn, col_v, ch) - at(row_up, col_v, ch)) * 2.0,
                        (true, false) => at(row_dn, col_v, ch) - cen,
                        (false, true) => at(row_dn0, col_v, ch) - at(row_up, col_v, ch),
                        (false, false) => 0.0,
                    };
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
                    acc[ch] += w * vals[q * C + ch];
                }
                sw += w;
            }
            for ch in 0..C {
                vals[n * C + ch] = S::store_fast(acc[ch] / sw).to_f32();
            }
            flags[n] = BAND;
            buckets.push(n, dist);
        }
    }
}
