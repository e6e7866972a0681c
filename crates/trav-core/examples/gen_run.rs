//! Runs the generative pipeline over raw RGB frames, for profiling
//! (`perf`, `valgrind --tool=callgrind`): prints the median of each stage
//! and of the whole call, and the frames per second over the run.
//!
//! `cargo run --release -p trav-core --example gen_run -- WxH ROUNDS [--static] [--batch=N] [--fh-only] FILE.rgb`
//! (the file holds any number of `W·H·3`-byte frames, row-major interleaved
//! RGB). Temporal mode (one EM step per frame) unless `--static`;
//! `--batch=N` runs `N` frames per `run_batch` call (frames in parallel on
//! rayon's pool, `RAYON_NUM_THREADS`), else one `run` per frame.

mod common;

use std::time::Instant;

use trav_core::generative::pipeline::{GenerativePipeline, PipelineParams};
use trav_core::superpixels::felzenszwalb::Felzenszwalb;
use trav_core::ImageU8;

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let usage = "usage: gen_run WxH ROUNDS [--static] FILE.rgb";
    let (w, h, rounds) = common::size_and_count(&args, usage);
    let temporal = !args.iter().any(|a| a == "--static");
    let batch: usize = args.iter().find_map(|a| a.strip_prefix("--batch=")).map_or(0, |v| v.parse().expect(usage));
    let path = args[2..].iter().find(|a| !a.starts_with("--")).expect(usage);
    let data = std::fs::read(path).expect("readable file");
    let frames: Vec<&[u8]> = data.chunks_exact(w * h * 3).collect();
    let params = PipelineParams { temporal, ..Default::default() };
    let mut pipe = GenerativePipeline::new(params).expect("parameters");
    if args.iter().any(|a| a == "--fh-only") {
        let mut seg = Felzenszwalb::new(Default::default()).expect("parameters");
        let mut labels = vec![0i32; w * h];
        let mut calls = Vec::new();
        for _ in 0..rounds.max(1) {
            for f in &frames {
                let t = Instant::now();
                seg.segment_into(ImageU8::new(f, h, w, 3).expect("W·H·3 bytes"), &mut labels).expect("segmentation");
                calls.push(t.elapsed().as_secs_f64());
            }
        }
        println!("{} frames, Felzenszwalb alone: median {:.3} ms", calls.len(), median(&mut calls) * 1e3);
        return;
    }
    let mut stages: [Vec<f64>; 6] = Default::default();
    let mut calls = Vec::new();
    let t0 = Instant::now();
    if batch > 0 {
        let images: Vec<ImageU8> = frames.iter().map(|f| ImageU8::new(f, h, w, 3).expect("W·H·3 bytes")).collect();
        for _ in 0..rounds.max(1) {
            for chunk in images.chunks(batch) {
                let t = Instant::now();
                pipe.run_batch(chunk, |p| -> trav_core::Result<()> {
                    let s = p.timings();
                    for (v, x) in stages.iter_mut().zip([s.superpixels, s.descriptors, s.cues, s.em, s.paint, s.total]) {
                        v.push(x);
                    }
                    Ok(())
                })
                .expect("pipeline");
                calls.push(t.elapsed().as_secs_f64() / chunk.len() as f64);
            }
        }
    }
    for _ in 0..if batch > 0 { 0 } else { rounds.max(1) } {
        for f in &frames {
            let image = ImageU8::new(f, h, w, 3).expect("W·H·3 bytes");
            let t = Instant::now();
            pipe.run(image).expect("pipeline");
            calls.push(t.elapsed().as_secs_f64());
            let s = pipe.timings();
            for (v, x) in stages.iter_mut().zip([s.superpixels, s.descriptors, s.cues, s.em, s.paint, s.total]) {
                v.push(x);
            }
        }
    }
    let fps = stages[5].len() as f64 / t0.elapsed().as_secs_f64();
    let names = ["superpixels", "descriptors", "cues", "em", "paint", "total"];
    let parts: Vec<String> = names.iter().zip(stages.iter_mut()).map(|(n, v)| format!("{n} {:.3}", median(v) * 1e3)).collect();
    println!("{} frames: {} ms; call {:.3} ms per frame; {fps:.0} frames/s", stages[5].len(), parts.join(", "), median(&mut calls) * 1e3);
}
