//! The pressure-ratio factor of the unchoked branch of Eq. (4),
//! `psi(r) = sqrt(r^(2/k) - r^((k+1)/k))` for r in (C_r, 1], tabulated once
//! per ratio of specific heats k so that a flow evaluation needs no
//! transcendental function at all.
//!
//! # Why
//! In the closed loop every RK4 stage waits on both chambers' flows, and each
//! flow evaluated as written (or with one power, q = r^(1/k) = exp(ln(r)/k))
//! puts a `ln`, an `exp` and a `sqrt` on the critical path: about half the
//! time of a plant step (measured: `cargo bench -p pneuctl-core --bench core`,
//! see BENCHMARKS.md). Here the factor is split as
//!
//! `psi(r) = sqrt(1 - r) g(r)`, with `g(r) = sqrt((r^(2/k) - r^((k+1)/k)) / (1 - r))`,
//!
//! where `g` is analytic on [C_r, 1] (g(1) = sqrt((k-1)/k); its nearest
//! singularity is the branch point at r = 0). `g` is approximated around
//! each of the [`SEGMENTS`]` + 1` points of an equal grid on [C_r, 1] by the
//! degree-[`DEGREE`] polynomial interpolating it at the Chebyshev nodes of
//! that point's cell, evaluated by Estrin's scheme. A flow then costs one
//! `sqrt` and six multiply-adds; the ratio is a multiply when the fixed
//! pressure is upstream (supply, r = P_c/P_s) and, venting, the inverse
//! ratio w = P_c/P_atm is used with `psi(1/w) = sqrt(w - 1) G(w)`,
//! `G(w) = g(1/w)/sqrt(w)` tabulated the same way on [1, 1/C_r].
//!
//! # Accuracy
//! The nodes are evaluated with `ln_1p`/`exp_m1` (`1 - r` is exact for
//! r >= 1/2, Sterbenz), so `g` is good to a few ulp everywhere, including
//! near r = 1 where the formula as written loses accuracy by cancellation.
//! Each table is verified when it is built against that accurate formula at
//! points between the nodes; if the worst relative error exceeds
//! [`VERIFY_TOLERANCE`] (this happens for k above about 2.86, far outside
//! air's 1.4, where C_r approaches the branch point) the table is not used
//! and `psi` is evaluated as `sqrt(q^2 - r q)`, q = exp(ln(r)/k). The
//! verified error is below 1e-14 for k in (1, 1.67] (3.8e-15 at 1.4) and
//! below 1e-13 up to k = 2 (tested).
//!
//! Tables are shared: one per distinct k is built and cached (a few are kept),
//! so sweeping other parameters builds no table.

#[allow(unused_imports)]
use crate::prelude::*;

use crate::math;

use alloc::sync::Arc;
#[cfg(feature = "std")]
use std::sync::{Mutex, PoisonError};

/// Number of equal steps h of each interval; there are `SEGMENTS + 1`
/// polynomials, centred on the grid points lo + j h (j = 0..=SEGMENTS), each
/// fitted on [lo + (j - 1/2) h, lo + (j + 1/2) h].
pub const SEGMENTS: usize = 64;
/// Rows of a table: one per grid point.
pub const ROWS: usize = SEGMENTS + 1;
/// 1.5 * 2^52: for |t| < 2^51, `t + MAGIC` rounds t to the nearest integer
/// (ties to even) and holds it in the low mantissa bits, so the segment index
/// needs no float-to-integer conversion (and no saturation code) on the
/// critical path.
const MAGIC: f64 = 6_755_399_441_055_744.0;
/// Degree of the polynomial on each segment.
pub const DEGREE: usize = 5;
/// A table whose verified worst relative error in `g` exceeds this is not used.
pub const VERIFY_TOLERANCE: f64 = 1e-13;

/// One segment: its centre c and the coefficients b_0..b_5 of the local
/// polynomial `sum b_i (z - c)^i`, padded to 64 bytes (one cache line's size).
type Row = [f64; 8];

