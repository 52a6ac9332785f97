//! `pneuctl.Chambers`: the chamber-only component, stepped from Python with
//! the piston's motion given from outside.

use std::sync::Mutex;

use pneuctl_core::chambers::{Chambers, Motion};
use pneuctl_core::plant::Input;
use pyo3::prelude::*;

use crate::convert::{arg_class, arg_int, arg_opt_real, arg_real};
use crate::errors::IntoPyResult;
use crate::params::PyParams;
use crate::persist::persist_locked;

/// The two chambers of the cylinder with their valves, without the piston:
/// state (p_a Pa, p_b Pa, the actual valve areas of the spool lag, a clock),
/// stepped with classical RK4 with the piston's position x (m) and velocity
/// v (m/s) given from outside, returning the piston force F of Eq. (1).
///
/// The pressure rates are Eq. (3) (polytropic, V_a = A_a (x_mid,a + x),
/// V_b = A_b (x_mid,b - x), Eqs. (9), (14)) with the valve flow (4): bitwise
/// the ``Plant``'s at the same (x, v, p_a, p_b) inside the stroke. Over one
/// ``step`` the motion is held (x, v constant) or, given ``x_end`` and
/// ``v_end``, linear in time from (x, v) to (x_end, v_end); each RK4 stage
/// takes the motion at its own time. So a step is not bitwise a coupled
/// plant step (whose stages move x with their own slopes): driven by a
/// plant's x, v samples the pressures agree to the order of the step.
///
/// Soft stops: a position past the stroke (|x| > stroke/2, an end stop
/// pressed) is clamped to it, x_c = clamp(x, -L/2, L/2), each chamber
/// keeping its dead volume; the velocity that would shrink a clamped
/// chamber further is taken as 0. A position outside the cylinder
/// (|x| >= stroke/2 + dead_length) is refused.
///
/// Args:
///     params (ActuatorParams): the physics.
///     dt (float): RK4 step, s, within [1e-9, 1] (default 1e-4).
///     p_a (float): initial chamber a pressure, Pa absolute.
///     p_b (float): initial chamber b pressure, Pa absolute.
///     valve_time_constant (float | None): valve spool lag τ, s (None: ideal).
///
/// ``copy.copy``, ``copy.deepcopy`` and pickle keep the whole state.
///
/// Raises:
///     InputError: dt, a pressure or the time constant out of range.
#[pyclass(frozen, name = "Chambers", module = "pneuctl")]
pub struct PyChambers {
    inner: Mutex<Chambers>,
}

persist_locked!(PyChambers, Chambers, "Chambers", chambers);

#[pymethods]
impl PyChambers {
    #[new]
    #[pyo3(signature = (params, p_a, p_b, dt = 1e-4, valve_time_constant = None))]
    fn new(
        #[pyo3(from_py_with = arg_class::<PyParams>)] params: Bound<'_, PyParams>,
        #[pyo3(from_py_with = arg_real)] p_a: f64,
        #[pyo3(from_py_with = arg_real)] p_b: f64,
        #[pyo3(from_py_with = arg_real)] dt: f64,
        #[pyo3(from_py_with = arg_opt_real)] valve_time_constant: Option<f64>,
    ) -> PyResult<Self> {
        let mut c = Chambers::new(params.get().0.clone(), dt, p_a, p_b).py()?;
        c.set_valve_lag(valve_time_constant).py()?;
        Ok(Self { inner: Mutex::new(c) })
    }

