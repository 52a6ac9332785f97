//! Connecting tube as a segmented line: N control volumes in series, so
//! that pressure waves travel along it at the speed of sound, reflect at
//! its ends and ring at its quarter-wave frequency (the lumped tube of
//! [`super::tube`] has none of this).
//!
//! A finite-volume discretisation, on a staggered grid, of the
//! one-dimensional line equations (the distributed line of Richer &
//! Hurmuzlu, ASME JDSMC 122 (2000), Part I, after Andersen's "Fluid power
//! systems" and the transmission-line models of Krus et al.; written here
//! from the conservation laws, not copied from those texts):
//!
//! - continuity `∂ρ/∂t + ∂(ρu)/∂x = 0`;
//! - momentum `∂(ρu)/∂t + ∂p/∂x = −τ_w`, the wall friction τ_w that of the
//!   lumped model ([`super::tube`]: Hagen-Poiseuille and Blasius, the
//!   isothermal Darcy-Weisbach drop), the convective term ∂(ρu²)/∂x left
//!   out (tube Mach number ≪ 1, as the lumped law leaves out acceleration);
//! - the air's process: the chambers' own (below).
//!
//! # Equations
//! The tube of length L_t, section A = π D_t²/4, is cut at N + 1 nodes
//! Δ = L_t/N apart (a vertex-centred staggered grid): node 1 at the valve,
//! nodes 2..N inside, node N + 1 the chamber. Node i holds the pressure p_i
//! and the air mass m_i of its control volume V_i: V_1 = A Δ/2 (the half
//! segment at the valve), V_i = A Δ = V_s inside; the last half segment's
//! volume A Δ/2 joins the chamber's (as the lumped tube's whole volume
//! does). Face i, between nodes i and i + 1, carries the mass flow q_i
//! (face N: into the chamber, at P_c). The valve's flow q_0, at node 1's
//! pressure and temperature (the valve's downstream, [`valve_node`]),
//! enters node 1:
//!
//! - `ṁ_i = q_(i−1) − q_i`;
//! - without the energy equation, Eq. (3) at fixed volume with the
//!   parameters' n: `ṗ_i = n R T (q_(i−1) − q_i)/V_i`;
//! - with it, the energy equation of [`super::thermal`] at fixed volume:
//!   `ṗ_i = (k − 1)(H_(i−1) − H_i + Q̇_i)/V_i`, H_j = c_p q_j T_upwind
//!   (the temperature of the node the face's flow leaves; the valve's
//!   H_0 as [`super::valve::PortFlows::enthalpy`]), Q̇_i = h A_w,i (T_wall − T_i),
//!   A_w,i = π D_t Δ (half at node 1), T_i = p_i V_i/(m_i R);
//! - face i: `(Δ/A) q̇_i = p_i − p_(i+1) − δ(q_i)/(p_i + p_(i+1))`,
//!   δ(q) = f(Re) G² R T Δ/D_t the lumped law's drop in squared pressure
//!   over Δ ([`super::tube::TubeLaw::drop_sq`], G = |q|/A), p_(N+1) = P_c.
//!
//! The chamber receives q_N, with enthalpy c_p q_N T_N (inflow) or
//! c_p q_N T_c (outflow), and counts the last half segment's volume and
//! wall as its own. The half cells put the shut valve's pressure antinode
//! and the chamber's pressure node exactly at the tube's ends: the first
//! resonance is second-order accurate, ω_1 = (2c/Δ) sin(π/(4N)) for a
//! large chamber (−2.6 % at N = 2, −0.64 % at 4, −0.16 % at 8). (Cells
//! centred between the ends, with the chamber a full Δ past the last
//! centre, would make the line Δ/2 too long: −1/(2N), measured −11 % at
//! N = 4.)
//!
//! **Mass** is conserved exactly: the m_i and the ledgers of [`Fluxes`] are
//! integrated from the same face flows with the same RK4 weights, so
//! chamber air + Σ m_i changes by exactly the valve's flow (to rounding;
//! tested to 1e-9). **Steady flow** (q̇_i = 0, all q_i = q) gives
//! p_i² − p_(i+1)² = δ(q) at every face, summed: p_1² − P_c² =
//! f(Re) G² R T L_t/D_t, the lumped law, with the valve seeing p_1 where the
//! lumped model's node solve gives p_m (tested).
//!
//! **Which process, and why.** The segments follow the chambers' process
//! (Eq. (3) with n, or the energy equation), not a fixed isothermal or
//! isentropic one: the option then changes only the tube's spatial
//! resolution, its slow limit is the lumped tube's dead volume exactly (the
//! same capacity V_t/(n R T)), and the wave speed is the one the chosen
//! process implies, c = sqrt(n R T) (290 m/s at the default n = 1, the
//! paper's isothermal chambers), or ≈ sqrt(k R T) (343 m/s) with the energy
//! equation (a 4 mm tube's air relaxes to its wall in about 0.1 s, far
//! slower than a wave passes). At a 4 mm line's resonance (ω r²/ν ≫ 1) the
//! air is close to adiabatic: for waves at the adiabatic speed, use the
//! energy equation or `polytropic_n = kappa`.
//!
//! # Step limit
//! Linearised, the line is a ladder of N capacities V_i/c² and N
//! inertances Δ/A: its undamped modes lie below 2c/Δ (for a shut valve
//! and a large chamber, ω_k = (2c/Δ) sin((2k − 1)π/(4N)), k = 1..N, the
//! first → π c/(2 L_t): the quarter wave). Friction damps each face at a
//! rate up to λ_f (laminar 32 μ R T/(D_t² p), turbulent at most
//! (7/8) 0.3164 μ^(1/4) (R T)^(5/8) p^(−1/4) D_t^(−5/4) at isothermal
//! choking, both taken at p = P_atm), the energy equation relaxes a segment
//! to its wall at λ_th = 4 (k − 1) h T/(p D_t). A mode's eigenvalues then
//! have modulus at most max(2c/Δ, λ_f, λ_th). RK4 is stable on the left
//! half-disk of radius [`RK4_DISK`] = 2.61 (and, for lightly damped modes,
//! on the imaginary axis up to 2√2), so the plant step must satisfy
//!
//! `dt <= 2.61 / max(2c/Δ, λ_f, λ_th)`, i.e. `dt <= 1.3 Δ/c` for the waves,
//!
//! with c taken at the hottest of T, T_wall and T_supply. [`Line::check_step`]
//! refuses a longer step (the plant does not sub-step on its own: a fixed-step
//! plant that silently changed its step would change every trace and cost; the
//! error says how many segments fit, or which step the segments need). The
//! margin to the imaginary-axis limit √2 Δ/c (8 % in c, 17 % in T) covers
//! air hotter than the check's.
//!
//! # The valve end
//! Not covered by the check (it has no bound): the valve into node 1.
//! Eq. (4) and ISO 6358 both have an infinite slope ∂q/∂p at pressure
//! ratio 1, so a valve open onto the node near its source's pressure
//! (filled to supply, vented to atmosphere) is stiffer than any step: the
//! node's rate G/C (G = −∂q_v/∂p, C = V_1/c² its capacity) exceeds 2.61/dt
//! within a few per cent of the source's pressure for N = 8 at 50 µs. Fed
//! explicitly, RK4 then settles on a false equilibrium below the supply
//! pressure: ẋ = −sgn(x) sqrt|x| has RK4 fixed points at x ≈ −0.06 (K dt)²,
//! K = C_f A_v sqrt(2 P_up R T) n/V_1 (the laws near r = 1), tens of kPa at
//! the line's small V_1 (the chamber behind the lumped tube has the same
//! error with V_c ≫ V_1 in place of V_1: negligible). So the valve's flow is
//! taken at node 1's pressure relaxed over τ = dt/2 ([`valve_node`]: one
//! backward-Euler step of the node, solved as the lumped tube's node is):
//! the node then relaxes at most at 1/τ = 2/dt whatever G, the flow where
//! the node is slow is the explicit one to O(G τ/C) of the node's
//! imbalance, and where it is fast the valve delivers what the line draws
//! (the quasi-steady balance), as it should. Measured on a fill through
//! 0.3 m × 4 mm, N = 8 (`cargo test --release -p pneuctl-core --test
//! fidelity valve_node -- --nocapture`): chamber and valve-end pressures
//! within 70-450 Pa of a run at a 50-100 times shorter step, against
//! 19-148 kPa (chamber) and 48-286 kPa (valve end) with the explicit valve.