/// A function of one variable z on [lo, lo + SEGMENTS h], piecewise
/// polynomial around the grid points lo + j h (see the module docs).
#[derive(Clone, PartialEq)]
struct Segments {
    rows: [Row; ROWS],
    /// left end of the interval
    lo: f64,
    /// 1/h, h the grid step
    inv_h: f64,
}

impl Segments {
    /// Interpolate `f` on [lo, hi] at the Chebyshev nodes of every segment.
    fn fit(f: impl Fn(f64) -> f64, lo: f64, hi: f64) -> Self {
        let h = (hi - lo) / SEGMENTS as f64;
        let mut rows = [[0.0; 8]; ROWS];
        for (j, row) in rows.iter_mut().enumerate() {
            *row = fit_segment(&f, lo + j as f64 * h, 0.5 * h);
        }
        Self { rows, lo, inv_h: 1.0 / h }
    }

    /// The polynomial of z's segment at z (Estrin's scheme).
    #[allow(clippy::inline_always)]
    #[inline(always)]
    fn eval(&self, z: f64) -> f64 {
        // j = round((z - lo)/h) from the low bits of t + MAGIC; anything out
        // of [lo - h/2, hi + h/2] (or NaN) lands in some row, never out of bounds.
        #[allow(clippy::cast_possible_truncation)]
        let j = (((z - self.lo) * self.inv_h + MAGIC).to_bits() as usize & 0xff).min(SEGMENTS);
        let row = &self.rows[j];
        let d = z - row[0];
        let d2 = d * d;
        let d4 = d2 * d2;
        ((row[1] + row[2] * d) + d2 * (row[3] + row[4] * d)) + d4 * (row[5] + row[6] * d)
    }

    /// Worst relative error against `f` at 8 points per step between the
    /// nodes, and at both ends (infinite if anything is NaN).
    fn worst_error(&self, f: impl Fn(f64) -> f64) -> f64 {
        let samples = 8 * SEGMENTS;
        let h = 1.0 / (self.inv_h * samples as f64);
        let mut worst = 0.0_f64;
        for i in 0..=samples + 1 {
            let z = self.lo + (i as f64 - 0.5).clamp(0.0, samples as f64) * h;
            let want = f(z);
            let e = (self.eval(z) - want).abs() / want.abs();
            worst = if e.is_nan() { f64::INFINITY } else { worst.max(e) };
        }
        worst
    }
}

/// `psi` of Eq. (4) for one ratio of specific heats k (see the module docs).
#[derive(Clone, PartialEq)]
pub struct FlowTable {
    /// g(r) on [C_r, 1]
    ratio: Segments,
    /// G(w) = g(1/w)/sqrt(w) on [1, 1/C_r], w = p_u/p_d
    inverse: Segments,
    /// the ratio of specific heats the table is for
    k: f64,
    /// 1/k, for the fallback
    inv_k: f64,
    /// the polynomials passed verification and are used
    tabulated: bool,
    /// worst relative error of the polynomials, found at construction
    verified_error: f64,
}

impl core::fmt::Debug for FlowTable {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("FlowTable")
            .field("kappa", &self.k)
            .field("segments", &SEGMENTS)
            .field("degree", &DEGREE)
            .field("tabulated", &self.tabulated)
            .field("verified_error", &self.verified_error)
            // the 2 x 65 rows of coefficients would bury the rest
            .finish_non_exhaustive()
    }
}

/// `g(r)^2 (1 - r) = r^(2/k) (1 - r^((k-1)/k))` from `ln r` and `1 - r`,
/// accurately: `1 - r^((k-1)/k) = -exp_m1(((k-1)/k) ln r)`.
/// (Also for r a little above 1, where both factors change sign.)
fn g_squared(k: f64, ln_r: f64, one_minus_r: f64) -> f64 {
    math::exp(2.0 / k * ln_r) * -math::exp_m1((k - 1.0) / k * ln_r) / one_minus_r
}

