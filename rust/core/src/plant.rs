//! The plant: state derivative and fixed-step classical RK4 with inputs
//! held (zero-order hold) over each step, end stops, an environment wall
//! (fixed or moving), valve spool lag, and a clock.

#[allow(unused_imports)]
use crate::prelude::*;

use crate::math;

use nalgebra::{Vector2, Vector4};
use serde::{Deserialize, Serialize};

use crate::error::{bounded, fmt_g, CoreError, Result};
use crate::model::{chamber_rates, check_initial_state, check_state, force, State};
use crate::params::Params;
use crate::rk4::{weigh, Stage};

/// Largest external load an input may carry, N (|f_ext| <= F_EXT_MAX).
pub const F_EXT_MAX: f64 = 1.0e9;
/// Most RK4 steps one call may take (`Plant::step`, one closed-loop run):
/// about 15 minutes of work at ~80 ns a step, refused before it starts.
pub const MAX_STEPS: u64 = 10_000_000_000;
/// RK4 steps between two stop checks of a long call (a few milliseconds).
pub const POLL_STEPS: usize = 1 << 15;
/// Largest |t| a clock or a time argument may take, s.
pub const T_MAX: f64 = 1.0e12;

/// Inputs held over a plant step.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Input {
    /// signed valve area of chamber a A_v,a, m^2 (> 0 supply, < 0 exhaust)
    pub area_a: f64,
    /// signed valve area of chamber b A_v,b, m^2
    pub area_b: f64,
    /// external load F_ext opposing +x (gravity, an environment), N
    pub f_ext: f64,
}

/// Check a signed valve area named `name` against ±A_v,max.
pub fn check_area(p: &Params, name: &str, a: f64) -> Result<f64> {
    if a.is_finite() && a.abs() <= p.a_v_max {
        Ok(a)
    } else {
        Err(CoreError::arg(
            name,
            a,
            format!("finite and within [-valve_area_max, valve_area_max] = [-{0}, {0}] m^2", fmt_g(p.a_v_max)),
        ))
    }
}

impl Input {
    /// Check the areas lie in [-A_v,max, A_v,max] and |f_ext| <= [`F_EXT_MAX`].
    pub fn check(&self, p: &Params) -> Result<()> {
        check_area(p, "area_a", self.area_a)?;
        check_area(p, "area_b", self.area_b)?;
        bounded("f_ext", self.f_ext, F_EXT_MAX, "N")?;
        Ok(())
    }
}

/// A unilateral wall (environment) at `x_w(t)`: pushes back on x > x_w(t).
/// Fixed, or moving as `x_w(t) = x_w + a sin(2π f t)` (a disturbance that
/// the actuator must reject).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "WallData", into = "WallData")]
pub struct Wall {
    /// wall position x_w (mean position when moving), m
    pub x_w: f64,
    /// wall stiffness K_env, N/m
    pub k_env: f64,
    /// wall damping B_env, N s/m
    pub b_env: f64,
    /// penetration over which the damping ramps in, m
    pub ramp: f64,
    /// amplitude a of the wall's sinusoidal motion, m (0: fixed wall)
    pub amplitude: f64,
    /// frequency f of the wall's motion, Hz
    pub freq: f64,
    /// 2π f, rad/s
    omega: f64,
}

/// The fields of a [`Wall`] as saved (validated again when loaded).
#[derive(Serialize, Deserialize)]
struct WallData {
    x_w: f64,
    k_env: f64,
    b_env: f64,
    amplitude: f64,
    freq: f64,
}

impl TryFrom<WallData> for Wall {
    type Error = CoreError;
    fn try_from(d: WallData) -> Result<Self> {
        Wall::new(d.x_w, d.k_env, d.b_env)?.moving(d.amplitude, d.freq)
    }
}

impl From<Wall> for WallData {
    fn from(w: Wall) -> Self {
        Self { x_w: w.x_w, k_env: w.k_env, b_env: w.b_env, amplitude: w.amplitude, freq: w.freq }
    }
}

impl Wall {
    /// Default damping ramp depth: 10 nm, far below the 5 µm a 50 N contact
    /// presses into a 10^7 N/m wall, so the damping is fully on at any
    /// contact worth the name, yet the force is continuous at x_w.
    pub const RAMP: f64 = 1e-8;
    /// Bounds: |x_w| <= 100 m, K_env in (0, 1e12] N/m, B_env in [0, 1e9] N s/m,
    /// motion amplitude in [0, 1] m and frequency in [0, 1e5] Hz.
    pub const X_MAX: f64 = 100.0;
    /// Largest wall stiffness, N/m.
    pub const K_MAX: f64 = 1.0e12;
    /// Largest wall damping, N s/m.
    pub const B_MAX: f64 = 1.0e9;

