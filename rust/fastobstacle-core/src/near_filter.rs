//! Where the real samples are: the thesis's "keep a dense value only near a LiDAR sample" filter
//! (SPEC §5 (c)) and the nearest-sample fill, both O(rows·cols) whatever the radius.
//!
//! Both start from the same row pass: for every pixel the column distance to the nearest sample in its
//! own row. Then
//! - square (Chebyshev) neighbourhood: a pixel is near if some row within `radius` has a sample within
//!   `radius` columns — a second 1-D distance pass down each column;
//! - disc (Euclidean, `dr² + dc² ≤ radius²`) neighbourhood and the nearest-sample fill: the exact squared
//!   Euclidean distance transform of Felzenszwalb & Huttenlocher (lower envelope of parabolas per column),
//!   in integers except for the envelope's breakpoints.
//!
//! Results are exact: equal to a binary dilation of the sample mask with the `(2r+1)²` square or the disc
//! `{dr² + dc² ≤ r²}` as structuring element.

use crate::error::{check_len, Error, Result};

/// Neighbourhood of [`near_samples_mask`] and [`keep_near_samples`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shape {
    /// `max(|dr|, |dc|) ≤ radius`.
    Square,
    /// `dr² + dc² ≤ radius²`.
    Disc,
}

/// Largest radius accepted; far beyond any image, small enough that `radius²` can't overflow.
pub const MAX_RADIUS: usize = 1 << 20;

const FAR: u32 = u32::MAX;

/// Row pass: `dist[r·cols + c]` = column distance to the nearest sample in row `r` (FAR if none), and, if
/// `nearest` is given, that sample's column (the left one when two are equally far).
fn row_distances(mask: &[u8], rows: usize, cols: usize, dist: &mut [u32], mut nearest: Option<&mut [u32]>) {
    for r in 0..rows {
        let m = &mask[r * cols..(r + 1) * cols];
        let d = &mut dist[r * cols..(r + 1) * cols];
        // Left to right: distance to the last sample at or before c.
        let mut last: Option<usize> = None;
        for c in 0..cols {
            if m[c] != 0 {
                last = Some(c);
            }
            d[c] = last.map_or(FAR, |l| (c - l) as u32);
        }
        let mut nc = nearest.as_deref_mut().map(|n| &mut n[r * cols..(r + 1) * cols]);
        if let Some(n) = nc.as_deref_mut() {
            for c in 0..cols {
                n[c] = if d[c] == FAR { FAR } else { c as u32 - d[c] };
            }
        }
        // Right to left: a sample after c replaces only if strictly closer, so ties keep the left sample.
        let mut next: Option<usize> = None;
        for c in (0..cols).rev() {
            if m[c] != 0 {
                next = Some(c);
            }
            if let Some(nx) = next {
                let dd = (nx - c) as u32;
                if dd < d[c] {
                    d[c] = dd;
                    if let Some(n) = nc.as_deref_mut() {
                        n[c] = nx as u32;
                    }
                }
            }
        }
    }
}

/// One column of the squared Euclidean distance transform: `f[i]` = squared distance already known at
/// row `i` (None = no sample in reach). Writes `d[i] = min_j (i − j)² + f[j]` and the minimising `j`
/// (the smaller `j` on ties) into `arg`. Returns false if no row holds a sample.
struct Envelope {
    v: Vec<usize>,
    z: Vec<f64>,
}

impl Envelope {
    fn new(n: usize) -> Self {
        Envelope { v: Vec::with_capacity(n), z: Vec::with_capacity(n + 1) }
    }

    fn run(&mut self, f: &[Option<u64>], d: &mut [u64], arg: &mut [usize]) -> bool {
        let (v, z) = (&mut self.v, &mut self.z);
        v.clear();
        z.clear();
        let key = |q: usize, fq: u64| fq as f64 + (q as f64) * (q as f64);
        for (q, fq) in f.iter().enumerate() {
            let Some(fq) = *fq else { continue };
            let mut s;
            loop {
                match v.last() {
                    None => {
                        s = f64::NEG_INFINITY;
                        break;
                    }
                    Some(&p) => {
                        let fp = f[p].expect("envelope sites hold samples");
                        // Where the parabolas of p and q cross. Integers up to ~2⁴⁰ are exact in f64, and a
                        // crossing differs from an integer row by at least 1/(2·rows), far above rounding.
                        s = (key(q, fq) - key(p, fp)) / (2.0 * (q as f64 - p as f64));
                        if s <= *z.last().expect("z has one entry per site") {
                            v.pop();
                            z.pop();
                        } else {
                            break;
                        }
                    }
                }
            }
            v.push(q);
            z.push(s);
        }
        if v.is_empty() {
            return false;
        }
        let mut k = 0;
        for i in 0..f.len() {
            while k + 1 < v.len() && z[k + 1] < i as f64 {
                k += 1;
            }
            let j = v[k];
            let dr = i.abs_diff(j) as u64;
            d[i] = dr * dr + f[j].expect("envelope sites hold samples");
            arg[i] = j;
        }
        true
    }
}

