//! The full-fidelity plant's dynamics: the extended state (x, v, P_a, P_b,
//! T_a, T_b, z), its right-hand side for held valve commands and load, and
//! its classical RK4 step (with or without a tube's transport lag), built
//! on [`crate::rk4`]. The stepping object is [`super::extended`]'s
//! [`FidelityPlant`](super::FidelityPlant); the segmented lines
//! ([`super::line`]) reuse the chambers and the piston from here.
//!
//! With every option of [`Fidelity`] off, [`derivative`] performs exactly
//! the floating-point operations of [`crate::plant::derivative`] in the
//! same order (the off branches call `plant.rs`'s own `valve_flow`,
//! `resisting_force` and `stop_force`, and copy its Eq. (3) line), so the
//! first four components agree to the last bit; [`rk4_step`] likewise
//! equals [`crate::plant::rk4_step`] (tested, also with a valve lag and a
//! moving wall).

use serde::{Deserialize, Serialize};

use super::thermal::{self, chamber_rates, wall_areas, Process};
use super::tube::solve_node;
use super::valve::{open_port_gains, PortFlows};
use super::{Fidelity, Friction};
use crate::model::{chamber_lengths, force, valve_flow, State};
use crate::params::Params;
use crate::plant::{resisting_force, stop_force, Input, Wall};
use crate::rk4::{rk4, weigh, Stage, Weigh};

/// Extended plant state. `Copy`, 56 bytes.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ExtState {
    /// piston position x, m
    pub x: f64,
    /// piston velocity v, m/s
    pub v: f64,
    /// chamber a pressure P_a, Pa absolute
    pub p_a: f64,
    /// chamber b pressure P_b, Pa absolute
    pub p_b: f64,
    /// chamber a temperature T_a, K (constant unless the energy equation is on)
    pub t_a: f64,
    /// chamber b temperature T_b, K (constant unless the energy equation is on)
    pub t_b: f64,
    /// LuGre bristle deflection z, m (constant unless LuGre is on)
    pub z: f64,
}

impl ExtState {
    /// The default plant's state `s` with both temperatures at T of `p` and z = 0.
    pub fn from_state(p: &Params, s: &State) -> Self {
        Self { x: s.x, v: s.v, p_a: s.p_a, p_b: s.p_b, t_a: p.t, t_b: p.t, z: 0.0 }
    }

    /// [`State::rest`] extended by [`ExtState::from_state`].
    pub fn rest(p: &Params) -> Self {
        Self::from_state(p, &State::rest(p))
    }

    /// The mechanical and pressure part `(x, v, P_a, P_b)`.
    pub fn state(&self) -> State {
        State::new(self.x, self.v, self.p_a, self.p_b)
    }

    /// As an array `[x, v, p_a, p_b, t_a, t_b, z]`.
    pub fn to_array(self) -> [f64; 7] {
        [self.x, self.v, self.p_a, self.p_b, self.t_a, self.t_b, self.z]
    }

    /// All components finite.
    pub fn is_finite(&self) -> bool {
        self.to_array().iter().all(|c| c.is_finite())
    }

    /// `self + d h`, component-wise (`d` a derivative, `h` a time, s).
    #[inline]
    pub(crate) fn add(&self, d: &Self, h: f64) -> Self {
        Self {
            x: self.x + d.x * h,
            v: self.v + d.v * h,
            p_a: self.p_a + d.p_a * h,
            p_b: self.p_b + d.p_b * h,
            t_a: self.t_a + d.t_a * h,
            t_b: self.t_b + d.t_b * h,
            z: self.z + d.z * h,
        }
    }
}

#[allow(clippy::inline_always)]
impl Weigh for Fluxes {
    /// `(k1 + 2 k2 + 2 k3 + k4) w`, entry-wise: RK4's weights.
    #[inline(always)]
    fn weigh(k: [&Self; 4], w: f64) -> Self {
        let c = |f: fn(&Self) -> [f64; 2]| <[f64; 2]>::weigh(k.map(f).each_ref(), w);
        Self {
            valve: c(|f| f.valve),
            mdot: c(|f| f.mdot),
            enthalpy: c(|f| f.enthalpy),
            heat: c(|f| f.heat),
            work: c(|f| f.work),
        }
    }
}

