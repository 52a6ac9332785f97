//! Many episodes stepped in one call: the core of `pneuctl.gym`'s
//! environments (the single ones are a batch of one).
//!
//! Each environment is an episode of the plant ([`Plant`]: RK4, the wall,
//! the valve lag) sampled at the control period `dt_control` through
//! optional [`Sensors`], with a task that sets the reference and the reward:
//!
//! - **position tracking**: follow x_d(t), a given [`Reference`] (the
//!   Fig. 4 sine by default) or a random smooth one drawn per episode,
//!   `x_d(t) = Σ_j a_j sin(2π f_j t + φ_j)` (three terms, Σ a_j = amplitude);
//!   reward `-((x - x_d)/e_s)² - c ‖a‖²/2`;
//! - **contact-force regulation**: press on a wall at x_w of stiffness
//!   K_env and damping `B_env = 2 ζ_env sqrt(K_env M)` with the force F_c;
//!   reward `-((F_env - F_c)/e_s)² - c ‖a‖²/2`.
//!
//! The agent commands either the two signed valve areas (normalised,
//! `A_v = a A_v,max`, a in [-1, 1]², held over `substeps` RK4 steps), or
//! the demands (F_d, K_d) (or their rates) of the sliding-mode controller
//! of Eqs. (30)-(32), which runs inside at `dt_control` for
//! `control_per_step` samples per agent step.
//!
//! An episode ends (terminated) when the piston touches an end stop
//! (|x| >= L/2) or the integration diverges, and is truncated after
//! `max_episode_steps` agent steps. Each environment owns a seeded
//! xoshiro256++ generator from which every episode draws its parameters
//! (domain randomisation), its reference and its sensors' noise seed: the
//! same seed gives the same episodes, bit for bit, alone or in a batch.
//!
//! [`VecEnv::step`] writes every result into buffers the caller owns and
//! allocates nothing (`tests/no_alloc.rs`); the environments are stepped in
//! parallel (rayon) above a few of them, each exactly as it would be alone.
//! Their plants step in SIMD lanes, groups of environments side by side
//! ([`crate::lanes`]; the path is [`VecEnv::simd`]): each environment's
//! controller, sensors and reward stay scalar code, one per lane, and its
//! plant's RK4 substeps go through the lane kernel, bitwise as alone.

#[cfg(target_arch = "x86_64")]
mod lanes;

use std::sync::atomic::{AtomicBool, Ordering};

use rand::{Rng, RngCore, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::control::SlidingModeController;
use crate::error::{at_most, bounded, g, positive_at_most, CoreError, Result};
use crate::lanes::Path;
use crate::model::{check_initial_state, State};
use crate::params::Params;
use crate::plant::{Input, Plant, ValveLag, Wall};
use crate::reference::Reference;
use crate::sensors::{SensorSpec, Sensors};

/// Observation entries scale: velocity, m/s per unit.
pub const V_SCALE: f64 = 0.5;
/// Observation entries scale: force, N per unit.
pub const F_SCALE: f64 = 100.0;
/// Every observation entry is clipped to [-OBS_BOUND, OBS_BOUND].
pub const OBS_BOUND: f64 = 10.0;
/// Entries of the valve-command observation.
pub const OBS_VALVES: usize = 7;
/// Entries of the force/stiffness observation.
pub const OBS_DEMAND: usize = 9;
/// Most environments one batch holds.
pub const MAX_ENVS: usize = 1 << 20;
/// Most RK4 steps one agent step may take (substeps x control_per_step).
pub const MAX_WORK: usize = 100_000;
/// Parameters the domain randomisation may draw: each is bounded on its
/// own, so any draw inside its bounds is a valid parameter set.
pub const RANDOMIZABLE: [&str; 4] = ["mass", "damping", "coulomb_friction", "discharge_coeff"];
/// Environments per rayon task (below that the batch runs serially).
const CHUNK: usize = 16;

/// What the agent's action means.
// One value per batch, never moved in the loop: boxing the large variant buys nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Kind {
    /// The two signed valve areas, normalised: `A_v = a A_v,max`, a in [-1, 1]².
    Valves,
    /// Demands of the sliding-mode controller that runs inside.
    Demand(DemandSpec),
}

/// The force/stiffness setting: the agent sets (F_d, K_d), the controller
/// of Eqs. (30)-(32) runs at `dt_control` on its own model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DemandSpec {
    /// the controller (its model may differ from the plant's)
    pub ctrl: SlidingModeController,
    /// controller samples per agent step
    pub control_per_step: usize,
    /// the action is the demands' rates (integrated inside), not the demands
    pub rates: bool,
    /// F_d range `[lo, hi]`, N: a = -1 ... 1 maps onto it (value mode), and F_d is clipped to it
    pub force: (f64, f64),
    /// K_d range `[lo, hi]`, N/m
    pub stiffness: (f64, f64),
    /// |dF_d/dt| at |a| = 1 (rate mode), N/s
    pub force_rate: f64,
    /// |dK_d/dt| at |a| = 1 (rate mode), N/(m s)
    pub stiffness_rate: f64,
}

/// The reference of the position task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Target {
    /// The same reference every episode (the Fig. 4 sine by default).
    Given(Reference),
    /// A random smooth reference per episode: three sines whose amplitudes
    /// add up to `amplitude` (m), frequencies uniform in `freq` (Hz),
    /// phases uniform in [0, 2π).
    Random {
        /// Σ a_j, m (so |x_d| <= amplitude)
        amplitude: f64,
        /// frequency range, Hz
        freq: (f64, f64),
    },
}

/// The task: what is tracked and rewarded.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Task {
    /// Track x_d(t).
    Position(Target),
    /// Press on a wall with the contact force F_c.
    Contact {
        /// wall position x_w, m
        x_wall: f64,
        /// wall stiffness K_env, N/m (drawn per episode when randomised)
        k_env: f64,
        /// wall damping ratio ζ_env: `B_env = 2 ζ_env sqrt(K_env M)`
        zeta_env: f64,
        /// F_c range, N (drawn uniformly per episode; lo = hi: fixed)
        f_c: (f64, f64),
    },
}

/// Uniform ranges drawn per episode (lo = hi: fixed at that value).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Randomize {
    /// (parameter keyword of [`RANDOMIZABLE`], lo, hi) of the plant
    pub params: Vec<(String, f64, f64)>,
    /// valve time constant τ range, s
    pub valve_time_constant: Option<(f64, f64)>,
    /// K_env range, N/m (drawn log-uniformly)
    pub k_env: Option<(f64, f64)>,
}

