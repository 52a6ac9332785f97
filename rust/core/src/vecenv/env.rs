//! One environment: its generator and its episode's plant, sensors and
//! controller, stepped one agent step at a time.

use rand::{Rng, RngCore, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};

use crate::control::SlidingModeController;
use crate::error::{CoreError, Result};
use crate::model::{check_initial_state, State};
use crate::params::Params;
use crate::plant::{Input, Plant, Wall};
use crate::sensors::{SensorSpec, Sensors};

use super::buffers::{Slot, Step, StepEnd};
use super::spec::{Autoreset, EnvSpec, Kind, Target, Task};
use super::{F_SCALE, OBS_BOUND, V_SCALE};

/// Why an episode ended, bit flags of [`VecEnv::step`]'s `flags`.
pub mod flag {
    /// the piston touched an end stop (|x| >= L/2)
    pub const END_STOP: u8 = 1;
    /// the integration diverged (or the controller refused the measured state)
    pub const DIVERGED: u8 = 2;
    /// truncated at max_episode_steps
    pub const TIME_LIMIT: u8 = 4;
    /// this step reset the environment (next-step autoreset: the action was ignored)
    pub const RESET: u8 = 8;
}

/// One environment: its generator, its episode's plant, sensors and
/// controller, and where the episode is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Env {
    pub(super) rng: Xoshiro256PlusPlus,
    /// the generator was seeded (by a reset with a seed)
    pub(super) seeded: bool,
    /// an episode has started
    pub(super) started: bool,
    /// the episode ended (terminated or truncated)
    pub(super) done: bool,
    pub(super) plant: Plant,
    pub(super) sensors: Option<Sensors>,
    pub(super) ctrl: Option<SlidingModeController>,
    /// the random reference's terms [a_j, ω_j, φ_j]
    pub(super) sines: [[f64; 3]; 3],
    /// the contact force of the episode, N
    pub(super) f_c: f64,
    /// the demands (F_d N, K_d N/m)
    pub(super) demand: [f64; 2],
    /// the last measurement (x, v̂, p_a, p_b) and load cell F_env (N)
    pub(super) meas: [f64; 5],
    /// agent steps in the episode
    pub(super) steps: u64,
}

/// A uniform draw in [lo, hi].
pub(super) fn uniform(rng: &mut Xoshiro256PlusPlus, r: (f64, f64)) -> f64 {
    let u: f64 = rng.random();
    r.0 + (r.1 - r.0) * u
}

impl Env {
    pub(super) fn new(spec: &EnvSpec) -> Result<Self> {
        Ok(Self {
            rng: Xoshiro256PlusPlus::seed_from_u64(0),
            seeded: false,
            started: false,
            done: true,
            plant: Plant::new(spec.params.clone(), spec.dt_control / spec.substeps as f64, None)?,
            sensors: None,
            ctrl: None,
            sines: [[0.0; 3]; 3],
            f_c: 0.0,
            demand: [0.0; 2],
            meas: [0.0; 5],
            steps: 0,
        })
    }

    /// The reference and its rate at the plant's present time: x_d (m) and
    /// ẋ_d (m/s), or F_c (N) and 0.
    pub(super) fn reference(&self, spec: &EnvSpec) -> [f64; 2] {
        let t = self.plant.t();
        match &spec.task {
            Task::Position(Target::Given(r)) => {
                let s = r.eval(t);
                [s[0], s[1]]
            }
            Task::Position(Target::Random { .. }) => {
                let mut out = [0.0; 2];
                for [a, w, phi] in self.sines {
                    let (s, c) = (w * t + phi).sin_cos();
                    out[0] += a * s;
                    out[1] += a * w * c;
                }
                out
            }
            Task::Contact { .. } => [self.f_c, 0.0],
        }
    }