/// Flows of mass and energy at one state (rates, from [`derivative`]) or
/// over one step (integrals, from [`rk4_step`], with the RK4 weights).
/// Index 0 is chamber a, 1 chamber b.
///
/// `enthalpy` and `heat` are filled only when the energy equation is on
/// (zero otherwise: an isothermal or polytropic chamber has no energy
/// ledger of its own).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Fluxes {
    /// mass flow leaving each valve toward its chamber, kg/s (kg)
    pub valve: [f64; 2],
    /// mass flow entering each chamber, kg/s (kg): the valve flow, or with
    /// a delayed tube the valve flow of L/c ago
    pub mdot: [f64; 2],
    /// enthalpy flow into each chamber, W (J)
    pub enthalpy: [f64; 2],
    /// wall heat into each chamber's air, W (J)
    pub heat: [f64; 2],
    /// boundary work rate P V̇ done by each chamber's air, W (J)
    pub work: [f64; 2],
}

impl Fluxes {
    /// Every entry finite (a step whose flows are not is refused: it leaves
    /// no trace in the ledgers).
    pub fn is_finite(&self) -> bool {
        [self.valve, self.mdot, self.enthalpy, self.heat, self.work].iter().flatten().all(|v| v.is_finite())
    }

    pub(crate) fn accumulate(&mut self, d: &Self) {
        for j in 0..2 {
            self.valve[j] += d.valve[j];
            self.mdot[j] += d.mdot[j];
            self.enthalpy[j] += d.enthalpy[j];
            self.heat[j] += d.heat[j];
            self.work[j] += d.work[j];
        }
    }
}

/// Chamber volumes `(V_a, V_b)` at position `x`, m³: `A_a l_a + V_t`,
/// `A_b l_b + V_t` (V_t the lumped tube's volume, or a segmented line's
/// last half segment, [`Tube::chamber_share`]; Eqs. (9), (14) without a tube).
pub fn chamber_volumes(p: &Params, f: &Fidelity, x: f64) -> (f64, f64) {
    let (l_a, l_b) = chamber_lengths(p, x);
    let v_t = f.tube.map_or(0.0, |t| t.volume() * t.chamber_share());
    (p.a_a * l_a + v_t, p.a_b * l_b + v_t)
}

/// Air masses `(m_a, m_b) = (P V/(R T))`, kg, of state `s`.
pub fn chamber_masses(p: &Params, f: &Fidelity, s: &ExtState) -> (f64, f64) {
    let (v_a, v_b) = chamber_volumes(p, f, s.x);
    (s.p_a * v_a / (p.r * s.t_a), s.p_b * v_b / (p.r * s.t_b))
}

/// Internal energies `(U_a, U_b) = (P V/(k − 1))`, J, of state `s`.
pub fn internal_energies(p: &Params, f: &Fidelity, s: &ExtState) -> (f64, f64) {
    let (v_a, v_b) = chamber_volumes(p, f, s.x);
    (s.p_a * v_a / (p.k - 1.0), s.p_b * v_b / (p.k - 1.0))
}

/// Instantaneous stiffness −∂F/∂x of the extended state, N/m
/// ([`thermal::stiffness`] with the volumes of [`chamber_volumes`]):
/// `K = n (P_a A_a²/V_a + P_b A_b²/V_b)`, n = k at fixed masses and
/// entropies, 1 at fixed masses and temperatures; Eq. (18) (times n) when
/// there is no tube volume.
pub fn stiffness(p: &Params, f: &Fidelity, s: &ExtState, process: Process) -> f64 {
    let (v_a, v_b) = chamber_volumes(p, f, s.x);
    thermal::stiffness(p, s.p_a, s.p_b, v_a, v_b, process)
}

