//! ISO 6358 flow-rate characteristics of a pneumatic component: mass flow
//! through a restriction given by its sonic conductance C, critical pressure
//! ratio b and subsonic index m (ISO 6358-1:2013, Sec. 3-4; ISO 6358-2:2019;
//! the law itself goes back to Sanville, "A new method of specifying the flow
//! capacity of pneumatic fluid power valves", BHRA 2nd Fluid Power Symposium,
//! 1971), with conversions from the project's isentropic orifice (Eq. (4)),
//! from the flow coefficients Kv / Cv and from the standard nominal flow Qn.
//!
//! # The law
//! From upstream (p_1, T_1) to downstream p_2, r = p_2/p_1 (pressures absolute):
//!
//! - choked, r <= b: `q_m = C ρ0 p_1 sqrt(T0/T_1)`
//! - subsonic, b < r <= 1: `q_m = C ρ0 p_1 sqrt(T0/T_1) [1 - ((r - b)/(1 - b))²]^m`
//!
//! kg/s, with C in m³/(s·Pa) of ANR air (ISO 8778: T0 = 293.15 K,
//! p0 = 100 kPa, 65 % relative humidity, ρ0 = 1.185 kg/m³). The flow is
//! continuous at r = b (the bracket is 1 there) and zero at r = 1; it runs
//! from the higher to the lower pressure ([`Iso6358::mass_flow`]).
//!
//! Not included: ISO 6358-1:2013's cracking pressure Δp_c (zero for a
//! proportional valve's orifice).
//!
//! # The laminar region (a departure from the law above)
//! Like Eq. (4), the law above has an infinite slope dq_m/dp_2 at r = 1
//! (q_m ∝ sqrt(1 − r) there). Under a fixed-step RK4 an open port onto a
//! chamber near its source's pressure then has no step small enough: the
//! stages straddle the source, air passes in and out at different
//! temperatures, and with the energy equation the chamber is pumped (a
//! rigid adiabatic chamber 1 kPa below supply at 400 K fell to 350 K in
//! 1 s at dt = 1e-4 s, against 400.02 K by the first law). As tools built
//! on ISO 6358 do (Simscape's "Orifice ISO 6358 (G)": a linear flow above
//! B_lam ≈ 0.999), the fidelity valve has a laminar region next to r = 1:
//! for 1 − δ < r < 1, δ = [`LAMINAR_WIDTH`], with u = (1 − r)/δ in (0, 1)
//! (for b > 1 − δ the region starts at b, u = (1 − r)/(1 − b), σ = 0),
//!
//! `q_m = q_m(1 − δ) λ(u)`, `λ(u) = a u + c u³`, a = (3 − σ)/2, c = (σ − 1)/2,
//!
//! σ = −δ φ'(1 − δ)/φ(1 − δ) the law's own log-slope at the region's edge
//! (about 1/2 for m = 0.5). λ(0) = 0, λ(1) = 1, λ'(1) = σ: the flow is
//! continuous in value AND slope at r = 1 − δ, linear in the pressure drop
//! as r → 1 (a finite slope, a·q_m(1 − δ)/(δ p_1)), and monotone. Inside
//! the region it is below the law (at most 16 % at u = 1/2 for m = 0.5),
//! i.e. for pressure drops under δ p_1 (650 Pa at the paper's supply). The
//! same region is applied to Eq. (4) in the fidelity valve
//! ([`super::valve::open_port_gains`]); the default plant keeps Eq. (4) as
//! the paper writes it (its isothermal chambers stay at the source without
//! pumping: measured, docs/model.md). Limit: RK4 settles while dt is below
//! about 2.8 over the chamber's rate at r → 1, k R T a (∂q/∂p)/V; measured
//! on the default cylinder with the valve wide open, down to a chamber
//! length of 25 mm at dt = 1e-4 s and 10 mm at 5e-5 s (docs/model.md).
//!
//! # Validity
//! Steady, one-dimensional flow of a perfect gas through a fixed restriction;
//! b in [0, 1), m > 0 (ISO 6358-2 reports m near 0.5 for most valves; 0.5 is
//! the "elliptic" law). Dynamic effects in the restriction are ignored.

#[allow(unused_imports)]
use crate::prelude::*;

use crate::math;

use serde::{Deserialize, Serialize};

use crate::error::{CoreError, Result};
use crate::params::Params;