    /// Start a new episode (reseeding the generator first when `seed` is given).
    pub(super) fn reset(&mut self, spec: &EnvSpec, seed: Option<u64>) -> Result<()> {
        if let Some(s) = seed {
            self.rng = Xoshiro256PlusPlus::seed_from_u64(s);
            self.seeded = true;
        }
        if !self.seeded {
            return Err(CoreError::arg("seed", 0.0, "given at the first reset of each environment"));
        }
        let rng = &mut self.rng;
        let params = if spec.randomize.params.is_empty() {
            spec.params.clone()
        } else {
            let mut v = *spec.params.values();
            for (name, lo, hi) in &spec.randomize.params {
                v.set(name, uniform(rng, (*lo, *hi)))?;
            }
            Params::new(v)?
        };
        let tau = match spec.randomize.valve_time_constant {
            Some(r) => Some(uniform(rng, r)),
            None => spec.valve_time_constant,
        };
        let x0 = uniform(rng, spec.initial_x);
        let mut wall = None;
        match &spec.task {
            Task::Position(Target::Given(_)) => {}
            Task::Position(Target::Random { amplitude, freq }) => {
                let w: [f64; 3] = [rng.random(), rng.random(), rng.random()];
                let total = (w[0] + w[1] + w[2]).max(f64::MIN_POSITIVE);
                for (j, term) in self.sines.iter_mut().enumerate() {
                    let f = uniform(rng, *freq);
                    let phi = uniform(rng, (0.0, 2.0 * core::f64::consts::PI));
                    *term = [amplitude * w[j] / total, 2.0 * core::f64::consts::PI * f, phi];
                }
            }
            Task::Contact { x_wall, k_env, zeta_env, f_c } => {
                self.f_c = uniform(rng, *f_c);
                let k = match spec.randomize.k_env {
                    Some((lo, hi)) => (lo.ln() + (hi.ln() - lo.ln()) * rng.random::<f64>()).exp().clamp(lo, hi),
                    None => *k_env,
                };
                wall = Some(Wall::new(*x_wall, k, 2.0 * zeta_env * (k * params.m).sqrt())?);
            }
        }
        let sensor_seed = rng.next_u64();
        let mut s0 = State::rest(&params);
        s0.x = x0;
        check_initial_state(&params, &s0)?;
        self.plant = Plant::new(params, spec.dt_control / spec.substeps as f64, Some(s0))?;
        self.plant.set_wall(wall);
        self.plant.set_valve_lag(tau)?;
        self.sensors =
            spec.sensors.map(|sp| Sensors::new(SensorSpec { seed: sensor_seed, ..sp }, spec.dt_control)).transpose()?;
        match &spec.kind {
            Kind::Valves => self.ctrl = None,
            Kind::Demand(d) => {
                self.ctrl = Some(d.ctrl.clone());
                self.demand = [0.0_f64.clamp(d.force.0, d.force.1), 0.5 * (d.stiffness.0 + d.stiffness.1)];
            }
        }
        self.steps = 0;
        self.started = true;
        self.done = false;
        self.measure();
        Ok(())
    }

    /// Read the plant through the sensors into `meas`.
    pub(super) fn measure(&mut self) {
        let s = self.plant.state();
        let f_env = self.plant.wall().map_or(0.0, |w| w.force(s.x, s.v, self.plant.t()));
        let (m, f) = match self.sensors.as_mut() {
            Some(sn) => {
                let r = sn.measure(&s, f_env);
                (r.state, r.f_env)
            }
            None => (s, f_env),
        };
        self.meas = [m.x, m.v, m.p_a, m.p_b, f];
    }

