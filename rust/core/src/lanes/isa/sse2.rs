//! 2 lanes on SSE2, the x86-64 baseline.

// The instructions below are called only through the token that proves them (see `isa`).
#![allow(unsafe_code)]
#![allow(clippy::inline_always)]

use core::arch::x86_64::{
    __m128d, _mm_add_pd, _mm_and_pd, _mm_andnot_pd, _mm_castpd_si128, _mm_cmpeq_pd, _mm_cmpge_pd, _mm_cmpgt_pd,
    _mm_cmple_pd, _mm_cmplt_pd, _mm_div_pd, _mm_max_pd, _mm_min_pd, _mm_movemask_pd, _mm_mul_pd, _mm_or_pd,
    _mm_set1_pd, _mm_sqrt_pd, _mm_storeu_pd, _mm_storeu_si128, _mm_sub_pd, _mm_xor_pd,
};

use super::{clamp_rows, gather_lanes, Isa, Tables};

/// 2 lanes on SSE2, the x86-64 baseline: always there.
#[derive(Debug, Clone, Copy)]
pub struct Sse2;

/// Call an SSE2 intrinsic.
macro_rules! sse2 {
    ($e:expr) => {
        // SAFETY: SSE2 is part of x86-64, the build's baseline; pointer
        // arguments point into local arrays of the intrinsic's size.
        unsafe { $e }
    };
}

impl Isa<2> for Sse2 {
    type V = __m128d;
    type K = __m128d;
    #[inline(always)]
    fn splat_v(self, v: f64) -> __m128d {
        sse2!(_mm_set1_pd(v))
    }
    #[inline(always)]
    fn load_v(self, a: [f64; 2]) -> __m128d {
        sse2!(core::arch::x86_64::_mm_loadu_pd(a.as_ptr()))
    }
    #[inline(always)]
    fn store_v(self, v: __m128d) -> [f64; 2] {
        let mut a = [0.0; 2];
        sse2!(_mm_storeu_pd(a.as_mut_ptr(), v));
        a
    }
    #[inline(always)]
    fn add_v(self, a: __m128d, b: __m128d) -> __m128d {
        sse2!(_mm_add_pd(a, b))
    }
    #[inline(always)]
    fn sub_v(self, a: __m128d, b: __m128d) -> __m128d {
        sse2!(_mm_sub_pd(a, b))
    }
    #[inline(always)]
    fn mul_v(self, a: __m128d, b: __m128d) -> __m128d {
        sse2!(_mm_mul_pd(a, b))
    }
    #[inline(always)]
    fn div_v(self, a: __m128d, b: __m128d) -> __m128d {
        sse2!(_mm_div_pd(a, b))
    }
    #[inline(always)]
    fn neg_v(self, a: __m128d) -> __m128d {
        sse2!(_mm_xor_pd(a, _mm_set1_pd(-0.0)))
    }
    #[inline(always)]
    fn sqrt_v(self, a: __m128d) -> __m128d {
        sse2!(_mm_sqrt_pd(a))
    }
    #[inline(always)]
    fn max_v(self, a: __m128d, b: __m128d) -> __m128d {
        sse2!(_mm_max_pd(a, b))
    }
    #[inline(always)]
    fn min_v(self, a: __m128d, b: __m128d) -> __m128d {
        sse2!(_mm_min_pd(a, b))
    }
    #[inline(always)]
    fn lt_v(self, a: __m128d, b: __m128d) -> __m128d {
        sse2!(_mm_cmplt_pd(a, b))
    }
    #[inline(always)]
    fn le_v(self, a: __m128d, b: __m128d) -> __m128d {
        sse2!(_mm_cmple_pd(a, b))
    }
    #[inline(always)]
    fn gt_v(self, a: __m128d, b: __m128d) -> __m128d {
        sse2!(_mm_cmpgt_pd(a, b))
    }
    #[inline(always)]
    fn ge_v(self, a: __m128d, b: __m128d) -> __m128d {
        sse2!(_mm_cmpge_pd(a, b))
    }
    #[inline(always)]
    fn eq_v(self, a: __m128d, b: __m128d) -> __m128d {
        sse2!(_mm_cmpeq_pd(a, b))
    }
    #[inline(always)]
    fn finite_v(self, a: __m128d) -> __m128d {
        sse2!(_mm_cmplt_pd(_mm_andnot_pd(_mm_set1_pd(-0.0), a), _mm_set1_pd(f64::INFINITY)))
    }
    #[inline(always)]
    fn select_v(self, k: __m128d, a: __m128d, b: __m128d) -> __m128d {
        sse2!(_mm_or_pd(_mm_and_pd(k, a), _mm_andnot_pd(k, b)))
    }
    #[inline(always)]
    fn and_k(self, a: __m128d, b: __m128d) -> __m128d {
        sse2!(_mm_and_pd(a, b))
    }
    #[inline(always)]
    fn or_k(self, a: __m128d, b: __m128d) -> __m128d {
        sse2!(_mm_or_pd(a, b))
    }
    #[inline(always)]
    fn not_k(self, a: __m128d) -> __m128d {
        sse2!(_mm_xor_pd(a, _mm_set1_pd(f64::from_bits(u64::MAX))))
    }
    #[inline(always)]
    fn and_not_k(self, a: __m128d, b: __m128d) -> __m128d {
        sse2!(_mm_andnot_pd(b, a))
    }
    #[inline(always)]
    fn bits_k(self, a: __m128d) -> u32 {
        sse2!(_mm_movemask_pd(a).cast_unsigned())
    }
    #[inline(always)]
    fn row_index(self, t: __m128d) -> [usize; 2] {
        let mut bits = [0u64; 2];
        sse2!(_mm_storeu_si128(bits.as_mut_ptr().cast(), _mm_castpd_si128(t)));
        clamp_rows(bits)
    }
    #[inline(always)]
    fn gather_rows(self, tables: &Tables, first: usize, t: __m128d, inverse: __m128d) -> [__m128d; 7] {
        gather_lanes(self, tables, first, t, inverse)
    }
}

impl Sse2 {
    /// The instruction set: SSE2 is part of x86-64.
    #[allow(clippy::unnecessary_wraps)]
    pub fn new() -> Option<Self> {
        Some(Self)
    }
}
