//! Connectivity enforcement: every label of a superpixel map becomes one
//! 4-connected region, and fragments that are too small join a neighbour.
//!
//! This is the post-processing step of SLIC (Achanta et al., 2012: "enforce
//! connectivity by relabeling disjoint segments with the labels of the
//! largest neighboring cluster"; their code, like scikit-image's and
//! fast-slic's, gives a small fragment the label of a neighbour met earlier
//! in raster order). Unlike scikit-image, the main body of a superpixel is
//! never merged away, however small: only disjoint fragments are.
//!
//! The pass works on horizontal runs of equal labels rather than on pixels:
//! runs are found row by row in parallel, joined with a union–find over
//! vertically overlapping runs of the same label (4-connectivity), and the
//! output is painted run by run. The merging decisions are taken by one
//! thread in a fixed order (raster order, or rounds decided from the state
//! before each), so the result does not depend on the number of threads.

use rayon::prelude::*;

use super::runs::for_each_run;
use crate::error::Result;
use crate::fallible::{try_collect, try_push, try_reserve, try_to_vec, try_vec, try_with_capacity, try_zeroed};

/// What the pass's buffers are called in an out-of-memory error.
const WHAT: &str = "connectivity enforcement: the runs of the label map";

/// A horizontal run `[x0, x1)` of one label in one row.
#[derive(Debug, Clone, Copy)]
struct Run {
    x0: u32,
    x1: u32,
    label: i32,
}

const NONE: u32 = u32::MAX;

/// Where a fragment smaller than the minimum size goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FragmentMerge {
    /// Into the component of the pixel left of (else above) the fragment's
    /// first pixel, which starts earlier in raster order: the rule of the
    /// SLIC authors' reference code and fast-slic (scikit-image takes an
    /// earlier neighbour met during its flood fill). The default: on the project's labelled images it gives
    /// equal or better boundary recall and undersegmentation error than
    /// [`FragmentMerge::Largest`] (see `docs/slic.md`).
    #[default]
    Earlier,
    /// Into the largest adjacent kept component (a superpixel's body or a
    /// component of at least `min_size` pixels), as the SLIC paper's text
    /// states ("relabeling disjoint segments with the labels of the largest
    /// neighboring cluster"); ties go to the component starting earlier in
    /// raster order. A fragment touching only other fragments joins, among
    /// the kept components its neighbouring fragments joined one step
    /// earlier, the largest (see [`enforce_connectivity`]). Fragments never
    /// keep a label of their own, except a group of them enclosed by masked
    /// pixels with no kept component inside, which becomes one label.
    Largest,
}

/// Relabels `labels` (`height × width`, row-major) so that each label is one
/// 4-connected region, merging small fragments, and returns the number of
/// labels.
///
/// Each 4-connected region of equal input label is a *component*. The
/// largest component of each input label (the body of its superpixel; ties:
/// the earliest in raster order) and every component of at least `min_size`
/// pixels keep a label of their own; the other components, the small
/// disjoint fragments, join a neighbour chosen by `rule` ([`FragmentMerge`]). With
/// [`FragmentMerge::Earlier`], components are visited in raster order of
/// their first pixel and a fragment takes the final label of the component
/// holding the pixel left of its first pixel or, if that one is outside the
/// image or masked, the pixel above it. When both are, it takes the first
/// neighbouring component starting earlier in raster order that is left of
/// or above one of its runs; with none at all — only possible for the
/// image's first component or beside masked pixels — it keeps a label of
/// its own.
///
/// With [`FragmentMerge::Largest`], kept components rank by size, then by
/// earliness in raster order (of their first pixel). A fragment 4-adjacent
/// to kept components joins the highest-ranked of them (round 1). A
/// fragment adjacent to none is decided in round `k` > 1 if one of its
/// neighbouring fragments was decided in round `k − 1`: it joins the
/// highest-ranked kept component among those its neighbours decided in
/// round `k − 1` joined. Each round is decided from the state before it, so
/// the result does not depend on any visiting order. Without a mask every
/// fragment is reached (each input label's body is kept), so every output
/// label holds exactly one kept component; with a mask, fragments that no
/// round reaches (regions of fragments cut off by masked pixels) become one
/// label per 4-connected group.
///
/// Negative labels mark pixels outside a mask: they are left unchanged and
/// belong to no component. The output labels are contiguous from 0, in
/// raster order of first appearance.
///
/// # Errors
/// [`crate::TravError::OutOfMemory`] when the runs and the tables over
/// them (about 40 bytes a run) cannot be allocated; `labels` is unchanged
/// then.
pub fn enforce_connectivity(
    labels: &mut [i32],
    height: usize,
    width: usize,
    min_size: usize,
    rule: FragmentMerge,
) -> Result<usize> {
    debug_assert_eq!(labels.len(), height * width);
    if labels.is_empty() {
        return Ok(0);
    }
    let (runs, row_start) = find_runs(labels, height, width)?;
    let root = join_runs(&runs, &row_start)?;
    let n_runs = runs.len();

    let mut size = try_zeroed::<usize>(WHAT, n_runs)?;
    for (r, run) in runs.iter().enumerate() {
        size[root[r] as usize] += (run.x1 - run.x0) as usize;
    }
    let keep = kept_components(&runs, &root, &size, min_size)?;
    let final_label = match rule {
        FragmentMerge::Earlier => merge_into_earlier(&runs, &row_start, &root, &keep)?,
        FragmentMerge::Largest => merge_into_largest(&runs, &row_start, &root, &size, &keep)?,
    };
    let next = final_label.iter().copied().max().map_or(0, |m| m + 1);

    // Paint, row by row.
    labels.par_chunks_mut(width).enumerate().for_each(|(y, row)| {
        for r in row_start[y]..row_start[y + 1] {
            let run = runs[r];
            let l = final_label[root[r] as usize];
            row[run.x0 as usize..run.x1 as usize].fill(l);
        }
    });
    Ok(next as usize)
}

