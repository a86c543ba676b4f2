//! Where the real samples are: the thesis's "keep a dense value only near a LiDAR sample" filter
//! (SPEC §5 (c)) and the nearest-sample fill, all O(rows·cols) whatever the radius, all exact.
//!
//! - Square (Chebyshev) neighbourhood: per-row prefix counts say whether a row has a sample within
//!   `radius` columns; a sliding column sum over `2·radius + 1` rows finishes the dilation. Every loop
//!   runs along rows over plain integer arrays, which the compiler vectorises.
//! - Disc (`dr² + dc² ≤ radius²`), small radius: the disc is the union of `2·radius + 1` horizontal
//!   spans, so a pixel is near if one of those rows has a sample within that row's span half-width —
//!   again a prefix-count difference per span.
//! - Disc, large radius, and the nearest-sample fill: the exact squared Euclidean distance transform of
//!   Felzenszwalb & Huttenlocher — a vertical pass (nearest sample row in each column), then per row the
//!   lower envelope of parabolas over the columns, all in integers.
//!
//! The masks equal a binary dilation of the sample mask with the `(2r+1)²` square or the disc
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

/// Disc radii up to this use the span union ((2r+1) prefix differences per pixel); larger ones the
/// distance transform (a constant ~10 operations per pixel).
const SPAN_MAX_RADIUS: usize = 12;

const FAR: u32 = u32::MAX;
const NONE: u64 = u64::MAX;

/// Per-row prefix counts with `pad` entries of clamping on both sides:
/// `q[j] = #samples in columns < j − pad` (clamped to `[0, cols]`), `j ∈ 0..cols + 2·pad + 1`. Then the
/// samples in columns `[c − h, c + h]` (h ≤ pad) number `q[c + h + 1 + pad] − q[c − h + pad]`.
fn padded_prefix(m: &[u8], pad: usize, q: &mut [u32]) {
    let cols = m.len();
    debug_assert_eq!(q.len(), cols + 2 * pad + 1);
    q[..=pad].fill(0);
    let mut acc = 0u32;
    for (c, &v) in m.iter().enumerate() {
        acc += (v != 0) as u32;
        q[pad + c + 1] = acc;
    }
    q[pad + cols + 1..].fill(acc);
}

/// Square dilation: `out[p] = 1` iff a sample lies within Chebyshev distance `r`.
fn square_mask(mask: &[u8], rows: usize, cols: usize, r: usize, out: &mut [u8]) {
    // Pass 1: row_near[row][c] = a sample in this row within r columns.
    let mut row_near = vec![0u8; rows * cols];
    let mut q = vec![0u32; cols + 2 * r + 1];
    for (m, rn) in mask.chunks_exact(cols).zip(row_near.chunks_exact_mut(cols)) {
        padded_prefix(m, r, &mut q);
        let (hi, lo) = (&q[2 * r + 1..2 * r + 1 + cols], &q[..cols]);
        for ((o, &a), &b) in rn.iter_mut().zip(hi).zip(lo) {
            *o = (a != b) as u8;
        }
    }
    // Pass 2: a sliding sum down the columns over rows [row − r, row + r].
    let mut sum = vec![0u32; cols];
    let add = |sum: &mut [u32], row: &[u8]| sum.iter_mut().zip(row).for_each(|(s, &v)| *s += v as u32);
    let sub = |sum: &mut [u32], row: &[u8]| sum.iter_mut().zip(row).for_each(|(s, &v)| *s -= v as u32);
    for row in 0..rows.min(r) {
        add(&mut sum, &row_near[row * cols..(row + 1) * cols]);
    }
    for row in 0..rows {
        if row + r < rows {
            add(&mut sum, &row_near[(row + r) * cols..(row + r + 1) * cols]);
        }
        if row > r {
            sub(&mut sum, &row_near[(row - r - 1) * cols..(row - r) * cols]);
        }
        for (o, &s) in out[row * cols..(row + 1) * cols].iter_mut().zip(&sum) {
            *o = (s != 0) as u8;
        }
    }
}

