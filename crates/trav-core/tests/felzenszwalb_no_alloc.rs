//! A `Felzenszwalb` segmenter reused on frames of one size allocates
//! nothing after the first frame (the generative model runs it on every
//! 160×120 frame). Its own test binary: it counts allocations with a global
//! allocator, per thread, so that nothing else in the process interferes.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use trav_core::superpixels::felzenszwalb::{Felzenszwalb, FelzenszwalbParams};
use trav_core::ImageU8;

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn count() {
    // `try_with`: the thread-local may be gone while a thread exits.
    let _ = ALLOCATIONS.try_with(|n| n.set(n.get() + 1));
}

// SAFETY: forwards every call to the system allocator unchanged.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        System.alloc(layout)
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        System.alloc_zeroed(layout)
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        System.realloc(ptr, layout, new_size)
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        System.dealloc(ptr, layout)
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

/// A textured frame: gradients, blocks and hash noise, varying with `seed`.
fn frame(h: usize, w: usize, seed: u32) -> Vec<u8> {
    let mut v = Vec::with_capacity(h * w * 3);
    for y in 0..h {
        for x in 0..w {
            let hash = ((x as u32).wrapping_mul(73_856_093) ^ (y as u32).wrapping_mul(19_349_663) ^ seed)
                .wrapping_mul(2_654_435_761);
            let block = (((x / (7 + seed as usize % 5)) + (y / 9)) % 3) as u32 * 60;
            for c in 0..3u32 {
                v.push(((block + ((hash >> (8 * c)) & 31) + x as u32 * (c + 1) / 4) % 256) as u8);
            }
        }
    }
    v
}

#[test]
fn frames_of_one_size_allocate_nothing_after_the_first() {
    for (h, w, grey) in [(120usize, 160usize, false), (120, 160, true), (61, 83, false)] {
        let frames: Vec<Vec<u8>> = (0..6).map(|s| frame(h, w, s)).collect();
        let params = FelzenszwalbParams { grey, ..Default::default() };
        let mut seg = Felzenszwalb::new(params).unwrap();
        let mut labels = vec![0i32; h * w];
        seg.segment_into(ImageU8::new(&frames[0], h, w, 3).unwrap(), &mut labels).unwrap();
        let mut regions = Vec::with_capacity(frames.len());
        let before = allocations();
        for f in &frames[1..] {
            regions.push(seg.segment_into(ImageU8::new(f, h, w, 3).unwrap(), &mut labels).unwrap());
        }
        let during = allocations() - before;
        assert_eq!(during, 0, "{h}x{w} grey={grey}: {during} allocations over {} frames", frames.len() - 1);
        // The frames differ, so this is not one cached result five times.
        assert!(regions.iter().any(|&r| r != regions[0]) || regions[0] > 1, "{regions:?}");
    }
}