/// Runs of every row (masked pixels, label < 0, skipped), flattened in
/// raster order, with the index of each row's first run (`height + 1`
/// entries).
fn find_runs(labels: &[i32], height: usize, width: usize) -> Result<(Vec<Run>, Vec<usize>)> {
    let mut per_row: Vec<Vec<Run>> = try_vec(WHAT, height, Vec::new())?;
    per_row.par_iter_mut().zip(labels.par_chunks(width)).try_for_each(|(out, row)| {
        try_reserve(WHAT, out, 32)?;
        let mut grown = Ok(());
        for_each_run(row, |x0, x1| {
            if row[x0] >= 0 && grown.is_ok() {
                grown = try_push(WHAT, out, Run { x0: x0 as u32, x1: x1 as u32, label: row[x0] });
            }
        });
        grown
    })?;
    let mut row_start = try_with_capacity(WHAT, height + 1)?;
    let mut runs = try_with_capacity(WHAT, per_row.iter().map(Vec::len).sum())?;
    for r in &per_row {
        row_start.push(runs.len());
        runs.extend_from_slice(r);
    }
    row_start.push(runs.len());
    Ok((runs, row_start))
}

/// Calls `f(i, j)` for every run `i` of the previous row that overlaps run
/// `j` of the current row (sharing at least one column), in order.
#[inline]
fn for_each_overlap(
    runs: &[Run],
    above: std::ops::Range<usize>,
    here: std::ops::Range<usize>,
    mut f: impl FnMut(usize, usize),
) {
    let mut i = above.start;
    for j in here {
        let b = runs[j];
        while i < above.end && runs[i].x1 <= b.x0 {
            i += 1;
        }
        let mut k = i;
        while k < above.end && runs[k].x0 < b.x1 {
            f(k, j);
            k += 1;
        }
    }
}

/// Union–find over runs: vertically overlapping runs of one label are one
/// component. Returns each run's root, the first run (in raster order) of
/// its component.
fn join_runs(runs: &[Run], row_start: &[usize]) -> Result<Vec<u32>> {
    let mut parent: Vec<u32> = try_collect(WHAT, 0..runs.len() as u32)?;
    fn find(parent: &mut [u32], mut x: u32) -> u32 {
        while parent[x as usize] != x {
            let p = parent[x as usize];
            parent[x as usize] = parent[p as usize];
            x = parent[x as usize];
        }
        x
    }
    for y in 1..row_start.len() - 1 {
        for_each_overlap(runs, row_start[y - 1]..row_start[y], row_start[y]..row_start[y + 1], |i, j| {
            if runs[i].label == runs[j].label {
                let (a, b) = (find(&mut parent, i as u32), find(&mut parent, j as u32));
                // Union by smaller index keeps parent[x] <= x, so that the
                // root is the component's first run.
                if a < b {
                    parent[b as usize] = a;
                } else if b < a {
                    parent[a as usize] = b;
                }
            }
        });
    }
    // parent[r] <= r: one forward pass resolves every root.
    let mut root = parent;
    for r in 0..root.len() {
        let p = root[r] as usize;
        root[r] = root[p];
    }
    Ok(root)
}

/// The component of the pixel left of run `r`'s first pixel, or else of the
/// pixel above it (both start earlier in raster order); `None` if both are
/// outside the image or masked.
fn first_pixel_neighbour(runs: &[Run], row_start: &[usize], root: &[u32], r: usize) -> Option<u32> {
    let y = row_start.partition_point(|&s| s <= r) - 1;
    let run = runs[r];
    if r > row_start[y] && runs[r - 1].x1 == run.x0 {
        return Some(root[r - 1]);
    }
    if y > 0 {
        let above = &runs[row_start[y - 1]..row_start[y]];
        let i = above.partition_point(|a| a.x1 <= run.x0);
        if i < above.len() && above[i].x0 <= run.x0 {
            return Some(root[row_start[y - 1] + i]);
        }
    }
    None
}

/// For each component (indexed by its root), the root of the first
/// component met left of or above one of its runs that starts earlier in
/// raster order; `NONE` if there is none.
fn earlier_neighbours(runs: &[Run], row_start: &[usize], root: &[u32]) -> Result<Vec<u32>> {
    let mut adjacent = try_vec(WHAT, runs.len(), NONE)?;
    for y in 0..row_start.len() - 1 {
        let here = row_start[y]..row_start[y + 1];
        // Left neighbours.
        for j in here.clone() {
            let c = root[j];
            if adjacent[c as usize] != NONE || j == here.start {
                continue;
            }
            if runs[j - 1].x1 == runs[j].x0 && root[j - 1] < c {
                adjacent[c as usize] = root[j - 1];
            }
        }
        if y == 0 {
            continue;
        }
        for_each_overlap(runs, row_start[y - 1]..row_start[y], here, |i, j| {
            let c = root[j];
            if adjacent[c as usize] == NONE && root[i] < c {
                adjacent[c as usize] = root[i];
            }
        });
    }
    Ok(adjacent)
}

