//! The run's arguments, written once: [`RUN_ARGUMENTS`] (name, what it
//! takes, default, whether it may vary per run, which call takes it),
//! exposed to Python as ``pneuctl._core.RUN_ARGUMENTS`` (``pneuctl.sweep``
//! builds its per-run table from it; the tests check the signatures of
//! ``simulate``, ``simulate_batch``, their stub and their Python wrappers
//! against it), and the one parser of them, [`RunArgs::parse`], shared by
//! ``simulate`` (one run) and ``simulate_batch`` (N runs): it checks every
//! argument, finds the batch size and gives [`Runs`], whose
//! [`Runs::setup`] is run i's core [`Setup`] (the run specification, whose
//! `validate` checks the bounds).

use pneuctl_core::batch::MAX_RUNS;
use pneuctl_core::control::PositionController;
use pneuctl_core::fidelity::Fidelity;
use pneuctl_core::plant::Wall;
use pneuctl_core::sensors::SensorSpec;
use pneuctl_core::sim::{ForceDemand, Setup, ValveController};
use pneuctl_core::{Mode, Params, Reference};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};

use crate::contact::{PyContactLaw, PyFourWay, PyImpedanceLaw};
use crate::control::{reference, PyPosition, PySmc};
use crate::convert::{real_rows, real_vec_max, type_name, wall_from};
use crate::errors::{input_error, type_error, IntoPyResult};
use crate::fidelity::PyFidelity;
use crate::sensors::PySensors;

/// How a run argument may differ between the runs of a batch.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum Vary {
    /// One value for every run.
    Shared,
    /// One value, or a list (or tuple) of N of them, one per run.
    List,
    /// Per run only: an (N, ...) array, one row per run.
    Rows,
    /// Per run only: {parameter keyword: (N,) values}.
    Dict,
    /// One number, or an (N,) array of them, one per run.
    Values,
    /// How the batch runs (its size, threads, SIMD path), not a run's setup.
    Batch,
}

impl Vary {
    /// The name Python sees.
    pub const fn name(self) -> &'static str {
        match self {
            Self::Shared => "shared",
            Self::List => "list",
            Self::Rows => "rows",
            Self::Dict => "dict",
            Self::Values => "values",
            Self::Batch => "batch",
        }
    }
}

/// A run argument's default.
#[derive(Clone, Copy, PartialEq, Debug)]
pub enum ArgDefault {
    /// No default: the caller must give it.
    Required,
    /// None.
    None,
    /// A real number.
    Real(f64),
    /// An integer.
    Int(i64),
}

/// One run argument.
#[derive(Clone, Copy, Debug)]
pub struct RunArg {
    /// the keyword
    pub name: &'static str,
    /// what it takes (the type named in its errors)
    pub what: &'static str,
    /// its default
    pub default: ArgDefault,
    /// whether (and how) it may vary per run in a batch
    pub vary: Vary,
    /// ``simulate`` takes it
    pub simulate: bool,
    /// ``simulate_batch`` (and so ``sweep``) takes it
    pub simulate_batch: bool,
}

const fn arg(name: &'static str, what: &'static str, default: ArgDefault, vary: Vary, calls: (bool, bool)) -> RunArg {
    RunArg { name, what, default, vary, simulate: calls.0, simulate_batch: calls.1 }
}

/// Taken by both calls, by `simulate` only, by `simulate_batch` only.
const BOTH: (bool, bool) = (true, true);
const ONE: (bool, bool) = (true, false);
const BATCH: (bool, bool) = (false, true);
const REF: &str = "a Reference or a number";

