//! Vectors of `W` doubles on one instruction set, and runtime CPU dispatch.
//!
//! An [`Isa`] is a zero-sized token that proves its instruction set is on
//! this CPU: [`Sse2`] is the x86-64 baseline; [`Avx2`] and [`Avx512`] are
//! made only by their `new`, which asks the CPU (`is_x86_feature_detected!`).
//! Every vector [`F`] and mask [`M`] carries its token, so holding one proves
//! the instructions its operations use are there; each operation is one
//! `core::arch` intrinsic, called through the token. The kernel is inlined
//! into one `#[target_feature]` function per instruction set
//! ([`Isa::period`]), where the intrinsics compile to single instructions.
//!
//! Every operation is one IEEE operation per lane, as the scalar code makes
//! it (no FMA: none is ever requested, and Rust does not contract).
//! Comparisons are the ordered, quiet ones (false when a lane is NaN, as
//! `<` is on f64). `max`/`min` are x86's `maxpd`/`minpd`: the second operand
//! when either is NaN or both are zeros; `f64::max`/`min` agree where the
//! second operand is not NaN and the two are not zeros of opposite signs,
//! which is how the kernel calls them.

// The intrinsics of a wider instruction set than the build's baseline are
// `unsafe` to call from code compiled without it (the CPU must have it):
// the calls below are made only through a token that proves it, and this
// module is the only one with unsafe code.
#![allow(unsafe_code)]
// Every vector operation must be inlined into the `#[target_feature]`
// function that runs the kernel: a call would run it in baseline code.
#![allow(clippy::inline_always)]

use core::arch::x86_64::{
    __m128d, __m256d, __m512d, __mmask8, _mm256_add_epi64, _mm256_add_pd, _mm256_and_pd, _mm256_and_si256,
    _mm256_andnot_pd, _mm256_blendv_epi8, _mm256_blendv_pd, _mm256_castpd_si256, _mm256_cmp_pd, _mm256_cmpgt_epi64,
    _mm256_div_pd, _mm256_loadu_si256, _mm256_max_pd, _mm256_min_pd, _mm256_movemask_pd, _mm256_mul_pd, _mm256_or_pd,
    _mm256_set1_epi64x, _mm256_set1_pd, _mm256_sqrt_pd, _mm256_storeu_si256, _mm256_sub_pd, _mm256_xor_pd,
    _mm512_abs_pd, _mm512_add_epi64, _mm512_add_pd, _mm512_and_si512, _mm512_castpd_si512, _mm512_castsi512_pd,
    _mm512_cmp_pd_mask, _mm512_div_pd, _mm512_loadu_epi64, _mm512_mask_add_epi64, _mm512_mask_blend_pd, _mm512_max_pd,
    _mm512_min_epu64, _mm512_min_pd, _mm512_mul_pd, _mm512_set1_epi64, _mm512_set1_pd, _mm512_sqrt_pd,
    _mm512_storeu_epi64, _mm512_sub_pd, _mm512_xor_si512, _mm_add_pd, _mm_and_pd, _mm_andnot_pd, _mm_castpd_si128,
    _mm_cmpeq_pd, _mm_cmpge_pd, _mm_cmpgt_pd, _mm_cmple_pd, _mm_cmplt_pd, _mm_div_pd, _mm_max_pd, _mm_min_pd,
    _mm_movemask_pd, _mm_mul_pd, _mm_or_pd, _mm_set1_pd, _mm_sqrt_pd, _mm_storeu_pd, _mm_storeu_si128, _mm_sub_pd,
    _mm_xor_pd, _CMP_EQ_OQ, _CMP_GE_OQ, _CMP_GT_OQ, _CMP_LE_OQ, _CMP_LT_OQ,
};
use core::arch::x86_64::{
    _mm256_load_pd, _mm256_permute2f128_pd, _mm256_unpackhi_pd, _mm256_unpacklo_pd, _mm512_load_pd,
    _mm512_permutex2var_pd, _mm512_set_epi64, _mm512_shuffle_f64x2, _mm512_unpackhi_pd, _mm512_unpacklo_pd,
};
use core::ops::{Add, BitAnd, BitOr, Div, Mul, Neg, Not, Sub};

