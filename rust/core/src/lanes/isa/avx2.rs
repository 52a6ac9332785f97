//! 4 lanes on AVX2.

// The instructions below are called only through the token that proves them (see `isa`).
#![allow(unsafe_code)]
#![allow(clippy::inline_always)]

use core::arch::x86_64::{
    __m256d, _mm256_add_epi64, _mm256_add_pd, _mm256_and_pd, _mm256_and_si256, _mm256_andnot_pd, _mm256_blendv_epi8,
    _mm256_blendv_pd, _mm256_castpd_si256, _mm256_cmp_pd, _mm256_cmpgt_epi64, _mm256_div_pd, _mm256_load_pd,
    _mm256_loadu_si256, _mm256_max_pd, _mm256_min_pd, _mm256_movemask_pd, _mm256_mul_pd, _mm256_or_pd,
    _mm256_permute2f128_pd, _mm256_set1_epi64x, _mm256_set1_pd, _mm256_sqrt_pd, _mm256_storeu_si256, _mm256_sub_pd,
    _mm256_unpackhi_pd, _mm256_unpacklo_pd, _mm256_xor_pd, _CMP_EQ_OQ, _CMP_GE_OQ, _CMP_GT_OQ, _CMP_LE_OQ, _CMP_LT_OQ,
};

use super::{clamp_rows, Isa, Tables};
use crate::flow_table::{ROWS, SEGMENTS};

/// 4 lanes on AVX2 (made only where the CPU has it).
#[derive(Debug, Clone, Copy)]
pub struct Avx2(());

impl Avx2 {
    /// The instruction set, if this CPU has AVX2.
    pub fn new() -> Option<Self> {
        is_x86_feature_detected!("avx2").then_some(Self(()))
    }
}

/// Call an AVX intrinsic through the token that proves AVX2 (which implies AVX).
macro_rules! avx {
    ($e:expr) => {
        // SAFETY: an `Avx2` exists only if `Avx2::new` found AVX2 (and so
        // AVX) on this CPU; pointer arguments point into local arrays of
        // the intrinsic's size.
        unsafe { $e }
    };
}

