//! `pneuctl._core.simulate` and `simulate_batch`: closed loops run in Rust
//! with the GIL released, stoppable with Ctrl-C.
//!
//! A single run polls Python for signals every few milliseconds of work
//! (reattaching briefly); a batch runs on its worker threads while the
//! calling thread waits with the GIL released and polls for signals, and on
//! Ctrl-C clears the batch's flag so that every run stops within a slice.
//! Result arrays are built only after the loop, never with an exception
//! pending.

use std::sync::atomic::AtomicBool;
use std::sync::Mutex;

use numpy::{PyArray1, PyArrayMethods, PyUntypedArrayMethods};
use pneuctl_core::batch::{check_batch_size, simulate_batch_record, MAX_RUNS};
use pneuctl_core::control::PositionController;
use pneuctl_core::fidelity::Fidelity;
use pneuctl_core::plant::Wall;
use pneuctl_core::sensors::SensorSpec;
use pneuctl_core::sim::{simulate_polled, ForceDemand, Record, Row, Setup, Trace, ValveController};
use pneuctl_core::{Mode, Params, Reference, SimdPath, State};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};

use crate::contact::{PyContactLaw, PyFourWay, PyImpedanceLaw, PySensors};
use crate::control::{reference, PyPosition, PySmc};
use crate::convert::{
    arg_class, arg_int, arg_opt_class, arg_opt_dict, arg_opt_int, arg_opt_wall, arg_real, real_rows, real_vec_max,
    type_name, wall_from,
};
use crate::errors::{input_error, type_error, IntoPyResult};
use crate::fidelity::PyFidelity;
use crate::params::PyParams;
use crate::plant::{interrupted, signals_ok, watched};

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
type Size = Option<(usize, &'static str)>;

/// Length of a per-run argument, checked against the batch size seen so far.
fn agree(n: &mut Size, len: usize, name: &'static str) -> PyResult<()> {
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
    per_run(o, name, "a Reference or a number", size, one).map(Some)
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
fn in_run(i: usize) -> impl Fn(PyErr) -> PyErr {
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

/// The parsed arguments of a call, shared or per run.
struct Calls {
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
    dt_control: f64,
    substeps: usize,
    duration: f64,
    record_every: usize,
}

impl Calls {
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
    fn setup(&self, base: &Params, i: usize) -> PyResult<Setup> {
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
    fn probe(&self, base: &Params) -> PyResult<Setup> {
        let neutral = |r: &Option<PerRun<Reference>>| match r {
            Some(PerRun::Shared(v)) => Some(PerRun::Shared(v.clone())),
            Some(PerRun::Each(_)) => Some(PerRun::Shared(Reference::Constant(0.0))),
            None => None,
        };
        let probe = Calls {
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
    fn warn_stroke(&self, py: Python<'_>, base: &Params) -> PyResult<bool> {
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

#[allow(clippy::too_many_arguments)]
fn parse<'py>(
    controller: &Bound<'py, PyAny>,
    duration: f64,
    k_ref: Option<&Bound<'py, PyAny>>,
    x_ref: Option<&Bound<'py, PyAny>>,
    f_ref: Option<&Bound<'py, PyAny>>,
    force_law: Option<&Bound<'py, PyAny>>,
    position: Option<&Bound<'py, PyPosition>>,
    dt_control: f64,
    substeps: i64,
    f_ext: Option<&Bound<'py, PyAny>>,
    sensors: Option<&Bound<'py, PyAny>>,
    valve_time_constant: Option<&Bound<'py, PyAny>>,
    record_every: i64,
    size: &mut Size,
) -> PyResult<Calls> {
    let ctrl = per_run(controller, "controller", "a SlidingModeController or a FourWayForceController", size, inner)?;
    let law =
        force_law.map(|o| per_run(o, "force_law", "a ContactForceLaw or an ImpedanceLaw", size, law)).transpose()?;
    let sensors = match sensors {
        None => PerRun::Shared(None),
        Some(o) => per_run(o, "sensors", "a Sensors or None", size, |x| {
            if x.is_none() {
                Ok(Some(None))
            } else {
                Ok(x.cast::<PySensors>().ok().map(|s| Some(s.get().inner)))
            }
        })?,
    };
    let valve_tau = match valve_time_constant {
        None => PerRun::Shared(None),
        Some(o) if o.is_none() => PerRun::Shared(None),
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
    let calls = Calls {
        ctrl,
        x_ref: refs(x_ref, "x_ref", size)?,
        f_ref: refs(f_ref, "f_ref", size)?,
        law,
        k_ref: refs(k_ref, "k_ref", size)?,
        f_ext: refs(f_ext, "f_ext", size)?,
        position: position.map(|p| p.get().inner.clone()),
        states: None,
        plant_ov: Vec::new(),
        model_ov: Vec::new(),
        k: None,
        phi: None,
        wall: PerRun::Shared(None),
        sensors,
        seeds: None,
        valve_tau,
        fidelity: PerRun::Shared(Fidelity::default()),
        dt_control,
        substeps: crate::convert::count(substeps, "substeps")?,
        duration,
        record_every: usize::try_from(record_every).map_err(|_| {
            input_error(format!("argument record_every = {record_every} is invalid: must be an integer >= 0"))
        })?,
    };
    calls.check_demand()?;
    Ok(calls)
}

/// The trace's columns, passed to `$put` as `f64 columns; bool columns`.
macro_rules! trace_columns {
    ($put:ident) => {
        $put!(
            t, x, v, p_a, p_b, x_d, f, f_d, k, k_d, k_min, k_max, area_a, area_b, mdot_a, mdot_b, f_env, x_meas,
            v_meas, f_meas, f_env_peak, contact_losses; saturated, infeasible
        )
    };
}

/// The trace as a dict of numpy arrays (moved, not copied).
fn trace_dict<'py>(py: Python<'py>, tr: Trace, dt_sample: f64) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let fs = tr.final_state;
    macro_rules! put {
        ($($f:ident),*; $($b:ident),*) => {
            $( d.set_item(stringify!($f), PyArray1::from_vec(py, tr.$f))?; )*
            $( d.set_item(stringify!($b), PyArray1::from_vec(py, tr.$b))?; )*
        };
    }
    if !tr.k_true.is_empty() {
        d.set_item("t_a", PyArray1::from_vec(py, tr.t_a))?;
        d.set_item("t_b", PyArray1::from_vec(py, tr.t_b))?;
        d.set_item("z", PyArray1::from_vec(py, tr.z))?;
        d.set_item("k_true", PyArray1::from_vec(py, tr.k_true))?;
    }
    trace_columns!(put);
    d.set_item("final_state", (fs.x, fs.v, fs.p_a, fs.p_b))?;
    d.set_item("dt_sample", dt_sample)?;
    Ok(d)
}

/// Run one closed loop in Rust (GIL released, Ctrl-C stops it); see
/// ``pneuctl.simulate``.
#[pyfunction]
#[pyo3(signature = (params, controller, *, duration, k_ref = None, x_ref = None, f_ref = None, force_law = None,
                    position = None, dt_control = 1e-3, substeps = 10, state = None, f_ext = None, wall = None,
                    sensors = None, valve_time_constant = None, fidelity = None, record_every = 1))]
#[allow(clippy::too_many_arguments)]
pub fn simulate<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = arg_class::<PyParams>)] params: Bound<'_, PyParams>,
    controller: &Bound<'py, PyAny>,
    #[pyo3(from_py_with = arg_real)] duration: f64,
    k_ref: Option<&Bound<'py, PyAny>>,
    x_ref: Option<&Bound<'py, PyAny>>,
    f_ref: Option<&Bound<'py, PyAny>>,
    force_law: Option<&Bound<'py, PyAny>>,
    #[pyo3(from_py_with = arg_opt_class::<PyPosition>)] position: Option<Bound<'py, PyPosition>>,
    #[pyo3(from_py_with = arg_real)] dt_control: f64,
    #[pyo3(from_py_with = arg_int)] substeps: i64,
    state: Option<&Bound<'py, PyAny>>,
    f_ext: Option<&Bound<'py, PyAny>>,
    #[pyo3(from_py_with = arg_opt_wall)] wall: Option<Wall>,
    #[pyo3(from_py_with = arg_opt_class::<PySensors>)] sensors: Option<Bound<'py, PySensors>>,
    #[pyo3(from_py_with = arg_opt_real_loose)] valve_time_constant: Option<f64>,
    #[pyo3(from_py_with = arg_opt_class::<PyFidelity>)] fidelity: Option<Bound<'py, PyFidelity>>,
    #[pyo3(from_py_with = arg_int)] record_every: i64,
) -> PyResult<Bound<'py, PyDict>> {
    let params = params.get();
    let mut size: Size = Some((1, "simulate"));
    let mut calls = parse(
        controller,
        duration,
        k_ref,
        x_ref,
        f_ref,
        force_law,
        position.as_ref(),
        dt_control,
        substeps,
        f_ext,
        sensors.as_ref().map(Bound::as_any),
        None,
        record_every,
        &mut size,
    )?;
    calls.wall = PerRun::Shared(wall);
    calls.valve_tau = PerRun::Shared(valve_time_constant);
    calls.fidelity = PerRun::Shared(fidelity.map_or_else(Fidelity::default, |f| f.get().inner));
    calls.states = state.map(|s| crate::convert::state(s).map(|s| [s.to_array()])).transpose()?.map(Vec::from);
    let slipped = calls.warn_stroke(py, &params.0)?;
    let s = calls.setup(&params.0, 0)?;
    warn_duration(py, s.duration, s.dt_control)?;
    let dt_sample = s.dt_control * s.record_every.max(1) as f64;
    let slot = Mutex::new(None);
    let tr = py.detach(|| simulate_polled(&s, &mut || signals_ok(&slot)));
    let tr = tr.map_err(|e| interrupted(e, &slot))?;
    if let Some(msg) = band_slip(&tr.k_d, &tr.k_min, &tr.k_max).filter(|_| !slipped && tracks(&s)) {
        crate::errors::warn(py, &msg)?;
    }
    trace_dict(py, tr, dt_sample)
}