/// ANR reference temperature T0 (ISO 8778), K.
pub const T0_ANR: f64 = 293.15;
/// ANR reference pressure p0 (ISO 8778), Pa absolute.
pub const P0_ANR: f64 = 100.0e3;
/// ANR reference density ρ0 (ISO 8778, 65 % RH), kg/m³.
pub const RHO0_ANR: f64 = 1.185;
/// Density of the water Kv and Cv are defined with, kg/m³ (5-30 °C; IEC 60534).
pub const RHO_WATER: f64 = 1000.0;
/// Cv / Kv: Kv = 0.865 Cv (Cv in US gal/min of water at 1 psi, Kv in m³/h at 1 bar).
pub const KV_PER_CV: f64 = 0.865;
/// Upstream pressure of the standard nominal flow Qn (VDI 3290 / ISO 6358):
/// 6 bar gauge over p0 = 100 kPa, Pa absolute.
pub const QN_P1: f64 = 700.0e3;
/// Width δ of the laminar region next to pressure ratio 1, 1: the flow laws
/// of the fidelity valve are linearised for 1 − δ < r < 1 (module docs).
pub const LAMINAR_WIDTH: f64 = 1.0e-3;

/// The laminar blend `λ(u) = a u + c u³` on u = (1 − r)/δ in [0, 1] with
/// a = (3 − σ)/2, c = (σ − 1)/2 (module docs): λ(0) = 0, λ(1) = 1,
/// λ'(1) = σ (`sigma`, the law's log-slope −δ φ'/φ at the region's edge,
/// in [0, 3)), 1.
#[inline]
pub fn laminar(u: f64, sigma: f64) -> f64 {
    u * (0.5 * (3.0 - sigma) + 0.5 * (sigma - 1.0) * u * u)
}

/// Downstream pressure of the standard nominal flow Qn: 1 bar below [`QN_P1`], Pa absolute.
pub const QN_P2: f64 = 600.0e3;

/// Flow-rate characteristics of one component (ISO 6358-1:2013): sonic
/// conductance, critical pressure ratio and subsonic index.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Iso6358 {
    /// sonic conductance C, m³/(s·Pa) of ANR air (> 0)
    pub c: f64,
    /// critical pressure ratio b, 1 (in [0, 1))
    pub b: f64,
    /// subsonic index m, 1 (> 0; 0.5 the elliptic law, the default)
    pub m: f64,
}

impl Iso6358 {
    /// Default subsonic index m (elliptic law).
    pub const M_DEFAULT: f64 = 0.5;
    /// Largest sonic conductance, m³/(s·Pa) (1e4 dm³/(s bar); the paper's
    /// valve is 2e-8).
    pub const C_MAX: f64 = 1.0e-4;

    /// Validated characteristics: C within (0, [`Iso6358::C_MAX`]], b in [0, 1), m in (0, 2].
    pub fn new(c: f64, b: f64, m: f64) -> Result<Self> {
        let s = Self { c, b, m };
        s.validate()?;
        Ok(s)
    }

    /// Check the bounds of [`Iso6358::new`].
    pub fn validate(&self) -> Result<()> {
        crate::error::positive_at_most("iso6358.c", self.c, Self::C_MAX, "m^3/(s Pa)")?;
        if !(self.b.is_finite() && (0.0..1.0).contains(&self.b)) {
            return Err(CoreError::arg("iso6358.b", self.b, "finite and within [0, 1)"));
        }
        if !(self.m.is_finite() && self.m > 0.0 && self.m <= 2.0) {
            return Err(CoreError::arg("iso6358.m", self.m, "finite and within (0, 2]"));
        }
        Ok(())
    }

    /// The pressure-ratio factor φ(r) of the law, 1: 1 for r <= b,
    /// `[1 - ((r - b)/(1 - b))²]^m` for b < r <= r_l, 0 for r >= 1, and in
    /// the laminar region r_l < r < 1, r_l = max(1 − δ, b) (δ =
    /// [`LAMINAR_WIDTH`]), the blend [`laminar`] of the value and slope at
    /// r_l: linear in the pressure drop at r → 1 (module docs).
    #[inline]
    pub fn ratio_factor(&self, r: f64) -> f64 {
        if r <= self.b {
            return 1.0;
        }
        // r >= 1 (and NaN): no flow
        if r.partial_cmp(&1.0) != Some(core::cmp::Ordering::Less) {
            return 0.0;
        }
        let r_l = (1.0 - LAMINAR_WIDTH).max(self.b);
        if r <= r_l {
            return self.subsonic(r);
        }
        let (edge, sigma) = if r_l > self.b {
            // σ = −δ φ'(r_l)/φ(r_l) = δ 2 m s/((1 − b)(1 − s²)), s at r_l
            let s = (r_l - self.b) / (1.0 - self.b);
            (self.subsonic(r_l), LAMINAR_WIDTH * 2.0 * self.m * s / ((1.0 - self.b) * (1.0 - s) * (1.0 + s)))
        } else {
            // choked up to the region (b >= 1 − δ): value 1, slope 0 at its edge
            (1.0, 0.0)
        };
        edge * laminar((1.0 - r) / (1.0 - r_l), sigma)
    }

