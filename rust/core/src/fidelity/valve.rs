//! The 3-way valve with a choice of flow law (the isentropic orifice of
//! Eq. (4) or ISO 6358), upstream-temperature correction, a deadband (spool
//! overlap) and leakage at the closed position.
//!
//! A 3-way valve connects its chamber to supply (signed area > 0) or to
//! exhaust (< 0). Here each port is a restriction of its own: the supply port
//! opens `a_s = max(a_eff, 0) + A_leak,s`, the exhaust port
//! `a_e = max(-a_eff, 0) + A_leak,e`, where a_eff is the commanded area after
//! the deadband. Each port's flow is its opening times the port gain
//! (mass flow into the chamber per m² of opening, [`PortGains`]).

#[allow(unused_imports)]
use crate::prelude::*;

use crate::math;

use serde::{Deserialize, Serialize};

use super::iso6358::{laminar, Iso6358, LAMINAR_WIDTH};
use crate::error::{CoreError, Result};
use crate::model::PortGains;
use crate::params::Params;

/// Which law gives the flow through an open port.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub enum FlowLaw {
    /// Eq. (4): isentropic orifice of effective area C_f A_v (the default plant).
    #[default]
    Isentropic,
    /// ISO 6358 with the given characteristics of the port FULLY OPEN
    /// (area A_v,max); a port opened to area a has conductance C a/A_v,max
    /// and the same b and m (an assumption: b and m of a proportional
    /// valve vary somewhat with opening; ISO 6358-2 measures them per
    /// opening when needed).
    Iso6358(Iso6358),
}

impl FlowLaw {
    /// ISO 6358 with the choked flow of the default valve, fully open:
    /// [`Iso6358::from_orifice`] at A_v,max (b = C_r, m = 0.5).
    pub fn iso_matching(p: &Params) -> Result<Self> {
        Ok(Self::Iso6358(Iso6358::from_orifice(p, p.a_v_max)?))
    }

    /// Check the law's own bounds.
    pub fn validate(&self) -> Result<()> {
        match self {
            Self::Isentropic => Ok(()),
            Self::Iso6358(c) => c.validate(),
        }
    }
}

/// A spool overlap around the centre: the valve stays shut while the
/// commanded area is within `fraction · A_v,max` of zero.
///
/// `a_eff = sign(a) A_v,max max(0, |a|/A_v,max - δ)/(1 - δ)`:
/// zero inside the band, continuous, linear outside it, and full opening
/// still gives A_v,max (the overlap shifts the metering edge, the stroke
/// still ends fully open). The paper's valves (FESTO MPYE) are critically
/// lapped by design; δ models wear or a cheaper spool. Held per step (a
/// zero-order-hold input), so the kink at the band edge does not disturb
/// RK4 inside a step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Deadband {
    /// δ: the deadband as a fraction of A_v,max, 1 (in [0, 1))
    pub fraction: f64,
}

impl Deadband {
    /// Check δ in [0, 1).
    pub fn validate(&self) -> Result<()> {
        if self.fraction.is_finite() && (0.0..1.0).contains(&self.fraction) {
            Ok(())
        } else {
            Err(CoreError::arg("deadband.fraction", self.fraction, "finite and within [0, 1)"))
        }
    }

    /// Effective signed area for commanded `a` (m², |a| <= `a_max`), m².
    #[inline]
    pub fn effective(&self, a: f64, a_max: f64) -> f64 {
        let d = self.fraction;
        let open = (a.abs() / a_max - d).max(0.0) / (1.0 - d);
        (a_max * open).copysign(a)
    }

    /// Inverse of [`Deadband::effective`] for the controller's valve
    /// inversion: the command (m²) that opens the effective area `a_eff`
    /// (|a_eff| <= `a_max`), `sign(a_eff) (δ A_v,max + (1 − δ)|a_eff|)`, and 0 for 0.
    #[inline]
    pub fn command_for(&self, a_eff: f64, a_max: f64) -> f64 {
        if a_eff == 0.0 {
            0.0
        } else {
            (self.fraction * a_max + (1.0 - self.fraction) * a_eff.abs()).copysign(a_eff)
        }
    }
}