fn check(name: &'static str, len: usize, rows: usize, cols: usize) -> Result<()> {
    check_len(name, len, rows, cols)
}

/// `out[p] = 1` where a sample (non-zero `mask`) lies within `radius` of pixel `p` in the given shape, else 0.
pub fn near_samples_mask(mask: &[u8], rows: usize, cols: usize, radius: usize, shape: Shape, out: &mut [u8]) -> Result<()> {
    check("sample_mask", mask.len(), rows, cols)?;
    check("out", out.len(), rows, cols)?;
    if radius > MAX_RADIUS {
        return Err(Error::invalid("radius", format!("must be ≤ {MAX_RADIUS}, got {radius}")));
    }
    if rows == 0 || cols == 0 {
        return Ok(());
    }
    let mut dist = vec![0u32; rows * cols];
    row_distances(mask, rows, cols, &mut dist, None);
    let r32 = radius as u32;
    match shape {
        Shape::Square => {
            // Rows whose pixel has a sample within `radius` columns; then the same 1-D distance down the
            // columns, top-down and bottom-up, one row at a time so memory is read in order.
            let mut up = vec![FAR; cols];
            for (r, o) in out.chunks_exact_mut(cols).enumerate() {
                let d = &dist[r * cols..(r + 1) * cols];
                for c in 0..cols {
                    if d[c] <= r32 {
                        up[c] = r as u32;
                    }
                    o[c] = (up[c] != FAR && r as u32 - up[c] <= r32) as u8;
                }
            }
            let mut down = vec![FAR; cols];
            for r in (0..rows).rev() {
                let d = &dist[r * cols..(r + 1) * cols];
                let o = &mut out[r * cols..(r + 1) * cols];
                for c in 0..cols {
                    if d[c] <= r32 {
                        down[c] = r as u32;
                    }
                    if down[c] != FAR && down[c] - r as u32 <= r32 {
                        o[c] = 1;
                    }
                }
            }
        }
        Shape::Disc => {
            let r2 = (radius as u64) * (radius as u64);
            let mut env = Envelope::new(rows);
            let mut f = vec![None; rows];
            let mut d = vec![0u64; rows];
            let mut arg = vec![0usize; rows];
            for c in 0..cols {
                for r in 0..rows {
                    let h = dist[r * cols + c];
                    // Beyond `radius` columns a row can't reach any pixel of the disc; leaving it out keeps
                    // the envelope short.
                    f[r] = (h <= r32).then(|| (h as u64) * (h as u64));
                }
                if env.run(&f, &mut d, &mut arg) {
                    for r in 0..rows {
                        out[r * cols + c] = (d[r] <= r2) as u8;
                    }
                } else {
                    for r in 0..rows {
                        out[r * cols + c] = 0;
                    }
                }
            }
        }
    }
    Ok(())
}

/// The thesis filter: `out[p] = dense[p]` where a sample lies within `radius` (see [`near_samples_mask`]),
/// else `fill`.
#[allow(clippy::too_many_arguments)]
pub fn keep_near_samples<T: Copy>(
    dense: &[T],
    mask: &[u8],
    rows: usize,
    cols: usize,
    radius: usize,
    shape: Shape,
    fill: T,
    out: &mut [T],
) -> Result<()> {
    check("dense", dense.len(), rows, cols)?;
    check("sample_mask", mask.len(), rows, cols)?;
    check("out", out.len(), rows, cols)?;
    let mut near = vec![0u8; rows * cols];
    near_samples_mask(mask, rows, cols, radius, shape, &mut near)?;
    for ((o, &v), &n) in out.iter_mut().zip(dense).zip(&near) {
        *o = if n != 0 { v } else { fill };
    }
    Ok(())
}