    /// Validated fixed wall with the default damping ramp.
    pub fn new(x_w: f64, k_env: f64, b_env: f64) -> Result<Self> {
        Ok(Self {
            x_w: bounded("x_wall", x_w, Self::X_MAX, "m")?,
            k_env: crate::error::positive_at_most("k_env", k_env, Self::K_MAX, "N/m")?,
            b_env: crate::error::at_most("b_env", b_env, Self::B_MAX, "N s/m")?,
            ramp: Self::RAMP,
            amplitude: 0.0,
            freq: 0.0,
            omega: 0.0,
        })
    }

    /// The same wall moving as `x_w(t) = x_w + amplitude sin(2π freq t)`
    /// (amplitude in m, freq in Hz; amplitude 0 keeps it fixed).
    pub fn moving(self, amplitude: f64, freq: f64) -> Result<Self> {
        let amplitude = crate::error::at_most("amplitude", amplitude, 1.0, "m")?;
        let freq = crate::error::at_most("freq", freq, 1.0e5, "Hz")?;
        Ok(Self { amplitude, freq, omega: 2.0 * core::f64::consts::PI * freq, ..self })
    }

    /// Wall position and velocity at time t (s): `(x_w(t), ẋ_w(t))`, m and m/s.
    #[inline]
    pub fn motion(&self, t: f64) -> (f64, f64) {
        if self.amplitude == 0.0 {
            (self.x_w, 0.0)
        } else {
            let (s, c) = math::platform::sin_cos(self.omega * t);
            (self.x_w + self.amplitude * s, self.amplitude * self.omega * c)
        }
    }

    /// Wall force on the piston opposing +x at time t, N:
    /// `F_env = K_env δ + B_env (v - ẋ_w) min(1, δ/ramp)` for
    /// δ = x - x_w(t) > 0, never pulling (a wall only pushes: clipped at 0),
    /// zero out of contact. The damping ramps in over the first `ramp` of
    /// penetration so that F_env is continuous at x_w even when the piston
    /// arrives with speed. A fixed wall gives bitwise the same force at any t.
    #[inline]
    pub fn force(&self, x: f64, v: f64, t: f64) -> f64 {
        let (x_w, v_w) = self.motion(t);
        let d = x - x_w;
        if d > 0.0 {
            (self.k_env * d + self.b_env * (v - v_w) * (d / self.ramp).min(1.0)).max(0.0)
        } else {
            0.0
        }
    }
}

/// End-stop force opposing +x, N: a stiff damped contact at x = +-L/2
/// (`F_stop` of the mechanics), one-sided (it never pulls).
// Measured: without forced inlining the RK4 stages stay calls (spills around
// the flow evaluation, ~30 % slower closed loop); see BENCHMARKS.md.
#[allow(clippy::inline_always)]
#[inline(always)]
pub(crate) fn stop_force(p: &Params, x: f64, v: f64) -> f64 {
    let h = p.half_stroke();
    if x > h {
        (p.k_stop * (x - h) + p.c_stop * v).max(0.0)
    } else if x < -h {
        (p.k_stop * (x + h) + p.c_stop * v).min(0.0)
    } else {
        0.0
    }
}

/// Everything but the valve areas that loads the piston, opposing +x, N:
/// external load, wall, end stops, viscous and smoothed Coulomb friction.
// Measured: without forced inlining the RK4 stages stay calls (spills around
// the flow evaluation, ~30 % slower closed loop); see BENCHMARKS.md.
#[allow(clippy::inline_always)]
#[inline(always)]
pub(crate) fn resisting_force(p: &Params, x: f64, v: f64, t: f64, f_ext: f64, wall: Option<&Wall>) -> f64 {
    let f_wall = match wall {
        Some(w) => w.force(x, v, t),
        None => 0.0,
    };
    let f_coul = if p.f_coulomb > 0.0 { p.f_coulomb * math::platform::tanh(v / p.v_coulomb) } else { 0.0 };
    p.b * v + f_coul + f_ext + f_wall + stop_force(p, x, v)
}

/// The right-hand side at one state, plain fields: the state derivative
/// and the net inflows through the valves.
#[derive(Debug, Clone, Copy)]
struct Rates {
    /// ẋ = v, m/s
    dx: f64,
    /// v̇, m/s^2
    dv: f64,
    /// Ṗ_a, Pa/s
    dp_a: f64,
    /// Ṗ_b, Pa/s
    dp_b: f64,
    /// net inflow into chamber a, kg/s
    mdot_a: f64,
    /// net inflow into chamber b, kg/s
    mdot_b: f64,
}

