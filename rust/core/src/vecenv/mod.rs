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

mod buffers;
mod env;
#[cfg(target_arch = "x86_64")]
mod lanes;
mod spec;

use buffers::{slot, step_out, Step};
pub use buffers::{StepBuffers, StepOut};
pub use env::{flag, Env};
use spec::count;
pub use spec::{Autoreset, DemandSpec, EnvSpec, Kind, Randomize, Target, Task};

use std::sync::atomic::{AtomicBool, Ordering};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{CoreError, Result};
use crate::lanes::SimdPath;
use crate::plant::Plant;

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
/// Smallest tracking error scale e_s of the reward: 1 nm (position task, m)
/// or 1 nN (contact task, N), far below any encoder's or load cell's
/// resolution. The reward divides the error by e_s and squares it; a
/// smaller (subnormal) e_s made it -inf.
pub const ERROR_SCALE_MIN: f64 = 1.0e-9;
/// Parameters the domain randomisation may draw: each is bounded on its
/// own, so any draw inside its bounds is a valid parameter set.
pub const RANDOMIZABLE: [&str; 4] = ["mass", "damping", "coulomb_friction", "discharge_coeff"];
/// Environments per rayon task (below that the batch runs serially).
const CHUNK: usize = 16;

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
    simd: SimdPath,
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
    simd: SimdPath,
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
        let simd = if d.simd.available() { d.simd } else { SimdPath::best() };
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
    /// their plants stepped on the default SIMD path: [`SimdPath::from_env`]'s
    /// if it names one this CPU has, else [`SimdPath::best`] ([`VecEnv::set_simd`]
    /// chooses another).
    pub fn new(spec: EnvSpec, n: usize, autoreset: Autoreset) -> Result<Self> {
        spec.check()?;
        count("num_envs", n, MAX_ENVS)?;
        let simd = SimdPath::from_env().unwrap_or_else(|_| SimdPath::best());
        let envs = (0..n).map(|_| Env::new(&spec)).collect::<Result<Vec<_>>>()?;
        let tables = LaneTables::new(&spec);
        Ok(Self { spec, autoreset, envs, broken: false, simd, tables })
    }

    /// How the plants step: [`SimdPath::Scalar`] one environment at a time,
    /// else groups of [`SimdPath::group`] environments side by side in SIMD
    /// lanes. Every path gives the same results, bit for bit.
    pub fn simd(&self) -> SimdPath {
        self.simd
    }

    /// Step on `path` from now on (an error if this CPU lacks it).
    pub fn set_simd(&mut self, path: SimdPath) -> Result<()> {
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
                let which = if n == 1 { "the environment".to_string() } else { format!("environment {i}") };
                return Err(CoreError::NeedsReset(if e.started {
                    format!(
                        "the episode of {which} has ended (terminated or truncated; autoreset is disabled): \
                         call reset() before stepping it again"
                    )
                } else {
                    format!("{which} has no episode yet: call reset() before the first step")
                }));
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
    simd: SimdPath,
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
                    SimdPath::Scalar => None,
                    SimdPath::Sse2 => Sse2x2::new().map(|i| lanes::step::<4, _>(i, self, tables, envs, actions, o)),
                    SimdPath::Avx2 => Avx2x2::new().map(|i| lanes::step::<8, _>(i, self, tables, envs, actions, o)),
                    SimdPath::Avx512 => {
                        Avx512x2::new().map(|i| lanes::step::<16, _>(i, self, tables, envs, actions, o))
                    }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::Mode;
    use crate::control::SlidingModeController;
    use crate::params::Params;
    use crate::reference::Reference;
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

    #[test]
    fn a_step_without_an_episode_says_reset_comes_first() {
        let mut s = spec(Kind::Valves, Task::Position(Target::Given(Reference::Constant(0.0))));
        s.max_episode_steps = 1;
        let mut v = VecEnv::new(s, 2, Autoreset::Disabled).unwrap();
        let (d, go) = (v.obs_dim(), AtomicBool::new(true));
        let mut b = StepBuffers::new(2, d);
        let msg = |e: Result<()>| match e {
            Err(CoreError::NeedsReset(m)) => m,
            other => panic!("{other:?}"),
        };
        let a = [0.0; 4];
        assert_eq!(
            msg(v.step(&a, b.out(), &go)),
            "environment 0 has no episode yet: call reset() before the first step"
        );
        v.reset(&[Some(1), Some(2)], None, &mut b.obs).unwrap();
        v.step(&a, b.out(), &go).unwrap();
        assert!(b.truncated.iter().all(|&t| t));
        assert!(msg(v.step(&a, b.out(), &go)).starts_with("the episode of environment 0 has ended"));
        v.reset(&[None, None], Some(&[true, false]), &mut b.obs).unwrap();
        assert!(msg(v.step(&a, b.out(), &go)).starts_with("the episode of environment 1 has ended"));
    }

    #[test]
    fn an_error_scale_below_a_nanometre_is_refused() {
        for (e_s, ok) in [(ERROR_SCALE_MIN, true), (1e-10, false), (1e-300, false), (5e-324, false), (0.0, false)] {
            let mut s = spec(Kind::Valves, Task::Position(Target::Given(Reference::Constant(0.0))));
            s.error_scale = e_s;
            assert_eq!(s.check().is_ok(), ok, "{e_s}");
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
                    v.set_simd(SimdPath::Scalar).unwrap();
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
                    for path in SimdPath::ALL.into_iter().filter(|p| p.available() && *p != SimdPath::Scalar) {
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
        v.set_simd(SimdPath::Scalar).unwrap();
        let want = trace(&mut v, 60);
        v.set_simd(SimdPath::best()).unwrap();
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
