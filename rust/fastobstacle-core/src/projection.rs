//! LiDAR points → sparse depth image through a pinhole camera, with a z-buffer (SPEC §5).
//!
//! Arithmetic is fixed so that a NumPy reference written elementwise gets bit-identical results:
//! everything in `f64`, each camera coordinate as `((t0·x + t1·y) + t2·z) + t3`, then
//! `u = ((fx·X) / Z) + cx` and `v = ((fy·Y) / Z) + cy`. Rust never contracts `a·b + c` into an FMA, and
//! NumPy's elementwise ufuncs don't either, so both round the same way at every step.
//!
//! The z-buffer compares the `f64` depths; the nearest point wins its pixel and among points at exactly
//! the same depth the one with the lowest index wins (points are visited in index order and only a
//! strictly nearer point replaces the current winner). The stored depth is that `f64` rounded to `f32`.

use crate::error::{Error, Result};

/// How a continuous image coordinate becomes a pixel index. Pixel `(row, col)` is `depth[row, col]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rounding {
    /// `floor(u + 0.5)` (the sum rounded in `f64` first): round to nearest, halves go up, as Open3D does.
    /// Pixel centres sit at integer coordinates; pixel `c` covers `u ∈ [c − 0.5, c + 0.5)`.
    Nearest,
    /// `floor(u)`: pixel `c` covers `u ∈ [c, c + 1)`; pixel corners at integer coordinates.
    Floor,
    /// `round_half_even(u) − 1`: the KITTI devkit's convention (MATLAB's 1-based round, as the Python
    /// ports write it with `np.round(u) - 1`).
    Kitti,
}

/// Round half to even, exactly as IEEE `roundeven` / NumPy's `np.round`, without a libm call: the
/// baseline x86-64 target has no rounding instruction (SSE4.1), and `f64::floor` / `round_ties_even`
/// compile to function calls that dominated the projection loop. For `|u| < 2⁵²`, adding and removing
/// 2⁵² leaves exactly the nearest integer (ulp = 1 there, ties to even under the default rounding mode);
/// larger magnitudes are already integers, ±inf and NaN pass through.
#[inline(always)]
pub fn round_half_even(u: f64) -> f64 {
    const BIG: f64 = 4503599627370496.0; // 2⁵²
                                         // On |u| and with the sign put back, so there is no branch on the sign (which would mispredict on
                                         // LiDAR data: half the points are behind the camera); rounding half to even is symmetric in the sign.
    let a = u.abs();
    let r = ((a + BIG) - BIG).copysign(u);
    if a < BIG {
        r
    } else {
        u
    }
}

/// `floor(u)`, exactly, from [`round_half_even`]: the nearest integer, minus one if it lies above `u`.
#[inline(always)]
pub fn floor_exact(u: f64) -> f64 {
    let r = round_half_even(u);
    // Subtract the comparison as a number rather than branch on it: it is a coin flip on real data.
    r - ((r > u) as u8 as f64)
}

/// An ideal pinhole camera (no distortion). `width × height` pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub width: usize,
    pub height: usize,
}

impl Camera {
    pub fn validate(&self) -> Result<()> {
        if self.width == 0 || self.height == 0 {
            return Err(Error::invalid("camera", format!("width and height must be ≥ 1, got {}×{}", self.width, self.height)));
        }
        // Pixel indices are kept as u32 in the kernel.
        if !matches!(self.width.checked_mul(self.height), Some(n) if n <= u32::MAX as usize) {
            return Err(Error::invalid("camera", format!("{}×{} pixels is too large (at most 2³² − 1 pixels)", self.width, self.height)));
        }
        for (name, v) in [("fx", self.fx), ("fy", self.fy)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::invalid("camera", format!("{name} must be finite and > 0, got {v}")));
            }
        }
        for (name, v) in [("cx", self.cx), ("cy", self.cy)] {
            if !v.is_finite() {
                return Err(Error::invalid("camera", format!("{name} must be finite, got {v}")));
            }
        }
        Ok(())
    }

    pub fn pixels(&self) -> usize {
        self.width * self.height
    }
}