use super::plant::{period, Clock, Group, Inputs, Period, State};
use crate::flow_table::{FlowTable, ROWS, SEGMENTS};

/// An instruction set for `W` lanes of f64, proven present by the token.
pub trait Isa<const W: usize>: Copy + Send + Sync + core::fmt::Debug + 'static {
    /// a vector of `W` doubles
    type V: Copy + core::fmt::Debug;
    /// a mask of `W` lanes
    type K: Copy + core::fmt::Debug;
    /// Every lane `v`.
    fn splat_v(self, v: f64) -> Self::V;
    /// From an array, lane i = a[i].
    fn load_v(self, a: [f64; W]) -> Self::V;
    /// To an array.
    fn store_v(self, v: Self::V) -> [f64; W];
    /// a + b
    fn add_v(self, a: Self::V, b: Self::V) -> Self::V;
    /// a - b
    fn sub_v(self, a: Self::V, b: Self::V) -> Self::V;
    /// a * b
    fn mul_v(self, a: Self::V, b: Self::V) -> Self::V;
    /// a / b
    fn div_v(self, a: Self::V, b: Self::V) -> Self::V;
    /// -a (the sign bit flipped)
    fn neg_v(self, a: Self::V) -> Self::V;
    /// sqrt(a), correctly rounded
    fn sqrt_v(self, a: Self::V) -> Self::V;
    /// `maxpd`: a > b ? a : b
    fn max_v(self, a: Self::V, b: Self::V) -> Self::V;
    /// `minpd`: a < b ? a : b
    fn min_v(self, a: Self::V, b: Self::V) -> Self::V;
    /// a < b
    fn lt_v(self, a: Self::V, b: Self::V) -> Self::K;
    /// a <= b
    fn le_v(self, a: Self::V, b: Self::V) -> Self::K;
    /// a > b
    fn gt_v(self, a: Self::V, b: Self::V) -> Self::K;
    /// a >= b
    fn ge_v(self, a: Self::V, b: Self::V) -> Self::K;
    /// a == b
    fn eq_v(self, a: Self::V, b: Self::V) -> Self::K;
    /// `f64::is_finite`: |a| < inf
    fn finite_v(self, a: Self::V) -> Self::K;
    /// k ? a : b per lane
    fn select_v(self, k: Self::K, a: Self::V, b: Self::V) -> Self::V;
    /// a & b
    fn and_k(self, a: Self::K, b: Self::K) -> Self::K;
    /// a | b
    fn or_k(self, a: Self::K, b: Self::K) -> Self::K;
    /// !a
    fn not_k(self, a: Self::K) -> Self::K;
    /// a & !b
    fn and_not_k(self, a: Self::K, b: Self::K) -> Self::K;
    /// bit i set where lane i is
    fn bits_k(self, a: Self::K) -> u32;
    /// The flow table's row index of each lane, `(bits(t) & 0xff).min(SEGMENTS)`
    /// for t = (z - lo)/h + 1.5 * 2^52 (`flow_table::Segments::eval`).
    fn row_index(self, t: Self::V) -> [usize; W];
    /// The values `[c, b_0, .., b_5]` of the row of lane `first + i` (of
    /// `tables`) for each lane i: row `(bits(t) & 0xff).min(SEGMENTS)` of
    /// its ratio table, or of its inverse table where `inverse`
    /// (`flow_table::Segments::eval`).
    fn gather_rows(self, tables: &Tables, first: usize, t: Self::V, inverse: Self::K) -> [Self::V; 7];
    /// One controller period of the plant in every lane, [`period`],
    /// compiled for this instruction set.
    fn period<const MASS: bool>(
        self,
        g: &Group<W, Self>,
        s: &mut State<W, Self>,
        u: &Inputs<W, Self>,
        clock: &Clock<W>,
    ) -> Period<W, Self>;
}

/// `W` doubles on instruction set `I`.
#[must_use]
#[derive(Debug, Clone, Copy)]
pub struct F<const W: usize, I: Isa<W>>(I::V, I);

