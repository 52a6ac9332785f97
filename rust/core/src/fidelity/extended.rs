//! The full-fidelity plant: the right-hand side of the extended state
//! (x, v, P_a, P_b, T_a, T_b, z) for held valve commands and load, its
//! classical RK4 step, and a stepping object that owns what persists
//! (clock, valve lag, tube transport lags, mass and energy ledgers).
//!
//! With every option of [`Fidelity`] off, [`derivative`] performs exactly
//! the floating-point operations of [`crate::plant::derivative`] in the
//! same order (the off branches call `plant.rs`'s own `valve_flow`,
//! `resisting_force` and `stop_force`, and copy its Eq. (3) line), so the
//! first four components agree to the last bit; [`rk4_step`] likewise
//! equals [`crate::plant::rk4_step`] and [`FidelityPlant`] equals
//! [`crate::plant::Plant`] (tested, also with a valve lag and a moving wall).

use serde::{Deserialize, Serialize};

use super::line::{self, Line, LineState};
use super::thermal::{self, chamber_rates, wall_areas, Process};
use super::tube::{solve_node, Tube};
use super::valve::{open_port_gains, PortFlows};
use super::{Fidelity, Friction};
use crate::error::{bounded, g, positive_at_most, CoreError, Result};
use crate::model::{chamber_lengths, check_initial_state, check_state, force, valve_flow, State};
use crate::params::Params;
use crate::plant::{check_area, resisting_force, stop_force, Actuator, Input, Plant, Wall, T_MAX};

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
    /// `(k1 + 2 k2 + 2 k3 + k4) w`, entry-wise: RK4's weights.
    pub(crate) fn comb(k: [&Self; 4], w: f64) -> Self {
        let c = |f: fn(&Self) -> [f64; 2]| {
            let (a, b, cc, d) = (f(k[0]), f(k[1]), f(k[2]), f(k[3]));
            [0, 1].map(|j| (a[j] + (b[j] + cc[j]) * 2.0 + d[j]) * w)
        };
        Self {
            valve: c(|f| f.valve),
            mdot: c(|f| f.mdot),
            enthalpy: c(|f| f.enthalpy),
            heat: c(|f| f.heat),
            work: c(|f| f.work),
        }
    }

    /// Every entry finite (a step whose flows are not is refused: it leaves
    /// no trace in the ledgers).
    pub fn is_finite(&self) -> bool {
        [self.valve, self.mdot, self.enthalpy, self.heat, self.work].iter().flatten().all(|v| v.is_finite())
    }

    fn accumulate(&mut self, d: &Self) {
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
///   L/c ago, held over the step ([`FidelityPlant`]); `None` means no delay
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

/// One classical RK4 step of length `dt` (s) from time `t` (s) with `u`
/// (and `arriving`) held: `y1 = y + (k1 + 2 k2 + 2 k3 + k4) dt/6`, k2 at
/// (t + dt/2, y + k1 dt/2), k3 at (t + dt/2, y + k2 dt/2), k4 at
/// (t + dt, y + k3 dt). Returns the new state and the integrals of the
/// [`Fluxes`] over the step (kg, J) with the same weights.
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
    let h = 0.5 * dt;
    let (t_mid, t_end) = (t + h, t + dt);
    let (k1, f1) = derivative(p, f, s, u, wall, t, arriving);
    let (k2, f2) = derivative(p, f, &s.add(&k1, h), u, wall, t_mid, arriving);
    let (k3, f3) = derivative(p, f, &s.add(&k2, h), u, wall, t_mid, arriving);
    let (k4, f4) = derivative(p, f, &s.add(&k3, dt), u, wall, t_end, arriving);
    let w = dt / 6.0;
    (rk4_combine(s, [&k1, &k2, &k3, &k4], dt), Fluxes::comb([&f1, &f2, &f3, &f4], w))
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
    let h = 0.5 * dt;
    let (t_mid, t_end) = (t + h, t + dt);
    let inv_tau = 1.0 / tau;
    let rate = |q: [f64; 2], fl: &Fluxes| [0, 1].map(|j| (fl.valve[j] - q[j]) * inv_tau);
    let step = |q: [f64; 2], d: [f64; 2], h: f64| [q[0] + d[0] * h, q[1] + d[1] * h];
    let (k1, f1) = derivative(p, f, s, u, wall, t, Some(q));
    let d1 = rate(q, &f1);
    let q2 = step(q, d1, h);
    let (k2, f2) = derivative(p, f, &s.add(&k1, h), u, wall, t_mid, Some(q2));
    let d2 = rate(q2, &f2);
    let q3 = step(q, d2, h);
    let (k3, f3) = derivative(p, f, &s.add(&k2, h), u, wall, t_mid, Some(q3));
    let d3 = rate(q3, &f3);
    let q4 = step(q, d3, dt);
    let (k4, f4) = derivative(p, f, &s.add(&k3, dt), u, wall, t_end, Some(q4));
    let d4 = rate(q4, &f4);
    let w = dt / 6.0;
    let q1 = [0, 1].map(|j| q[j] + (d1[j] + (d2[j] + d3[j]) * 2.0 + d4[j]) * w);
    (rk4_combine(s, [&k1, &k2, &k3, &k4], dt), q1, Fluxes::comb([&f1, &f2, &f3, &f4], w))
}