/// The plant's equations at state `(x, v, p_a, p_b)` (m, m/s, Pa, Pa) and
/// time t (s) with `u` held:
///
/// - ẋ = v
/// - M v̇ = F - B v - F_coul - F_ext - F_wall - F_stop, F from (1)
/// - Eq. (3), polytropic, for the chambers: [`chamber_rates`] (the
///   chamber-only component's equations, the same function).
// Measured: without forced inlining the RK4 stages stay calls (spills around
// the flow evaluation, ~30 % slower closed loop); see BENCHMARKS.md.
#[allow(clippy::inline_always)]
#[inline(always)]
fn rates(p: &Params, x: f64, v: f64, p_a: f64, p_b: f64, t: f64, u: &Input, wall: Option<&Wall>) -> Rates {
    let ([dp_a, dp_b], [mdot_a, mdot_b]) = chamber_rates(p, x, v, p_a, p_b, u.area_a, u.area_b);
    let f = force(p, &State::new(x, v, p_a, p_b));
    let dv = (f - resisting_force(p, x, v, t, u.f_ext, wall)) * p.inv_m;
    Rates { dx: v, dv, dp_a, dp_b, mdot_a, mdot_b }
}

/// State derivative and the net inflows `[mdot_a, mdot_b]` (kg/s) at time
/// t (s; it matters only for a moving wall), valve areas `u` as the valves
/// give them:
///
/// - ẋ = v, m/s
/// - M v̇ = F - B v - F_coul - F_ext - F_wall - F_stop, F from (1), m/s^2
/// - Eq. (3), polytropic: Ṗ = n R T ṁ / V - n P V̇ / V, with
///   V_a = A_a (x_mid,a + x), V̇_a = A_a v, V_b = A_b (x_mid,b - x), V̇_b = -A_b v, Pa/s
#[inline]
pub fn derivative(p: &Params, s: &State, u: &Input, wall: Option<&Wall>, t: f64) -> (Vector4<f64>, Vector2<f64>) {
    let r = rates(p, s.x, s.v, s.p_a, s.p_b, t, u, wall);
    (Vector4::new(r.dx, r.dv, r.dp_a, r.dp_b), Vector2::new(r.mdot_a, r.mdot_b))
}

/// The whole right-hand side with valve spool lag: the state extended by
/// the actual valve areas `area` (m^2) that lag the commanded ones `u` with
/// time constant `tau` (s), `τ dA/dt = A_cmd - A`. The flows see the actual
/// areas. Returns `(ẋ, v̇, Ṗ_a, Ṗ_b)`, `(dA_a/dt, dA_b/dt)` (m^2/s) and the
/// net inflows (kg/s). With `tau = None` the areas are the commands
/// (ideal valves) and their rates are zero.
///
/// The plant integrates the lag exactly over each step (see [`ValveLag`]),
/// not with RK4 on this extended system: the two agree to the order of the
/// step (tested).
pub fn derivative_full(
    p: &Params,
    s: &State,
    u: &Input,
    wall: Option<&Wall>,
    t: f64,
    tau: Option<f64>,
    area: [f64; 2],
) -> (Vector4<f64>, Vector2<f64>, Vector2<f64>) {
    match tau {
        None => {
            let (d, m) = derivative(p, s, u, wall, t);
            (d, Vector2::zeros(), m)
        }
        Some(tau) => {
            let actual = Input { area_a: area[0], area_b: area[1], f_ext: u.f_ext };
            let (d, m) = derivative(p, s, &actual, wall, t);
            let da = Vector2::new((u.area_a - area[0]) / tau, (u.area_b - area[1]) / tau);
            (d, da, m)
        }
    }
}

/// One classical RK4 step of length `dt` (s) from time t with `u` held.
/// Returns the new state and the mass that entered each chamber over the
/// step (kg), integrated with the same RK4 weights.
#[inline]
pub fn rk4_step(p: &Params, s: &State, u: &Input, wall: Option<&Wall>, t: f64, dt: f64) -> (State, Vector2<f64>) {
    let (s1, dm) = rk4(p, s, u, wall, t, dt);
    (s1, Vector2::new(dm[0], dm[1]))
}

/// [`rk4_step`] on plain fields: [`crate::rk4::rk4`] of [`rates`] with the
/// valve mass flows integrated alongside.
// Measured: without forced inlining the RK4 stages stay calls (spills around
// the flow evaluation, ~30 % slower closed loop); see BENCHMARKS.md.
#[allow(clippy::inline_always)]
#[inline(always)]
fn rk4(p: &Params, s: &State, u: &Input, wall: Option<&Wall>, t: f64, dt: f64) -> (State, [f64; 2]) {
    crate::rk4::rk4(s, t, dt, |y: &State, t| {
        let r = rates(p, y.x, y.v, y.p_a, y.p_b, t, u, wall);
        let mdot = [r.mdot_a, r.mdot_b];
        (r, mdot)
    })
}

#[allow(clippy::inline_always)]
impl Stage<Rates> for State {
    #[inline(always)]
    fn stage(&self, d: &Rates, h: f64) -> Self {
        Self::new(self.x + d.dx * h, self.v + d.dv * h, self.p_a + d.dp_a * h, self.p_b + d.dp_b * h)
    }

