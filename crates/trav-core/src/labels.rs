//! Label maps: the common output of every superpixel method.
//!
//! A label map is a row-major `height × width` array of `i32`, with labels
//! contiguous from 0. These helpers relabel, count and check connectivity.

use crate::error::{Result, TravError};
use crate::fallible::{try_push, try_vec, try_zeroed};

/// Pixel neighbourhood used when talking about connected regions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Connectivity {
    /// Left, right, up, down.
    Four,
    /// The four above plus the diagonals.
    Eight,
}

/// Renumbers `labels` in place so that labels are contiguous from 0 in order
/// of first appearance in raster order. Returns the number of labels.
///
/// Negative labels are treated like any other value.
pub fn relabel_sequential(labels: &mut [i32]) -> usize {
    use std::collections::HashMap;
    let mut map: HashMap<i32, i32> = HashMap::new();
    for l in labels.iter_mut() {
        let next = map.len() as i32;
        *l = *map.entry(*l).or_insert(next);
    }
    map.len()
}

/// Renumbers labels known to lie in `[0, bound)` so that they are contiguous
/// from 0 in raster order of first appearance, leaving negative labels (masked
/// pixels) unchanged. Returns the number of labels. A table of `bound`
/// entries replaces the hash map of [`relabel_sequential`].
///
/// # Errors
/// [`TravError::OutOfMemory`] when the table cannot be allocated.
///
/// # Panics
/// If a label is `>= bound` (callers guarantee the bound).
pub fn compact_labels(labels: &mut [i32], bound: usize) -> Result<usize> {
    let mut map = try_vec("relabelling: the table of labels", bound, -1i32)?;
    let mut next = 0i32;
    for l in labels.iter_mut() {
        if *l < 0 {
            continue;
        }
        let m = &mut map[*l as usize];
        if *m < 0 {
            *m = next;
            next += 1;
        }
        *l = *m;
    }
    Ok(next as usize)
}

/// Number of distinct labels, assuming labels are contiguous from 0
/// (the maximum plus one; 0 for an empty map).
pub fn count_labels(labels: &[i32]) -> usize {
    // In i64: the largest i32 label, 2³¹ − 1, would overflow `m + 1`.
    labels.iter().copied().max().map_or(0, |m| (m as i64 + 1).max(0) as usize)
}

/// Checks that `labels` (height × width) is contiguous from 0 and that every
/// label forms a single connected region under `connectivity`.
///
/// Returns the number of labels on success.
///
/// # Errors
/// [`TravError::InvalidData`] describing the first violation found;
/// [`TravError::OutOfMemory`] when the check's buffers cannot be allocated.
pub fn check_label_map(labels: &[i32], height: usize, width: usize, connectivity: Connectivity) -> Result<usize> {
    if labels.len() != height * width {
        return Err(TravError::shape(
            "labels",
            format!("{} values for {height}x{width}", height * width),
            labels.len(),
        ));
    }
    let n = count_labels(labels);
    if labels.iter().any(|&l| l < 0) {
        return Err(TravError::data("labels", "negative label found"));
    }
    const WHAT: &str = "label map check: the visited pixels";
    let mut seen = try_zeroed::<bool>(WHAT, n)?;
    let mut visited = try_zeroed::<bool>(WHAT, labels.len())?;
    let mut stack = Vec::new();
    for start in 0..labels.len() {
        if visited[start] {
            continue;
        }
        let l = labels[start];
        if seen[l as usize] {
            return Err(TravError::data(
                "labels",
                format!("label {l} is split into more than one connected region"),
            ));
        }
        seen[l as usize] = true;
        visited[start] = true;
        try_push(WHAT, &mut stack, start)?;
        while let Some(i) = stack.pop() {
            let (y, x) = ((i / width) as isize, (i % width) as isize);
            for (dy, dx) in neighbour_offsets(connectivity) {
                let (ny, nx) = (y + dy, x + dx);
                if ny < 0 || nx < 0 || ny >= height as isize || nx >= width as isize {
                    continue;
                }
                let j = ny as usize * width + nx as usize;
                if !visited[j] && labels[j] == l {
                    visited[j] = true;
                    try_push(WHAT, &mut stack, j)?;
                }
            }
        }
    }
    if let Some(missing) = seen.iter().position(|s| !s) {
        return Err(TravError::data(
            "labels",
            format!("labels are not contiguous: {missing} is missing below the maximum {}", n - 1),
        ));
    }
    Ok(n)
}