use serde::{Deserialize, Serialize};

use super::dynamics::{chambers_and_piston, valve_side, ExtState, Fluxes, ValveSide};
use super::tube::{illinois, TubeLaw, MAX_SEGMENTS};
use super::Fidelity;
use crate::error::{fmt_g, CoreError, Result};
use crate::params::Params;
use crate::plant::{Input, Wall};
use crate::rk4::{rk4, weigh, Stage};

/// Radius of the left half-disk inside RK4's stability region:
/// |1 + z + z²/2 + z³/6 + z⁴/24| <= 1 for |z| <= 2.61, Re z <= 0 (the
/// boundary comes closest, 2.616, near 123°; it crosses the imaginary axis
/// at 2√2 and the real axis at −2.785).
pub const RK4_DISK: f64 = 2.61;

/// The constants of a segmented line (module docs), the same for both tubes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Line {
    /// number of segments N
    pub n: usize,
    /// segment length Δ = L_t/N, m
    pub dx: f64,
    /// an inner node's volume V_s = π D_t²/4 Δ, m³ (half at node 1 and in the chamber)
    pub v_seg: f64,
    /// an inner node's wall area π D_t Δ, m² (half at node 1 and in the chamber)
    pub wall_seg: f64,
    /// wave speed c the step limit takes, m/s (module docs)
    pub c: f64,
    /// A/Δ, m: q̇ = (A/Δ)(pressure difference − friction drop)
    gain: f64,
    /// n R T/V_s, J/(kg m³): an inner node's ṗ per net inflow without the energy equation
    p_coef: f64,
    /// the friction law over one segment's length Δ
    law: TubeLaw,
    /// friction on
    resistance: bool,
}