/// Every argument of a run, in the order of the calls' signatures (after
/// `params`, the plant's parameters, shared by every run; `controller` is
/// positional, the others keyword-only). Bounds are checked by the core's
/// [`Setup::validate`] (and named in its errors).
pub const RUN_ARGUMENTS: &[RunArg] = &[
    arg("controller", "a SlidingModeController or a FourWayForceController", ArgDefault::Required, Vary::List, BOTH),
    arg("duration", "simulated time, s (whole controller samples)", ArgDefault::Required, Vary::Shared, BOTH),
    arg("k_ref", REF, ArgDefault::None, Vary::List, BOTH),
    arg("x_ref", REF, ArgDefault::None, Vary::List, BOTH),
    arg("f_ref", REF, ArgDefault::None, Vary::List, BOTH),
    arg("force_law", "a ContactForceLaw or an ImpedanceLaw", ArgDefault::None, Vary::List, BOTH),
    arg("position", "a PositionController", ArgDefault::None, Vary::Shared, BOTH),
    arg("dt_control", "the controller period, s", ArgDefault::Real(1e-3), Vary::Shared, BOTH),
    arg("substeps", "RK4 steps per controller period", ArgDefault::Int(10), Vary::Shared, BOTH),
    arg("state", "an initial state (x, v, p_a, p_b)", ArgDefault::None, Vary::Shared, ONE),
    arg("states", "(N, 4) initial states", ArgDefault::None, Vary::Rows, BATCH),
    arg("plant", "{parameter keyword: (N,) values} overriding params", ArgDefault::None, Vary::Dict, BATCH),
    arg(
        "model",
        "{parameter keyword: (N,) values} overriding the controller's model",
        ArgDefault::None,
        Vary::Dict,
        BATCH,
    ),
    arg("k", "(N, 2) robustness gains", ArgDefault::None, Vary::Rows, BATCH),
    arg("phi", "(N, 2) boundary layers", ArgDefault::None, Vary::Rows, BATCH),
    arg("f_ext", REF, ArgDefault::None, Vary::List, BOTH),
    arg("wall", "(x_wall, k_env, b_env[, amplitude, freq])", ArgDefault::None, Vary::Shared, BOTH),
    arg("walls", "(N, 3) or (N, 5) walls", ArgDefault::None, Vary::Rows, BATCH),
    arg("sensors", "a Sensors or None", ArgDefault::None, Vary::List, BOTH),
    arg("seeds", "(N,) integer noise seeds", ArgDefault::None, Vary::Rows, BATCH),
    arg("valve_time_constant", "the valve spool lag, s", ArgDefault::None, Vary::Values, BOTH),
    arg("fidelity", "a Fidelity or None", ArgDefault::None, Vary::List, BOTH),
    arg("record_every", "keep every k-th controller sample", ArgDefault::Int(1), Vary::Shared, BOTH),
    arg("n", "the number of runs", ArgDefault::None, Vary::Batch, BATCH),
    arg("threads", "worker threads", ArgDefault::None, Vary::Batch, BATCH),
    arg("simd", "the SIMD path", ArgDefault::None, Vary::Batch, BATCH),
];

/// What the run argument `name` takes, as its errors say.
fn what(name: &str) -> &'static str {
    RUN_ARGUMENTS.iter().find(|a| a.name == name).map_or("a value", |a| a.what)
}

/// ``pneuctl._core.RUN_ARGUMENTS``: a tuple of dicts, one per argument
/// (``name``, ``what``, ``default``, ``required``, ``vary``, ``simulate``,
/// ``simulate_batch``).
pub fn table(py: Python<'_>) -> PyResult<Bound<'_, PyTuple>> {
    let rows = RUN_ARGUMENTS.iter().map(|a| {
        let d = PyDict::new(py);
        d.set_item("name", a.name)?;
        d.set_item("what", a.what)?;
        match a.default {
            ArgDefault::Required | ArgDefault::None => d.set_item("default", py.None())?,
            ArgDefault::Real(v) => d.set_item("default", v)?,
            ArgDefault::Int(v) => d.set_item("default", v)?,
        }
        d.set_item("required", a.default == ArgDefault::Required)?;
        d.set_item("vary", a.vary.name())?;
        d.set_item("simulate", a.simulate)?;
        d.set_item("simulate_batch", a.simulate_batch)?;
        Ok(d)
    });
    PyTuple::new(py, rows.collect::<PyResult<Vec<_>>>()?)
}

/// The inner controller given from Python (a snapshot of it: the run works
/// on its own copy).
fn inner(obj: &Bound<'_, PyAny>) -> PyResult<Option<ValveController>> {
    if let Ok(c) = obj.cast::<PySmc>() {
        return Ok(Some(ValveController::Independent(c.get().ctrl()?.clone())));
    }
    if let Ok(c) = obj.cast::<PyFourWay>() {
        return Ok(Some(ValveController::FourWay(c.get().inner.clone())));
    }
    Ok(None)
}

fn inner_model(i: &ValveController) -> &Params {
    match i {
        ValveController::Independent(c) => c.model(),
        ValveController::FourWay(c) => c.model(),
    }
}

/// A contact law given from Python (a snapshot of it).
fn law(obj: &Bound<'_, PyAny>) -> PyResult<Option<ForceDemand>> {
    if let Ok(l) = obj.cast::<PyContactLaw>() {
        return Ok(Some(ForceDemand::Contact(l.get().law()?.clone())));
    }
    if let Ok(l) = obj.cast::<PyImpedanceLaw>() {
        return Ok(Some(ForceDemand::Impedance(l.get().law()?.clone())));
    }
    Ok(None)
}

/// One value for every run, or one per run.
#[derive(Clone)]
enum PerRun<T> {
    Shared(T),
    Each(Vec<T>),
}

impl<T: Clone> PerRun<T> {
    fn get(&self, i: usize) -> T {
        match self {
            Self::Shared(v) => v.clone(),
            Self::Each(v) => v[i].clone(),
        }
    }

    fn iter(&self) -> Box<dyn Iterator<Item = &T> + '_> {
        match self {
            Self::Shared(v) => Box::new(std::iter::once(v)),
            Self::Each(v) => Box::new(v.iter()),
        }
    }
}

