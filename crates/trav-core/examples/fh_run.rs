//! Runs the Felzenszwalb kernel on raw RGB files, for profiling
//! (`perf`, `valgrind --tool=callgrind`) and for checking that a change
//! keeps every label: prints the median time and an FNV hash of the labels.
//!
//! `cargo run --release -p trav-core --example fh_run -- WxH REPEAT [--grey] [--sweep=BYTES] FILE.rgb...`
//! (each file `W·H·3` bytes, row-major interleaved RGB). `--sweep=BYTES`
//! writes that many bytes of other memory before each call (untimed), so the
//! kernel starts with the cold caches it meets inside a per-frame pipeline.

mod common;

use std::time::Instant;

use trav_core::superpixels::felzenszwalb::{Felzenszwalb, FelzenszwalbParams};
use trav_core::ImageU8;

/// CPU time of this thread so far, in nanoseconds (Linux; 0 elsewhere).
fn cpu_ns() -> u64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse().ok()))
        .unwrap_or(0)
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let usage = "usage: fh_run WxH REPEAT [--grey] FILE.rgb...";
    let (w, h, repeat) = common::size_and_count(&args, usage);
    let grey = args.iter().any(|a| a == "--grey");
    let sweep: usize = args.iter().find_map(|a| a.strip_prefix("--sweep=")).map_or(0, |v| v.parse().expect(usage));
    let mut junk = vec![0u8; sweep];
    let params = FelzenszwalbParams { grey, ..Default::default() };
    let mut seg = Felzenszwalb::new(params).expect("parameters");
    let mut labels = vec![0i32; h * w];
    for path in args[2..].iter().filter(|a| !a.starts_with("--")) {
        let data = std::fs::read(path).expect("readable file");
        let image = ImageU8::new(&data, h, w, 3).expect("W·H·3 bytes");
        let mut times = Vec::with_capacity(repeat);
        let mut cpu = Vec::with_capacity(repeat);
        let mut regions = 0;
        for _ in 0..repeat.max(1) {
            junk.iter_mut().for_each(|b| *b = b.wrapping_add(1));
            std::hint::black_box(&junk);
            let (t, c) = (Instant::now(), cpu_ns());
            regions = seg.segment_into(image, &mut labels).expect("segmentation");
            times.push(t.elapsed().as_secs_f64());
            cpu.push((cpu_ns() - c) as f64 * 1e-9);
        }
        times.sort_by(f64::total_cmp);
        cpu.sort_by(f64::total_cmp);
        let hash = common::label_hash(&labels);
        println!("{path}: {regions} regions, hash {hash:016x}, median {:.3} ms, min {:.3} ms; CPU median {:.3} ms, min {:.3} ms",
            times[times.len() / 2] * 1e3,
            times[0] * 1e3,
            cpu[cpu.len() / 2] * 1e3,
            cpu[0] * 1e3
        );
    }
}