impl Line {
    /// Node `i`'s share of the segment volume and wall: 1/2 at the valve (i = 0), 1 inside.
    #[inline]
    pub fn share(i: usize) -> f64 {
        if i == 0 {
            0.5
        } else {
            1.0
        }
    }

    /// The line of `f`'s tube on parameters `p`, or `None` when the tube is
    /// not segmented (or there is none).
    pub fn new(p: &Params, f: &Fidelity) -> Option<Self> {
        let tube = f.tube?;
        let n = tube.segments?;
        let dx = tube.length / n as f64;
        let seg = super::Tube { length: dx, ..tube };
        let v_seg = seg.volume();
        Some(Self {
            n,
            dx,
            v_seg,
            wall_seg: seg.wall_area(),
            c: Self::wave_speed(p, f),
            gain: seg.section() / dx,
            p_coef: p.n * p.rt / v_seg,
            law: seg.law(p.rt),
            resistance: tube.resistance,
        })
    }

    /// The wave speed of the step limit, m/s: sqrt(n R T) without the
    /// energy equation; with it sqrt(k R T_hot), T_hot the hottest of T,
    /// T_wall and T_supply.
    pub fn wave_speed(p: &Params, f: &Fidelity) -> f64 {
        match &f.heat {
            None => (p.n * p.rt).sqrt(),
            Some(h) => (p.k * p.r * p.t.max(h.t_wall).max(h.t_supply)).sqrt(),
        }
    }

