//! `pneuctl.Plant`: the RK4 plant of SPEC 2, stepped from Python.

use pneuctl_core::plant::{Input, Plant, Wall};
use pyo3::prelude::*;

use crate::convert::state_tuple;
use crate::convert::{arg_class, arg_int, arg_opt_real, arg_opt_triple, arg_real};
use crate::errors::IntoPyResult;
use crate::params::PyParams;

/// A simulated actuator (SPEC 2): fixed-step classical RK4 of the state
/// (x m, v m/s, p_a Pa, p_b Pa), valve areas and load held over each step.
///
/// Args:
///     params (ActuatorParams): the plant's physics.
///     dt (float): RK4 step, s (default 1e-4).
///     state (tuple | None): initial (x, v, p_a, p_b); default at rest at
///         x = 0 with p_a halfway between p_atm and p_supply and p_b giving F = 0.
///
/// Raises:
///     InputError: dt <= 0, or a state outside the stroke or with a
///         non-positive or non-finite entry.
#[pyclass(name = "Plant", module = "pneuctl")]
pub struct PyPlant {
    pub inner: Plant,
    params: Py<PyParams>,
}

#[pymethods]
impl PyPlant {
    #[new]
    #[pyo3(signature = (params, dt = 1e-4, state = None))]
    fn new(
        #[pyo3(from_py_with = arg_class::<PyParams>)] params: Bound<'_, PyParams>,
        #[pyo3(from_py_with = arg_real)] dt: f64,
        state: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let s0 = state.map(crate::convert::state).transpose()?;
        let inner = Plant::new(params.get().0.clone(), dt, s0).py()?;
        Ok(Self { inner, params: params.unbind() })
    }

    /// Advance ``n`` RK4 steps with the valve areas and load held.
    ///
    /// Args:
    ///     area_a (float): signed valve area of chamber a, m^2, in
    ///         [-valve_area_max, valve_area_max]; > 0 opens to supply, < 0 to exhaust.
    ///     area_b (float): the same for chamber b.
    ///     f_ext (float): external load opposing +x, N (default 0).
    ///     n (int): number of steps (default 1).
    ///
    /// Returns:
    ///     tuple[float, float, float, float]: the new state (x, v, p_a, p_b).
    ///
    /// Raises:
    ///     InputError: an area out of range or non-finite, n < 1, or the
    ///         integration diverged (dt too long); the plant keeps its last good state.
    #[pyo3(signature = (area_a, area_b, f_ext = 0.0, n = 1))]
    fn step(
        &mut self,
        #[pyo3(from_py_with = arg_real)] area_a: f64,
        #[pyo3(from_py_with = arg_real)] area_b: f64,
        #[pyo3(from_py_with = arg_real)] f_ext: f64,
        #[pyo3(from_py_with = arg_int)] n: i64,
    ) -> PyResult<(f64, f64, f64, f64)> {
        let n = crate::convert::count(n, "n")?;
        let s = self.inner.step(&Input { area_a, area_b, f_ext }, n).py()?;
        Ok(state_tuple(&s))
    }

    /// Back to t = 0 at ``state`` (default: at rest, as at construction).
    #[pyo3(signature = (state = None))]
    fn reset(&mut self, state: Option<&Bound<'_, PyAny>>) -> PyResult<()> {
        let s0 = state.map(crate::convert::state).transpose()?;
        self.inner.reset(s0).py()
    }

    /// Present state (x m, v m/s, p_a Pa, p_b Pa).
    #[getter(state)]
    fn get_state(&self) -> (f64, f64, f64, f64) {
        state_tuple(&self.inner.state())
    }

    /// Time since the last reset, s.
    #[getter]
    fn t(&self) -> f64 {
        self.inner.t()
    }

    /// RK4 step, s.
    #[getter]
    fn dt(&self) -> f64 {
        self.inner.dt()
    }

    /// The plant's parameters.
    #[getter]
    fn params(&self, py: Python<'_>) -> Py<PyParams> {
        self.params.clone_ref(py)
    }

    /// Net air mass that entered chambers (a, b) through their valves since
    /// the last reset, kg (integrated with the same RK4 weights as the state).
    #[getter]
    fn mass_in(&self) -> (f64, f64) {
        let m = self.inner.mass_in();
        (m[0], m[1])
    }

    /// The wall in the piston's way as (x_wall m, k_env N/m, b_env N s/m), or None.
    #[getter(wall)]
    fn get_wall(&self) -> Option<(f64, f64, f64)> {
        self.inner.wall().map(|w| (w.x_w, w.k_env, w.b_env))
    }

    /// Put a unilateral wall at x_wall pushing back with
    /// k_env (x - x_wall) + b_env v for x > x_wall (never pulling); None removes it.
    #[setter(wall)]
    fn set_wall(&mut self, #[pyo3(from_py_with = arg_opt_triple)] wall: Option<(f64, f64, f64)>) -> PyResult<()> {
        let w = wall.map(|(x_w, k, b)| Wall::new(x_w, k, b)).transpose().py()?;
        self.inner.set_wall(w);
        Ok(())
    }

    /// Valve spool time constant τ, s (None: ideal valves). The actual area
    /// then follows the command through τ dA/dt = A_cmd - A, solved exactly per step.
    #[getter(valve_time_constant)]
    fn get_valve_tau(&self) -> Option<f64> {
        self.inner.valve_lag()
    }

    #[setter(valve_time_constant)]
    fn set_valve_tau(&mut self, #[pyo3(from_py_with = arg_opt_real)] tau: Option<f64>) -> PyResult<()> {
        self.inner.set_valve_lag(tau).py()
    }

    /// Actual signed valve areas (a, b) after the last step, m^2.
    #[getter]
    fn valve_area(&self) -> (f64, f64) {
        let a = self.inner.valve_area();
        (a[0], a[1])
    }

    fn __repr__(&self) -> String {
        let s = self.inner.state();
        format!(
            "Plant(t={:.6}, dt={}, state=(x={:.6}, v={:.6}, p_a={:.1}, p_b={:.1}))",
            self.inner.t(),
            self.inner.dt(),
            s.x,
            s.v,
            s.p_a,
            s.p_b
        )
    }
}
