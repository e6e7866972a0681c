//! Painting per-superpixel values back onto the image (TARTS §3.4.2, the
//! mask `M_q(s_k)` and the similarity map).

use rayon::prelude::*;

/// `out[i] = values[labels[i]]` for every pixel, in parallel over rows of
/// `width` pixels. Labels must index `values` (checked by the caller with
/// [`crate::prototype::alignment::count_regions`]).
pub fn paint<T: Copy + Send + Sync>(labels: &[i32], values: &[T], width: usize, out: &mut [T]) {
    out.par_chunks_mut(width.max(1))
        .zip(labels.par_chunks(width.max(1)))
        .for_each(|(o, l)| {
            for (o, &l) in o.iter_mut().zip(l) {
                *o = values[l as usize];
            }
        });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paints_by_label() {
        let labels = [0, 1, 1, 2, 0, 2];
        let mut out = [0u8; 6];
        paint(&labels, &[7u8, 8, 9], 3, &mut out);
        assert_eq!(out, [7, 8, 8, 9, 7, 9]);
    }
}