/// A mask of `W` lanes on instruction set `I`.
#[must_use]
#[derive(Debug, Clone, Copy)]
pub struct M<const W: usize, I: Isa<W>>(I::K, I);

impl<const W: usize, I: Isa<W>> F<W, I> {
    /// Every lane `v`.
    #[inline(always)]
    pub fn splat(isa: I, v: f64) -> Self {
        Self(isa.splat_v(v), isa)
    }
    /// Lane i = `f(i)`.
    #[inline(always)]
    pub fn from_fn(isa: I, f: impl FnMut(usize) -> f64) -> Self {
        Self(isa.load_v(core::array::from_fn(f)), isa)
    }
    /// From an array.
    #[inline(always)]
    pub fn from_array(isa: I, a: [f64; W]) -> Self {
        Self(isa.load_v(a), isa)
    }
    /// The vector itself.
    #[inline(always)]
    pub fn raw(self) -> I::V {
        self.0
    }
    /// A vector of this instruction set (the token proves it).
    #[inline(always)]
    pub fn from_raw(isa: I, v: I::V) -> Self {
        Self(v, isa)
    }
    /// To an array.
    #[inline(always)]
    pub fn to_array(self) -> [f64; W] {
        self.1.store_v(self.0)
    }
    /// This vector's instruction set.
    #[inline(always)]
    pub fn isa(self) -> I {
        self.1
    }
    /// Every lane `v`, on this vector's instruction set.
    #[inline(always)]
    pub fn with(self, v: f64) -> Self {
        Self::splat(self.1, v)
    }
    /// Correctly rounded square root.
    #[inline(always)]
    pub fn sqrt(self) -> Self {
        Self(self.1.sqrt_v(self.0), self.1)
    }
    /// `maxpd` (see the module docs for where it is `f64::max`).
    #[inline(always)]
    pub fn max(self, o: Self) -> Self {
        Self(self.1.max_v(self.0, o.0), self.1)
    }
    /// `minpd` (see the module docs for where it is `f64::min`).
    #[inline(always)]
    pub fn min(self, o: Self) -> Self {
        Self(self.1.min_v(self.0, o.0), self.1)
    }
    /// self < o
    #[inline(always)]
    pub fn lt(self, o: Self) -> M<W, I> {
        M(self.1.lt_v(self.0, o.0), self.1)
    }
    /// self <= o
    #[inline(always)]
    pub fn le(self, o: Self) -> M<W, I> {
        M(self.1.le_v(self.0, o.0), self.1)
    }
    /// self > o
    #[inline(always)]
    pub fn gt(self, o: Self) -> M<W, I> {
        M(self.1.gt_v(self.0, o.0), self.1)
    }
    /// self >= o
    #[inline(always)]
    pub fn ge(self, o: Self) -> M<W, I> {
        M(self.1.ge_v(self.0, o.0), self.1)
    }
    /// self == o
    #[inline(always)]
    pub fn eq(self, o: Self) -> M<W, I> {
        M(self.1.eq_v(self.0, o.0), self.1)
    }
    /// Lanes that are finite.
    #[inline(always)]
    pub fn finite(self) -> M<W, I> {
        M(self.1.finite_v(self.0), self.1)
    }
    /// The flow table's row index of each lane (see [`Isa::row_index`]).
    #[inline(always)]
    pub fn row_index(self) -> [usize; W] {
        self.1.row_index(self.0)
    }
}