/// Longest plausible run, s of simulated time: the project's runs last
/// seconds; a duration past this is most likely milliseconds given as
/// seconds (6000 for 6 s is six million samples at 1 kHz).
pub const DURATION_PLAUSIBLE: f64 = 1000.0;

/// A `PneuctlWarning` for a run longer than [`DURATION_PLAUSIBLE`].
fn warn_duration(py: Python<'_>, duration: f64, dt_control: f64) -> PyResult<()> {
    use pneuctl_core::error::g;
    if duration > DURATION_PLAUSIBLE {
        let msg = format!(
            "duration = {} s is {} controller samples, more than {} s of simulated time: ms given as s?",
            g(duration),
            g((duration / dt_control).round()),
            g(DURATION_PLAUSIBLE)
        );
        return crate::errors::warn(py, &msg);
    }
    Ok(())
}

/// Whether run `s` follows a stiffness demand (an independent-valve
/// controller in mode "track"; the other modes and the 4-way valve set no
/// k_d of the user's).
fn tracks(s: &Setup) -> bool {
    matches!(&s.ctrl, ValveController::Independent(c) if c.mode() == Mode::Track)
}

/// The likely slip behind a stiffness demand outside the feasible band at
/// every recorded sample (`k_d`, `k_min`, `k_max` of one run, N/m): the
/// controller then only ever clamps it to the band, so the demand is most
/// likely in the wrong unit or beyond this actuator. None when the demand
/// was inside the band at least once, or there is no band (NaN: a 4-way
/// valve, or the min/max stiffness modes' k_d) or no sample.
fn band_slip(k_d: &[f64], k_min: &[f64], k_max: &[f64]) -> Option<String> {
    use pneuctl_core::error::g;
    let n = k_d.len().min(k_min.len()).min(k_max.len());
    if n == 0 {
        return None;
    }
    let (mut d_lo, mut d_hi, mut b_lo, mut b_hi) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for i in 0..n {
        let (d, lo, hi) = (k_d[i], k_min[i], k_max[i]);
        // NaN anywhere (no band, no demand) or the demand inside: no slip.
        if !(d.is_finite() && lo.is_finite() && hi.is_finite()) || (d >= lo && d <= hi) {
            return None;
        }
        (d_lo, d_hi, b_lo, b_hi) = (d_lo.min(d), d_hi.max(d), b_lo.min(lo), b_hi.max(hi));
    }
    let slip = if d_lo > b_hi {
        "above anything this actuator reaches on this run (the band rises with the chamber pressures)"
    } else if d_hi < b_lo {
        "below anything this actuator reaches on this run: kN/m given as N/m?"
    } else {
        "outside it whenever it was demanded"
    };
    Some(format!(
        "k_d (within [{}, {}] N/m) was outside the feasible stiffness band [k_min, k_max] (within [{}, {}] N/m) at \
         every recorded sample, so the controller only ever clamped it to the band: {slip}",
        g(d_lo),
        g(d_hi),
        g(b_lo),
        g(b_hi)
    ))
}

