//! Algebraic model of the actuator: orifice flow (4), the 3-way valve, force
//! (1), stiffness (18), the control-affine form (21)-(29), the flow bounds
//! (36)-(37), the feasible stiffness band and the valve inversion.
//!
//! All functions are pure: `f(params, state, ...)`. SI units, pressures absolute.

#[allow(unused_imports)]
use crate::prelude::*;

use nalgebra::{Matrix2, Vector2, Vector4};
use serde::{Deserialize, Serialize};

use crate::error::{bounded, fmt_g, CoreError, Result};
use crate::params::Params;

/// State of the plant: position, velocity, the two chamber pressures.
/// `Copy`, 32 bytes.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct State {
    /// piston position x, m (x > 0 grows chamber a; stroke [-L/2, L/2])
    pub x: f64,
    /// piston velocity v = dx/dt, m/s
    pub v: f64,
    /// chamber a pressure P_a, Pa absolute
    pub p_a: f64,
    /// chamber b pressure P_b, Pa absolute
    pub p_b: f64,
}

impl State {
    /// New state from its four components.
    pub const fn new(x: f64, v: f64, p_a: f64, p_b: f64) -> Self {
        Self { x, v, p_a, p_b }
    }

    /// As a column `[x, v, p_a, p_b]`.
    pub fn to_vector(self) -> Vector4<f64> {
        Vector4::new(self.x, self.v, self.p_a, self.p_b)
    }

    /// From a column `[x, v, p_a, p_b]`.
    pub fn from_vector(y: &Vector4<f64>) -> Self {
        Self::new(y[0], y[1], y[2], y[3])
    }

    /// As an array `[x, v, p_a, p_b]`.
    pub fn to_array(self) -> [f64; 4] {
        [self.x, self.v, self.p_a, self.p_b]
    }

    /// All four components finite.
    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.v.is_finite() && self.p_a.is_finite() && self.p_b.is_finite()
    }

    /// Default initial state: at rest at x = 0, P_a halfway between P_atm
    /// and P_s, P_b such that F = 0 in (1).
    pub fn rest(p: &Params) -> Self {
        let p_a = 0.5 * (p.p_atm + p.p_s);
        let p_b = (p_a * p.a_a - p.p_atm * p.a_r) / p.a_b;
        Self::new(0.0, 0.0, p_a, p_b)
    }
}

/// Chamber lengths `(l_a, l_b) = (x_mid,a + x, x_mid,b - x)`, m (Eqs. (9), (14)).
#[inline]
pub fn chamber_lengths(p: &Params, x: f64) -> (f64, f64) {
    (p.x_mid_a + x, p.x_mid_b - x)
}

/// Lowest plausible chamber pressure in a state given as an argument, as a
/// fraction of P_atm (absolute): a vented chamber expanding fast dips below
/// atmosphere, but never to a hundredth of it.
pub const P_MIN_FRACTION: f64 = 0.01;
/// Highest plausible chamber pressure in a state given as an argument, as a
/// multiple of P_s: a closed chamber compressed by the moving mass rises
/// above supply (about 2x at full speed on the defaults), never tenfold.
pub const P_MAX_FACTOR: f64 = 10.0;
/// Highest plausible piston speed in a state given as an argument, m/s
/// (pneumatic cylinders run below about 10 m/s).
pub const V_MAX: f64 = 100.0;

/// Check a measured or given state: finite, pressures in the plausible
/// range [`P_MIN_FRACTION`] P_atm ..= [`P_MAX_FACTOR`] P_s, |v| <= [`V_MAX`],
/// and both chamber lengths positive (|x| < L/2 + l_dead). States a little
/// past the stroke, as the end stops compress, are accepted here.
pub fn check_state(p: &Params, s: &State) -> Result<()> {
    let (p_lo, p_hi) = (P_MIN_FRACTION * p.p_atm, P_MAX_FACTOR * p.p_s);
    for (name, v) in [("state.p_a", s.p_a), ("state.p_b", s.p_b)] {
        if !(v.is_finite() && v >= p_lo && v <= p_hi) {
            return Err(CoreError::arg(
                name,
                v,
                format!(
                    "finite and within [{}, {}] Pa absolute ({P_MIN_FRACTION} p_atm to {P_MAX_FACTOR} \
                     p_supply){}",
                    fmt_g(p_lo),
                    fmt_g(p_hi),
                    pressure_slip(v, p.p_atm, p_lo, p_hi)
                ),
            ));
        }
    }
    bounded("state.v", s.v, V_MAX, "m/s")?;
    let lim = p.x_mid_a.min(p.x_mid_b);
    if !(s.x > -p.x_mid_a && s.x < p.x_mid_b) {
        return Err(CoreError::arg(
            "state.x",
            s.x,
            format!("inside the cylinder, |x| < L/2 + dead_length = {} m", fmt_g(lim)),
        ));
    }
    Ok(())
}