/// The largest `h` with `h² ≤ n` (exact integer square root).
fn isqrt(n: u64) -> u64 {
    let mut h = (n as f64).sqrt() as u64;
    while h * h > n {
        h -= 1;
    }
    while (h + 1) * (h + 1) <= n {
        h += 1;
    }
    h
}

/// Disc dilation as a union of horizontal spans: row offset `dr` contributes half-width `⌊√(r² − dr²)⌋`.
fn disc_mask_spans(mask: &[u8], rows: usize, cols: usize, r: usize, out: &mut [u8]) {
    let w = cols + 2 * r + 1;
    let mut q = vec![0u32; rows * w];
    for (m, qq) in mask.chunks_exact(cols).zip(q.chunks_exact_mut(w)) {
        padded_prefix(m, r, qq);
    }
    let r2 = (r * r) as u64;
    let half: Vec<usize> = (0..=r).map(|dr| isqrt(r2 - (dr * dr) as u64) as usize).collect();
    for row in 0..rows {
        let o = &mut out[row * cols..(row + 1) * cols];
        o.fill(0);
        let lo_row = row.saturating_sub(r);
        let hi_row = (row + r).min(rows - 1);
        for src in lo_row..=hi_row {
            let h = half[src.abs_diff(row)];
            let qq = &q[src * w..(src + 1) * w];
            let (hi, lo) = (&qq[h + 1 + r..h + 1 + r + cols], &qq[r - h..r - h + cols]);
            for ((o, &a), &b) in o.iter_mut().zip(hi).zip(lo) {
                *o |= (a != b) as u8;
            }
        }
    }
}

/// Vertical pass: `near_row[r·cols + c]` = the row of the sample nearest to `(r, c)` in column `c` (the
/// upper one on ties), FAR if the column has none. Row sweeps, so memory is read in order, and selects
/// instead of branches, so the sweeps vectorise: "no sample yet" is a row index far outside the image.
fn vertical_nearest(mask: &[u8], rows: usize, cols: usize, near_row: &mut [u32]) {
    // Sides are ≤ MAX_EDT_SIDE = 2²⁰, so ±2²⁴ is beyond any real distance and i32 differences can't overflow.
    const ABSENT: i32 = 1 << 24;
    let mut last = vec![-ABSENT; cols];
    let mut up = vec![0i32; rows * cols];
    for r in 0..rows {
        let m = &mask[r * cols..(r + 1) * cols];
        let o = &mut up[r * cols..(r + 1) * cols];
        for ((l, &v), o) in last.iter_mut().zip(m).zip(o.iter_mut()) {
            *l = if v != 0 { r as i32 } else { *l };
            *o = *l;
        }
    }
    let mut next = vec![ABSENT + rows as i32; cols];
    for r in (0..rows).rev() {
        let ri = r as i32;
        let m = &mask[r * cols..(r + 1) * cols];
        let u = &up[r * cols..(r + 1) * cols];
        let o = &mut near_row[r * cols..(r + 1) * cols];
        for (((n, &v), &a), o) in next.iter_mut().zip(m).zip(u).zip(o.iter_mut()) {
            *n = if v != 0 { ri } else { *n };
            // The sample below wins only if strictly nearer; neither near means the column is empty.
            let best = if *n - ri < ri - a { *n } else { a };
            let none = (ri - a >= ABSENT) & (*n - ri >= ABSENT);
            *o = if none { FAR } else { best as u32 };
        }
    }
}

/// Lower envelope of the parabolas `(i − j)² + f[j]` over the sites `j` with `f[j] != NONE`
/// (Felzenszwalb & Huttenlocher). Writes `d[i] = min_j (i − j)² + f[j]` and the minimising `j` (the
/// smallest on ties) into `arg`. Returns false if there is no site.
///
/// The breakpoints are kept as fractions `num / den` (den > 0) and compared by cross-multiplication, so
/// the whole transform is integer arithmetic: exact, and free of the division in the textbook version's
/// inner loop. With sides ≤ [`MAX_EDT_SIDE`] every product stays below 2⁶³.
struct Envelope {
    v: Vec<usize>,
    key: Vec<i64>,
    num: Vec<i64>,
    den: Vec<i64>,
}

