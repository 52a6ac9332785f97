//! `pneuctl._core.simulate` and `simulate_batch`: closed loops run in Rust
//! with the GIL released.

use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2};
use pneuctl_core::control::PositionController;
use pneuctl_core::plant::Wall;
use pneuctl_core::sensors::SensorSpec;
use pneuctl_core::sim::{
    check_batch_size, simulate as core_simulate, simulate_batch_into, ForceDemand, Inner, Setup, Trace, MAX_RUNS,
};
use pneuctl_core::{Mode, Params, Reference};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::contact::{PyContactLaw, PyFourWay, PyImpedanceLaw, PySensors};
use crate::control::{reference, PyPosition, PySmc};
use crate::convert::{
    arg_class, arg_int, arg_opt_class, arg_opt_dict, arg_opt_int, arg_opt_real, arg_opt_triple, arg_real,
};
use crate::errors::{input_error, type_error, IntoPyResult};
use crate::params::PyParams;

/// The inner controller given from Python.
fn inner(controller: &Bound<'_, PyAny>) -> PyResult<Inner> {
    if let Ok(c) = controller.cast::<PySmc>() {
        return Ok(Inner::Independent(c.borrow().inner.clone()));
    }
    if let Ok(c) = controller.cast::<PyFourWay>() {
        return Ok(Inner::FourWay(c.get().inner.clone()));
    }
    Err(type_error("controller must be a SlidingModeController or a FourWayForceController"))
}

fn inner_model(i: &Inner) -> &Params {
    match i {
        Inner::Independent(c) => c.model(),
        Inner::FourWay(c) => c.model(),
    }
}

/// Arguments every run of a call shares, parsed once.
struct Shared {
    ctrl: Inner,
    demand: ForceDemand,
    k_ref: Reference,
    f_ext: Option<Reference>,
    wall: Option<Wall>,
    sensors: Option<SensorSpec>,
    valve_tau: Option<f64>,
    dt_control: f64,
    substeps: usize,
    duration: f64,
    record_every: usize,
    /// the position loop was left to default (it then follows the controller's model)
    default_outer: bool,
}

#[allow(clippy::too_many_arguments)]
fn shared(
    controller: &Bound<'_, PyAny>,
    duration: f64,
    k_ref: Option<Reference>,
    x_ref: Option<Reference>,
    f_ref: Option<Reference>,
    force_law: Option<&Bound<'_, PyAny>>,
    position: Option<&PyPosition>,
    dt_control: f64,
    substeps: i64,
    f_ext: Option<&Bound<'_, PyAny>>,
    wall: Option<(f64, f64, f64)>,
    sensors: Option<&PySensors>,
    valve_time_constant: Option<f64>,
    record_every: i64,
) -> PyResult<Shared> {
    let ctrl = inner(controller)?;
    let demand = match (x_ref, f_ref, force_law) {
        (Some(x), None, None) => {
            let outer = match position {
                Some(p) => p.inner.clone(),
                None => PositionController::new(inner_model(&ctrl).clone(), 20.0).py()?,
            };
            ForceDemand::Position { outer, x_ref: x }
        }
        (None, Some(f), None) => ForceDemand::Direct { f_ref: f },
        (None, None, Some(law)) => {
            if let Ok(l) = law.cast::<PyContactLaw>() {
                ForceDemand::Contact(l.get().inner.clone())
            } else if let Ok(l) = law.cast::<PyImpedanceLaw>() {
                ForceDemand::Impedance(l.get().inner.clone())
            } else {
                return Err(type_error("force_law must be a ContactForceLaw or an ImpedanceLaw"));
            }
        }
        _ => {
            return Err(input_error(
                "give exactly one of x_ref (position control), f_ref (force control) and force_law (contact)",
            ))
        }
    };
    let needs_k = matches!(&ctrl, Inner::Independent(c) if c.mode() == Mode::Track);
    let k_ref = match k_ref {
        Some(k) => k,
        None if needs_k => return Err(input_error("k_ref is required in mode \"track\" (a stiffness demand, N/m)")),
        None => Reference::Constant(0.0),
    };
    Ok(Shared {
        ctrl,
        demand,
        k_ref,
        f_ext: f_ext.map(|o| reference(o, "f_ext")).transpose()?,
        wall: wall.map(|(x, k, b)| Wall::new(x, k, b)).transpose().py()?,
        sensors: sensors.map(|s| s.inner),
        valve_tau: valve_time_constant,
        dt_control,
        substeps: crate::convert::count(substeps, "substeps")?,
        duration,
        record_every: usize::try_from(record_every).map_err(|_| {
            input_error(format!("argument record_every = {record_every} is invalid: must be an integer >= 0"))
        })?,
        default_outer: position.is_none(),
    })
}