/// The likely slip behind a chamber pressure `v` (Pa) outside the
/// plausible `[p_lo, p_hi]`, as a suffix of the error: kPa or bar given as
/// Pa (the value scaled by 1e3 or 1e5 is plausible), a gauge pressure
/// given (the value plus `p_atm` is plausible: 0 is a vented chamber, a
/// negative value a vacuum), or nothing.
pub fn pressure_slip(v: f64, p_atm: f64, p_lo: f64, p_hi: f64) -> String {
    let plausible = |x: f64| x.is_finite() && x >= p_lo && x <= p_hi;
    let mut hints = Vec::new();
    match (v > 0.0 && plausible(v * 1.0e3), v > 0.0 && plausible(v * 1.0e5)) {
        (true, true) => hints.push("kPa or bar given as Pa?".to_string()),
        (true, false) => hints.push("kPa given as Pa?".to_string()),
        (false, true) => hints.push("bar given as Pa?".to_string()),
        (false, false) => {}
    }
    if plausible(v + p_atm) {
        hints.push(format!(
            "a gauge pressure? pressures are absolute: gauge + p_atm ({} Pa), so a vented chamber is {} Pa",
            fmt_g(p_atm),
            fmt_g(p_atm)
        ));
    }
    if hints.is_empty() {
        String::new()
    } else {
        format!("; {}", hints.join(" or "))
    }
}

/// Check a state that starts a simulation: [`check_state`] and |x| <= L/2.
pub fn check_initial_state(p: &Params, s: &State) -> Result<()> {
    check_state(p, s)?;
    let h = p.half_stroke();
    if s.x.abs() > h {
        return Err(CoreError::arg("state.x", s.x, format!("within the stroke [-{0}, {0}] m", fmt_g(h))));
    }
    Ok(())
}

/// Eq. (4), its typesetting corrected (docs/model.md): mass flow through an orifice of area
/// `area` (m^2) from `p_u` to `p_d` (Pa, `p_u >= p_d > 0`), kg/s.
///
/// - choked, r = p_d/p_u <= C_r: `C_f A_v p_u sqrt(k/(RT) (2/(k+1))^((k+1)/(k-1)))`
/// - unchoked: `C_f A_v p_u sqrt(2k/(RT(k-1))) sqrt(r^(2/k) - r^((k+1)/k))`
///
/// No transcendental function: the factor sqrt(r^(2/k) - r^((k+1)/k)) is
/// [`FlowTable::psi`](crate::flow_table::FlowTable::psi), tabulated per k.
#[inline]
fn orifice_forward(p: &Params, p_u: f64, p_d: f64, area: f64) -> f64 {
    let r = p_d / p_u;
    if r <= p.c_r {
        p.choked_coef * area * p_u
    } else {
        p.unchoked_coef * area * p_u * p.flow.psi(r)
    }
}

/// Eq. (4) through the supply port: net mass flow INTO a chamber at `p_c`
/// (Pa) per m^2 of supply opening, kg/(s m^2); negative when the chamber is
/// above supply.
///
/// `mass_flow(p, P_s, p_c, 1.0)` but for rounding: below supply
/// r = p_c (1/P_s) is a multiply. Zero at p_c = P_s (NaN for NaN p_c).
// Measured: left to the compiler these stay calls inside the RK4 stages
// (spills around them, ~25 % slower plant step); see BENCHMARKS.md.
#[allow(clippy::inline_always)]
#[inline(always)]
pub(crate) fn supply_gain(p: &Params, p_c: f64) -> f64 {
    if p_c < p.p_s {
        let r = p_c * p.inv_p_s;
        if r <= p.c_r {
            p.choked_coef * p.p_s
        } else {
            p.unchoked_coef * p.p_s * p.flow.psi(r)
        }
    } else if p_c > p.p_s {
        -orifice_forward(p, p_c, p.p_s, 1.0)
    } else {
        0.0 * p_c
    }
}

