//! Runs the SLIC kernel on raw RGB files, for profiling (`perf`,
//! `valgrind --tool=callgrind`) and for checking that a change keeps every
//! label: prints the median and minimum time and an FNV hash of the labels.
//!
//! `cargo run --release -p trav-core --example slic_run -- WxH REPEAT [--manhattan] [--msf=F] [--largest] FILE.rgb...`
//! (each file `W·H·3` bytes, row-major interleaved RGB; K = 400,
//! compactness 30 and the other defaults).

mod common;

use std::time::Instant;

use trav_core::superpixels::slic::{slic, Distance, FragmentMerge, SlicParams};
use trav_core::ImageU8;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let usage = "usage: slic_run WxH REPEAT [--manhattan] [--msf=F] [--largest] FILE.rgb...";
    let (w, h, repeat) = common::size_and_count(&args, usage);
    let mut params = SlicParams::default();
    if args.iter().any(|a| a == "--manhattan") {
        params.distance = Distance::Manhattan;
    }
    if args.iter().any(|a| a == "--largest") {
        params.merge = FragmentMerge::Largest;
    }
    if let Some(f) = args.iter().find_map(|a| a.strip_prefix("--msf=")) {
        params.min_size_factor = f.parse().expect(usage);
    }
    for path in args[2..].iter().filter(|a| !a.starts_with("--")) {
        let data = std::fs::read(path).expect("readable file");
        let image = ImageU8::new(&data, h, w, 3).expect("W·H·3 bytes");
        let mut times = Vec::with_capacity(repeat);
        let mut labels = Vec::new();
        for _ in 0..repeat.max(1) {
            let t = Instant::now();
            labels = slic(image, None, &params).expect("segmentation");
            times.push(t.elapsed().as_secs_f64());
        }
        times.sort_by(f64::total_cmp);
        let regions = labels.iter().max().map_or(0, |&m| m + 1);
        let hash = common::label_hash(&labels);
        println!(
            "{path}: {regions} regions, hash {hash:016x}, median {:.3} ms, min {:.3} ms",
            times[times.len() / 2] * 1e3,
            times[0] * 1e3
        );
    }
}
