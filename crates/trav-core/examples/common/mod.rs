//! What the profiling examples (`fh_run`, `slic_run`, `gen_run`) share:
//! their leading `WxH COUNT` arguments and the hash of a label map.

/// `(width, height, count)` from the first two arguments `WxH COUNT`;
/// panics with `usage` when they are missing or malformed.
pub fn size_and_count(args: &[String], usage: &str) -> (usize, usize, usize) {
    let (w, h) = args.first().and_then(|s| s.split_once('x')).expect(usage);
    let (w, h): (usize, usize) = (w.parse().expect(usage), h.parse().expect(usage));
    let count: usize = args.get(1).and_then(|s| s.parse().ok()).expect(usage);
    (w, h, count)
}

/// FNV-1a over the labels, to tell at a glance whether a change kept every label.
#[allow(dead_code)] // gen_run prints timings only
pub fn label_hash(labels: &[i32]) -> u64 {
    labels.iter().fold(0xcbf2_9ce4_8422_2325_u64, |h, &l| (h ^ l as u32 as u64).wrapping_mul(0x100_0000_01b3))
}