/// How a finished environment of a batch starts its next episode
/// (gymnasium's `AutoresetMode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Autoreset {
    /// The step after the one that ended the episode resets it (its action
    /// ignored, reward 0, neither terminated nor truncated).
    NextStep,
    /// The step that ends the episode resets it at once and returns the
    /// new episode's first observation; the last one goes to `final_obs`.
    SameStep,
    /// Never: a finished environment must be reset by the caller.
    Disabled,
}

impl Autoreset {
    /// Parse "next_step", "same_step" or "disabled".
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "next_step" => Ok(Self::NextStep),
            "same_step" => Ok(Self::SameStep),
            "disabled" => Ok(Self::Disabled),
            _ => Err(CoreError::InvalidChoice {
                name: "autoreset_mode",
                given: s.to_string(),
                choices: "\"next_step\", \"same_step\", \"disabled\"",
            }),
        }
    }
}

/// Everything the environments of a batch share.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EnvSpec {
    /// the plant's nominal parameters (randomised per episode by `randomize`)
    pub params: Params,
    /// what the action commands
    pub kind: Kind,
    /// what is tracked and rewarded
    pub task: Task,
    /// controller sample period, s (valve command held over it)
    pub dt_control: f64,
    /// RK4 steps per controller sample
    pub substeps: usize,
    /// agent steps after which an episode is truncated
    pub max_episode_steps: u64,
    /// the sensors (None: the exact state is observed)
    pub sensors: Option<SensorSpec>,
    /// valve spool time constant, s (None: ideal valves)
    pub valve_time_constant: Option<f64>,
    /// range of the initial position (at rest, F = 0), m
    pub initial_x: (f64, f64),
    /// domain randomisation
    pub randomize: Randomize,
    /// tracking error scale e_s of the reward (m, or N for contact)
    pub error_scale: f64,
    /// weight c of the action cost c ‖a‖²/2
    pub action_cost: f64,
    /// reward taken off at a termination (end stop, divergence)
    pub termination_penalty: f64,
}

fn range(name: &str, r: (f64, f64), lo: f64, hi: f64, unit: &str) -> Result<()> {
    crate::error::within(name, r.0, lo, hi, unit)?;
    crate::error::within(name, r.1, lo, hi, unit)?;
    if r.0 > r.1 {
        return Err(CoreError::arg(name, r.0, format!("<= the range's upper end {}", g(r.1))));
    }
    Ok(())
}

fn count(name: &str, n: usize, max: usize) -> Result<usize> {
    if n == 0 || n > max {
        return Err(CoreError::arg(name, n as f64, format!("an integer within [1, {}]", g(max as f64))));
    }
    Ok(n)
}

impl EnvSpec {
    /// Check every field (the parts were checked when built).
    pub fn check(&self) -> Result<()> {
        positive_at_most("dt_control", self.dt_control, 1.0, "s")?;
        count("substeps", self.substeps, 1000)?;
        if self.max_episode_steps == 0 || self.max_episode_steps > 1_000_000_000 {
            return Err(CoreError::arg(
                "max_episode_steps",
                self.max_episode_steps as f64,
                "an integer within [1, 1e9]",
            ));
        }
        if let Some(sp) = &self.sensors {
            sp.check()?;
        }
        if let Some(tau) = self.valve_time_constant {
            positive_at_most("valve_time_constant", tau, ValveLag::TAU_MAX, "s")?;
        }
        let h = self.params.half_stroke();
        range("initial_x", self.initial_x, -h, h, "m")?;
        positive_at_most("error_scale", self.error_scale, 1.0e9, "")?;
        at_most("action_cost", self.action_cost, 1.0e9, "")?;
        at_most("termination_penalty", self.termination_penalty, 1.0e12, "")?;
        match &self.task {
            Task::Position(Target::Given(r)) => {
                let (lo, hi) = r.range();
                bounded("reference", lo, 1.0e3, "m")?;
                bounded("reference", hi, 1.0e3, "m")?;
            }
            Task::Position(Target::Random { amplitude, freq }) => {
                positive_at_most("reference_amplitude", *amplitude, h, "m")?;
                range("reference_freq", *freq, 1.0e-6, 1.0e3, "Hz")?;
            }
            Task::Contact { x_wall, k_env, zeta_env, f_c } => {
                crate::error::within("x_wall", *x_wall, -h, h, "m")?;
                positive_at_most("k_env", *k_env, Wall::K_MAX, "N/m")?;
                at_most("zeta_env", *zeta_env, 100.0, "")?;
                range("f_c", *f_c, -1.0e6, 1.0e6, "N")?;
                if self.initial_x.1 >= *x_wall {
                    return Err(CoreError::arg("initial_x", self.initial_x.1, format!("< x_wall = {} m", g(*x_wall))));
                }
            }
        }
        if let Kind::Demand(d) = &self.kind {
            d.ctrl.validate()?;
            count("control_per_step", d.control_per_step, 1000)?;
            range("force_range", d.force, -1.0e6, 1.0e6, "N")?;
            range("stiffness_range", d.stiffness, 0.0, 1.0e9, "N/m")?;
            positive_at_most("force_rate", d.force_rate, 1.0e9, "N/s")?;
            positive_at_most("stiffness_rate", d.stiffness_rate, 1.0e12, "N/(m s)")?;
            if !(d.force.0 < d.force.1 && d.stiffness.0 < d.stiffness.1) {
                return Err(CoreError::arg("force_range", d.force.0, "a range with lo < hi (and so stiffness_range)"));
            }
        }
        if self.substeps * self.control_per_step() > MAX_WORK {
            return Err(CoreError::arg(
                "substeps",
                self.substeps as f64,
                format!("small enough that substeps x control_per_step <= {MAX_WORK}"),
            ));
        }
        self.check_randomize()
    }