/// RK4's update `s + (k1 + 2 k2 + 2 k3 + k4) dt/6`, component-wise.
#[inline]
pub(crate) fn rk4_combine(s: &ExtState, k: [&ExtState; 4], dt: f64) -> ExtState {
    let [k1, k2, k3, k4] = k;
    let w = dt / 6.0;
    let comb = |a: f64, b: f64, c: f64, d: f64| (a + (b + c) * 2.0 + d) * w;
    ExtState {
        x: s.x + comb(k1.x, k2.x, k3.x, k4.x),
        v: s.v + comb(k1.v, k2.v, k3.v, k4.v),
        p_a: s.p_a + comb(k1.p_a, k2.p_a, k3.p_a, k4.p_a),
        p_b: s.p_b + comb(k1.p_b, k2.p_b, k3.p_b, k4.p_b),
        t_a: s.t_a + comb(k1.t_a, k2.t_a, k3.t_a, k4.t_a),
        t_b: s.t_b + comb(k1.t_b, k2.t_b, k3.t_b, k4.t_b),
        z: s.z + comb(k1.z, k2.z, k3.z, k4.z),
    }
}

/// RK4 steps of the full plant between two stop checks of a long call: at
/// the full plant's ~3-4 µs a step (the tube node solve dominates; see
/// BENCHMARKS.md), about 2 ms, as [`crate::plant::POLL_STEPS`] is for the default plant.
pub const FIDELITY_POLL_STEPS: usize = 1 << 9;

/// Everything about a [`FidelityPlant`] that changes as it runs (the
/// counterpart of [`crate::plant::FullState`]): the extended state, the
/// actual valve areas, the clock. The tubes' flows in transit and the ledgers are
/// kept by the plant itself (and by its snapshot).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ExtFull {
    /// the extended state (x m, v m/s, P_a Pa, P_b Pa, T_a K, T_b K, z m)
    pub state: ExtState,
    /// actual signed valve areas (A_v,a, A_v,b), m²
    pub valve_area: [f64; 2],
    /// the clock, s
    pub t: f64,
}