    #[inline(always)]
    fn step(&self, k: [&Rates; 4], w: f64) -> Self {
        let [k1, k2, k3, k4] = k;
        Self::new(
            self.x + weigh(k1.dx, k2.dx, k3.dx, k4.dx, w),
            self.v + weigh(k1.dv, k2.dv, k3.dv, k4.dv, w),
            self.p_a + weigh(k1.dp_a, k2.dp_a, k3.dp_a, k4.dp_a, w),
            self.p_b + weigh(k1.dp_b, k2.dp_b, k3.dp_b, k4.dp_b, w),
        )
    }
}

/// Everything about a [`Plant`] that changes as it runs (its parameters,
/// step, wall and valve lag are configuration): what a stateless wrapper
/// gets and sets to step the plant from any point.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FullState {
    /// the continuous state (x m, v m/s, p_a Pa, p_b Pa)
    pub state: State,
    /// actual signed valve areas (A_v,a, A_v,b), m^2: the lag's state
    /// (equal to the last command with ideal valves)
    pub valve_area: [f64; 2],
    /// net air mass that entered chambers a and b since the clock's start, kg
    pub mass_in: [f64; 2],
    /// the clock, s
    pub t: f64,
}

/// A [`Plant`]'s changing state as the lane kernel reads it.
#[cfg_attr(not(feature = "std"), allow(dead_code))] // for the lanes (std)
#[derive(Debug, Clone, Copy)]
pub(crate) struct LaneView {
    pub state: State,
    /// actual signed valve areas, m^2
    pub area: [f64; 2],
    /// net air mass let into chambers a and b, kg
    pub mass_in: [f64; 2],
    /// the clock at the last reset, s
    pub t0: f64,
    /// plant steps since then
    pub steps: u64,
}

/// A simulated actuator: parameters, a clock and the state it integrates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "PlantData", into = "PlantData")]
pub struct Plant {
    params: Params,
    dt: f64,
    state: State,
    /// the clock at the last reset or set_full_state, s
    t0: f64,
    /// steps since then
    steps: u64,
    mass_in: Vector2<f64>,
    wall: Option<Wall>,
    /// valve spool lag, if any
    lag: Option<ValveLag>,
    /// actual (lagged) signed valve areas, m^2
    area: [f64; 2],
}

/// A [`Plant`] as saved: configuration and full state (validated again when loaded).
#[derive(Serialize, Deserialize)]
struct PlantData {
    params: Params,
    dt: f64,
    wall: Option<Wall>,
    valve_tau: Option<f64>,
    full: FullState,
    steps: u64,
}

impl TryFrom<PlantData> for Plant {
    type Error = CoreError;
    fn try_from(d: PlantData) -> Result<Self> {
        let mut plant = Plant::new(d.params, d.dt, None)?;
        plant.set_wall(d.wall);
        plant.set_valve_lag(d.valve_tau)?;
        let mut full = d.full;
        // The clock is t0 + steps dt: restore both, so it continues bitwise.
        full.t = 0.0;
        plant.set_full_state(&full)?;
        plant.t0 = crate::error::bounded("t", d.full.t, T_MAX, "s")?;
        // The step count stays one a f64 counts exactly and the clock within
        // T_MAX (so that adding steps to it never overflows).
        if d.steps > 1 << 53 || !(plant.t0 + d.steps as f64 * plant.dt).abs().le(&T_MAX) {
            return Err(CoreError::BadSnapshot { what: "Plant", why: "its clock is beyond t_max".into() });
        }
        plant.steps = d.steps;
        Ok(plant)
    }
}

impl From<Plant> for PlantData {
    fn from(p: Plant) -> Self {
        let mut full = p.full_state();
        full.t = p.t0;
        Self { dt: p.dt, wall: p.wall, valve_tau: p.valve_lag(), full, steps: p.steps, params: p.params }
    }
}

/// First-order lag between commanded and actual valve area,
/// `τ dA/dt = A_cmd - A`, solved exactly over each plant step: the step
/// integrates with the mean area over the step,
/// `Ā = A_cmd + (A_0 - A_cmd) (τ/dt)(1 - e^(-dt/τ))`, and ends at
/// `A_1 = A_cmd + (A_0 - A_cmd) e^(-dt/τ)`.
///
/// FESTO MPYE-class proportional valves (the paper's MPYE-5-M5) are quoted
/// by the maker with a critical (-3 dB) frequency on the order of 100 Hz
/// (the series spans roughly 65-125 Hz, the M5 size being among the
/// fastest; figures recalled from FESTO's MPYE datasheet, not re-checked
/// here). 100 Hz is τ = 1/(2π·100 Hz) ≈ 1.6 ms, the study's default.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValveLag {
    /// time constant τ, s
    pub tau: f64,
    /// e^(-dt/τ)
    decay: f64,
    /// (τ/dt)(1 - e^(-dt/τ))
    mean: f64,
}