/// A per-run option reduced to its shared value (None when it varies per run).
fn shared_only<T: Copy>(r: &PerRun<Option<T>>) -> PerRun<Option<T>> {
    match r {
        PerRun::Shared(v) => PerRun::Shared(*v),
        PerRun::Each(_) => PerRun::Shared(None),
    }
}

/// The batch size and the argument that set it.
pub type Size = Option<(usize, &'static str)>;

/// Length of a per-run argument, checked against the batch size seen so far.
pub fn agree(n: &mut Size, len: usize, name: &'static str) -> PyResult<()> {
    match *n {
        Some((m, other)) if m != len => Err(input_error(format!(
            "argument {name} has {len} runs but {other} has {m}: every per-run argument must have the same length"
        ))),
        _ => {
            *n = Some((len, name));
            Ok(())
        }
    }
}

/// The items of a per-run sequence (a list or tuple, not text or a
/// mapping), at most [`MAX_RUNS`] of them; None for any other object.
fn sequence<'py>(obj: &Bound<'py, PyAny>, name: &str) -> PyResult<Option<Vec<Bound<'py, PyAny>>>> {
    crate::convert::list_items(obj, Some(name), MAX_RUNS)
}

/// `parse` of one value shared by all runs, or of each item of a sequence
/// (one per run); `parse` returns None for an object of the wrong kind.
fn per_run<'py, T>(
    obj: &Bound<'py, PyAny>,
    name: &'static str,
    what: &str,
    size: &mut Size,
    parse: impl Fn(&Bound<'py, PyAny>) -> PyResult<Option<T>>,
) -> PyResult<PerRun<T>> {
    if let Some(v) = parse(obj)? {
        return Ok(PerRun::Shared(v));
    }
    let Some(items) = sequence(obj, name)? else {
        return Err(type_error(format!(
            "argument '{name}': expected {what}, or a list of them (one per run), got {}",
            type_name(obj)
        )));
    };
    agree(size, items.len(), name)?;
    let mut out = Vec::with_capacity(items.len());
    for (i, item) in items.iter().enumerate() {
        match parse(item) {
            Ok(Some(v)) => out.push(v),
            Ok(None) => {
                return Err(type_error(format!("argument '{name}'[{i}]: expected {what}, got {}", type_name(item))))
            }
            Err(e) => return Err(in_run(i)(e)),
        }
    }
    Ok(PerRun::Each(out))
}

/// A reference or a number, shared or per run.
fn refs(obj: Option<&Bound<'_, PyAny>>, name: &'static str, size: &mut Size) -> PyResult<Option<PerRun<Reference>>> {
    let Some(o) = obj else { return Ok(None) };
    let one = |x: &Bound<'_, PyAny>| -> PyResult<Option<Reference>> {
        if x.is_instance_of::<PyList>() || x.is_instance_of::<PyTuple>() {
            Ok(None)
        } else {
            reference(x, name).map(Some)
        }
    };
    per_run(o, name, what(name), size, one).map(Some)
}

/// Per-run parameter overrides: dict keyword -> (N,) values.
fn overrides(obj: Option<&Bound<'_, PyDict>>, name: &'static str, n: &mut Size) -> PyResult<Vec<(String, Vec<f64>)>> {
    let Some(d) = obj else { return Ok(Vec::new()) };
    let mut out = Vec::new();
    for (k, v) in d.iter() {
        let key: String =
            k.extract().map_err(|_| type_error(format!("argument '{name}': keys must be parameter names")))?;
        // At most one value per run: checked before the values are copied.
        let vals = real_vec_max(&v, Some(&format!("{name}[{key:?}]")), MAX_RUNS)?;
        agree(n, vals.len(), name)?;
        out.push((key, vals));
    }
    Ok(out)
}