impl<const W: usize, I: Isa<W>> M<W, I> {
    /// Every lane `v`.
    #[inline(always)]
    pub fn splat(isa: I, v: bool) -> Self {
        let z = isa.splat_v(0.0);
        Self(if v { isa.eq_v(z, z) } else { isa.lt_v(z, z) }, isa)
    }
    /// Lane i set where `a[i]` is.
    #[inline(always)]
    pub fn from_array(isa: I, a: [bool; W]) -> Self {
        let v = isa.load_v(a.map(|b| if b { -1.0 } else { 1.0 }));
        Self(isa.lt_v(v, isa.splat_v(0.0)), isa)
    }
    /// The mask itself.
    #[inline(always)]
    pub fn raw(self) -> I::K {
        self.0
    }
    /// Lane i of `a` where the mask is set, else of `b`.
    #[inline(always)]
    pub fn select(self, a: F<W, I>, b: F<W, I>) -> F<W, I> {
        F(self.1.select_v(self.0, a.0, b.0), self.1)
    }
    /// Bit i set where lane i is.
    #[inline(always)]
    pub fn bits(self) -> u32 {
        self.1.bits_k(self.0)
    }
    /// Some lane set.
    #[inline(always)]
    pub fn any(self) -> bool {
        self.bits() != 0
    }
    /// Lane i set.
    #[inline(always)]
    pub fn get(self, i: usize) -> bool {
        self.bits() >> i & 1 == 1
    }
}

macro_rules! binop {
    ($tr:ident, $f:ident, $op:ident) => {
        impl<const W: usize, I: Isa<W>> $tr for F<W, I> {
            type Output = Self;
            #[inline(always)]
            fn $f(self, o: Self) -> Self {
                Self(self.1.$op(self.0, o.0), self.1)
            }
        }
    };
}
binop!(Add, add, add_v);
binop!(Sub, sub, sub_v);
binop!(Mul, mul, mul_v);
binop!(Div, div, div_v);

impl<const W: usize, I: Isa<W>> Neg for F<W, I> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        Self(self.1.neg_v(self.0), self.1)
    }
}

impl<const W: usize, I: Isa<W>> M<W, I> {
    /// Lanes set here and not in `o`.
    #[inline(always)]
    pub fn and_not(self, o: Self) -> Self {
        Self(self.1.and_not_k(self.0, o.0), self.1)
    }
}

impl<const W: usize, I: Isa<W>> BitAnd for M<W, I> {
    type Output = Self;
    #[inline(always)]
    fn bitand(self, o: Self) -> Self {
        Self(self.1.and_k(self.0, o.0), self.1)
    }
}

impl<const W: usize, I: Isa<W>> BitOr for M<W, I> {
    type Output = Self;
    #[inline(always)]
    fn bitor(self, o: Self) -> Self {
        Self(self.1.or_k(self.0, o.0), self.1)
    }
}

impl<const W: usize, I: Isa<W>> Not for M<W, I> {
    type Output = Self;
    #[inline(always)]
    fn not(self) -> Self {
        Self(self.1.not_k(self.0), self.1)
    }
}

/// Most lanes an instruction set has.
pub const MAX_LANES: usize = 16;

/// The flow tables of a group's runs, flat: each distinct table once, its
/// rows of `FlowTable::ratio_segments` then those of `inverse_segments`,
/// and each lane's offset (in rows) to its run's table. Every offset (of
/// all [`MAX_LANES`] lanes) is that of a table in `rows`, so that row
/// offset + j with `j < 2 ROWS` lies inside `rows`: the gathers below
/// rely on it, and only [`Tables::new`] makes offsets.
#[derive(Debug, Clone)]
pub struct Tables {
    /// shared: a copy of the tables (one per lane group) costs no allocation
    rows: std::sync::Arc<[Row]>,
    lane: [u64; MAX_LANES],
}

/// A table row, on a cache line of its own.
#[derive(Debug, Clone, Copy)]
#[repr(C, align(64))]
struct Row([f64; 8]);

impl Tables {
    /// The tables of the lanes' runs (lane i on `tables[i]`), each
    /// distinct one (by address) held once.
    ///
    /// # Panics
    /// With more than [`MAX_LANES`] lanes.
    pub fn new(tables: &[&FlowTable]) -> Self {
        assert!(tables.len() <= MAX_LANES, "at most {MAX_LANES} lanes");
        let mut distinct: Vec<&FlowTable> = Vec::new();
        let mut lane = [0u64; MAX_LANES];
        for (o, &t) in lane.iter_mut().zip(tables) {
            let at = distinct.iter().position(|&d| core::ptr::eq(d, t)).unwrap_or_else(|| {
                distinct.push(t);
                distinct.len() - 1
            });
            *o = (at * 2 * ROWS) as u64;
        }
        let rows = distinct
            .iter()
            .flat_map(|t| t.ratio_segments().2.iter().chain(t.inverse_segments().2))
            .map(|r| Row(*r))
            .collect();
        Self { rows, lane }
    }