/// Eq. (4) through the exhaust port: net mass flow INTO a chamber at `p_c`
/// (Pa) per m^2 of exhaust opening, kg/(s m^2); negative (venting) when the
/// chamber is above P_atm.
///
/// `mass_flow(p, P_atm, p_c, 1.0)` but for rounding: venting needs no
/// division, the choked test r = P_atm/p_c <= C_r is made as
/// p_c >= P_atm/C_r and the unchoked factor is taken of the inverse ratio
/// w = p_c/P_atm ([`FlowTable::psi_inverse`](crate::flow_table::FlowTable::psi_inverse)). Zero at
/// p_c = P_atm (NaN for NaN p_c).
// Measured: left to the compiler these stay calls inside the RK4 stages
// (spills around them, ~25 % slower plant step); see BENCHMARKS.md.
#[allow(clippy::inline_always)]
#[inline(always)]
pub(crate) fn exhaust_gain(p: &Params, p_c: f64) -> f64 {
    if p_c > p.p_atm {
        if p_c >= p.p_choke_exhaust {
            -(p.choked_coef * p_c)
        } else {
            -(p.unchoked_coef * p_c * p.flow.psi_inverse(p_c * p.inv_p_atm))
        }
    } else if p_c < p.p_atm {
        orifice_forward(p, p.p_atm, p_c, 1.0)
    } else {
        0.0 * p_c
    }
}

/// Eq. (4) for either direction: mass flow from `p_up` toward `p_down`
/// through `area` (m^2), kg/s. Negative when `p_down > p_up` (the flow then
/// runs backwards, from the higher to the lower pressure).
#[inline]
pub fn mass_flow(p: &Params, p_up: f64, p_down: f64, area: f64) -> f64 {
    if p_up >= p_down {
        orifice_forward(p, p_up, p_down, area)
    } else {
        -orifice_forward(p, p_down, p_up, area)
    }
}

/// Flow gains of a 3-way valve at chamber pressure `p_c`: net mass flow
/// into the chamber per m^2 of opening, kg/(s m^2), through the supply port
/// (`g_s`, area > 0) and the exhaust port (`g_e`, area < 0).
/// Normally g_s > 0 > g_e; g_s < 0 when the chamber is above supply.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PortGains {
    /// into the chamber from supply, per m^2 of supply opening
    pub g_s: f64,
    /// into the chamber from exhaust, per m^2 of exhaust opening
    pub g_e: f64,
}

impl PortGains {
    /// Gains at chamber pressure `p_c` (Pa absolute), Eq. (4) twice (once
    /// per port, as [`valve_flow`] evaluates them).
    #[inline]
    pub fn at(p: &Params, p_c: f64) -> Self {
        Self { g_s: supply_gain(p, p_c), g_e: exhaust_gain(p, p_c) }
    }

    /// Net flow into the chamber for signed valve area `a_v` (m^2): > 0
    /// connects to supply, < 0 to exhaust, kg/s.
    #[inline]
    pub fn flow(self, a_v: f64) -> f64 {
        if a_v >= 0.0 {
            a_v * self.g_s
        } else {
            -a_v * self.g_e
        }
    }

    /// Eqs. (36)-(37): the range of net inflow over a_v in
    /// [-A_v,max, A_v,max], kg/s, as `(mdot_min, mdot_max)`.
    #[inline]
    pub fn bounds(self, a_v_max: f64) -> (f64, f64) {
        (a_v_max * self.g_s.min(self.g_e).min(0.0), a_v_max * self.g_s.max(self.g_e).max(0.0))
    }

    /// Valve inversion: the signed area (m^2) that gives net inflow `mdot`
    /// (kg/s), through the port whose flow has the sign wanted (the larger
    /// one when both do), clipped to [-A_v,max, A_v,max]. Zero when no port
    /// can give that sign.
    #[inline]
    pub fn area_for(self, mdot: f64, a_v_max: f64) -> f64 {
        let supply_ok = mdot * self.g_s > 0.0;
        let exhaust_ok = mdot * self.g_e > 0.0;
        let a = match (supply_ok, exhaust_ok) {
            (true, true) if self.g_e.abs() > self.g_s.abs() => -mdot / self.g_e,
            (true, _) => mdot / self.g_s,
            (false, true) => -mdot / self.g_e,
            (false, false) => 0.0,
        };
        a.clamp(-a_v_max, a_v_max)
    }
}

