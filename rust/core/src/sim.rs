//! Closed-loop simulation, entirely in Rust: the controller samples at its
//! own period `dt_control`, its valve command is held (zero-order hold) over
//! `substeps` RK4 steps of the plant. Nothing allocates inside the loop: the
//! trace is sized before it starts.

use std::sync::atomic::AtomicBool;

use serde::{Deserialize, Serialize};

use crate::control::{ContactLaw, FourWayController, ImpedanceLaw, PositionController, SlidingModeController};
use crate::error::{g, positive_at_most, within, CoreError, Result};
use crate::fidelity::{ExtState, Fidelity, FidelityPlant};
use crate::lanes::{Path, Workers};
use crate::model::{valve_flow, State};
use crate::params::Params;
use crate::plant::{Actuator, Input, Plant, Wall, MAX_STEPS, POLL_STEPS};
use crate::reference::{Reference, SinCosMemo};
use crate::sensors::{SensorSpec, Sensors};

/// The inner (valve-level) controller.
// One value per run, never moved in the loop: boxing the large variant buys nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Inner {
    /// The proposed MIMO force/stiffness controller, two 3-way valves.
    Independent(SlidingModeController),
    /// The baseline's single-DOF force loop on a 4-way valve.
    FourWay(FourWayController),
}

/// Where the force demand F_d comes from.
// One value per run, never moved in the loop: boxing the large variant buys nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ForceDemand {
    /// The outer PD position loop of Sec. VII tracking `x_ref`.
    Position {
        /// the loop
        outer: PositionController,
        /// position reference, m
        x_ref: Reference,
    },
    /// A force reference given directly (force control), N.
    Direct {
        /// force reference, N
        f_ref: Reference,
    },
    /// The proposed controller's contact law: exogenous F_c plus passive damping.
    Contact(ContactLaw),
    /// The baseline's impedance law with explicit force feedback.
    Impedance(ImpedanceLaw),
}

/// Everything one closed-loop run needs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Setup {
    /// the plant's parameters (may differ from the controller's model)
    pub plant: Params,
    /// initial plant state (default: `State::rest`)
    pub initial: Option<State>,
    /// the inner controller
    pub ctrl: Inner,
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
    /// any option on runs the loop on [`FidelityPlant`])
    pub fidelity: Fidelity,
}

/// The sampled trajectory, one entry per controller sample, taken at the
/// sample instant (before the command it produced is applied).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trace {
    /// time, s
    pub t: Vec<f64>,
    /// position x, m
    pub x: Vec<f64>,
    /// velocity v, m/s
    pub v: Vec<f64>,
    /// chamber a pressure, Pa absolute
    pub p_a: Vec<f64>,
    /// chamber b pressure, Pa absolute
    pub p_b: Vec<f64>,
    /// position demand x_d, m (NaN in direct force control)
    pub x_d: Vec<f64>,
    /// force F (1), N
    pub f: Vec<f64>,
    /// force demand F_d, N
    pub f_d: Vec<f64>,
    /// stiffness K (18), N/m (from the plant's parameters)
    pub k: Vec<f64>,
    /// stiffness demand K_d, N/m
    pub k_d: Vec<f64>,
    /// feasible band lower edge K_min(x, F_d), N/m (controller's model)
    pub k_min: Vec<f64>,
    /// feasible band upper edge K_max(x, F_d), N/m
    pub k_max: Vec<f64>,
    /// commanded signed valve area of chamber a, m^2
    pub area_a: Vec<f64>,
    /// commanded signed valve area of chamber b, m^2
    pub area_b: Vec<f64>,
    /// allocated net inflow of chamber a, kg/s
    pub mdot_a: Vec<f64>,
    /// allocated net inflow of chamber b, kg/s
    pub mdot_b: Vec<f64>,
    /// environment (wall) force, N
    pub f_env: Vec<f64>,
    /// measured position (encoder), m
    pub x_meas: Vec<f64>,
    /// estimated velocity the controller used, m/s
    pub v_meas: Vec<f64>,
    /// load-cell reading of F_env, N
    pub f_meas: Vec<f64>,
    /// largest wall force over the plant steps from this sample to the next
    /// (the fine steps resolve an impact the samples miss), N
    pub f_env_peak: Vec<f64>,
    /// losses of contact with the wall (the force dropping to 0) over the
    /// plant steps from this sample to the next, counted at the fine steps
    pub contact_losses: Vec<f64>,
    /// the valves saturated (exact solution outside the box)
    pub saturated: Vec<bool>,
    /// K_d (or F_d) was infeasible
    pub infeasible: Vec<bool>,
    /// chamber a temperature T_a, K (fidelity runs only; empty otherwise)
    pub t_a: Vec<f64>,
    /// chamber b temperature T_b, K (fidelity runs only)
    pub t_b: Vec<f64>,
    /// LuGre bristle deflection z, m (fidelity runs only; 0 without LuGre)
    pub z: Vec<f64>,
    /// the true plant's instantaneous stiffness -∂F/∂x at fixed chamber
    /// masses (and entropies, with the energy equation), N/m (fidelity runs
    /// only; on the default plant it is `k`)
    pub k_true: Vec<f64>,
    /// state after the last sample's command was applied
    pub final_state: State,
}

