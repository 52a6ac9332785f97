//! `pneuctl._core.simulate`: the closed loop run in Rust with the GIL released.

use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2};
use pneuctl_core::control::PositionController;
use pneuctl_core::plant::Wall;
use pneuctl_core::sim::{simulate as core_simulate, simulate_batch as simulate_batch_core, ForceDemand, Setup, Trace};
use pneuctl_core::Reference;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::control::{reference, PyPosition, PySmc};
use crate::errors::{input_error, type_error, IntoPyResult};
use crate::params::PyParams;

/// Build a [`Setup`] from the Python arguments (shared with the batch runner).
#[allow(clippy::too_many_arguments)]
pub fn setup(
    params: &PyParams,
    controller: &PySmc,
    duration: f64,
    k_ref: Option<Reference>,
    x_ref: Option<Reference>,
    f_ref: Option<Reference>,
    position: Option<&PyPosition>,
    dt_control: f64,
    substeps: usize,
    state: Option<&Bound<'_, PyAny>>,
    f_ext: Option<&Bound<'_, PyAny>>,
    wall: Option<(f64, f64, f64)>,
) -> PyResult<Setup> {
    let ctrl = controller.inner.clone();
    let demand = match (x_ref, f_ref) {
        (Some(x), None) => {
            let outer = match position {
                Some(p) => p.inner,
                None => PositionController::new(*ctrl.model(), 20.0).py()?,
            };
            ForceDemand::Position { outer, x_ref: x }
        }
        (None, Some(f)) => ForceDemand::Direct { f_ref: f },
        _ => return Err(input_error("give exactly one of x_ref (position control) and f_ref (force control)")),
    };
    let k_ref = match k_ref {
        Some(k) => k,
        None if ctrl.mode() == pneuctl_core::Mode::Track => {
            return Err(input_error("k_ref is required in mode \"track\" (a stiffness demand, N/m)"));
        }
        None => pneuctl_core::Reference::Constant(0.0),
    };
    let initial = state.map(crate::convert::state).transpose()?;
    let f_ext = f_ext.map(|o| reference(o, "f_ext")).transpose()?;
    let wall = wall.map(|(x, k, b)| Wall::new(x, k, b)).transpose().py()?;
    let s = Setup { plant: params.0, initial, ctrl, demand, k_ref, f_ext, wall, dt_control, substeps, duration };
    s.check().py()?;
    Ok(s)
}

/// The trace as a dict of numpy arrays (moved, not copied).
pub fn trace_dict<'py>(py: Python<'py>, tr: Trace) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let fs = tr.final_state;
    macro_rules! put {
        ($($f:ident),*) => { $( d.set_item(stringify!($f), PyArray1::from_vec(py, tr.$f))?; )* };
    }
    put!(
        t, x, v, p_a, p_b, x_d, f, f_d, k, k_d, k_min, k_max, area_a, area_b, mdot_a, mdot_b, f_env, saturated,
        infeasible
    );
    d.set_item("final_state", (fs.x, fs.v, fs.p_a, fs.p_b))?;
    Ok(d)
}

/// Run one closed loop in Rust (GIL released); see ``pneuctl.simulate``.
#[pyfunction]
#[pyo3(signature = (params, controller, *, duration, k_ref = None, x_ref = None, f_ref = None, position = None,
                    dt_control = 1e-3, substeps = 10, state = None, f_ext = None, wall = None))]