/// Leakage across the lands of a closed spool, as equivalent port areas
/// that are always open (flowing by the valve's own law), given as
/// fractions of A_v,max: the chamber connects to supply through
/// `supply A_v,max` and to exhaust through `exhaust A_v,max`, so a closed
/// valve lets the chamber drift to the pressure where the two leaks
/// balance. A fraction of 1e-3 on the paper's valve (A_v,max = 12.57 mm²,
/// C_f = 0.8) leaks 0.785 l/min ANR through the supply port into any
/// chamber below C_r P_s (choked from 653 kPa), and 0.36 l/min ANR to
/// exhaust from a chamber at 3 bar absolute (0.785 from one at supply
/// pressure). Maker data for proportional valves at centre were not
/// verified here: set the fraction from the valve's own leakage figure.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Leakage {
    /// leakage area to supply over A_v,max, 1 (in [0, 1])
    pub supply: f64,
    /// leakage area to exhaust over A_v,max, 1 (in [0, 1])
    pub exhaust: f64,
}

impl Leakage {
    /// Both leakage areas `fraction · A_v,max` (fraction in [0, 1]).
    pub fn symmetric(fraction: f64) -> Result<Self> {
        let s = Self { supply: fraction, exhaust: fraction };
        s.validate()?;
        Ok(s)
    }

    /// Check both fractions in [0, 1].
    pub fn validate(&self) -> Result<()> {
        for (name, a) in [("leakage.supply", self.supply), ("leakage.exhaust", self.exhaust)] {
            if !(a.is_finite() && (0.0..=1.0).contains(&a)) {
                return Err(CoreError::arg(name, a, "finite and within [0, 1] (a fraction of valve_area_max)"));
            }
        }
        Ok(())
    }
}

/// The valve options: flow law, deadband, leakage. `Default`: Eq. (4), no
/// deadband, no leakage (the default plant's valve).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Valve {
    /// flow law of an open port
    pub law: FlowLaw,
    /// spool overlap, if any
    pub deadband: Option<Deadband>,
    /// leakage at the closed position, if any
    pub leakage: Option<Leakage>,
}

impl Valve {
    /// Check every option.
    pub fn validate(&self) -> Result<()> {
        self.law.validate()?;
        if let Some(d) = &self.deadband {
            d.validate()?;
        }
        if let Some(l) = &self.leakage {
            l.validate()?;
        }
        Ok(())
    }

    /// Eq. (4), no deadband, no leakage: the default plant's valve.
    pub fn is_ideal(&self) -> bool {
        matches!(self.law, FlowLaw::Isentropic) && self.deadband.is_none() && self.leakage.is_none()
    }

    /// Port openings `(a_s, a_e)` (m², both >= 0) for commanded signed area
    /// `a` (m²): deadband first, then the leakage areas added to both ports.
    #[inline]
    pub fn openings(&self, p: &Params, a: f64) -> (f64, f64) {
        let a_eff = match &self.deadband {
            Some(d) => d.effective(a, p.a_v_max),
            None => a,
        };
        let (ls, le) = match &self.leakage {
            Some(l) => (l.supply * p.a_v_max, l.exhaust * p.a_v_max),
            None => (0.0, 0.0),
        };
        (a_eff.max(0.0) + ls, (-a_eff).max(0.0) + le)
    }
}

/// The two port gains of a 3-way valve at chamber pressure `p_c` (Pa) and
/// chamber temperature `t_c` (K), with supply (and ambient) air at `t_s`
/// (K): net mass flow INTO the chamber per m² of supply opening (`g_s`) and
/// per m² of exhaust opening (`g_e`), kg/(s m²) — the interface of
/// [`PortGains`], so the controller's valve inversion
/// ([`PortGains::area_for`]) and flow bounds (36)-(37)
/// ([`PortGains::bounds`]) work with either law.
///
/// The upstream temperature is the supply's for inflow from supply, the
/// chamber's for any outflow, the ambient's (= `t_s`) for inflow from the
/// exhaust. Both laws scale with 1/sqrt(T_upstream):
///
/// - [`FlowLaw::Isentropic`]: [`PortGains::at`] (Eq. (4) at the temperature
///   T of `p`) times sqrt(T/T_upstream); exactly [`PortGains::at`] when
///   t_c = t_s = T, except in the laminar region within δ =
///   [`LAMINAR_WIDTH`] of pressure ratio 1 ([`super::iso6358`]'s module
///   docs), where the flow is linear in the pressure drop.
/// - [`FlowLaw::Iso6358`]: `g = (C/A_v,max) ρ0 p_u sqrt(T0/T_u) φ(p_d/p_u)`,
///   signed as above (φ with the same laminar region).
#[inline]
pub fn port_gains(p: &Params, law: &FlowLaw, p_c: f64, t_c: f64, t_s: f64) -> PortGains {
    open_port_gains(p, law, p_c, t_c, t_s, true, true)
}

