//! The lane kernel compiled for each instruction set.
//!
//! [`plant::period`](super::plant::period) is generic over the instruction
//! set ([`Isa`]); [`Kernel::period`] runs it inside a function compiled with
//! that set's `#[target_feature]`, where every vector operation (each
//! `#[inline(always)]`) becomes single instructions. SSE2 is the x86-64
//! baseline and needs no such function.
//!
//! Apart from [`super::isa`] so that the vectors know nothing of the plant
//! that uses them: `isa` <- `plant` <- `kernel`.

// Calling a `#[target_feature]` function is `unsafe` from code compiled
// without the feature: each call below is made through a token that proves
// the CPU has it.
#![allow(unsafe_code)]

use super::isa::{Avx2, Avx2x2, Avx512, Avx512x2, Isa, Sse2, Sse2x2};
use super::plant::{period, Clock, Group, Inputs, Period, State};

/// An instruction set whose lane kernel is compiled for it.
pub trait Kernel<const W: usize>: Isa<W> {
    /// One controller period of the plant in every lane,
    /// [`period`](super::plant::period), compiled for this instruction set.
    fn period<const MASS: bool>(
        self,
        g: &Group<W, Self>,
        s: &mut State<W, Self>,
        u: &Inputs<W, Self>,
        clock: &Clock<W>,
    ) -> Period<W, Self>;
}

impl Kernel<2> for Sse2 {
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

/// The kernel of `$name` (`$w` lanes) in a function compiled with
/// `$feature`.
macro_rules! compiled {
    ($name:ident, $w:literal, $feature:literal, $entry:ident) => {
        #[target_feature(enable = $feature)]
        fn $entry<const MASS: bool>(
            g: &Group<$w, $name>,
            s: &mut State<$w, $name>,
            u: &Inputs<$w, $name>,
            clock: &Clock<$w>,
        ) -> Period<$w, $name> {
            period::<_, _, MASS>(g, s, u, clock)
        }

        impl Kernel<$w> for $name {
            fn period<const MASS: bool>(
                self,
                g: &Group<$w, Self>,
                s: &mut State<$w, Self>,
                u: &Inputs<$w, Self>,
                clock: &Clock<$w>,
            ) -> Period<$w, Self> {
                // SAFETY: the token exists only if its `new` found the
                // instruction set on this CPU (a pair: its inner set).
                unsafe { $entry::<MASS>(g, s, u, clock) }
            }
        }
    };
}

compiled!(Avx2, 4, "avx2", period_avx2);
compiled!(Avx512, 8, "avx512f", period_avx512);
compiled!(Sse2x2, 4, "sse2", period_sse2x2);
compiled!(Avx2x2, 8, "avx2", period_avx2x2);
compiled!(Avx512x2, 16, "avx512f", period_avx512x2);