/// The SIMD path a batch takes: `simd` if given (a name, see
/// [`SimdPath::parse`]; a path this CPU lacks is an error), else the default
/// ([`SimdPath::from_env`]).
pub(crate) fn simd_path(simd: Option<&Bound<'_, PyAny>>) -> PyResult<SimdPath> {
    match simd {
        None => SimdPath::from_env().py(),
        Some(o) if o.is_none() => SimdPath::from_env().py(),
        Some(o) => {
            let name: String = o.extract().map_err(|_| {
                type_error(format!("argument 'simd': expected a path name (str), got {}", type_name(o)))
            })?;
            SimdPath::parse(&name).and_then(SimdPath::checked).py()
        }
    }
}

/// The SIMD paths ``simulate_batch`` can take on this CPU.
///
/// Returns:
///     dict: ``"available"``, the path names narrowest first (``"scalar"``,
///     ``"sse2"``, then ``"avx2"`` and ``"avx512"`` where the CPU has them);
///     ``"default"``, the one a batch takes unless told (the
///     ``PNEUCTL_SIMD`` environment variable, else the widest);
///     ``"runs"``, for each path, how many runs it steps side by side.
#[pyfunction]
pub fn simd_paths(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let available: Vec<SimdPath> = SimdPath::ALL.into_iter().filter(|p| p.available()).collect();
    let d = PyDict::new(py);
    d.set_item("available", available.iter().map(|p| p.name()).collect::<Vec<_>>())?;
    d.set_item("default", SimdPath::from_env().py()?.name())?;
    let runs = PyDict::new(py);
    for p in &available {
        runs.set_item(p.name(), p.group())?;
    }
    d.set_item("runs", runs)?;
    Ok(d)
}