fn with_overrides(base: &Params, ov: &[(String, Vec<f64>)], i: usize) -> PyResult<Params> {
    if ov.is_empty() {
        return Ok(base.clone());
    }
    let mut v = *base.values();
    for (k, vals) in ov {
        v.set(k, vals[i]).py()?;
    }
    Params::new(v).py()
}

/// An error of run `i`: the same exception class, its message prefixed
/// with the run (an interrupt passes unchanged).
pub fn in_run(i: usize) -> impl Fn(PyErr) -> PyErr {
    move |e| {
        Python::attach(|py| {
            if e.is_instance_of::<pyo3::exceptions::PyKeyboardInterrupt>(py) {
                return e;
            }
            let msg = e.value(py).str().map_or_else(|_| String::new(), |m| m.to_string());
            PyErr::from_type(e.get_type(py), format!("run {i}: {msg}"))
        })
    }
}

/// A call's runs: its arguments parsed, each shared or per run (the
/// setup of run `i` is [`Runs::setup`]).
pub struct Runs {
    ctrl: PerRun<ValveController>,
    x_ref: Option<PerRun<Reference>>,
    f_ref: Option<PerRun<Reference>>,
    law: Option<PerRun<ForceDemand>>,
    k_ref: Option<PerRun<Reference>>,
    f_ext: Option<PerRun<Reference>>,
    position: Option<PositionController>,
    states: Option<Vec<[f64; 4]>>,
    plant_ov: Vec<(String, Vec<f64>)>,
    model_ov: Vec<(String, Vec<f64>)>,
    k: Option<Vec<[f64; 2]>>,
    phi: Option<Vec<[f64; 2]>>,
    wall: PerRun<Option<Wall>>,
    sensors: PerRun<Option<SensorSpec>>,
    seeds: Option<Vec<u64>>,
    valve_tau: PerRun<Option<f64>>,
    fidelity: PerRun<Fidelity>,
    pub dt_control: f64,
    substeps: usize,
    pub duration: f64,
    pub record_every: usize,
}

impl Runs {
    /// Check that exactly one force-demand source is given.
    fn check_demand(&self) -> PyResult<()> {
        match (&self.x_ref, &self.f_ref, &self.law) {
            (Some(_), None, None) | (None, Some(_), None) | (None, None, Some(_)) => Ok(()),
            _ => Err(input_error(
                "give exactly one of x_ref (position control), f_ref (force control) and force_law (contact)",
            )),
        }
    }

    /// The setup of run `i` on plant parameters `base` (with overrides).
    pub fn setup(&self, base: &Params, i: usize) -> PyResult<Setup> {
        let plant = with_overrides(base, &self.plant_ov, i)?;
        let mut ctrl = self.ctrl.get(i);
        let per_run_ctrl = !self.model_ov.is_empty() || self.k.is_some() || self.phi.is_some();
        if per_run_ctrl {
            match &ctrl {
                ValveController::Independent(c) => {
                    let m = with_overrides(c.model(), &self.model_ov, i)?;
                    let kappa = self.k.as_ref().map_or(c.kappa(), |r| r[i]);
                    let layer = self.phi.as_ref().map_or(c.phi(), |r| r[i]);
                    ctrl = ValveController::Independent(
                        pneuctl_core::SlidingModeController::new(m, kappa, layer, c.mode()).py()?,
                    );
                }
                ValveController::FourWay(_) => {
                    return Err(input_error("per-run model, k and phi apply to a SlidingModeController only"));
                }
            }
        }
        let demand = match (&self.x_ref, &self.f_ref, &self.law) {
            (Some(x), _, _) => {
                let outer = match &self.position {
                    Some(p) => p.clone(),
                    // The default outer loop follows the controller's (possibly per-run) model.
                    None => PositionController::new(inner_model(&ctrl).clone(), 20.0).py()?,
                };
                ForceDemand::Position { outer, x_ref: x.get(i) }
            }
            (None, Some(f), _) => ForceDemand::Direct { f_ref: f.get(i) },
            (None, None, Some(l)) => l.get(i),
            (None, None, None) => return Err(input_error("no force demand")),
        };
        let needs_k = matches!(&ctrl, ValveController::Independent(c) if c.mode() == Mode::Track);
        let k_ref = match &self.k_ref {
            Some(k) => k.get(i),
            None if needs_k => {
                return Err(input_error("k_ref is required in mode \"track\" (a stiffness demand, N/m)"));
            }
            None => Reference::Constant(0.0),
        };
        let mut sensors = self.sensors.get(i);
        if let (Some(seeds), Some(sp)) = (&self.seeds, sensors.as_mut()) {
            sp.seed = seeds[i];
        }
        let initial = self.states.as_ref().map(|r| pneuctl_core::State::new(r[i][0], r[i][1], r[i][2], r[i][3]));
        let s = Setup {
            plant,
            initial,
            ctrl,
            demand,
            k_ref,
            f_ext: self.f_ext.as_ref().map(|r| r.get(i)),
            wall: self.wall.get(i),
            sensors,
            valve_tau: self.valve_tau.get(i),
            fidelity: self.fidelity.get(i),
            dt_control: self.dt_control,
            substeps: self.substeps,
            duration: self.duration,
            record_every: self.record_every,
        };
        s.validate().py()?;
        Ok(s)
    }

