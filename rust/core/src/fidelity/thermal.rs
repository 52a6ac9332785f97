//! The chamber energy equation with wall heat transfer (the form of Richer
//! & Hurmuzlu, "A High Performance Pneumatic Force Actuator System: Part I",
//! ASME J. Dyn. Sys. Meas. Control 122 (2000), their chamber model before
//! its polytropic simplification), the chamber wall geometry, and the stiffness
//! of the true plant when temperature varies.
//!
//! # Derivation
//! Air in a chamber: an ideal gas (P V = m R T) with constant specific heats
//! c_v = R/(k-1), c_p = k R/(k-1); internal energy U = m c_v T = P V/(k-1).
//! Energy balance of the open system, inflow at the supply temperature T_s,
//! outflow at the chamber temperature T, wall heat Q̇, boundary work P V̇:
//!
//! `dU/dt = c_p (ṁ_in T_s - ṁ_out T) + Q̇ - P V̇`.
//!
//! With dU/dt = (Ṗ V + P V̇)/(k-1) and (k-1) c_p = k R:
//!
//! `Ṗ = (k R / V)(ṁ_in T_s − ṁ_out T) − k P V̇/V + (k−1) Q̇/V`.
//!
//! From T = P V/(m R), Ṫ/T = Ṗ/P + V̇/V − ṁ/m with ṁ = ṁ_in − ṁ_out and
//! m = P V/(R T):
//!
//! `Ṫ = (R T/(P V)) [ṁ_in (k T_s − T) − (k−1) ṁ_out T] − (k−1) T V̇/V + (k−1) T Q̇/(P V)`.
//!
//! (Computed here as Ṫ = T (Ṗ/P + V̇/V − ṁ R T/(P V)), the same thing.)
//!
//! Limits: with Q̇ = 0 and ṁ = 0, Ṗ/P = −k V̇/V, so P V^k is constant
//! (adiabatic, n = k); with h → ∞ the gas is held at T_wall and, T = T_s =
//! T_wall, Ṗ = (R T/V) ṁ − P V̇/V, Eq. (3) with n = 1.
//!
//! # Heat transfer
//! `Q̇ = h A_w (T_wall − T)`, one convective coefficient h (W/(m² K)) for
//! all walls. Richer & Hurmuzlu give no h to copy; values reported for
//! small industrial cylinders are of the order of 10-100 W/(m² K), rising
//! with piston speed (recalled from the heat-transfer literature on
//! pneumatic cylinders, not verified here): the default
//! [`HeatTransfer::H_DEFAULT`] = 30 W/(m² K) is an assumption, to be
//! identified on the real cylinder.
//!
//! # Geometry
//! Bore D = sqrt(4 A_a/π) (27.0 mm for A_a = 572 mm², the paper's 2.7 cm
//! cylinder), rod d_r = sqrt(4 A_r/π). Chamber lengths as Eqs. (9), (14):
//! l_a = x_mid,a + x, l_b = x_mid,b − x, so the dead length l_dead is part
//! of l. Wall areas, each including the piston face and the head face:
//!
//! - chamber a (cap side): `A_w,a = π D l_a + 2 A_a`
//! - chamber b (rod side): `A_w,b = π (D + d_r) l_b + 2 A_b` (barrel and rod
//!   surfaces, two annular faces)
//!
//! plus, when a connecting tube's volume is lumped into the chamber, the
//! tube's inner wall π D_t L_t. Ports, cushions and the piston's seal
//! grooves are ignored.

use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::params::Params;

/// The energy-equation option: chamber temperatures become states.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HeatTransfer {
    /// convective heat transfer coefficient h, W/(m² K) (>= 0; 0 adiabatic)
    pub h: f64,
    /// wall temperature T_wall, K (> 0)
    pub t_wall: f64,
    /// supply (and ambient) air temperature T_s, K (> 0)
    pub t_supply: f64,
}

impl HeatTransfer {
    /// Default h, W/(m² K): an assumption (see the module docs).
    pub const H_DEFAULT: f64 = 30.0;