/// Where the points of one call went. `n_points = n_nonfinite + n_behind + n_outside + n_in_image`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ProjectionStats {
    pub n_points: usize,
    /// Points whose camera-frame coordinates are not all finite: NaN or ±inf in x, y or z (any of them
    /// makes all three camera coordinates non-finite), or an overflow in the transform.
    pub n_nonfinite: usize,
    /// Finite points with `Z ≤ min_depth`.
    pub n_behind: usize,
    /// Finite points in front of the camera whose pixel falls outside the image.
    pub n_outside: usize,
    /// Points that landed on a pixel (winners and the points they hid).
    pub n_in_image: usize,
    /// Pixels that received a sample.
    pub n_pixels: usize,
}

/// A point coordinate type; conversion to `f64` is exact.
pub trait Coord: Copy + Send + Sync + 'static {
    fn f64(self) -> f64;
}
impl Coord for f32 {
    #[inline(always)]
    fn f64(self) -> f64 {
        self as f64
    }
}
impl Coord for f64 {
    #[inline(always)]
    fn f64(self) -> f64 {
        self
    }
}

/// Checks a row-major 4×4 rigid/affine transform: finite, last row `[0, 0, 0, 1]`, invertible 3×3 part.
pub fn validate_transform(t: &[f64; 16]) -> Result<()> {
    if let Some(i) = t.iter().position(|v| !v.is_finite()) {
        return Err(Error::invalid("T_cam_from_points", format!("must be finite; entry ({}, {}) is {}", i / 4, i % 4, t[i])));
    }
    if t[12] != 0.0 || t[13] != 0.0 || t[14] != 0.0 || t[15] != 1.0 {
        return Err(Error::invalid(
            "T_cam_from_points",
            format!("last row must be [0, 0, 0, 1] (an affine transform), got [{}, {}, {}, {}]", t[12], t[13], t[14], t[15]),
        ));
    }
    let a = |r: usize, c: usize| t[r * 4 + c];
    let det = a(0, 0) * (a(1, 1) * a(2, 2) - a(1, 2) * a(2, 1)) - a(0, 1) * (a(1, 0) * a(2, 2) - a(1, 2) * a(2, 0))
        + a(0, 2) * (a(1, 0) * a(2, 1) - a(1, 1) * a(2, 0));
    let scale = (0..3).flat_map(|r| (0..3).map(move |c| (r, c))).map(|(r, c)| a(r, c).abs()).fold(0.0f64, f64::max);
    // Relative test: a rotation has |det| = 1; a 3×3 block whose determinant vanishes next to the cube of its
    // largest entry maps space onto a plane or a line, which no sensor-to-camera chain does.
    if det.is_nan() || det.abs() <= 1e-12 * scale * scale * scale {
        return Err(Error::invalid("T_cam_from_points", format!("is singular (det of the 3×3 block = {det:e})")));
    }
    Ok(())
}

/// Scratch memory of [`project_points`], kept between calls so that a stream of frames allocates (and
/// page-faults) nothing after the first: the points that land in the image, compacted, and a z-buffer.
#[derive(Debug, Default, Clone)]
pub struct ProjectionScratch {
    pix: Vec<u32>,
    z: Vec<f64>,
    src: Vec<u32>,
    zbuf: Vec<f64>,
}

impl ProjectionScratch {
    /// Heap bytes this scratch holds (its capacity, not its length), so a caller that keeps one between
    /// calls can decide to release it.
    pub fn capacity_bytes(&self) -> usize {
        fn bytes<T>(v: &Vec<T>) -> usize {
            v.capacity() * std::mem::size_of::<T>()
        }
        bytes(&self.pix) + bytes(&self.z) + bytes(&self.src) + bytes(&self.zbuf)
    }
}

/// Outputs of [`project_points`]: `depth` receives the sparse depth (0 = no sample); `index`, if given, the
/// winning point's index per pixel (−1 = none). Both `camera.height × camera.width`, row-major.
pub struct ProjectionOut<'a> {
    pub depth: &'a mut [f32],
    pub index: Option<&'a mut [i64]>,
}

