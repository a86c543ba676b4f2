//! DBSCAN over the cells of an image grid, label-for-label equal to `sklearn.cluster.DBSCAN`.
//!
//! Each cell `(r, c)` with value `v` is the point `(r·sr, c·sc, v·sv)`. Because the first two features lie
//! on a lattice, the cells that can be within `eps` of a cell are a fixed window of `(dr, dc)` offsets; no
//! tree is needed. Every candidate pair is then tested with the same floating-point expression scikit-learn's
//! KD-tree uses (`Σ (a_k − b_k)² ≤ eps²`, summed in feature order), so boundary cases agree too.
//!
//! Labelling follows sklearn's `dbscan_inner`: scan cells in row-major order; every unlabelled core cell
//! starts the next cluster, which is grown completely before the scan goes on. A border cell therefore
//! belongs to the lowest-numbered cluster that has a core cell within `eps` of it; the result does not
//! depend on the order in which a cluster is grown.

use crate::error::{check_len, Error, Result};
use crate::value::{first_non_finite, GridValue};

/// Label of cells that belong to no cluster.
pub const NOISE: i32 = -1;

/// Parameters of [`dbscan_grid`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DbscanParams {
    /// Neighbourhood radius (inclusive), in feature units.
    pub eps: f64,
    /// Neighbours, the cell itself included, that make a cell a core cell.
    pub min_samples: usize,
    /// Multipliers of the row and column index in the feature vector.
    pub coord_scale: (f64, f64),
    /// Multiplier of the cell value in the feature vector.
    pub value_scale: f64,
}

impl DbscanParams {
    pub fn new(eps: f64, min_samples: usize) -> Self {
        DbscanParams { eps, min_samples, coord_scale: (1.0, 1.0), value_scale: 1.0 }
    }

    pub fn validate(&self) -> Result<()> {
        if !(self.eps.is_finite() && self.eps > 0.0) {
            return Err(Error::invalid("eps", format!("must be a finite number > 0, got {}", self.eps)));
        }
        if self.min_samples < 1 {
            return Err(Error::invalid("min_samples", format!("must be ≥ 1, got {}", self.min_samples)));
        }
        let (sr, sc) = self.coord_scale;
        if !(sr.is_finite() && sr > 0.0 && sc.is_finite() && sc > 0.0) {
            return Err(Error::invalid("coord_scale", format!("both entries must be finite and > 0, got ({sr}, {sc})")));
        }
        if !(self.value_scale.is_finite() && self.value_scale >= 0.0) {
            return Err(Error::invalid("value_scale", format!("must be finite and ≥ 0, got {}", self.value_scale)));
        }
        Ok(())
    }
}

/// The largest lattice offset along an axis of `len` cells that can hold a neighbour: `⌊eps / scale⌋ + 1`
/// (one more than the nominal reach, for the margin below), never more than `len − 1`. The ratio is
/// clamped in `f64` before the cast: `eps / scale` may be ≥ 2⁶⁴ (eps 1e20, or coord_scale 1e-19 to
/// cluster by value only), or even +inf, and `as usize` would saturate and the `+ 1` wrap to 0.
fn max_offset(ratio: f64, len: usize) -> isize {
    let last = len.saturating_sub(1);
    // Validation makes eps and the scale finite and > 0, so `ratio` is > 0 or +inf, never NaN.
    let reach = ratio.floor().min(last as f64) as usize;
    reach.saturating_add(1).min(last).min(isize::MAX as usize) as isize
}