/// Net flow into a chamber at `p_c` through a 3-way valve of signed area
/// `a_v`, kg/s (> 0 connects to supply, < 0 to exhaust). Evaluates
/// Eq. (4) only for the port that is open: bitwise `PortGains::at(..).flow(a_v)`
/// at half the cost.
// Measured: without forced inlining the RK4 stages stay calls (spills around
// the flow evaluation, ~30 % slower closed loop); see BENCHMARKS.md.
#[allow(clippy::inline_always)]
#[inline(always)]
pub fn valve_flow(p: &Params, p_c: f64, a_v: f64) -> f64 {
    if a_v > 0.0 {
        a_v * supply_gain(p, p_c)
    } else if a_v < 0.0 {
        -a_v * exhaust_gain(p, p_c)
    } else {
        0.0
    }
}

/// The chambers' rates at piston `(x, v)` (m, m/s, used as given) and
/// pressures `(P_a, P_b)` (Pa) with signed valve areas `(A_v,a, A_v,b)`
/// (m^2): Eq. (3), polytropic, `Ṗ = n R T ṁ / V - n P V̇ / V` with
/// V_a = A_a l_a, V̇_a = A_a v, V_b = A_b l_b, V̇_b = -A_b v (Eqs. (9),
/// (14)), i.e. `Ṗ_a = (n R T/A_a ṁ_a - n v P_a)/l_a`,
/// `Ṗ_b = (n R T/A_b ṁ_b + n v P_b)/l_b` (one reciprocal per chamber
/// length; n R T/A folded in [`Params`]), and ṁ from the valve flow (4).
/// Returns `([Ṗ_a, Ṗ_b], [ṁ_a, ṁ_b])`, Pa/s and kg/s. The one place these
/// equations are written: the plant (with the piston) and the chamber-only
/// component both call it.
// Inlined into the plant's RK4 stages like `valve_flow` (see there).
#[allow(clippy::inline_always)]
#[inline(always)]
pub fn chamber_rates(p: &Params, x: f64, v: f64, p_a: f64, p_b: f64, area_a: f64, area_b: f64) -> ([f64; 2], [f64; 2]) {
    let mdot_a = valve_flow(p, p_a, area_a);
    let mdot_b = valve_flow(p, p_b, area_b);
    let (l_a, l_b) = chamber_lengths(p, x);
    // One reciprocal per chamber length; x is known early, so the division
    // stays off the pressures' dependency chain.
    let (ia, ib) = (1.0 / l_a, 1.0 / l_b);
    let nv = p.n * v;
    ([(p.nrt_a * mdot_a - nv * p_a) * ia, (p.nrt_b * mdot_b + nv * p_b) * ib], [mdot_a, mdot_b])
}

/// Eq. (1): actuator force `F = P_a A_a - P_b A_b - P_atm A_r`, N.
#[inline]
pub fn force(p: &Params, s: &State) -> f64 {
    s.p_a * p.a_a - s.p_b * p.a_b - p.p_atm * p.a_r
}

/// Eq. (18) for polytropic exponent n:
/// `K = n (P_a A_a / l_a + P_b A_b / l_b)`, N/m.
#[inline]
pub fn stiffness(p: &Params, s: &State) -> f64 {
    let (l_a, l_b) = chamber_lengths(p, s.x);
    p.n * (s.p_a * p.a_a / l_a + s.p_b * p.a_b / l_b)
}

/// Eqs. (21)-(29), general n (docs/model.md): `d/dt [F, K] = T + B [mdot_a, mdot_b]`.
///
/// - `t1 = n(-P_a A_a V̇_a/V_a + P_b A_b V̇_b/V_b)`, V̇_a = A_a v, V̇_b = -A_b v   (24)
/// - `t2 = n(n+1)(-P_a A_a v/l_a² + P_b A_b v/l_b²)`                              (25)
/// - `b11 = n R T A_a/V_a`, `b12 = -n R T A_b/V_b`                                (26)-(27)
/// - `b21 = n² R T/l_a²`, `b22 = n² R T/l_b²`                                      (28)-(29)
///
/// Units: t1 N/s, t2 N/(m s), B row 1 N/kg, row 2 N/(m kg).
#[inline]
pub fn control_matrices(p: &Params, s: &State) -> (Vector2<f64>, Matrix2<f64>) {
    let n = p.n;
    let (l_a, l_b) = chamber_lengths(p, s.x);
    // One reciprocal per chamber length serves every term.
    let (ia, ib) = (1.0 / l_a, 1.0 / l_b);
    // P A / l per chamber, N/m (the terms of (18)).
    let (ka, kb) = (s.p_a * p.a_a * ia, s.p_b * p.a_b * ib);
    // V̇_a / V_a = v / l_a and V̇_b / V_b = -v / l_b.
    let t1 = n * (-ka * s.v - kb * s.v);
    let t2 = n * (n + 1.0) * (-ka * s.v * ia + kb * s.v * ib);
    let nrt = n * p.rt;
    // A_a / V_a = 1 / l_a, A_b / V_b = 1 / l_b.
    let b11 = nrt * ia;
    let b12 = -nrt * ib;
    let b21 = n * nrt * ia * ia;
    let b22 = n * nrt * ib * ib;
    (Vector2::new(t1, t2), Matrix2::new(b11, b12, b21, b22))
}

