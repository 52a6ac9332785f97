//! 8 lanes on AVX-512 F.

// The instructions below are called only through the token that proves them (see `isa`).
#![allow(unsafe_code)]
#![allow(clippy::inline_always)]

use core::arch::x86_64::{
    __m512d, __mmask8, _mm512_abs_pd, _mm512_add_epi64, _mm512_add_pd, _mm512_and_si512, _mm512_castpd_si512,
    _mm512_castsi512_pd, _mm512_cmp_pd_mask, _mm512_div_pd, _mm512_load_pd, _mm512_loadu_epi64, _mm512_mask_add_epi64,
    _mm512_mask_blend_pd, _mm512_max_pd, _mm512_min_epu64, _mm512_min_pd, _mm512_mul_pd, _mm512_permutex2var_pd,
    _mm512_set1_epi64, _mm512_set1_pd, _mm512_set_epi64, _mm512_shuffle_f64x2, _mm512_sqrt_pd, _mm512_storeu_epi64,
    _mm512_sub_pd, _mm512_unpackhi_pd, _mm512_unpacklo_pd, _mm512_xor_si512, _CMP_EQ_OQ, _CMP_GE_OQ, _CMP_GT_OQ,
    _CMP_LE_OQ, _CMP_LT_OQ,
};

use super::{clamp_rows, Isa, Tables};
use crate::flow_table::{ROWS, SEGMENTS};

/// 8 lanes on AVX-512 F (made only where the CPU has it).
#[derive(Debug, Clone, Copy)]
pub struct Avx512(());

impl Avx512 {
    /// The instruction set, if this CPU has AVX-512 F.
    pub fn new() -> Option<Self> {
        is_x86_feature_detected!("avx512f").then_some(Self(()))
    }
}

/// Call an AVX-512 F intrinsic through the token that proves it.
macro_rules! avx512 {
    ($e:expr) => {
        // SAFETY: an `Avx512` exists only if `Avx512::new` found AVX-512 F
        // on this CPU; pointer arguments point into local arrays of the
        // intrinsic's size.
        unsafe { $e }
    };
}

impl Isa<8> for Avx512 {
    type V = __m512d;
    type K = __mmask8;
    #[inline(always)]
    fn splat_v(self, v: f64) -> __m512d {
        avx512!(_mm512_set1_pd(v))
    }
    #[inline(always)]
    fn load_v(self, a: [f64; 8]) -> __m512d {
        // SAFETY: the same 64 bytes, any bit pattern a valid value of either.
        // Not the intrinsic: from code compiled without its instruction set
        // (the group's loop) that would be a call, not an instruction.
        unsafe { core::mem::transmute::<[f64; 8], __m512d>(a) }
    }
    #[inline(always)]
    fn store_v(self, v: __m512d) -> [f64; 8] {
        // SAFETY: as `load_v`.
        unsafe { core::mem::transmute::<__m512d, [f64; 8]>(v) }
    }
    #[inline(always)]
    fn add_v(self, a: __m512d, b: __m512d) -> __m512d {
        avx512!(_mm512_add_pd(a, b))
    }
    #[inline(always)]
    fn sub_v(self, a: __m512d, b: __m512d) -> __m512d {
        avx512!(_mm512_sub_pd(a, b))
    }
    #[inline(always)]
    fn mul_v(self, a: __m512d, b: __m512d) -> __m512d {
        avx512!(_mm512_mul_pd(a, b))
    }
    #[inline(always)]
    fn div_v(self, a: __m512d, b: __m512d) -> __m512d {
        avx512!(_mm512_div_pd(a, b))
    }
    #[inline(always)]
    fn neg_v(self, a: __m512d) -> __m512d {
        // The sign bit flipped by an integer xor: `_mm512_xor_pd` is AVX-512
        // DQ, which the kernel is not compiled for, so it would be a call
        // (every live zmm register spilled around it), not an instruction.
        avx512!(_mm512_castsi512_pd(_mm512_xor_si512(_mm512_castpd_si512(a), _mm512_set1_epi64(i64::MIN))))
    }
    #[inline(always)]
    fn sqrt_v(self, a: __m512d) -> __m512d {
        avx512!(_mm512_sqrt_pd(a))
    }
    #[inline(always)]
    fn max_v(self, a: __m512d, b: __m512d) -> __m512d {
        avx512!(_mm512_max_pd(a, b))
    }
    #[inline(always)]
    fn min_v(self, a: __m512d, b: __m512d) -> __m512d {
        avx512!(_mm512_min_pd(a, b))
    }
    #[inline(always)]
    fn lt_v(self, a: __m512d, b: __m512d) -> __mmask8 {
        avx512!(_mm512_cmp_pd_mask::<_CMP_LT_OQ>(a, b))
    }
    #[inline(always)]
    fn le_v(self, a: __m512d, b: __m512d) -> __mmask8 {
        avx512!(_mm512_cmp_pd_mask::<_CMP_LE_OQ>(a, b))
    }
    #[inline(always)]
    fn gt_v(self, a: __m512d, b: __m512d) -> __mmask8 {
        avx512!(_mm512_cmp_pd_mask::<_CMP_GT_OQ>(a, b))
    }
    #[inline(always)]
    fn ge_v(self, a: __m512d, b: __m512d) -> __mmask8 {
        avx512!(_mm512_cmp_pd_mask::<_CMP_GE_OQ>(a, b))
    }
    #[inline(always)]
    fn eq_v(self, a: __m512d, b: __m512d) -> __mmask8 {
        avx512!(_mm512_cmp_pd_mask::<_CMP_EQ_OQ>(a, b))
    }
    #[inline(always)]
    fn finite_v(self, a: __m512d) -> __mmask8 {
        avx512!(_mm512_cmp_pd_mask::<_CMP_LT_OQ>(_mm512_abs_pd(a), _mm512_set1_pd(f64::INFINITY)))
    }
    #[inline(always)]
    fn select_v(self, k: __mmask8, a: __m512d, b: __m512d) -> __m512d {
        avx512!(_mm512_mask_blend_pd(k, b, a))
    }
    #[inline(always)]
    fn and_k(self, a: __mmask8, b: __mmask8) -> __mmask8 {
        a & b
    }
    #[inline(always)]
    fn or_k(self, a: __mmask8, b: __mmask8) -> __mmask8 {
        a | b
    }
    #[inline(always)]
    fn not_k(self, a: __mmask8) -> __mmask8 {
        !a
    }
    #[inline(always)]
    fn and_not_k(self, a: __mmask8, b: __mmask8) -> __mmask8 {
        a & !b
    }
    #[inline(always)]
    fn bits_k(self, a: __mmask8) -> u32 {
        u32::from(a)
    }
    #[inline(always)]
    fn row_index(self, t: __m512d) -> [usize; 8] {
        let mut bits = [0u64; 8];
        avx512!(_mm512_storeu_epi64(bits.as_mut_ptr().cast(), _mm512_castpd_si512(t)));
        clamp_rows(bits)
    }
    #[inline(always)]
    fn gather_rows(self, tables: &Tables, first: usize, t: __m512d, inverse: __mmask8) -> [__m512d; 7] {
        let base: *const f64 = tables.rows.as_ptr().cast();
        let off = tables.lanes::<8>(first);
        #[allow(clippy::cast_possible_wrap)]
        let (seg, rows) = (SEGMENTS as i64, ROWS as i64);
        avx512!({
            // Row min(bits & 0xff, SEGMENTS) + ROWS (inverse) of the table at
            // the lane's offset (a table's, by `Tables`' construction): every
            // row read lies inside `rows`.
            let j = _mm512_and_si512(_mm512_castpd_si512(t), _mm512_set1_epi64(0xff));
            let j = _mm512_min_epu64(j, _mm512_set1_epi64(seg));
            let j = _mm512_mask_add_epi64(j, inverse, j, _mm512_set1_epi64(rows));
            let o = _mm512_loadu_epi64(off.as_ptr().cast());
            let mut at = [0u64; 8];
            _mm512_storeu_epi64(at.as_mut_ptr().cast(), _mm512_add_epi64(j, o));
            // Each lane's row, a cache line (`Row`), in one load; then the
            // 8 x 8 transpose (23 shuffles) instead of 7 gathers.
            #[allow(clippy::cast_possible_truncation)]
            let row = |i: usize| _mm512_load_pd(base.add(8 * at[i] as usize));
            let (r0, r1, r2, r3) = (row(0), row(1), row(2), row(3));
            let (r4, r5, r6, r7) = (row(4), row(5), row(6), row(7));
            transpose8(self, [r0, r1, r2, r3, r4, r5, r6, r7])
        })
    }
}