impl ValveLag {
    /// Smallest valve time constant, s: a spool lag of 1 us is immaterial
    /// at any step a plant takes (MPYE-class valves lag ~1.6 ms), and the
    /// lag's rate (A_cmd - A)/τ divides by it (a subnormal τ made it inf).
    pub const TAU_MIN: f64 = 1.0e-6;
    /// Largest valve time constant, s.
    pub const TAU_MAX: f64 = 1.0e3;

    /// `Ok(tau)` when the valve time constant `tau` (s) is within
    /// [[`Self::TAU_MIN`], [`Self::TAU_MAX`]].
    pub fn check_tau(tau: f64) -> Result<f64> {
        crate::error::within("valve_time_constant", tau, Self::TAU_MIN, Self::TAU_MAX, "s")
    }

    pub(crate) fn new(tau: f64, dt: f64) -> Result<Self> {
        Self::check_tau(tau)?;
        let decay = math::platform::exp(-dt / tau);
        Ok(Self { tau, decay, mean: tau / dt * (1.0 - decay) })
    }

    /// `(e^(-dt/τ), (τ/dt)(1 - e^(-dt/τ)))`, as a step uses them.
    #[cfg_attr(not(feature = "std"), allow(dead_code))] // for the lanes (std)
    pub(crate) fn factors(&self) -> (f64, f64) {
        (self.decay, self.mean)
    }
}

/// The input a step integrates with, from the command `u` and the actual
/// areas `area` (updated to the step's end): the command itself with ideal
/// valves, the lag's mean area over the step with a lag ([`ValveLag`]).
// Measured: without forced inlining the RK4 stages stay calls (spills around
// the flow evaluation, ~30 % slower closed loop); see BENCHMARKS.md.
#[allow(clippy::inline_always)]
#[inline(always)]
pub(crate) fn hold(lag: Option<&ValveLag>, u: &Input, area: &mut [f64; 2]) -> Input {
    match lag {
        None => {
            *area = [u.area_a, u.area_b];
            *u
        }
        Some(lag) => {
            let cmd = [u.area_a, u.area_b];
            let mean = |j: usize| cmd[j] + (area[j] - cmd[j]) * lag.mean;
            let held = Input { area_a: mean(0), area_b: mean(1), f_ext: u.f_ext };
            for (a, c) in area.iter_mut().zip(cmd) {
                *a = c + (*a - c) * lag.decay;
            }
            held
        }
    }
}

/// The error of a step that left the valid states at time `t` (s): blames
/// the load `f_ext` (N) when it exceeds what the end stops can hold within
/// the dead length, else the step `dt` (s).
#[cold]
#[inline(never)]
pub(crate) fn divergence(p: &Params, dt: f64, t: f64, f_ext: f64) -> CoreError {
    let holdable = p.k_stop * p.l_dead + p.p_s * p.a_a.max(p.a_b);
    if f_ext.abs() > holdable {
        return CoreError::arg(
            "f_ext",
            f_ext,
            format!(
                "within what the end stops can hold, |f_ext| < stop_stiffness dead_length + p_supply area = {} N \
                 (the piston was pushed out of the cylinder at t = {} s)",
                fmt_g(holdable),
                fmt_g(t)
            ),
        );
    }
    CoreError::arg(
        "dt",
        dt,
        format!("short enough for the plant's fastest dynamics: integration diverged at t = {} s", fmt_g(t)),
    )
}

impl Plant {
    /// Smallest plant step, s: 1 ns resolves every time scale of the model
    /// (a valve lag of at least 1 us, end stops of at most 1e12 N/m on at
    /// least 1 mg); below it the valve lag's factor (τ/dt)(1 - e^(-dt/τ))
    /// loses every digit (a subnormal dt made it NaN).
    pub const DT_MIN: f64 = 1.0e-9;
    /// Largest plant step, s.
    pub const DT_MAX: f64 = 1.0;

    /// A plant at `state` (default [`State::rest`]) integrating with step
    /// `dt` (s, within [[`Self::DT_MIN`], [`Self::DT_MAX`]]).
    pub fn new(params: Params, dt: f64, state: Option<State>) -> Result<Self> {
        crate::error::within("dt", dt, Self::DT_MIN, Self::DT_MAX, "s")?;
        let state = state.unwrap_or_else(|| State::rest(&params));
        check_initial_state(&params, &state)?;
        Ok(Self {
            params,
            dt,
            state,
            t0: 0.0,
            steps: 0,
            mass_in: Vector2::zeros(),
            wall: None,
            lag: None,
            area: [0.0; 2],
        })
    }

