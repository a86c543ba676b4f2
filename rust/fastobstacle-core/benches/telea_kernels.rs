//! Criterion benches of Telea inpainting (SPEC §6) on depth-like frames with 5 % known pixels.
//! Run with `cargo bench -p fastobstacle-core --bench telea_kernels`.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use fastobstacle_core::telea::{inpaint_telea, TeleaMode, TeleaWorkspace};

/// A smooth depth field in metres (ground plane, wall, bump), as the Python benchmark's.
fn depth_scene(rows: usize, cols: usize) -> Vec<f32> {
    (0..rows * cols)
        .map(|i| {
            let (y, x) = ((i / cols) as f64, (i % cols) as f64);
            let (h, w) = (rows as f64, cols as f64);
            let ground = 2.0 + 38.0 * (1.0 - y / h).powi(2);
            let wall = 12.0 + 6.0 * x / w;
            let bump = 1.5 * (-(((y - 0.6 * h) / (0.15 * h)).powi(2) + ((x - 0.3 * w) / (0.2 * w)).powi(2))).exp();
            (ground.min(wall) + bump) as f32
        })
        .collect()
}

/// 95 % of the pixels masked, picked by a fixed xorshift so the benches are repeatable.
fn sparse_mask(n: usize) -> Vec<u8> {
    let mut s = 0x9e37_79b9_7f4a_7c15u64;
    (0..n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            u8::from(s % 100 >= 5)
        })
        .collect()
}

fn benches(c: &mut Criterion) {
    for &(rows, cols) in &[(640usize, 640usize), (240, 320)] {
        let depth = depth_scene(rows, cols);
        let mask = sparse_mask(rows * cols);
        let sparse: Vec<f32> = depth.iter().zip(&mask).map(|(&d, &m)| if m == 0 { d } else { 0.0 }).collect();
        let sparse_u8: Vec<u8> = sparse.iter().map(|&d| (d * 6.375) as u8).collect();
        for &radius in &[1.0f64, 3.0] {
            for (mode, name) in [(TeleaMode::OpenCv, "opencv"), (TeleaMode::Fast, "fast")] {
                c.bench_function(&format!("telea {name} f32 {cols}x{rows} r{radius}"), |b| {
                    let mut ws = TeleaWorkspace::new();
                    let mut out = vec![0.0f32; rows * cols];
                    b.iter(|| inpaint_telea(black_box(&sparse), &mask, rows, cols, 1, radius, mode, &mut ws, &mut out).unwrap())
                });
            }
        }
        c.bench_function(&format!("telea opencv u8 {cols}x{rows} r1"), |b| {
            let mut ws = TeleaWorkspace::new();
            let mut out = vec![0u8; rows * cols];
            b.iter(|| inpaint_telea(black_box(&sparse_u8), &mask, rows, cols, 1, 1.0, TeleaMode::OpenCv, &mut ws, &mut out).unwrap())
        });
    }
}

criterion_group! {
    name = telea;
    config = Criterion::default().sample_size(10);
    targets = benches
}
criterion_main!(telea);