    /// h = [`HeatTransfer::H_DEFAULT`], walls and supply at the temperature T of `p`.
    pub fn new(p: &Params) -> Self {
        Self { h: Self::H_DEFAULT, t_wall: p.t, t_supply: p.t }
    }

    /// Adiabatic chambers (h = 0), supply at T of `p`.
    pub fn adiabatic(p: &Params) -> Self {
        Self { h: 0.0, ..Self::new(p) }
    }

    /// Largest h, W/(m² K) (forced convection in a small cylinder stays
    /// far below; RK4 at 1e-4 s holds to about 1e5, see [`thermal_time_constant`]).
    pub const H_MAX: f64 = 1.0e6;
    /// Highest wall, supply or chamber temperature, K.
    pub const T_MAX: f64 = 2000.0;
    /// Lowest wall, supply or chamber temperature, K: a physical floor (air
    /// is no perfect gas long before it), well clear of the subnormal
    /// temperatures that the flow laws' 1/sqrt(T) and the energy
    /// equation's 1/T would turn into infinities.
    pub const T_MIN: f64 = 1.0;

    /// Check h within [0, 1e6] W/(m² K) and both temperatures within [1, 2000] K.
    pub fn validate(&self) -> Result<()> {
        crate::error::at_most("heat.h", self.h, Self::H_MAX, "W/(m^2 K)")?;
        check_temperature("heat.t_wall", self.t_wall)?;
        check_temperature("heat.t_supply", self.t_supply)?;
        Ok(())
    }
}

/// Check a temperature `t` (K) named `name` within
/// [[`HeatTransfer::T_MIN`], [`HeatTransfer::T_MAX`]].
pub fn check_temperature(name: &str, t: f64) -> Result<f64> {
    crate::error::within(name, t, HeatTransfer::T_MIN, HeatTransfer::T_MAX, "K")
}

/// Bore D = sqrt(4 A_a/π), m.
#[inline]
pub fn bore(p: &Params) -> f64 {
    (4.0 * p.a_a / core::f64::consts::PI).sqrt()
}

/// Rod diameter d_r = sqrt(4 A_r/π), m.
#[inline]
pub fn rod_diameter(p: &Params) -> f64 {
    (4.0 * p.a_r / core::f64::consts::PI).sqrt()
}

/// Wall areas `(A_w,a, A_w,b)` of both chambers at chamber lengths
/// `(l_a, l_b)` (m), m²: `π D l_a + 2 A_a` and `π (D + d_r) l_b + 2 A_b`
/// (module docs), without any tube.
#[inline]
pub fn wall_areas(p: &Params, l_a: f64, l_b: f64) -> (f64, f64) {
    let pi = core::f64::consts::PI;
    let d = bore(p);
    let d_r = rod_diameter(p);
    (pi * d * l_a + 2.0 * p.a_a, pi * (d + d_r) * l_b + 2.0 * p.a_b)
}

/// The energy equation of one chamber (module docs), given its state and
/// flows: `(Ṗ, Ṫ)` in Pa/s and K/s.
///
/// - `pc`, `tc`: chamber pressure (Pa) and temperature (K)
/// - `vol`, `dvol`: volume V (m³) and its rate V̇ (m³/s)
/// - `mdot`: net inflow ṁ_in − ṁ_out, kg/s
/// - `hdot`: enthalpy inflow c_p (ṁ_in T_s − ṁ_out T), W
/// - `qdot`: wall heat into the gas Q̇, W
/// - `r`, `k`: gas constant (J/(kg K)) and ratio of specific heats
#[inline]
pub fn chamber_rates(
    pc: f64,
    tc: f64,
    vol: f64,
    dvol: f64,
    mdot: f64,
    hdot: f64,
    qdot: f64,
    r: f64,
    k: f64,
) -> (f64, f64) {
    let inv_v = 1.0 / vol;
    let dp = ((k - 1.0) * (hdot + qdot) - k * pc * dvol) * inv_v;
    let dt = tc * (dp / pc + dvol * inv_v - mdot * r * tc / (pc * vol));
    (dp, dt)
}