impl Trace {
    /// A trace with room for `n` samples, and for the fidelity columns when
    /// `extended` (else those stay empty: no allocation).
    pub(crate) fn with_capacity(n: usize, extended: bool) -> Self {
        let v = || Vec::with_capacity(n);
        let e = || Vec::with_capacity(if extended { n } else { 0 });
        Self {
            t: v(),
            x: v(),
            v: v(),
            p_a: v(),
            p_b: v(),
            x_d: v(),
            f: v(),
            f_d: v(),
            k: v(),
            k_d: v(),
            k_min: v(),
            k_max: v(),
            area_a: v(),
            area_b: v(),
            mdot_a: v(),
            mdot_b: v(),
            f_env: v(),
            x_meas: v(),
            v_meas: v(),
            f_meas: v(),
            f_env_peak: v(),
            contact_losses: v(),
            saturated: Vec::with_capacity(n),
            infeasible: Vec::with_capacity(n),
            t_a: e(),
            t_b: e(),
            z: e(),
            k_true: e(),
            final_state: State::default(),
        }
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// No samples.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }
}

/// Most RK4 substeps per controller sample (a sample's plant steps run
/// between two stop checks, so a sample must stay short).
pub const MAX_SUBSTEPS: usize = 100_000;
/// Shortest controller sample period, s (1 MHz): the sensors' velocity
/// estimate divides by it.
pub const DT_CONTROL_MIN: f64 = 1.0e-6;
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
                format!("an integer within [1, {}]", g(MAX_SUBSTEPS as f64)),
            ));
        }
        let n = (self.duration / self.dt_control).round();
        if !(1.0..=MAX_SAMPLES).contains(&n) {
            return Err(CoreError::arg(
                "duration",
                self.duration,
                format!("between 1 and {} controller samples of {} s", g(MAX_SAMPLES), g(self.dt_control)),
            ));
        }
        if n * self.substeps as f64 > MAX_STEPS as f64 {
            return Err(CoreError::arg(
                "duration",
                self.duration,
                format!(
                    "short enough that the run takes at most {} plant steps (duration/dt_control x substeps = {})",
                    g(MAX_STEPS as f64),
                    g(n * self.substeps as f64)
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
                        format!("within [-{0}, {0}] at all times", g(limit)),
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
            Inner::Independent(c) => c.validate()?,
            Inner::FourWay(c) => c.validate()?,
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

/// Most trace samples one call may keep (runs of a batch together), about
/// 3.6 GB: past that, allocating the trace would abort the process.
pub const MAX_RECORDED: usize = 20_000_000;

/// One recorded sample of a run: every channel of [`Trace`] at one
/// controller sample.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Row {
    /// time, s
    pub t: f64,
    /// position x, m
    pub x: f64,
    /// velocity v, m/s
    pub v: f64,
    /// chamber a pressure, Pa absolute
    pub p_a: f64,
    /// chamber b pressure, Pa absolute
    pub p_b: f64,
    /// position demand x_d, m
    pub x_d: f64,
    /// force F (1), N
    pub f: f64,
    /// force demand F_d, N
    pub f_d: f64,
    /// stiffness K (18), N/m
    pub k: f64,
    /// stiffness demand K_d, N/m
    pub k_d: f64,
    /// feasible band lower edge, N/m
    pub k_min: f64,
    /// feasible band upper edge, N/m
    pub k_max: f64,
    /// commanded signed valve area a, m^2
    pub area_a: f64,
    /// commanded signed valve area b, m^2
    pub area_b: f64,
    /// allocated net inflow a, kg/s
    pub mdot_a: f64,
    /// allocated net inflow b, kg/s
    pub mdot_b: f64,
    /// wall force, N
    pub f_env: f64,
    /// measured position, m
    pub x_meas: f64,
    /// estimated velocity, m/s
    pub v_meas: f64,
    /// load-cell reading, N
    pub f_meas: f64,
    /// largest wall force until the next sample, N
    pub f_env_peak: f64,
    /// contact losses until the next sample
    pub contact_losses: f64,
    /// the valves saturated
    pub saturated: bool,
    /// K_d (or F_d) was infeasible
    pub infeasible: bool,
    /// a fidelity run's `[T_a K, T_b K, z m, K_true N/m]` at the sample
    /// (`None` on the default plant)
    pub ext: Option<[f64; 4]>,
}

/// Where a run's recorded samples go: a [`Trace`], or rows of a caller's
/// arrays (a batch writes each run straight into its rows of the output).
/// The loops hand samples over in blocks ([`Rows`]), so that each channel
/// is written a block of consecutive samples at a time.
pub trait Record {
    /// Take the next recorded samples, in order.
    fn record(&mut self, rows: &[Row]);
    /// Forget every sample taken (the run starts again).
    fn restart(&mut self);
    /// The run ended, with its final state or its error; what this returns
    /// is the run's result.
    fn finish(&mut self, end: Result<State>) -> Result<()>;
}

impl Record for Trace {
    fn record(&mut self, rows: &[Row]) {
        macro_rules! put {
            ($($c:ident),*) => {
                $( self.$c.extend(rows.iter().map(|r| r.$c)); )*
            };
        }
        put!(
            t,
            x,
            v,
            p_a,
            p_b,
            x_d,
            f,
            f_d,
            k,
            k_d,
            k_min,
            k_max,
            area_a,
            area_b,
            mdot_a,
            mdot_b,
            f_env,
            x_meas,
            v_meas,
            f_meas,
            f_env_peak,
            contact_losses,
            saturated,
            infeasible
        );
        for r in rows {
            if let Some([t_a, t_b, z, k_true]) = r.ext {
                self.t_a.push(t_a);
                self.t_b.push(t_b);
                self.z.push(z);
                self.k_true.push(k_true);
            }
        }
    }

    fn restart(&mut self) {
        let (n, extended) = (self.t.capacity(), self.k_true.capacity() > 0);
        *self = Trace::with_capacity(n, extended);
    }

    fn finish(&mut self, end: Result<State>) -> Result<()> {
        self.final_state = end?;
        Ok(())
    }
}

/// Samples held back and handed to a [`Record`] a block at a time: one
/// row written per sample, each channel written a block at a time.
pub(crate) struct Rows {
    rows: [Row; Rows::BLOCK],
    len: usize,
}

impl Rows {
    /// Samples in a block (32: each channel written 256 bytes at a time; a
    /// batch with the trace took 7 % less than with 16, `simulate` 1.5 %,
    /// BENCHMARKS.md).
    pub(crate) const BLOCK: usize = 32;

    pub(crate) fn new() -> Self {
        Self { rows: [Row::default(); Self::BLOCK], len: 0 }
    }

    /// Take one sample; hand a full block to `rec`.
    #[inline]
    pub(crate) fn push<R: Record + ?Sized>(&mut self, row: Row, rec: &mut R) {
        self.rows[self.len] = row;
        self.len += 1;
        if self.len == Self::BLOCK {
            rec.record(&self.rows);
            self.len = 0;
        }
    }

    /// The next sample's row, to be filled in place and then taken by
    /// [`Rows::commit`] (or left to be overwritten).
    #[inline]
    pub(crate) fn slot(&mut self) -> &mut Row {
        &mut self.rows[self.len]
    }

    /// Take the row [`Rows::slot`] holds, with the period's wall-force peak
    /// and contact losses; hand a full block to `rec`.
    #[inline]
    pub(crate) fn commit<R: Record + ?Sized>(&mut self, peak: f64, losses: f64, rec: &mut R) {
        let row = &mut self.rows[self.len];
        (row.f_env_peak, row.contact_losses) = (peak, losses);
        self.len += 1;
        if self.len == Self::BLOCK {
            rec.record(&self.rows);
            self.len = 0;
        }
    }

    /// Hand what is held to `rec`.
    pub(crate) fn flush<R: Record + ?Sized>(&mut self, rec: &mut R) {
        rec.record(&self.rows[..self.len]);
        self.len = 0;
    }
}

/// The controller side of one run, everything but the plant: its own
/// sensors, inner controller and force demand (the outer laws keep memory:
/// the contact latch), sampled once per controller period.
pub(crate) struct Controls<'a> {
    setup: &'a Setup,
    sensors: Option<Sensors>,
    ctrl: Inner,
    demand: ForceDemand,
}

/// What one controller sample saw and decided: the input to hold over the
/// period, and the trace's row (but for what the period adds).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Sample {
    t: f64,
    s: State,
    x_d: f64,
    f_d: f64,
    k_d: f64,
    band: (f64, f64),
    applied: [f64; 2],
    mdot: [f64; 2],
    /// the wall force at the sample, N
    pub(crate) f_env: f64,
    m: State,
    f_meas: f64,
    saturated: bool,
    infeasible: bool,
    /// the input held until the next sample
    pub(crate) u: Input,
}

impl Sample {
    /// The trace's row, with F and K of the true state on the plant's
    /// parameters `p`, and the period's wall-force peak and contact losses.
    #[inline]
    pub(crate) fn row(&self, p: &Params, peak: f64, losses: f64) -> Row {
        let s = &self.s;
        Row {
            t: self.t,
            x: s.x,
            v: s.v,
            p_a: s.p_a,
            p_b: s.p_b,
            x_d: self.x_d,
            f: crate::model::force(p, s),
            f_d: self.f_d,
            k: crate::model::stiffness(p, s),
            k_d: self.k_d,
            k_min: self.band.0,
            k_max: self.band.1,
            area_a: self.applied[0],
            area_b: self.applied[1],
            mdot_a: self.mdot[0],
            mdot_b: self.mdot[1],
            f_env: self.f_env,
            x_meas: self.m.x,
            v_meas: self.m.v,
            f_meas: self.f_meas,
            f_env_peak: peak,
            contact_losses: losses,
            saturated: self.saturated,
            infeasible: self.infeasible,
            ext: None,
        }
    }
}

impl<'a> Controls<'a> {
    /// The run's own copies of its sensors, controller and demand.
    pub(crate) fn new(setup: &'a Setup) -> Result<Self> {
        Ok(Self {
            setup,
            sensors: setup.sensors.map(|sp| Sensors::new(sp, setup.dt_control)).transpose()?,
            ctrl: setup.ctrl.clone(),
            demand: setup.demand.clone(),
        })
    }

    /// Controller sample `i` at true plant state `s`: sensors, references
    /// (their sines through `memo`), force demand, inner controller, the
    /// command delay, the external load.
    #[inline]
    pub(crate) fn sample(&mut self, i: usize, s: &State, memo: &mut SinCosMemo) -> Result<Sample> {
        let setup = self.setup;
        let t = i as f64 * setup.dt_control;
        let f_env = setup.wall.map_or(0.0, |w| w.force(s.x, s.v, t));
        let (m, f_meas) = match self.sensors.as_mut() {
            Some(sn) => {
                let r = sn.measure(s, f_env);
                (r.state, r.f_env)
            }
            None => (*s, f_env),
        };
        let (x_d, f_d, df_d) = match &mut self.demand {
            ForceDemand::Position { outer, x_ref } => {
                let r = x_ref.eval_memo(t, memo);
                let (f_d, df_d) = outer.step(&m, &r);
                (r[0], f_d, df_d)
            }
            ForceDemand::Direct { f_ref } => {
                let r = f_ref.eval_memo(t, memo);
                (f64::NAN, r[0], r[1])
            }
            ForceDemand::Contact(law) => {
                let (f_d, df_d) = law.demand(t, &m, f_meas, setup.dt_control);
                (f64::NAN, f_d, df_d)
            }
            ForceDemand::Impedance(law) => {
                let (f_d, df_d) = law.demand(t, &m, f_meas, setup.dt_control);
                (law.x0.eval(t)[0], f_d, df_d)
            }
        };
        let kr = setup.k_ref.eval_memo(t, memo);
        let (area, mdot, band, saturated, infeasible) = match &mut self.ctrl {
            Inner::Independent(c) => {
                let area = c.step(&m, f_d, df_d, kr[0], kr[1])?;
                let d = c.last();
                (area, [d.mdot[0], d.mdot[1]], d.band, d.saturated, d.infeasible)
            }
            Inner::FourWay(c) => {
                crate::control::check_demands(f_d, df_d, 0.0, 0.0)?;
                let area = c.step(&m, f_d, df_d);
                let p = c.model();
                let v = c.valve();
                let mdot = if v.is_ideal() {
                    [valve_flow(p, m.p_a, area[0]), valve_flow(p, m.p_b, area[1])]
                } else {
                    // the model's flow through the area the command opens
                    [0, 1].map(|j| v.gains(p, [m.p_a, m.p_b][j]).flow(v.effective(area[j], p.a_v_max)))
                };
                (area, mdot, (f64::NAN, f64::NAN), area[0].abs() >= p.a_v_max, false)
            }
        };
        let applied = match self.sensors.as_mut() {
            Some(sn) => sn.delay_command(area),
            None => area,
        };
        let f_ext = setup.f_ext.as_ref().map_or(0.0, |r| r.eval_memo(t, memo)[0]);
        Ok(Sample {
            t,
            s: *s,
            x_d,
            f_d,
            k_d: kr[0],
            band,
            applied,
            mdot,
            f_env,
            m,
            f_meas,
            saturated,
            infeasible,
            u: Input { area_a: applied[0], area_b: applied[1], f_ext },
        })
    }
}

/// Controller samples between two polls of a loop stepping `lanes` runs:
/// about [`POLL_STEPS`] plant steps.
pub(crate) fn samples_per_poll(setup: &Setup, lanes: usize) -> usize {
    (POLL_STEPS / (setup.substeps * lanes)).max(1)
}

/// Run one closed loop. See the module doc for the sampling.
pub fn simulate(setup: &Setup) -> Result<Trace> {
    simulate_polled(setup, &mut || true)
}

/// [`simulate`], asking `poll` every [`Actuator::POLL_STEPS`] plant steps
/// or so (a few milliseconds) whether to go on; when it says no, the run
/// stops with [`CoreError::Interrupted`] (Ctrl-C from Python).
pub fn simulate_polled(setup: &Setup, poll: &mut dyn FnMut() -> bool) -> Result<Trace> {
    let n = setup.check()?;
    let mut tr = Trace::with_capacity(setup.recorded(n), !setup.fidelity.is_off());
    let end = run(setup, n, poll, &mut tr);
    tr.finish(end)?;
    Ok(tr)
}

/// The closed loop of one run of `n` controller samples (as
/// [`Setup::check`] counts them), each recorded sample handed to `rec`;
/// returns the final state.
///
/// The loop runs on [`Plant`] when every fidelity option is off, else on
/// [`FidelityPlant`] (started at the same state, chamber temperatures at
/// the plant's T): the loop is generic over the [`Actuator`], so the default
/// plant's loop is its own machine code, untouched by the options.
pub(crate) fn run<R: Record + ?Sized>(
    setup: &Setup,
    n: usize,
    poll: &mut dyn FnMut() -> bool,
    rec: &mut R,
) -> Result<State> {
    let dt = setup.dt_control / setup.substeps as f64;
    if setup.fidelity.is_off() {
        let mut plant = Plant::new(setup.plant.clone(), dt, setup.initial)?;
        plant.set_wall(setup.wall);
        plant.set_valve_lag(setup.valve_tau)?;
        run_on(setup, n, plant, poll, rec)
    } else {
        let s0 = setup.initial.map(|s| ExtState::from_state(&setup.plant, &s));
        let mut plant = FidelityPlant::new(setup.plant.clone(), setup.fidelity, dt, s0)?;
        plant.set_wall(setup.wall);
        plant.set_valve_lag(setup.valve_tau)?;
        run_on(setup, n, plant, poll, rec)
    }
}

/// [`run`] on `plant`.
fn run_on<A: Actuator, R: Record + ?Sized>(
    setup: &Setup,
    n: usize,
    mut plant: A,
    poll: &mut dyn FnMut() -> bool,
    rec: &mut R,
) -> Result<State> {
    let mut controls = Controls::new(setup)?;
    let mut memo = SinCosMemo::default();
    let mut rows = Rows::new();
    let per_poll = (A::POLL_STEPS / setup.substeps).max(1);
    let mut until_poll = per_poll;
    for i in 0..n {
        until_poll -= 1;
        if until_poll == 0 {
            until_poll = per_poll;
            if !poll() {
                return Err(CoreError::Interrupted);
            }
        }
        let s = plant.state();
        let smp = controls.sample(i, &s, &mut memo)?;
        let record = setup.record_every != 0 && i % setup.record_every == 0;
        // the extras at the sample instant, before the period is applied
        let ext = (A::EXTENDED && record).then(|| plant.extras());
        let (peak, losses) = advance(&mut plant, &smp.u, setup, smp.f_env).map_err(|e| diverged(setup, e))?;
        if record {
            rows.push(Row { ext, ..smp.row(&setup.plant, peak, losses) }, rec);
        }
    }
    rows.flush(rec);
    Ok(plant.state())
}

/// One controller period of the plant: `setup.substeps` RK4 steps with `u`
/// held. With a wall, the steps are taken one at a time (the same
/// arithmetic, bitwise) to follow the wall force at the fine steps: returns
/// its peak over the period (from `f_env`, the force at the sample) and the
/// number of contact losses; without a wall, (0, 0).
#[inline]
pub(crate) fn advance<A: Actuator>(plant: &mut A, u: &Input, setup: &Setup, f_env: f64) -> Result<(f64, f64)> {
    let Some(w) = setup.wall else {
        plant.step_unchecked(u, setup.substeps)?;
        return Ok((0.0, 0.0));
    };
    let (mut peak, mut losses, mut touching) = (f_env, 0.0, f_env > 0.0);
    for _ in 0..setup.substeps {
        let s = plant.step_unchecked(u, 1)?;
        let f = w.force(s.x, s.v, plant.t());
        peak = peak.max(f);
        if touching && f <= 0.0 {
            losses += 1.0;
        }
        touching = f > 0.0;
    }
    Ok((peak, losses))
}

/// A plant divergence inside a closed loop, said in the loop's own terms:
/// the user chose `substeps`, not the plant's dt.
#[cold]
pub(crate) fn diverged(setup: &Setup, e: CoreError) -> CoreError {
    match e {
        CoreError::InvalidArgument { name, bound, .. } if name == "dt" => CoreError::arg(
            "substeps",
            setup.substeps as f64,
            format!(
                "large enough that the plant step dt_control/substeps = {} s is {bound}",
                setup.dt_control / setup.substeps as f64
            ),
        ),
        other => other,
    }
}

/// Most runs one batch call takes (each run's setup is ~1.4 kB, its result
/// more): past that, split the sweep.
pub const MAX_RUNS: usize = 1_000_000;

/// Refuse a batch of `runs` runs keeping `kept` trace samples in all (runs
/// recorded with `record_every`), before anything is allocated for it.
pub fn check_batch_size(runs: usize, kept: usize, record_every: usize) -> Result<()> {
    if runs > MAX_RUNS {
        return Err(CoreError::arg("n", runs as f64, format!("at most {MAX_RUNS} runs per call: split the sweep")));
    }
    if kept > MAX_RECORDED {
        return Err(CoreError::arg(
            "record_every",
            record_every as f64,
            format!(
                "large enough that the batch keeps at most {MAX_RECORDED} samples in all (it would keep {kept}): \
                 thin the traces, or use 0 to keep only the final states"
            ),
        ));
    }
    Ok(())
}

/// Run independent closed loops in parallel (rayon), each exactly as
/// [`simulate`] would run it alone (bitwise: the runs share nothing).
///
/// `threads`: `None` uses rayon's global pool (one thread per core);
/// `Some(n)` runs on a pool of `n >= 1` threads made for this call.
pub fn simulate_batch(setups: &[Setup], threads: Option<usize>) -> Result<Vec<Result<Trace>>> {
    let mut traces: Vec<Option<Trace>> = vec![None; setups.len()];
    let go = AtomicBool::new(true);
    let done = simulate_batch_into(
        setups,
        &mut traces,
        threads,
        |tr, slot| {
            *slot = Some(tr);
            Ok(())
        },
        &go,
    )?;
    Ok(done
        .into_iter()
        .zip(traces)
        .map(|(r, tr)| r.and_then(|()| tr.ok_or_else(|| CoreError::arg("run", 0.0, "a run that completes"))))
        .collect())
}

/// [`simulate_batch`], handing each run's trace to `sink` together with that
/// run's own `sinks[i]`, on the worker thread that ran it.
///
/// A caller that wants the traces stacked (the Python bindings: one (N, T)
/// array per channel) passes each run's rows of the output as its sink, so
/// the copy happens in parallel, right after the run, while the trace is in
/// cache, and the trace is freed on the same worker: nothing is left to do
/// serially after the parallel part. The result for run i is `sink`'s (or the
/// run's error).
///
/// `go` is read between slices of every run (and before each run starts):
/// once it is false, every run stops with [`CoreError::Interrupted`], so a
/// caller on another thread (the Python binding, on Ctrl-C) can cancel the
/// whole batch within a few milliseconds.
pub fn simulate_batch_into<S, F>(
    setups: &[Setup],
    sinks: &mut [S],
    threads: Option<usize>,
    sink: F,
    go: &AtomicBool,
) -> Result<Vec<Result<()>>>
where
    S: Send,
    F: Fn(Trace, &mut S) -> Result<()> + Sync,
{
    simulate_batch_into_with(setups, sinks, threads, sink, go, Path::from_env()?)
}

/// [`simulate_batch_into`] on SIMD path `path` (see [`crate::lanes`]):
/// every path gives every run bitwise the same trace.
pub fn simulate_batch_into_with<S, F>(
    setups: &[Setup],
    sinks: &mut [S],
    threads: Option<usize>,
    sink: F,
    go: &AtomicBool,
    path: Path,
) -> Result<Vec<Result<()>>>
where
    S: Send,
    F: Fn(Trace, &mut S) -> Result<()> + Sync,
{
    if sinks.len() != setups.len() {
        return Err(CoreError::arg("sinks", sinks.len() as f64, format!("one per setup ({})", setups.len())));
    }
    let ns = check_batch(setups)?;
    let mut outs: Vec<Collect<'_, S, F>> = sinks
        .iter_mut()
        .zip(setups.iter().zip(&ns))
        .map(|(out, (s, &n))| Collect { trace: None, cap: s.recorded(n), out, sink: &sink })
        .collect();
    crate::lanes::batch(setups, &ns, &mut outs, Workers::Pool(threads), go, path)
}

/// Run independent closed loops in parallel (as [`simulate_batch_into`],
/// on SIMD path `path`), run i writing its recorded samples straight into
/// `recs[i]` (a caller's rows of stacked arrays: nothing is copied after
/// the run). Run i's result is what `recs[i]` makes of its end
/// ([`Record::finish`]); a recorder whose run failed may hold some samples.
pub fn simulate_batch_record<R: Record + Send>(
    setups: &[Setup],
    recs: &mut [R],
    threads: Option<usize>,
    go: &AtomicBool,
    path: Path,
) -> Result<Vec<Result<()>>> {
    record_on(setups, recs, Workers::Pool(threads), go, path)
}

/// [`simulate_batch_record`] on the calling thread alone, the runs' units
/// (groups of runs in lanes, runs alone) one after the other: for callers
/// that bring their own threads.
pub fn simulate_batch_here<R: Record + Send>(
    setups: &[Setup],
    recs: &mut [R],
    go: &AtomicBool,
    path: Path,
) -> Result<Vec<Result<()>>> {
    record_on(setups, recs, Workers::Here, go, path)
}

/// [`simulate_batch_record`] on `workers`.
fn record_on<R: Record + Send>(
    setups: &[Setup],
    recs: &mut [R],
    workers: Workers,
    go: &AtomicBool,
    path: Path,
) -> Result<Vec<Result<()>>> {
    if recs.len() != setups.len() {
        return Err(CoreError::arg("recs", recs.len() as f64, format!("one per setup ({})", setups.len())));
    }
    let ns = check_batch(setups)?;
    crate::lanes::batch(setups, &ns, recs, workers, go, path)
}

/// Check every setup of a batch and the batch's size; each run's number of
/// controller samples.
fn check_batch(setups: &[Setup]) -> Result<Vec<usize>> {
    let ns = setups.iter().map(Setup::check).collect::<Result<Vec<usize>>>()?;
    let kept = setups.iter().zip(&ns).fold(0usize, |k, (s, &n)| k.saturating_add(s.recorded(n)));
    check_batch_size(setups.len(), kept, setups.first().map_or(1, |s| s.record_every))?;
    Ok(ns)
}

/// A run's trace, collected and handed to the caller's sink when it ends
/// (on the worker that ran it).
struct Collect<'a, S, F> {
    trace: Option<Trace>,
    /// samples the run records
    cap: usize,
    out: &'a mut S,
    sink: &'a F,
}

