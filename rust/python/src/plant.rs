//! `pneuctl.Plant`: the RK4 plant, stepped from Python.

use std::sync::Mutex;

use pneuctl_core::plant::{FullState, Input, Plant, POLL_STEPS};
use pneuctl_core::State;
use pyo3::prelude::*;

use crate::convert::{arg_class, arg_int, arg_opt_real, arg_opt_wall, arg_real, lock, real_vec, state_tuple};
use crate::errors::{input_error, IntoPyResult};
use crate::interrupt::polled;
use crate::params::PyParams;
use crate::persist::{persist_methods, Persist};

/// Names of the entries of ``Plant.full_state``, in order.
const FULL_STATE_FIELDS: [&str; 9] =
    ["x", "v", "p_a", "p_b", "valve_area_a", "valve_area_b", "mass_in_a", "mass_in_b", "t"];

/// A simulated actuator: fixed-step classical RK4 of the state
/// (x m, v m/s, p_a Pa, p_b Pa), valve areas and load held over each step.
///
/// Args:
///     params (ActuatorParams): the plant's physics.
///     dt (float): RK4 step, s, within (0, 1] (default 1e-4).
///     state (tuple | None): initial (x, v, p_a, p_b); default at rest at
///         x = 0 with p_a halfway between p_atm and p_supply and p_b giving F = 0.
///
/// The plant's whole changing state (the four states, the actual valve
/// areas of the spool lag, the air let in, the clock) is ``full_state``:
/// get it and set it to step the plant from any point, as a stateless
/// wrapper (python-control, a gymnasium env) does. ``copy.copy``,
/// ``copy.deepcopy`` and pickle keep all of it, so a copy continues bitwise
/// like the original. One call of ``step`` takes at most 1e10 steps; a long
/// one releases the GIL and stops on Ctrl-C (KeyboardInterrupt, the plant
/// left at a consistent state).
///
/// Raises:
///     InputError: dt out of range, or a state outside the stroke, with a
///         non-finite entry or an implausible pressure or speed.
#[pyclass(frozen, name = "Plant", module = "pneuctl")]
pub struct PyPlant {
    pub inner: Mutex<Plant>,
    params: Py<PyParams>,
}

impl PyPlant {
    fn plant(&self) -> PyResult<std::sync::MutexGuard<'_, Plant>> {
        lock(&self.inner, "Plant")
    }
}

impl Persist for PyPlant {
    type Core = Plant;
    fn to_core(&self) -> PyResult<Plant> {
        Ok(self.plant()?.clone())
    }
    fn from_core(py: Python<'_>, core: Plant) -> PyResult<Self> {
        let params = Py::new(py, PyParams(core.params().clone()))?;
        Ok(Self { inner: Mutex::new(core), params })
    }
}