/// Nearest-sample fill: every pixel gets the value of a sample (non-zero `mask`) at the smallest Euclidean
/// distance; samples keep their own value. Among equally near samples the one in the lowest row wins, then
/// the lowest column. With no sample at all, `out` is set to `empty`. Returns whether any sample exists.
pub fn nearest_sample_fill<T: Copy>(values: &[T], mask: &[u8], rows: usize, cols: usize, empty: T, out: &mut [T]) -> Result<bool> {
    check("sparse", values.len(), rows, cols)?;
    check("sample_mask", mask.len(), rows, cols)?;
    check("out", out.len(), rows, cols)?;
    if rows == 0 || cols == 0 {
        return Ok(false);
    }
    let n = rows * cols;
    let (mut dist, mut col_of) = (vec![0u32; n], vec![0u32; n]);
    row_distances(mask, rows, cols, &mut dist, Some(&mut col_of));
    let mut env = Envelope::new(rows);
    let mut f = vec![None; rows];
    let mut d = vec![0u64; rows];
    let mut arg = vec![0usize; rows];
    let mut any = false;
    for c in 0..cols {
        for r in 0..rows {
            let h = dist[r * cols + c];
            f[r] = (h != FAR).then(|| (h as u64) * (h as u64));
        }
        if !env.run(&f, &mut d, &mut arg) {
            for r in 0..rows {
                out[r * cols + c] = empty;
            }
            continue;
        }
        any = true;
        for r in 0..rows {
            let sr = arg[r];
            let sc = col_of[sr * cols + c] as usize;
            out[r * cols + c] = values[sr * cols + sc];
        }
    }
    Ok(any)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Brute-force dilation, the definition itself.
    fn brute(mask: &[u8], rows: usize, cols: usize, radius: usize, shape: Shape) -> Vec<u8> {
        let r = radius as i64;
        let mut out = vec![0u8; rows * cols];
        for i in 0..rows as i64 {
            for j in 0..cols as i64 {
                'find: for di in -r..=r {
                    for dj in -r..=r {
                        let inside = match shape {
                            Shape::Square => true,
                            Shape::Disc => di * di + dj * dj <= r * r,
                        };
                        let (a, b) = (i + di, j + dj);
                        if inside && a >= 0 && b >= 0 && a < rows as i64 && b < cols as i64 && mask[(a * cols as i64 + b) as usize] != 0 {
                            out[(i * cols as i64 + j) as usize] = 1;
                            break 'find;
                        }
                    }
                }
            }
        }
        out
    }

    /// A small deterministic generator so the tests need no extra crate.
    fn lcg(seed: &mut u64) -> u64 {
        *seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        *seed >> 33
    }

    #[test]
    fn masks_equal_brute_force() {
        let mut seed = 7u64;
        for case in 0..300 {
            let rows = 1 + (lcg(&mut seed) % 23) as usize;
            let cols = 1 + (lcg(&mut seed) % 29) as usize;
            let density = 1 + lcg(&mut seed) % 30;
            let mask: Vec<u8> = (0..rows * cols).map(|_| (lcg(&mut seed) % 100 < density) as u8).collect();
            let radius = (lcg(&mut seed) % 8) as usize;
            for shape in [Shape::Square, Shape::Disc] {
                let mut out = vec![9u8; rows * cols];
                near_samples_mask(&mask, rows, cols, radius, shape, &mut out).unwrap();
                assert_eq!(out, brute(&mask, rows, cols, radius, shape), "case {case} {shape:?} r={radius} {rows}x{cols}");
            }
        }
    }

    #[test]
    fn nearest_fill_picks_a_nearest_sample() {
        let mut seed = 11u64;
        for _ in 0..200 {
            let rows = 1 + (lcg(&mut seed) % 17) as usize;
            let cols = 1 + (lcg(&mut seed) % 19) as usize;
            let mask: Vec<u8> = (0..rows * cols).map(|_| (lcg(&mut seed) % 10 == 0) as u8).collect();
            // Distinct values so the chosen sample can be identified.
            let values: Vec<u32> = (0..(rows * cols) as u32).collect();
            let mut out = vec![0u32; rows * cols];
            let any = nearest_sample_fill(&values, &mask, rows, cols, u32::MAX, &mut out).unwrap();
            assert_eq!(any, mask.iter().any(|&m| m != 0));
            for p in 0..rows * cols {
                if !any {
                    assert_eq!(out[p], u32::MAX);
                    continue;
                }
                let (r, c) = ((p / cols) as i64, (p % cols) as i64);
                let d2 = |q: usize| {
                    let (a, b) = ((q / cols) as i64, (q % cols) as i64);
                    (a - r) * (a - r) + (b - c) * (b - c)
                };
                let best = (0..rows * cols).filter(|&q| mask[q] != 0).map(d2).min().unwrap();
                let q = out[p] as usize;
                assert!(mask[q] != 0);
                assert_eq!(d2(q), best);
            }
        }
    }

    #[test]
    fn keep_near_samples_writes_fill() {
        let mask = [1u8, 0, 0, 0, 0];
        let dense = [1.0f32, 2.0, 3.0, 4.0, 5.0];
        let mut out = [0.0f32; 5];
        keep_near_samples(&dense, &mask, 1, 5, 2, Shape::Square, -1.0, &mut out).unwrap();
        assert_eq!(out, [1.0, 2.0, 3.0, -1.0, -1.0]);
        assert!(keep_near_samples(&dense, &mask, 1, 4, 2, Shape::Square, -1.0, &mut out[..4]).is_err());
        assert!(near_samples_mask(&mask, 1, 5, MAX_RADIUS + 1, Shape::Disc, &mut [0u8; 5]).is_err());
    }
}