    /// Advance ``n`` RK4 steps with the valve commands held and the piston
    /// moving as given.
    ///
    /// Args:
    ///     x (float): piston position at the start, m, inside the cylinder.
    ///     v (float): piston velocity at the start, m/s, |v| <= 100.
    ///     area_a (float): signed valve area commanded for chamber a, m^2,
    ///         in [-valve_area_max, valve_area_max].
    ///     area_b (float): the same for chamber b.
    ///     n (int): number of steps, 1 to 1e7 (default 1; a call is at
    ///         most a fraction of a second: loop for longer runs).
    ///     x_end (float | None): position at the end of the n steps, m
    ///         (None: x held).
    ///     v_end (float | None): velocity at the end, m/s (None: v held).
    ///
    /// Returns:
    ///     float: the piston force F of Eq. (1) at the end, N.
    ///
    /// Raises:
    ///     InputError: an argument out of range (named), or the
    ///         integration diverged (dt too long; the state kept).
    #[pyo3(signature = (x, v, area_a, area_b, n = 1, x_end = None, v_end = None))]
    #[allow(clippy::too_many_arguments)]
    fn step(
        &self,
        #[pyo3(from_py_with = arg_real)] x: f64,
        #[pyo3(from_py_with = arg_real)] v: f64,
        #[pyo3(from_py_with = arg_real)] area_a: f64,
        #[pyo3(from_py_with = arg_real)] area_b: f64,
        #[pyo3(from_py_with = arg_int)] n: i64,
        #[pyo3(from_py_with = arg_opt_real)] x_end: Option<f64>,
        #[pyo3(from_py_with = arg_opt_real)] v_end: Option<f64>,
    ) -> PyResult<f64> {
        let n = usize::try_from(n).unwrap_or(0);
        let m = Motion::linear(x, v, x_end.unwrap_or(x), v_end.unwrap_or(v));
        self.chambers()?.step(&Input { area_a, area_b, f_ext: 0.0 }, &m, n).py()
    }

    /// The pressure rates (dp_a/dt, dp_b/dt), Pa/s, Eq. (3), at the present
    /// pressures with the piston at (x, v) (soft-stop rule applied) and the
    /// valve areas taken as the actual areas.
    ///
    /// Raises:
    ///     InputError: an argument out of range (named).
    fn derivative(
        &self,
        #[pyo3(from_py_with = arg_real)] x: f64,
        #[pyo3(from_py_with = arg_real)] v: f64,
        #[pyo3(from_py_with = arg_real)] area_a: f64,
        #[pyo3(from_py_with = arg_real)] area_b: f64,
    ) -> PyResult<(f64, f64)> {
        let d = self.chambers()?.derivative(x, v, &Input { area_a, area_b, f_ext: 0.0 }).py()?;
        Ok((d[0], d[1]))
    }

    /// Chamber pressures (p_a, p_b), Pa absolute; settable.
    #[getter(pressures)]
    fn get_pressures(&self) -> PyResult<(f64, f64)> {
        Ok(self.chambers()?.pressures())
    }

    #[setter(pressures)]
    fn set_pressures(&self, value: (f64, f64)) -> PyResult<()> {
        self.chambers()?.set_pressures(value.0, value.1).py()
    }

    /// Piston force F = p_a A_a - p_b A_b - p_atm A_r of Eq. (1), N.
    #[getter]
    fn force(&self) -> PyResult<f64> {
        Ok(self.chambers()?.force())
    }

    /// Actual signed valve areas (a, b) after the last step, m^2; settable
    /// (within ±valve_area_max).
    #[getter(valve_area)]
    fn get_valve_area(&self) -> PyResult<(f64, f64)> {
        let a = self.chambers()?.valve_area();
        Ok((a[0], a[1]))
    }

    #[setter(valve_area)]
    fn set_valve_area(&self, value: (f64, f64)) -> PyResult<()> {
        self.chambers()?.set_valve_area([value.0, value.1]).py()
    }

    /// Valve spool time constant τ, s (None: ideal valves).
    #[getter(valve_time_constant)]
    fn get_valve_tau(&self) -> PyResult<Option<f64>> {
        Ok(self.chambers()?.valve_lag())
    }

    #[setter(valve_time_constant)]
    fn set_valve_tau(&self, #[pyo3(from_py_with = arg_opt_real)] tau: Option<f64>) -> PyResult<()> {
        self.chambers()?.set_valve_lag(tau).py()
    }

    /// The clock, s.
    #[getter]
    fn t(&self) -> PyResult<f64> {
        Ok(self.chambers()?.t())
    }

    /// RK4 step, s.
    #[getter]
    fn dt(&self) -> PyResult<f64> {
        Ok(self.chambers()?.dt())
    }

    /// The parameters.
    #[getter]
    fn params(&self) -> PyResult<PyParams> {
        Ok(PyParams(self.chambers()?.params().clone()))
    }

    fn __repr__(&self) -> PyResult<String> {
        let c = self.chambers()?;
        let (pa, pb) = c.pressures();
        Ok(format!("Chambers(t={:.6}, dt={}, p_a={pa:.1}, p_b={pb:.1})", c.t(), c.dt()))
    }
}