/// The cores this process may run on (1 if unknown): the most worker
/// threads a batch starts.
pub(crate) fn available_cores() -> usize {
    std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
}

/// [`crate::convert::arg_opt_real`], named for `simulate`'s valve lag.
fn arg_opt_real_loose(obj: &Bound<'_, PyAny>) -> PyResult<Option<f64>> {
    crate::convert::arg_opt_real(obj)
}

/// Run N independent closed loops in parallel (rayon, GIL released,
/// Ctrl-C stops them all); see ``pneuctl.simulate_batch``.
#[pyfunction]
#[pyo3(signature = (params, controller, *, duration, k_ref = None, x_ref = None, f_ref = None, force_law = None,
                    position = None, dt_control = 1e-3, substeps = 10, states = None, plant = None, model = None,
                    k = None, phi = None, f_ext = None, wall = None, walls = None, sensors = None, seeds = None,
                    valve_time_constant = None, fidelity = None, record_every = 1, n = None, threads = None,
                    simd = None))]
#[allow(clippy::too_many_arguments, clippy::too_many_lines)]
pub fn simulate_batch<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = arg_class::<PyParams>)] params: Bound<'_, PyParams>,
    controller: &Bound<'py, PyAny>,
    #[pyo3(from_py_with = arg_real)] duration: f64,
    k_ref: Option<&Bound<'py, PyAny>>,
    x_ref: Option<&Bound<'py, PyAny>>,
    f_ref: Option<&Bound<'py, PyAny>>,
    force_law: Option<&Bound<'py, PyAny>>,
    #[pyo3(from_py_with = arg_opt_class::<PyPosition>)] position: Option<Bound<'py, PyPosition>>,
    #[pyo3(from_py_with = arg_real)] dt_control: f64,
    #[pyo3(from_py_with = arg_int)] substeps: i64,
    states: Option<&Bound<'py, PyAny>>,
    #[pyo3(from_py_with = arg_opt_dict)] plant: Option<Bound<'py, PyDict>>,
    #[pyo3(from_py_with = arg_opt_dict)] model: Option<Bound<'py, PyDict>>,
    k: Option<&Bound<'py, PyAny>>,
    phi: Option<&Bound<'py, PyAny>>,
    f_ext: Option<&Bound<'py, PyAny>>,
    #[pyo3(from_py_with = arg_opt_wall)] wall: Option<Wall>,
    walls: Option<&Bound<'py, PyAny>>,
    sensors: Option<&Bound<'py, PyAny>>,
    seeds: Option<&Bound<'py, PyAny>>,
    valve_time_constant: Option<&Bound<'py, PyAny>>,
    fidelity: Option<&Bound<'py, PyAny>>,
    #[pyo3(from_py_with = arg_int)] record_every: i64,
    #[pyo3(from_py_with = arg_opt_int)] n: Option<i64>,
    #[pyo3(from_py_with = arg_opt_int)] threads: Option<i64>,
    simd: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let params = params.get();
    let path = simd_path(simd)?;
    let n = n.map(|m| crate::convert::count(m, "n")).transpose()?;
    let threads = threads
        .map(|m| {
            crate::convert::count(m, "threads").and_then(|t| {
                if t > pneuctl_core::sim::MAX_THREADS {
                    Err(input_error(format!(
                        "argument threads = {t} is invalid: must be an integer within [1, {}]",
                        pneuctl_core::sim::MAX_THREADS
                    )))
                } else {
                    Ok(t)
                }
            })
        })
        .transpose()?;
    let mut size: Size = n.map(|m| (m, "n"));
    let mut calls = parse(
        controller,
        duration,
        k_ref,
        x_ref,
        f_ref,
        force_law,
        position.as_ref(),
        dt_control,
        substeps,
        f_ext,
        sensors,
        valve_time_constant,
        record_every,
        &mut size,
    )?;
    if let Some(o) = states {
        let r = real_rows::<4>(o, "states", MAX_RUNS)?;
        agree(&mut size, r.len(), "states")?;
        calls.states = Some(r);
    }
    for (o, name, slot) in [(k, "k", &mut calls.k), (phi, "phi", &mut calls.phi)] {
        if let Some(o) = o {
            let r = real_rows::<2>(o, name, MAX_RUNS)?;
            agree(&mut size, r.len(), name)?;
            *slot = Some(r);
        }
    }
    if let Some(o) = fidelity {
        calls.fidelity = per_run(o, "fidelity", "a Fidelity or None", &mut size, |x| {
            if x.is_none() {
                Ok(Some(Fidelity::default()))
            } else {
                Ok(x.cast::<PyFidelity>().ok().map(|f| f.get().inner))
            }
        })?;
    }
    calls.plant_ov = overrides(plant.as_ref(), "plant", &mut size)?;
    calls.model_ov = overrides(model.as_ref(), "model", &mut size)?;
    calls.wall = match (wall, walls) {
        (Some(_), Some(_)) => return Err(input_error("give wall (shared) or walls (per run), not both")),
        (w, None) => PerRun::Shared(w),
        (None, Some(o)) => {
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
            agree(&mut size, shape[0], "walls")?;
            let mut each = Vec::with_capacity(shape[0]);
            for (i, row) in flat.chunks_exact(cols).enumerate() {
                each.push(Some(wall_from(row, "walls").map_err(in_run(i))?));
            }
            PerRun::Each(each)
        }
    };
    if let Some(o) = seeds {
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
        agree(&mut size, v.len(), "seeds")?;
        if calls.sensors.iter().any(Option::is_none) {
            return Err(input_error("argument seeds needs sensors (the seeds replace the sensors' noise seed)"));
        }
        calls.seeds = Some(v);
    }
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
    // The shared arguments are checked once, on run 0, before anything is
    // allocated for the outputs; an error there is not blamed on a run.
    let probe = calls.probe(&params.0)?;
    let t_len = probe.recorded(probe.check().py()?);
    check_batch_size(count, count.saturating_mul(t_len), calls.record_every).py()?;
    // One warning per slip: a reference past the stroke puts the piston on
    // an end stop, whose stiffness band then says nothing more.
    let slipped = calls.warn_stroke(py, &params.0)?;
    warn_duration(py, calls.duration, calls.dt_control)?;
    let mut setups = Vec::with_capacity(count);
    for i in 0..count {
        setups.push(calls.setup(&params.0, i).map_err(in_run(i))?);
    }
    let dt_sample = calls.dt_control * calls.record_every.max(1) as f64;
    // The fidelity columns, for every run, when any run has an option on.
    let extended = setups.iter().any(|s| !s.fidelity.is_off());
    let temps: Vec<f64> = setups.iter().map(|s| s.plant.t).collect();
    let mut out = Stacked::zeros(setups.len(), t_len, extended)?;
    let mut rows = out.rows(&temps);
    // No more threads than runs or cores: more would only wait (1,024
    // threads for 4 runs started about 880 OS threads).
    let threads = threads.map(|t| t.min(count).min(available_cores()));
    let go = AtomicBool::new(true);
    let slot = Mutex::new(None);
    let results = py.detach(|| {
        watched(&go, &slot, || simulate_batch_record(&setups, &mut rows, threads, &go, path))
            .unwrap_or_else(|| Err(pneuctl_core::CoreError::arg("threads", 0.0, "worker threads that do not panic")))
    });
    drop(rows);
    let results = results.map_err(|e| interrupted(e, &slot))?;
    if let Some(e) = slot.lock().ok().and_then(|mut s| s.take()) {
        return Err(e);
    }
    for (i, r) in results.into_iter().enumerate() {
        r.py().map_err(in_run(i))?;
    }
    for i in (0..count).filter(|&i| !slipped && tracks(&setups[i])) {
        if let Some(msg) = band_slip(out.column("k_d", i), out.column("k_min", i), out.column("k_max", i)) {
            crate::errors::warn(py, &format!("run {i}: {msg}"))?;
            break;
        }
    }
    out.into_dict(py, dt_sample)
}