    /// The row offsets of lanes `first..first + W`.
    #[inline(always)]
    fn lanes<const W: usize>(&self, first: usize) -> [u64; W] {
        core::array::from_fn(|i| self.lane[(first + i) % MAX_LANES])
    }

    /// `[c, b_0, .., b_5]` of row `j` (`j < 2 ROWS`) of the table at row
    /// offset `offset`.
    #[inline(always)]
    fn row(&self, offset: u64, j: usize) -> [f64; 7] {
        #[allow(clippy::cast_possible_truncation)]
        let r = &self.rows[offset as usize + j].0;
        [r[0], r[1], r[2], r[3], r[4], r[5], r[6]]
    }
}

/// Lanes `first..first + W`'s rows, one lane at a time (`row_index`).
#[inline(always)]
fn gather_lanes<const W: usize, I: Isa<W>>(isa: I, tables: &Tables, first: usize, t: I::V, inverse: I::K) -> [I::V; 7] {
    let j = isa.row_index(t);
    let inv = isa.bits_k(inverse);
    let off = tables.lanes::<W>(first);
    let mut cols = [[0.0; W]; 7];
    for i in 0..W {
        let r = tables.row(off[i], j[i] + if inv >> i & 1 == 1 { ROWS } else { 0 });
        for (col, v) in cols.iter_mut().zip(r) {
            col[i] = v;
        }
    }
    cols.map(|c| isa.load_v(c))
}

/// `(bits & 0xff).min(SEGMENTS)` per lane of an array of bit patterns.
#[inline(always)]
fn clamp_rows<const W: usize>(bits: [u64; W]) -> [usize; W] {
    #[allow(clippy::cast_possible_truncation)]
    bits.map(|b| (b as usize & 0xff).min(SEGMENTS))
}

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
    #[inline(never)]
    fn period<const MASS: bool>(
        self,
        g: &Group<2, Self>,
        s: &mut State<2, Self>,
        u: &Inputs<2, Self>,
        clock: &Clock<2>,
    ) -> Period<2, Self> {
        period::<_, _, MASS>(g, s, u, clock)
    }
}

/// 4 lanes on AVX2 (made only where the CPU has it).
#[derive(Debug, Clone, Copy)]
pub struct Avx2(());

impl Avx2 {
    /// The instruction set, if this CPU has AVX2.
    pub fn new() -> Option<Self> {
        is_x86_feature_detected!("avx2").then_some(Self(()))
    }
}

#[target_feature(enable = "avx2")]
fn period_avx2<const MASS: bool>(
    g: &Group<4, Avx2>,
    s: &mut State<4, Avx2>,
    u: &Inputs<4, Avx2>,
    clock: &Clock<4>,
) -> Period<4, Avx2> {
    period::<_, _, MASS>(g, s, u, clock)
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
    fn period<const MASS: bool>(
        self,
        g: &Group<4, Self>,
        s: &mut State<4, Self>,
        u: &Inputs<4, Self>,
        clock: &Clock<4>,
    ) -> Period<4, Self> {
        // SAFETY: an `Avx2` exists only if `Avx2::new` found AVX2 on this CPU.
        unsafe { period_avx2::<MASS>(g, s, u, clock) }
    }
}

/// 8 lanes on AVX-512 F (made only where the CPU has it).
#[derive(Debug, Clone, Copy)]
pub struct Avx512(());

impl Avx512 {
    /// The instruction set, if this CPU has AVX-512 F.
    pub fn new() -> Option<Self> {
        is_x86_feature_detected!("avx512f").then_some(Self(()))
    }
}