impl Isa<4> for Avx2 {
    type V = __m256d;
    type K = __m256d;
    #[inline(always)]
    fn splat_v(self, v: f64) -> __m256d {
        avx!(_mm256_set1_pd(v))
    }
    #[inline(always)]
    fn load_v(self, a: [f64; 4]) -> __m256d {
        // SAFETY: the same 32 bytes, any bit pattern a valid value of either.
        // Not the intrinsic: from code compiled without its instruction set
        // (the group's loop) that would be a call, not an instruction.
        unsafe { core::mem::transmute::<[f64; 4], __m256d>(a) }
    }
    #[inline(always)]
    fn store_v(self, v: __m256d) -> [f64; 4] {
        // SAFETY: as `load_v`.
        unsafe { core::mem::transmute::<__m256d, [f64; 4]>(v) }
    }
    #[inline(always)]
    fn add_v(self, a: __m256d, b: __m256d) -> __m256d {
        avx!(_mm256_add_pd(a, b))
    }
    #[inline(always)]
    fn sub_v(self, a: __m256d, b: __m256d) -> __m256d {
        avx!(_mm256_sub_pd(a, b))
    }
    #[inline(always)]
    fn mul_v(self, a: __m256d, b: __m256d) -> __m256d {
        avx!(_mm256_mul_pd(a, b))
    }
    #[inline(always)]
    fn div_v(self, a: __m256d, b: __m256d) -> __m256d {
        avx!(_mm256_div_pd(a, b))
    }
    #[inline(always)]
    fn neg_v(self, a: __m256d) -> __m256d {
        avx!(_mm256_xor_pd(a, _mm256_set1_pd(-0.0)))
    }
    #[inline(always)]
    fn sqrt_v(self, a: __m256d) -> __m256d {
        avx!(_mm256_sqrt_pd(a))
    }
    #[inline(always)]
    fn max_v(self, a: __m256d, b: __m256d) -> __m256d {
        avx!(_mm256_max_pd(a, b))
    }
    #[inline(always)]
    fn min_v(self, a: __m256d, b: __m256d) -> __m256d {
        avx!(_mm256_min_pd(a, b))
    }
    #[inline(always)]
    fn lt_v(self, a: __m256d, b: __m256d) -> __m256d {
        avx!(_mm256_cmp_pd::<_CMP_LT_OQ>(a, b))
    }
    #[inline(always)]
    fn le_v(self, a: __m256d, b: __m256d) -> __m256d {
        avx!(_mm256_cmp_pd::<_CMP_LE_OQ>(a, b))
    }
    #[inline(always)]
    fn gt_v(self, a: __m256d, b: __m256d) -> __m256d {
        avx!(_mm256_cmp_pd::<_CMP_GT_OQ>(a, b))
    }
    #[inline(always)]
    fn ge_v(self, a: __m256d, b: __m256d) -> __m256d {
        avx!(_mm256_cmp_pd::<_CMP_GE_OQ>(a, b))
    }
    #[inline(always)]
    fn eq_v(self, a: __m256d, b: __m256d) -> __m256d {
        avx!(_mm256_cmp_pd::<_CMP_EQ_OQ>(a, b))
    }
    #[inline(always)]
    fn finite_v(self, a: __m256d) -> __m256d {
        let abs = avx!(_mm256_and_pd(a, _mm256_set1_pd(f64::from_bits(!(1 << 63)))));
        avx!(_mm256_cmp_pd::<_CMP_LT_OQ>(abs, _mm256_set1_pd(f64::INFINITY)))
    }
    #[inline(always)]
    fn select_v(self, k: __m256d, a: __m256d, b: __m256d) -> __m256d {
        avx!(_mm256_blendv_pd(b, a, k))
    }
    #[inline(always)]
    fn and_k(self, a: __m256d, b: __m256d) -> __m256d {
        avx!(_mm256_and_pd(a, b))
    }
    #[inline(always)]
    fn or_k(self, a: __m256d, b: __m256d) -> __m256d {
        avx!(_mm256_or_pd(a, b))
    }
    #[inline(always)]
    fn not_k(self, a: __m256d) -> __m256d {
        avx!(_mm256_xor_pd(a, _mm256_set1_pd(f64::from_bits(u64::MAX))))
    }
    #[inline(always)]
    fn and_not_k(self, a: __m256d, b: __m256d) -> __m256d {
        avx!(_mm256_andnot_pd(b, a))
    }
    #[inline(always)]
    fn bits_k(self, a: __m256d) -> u32 {
        avx!(_mm256_movemask_pd(a)).cast_unsigned()
    }
    #[inline(always)]
    fn row_index(self, t: __m256d) -> [usize; 4] {
        let mut bits = [0u64; 4];
        avx!(_mm256_storeu_si256(bits.as_mut_ptr().cast(), _mm256_castpd_si256(t)));
        clamp_rows(bits)
    }
    #[inline(always)]
    fn gather_rows(self, tables: &Tables, first: usize, t: __m256d, inverse: __m256d) -> [__m256d; 7] {
        let base: *const f64 = tables.rows.as_ptr().cast();
        let off = tables.lanes::<4>(first);
        #[allow(clippy::cast_possible_wrap)]
        let (seg, rows) = (SEGMENTS as i64, ROWS as i64);
        avx!({
            // Row min(bits & 0xff, SEGMENTS) + ROWS (inverse) of the table at
            // the lane's offset (a table's, by `Tables`' construction): every
            // row read lies inside `rows`.
            let j = _mm256_and_si256(_mm256_castpd_si256(t), _mm256_set1_epi64x(0xff));
            let seg = _mm256_set1_epi64x(seg);
            let j = _mm256_blendv_epi8(j, seg, _mm256_cmpgt_epi64(j, seg));
            let j = _mm256_add_epi64(j, _mm256_and_si256(_mm256_castpd_si256(inverse), _mm256_set1_epi64x(rows)));
            let o = _mm256_loadu_si256(off.as_ptr().cast());
            let mut at = [0u64; 4];
            _mm256_storeu_si256(at.as_mut_ptr().cast(), _mm256_add_epi64(j, o));
            // Each lane's row (a cache line, `Row`) in two loads, then two
            // 4 x 4 transposes (15 shuffles) instead of 7 gathers.
            #[allow(clippy::cast_possible_truncation)]
            let row = |i: usize| base.add(8 * at[i] as usize);
            let (a0, a1, a2, a3) =
                (_mm256_load_pd(row(0)), _mm256_load_pd(row(1)), _mm256_load_pd(row(2)), _mm256_load_pd(row(3)));
            let (b0, b1, b2, b3) = (
                _mm256_load_pd(row(0).add(4)),
                _mm256_load_pd(row(1).add(4)),
                _mm256_load_pd(row(2).add(4)),
                _mm256_load_pd(row(3).add(4)),
            );
            // [r0.k r1.k r0.k+2 r1.k+2] for k = 0, 1, then the 128-bit halves
            let (t0, t1) = (_mm256_unpacklo_pd(a0, a1), _mm256_unpackhi_pd(a0, a1));
            let (t2, t3) = (_mm256_unpacklo_pd(a2, a3), _mm256_unpackhi_pd(a2, a3));
            let (u0, u1) = (_mm256_unpacklo_pd(b0, b1), _mm256_unpackhi_pd(b0, b1));
            let (u2, u3) = (_mm256_unpacklo_pd(b2, b3), _mm256_unpackhi_pd(b2, b3));
            [
                _mm256_permute2f128_pd::<0x20>(t0, t2),
                _mm256_permute2f128_pd::<0x20>(t1, t3),
                _mm256_permute2f128_pd::<0x31>(t0, t2),
                _mm256_permute2f128_pd::<0x31>(t1, t3),
                _mm256_permute2f128_pd::<0x20>(u0, u2),
                _mm256_permute2f128_pd::<0x20>(u1, u3),
                _mm256_permute2f128_pd::<0x31>(u0, u2),
            ]
        })
    }
}