/// A simulated full-fidelity actuator: parameters, options, a clock
/// (t0 + steps dt, as [`Plant`]'s), the extended state, the valve lag's
/// actual areas, the tubes' transport lags or segmented lines, and the ledgers
/// of mass and energy since the last reset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "FidelityPlantData", into = "FidelityPlantData")]
pub struct FidelityPlant {
    params: Params,
    fid: Fidelity,
    dt: f64,
    state: ExtState,
    /// the clock at the last reset or set_full_state, s
    t0: f64,
    /// steps since then
    steps: u64,
    wall: Option<Wall>,
    lag: Option<crate::plant::ValveLag>,
    area: [f64; 2],
    /// a lumped tube's transport lag: the chambers' inflows q (kg/s), with
    /// its time constant τ = L/c (s) ([`super::tube`]; `None`: no lag)
    transit: Option<([f64; 2], f64)>,
    /// the segmented lines' constants and state (a segmented tube only)
    seg: Option<(Line, LineState)>,
    /// the valves' node horizon into a segmented line, s ([`line::valve_node`])
    valve_tau: f64,
    totals: Fluxes,
}

/// A [`FidelityPlant`] as saved (validated again when loaded).
#[derive(Serialize, Deserialize)]
struct FidelityPlantData {
    params: Params,
    fid: Fidelity,
    dt: f64,
    wall: Option<Wall>,
    valve_tau: Option<f64>,
    full: ExtFull,
    steps: u64,
    transit: Option<[f64; 2]>,
    line: Option<LineState>,
    totals: Fluxes,
}

impl TryFrom<FidelityPlantData> for FidelityPlant {
    type Error = CoreError;
    fn try_from(d: FidelityPlantData) -> Result<Self> {
        let mut plant = FidelityPlant::new(d.params, d.fid, d.dt, None)?;
        plant.set_wall(d.wall);
        plant.set_valve_lag(d.valve_tau)?;
        let mut full = d.full;
        // The clock is t0 + steps dt: restore both, so it continues bitwise.
        full.t = 0.0;
        plant.set_full_state(&full)?;
        plant.t0 = bounded("t", d.full.t, T_MAX, "s")?;
        // As Plant's: a step count a f64 counts exactly and a clock within
        // T_MAX (so that adding steps to it never overflows or wraps).
        if d.steps > 1 << 53 || !(plant.t0 + d.steps as f64 * plant.dt).abs().le(&T_MAX) {
            return Err(CoreError::BadSnapshot { what: "FidelityPlant", why: "its clock is beyond t_max".into() });
        }
        plant.steps = d.steps;
        match (&mut plant.transit, d.transit) {
            (None, None) => {}
            (Some((mine, _)), Some(saved)) => {
                for (m, q) in mine.iter_mut().zip(saved) {
                    *m = bounded("tube flow in transit", q, 1.0e6, "kg/s")?;
                }
            }
            _ => return Err(CoreError::arg("tube transport lag", 0.0, "present exactly when the options make one")),
        }
        match (&mut plant.seg, d.line) {
            (None, None) => {}
            (Some((line, mine)), Some(saved)) => {
                saved.check_line(line, &plant.params, plant.fid.heat.is_some())?;
                *mine = saved;
            }
            _ => return Err(CoreError::arg("tube line state", 0.0, "present exactly when tube_segments is set")),
        }
        let t = &d.totals;
        for v in [t.valve, t.mdot, t.enthalpy, t.heat, t.work].iter().flatten() {
            bounded("totals", *v, 1.0e12, "kg or J")?;
        }
        plant.totals = d.totals;
        Ok(plant)
    }
}

impl From<FidelityPlant> for FidelityPlantData {
    fn from(p: FidelityPlant) -> Self {
        let mut full = p.full_state();
        full.t = p.t0;
        Self {
            valve_tau: p.valve_lag(),
            full,
            steps: p.steps,
            wall: p.wall,
            params: p.params,
            fid: p.fid,
            dt: p.dt,
            transit: p.transit.map(|(q, _)| q),
            line: p.seg.map(|(_, ls)| ls),
            totals: p.totals,
        }
    }
}

