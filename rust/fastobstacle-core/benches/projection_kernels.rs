//! Criterion benches of the LiDAR kernels (SPEC §5) on the sizes of the Python benchmark
//! (benches/bench_projection.py). Run with `cargo bench -p fastobstacle-core --bench projection_kernels`.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use fastobstacle_core::near_filter::{keep_near_samples, nearest_sample_fill, Shape};
use fastobstacle_core::projection::{project_points, Camera, ProjectionOut, ProjectionScratch, Rounding};

/// A small deterministic generator, so the bench needs no extra crate.
struct Lcg(u64);
impl Lcg {
    fn unit(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// A 64-ring scan around the sensor, (x, y, z, reflectance) float32 like a KITTI .bin.
fn scan(n: usize) -> Vec<f32> {
    let mut g = Lcg(n as u64);
    let mut out = Vec::with_capacity(n * 4);
    for _ in 0..n {
        let ring = (g.unit() * 64.0).floor();
        let el = (-24.8 + ring * (26.8 / 63.0)).to_radians();
        let az = (g.unit() * 2.0 - 1.0) * std::f64::consts::PI;
        let r = if el < -0.02 { (1.73 / (-el).sin()).min(80.0) } else { 5.0 + 75.0 * g.unit() };
        out.extend_from_slice(&[
            (r * el.cos() * az.cos()) as f32,
            (r * el.cos() * az.sin()) as f32,
            (r * el.sin()) as f32,
            g.unit() as f32,
        ]);
    }
    out
}

fn benches(c: &mut Criterion) {
    // velodyne (x fwd, y left, z up) → optical (x right, y down, z fwd)
    let t = [0.0, -1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
    let cams = [
        ("1242x375", Camera { fx: 721.5377, fy: 721.5377, cx: 609.5593, cy: 172.854, width: 1242, height: 375 }),
        ("640x640", Camera { fx: 320.0, fy: 320.0, cx: 320.0, cy: 320.0, width: 640, height: 640 }),
    ];
    for (name, cam) in cams {
        for n in [30_000usize, 120_000] {
            let pts = scan(n);
            let mut scratch = ProjectionScratch::default();
            let mut depth = vec![0.0f32; cam.pixels()];
            let mut index = vec![0i64; cam.pixels()];
            c.bench_function(&format!("project {n} pts -> {name}"), |b| {
                b.iter(|| {
                    project_points(
                        black_box(&pts),
                        4,
                        &t,
                        &cam,
                        Rounding::Nearest,
                        0.0,
                        &mut scratch,
                        ProjectionOut { depth: &mut depth, index: None },
                    )
                    .unwrap()
                })
            });
            c.bench_function(&format!("project {n} pts -> {name} +index"), |b| {
                b.iter(|| {
                    project_points(
                        black_box(&pts),
                        4,
                        &t,
                        &cam,
                        Rounding::Nearest,
                        0.0,
                        &mut scratch,
                        ProjectionOut { depth: &mut depth, index: Some(&mut index) },
                    )
                    .unwrap()
                })
            });
        }
    }
    // The near-sample filter and nearest fill at LiDAR density (~5 % of pixels are samples).
    let (rows, cols) = (375usize, 1242usize);
    let mut g = Lcg(1);
    let mask: Vec<u8> = (0..rows * cols).map(|_| (g.unit() < 0.05) as u8).collect();
    let dense: Vec<f32> = (0..rows * cols).map(|i| (i % 97) as f32).collect();
    let mut out = vec![0.0f32; rows * cols];
    for (shape, sname) in [(Shape::Square, "square"), (Shape::Disc, "disc")] {
        c.bench_function(&format!("keep_near_samples 1242x375 r3 {sname}"), |b| {
            b.iter(|| keep_near_samples(black_box(&dense), &mask, rows, cols, 3, shape, -1.0, &mut out).unwrap())
        });
    }
    c.bench_function("nearest_sample_fill 1242x375", |b| {
        b.iter(|| nearest_sample_fill(black_box(&dense), &mask, rows, cols, 0.0, &mut out).unwrap())
    });
}

criterion_group!(projection_kernels, benches);
criterion_main!(projection_kernels);