    /// The subsonic branch `[1 - ((r - b)/(1 - b))²]^m` (b < r < 1), 1.
    #[inline]
    fn subsonic(&self, r: f64) -> f64 {
        let s = (r - self.b) / (1.0 - self.b);
        // 1 - s² as (1 - s)(1 + s): accurate next to r = 1.
        let e = (1.0 - s) * (1.0 + s);
        if self.m == 0.5 {
            math::sqrt(e)
        } else {
            math::powf(e, self.m)
        }
    }

    /// Mass flow from `p1` (upstream, Pa, temperature `t1` K) to `p2 <= p1`
    /// (Pa), kg/s: `C ρ0 p_1 sqrt(T0/T_1) φ(p_2/p_1)`.
    #[inline]
    pub fn flow_forward(&self, p1: f64, t1: f64, p2: f64) -> f64 {
        self.c * RHO0_ANR * p1 * math::sqrt(T0_ANR / t1) * self.ratio_factor(p2 / p1)
    }

    /// Signed mass flow from node 1 to node 2, kg/s: the law with the higher
    /// pressure upstream and that side's temperature (K); negative when
    /// `p2 > p1` (reverse flow), exactly 0 at equal pressures.
    #[inline]
    pub fn mass_flow(&self, p1: f64, t1: f64, p2: f64, t2: f64) -> f64 {
        if p1 > p2 {
            self.flow_forward(p1, t1, p2)
        } else if p2 > p1 {
            -self.flow_forward(p2, t2, p1)
        } else {
            0.0
        }
    }

    /// The component whose choked flow equals that of the isentropic orifice
    /// of Eq. (4) with the discharge coefficient C_f of `p` and effective
    /// area `area` (m²), at every upstream state:
    ///
    /// `C = C_f A sqrt(k/(R T0) (2/(k+1))^((k+1)/(k-1))) / ρ0`, `b = C_r`, m = 0.5.
    ///
    /// Both laws scale as p_1/sqrt(T_1) when choked, so matching at one
    /// temperature matches at all (C does not depend on `p`'s T). b is the
    /// orifice's own critical ratio C_r = (2/(k+1))^(k/(k-1)) (0.528 for
    /// k = 1.4), so both laws choke at the same ratio; in the subsonic range
    /// the ellipse stays within 0.16 % of the choked flow of Eq. (4) at
    /// k = 1.4 (largest near r = 0.87, ISO below Eq. (4); measured in the
    /// tests), so the conversion is exact when choked and close otherwise.
    pub fn from_orifice(p: &Params, area: f64) -> Result<Self> {
        crate::error::positive_at_most("area", area, 1.0, "m^2")?;
        // choked_coef is C_f sqrt(k/(R T) (...)) at p's T; rescale to T0.
        let per_pa_t0 = p.choked_coef * math::sqrt(p.t / T0_ANR);
        Self::new(per_pa_t0 * area / RHO0_ANR, p.c_r, Self::M_DEFAULT)
    }