/// The window of lattice offsets that may hold neighbours. Offsets are kept when their nominal spatial
/// distance is within eps plus a relative margin far above rounding error; the exact test decides.
fn offsets(rows: usize, cols: usize, p: &DbscanParams) -> Vec<(isize, isize)> {
    let eps2 = p.eps * p.eps;
    let slack = eps2 * (1.0 + 1e-9) + 1e-12;
    let (sr, sc) = p.coord_scale;
    let max_dr = max_offset(p.eps / sr, rows);
    let max_dc = max_offset(p.eps / sc, cols);
    let mut out = Vec::new();
    for dr in -max_dr..=max_dr {
        let a = dr as f64 * sr;
        for dc in -max_dc..=max_dc {
            let b = dc as f64 * sc;
            if a * a + b * b <= slack {
                out.push((dr, dc));
            }
        }
    }
    out
}

/// Features of one grid, precomputed once per call.
struct Features {
    rows: Vec<f64>,
    cols: Vec<f64>,
    vals: Vec<f64>,
    ncols: usize,
    eps2: f64,
}

impl Features {
    fn new<T: GridValue>(values: &[T], rows: usize, cols: usize, p: &DbscanParams) -> Self {
        Features {
            rows: (0..rows).map(|r| r as f64 * p.coord_scale.0).collect(),
            cols: (0..cols).map(|c| c as f64 * p.coord_scale.1).collect(),
            vals: values.iter().map(|v| v.to_f64() * p.value_scale).collect(),
            ncols: cols,
            eps2: p.eps * p.eps,
        }
    }

    /// sklearn's KD-tree test: squared differences summed in feature order, compared with eps².
    #[inline(always)]
    fn within(&self, r0: usize, c0: usize, r1: usize, c1: usize) -> bool {
        let d0 = self.rows[r0] - self.rows[r1];
        let d1 = self.cols[c0] - self.cols[c1];
        let d2 = self.vals[r0 * self.ncols + c0] - self.vals[r1 * self.ncols + c1];
        let mut t = d0 * d0;
        t += d1 * d1;
        t += d2 * d2;
        t <= self.eps2
    }
}

/// Clusters the cells of a `rows × cols` grid (row-major `values`) and writes one label per cell into
/// `labels`: `0, 1, …` numbered in order of discovery, [`NOISE`] for the rest. Returns the cluster count.
pub fn dbscan_grid<T: GridValue>(values: &[T], rows: usize, cols: usize, params: &DbscanParams, labels: &mut [i32]) -> Result<usize> {
    params.validate()?;
    check_len("grid", values.len(), rows, cols)?;
    check_len("labels", labels.len(), rows, cols)?;
    if let Some(index) = first_non_finite(values) {
        return Err(Error::NonFinite { name: "grid", index });
    }
    let n = values.len();
    if n == 0 {
        return Ok(0);
    }
    if n > i32::MAX as usize {
        return Err(Error::invalid("grid", format!("{n} cells is more than labels of type int32 can number")));
    }
    let f = Features::new(values, rows, cols, params);
    let window = offsets(rows, cols, params);
    // Core cells: neighbours (the cell itself included) ≥ min_samples. Small windows keep a bit per offset,
    // so the labelling pass need not test distances again.
    let (core, masks): (Vec<bool>, Option<Vec<u64>>) = if window.len() <= 64 {
        let mut m = Masks(vec![0u64; n]);
        neighbour_pass(&f, rows, cols, &window, &mut m);
        (m.0.iter().map(|b| b.count_ones() as usize + 1 >= params.min_samples).collect(), Some(m.0))
    } else {
        let mut c = Counts(vec![0u32; n]);
        neighbour_pass(&f, rows, cols, &window, &mut c);
        (c.0.iter().map(|&k| k as usize + 1 >= params.min_samples).collect(), None)
    };

    labels.fill(NOISE);
    let mut next: i32 = 0;
    let mut stack: Vec<usize> = Vec::new();
    for seed in 0..n {
        if labels[seed] != NOISE || !core[seed] {
            continue;
        }
        labels[seed] = next;
        stack.push(seed);
        while let Some(p) = stack.pop() {
            // Only core cells are pushed, so every popped cell spreads the cluster; border cells are
            // labelled when reached but not expanded.
            let (pr, pc) = (p / cols, p % cols);
            let mut visit = |k: usize| {
                let (dr, dc) = window[k];
                let q = (p as isize + dr * cols as isize + dc) as usize;
                if labels[q] == NOISE {
                    labels[q] = next;
                    if core[q] {
                        stack.push(q);
                    }
                }
            };
            match &masks {
                Some(m) => {
                    let mut bits = m[p];
                    while bits != 0 {
                        visit(bits.trailing_zeros() as usize);
                        bits &= bits - 1;
                    }
                }
                None => {
                    for (k, &(dr, dc)) in window.iter().enumerate() {
                        let (qr, qc) = (pr as isize + dr, pc as isize + dc);
                        if qr >= 0 && qc >= 0 && qr < rows as isize && qc < cols as isize && f.within(pr, pc, qr as usize, qc as usize) {
                            visit(k);
                        }
                    }
                }
            }
        }
        next += 1;
    }
    Ok(next as usize)
}