/// Projects `points` (row-major, `stride` = 3 or 4 values per point, only the first three used) through
/// `transform` (row-major 4×4, camera ← points) into `camera`, keeping the nearest point per pixel.
///
/// Two passes. The first classifies every point without a data-dependent branch (about half of a LiDAR
/// scan is behind the camera and most of the rest outside the image, so branches would mispredict all the
/// time) and compacts the ones that land into `scratch`. The second runs the z-buffer over those only and
/// touches only their pixels, so no pass over the whole image is needed except clearing the outputs.
#[allow(clippy::too_many_arguments)]
pub fn project_points<T: Coord>(
    points: &[T],
    stride: usize,
    transform: &[f64; 16],
    camera: &Camera,
    rounding: Rounding,
    min_depth: f64,
    scratch: &mut ProjectionScratch,
    out: ProjectionOut<'_>,
) -> Result<ProjectionStats> {
    camera.validate()?;
    validate_transform(transform)?;
    if !(stride == 3 || stride == 4) {
        return Err(Error::invalid("points", format!("expected 3 or 4 values per point, got {stride}")));
    }
    if points.len() % stride != 0 {
        return Err(Error::shape("points", format!("a multiple of {stride} values"), format!("{} values", points.len())));
    }
    if !(min_depth.is_finite() && min_depth >= 0.0) {
        return Err(Error::invalid("min_depth", format!("must be finite and ≥ 0, got {min_depth}")));
    }
    let npix = camera.pixels();
    let n = points.len() / stride;
    // Compacted point indices are u32: 4 G points per call is far beyond any sensor.
    if n > u32::MAX as usize {
        return Err(Error::invalid("points", format!("at most {} points per call, got {n}", u32::MAX)));
    }
    let ProjectionOut { depth, index } = out;
    if depth.len() != npix {
        return Err(Error::shape("depth", format!("{}×{} values", camera.height, camera.width), format!("{} values", depth.len())));
    }
    if let Some(idx) = &index {
        if idx.len() != npix {
            return Err(Error::shape("index", format!("{}×{} values", camera.height, camera.width), format!("{} values", idx.len())));
        }
    }

    let mut stats = classify_dispatch(points, stride, transform, camera, rounding, min_depth, scratch, simd_allowed());

    depth.fill(0.0);
    if scratch.zbuf.len() < npix {
        scratch.zbuf.resize(npix, 0.0);
    }
    let ProjectionScratch { pix, z, src, zbuf } = scratch;
    let m = stats.n_in_image;
    let (pix, z, src) = (&pix[..m], &z[..m], &src[..m]);
    // Only the pixels that will be written need a fresh z-buffer entry.
    for &p in pix {
        zbuf[p as usize] = f64::INFINITY;
    }
    // Points in index order; only a strictly nearer point takes a pixel, so at equal depth the lower index keeps it.
    match index {
        Some(idx) => {
            idx.fill(-1);
            for k in 0..m {
                let p = pix[k] as usize;
                if z[k] < zbuf[p] {
                    zbuf[p] = z[k];
                    idx[p] = src[k] as i64;
                }
            }
        }
        None => {
            for k in 0..m {
                let p = pix[k] as usize;
                if z[k] < zbuf[p] {
                    zbuf[p] = z[k];
                }
            }
        }
    }
    // Depths are > min_depth ≥ 0, so a negative entry marks a pixel already copied out (and counted).
    let mut filled = 0usize;
    for &p in pix {
        let p = p as usize;
        let v = zbuf[p];
        if v >= 0.0 {
            depth[p] = v as f32;
            zbuf[p] = -1.0;
            filled += 1;
        }
    }
    stats.n_pixels = filled;
    Ok(stats)
}

/// The witness that the AVX2 copy of the first pass may run. The field is private to this module, so
/// [`Avx2::detect`] is the only way to build one; holding a value is the proof of the precondition of
/// `classify_avx2`, which keeps `classify_dispatch` a sound safe function.
mod avx2 {
    #[derive(Debug, Clone, Copy)]
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))] // never built off x86-64
    pub(super) struct Avx2(());

    impl Avx2 {
        /// `Some` only when the running CPU reports AVX2.
        pub(super) fn detect() -> Option<Avx2> {
            #[cfg(target_arch = "x86_64")]
            {
                std::is_x86_feature_detected!("avx2").then_some(Avx2(()))
            }
            #[cfg(not(target_arch = "x86_64"))]
            {
                None
            }
        }
    }
}
use avx2::Avx2;