persist_methods!(PyPlant);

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
        Ok(Self { inner: Mutex::new(inner), params: params.unbind() })
    }

    /// Advance ``n`` RK4 steps with the valve areas and load held.
    ///
    /// Args:
    ///     area_a (float): signed valve area of chamber a, m^2, in
    ///         [-valve_area_max, valve_area_max]; > 0 opens to supply, < 0 to exhaust.
    ///     area_b (float): the same for chamber b.
    ///     f_ext (float): external load opposing +x, N, |f_ext| <= 1e9 (default 0).
    ///     n (int): number of steps, 1 to 1e10 (default 1). Past 32768
    ///         steps the GIL is released and Ctrl-C stops the call.
    ///
    /// Returns:
    ///     tuple[float, float, float, float]: the new state (x, v, p_a, p_b).
    ///
    /// Raises:
    ///     InputError: an area out of range or non-finite, n out of range,
    ///         or the integration diverged (dt too long, or a load the end
    ///         stops cannot hold); the plant keeps its last good state.
    ///     KeyboardInterrupt: Ctrl-C during a long call (the plant stops at
    ///         the end of a slice of steps, usable).
    #[pyo3(signature = (area_a, area_b, f_ext = 0.0, n = 1))]
    fn step(
        &self,
        py: Python<'_>,
        #[pyo3(from_py_with = arg_real)] area_a: f64,
        #[pyo3(from_py_with = arg_real)] area_b: f64,
        #[pyo3(from_py_with = arg_real)] f_ext: f64,
        #[pyo3(from_py_with = arg_int)] n: i64,
    ) -> PyResult<(f64, f64, f64, f64)> {
        let n = Plant::check_steps(u64::try_from(n).unwrap_or(0)).py()?;
        let u = Input { area_a, area_b, f_ext };
        let mut plant = self.plant()?;
        if n <= POLL_STEPS {
            // `Plant::step` is these two checks and `step_unchecked`; n is checked above.
            u.check(plant.params()).py()?;
            return Ok(state_tuple(&plant.step_unchecked(&u, n).py()?));
        }
        let p: &mut Plant = &mut plant;
        polled(py, |poll| p.step_polled(&u, n, poll)).map(|s| state_tuple(&s))
    }

    /// Back to t = 0 at ``state`` (default: at rest, as at construction),
    /// valves closed, no air let in. To continue from a saved point with
    /// the valve lag's state and the clock, set ``full_state`` instead.
    #[pyo3(signature = (state = None))]
    fn reset(&self, state: Option<&Bound<'_, PyAny>>) -> PyResult<()> {
        let s0 = state.map(crate::convert::state).transpose()?;
        self.plant()?.reset(s0).py()
    }

    /// Present state (x m, v m/s, p_a Pa, p_b Pa). Read-only: start from
    /// a state with ``reset(state=...)``, or continue from a point with
    /// ``full_state``.
    #[getter(state)]
    fn get_state(&self) -> PyResult<(f64, f64, f64, f64)> {
        Ok(state_tuple(&self.plant()?.state()))
    }

    /// Refused, pointing to the two ways to set a state (a bare "can't set
    /// attribute" names neither).
    #[setter(state)]
    #[allow(clippy::unused_self)] // PyO3 setters are methods; this one only refuses
    fn set_state(&self, _value: &Bound<'_, PyAny>) -> PyResult<()> {
        Err(pyo3::exceptions::PyAttributeError::new_err(
            "Plant.state is read-only: use plant.reset(state=(x, v, p_a, p_b)) to start from a state at t = 0, or \
             set plant.full_state (9 numbers, Plant.full_state_fields) to continue from a point with its clock and \
             valve areas",
        ))
    }

    /// Everything that changes as the plant runs, as a tuple of 9 floats
    /// named by ``Plant.full_state_fields``: (x m, v m/s, p_a Pa, p_b Pa,
    /// valve_area_a m^2, valve_area_b m^2 (the actual, lagged areas),
    /// mass_in_a kg, mass_in_b kg (air let in), t s (the clock)).
    ///
    /// Set it (any sequence of 9 numbers) to continue from that point:
    /// the plant then steps exactly as the one it was taken from. The state
    /// may be a little past the stroke (an end stop compressed) but must be
    /// inside the cylinder and plausible; areas within ±valve_area_max.
    #[getter(full_state)]
    fn get_full_state(&self) -> PyResult<[f64; 9]> {
        let f = self.plant()?.full_state();
        let s = f.state;
        Ok([s.x, s.v, s.p_a, s.p_b, f.valve_area[0], f.valve_area[1], f.mass_in[0], f.mass_in[1], f.t])
    }

    #[setter(full_state)]
    fn set_full_state(&self, value: &Bound<'_, PyAny>) -> PyResult<()> {
        let v = real_vec(value, Some("full_state"))?;
        let [x, vel, p_a, p_b, a_a, a_b, m_a, m_b, t] = v[..] else {
            return Err(input_error(format!(
                "argument 'full_state': expected 9 numbers ({}), got {}",
                FULL_STATE_FIELDS.join(", "),
                v.len()
            )));
        };
        let full = FullState { state: State::new(x, vel, p_a, p_b), valve_area: [a_a, a_b], mass_in: [m_a, m_b], t };
        self.plant()?.set_full_state(&full).py()
    }

    /// Names of the entries of ``full_state``, in order.
    #[classattr]
    fn full_state_fields() -> [&'static str; 9] {
        FULL_STATE_FIELDS
    }

    /// The clock, s: time since the last reset (or since the t of the last
    /// full_state set).
    #[getter]
    fn t(&self) -> PyResult<f64> {
        Ok(self.plant()?.t())
    }

    /// RK4 step, s.
    #[getter]
    fn dt(&self) -> PyResult<f64> {
        Ok(self.plant()?.dt())
    }

    /// The plant's parameters.
    #[getter]
    fn params(&self, py: Python<'_>) -> Py<PyParams> {
        self.params.clone_ref(py)
    }

    /// Net air mass that entered chambers (a, b) through their valves since
    /// the last reset, kg (integrated with the same RK4 weights as the state).
    #[getter]
    fn mass_in(&self) -> PyResult<(f64, f64)> {
        let m = self.plant()?.mass_in();
        Ok((m[0], m[1]))
    }

    /// The wall in the piston's way as (x_wall m, k_env N/m, b_env N s/m),
    /// or (x_wall, k_env, b_env, amplitude m, freq Hz) for a moving one, or None.
    #[getter(wall)]
    fn get_wall<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, pyo3::types::PyTuple>>> {
        crate::convert::wall_tuple(py, self.plant()?.wall().copied())
    }

    /// Put a unilateral wall at x_wall pushing back with
    /// k_env (x - x_wall) + b_env v for x > x_wall (never pulling); with
    /// five numbers the wall moves as x_wall + amplitude sin(2 pi freq t)
    /// (the damping then acts on the relative speed). None removes it.
    #[setter(wall)]
    fn set_wall(&self, #[pyo3(from_py_with = arg_opt_wall)] wall: Option<pneuctl_core::Wall>) -> PyResult<()> {
        self.plant()?.set_wall(wall);
        Ok(())
    }

    /// Valve spool time constant τ, s (None: ideal valves). The actual area
    /// then follows the command through τ dA/dt = A_cmd - A, solved exactly per step.
    #[getter(valve_time_constant)]
    fn get_valve_tau(&self) -> PyResult<Option<f64>> {
        Ok(self.plant()?.valve_lag())
    }

    #[setter(valve_time_constant)]
    fn set_valve_tau(&self, #[pyo3(from_py_with = arg_opt_real)] tau: Option<f64>) -> PyResult<()> {
        self.plant()?.set_valve_lag(tau).py()
    }

    /// Actual signed valve areas (a, b) after the last step, m^2.
    #[getter]
    fn valve_area(&self) -> PyResult<(f64, f64)> {
        let a = self.plant()?.valve_area();
        Ok((a[0], a[1]))
    }

    fn __repr__(&self) -> PyResult<String> {
        let p = self.plant()?;
        let s = p.state();
        Ok(format!(
            "Plant(t={:.6}, dt={}, state=(x={:.6}, v={:.6}, p_a={:.1}, p_b={:.1}))",
            p.t(),
            p.dt(),
            s.x,
            s.v,
            s.p_a,
            s.p_b
        ))
    }
}
