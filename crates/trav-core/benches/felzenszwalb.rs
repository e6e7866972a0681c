//! Criterion benchmark of the Felzenszwalb–Huttenlocher kernel on synthetic
//! images at the sizes the project cares about (160×120 video frames of the
//! generative model, 640×480, 1280×720), with the paper's parameters.
//!
//! `cargo bench -p trav-core --bench felzenszwalb`. The Python benchmark
//! (`benches/bench_felzenszwalb.py`) compares with OpenCV and scikit-image on
//! real frames.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use trav_core::superpixels::felzenszwalb::{felzenszwalb_into, Felzenszwalb, FelzenszwalbParams};
use trav_core::ImageU8;

/// A deterministic scene-like RGB image: smooth colour gradients, a few
/// flat regions with straight borders, and pixel noise.
fn scene(h: usize, w: usize) -> Vec<u8> {
    let mut v = Vec::with_capacity(h * w * 3);
    let mut state = 0x2545_f491_4f6c_dd1d_u64;
    for y in 0..h {
        for x in 0..w {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let (fx, fy) = (x as f32 / w as f32, y as f32 / h as f32);
            let region = if fy > 0.6 { 0 } else if fx < 0.3 { 1 } else if fx + fy < 1.1 { 2 } else { 3 };
            let base = [[90.0, 80.0, 60.0], [40.0, 120.0, 50.0], [150.0, 170.0, 210.0], [120.0, 60.0, 60.0]][region];
            for (c, b) in base.iter().enumerate() {
                let shade = 40.0 * ((fx * (3.0 + c as f32)).sin() * (fy * 5.0).cos());
                let noise = ((state >> (8 * c)) & 15) as f32 - 7.5;
                v.push((b + shade + noise).clamp(0.0, 255.0) as u8);
            }
        }
    }
    v
}

fn bench(c: &mut Criterion) {
    let params = FelzenszwalbParams::default();
    let mut group = c.benchmark_group("felzenszwalb");
    for &(w, h) in &[(160usize, 120usize), (640, 480), (1280, 720)] {
        let data = scene(h, w);
        let image = ImageU8::new(&data, h, w, 3).expect("valid image");
        let mut labels = vec![0i32; h * w];
        group.throughput(Throughput::Elements((h * w) as u64));
        if w >= 1280 {
            group.sample_size(20);
        }
        let size = format!("{w}x{h}");
        group.bench_with_input(BenchmarkId::new("fresh buffers", &size), &image, |b, &img| {
            b.iter(|| felzenszwalb_into(black_box(img), &params, &mut labels).expect("segmentation"))
        });
        let mut seg = Felzenszwalb::new(params).expect("valid parameters");
        group.bench_with_input(BenchmarkId::new("reused buffers", &size), &image, |b, &img| {
            b.iter(|| seg.segment_into(black_box(img), &mut labels).expect("segmentation"))
        });
        let grey = Felzenszwalb::new(FelzenszwalbParams { grey: true, ..params });
        let mut grey = grey.expect("valid parameters");
        group.bench_with_input(BenchmarkId::new("grey, reused buffers", &size), &image, |b, &img| {
            b.iter(|| grey.segment_into(black_box(img), &mut labels).expect("segmentation"))
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