/// `g(r) = sqrt((r^(2/k) - r^((k+1)/k)) / (1 - r))` for r in [C_r, 1]
/// and a little beyond (`ln r = ln_1p(-(1 - r))`, `1 - r` exact for
/// r in [1/2, 2]); the limit sqrt((k-1)/k) at r = 1.
fn g_accurate(k: f64, r: f64) -> f64 {
    let one_minus_r = 1.0 - r;
    if one_minus_r == 0.0 {
        return math::sqrt((k - 1.0) / k);
    }
    math::sqrt(g_squared(k, math::ln_1p(-one_minus_r), one_minus_r))
}

/// `G(w) = g(1/w) / sqrt(w)` for w = 1/r in [1, 1/C_r] and a little
/// beyond, so that `psi(1/w) = sqrt(w - 1) G(w)`: `ln r = -ln_1p(w - 1)`,
/// `1 - r = (w - 1)/w` (w - 1 exact for w in [1/2, 2]); the limit
/// sqrt((k-1)/k) at w = 1.
fn big_g_accurate(k: f64, w: f64) -> f64 {
    let w_minus_1 = w - 1.0;
    if w_minus_1 == 0.0 {
        return math::sqrt((k - 1.0) / k);
    }
    math::sqrt(g_squared(k, -math::ln_1p(w_minus_1), w_minus_1 / w) / w)
}

/// The critical pressure ratio C_r = (2/(k+1))^(k/(k-1)) of Eq. (4),
/// dimensionless, as `exp(-(k/(k-1)) ln_1p((k-1)/2))` (2/(k+1) =
/// 1/(1 + (k-1)/2)): accurate for k close to 1, where `2/(k+1)` rounds toward
/// 1 and the power as written drifts (to C_r = 1 at k = 1 + 1 ulp, instead of
/// the limit e^(-1/2)).
pub fn critical_ratio(k: f64) -> f64 {
    math::exp(-(k / (k - 1.0)) * math::ln_1p((k - 1.0) * 0.5))
}

/// `(2/(k+1))^((k+1)/(k-1))` of the choked flow of Eq. (4), computed as
/// [`critical_ratio`] is.
pub fn choked_power(k: f64) -> f64 {
    math::exp(-((k + 1.0) / (k - 1.0)) * math::ln_1p((k - 1.0) * 0.5))
}

/// The factor as written, with one power: sqrt(q^2 - r q), q = r^(1/k).
#[inline]
fn psi_direct(inv_k: f64, r: f64) -> f64 {
    let q = math::exp(math::ln(r) * inv_k);
    math::sqrt((q * q - r * q).max(0.0))
}

impl FlowTable {
    /// The table for ratio of specific heats `k` (> 1), from the cache or
    /// built (and verified) now. Without `std` there is no cache (no lock):
    /// each call builds the table (the same bits).
    #[cfg(not(feature = "std"))]
    pub fn for_kappa(k: f64) -> Arc<Self> {
        Arc::new(Self::build(k))
    }

    /// The table for ratio of specific heats `k` (> 1), from the cache or
    /// built (and verified) now.
    #[cfg(feature = "std")]
    pub fn for_kappa(k: f64) -> Arc<Self> {
        /// Tables kept: enough for a sweep that alternates a few k values.
        const KEEP: usize = 8;
        static CACHE: Mutex<Vec<Arc<FlowTable>>> = Mutex::new(Vec::new());
        // A poisoned lock only means another thread panicked while holding it;
        // the cache is a plain list and stays usable.
        let mut cache = CACHE.lock().unwrap_or_else(PoisonError::into_inner);
        // Keyed on k itself (distinct k may share the bits of 1/k).
        if let Some(t) = cache.iter().find(|t| t.k.to_bits() == k.to_bits()) {
            return Arc::clone(t);
        }
        let table = Arc::new(Self::build(k));
        if cache.len() >= KEEP {
            cache.remove(0);
        }
        cache.push(Arc::clone(&table));
        table
    }

