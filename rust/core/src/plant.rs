//! The plant of SPEC 2: state derivative and fixed-step classical RK4 with
//! inputs held (zero-order hold) over each step.

use nalgebra::{Vector2, Vector4};

use crate::error::{finite, positive, CoreError, Result};
use crate::model::{chamber_lengths, check_initial_state, force, valve_flow, State};
use crate::params::Params;

/// Inputs held over a plant step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Input {
    /// signed valve area of chamber a A_v,a, m^2 (> 0 supply, < 0 exhaust)
    pub area_a: f64,
    /// signed valve area of chamber b A_v,b, m^2
    pub area_b: f64,
    /// external load F_ext opposing +x (gravity, an environment), N
    pub f_ext: f64,
}

impl Input {
    /// Check the areas lie in [-A_v,max, A_v,max] and the load is finite.
    pub fn check(&self, p: &Params) -> Result<()> {
        for (name, a) in [("area_a", self.area_a), ("area_b", self.area_b)] {
            if !(a.is_finite() && a.abs() <= p.a_v_max) {
                return Err(CoreError::arg(
                    name,
                    a,
                    format!("finite and within [-valve_area_max, valve_area_max] = [-{0}, {0}] m^2", p.a_v_max),
                ));
            }
        }
        finite("f_ext", self.f_ext)?;
        Ok(())
    }
}

/// A unilateral wall (environment) at `x_w`: pushes back on x > x_w.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wall {
    /// wall position x_w, m
    pub x_w: f64,
    /// wall stiffness K_env, N/m
    pub k_env: f64,
    /// wall damping B_env, N s/m
    pub b_env: f64,
    /// penetration over which the damping ramps in, m
    pub ramp: f64,
}

impl Wall {
    /// Default damping ramp depth: 10 nm, far below the 5 µm a 50 N contact
    /// presses into a 10^7 N/m wall, so the damping is fully on at any
    /// contact worth the name, yet the force is continuous at x_w.
    pub const RAMP: f64 = 1e-8;

    /// Validated wall with the default damping ramp.
    pub fn new(x_w: f64, k_env: f64, b_env: f64) -> Result<Self> {
        Ok(Self {
            x_w: finite("x_wall", x_w)?,
            k_env: positive("k_env", k_env)?,
            b_env: crate::error::non_negative("b_env", b_env)?,
            ramp: Self::RAMP,
        })
    }

    /// Wall force on the piston opposing +x, N (SPEC 5):
    /// `F_env = K_env δ + B_env v min(1, δ/ramp)` for δ = x - x_w > 0,
    /// never pulling (a wall only pushes: clipped at 0), zero out of contact.
    /// The damping ramps in over the first `ramp` of penetration so that
    /// F_env is continuous at x_w even when the piston arrives with speed.
    #[inline]
    pub fn force(&self, x: f64, v: f64) -> f64 {
        let d = x - self.x_w;
        if d > 0.0 {
            (self.k_env * d + self.b_env * v * (d / self.ramp).min(1.0)).max(0.0)
        } else {
            0.0
        }
    }
}