    /// Put a wall in the plant's way (or remove it with `None`).
    pub fn set_wall(&mut self, wall: Option<Wall>) {
        self.wall = wall;
    }

    /// Give the valves a first-order spool lag of time constant `tau` (s),
    /// or make them ideal again with `None`.
    pub fn set_valve_lag(&mut self, tau: Option<f64>) -> Result<()> {
        self.lag = tau.map(|t| ValveLag::new(t, self.dt)).transpose()?;
        Ok(())
    }

    /// Valve time constant τ, s (`None`: ideal valves).
    pub fn valve_lag(&self) -> Option<f64> {
        self.lag.map(|l| l.tau)
    }

    /// The actual signed valve areas `[A_v,a, A_v,b]` after the last step, m^2
    /// (equal to the last command with ideal valves).
    pub fn valve_area(&self) -> [f64; 2] {
        self.area
    }

    /// The wall, if any.
    pub fn wall(&self) -> Option<&Wall> {
        self.wall.as_ref()
    }

    /// Parameters the plant integrates.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// Step length, s.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Present state.
    pub fn state(&self) -> State {
        self.state
    }

    /// The clock, s: t0 + steps x dt since the last reset (t0 = 0) or
    /// [`Plant::set_full_state`] (t0 its t); no accumulated rounding.
    pub fn t(&self) -> f64 {
        self.t0 + self.steps as f64 * self.dt
    }

    /// Net air mass that entered chambers a and b through their valves since
    /// the last reset, kg (RK4-integrated alongside the state).
    pub fn mass_in(&self) -> Vector2<f64> {
        self.mass_in
    }

    /// Everything that changes as the plant runs: state, actual valve
    /// areas, air mass let in, clock.
    pub fn full_state(&self) -> FullState {
        FullState { state: self.state, valve_area: self.area, mass_in: [self.mass_in[0], self.mass_in[1]], t: self.t() }
    }

    /// Continue from `full` (as [`Plant::full_state`] gave it, possibly from
    /// another plant). The state must be inside the cylinder (it may be
    /// past ±L/2 by an end stop's compression) and plausible, the areas
    /// within ±A_v,max, the masses finite, |t| <= [`T_MAX`].
    pub fn set_full_state(&mut self, full: &FullState) -> Result<()> {
        check_state(&self.params, &full.state)?;
        check_area(&self.params, "valve_area_a", full.valve_area[0])?;
        check_area(&self.params, "valve_area_b", full.valve_area[1])?;
        // A chamber holds at most p V / (R T): far below a kilogram here.
        bounded("mass_in_a", full.mass_in[0], 1.0e6, "kg")?;
        bounded("mass_in_b", full.mass_in[1], 1.0e6, "kg")?;
        let t = bounded("t", full.t, T_MAX, "s")?;
        self.state = full.state;
        self.area = full.valve_area;
        self.mass_in = Vector2::new(full.mass_in[0], full.mass_in[1]);
        self.t0 = t;
        self.steps = 0;
        Ok(())
    }

    /// What the lane kernel (`lanes::plant`) starts a period from.
    #[cfg_attr(not(feature = "std"), allow(dead_code))] // for the lanes (std)
    pub(crate) fn lane_view(&self) -> LaneView {
        LaneView {
            state: self.state,
            area: self.area,
            mass_in: [self.mass_in[0], self.mass_in[1]],
            t0: self.t0,
            steps: self.steps,
        }
    }

    /// The valve lag, if any.
    #[cfg_attr(not(feature = "std"), allow(dead_code))] // for the lanes (std)
    pub(crate) fn lag(&self) -> Option<&ValveLag> {
        self.lag.as_ref()
    }

    /// Where `n` RK4 steps from [`Plant::lane_view`] took the plant, as the
    /// lane kernel computed them (bitwise [`Plant::step_unchecked`]'s).
    #[cfg_attr(not(feature = "std"), allow(dead_code))] // for the lanes (std)
    pub(crate) fn set_stepped(&mut self, state: State, area: [f64; 2], mass_in: [f64; 2], n: u64) {
        self.state = state;
        self.area = area;
        self.mass_in = Vector2::new(mass_in[0], mass_in[1]);
        self.steps += n;
    }

    /// Back to time 0 at `state` (default [`State::rest`]), valves closed,
    /// no air let in. (To keep the valve areas, set the full state.)
    pub fn reset(&mut self, state: Option<State>) -> Result<()> {
        let state = state.unwrap_or_else(|| State::rest(&self.params));
        check_initial_state(&self.params, &state)?;
        self.state = state;
        self.t0 = 0.0;
        self.steps = 0;
        self.mass_in = Vector2::zeros();
        self.area = [0.0; 2];
        Ok(())
    }