impl FidelityPlant {
    /// A plant at `state` (default [`ExtState::rest`]) with options `fid`,
    /// step `dt` (s, within (0, [`Plant::DT_MAX`]]). Validates the options and
    /// the state (as [`check_initial_state`], temperatures in [1, 2000] K);
    /// a lumped tube with its delay on gets its transport lag when
    /// τ = L/c >= dt/2 (RK4 on the lag alone needs dt < 2.78 τ; a shorter
    /// τ is no delay at this step); a segmented tube's step must meet its
    /// limit ([`Line::check_step`]).
    pub fn new(params: Params, fid: Fidelity, dt: f64, state: Option<ExtState>) -> Result<Self> {
        positive_at_most("dt", dt, Plant::DT_MAX, "s")?;
        fid.validate()?;
        let seg = Line::new(&params, &fid);
        if let Some(line) = &seg {
            line.check_step(&params, &fid, dt)?;
        }
        let transit = match fid.lumped_tube() {
            Some(tube @ Tube { delay: true, .. }) => {
                let tau = tube.delay_time(&params);
                (tau >= 0.5 * dt).then_some(([0.0; 2], tau))
            }
            _ => None,
        };
        let mut plant = Self {
            state: ExtState::rest(&params),
            params,
            fid,
            dt,
            t0: 0.0,
            steps: 0,
            wall: None,
            lag: None,
            area: [0.0; 2],
            transit,
            seg: seg.map(|line| (line, LineState::ZERO)),
            valve_tau: line::VALVE_NODE_TAU * dt,
            totals: Fluxes::default(),
        };
        plant.reset(state)?;
        Ok(plant)
    }

    /// Check an extended state given from outside: [`check_state`] (or, for
    /// `initial`, [`check_initial_state`]), temperatures within [1, 2000] K
    /// ([`thermal::check_temperature`]),
    /// |z| <= 1 m.
    fn check(&self, s: &ExtState, initial: bool) -> Result<()> {
        if initial {
            check_initial_state(&self.params, &s.state())?;
        } else {
            check_state(&self.params, &s.state())?;
        }
        for (name, t) in [("state.t_a", s.t_a), ("state.t_b", s.t_b)] {
            thermal::check_temperature(name, t)?;
        }
        bounded("state.z", s.z, 1.0, "m")?;
        Ok(())
    }

    /// Back to time 0 at `state` (default [`ExtState::rest`]): empty tubes
    /// (a segmented line at its chamber's pressure and temperature, no
    /// flow) and ledgers, valves shut.
    pub fn reset(&mut self, state: Option<ExtState>) -> Result<()> {
        let s = state.unwrap_or_else(|| ExtState::rest(&self.params));
        self.check(&s, true)?;
        self.state = s;
        self.t0 = 0.0;
        self.steps = 0;
        self.area = [0.0; 2];
        self.totals = Fluxes::default();
        if let Some((q, _)) = &mut self.transit {
            *q = [0.0; 2];
        }
        if let Some((line, ls)) = &mut self.seg {
            *ls = LineState::rest(line, &self.params, &s);
        }
        Ok(())
    }

    /// Put a wall in the piston's way (or remove it with `None`).
    pub fn set_wall(&mut self, wall: Option<Wall>) {
        self.wall = wall;
    }

    /// The wall, if any.
    pub fn wall(&self) -> Option<&Wall> {
        self.wall.as_ref()
    }

    /// Give the valves a first-order spool lag of time constant `tau` (s),
    /// or make them ideal again with `None` (as [`Plant::set_valve_lag`]).
    pub fn set_valve_lag(&mut self, tau: Option<f64>) -> Result<()> {
        self.lag = tau.map(|t| crate::plant::ValveLag::new(t, self.dt)).transpose()?;
        Ok(())
    }

    /// Valve time constant τ, s (`None`: ideal valves).
    pub fn valve_lag(&self) -> Option<f64> {
        self.lag.map(|l| l.tau)
    }

