//! The replays behind `pneuctl.fit`: one log through the plant or the
//! chambers under a batch of parameter sets, in Rust, on threads.

use numpy::{PyArray3, PyArrayMethods};
use pneuctl_core::replay::{replay_batch, LogView, Method, Model};
use pyo3::prelude::*;
use pyo3::types::PyList;

use crate::convert::{arg_int, arg_real, arg_str, count, real_vec};
use crate::errors::{input_error, IntoPyResult};
use crate::params::PyParams;

/// Replay a uniformly sampled log under each parameter set of a batch.
///
/// The logged valve commands are held (zero-order hold) from each sample
/// to the next; ``method="plant"`` drives the whole plant from the commands,
/// ``method="chambers"`` the chambers with the logged x and v (the cubic
/// Hermite through the samples) as input. Every ``window`` samples the replay restarts from the
/// logged state (multiple shooting), the actual valve areas carried on.
///
/// Args:
///     params (list[ActuatorParams]): the parameter sets.
///     taus (list[float | None]): valve time constant per set, s (None: ideal).
///     dt (float): the log's sample period, s.
///     area_a, area_b, x, v, p_a, p_b (array): the log's columns (SI units).
///     f_ext (array | None): external load opposing +x, N.
///     method (str): "plant" or "chambers".
///     substeps (int): RK4 steps per sample.
///     window (int): samples per shooting window, >= 2.
///     threads (int): threads to use, >= 1.
///     p_start (list[tuple[float, float] | None] | None): per set, the
///         pressures (P_a, P_b), Pa absolute, the replay starts from instead
///         of the log's first sample (None: as logged).
///
/// Returns:
///     tuple[numpy.ndarray, list[bool]]: (x, v, p_a, p_b) per set and sample,
///     shape (sets, samples, 4), and per set whether a window diverged.
#[pyfunction]
#[pyo3(signature = (params, taus, dt, area_a, area_b, x, v, p_a, p_b, f_ext, method, substeps, window, threads, p_start=None))]
#[allow(clippy::too_many_arguments)]
pub fn _replay<'py>(
    py: Python<'py>,
    params: &Bound<'py, PyList>,
    taus: &Bound<'py, PyList>,
    #[pyo3(from_py_with = arg_real)] dt: f64,
    area_a: &Bound<'py, PyAny>,
    area_b: &Bound<'py, PyAny>,
    x: &Bound<'py, PyAny>,
    v: &Bound<'py, PyAny>,
    p_a: &Bound<'py, PyAny>,
    p_b: &Bound<'py, PyAny>,
    f_ext: Option<&Bound<'py, PyAny>>,
    #[pyo3(from_py_with = arg_str)] method: String,
    #[pyo3(from_py_with = arg_int)] substeps: i64,
    #[pyo3(from_py_with = arg_int)] window: i64,
    #[pyo3(from_py_with = arg_int)] threads: i64,
    p_start: Option<&Bound<'py, PyList>>,
) -> PyResult<(Bound<'py, PyArray3<f64>>, Vec<bool>)> {
    let method = match method.as_str() {
        "plant" | "replay" => Method::Plant,
        "chambers" => Method::Chambers,
        other => return Err(input_error(format!("argument 'method': {other:?}, expected \"replay\" or \"chambers\""))),
    };
    if params.len() != taus.len() || params.is_empty() {
        return Err(input_error(format!(
            "argument 'taus': {} time constants for {} parameter sets (one per set, at least one)",
            taus.len(),
            params.len()
        )));
    }
    if let Some(ps) = p_start {
        if ps.len() != params.len() {
            return Err(input_error(format!(
                "argument 'p_start': {} starts for {} parameter sets (one per set)",
                ps.len(),
                params.len()
            )));
        }
    }
    let mut models = Vec::with_capacity(params.len());
    for (k, (p, tau)) in params.iter().zip(taus.iter()).enumerate() {
        let p = p.cast::<PyParams>().map_err(|_| input_error("argument 'params': a list of ActuatorParams"))?;
        let tau = if tau.is_none() { None } else { Some(crate::convert::real(&tau, "taus")?) };
        let start = match p_start.map(|ps| ps.get_item(k)).transpose()? {
            Some(s) if !s.is_none() => {
                let (pa, pb): (Bound<'py, PyAny>, Bound<'py, PyAny>) =
                    s.extract().map_err(|_| input_error("argument 'p_start': per set a pair (p_a, p_b) or None"))?;
                Some([crate::convert::real(&pa, "p_start")?, crate::convert::real(&pb, "p_start")?])
            }
            _ => None,
        };
        models.push(Model { params: p.get().0.clone(), tau, p_start: start });
    }
    let cols = [
        real_vec(area_a, Some("area_a"))?,
        real_vec(area_b, Some("area_b"))?,
        real_vec(x, Some("x"))?,
        real_vec(v, Some("v"))?,
        real_vec(p_a, Some("p_a"))?,
        real_vec(p_b, Some("p_b"))?,
    ];
    let f = f_ext.map(|f| real_vec(f, Some("f_ext"))).transpose()?;
    let substeps = count(substeps, "substeps")?;
    let window = count(window, "window")?;
    let threads = count(threads, "threads")?;
    if !(dt.is_finite() && dt > 0.0) {
        return Err(input_error(format!("argument 'dt': {dt}, a sample period > 0 s")));
    }
    let log = LogView {
        dt,
        area_a: &cols[0],
        area_b: &cols[1],
        f_ext: f.as_deref(),
        x: &cols[2],
        v: &cols[3],
        p_a: &cols[4],
        p_b: &cols[5],
    };
    let runs = py.detach(|| replay_batch(&models, &log, method, substeps, window, threads)).py()?;
    let n = cols[2].len();
    let mut flat = Vec::with_capacity(runs.len() * n * 4);
    let mut bad = Vec::with_capacity(runs.len());
    for (rows, diverged) in &runs {
        flat.extend(rows.iter().flatten());
        bad.push(*diverged);
    }
    Ok((numpy::PyArray1::from_vec(py, flat).reshape([runs.len(), n, 4])?, bad))
}