/// Which components keep a label of their own (indexed by root): those of
/// at least `min_size` pixels, and the largest component of each input label
/// (ties: the earliest), the body of its superpixel.
fn kept_components(runs: &[Run], root: &[u32], size: &[usize], min_size: usize) -> Result<Vec<bool>> {
    let mut keep = try_zeroed::<bool>(WHAT, runs.len())?;
    // Largest component per label, by a table when labels are dense (SLIC's
    // are below the number of seeds), else by sorting.
    let bound = runs.iter().map(|r| r.label as usize + 1).max().unwrap_or(0);
    let better = |r: usize, b: usize| size[r] > size[b] || (size[r] == size[b] && r < b);
    if bound <= 4 * runs.len() + 64 {
        let mut best = try_vec(WHAT, bound, u32::MAX)?;
        for r in 0..runs.len() {
            if root[r] as usize != r {
                continue;
            }
            keep[r] = size[r] >= min_size;
            let b = &mut best[runs[r].label as usize];
            if *b == u32::MAX || better(r, *b as usize) {
                *b = r as u32;
            }
        }
        for &b in &best {
            if b != u32::MAX {
                keep[b as usize] = true;
            }
        }
    } else {
        let mut roots: Vec<u32> = Vec::new();
        for r in (0..runs.len() as u32).filter(|&r| root[r as usize] == r) {
            try_push(WHAT, &mut roots, r)?;
        }
        for &r in &roots {
            keep[r as usize] = size[r as usize] >= min_size;
        }
        roots.sort_unstable_by_key(|&r| (runs[r as usize].label, std::cmp::Reverse(size[r as usize]), r));
        let mut previous = None;
        for &r in &roots {
            let label = runs[r as usize].label;
            if previous != Some(label) {
                keep[r as usize] = true;
                previous = Some(label);
            }
        }
    }
    Ok(keep)
}

/// [`FragmentMerge::Earlier`]: final label of each component (indexed by
/// root; other entries unused), decided in order of first runs.
fn merge_into_earlier(runs: &[Run], row_start: &[usize], root: &[u32], keep: &[bool]) -> Result<Vec<i32>> {
    // The full scan is needed only for fragments whose first pixel has no
    // neighbour on its left or above (the image's first pixel, mask edges).
    let mut scanned: Option<Vec<u32>> = None;
    let mut final_label = try_vec(WHAT, runs.len(), -1i32)?;
    let mut next = 0i32;
    for r in 0..runs.len() {
        if root[r] as usize != r {
            continue;
        }
        let adj = if keep[r] {
            NONE
        } else if let Some(adj) = first_pixel_neighbour(runs, row_start, root, r) {
            adj
        } else {
            match &scanned {
                Some(scan) => scan[r],
                None => scanned.insert(earlier_neighbours(runs, row_start, root)?)[r],
            }
        };
        final_label[r] = if keep[r] || adj == NONE {
            next += 1;
            next - 1
        } else {
            // `adj` starts earlier, so its final label is known.
            final_label[adj as usize]
        };
    }
    Ok(final_label)
}

