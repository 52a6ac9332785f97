//! Free functions of the model (SPEC 2-3). Scalar versions take floats and
//! states; the `_array` versions take contiguous 1-D / (N, 4) float64 arrays
//! and back the broadcasting wrappers in `pneuctl.physics`.

use numpy::{PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pneuctl_core::model::{self, PortGains};
use pneuctl_core::plant::{derivative as core_derivative, Input};
use pyo3::prelude::*;

use crate::convert::state;
use crate::convert::{arg_class, arg_real};
use crate::errors::{input_error, type_error, IntoPyResult};
use crate::params::PyParams;

fn checked_state(obj: &Bound<'_, PyAny>, p: &PyParams) -> PyResult<pneuctl_core::State> {
    let s = state(obj)?;
    model::check_state(&p.0, &s).py()?;
    Ok(s)
}

fn check_pressure(name: &str, v: f64) -> PyResult<f64> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(input_error(format!("argument {name} = {v} is invalid: must be finite and > 0 Pa (absolute)")))
    }
}

fn check_area(name: &str, v: f64) -> PyResult<f64> {
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(input_error(format!("argument {name} = {v} is invalid: must be finite and >= 0 m^2")))
    }
}

/// Eq. (4): mass flow through an orifice from p_up to p_down, kg/s
/// (negative when p_down > p_up: the flow runs backwards).
///
/// Args:
///     p_up (float): upstream pressure, Pa absolute (> 0).
///     p_down (float): downstream pressure, Pa absolute (> 0).
///     area (float): orifice area, m^2 (>= 0).
///     params (ActuatorParams): gas and valve constants (C_f, k, R, T).
#[pyfunction]
pub fn mass_flow(
    #[pyo3(from_py_with = arg_real)] p_up: f64,
    #[pyo3(from_py_with = arg_real)] p_down: f64,
    #[pyo3(from_py_with = arg_real)] area: f64,
    #[pyo3(from_py_with = arg_class::<PyParams>)] params: Bound<'_, PyParams>,
) -> PyResult<f64> {
    let params = params.get();
    let p = &params.0;
    Ok(model::mass_flow(p, check_pressure("p_up", p_up)?, check_pressure("p_down", p_down)?, check_area("area", area)?))
}

/// Vectorised Eq. (4) over equal-length 1-D float64 arrays.
#[pyfunction]
pub fn mass_flow_array<'py>(
    py: Python<'py>,
    p_up: PyReadonlyArray1<'py, f64>,
    p_down: PyReadonlyArray1<'py, f64>,
    area: PyReadonlyArray1<'py, f64>,
    #[pyo3(from_py_with = arg_class::<PyParams>)] params: Bound<'_, PyParams>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let params = params.get();
    let (u, d, a) = (p_up.as_slice()?, p_down.as_slice()?, area.as_slice()?);
    if u.len() != d.len() || u.len() != a.len() {
        return Err(type_error("p_up, p_down and area must have the same length"));
    }
    let mut out = Vec::with_capacity(u.len());
    for i in 0..u.len() {
        out.push(model::mass_flow(
            &params.0,
            check_pressure("p_up", u[i])?,
            check_pressure("p_down", d[i])?,
            check_area("area", a[i])?,
        ));
    }
    Ok(PyArray1::from_vec(py, out))
}

/// Net mass flow into a chamber at p_chamber through a 3-way valve, kg/s.
///
/// Args:
///     p_chamber (float): chamber pressure, Pa absolute.
///     area_signed (float): valve area, m^2, in [-valve_area_max,
///         valve_area_max]; > 0 connects to supply, < 0 to exhaust.
///     params (ActuatorParams): the actuator.
#[pyfunction]
pub fn valve_flow(
    #[pyo3(from_py_with = arg_real)] p_chamber: f64,
    #[pyo3(from_py_with = arg_real)] area_signed: f64,
    #[pyo3(from_py_with = arg_class::<PyParams>)] params: Bound<'_, PyParams>,
) -> PyResult<f64> {
    let params = params.get();
    let p = &params.0;
    check_pressure("p_chamber", p_chamber)?;
    if !(area_signed.is_finite() && area_signed.abs() <= p.a_v_max) {
        return Err(input_error(format!(
            "argument area_signed = {area_signed} is invalid: must be finite and within [-{0}, {0}] m^2 (valve_area_max)",
            p.a_v_max
        )));
    }
    Ok(model::valve_flow(p, p_chamber, area_signed))
}

