//! What one closed-loop run needs, checked.

use serde::{Deserialize, Serialize};

use crate::control::SlidingModeController;
use crate::error::{fmt_g, positive_at_most, within, CoreError, Result};
use crate::fidelity::Fidelity;
use crate::model::State;
use crate::params::Params;
use crate::plant::{Wall, MAX_STEPS};
use crate::reference::Reference;
use crate::sensors::SensorSpec;

use super::trace::MAX_RECORDED;
use super::{ForceDemand, ValveController};

/// Everything one closed-loop run needs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Setup {
    /// the plant's parameters (may differ from the controller's model)
    pub plant: Params,
    /// initial plant state (default: `State::rest`)
    pub initial: Option<State>,
    /// the inner controller
    pub ctrl: ValveController,
    /// the force demand
    pub demand: ForceDemand,
    /// stiffness reference K_d, N/m
    pub k_ref: Reference,
    /// external load on the plant F_ext(t), N (opposing +x)
    pub f_ext: Option<Reference>,
    /// an environment wall, if any
    pub wall: Option<Wall>,
    /// sampled, imperfect sensors (`None`: the controller sees the true state)
    pub sensors: Option<SensorSpec>,
    /// valve spool time constant, s (`None`: ideal valves)
    pub valve_tau: Option<f64>,
    /// controller sample period, s
    pub dt_control: f64,
    /// RK4 steps per controller sample (plant step = dt_control / substeps)
    pub substeps: usize,
    /// simulated time, s (rounded to whole controller samples)
    pub duration: f64,
    /// keep every `record_every`-th sample in the trace (1: all; 0: none,
    /// only the final state; long sweeps need not hold every trajectory)
    pub record_every: usize,
    /// the plant's fidelity options (`Default`: all off, the paper's plant;
    /// any option on runs the loop on [`FidelityPlant`](crate::fidelity::FidelityPlant))
    pub fidelity: Fidelity,
}

/// Most RK4 substeps per controller sample (a sample's plant steps run
/// between two stop checks, so a sample must stay short).
pub const MAX_SUBSTEPS: usize = 100_000;
pub use crate::sensors::DT_CONTROL_MIN;
/// Most controller samples in one run.
pub const MAX_SAMPLES: f64 = 1e9;
/// Most worker threads a batch may ask for.
pub use crate::pool::MAX_THREADS;

impl Setup {
    /// Check the run's own arguments (the parts were checked when built):
    /// dt_control within (0, 1e3] s, duration within (0, T_MAX] s, 1 to
    /// [`MAX_SAMPLES`] samples, 1 to [`MAX_SUBSTEPS`] substeps, at most
    /// [`MAX_STEPS`] plant steps in all, demands within the controller's
    /// bounds, record_every at most the number of samples. Returns the
    /// number of controller samples.
    pub fn check(&self) -> Result<usize> {
        within("dt_control", self.dt_control, DT_CONTROL_MIN, 1.0e3, "s")?;
        positive_at_most("duration", self.duration, crate::plant::T_MAX, "s")?;
        if self.substeps == 0 || self.substeps > MAX_SUBSTEPS {
            return Err(CoreError::arg(
                "substeps",
                self.substeps as f64,
                format!("an integer within [1, {}]", fmt_g(MAX_SUBSTEPS as f64)),
            ));
        }
        let n = (self.duration / self.dt_control).round();
        if !(1.0..=MAX_SAMPLES).contains(&n) {
            return Err(CoreError::arg(
                "duration",
                self.duration,
                format!("between 1 and {} controller samples of {} s", fmt_g(MAX_SAMPLES), fmt_g(self.dt_control)),
            ));
        }
        if n * self.substeps as f64 > MAX_STEPS as f64 {
            return Err(CoreError::arg(
                "duration",
                self.duration,
                format!(
                    "short enough that the run takes at most {} plant steps (duration/dt_control x substeps = {})",
                    fmt_g(MAX_STEPS as f64),
                    fmt_g(n * self.substeps as f64)
                ),
            ));
        }
        let limit = SlidingModeController::DEMAND_MAX;
        let demands = [("k_ref", Some(&self.k_ref)), ("f_ref", self.f_ref()), ("f_ext", self.f_ext.as_ref())];
        for (name, r) in demands {
            if let Some(r) = r {
                let (lo, hi) = r.range();
                if !(lo >= -limit && hi <= limit) {
                    return Err(CoreError::arg(
                        name,
                        if lo < -limit { lo } else { hi },
                        format!("within [-{0}, {0}] at all times", fmt_g(limit)),
                    ));
                }
            }
        }
        let n = n as usize;
        // A sample period of record_every controller samples longer than the
        // run would be a sample period no trace has (dt_sample of 4.6e15 s).
        if self.record_every > n {
            return Err(CoreError::arg(
                "record_every",
                self.record_every as f64,
                format!(
                    "an integer within [0, {n}], the run's number of controller samples (0 keeps only the final \
                     state)"
                ),
            ));
        }
        let kept = self.recorded(n);
        if kept > MAX_RECORDED {
            return Err(CoreError::arg(
                "record_every",
                self.record_every as f64,
                format!(
                    "large enough to keep at most {MAX_RECORDED} samples (this run has {n}; a trace costs ~200 bytes \
                     a sample): thin it, or use 0 to keep only the final state"
                ),
            ));
        }
        Ok(n)
    }

    /// Check everything a restored setup holds: [`Setup::check`], and each
    /// part's own invariants (parameters are checked when deserialized).
    pub fn validate(&self) -> Result<()> {
        self.check()?;
        if let Some(s) = &self.initial {
            crate::model::check_initial_state(&self.plant, s)?;
        }
        match &self.ctrl {
            ValveController::Independent(c) => c.validate()?,
            ValveController::FourWay(c) => c.validate()?,
        }
        match &self.demand {
            ForceDemand::Position { outer, .. } => outer.validate()?,
            ForceDemand::Direct { .. } => {}
            ForceDemand::Contact(l) => l.validate()?,
            ForceDemand::Impedance(l) => l.validate()?,
        }
        if let Some(sp) = &self.sensors {
            sp.check()?;
        }
        if let Some(tau) = self.valve_tau {
            crate::plant::ValveLag::check_tau(tau)?;
        }
        self.fidelity.validate()
    }

    /// The force reference of direct force control, if that is the demand.
    fn f_ref(&self) -> Option<&Reference> {
        match &self.demand {
            ForceDemand::Direct { f_ref } => Some(f_ref),
            _ => None,
        }
    }

    /// Samples the trace keeps out of `n` controller samples.
    pub fn recorded(&self, n: usize) -> usize {
        if self.record_every == 0 {
            0
        } else {
            n.div_ceil(self.record_every)
        }
    }
}