/// [`FragmentMerge::Largest`]: final label of each component (indexed by
/// root; other entries unused), by the rounds of [`enforce_connectivity`].
/// Linear in the number of runs and of their contacts: no sorting, and each
/// fragment's neighbour list is walked once after it is decided.
fn merge_into_largest(runs: &[Run], row_start: &[usize], root: &[u32], size: &[usize], keep: &[bool]) -> Result<Vec<i32>> {
    let n = runs.len();
    // Kept components rank by size, then earliness (smaller root).
    let ranks_above = |c: u32, d: u32| {
        d == NONE || size[c as usize] > size[d as usize] || (size[c as usize] == size[d as usize] && c < d)
    };
    // Fragments, numbered in raster order; `slot` maps a root to its number.
    let mut slot = try_vec(WHAT, n, NONE)?;
    let mut fragments = Vec::new();
    for c in 0..n {
        if root[c] as usize == c && !keep[c] {
            slot[c] = fragments.len() as u32;
            try_push(WHAT, &mut fragments, c as u32)?;
        }
    }
    // Each fragment's highest-ranked kept neighbour (its round-1 decision),
    // and its contacts with other fragments (with repeats), found from the
    // fragment's own runs: the runs beside them and those overlapping them
    // in the rows above and below. Fragments are a small part of a frame,
    // and rows without fragment runs cost one test per run.
    let mut target = try_vec(WHAT, fragments.len(), NONE)?;
    let mut contacts: Vec<(u32, u32)> = Vec::new();
    let rows = row_start.len() - 1;
    for y in 0..rows {
        // Where the scans of the rows above and below stand: fragment runs
        // come left to right, so these only move forward.
        let mut at = [row_start[y.saturating_sub(1)], row_start[(y + 1).min(rows)]];
        for r in row_start[y]..row_start[y + 1] {
            let s = slot[root[r] as usize];
            if s == NONE {
                continue;
            }
            let run = runs[r];
            let mut touch = |d: u32| {
                if keep[d as usize] {
                    if ranks_above(d, target[s as usize]) {
                        target[s as usize] = d;
                    }
                } else if d != root[r] {
                    return try_push(WHAT, &mut contacts, (s, slot[d as usize]));
                }
                Ok(())
            };
            if r > row_start[y] && runs[r - 1].x1 == run.x0 {
                touch(root[r - 1])?;
            }
            if r + 1 < row_start[y + 1] && runs[r + 1].x0 == run.x1 {
                touch(root[r + 1])?;
            }
            for (side, other) in [y.wrapping_sub(1), y + 1].into_iter().enumerate() {
                if other >= rows {
                    continue;
                }
                let hi = row_start[other + 1];
                let mut k = at[side];
                while k < hi && runs[k].x1 <= run.x0 {
                    k += 1;
                }
                at[side] = k;
                while k < hi && runs[k].x0 < run.x1 {
                    touch(root[k])?;
                    k += 1;
                }
            }
        }
    }
    // Neighbour lists, by a counting sort of the contacts.
    let mut start = try_zeroed::<u32>(WHAT, fragments.len() + 1)?;
    for &(s, _) in &contacts {
        start[s as usize + 1] += 1;
    }
    for i in 0..fragments.len() {
        start[i + 1] += start[i];
    }
    let mut fill = try_to_vec(WHAT, &start)?;
    let mut adjacent = try_zeroed::<u32>(WHAT, contacts.len())?;
    for &(s, t) in &contacts {
        adjacent[fill[s as usize] as usize] = t;
        fill[s as usize] += 1;
    }
    drop(contacts);
    let neighbours = |s: u32| &adjacent[start[s as usize] as usize..start[s as usize + 1] as usize];

    // Rounds: `frontier` holds the fragments decided in the last round; each
    // round reads only decisions taken before it.
    let mut frontier: Vec<u32> = Vec::new();
    for s in (0..fragments.len() as u32).filter(|&s| target[s as usize] != NONE) {
        try_push(WHAT, &mut frontier, s)?;
    }
    let mut offered = try_vec(WHAT, fragments.len(), NONE)?;
    let mut next = Vec::new();
    while !frontier.is_empty() {
        for &f in &frontier {
            let t = target[f as usize];
            for &g in neighbours(f) {
                if target[g as usize] != NONE {
                    continue;
                }
                if offered[g as usize] == NONE {
                    try_push(WHAT, &mut next, g)?;
                    offered[g as usize] = t;
                } else if ranks_above(t, offered[g as usize]) {
                    offered[g as usize] = t;
                }
            }
        }
        for &g in &next {
            target[g as usize] = offered[g as usize];
        }
        std::mem::swap(&mut frontier, &mut next);
        next.clear();
    }
    // Fragments no round reached (cut off by the mask): one label per
    // 4-connected group, represented by its first fragment.
    let mut stack = Vec::new();
    for s in 0..fragments.len() {
        if target[s] != NONE {
            continue;
        }
        target[s] = fragments[s];
        try_push(WHAT, &mut stack, s as u32)?;
        while let Some(f) = stack.pop() {
            for &g in neighbours(f) {
                if target[g as usize] == NONE {
                    target[g as usize] = fragments[s];
                    try_push(WHAT, &mut stack, g)?;
                }
            }
        }
    }

    // Labels in raster order of each group's first pixel: the group's first
    // component is the first of its members met in root order.
    let mut group_label = try_vec(WHAT, n, -1i32)?;
    let mut final_label = try_vec(WHAT, n, -1i32)?;
    let mut next_label = 0i32;
    for c in 0..n {
        if root[c] as usize != c {
            continue;
        }
        let t = if keep[c] { c } else { target[slot[c] as usize] as usize };
        if group_label[t] < 0 {
            group_label[t] = next_label;
            next_label += 1;
        }
        final_label[c] = group_label[t];
    }
    Ok(final_label)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::labels::{check_label_map, Connectivity};

    fn run(labels: &[i32], h: usize, w: usize, min_size: usize) -> (Vec<i32>, usize) {
        let mut l = labels.to_vec();
        let n = enforce_connectivity(&mut l, h, w, min_size, FragmentMerge::Earlier).unwrap();
        (l, n)
    }

    #[test]
    fn splits_disconnected_label_into_components() {
        // Label 0 appears in two separate places.
        #[rustfmt::skip]
        let l = [
            0, 0, 1, 0,
            0, 0, 1, 0,
            1, 1, 1, 0,
        ];
        let (out, n) = run(&l, 3, 4, 0);
        #[rustfmt::skip]
        let want = [
            0, 0, 1, 2,
            0, 0, 1, 2,
            1, 1, 1, 2,
        ];
        assert_eq!(out, want);
        assert_eq!(n, 3);
        check_label_map(&out, 3, 4, Connectivity::Four).unwrap();
    }

    #[test]
    fn diagonal_contact_is_not_connected() {
        // 0 1
        // 1 0   -> four single-pixel components
        let l = [0, 1, 1, 0];
        let (out, n) = run(&l, 2, 2, 0);
        assert_eq!(out, [0, 1, 2, 3]);
        assert_eq!(n, 4);
    }

    #[test]
    fn small_fragment_joins_earlier_neighbour() {
        // The lone 1 is a fragment of label 1 (its body, size 4, is on the
        // right): it joins the 0-region on its left. The 3-region (size 2)
        // is the body of label 3 and stays.
        #[rustfmt::skip]
        let l = [
            0, 0, 0, 1, 1,
            0, 1, 0, 1, 1,
            0, 0, 0, 3, 3,
        ];
        let (out, n) = run(&l, 3, 5, 3);
        #[rustfmt::skip]
        let want = [
            0, 0, 0, 1, 1,
            0, 0, 0, 1, 1,
            0, 0, 0, 2, 2,
        ];
        assert_eq!(out, want);
        assert_eq!(n, 3);
    }

    #[test]
    fn fragment_starting_at_left_edge_joins_region_above() {
        #[rustfmt::skip]
        let l = [
            0, 0, 0, 5,
            5, 0, 0, 5,
            0, 0, 0, 5,
        ];
        let (out, n) = run(&l, 3, 4, 2);
        assert_eq!(out, [0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1]);
        assert_eq!(n, 2);
    }

    #[test]
    fn fragment_beside_the_mask_without_earlier_neighbour_keeps_a_label() {
        // The fragment of 2 at (1, 1) has masked pixels on its left and
        // above; its other neighbours start later: it stays on its own.
        #[rustfmt::skip]
        let l = [
            -1, -1, 0, 0,
            -1,  2, 0, 0,
             1,  1, 1, 0,
             2,  2, 2, 2,
        ];
        let (out, n) = run(&l, 4, 4, 3);
        #[rustfmt::skip]
        let want = [
            -1, -1, 0, 0,
            -1,  1, 0, 0,
             2,  2, 2, 0,
             3,  3, 3, 3,
        ];
        assert_eq!((out, n), (want.to_vec(), 4));
    }

    #[test]
    fn sparse_label_values_are_handled_like_dense_ones() {
        // Huge label values take the sorting path; the result must be the
        // same as with small ones.
        let dense = [0, 0, 1, 0, 2, 2, 1, 1];
        let sparse: Vec<i32> = dense.iter().map(|&v| v * 100_000_000).collect();
        assert_eq!(run(&dense, 2, 4, 2), run(&sparse, 2, 4, 2));
    }

    #[test]
    fn body_of_a_superpixel_is_kept_however_small() {
        let (out, n) = run(&[0, 0, 0, 0, 1], 1, 5, 3);
        assert_eq!((out, n), (vec![0, 0, 0, 0, 1], 2));
    }

    #[test]
    fn cascade_of_small_fragments_ends_in_a_kept_label() {
        // Fragments of 1 (index 3) and 2 (index 4): the first joins the
        // 0-region on its left, the second the first, hence 0 too.
        let l = [0, 0, 0, 1, 2, 3, 3, 1, 1, 1, 2, 2, 2];
        let (out, n) = run(&l, 1, 13, 2);
        assert_eq!(out, [0, 0, 0, 0, 0, 1, 1, 2, 2, 2, 3, 3, 3]);
        assert_eq!(n, 4);
    }

    #[test]
    fn largest_rule_joins_the_largest_neighbour() {
        // The lone 2 (a fragment: label 2's body is the bottom row) touches
        // the 0-region (size 5, earlier), the 1-region (size 6) and the
        // 3-region (size 3): it joins 1 under Largest, 0 under Earlier.
        #[rustfmt::skip]
        let l = [
            0, 0, 0, 1, 1,
            0, 0, 2, 1, 1,
            3, 3, 3, 1, 1,
            2, 2, 2, 2, 2,
        ];
        let mut a = l.to_vec();
        let n = enforce_connectivity(&mut a, 4, 5, 2, FragmentMerge::Largest).unwrap();
        #[rustfmt::skip]
        let want = [
            0, 0, 0, 1, 1,
            0, 0, 1, 1, 1,
            2, 2, 2, 1, 1,
            3, 3, 3, 3, 3,
        ];
        assert_eq!((a, n), (want.to_vec(), 4));
        let (b, _) = run(&l, 4, 5, 2);
        assert_eq!(b[7], 0);
    }

    #[test]
    fn largest_rule_follows_fragments_and_joins_enclosed_ones() {
        // Masked pixels (-1) isolate the top row. There, the fragment of 2
        // (size 2) touches the body of 1 (size 4) and joins it in round 1;
        // the fragment of 3 (size 1) only touches the fragment of 2 and
        // follows it in round 2.
        #[rustfmt::skip]
        let l = [
             1,  1,  1,  1,  2,  2,  3,
            -1, -1, -1, -1, -1, -1, -1,
             2,  2,  2,  3,  3,  3,  3,
        ];
        let mut a = l.to_vec();
        let n = enforce_connectivity(&mut a, 3, 7, 3, FragmentMerge::Largest).unwrap();
        #[rustfmt::skip]
        let want = [
             0,  0,  0,  0,  0,  0,  0,
            -1, -1, -1, -1, -1, -1, -1,
             1,  1,  1,  2,  2,  2,  2,
        ];
        assert_eq!((a, n), (want.to_vec(), 3));
        // Two fragments cut off from every kept component by the mask
        // become one label (under Earlier too: the 7s join the 4).
        #[rustfmt::skip]
        let l = [
             4,  7,  7, -1, -1, -1,
            -1, -1, -1, -1, -1, -1,
             4,  4,  4,  7,  7,  7,
        ];
        for rule in [FragmentMerge::Largest, FragmentMerge::Earlier] {
            let mut b = l.to_vec();
            assert_eq!(enforce_connectivity(&mut b, 3, 6, 5, rule).unwrap(), 3);
            assert_eq!(b, vec![0, 0, 0, -1, -1, -1, -1, -1, -1, -1, -1, -1, 1, 1, 1, 2, 2, 2]);
        }
    }

    #[test]
    fn largest_rule_sends_a_cluster_ringed_by_smaller_fragments_to_a_body() {
        // Bodies: 0 (16 px, the frame on the left), 1 (24 px, right), 2 and
        // 3 (10 px each, bottom). Inside the frame, C1 = the three 1s of row
        // 2 and C2 = the two 0s of row 3 are fragments (3 and 2 px) ringed
        // by one-pixel fragments of 2 and 3; min_size = 7. Round 1: each
        // ring pixel joins the largest body it touches: 1 for (1,5), (2,5),
        // (3,5), (4,5) (24 > 16), 0 for the others; (3,4) touches no body.
        // Round 2: C1 touches ring pixels that joined 0 and (2,5), which
        // joined 1: it joins 1. C2 touches only ring pixels that joined 0
        // (its neighbours C1 and (3,4) are decided in the same round): 0.
        // (3,4) touches (4,4) -> 0 and (3,5) -> 1: it joins 1. The old
        // rule kept C1 (larger than all its neighbours) as a label of its
        // own, with C2 and (3,4): 6 px, below min_size.
        #[rustfmt::skip]
        let l = [
            0, 0, 0, 0, 0, 0, 1, 1, 1, 1,
            0, 2, 3, 2, 3, 2, 1, 1, 1, 1,
            0, 3, 1, 1, 1, 3, 1, 1, 1, 1,
            0, 2, 0, 0, 3, 2, 1, 1, 1, 1,
            0, 3, 2, 3, 2, 3, 1, 1, 1, 1,
            0, 0, 0, 0, 0, 0, 1, 1, 1, 1,
            2, 2, 2, 2, 2, 3, 3, 3, 3, 3,
            2, 2, 2, 2, 2, 3, 3, 3, 3, 3,
        ];
        #[rustfmt::skip]
        let want = [
            0, 0, 0, 0, 0, 0, 1, 1, 1, 1,
            0, 0, 0, 0, 0, 1, 1, 1, 1, 1,
            0, 0, 1, 1, 1, 1, 1, 1, 1, 1,
            0, 0, 0, 0, 1, 1, 1, 1, 1, 1,
            0, 0, 0, 0, 0, 1, 1, 1, 1, 1,
            0, 0, 0, 0, 0, 0, 1, 1, 1, 1,
            2, 2, 2, 2, 2, 3, 3, 3, 3, 3,
            2, 2, 2, 2, 2, 3, 3, 3, 3, 3,
        ];
        let mut a = l.to_vec();
        let n = enforce_connectivity(&mut a, 8, 10, 7, FragmentMerge::Largest).unwrap();
        assert_eq!((a.clone(), n), (want.to_vec(), 4));
        assert_eq!(check_label_map(&a, 8, 10, Connectivity::Four).unwrap(), 4);
        // The same map flipped left to right: body 1 is now on the left and
        // 0 on the right; ranks go by size, not position, so C1 and (3,4)
        // still join 1 (24 px), C2 still 0.
        let flip = |m: &[i32]| -> Vec<i32> { m.chunks(10).flat_map(|r| r.iter().rev().copied()).collect() };
        let mut b = flip(&l);
        let n = enforce_connectivity(&mut b, 8, 10, 7, FragmentMerge::Largest).unwrap();
        // Renumbered in raster order: 1 -> 0, 0 -> 1, 3 -> 2, 2 -> 3.
        let renumber = [1, 0, 3, 2];
        let want_flipped: Vec<i32> = flip(&want).iter().map(|&v| renumber[v as usize]).collect();
        assert_eq!((b, n), (want_flipped, 4));
    }

    #[test]
    fn largest_rule_ties_go_to_the_earlier_body() {
        // The middle 2 touches the bodies of 0 (left) and 1 (right), both 3
        // px: it joins 0, which starts earlier. In the bottom row, a fragment
        // of 0 and one of 1, cut off by the mask from every kept component,
        // become one label together.
        #[rustfmt::skip]
        let l = [
             0,  0,  0,  2,  1,  1,  1,
            -1, -1, -1, -1, -1, -1, -1,
             2,  2,  2,  2,  2,  2, -1,
            -1, -1, -1, -1, -1, -1, -1,
             0,  1, -1, -1, -1, -1, -1,
        ];
        let mut a = l.to_vec();
        let n = enforce_connectivity(&mut a, 5, 7, 4, FragmentMerge::Largest).unwrap();
        #[rustfmt::skip]
        let want = [
             0,  0,  0,  0,  1,  1,  1,
            -1, -1, -1, -1, -1, -1, -1,
             2,  2,  2,  2,  2,  2, -1,
            -1, -1, -1, -1, -1, -1, -1,
             3,  3, -1, -1, -1, -1, -1,
        ];
        assert_eq!((a, n), (want.to_vec(), 4));
    }

    #[test]
    fn small_first_component_without_earlier_neighbour_is_kept() {
        let l = [7, 3, 3, 3];
        let (out, n) = run(&l, 1, 4, 2);
        assert_eq!(out, [0, 1, 1, 1]);
        assert_eq!(n, 2);
    }

    #[test]
    fn masked_pixels_are_left_alone() {
        #[rustfmt::skip]
        let l = [
            -1, 4, 4,
            -1, -1, 4,
            9, 9, -1,
        ];
        let (out, n) = run(&l, 3, 3, 0);
        #[rustfmt::skip]
        let want = [
            -1, 0, 0,
            -1, -1, 0,
            1, 1, -1,
        ];
        assert_eq!(out, want);
        assert_eq!(n, 2);
    }

    #[test]
    fn u_shape_is_one_component() {
        // The two arms of the 0-label meet only in the bottom row: the union
        // must merge runs that were separate components further up.
        #[rustfmt::skip]
        let l = [
            0, 1, 0,
            0, 1, 0,
            0, 0, 0,
        ];
        let (out, n) = run(&l, 3, 3, 0);
        assert_eq!(out, [0, 1, 0, 0, 1, 0, 0, 0, 0]);
        assert_eq!(n, 2);
    }

    /// Random label maps: the output is always a valid 4-connected map with
    /// every label (but possibly the first) of at least `min_size` pixels,
    /// and is a coarsening of the input's components.
    #[test]
    fn random_maps_become_valid() {
        let (h, w) = (23, 31);
        let mut state = 99u32;
        for trial in 0..50 {
            let labels: Vec<i32> = (0..h * w)
                .map(|_| {
                    state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                    ((state >> 28) % 4) as i32 - if trial % 5 == 0 { 1 } else { 0 }
                })
                .collect();
            let min_size = trial % 7;
            let (out, n) = run(&labels, h, w, min_size);
            // Masked pixels are where they were.
            for (a, b) in labels.iter().zip(&out) {
                assert_eq!(*a < 0, *b < 0);
            }
            // A coarsening: 4-neighbours with one input label keep one label.
            for i in 0..h * w {
                let (y, x) = (i / w, i % w);
                if x + 1 < w && labels[i] == labels[i + 1] {
                    assert_eq!(out[i], out[i + 1]);
                }
                if y + 1 < h && labels[i] == labels[i + w] {
                    assert_eq!(out[i], out[i + w]);
                }
            }
            if labels.iter().all(|&v| v >= 0) {
                assert_eq!(check_label_map(&out, h, w, Connectivity::Four).unwrap(), n);
                let mut sizes = vec![0usize; n];
                for &v in &out {
                    sizes[v as usize] += 1;
                }
                // A label below min_size must hold the body (largest
                // component) of an input label: fragments never stay alone,
                // but for the image's first component.
                let (ids, comp_size) = component_ids(&labels, h, w);
                let mut body_of_label = std::collections::HashMap::new();
                for (i, &c) in ids.iter().enumerate() {
                    let e = body_of_label.entry(labels[i]).or_insert(c);
                    let cur = *e;
                    if comp_size[c] > comp_size[cur] || (comp_size[c] == comp_size[cur] && c < cur) {
                        *e = c;
                    }
                }
                let bodies: std::collections::HashSet<usize> = body_of_label.values().copied().collect();
                for (l, &sz) in sizes.iter().enumerate().skip(1) {
                    if sz < min_size {
                        let holds_body = (0..h * w).any(|i| out[i] == l as i32 && bodies.contains(&ids[i]));
                        assert!(holds_body, "trial {trial}: label {l} of size {sz} is a lone fragment");
                    }
                }
            } else {
                // Each label must be one 4-connected region, and all of
                // 0..n must occur.
                for l in 0..n as i32 {
                    let one: Vec<i32> = out.iter().map(|&v| if v == l { 0 } else { 1 }).collect();
                    assert_eq!(components_of(&one, h, w, 0), 1, "trial {trial}: label {l} split or missing");
                }
                assert!(out.iter().all(|&v| v < n as i32));
            }
        }
    }

    /// The Largest rule on pixels, straight from its definition: kept
    /// components, then rounds in which every undecided fragment adjacent to
    /// something decided (a kept component counts as decided in round 0)
    /// takes the largest (then earliest) kept component among those,
    /// enclosed groups of fragments one label each, labels in raster order.
    fn largest_reference(l: &[i32], h: usize, w: usize, min_size: usize) -> Vec<i32> {
        let (ids, size) = component_ids(l, h, w);
        let n = size.len();
        let mut body: std::collections::HashMap<i32, usize> = std::collections::HashMap::new();
        for (i, &c) in ids.iter().enumerate() {
            if l[i] >= 0 {
                let b = body.entry(l[i]).or_insert(c);
                if size[c] > size[*b] {
                    *b = c; // components are numbered in raster order: ties keep the first
                }
            }
        }
        let kept: Vec<bool> = (0..n).map(|c| size[c] >= min_size || body.values().any(|&b| b == c)).collect();
        let mut nb = vec![std::collections::BTreeSet::new(); n];
        for i in 0..h * w {
            for j in [i + 1, i + w] {
                let ok = (j == i + 1 && (i + 1) % w != 0) || (j == i + w && j < h * w);
                if ok && l[i] >= 0 && l[j] >= 0 && ids[i] != ids[j] {
                    nb[ids[i]].insert(ids[j]);
                    nb[ids[j]].insert(ids[i]);
                }
            }
        }
        let masked = |c: usize| l[ids.iter().position(|&x| x == c).unwrap()] < 0;
        let mut target: Vec<Option<usize>> = (0..n).map(|c| (kept[c] && !masked(c)).then_some(c)).collect();
        loop {
            let before = target.clone();
            for c in (0..n).filter(|&c| before[c].is_none() && !masked(c)) {
                target[c] = nb[c].iter().filter_map(|&d| before[d]).min_by_key(|&k| (std::cmp::Reverse(size[k]), k));
            }
            if target == before {
                break;
            }
        }
        for c in 0..n {
            if target[c].is_none() && !masked(c) {
                let mut stack = vec![c];
                target[c] = Some(c);
                while let Some(f) = stack.pop() {
                    for &g in &nb[f] {
                        if target[g].is_none() {
                            target[g] = Some(c);
                            stack.push(g);
                        }
                    }
                }
            }
        }
        let mut number = std::collections::HashMap::new();
        (0..h * w)
            .map(|i| {
                if l[i] < 0 {
                    return l[i];
                }
                let next = number.len() as i32;
                *number.entry(target[ids[i]].unwrap()).or_insert(next)
            })
            .collect()
    }

    /// Random label maps under the Largest rule: the output matches the
    /// pixel-level reference; it is a 4-connected map of contiguous labels;
    /// without a mask every label holds exactly one kept component, so no
    /// fragment keeps a label of its own and a label below `min_size` holds
    /// the body of a superpixel.
    #[test]
    fn largest_rule_on_random_maps() {
        let mut state = 7u32;
        let mut rand = |m: u32| {
            state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (state >> 16) % m
        };
        for trial in 0..80 {
            let (h, w) = (5 + rand(30) as usize, 5 + rand(30) as usize);
            let values = 2 + rand(6);
            let block = 1 + rand(3) as usize; // blocky maps have large components
            let masked = trial % 4 == 3;
            let cells: Vec<i32> = (0..h * w).map(|_| rand(values) as i32 - (masked && rand(9) == 0) as i32).collect();
            let labels: Vec<i32> = (0..h * w).map(|i| cells[(i / w / block) * w + (i % w) / block]).collect();
            let min_size = rand(12) as usize;
            let mut out = labels.clone();
            let n = enforce_connectivity(&mut out, h, w, min_size, FragmentMerge::Largest).unwrap();
            assert_eq!(out, largest_reference(&labels, h, w, min_size), "trial {trial}");
            for (a, b) in labels.iter().zip(&out) {
                assert_eq!(*a < 0, *b < 0);
            }
            for l in 0..n as i32 {
                let one: Vec<i32> = out.iter().map(|&v| if v == l { 0 } else { 1 }).collect();
                assert_eq!(components_of(&one, h, w, 0), 1, "trial {trial}: label {l} split or missing");
            }
            if masked {
                continue;
            }
            assert_eq!(check_label_map(&out, h, w, Connectivity::Four).unwrap(), n);
            let (ids, comp_size) = component_ids(&labels, h, w);
            let mut body = std::collections::HashMap::new();
            for (i, &c) in ids.iter().enumerate() {
                let b = body.entry(labels[i]).or_insert(c);
                if comp_size[c] > comp_size[*b] {
                    *b = c;
                }
            }
            let mut kept_per_label = vec![std::collections::BTreeSet::new(); n];
            for (i, &c) in ids.iter().enumerate() {
                if comp_size[c] >= min_size || body[&labels[i]] == c {
                    kept_per_label[out[i] as usize].insert(c);
                }
            }
            let mut sizes = vec![0usize; n];
            for &v in &out {
                sizes[v as usize] += 1;
            }
            for l in 0..n {
                assert_eq!(kept_per_label[l].len(), 1, "trial {trial}: label {l}");
                let c = *kept_per_label[l].iter().next().unwrap();
                assert!(sizes[l] >= min_size || body.values().any(|&b| b == c), "trial {trial}: label {l}");
            }
        }
    }

    /// 4-connected components of equal value (flood fill, numbered in raster
    /// order) and their sizes.
    fn component_ids(l: &[i32], h: usize, w: usize) -> (Vec<usize>, Vec<usize>) {
        let mut ids = vec![usize::MAX; l.len()];
        let mut sizes = Vec::new();
        for s in 0..l.len() {
            if ids[s] != usize::MAX {
                continue;
            }
            let c = sizes.len();
            sizes.push(0);
            ids[s] = c;
            let mut stack = vec![s];
            while let Some(i) = stack.pop() {
                sizes[c] += 1;
                let (y, x) = (i / w, i % w);
                let nb =
                    [(x > 0, i.wrapping_sub(1)), (x + 1 < w, i + 1), (y > 0, i.wrapping_sub(w)), (y + 1 < h, i + w)];
                for (ok, j) in nb {
                    if ok && ids[j] == usize::MAX && l[j] == l[i] {
                        ids[j] = c;
                        stack.push(j);
                    }
                }
            }
        }
        (ids, sizes)
    }

    /// Number of 4-connected regions of value `v` (plain flood fill).
    pub(crate) fn components_of(l: &[i32], h: usize, w: usize, v: i32) -> usize {
        let mut seen = vec![false; l.len()];
        let mut count = 0;
        for s in 0..l.len() {
            if seen[s] || l[s] != v {
                continue;
            }
            count += 1;
            let mut stack = vec![s];
            seen[s] = true;
            while let Some(i) = stack.pop() {
                let (y, x) = (i / w, i % w);
                let mut push = |j: usize| {
                    if !seen[j] && l[j] == v {
                        seen[j] = true;
                        stack.push(j);
                    }
                };
                if x > 0 {
                    push(i - 1);
                }
                if x + 1 < w {
                    push(i + 1);
                }
                if y > 0 {
                    push(i - w);
                }
                if y + 1 < h {
                    push(i + w);
                }
            }
        }
        count
    }
}