/// The AVX2 witness if the copy may be used: the CPU has AVX2 and `FASTOBSTACLE_NO_SIMD` is unset.
fn simd_allowed() -> Option<Avx2> {
    static OK: std::sync::OnceLock<Option<Avx2>> = std::sync::OnceLock::new();
    *OK.get_or_init(|| Avx2::detect().filter(|_| std::env::var_os("FASTOBSTACLE_NO_SIMD").is_none()))
}

/// One monomorphised first pass per (stride, rounding), so neither is decided per point; on x86-64 with
/// AVX2 the same code compiled for 4-wide vectors. Results are identical either way: every operation is a
/// correctly rounded IEEE add, multiply or divide (Rust never fuses them into FMAs), whatever the width.
#[allow(clippy::too_many_arguments)]
fn classify_dispatch<T: Coord>(
    points: &[T],
    stride: usize,
    t: &[f64; 16],
    cam: &Camera,
    rounding: Rounding,
    min_depth: f64,
    scratch: &mut ProjectionScratch,
    simd: Option<Avx2>,
) -> ProjectionStats {
    macro_rules! run {
        ($f:ident, $s:literal) => {
            match rounding {
                Rounding::Nearest => $f::<T, _, $s>(points, t, cam, min_depth, scratch, |u| floor_exact(u + 0.5)),
                Rounding::Floor => $f::<T, _, $s>(points, t, cam, min_depth, scratch, floor_exact),
                Rounding::Kitti => $f::<T, _, $s>(points, t, cam, min_depth, scratch, |u| round_half_even(u) - 1.0),
            }
        };
    }
    #[cfg(target_arch = "x86_64")]
    if simd.is_some() {
        // SAFETY: an `Avx2` value exists only if `Avx2::detect` saw AVX2 on this CPU, which is the one
        // precondition of `classify_avx2` (its `#[target_feature(enable = "avx2")]`).
        #[allow(unsafe_code)]
        return unsafe {
            if stride == 3 {
                run!(classify_avx2, 3)
            } else {
                run!(classify_avx2, 4)
            }
        };
    }
    let _ = simd;
    if stride == 3 {
        run!(classify, 3)
    } else {
        run!(classify, 4)
    }
}

/// # Safety
/// The CPU must support AVX2 (callers prove it with an [`Avx2`] witness).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(unsafe_code)]
unsafe fn classify_avx2<T: Coord, R: Fn(f64) -> f64, const STRIDE: usize>(
    points: &[T],
    t: &[f64; 16],
    cam: &Camera,
    min_depth: f64,
    scratch: &mut ProjectionScratch,
    round: R,
) -> ProjectionStats {
    classify::<T, R, STRIDE>(points, t, cam, min_depth, scratch, round)
}

