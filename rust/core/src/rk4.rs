//! The classical fourth-order Runge-Kutta step, written once for every
//! integrator of the crate: the default plant ([`crate::plant`]), the
//! full-fidelity plant with or without a tube's transport lag and the
//! segmented lines ([`crate::fidelity`]).
//!
//! One step of length dt from (t, y), the derivative held in between:
//! y1 = y + (k1 + 2 k2 + 2 k3 + k4) dt/6, with k1 at (t, y), k2 at
//! (t + dt/2, y + k1 dt/2), k3 at (t + dt/2, y + k2 dt/2) and k4 at
//! (t + dt, y + k3 dt). Every component is combined as
//! `y + (k1 + (k2 + k3) * 2 + k4) * (dt / 6)`: the floating-point
//! operations, and their order, every integrator of the crate has always
//! done (its results are bitwise those of the hand-written steps it
//! replaced, and the SIMD lanes of [`crate::lanes`] equal it bitwise).

#[allow(unused_imports)]
use crate::prelude::*;

/// A state RK4 can step with derivatives `D`.
pub trait Stage<D> {
    /// The stage's state `self + d h` (`h` a time, s), component-wise.
    #[must_use]
    fn stage(&self, d: &D, h: f64) -> Self;
    /// The step's end `self + (k1 + (k2 + k3) * 2 + k4) * w`, component-wise.
    #[must_use]
    fn step(&self, k: [&D; 4], w: f64) -> Self;
}

/// Rates integrated over the step alongside the state (mass and energy
/// flows): `(k1 + (k2 + k3) * 2 + k4) * w`, component-wise.
pub trait Weigh {
    /// The four stages' rates weighted by RK4 (`w` = dt/6).
    fn weigh(k: [&Self; 4], w: f64) -> Self;
}

/// RK4's combination of one component's four stage rates.
#[inline(always)]
#[allow(clippy::inline_always)]
pub fn weigh(k1: f64, k2: f64, k3: f64, k4: f64, w: f64) -> f64 {
    (k1 + (k2 + k3) * 2.0 + k4) * w
}

#[allow(clippy::inline_always)]
impl<const N: usize> Weigh for [f64; N] {
    #[inline(always)]
    fn weigh(k: [&Self; 4], w: f64) -> Self {
        core::array::from_fn(|j| weigh(k[0][j], k[1][j], k[2][j], k[3][j], w))
    }
}

#[allow(clippy::inline_always)]
impl<const N: usize> Stage<[f64; N]> for [f64; N] {
    #[inline(always)]
    fn stage(&self, d: &Self, h: f64) -> Self {
        core::array::from_fn(|j| self[j] + d[j] * h)
    }

    #[inline(always)]
    fn step(&self, k: [&Self; 4], w: f64) -> Self {
        core::array::from_fn(|j| self[j] + weigh(k[0][j], k[1][j], k[2][j], k[3][j], w))
    }
}

/// Two states stepped together (the plant and a lag, the plant and its lines).
#[allow(clippy::inline_always)]
impl<A: Stage<DA>, B: Stage<DB>, DA, DB> Stage<(DA, DB)> for (A, B) {
    #[inline(always)]
    fn stage(&self, d: &(DA, DB), h: f64) -> Self {
        (self.0.stage(&d.0, h), self.1.stage(&d.1, h))
    }

    #[inline(always)]
    fn step(&self, k: [&(DA, DB); 4], w: f64) -> Self {
        (self.0.step(k.map(|d| &d.0), w), self.1.step(k.map(|d| &d.1), w))
    }
}

/// One classical RK4 step of length `dt` (s) from time `t` (s) and state
/// `y`; `rates(y, t)` gives the derivative at a stage and the flows to
/// integrate with it. Returns the new state and the flows' integrals over
/// the step (the same weights).
// Inlined always: the stages must stay in the caller's loop (measured on
// the default plant: as calls, ~30 % slower closed loop; BENCHMARKS.md).
#[inline(always)]
#[allow(clippy::inline_always)]
pub fn rk4<S: Stage<D>, D, F: Weigh>(y: &S, t: f64, dt: f64, mut rates: impl FnMut(&S, f64) -> (D, F)) -> (S, F) {
    let h = 0.5 * dt;
    let (t_mid, t_end) = (t + h, t + dt);
    let (k1, f1) = rates(y, t);
    let (k2, f2) = rates(&y.stage(&k1, h), t_mid);
    let (k3, f3) = rates(&y.stage(&k2, h), t_mid);
    let (k4, f4) = rates(&y.stage(&k3, dt), t_end);
    let w = dt / 6.0;
    (y.step([&k1, &k2, &k3, &k4], w), F::weigh([&f1, &f2, &f3, &f4], w))
}

/// No flows integrated alongside the state.
#[allow(clippy::inline_always)]
impl Weigh for () {
    #[inline(always)]
    fn weigh(_: [&Self; 4], _: f64) -> Self {}
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rk4_is_exact_for_a_cubic_and_fourth_order_for_an_exponential() {
        // y' = 3 t^2: RK4 integrates polynomials of degree <= 3 in t exactly.
        let (y, ()) = rk4(&[1.0], 0.5, 0.25, |_: &[f64; 1], t| ([3.0 * t * t], ()));
        assert!((y[0] - (1.0 + 0.75_f64.powi(3) - 0.5_f64.powi(3))).abs() < 1e-15);
        // y' = y: one step's error is dt^5/120 to leading order.
        let err = |dt: f64| (rk4(&[1.0], 0.0, dt, |y: &[f64; 1], _| (*y, ())).0[0] - dt.exp()).abs();
        let ratio = err(0.1) / err(0.05);
        assert!((ratio - 32.0).abs() < 1.0, "{ratio}");
    }

    #[test]
    fn the_flows_are_weighted_as_the_state() {
        // A flow equal to the state's rate integrates to the state's change
        // (from 0, bitwise: the same operations on the same numbers).
        let (y, dm) = rk4(&[0.0, 0.0], 0.3, 0.1, |y: &[f64; 2], t| ([y[1] + 1.0, t], [y[1] + 1.0, t]));
        assert_eq!(y.map(f64::to_bits), dm.map(f64::to_bits));
        assert!(dm[0] > 0.1 && dm[1] > 0.0);
    }
}