    fn check_randomize(&self) -> Result<()> {
        let r = &self.randomize;
        for (name, lo, hi) in &r.params {
            if !RANDOMIZABLE.contains(&name.as_str()) {
                return Err(CoreError::UnknownParameter {
                    name: format!("randomize[{name:?}]"),
                    known: format!("{}, valve_time_constant, k_env", RANDOMIZABLE.join(", ")),
                });
            }
            if lo.partial_cmp(hi) == Some(core::cmp::Ordering::Greater) || !lo.is_finite() || !hi.is_finite() {
                return Err(CoreError::arg(format!("randomize[{name:?}]"), *lo, format!("<= {}", g(*hi))));
            }
            // Each randomisable parameter is bounded alone: both ends valid means every draw is.
            for v in [*lo, *hi] {
                let mut values = *self.params.values();
                values.set(name, v)?;
                Params::new(values)?;
            }
        }
        if let Some(t) = r.valve_time_constant {
            range("randomize[\"valve_time_constant\"]", t, ValveLag::TAU_MIN, ValveLag::TAU_MAX, "s")?;
        }
        if let Some(k) = r.k_env {
            if !matches!(self.task, Task::Contact { .. }) {
                return Err(CoreError::arg("randomize[\"k_env\"]", k.0, "given with the contact task only"));
            }
            range("randomize[\"k_env\"]", k, f64::MIN_POSITIVE, Wall::K_MAX, "N/m")?;
        }
        Ok(())
    }

    /// Controller samples per agent step (1 with valve commands).
    pub fn control_per_step(&self) -> usize {
        match &self.kind {
            Kind::Valves => 1,
            Kind::Demand(d) => d.control_per_step,
        }
    }

    /// Entries of an observation.
    pub fn obs_dim(&self) -> usize {
        match self.kind {
            Kind::Valves => OBS_VALVES,
            Kind::Demand(_) => OBS_DEMAND,
        }
    }

    /// RK4 steps one agent step takes.
    pub fn work(&self) -> usize {
        self.substeps * self.control_per_step()
    }
}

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
    rng: Xoshiro256PlusPlus,
    /// the generator was seeded (by a reset with a seed)
    seeded: bool,
    /// an episode has started
    started: bool,
    /// the episode ended (terminated or truncated)
    done: bool,
    plant: Plant,
    sensors: Option<Sensors>,
    ctrl: Option<SlidingModeController>,
    /// the random reference's terms [a_j, ω_j, φ_j]
    sines: [[f64; 3]; 3],
    /// the contact force of the episode, N
    f_c: f64,
    /// the demands (F_d N, K_d N/m)
    demand: [f64; 2],
    /// the last measurement (x, v̂, p_a, p_b) and load cell F_env (N)
    meas: [f64; 5],
    /// agent steps in the episode
    steps: u64,
}

/// A uniform draw in [lo, hi].
fn uniform(rng: &mut Xoshiro256PlusPlus, r: (f64, f64)) -> f64 {
    let u: f64 = rng.random();
    r.0 + (r.1 - r.0) * u
}