/// First pass: camera coordinates, pixel, and the drop reason of every point, computed branch-free;
/// points that land are appended to `scratch.{pix, z, src}` in index order. Returns the counts
/// (`n_pixels` still 0). `round` is monomorphised per rounding convention.
#[inline(always)]
fn classify<T: Coord, R: Fn(f64) -> f64, const STRIDE: usize>(
    points: &[T],
    t: &[f64; 16],
    cam: &Camera,
    min_depth: f64,
    scratch: &mut ProjectionScratch,
    round: R,
) -> ProjectionStats {
    let n = points.len() / STRIDE;
    // Every slot may be written before the count says whether it is kept, so size for all points.
    for v in [&mut scratch.pix, &mut scratch.src] {
        if v.len() < n {
            v.resize(n, 0);
        }
    }
    if scratch.z.len() < n {
        scratch.z.resize(n, 0.0);
    }
    let (pix, zs, src) = (&mut scratch.pix[..n], &mut scratch.z[..n], &mut scratch.src[..n]);
    let (w, h) = (cam.width as f64, cam.height as f64);
    let (fx, fy, cx, cy) = (cam.fx, cam.fy, cam.cx, cam.cy);
    let (mut nonfinite, mut behind, mut outside, mut k) = (0usize, 0usize, 0usize, 0usize);
    // Blocks of points in structure-of-arrays form: the arithmetic (two divisions per point) then runs
    // over plain f64 arrays, which the compiler vectorises; only the compaction is scalar.
    const BLOCK: usize = 128;
    let (mut xb, mut yb, mut zb) = ([0.0f64; BLOCK], [0.0f64; BLOCK], [0.0f64; BLOCK]);
    let mut cb = [0.0f64; BLOCK];
    let mut base = 0usize;
    for chunk in points.chunks(STRIDE * BLOCK) {
        let m = chunk.len() / STRIDE;
        for (j, p) in chunk.chunks_exact(STRIDE).enumerate() {
            xb[j] = p[0].f64();
            yb[j] = p[1].f64();
            zb[j] = p[2].f64();
        }
        // Everything per point except the compaction, with no branch: the pixel as an exact f64
        // (row·W + col < 2³² ≪ 2⁵³), or −1 for a dropped point.
        let (mut nf, mut bh, mut os) = (0u32, 0u32, 0u32);
        for (((x, y), z), c) in xb[..m].iter().zip(yb[..m].iter()).zip(zb[..m].iter_mut()).zip(cb[..m].iter_mut()) {
            let (px, py, pz) = (*x, *y, *z);
            let xc = t[0] * px + t[1] * py + t[2] * pz + t[3];
            let yc = t[4] * px + t[5] * py + t[6] * pz + t[7];
            let zc = t[8] * px + t[9] * py + t[10] * pz + t[11];
            let col = round(fx * xc / zc + cx);
            let row = round(fy * yc / zc + cy);
            let finite = xc.is_finite() & yc.is_finite() & zc.is_finite();
            let front = zc > min_depth;
            // Compared as f64 before any integer cast, so huge or NaN coordinates can't wrap into the image.
            let inside = (col >= 0.0) & (col < w) & (row >= 0.0) & (row < h);
            nf += !finite as u32;
            bh += (finite & !front) as u32;
            os += (finite & front & !inside) as u32;
            *z = zc;
            *c = if finite & front & inside { row * w + col } else { -1.0 };
        }
        nonfinite += nf as usize;
        behind += bh as usize;
        outside += os as usize;
        for j in 0..m {
            let q = cb[j];
            // Always write slot k; advance only for a kept point (branch-free compaction).
            pix[k] = q as u32;
            zs[k] = zb[j];
            src[k] = (base + j) as u32;
            k += (q >= 0.0) as usize;
        }
        base += m;
    }
    ProjectionStats { n_points: n, n_nonfinite: nonfinite, n_behind: behind, n_outside: outside, n_in_image: k, n_pixels: 0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ID: [f64; 16] = [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0];

    fn cam(w: usize, h: usize) -> Camera {
        Camera { fx: 10.0, fy: 10.0, cx: w as f64 / 2.0, cy: h as f64 / 2.0, width: w, height: h }
    }

    fn run(points: &[f64], stride: usize, c: &Camera, r: Rounding) -> (Vec<f32>, Vec<i64>, ProjectionStats) {
        let n = c.pixels();
        let (mut d, mut idx) = (vec![7.0f32; n], vec![7i64; n]);
        let mut scratch = ProjectionScratch::default();
        let s =
            project_points(points, stride, &ID, c, r, 0.0, &mut scratch, ProjectionOut { depth: &mut d, index: Some(&mut idx) }).unwrap();
        (d, idx, s)
    }

    #[test]
    fn nearest_point_wins_and_ties_go_to_lowest_index() {
        let c = cam(4, 4);
        // All on the optical axis: u = cx = 2 → pixel (2, 2).
        let pts = [0.0, 0.0, 5.0, 0.0, 0.0, 3.0, 0.0, 0.0, 3.0, 0.0, 0.0, 4.0];
        let (d, idx, s) = run(&pts, 3, &c, Rounding::Nearest);
        assert_eq!(d[2 * 4 + 2], 3.0);
        assert_eq!(idx[2 * 4 + 2], 1);
        assert_eq!(s.n_in_image, 4);
        assert_eq!(s.n_pixels, 1);
        assert_eq!(d.iter().filter(|&&v| v != 0.0).count(), 1);
        assert_eq!(idx.iter().filter(|&&v| v >= 0).count(), 1);
    }

    #[test]
    fn rounding_conventions_at_half_pixels() {
        let c = Camera { fx: 1.0, fy: 1.0, cx: 0.0, cy: 0.0, width: 8, height: 8 };
        // u = v = 2.5 exactly (X = Z·2.5).
        let pts = [2.5, 2.5, 1.0];
        let at = |d: &[f32]| d.iter().position(|&v| v != 0.0).map(|p| (p / 8, p % 8));
        assert_eq!(at(&run(&pts, 3, &c, Rounding::Nearest).0), Some((3, 3)));
        assert_eq!(at(&run(&pts, 3, &c, Rounding::Floor).0), Some((2, 2)));
        // round-half-even(2.5) = 2, minus 1.
        assert_eq!(at(&run(&pts, 3, &c, Rounding::Kitti).0), Some((1, 1)));
        let pts = [3.5, 3.5, 1.0];
        assert_eq!(at(&run(&pts, 3, &c, Rounding::Kitti).0), Some((3, 3)));
    }

    #[test]
    fn drops_are_counted() {
        let c = cam(4, 4);
        let pts = [f64::NAN, 0.0, 1.0, 9.0, 0.0, f64::INFINITY, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 100.0, 0.0, 1.0, 0.0, 0.0, 2.0, 7.0];
        // stride 3 needs a multiple of 3: drop the trailing 7.0 and use the first 18 values.
        let (_, _, s) = run(&pts[..18], 3, &c, Rounding::Nearest);
        assert_eq!(s, ProjectionStats { n_points: 6, n_nonfinite: 2, n_behind: 2, n_outside: 1, n_in_image: 1, n_pixels: 1 });
    }

    #[test]
    fn stride_four_ignores_reflectance() {
        let c = cam(4, 4);
        let (d3, ..) = run(&[0.0, 0.0, 2.0], 3, &c, Rounding::Nearest);
        let (d4, ..) = run(&[0.0, 0.0, 2.0, f64::NAN], 4, &c, Rounding::Nearest);
        assert_eq!(d3, d4);
    }

    #[test]
    fn bad_arguments_are_errors() {
        let n = 16;
        let mut d = vec![0.0f32; n];
        let mut scratch = ProjectionScratch::default();
        let mut go = |t: &[f64; 16], c: &Camera, md: f64| {
            project_points(&[0.0f64, 0.0, 1.0], 3, t, c, Rounding::Nearest, md, &mut scratch, ProjectionOut { depth: &mut d, index: None })
        };
        let mut singular = ID;
        singular[10] = 0.0;
        assert!(go(&singular, &cam(4, 4), 0.0).is_err());
        let mut nan = ID;
        nan[3] = f64::NAN;
        assert!(go(&nan, &cam(4, 4), 0.0).is_err());
        let mut proj = ID;
        proj[14] = 1.0;
        assert!(go(&proj, &cam(4, 4), 0.0).is_err());
        assert!(go(&ID, &cam(0, 4), 0.0).is_err());
        assert!(go(&ID, &cam(4, 4), -1.0).is_err());
        assert!(go(&ID, &cam(4, 4), 0.0).is_ok());
        assert!(go(&ID, &cam(5, 4), 0.0).is_err()); // buffers of the wrong size
    }

    #[test]
    fn reused_scratch_gives_the_same_result_as_a_fresh_one() {
        let mut seed = 3u64;
        let mut next = move || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut shared = ProjectionScratch::default();
        for case in 0..40 {
            let c = cam(3 + case % 7, 2 + case % 5);
            let n = (next() * 300.0) as usize;
            let pts: Vec<f64> = (0..n * 3).map(|k| if k % 3 == 2 { next() * 6.0 - 1.0 } else { next() * 2.0 - 1.0 }).collect();
            let np = c.pixels();
            let (mut d1, mut i1, mut d2, mut i2) = (vec![0.0f32; np], vec![0i64; np], vec![0.0f32; np], vec![0i64; np]);
            let s1 = project_points(
                &pts,
                3,
                &ID,
                &c,
                Rounding::Nearest,
                0.0,
                &mut shared,
                ProjectionOut { depth: &mut d1, index: Some(&mut i1) },
            )
            .unwrap();
            let mut fresh = ProjectionScratch::default();
            let s2 = project_points(
                &pts,
                3,
                &ID,
                &c,
                Rounding::Nearest,
                0.0,
                &mut fresh,
                ProjectionOut { depth: &mut d2, index: Some(&mut i2) },
            )
            .unwrap();
            assert_eq!((d1, i1, s1), (d2, i2, s2));
        }
    }

    #[test]
    fn fast_rounding_equals_the_library_functions() {
        let mut vals = vec![
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.5,
            2.5,
            -1.5,
            -2.5,
            0.49999999999999994,
            -0.49999999999999994,
            4503599627370495.5,
            4503599627370496.0,
            -4503599627370495.5,
            1e300,
            -1e300,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MIN_POSITIVE,
            -f64::MIN_POSITIVE,
        ];
        let mut seed = 1u64;
        for _ in 0..100_000 {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let bits = seed >> 1;
            let scale = [1.0, 1e3, 1e6, 1e15, 1e17][(seed % 5) as usize];
            let v = ((bits >> 11) as f64 / (1u64 << 52) as f64 - 1.0) * scale;
            vals.extend([v, (v * 2.0).round() / 2.0]);
        }
        for v in vals {
            assert_eq!(round_half_even(v).to_bits() & !(1 << 63), v.round_ties_even().to_bits() & !(1 << 63), "{v}");
            assert_eq!(round_half_even(v), v.round_ties_even(), "{v}");
            assert_eq!(floor_exact(v), v.floor(), "{v}");
        }
        assert!(round_half_even(f64::NAN).is_nan() && floor_exact(f64::NAN).is_nan());
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx2_and_portable_first_pass_agree_bit_for_bit() {
        let Some(avx2) = Avx2::detect() else {
            return;
        };
        let mut seed = 17u64;
        let mut next = move || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let specials = [f64::NAN, f64::INFINITY, -f64::INFINITY, 0.0, -0.0, 0.5, 1e300, -1e-300];
        let c = Camera { fx: 37.3, fy: 41.9, cx: 20.25, cy: 11.5, width: 41, height: 23 };
        let t = [0.36, -0.48, 0.8, 0.1, 0.8, 0.6, 0.0, -0.2, -0.48, 0.64, 0.6, 0.3, 0.0, 0.0, 0.0, 1.0];
        for case in 0..60 {
            let n = 1 + (next() * 700.0) as usize;
            let pts: Vec<f64> = (0..n * 4)
                .map(|_| {
                    if next() < 0.03 {
                        specials[(next() * 8.0) as usize % 8]
                    } else {
                        (next() * 8.0 - 4.0) * if case % 2 == 0 { 1.0 } else { 3.0 }
                    }
                })
                .collect();
            for rounding in [Rounding::Nearest, Rounding::Floor, Rounding::Kitti] {
                for stride in [3usize, 4] {
                    let pts = &pts[..(pts.len() / stride) * stride];
                    let (mut a, mut b) = (ProjectionScratch::default(), ProjectionScratch::default());
                    let sa = classify_dispatch(pts, stride, &t, &c, rounding, 0.25, &mut a, Some(avx2));
                    let sb = classify_dispatch(pts, stride, &t, &c, rounding, 0.25, &mut b, None);
                    assert_eq!(sa, sb);
                    let k = sa.n_in_image;
                    assert_eq!(a.pix[..k], b.pix[..k]);
                    assert_eq!(a.src[..k], b.src[..k]);
                    assert!(a.z[..k].iter().zip(&b.z[..k]).all(|(x, y)| x.to_bits() == y.to_bits()));
                }
            }
        }
    }

    #[test]
    fn capacity_bytes_counts_what_a_call_leaves_behind() {
        let mut s = ProjectionScratch::default();
        assert_eq!(s.capacity_bytes(), 0);
        let c = cam(40, 30);
        let pts: Vec<f64> = (0..1000 * 3).map(|k| if k % 3 == 2 { 2.0 } else { (k % 7) as f64 * 0.1 }).collect();
        let (mut d, mut i) = (vec![0.0f32; c.pixels()], vec![0i64; c.pixels()]);
        project_points(&pts, 3, &ID, &c, Rounding::Nearest, 0.0, &mut s, ProjectionOut { depth: &mut d, index: Some(&mut i) }).unwrap();
        // pix + src (u32) and z (f64) for every point.
        assert!(s.capacity_bytes() >= 16 * 1000, "{}", s.capacity_bytes());
    }

    #[test]
    fn empty_cloud_gives_zero_depth() {
        let (d, idx, s) = run(&[], 3, &cam(3, 2), Rounding::Floor);
        assert!(d.iter().all(|&v| v == 0.0));
        assert!(idx.iter().all(|&v| v == -1));
        assert_eq!(s.n_points, 0);
    }
}
