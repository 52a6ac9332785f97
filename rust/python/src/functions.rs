//! Free functions of the model. Scalar versions take floats and states; the
//! `_array` versions take array-likes (through the one intake,
//! `convert::real_array`) and back the broadcasting wrappers in
//! `pneuctl.physics`.

use numpy::{PyArray1, PyArray2, PyArrayMethods};
use pneuctl_core::model::{self, PortGains};
use pneuctl_core::plant::{check_area, derivative_full, Input, T_MAX};
use pyo3::prelude::*;

use crate::convert::{arg_class, arg_opt_real, arg_opt_wall, arg_real, real_rows, real_vec, state};
use crate::errors::{input_error, IntoPyResult};
use crate::params::PyParams;

/// Largest pressure a free function takes, Pa absolute.
const P_MAX: f64 = 1.0e10;
/// Largest orifice area a free function takes, m^2.
const AREA_MAX: f64 = 1.0e3;

fn checked_state(obj: &Bound<'_, PyAny>, p: &PyParams) -> PyResult<pneuctl_core::State> {
    let s = state(obj)?;
    model::check_state(&p.0, &s).py()?;
    Ok(s)
}

fn check_pressure(name: &str, v: f64) -> PyResult<f64> {
    if v.is_finite() && v > 0.0 && v <= P_MAX {
        Ok(v)
    } else {
        Err(input_error(format!(
            "argument {name} = {} is invalid: must be finite and within (0, 1e+10] Pa (absolute)",
            pneuctl_core::error::fmt_g(v)
        )))
    }
}

fn check_orifice(name: &str, v: f64) -> PyResult<f64> {
    pneuctl_core::error::at_most(name, v, AREA_MAX, "m^2").py()
}

/// Eq. (4): mass flow through an orifice from p_up to p_down, kg/s
/// (negative when p_down > p_up: the flow runs backwards).
///
/// Args:
///     p_up (float): upstream pressure, Pa absolute, within (0, 1e10].
///     p_down (float): downstream pressure, Pa absolute, within (0, 1e10].
///     area (float): orifice area, m^2, within [0, 1e3].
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
    Ok(model::mass_flow(
        p,
        check_pressure("p_up", p_up)?,
        check_pressure("p_down", p_down)?,
        check_orifice("area", area)?,
    ))
}

/// Vectorised Eq. (4) over equal-length 1-D arrays (any real array-likes) of p_u Pa, p_d Pa, area m^2: kg/s.
#[pyfunction]
pub fn mass_flow_array<'py>(
    py: Python<'py>,
    p_up: &Bound<'py, PyAny>,
    p_down: &Bound<'py, PyAny>,
    area: &Bound<'py, PyAny>,
    #[pyo3(from_py_with = arg_class::<PyParams>)] params: Bound<'_, PyParams>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let params = params.get();
    let (u, d, a) = (real_vec(p_up, Some("p_up"))?, real_vec(p_down, Some("p_down"))?, real_vec(area, Some("area"))?);
    if u.len() != d.len() || u.len() != a.len() {
        return Err(input_error(format!(
            "p_up, p_down and area must have the same length, got {}, {} and {}",
            u.len(),
            d.len(),
            a.len()
        )));
    }
    let mut out = Vec::with_capacity(u.len());
    for i in 0..u.len() {
        out.push(model::mass_flow(
            &params.0,
            check_pressure(&format!("p_up[{i}]"), u[i])?,
            check_pressure(&format!("p_down[{i}]"), d[i])?,
            check_orifice(&format!("area[{i}]"), a[i])?,
        ));
    }
    Ok(PyArray1::from_vec(py, out))
}

/// Net mass flow into a chamber at p_chamber through a 3-way valve, kg/s.
///
/// Args:
///     p_chamber (float): chamber pressure, Pa absolute, within (0, 1e10].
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
    check_area(p, "area_signed", area_signed).py()?;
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
    states: &Bound<'py, PyAny>,
    params: &PyParams,
    f: fn(&pneuctl_core::Params, &pneuctl_core::State) -> f64,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let rows = real_rows::<4>(states, "state", crate::convert::MAX_INTAKE / 4)?;
    let mut out = Vec::with_capacity(rows.len());
    for (i, r) in rows.iter().enumerate() {
        let s = pneuctl_core::State::new(r[0], r[1], r[2], r[3]);
        model::check_state(&params.0, &s).map_err(|e| input_error(format!("state[{i}]: {e}")))?;
        out.push(f(&params.0, &s));
    }
    Ok(PyArray1::from_vec(py, out))
}