/// Eq. (1): F = p_a A_a - p_b A_b - p_atm A_r, N, of one state.
#[pyfunction]
pub fn force(
    state: &Bound<'_, PyAny>,
    #[pyo3(from_py_with = arg_class::<PyParams>)] params: Bound<'_, PyParams>,
) -> PyResult<f64> {
    let params = params.get();
    Ok(model::force(&params.0, &checked_state(state, params)?))
}

/// Eq. (18), general n: K = n (p_a A_a / l_a + p_b A_b / l_b), N/m, of one state.
#[pyfunction]
pub fn stiffness(
    state: &Bound<'_, PyAny>,
    #[pyo3(from_py_with = arg_class::<PyParams>)] params: Bound<'_, PyParams>,
) -> PyResult<f64> {
    let params = params.get();
    Ok(model::stiffness(&params.0, &checked_state(state, params)?))
}

fn map_states<'py>(
    py: Python<'py>,
    states: &PyReadonlyArray2<'py, f64>,
    params: &PyParams,
    f: fn(&pneuctl_core::Params, &pneuctl_core::State) -> f64,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let a = states.as_array();
    if a.ncols() != 4 {
        return Err(type_error(format!("states must have shape (N, 4), got (N, {})", a.ncols())));
    }
    let mut out = Vec::with_capacity(a.nrows());
    for row in a.rows() {
        let s = pneuctl_core::State::new(row[0], row[1], row[2], row[3]);
        model::check_state(&params.0, &s).py()?;
        out.push(f(&params.0, &s));
    }
    Ok(PyArray1::from_vec(py, out))
}

/// Eq. (1) over an (N, 4) array of states.
#[pyfunction]
pub fn force_array<'py>(
    py: Python<'py>,
    states: PyReadonlyArray2<'py, f64>,
    #[pyo3(from_py_with = arg_class::<PyParams>)] params: Bound<'_, PyParams>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let params = params.get();
    map_states(py, &states, params, model::force)
}

/// Eq. (18) over an (N, 4) array of states.
#[pyfunction]
pub fn stiffness_array<'py>(
    py: Python<'py>,
    states: PyReadonlyArray2<'py, f64>,
    #[pyo3(from_py_with = arg_class::<PyParams>)] params: Bound<'_, PyParams>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let params = params.get();
    map_states(py, &states, params, model::stiffness)
}

/// Eqs. (21)-(29), general n: d/dt [F, K] = T + B [mdot_a, mdot_b].
///
/// Returns:
///     tuple[numpy.ndarray, numpy.ndarray]: T shaped (2,) in (N/s, N/(m s))
///     and B shaped (2, 2) in (N/kg, N/(m kg)).
#[pyfunction]
pub fn control_matrices<'py>(
    py: Python<'py>,
    state: &Bound<'py, PyAny>,
    #[pyo3(from_py_with = arg_class::<PyParams>)] params: Bound<'_, PyParams>,
) -> PyResult<(Bound<'py, PyArray1<f64>>, Bound<'py, PyArray2<f64>>)> {
    let params = params.get();
    let s = checked_state(state, params)?;
    let (t, b) = model::control_matrices(&params.0, &s);
    let t = PyArray1::from_slice(py, &[t[0], t[1]]);
    let b = PyArray2::from_vec2(py, &[vec![b[(0, 0)], b[(0, 1)]], vec![b[(1, 0)], b[(1, 1)]]])
        .map_err(|e| type_error(e.to_string()))?;
    Ok((t, b))
}

/// Eqs. (36)-(37): the net inflow each valve can give at the present
/// chamber pressures, from fully open to exhaust to fully open to supply.
///
/// Returns:
///     tuple[tuple[float, float], tuple[float, float]]:
///     ((mdot_a_min, mdot_a_max), (mdot_b_min, mdot_b_max)), kg/s.
#[pyfunction]
pub fn flow_bounds(
    state: &Bound<'_, PyAny>,
    #[pyo3(from_py_with = arg_class::<PyParams>)] params: Bound<'_, PyParams>,
) -> PyResult<((f64, f64), (f64, f64))> {
    let params = params.get();
    let s = checked_state(state, params)?;
    let (lo, hi) = model::flow_bounds(&params.0, &s);
    Ok(((lo[0], hi[0]), (lo[1], hi[1])))
}