    /// Parameters.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// Options.
    pub fn fidelity(&self) -> &Fidelity {
        &self.fid
    }

    /// Step length, s.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Present state.
    pub fn state(&self) -> ExtState {
        self.state
    }

    /// The clock, s: t0 + steps x dt (as [`Plant::t`]).
    pub fn t(&self) -> f64 {
        self.t0 + self.steps as f64 * self.dt
    }

    /// Actual signed valve areas after the last step, m² (the command without a lag).
    pub fn valve_area(&self) -> [f64; 2] {
        self.area
    }

    /// Integrals since the last reset of every [`Fluxes`] entry (kg, J).
    pub fn totals(&self) -> &Fluxes {
        &self.totals
    }

    /// The lumped tube's transport lag τ = L/c in steps, rounded (0: no lag).
    pub fn delay_steps(&self) -> usize {
        self.transit.map_or(0, |(_, tau)| (tau / self.dt).round() as usize)
    }

    /// Air in each tube beyond what the chambers' masses count, kg: in a
    /// lumped tube with its lag, the air in transit τ q (0 after a reset;
    /// the dead volume's air is the chamber's); in a segmented line, all its
    /// air, Σ m_i. Either way chamber air + this changes by the valve's flow.
    pub fn mass_in_transit(&self) -> [f64; 2] {
        if let Some((_, ls)) = &self.seg {
            return ls.masses();
        }
        match self.transit {
            Some((q, tau)) => [tau * q[0], tau * q[1]],
            None => [0.0; 2],
        }
    }

    /// The segmented lines' constants and state (`None` without a segmented tube).
    pub fn line(&self) -> Option<(&Line, &LineState)> {
        self.seg.as_ref().map(|(l, s)| (l, s))
    }

    /// The true plant's instantaneous stiffness at the present state, N/m ([`true_stiffness`]).
    pub fn stiffness(&self) -> f64 {
        true_stiffness(&self.params, &self.fid, &self.state)
    }

    /// State, actual valve areas and clock.
    pub fn full_state(&self) -> ExtFull {
        ExtFull { state: self.state, valve_area: self.area, t: self.t() }
    }

    /// Continue from `full` (checked as [`FidelityPlant::reset`]'s state,
    /// but a little past the stroke is accepted; areas within ±A_v,max,
    /// |t| <= [`T_MAX`]). The tubes' flows in transit and the ledgers are kept.
    pub fn set_full_state(&mut self, full: &ExtFull) -> Result<()> {
        self.check(&full.state, false)?;
        check_area(&self.params, "valve_area_a", full.valve_area[0])?;
        check_area(&self.params, "valve_area_b", full.valve_area[1])?;
        let t = bounded("t", full.t, T_MAX, "s")?;
        self.state = full.state;
        self.area = full.valve_area;
        self.t0 = t;
        self.steps = 0;
        Ok(())
    }

    /// Advance `n >= 1` RK4 steps with `u` held (checked as
    /// [`Input::check`], n as [`Plant::check_steps`]). On divergence
    /// (non-finite state, a non-positive pressure or temperature, the piston
    /// out of the cylinder) the plant stays at the last good state and an
    /// error names what most likely caused it (dt, or the load).
    pub fn step(&mut self, u: &Input, n: usize) -> Result<ExtState> {
        u.check(&self.params)?;
        Plant::check_steps(n as u64)?;
        self.step_unchecked(u, n)?;
        Ok(self.state)
    }

    /// [`FidelityPlant::step`] in slices of [`FIDELITY_POLL_STEPS`], asking
    /// `poll` between slices whether to go on (as [`Plant::step_polled`]).
    pub fn step_polled(&mut self, u: &Input, n: usize, poll: &mut dyn FnMut() -> bool) -> Result<ExtState> {
        u.check(&self.params)?;
        Plant::check_steps(n as u64)?;
        crate::plant::in_slices(n, FIDELITY_POLL_STEPS, poll, |k| self.step_unchecked(u, k).map(drop))?;
        Ok(self.state)
    }