    /// Fit and verify the table for `k` (no cache).
    pub fn build(k: f64) -> Self {
        let c_r = critical_ratio(k);
        let g = |r: f64| g_accurate(k, r);
        let big_g = |w: f64| big_g_accurate(k, w);
        let ratio = Segments::fit(g, c_r, 1.0);
        let inverse = Segments::fit(big_g, 1.0, 1.0 / c_r);
        let verified_error = ratio.worst_error(g).max(inverse.worst_error(big_g));
        Self { ratio, inverse, k, inv_k: 1.0 / k, tabulated: verified_error <= VERIFY_TOLERANCE, verified_error }
    }

    /// `psi(r) = sqrt(r^(2/k) - r^((k+1)/k))` of Eq. (4) for r = p_d/p_u in
    /// (C_r, 1], dimensionless; 0 at r = 1 (clipped at 0 against rounding
    /// just above 1).
    // Measured: without forced inlining the RK4 stages stay calls (~30 %
    // slower closed loop); see BENCHMARKS.md.
    #[allow(clippy::inline_always)]
    #[inline(always)]
    pub fn psi(&self, r: f64) -> f64 {
        if self.tabulated {
            math::sqrt((1.0 - r).max(0.0)) * self.ratio.eval(r)
        } else {
            psi_direct(self.inv_k, r)
        }
    }

    /// `psi(1/w)` for the inverse ratio w = p_u/p_d in [1, 1/C_r),
    /// dimensionless: what an outflow needs when the downstream pressure is
    /// the fixed one (venting to P_atm: w = P_c/P_atm is a multiply, where
    /// r = P_atm/P_c would be a division).
    #[allow(clippy::inline_always)]
    #[inline(always)]
    pub fn psi_inverse(&self, w: f64) -> f64 {
        if self.tabulated {
            math::sqrt((w - 1.0).max(0.0)) * self.inverse.eval(w)
        } else {
            psi_direct(self.inv_k, 1.0 / w)
        }
    }

    /// `psi(r)` with one power as written, `sqrt(q^2 - r q)`, q = r^(1/k):
    /// what [`psi`](Self::psi) replaces, for comparison.
    pub fn psi_direct(&self, r: f64) -> f64 {
        psi_direct(self.inv_k, r)
    }

    /// The polynomials of `g(r)` on [C_r, 1]: `(lo, 1/h, rows)`; row j
    /// (j = 0..=SEGMENTS) is centred on c = lo + j h, covers [c - h/2, c + h/2]
    /// and is `[c, b_0, .., b_5, 0]` with `g(r) ~ sum b_i (r - c)^i`,
    /// evaluated as in [`psi`](Self::psi).
    pub fn ratio_segments(&self) -> (f64, f64, &[[f64; 8]; ROWS]) {
        (self.ratio.lo, self.ratio.inv_h, &self.ratio.rows)
    }

    /// The polynomials of `G(w) = g(1/w)/sqrt(w)` on [1, 1/C_r], laid out
    /// as in [`ratio_segments`](Self::ratio_segments).
    pub fn inverse_segments(&self) -> (f64, f64, &[[f64; 8]; ROWS]) {
        (self.inverse.lo, self.inverse.inv_h, &self.inverse.rows)
    }

    /// The ratio of specific heats κ the table is for.
    pub fn kappa(&self) -> f64 {
        self.k
    }

    /// Whether the polynomials are used (they passed verification).
    pub fn is_tabulated(&self) -> bool {
        self.tabulated
    }

    /// Worst relative error of the polynomials found at construction.
    pub fn verified_error(&self) -> f64 {
        self.verified_error
    }
}