/// End-stop force opposing +x, N: a stiff damped contact at x = +-L/2
/// (SPEC 2, `F_stop`), one-sided (it never pulls).
// Measured: without forced inlining the RK4 stages stay calls (spills around
// the flow evaluation, ~30 % slower closed loop); see BENCHMARKS.md.
#[allow(clippy::inline_always)]
#[inline(always)]
fn stop_force(p: &Params, x: f64, v: f64) -> f64 {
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
fn resisting_force(p: &Params, x: f64, v: f64, f_ext: f64, wall: Option<&Wall>) -> f64 {
    let f_wall = match wall {
        Some(w) => w.force(x, v),
        None => 0.0,
    };
    let f_coul = if p.f_coulomb > 0.0 { p.f_coulomb * (v / p.v_coulomb).tanh() } else { 0.0 };
    p.b * v + f_coul + f_ext + f_wall + stop_force(p, x, v)
}

/// The right-hand side of SPEC 2 at one state, plain fields: the state
/// derivative and the net inflows through the valves.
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

/// SPEC 2 at state `(x, v, p_a, p_b)` (m, m/s, Pa, Pa) with `u` held:
///
/// - ẋ = v
/// - M v̇ = F - B v - F_coul - F_ext - F_wall - F_stop, F from (1)
/// - Eq. (3), polytropic: Ṗ = n R T ṁ / V - n P V̇ / V with V_a = A_a l_a,
///   V̇_a = A_a v, V_b = A_b l_b, V̇_b = -A_b v (Eqs. (9), (14)), i.e.
///   `Ṗ_a = (n R T/A_a ṁ_a - n v P_a)/l_a`, `Ṗ_b = (n R T/A_b ṁ_b + n v P_b)/l_b`
///   (one reciprocal per chamber length; n R T/A folded in [`Params`]).
// Measured: without forced inlining the RK4 stages stay calls (spills around
// the flow evaluation, ~30 % slower closed loop); see BENCHMARKS.md.
#[allow(clippy::inline_always)]
#[inline(always)]
fn rates(p: &Params, x: f64, v: f64, p_a: f64, p_b: f64, u: &Input, wall: Option<&Wall>) -> Rates {
    let mdot_a = valve_flow(p, p_a, u.area_a);
    let mdot_b = valve_flow(p, p_b, u.area_b);
    let (l_a, l_b) = chamber_lengths(p, x);
    // One reciprocal per chamber length; x is known early, so the division
    // stays off the pressures' dependency chain.
    let (ia, ib) = (1.0 / l_a, 1.0 / l_b);
    let nv = p.n * v;
    let dp_a = (p.nrt_a * mdot_a - nv * p_a) * ia;
    let dp_b = (p.nrt_b * mdot_b + nv * p_b) * ib;
    let f = force(p, &State::new(x, v, p_a, p_b));
    let dv = (f - resisting_force(p, x, v, u.f_ext, wall)) * p.inv_m;
    Rates { dx: v, dv, dp_a, dp_b, mdot_a, mdot_b }
}

/// State derivative (SPEC 2) and the net inflows `[mdot_a, mdot_b]`, kg/s.
///
/// - ẋ = v, m/s
/// - M v̇ = F - B v - F_coul - F_ext - F_wall - F_stop, F from (1), m/s^2
/// - Eq. (3), polytropic: Ṗ = n R T ṁ / V - n P V̇ / V, with
///   V_a = A_a (x_mid,a + x), V̇_a = A_a v, V_b = A_b (x_mid,b - x), V̇_b = -A_b v, Pa/s
#[inline]
pub fn derivative(p: &Params, s: &State, u: &Input, wall: Option<&Wall>) -> (Vector4<f64>, Vector2<f64>) {
    let r = rates(p, s.x, s.v, s.p_a, s.p_b, u, wall);
    (Vector4::new(r.dx, r.dv, r.dp_a, r.dp_b), Vector2::new(r.mdot_a, r.mdot_b))
}

/// One classical RK4 step of length `dt` (s) with `u` held. Returns the new
/// state and the mass that entered each chamber over the step (kg),
/// integrated with the same RK4 weights.
#[inline]
pub fn rk4_step(p: &Params, s: &State, u: &Input, wall: Option<&Wall>, dt: f64) -> (State, Vector2<f64>) {
    let (s1, dm) = rk4(p, s, u, wall, dt);
    (s1, Vector2::new(dm[0], dm[1]))
}

/// [`rk4_step`] on plain fields: y1 = y + (k1 + 2 k2 + 2 k3 + k4) dt/6 with
/// k2 at y + k1 dt/2, k3 at y + k2 dt/2, k4 at y + k3 dt.
// Measured: without forced inlining the RK4 stages stay calls (spills around
// the flow evaluation, ~30 % slower closed loop); see BENCHMARKS.md.
#[allow(clippy::inline_always)]
#[inline(always)]
fn rk4(p: &Params, s: &State, u: &Input, wall: Option<&Wall>, dt: f64) -> (State, [f64; 2]) {
    let h = 0.5 * dt;
    let k1 = rates(p, s.x, s.v, s.p_a, s.p_b, u, wall);
    let k2 = rates(p, s.x + k1.dx * h, s.v + k1.dv * h, s.p_a + k1.dp_a * h, s.p_b + k1.dp_b * h, u, wall);
    let k3 = rates(p, s.x + k2.dx * h, s.v + k2.dv * h, s.p_a + k2.dp_a * h, s.p_b + k2.dp_b * h, u, wall);
    let k4 = rates(p, s.x + k3.dx * dt, s.v + k3.dv * dt, s.p_a + k3.dp_a * dt, s.p_b + k3.dp_b * dt, u, wall);
    let w = dt / 6.0;
    let comb = |a: f64, b: f64, c: f64, d: f64| (a + (b + c) * 2.0 + d) * w;
    let s1 = State::new(
        s.x + comb(k1.dx, k2.dx, k3.dx, k4.dx),
        s.v + comb(k1.dv, k2.dv, k3.dv, k4.dv),
        s.p_a + comb(k1.dp_a, k2.dp_a, k3.dp_a, k4.dp_a),
        s.p_b + comb(k1.dp_b, k2.dp_b, k3.dp_b, k4.dp_b),
    );
    let dm = [comb(k1.mdot_a, k2.mdot_a, k3.mdot_a, k4.mdot_a), comb(k1.mdot_b, k2.mdot_b, k3.mdot_b, k4.mdot_b)];
    (s1, dm)
}

/// A simulated actuator: parameters, a clock and the state it integrates.
#[derive(Debug, Clone)]
pub struct Plant {
    params: Params,
    dt: f64,
    state: State,
    steps: u64,
    mass_in: Vector2<f64>,
    wall: Option<Wall>,
    /// valve spool lag, if any
    lag: Option<ValveLag>,
    /// actual (lagged) signed valve areas, m^2
    area: [f64; 2],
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
    fn new(tau: f64, dt: f64) -> Result<Self> {
        positive("valve_time_constant", tau)?;
        let decay = (-dt / tau).exp();
        Ok(Self { tau, decay, mean: tau / dt * (1.0 - decay) })
    }
}

impl Plant {
    /// A plant at `state` (default [`State::rest`]) integrating with step `dt` (s).
    pub fn new(params: Params, dt: f64, state: Option<State>) -> Result<Self> {
        positive("dt", dt)?;
        let state = state.unwrap_or_else(|| State::rest(&params));
        check_initial_state(&params, &state)?;
        Ok(Self { params, dt, state, steps: 0, mass_in: Vector2::zeros(), wall: None, lag: None, area: [0.0; 2] })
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

    /// Time since the last reset, s (steps x dt, no accumulated rounding).
    pub fn t(&self) -> f64 {
        self.steps as f64 * self.dt
    }

    /// Net air mass that entered chambers a and b through their valves since
    /// the last reset, kg (RK4-integrated alongside the state).
    pub fn mass_in(&self) -> Vector2<f64> {
        self.mass_in
    }

    /// Back to time 0 at `state` (default [`State::rest`]).
    pub fn reset(&mut self, state: Option<State>) -> Result<()> {
        let state = state.unwrap_or_else(|| State::rest(&self.params));
        check_initial_state(&self.params, &state)?;
        self.state = state;
        self.steps = 0;
        self.mass_in = Vector2::zeros();
        self.area = [0.0; 2];
        Ok(())
    }

    /// Advance `n >= 1` RK4 steps with `u` held. On divergence (a
    /// non-finite or non-positive pressure: dt too long for the stiffest
    /// dynamics) the plant is left at the last good state and an error names dt.
    pub fn step(&mut self, u: &Input, n: usize) -> Result<State> {
        u.check(&self.params)?;
        if n == 0 {
            return Err(CoreError::arg("n", 0.0, "an integer >= 1"));
        }
        self.step_unchecked(u, n)
    }

    /// [`Plant::step`] without checking `u` (the caller did).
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
            let held = match self.lag {
                None => {
                    area = [u.area_a, u.area_b];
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
            };
            let (s1, dm) = rk4(p, &s, &held, wall, dt);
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
            return Err(self.diverged());
        }
        Ok(self.state)
    }

    /// The error of a step that left the valid states (at the present time).
    #[cold]
    #[inline(never)]
    fn diverged(&self) -> CoreError {
        CoreError::arg(
            "dt",
            self.dt,
            format!("short enough for the plant's fastest dynamics: integration diverged at t = {} s", self.t()),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