    /// A setup from the arguments every run shares (per-run ones left at
    /// neutral values, per-run controllers and laws at their first): its
    /// check blames the shared arguments alone, so an error there is not
    /// said to be a run's.
    pub fn probe(&self, base: &Params) -> PyResult<Setup> {
        let neutral = |r: &Option<PerRun<Reference>>| match r {
            Some(PerRun::Shared(v)) => Some(PerRun::Shared(v.clone())),
            Some(PerRun::Each(_)) => Some(PerRun::Shared(Reference::Constant(0.0))),
            None => None,
        };
        let probe = Runs {
            ctrl: PerRun::Shared(self.ctrl.get(0)),
            x_ref: neutral(&self.x_ref),
            f_ref: neutral(&self.f_ref),
            law: self.law.as_ref().map(|l| PerRun::Shared(l.get(0))),
            k_ref: neutral(&self.k_ref).or(Some(PerRun::Shared(Reference::Constant(0.0)))),
            f_ext: neutral(&self.f_ext),
            position: self.position.clone(),
            states: None,
            plant_ov: Vec::new(),
            model_ov: Vec::new(),
            k: None,
            phi: None,
            wall: shared_only(&self.wall),
            sensors: shared_only(&self.sensors),
            seeds: None,
            valve_tau: shared_only(&self.valve_tau),
            fidelity: match &self.fidelity {
                PerRun::Shared(f) => PerRun::Shared(*f),
                PerRun::Each(_) => PerRun::Shared(Fidelity::default()),
            },
            dt_control: self.dt_control,
            substeps: self.substeps,
            duration: self.duration,
            record_every: self.record_every,
        };
        probe.setup(base, 0)
    }

    /// A `PneuctlWarning` when a position reference leaves the stroke
    /// (once per call, for the first run whose reference does); whether it
    /// warned.
    pub fn warn_stroke(&self, py: Python<'_>, base: &Params) -> PyResult<bool> {
        let Some(x) = &self.x_ref else { return Ok(false) };
        let h = base.half_stroke();
        for (i, r) in x.iter().enumerate() {
            let (lo, hi) = r.range();
            if lo < -h || hi > h {
                let run = if matches!(x, PerRun::Each(_)) { format!(" (run {i})") } else { String::new() };
                crate::errors::warn_stroke(py, &format!("x_ref{run}"), [lo, hi], h, false)?;
                return Ok(true);
            }
        }
        Ok(false)
    }
}