    /// The observation (see [`VecEnv`]), clipped to ±[`OBS_BOUND`].
    pub(super) fn observe(&self, spec: &EnvSpec, obs: &mut [f32]) {
        let p = &spec.params;
        let h = p.half_stroke();
        let r = self.reference(spec);
        let (r0, r1) = match spec.task {
            Task::Position(_) => (r[0] / h, r[1] / V_SCALE),
            Task::Contact { .. } => (r[0] / F_SCALE, r[1] / F_SCALE),
        };
        let m = &self.meas;
        let mut o = [m[0] / h, m[1] / V_SCALE, m[2] / p.p_s, m[3] / p.p_s, m[4] / F_SCALE, r0, r1, 0.0, 0.0];
        if let Kind::Demand(d) = &spec.kind {
            let norm = |v: f64, (lo, hi): (f64, f64)| (2.0 * v - (lo + hi)) / (hi - lo);
            o[7] = norm(self.demand[0], d.force);
            o[8] = norm(self.demand[1], d.stiffness);
        }
        for (dst, v) in obs.iter_mut().zip(o) {
            // NaN cannot reach here (the plant refuses non-finite states); clamp keeps the box.
            *dst = v.clamp(-OBS_BOUND, OBS_BOUND) as f32;
        }
    }

    /// The true tracking error at the present sample: x - x_d (m) or F_env - F_c (N).
    pub(super) fn error(&self, spec: &EnvSpec) -> f64 {
        let s = self.plant.state();
        let r = self.reference(spec);
        match spec.task {
            Task::Position(_) => s.x - r[0],
            Task::Contact { .. } => self.plant.wall().map_or(0.0, |w| w.force(s.x, s.v, self.plant.t())) - r[0],
        }
    }

    /// Start an agent step with `a` (finite): the action clipped to
    /// [-1, 1] and, with the force/stiffness kind, the demands it sets.
    pub(super) fn begin(&mut self, spec: &EnvSpec, a: [f64; 2]) -> Step {
        let a = [a[0].clamp(-1.0, 1.0), a[1].clamp(-1.0, 1.0)];
        let mut rate = [0.0; 2];
        if let Kind::Demand(d) = &spec.kind {
            rate = [a[0] * d.force_rate, a[1] * d.stiffness_rate];
            if !d.rates {
                let value = |v: f64, (lo, hi): (f64, f64)| 0.5 * (lo + hi) + 0.5 * (hi - lo) * v;
                self.demand = [value(a[0], d.force), value(a[1], d.stiffness)];
            }
        }
        Step { a, rate, told: [0.0; 2], flags: 0 }
    }

    /// The input of the step's next controller sample: the valve command
    /// (the action, or the controller's on the last measurement) through
    /// the sensors' delay, m^2. None when there is no sample to take (the
    /// controller refused the measured state: the run has diverged).
    pub(super) fn command(&mut self, spec: &EnvSpec, st: &mut Step) -> Option<Input> {
        let cmd = match &spec.kind {
            Kind::Valves => [st.a[0] * spec.params.a_v_max, st.a[1] * spec.params.a_v_max],
            Kind::Demand(d) => {
                // The rate the controller is told: zero where the demand sits clipped.
                let held = |v: f64, r: f64, (lo, hi): (f64, f64)| {
                    if (v >= hi && r > 0.0) || (v <= lo && r < 0.0) {
                        0.0
                    } else {
                        r
                    }
                };
                st.told = if d.rates {
                    [held(self.demand[0], st.rate[0], d.force), held(self.demand[1], st.rate[1], d.stiffness)]
                } else {
                    [0.0, 0.0]
                };
                let m = State::new(self.meas[0], self.meas[1], self.meas[2], self.meas[3]);
                let ctrl = self.ctrl.as_mut()?;
                let Ok(cmd) = ctrl.step(&m, self.demand[0], st.told[0], self.demand[1], st.told[1]) else {
                    st.flags |= flag::DIVERGED;
                    return None;
                };
                cmd
            }
        };
        let applied = match self.sensors.as_mut() {
            Some(sn) => sn.delay_command(cmd),
            None => cmd,
        };
        Some(Input { area_a: applied[0], area_b: applied[1], f_ext: 0.0 })
    }