    /// The rates that bound the line's eigenvalues (module docs), 1/s:
    /// `(2c/Δ, λ_f, λ_th)` (λ_f = 0 without friction, λ_th = 0 without the
    /// energy equation).
    pub fn rates(&self, p: &Params, f: &Fidelity) -> (f64, f64, f64) {
        let Some(tube) = f.tube else { return (0.0, 0.0, 0.0) };
        let wave = 2.0 * self.c / self.dx;
        let (d, mu, pr) = (tube.diameter, tube.viscosity, p.p_atm);
        let friction = if self.resistance {
            let laminar = 32.0 * mu * p.rt / (d * d * pr);
            let turbulent = 0.875 * 0.3164 * mu.powf(0.25) * p.rt.powf(0.625) * pr.powf(-0.25) * d.powf(-1.25);
            laminar.max(turbulent)
        } else {
            0.0
        };
        let thermal = f.heat.map_or(0.0, |h| 4.0 * (p.k - 1.0) * h.h * p.t.max(h.t_wall).max(h.t_supply) / (pr * d));
        (wave, friction, thermal)
    }

    /// The longest stable plant step, s: `RK4_DISK / max(2c/Δ, λ_f, λ_th)`.
    pub fn max_step(&self, p: &Params, f: &Fidelity) -> f64 {
        let (wave, friction, thermal) = self.rates(p, f);
        RK4_DISK / wave.max(friction).max(thermal)
    }

    /// Refuse a plant step `dt` (s) beyond [`Line::max_step`], naming
    /// `tube_segments`, how many segments this step allows and the step
    /// these segments need.
    pub fn check_step(&self, p: &Params, f: &Fidelity, dt: f64) -> Result<()> {
        let limit = self.max_step(p, f);
        if dt <= limit {
            return Ok(());
        }
        let (wave, friction, thermal) = self.rates(p, f);
        let why = if wave >= friction.max(thermal) {
            let fit = f.tube.map_or(0.0, |t| (RK4_DISK * t.length / (2.0 * self.c * dt)).floor());
            format!(
                "<= {fit} at dt = {} s: the waves' step limit is dt <= 1.3 L_seg/c = {} s (L_seg = tube_length/\
                 tube_segments = {} m, c = {} m/s); use fewer segments or a shorter step (more substeps)",
                fmt_g(dt),
                fmt_g(limit),
                fmt_g(self.dx),
                fmt_g(self.c)
            )
        } else {
            let what = if friction >= thermal { "wall friction" } else { "segment heat transfer" };
            format!(
                "a line whose {what} allows this step: dt = {} s exceeds 2.61/rate = {} s (the rate does not \
                 depend on the segments: widen the tube or shorten the step)",
                fmt_g(dt),
                fmt_g(limit)
            )
        };
        Err(CoreError::arg("tube_segments", self.n as f64, why))
    }
}

/// The changing state of both segmented lines: index 0 is the tube of
/// chamber a, 1 that of chamber b; entries past N are zero. 1.5 kB, `Copy`,
/// fixed size (no allocation in a step).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LineState {
    /// segment pressures p_i, Pa absolute (segment 0 at the valve)
    pub p: [[f64; MAX_SEGMENTS]; 2],
    /// segment air masses m_i, kg
    pub m: [[f64; MAX_SEGMENTS]; 2],
    /// face mass flows q_i, kg/s, from segment i toward segment i + 1 (the
    /// last face's: into the chamber)
    pub q: [[f64; MAX_SEGMENTS]; 2],
}

impl LineState {
    /// All zero (a derivative's start).
    pub const ZERO: Self =
        Self { p: [[0.0; MAX_SEGMENTS]; 2], m: [[0.0; MAX_SEGMENTS]; 2], q: [[0.0; MAX_SEGMENTS]; 2] };