impl<S, F: Fn(Trace, &mut S) -> Result<()>> Record for Collect<'_, S, F> {
    #[inline]
    fn record(&mut self, rows: &[Row]) {
        let cap = self.cap;
        let extended = rows.first().is_some_and(|r| r.ext.is_some());
        self.trace.get_or_insert_with(|| Trace::with_capacity(cap, extended)).record(rows);
    }

    fn restart(&mut self) {
        self.trace = None;
    }

    fn finish(&mut self, end: Result<State>) -> Result<()> {
        let mut tr = self.trace.take().unwrap_or_else(|| Trace::with_capacity(0, false));
        tr.finish(end)?;
        (self.sink)(tr, self.out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::Mode;

    fn fig4(initial_x: f64) -> Setup {
        let p = Params::default();
        let mut s0 = State::rest(&p);
        s0.x = initial_x;
        Setup {
            plant: p.clone(),
            initial: Some(s0),
            ctrl: Inner::Independent(
                SlidingModeController::new(p.clone(), [5e3, 5e5], [10.0, 1e3], Mode::Track).unwrap(),
            ),
            demand: ForceDemand::Position {
                outer: PositionController::new(p, 20.0).unwrap(),
                x_ref: Reference::sine(0.04, 0.5, 0.0, 0.0).unwrap(),
            },
            k_ref: Reference::sine(3000.0, 0.5, 8000.0, 0.0).unwrap(),
            f_ext: None,
            wall: None,
            sensors: None,
            valve_tau: None,
            dt_control: 1e-3,
            substeps: 10,
            duration: 0.5,
            record_every: 1,
            fidelity: Fidelity::default(),
        }
    }

    #[test]
    fn batch_is_bitwise_the_single_runs() {
        let setups: Vec<Setup> = (0..5).map(|i| fig4(-0.02 + 0.01 * f64::from(i))).collect();
        for threads in [None, Some(1), Some(2)] {
            let batch = simulate_batch(&setups, threads).unwrap();
            for (s, b) in setups.iter().zip(batch) {
                assert_eq!(simulate(s).unwrap(), b.unwrap());
            }
        }
        assert!(simulate_batch(&setups, Some(0)).is_err());
    }

    #[test]
    fn batch_into_hands_each_run_its_own_sink() {
        let setups: Vec<Setup> = (0..7).map(|i| fig4(-0.03 + 0.01 * f64::from(i))).collect();
        let mut finals = vec![[0.0; 4]; setups.len()];
        let go = AtomicBool::new(true);
        let done = simulate_batch_into(
            &setups,
            &mut finals,
            Some(2),
            |tr, out| {
                *out = tr.final_state.to_array();
                Ok(())
            },
            &go,
        )
        .unwrap();
        assert!(done.iter().all(Result::is_ok));
        for (s, f) in setups.iter().zip(&finals) {
            assert_eq!(simulate(s).unwrap().final_state.to_array(), *f);
        }
        // A sink's error is that run's result; a sink count that does not match is refused.
        let go = AtomicBool::new(true);
        let failed =
            simulate_batch_into(&setups, &mut finals, None, |_, _| Err(CoreError::arg("sink", 1.0, "ok")), &go);
        assert!(failed.unwrap().iter().all(Result::is_err));
        assert!(simulate_batch_into(&setups, &mut finals[..3], None, |_, _| Ok(()), &go).is_err());
        // A cleared flag stops every run.
        let stop = AtomicBool::new(false);
        let stopped = simulate_batch_into(&setups, &mut finals, Some(2), |_, _| Ok(()), &stop).unwrap();
        assert!(stopped.iter().all(|r| matches!(r, Err(CoreError::Interrupted))));
    }

    #[test]
    fn record_every_keeps_a_subset_and_the_same_final_state() {
        let full = simulate(&fig4(0.0)).unwrap();
        let mut s = fig4(0.0);
        s.record_every = 7;
        let part = simulate(&s).unwrap();
        assert_eq!(part.len(), full.len().div_ceil(7));
        assert_eq!(part.x[3], full.x[21]);
        assert_eq!(part.final_state, full.final_state);
        s.record_every = 0;
        let none = simulate(&s).unwrap();
        assert!(none.is_empty());
        assert_eq!(none.final_state, full.final_state);
    }

    #[test]
    fn fig4_tracks_with_matched_model() {
        let mut s = fig4(0.0);
        s.duration = 3.0;
        let tr = simulate(&s).unwrap();
        let sel: Vec<usize> = (0..tr.len()).filter(|&i| tr.t[i] >= 1.0).collect();
        let rms = |f: &dyn Fn(usize) -> f64| (sel.iter().map(|&i| f(i).powi(2)).sum::<f64>() / sel.len() as f64).sqrt();
        assert!(rms(&|i| tr.x[i] - tr.x_d[i]) < 0.5e-3);
        assert!(rms(&|i| tr.f[i] - tr.f_d[i]) < 2.0);
        assert!(rms(&|i| tr.k[i] - tr.k_d[i]) < 0.03 * 8000.0);
    }

    #[test]
    fn the_loop_on_the_full_plant_with_every_option_off_is_the_default_loop_bitwise() {
        use crate::control::ContactLaw;
        use crate::sensors::SensorSpec;
        // Position control, and contact on a moving wall through sensors with a valve lag.
        let mut contact = fig4(-0.04);
        contact.demand =
            ForceDemand::Contact(ContactLaw::new(Reference::constant(50.0).unwrap(), 900.0, 0.9, 0.05).unwrap());
        contact.wall = Some(Wall::new(0.0, 1e6, 650.0).unwrap().moving(5e-4, 4.0).unwrap());
        contact.sensors =
            Some(SensorSpec { pressure_noise: 200.0, force_noise: 0.2, delay: true, seed: 5, ..SensorSpec::default() });
        contact.valve_tau = Some(1.6e-3);
        contact.substeps = 20;
        for setup in [fig4(0.01), contact] {
            let want = simulate(&setup).unwrap();
            let n = setup.check().unwrap();
            let dt = setup.dt_control / setup.substeps as f64;
            let mut plant = FidelityPlant::new(
                setup.plant.clone(),
                Fidelity::default(),
                dt,
                setup.initial.map(|s| ExtState::from_state(&setup.plant, &s)),
            )
            .unwrap();
            plant.set_wall(setup.wall);
            plant.set_valve_lag(setup.valve_tau).unwrap();
            let mut got = Trace::with_capacity(setup.recorded(n), true);
            let end = run_on(&setup, n, plant, &mut || true, &mut got);
            got.finish(end).unwrap();
            assert_eq!(got.k_true, got.k, "K_true is Eq. (18) with every option off");
            assert_eq!(got.t_a.len(), got.len());
            let bare = Trace { t_a: vec![], t_b: vec![], z: vec![], k_true: vec![], ..got };
            // Debug prints every f64 exactly (shortest round-trip form) and NaN as NaN
            // (x_d is NaN under a contact law, and NaN != NaN).
            assert!(format!("{bare:?}") == format!("{want:?}"), "the traces differ");
        }
    }

    #[test]
    fn a_fidelity_run_records_temperatures_and_the_true_stiffness() {
        let mut s = fig4(0.0);
        s.fidelity = Fidelity::full(&s.plant).unwrap();
        let tr = simulate(&s).unwrap();
        assert_eq!((tr.t_a.len(), tr.t_b.len(), tr.z.len(), tr.k_true.len()), (500, 500, 500, 500));
        assert!(tr.t_a.iter().chain(&tr.t_b).any(|&t| (t - s.plant.t).abs() > 0.5), "the air heats and cools");
        // K_true is the adiabatic stiffness with the tube volume: neither Eq. (18) nor k times it
        let ratio = tr.k_true[400] / tr.k[400];
        assert!(ratio > 1.0 && ratio < s.plant.k, "{ratio}");
        assert!(tr.z.iter().all(|&z| z == 0.0), "no LuGre here");
        // the default run records none of it
        let plain = simulate(&fig4(0.0)).unwrap();
        assert!(plain.t_a.is_empty() && plain.k_true.is_empty());
        // a bad option is refused before the run, naming it
        s.fidelity.tube =
            Some(crate::fidelity::Tube { length: -1.0, ..crate::fidelity::Tube::new(1.0, 4e-3).unwrap() });
        let e = simulate(&s).unwrap_err().to_string();
        assert!(e.contains("tube.length"), "{e}");
    }

    #[test]
    fn the_controller_inverts_its_own_valve_model() {
        use crate::fidelity::{Deadband, FlowLaw, ValveModel};
        let p = Params::default();
        let st = State::new(0.01, 0.05, 3.5e5, 3.2e5);
        let iso = FlowLaw::Iso6358(crate::fidelity::Iso6358::new(2.0e-8, 0.3, 0.5).unwrap());
        let valve = ValveModel { law: iso, deadband: Some(Deadband { fraction: 0.05 }) };
        let mut c = SlidingModeController::new(p.clone(), [100.0, 100.0], [10.0, 1e3], Mode::Track)
            .unwrap()
            .with_valve(valve)
            .unwrap();
        let k = crate::model::stiffness(&p, &st);
        let f = crate::model::force(&p, &st);
        let area = c.step(&st, f + 1.0, 30.0, k + 50.0, 0.0).unwrap();
        let d = *c.last();
        // the flow the ISO port gives through the area the command opens is the allocated flow
        for j in 0..2 {
            let p_c = [st.p_a, st.p_b][j];
            let opened = valve.effective(area[j], p.a_v_max);
            let q = valve.gains(&p, p_c).flow(opened);
            assert!((q - d.mdot[j]).abs() <= 1e-12 * d.mdot[j].abs(), "chamber {j}: {q} vs {}", d.mdot[j]);
        }
        // and with the default model it is the paper's controller, bitwise
        let mut plain = SlidingModeController::new(p.clone(), [100.0, 100.0], [10.0, 1e3], Mode::Track).unwrap();
        let mut same = plain.clone().with_valve(ValveModel::default()).unwrap();
        assert_eq!(plain.step(&st, f, 0.0, k, 0.0).unwrap(), same.step(&st, f, 0.0, k, 0.0).unwrap());
        assert!(c.clone().with_valve(ValveModel { law: iso, deadband: Some(Deadband { fraction: 1.0 }) }).is_err());
    }

    #[test]
    fn a_batch_mixing_fidelity_runs_with_default_ones_is_each_run_alone_on_every_path() {
        // The default runs go in lanes, the fidelity runs alone on their own plant.
        let setups: Vec<Setup> = (0..11)
            .map(|i| {
                let mut s = fig4(-0.02 + 0.004 * f64::from(i));
                s.duration = 0.1;
                if i % 4 == 1 {
                    s.fidelity = Fidelity::full(&s.plant).unwrap();
                }
                s
            })
            .collect();
        let go = AtomicBool::new(true);
        for path in Path::ALL.into_iter().filter(|p| p.available()) {
            let mut out: Vec<Option<Trace>> = vec![None; setups.len()];
            let done = simulate_batch_into_with(
                &setups,
                &mut out,
                Some(2),
                |tr, slot| {
                    *slot = Some(tr);
                    Ok(())
                },
                &go,
                path,
            )
            .unwrap();
            assert!(done.iter().all(Result::is_ok), "{}", path.name());
            for (s, tr) in setups.iter().zip(out) {
                let (want, got) = (simulate(s).unwrap(), tr.unwrap());
                assert_eq!(got.k_true.len(), if s.fidelity.is_off() { 0 } else { got.len() });
                assert!(format!("{got:?}") == format!("{want:?}"), "{}: a run differs from itself alone", path.name());
            }
        }
    }
}
