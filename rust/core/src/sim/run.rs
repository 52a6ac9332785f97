//! The closed loop of one run: sensors, controller and demand sampled at
//! `dt_control`, the plant stepped between samples.

use crate::error::{CoreError, Result};
use crate::fidelity::{ExtState, FidelityPlant};
use crate::model::{valve_flow, State};
use crate::params::Params;
use crate::plant::{Actuator, Input, Plant, POLL_STEPS};
use crate::reference::SinCosMemo;
use crate::sensors::Sensors;

use super::setup::Setup;
use super::trace::{Record, Row, Rows, Trace};
use super::{ForceDemand, ValveController};

/// The controller side of one run, everything but the plant: its own
/// sensors, inner controller and force demand (the outer laws keep memory:
/// the contact latch), sampled once per controller period.
pub(crate) struct Controls<'a> {
    setup: &'a Setup,
    sensors: Option<Sensors>,
    ctrl: ValveController,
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
            ValveController::Independent(c) => {
                let area = c.step(&m, f_d, df_d, kr[0], kr[1])?;
                let d = c.last();
                (area, [d.mdot[0], d.mdot[1]], d.band, d.saturated, d.infeasible)
            }
            ValveController::FourWay(c) => {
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
pub(crate) fn run_on<A: Actuator, R: Record + ?Sized>(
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
