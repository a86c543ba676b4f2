//! Algorithm 1 of Hachaj (2022), one frame at a time: normalise, downscale, DBSCAN, cluster statistics,
//! keep the nearest clusters, threshold the ROI. See SPEC §1 for every step and number.

use std::time::Instant;

use crate::dbscan::{dbscan_grid, DbscanParams, NOISE};
use crate::error::{check_len, Error, Result};
use crate::normalize::{normalize_f32, normalize_f64, Normalization, NormalizeInfo};
use crate::resize::resize_bilinear_u8;
use crate::roi::{roi_count, Roi};

/// Everything Algorithm 1 needs besides the depth map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObstacleParams {
    pub grid_rows: usize,
    pub grid_cols: usize,
    pub normalization: Normalization,
    pub dbscan: DbscanParams,
    pub cluster_fraction: f64,
    pub max_mean_depth: f64,
    pub pixel_max_depth: f64,
    pub roi: Roi,
    pub roi_threshold: f64,
}

impl ObstacleParams {
    /// SPEC §1's values for a 240×320 depth map.
    pub fn reference() -> Self {
        ObstacleParams {
            grid_rows: 80,
            grid_cols: 60,
            normalization: Normalization::MinMax,
            dbscan: DbscanParams { eps: 5.0, min_samples: 10, coord_scale: (2.0, 2.0), value_scale: 1.0 },
            cluster_fraction: 0.5,
            max_mean_depth: 96.0,
            pixel_max_depth: 256.0,
            roi: Roi { row_start: 10, row_stop: 30, col_start: 20, col_stop: 40 },
            roi_threshold: 0.3,
        }
    }

    pub fn validate(&self) -> Result<()> {
        if self.grid_rows == 0 || self.grid_cols == 0 {
            return Err(Error::invalid("grid_shape", format!("must be at least 1×1, got {}×{}", self.grid_rows, self.grid_cols)));
        }
        self.dbscan.validate()?;
        if !(self.cluster_fraction.is_finite() && (0.0..=1.0).contains(&self.cluster_fraction)) {
            return Err(Error::invalid("cluster_fraction", format!("must be in [0, 1], got {}", self.cluster_fraction)));
        }
        if self.max_mean_depth.is_nan() {
            return Err(Error::invalid("max_mean_depth", "must not be NaN"));
        }
        if self.pixel_max_depth.is_nan() {
            return Err(Error::invalid("pixel_max_depth", "must not be NaN"));
        }
        if !(self.roi_threshold.is_finite()) {
            return Err(Error::invalid("roi_threshold", format!("must be finite, got {}", self.roi_threshold)));
        }
        self.roi.validate(self.grid_rows, self.grid_cols)
    }
}

/// Wall-clock time of each stage, in milliseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StageTimings {
    pub normalize_ms: f64,
    pub resize_ms: f64,
    pub dbscan_ms: f64,
    pub select_ms: f64,
}

/// One label's statistics, in the order of increasing mean depth (ties by label).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClusterStat {
    pub label: i32,
    pub size: usize,
    pub mean_depth: f64,
    pub foreground: bool,
}

/// The scalar part of a frame's result; the per-cell arrays are written into caller-owned buffers.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameSummary {
    pub obstacle: bool,
    pub roi_fraction: f64,
    pub n_clusters: usize,
    pub clusters: Vec<ClusterStat>,
    pub normalize: NormalizeInfo,
    pub timings: StageTimings,
}

/// Depth map views the detector accepts.
#[derive(Debug, Clone, Copy)]
pub enum Depth<'a> {
    F32(&'a [f32]),
    F64(&'a [f64]),
}

impl Depth<'_> {
    fn len(&self) -> usize {
        match self {
            Depth::F32(d) => d.len(),
            Depth::F64(d) => d.len(),
        }
    }
}

/// Caller-owned per-cell outputs of one frame, each `grid_rows × grid_cols`.
pub struct FrameBuffers<'a> {
    pub grid: &'a mut [u8],
    pub labels: &'a mut [i32],
    pub foreground: &'a mut [u8],
}