/// Columns 0..7 of the 8 x 8 matrix whose rows are `r[0..8]` (lane i of
/// column k is `r[i][k]`): unpacks, two-source permutes, 128-bit shuffles
/// (through the token, like every AVX-512 operation here).
#[inline(always)]
fn transpose8(_: Avx512, r: [__m512d; 8]) -> [__m512d; 7] {
    let [r0, r1, r2, r3, r4, r5, r6, r7] = r;
    avx512!({
        // t0 = [r0.0 r1.0 r0.2 r1.2 r0.4 r1.4 r0.6 r1.6], t1 the odd columns
        let (t0, t1) = (_mm512_unpacklo_pd(r0, r1), _mm512_unpackhi_pd(r0, r1));
        let (t2, t3) = (_mm512_unpacklo_pd(r2, r3), _mm512_unpackhi_pd(r2, r3));
        let (t4, t5) = (_mm512_unpacklo_pd(r4, r5), _mm512_unpackhi_pd(r4, r5));
        let (t6, t7) = (_mm512_unpacklo_pd(r6, r7), _mm512_unpackhi_pd(r6, r7));
        // s0 = [r0.0 r1.0 r2.0 r3.0 r0.4 r1.4 r2.4 r3.4], s1 the same of columns 2 and 6
        let lo = _mm512_set_epi64(13, 12, 5, 4, 9, 8, 1, 0);
        let hi = _mm512_set_epi64(15, 14, 7, 6, 11, 10, 3, 2);
        let (s0, s1) = (_mm512_permutex2var_pd(t0, lo, t2), _mm512_permutex2var_pd(t0, hi, t2));
        let (s2, s3) = (_mm512_permutex2var_pd(t1, lo, t3), _mm512_permutex2var_pd(t1, hi, t3));
        let (s4, s5) = (_mm512_permutex2var_pd(t4, lo, t6), _mm512_permutex2var_pd(t4, hi, t6));
        let (s6, s7) = (_mm512_permutex2var_pd(t5, lo, t7), _mm512_permutex2var_pd(t5, hi, t7));
        // column k: the low (k < 4) or high halves of the rows' s's
        [
            _mm512_shuffle_f64x2::<0x44>(s0, s4),
            _mm512_shuffle_f64x2::<0x44>(s2, s6),
            _mm512_shuffle_f64x2::<0x44>(s1, s5),
            _mm512_shuffle_f64x2::<0x44>(s3, s7),
            _mm512_shuffle_f64x2::<0xee>(s0, s4),
            _mm512_shuffle_f64x2::<0xee>(s2, s6),
            _mm512_shuffle_f64x2::<0xee>(s1, s5),
        ]
    })
}