/// A call's arguments as Python gave them (the ones PyO3 converted, and
/// the others as objects), before [`RunArgs::parse`].
pub struct RunArgs<'a, 'py> {
    pub controller: &'a Bound<'py, PyAny>,
    pub duration: f64,
    pub k_ref: Option<&'a Bound<'py, PyAny>>,
    pub x_ref: Option<&'a Bound<'py, PyAny>>,
    pub f_ref: Option<&'a Bound<'py, PyAny>>,
    pub force_law: Option<&'a Bound<'py, PyAny>>,
    pub position: Option<&'a Bound<'py, PyPosition>>,
    pub dt_control: f64,
    pub substeps: i64,
    /// `simulate`'s one initial state
    pub state: Option<&'a Bound<'py, PyAny>>,
    pub states: Option<&'a Bound<'py, PyAny>>,
    pub plant: Option<&'a Bound<'py, PyDict>>,
    pub model: Option<&'a Bound<'py, PyDict>>,
    pub k: Option<&'a Bound<'py, PyAny>>,
    pub phi: Option<&'a Bound<'py, PyAny>>,
    pub f_ext: Option<&'a Bound<'py, PyAny>>,
    pub wall: Option<Wall>,
    pub walls: Option<&'a Bound<'py, PyAny>>,
    pub sensors: Option<&'a Bound<'py, PyAny>>,
    pub seeds: Option<&'a Bound<'py, PyAny>>,
    pub valve_time_constant: Option<&'a Bound<'py, PyAny>>,
    pub fidelity: Option<&'a Bound<'py, PyAny>>,
    pub record_every: i64,
}

impl<'py> RunArgs<'_, 'py> {
    /// Every argument checked and converted, shared or per run; `size` is
    /// the batch size and the argument that set it (for `simulate`,
    /// `Some((1, "simulate"))`), updated by every per-run argument. A
    /// `simulate` call (`single`) takes one valve time constant, not an array.
    pub fn parse(&self, py: Python<'py>, size: &mut Size, single: bool) -> PyResult<Runs> {
        let ctrl = per_run(self.controller, "controller", what("controller"), size, inner)?;
        let law = self.force_law.map(|o| per_run(o, "force_law", what("force_law"), size, law)).transpose()?;
        let sensors = match self.sensors {
            None => PerRun::Shared(None),
            Some(o) => per_run(o, "sensors", what("sensors"), size, |x| {
                if x.is_none() {
                    Ok(Some(None))
                } else {
                    Ok(x.cast::<PySensors>().ok().map(|s| Some(s.get().inner)))
                }
            })?,
        };
        let valve_tau = match self.valve_time_constant {
            None => PerRun::Shared(None),
            Some(o) if o.is_none() => PerRun::Shared(None),
            Some(o) if single => PerRun::Shared(Some(crate::convert::real(o, "valve_time_constant")?)),
            Some(o) => {
                if let Ok(v) = crate::convert::real(o, "valve_time_constant") {
                    PerRun::Shared(Some(v))
                } else {
                    let v = real_vec_max(o, Some("valve_time_constant"), MAX_RUNS)?;
                    agree(size, v.len(), "valve_time_constant")?;
                    PerRun::Each(v.into_iter().map(Some).collect())
                }
            }
        };
        let mut runs = Runs {
            ctrl,
            x_ref: refs(self.x_ref, "x_ref", size)?,
            f_ref: refs(self.f_ref, "f_ref", size)?,
            law,
            k_ref: refs(self.k_ref, "k_ref", size)?,
            f_ext: refs(self.f_ext, "f_ext", size)?,
            position: self.position.map(|p| p.get().inner.clone()),
            states: None,
            plant_ov: Vec::new(),
            model_ov: Vec::new(),
            k: None,
            phi: None,
            wall: PerRun::Shared(self.wall),
            sensors,
            seeds: None,
            valve_tau,
            fidelity: PerRun::Shared(Fidelity::default()),
            dt_control: self.dt_control,
            substeps: crate::convert::count(self.substeps, "substeps")?,
            duration: self.duration,
            record_every: usize::try_from(self.record_every).map_err(|_| {
                input_error(format!(
                    "argument record_every = {} is invalid: must be an integer >= 0",
                    self.record_every
                ))
            })?,
        };
        runs.check_demand()?;
        if let Some(s) = self.state {
            runs.states = Some(vec![crate::convert::state(s)?.to_array()]);
        }
        if let Some(o) = self.states {
            let r = real_rows::<4>(o, "states", MAX_RUNS)?;
            agree(size, r.len(), "states")?;
            runs.states = Some(r);
        }
        for (o, name, slot) in [(self.k, "k", &mut runs.k), (self.phi, "phi", &mut runs.phi)] {
            if let Some(o) = o {
                let r = real_rows::<2>(o, name, MAX_RUNS)?;
                agree(size, r.len(), name)?;
                *slot = Some(r);
            }
        }
        if let Some(o) = self.fidelity {
            runs.fidelity = per_run(o, "fidelity", what("fidelity"), size, |x| {
                if x.is_none() {
                    Ok(Some(Fidelity::default()))
                } else {
                    Ok(x.cast::<PyFidelity>().ok().map(|f| f.get().inner))
                }
            })?;
        }
        runs.plant_ov = overrides(self.plant, "plant", size)?;
        runs.model_ov = overrides(self.model, "model", size)?;
        if let Some(o) = self.walls {
            if self.wall.is_some() {
                return Err(input_error("give wall (shared) or walls (per run), not both"));
            }
            runs.wall = walls(o, size)?;
        }
        if let Some(o) = self.seeds {
            let v = seeds(py, o)?;
            agree(size, v.len(), "seeds")?;
            if runs.sensors.iter().any(Option::is_none) {
                return Err(input_error("argument seeds needs sensors (the seeds replace the sensors' noise seed)"));
            }
            runs.seeds = Some(v);
        }
        Ok(runs)
    }
}