impl Shared {
    /// Check the arguments every run shares (timing, valve lag, trace
    /// thinning) once, before any run is built, so that an error there is
    /// not blamed on a run; the trace samples each run keeps.
    fn recorded(&self) -> PyResult<usize> {
        let probe = self.setup(Params::default(), None)?;
        Ok(probe.recorded(probe.check().py()?))
    }

    fn setup(&self, plant: Params, initial: Option<pneuctl_core::State>) -> PyResult<Setup> {
        let s = Setup {
            plant,
            initial,
            ctrl: self.ctrl.clone(),
            demand: self.demand.clone(),
            k_ref: self.k_ref.clone(),
            f_ext: self.f_ext.clone(),
            wall: self.wall,
            sensors: self.sensors,
            valve_tau: self.valve_tau,
            dt_control: self.dt_control,
            substeps: self.substeps,
            duration: self.duration,
            record_every: self.record_every,
        };
        s.check().py()?;
        if let Some(tau) = s.valve_tau {
            pneuctl_core::error::positive("valve_time_constant", tau).py()?;
        }
        if let Some(st) = &s.initial {
            pneuctl_core::model::check_initial_state(&s.plant, st).py()?;
        }
        Ok(s)
    }
}

/// The trace's columns, passed to `$put` as `f64 columns; bool columns`.
macro_rules! trace_columns {
    ($put:ident) => {
        $put!(
            t, x, v, p_a, p_b, x_d, f, f_d, k, k_d, k_min, k_max, area_a, area_b, mdot_a, mdot_b, f_env, x_meas,
            v_meas, f_meas; saturated, infeasible
        )
    };
}

/// The trace as a dict of numpy arrays (moved, not copied).
fn trace_dict<'py>(py: Python<'py>, tr: Trace) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let fs = tr.final_state;
    macro_rules! put {
        ($($f:ident),*; $($b:ident),*) => {
            $( d.set_item(stringify!($f), PyArray1::from_vec(py, tr.$f))?; )*
            $( d.set_item(stringify!($b), PyArray1::from_vec(py, tr.$b))?; )*
        };
    }
    trace_columns!(put);
    d.set_item("final_state", (fs.x, fs.v, fs.p_a, fs.p_b))?;
    Ok(d)
}

fn conv<'py>(o: Option<&Bound<'py, PyAny>>, name: &str) -> PyResult<Option<Reference>> {
    o.map(|r| reference(r, name)).transpose()
}

/// Run one closed loop in Rust (GIL released); see ``pneuctl.simulate``.
#[pyfunction]
#[pyo3(signature = (params, controller, *, duration, k_ref = None, x_ref = None, f_ref = None, force_law = None,
                    position = None, dt_control = 1e-3, substeps = 10, state = None, f_ext = None, wall = None,
                    sensors = None, valve_time_constant = None, record_every = 1))]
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
    #[pyo3(from_py_with = arg_opt_class::<PyPosition>)] position: Option<PyRef<'py, PyPosition>>,
    #[pyo3(from_py_with = arg_real)] dt_control: f64,
    #[pyo3(from_py_with = arg_int)] substeps: i64,
    state: Option<&Bound<'py, PyAny>>,
    f_ext: Option<&Bound<'py, PyAny>>,
    #[pyo3(from_py_with = arg_opt_triple)] wall: Option<(f64, f64, f64)>,
    #[pyo3(from_py_with = arg_opt_class::<PySensors>)] sensors: Option<PyRef<'py, PySensors>>,
    #[pyo3(from_py_with = arg_opt_real)] valve_time_constant: Option<f64>,
    #[pyo3(from_py_with = arg_int)] record_every: i64,
) -> PyResult<Bound<'py, PyDict>> {
    let params = params.get();
    let sh = shared(
        controller,
        duration,
        conv(k_ref, "k_ref")?,
        conv(x_ref, "x_ref")?,
        conv(f_ref, "f_ref")?,
        force_law,
        position.as_deref(),
        dt_control,
        substeps,
        f_ext,
        wall,
        sensors.as_deref(),
        valve_time_constant,
        record_every,
    )?;
    let s = sh.setup(params.0.clone(), state.map(crate::convert::state).transpose()?)?;
    let tr = py.detach(|| core_simulate(&s)).py()?;
    trace_dict(py, tr)
}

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