/// Paints per-region values onto pixels: `out[i] = values[labels[i]]`, and
/// `fill` where the label is negative (no region). Rows of `width` pixels are
/// painted in parallel (the result does not depend on the thread count).
///
/// # Errors
/// [`TravError::InvalidShape`] when `labels` and `out` differ in length;
/// [`TravError::InvalidData`] for a label `>= values.len()` (nothing is
/// guaranteed about `out` then).
pub fn paint<T: Copy + Send + Sync>(labels: &[i32], values: &[T], fill: T, width: usize, out: &mut [T]) -> Result<()> {
    use rayon::prelude::*;
    if labels.len() != out.len() {
        return Err(TravError::shape("labels", format!("{} labels", out.len()), labels.len()));
    }
    let n = values.len();
    let w = width.max(1);
    let bad = out
        .par_chunks_mut(w)
        .zip(labels.par_chunks(w))
        .with_min_len(crate::MIN_TASK_PIXELS.div_ceil(w))
        .map(|(o, l)| {
            for (o, &l) in o.iter_mut().zip(l) {
                *o = if l < 0 {
                    fill
                } else {
                    match values.get(l as usize) {
                        Some(&v) => v,
                        None => return Some(l),
                    }
                };
            }
            None
        })
        .reduce(|| None, |a, b| a.or(b));
    match bad {
        Some(l) => Err(TravError::data("labels", format!("label {l} has no value ({n} regions)"))),
        None => Ok(()),
    }
}

fn neighbour_offsets(c: Connectivity) -> &'static [(isize, isize)] {
    const FOUR: [(isize, isize); 4] = [(-1, 0), (1, 0), (0, -1), (0, 1)];
    const EIGHT: [(isize, isize); 8] = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)];
    match c {
        Connectivity::Four => &FOUR,
        Connectivity::Eight => &EIGHT,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_up_to_the_largest_label() {
        assert_eq!(count_labels(&[]), 0);
        assert_eq!(count_labels(&[-1, -1]), 0);
        assert_eq!(count_labels(&[0, 4, -1, 2]), 5);
        assert_eq!(count_labels(&[i32::MAX]), 1 << 31); // `m + 1` overflowed i32
    }

    #[test]
    fn relabels_in_raster_order() {
        let mut l = vec![7, 7, 3, 3, 9, 7];
        assert_eq!(relabel_sequential(&mut l), 3);
        assert_eq!(l, vec![0, 0, 1, 1, 2, 0]);
    }

    #[test]
    fn compacts_bounded_labels_keeping_masked() {
        let mut l = vec![5, 5, -1, 2, 9, 2, -1];
        assert_eq!(compact_labels(&mut l, 10).unwrap(), 3);
        assert_eq!(l, vec![0, 0, -1, 1, 2, 1, -1]);
    }

    #[test]
    fn connectivity_depends_on_neighbourhood() {
        // 0 1
        // 1 0   -> label 0 is diagonal-only connected
        let l = vec![0, 1, 1, 0];
        assert!(check_label_map(&l, 2, 2, Connectivity::Four).is_err());
        assert_eq!(check_label_map(&l, 2, 2, Connectivity::Eight).unwrap(), 2);
    }

    #[test]
    fn paint_fills_and_checks_labels() {
        let mut out = [0.0f32; 4];
        paint(&[0, 1, -1, 1], &[0.25f32, 0.75], 9.0, 2, &mut out).unwrap();
        assert_eq!(out, [0.25, 0.75, 9.0, 0.75]);
        assert!(paint(&[0, 2, 0, 0], &[0.25f32, 0.75], 9.0, 2, &mut out).is_err());
        assert!(paint(&[0, 1], &[0.25f32, 0.75], 9.0, 2, &mut out).is_err());
    }

    #[test]
    fn detects_gaps() {
        let l = vec![0, 0, 2, 2];
        assert!(check_label_map(&l, 2, 2, Connectivity::Four).is_err());
    }
}