    /// [`FidelityPlant::step`] without checking `u` and `n` (the caller did).
    pub fn step_unchecked(&mut self, u: &Input, n: usize) -> Result<State> {
        if self.seg.is_some() {
            return self.step_line(u, n);
        }
        let p = &self.params;
        let f = &self.fid;
        let wall = self.wall.as_ref();
        let dt = self.dt;
        let mut s = self.state;
        let mut area = self.area;
        let mut transit = self.transit;
        for _ in 0..n {
            let held = crate::plant::hold(self.lag.as_ref(), u, &mut area);
            let t = self.t0 + self.steps as f64 * dt;
            let (s1, q1, d) = if let Some((q, tau)) = transit {
                rk4_step_lagged(p, f, &s, q, &held, wall, t, tau, dt)
            } else {
                let (s1, d) = rk4_step(p, f, &s, &held, wall, t, None, dt);
                (s1, [0.0; 2], d)
            };
            let inside = s1.x > -p.x_mid_a && s1.x < p.x_mid_b;
            let good = s1.is_finite() && s1.p_a > 0.0 && s1.p_b > 0.0 && s1.t_a > 0.0 && s1.t_b > 0.0;
            if !(good && inside && d.is_finite() && q1.iter().all(|q| q.is_finite())) {
                self.state = s;
                self.area = area;
                self.transit = transit;
                return Err(crate::plant::divergence(p, dt, t, u.f_ext));
            }
            if let Some((q, _)) = &mut transit {
                *q = q1;
            }
            s = s1;
            self.totals.accumulate(&d);
            self.steps += 1;
        }
        self.state = s;
        self.area = area;
        self.transit = transit;
        Ok(s.state())
    }

    /// [`FidelityPlant::step_unchecked`] with segmented lines ([`line::rk4_step`]).
    fn step_line(&mut self, u: &Input, n: usize) -> Result<State> {
        let Some((line, mut ls)) = self.seg else { return Ok(self.state.state()) };
        let p = &self.params;
        let f = &self.fid;
        let wall = self.wall.as_ref();
        let dt = self.dt;
        let mut s = self.state;
        let mut area = self.area;
        let mut result = Ok(());
        for _ in 0..n {
            let held = crate::plant::hold(self.lag.as_ref(), u, &mut area);
            let t = self.t0 + self.steps as f64 * dt;
            let (s1, ls1, d) = line::rk4_step(p, f, &line, &s, &ls, &held, wall, t, dt, self.valve_tau);
            let inside = s1.x > -p.x_mid_a && s1.x < p.x_mid_b;
            let good = s1.is_finite() && s1.p_a > 0.0 && s1.p_b > 0.0 && s1.t_a > 0.0 && s1.t_b > 0.0;
            if !(good && inside && d.is_finite()) {
                result = Err(crate::plant::divergence(p, dt, t, u.f_ext));
                break;
            }
            if !ls1.is_valid(line.n) {
                result = Err(line_divergence(&line, dt, t));
                break;
            }
            s = s1;
            ls = ls1;
            self.totals.accumulate(&d);
            self.steps += 1;
        }
        self.state = s;
        self.area = area;
        self.seg = Some((line, ls));
        result.map(|()| s.state())
    }
}

/// The error of a step whose segmented line left the valid states at time `t` (s).
#[cold]
#[inline(never)]
fn line_divergence(line: &Line, dt: f64, t: f64) -> CoreError {
    CoreError::arg(
        "tube_segments",
        line.n as f64,
        format!(
            "few enough for dt = {} s: the tube line diverged at t = {} s (most likely at the valve end, where an \
             open valve near its source's pressure is stiffer than any step into a segment of {} m^3); use fewer \
             segments or a shorter step",
            g(dt),
            g(t),
            g(line.v_seg)
        ),
    )
}