#[allow(clippy::too_many_arguments)]
pub fn simulate<'py>(
    py: Python<'py>,
    params: &PyParams,
    controller: &PySmc,
    duration: f64,
    k_ref: Option<&Bound<'py, PyAny>>,
    x_ref: Option<&Bound<'py, PyAny>>,
    f_ref: Option<&Bound<'py, PyAny>>,
    position: Option<PyRef<'py, PyPosition>>,
    dt_control: f64,
    substeps: usize,
    state: Option<&Bound<'py, PyAny>>,
    f_ext: Option<&Bound<'py, PyAny>>,
    wall: Option<(f64, f64, f64)>,
) -> PyResult<Bound<'py, PyDict>> {
    let conv = |o: Option<&Bound<'py, PyAny>>, name| o.map(|r| reference(r, name)).transpose();
    let (k_ref, x_ref, f_ref) = (conv(k_ref, "k_ref")?, conv(x_ref, "x_ref")?, conv(f_ref, "f_ref")?);
    let s = setup(
        params,
        controller,
        duration,
        k_ref,
        x_ref,
        f_ref,
        position.as_deref(),
        dt_control,
        substeps,
        state,
        f_ext,
        wall,
    )?;
    let tr = py.detach(|| core_simulate(&s)).py()?;
    trace_dict(py, tr)
}