/// Eq. (1) over an (N, 4) array of states: N forces, N.
#[pyfunction]
pub fn force_array<'py>(
    py: Python<'py>,
    states: &Bound<'py, PyAny>,
    #[pyo3(from_py_with = arg_class::<PyParams>)] params: Bound<'_, PyParams>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    map_states(py, states, params.get(), model::force)
}

/// Eq. (18) over an (N, 4) array of states: N stiffnesses, N/m.
#[pyfunction]
pub fn stiffness_array<'py>(
    py: Python<'py>,
    states: &Bound<'py, PyAny>,
    #[pyo3(from_py_with = arg_class::<PyParams>)] params: Bound<'_, PyParams>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    map_states(py, states, params.get(), model::stiffness)
}

/// The one number intake, for the package's Python code: ``obj`` as a
/// float (a real number, numpy scalar, 0-d array or anything with
/// ``__float__``; not a bool or a complex number), else PneuctlTypeError
/// naming ``name``.
#[pyfunction]
pub fn _real(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<f64> {
    crate::convert::real(obj, name)
}

/// The one array intake, for the package's Python code: ``obj`` as an
/// aligned, C-contiguous float64 array (see ``pneuctl.physics``).
#[pyfunction]
#[pyo3(signature = (obj, name = None))]
pub fn _real_array<'py>(obj: &Bound<'py, PyAny>, name: Option<&str>) -> PyResult<Bound<'py, numpy::PyArrayDyn<f64>>> {
    crate::convert::real_array(obj, name)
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
    let b = PyArray1::from_slice(py, &[b[(0, 0)], b[(0, 1)], b[(1, 0)], b[(1, 1)]]).reshape([2, 2])?;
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

/// Feasible stiffness band at position x (m) and force f (N): the range of
/// K over chamber pressures in [p_atm, p_supply] giving F = f.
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
    pneuctl_core::error::finite("f", f).py()?;
    model::stiffness_band(p, x, f).py()
}

/// Range of force reachable with both pressures in [p_atm, p_supply], N.
#[pyfunction]
pub fn force_range(#[pyo3(from_py_with = arg_class::<PyParams>)] params: Bound<'_, PyParams>) -> (f64, f64) {
    let params = params.get();
    model::force_range(&params.0)
}

/// Valve inversion: the signed area (m^2) that yields net inflow mdot
/// (kg/s, |mdot| <= 1e6) into a chamber at p_chamber (Pa), clipped to
/// ±valve_area_max.
#[pyfunction]
pub fn valve_area_for(
    #[pyo3(from_py_with = arg_real)] p_chamber: f64,
    #[pyo3(from_py_with = arg_real)] mdot: f64,
    #[pyo3(from_py_with = arg_class::<PyParams>)] params: Bound<'_, PyParams>,
) -> PyResult<f64> {
    let params = params.get();
    let p = &params.0;
    check_pressure("p_chamber", p_chamber)?;
    pneuctl_core::error::bounded("mdot", mdot, 1.0e6, "kg/s").py()?;
    Ok(PortGains::at(p, p_chamber).area_for(mdot, p.a_v_max))
}

/// The plant's right-hand side at one state: (ẋ, v̇, ṗ_a, ṗ_b) in
/// (m/s, m/s², Pa/s, Pa/s) for valve areas held and external load f_ext
/// (N), with the wall and the valve lag when given.
///
/// Args:
///     state: (x, v, p_a, p_b).
///     area_a, area_b (float): commanded signed valve areas, m^2.
///     params (ActuatorParams): the actuator.
///     f_ext (float): external load opposing +x, N (default 0).
///     wall (tuple | None): (x_wall, k_env, b_env) or a moving
///         (x_wall, k_env, b_env, amplitude, freq), as for ``Plant.wall``.
///     t (float): time, s (matters only for a moving wall; default 0).
///     valve_time_constant (float | None): the valves' spool lag τ, s, within
///         [1e-6, 1e3]. With it, the flows see the actual areas
///         ``valve_area`` and the result gains their rates
///         (dA_a/dt, dA_b/dt) = (A_cmd - A)/τ.
///     valve_area (tuple | None): the actual (lagged) areas (A_a, A_b), m^2;
///         required with valve_time_constant.
///
/// Returns:
///     tuple: 4 floats, or 6 with valve_time_constant.
#[pyfunction]
#[pyo3(signature = (state, area_a, area_b, params, f_ext = 0.0, *, wall = None, t = 0.0,
                    valve_time_constant = None, valve_area = None))]