/// Largest image side the distance transform accepts (see [`Envelope`]).
pub const MAX_EDT_SIDE: usize = 1 << 20;

impl Envelope {
    fn new(n: usize) -> Self {
        Envelope { v: vec![0; n], key: vec![0; n], num: vec![0; n], den: vec![0; n] }
    }

    fn run(&mut self, f: &[u64], d: &mut [u64], arg: &mut [u32]) -> bool {
        let n = f.len();
        for a in [&mut self.key, &mut self.num, &mut self.den] {
            a.resize(n.max(a.len()), 0);
        }
        self.v.resize(n.max(self.v.len()), 0);
        // A stack of `len` parabolas in fixed arrays (no Vec push/pop in the hot loop), with each site's
        // key f[j] + j² cached next to it.
        let (v, key, num, den) = (&mut self.v[..n], &mut self.key[..n], &mut self.num[..n], &mut self.den[..n]);
        let mut len = 0usize;
        for (q, &fq) in f.iter().enumerate() {
            if fq == NONE {
                continue;
            }
            let kq = fq as i64 + (q * q) as i64;
            // den = 0 stands for the first site's breakpoint, −∞.
            let (mut sn, mut sd) = (-1i64, 0i64);
            while len > 0 {
                let top = len - 1;
                // The parabolas of the top site p and q cross at (kq − kp) / (2(q − p)); if that is not
                // right of p's own breakpoint, p is nowhere lowest and leaves the envelope.
                sn = kq - key[top];
                sd = 2 * (q - v[top]) as i64;
                if den[top] != 0 && sn * den[top] <= num[top] * sd {
                    len = top;
                    (sn, sd) = (-1, 0);
                } else {
                    break;
                }
            }
            v[len] = q;
            key[len] = kq;
            num[len] = sn;
            den[len] = sd;
            len += 1;
        }
        if len == 0 {
            return false;
        }
        let mut k = 0;
        for i in 0..n {
            // Move to the next parabola once its breakpoint lies strictly left of i (ties stay on the lower j).
            while k + 1 < len && num[k + 1] < i as i64 * den[k + 1] {
                k += 1;
            }
            let j = v[k];
            let dc = i.abs_diff(j) as u64;
            d[i] = dc * dc + f[j];
            arg[i] = j as u32;
        }
        true
    }
}

fn check_edt_size(rows: usize, cols: usize) -> Result<()> {
    if rows > MAX_EDT_SIDE || cols > MAX_EDT_SIDE {
        return Err(Error::invalid("sample_mask", format!("sides up to {MAX_EDT_SIDE} pixels are supported, got {rows}×{cols}")));
    }
    Ok(())
}

/// One row's distance transform: squared distances and the nearest sample's column per pixel.
type RowResult<'a> = Option<(&'a [u64], &'a [u32])>;