/// Length of a per-run argument, checked against the batch size seen so far.
fn agree(n: &mut Option<(usize, &'static str)>, len: usize, name: &'static str) -> PyResult<()> {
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

/// A per-run list of references (a Python sequence) or one shared reference.
fn refs(
    obj: Option<&Bound<'_, PyAny>>,
    name: &'static str,
    n: &mut Option<(usize, &'static str)>,
) -> PyResult<Option<Vec<Reference>>> {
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
fn overrides(
    obj: Option<&Bound<'_, PyDict>>,
    name: &'static str,
    n: &mut Option<(usize, &'static str)>,
) -> PyResult<Vec<(String, Vec<f64>)>> {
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

/// An (N, m) float64 array as rows.
fn rows<const M: usize>(
    obj: Option<&Bound<'_, PyAny>>,
    name: &'static str,
    n: &mut Option<(usize, &'static str)>,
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

fn with_overrides(base: &pneuctl_core::Params, ov: &[(String, Vec<f64>)], i: usize) -> PyResult<pneuctl_core::Params> {
    if ov.is_empty() {
        return Ok(*base);
    }
    let mut v = *base.values();
    for (k, vals) in ov {
        v.set(k, vals[i]).py()?;
    }
    pneuctl_core::Params::new(v).map_err(|e| input_error(format!("run {i}: {e}")))
}

/// Run N independent closed loops in parallel (rayon, GIL released); see
/// ``pneuctl.simulate_batch``.
#[pyfunction]
#[pyo3(signature = (params, controller, *, duration, k_ref = None, x_ref = None, f_ref = None, position = None,
                    dt_control = 1e-3, substeps = 10, states = None, plant = None, model = None, k = None, phi = None,
                    f_ext = None, wall = None, n = None, threads = None))]
#[allow(clippy::too_many_arguments, clippy::too_many_lines)]
pub fn simulate_batch<'py>(
    py: Python<'py>,
    params: &PyParams,
    controller: &PySmc,
    duration: f64,
    k_ref: Option<&Bound<'py, PyAny>>,
    x_ref: Option<&Bound<'py, PyAny>>,
    f_ref: Option<&Bound<'py, PyAny>>,
    position: Option<PyRef<'py, PyPosition>>,
    dt_control: f64,
    substeps: usize,
    states: Option<&Bound<'py, PyAny>>,
    plant: Option<&Bound<'py, PyDict>>,
    model: Option<&Bound<'py, PyDict>>,
    k: Option<&Bound<'py, PyAny>>,
    phi: Option<&Bound<'py, PyAny>>,
    f_ext: Option<&Bound<'py, PyAny>>,
    wall: Option<(f64, f64, f64)>,
    n: Option<usize>,
    threads: Option<usize>,
) -> PyResult<Bound<'py, PyDict>> {
    let mut size: Option<(usize, &'static str)> = n.map(|m| (m, "n"));
    let x_list = refs(x_ref, "x_ref", &mut size)?;
    let f_list = refs(f_ref, "f_ref", &mut size)?;
    let k_list = refs(k_ref, "k_ref", &mut size)?;
    let s_rows = rows::<4>(states, "states", &mut size)?;
    let k_rows = rows::<2>(k, "k", &mut size)?;
    let phi_rows = rows::<2>(phi, "phi", &mut size)?;
    let plant_ov = overrides(plant, "plant", &mut size)?;
    let model_ov = overrides(model, "model", &mut size)?;
    let Some((count, _)) = size else {
        return Err(input_error(
            "give the batch size: n, or per-run arrays (states, plant, model, k, phi) or lists of references",
        ));
    };
    if count == 0 {
        return Err(input_error("argument n = 0 is invalid: a batch needs at least 1 run"));
    }
    // The shared parts, checked once; a per-run list stands in with its first entry.
    let shared = |l: &Option<Vec<Reference>>, o: Option<&Bound<'py, PyAny>>, name| -> PyResult<Option<Reference>> {
        match l {
            Some(v) => Ok(v.first().cloned()),
            None => o.map(|r| reference(r, name)).transpose(),
        }
    };
    let base = setup(
        params,
        controller,
        duration,
        shared(&k_list, k_ref, "k_ref")?,
        shared(&x_list, x_ref, "x_ref")?,
        shared(&f_list, f_ref, "f_ref")?,
        position.as_deref(),
        dt_control,
        substeps,
        None,
        f_ext,
        wall,
    )?;
    let mut setups = Vec::with_capacity(count);
    for i in 0..count {
        let mut s = base.clone();
        s.plant = with_overrides(&params.0, &plant_ov, i)?;
        let ctrl_model = with_overrides(controller.inner.model(), &model_ov, i)?;
        let kappa = k_rows.as_ref().map_or(controller.inner.kappa(), |r| r[i]);
        let layer = phi_rows.as_ref().map_or(controller.inner.phi(), |r| r[i]);
        s.ctrl = pneuctl_core::SlidingModeController::new(ctrl_model, kappa, layer, controller.inner.mode())
            .map_err(|e| input_error(format!("run {i}: {e}")))?;
        match &mut s.demand {
            ForceDemand::Position { outer, x_ref } => {
                if position.is_none() {
                    *outer = PositionController::new(ctrl_model, outer.lam()).py()?;
                }
                if let Some(l) = &x_list {
                    *x_ref = l[i].clone();
                }
            }
            ForceDemand::Direct { f_ref } => {
                if let Some(l) = &f_list {
                    *f_ref = l[i].clone();
                }
            }
        }
        if let Some(l) = &k_list {
            s.k_ref = l[i].clone();
        }
        if let Some(r) = &s_rows {
            let st = pneuctl_core::State::new(r[i][0], r[i][1], r[i][2], r[i][3]);
            pneuctl_core::model::check_initial_state(&s.plant, &st)
                .map_err(|e| input_error(format!("run {i}: {e}")))?;
            s.initial = Some(st);
        }
        setups.push(s);
    }
    let results = py.detach(|| simulate_batch_core(&setups, threads)).py()?;
    let mut traces = Vec::with_capacity(count);
    for (i, r) in results.into_iter().enumerate() {
        traces.push(r.map_err(|e| input_error(format!("run {i}: {e}")))?);
    }
    stack(py, &traces)
}

/// Stack equal-length traces into (N, T) arrays and (N, 4) final states.
fn stack<'py>(py: Python<'py>, traces: &[Trace]) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let (n, t) = (traces.len(), traces.first().map_or(0, Trace::len));
    macro_rules! put {
        ($($f:ident),*) => { $(
            let mut flat = Vec::with_capacity(n * t);
            for tr in traces { flat.extend_from_slice(&tr.$f); }
            d.set_item(stringify!($f), PyArray1::from_vec(py, flat).reshape([n, t])?)?;
        )* };
    }
    put!(
        t, x, v, p_a, p_b, x_d, f, f_d, k, k_d, k_min, k_max, area_a, area_b, mdot_a, mdot_b, f_env, saturated,
        infeasible
    );
    let fs: Vec<f64> = traces.iter().flat_map(|tr| tr.final_state.to_array()).collect();
    d.set_item("final_state", PyArray1::from_vec(py, fs).reshape([n, 4])?)?;
    Ok(d)
}