    /// The component of flow coefficient `kv` (m³/h of water at Δp = 1 bar),
    /// for a given critical ratio `b` (Kv says nothing about choking), m = 0.5.
    ///
    /// Matched where both laws are incompressible, r → 1: the Kv law applied
    /// to the gas at its upstream density ρ_1 = p_1/(R T_1) (IEC 60534
    /// without expansion factor), `q_m = (Kv/3600) sqrt(Δp ρ_w ρ_1 / 10⁵ Pa)`,
    /// and the law above, `q_m ≈ C ρ0 sqrt(T0/T_1) sqrt(2 p_1 Δp/(1 - b))`
    /// (m = 0.5), agree for every p_1, T_1 when
    ///
    /// `C = (Kv/3600) sqrt(ρ_w (1 - b) / (2·10⁵ R T0)) / ρ0`,
    ///
    /// R = 287 J/(kg K), ρ_w = 1000 kg/m³. For b = 0.3 this is
    /// C = 4.78e-8 Kv m³/(s·Pa) (= 4.14e-8 Cv). This is a derivation, not a
    /// figure from ISO 6358; published rules of thumb (C of about 4 to 5
    /// dm³/(s·bar) per unit Cv) bracket it but were not verified here. Use
    /// measured (C, b) when the maker gives them.
    pub fn from_kv(kv: f64, b: f64) -> Result<Self> {
        crate::error::positive_at_most("kv", kv, 1.0e3, "m^3/h")?;
        if !(b.is_finite() && (0.0..1.0).contains(&b)) {
            return Err(CoreError::arg("iso6358.b", b, "finite and within [0, 1)"));
        }
        let c = kv / 3600.0 * math::sqrt(RHO_WATER * (1.0 - b) / (2.0e5 * 287.0 * T0_ANR)) / RHO0_ANR;
        Self::new(c, b, Self::M_DEFAULT)
    }

    /// The component of flow coefficient `cv` (US gal/min of water at 1 psi):
    /// [`Iso6358::from_kv`] with Kv = 0.865 Cv.
    pub fn from_cv(cv: f64, b: f64) -> Result<Self> {
        crate::error::positive_at_most("cv", cv, 1.0e3, "US gal/min")?;
        Self::from_kv(KV_PER_CV * cv, b)
    }

    /// The component of standard nominal flow `qn` (l/min of ANR air), for
    /// given `b` and `m`. Qn is the flow at p_1 = 6 bar gauge (700 kPa
    /// absolute over p0 = 100 kPa), p_2 = p_1 - 1 bar, T_1 = T0 (VDI 3290,
    /// the "Normalnenndurchfluss" makers such as FESTO quote; ISO 6358
    /// itself reports (C, b)), so `C = (Qn/60000) / (p_1 φ(6/7))`.
    /// Some makers reference gauge pressures to 101.3 kPa (p_1 = 701.3 kPa,
    /// p_2 = 601.3 kPa): C comes out 0.10-0.11 % lower (b from 0.2 to 0.5,
    /// m = 0.5; measured with this function's formula). A Qn in Nl/min
    /// (DIN 1343: 273.15 K, 101.325 kPa, ρ_N = 1.2922 kg/m³) is not ANR:
    /// read as ANR it understates the mass flow by 9.1 % (ρ_N/ρ0 = 1.0905);
    /// convert it first (Qn_ANR = 1.0905 Qn_N).
    pub fn from_qn(qn: f64, b: f64, m: f64) -> Result<Self> {
        crate::error::positive_at_most("qn", qn, 1.0e6, "l/min (ANR)")?;
        // b and m checked; the unit conductance gives the ratio factor.
        let unit = Self { c: 1.0, ..Self::new(Self::C_MAX, b, m)? };
        let c = qn / 60_000.0 / (QN_P1 * unit.ratio_factor(QN_P2 / QN_P1));
        Self::new(c, b, m)
    }

    /// The standard nominal flow of this component, l/min ANR (inverse of [`Iso6358::from_qn`]).
    pub fn qn(&self) -> f64 {
        self.c * QN_P1 * self.ratio_factor(QN_P2 / QN_P1) * 60_000.0
    }

    /// This component with its conductance scaled by `s >= 0` (a valve
    /// opened to the fraction s of the opening C refers to): C s, same b, m.
    #[inline]
    #[must_use]
    pub fn scaled(&self, s: f64) -> Self {
        Self { c: self.c * s, ..*self }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounds_are_checked() {
        assert!(Iso6358::new(1e-8, 0.3, 0.5).is_ok());
        for (c, b, m) in [(0.0, 0.3, 0.5), (1e-8, 1.0, 0.5), (1e-8, -0.1, 0.5), (1e-8, 0.3, 0.0), (f64::NAN, 0.3, 0.5)]
        {
            assert!(Iso6358::new(c, b, m).is_err(), "{c} {b} {m}");
        }
        assert!(Iso6358::from_kv(-1.0, 0.3).is_err());
        assert!(Iso6358::from_qn(0.0, 0.3, 0.5).is_err());
    }

    #[test]
    fn qn_roundtrips() {
        let v = Iso6358::from_qn(100.0, 0.3, 0.5).unwrap();
        assert!((v.qn() - 100.0).abs() < 1e-12);
    }
}