    /// Check a step count: 1 ..= [`MAX_STEPS`].
    pub fn check_steps(n: u64) -> Result<usize> {
        if n == 0 || n > MAX_STEPS {
            return Err(CoreError::arg("n", n as f64, format!("an integer within [1, {}]", fmt_g(MAX_STEPS as f64))));
        }
        usize::try_from(n).map_err(|_| CoreError::arg("n", n as f64, "a count this machine can address"))
    }

    /// Advance `n >= 1` RK4 steps with `u` held. On divergence (a
    /// non-finite or non-positive pressure, or the piston out of the
    /// cylinder) the plant is left at the last good state and an error
    /// names what most likely caused it (dt, or a load the stops cannot hold).
    pub fn step(&mut self, u: &Input, n: usize) -> Result<State> {
        u.check(&self.params)?;
        Self::check_steps(n as u64)?;
        self.step_unchecked(u, n)
    }

    /// [`Plant::step`] in slices of [`POLL_STEPS`], asking `poll` between
    /// slices whether to go on; when it says no, the plant stops at the end
    /// of the slice (a consistent state) with [`CoreError::Interrupted`].
    pub fn step_polled(&mut self, u: &Input, n: usize, poll: &mut dyn FnMut() -> bool) -> Result<State> {
        u.check(&self.params)?;
        Self::check_steps(n as u64)?;
        in_slices(n, POLL_STEPS, poll, |k| self.step_unchecked(u, k).map(drop))?;
        Ok(self.state)
    }

    /// [`Plant::step`] without checking `u` and `n` (the caller did).
    pub fn step_unchecked(&mut self, u: &Input, n: usize) -> Result<State> {
        let p = &self.params;
        let wall = self.wall.as_ref();
        let dt = self.dt;
        // The loop works on locals; the plant is written back once (also on error).
        let mut s = self.state;
        let mut mass = [self.mass_in[0], self.mass_in[1]];
        let mut steps = self.steps;
        let mut area = self.area;
        let mut diverged = false;
        for _ in 0..n {
            let held = hold(self.lag.as_ref(), u, &mut area);
            let t = self.t0 + steps as f64 * dt;
            let (s1, dm) = rk4(p, &s, &held, wall, t, dt);
            let inside = s1.x > -p.x_mid_a && s1.x < p.x_mid_b;
            if !(s1.is_finite() && s1.p_a > 0.0 && s1.p_b > 0.0 && inside) {
                diverged = true;
                break;
            }
            s = s1;
            mass[0] += dm[0];
            mass[1] += dm[1];
            steps += 1;
        }
        self.state = s;
        self.mass_in = Vector2::new(mass[0], mass[1]);
        self.steps = steps;
        self.area = area;
        if diverged {
            return Err(self.diverged(u.f_ext));
        }
        Ok(self.state)
    }

    /// The error of a step that left the valid states (at the present time):
    /// [`divergence`].
    #[cold]
    #[inline(never)]
    fn diverged(&self, f_ext: f64) -> CoreError {
        divergence(&self.params, self.dt, self.t(), f_ext)
    }
}

/// What the closed loop ([`crate::sim`]) drives: a stepping object with a
/// clock, implemented by [`Plant`] and by the full-fidelity plant
/// [`crate::fidelity::FidelityPlant`]. The loop is generic over it, so each
/// gets machine code of its own (static dispatch: the default plant's loop
/// is compiled as if the trait were not there, and costs what it did).
pub trait Actuator {
    /// Whether the trace records [`Actuator::extras`] (false: the default
    /// plant, whose extras are constants or already in the trace).
    const EXTENDED: bool;
    /// Steps between two stop checks of a long run: a few milliseconds of
    /// this plant's work.
    const POLL_STEPS: usize;
    /// The state the controller measures `(x, v, P_a, P_b)`.
    fn state(&self) -> State;
    /// The clock, s.
    fn t(&self) -> f64;
    /// Advance `n >= 1` steps with `u` held (`u` and `n` already checked).
    fn step_unchecked(&mut self, u: &Input, n: usize) -> Result<State>;
    /// `[T_a K, T_b K, z m, K_true N/m]`: chamber temperatures, LuGre
    /// bristle deflection, and the true plant's instantaneous stiffness -∂F/∂x.
    fn extras(&self) -> [f64; 4];
}

impl Actuator for Plant {
    const EXTENDED: bool = false;
    const POLL_STEPS: usize = POLL_STEPS;
    #[inline]
    fn state(&self) -> State {
        self.state
    }
    #[inline]
    fn t(&self) -> f64 {
        Plant::t(self)
    }
    #[inline]
    fn step_unchecked(&mut self, u: &Input, n: usize) -> Result<State> {
        Plant::step_unchecked(self, u, n)
    }
    /// Temperatures T (isothermal or polytropic chambers), z = 0, and
    /// Eq. (18) with the plant's n: at fixed masses P V^n is constant, so
    /// -∂F/∂x is exactly (18) here.
    fn extras(&self) -> [f64; 4] {
        let p = &self.params;
        [p.t, p.t, 0.0, crate::model::stiffness(p, &self.state)]
    }
}