/// The rectangle of cells `(r, c)` for which `(r + dr, c + dc)` is inside the grid.
fn valid_range(rows: usize, cols: usize, dr: isize, dc: isize) -> (std::ops::Range<usize>, std::ops::Range<usize>) {
    let r = (-dr).max(0) as usize..(rows as isize - dr.max(0)).max(0) as usize;
    let c = (-dc).max(0) as usize..(cols as isize - dc.max(0)).max(0) as usize;
    (r, c)
}

/// Whether `feat[r] − feat[r + d]` equals `feat[0] − feat[d]` bit for bit for every `r` and `d ≤ max_d`.
/// True for the usual scales (integers and other dyadic numbers); then one spatial term per offset serves
/// every cell and the inner loop only looks at values.
fn lattice_is_exact(feat: &[f64], max_d: usize) -> bool {
    (1..=max_d.min(feat.len().saturating_sub(1))).all(|d| {
        let want = feat[0] - feat[d];
        feat.iter().zip(&feat[d..]).all(|(a, b)| a - b == want)
    })
}

/// Where a pair test's outcome goes: a neighbour count per cell, or a bit per window offset.
trait Sink {
    fn hit(&mut self, i: usize, j: usize, k: usize, mirror: usize, hit: bool);
}

struct Counts(Vec<u32>);
impl Sink for Counts {
    #[inline(always)]
    fn hit(&mut self, i: usize, j: usize, _k: usize, _m: usize, hit: bool) {
        self.0[i] += hit as u32;
        self.0[j] += hit as u32;
    }
}

struct Masks(Vec<u64>);
impl Sink for Masks {
    #[inline(always)]
    fn hit(&mut self, i: usize, j: usize, k: usize, mirror: usize, hit: bool) {
        self.0[i] |= (hit as u64) << k;
        self.0[j] |= (hit as u64) << mirror;
    }
}

