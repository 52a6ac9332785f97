//! Vectors of `W` doubles on one instruction set, and runtime CPU dispatch.
//!
//! An [`Isa`] is a zero-sized token that proves its instruction set is on
//! this CPU: [`Sse2`] is the x86-64 baseline; [`Avx2`] and [`Avx512`] are
//! made only by their `new`, which asks the CPU (`is_x86_feature_detected!`).
//! Every vector [`F`] and mask [`M`] carries its token, so holding one proves
//! the instructions its operations use are there; each operation is one
//! `core::arch` intrinsic, called through the token. The kernel is inlined
//! into one `#[target_feature]` function per instruction set
//! ([`Kernel::period`](super::kernel::Kernel::period)), where the intrinsics compile to single instructions.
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

mod avx2;
mod avx512;
mod sse2;

use core::ops::{Add, BitAnd, BitOr, Div, Mul, Neg, Not, Sub};

pub use avx2::Avx2;
pub use avx512::Avx512;
pub use sse2::Sse2;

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

/// An instruction set's vectors two at a time: `2 W` lanes whose every
/// operation is two independent instructions, so that two dependency
/// chains are in flight (a run's plant step is a chain of dependent
/// operations; one vector of runs leaves the core waiting on latencies).
macro_rules! pair {
    ($(#[$doc:meta])* $name:ident, $inner:ident, $w:literal, $w2:literal) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Copy)]
        pub struct $name($inner);

        impl $name {
            /// The instruction set, if this CPU has its inner one.
            pub fn new() -> Option<Self> {
                $inner::new().map(Self)
            }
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
                let [a0, a1, a2, a3, a4, a5, a6] = self.0.gather_rows(tables, first, t[0], inverse[0]);
                let [b0, b1, b2, b3, b4, b5, b6] = self.0.gather_rows(tables, first + $w, t[1], inverse[1]);
                [[a0, b0], [a1, b1], [a2, b2], [a3, b3], [a4, b4], [a5, b5], [a6, b6]]
            }
        }
    };
}

pair!(
    /// 16 lanes on AVX-512 F, two vectors at a time.
    Avx512x2, Avx512, 8, 16
);
pair!(
    /// 8 lanes on AVX2, two vectors at a time.
    Avx2x2, Avx2, 4, 8
);
pair!(
    /// 4 lanes on SSE2, two vectors at a time.
    Sse2x2, Sse2, 2, 4
);