    /// Both lines at rest: every segment at its chamber's pressure and
    /// temperature in `s`, no flow.
    pub fn rest(line: &Line, p: &Params, s: &ExtState) -> Self {
        let mut ls = Self::ZERO;
        for (j, (p_c, t_c)) in [(s.p_a, s.t_a), (s.p_b, s.t_b)].into_iter().enumerate() {
            for i in 0..line.n {
                ls.p[j][i] = p_c;
                ls.m[j][i] = p_c * line.v_seg * Line::share(i) / (p.r * t_c);
            }
        }
        ls
    }

    /// The air in each line, Σ m_i, kg.
    pub fn masses(&self) -> [f64; 2] {
        self.m.map(|m| m.iter().sum())
    }

    /// Every used entry finite, pressures and masses positive (the step's check).
    pub fn is_valid(&self, n: usize) -> bool {
        (0..2).all(|j| {
            (0..n).all(|i| {
                let (p, m, q) = (self.p[j][i], self.m[j][i], self.q[j][i]);
                p.is_finite() && p > 0.0 && m.is_finite() && m > 0.0 && q.is_finite()
            })
        })
    }

    /// [`LineState::check`], and, with the energy equation on (`heat`),
    /// each node's temperature T_i = p_i V_i/(m_i R) (V_i its share of
    /// `line`'s segment volume, R the gas constant of `p`) within the
    /// chambers' bounds ([`super::thermal::check_temperature`]): a restored
    /// line must not hold air at a temperature a chamber would refuse.
    /// (Without it the masses are a ledger that no rate divides by.)
    pub fn check_line(&self, line: &Line, p: &Params, heat: bool) -> Result<()> {
        self.check(line.n)?;
        if !heat {
            return Ok(());
        }
        for j in 0..2 {
            for i in 0..line.n {
                let t_i = self.p[j][i] * line.v_seg * Line::share(i) / (self.m[j][i] * p.r);
                super::thermal::check_temperature("tube line temperature", t_i)?;
            }
        }
        Ok(())
    }

    /// Check a state given from outside (a snapshot) for a line of `n`
    /// segments: pressures within (0, 1e8] Pa, masses within (0, 1e3] kg,
    /// flows within ±1e6 kg/s, every entry past `n` zero.
    pub fn check(&self, n: usize) -> Result<()> {
        for j in 0..2 {
            for i in 0..MAX_SEGMENTS {
                let (p, m, q) = (self.p[j][i], self.m[j][i], self.q[j][i]);
                if i >= n {
                    if p != 0.0 || m != 0.0 || q != 0.0 {
                        return Err(CoreError::arg("tube line state", f64::from(i as u32), "zero past tube_segments"));
                    }
                    continue;
                }
                crate::error::positive_at_most("tube line pressure", p, 1.0e8, "Pa")?;
                crate::error::positive_at_most("tube line mass", m, 1.0e3, "kg")?;
                crate::error::bounded("tube line flow", q, 1.0e6, "kg/s")?;
            }
        }
        Ok(())
    }
}

/// The lines' RK4 stages and step, entry-wise over every segment (the
/// entries past the line's segments stay 0: their rates are 0).
#[allow(clippy::inline_always)]
impl Stage<LineState> for LineState {
    /// `self + d h` (`d` a derivative, `h` a time, s).
    #[inline(always)]
    fn stage(&self, d: &Self, h: f64) -> Self {
        let mut out = *self;
        for j in 0..2 {
            for i in 0..MAX_SEGMENTS {
                out.p[j][i] += d.p[j][i] * h;
                out.m[j][i] += d.m[j][i] * h;
                out.q[j][i] += d.q[j][i] * h;
            }
        }
        out
    }

