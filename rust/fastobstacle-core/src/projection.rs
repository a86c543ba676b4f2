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

impl Rounding {
    #[inline(always)]
    fn apply(self, u: f64) -> f64 {
        match self {
            Rounding::Nearest => (u + 0.5).floor(),
            Rounding::Floor => u.floor(),
            Rounding::Kitti => u.round_ties_even() - 1.0,
        }
    }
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
        if self.width.checked_mul(self.height).is_none() || self.width > (1 << 30) || self.height > (1 << 30) {
            return Err(Error::invalid("camera", format!("{}×{} pixels is too large", self.width, self.height)));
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
    if !(det.abs() > 1e-12 * scale * scale * scale) {
        return Err(Error::invalid("T_cam_from_points", format!("is singular (det of the 3×3 block = {det:e})")));
    }
    Ok(())
}

/// Outputs of [`project_points`]. `zbuf` is scratch of `camera.pixels()` values; `depth` receives the
/// sparse depth (0 = no sample); `index`, if given, the winning point's index per pixel (−1 = none).
pub struct ProjectionOut<'a> {
    pub zbuf: &'a mut [f64],
    pub depth: &'a mut [f32],
    pub index: Option<&'a mut [i64]>,
}

/// Projects `points` (row-major, `stride` = 3 or 4 values per point, only the first three used) through
/// `transform` (row-major 4×4, camera ← points) into `camera`, keeping the nearest point per pixel.
pub fn project_points<T: Coord>(
    points: &[T],
    stride: usize,
    transform: &[f64; 16],
    camera: &Camera,
    rounding: Rounding,
    min_depth: f64,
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
    let ProjectionOut { zbuf, depth, index } = out;
    for (name, len) in [("zbuf", zbuf.len()), ("depth", depth.len())] {
        if len != npix {
            return Err(Error::shape(name, format!("{}×{} values", camera.height, camera.width), format!("{len} values")));
        }
    }
    if let Some(idx) = &index {
        if idx.len() != npix {
            return Err(Error::shape("index", format!("{}×{} values", camera.height, camera.width), format!("{} values", idx.len())));
        }
    }

    zbuf.fill(f64::INFINITY);
    let mut stats = ProjectionStats { n_points: points.len() / stride, ..Default::default() };
    match index {
        Some(idx) => {
            idx.fill(-1);
            scatter(points, stride, transform, camera, rounding, min_depth, zbuf, &mut stats, |p, i| idx[p] = i as i64);
        }
        None => scatter(points, stride, transform, camera, rounding, min_depth, zbuf, &mut stats, |_, _| {}),
    }

    let mut filled = 0usize;
    for (d, &z) in depth.iter_mut().zip(zbuf.iter()) {
        if z < f64::INFINITY {
            *d = z as f32;
            filled += 1;
        } else {
            *d = 0.0;
        }
    }
    stats.n_pixels = filled;
    Ok(stats)
}

/// The z-buffer loop. `won(pixel, point)` records a new winner; it is a no-op when no index is wanted,
/// and the closure is monomorphised away.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn scatter<T: Coord, F: FnMut(usize, usize)>(
    points: &[T],
    stride: usize,
    t: &[f64; 16],
    cam: &Camera,
    rounding: Rounding,
    min_depth: f64,
    zbuf: &mut [f64],
    stats: &mut ProjectionStats,
    mut won: F,
) {
    let (w, h) = (cam.width as f64, cam.height as f64);
    let width = cam.width;
    let (mut nonfinite, mut behind, mut outside, mut inside) = (0usize, 0usize, 0usize, 0usize);
    for (i, p) in points.chunks_exact(stride).enumerate() {
        let (x, y, z) = (p[0].f64(), p[1].f64(), p[2].f64());
        let xc = t[0] * x + t[1] * y + t[2] * z + t[3];
        let yc = t[4] * x + t[5] * y + t[6] * z + t[7];
        let zc = t[8] * x + t[9] * y + t[10] * z + t[11];
        if !(xc.is_finite() && yc.is_finite() && zc.is_finite()) {
            nonfinite += 1;
            continue;
        }
        if zc <= min_depth {
            behind += 1;
            continue;
        }
        let col = rounding.apply(cam.fx * xc / zc + cam.cx);
        let row = rounding.apply(cam.fy * yc / zc + cam.cy);
        // Compared as f64 before any integer cast, so huge or NaN coordinates can't wrap into the image.
        if !(col >= 0.0 && col < w && row >= 0.0 && row < h) {
            outside += 1;
            continue;
        }
        inside += 1;
        let pix = row as usize * width + col as usize;
        // Strictly nearer only: at equal depth the earlier (lower-index) point keeps the pixel.
        if zc < zbuf[pix] {
            zbuf[pix] = zc;
            won(pix, i);
        }
    }
    stats.n_nonfinite = nonfinite;
    stats.n_behind = behind;
    stats.n_outside = outside;
    stats.n_in_image = inside;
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
        let (mut z, mut d, mut idx) = (vec![0.0; n], vec![0.0f32; n], vec![0i64; n]);
        let s = project_points(points, stride, &ID, c, r, 0.0, ProjectionOut { zbuf: &mut z, depth: &mut d, index: Some(&mut idx) }).unwrap();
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
        let (mut z, mut d) = (vec![0.0; n], vec![0.0f32; n]);
        let mut go = |t: &[f64; 16], c: &Camera, md: f64| {
            project_points(&[0.0f64, 0.0, 1.0], 3, t, c, Rounding::Nearest, md, ProjectionOut { zbuf: &mut z, depth: &mut d, index: None })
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
    fn empty_cloud_gives_zero_depth() {
        let (d, idx, s) = run(&[], 3, &cam(3, 2), Rounding::Floor);
        assert!(d.iter().all(|&v| v == 0.0));
        assert!(idx.iter().all(|&v| v == -1));
        assert_eq!(s.n_points, 0);
    }
}