/// Feasible stiffness band (SPEC 3) at position x (m) and force f (N):
/// the range of K over chamber pressures in [p_atm, p_supply] giving F = f.
///
/// Returns:
///     tuple[float, float]: (K_min, K_max), N/m.
///
/// Raises:
///     InfeasibleError: f itself is out of reach.
///     InputError: x outside the cylinder or non-finite arguments.
#[pyfunction]
pub fn stiffness_band(
    #[pyo3(from_py_with = arg_real)] x: f64,
    #[pyo3(from_py_with = arg_real)] f: f64,
    #[pyo3(from_py_with = arg_class::<PyParams>)] params: Bound<'_, PyParams>,
) -> PyResult<(f64, f64)> {
    let params = params.get();
    let p = &params.0;
    model::check_state(p, &pneuctl_core::State::new(x, 0.0, p.p_atm, p.p_atm)).py()?;
    if !f.is_finite() {
        return Err(input_error(format!("argument f = {f} is invalid: must be finite")));
    }
    model::stiffness_band(p, x, f).py()
}

/// Range of force reachable with both pressures in [p_atm, p_supply], N.
#[pyfunction]
pub fn force_range(#[pyo3(from_py_with = arg_class::<PyParams>)] params: Bound<'_, PyParams>) -> (f64, f64) {
    let params = params.get();
    model::force_range(&params.0)
}

/// Valve inversion: the signed area (m^2) that yields net inflow mdot
/// (kg/s) into a chamber at p_chamber (Pa), clipped to ±valve_area_max.
#[pyfunction]
pub fn valve_area_for(
    #[pyo3(from_py_with = arg_real)] p_chamber: f64,
    #[pyo3(from_py_with = arg_real)] mdot: f64,
    #[pyo3(from_py_with = arg_class::<PyParams>)] params: Bound<'_, PyParams>,
) -> PyResult<f64> {
    let params = params.get();
    let p = &params.0;
    check_pressure("p_chamber", p_chamber)?;
    if !mdot.is_finite() {
        return Err(input_error(format!("argument mdot = {mdot} is invalid: must be finite")));
    }
    Ok(PortGains::at(p, p_chamber).area_for(mdot, p.a_v_max))
}

/// State derivative of SPEC 2 (no wall): (ẋ, v̇, ṗ_a, ṗ_b) in
/// (m/s, m/s², Pa/s, Pa/s) for valve areas held and external load f_ext (N).
#[pyfunction]
#[pyo3(signature = (state, area_a, area_b, params, f_ext = 0.0))]
pub fn derivative(
    state: &Bound<'_, PyAny>,
    #[pyo3(from_py_with = arg_real)] area_a: f64,
    #[pyo3(from_py_with = arg_real)] area_b: f64,
    #[pyo3(from_py_with = arg_class::<PyParams>)] params: Bound<'_, PyParams>,
    #[pyo3(from_py_with = arg_real)] f_ext: f64,
) -> PyResult<(f64, f64, f64, f64)> {
    let params = params.get();
    let s = checked_state(state, params)?;
    let u = Input { area_a, area_b, f_ext };
    u.check(&params.0).py()?;
    let (d, _) = core_derivative(&params.0, &s, &u, None);
    Ok((d[0], d[1], d[2], d[3]))
}

/// Force of a unilateral wall on the piston (opposing +x), N:
/// k_env (x - x_wall) + b_env v min(1, (x - x_wall)/ramp) for x > x_wall, never
/// negative, zero out of contact; the damping ramps in over the first 10 nm
/// of penetration so the force is continuous at x_wall.
#[pyfunction]
pub fn wall_force(
    #[pyo3(from_py_with = arg_real)] x: f64,
    #[pyo3(from_py_with = arg_real)] v: f64,
    #[pyo3(from_py_with = arg_real)] x_wall: f64,
    #[pyo3(from_py_with = arg_real)] k_env: f64,
    #[pyo3(from_py_with = arg_real)] b_env: f64,
) -> PyResult<f64> {
    let w = pneuctl_core::Wall::new(x_wall, k_env, b_env).py()?;
    pneuctl_core::error::finite("x", x).py()?;
    pneuctl_core::error::finite("v", v).py()?;
    Ok(w.force(x, v))
}