/// [`port_gains`] of the open ports only (`supply`, `exhaust`: which are
/// open); a closed port's gain is 0 (it carries no flow). Each gain is
/// bitwise [`port_gains`]'s.
#[inline]
pub fn open_port_gains(
    p: &Params,
    law: &FlowLaw,
    p_c: f64,
    t_c: f64,
    t_s: f64,
    supply: bool,
    exhaust: bool,
) -> PortGains {
    match law {
        FlowLaw::Isentropic => {
            let corr = |t_u: f64| math::sqrt(p.t / t_u);
            let g_s = if supply {
                let g = eq4_laminar(p, p.p_s, p_c).unwrap_or_else(|| crate::model::supply_gain(p, p_c));
                g * if g >= 0.0 { corr(t_s) } else { corr(t_c) }
            } else {
                0.0
            };
            let g_e = if exhaust {
                let g = eq4_laminar(p, p.p_atm, p_c).unwrap_or_else(|| crate::model::exhaust_gain(p, p_c));
                g * if g > 0.0 { corr(t_s) } else { corr(t_c) }
            } else {
                0.0
            };
            PortGains { g_s, g_e }
        }
        FlowLaw::Iso6358(iso) => {
            let per_area = iso.scaled(1.0 / p.a_v_max);
            // unit conductance per m² of opening, signed into the chamber
            let into = |p_fixed: f64| {
                if p_c < p_fixed {
                    per_area.flow_forward(p_fixed, t_s, p_c)
                } else if p_c > p_fixed {
                    -per_area.flow_forward(p_c, t_c, p_fixed)
                } else {
                    0.0
                }
            };
            PortGains { g_s: if supply { into(p.p_s) } else { 0.0 }, g_e: if exhaust { into(p.p_atm) } else { 0.0 } }
        }
    }
}

/// Eq. (4) in the laminar region next to pressure ratio 1 (the rule of
/// [`super::iso6358`]'s module docs, applied to Eq. (4)'s ψ): the net flow
/// into a chamber at `p_c` (Pa) per m² of a port onto `p_src` (Pa, the
/// supply or P_atm), at the temperature T of `p`, kg/(s m²), when
/// 1 − r < δ with r the ratio of the lower to the higher pressure; `None`
/// outside the region (then Eq. (4) itself, bitwise).
///
/// `q = C_f A sqrt(2k/(RT(k−1))) p_u ψ(1 − δ) λ((1 − r)/δ, σ)`, σ = −δ ψ'/ψ
/// at r = 1 − δ, from ψ² = r^(2/k) − r^((k+1)/k).
#[inline]
fn eq4_laminar(p: &Params, p_src: f64, p_c: f64) -> Option<f64> {
    let (p_u, r, sign) = if p_c < p_src { (p_src, p_c / p_src, 1.0) } else { (p_c, p_src / p_c, -1.0) };
    // outside the region (and NaN): Eq. (4) itself
    if r.partial_cmp(&(1.0 - LAMINAR_WIDTH)) != Some(core::cmp::Ordering::Greater) {
        return None;
    }
    if r >= 1.0 {
        return Some(0.0);
    }
    let r_l = 1.0 - LAMINAR_WIDTH;
    let inv_k = 1.0 / p.k;
    let psi_sq = math::powf(r_l, 2.0 * inv_k) - math::powf(r_l, (p.k + 1.0) * inv_k);
    let d_psi_sq = 2.0 * inv_k * math::powf(r_l, 2.0 * inv_k - 1.0) - (p.k + 1.0) * inv_k * math::powf(r_l, inv_k);
    let sigma = -LAMINAR_WIDTH * d_psi_sq / (2.0 * psi_sq);
    let q_l = p.unchoked_coef * p_u * p.flow.psi(r_l);
    Some(sign * q_l * laminar((1.0 - r) / LAMINAR_WIDTH, sigma))
}