macro_rules! f64_names {
    ($($f:ident),*; $($b:ident),*) => { [$(stringify!($f)),*] };
}
macro_rules! bool_names {
    ($($f:ident),*; $($b:ident),*) => { [$(stringify!($b)),*] };
}
/// Names of the f64 and the bool trace columns, in `trace_columns!` order.
const F64_COLUMNS: &[&str] = &trace_columns!(f64_names);
const BOOL_COLUMNS: &[&str] = &trace_columns!(bool_names);
/// The fidelity runs' extra columns (the batch has them when any run does).
const EXT_COLUMNS: [&str; 4] = ["t_a", "t_b", "z", "k_true"];

/// The batch's output: one flat (N x T) buffer per trace column and the
/// (N x 4) final states, filled in place by the runs (in parallel) and then
/// handed to numpy without a copy.
struct Stacked {
    n: usize,
    t: usize,
    f64s: Vec<Vec<f64>>,
    bools: Vec<Vec<bool>>,
    /// [`EXT_COLUMNS`], or empty
    ext: Vec<Vec<f64>>,
    finals: Vec<f64>,
}

/// One run's rows of [`Stacked`], written by the run as it records.
struct RunRows<'a> {
    f64s: Vec<&'a mut [f64]>,
    bools: Vec<&'a mut [bool]>,
    ext: Vec<&'a mut [f64]>,
    /// the run's plant temperature T, K: a default-plant run's T_a, T_b
    temp: f64,
    fin: &'a mut [f64],
    /// samples recorded so far
    next: usize,
}