/// A per-run list of references (a Python sequence), or `None` for one shared reference.
fn refs(obj: Option<&Bound<'_, PyAny>>, name: &'static str, n: &mut Size) -> PyResult<Option<Vec<Reference>>> {
    let Some(o) = obj else { return Ok(None) };
    if o.cast::<crate::control::PyReference>().is_ok() || o.extract::<f64>().is_ok() {
        return Ok(None);
    }
    let items: Vec<Bound<'_, PyAny>> = o.extract().map_err(|_| {
        type_error(format!("{name} must be a Reference, a number, or a sequence of them (one per run)"))
    })?;
    agree(n, items.len(), name)?;
    items.iter().map(|r| reference(r, name)).collect::<PyResult<Vec<_>>>().map(Some)
}

/// Per-run parameter overrides: dict keyword -> 1-D float array.
fn overrides(obj: Option<&Bound<'_, PyDict>>, name: &'static str, n: &mut Size) -> PyResult<Vec<(String, Vec<f64>)>> {
    let Some(d) = obj else { return Ok(Vec::new()) };
    let mut out = Vec::new();
    for (k, v) in d.iter() {
        let key: String = k.extract().map_err(|_| type_error(format!("{name} keys must be parameter names")))?;
        let arr: PyReadonlyArray1<'_, f64> = v
            .extract()
            .map_err(|_| type_error(format!("{name}[{key:?}] must be a 1-D float64 array (one value per run)")))?;
        let vals = arr.as_slice()?.to_vec();
        agree(n, vals.len(), name)?;
        out.push((key, vals));
    }
    Ok(out)
}

/// An (N, M) float64 array as rows.
fn rows<const M: usize>(
    obj: Option<&Bound<'_, PyAny>>,
    name: &'static str,
    n: &mut Size,
) -> PyResult<Option<Vec<[f64; M]>>> {
    let Some(o) = obj else { return Ok(None) };
    let arr: PyReadonlyArray2<'_, f64> =
        o.extract().map_err(|_| type_error(format!("{name} must be a 2-D float64 array shaped (N, {M})")))?;
    let a = arr.as_array();
    if a.ncols() != M {
        return Err(type_error(format!("{name} must be shaped (N, {M}), got (N, {})", a.ncols())));
    }
    agree(n, a.nrows(), name)?;
    Ok(Some(a.rows().into_iter().map(|r| core::array::from_fn(|j| r[j])).collect()))
}

fn with_overrides(base: &Params, ov: &[(String, Vec<f64>)], i: usize) -> PyResult<Params> {
    if ov.is_empty() {
        return Ok(base.clone());
    }
    let mut v = *base.values();
    for (k, vals) in ov {
        v.set(k, vals[i]).py()?;
    }
    Params::new(v).py().map_err(in_run(i))
}