/// The controller's own model of its valves: the flow law it inverts and
/// the deadband it compensates. Chamber and supply air are taken at the
/// temperature T of the controller's model parameters (a controller
/// measures no temperature). `Default`: Eq. (4) and no deadband, the
/// controller of the paper (bitwise: [`ValveModel::gains`] is then
/// [`PortGains::at`] and [`ValveModel::command`] the identity).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ValveModel {
    /// flow law of an open port
    pub law: FlowLaw,
    /// spool overlap the command compensates, if any
    pub deadband: Option<Deadband>,
}

impl ValveModel {
    /// Check the law's and the deadband's bounds.
    pub fn validate(&self) -> Result<()> {
        self.law.validate()?;
        if let Some(d) = &self.deadband {
            d.validate()?;
        }
        Ok(())
    }

    /// Eq. (4) and no deadband.
    #[inline]
    pub fn is_ideal(&self) -> bool {
        matches!(self.law, FlowLaw::Isentropic) && self.deadband.is_none()
    }

    /// Port gains at chamber pressure `p_c` (Pa) by the model's law, air at
    /// the model's T: [`port_gains`], and exactly [`PortGains::at`] for Eq. (4).
    #[inline]
    pub fn gains(&self, p: &Params, p_c: f64) -> PortGains {
        match &self.law {
            FlowLaw::Isentropic => PortGains::at(p, p_c),
            law @ FlowLaw::Iso6358(_) => port_gains(p, law, p_c, p.t, p.t),
        }
    }

    /// The command (m²) that opens the effective signed area `a_eff`
    /// ([`Deadband::command_for`]; `a_eff` itself without a deadband).
    #[inline]
    pub fn command(&self, a_eff: f64, a_max: f64) -> f64 {
        match &self.deadband {
            Some(d) => d.command_for(a_eff, a_max),
            None => a_eff,
        }
    }

    /// The effective signed area (m²) a command `a` opens ([`Deadband::effective`]).
    #[inline]
    pub fn effective(&self, a: f64, a_max: f64) -> f64 {
        match &self.deadband {
            Some(d) => d.effective(a, a_max),
            None => a,
        }
    }
}

/// Signed inflow through each port, kg/s, with the port's upstream temperature.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PortFlows {
    /// into the chamber through the supply port, kg/s
    pub supply: f64,
    /// into the chamber through the exhaust port, kg/s
    pub exhaust: f64,
}

impl PortFlows {
    /// Both ports at openings `(a_s, a_e)` (m²) with gains `g`.
    #[inline]
    pub fn new(g: PortGains, a_s: f64, a_e: f64) -> Self {
        Self { supply: a_s * g.g_s, exhaust: a_e * g.g_e }
    }

    /// Net inflow into the chamber, kg/s.
    #[inline]
    pub fn net(&self) -> f64 {
        self.supply + self.exhaust
    }

    /// Enthalpy flow into the chamber, W: `c_p Σ q_j T_j` with T_j = `t_s`
    /// for an inflow (supply or ambient air) and `t_c` for an outflow, c_p = `cp`.
    #[inline]
    pub fn enthalpy(&self, cp: f64, t_c: f64, t_s: f64) -> f64 {
        let h = |q: f64| if q > 0.0 { q * t_s } else { q * t_c };
        cp * (h(self.supply) + h(self.exhaust))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deadband_maps_commands() {
        let d = Deadband { fraction: 0.1 };
        let a = 1e-5;
        assert_eq!(d.effective(0.05e-5, a), 0.0);
        assert_eq!(d.effective(-0.1e-5, a), 0.0);
        assert!((d.effective(a, a) - a).abs() < 1e-20);
        assert!((d.effective(-a, a) + a).abs() < 1e-20);
        assert!((d.effective(0.55e-5, a) - 0.5e-5).abs() < 1e-18);
        assert!(Deadband { fraction: 1.0 }.validate().is_err());
        for e in [-a, -0.3e-5, 0.0, 1e-9, 0.7e-5, a] {
            assert!((d.effective(d.command_for(e, a), a) - e).abs() < 1e-20, "{e}");
        }
    }
}