/// Closed form of det B: `(n² R T)(n R T)(l_a + l_b)/(l_a l_b)²`.
#[inline]
pub fn det_b(p: &Params, x: f64) -> f64 {
    let (l_a, l_b) = chamber_lengths(p, x);
    let nrt = p.n * p.rt;
    p.n * nrt * nrt * (l_a + l_b) / (l_a * l_b * l_a * l_b)
}

/// Eqs. (36)-(37) for both chambers:
/// `([mdot_a,min, mdot_b,min], [mdot_a,max, mdot_b,max])`, kg/s.
#[inline]
pub fn flow_bounds(p: &Params, s: &State) -> (Vector2<f64>, Vector2<f64>) {
    let (a_lo, a_hi) = PortGains::at(p, s.p_a).bounds(p.a_v_max);
    let (b_lo, b_hi) = PortGains::at(p, s.p_b).bounds(p.a_v_max);
    (Vector2::new(a_lo, b_lo), Vector2::new(a_hi, b_hi))
}

/// Range of actuator force reachable with both pressures in [P_atm, P_s], N.
#[inline]
pub fn force_range(p: &Params) -> (f64, f64) {
    let off = p.p_atm * p.a_r;
    (p.p_atm * p.a_a - p.p_s * p.a_b - off, p.p_s * p.a_a - p.p_atm * p.a_b - off)
}

/// Feasible stiffness band `[K_min, K_max](x, F)`, N/m: with F held
/// and both pressures in [P_atm, P_s], F' = F + P_atm A_r, P_b A_b ranges
/// over `[max(P_atm A_b, P_atm A_a - F'), min(P_s A_b, P_s A_a - F')]` and
/// `K = n((F' + P_b A_b)/l_a + P_b A_b/l_b)` (18) increases along it.
///
/// Errors with [`CoreError::Infeasible`] when F itself is out of reach.
pub fn stiffness_band(p: &Params, x: f64, f: f64) -> Result<(f64, f64)> {
    let (f_lo, f_hi) = force_range(p);
    if !(f >= f_lo && f <= f_hi) {
        return Err(CoreError::Infeasible(format!(
            "force f = {} N is out of reach: with pressures in [p_atm, p_supply] it lies in [{}, {}] N",
            fmt_g(f),
            fmt_g(f_lo),
            fmt_g(f_hi)
        )));
    }
    Ok(stiffness_band_unchecked(p, x, f))
}

