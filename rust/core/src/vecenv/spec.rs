//! What a batch of environments is: the action's meaning, the task, the
//! randomisation and the autoreset mode, checked.

use serde::{Deserialize, Serialize};

use crate::control::SlidingModeController;
use crate::error::{at_most, bounded, fmt_g, positive_at_most, CoreError, Result};
use crate::params::Params;
use crate::plant::{ValveLag, Wall};
use crate::reference::Reference;
use crate::sensors::SensorSpec;

use super::{ERROR_SCALE_MIN, MAX_WORK, OBS_DEMAND, OBS_VALVES, RANDOMIZABLE};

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
    /// tracking error scale e_s of the reward (m, or N for contact), within
    /// [`ERROR_SCALE_MIN`, 1e9]
    pub error_scale: f64,
    /// weight c of the action cost c ‖a‖²/2
    pub action_cost: f64,
    /// reward taken off at a termination (end stop, divergence)
    pub termination_penalty: f64,
}

pub(super) fn range(name: &str, r: (f64, f64), lo: f64, hi: f64, unit: &str) -> Result<()> {
    crate::error::within(name, r.0, lo, hi, unit)?;
    crate::error::within(name, r.1, lo, hi, unit)?;
    if r.0 > r.1 {
        return Err(CoreError::arg(name, r.0, format!("<= the range's upper end {}", fmt_g(r.1))));
    }
    Ok(())
}

pub(super) fn count(name: &str, n: usize, max: usize) -> Result<usize> {
    if n == 0 || n > max {
        return Err(CoreError::arg(name, n as f64, format!("an integer within [1, {}]", fmt_g(max as f64))));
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
        crate::error::within("error_scale", self.error_scale, ERROR_SCALE_MIN, 1.0e9, "")?;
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
                    return Err(CoreError::arg(
                        "initial_x",
                        self.initial_x.1,
                        format!("< x_wall = {} m", fmt_g(*x_wall)),
                    ));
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

    pub(super) fn check_randomize(&self) -> Result<()> {
        let r = &self.randomize;
        for (name, lo, hi) in &r.params {
            if !RANDOMIZABLE.contains(&name.as_str()) {
                return Err(CoreError::UnknownParameter {
                    name: format!("randomize[{name:?}]"),
                    known: format!("{}, valve_time_constant, k_env", RANDOMIZABLE.join(", ")),
                });
            }
            if lo.partial_cmp(hi) == Some(core::cmp::Ordering::Greater) || !lo.is_finite() || !hi.is_finite() {
                return Err(CoreError::arg(format!("randomize[{name:?}]"), *lo, format!("<= {}", fmt_g(*hi))));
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