    #[inline(always)]
    fn step(&self, k: [&Self; 4], w: f64) -> Self {
        let [l1, l2, l3, l4] = k;
        let mut out = *self;
        for j in 0..2 {
            for i in 0..MAX_SEGMENTS {
                out.p[j][i] += weigh(l1.p[j][i], l2.p[j][i], l3.p[j][i], l4.p[j][i], w);
                out.m[j][i] += weigh(l1.m[j][i], l2.m[j][i], l3.m[j][i], l4.m[j][i], w);
                out.q[j][i] += weigh(l1.q[j][i], l2.q[j][i], l3.q[j][i], l4.q[j][i], w);
            }
        }
        out
    }
}

/// The valve's horizon τ over the step dt ([`valve_node`]): τ = dt/2, so that
/// the valve's effective slope seen by RK4 is at most 2/dt (inside its
/// real stability interval, 2.785/dt, with a margin for the coupling to
/// the line).
pub const VALVE_NODE_TAU: f64 = 0.5;

/// The valve's flow into a line's first segment, at pressure `p_1` (Pa),
/// temperature `t_1` (K), whose first face carries `q_1` (kg/s) onward:
/// the valve of signed area `a` (m²) evaluated at the segment's pressure
/// relaxed over a horizon `tau` (s), p⁺, the root of
///
/// `q_v(p⁺) = q_1 + C (p⁺ − p_1)/τ`,
///
/// C (kg/Pa) the segment's capacity (V_s/(n R T), or V_s/(k R T_1) with the
/// energy equation): one backward-Euler step of the valve-segment node
/// C ṗ = q_v(p) − q_1 (module docs: the node is stiff near pressure ratio 1).
/// Its slope seen from p_1 is G C/(C + G τ) <= C/τ (G = −∂q_v/∂p), so
/// the node relaxes at most at 1/τ whatever G; where G τ/C ≪ 1 the flow is
/// the explicit one to O(G τ/C) of the node's imbalance, and as τ → 0 it
/// is q_v(p_1) (`tau = 0`: explicit, no solve). q_v decreases in p, so the
/// root lies between p_1 and p_1 + τ (q_v(p_1) − q_1)/C (the lower end
/// kept at or above p_1/2), found by [`illinois`] to 1e-13 of the flows.
/// Returns the valve's flow and enthalpy flow at p⁺.
#[inline]
#[allow(clippy::too_many_arguments)]
pub(crate) fn valve_node(
    p: &Params,
    f: &Fidelity,
    t_s: f64,
    p_1: f64,
    t_1: f64,
    a: f64,
    q_1: f64,
    capacity: f64,
    tau: f64,
) -> ValveSide {
    let at = |pm: f64| valve_side(p, f, t_s, pm, t_1, a);
    let here = at(p_1);
    let h0 = here.net - q_1;
    let (a_s, a_e) = f.valve.openings(p, a);
    if tau <= 0.0 || h0 == 0.0 || (a_s <= 0.0 && a_e <= 0.0) {
        return here;
    }
    let kappa = capacity / tau;
    let h = |pm: f64| at(pm).net - q_1 - kappa * (pm - p_1);
    let far = p_1 + h0 / kappa;
    let (bracket, values) = if h0 > 0.0 {
        ([p_1, far], [h0, h(far)])
    } else {
        let lo = far.max(0.5 * p_1);
        ([lo, p_1], [h(lo), h0])
    };
    let f_tol = 1e-13 * here.net.abs().max(q_1.abs());
    at(illinois(h, bracket, values, f_tol, 1e-14 * p_1))
}