impl Actuator for FidelityPlant {
    const EXTENDED: bool = true;
    const POLL_STEPS: usize = FIDELITY_POLL_STEPS;
    #[inline]
    fn state(&self) -> State {
        self.state.state()
    }
    #[inline]
    fn t(&self) -> f64 {
        FidelityPlant::t(self)
    }
    #[inline]
    fn step_unchecked(&mut self, u: &Input, n: usize) -> Result<State> {
        FidelityPlant::step_unchecked(self, u, n)
    }
    #[inline]
    fn extras(&self) -> [f64; 4] {
        let s = &self.state;
        [s.t_a, s.t_b, s.z, self.stiffness()]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fidelity::HeatTransfer;

    #[test]
    fn a_saved_clock_beyond_t_max_is_refused() {
        // As Plant's: the step count a f64 counts exactly, the clock within T_MAX.
        let p = Params::default();
        let plant = FidelityPlant::new(p.clone(), Fidelity::full(&p).unwrap(), 1e-4, None).unwrap();
        let saved = |steps: u64, t0: f64| {
            let mut d = FidelityPlantData::from(plant.clone());
            d.steps = steps;
            d.full.t = t0;
            FidelityPlant::try_from(d)
        };
        assert_eq!(saved(1000, 0.0).unwrap().t().to_bits(), (1000.0 * 1e-4_f64).to_bits());
        assert!(saved(1 << 53, 0.0).is_ok());
        for (steps, t0) in [((1 << 53) + 1, 0.0), (u64::MAX, 0.0), (1 << 52, 0.999e12)] {
            let e = saved(steps, t0).unwrap_err().to_string();
            assert!(e.contains("FidelityPlant") && e.contains("t_max"), "{e}");
        }
    }

    #[test]
    fn temperatures_have_a_physical_floor() {
        let p = Params::default();
        let fid = Fidelity { heat: Some(HeatTransfer::new(&p)), ..Fidelity::default() };
        let mut plant = FidelityPlant::new(p.clone(), fid, 1e-4, None).unwrap();
        for t in [5e-324, 1e-300, 0.5] {
            let mut full = plant.full_state();
            full.state.t_a = t;
            let e = plant.set_full_state(&full).unwrap_err().to_string();
            assert!(e.contains("state.t_a") && e.contains("[1, 2000]"), "{e}");
            for h in [
                HeatTransfer { t_supply: t, ..HeatTransfer::new(&p) },
                HeatTransfer { t_wall: t, ..HeatTransfer::new(&p) },
            ] {
                assert!(Fidelity { heat: Some(h), ..Fidelity::default() }.validate().is_err(), "{t}");
            }
        }
        let mut full = plant.full_state();
        full.state.t_a = 1.0;
        assert!(plant.set_full_state(&full).is_ok());
    }

    #[test]
    fn a_refused_step_leaves_no_trace_in_the_ledgers() {
        // A step that diverges (a 10 ms step of the full plant filling hard) is
        // refused: the state, the ledgers and the air in transit stay as they were.
        let p = Params::default();
        let mut plant = FidelityPlant::new(p.clone(), Fidelity::full(&p).unwrap(), 1e-2, None).unwrap();
        let u = Input { area_a: p.a_v_max, area_b: -p.a_v_max, f_ext: 0.0 };
        let mut refused = false;
        for _ in 0..50 {
            let (s, tot, transit) = (plant.state(), *plant.totals(), plant.mass_in_transit());
            if plant.step(&u, 1).is_err() {
                assert_eq!(plant.state(), s);
                assert_eq!(*plant.totals(), tot);
                assert_eq!(plant.mass_in_transit(), transit);
                assert!(tot.is_finite() && transit.iter().all(|m| m.is_finite()));
                refused = true;
                break;
            }
        }
        assert!(refused, "a 10 ms step of the full plant should diverge");
    }
}