/// The true plant's instantaneous stiffness -∂F/∂x at fixed chamber masses
/// and, with the energy equation, fixed entropies (n = k, the displacement
/// fast against the thermal time constant); without it, along the plant's
/// own polytropic process (n of `p`, P V^n constant). N/m:
/// `K = n (P_a A_a²/V_a + P_b A_b²/V_b)`, V including any tube volume; with
/// no tube and no energy equation this is Eq. (18) (with n), bitwise the
/// stiffness the default plant's trace records. A segmented line's air is
/// behind the line's inertance, not at the chamber's fixed mass: only the
/// last half segment, which the chamber counts, is in V.
pub fn true_stiffness(p: &Params, f: &Fidelity, s: &ExtState) -> f64 {
    if f.heat.is_some() {
        return stiffness(p, f, s, Process::Adiabatic);
    }
    if f.tube.is_none() {
        return crate::model::stiffness(p, &s.state());
    }
    let (v_a, v_b) = chamber_volumes(p, f, s.x);
    p.n * (s.p_a * p.a_a * p.a_a / v_a + s.p_b * p.a_b * p.a_b / v_b)
}

/// What the valve side delivers toward one chamber.
pub(crate) struct ValveSide {
    /// net mass flow, kg/s
    pub(crate) net: f64,
    /// enthalpy flow, W (energy equation only)
    pub(crate) enthalpy: f64,
}

/// Valve (and lumped tube resistance) flow toward a chamber (or a line's
/// first segment) at `p_c`, `t_c` for commanded signed area `a`, supply at `t_s`.
#[inline]
pub(crate) fn valve_side(p: &Params, f: &Fidelity, t_s: f64, p_c: f64, t_c: f64, a: f64) -> ValveSide {
    let resist = f.lumped_tube().filter(|t| t.resistance);
    if f.valve.is_ideal() && f.heat.is_none() && resist.is_none() {
        // The default plant's valve: the same call as plant.rs.
        return ValveSide { net: valve_flow(p, p_c, a), enthalpy: 0.0 };
    }
    let (a_s, a_e) = f.valve.openings(p, a);
    let (open_s, open_e) = (a_s > 0.0, a_e > 0.0);
    let ports_at = |pm: f64| PortFlows::new(open_port_gains(p, &f.valve.law, pm, t_c, t_s, open_s, open_e), a_s, a_e);
    let ports = match resist {
        Some(tube) if a_s > 0.0 || a_e > 0.0 => {
            let lo = p.p_atm.min(p_c);
            let hi = p.p_s.max(p_c);
            let pm = solve_node(|pm| ports_at(pm).net(), &tube, p_c, p.rt, lo, hi);
            ports_at(pm)
        }
        Some(_) => PortFlows::default(),
        None => ports_at(p_c),
    };
    let cp = p.k * p.r / (p.k - 1.0);
    ValveSide { net: ports.net(), enthalpy: if f.heat.is_some() { ports.enthalpy(cp, t_c, t_s) } else { 0.0 } }
}

/// Right-hand side of the extended plant at `s` with `u` held, and the
/// mass and energy flows at `s`.
///
/// - ẋ = v; M v̇ = F − F_f − F_ext − F_wall − F_stop, F from (1), F_f the
///   friction option (default B v + F_coul tanh(v/v_coul), as the default plant)
/// - valve: flow law, deadband, leakage ([`super::valve`]); with a tube
///   resistance the valve sees the node pressure ([`super::tube`])
/// - chamber inflow: the valve flow, or `arriving` (kg/s, per chamber)
///   when a delayed tube is on: the stepping object passes the valve flow of
///   L/c ago, held over the step ([`super::FidelityPlant`]); `None` means no delay
/// - pressures: Eq. (3) polytropic (n of `p`, volumes including any tube)
///   without the energy option; the energy equation of [`super::thermal`]
///   with it (then n is not used: the process follows from the heat flow)
/// - ż from LuGre, else 0; Ṫ = 0 without the energy option.
/// - `t`: the time, s (it matters only for a moving wall, [`Wall::force`]).
///
/// A segmented tube ([`Tube::segments`]) has states of its own: its
/// right-hand side is [`super::line::derivative`], which calls this
/// function's chamber and piston part with the line's end flows.
#[inline]
pub fn derivative(
    p: &Params,
    f: &Fidelity,
    s: &ExtState,
    u: &Input,
    wall: Option<&Wall>,
    t: f64,
    arriving: Option<[f64; 2]>,
) -> (ExtState, Fluxes) {
    let t_s = f.heat.map_or(p.t, |h| h.t_supply);
    let side_a = valve_side(p, f, t_s, s.p_a, s.t_a, u.area_a);
    let side_b = valve_side(p, f, t_s, s.p_b, s.t_b, u.area_b);
    let cp = p.k * p.r / (p.k - 1.0);
    let delayed_enthalpy = |q: f64, t_c: f64| if q > 0.0 { cp * q * t_s } else { cp * q * t_c };
    let (mdot_a, mdot_b, h_a, h_b) = match arriving {
        Some([qa, qb]) => (qa, qb, delayed_enthalpy(qa, s.t_a), delayed_enthalpy(qb, s.t_b)),
        None => (side_a.net, side_b.net, side_a.enthalpy, side_b.enthalpy),
    };
    chambers_and_piston(p, f, s, u, wall, t, [side_a.net, side_b.net], [mdot_a, mdot_b], [h_a, h_b])
}