/// Right-hand side of the plant with segmented lines (module docs): the
/// rates of the extended state `s` and of the lines `ls` with `u` held at
/// time `t` (s), and the flows at that state ([`Fluxes`]: `valve` the
/// valves' flows into the lines' first segments, `mdot` the last faces'
/// flows into the chambers, `enthalpy` and `heat` the chambers'). The
/// valves' flows are [`valve_node`]'s over the horizon `tau` (s; the RK4
/// step passes [`VALVE_NODE_TAU`] dt, 0 evaluates them explicitly).
#[inline]
#[allow(clippy::too_many_arguments)]
pub fn derivative(
    p: &Params,
    f: &Fidelity,
    line: &Line,
    s: &ExtState,
    ls: &LineState,
    u: &Input,
    wall: Option<&Wall>,
    t: f64,
    tau: f64,
) -> (ExtState, LineState, Fluxes) {
    let t_s = f.heat.map_or(p.t, |h| h.t_supply);
    let cp = p.k * p.r / (p.k - 1.0);
    let n = line.n;
    let mut d = LineState::ZERO;
    let (mut valve, mut mdot, mut enthalpy) = ([0.0; 2], [0.0; 2], [0.0; 2]);
    for (j, (p_c, t_c, area)) in [(s.p_a, s.t_a, u.area_a), (s.p_b, s.t_b, u.area_b)].into_iter().enumerate() {
        let (ps, ms, qs) = (&ls.p[j], &ls.m[j], &ls.q[j]);
        let temp = |i: usize| if f.heat.is_some() { ps[i] * line.v_seg * Line::share(i) / (ms[i] * p.r) } else { p.t };
        let mut t_i = temp(0);
        let capacity = if f.heat.is_some() { 0.5 * line.v_seg / (p.k * p.r * t_i) } else { 0.5 / line.p_coef };
        let side = valve_node(p, f, t_s, ps[0], t_i, area, qs[0], capacity, tau);
        valve[j] = side.net;
        let (mut q_in, mut h_in) = (side.net, side.enthalpy);
        for i in 0..n {
            let (p_next, t_next) = if i + 1 < n { (ps[i + 1], temp(i + 1)) } else { (p_c, t_c) };
            let q = qs[i];
            let drop = if line.resistance { line.law.drop_sq(q) / (ps[i] + p_next) } else { 0.0 };
            d.q[j][i] = line.gain * (ps[i] - p_next - drop);
            d.m[j][i] = q_in - q;
            let h_out = match &f.heat {
                None => 0.0,
                Some(_) => cp * q * if q > 0.0 { t_i } else { t_next },
            };
            let share = Line::share(i);
            d.p[j][i] = match &f.heat {
                None => line.p_coef * (q_in - q) / share,
                Some(h) => {
                    let q_wall = h.h * line.wall_seg * share * (h.t_wall - t_i);
                    (p.k - 1.0) * (h_in - h_out + q_wall) / (line.v_seg * share)
                }
            };
            (q_in, h_in, t_i) = (q, h_out, t_next);
        }
        mdot[j] = q_in;
        enthalpy[j] = h_in;
    }
    let (ds, flux) = chambers_and_piston(p, f, s, u, wall, t, valve, mdot, enthalpy);
    (ds, d, flux)
}

/// One classical RK4 step of length `dt` (s) from time `t` (s) of the
/// plant with segmented lines, `u` held (the stages as
/// [`super::dynamics::rk4_step`]'s), the valves' node horizon `tau` (s;
/// the plant passes [`VALVE_NODE_TAU`] dt, 0 makes the valves explicit).
/// Returns the new states and the integrals of the [`Fluxes`] over the
/// step with the same weights.
#[inline]
#[allow(clippy::too_many_arguments)]
pub fn rk4_step(
    p: &Params,
    f: &Fidelity,
    line: &Line,
    s: &ExtState,
    ls: &LineState,
    u: &Input,
    wall: Option<&Wall>,
    t: f64,
    dt: f64,
    tau: f64,
) -> (ExtState, LineState, Fluxes) {
    let ((s1, ls1), flux) = rk4(&(*s, *ls), t, dt, |(y, l): &(ExtState, LineState), t| {
        let (d, dl, fl) = derivative(p, f, line, y, l, u, wall, t, tau);
        ((d, dl), fl)
    });
    (s1, ls1, flux)
}
