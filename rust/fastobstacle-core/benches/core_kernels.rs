//! Criterion benches of the core kernels on the sizes Algorithm 1 meets (SPEC §1).
//! Run with `cargo bench -p fastobstacle-core`.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use fastobstacle_core::dbscan::{dbscan_grid, DbscanParams};
use fastobstacle_core::normalize::{normalize_f32, Normalization};
use fastobstacle_core::obstacle::{detect, Depth, FrameBuffers, ObstacleParams, Workspace};
use fastobstacle_core::resize::resize_bilinear_u8;
use fastobstacle_core::roi::{roi_fraction, Roi};

/// A smooth synthetic depth map: a floor-to-far gradient with a near box, like the demo sequence.
fn depth_map(rows: usize, cols: usize) -> Vec<f32> {
    (0..rows * cols)
        .map(|i| {
            let (r, c) = ((i / cols) as f32 / rows as f32, (i % cols) as f32 / cols as f32);
            if (0.3..0.7).contains(&r) && (0.35..0.65).contains(&c) {
                1.2
            } else {
                2.0 + 6.0 * (1.0 - r) + 0.5 * (c * 9.0).sin()
            }
        })
        .collect()
}

fn to_u8(d: &[f32], rows: usize, cols: usize) -> Vec<u8> {
    let mut out = vec![0u8; d.len()];
    normalize_f32(d, rows, cols, Normalization::MinMax, &mut out).unwrap();
    out
}

fn benches(c: &mut Criterion) {
    let depth = depth_map(240, 320);
    let full = to_u8(&depth, 240, 320);
    let p = ObstacleParams::reference();

    c.bench_function("normalize 240x320", |b| {
        let mut out = vec![0u8; 240 * 320];
        b.iter(|| normalize_f32(black_box(&depth), 240, 320, Normalization::MinMax, &mut out).unwrap())
    });
    c.bench_function("resize 240x320 -> 80x60", |b| {
        let mut out = vec![0u8; 80 * 60];
        b.iter(|| resize_bilinear_u8(black_box(&full), 240, 320, &mut out, 80, 60).unwrap())
    });
    for &(rows, cols) in &[(80usize, 60usize), (160, 120), (320, 240)] {
        let grid = to_u8(&depth_map(rows, cols), rows, cols);
        let params = DbscanParams { eps: 5.0, min_samples: 10, coord_scale: (2.0, 2.0), value_scale: 1.0 };
        c.bench_function(&format!("dbscan_grid {rows}x{cols} eps5 min10"), |b| {
            let mut labels = vec![0i32; rows * cols];
            b.iter(|| dbscan_grid(black_box(&grid), rows, cols, &params, &mut labels).unwrap())
        });
    }
    c.bench_function("roi_fraction 80x60", |b| {
        let mask: Vec<u8> = (0..4800).map(|i| (i % 3 == 0) as u8).collect();
        let roi = Roi { row_start: 10, row_stop: 30, col_start: 20, col_stop: 40 };
        b.iter(|| roi_fraction(black_box(&mask), 80, 60, &roi).unwrap())
    });
    c.bench_function("detect 240x320 (reference preset)", |b| {
        let mut ws = Workspace::new();
        let (mut g, mut l, mut f) = (vec![0u8; 4800], vec![0i32; 4800], vec![0u8; 4800]);
        b.iter(|| {
            detect(Depth::F32(black_box(&depth)), 240, 320, &p, &mut ws, FrameBuffers { grid: &mut g, labels: &mut l, foreground: &mut f })
                .unwrap()
        })
    });
}

criterion_group!(core_kernels, benches);
criterion_main!(core_kernels);
