//! Runtime selection of vector instruction sets.
//!
//! Wheels are built for the x86-64 baseline (SSE2), so kernels that gain
//! from AVX2 are compiled twice by `multiversion!`: once for the baseline
//! and once with AVX2 enabled, chosen at run time by CPU detection. Both
//! copies come from one body and use only IEEE operations without fused
//! multiply-add, so they return bit-identical results. Other architectures
//! (aarch64 Jetsons: NEON is baseline) get the portable copy.

use std::sync::atomic::{AtomicU8, Ordering};

/// 0: not yet detected, 1: use the portable code, 2: use AVX2.
static LEVEL: AtomicU8 = AtomicU8::new(0);

/// True when the AVX2 copies of the kernels should run.
#[inline]
pub fn use_avx2() -> bool {
    match LEVEL.load(Ordering::Relaxed) {
        0 => {
            let level = detect();
            LEVEL.store(level, Ordering::Relaxed);
            level == 2
        }
        l => l == 2,
    }
}

fn detect() -> u8 {
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx2") {
            return 2;
        }
    }
    1
}

/// Forces the portable kernels (`true`) or restores detection (`false`).
/// For tests and benchmarks that compare the two code paths.
pub fn force_portable(on: bool) {
    LEVEL.store(if on { 1 } else { detect() }, Ordering::Relaxed);
}

/// Defines `fn name(args) -> ret` whose body is compiled for the baseline
/// and, on x86-64, also with AVX2; the call picks one at run time.
macro_rules! multiversion {
    ($(#[$meta:meta])* $vis:vis fn $name:ident ( $($arg:ident : $ty:ty),* $(,)? ) $(-> $ret:ty)? $body:block) => {
        $(#[$meta])*
        $vis fn $name($($arg: $ty),*) $(-> $ret)? {
            #[inline(always)]
            #[allow(clippy::too_many_arguments)]
            fn body($($arg: $ty),*) $(-> $ret)? $body
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2")]
                #[allow(clippy::too_many_arguments)]
                unsafe fn avx2($($arg: $ty),*) $(-> $ret)? {
                    body($($arg),*)
                }
                if $crate::simd::use_avx2() {
                    // SAFETY: the CPU supports AVX2 (checked at run time).
                    return unsafe { avx2($($arg),*) };
                }
            }
            body($($arg),*)
        }
    };
}
pub(crate) use multiversion;