/// Coefficients (in powers of z - `centre`) of the polynomial of degree
/// [`DEGREE`] interpolating `f` at the Chebyshev nodes of
/// [`centre - half`, `centre + half`]; the row is `[centre, b_0, .., b_5, 0]`.
fn fit_segment(f: impl Fn(f64) -> f64, centre: f64, half: f64) -> Row {
    const M: usize = DEGREE + 1;
    // Chebyshev coefficients a_n of f(centre + half u), u in [-1, 1].
    let theta: [f64; M] = core::array::from_fn(|i| (i as f64 + 0.5) * core::f64::consts::PI / M as f64);
    let values: [f64; M] = core::array::from_fn(|i| f(centre + half * math::cos(theta[i])));
    let mut cheb = [0.0; M];
    for (n, a) in cheb.iter_mut().enumerate() {
        let sum: f64 = values.iter().zip(&theta).map(|(v, t)| v * math::cos(n as f64 * t)).sum();
        *a = sum * 2.0 / M as f64;
    }
    cheb[0] *= 0.5;
    // sum a_n T_n(u) in powers of u, with T_{n+1} = 2u T_n - T_{n-1}.
    let mut mono = [0.0; M];
    let (mut t_prev, mut t_cur) = ([0.0; M], [0.0; M]);
    t_prev[0] = 1.0; // T_0
    t_cur[1] = 1.0; // T_1
    for (m, c) in mono.iter_mut().zip(&t_prev) {
        *m += cheb[0] * c;
    }
    for &a in &cheb[1..] {
        for (m, c) in mono.iter_mut().zip(&t_cur) {
            *m += a * c;
        }
        let mut t_next = [0.0; M];
        for i in 0..M {
            t_next[i] = -t_prev[i] + if i > 0 { 2.0 * t_cur[i - 1] } else { 0.0 };
        }
        t_prev = t_cur;
        t_cur = t_next;
    }
    // u = (z - centre) / half: b_i = mono_i / half^i.
    let mut row = [0.0; 8];
    row[0] = centre;
    let mut scale = 1.0;
    for (b, m) in row[1..=M].iter_mut().zip(mono) {
        *b = m * scale;
        scale /= half;
    }
    row
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_table_is_a_pure_function_of_kappa() {
        // The vector env's lanes rely on it: a plant whose table the cache
        // built anew (after other kappas pushed the first out) reads the same
        // rows as the batch's copy of the first.
        let bits = |t: &FlowTable| {
            let (r, i) = (t.ratio_segments(), t.inverse_segments());
            let rows = r.2.iter().chain(i.2).flatten().map(|v| v.to_bits()).collect::<Vec<_>>();
            (r.0.to_bits(), r.1.to_bits(), i.0.to_bits(), i.1.to_bits(), rows, t.is_tabulated())
        };
        // (Built here, not evicted from the shared cache: other tests rely on it.)
        for k in [1.3, 1.4, 1.67] {
            let first = FlowTable::build(k);
            assert_eq!(bits(&first), bits(&FlowTable::build(k)), "k = {k}");
            assert_eq!(bits(&first), bits(&FlowTable::for_kappa(k)), "k = {k}");
        }
    }

    #[test]
    fn tables_for_physical_kappa_are_used_and_accurate() {
        // Ideal gases have k in (1, 5/3]; beyond, the segments reach toward
        // the branch point and the error grows, still well inside 1e-12.
        for (k, tol) in [(1.000_001, 1e-14), (1.1, 1e-14), (1.3, 1e-14), (1.4, 1e-14), (1.67, 1e-14), (2.0, 1e-13)] {
            let t = FlowTable::build(k);
            assert!(t.is_tabulated(), "k = {k}: {t:?}");
            assert!(t.verified_error() < tol, "k = {k}: {t:?}");
        }
    }

    #[test]
    fn any_kappa_is_within_1e_12_of_the_direct_formula() {
        // Tabulated or not (the verification decides), psi agrees with the
        // one-power formula to 1e-12, or to that formula's own conditioning
        // where it is worse: its radicand q^2 - r q ~ q^2 (1 - r)(k - 1)/k
        // comes from a cancellation, relative error ~ eps k/((1 - r)(k - 1)).
        for i in 0..=60 {
            let k = 1.01 * 1.04_f64.powi(i); // 1.01 .. ~10.6
            let t = FlowTable::build(k);
            let c_r = t.ratio.lo;
            for j in 1..1000 {
                let r = c_r + (1.0 - 1e-3 - c_r) * f64::from(j) / 1000.0;
                let tol = 1e-12_f64.max(4.0 * f64::EPSILON * k / ((1.0 - r) * (k - 1.0)));
                let (got, want) = (t.psi(r), t.psi_direct(r));
                assert!((got - want).abs() <= tol * want, "k = {k} r = {r}: {got} vs {want} ({t:?})");
                let (got, want) = (t.psi_inverse(1.0 / r), t.psi_direct(r));
                assert!((got - want).abs() <= tol * want, "k = {k} w = 1/{r}: {got} vs {want} ({t:?})");
            }
        }
    }

    #[test]
    fn very_large_kappa_falls_back_to_the_direct_formula() {
        let t = FlowTable::build(100.0);
        assert!(!t.is_tabulated(), "{t:?}");
        for r in [0.1, 0.5, 0.9] {
            assert_eq!(t.psi(r).to_bits(), t.psi_direct(r).to_bits());
            assert_eq!(t.psi_inverse(1.0 / r).to_bits(), t.psi_direct(1.0 / (1.0 / r)).to_bits());
        }
    }

    #[test]
    fn psi_agrees_with_the_accurate_formula_densely() {
        for k in [1.3, 1.4, 1.67] {
            let t = FlowTable::build(k);
            let mut worst = 0.0_f64;
            for i in 0..=100_000 {
                let c_r = t.ratio.lo;
                let r = c_r + (1.0 - c_r) * f64::from(i) / 100_000.0;
                let want = (1.0 - r).sqrt() * g_accurate(k, r);
                let got = t.psi(r);
                if want == 0.0 {
                    assert_eq!(got, 0.0);
                } else {
                    worst = worst.max((got - want).abs() / want);
                }
            }
            assert!(worst < 1e-14, "k = {k}: {worst:e}");
        }
    }

    #[test]
    fn psi_inverse_agrees_with_psi_of_the_reciprocal() {
        for k in [1.3, 1.4, 1.67] {
            let t = FlowTable::build(k);
            let top = 1.0 / t.ratio.lo;
            let mut worst = 0.0_f64;
            for i in 1..=100_000 {
                // w - 1 exact and 1/w = r well conditioned: compare away from w = 1,
                // where psi(1/w) itself loses accuracy to the rounding of 1/w.
                let w = 1.01 + (top - 1.01) * f64::from(i) / 100_000.0;
                let want = (1.0 - 1.0 / w).sqrt() * g_accurate(k, 1.0 / w);
                worst = worst.max((t.psi_inverse(w) - want).abs() / want);
                // and against the accurate G directly, everywhere
                let w1 = 1.0 + (top - 1.0) * f64::from(i) / 100_000.0;
                let want1 = (w1 - 1.0).sqrt() * big_g_accurate(k, w1);
                worst = worst.max((t.psi_inverse(w1) - want1).abs() / want1);
            }
            assert!(worst < 1e-13, "k = {k}: {worst:e}");
        }
    }

    #[test]
    fn psi_is_zero_at_one_and_never_nan_just_above() {
        let t = FlowTable::build(1.4);
        assert_eq!(t.psi(1.0), 0.0);
        assert_eq!(t.psi(f64::from_bits(1.0_f64.to_bits() + 1)), 0.0);
        assert_eq!(t.psi_inverse(1.0), 0.0);
        assert_eq!(t.psi_inverse(f64::from_bits(1.0_f64.to_bits() - 1)), 0.0);
    }

    #[test]
    fn cache_shares_tables_per_kappa() {
        let a = FlowTable::for_kappa(1.4);
        let b = FlowTable::for_kappa(1.4);
        assert!(Arc::ptr_eq(&a, &b));
        let c = FlowTable::for_kappa(1.3);
        assert!(!Arc::ptr_eq(&a, &c));
    }
}