impl Stacked {
    /// Zeroed buffers (the allocator maps zero pages lazily: the pages are
    /// first touched by the worker that fills them), allocated fallibly: a
    /// `MemoryError` when they do not fit (a memory-capped worker), never
    /// an abort.
    fn zeros(n: usize, t: usize, extended: bool) -> PyResult<Self> {
        fn zeroed<T: Clone + Default>(len: usize) -> PyResult<Vec<T>> {
            let mut v = crate::convert::try_vec(len, Some("duration"))?;
            v.resize(len, T::default());
            Ok(v)
        }
        let cells = n.saturating_mul(t);
        let f64s = F64_COLUMNS.iter().map(|_| zeroed(cells)).collect::<PyResult<_>>()?;
        let bools = BOOL_COLUMNS.iter().map(|_| zeroed(cells)).collect::<PyResult<_>>()?;
        let ext =
            if extended { EXT_COLUMNS.iter().map(|_| zeroed(cells)).collect::<PyResult<_>>()? } else { Vec::new() };
        Ok(Self { n, t, f64s, bools, ext, finals: zeroed(n.saturating_mul(4))? })
    }

    /// Run `i`'s recorded samples of the f64 column `name`.
    fn column(&self, name: &str, i: usize) -> &[f64] {
        let j = F64_COLUMNS.iter().position(|c| *c == name).unwrap_or(0);
        self.f64s.get(j).and_then(|c| c.get(i * self.t..(i + 1) * self.t)).unwrap_or(&[])
    }