    /// After the plant took a sample's `substeps` (`diverged`: it left the
    /// valid states): a new measurement, the flags, the demands' rates
    /// integrated. Whether the step takes another sample (nothing went wrong).
    pub(super) fn sampled(&mut self, spec: &EnvSpec, st: &mut Step, diverged: bool) -> bool {
        self.measure();
        if diverged {
            st.flags |= flag::DIVERGED;
        }
        if self.plant.state().x.abs() >= spec.params.half_stroke() {
            st.flags |= flag::END_STOP;
        }
        if let Kind::Demand(d) = &spec.kind {
            if d.rates {
                let (t, [df, dk]) = (spec.dt_control, st.told);
                self.demand[0] = (self.demand[0] + df * t).clamp(d.force.0, d.force.1);
                self.demand[1] = (self.demand[1] + dk * t).clamp(d.stiffness.0, d.stiffness.1);
            }
        }
        st.flags == 0
    }

    /// End an agent step: its reward, whether the episode ended, and why.
    pub(super) fn end(&mut self, spec: &EnvSpec, st: Step) -> StepEnd {
        let (a, mut flags) = (st.a, st.flags);
        self.steps += 1;
        if self.plant.state().x.abs() >= spec.params.half_stroke() {
            flags |= flag::END_STOP;
        }
        let e = self.error(spec) / spec.error_scale;
        let mut reward = -(e * e) - spec.action_cost * 0.5 * (a[0] * a[0] + a[1] * a[1]);
        let terminated = flags & (flag::END_STOP | flag::DIVERGED) != 0;
        if terminated {
            reward -= spec.termination_penalty;
        }
        let truncated = !terminated && self.steps >= spec.max_episode_steps;
        if truncated {
            flags |= flag::TIME_LIMIT;
        }
        self.done = terminated || truncated;
        StepEnd { reward, terminated, truncated, flags }
    }

    /// One agent step with `a` (finite, clipped to [-1, 1]), one run alone:
    /// `control_per_step` controller samples (one with valve commands), each
    /// held over `substeps` RK4 steps, until one goes wrong; how it ended.
    pub(super) fn advance(&mut self, spec: &EnvSpec, a: [f64; 2]) -> StepEnd {
        let mut st = self.begin(spec, a);
        for _ in 0..spec.control_per_step() {
            let Some(u) = self.command(spec, &mut st) else { break };
            let diverged = self.plant.step_unchecked(&u, spec.substeps).is_err();
            if !self.sampled(spec, &mut st, diverged) {
                break;
            }
        }
        self.end(spec, st)
    }
}

impl Env {
    /// A finished environment under next-step autoreset starts its next
    /// episode instead of stepping, its slot the new first observation;
    /// whether it did.
    pub(super) fn reset_slot(&mut self, spec: &EnvSpec, mode: Autoreset, s: &mut Slot<'_>) -> Result<bool> {
        if !(self.done && mode == Autoreset::NextStep) {
            return Ok(false);
        }
        self.reset(spec, None)?;
        self.observe(spec, s.obs);
        *s.reward = 0.0;
        *s.terminated = false;
        *s.truncated = false;
        *s.flags = flag::RESET;
        Ok(true)
    }

    /// The slot of an agent step that ended as `r` (see [`Env::end`]); a
    /// finished environment under same-step autoreset starts its next
    /// episode, the last observation into `final_obs`.
    pub(super) fn finish_slot(&mut self, spec: &EnvSpec, mode: Autoreset, r: StepEnd, s: &mut Slot<'_>) -> Result<()> {
        (*s.reward, *s.terminated, *s.truncated, *s.flags) = (r.reward, r.terminated, r.truncated, r.flags);
        self.observe(spec, s.obs);
        if self.done && mode == Autoreset::SameStep {
            s.final_obs.copy_from_slice(s.obs);
            self.reset(spec, None)?;
            self.observe(spec, s.obs);
        }
        Ok(())
    }

    pub(super) fn step_slot(&mut self, spec: &EnvSpec, mode: Autoreset, a: [f64; 2], s: &mut Slot<'_>) -> Result<()> {
        if self.reset_slot(spec, mode, s)? {
            return Ok(());
        }
        let r = self.advance(spec, a);
        self.finish_slot(spec, mode, r, s)
    }
}