/// [`stiffness_band`] for an F already inside [`force_range`].
#[inline]
pub fn stiffness_band_unchecked(p: &Params, x: f64, f: f64) -> (f64, f64) {
    let (l_a, l_b) = chamber_lengths(p, x);
    let (ia, ib) = (1.0 / l_a, 1.0 / l_b);
    let fp = f + p.p_atm * p.a_r;
    let y_lo = (p.p_atm * p.a_b).max(p.p_atm * p.a_a - fp);
    let y_hi = (p.p_s * p.a_b).min(p.p_s * p.a_a - fp);
    let k_of = |y: f64| p.n * ((fp + y) * ia + y * ib);
    (k_of(y_lo), k_of(y_hi))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_refused_pressure_names_its_likely_slip() {
        let (atm, lo, hi) = (101_325.0, 1_013.25, 6.53e6);
        // kPa, bar, gauge (vented, vacuum), both readings, and none
        assert_eq!(pressure_slip(653.0, atm, lo, hi), "; kPa given as Pa? or a gauge pressure? pressures are absolute: gauge + p_atm (101325 Pa), so a vented chamber is 101325 Pa");
        assert!(pressure_slip(6.53, atm, lo, hi).starts_with("; kPa or bar given as Pa?"));
        assert!(pressure_slip(0.02, atm, lo, hi).starts_with("; bar given as Pa?"));
        for gauge in [0.0, -2.0e4] {
            let h = pressure_slip(gauge, atm, lo, hi);
            assert!(h.starts_with("; a gauge pressure?") && !h.contains("kPa"), "{h}");
        }
        assert_eq!(pressure_slip(1.0e9, atm, lo, hi), "");
        assert_eq!(pressure_slip(f64::NAN, atm, lo, hi), "");
    }

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / a.abs().max(b.abs()).max(1e-300)
    }

    #[test]
    fn flow_is_continuous_at_critical_ratio() {
        let p = Params::default();
        let p_u = 600e3;
        let below = mass_flow(&p, p_u, p_u * p.c_r * (1.0 - 1e-12), 1e-5);
        let above = mass_flow(&p, p_u, p_u * p.c_r * (1.0 + 1e-12), 1e-5);
        assert!(rel(below, above) < 1e-9, "{below} vs {above}");
    }

    #[test]
    fn flow_is_zero_at_equal_pressures_and_reverses() {
        let p = Params::default();
        assert_eq!(mass_flow(&p, 3e5, 3e5, 1e-5), 0.0);
        let fwd = mass_flow(&p, 4e5, 3e5, 1e-5);
        let rev = mass_flow(&p, 3e5, 4e5, 1e-5);
        assert!(fwd > 0.0);
        assert_eq!(fwd, -rev);
        // Tends to zero as r -> 1.
        assert!(mass_flow(&p, 3e5, 3e5 * (1.0 - 1e-10), 1e-5) < 1e-3 * fwd);
    }

    #[test]
    fn choked_flow_matches_formula() {
        let p = Params::default();
        let (k, rt) = (1.4_f64, 287.0 * 293.15);
        let expect = 0.8 * 12.57e-6 * 653e3 * (k / rt * (2.0 / (k + 1.0)).powf((k + 1.0) / (k - 1.0))).sqrt();
        let got = mass_flow(&p, 653e3, 101_325.0, 12.57e-6);
        assert!(rel(got, expect) < 1e-14);
        // About 15.4 g/s for the default valve.
        assert!((got - 0.01543).abs() < 1e-4, "{got}");
    }

    #[test]
    fn unchoked_flow_matches_straightforward_formula() {
        let p = Params::default();
        let (k, rt) = (1.4_f64, 287.0 * 293.15);
        for r in [0.6_f64, 0.75, 0.9, 0.99] {
            let p_u = 500e3;
            let expect = 0.8
                * 1e-5
                * p_u
                * (2.0 * k / (rt * (k - 1.0))).sqrt()
                * (r.powf(2.0 / k) - r.powf((k + 1.0) / k)).sqrt();
            assert!(rel(mass_flow(&p, p_u, r * p_u, 1e-5), expect) < 1e-12);
        }
    }

    #[test]
    fn sign_structure_and_det_closed_form() {
        for n in [1.0, 1.2, 1.4] {
            let p = Params::with(&[("polytropic_n", n)]).unwrap();
            for i in 0..=20 {
                let x = -0.05 + 0.005 * f64::from(i);
                let s = State::new(x, 0.3, 4e5, 2.5e5);
                let (_, b) = control_matrices(&p, &s);
                assert!(b[(0, 0)] > 0.0 && b[(0, 1)] < 0.0 && b[(1, 0)] > 0.0 && b[(1, 1)] > 0.0);
                assert!(rel(b.determinant(), det_b(&p, x)) < 1e-12);
            }
        }
    }

    #[test]
    fn band_at_center_matches_spec() {
        let p = Params::default();
        let (lo, hi) = stiffness_band(&p, 0.0, 0.0).unwrap();
        assert!((lo - 2.05e3).abs() < 50.0, "{lo}");
        assert!((hi - 12.9e3).abs() < 50.0, "{hi}");
        assert!(stiffness_band(&p, 0.0, 1e4).is_err());
    }

    #[test]
    fn valve_inversion_roundtrips() {
        let p = Params::default();
        for p_c in [1.2e5, 3e5, 6e5] {
            let g = PortGains::at(&p, p_c);
            for a in [-1e-5, -3e-6, 0.0, 2e-6, 1.2e-5] {
                let m = g.flow(a);
                assert!((g.area_for(m, p.a_v_max) - a).abs() < 1e-18);
            }
        }
        // Above supply: no inflow possible, outflow through exhaust.
        let g = PortGains::at(&p, 7e5);
        assert_eq!(g.area_for(1e-3, p.a_v_max), 0.0);
        assert!(g.area_for(-1e-3, p.a_v_max) < 0.0);
    }
}