/// The chamber and piston part of [`derivative`]: the rates of `s` given
/// the valve flows `valve` (kg/s, only recorded in the [`Fluxes`]), the
/// mass flows `mdot` (kg/s) and enthalpy flows `enthalpy` (W, used by the
/// energy equation only) entering the chambers.
#[inline]
#[allow(clippy::too_many_arguments)]
pub(crate) fn chambers_and_piston(
    p: &Params,
    f: &Fidelity,
    s: &ExtState,
    u: &Input,
    wall: Option<&Wall>,
    t: f64,
    valve: [f64; 2],
    mdot: [f64; 2],
    enthalpy: [f64; 2],
) -> (ExtState, Fluxes) {
    let [mdot_a, mdot_b] = mdot;
    let [h_a, h_b] = enthalpy;
    let (l_a, l_b) = chamber_lengths(p, s.x);
    let (ia, ib) = (1.0 / l_a, 1.0 / l_b);
    let (dvol_a, dvol_b) = (p.a_a * s.v, -p.a_b * s.v);
    let mut flux = Fluxes { valve, mdot: [mdot_a, mdot_b], ..Fluxes::default() };
    let (dp_a, dp_b, dt_a, dt_b) = match (&f.heat, &f.tube) {
        (None, None) => {
            // plant.rs's Eq. (3), bit for bit.
            let nv = p.n * s.v;
            let dp_a = (p.nrt_a * mdot_a - nv * s.p_a) * ia;
            let dp_b = (p.nrt_b * mdot_b + nv * s.p_b) * ib;
            flux.work = [s.p_a * dvol_a, s.p_b * dvol_b];
            (dp_a, dp_b, 0.0, 0.0)
        }
        (None, Some(tube)) => {
            // The chamber's share of the tube (a segmented line keeps the rest).
            let v_t = tube.volume() * tube.chamber_share();
            let (vol_a, vol_b) = (p.a_a * l_a + v_t, p.a_b * l_b + v_t);
            let dp_a = p.n * (p.rt * mdot_a - s.p_a * dvol_a) / vol_a;
            let dp_b = p.n * (p.rt * mdot_b - s.p_b * dvol_b) / vol_b;
            flux.work = [s.p_a * dvol_a, s.p_b * dvol_b];
            (dp_a, dp_b, 0.0, 0.0)
        }
        (Some(heat), tube) => {
            let (v_t, w_t) =
                tube.map_or((0.0, 0.0), |t| (t.volume() * t.chamber_share(), t.wall_area() * t.chamber_share()));
            let (vol_a, vol_b) = (p.a_a * l_a + v_t, p.a_b * l_b + v_t);
            let (aw_a, aw_b) = wall_areas(p, l_a, l_b);
            let q_a = heat.h * (aw_a + w_t) * (heat.t_wall - s.t_a);
            let q_b = heat.h * (aw_b + w_t) * (heat.t_wall - s.t_b);
            let (dp_a, dt_a) = chamber_rates(s.p_a, s.t_a, vol_a, dvol_a, mdot_a, h_a, q_a, p.r, p.k);
            let (dp_b, dt_b) = chamber_rates(s.p_b, s.t_b, vol_b, dvol_b, mdot_b, h_b, q_b, p.r, p.k);
            flux.enthalpy = [h_a, h_b];
            flux.heat = [q_a, q_b];
            flux.work = [s.p_a * dvol_a, s.p_b * dvol_b];
            (dp_a, dp_b, dt_a, dt_b)
        }
    };
    let (resisting, dz) = match &f.friction {
        // plant.rs's resisting force, the same call: B v + F_coul + F_ext + F_wall + F_stop.
        None => (resisting_force(p, s.x, s.v, t, u.f_ext, wall), 0.0),
        Some(fr) => {
            let (f_fric, dz) = match fr {
                Friction::Stribeck(st) => (st.force(s.v), 0.0),
                Friction::LuGre(lg) => {
                    let dz = lg.z_rate(s.v, s.z);
                    (lg.force(s.v, s.z, dz), dz)
                }
            };
            let f_wall = wall.map_or(0.0, |w| w.force(s.x, s.v, t));
            (f_fric + u.f_ext + f_wall + stop_force(p, s.x, s.v), dz)
        }
    };
    let f_act = force(p, &State::new(s.x, s.v, s.p_a, s.p_b));
    let dv = (f_act - resisting) * p.inv_m;
    (ExtState { x: s.v, v: dv, p_a: dp_a, p_b: dp_b, t_a: dt_a, t_b: dt_b, z: dz }, flux)
}