    /// Each run's disjoint rows, in run order (`temps`: each run's plant T).
    fn rows(&mut self, temps: &[f64]) -> Vec<RunRows<'_>> {
        fn split<'a, T>(
            rows: &mut [RunRows<'a>],
            col: &'a mut [T],
            t: usize,
            pick: for<'r> fn(&'r mut RunRows<'a>) -> &'r mut Vec<&'a mut [T]>,
        ) {
            if t == 0 {
                for r in rows.iter_mut() {
                    pick(r).push(&mut []);
                }
            } else {
                for (r, c) in rows.iter_mut().zip(col.chunks_mut(t)) {
                    pick(r).push(c);
                }
            }
        }
        let t = self.t;
        let mut rows: Vec<RunRows<'_>> = self
            .finals
            .chunks_mut(4)
            .zip(temps)
            .map(|(fin, &temp)| RunRows {
                f64s: Vec::with_capacity(F64_COLUMNS.len()),
                bools: Vec::with_capacity(BOOL_COLUMNS.len()),
                ext: Vec::with_capacity(EXT_COLUMNS.len()),
                temp,
                fin,
                next: 0,
            })
            .collect();
        for col in &mut self.f64s {
            split(&mut rows, col, t, |r| &mut r.f64s);
        }
        for col in &mut self.bools {
            split(&mut rows, col, t, |r| &mut r.bools);
        }
        for col in &mut self.ext {
            split(&mut rows, col, t, |r| &mut r.ext);
        }
        rows
    }

    /// The dict `simulate_batch` returns: (N, T) arrays and (N, 4) final states.
    fn into_dict(self, py: Python<'_>, dt_sample: f64) -> PyResult<Bound<'_, PyDict>> {
        let d = PyDict::new(py);
        let shape = [self.n, self.t];
        for (name, col) in F64_COLUMNS.iter().zip(self.f64s) {
            d.set_item(name, PyArray1::from_vec(py, col).reshape(shape)?)?;
        }
        for (name, col) in BOOL_COLUMNS.iter().zip(self.bools) {
            d.set_item(name, PyArray1::from_vec(py, col).reshape(shape)?)?;
        }
        for (name, col) in EXT_COLUMNS.iter().zip(self.ext) {
            d.set_item(name, PyArray1::from_vec(py, col).reshape(shape)?)?;
        }
        d.set_item("final_state", PyArray1::from_vec(py, self.finals).reshape([self.n, 4])?)?;
        d.set_item("dt_sample", dt_sample)?;
        Ok(d)
    }
}

impl Record for RunRows<'_> {
    /// Write a block of samples into this run's rows of every column (on
    /// the worker that runs it); samples past the rows' length (a run
    /// longer than the batch's first) are counted, not written.
    fn record(&mut self, rows: &[Row]) {
        let (at, n) = (self.next, rows.len());
        self.next += n;
        let Some(end) = Some(at + n).filter(|&e| self.fin.len() == 4 && e <= self.f64s.first().map_or(0, |c| c.len()))
        else {
            return;
        };
        macro_rules! put {
            ($($f:ident),*; $($b:ident),*) => {
                let mut cols = self.f64s.iter_mut();
                $(
                    if let Some(c) = cols.next() {
                        for (d, r) in c[at..end].iter_mut().zip(rows) {
                            *d = r.$f;
                        }
                    }
                )*
                let mut cols = self.bools.iter_mut();
                $(
                    if let Some(c) = cols.next() {
                        for (d, r) in c[at..end].iter_mut().zip(rows) {
                            *d = r.$b;
                        }
                    }
                )*
            };
        }
        trace_columns!(put);
        if !self.ext.is_empty() {
            // A default-plant run in a batch with fidelity runs: its chambers
            // stay at T, no bristles, and K_true is Eq. (18).
            let temp = self.temp;
            for (j, col) in self.ext.iter_mut().enumerate() {
                for (d, r) in col[at..end].iter_mut().zip(rows) {
                    *d = r.ext.map_or([temp, temp, 0.0, r.k][j], |e| e[j]);
                }
            }
        }
    }

    fn restart(&mut self) {
        self.next = 0;
    }

    fn finish(&mut self, end: pneuctl_core::Result<State>) -> pneuctl_core::Result<()> {
        let s = end?;
        let len = self.f64s.first().map_or(0, |c| c.len());
        if self.next != len {
            return Err(pneuctl_core::CoreError::arg(
                "duration",
                self.next as f64,
                format!("the same number of samples in every run ({len})"),
            ));
        }
        self.fin.copy_from_slice(&s.to_array());
        Ok(())
    }
}