#[allow(clippy::too_many_arguments)]
pub fn derivative(
    state: &Bound<'_, PyAny>,
    #[pyo3(from_py_with = arg_real)] area_a: f64,
    #[pyo3(from_py_with = arg_real)] area_b: f64,
    #[pyo3(from_py_with = arg_class::<PyParams>)] params: Bound<'_, PyParams>,
    #[pyo3(from_py_with = arg_real)] f_ext: f64,
    #[pyo3(from_py_with = arg_opt_wall)] wall: Option<pneuctl_core::Wall>,
    #[pyo3(from_py_with = arg_real)] t: f64,
    #[pyo3(from_py_with = arg_opt_real)] valve_time_constant: Option<f64>,
    valve_area: Option<&Bound<'_, PyAny>>,
) -> PyResult<Vec<f64>> {
    let params = params.get();
    let p = &params.0;
    let s = checked_state(state, params)?;
    let u = Input { area_a, area_b, f_ext };
    u.check(p).py()?;
    pneuctl_core::error::bounded("t", t, T_MAX, "s").py()?;
    let actual = match (valve_time_constant, valve_area) {
        (Some(tau), Some(a)) => {
            pneuctl_core::plant::ValveLag::check_tau(tau).py()?;
            let a = crate::convert::pair(a, "valve_area")?;
            check_area(p, "valve_area[0]", a[0]).py()?;
            check_area(p, "valve_area[1]", a[1]).py()?;
            a
        }
        (Some(_), None) => {
            return Err(input_error("argument valve_area is required with valve_time_constant (the actual areas)"))
        }
        (None, Some(_)) => {
            return Err(input_error("argument valve_area needs valve_time_constant (ideal valves have no lag state)"))
        }
        (None, None) => [area_a, area_b],
    };
    let (d, da, _) = derivative_full(p, &s, &u, wall.as_ref(), t, valve_time_constant, actual);
    let mut out = vec![d[0], d[1], d[2], d[3]];
    if valve_time_constant.is_some() {
        out.extend([da[0], da[1]]);
    }
    Ok(out)
}

/// Force of a unilateral wall on the piston (opposing +x), N:
/// k_env (x - x_w(t)) + b_env (v - ẋ_w(t)) min(1, (x - x_w(t))/ramp) for
/// x > x_w(t), never negative, zero out of contact; the damping ramps in
/// over the first 10 nm of penetration so the force is continuous at the
/// wall. x_w(t) = x_wall, or x_wall + amplitude sin(2 pi freq t).
///
/// Args:
///     x (float): piston position, m (|x| <= 100).
///     v (float): piston velocity, m/s (|v| <= 100).
///     x_wall (float), k_env (float), b_env (float): the wall (|x_wall| <=
///         100 m, k_env within (0, 1e12] N/m, b_env within [0, 1e9] N s/m).
///     amplitude (float), freq (float), t (float): its motion (default fixed).
#[pyfunction]
#[pyo3(signature = (x, v, x_wall, k_env, b_env, amplitude = 0.0, freq = 0.0, t = 0.0))]
#[allow(clippy::too_many_arguments)]
pub fn wall_force(
    #[pyo3(from_py_with = arg_real)] x: f64,
    #[pyo3(from_py_with = arg_real)] v: f64,
    #[pyo3(from_py_with = arg_real)] x_wall: f64,
    #[pyo3(from_py_with = arg_real)] k_env: f64,
    #[pyo3(from_py_with = arg_real)] b_env: f64,
    #[pyo3(from_py_with = arg_real)] amplitude: f64,
    #[pyo3(from_py_with = arg_real)] freq: f64,
    #[pyo3(from_py_with = arg_real)] t: f64,
) -> PyResult<f64> {
    let w = pneuctl_core::Wall::new(x_wall, k_env, b_env).and_then(|w| w.moving(amplitude, freq)).py()?;
    pneuctl_core::error::bounded("x", x, 100.0, "m").py()?;
    pneuctl_core::error::bounded("v", v, pneuctl_core::model::V_MAX, "m/s").py()?;
    pneuctl_core::error::bounded("t", t, T_MAX, "s").py()?;
    Ok(w.force(x, v, t))
}