impl Env {
    fn new(spec: &EnvSpec) -> Result<Self> {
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
    fn reference(&self, spec: &EnvSpec) -> [f64; 2] {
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
    fn reset(&mut self, spec: &EnvSpec, seed: Option<u64>) -> Result<()> {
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
    fn measure(&mut self) {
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
    fn observe(&self, spec: &EnvSpec, obs: &mut [f32]) {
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
    fn error(&self, spec: &EnvSpec) -> f64 {
        let s = self.plant.state();
        let r = self.reference(spec);
        match spec.task {
            Task::Position(_) => s.x - r[0],
            Task::Contact { .. } => self.plant.wall().map_or(0.0, |w| w.force(s.x, s.v, self.plant.t())) - r[0],
        }
    }

    /// Start an agent step with `a` (finite): the action clipped to
    /// [-1, 1] and, with the force/stiffness kind, the demands it sets.
    fn begin(&mut self, spec: &EnvSpec, a: [f64; 2]) -> Step {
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
    fn command(&mut self, spec: &EnvSpec, st: &mut Step) -> Option<Input> {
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
    fn sampled(&mut self, spec: &EnvSpec, st: &mut Step, diverged: bool) -> bool {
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

    /// End an agent step: (reward, terminated, truncated, flags).
    fn end(&mut self, spec: &EnvSpec, st: Step) -> (f64, bool, bool, u8) {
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
        (reward, terminated, truncated, flags)
    }

    /// One agent step with `a` (finite, clipped to [-1, 1]), one run alone:
    /// `control_per_step` controller samples (one with valve commands), each
    /// held over `substeps` RK4 steps, until one goes wrong; returns
    /// (reward, terminated, truncated, flags).
    fn advance(&mut self, spec: &EnvSpec, a: [f64; 2]) -> (f64, bool, bool, u8) {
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

/// An agent step under way in one environment.
#[derive(Debug, Clone, Copy)]
struct Step {
    /// the action, clipped to [-1, 1]
    a: [f64; 2],
    /// the demands' rates the action asks (force/stiffness kind, rate action), N/s and N/(m s)
    rate: [f64; 2],
    /// the rates the controller was told at the last sample
    told: [f64; 2],
    /// what went wrong so far ([`flag`] bits)
    flags: u8,
}

/// One environment's slots of the step's output buffers.
struct Slot<'a> {
    obs: &'a mut [f32],
    final_obs: &'a mut [f32],
    reward: &'a mut f64,
    terminated: &'a mut bool,
    truncated: &'a mut bool,
    flags: &'a mut u8,
}

/// The caller's output buffers of [`VecEnv::step`], one entry (or one row
/// of `obs_dim`) per environment.
pub struct StepOut<'a> {
    /// observations, N x obs_dim
    pub obs: &'a mut [f32],
    /// the last observation of an episode that same-step autoreset ended
    /// (rows of other environments untouched), N x obs_dim
    pub final_obs: &'a mut [f32],
    /// rewards, N
    pub reward: &'a mut [f64],
    /// terminated, N
    pub terminated: &'a mut [bool],
    /// truncated, N
    pub truncated: &'a mut [bool],
    /// [`flag`] bits, N
    pub flags: &'a mut [u8],
}

/// Owned buffers for [`VecEnv::step`] (allocated once; a caller that
/// steps in a loop keeps one and hands out [`StepBuffers::out`] each step).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StepBuffers {
    /// observations, N x obs_dim
    pub obs: Vec<f32>,
    /// same-step autoreset's last observations, N x obs_dim
    pub final_obs: Vec<f32>,
    /// rewards, N
    pub reward: Vec<f64>,
    /// terminated, N
    pub terminated: Vec<bool>,
    /// truncated, N
    pub truncated: Vec<bool>,
    /// [`flag`] bits, N
    pub flags: Vec<u8>,
}

impl StepBuffers {
    /// Zeroed buffers for `n` environments of `obs_dim` observation entries.
    pub fn new(n: usize, obs_dim: usize) -> Self {
        Self {
            obs: vec![0.0; n * obs_dim],
            final_obs: vec![0.0; n * obs_dim],
            reward: vec![0.0; n],
            terminated: vec![false; n],
            truncated: vec![false; n],
            flags: vec![0; n],
        }
    }

    /// The buffers as a step's output.
    pub fn out(&mut self) -> StepOut<'_> {
        StepOut {
            obs: &mut self.obs,
            final_obs: &mut self.final_obs,
            reward: &mut self.reward,
            terminated: &mut self.terminated,
            truncated: &mut self.truncated,
            flags: &mut self.flags,
        }
    }
}

/// N environments sharing one [`EnvSpec`], stepped together.
///
/// Observation (f32, each clipped to ±[`OBS_BOUND`]): measured x/(L/2),
/// v̂/[`V_SCALE`], p_a/P_s, p_b/P_s, load cell F_env/[`F_SCALE`], then the
/// reference and its rate (x_d/(L/2), ẋ_d/[`V_SCALE`]; or F_c/[`F_SCALE`],
/// 0), and with the force/stiffness kind the present demands F_d, K_d mapped
/// from their ranges onto [-1, 1].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "VecEnvData", into = "VecEnvData")]
pub struct VecEnv {
    spec: EnvSpec,
    autoreset: Autoreset,
    envs: Vec<Env>,
    /// a step was interrupted part way: every environment must be reset
    broken: bool,
    /// how the plants step: one at a time, or groups in SIMD lanes
    simd: Path,
    /// the flow table's rows as the lane kernel reads them
    tables: LaneTables,
}

/// A [`VecEnv`] as saved (validated again when loaded).
#[derive(Serialize, Deserialize)]
struct VecEnvData {
    spec: EnvSpec,
    autoreset: Autoreset,
    envs: Vec<Env>,
    broken: bool,
    simd: Path,
}

/// The rows of the batch's flow table laid out for the lane kernel
/// (`lanes::isa::Tables`), made with the batch so that a step allocates
/// nothing: every environment's table is the nominal parameters' (kappa is
/// not randomised, and parameters of one kappa share one table). A cache
/// of the spec, so not saved, and equal in any two batches.
#[derive(Clone, Default)]
struct LaneTables {
    #[cfg(target_arch = "x86_64")]
    tables: Option<crate::lanes::isa::Tables>,
}

impl LaneTables {
    fn new(spec: &EnvSpec) -> Self {
        #[cfg(target_arch = "x86_64")]
        return Self {
            tables: crate::lanes::plant::supports(&spec.params)
                .then(|| crate::lanes::isa::Tables::new(&[&*spec.params.flow])),
        };
        #[cfg(not(target_arch = "x86_64"))]
        return {
            let _ = spec;
            Self {}
        };
    }
}

impl PartialEq for LaneTables {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl core::fmt::Debug for LaneTables {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("LaneTables")
    }
}

impl TryFrom<VecEnvData> for VecEnv {
    type Error = CoreError;
    fn try_from(d: VecEnvData) -> Result<Self> {
        d.spec.check()?;
        count("num_envs", d.envs.len(), MAX_ENVS)?;
        for e in &d.envs {
            if let Some(c) = &e.ctrl {
                c.validate()?;
            }
            if e.plant.dt() != d.spec.dt_control / d.spec.substeps as f64 {
                return Err(CoreError::BadSnapshot {
                    what: "VecEnv",
                    why: "a plant's step differs from the spec's".into(),
                });
            }
            if !e.meas.iter().chain(&e.demand).all(|v| v.is_finite()) {
                return Err(CoreError::BadSnapshot { what: "VecEnv", why: "non-finite measurement".into() });
            }
        }
        // A path this CPU lacks (saved on another machine): the best it has,
        // which steps the plants to the same bits.
        let simd = if d.simd.available() { d.simd } else { Path::best() };
        let tables = LaneTables::new(&d.spec);
        Ok(Self { spec: d.spec, autoreset: d.autoreset, envs: d.envs, broken: d.broken, simd, tables })
    }
}

impl From<VecEnv> for VecEnvData {
    fn from(v: VecEnv) -> Self {
        Self { spec: v.spec, autoreset: v.autoreset, envs: v.envs, broken: v.broken, simd: v.simd }
    }
}

impl VecEnv {
    /// `n` environments (none seeded yet: the first reset gives the seeds),
    /// their plants stepped on the default SIMD path: [`Path::from_env`]'s
    /// if it names one this CPU has, else [`Path::best`] ([`VecEnv::set_simd`]
    /// chooses another).
    pub fn new(spec: EnvSpec, n: usize, autoreset: Autoreset) -> Result<Self> {
        spec.check()?;
        count("num_envs", n, MAX_ENVS)?;
        let simd = Path::from_env().unwrap_or_else(|_| Path::best());
        let envs = (0..n).map(|_| Env::new(&spec)).collect::<Result<Vec<_>>>()?;
        let tables = LaneTables::new(&spec);
        Ok(Self { spec, autoreset, envs, broken: false, simd, tables })
    }

    /// How the plants step: [`Path::Scalar`] one environment at a time,
    /// else groups of [`Path::group`] environments side by side in SIMD
    /// lanes. Every path gives the same results, bit for bit.
    pub fn simd(&self) -> Path {
        self.simd
    }

    /// Step on `path` from now on (an error if this CPU lacks it).
    pub fn set_simd(&mut self, path: Path) -> Result<()> {
        self.simd = path.checked()?;
        Ok(())
    }

    /// The shared specification.
    pub fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    /// The autoreset mode.
    pub fn autoreset(&self) -> Autoreset {
        self.autoreset
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.envs.len()
    }

    /// Never true (a batch holds at least one environment).
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// Entries of one observation.
    pub fn obs_dim(&self) -> usize {
        self.spec.obs_dim()
    }

    /// Environment `i`'s plant (its episode's parameters, state and clock).
    pub fn plant(&self, i: usize) -> Option<&Plant> {
        self.envs.get(i).map(|e| &e.plant)
    }

    /// Environment `i`'s reference and its rate now (see [`Target`]) and its
    /// true tracking error (x - x_d m, or F_env - F_c N).
    pub fn reference(&self, i: usize) -> Option<([f64; 2], f64)> {
        self.envs.get(i).map(|e| (e.reference(&self.spec), e.error(&self.spec)))
    }

    /// Environment `i`'s demands (F_d N, K_d N/m) with the force/stiffness kind.
    pub fn demand(&self, i: usize) -> Option<[f64; 2]> {
        self.envs.get(i).filter(|_| matches!(self.spec.kind, Kind::Demand(_))).map(|e| e.demand)
    }

    /// Every environment's present observation into `obs` (N x obs_dim);
    /// the same as the last step or reset returned (for a finished
    /// environment: its episode's last).
    pub fn observe(&self, obs: &mut [f32]) -> Result<()> {
        let d = self.obs_dim();
        if obs.len() != self.envs.len() * d {
            return Err(CoreError::arg("obs", obs.len() as f64, format!("{} x {d} entries", self.envs.len())));
        }
        for (e, o) in self.envs.iter().zip(obs.chunks_mut(d)) {
            e.observe(&self.spec, o);
        }
        Ok(())
    }

    /// Whether environment `i` has started an episode and whether that
    /// episode has ended.
    pub fn status(&self, i: usize) -> Option<(bool, bool)> {
        self.envs.get(i).map(|e| (e.started, e.done))
    }

    /// Reset the environments whose `mask` entry is true (all without a
    /// mask): environment i reseeds with `seeds[i]` when given (it must be,
    /// at its first reset), then draws its next episode; its observation
    /// goes to row i of `obs` (other rows untouched).
    pub fn reset(&mut self, seeds: &[Option<u64>], mask: Option<&[bool]>, obs: &mut [f32]) -> Result<()> {
        let n = self.envs.len();
        let d = self.obs_dim();
        if seeds.len() != n || obs.len() != n * d || mask.is_some_and(|m| m.len() != n) {
            return Err(CoreError::arg("seeds", seeds.len() as f64, format!("one per environment ({n})")));
        }
        let all = mask.is_none();
        for (i, e) in self.envs.iter().enumerate() {
            if (all || mask.is_some_and(|m| m[i])) && seeds[i].is_none() && !e.seeded {
                return Err(CoreError::arg(format!("seed[{i}]"), 0.0, "given at the first reset of each environment"));
            }
        }
        for (i, (e, o)) in self.envs.iter_mut().zip(obs.chunks_mut(d)).enumerate() {
            if all || mask.is_some_and(|m| m[i]) {
                e.reset(&self.spec, seeds[i])?;
                e.observe(&self.spec, o);
            }
        }
        if all {
            self.broken = false;
        } else if self.broken {
            self.broken = self.envs.iter().any(|e| !e.started);
        }
        Ok(())
    }

    /// Check a step's arguments before anything moves: the actions finite
    /// (N x 2), the buffers sized, every environment started, and with
    /// autoreset disabled none finished.
    fn check_step(&self, actions: &[f64], out: &StepOut<'_>) -> Result<()> {
        let n = self.envs.len();
        let d = self.obs_dim();
        if actions.len() != 2 * n {
            return Err(CoreError::arg("actions", actions.len() as f64, format!("{n} x 2 numbers")));
        }
        if out.obs.len() != n * d
            || out.final_obs.len() != n * d
            || out.reward.len() != n
            || out.terminated.len() != n
            || out.truncated.len() != n
            || out.flags.len() != n
        {
            return Err(CoreError::arg("out", out.reward.len() as f64, format!("buffers for {n} environments")));
        }
        if self.broken {
            return Err(CoreError::arg("step", 0.0, "preceded by reset(): the last step was interrupted part way"));
        }
        for (i, a) in actions.iter().enumerate() {
            if !a.is_finite() {
                return Err(CoreError::arg(format!("action[{}][{}]", i / 2, i % 2), *a, "finite (clipped to [-1, 1])"));
            }
        }
        for (i, e) in self.envs.iter().enumerate() {
            if !e.started || (e.done && self.autoreset == Autoreset::Disabled) {
                let why = if e.started { "finished: reset it first (autoreset is disabled)" } else { "reset first" };
                return Err(CoreError::arg(format!("env[{i}]"), i as f64, why));
            }
        }
        Ok(())
    }

    /// One agent step of every environment, results into `out` (see
    /// [`Autoreset`] for a finished environment). `go` is read before each
    /// environment's step (each group's, in lanes); once false the call
    /// stops with [`CoreError::Interrupted`] and the batch must be reset.
    /// Allocates nothing; parallel over rayon's pool above a few environments.
    pub fn step(&mut self, actions: &[f64], out: StepOut<'_>, go: &AtomicBool) -> Result<()> {
        self.check_step(actions, &out)?;
        let d = self.obs_dim();
        // Environments per unit of work: a lane group, or one.
        let g = self.simd.group();
        let ctx = Context { spec: &self.spec, mode: self.autoreset, simd: self.simd, tables: &self.tables, d };
        let unit = |(envs, (a, mut o)): (&mut [Env], (&[f64], StepOut<'_>))| -> Result<()> {
            if !go.load(Ordering::Relaxed) {
                return Err(CoreError::Interrupted);
            }
            ctx.step(envs, a, &mut o)
        };
        let StepOut { obs, final_obs, reward, terminated, truncated, flags } = out;
        let n = self.envs.len();
        let r = if n < 2 * CHUNK {
            let outs = obs
                .chunks_mut(g * d)
                .zip(final_obs.chunks_mut(g * d))
                .zip(reward.chunks_mut(g))
                .zip(terminated.chunks_mut(g).zip(truncated.chunks_mut(g)).zip(flags.chunks_mut(g)))
                .map(step_out);
            self.envs.chunks_mut(g).zip(actions.chunks(2 * g).zip(outs)).try_for_each(unit)
        } else {
            let envs = &mut self.envs;
            // rayon's pool, or this process's own after a fork (see crate::pool)
            crate::pool::install(None, move || {
                let outs = obs
                    .par_chunks_mut(g * d)
                    .zip(final_obs.par_chunks_mut(g * d))
                    .zip(reward.par_chunks_mut(g))
                    .zip(terminated.par_chunks_mut(g).zip(truncated.par_chunks_mut(g)).zip(flags.par_chunks_mut(g)))
                    .map(step_out);
                envs.par_chunks_mut(g)
                    .zip(actions.par_chunks(2 * g).zip(outs))
                    .with_min_len(CHUNK.div_ceil(g))
                    .try_for_each(unit)
            })
            .and_then(|r| r)
        };
        if r.is_err() {
            self.broken = true;
        }
        r
    }
}

/// What stepping a unit of environments reads of the batch.
#[derive(Clone, Copy)]
struct Context<'a> {
    spec: &'a EnvSpec,
    mode: Autoreset,
    simd: Path,
    tables: &'a LaneTables,
    /// entries of an observation
    d: usize,
}

impl Context<'_> {
    /// One agent step of `envs` (a lane group, or one environment) with
    /// `actions` (2 each), results into `o` (their rows): in lanes when
    /// there are two or more and their plants can go in lanes, else one
    /// after the other.
    fn step(&self, envs: &mut [Env], actions: &[f64], o: &mut StepOut<'_>) -> Result<()> {
        #[cfg(target_arch = "x86_64")]
        if let Some(tables) = self.tables.tables.as_ref() {
            use crate::lanes::isa::{Avx2x2, Avx512x2, Sse2x2};
            // Every plant's table is the one made for the batch: kappa is not
            // randomised, and a table is a pure function of kappa (compared by
            // kappa, not by address: the tables' cache may have built a plant's
            // anew after other kappas pushed the batch's out).
            let k = self.spec.params.flow.kappa().to_bits();
            let fits = envs.len() > 1 && envs.iter().all(|e| e.plant.params().flow.kappa().to_bits() == k);
            if fits {
                let done = match self.simd {
                    Path::Scalar => None,
                    Path::Sse2 => Sse2x2::new().map(|i| lanes::step::<4, _>(i, self, tables, envs, actions, o)),
                    Path::Avx2 => Avx2x2::new().map(|i| lanes::step::<8, _>(i, self, tables, envs, actions, o)),
                    Path::Avx512 => Avx512x2::new().map(|i| lanes::step::<16, _>(i, self, tables, envs, actions, o)),
                };
                if let Some(done) = done {
                    return done;
                }
            }
        }
        for (i, (e, a)) in envs.iter_mut().zip(actions.chunks(2)).enumerate() {
            e.step_slot(self.spec, self.mode, [a[0], a[1]], &mut slot(o, i, self.d))?;
        }
        Ok(())
    }
}

impl crate::snapshot::Snapshot for VecEnv {
    const NAME: &'static str = "EnvBatch";
    // the SIMD path joined the saved layout in version 4
    const SINCE: u32 = 4;
}

type OutParts<'a> = (((&'a mut [f32], &'a mut [f32]), &'a mut [f64]), ((&'a mut [bool], &'a mut [bool]), &'a mut [u8]));

fn step_out((((obs, final_obs), reward), ((terminated, truncated), flags)): OutParts<'_>) -> StepOut<'_> {
    StepOut { obs, final_obs, reward, terminated, truncated, flags }
}

/// Environment `i`'s slots of `o` (rows of `d` observation entries).
fn slot<'b>(o: &'b mut StepOut<'_>, i: usize, d: usize) -> Slot<'b> {
    Slot {
        obs: &mut o.obs[i * d..(i + 1) * d],
        final_obs: &mut o.final_obs[i * d..(i + 1) * d],
        reward: &mut o.reward[i],
        terminated: &mut o.terminated[i],
        truncated: &mut o.truncated[i],
        flags: &mut o.flags[i],
    }
}

impl Env {
    /// A finished environment under next-step autoreset starts its next
    /// episode instead of stepping, its slot the new first observation;
    /// whether it did.
    fn reset_slot(&mut self, spec: &EnvSpec, mode: Autoreset, s: &mut Slot<'_>) -> Result<bool> {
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
    fn finish_slot(
        &mut self,
        spec: &EnvSpec,
        mode: Autoreset,
        r: (f64, bool, bool, u8),
        s: &mut Slot<'_>,
    ) -> Result<()> {
        (*s.reward, *s.terminated, *s.truncated, *s.flags) = r;
        self.observe(spec, s.obs);
        if self.done && mode == Autoreset::SameStep {
            s.final_obs.copy_from_slice(s.obs);
            self.reset(spec, None)?;
            self.observe(spec, s.obs);
        }
        Ok(())
    }

    fn step_slot(&mut self, spec: &EnvSpec, mode: Autoreset, a: [f64; 2], s: &mut Slot<'_>) -> Result<()> {
        if self.reset_slot(spec, mode, s)? {
            return Ok(());
        }
        let r = self.advance(spec, a);
        self.finish_slot(spec, mode, r, s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::Mode;
    use crate::sensors::SensorSpec;

    fn spec(kind: Kind, task: Task) -> EnvSpec {
        EnvSpec {
            params: Params::default(),
            kind,
            task,
            dt_control: 1e-3,
            substeps: 10,
            max_episode_steps: 50,
            sensors: None,
            valve_time_constant: None,
            initial_x: (-0.01, 0.01),
            randomize: Randomize {
                params: vec![("mass".into(), 9.0, 12.0)],
                valve_time_constant: Some((1e-3, 2e-3)),
                k_env: None,
            },
            error_scale: 0.01,
            action_cost: 0.01,
            termination_penalty: 10.0,
        }
    }

    fn demand() -> Kind {
        let ctrl = SlidingModeController::new(Params::default(), [5e3, 5e5], [10.0, 1e3], Mode::Track).unwrap();
        Kind::Demand(DemandSpec {
            ctrl,
            control_per_step: 5,
            rates: false,
            force: (-200.0, 200.0),
            stiffness: (3e3, 12e3),
            force_rate: 2e3,
            stiffness_rate: 5e4,
        })
    }

    fn run(v: &mut VecEnv, steps: usize) -> Vec<(Vec<f32>, Vec<f64>, Vec<bool>)> {
        let n = v.len();
        let mut b = StepBuffers::new(n, v.obs_dim());
        let go = AtomicBool::new(true);
        let mut out = Vec::new();
        for k in 0..steps {
            let a: Vec<f64> = (0..2 * n).map(|i| ((k * 7 + i * 3) % 11) as f64 / 5.0 - 1.0).collect();
            v.step(&a, b.out(), &go).unwrap();
            let done = b.terminated.iter().zip(&b.truncated).map(|(a, b)| *a || *b).collect();
            out.push((b.obs.clone(), b.reward.clone(), done));
        }
        out
    }

    #[test]
    fn a_batch_is_its_environments_alone_bitwise() {
        for kind in [Kind::Valves, demand()] {
            let s = spec(kind, Task::Position(Target::Random { amplitude: 0.03, freq: (0.2, 1.0) }));
            let n = 40;
            let mut batch = VecEnv::new(s.clone(), n, Autoreset::NextStep).unwrap();
            let seeds: Vec<Option<u64>> = (0..n as u64).map(|i| Some(100 + i)).collect();
            let mut obs = vec![0.0; n * batch.obs_dim()];
            batch.reset(&seeds, None, &mut obs).unwrap();
            let together = run(&mut batch, 120);
            for i in [0, 17, 39] {
                let mut alone = VecEnv::new(s.clone(), 1, Autoreset::NextStep).unwrap();
                let mut o = vec![0.0; alone.obs_dim()];
                alone.reset(&[seeds[i]], None, &mut o).unwrap();
                let d = alone.obs_dim();
                // The same actions as env i got in the batch.
                let go = AtomicBool::new(true);
                let mut b = StepBuffers::new(1, d);
                for (k, (b_obs, b_rew, _)) in together.iter().enumerate() {
                    let a: Vec<f64> = (2 * i..2 * i + 2).map(|j| ((k * 7 + j * 3) % 11) as f64 / 5.0 - 1.0).collect();
                    alone.step(&a, b.out(), &go).unwrap();
                    assert_eq!(&b_obs[i * d..(i + 1) * d], &b.obs[..], "env {i} step {k}");
                    assert_eq!(b_rew[i].to_bits(), b.reward[0].to_bits());
                }
            }
            // Episodes ended (50 steps) and restarted within the 120 steps.
            assert!(together.iter().filter(|(_, _, done)| done[0]).count() >= 2);
        }
    }

    /// Everything a step gives, bit for bit, over `steps` steps of `v` from
    /// seeds 100 + i with pseudo-random actions (some beyond ±1; every
    /// third environment pushes toward +x all along), then the plants'
    /// saved bytes.
    fn trace(v: &mut VecEnv, steps: usize) -> (Vec<Vec<u64>>, Vec<Vec<u8>>) {
        let n = v.len();
        let d = v.obs_dim();
        let mut b = StepBuffers::new(n, d);
        let seeds: Vec<Option<u64>> = (0..n as u64).map(|i| Some(100 + i)).collect();
        v.reset(&seeds, None, &mut b.obs).unwrap();
        let go = AtomicBool::new(true);
        let mut out = Vec::new();
        let mut x = 0x9e37_79b9_7f4a_7c15_u64;
        for _ in 0..steps {
            let a: Vec<f64> = (0..2 * n)
                .map(|j| {
                    x ^= x << 13;
                    x ^= x >> 7;
                    x ^= x << 17;
                    let r = (x >> 11) as f64 / (1u64 << 53) as f64 * 2.4 - 1.2;
                    if j / 2 % 3 == 0 {
                        [1.2, -1.2][j % 2]
                    } else {
                        r
                    }
                })
                .collect();
            v.step(&a, b.out(), &go).unwrap();
            let mut row: Vec<u64> = b.obs.iter().chain(&b.final_obs).map(|o| u64::from(o.to_bits())).collect();
            row.extend(b.reward.iter().map(|r| r.to_bits()));
            row.extend(b.terminated.iter().chain(&b.truncated).map(|&t| u64::from(t)));
            row.extend(b.flags.iter().map(|&f| u64::from(f)));
            out.push(row);
        }
        let plants = (0..n).map(|i| crate::snapshot::save(v.plant(i).unwrap()).unwrap()).collect();
        (out, plants)
    }

    #[test]
    fn every_simd_path_steps_the_batch_bitwise_as_the_scalar_one() {
        let sensors = SensorSpec { pressure_noise: 300.0, force_noise: 0.5, delay: true, ..SensorSpec::default() };
        let contact = Task::Contact { x_wall: 0.0, k_env: 1e5, zeta_env: 0.1, f_c: (20.0, 60.0) };
        let random = Task::Position(Target::Random { amplitude: 0.03, freq: (0.2, 1.0) });
        let rates = match demand() {
            Kind::Demand(d) => Kind::Demand(DemandSpec { rates: true, control_per_step: 3, ..d }),
            Kind::Valves => unreachable!(),
        };
        let mut cases = Vec::new();
        for (kind, task) in [
            (Kind::Valves, random.clone()),
            (Kind::Valves, contact.clone()),
            (demand(), random.clone()),
            (rates.clone(), contact.clone()),
        ] {
            let mut s = spec(kind, task.clone());
            s.sensors = Some(sensors);
            s.randomize.params.push(("coulomb_friction".into(), 0.0, 4.0));
            s.randomize.params.push(("discharge_coeff".into(), 0.6, 0.9));
            if matches!(task, Task::Contact { .. }) {
                s.initial_x = (-0.02, -0.01);
                s.error_scale = 10.0;
                s.randomize.k_env = Some((1e4, 1e7));
            }
            cases.push(s);
        }
        // Plant steps of 1 ms, walls up to 1e9 N/m that kick the piston back
        // onto end stops of 1e12 N/m: some episodes diverge.
        let mut coarse = spec(Kind::Valves, contact);
        let mut stiff = *coarse.params.values();
        stiff.k_stop = 1e12;
        coarse.params = Params::new(stiff).unwrap();
        coarse.substeps = 1;
        coarse.max_episode_steps = 120;
        coarse.initial_x = (-0.002, -0.001);
        coarse.randomize.k_env = Some((1e6, 1e9));
        cases.push(coarse);
        let mut diverged = 0;
        for (c, s) in cases.iter().enumerate() {
            for mode in [Autoreset::NextStep, Autoreset::SameStep] {
                // 17 environments: serial, lane groups and a last environment alone
                // (17 = 1 mod 4, 8, 16); 37: through rayon, groups and a remainder group.
                for n in [17, 37] {
                    let mut v = VecEnv::new(s.clone(), n, mode).unwrap();
                    v.set_simd(Path::Scalar).unwrap();
                    let want = trace(&mut v, 130);
                    let flags = want.0.iter().flat_map(|r| r[r.len() - n..].iter().copied());
                    diverged += flags.filter(|f| f & u64::from(flag::DIVERGED) != 0).count();
                    // What sends a group into lanes holds (`Context::step`): the
                    // batch's table made, every episode's plant on it.
                    #[cfg(target_arch = "x86_64")]
                    {
                        assert!(v.tables.tables.is_some(), "case {c}: no lane tables");
                        let k = s.params.flow.kappa().to_bits();
                        let on_it = |e: &Env| e.plant.params().flow.kappa().to_bits() == k;
                        assert!(v.envs.iter().all(on_it), "case {c}: a plant off the batch's table");
                    }
                    for path in Path::ALL.into_iter().filter(|p| p.available() && *p != Path::Scalar) {
                        v.set_simd(path).unwrap();
                        let got = trace(&mut v, 130);
                        for (k, (a, b)) in want.0.iter().zip(&got.0).enumerate() {
                            assert_eq!(a, b, "case {c} {mode:?} n={n} {}: step {k}", path.name());
                        }
                        assert_eq!(want.1, got.1, "case {c} {mode:?} n={n} {}: the plants", path.name());
                    }
                }
            }
        }
        assert!(diverged > 0, "no episode diverged: the lanes' fallback went untested");
    }

    #[test]
    fn a_batch_without_a_tabulated_flow_steps_alone_on_every_path() {
        let mut s = spec(Kind::Valves, Task::Position(Target::Random { amplitude: 0.03, freq: (0.2, 1.0) }));
        // kappa far above any gas's: the flow is not tabulated, the lanes have no table
        let mut values = *s.params.values();
        values.k = 8.0;
        s.params = Params::new(values).unwrap();
        assert!(!s.params.flow.is_tabulated());
        let mut v = VecEnv::new(s, 20, Autoreset::NextStep).unwrap();
        #[cfg(target_arch = "x86_64")]
        assert!(v.tables.tables.is_none());
        v.set_simd(Path::Scalar).unwrap();
        let want = trace(&mut v, 60);
        v.set_simd(Path::best()).unwrap();
        assert_eq!(want, trace(&mut v, 60));
    }

    #[test]
    fn a_batch_saved_before_version_4_is_refused_by_name() {
        let s = spec(Kind::Valves, Task::Position(Target::Random { amplitude: 0.03, freq: (0.2, 1.0) }));
        let v = VecEnv::new(s, 3, Autoreset::NextStep).unwrap();
        let mut bytes = crate::snapshot::save(&v).unwrap();
        assert_eq!(crate::snapshot::load::<VecEnv>(&bytes).unwrap(), v);
        // version 3's header on the same body: the layout changed, and the error says so
        bytes[4..8].copy_from_slice(&3u32.to_le_bytes());
        let e = crate::snapshot::load::<VecEnv>(&bytes).unwrap_err().to_string();
        assert!(e.contains("from version 4"), "{e}");
    }

    #[test]
    fn seeds_reproduce_and_differ() {
        let s = spec(Kind::Valves, Task::Position(Target::Random { amplitude: 0.03, freq: (0.2, 1.0) }));
        let first = |seed| {
            let mut v = VecEnv::new(s.clone(), 1, Autoreset::Disabled).unwrap();
            let mut o = vec![0.0; v.obs_dim()];
            v.reset(&[Some(seed)], None, &mut o).unwrap();
            (o, v.plant(0).unwrap().params().m)
        };
        assert_eq!(first(5), first(5));
        assert_ne!(first(5), first(6));
        let mut v = VecEnv::new(s, 2, Autoreset::Disabled).unwrap();
        let mut o = vec![0.0; 2 * v.obs_dim()];
        assert!(v.reset(&[Some(1), None], None, &mut o).is_err(), "env 1 was never seeded");
    }

    #[test]
    fn contact_task_reaches_the_wall_and_rewards_the_force() {
        let task = Task::Contact { x_wall: 0.0, k_env: 1e5, zeta_env: 0.1, f_c: (40.0, 40.0) };
        let mut s = spec(demand(), task);
        s.initial_x = (-0.01, -0.01);
        s.error_scale = 10.0;
        s.max_episode_steps = 1000;
        let mut v = VecEnv::new(s, 1, Autoreset::Disabled).unwrap();
        let d = v.obs_dim();
        let mut b = StepBuffers::new(1, d);
        v.reset(&[Some(3)], None, &mut b.obs).unwrap();
        let go = AtomicBool::new(true);
        // F_d = 40 N (a = 0.2 of the ±200 N range), mid stiffness, for 1.5 s:
        // the impact rings out on the wall's own damping (a force source adds none).
        for _ in 0..300 {
            v.step(&[0.2, 0.0], b.out(), &go).unwrap();
        }
        let (_, err) = v.reference(0).unwrap();
        assert!(err.abs() < 2.0, "pressing with F_d = F_c leaves {err} N of error");
        assert!(b.reward[0] > -0.1 && !b.terminated[0], "{:?}", b.reward);
        assert!((b.obs[4] * 100.0 - 40.0).abs() < 2.0, "the load cell reads {}", b.obs[4] * 100.0);
    }

    #[test]
    fn bad_specs_and_actions_are_errors() {
        let mut s = spec(Kind::Valves, Task::Position(Target::Given(Reference::sine(0.04, 0.5, 0.0, 0.0).unwrap())));
        s.randomize.params.push(("stroke".into(), 0.1, 0.2));
        assert!(VecEnv::new(s.clone(), 1, Autoreset::NextStep).is_err());
        s.randomize.params.pop();
        s.randomize.params.push(("mass".into(), -1.0, 2.0));
        assert!(VecEnv::new(s.clone(), 1, Autoreset::NextStep).is_err());
        s.randomize.params.clear();
        assert!(VecEnv::new(s.clone(), 0, Autoreset::NextStep).is_err());
        let mut v = VecEnv::new(s, 1, Autoreset::Disabled).unwrap();
        let go = AtomicBool::new(true);
        let mut b = StepBuffers::new(1, 7);
        assert!(v.step(&[0.0, 0.0], b.out(), &go).is_err(), "not reset yet");
        v.reset(&[Some(0)], None, &mut b.obs).unwrap();
        let e = v.step(&[f64::NAN, 0.0], b.out(), &go).unwrap_err().to_string();
        assert!(e.contains("action[0][0]"), "{e}");
    }
}