/// The squared Euclidean distance transform, one row at a time: `per_row(row, Some((d, arg)), nr)` gets
/// the squared distance `d[c]` from `(row, c)` to its nearest sample, that sample's column `arg[c]`, and
/// `nr[arg[c]]` is its row (None instead if no sample is in reach). Vertical distances above `cap` count
/// as no sample (keeps envelopes short for the disc test).
fn edt_rows(mask: &[u8], rows: usize, cols: usize, cap: u64, mut per_row: impl FnMut(usize, RowResult<'_>, &[u32])) {
    let mut near_row = vec![0u32; rows * cols];
    vertical_nearest(mask, rows, cols, &mut near_row);
    let mut env = Envelope::new(cols);
    let (mut f, mut d, mut arg) = (vec![NONE; cols], vec![0u64; cols], vec![0u32; cols]);
    for r in 0..rows {
        let nr = &near_row[r * cols..(r + 1) * cols];
        for (fv, &n) in f.iter_mut().zip(nr) {
            *fv = if n == FAR {
                NONE
            } else {
                let dv = (n as u64).abs_diff(r as u64);
                if dv > cap {
                    NONE
                } else {
                    dv * dv
                }
            };
        }
        let found = env.run(&f, &mut d, &mut arg);
        per_row(r, found.then_some((&d[..], &arg[..])), nr);
    }
}

fn disc_mask_edt(mask: &[u8], rows: usize, cols: usize, r: usize, out: &mut [u8]) {
    let r2 = (r as u64) * (r as u64);
    edt_rows(mask, rows, cols, r as u64, |row, res, _| {
        let o = &mut out[row * cols..(row + 1) * cols];
        match res {
            Some((d, _)) => o.iter_mut().zip(d).for_each(|(o, &d)| *o = (d <= r2) as u8),
            None => o.fill(0),
        }
    });
}

fn check(name: &'static str, len: usize, rows: usize, cols: usize) -> Result<()> {
    check_len(name, len, rows, cols)
}

/// `out[p] = 1` where a sample (non-zero `mask`) lies within `radius` of pixel `p` in the given shape, else 0.
pub fn near_samples_mask(mask: &[u8], rows: usize, cols: usize, radius: usize, shape: Shape, out: &mut [u8]) -> Result<()> {
    near_samples_mask_with(mask, rows, cols, radius, shape, out, SPAN_MAX_RADIUS)
}

fn near_samples_mask_with(
    mask: &[u8],
    rows: usize,
    cols: usize,
    radius: usize,
    shape: Shape,
    out: &mut [u8],
    span_max: usize,
) -> Result<()> {
    check("sample_mask", mask.len(), rows, cols)?;
    check("out", out.len(), rows, cols)?;
    if radius > MAX_RADIUS {
        return Err(Error::invalid("radius", format!("must be ≤ {MAX_RADIUS}, got {radius}")));
    }
    if rows == 0 || cols == 0 {
        return Ok(());
    }
    // Beyond the image size a larger radius changes nothing; capping keeps the padded buffers small.
    let radius = radius.min(rows + cols);
    match shape {
        Shape::Square => square_mask(mask, rows, cols, radius, out),
        Shape::Disc if radius <= span_max => disc_mask_spans(mask, rows, cols, radius, out),
        Shape::Disc => {
            check_edt_size(rows, cols)?;
            disc_mask_edt(mask, rows, cols, radius, out)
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
/// distance; samples keep their own value. Among equally near samples the one in the lowest column wins,
/// then the lowest row. With no sample at all, `out` is set to `empty`. Returns whether any sample exists.
pub fn nearest_sample_fill<T: Copy>(values: &[T], mask: &[u8], rows: usize, cols: usize, empty: T, out: &mut [T]) -> Result<bool> {
    check("sparse", values.len(), rows, cols)?;
    check("sample_mask", mask.len(), rows, cols)?;
    check("out", out.len(), rows, cols)?;
    if rows == 0 || cols == 0 {
        return Ok(false);
    }
    check_edt_size(rows, cols)?;
    let mut any = false;
    edt_rows(mask, rows, cols, u64::MAX, |r, res, nr| {
        let o = &mut out[r * cols..(r + 1) * cols];
        match res {
            Some((_, arg)) => {
                any = true;
                for (o, &c) in o.iter_mut().zip(arg) {
                    let c = c as usize;
                    *o = values[nr[c] as usize * cols + c];
                }
            }
            None => o.fill(empty),
        }
    });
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
                let want = brute(&mask, rows, cols, radius, shape);
                let mut out = vec![9u8; rows * cols];
                near_samples_mask(&mask, rows, cols, radius, shape, &mut out).unwrap();
                assert_eq!(out, want, "case {case} {shape:?} r={radius} {rows}x{cols}");
                if shape == Shape::Disc {
                    // The distance-transform path, which large radii take, on the same small cases.
                    let mut out = vec![9u8; rows * cols];
                    near_samples_mask_with(&mask, rows, cols, radius, shape, &mut out, 0).unwrap();
                    assert_eq!(out, want, "EDT path, case {case} r={radius} {rows}x{cols}");
                }
            }
        }
    }

    #[test]
    #[allow(clippy::needless_range_loop)] // p is a pixel index used for its coordinates too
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