#[target_feature(enable = "avx512f")]
fn period_avx512<const MASS: bool>(
    g: &Group<8, Avx512>,
    s: &mut State<8, Avx512>,
    u: &Inputs<8, Avx512>,
    clock: &Clock<8>,
) -> Period<8, Avx512> {
    period::<_, _, MASS>(g, s, u, clock)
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
    fn period<const MASS: bool>(
        self,
        g: &Group<8, Self>,
        s: &mut State<8, Self>,
        u: &Inputs<8, Self>,
        clock: &Clock<8>,
    ) -> Period<8, Self> {
        // SAFETY: an `Avx512` exists only if `Avx512::new` found AVX-512 F on this CPU.
        unsafe { period_avx512::<MASS>(g, s, u, clock) }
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

/// An instruction set's vectors two at a time: `2 W` lanes whose every
/// operation is two independent instructions, so that two dependency
/// chains are in flight (a run's plant step is a chain of dependent
/// operations; one vector of runs leaves the core waiting on latencies).
macro_rules! pair {
    ($(#[$doc:meta])* $name:ident, $inner:ident, $w:literal, $w2:literal, $feature:literal, $entry:ident) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Copy)]
        pub struct $name($inner);

        impl $name {
            /// The instruction set, if this CPU has its inner one.
            pub fn new() -> Option<Self> {
                $inner::new().map(Self)
            }
        }

        #[target_feature(enable = $feature)]
        fn $entry<const MASS: bool>(
            g: &Group<$w2, $name>,
            s: &mut State<$w2, $name>,
            u: &Inputs<$w2, $name>,
            clock: &Clock<$w2>,
        ) -> Period<$w2, $name> {
            period::<_, _, MASS>(g, s, u, clock)
        }

        impl Isa<$w2> for $name {
            type V = [<$inner as Isa<$w>>::V; 2];
            type K = [<$inner as Isa<$w>>::K; 2];
            #[inline(always)]
            fn splat_v(self, v: f64) -> Self::V {
                let h = self.0.splat_v(v);
                [h, h]
            }
            #[inline(always)]
            fn load_v(self, a: [f64; $w2]) -> Self::V {
                [self.0.load_v(core::array::from_fn(|i| a[i])), self.0.load_v(core::array::from_fn(|i| a[i + $w]))]
            }
            #[inline(always)]
            fn store_v(self, v: Self::V) -> [f64; $w2] {
                let (lo, hi) = (self.0.store_v(v[0]), self.0.store_v(v[1]));
                core::array::from_fn(|i| if i < $w { lo[i] } else { hi[i - $w] })
            }
            #[inline(always)]
            fn add_v(self, a: Self::V, b: Self::V) -> Self::V {
                [self.0.add_v(a[0], b[0]), self.0.add_v(a[1], b[1])]
            }
            #[inline(always)]
            fn sub_v(self, a: Self::V, b: Self::V) -> Self::V {
                [self.0.sub_v(a[0], b[0]), self.0.sub_v(a[1], b[1])]
            }
            #[inline(always)]
            fn mul_v(self, a: Self::V, b: Self::V) -> Self::V {
                [self.0.mul_v(a[0], b[0]), self.0.mul_v(a[1], b[1])]
            }
            #[inline(always)]
            fn div_v(self, a: Self::V, b: Self::V) -> Self::V {
                [self.0.div_v(a[0], b[0]), self.0.div_v(a[1], b[1])]
            }
            #[inline(always)]
            fn neg_v(self, a: Self::V) -> Self::V {
                [self.0.neg_v(a[0]), self.0.neg_v(a[1])]
            }
            #[inline(always)]
            fn sqrt_v(self, a: Self::V) -> Self::V {
                [self.0.sqrt_v(a[0]), self.0.sqrt_v(a[1])]
            }
            #[inline(always)]
            fn max_v(self, a: Self::V, b: Self::V) -> Self::V {
                [self.0.max_v(a[0], b[0]), self.0.max_v(a[1], b[1])]
            }
            #[inline(always)]
            fn min_v(self, a: Self::V, b: Self::V) -> Self::V {
                [self.0.min_v(a[0], b[0]), self.0.min_v(a[1], b[1])]
            }
            #[inline(always)]
            fn lt_v(self, a: Self::V, b: Self::V) -> Self::K {
                [self.0.lt_v(a[0], b[0]), self.0.lt_v(a[1], b[1])]
            }
            #[inline(always)]
            fn le_v(self, a: Self::V, b: Self::V) -> Self::K {
                [self.0.le_v(a[0], b[0]), self.0.le_v(a[1], b[1])]
            }
            #[inline(always)]
            fn gt_v(self, a: Self::V, b: Self::V) -> Self::K {
                [self.0.gt_v(a[0], b[0]), self.0.gt_v(a[1], b[1])]
            }
            #[inline(always)]
            fn ge_v(self, a: Self::V, b: Self::V) -> Self::K {
                [self.0.ge_v(a[0], b[0]), self.0.ge_v(a[1], b[1])]
            }
            #[inline(always)]
            fn eq_v(self, a: Self::V, b: Self::V) -> Self::K {
                [self.0.eq_v(a[0], b[0]), self.0.eq_v(a[1], b[1])]
            }
            #[inline(always)]
            fn finite_v(self, a: Self::V) -> Self::K {
                [self.0.finite_v(a[0]), self.0.finite_v(a[1])]
            }
            #[inline(always)]
            fn select_v(self, k: Self::K, a: Self::V, b: Self::V) -> Self::V {
                [self.0.select_v(k[0], a[0], b[0]), self.0.select_v(k[1], a[1], b[1])]
            }
            #[inline(always)]
            fn and_k(self, a: Self::K, b: Self::K) -> Self::K {
                [self.0.and_k(a[0], b[0]), self.0.and_k(a[1], b[1])]
            }
            #[inline(always)]
            fn or_k(self, a: Self::K, b: Self::K) -> Self::K {
                [self.0.or_k(a[0], b[0]), self.0.or_k(a[1], b[1])]
            }
            #[inline(always)]
            fn not_k(self, a: Self::K) -> Self::K {
                [self.0.not_k(a[0]), self.0.not_k(a[1])]
            }
            #[inline(always)]
            fn and_not_k(self, a: Self::K, b: Self::K) -> Self::K {
                [self.0.and_not_k(a[0], b[0]), self.0.and_not_k(a[1], b[1])]
            }
            #[inline(always)]
            fn bits_k(self, a: Self::K) -> u32 {
                self.0.bits_k(a[0]) | self.0.bits_k(a[1]) << $w
            }
            #[inline(always)]
            fn row_index(self, t: Self::V) -> [usize; $w2] {
                let (lo, hi) = (self.0.row_index(t[0]), self.0.row_index(t[1]));
                core::array::from_fn(|i| if i < $w { lo[i] } else { hi[i - $w] })
            }
            #[inline(always)]
            fn gather_rows(self, tables: &Tables, first: usize, t: Self::V, inverse: Self::K) -> [Self::V; 7] {
                let lo = self.0.gather_rows(tables, first, t[0], inverse[0]);
                let hi = self.0.gather_rows(tables, first + $w, t[1], inverse[1]);
                core::array::from_fn(|k| [lo[k], hi[k]])
            }
            fn period<const MASS: bool>(
self, g: &Group<$w2, Self>, s: &mut State<$w2, Self>, u: &Inputs<$w2, Self>, clock: &Clock<$w2>) -> Period<$w2, Self> {
                // SAFETY: a pair exists only if its inner instruction set's
                // `new` found it on this CPU.
                unsafe { $entry::<MASS>(g, s, u, clock) }
            }
        }
    };
}

pair!(
    /// 16 lanes on AVX-512 F, two vectors at a time.
    Avx512x2, Avx512, 8, 16, "avx512f", period_avx512x2
);
pair!(
    /// 8 lanes on AVX2, two vectors at a time.
    Avx2x2, Avx2, 4, 8, "avx2", period_avx2x2
);
pair!(
    /// 4 lanes on SSE2, two vectors at a time.
    Sse2x2, Sse2, 2, 4, "sse2", period_sse2x2
);

impl Sse2 {
    /// The instruction set: SSE2 is part of x86-64.
    #[allow(clippy::unnecessary_wraps)]
    pub fn new() -> Option<Self> {
        Some(Self)
    }
}