/// Run N independent closed loops in parallel (rayon, GIL released); see
/// ``pneuctl.simulate_batch``.
#[pyfunction]
#[pyo3(signature = (params, controller, *, duration, k_ref = None, x_ref = None, f_ref = None, force_law = None,
                    position = None, dt_control = 1e-3, substeps = 10, states = None, plant = None, model = None,
                    k = None, phi = None, f_ext = None, wall = None, walls = None, sensors = None,
                    valve_time_constant = None, record_every = 1, n = None, threads = None))]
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
    #[pyo3(from_py_with = arg_opt_class::<PyPosition>)] position: Option<PyRef<'py, PyPosition>>,
    #[pyo3(from_py_with = arg_real)] dt_control: f64,
    #[pyo3(from_py_with = arg_int)] substeps: i64,
    states: Option<&Bound<'py, PyAny>>,
    #[pyo3(from_py_with = arg_opt_dict)] plant: Option<Bound<'py, PyDict>>,
    #[pyo3(from_py_with = arg_opt_dict)] model: Option<Bound<'py, PyDict>>,
    k: Option<&Bound<'py, PyAny>>,
    phi: Option<&Bound<'py, PyAny>>,
    f_ext: Option<&Bound<'py, PyAny>>,
    #[pyo3(from_py_with = arg_opt_triple)] wall: Option<(f64, f64, f64)>,
    walls: Option<&Bound<'py, PyAny>>,
    #[pyo3(from_py_with = arg_opt_class::<PySensors>)] sensors: Option<PyRef<'py, PySensors>>,
    #[pyo3(from_py_with = arg_opt_real)] valve_time_constant: Option<f64>,
    #[pyo3(from_py_with = arg_int)] record_every: i64,
    #[pyo3(from_py_with = arg_opt_int)] n: Option<i64>,
    #[pyo3(from_py_with = arg_opt_int)] threads: Option<i64>,
) -> PyResult<Bound<'py, PyDict>> {
    let params = params.get();
    let n = n.map(|m| crate::convert::count(m, "n")).transpose()?;
    let threads = threads.map(|m| crate::convert::count(m, "threads")).transpose()?;
    let mut size: Size = n.map(|m| (m, "n"));
    let x_list = refs(x_ref, "x_ref", &mut size)?;
    let f_list = refs(f_ref, "f_ref", &mut size)?;
    let k_list = refs(k_ref, "k_ref", &mut size)?;
    let s_rows = rows::<4>(states, "states", &mut size)?;
    let k_rows = rows::<2>(k, "k", &mut size)?;
    let phi_rows = rows::<2>(phi, "phi", &mut size)?;
    let wall_rows = rows::<3>(walls, "walls", &mut size)?;
    let plant_ov = overrides(plant.as_ref(), "plant", &mut size)?;
    let model_ov = overrides(model.as_ref(), "model", &mut size)?;
    let Some((count, size_from)) = size else {
        return Err(input_error(
            "give the batch size: n, or per-run arrays (states, plant, model, k, phi, walls) or lists of references",
        ));
    };
    if count == 0 {
        return Err(input_error(format!("argument {size_from} gives 0 runs: a batch needs at least 1 run")));
    }
    if count > MAX_RUNS {
        return Err(input_error(format!(
            "argument {size_from} gives {count} runs: at most {MAX_RUNS} per call, split the sweep"
        )));
    }
    if wall.is_some() && wall_rows.is_some() {
        return Err(input_error("give wall (shared) or walls (per run), not both"));
    }
    // A per-run list stands in with its first entry for the shared checks.
    let first = |l: &Option<Vec<Reference>>, o, name| match l {
        Some(v) => Ok(v.first().cloned()),
        None => conv(o, name),
    };
    let sh = shared(
        controller,
        duration,
        first(&k_list, k_ref, "k_ref")?,
        first(&x_list, x_ref, "x_ref")?,
        first(&f_list, f_ref, "f_ref")?,
        force_law,
        position.as_deref(),
        dt_control,
        substeps,
        f_ext,
        wall,
        sensors.as_deref(),
        valve_time_constant,
        record_every,
    )?;
    // Refuse an output too large to allocate before building anything.
    let t_len = sh.recorded()?;
    check_batch_size(count, count.saturating_mul(t_len), sh.record_every).py()?;
    let per_run_ctrl = !model_ov.is_empty() || k_rows.is_some() || phi_rows.is_some();
    let smc = match &sh.ctrl {
        Inner::Independent(c) => Some(c.clone()),
        Inner::FourWay(_) if per_run_ctrl => {
            return Err(input_error("per-run model, k and phi apply to a SlidingModeController only"));
        }
        Inner::FourWay(_) => None,
    };
    let mut setups = Vec::with_capacity(count);
    let run_err = in_run;
    for i in 0..count {
        let initial = s_rows.as_ref().map(|r| pneuctl_core::State::new(r[i][0], r[i][1], r[i][2], r[i][3]));
        let mut s = sh.setup(with_overrides(&params.0, &plant_ov, i)?, initial).map_err(run_err(i))?;
        if let (Some(c), true) = (&smc, per_run_ctrl) {
            let m = with_overrides(c.model(), &model_ov, i)?;
            let kappa = k_rows.as_ref().map_or(c.kappa(), |r| r[i]);
            let layer = phi_rows.as_ref().map_or(c.phi(), |r| r[i]);
            s.ctrl = Inner::Independent(
                pneuctl_core::SlidingModeController::new(m.clone(), kappa, layer, c.mode()).py().map_err(run_err(i))?,
            );
            if let (ForceDemand::Position { outer, .. }, true) = (&mut s.demand, sh.default_outer) {
                *outer = PositionController::new(m, outer.lam()).py()?;
            }
        }
        match &mut s.demand {
            ForceDemand::Position { x_ref, .. } => {
                if let Some(l) = &x_list {
                    *x_ref = l[i].clone();
                }
            }
            ForceDemand::Direct { f_ref } => {
                if let Some(l) = &f_list {
                    *f_ref = l[i].clone();
                }
            }
            ForceDemand::Contact(_) | ForceDemand::Impedance(_) => {}
        }
        if let Some(l) = &k_list {
            s.k_ref = l[i].clone();
        }
        if let Some(w) = &wall_rows {
            s.wall = Some(Wall::new(w[i][0], w[i][1], w[i][2]).py().map_err(run_err(i))?);
        }
        setups.push(s);
    }
    let mut out = Stacked::zeros(setups.len(), t_len);
    let mut rows = out.rows();
    let results = py.detach(|| simulate_batch_into(&setups, &mut rows, threads, RunRows::fill)).py()?;
    drop(rows);
    for (i, r) in results.into_iter().enumerate() {
        r.py().map_err(in_run(i))?;
    }
    out.into_dict(py)
}