/// Tests every unordered pair of cells one window offset apart, once. The window is symmetric and sorted,
/// so offset `k` past the centre has its negation at `len − 1 − k`, and the test is symmetric too
/// (`(a − b)² = (b − a)²`): one test serves both cells.
fn neighbour_pass<S: Sink>(f: &Features, rows: usize, cols: usize, window: &[(isize, isize)], sink: &mut S) {
    let w = window.len();
    let max_dr = window.iter().map(|o| o.0.unsigned_abs()).max().unwrap_or(0);
    let max_dc = window.iter().map(|o| o.1.unsigned_abs()).max().unwrap_or(0);
    let exact = lattice_is_exact(&f.rows, max_dr) && lattice_is_exact(&f.cols, max_dc);
    for (k, &(dr, dc)) in window.iter().enumerate().skip(w / 2 + 1) {
        let mirror = w - 1 - k;
        let (rr, cr) = valid_range(rows, cols, dr, dc);
        let step = dr * cols as isize + dc;
        if exact {
            // Same operation order as `Features::within`: d0², then + d1², then + d2².
            let d0 = f.rows[0] - f.rows[dr.unsigned_abs()];
            let d1 = f.cols[0] - f.cols[dc.unsigned_abs()];
            let mut s01 = d0 * d0;
            s01 += d1 * d1;
            for r in rr {
                let base = r * cols;
                for c in cr.clone() {
                    let i = base + c;
                    let j = (i as isize + step) as usize;
                    let d2 = f.vals[i] - f.vals[j];
                    sink.hit(i, j, k, mirror, s01 + d2 * d2 <= f.eps2);
                }
            }
        } else {
            for r in rr {
                let rq = (r as isize + dr) as usize;
                for c in cr.clone() {
                    let cq = (c as isize + dc) as usize;
                    sink.hit(r * cols + c, rq * cols + cq, k, mirror, f.within(r, c, rq, cq));
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Textbook DBSCAN over explicit feature vectors, written as sklearn's `dbscan_inner` reads.
    fn brute(values: &[f64], rows: usize, cols: usize, p: &DbscanParams) -> Vec<i32> {
        let n = rows * cols;
        let feat: Vec<[f64; 3]> =
            (0..n).map(|i| [(i / cols) as f64 * p.coord_scale.0, (i % cols) as f64 * p.coord_scale.1, values[i] * p.value_scale]).collect();
        let near = |a: usize, b: usize| {
            let mut t = 0.0;
            for (x, y) in feat[a].iter().zip(&feat[b]) {
                let d = x - y;
                t += d * d;
            }
            t <= p.eps * p.eps
        };
        let nb: Vec<Vec<usize>> = (0..n).map(|i| (0..n).filter(|&j| near(i, j)).collect()).collect();
        let core: Vec<bool> = nb.iter().map(|v| v.len() >= p.min_samples).collect();
        let mut labels = vec![NOISE; n];
        let mut next = 0;
        for i in 0..n {
            if labels[i] != NOISE || !core[i] {
                continue;
            }
            let mut stack = vec![i];
            while let Some(q) = stack.pop() {
                if labels[q] == NOISE {
                    labels[q] = next;
                    if core[q] {
                        stack.extend(nb[q].iter().copied().filter(|&v| labels[v] == NOISE));
                    }
                }
            }
            next += 1;
        }
        labels
    }

    #[test]
    fn two_flat_regions_are_two_clusters() {
        let (rows, cols) = (6, 8);
        let grid: Vec<u8> = (0..rows * cols).map(|i| if i % cols < 4 { 10 } else { 200 }).collect();
        let mut labels = vec![0; rows * cols];
        let n = dbscan_grid(&grid, rows, cols, &DbscanParams::new(1.5, 3), &mut labels).unwrap();
        assert_eq!(n, 2);
        assert_eq!(labels[0], 0);
        assert_eq!(labels[cols - 1], 1);
    }

    #[test]
    fn min_samples_one_makes_everything_core() {
        let grid = [0u8, 100, 200];
        let mut labels = [9; 3];
        let n = dbscan_grid(&grid, 1, 3, &DbscanParams::new(0.5, 1), &mut labels).unwrap();
        assert_eq!((n, labels), (3, [0, 1, 2]));
    }

    #[test]
    fn rejects_bad_parameters_and_values() {
        let mut labels = [0; 4];
        let g = [0f32; 4];
        assert!(matches!(dbscan_grid(&g, 2, 2, &DbscanParams::new(0.0, 1), &mut labels), Err(Error::InvalidArgument { name: "eps", .. })));
        assert!(matches!(
            dbscan_grid(&g, 2, 2, &DbscanParams::new(1.0, 0), &mut labels),
            Err(Error::InvalidArgument { name: "min_samples", .. })
        ));
        assert!(matches!(dbscan_grid(&g, 4, 2, &DbscanParams::new(1.0, 1), &mut labels), Err(Error::Shape { .. })));
        let nan = [0.0, f32::NAN, 0.0, 0.0];
        assert_eq!(dbscan_grid(&nan, 2, 2, &DbscanParams::new(1.0, 1), &mut labels), Err(Error::NonFinite { name: "grid", index: 1 }));
    }

    #[test]
    fn window_reach_is_clamped_not_wrapped() {
        assert_eq!(max_offset(1e20, 5), 4);
        assert_eq!(max_offset(f64::INFINITY, 5), 4);
        assert_eq!(max_offset(f64::MAX, usize::MAX), isize::MAX);
        assert_eq!(max_offset(2.5, 100), 3);
        assert_eq!(max_offset(0.1, 100), 1);
        assert_eq!(max_offset(3.0, 1), 0);
        assert_eq!(max_offset(3.0, 0), 0);
    }

    #[test]
    fn huge_eps_or_tiny_coord_scale_makes_a_constant_grid_one_cluster() {
        // Review finding 3: eps / coord_scale ≥ 2⁶⁴ used to wrap the window to the centre cell only.
        let grid = [7u8; 20];
        for p in [
            DbscanParams::new(1e20, 2),
            DbscanParams { coord_scale: (1e-19, 1e-19), ..DbscanParams::new(5.0, 2) },
            DbscanParams { coord_scale: (1e-300, 1.0), ..DbscanParams::new(1e300, 20) },
        ] {
            let mut labels = [9; 20];
            assert_eq!(dbscan_grid(&grid, 4, 5, &p, &mut labels), Ok(1), "{p:?}");
            assert!(labels.iter().all(|&l| l == 0), "{p:?}: {labels:?}");
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]
        #[test]
        fn equals_brute_force_at_extreme_scales(
            rows in 1usize..7, cols in 1usize..7,
            eps in prop::sample::select(vec![1e-3, 0.9, 5.0, 1e6, 1e19, 1e20, 1e100, 1e300]),
            min_samples in 1usize..10,
            sr in prop::sample::select(vec![1e-300, 1e-19, 1e-9, 1.0, 3.0, 1e19, 1e300]),
            sc in prop::sample::select(vec![1e-300, 1e-19, 1e-9, 1.0, 0.7, 1e19, 1e300]),
            sv in prop::sample::select(vec![0.0, 1e-19, 1.0, 1e19, 1e150]),
            seed in any::<u64>(),
        ) {
            let mut s = seed;
            let vals: Vec<f64> = (0..rows * cols).map(|_| { s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407); ((s >> 60) as f64) * 0.5 }).collect();
            let p = DbscanParams { eps, min_samples, coord_scale: (sr, sc), value_scale: sv };
            let mut labels = vec![0; rows * cols];
            dbscan_grid(&vals, rows, cols, &p, &mut labels).unwrap();
            prop_assert_eq!(labels, brute(&vals, rows, cols, &p));
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]
        #[test]
        fn equals_brute_force(
            rows in 1usize..9, cols in 1usize..9,
            eps in 0.3f64..4.0, min_samples in 1usize..8,
            sr in prop::sample::select(vec![0.5, 1.0, 2.0, 0.7]),
            sc in prop::sample::select(vec![0.5, 1.0, 2.0, 1.3]),
            sv in prop::sample::select(vec![0.0, 0.25, 1.0, 0.1]),
            seed in any::<u64>(),
        ) {
            let mut s = seed;
            let vals: Vec<u8> = (0..rows * cols).map(|_| { s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407); ((s >> 59) as u8) * 2 }).collect();
            let p = DbscanParams { eps, min_samples, coord_scale: (sr, sc), value_scale: sv };
            let mut labels = vec![0; rows * cols];
            dbscan_grid(&vals, rows, cols, &p, &mut labels).unwrap();
            let want = brute(&vals.iter().map(|&v| v as f64).collect::<Vec<_>>(), rows, cols, &p);
            prop_assert_eq!(labels, want);
        }
    }
}
