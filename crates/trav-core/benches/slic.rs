//! Criterion benchmarks of SLIC and its stages on a synthetic scene
//! (gradients, shapes and noise): `cargo bench -p trav-core --bench slic`.
//! The side-by-side comparison with fast-slic and scikit-image is
//! `benches/bench_slic.py`.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use std::hint::black_box;
use trav_core::color::lab_planes;
use trav_core::superpixels::connectivity::{enforce_connectivity, FragmentMerge};
use trav_core::superpixels::slic::{slic, Distance, SlicParams};
use trav_core::ImageU8;

fn scene(h: usize, w: usize) -> Vec<u8> {
    let mut s = 0x2545_f491u32;
    let mut data = Vec::with_capacity(h * w * 3);
    for y in 0..h {
        for x in 0..w {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            let noise = (s >> 28) as i32 - 8;
            let (fx, fy) = (x as f32 / w as f32, y as f32 / h as f32);
            let mut px = [(255.0 * fx) as i32, (255.0 * fy) as i32, 100 + (50.0 * (fx * 20.0).sin()) as i32];
            let (dx, dy) = (fx - 0.3, fy - 0.6);
            if dx * dx + dy * dy < 0.04 {
                px = [220, 40, 40];
            }
            if (0.55..0.6).contains(&fx) || (0.2..0.25).contains(&fy) {
                px = [30, 30, 200];
            }
            data.extend(px.iter().map(|&v| (v + noise).clamp(0, 255) as u8));
        }
    }
    data
}

const SIZES: [(usize, usize); 3] = [(240, 320), (480, 640), (720, 1280)];

fn bench_slic(c: &mut Criterion) {
    let mut g = c.benchmark_group("slic");
    g.sample_size(20);
    for (h, w) in SIZES {
        let data = scene(h, w);
        let img = ImageU8::new(&data, h, w, 3).unwrap();
        g.throughput(Throughput::Elements((h * w) as u64));
        for (name, p) in [
            ("euclidean", SlicParams::default()),
            ("manhattan", SlicParams { distance: Distance::Manhattan, min_size_factor: 0.25, ..Default::default() }),
            ("subsample1", SlicParams { subsample: 1, ..Default::default() }),
        ] {
            g.bench_with_input(BenchmarkId::new(name, format!("{w}x{h}")), &img, |b, img| {
                b.iter(|| black_box(slic(*img, None, &p).unwrap()))
            });
        }
    }
    g.finish();
}

fn bench_stages(c: &mut Criterion) {
    let (h, w) = (480, 640);
    let data = scene(h, w);
    let img = ImageU8::new(&data, h, w, 3).unwrap();
    let mut g = c.benchmark_group("slic-stages-640x480");
    g.sample_size(30);
    g.bench_function("lab_planes", |b| b.iter(|| black_box(lab_planes(&img).unwrap())));
    let raw = slic(img, None, &SlicParams { enforce_connectivity: false, ..Default::default() }).unwrap();
    for (name, rule) in
        [("enforce_connectivity", FragmentMerge::Earlier), ("enforce_connectivity_largest", FragmentMerge::Largest)]
    {
        g.bench_function(name, |b| {
            b.iter(|| {
                let mut l = raw.clone();
                black_box(enforce_connectivity(&mut l, h, w, 384, rule))
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench_slic, bench_stages);
criterion_main!(benches);