/// Thermal time constant of a closed chamber at pressure `pc` (Pa),
/// temperature `tc` (K), volume `vol` (m³), wall area `area_w` (m²):
/// `τ = m c_v/(h A_w) = P V/((k−1) T h A_w)`, s (infinite for h = 0): the
/// time the gas takes to relax toward T_wall. RK4 on the energy equation
/// is stable for dt below about 2.78 τ (the relaxation as a linear decay),
/// which bounds h at a given plant step: at dt = 1e-4 s and the default
/// cylinder's smallest chamber, h up to about 1e5 W/(m² K).
#[inline]
pub fn thermal_time_constant(pc: f64, tc: f64, vol: f64, area_w: f64, h: f64, k: f64) -> f64 {
    pc * vol / ((k - 1.0) * tc * h * area_w)
}

/// Complex polytropic index of a closed chamber with wall heat transfer,
/// for a small volume oscillation at angular frequency `omega` (rad/s):
/// `n(jω) = (1 + j ω τ k)/(1 + j ω τ)`, τ from [`thermal_time_constant`].
///
/// Linearising the energy equation at fixed mass, T' (m c_v s + h A_w) =
/// −P s V' and P'/P = T'/T − V'/V give P'/P = −n(s) V'/V: n → 1
/// (isothermal) for ω τ ≪ 1, n → k (adiabatic) for ω τ ≫ 1; the imaginary
/// part is the thermal damping (it peaks at ω τ = 1/sqrt(k)). Returned as
/// `(Re n, Im n)`.
pub fn polytropic_index(omega: f64, tau: f64, k: f64) -> (f64, f64) {
    let w = omega * tau;
    let den = 1.0 + w * w;
    ((1.0 + k * w * w) / den, (k - 1.0) * w / den)
}

/// Which process the instantaneous stiffness assumes: what is held fixed as
/// the piston is displaced.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Process {
    /// chamber masses and entropies fixed (P V^k constant, n = k): a
    /// displacement fast against the thermal time constant.
    Adiabatic,
    /// chamber masses and temperatures fixed (P V constant, n = 1): a
    /// displacement slow against the thermal time constant.
    Isothermal,
}

/// Instantaneous stiffness K = −∂F/∂x of the actuator, N/m, at chamber
/// pressures `p_a`, `p_b` (Pa) and volumes `v_a`, `v_b` (m³, including any
/// dead volume), for the given process:
///
/// `K = n (P_a A_a²/V_a + P_b A_b²/V_b)`, n = k (adiabatic) or 1 (isothermal).
///
/// From F (1), ∂V_a/∂x = A_a, ∂V_b/∂x = −A_b and, at fixed mass, P V^n
/// constant: ∂P/∂x = −n P (∂V/∂x)/V. With V = A l (no dead volume) this is
/// Eq. (18) times n: `K = n (P_a A_a/l_a + P_b A_b/l_b)`. The chamber
/// temperatures enter only through the pressures (P = m R T/V): at a
/// given state, heating the air raises K in proportion to P, and the ratio
/// adiabatic / isothermal is exactly k (1.4) whatever the temperatures.
#[inline]
pub fn stiffness(p: &Params, p_a: f64, p_b: f64, v_a: f64, v_b: f64, process: Process) -> f64 {
    let n = match process {
        Process::Adiabatic => p.k,
        Process::Isothermal => 1.0,
    };
    n * (p_a * p.a_a * p.a_a / v_a + p_b * p.a_b * p.a_b / v_b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn geometry_matches_the_paper_cylinder() {
        let p = Params::default();
        assert!((bore(&p) - 0.027).abs() < 2e-4, "{}", bore(&p));
        let (wa, wb) = wall_areas(&p, 0.055, 0.055);
        assert!(wa > 2.0 * p.a_a && wb > wa);
    }

    #[test]
    fn polytropic_index_limits() {
        let k = 1.4;
        let (re0, im0) = polytropic_index(1e-9, 1.0, k);
        let (re1, im1) = polytropic_index(1e9, 1.0, k);
        assert!((re0 - 1.0).abs() < 1e-12 && im0.abs() < 1e-8);
        assert!((re1 - k).abs() < 1e-12 && im1.abs() < 1e-8);
    }
}