/// Per-run walls: an (N, 3) or (N, 5) array.
fn walls(o: &Bound<'_, PyAny>, size: &mut Size) -> PyResult<PerRun<Option<Wall>>> {
    use numpy::{PyArrayMethods, PyUntypedArrayMethods};
    let a = crate::convert::real_array_max(o, Some("walls"), MAX_RUNS * 5)?;
    let shape = a.shape().to_vec();
    let cols = match shape[..] {
        [_, c] if c == 3 || c == 5 => c,
        _ => {
            return Err(input_error(format!(
                "argument 'walls': expected shape (N, 3) (x_wall, k_env, b_env) or (N, 5) (with amplitude, \
                 freq), got {shape:?}"
            )))
        }
    };
    let flat = real_vec_max(&a.reshape([shape[0] * cols])?.into_any(), Some("walls"), MAX_RUNS * 5)?;
    agree(size, shape[0], "walls")?;
    let mut each = Vec::with_capacity(shape[0]);
    for (i, row) in flat.chunks_exact(cols).enumerate() {
        each.push(Some(wall_from(row, "walls").map_err(in_run(i))?));
    }
    Ok(PerRun::Each(each))
}

/// Per-run noise seeds: a sequence or array of integers.
fn seeds(py: Python<'_>, o: &Bound<'_, PyAny>) -> PyResult<Vec<u64>> {
    // An integer array as Python ints: through the float intake a seed
    // above 2**53 would lose its low bits (and the run its noise).
    crate::convert::check_len(o, Some("seeds"), MAX_RUNS)?;
    let listed = match o.getattr("dtype").and_then(|d| d.getattr("kind")).map(|k| k.to_string()) {
        Ok(kind) if kind == "i" || kind == "u" => Some(o.call_method0("tolist")?),
        _ => None,
    };
    let o = listed.as_ref().unwrap_or(o);
    let items = match sequence(o, "seeds")? {
        Some(items) => Ok(items),
        None => crate::convert::real_array_max(o, Some("seeds"), MAX_RUNS)
            .and_then(|a| a.try_iter()?.collect::<PyResult<Vec<_>>>()),
    };
    let items = items.map_err(|_| type_error("argument 'seeds': expected a sequence of integer seeds"))?;
    let mut v = crate::convert::try_vec(items.len(), Some("seeds"))?;
    for item in &items {
        // A float array from the intake holds whole numbers: take them as ints.
        let as_int = match item.extract::<f64>() {
            Ok(f) if item.cast::<pyo3::types::PyInt>().is_err() && f.fract() == 0.0 && f >= 0.0 => {
                pyo3::types::PyInt::new(py, f as u64).into_any()
            }
            _ => item.clone(),
        };
        v.push(crate::convert::seed(&as_int, Some("seeds"))?);
    }
    Ok(v)
}

impl Runs {
    /// The batch size from `size`, within [1, MAX_RUNS].
    pub fn count(size: Size) -> PyResult<usize> {
        let Some((count, size_from)) = size else {
            return Err(input_error(
                "give the batch size: n, or per-run arguments (states, plant, model, k, phi, walls, seeds, lists of \
                 controllers, laws or references)",
            ));
        };
        if count == 0 {
            return Err(input_error(format!("argument {size_from} gives 0 runs: a batch needs at least 1 run")));
        }
        if count > MAX_RUNS {
            return Err(input_error(format!(
                "argument {size_from} gives {count} runs: at most {MAX_RUNS} per call (split the sweep, or use \
                 pneuctl.sweep)"
            )));
        }
        Ok(count)
    }
}