/// `n` steps as `step(k)` calls of at most `slice` steps each, asking
/// `poll` between slices whether to go on: when it says no, the work stops
/// at the end of a slice (a consistent state) with
/// [`CoreError::Interrupted`]. The stepping of [`Plant::step_polled`] and
/// of the full plant's.
pub(crate) fn in_slices(
    n: usize,
    slice: usize,
    poll: &mut dyn FnMut() -> bool,
    mut step: impl FnMut(usize) -> Result<()>,
) -> Result<()> {
    let mut left = n;
    while left > 0 {
        let k = left.min(slice);
        step(k)?;
        left -= k;
        if left > 0 && !poll() {
            return Err(CoreError::Interrupted);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_saved_clock_beyond_t_max_is_refused() {
        let p = Plant::new(Params::default(), 1e-4, None).unwrap();
        let saved = |steps: u64| {
            let mut d = PlantData::from(p.clone());
            d.steps = steps;
            Plant::try_from(d)
        };
        assert_eq!(saved(1000).unwrap().t().to_bits(), (1000.0 * 1e-4_f64).to_bits());
        // 2^53 steps of 0.1 ms are ~9e11 s (< T_MAX): kept; more steps than a f64 counts, or past T_MAX: refused
        assert!(saved(1 << 53).is_ok());
        assert!(saved((1 << 53) + 1).is_err());
        assert!(saved(u64::MAX).is_err());
        let mut d = PlantData::from(p.clone());
        d.full.t = 0.999e12;
        d.steps = 1 << 52;
        assert!(Plant::try_from(d).is_err(), "t0 + steps dt > T_MAX");
    }

    fn run(dt: f64, t_end: f64) -> State {
        let p = Params::default();
        let s0 = State::new(0.0, 0.0, 3.0e5, 3.0e5);
        let mut plant = Plant::new(p, dt, Some(s0)).unwrap();
        let u = Input { area_a: 5e-7, area_b: -1.5e-6, f_ext: 0.0 };
        plant.step(&u, (t_end / dt).round() as usize).unwrap()
    }

    #[test]
    fn rk4_is_fourth_order() {
        // Smooth stretch: both valves choked, piston far from the stops.
        let t_end = 0.02;
        let reference = run(1e-6, t_end);
        let err = |dt: f64| {
            let s = run(dt, t_end);
            ((s.x - reference.x) / 1e-3).abs()
                + ((s.p_a - reference.p_a) / 1e5).abs()
                + ((s.p_b - reference.p_b) / 1e5).abs()
                + ((s.v - reference.v) / 1e-2).abs()
        };
        let (e1, e2) = (err(2e-3), err(1e-3));
        let ratio = e1 / e2;
        assert!((13.0..19.0).contains(&ratio), "error ratio {ratio} ({e1} / {e2})");
    }

    #[test]
    fn closed_valves_conserve_air_mass_and_stop_at_stroke() {
        let p = Params::default();
        let mut plant = Plant::new(p.clone(), 1e-4, None).unwrap();
        // Fill a, vent b: the piston runs to +L/2 and rests on the stop.
        let u = Input { area_a: p.a_v_max, area_b: -p.a_v_max, f_ext: 0.0 };
        let s = plant.step(&u, 20_000).unwrap();
        assert!(s.x > p.half_stroke() - 1e-4 && s.x < p.half_stroke() + 1e-3, "{s:?}");
        assert!(s.v.abs() < 1e-3);
        assert!((s.p_a - p.p_s).abs() < 1.0e3 && (s.p_b - p.p_atm).abs() < 1.0e3, "{s:?}");
    }

    #[test]
    fn bad_inputs_are_errors() {
        let p = Params::default();
        assert!(Plant::new(p.clone(), 0.0, None).is_err());
        assert!(Plant::new(p.clone(), 1e-4, Some(State::new(0.06, 0.0, 2e5, 2e5))).is_err());
        let mut plant = Plant::new(p.clone(), 1e-4, None).unwrap();
        assert!(plant.step(&Input { area_a: 1.0, ..Input::default() }, 1).is_err());
        assert!(plant.step(&Input { area_b: f64::NAN, ..Input::default() }, 1).is_err());
        assert!(plant.step(&Input::default(), 0).is_err());
        // A step far too long diverges: an error, and the state stays good.
        let mut coarse = Plant::new(p.clone(), 0.05, None).unwrap();
        let u = Input { area_a: -p.a_v_max, area_b: p.a_v_max, f_ext: 0.0 };
        assert!(coarse.step(&u, 50).is_err());
        assert!(coarse.state().is_finite());
    }
}