/// Scratch space reused across frames: the normalised full-resolution map (the one buffer the size of the
/// input) and the per-label statistics. Not everything is reused: DBSCAN allocates its grid-sized
/// buffers on every call (features, window, neighbour masks; `grid_rows × grid_cols` cells, tiny next to
/// the input), and the returned [`FrameSummary::clusters`] is a fresh `Vec` per frame.
#[derive(Default)]
pub struct Workspace {
    normalized: Vec<u8>,
    sums: Vec<u64>,
    sizes: Vec<usize>,
    is_fg: Vec<bool>,
}

impl Workspace {
    pub fn new() -> Self {
        Self::default()
    }
}

fn ms_since(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Runs Algorithm 1 on one `rows × cols` depth map.
pub fn detect(
    depth: Depth<'_>,
    rows: usize,
    cols: usize,
    p: &ObstacleParams,
    ws: &mut Workspace,
    out: FrameBuffers<'_>,
) -> Result<FrameSummary> {
    p.validate()?;
    check_len("depth", depth.len(), rows, cols)?;
    let cells = p.grid_rows * p.grid_cols;
    check_len("grid", out.grid.len(), p.grid_rows, p.grid_cols)?;
    check_len("labels", out.labels.len(), p.grid_rows, p.grid_cols)?;
    check_len("foreground", out.foreground.len(), p.grid_rows, p.grid_cols)?;
    if rows == 0 || cols == 0 {
        return Err(Error::shape("depth", "a non-empty 2-D map", format!("{rows}×{cols}")));
    }
    if p.grid_rows > rows || p.grid_cols > cols {
        return Err(Error::invalid(
            "grid_shape",
            format!("{}×{} is larger than the {rows}×{cols} depth map; Algorithm 1 only downscales", p.grid_rows, p.grid_cols),
        ));
    }
    let mut t = StageTimings::default();

    let t0 = Instant::now();
    ws.normalized.resize(rows * cols, 0);
    let info = match depth {
        Depth::F32(d) => normalize_f32(d, rows, cols, p.normalization, &mut ws.normalized)?,
        Depth::F64(d) => normalize_f64(d, rows, cols, p.normalization, &mut ws.normalized)?,
    };
    t.normalize_ms = ms_since(t0);

    let t0 = Instant::now();
    resize_bilinear_u8(&ws.normalized, rows, cols, out.grid, p.grid_rows, p.grid_cols)?;
    t.resize_ms = ms_since(t0);

    let t0 = Instant::now();
    let n_clusters = dbscan_grid(&*out.grid, p.grid_rows, p.grid_cols, &p.dbscan, out.labels)?;
    t.dbscan_ms = ms_since(t0);

    let t0 = Instant::now();
    // Label statistics; slot 0 is noise, slot k + 1 is cluster k.
    let (sums, sizes, is_fg) = (&mut ws.sums, &mut ws.sizes, &mut ws.is_fg);
    sums.clear();
    sums.resize(n_clusters + 1, 0);
    sizes.clear();
    sizes.resize(n_clusters + 1, 0);
    for (&l, &v) in out.labels.iter().zip(out.grid.iter()) {
        let slot = (l + 1) as usize;
        sums[slot] += v as u64;
        sizes[slot] += 1;
    }
    let mut clusters: Vec<ClusterStat> = (0..=n_clusters)
        .filter(|&s| sizes[s] > 0)
        // Integer sums are exact, so this equals NumPy's mean of the uint8 cells.
        .map(|s| ClusterStat { label: s as i32 - 1, size: sizes[s], mean_depth: sums[s] as f64 / sizes[s] as f64, foreground: false })
        .collect();
    // Stable: equal means keep label order (noise first). The reference's argsort is unstable.
    clusters.sort_by(|a, b| a.mean_depth.total_cmp(&b.mean_depth));
    let keep = (clusters.len() as f64 * p.cluster_fraction) as usize;
    is_fg.clear();
    is_fg.resize(n_clusters + 1, false);
    for c in clusters.iter_mut().take(keep) {
        if c.mean_depth < p.max_mean_depth {
            c.foreground = true;
            is_fg[(c.label + 1) as usize] = true;
        }
    }
    for ((f, &l), &v) in out.foreground.iter_mut().zip(out.labels.iter()).zip(out.grid.iter()) {
        *f = (is_fg[(l + 1) as usize] && (v as f64) < p.pixel_max_depth) as u8;
    }
    let inside = roi_count(out.foreground, p.grid_rows, p.grid_cols, &p.roi)?;
    let roi_fraction = inside as f64 / p.roi.area() as f64;
    t.select_ms = ms_since(t0);
    debug_assert_eq!(cells, out.labels.len());
    debug_assert!(out.labels.iter().all(|&l| l >= NOISE));

    Ok(FrameSummary { obstacle: roi_fraction > p.roi_threshold, roi_fraction, n_clusters, clusters, normalize: info, timings: t })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(depth: &[f32], rows: usize, cols: usize, p: &ObstacleParams) -> (FrameSummary, Vec<u8>) {
        let cells = p.grid_rows * p.grid_cols;
        let (mut g, mut l, mut f) = (vec![0; cells], vec![0; cells], vec![0; cells]);
        let s = detect(
            Depth::F32(depth),
            rows,
            cols,
            p,
            &mut Workspace::new(),
            FrameBuffers { grid: &mut g, labels: &mut l, foreground: &mut f },
        )
        .unwrap();
        (s, f)
    }

    /// A far wall with a near box in the middle of the view.
    fn scene(box_depth: f32) -> Vec<f32> {
        let (rows, cols) = (240, 320);
        (0..rows * cols)
            .map(|i| {
                let (r, c) = (i / cols, i % cols);
                if (20..120).contains(&r) && (90..230).contains(&c) {
                    box_depth
                } else {
                    8.0 + (c as f32) * 0.001
                }
            })
            .collect()
    }

    #[test]
    fn near_box_in_the_path_is_an_obstacle() {
        let (s, fg) = run(&scene(1.0), 240, 320, &ObstacleParams::reference());
        assert!(s.obstacle, "{s:?}");
        assert!(s.roi_fraction > 0.9);
        assert!(fg.contains(&1));
    }

    #[test]
    fn constant_map_is_no_obstacle() {
        let (s, fg) = run(&vec![3.0; 240 * 320], 240, 320, &ObstacleParams::reference());
        assert!(s.normalize.constant);
        assert!(!s.obstacle);
        assert!(fg.iter().all(|&f| f == 0));
    }

    #[test]
    fn a_reused_workspace_gives_the_same_results_as_a_fresh_one() {
        // Frames with different cluster counts and sizes through one workspace: stale statistics from an
        // earlier frame would change the foreground or the summary.
        let p = ObstacleParams::reference();
        let cells = p.grid_rows * p.grid_cols;
        let mut ws = Workspace::new();
        let frames = [scene(1.0), vec![3.0; 240 * 320], scene(5.0), scene(0.5), scene(1.0)];
        for d in &frames {
            let (want, want_fg) = run(d, 240, 320, &p);
            let (mut g, mut l, mut f) = (vec![0; cells], vec![0; cells], vec![0; cells]);
            let mut got =
                detect(Depth::F32(d), 240, 320, &p, &mut ws, FrameBuffers { grid: &mut g, labels: &mut l, foreground: &mut f }).unwrap();
            got.timings = want.timings;
            assert_eq!((got, f), (want, want_fg));
        }
    }

    #[test]
    fn grid_larger_than_input_is_rejected() {
        let p = ObstacleParams::reference();
        let d = vec![1.0f32; 40 * 40];
        let cells = p.grid_rows * p.grid_cols;
        let (mut g, mut l, mut f) = (vec![0; cells], vec![0; cells], vec![0; cells]);
        let e =
            detect(Depth::F32(&d), 40, 40, &p, &mut Workspace::new(), FrameBuffers { grid: &mut g, labels: &mut l, foreground: &mut f });
        assert!(matches!(e, Err(Error::InvalidArgument { name: "grid_shape", .. })));
    }
}