/// An error of run `i`: the same exception class, its message prefixed
/// with the run.
fn in_run(i: usize) -> impl Fn(PyErr) -> PyErr {
    move |e| {
        Python::attach(|py| {
            let msg = e.value(py).str().map_or_else(|_| String::new(), |m| m.to_string());
            PyErr::from_type(e.get_type(py), format!("run {i}: {msg}"))
        })
    }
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

/// The batch's output: one flat (N x T) buffer per trace column and the
/// (N x 4) final states, filled in place by the runs (in parallel) and then
/// handed to numpy without a copy.
struct Stacked {
    n: usize,
    t: usize,
    f64s: Vec<Vec<f64>>,
    bools: Vec<Vec<bool>>,
    finals: Vec<f64>,
}

/// One run's rows of [`Stacked`].
struct RunRows<'a> {
    f64s: Vec<&'a mut [f64]>,
    bools: Vec<&'a mut [bool]>,
    fin: &'a mut [f64],
}

impl Stacked {
    /// Zeroed buffers (the allocator maps zero pages lazily: the pages are
    /// first touched by the worker that fills them).
    fn zeros(n: usize, t: usize) -> Self {
        Self {
            n,
            t,
            f64s: F64_COLUMNS.iter().map(|_| vec![0.0; n * t]).collect(),
            bools: BOOL_COLUMNS.iter().map(|_| vec![false; n * t]).collect(),
            finals: vec![0.0; n * 4],
        }
    }

    /// Each run's disjoint rows, in run order.
    fn rows(&mut self) -> Vec<RunRows<'_>> {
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
            .map(|fin| RunRows {
                f64s: Vec::with_capacity(F64_COLUMNS.len()),
                bools: Vec::with_capacity(BOOL_COLUMNS.len()),
                fin,
            })
            .collect();
        for col in &mut self.f64s {
            split(&mut rows, col, t, |r| &mut r.f64s);
        }
        for col in &mut self.bools {
            split(&mut rows, col, t, |r| &mut r.bools);
        }
        rows
    }

    /// The dict `simulate_batch` returns: (N, T) arrays and (N, 4) final states.
    fn into_dict(self, py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
        let d = PyDict::new(py);
        let shape = [self.n, self.t];
        for (name, col) in F64_COLUMNS.iter().zip(self.f64s) {
            d.set_item(name, PyArray1::from_vec(py, col).reshape(shape)?)?;
        }
        for (name, col) in BOOL_COLUMNS.iter().zip(self.bools) {
            d.set_item(name, PyArray1::from_vec(py, col).reshape(shape)?)?;
        }
        d.set_item("final_state", PyArray1::from_vec(py, self.finals).reshape([self.n, 4])?)?;
        Ok(d)
    }
}

impl RunRows<'_> {
    /// Copy one run's trace into its rows (on the worker that ran it).
    fn fill(tr: Trace, rows: &mut Self) -> pneuctl_core::Result<()> {
        fn copy<T: Copy>(dst: &mut [&mut [T]], src: &[&[T]]) -> pneuctl_core::Result<()> {
            for (d, s) in dst.iter_mut().zip(src) {
                if d.len() != s.len() {
                    return Err(pneuctl_core::CoreError::arg(
                        "duration",
                        s.len() as f64,
                        format!("the same number of samples in every run ({})", d.len()),
                    ));
                }
                d.copy_from_slice(s);
            }
            Ok(())
        }
        macro_rules! fill {
            ($($f:ident),*; $($b:ident),*) => {
                copy(&mut rows.f64s, &[$(&tr.$f[..]),*])?;
                copy(&mut rows.bools, &[$(&tr.$b[..]),*])?;
            };
        }
        trace_columns!(fill);
        rows.fin.copy_from_slice(&tr.final_state.to_array());
        Ok(())
    }
}