/// One classical RK4 step ([`crate::rk4::rk4`]) of length `dt` (s) from
/// time `t` (s) with `u` (and `arriving`) held. Returns the new state and
/// the integrals of the [`Fluxes`] over the step (kg, J) with the same
/// weights.
#[inline]
pub fn rk4_step(
    p: &Params,
    f: &Fidelity,
    s: &ExtState,
    u: &Input,
    wall: Option<&Wall>,
    t: f64,
    arriving: Option<[f64; 2]>,
    dt: f64,
) -> (ExtState, Fluxes) {
    rk4(s, t, dt, |y: &ExtState, t| derivative(p, f, y, u, wall, t, arriving))
}

/// [`rk4_step`] with a lumped tube's transport lag ([`super::tube`]): the
/// chambers' inflows `q` (kg/s, one per chamber) are states of their own,
/// `q̇ = (q_valve − q)/τ` (`tau`, s), integrated with the extended state by
/// the same RK4 stages (each stage's [`derivative`] gets the stage's `q` as
/// its arriving flow). Returns the new state, the new `q` and the flows'
/// integrals over the step. The air in transit, τ q, changes by exactly the
/// integral of q_valve − q (RK4 keeps linear invariants).
#[inline]
#[allow(clippy::too_many_arguments)]
pub fn rk4_step_lagged(
    p: &Params,
    f: &Fidelity,
    s: &ExtState,
    q: [f64; 2],
    u: &Input,
    wall: Option<&Wall>,
    t: f64,
    tau: f64,
    dt: f64,
) -> (ExtState, [f64; 2], Fluxes) {
    let inv_tau = 1.0 / tau;
    let ((s1, q1), flux) = rk4(&(*s, q), t, dt, |(y, q): &(ExtState, [f64; 2]), t| {
        let (d, fl) = derivative(p, f, y, u, wall, t, Some(*q));
        let dq = [0, 1].map(|j| (fl.valve[j] - q[j]) * inv_tau);
        ((d, dq), fl)
    });
    (s1, q1, flux)
}

#[allow(clippy::inline_always)]
impl Stage<ExtState> for ExtState {
    #[inline(always)]
    fn stage(&self, d: &Self, h: f64) -> Self {
        self.add(d, h)
    }

    /// RK4's update `self + (k1 + 2 k2 + 2 k3 + k4) w`, component-wise.
    #[inline(always)]
    fn step(&self, k: [&Self; 4], w: f64) -> Self {
        let [k1, k2, k3, k4] = k;
        Self {
            x: self.x + weigh(k1.x, k2.x, k3.x, k4.x, w),
            v: self.v + weigh(k1.v, k2.v, k3.v, k4.v, w),
            p_a: self.p_a + weigh(k1.p_a, k2.p_a, k3.p_a, k4.p_a, w),
            p_b: self.p_b + weigh(k1.p_b, k2.p_b, k3.p_b, k4.p_b, w),
            t_a: self.t_a + weigh(k1.t_a, k2.t_a, k3.t_a, k4.t_a, w),
            t_b: self.t_b + weigh(k1.t_b, k2.t_b, k3.t_b, k4.t_b, w),
            z: self.z + weigh(k1.z, k2.z, k3.z, k4.z, w),
        }
    }
}
