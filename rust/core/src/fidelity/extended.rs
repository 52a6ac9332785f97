//! The full-fidelity plant as a stepping object ([`FidelityPlant`]): it
//! owns what persists (clock, valve lag, tube transport lags or segmented
//! lines, mass and energy ledgers) and steps the dynamics of
//! [`super::dynamics`] (re-exported here) or of [`super::line`].
//!
//! With every option of [`Fidelity`] off, [`FidelityPlant`] equals
//! [`crate::plant::Plant`] bitwise (tested, also with a valve lag and a
//! moving wall).

use serde::{Deserialize, Serialize};

pub use super::dynamics::{
    chamber_masses, chamber_volumes, derivative, internal_energies, rk4_step, rk4_step_lagged, stiffness,
    true_stiffness, ExtState, Fluxes,
};
use super::line::{self, Line, LineState};
use super::thermal;
use super::tube::Tube;
use super::Fidelity;
use crate::error::{bounded, fmt_g, positive_at_most, CoreError, Result};
use crate::model::{check_initial_state, check_state, State};
use crate::params::Params;
use crate::plant::{check_area, Actuator, Input, Plant, Wall, T_MAX};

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
            fmt_g(dt),
            fmt_g(t),
            fmt_g(line.v_seg)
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
