//! Horizontal runs of equal labels: the unit in which superpixel rows are
//! summed (SLIC's update step) and joined (connectivity enforcement).
//! Superpixels are tens of pixels wide, so runs are long; on x86-64 the scan
//! compares four labels at a time (SSE2, the baseline).

/// Calls `f(x0, x1)` for each maximal run `[x0, x1)` of equal values in
/// `row`, left to right.
#[inline]
pub fn for_each_run(row: &[i32], mut f: impl FnMut(usize, usize)) {
    let w = row.len();
    if w == 0 {
        return;
    }
    let mut x0 = 0;
    let mut x = 1;
    while x < w {
        #[cfg(target_arch = "x86_64")]
        if x + 4 <= w {
            use core::arch::x86_64::*;
            // SAFETY: x >= 1 and x + 4 <= w bound both loads; SSE2 is part
            // of x86-64.
            let same = unsafe {
                let now = _mm_loadu_si128(row.as_ptr().add(x) as *const __m128i);
                let before = _mm_loadu_si128(row.as_ptr().add(x - 1) as *const __m128i);
                _mm_movemask_ps(_mm_castsi128_ps(_mm_cmpeq_epi32(now, before)))
            };
            if same == 0xF {
                x += 4;
                continue;
            }
            x += (!same & 0xF).trailing_zeros() as usize;
            f(x0, x);
            x0 = x;
            x += 1;
            continue;
        }
        if row[x] != row[x - 1] {
            f(x0, x);
            x0 = x;
        }
        x += 1;
    }
    f(x0, w);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn runs(row: &[i32]) -> Vec<(usize, usize)> {
        let mut v = Vec::new();
        for_each_run(row, |a, b| v.push((a, b)));
        v
    }

    #[test]
    fn hand_worked() {
        assert_eq!(runs(&[]), vec![]);
        assert_eq!(runs(&[4]), vec![(0, 1)]);
        assert_eq!(runs(&[1, 1, 2, 2, 2, 2, 2, 2, 3, -1, -1]), vec![(0, 2), (2, 8), (8, 9), (9, 11)]);
    }

    /// Random rows with runs of every length against a plain scan.
    #[test]
    fn matches_a_plain_scan() {
        let mut s = 5u32;
        for _ in 0..300 {
            let mut row = Vec::new();
            let w = 1 + (s % 97) as usize;
            while row.len() < w {
                s ^= s << 13;
                s ^= s >> 17;
                s ^= s << 5;
                let len = 1 + (s % 9) as usize;
                let v = (s >> 20) as i32 % 3 - 1;
                row.extend(std::iter::repeat(v).take(len.min(w - row.len())));
            }
            let mut want = Vec::new();
            let mut x0 = 0;
            for x in 1..=w {
                if x == w || row[x] != row[x0] {
                    want.push((x0, x));
                    x0 = x;
                }
            }
            assert_eq!(runs(&row), want, "{row:?}");
        }
    }
}
