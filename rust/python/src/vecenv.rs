//! `pneuctl._core.EnvBatch`: N gymnasium episodes stepped in one call
//! (`pneuctl_core::vecenv`), the engine of `pneuctl.gym`'s single and vector
//! environments. A step releases the GIL; a long one (many environments,
//! many substeps) runs on a worker thread while this one polls for Ctrl-C.

use std::sync::atomic::AtomicBool;
use std::sync::Mutex;

use numpy::{PyArray1, PyArrayMethods, PyUntypedArrayMethods};
use pneuctl_core::plant::POLL_STEPS;
use pneuctl_core::vecenv::{
    flag, Autoreset, DemandSpec, EnvSpec, Kind, Randomize, StepBuffers, Target, Task, VecEnv, OBS_BOUND,
};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyTuple};

use crate::control::PySmc;
use crate::convert::{
    arg_class, arg_int, arg_opt_class, arg_opt_dict, arg_opt_int, arg_opt_real, arg_real, arg_str, real, real_array,
    real_vec, type_name,
};
use crate::errors::{input_error, type_error, IntoPyResult};
use crate::interrupt::sliced;
use crate::params::PyParams;
use crate::sensors::PySensors;

/// RK4 steps above which a step runs on a worker thread, polling Ctrl-C.
const POLL_WORK: usize = 8 * POLL_STEPS;

/// A range `(lo, hi)` from one number (lo = hi) or two.
fn range(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<(f64, f64)> {
    if let Ok(v) = real(obj, name) {
        return Ok((v, v));
    }
    let v = real_vec(obj, Some(name))?;
    match v[..] {
        [lo, hi] => Ok((lo, hi)),
        _ => Err(input_error(format!("argument '{name}': expected a number or (lo, hi), got {} numbers", v.len()))),
    }
}

/// The domain randomisation: {keyword: (lo, hi) or a number}.
fn randomization(d: Option<&Bound<'_, PyDict>>) -> PyResult<Randomize> {
    let mut r = Randomize::default();
    let Some(d) = d else { return Ok(r) };
    for (k, v) in d.iter() {
        let key: String =
            k.extract().map_err(|_| type_error("argument 'randomize': keys must be parameter names (str)"))?;
        let name = format!("randomize[{key:?}]");
        let (lo, hi) = range(&v, &name)?;
        match key.as_str() {
            "valve_time_constant" => r.valve_time_constant = Some((lo, hi)),
            "k_env" => r.k_env = Some((lo, hi)),
            _ => r.params.push((key, lo, hi)),
        }
    }
    Ok(r)
}

/// The position task's reference: a `Reference`, a number, or "random".
fn target(obj: &Bound<'_, PyAny>, amplitude: f64, freq: (f64, f64)) -> PyResult<Target> {
    if let Ok(s) = obj.extract::<String>() {
        return match s.as_str() {
            "random" => Ok(Target::Random { amplitude, freq }),
            _ => Err(input_error(format!(
                "argument reference = {s:?} is invalid: must be a pneuctl.Reference, a number or \"random\""
            ))),
        };
    }
    crate::control::reference(obj, "reference").map(Target::Given)
}

/// An action pair: a 1-D float32/float64 array of 2 read in place, a tuple
/// or list of 2 numbers, or anything `convert::real_array` takes.
fn action_pair(obj: &Bound<'_, PyAny>) -> PyResult<[f64; 2]> {
    if let Ok(a) = obj.cast::<PyArray1<f32>>() {
        if let Ok(r) = a.try_readonly() {
            if let Ok(&[x, y]) = r.as_slice() {
                return Ok([f64::from(x), f64::from(y)]);
            }
        }
    }
    if let Ok(a) = obj.cast::<PyArray1<f64>>() {
        if let Ok(r) = a.try_readonly() {
            if let Ok(&[x, y]) = r.as_slice() {
                return Ok([x, y]);
            }
        }
    }
    if let Ok(t) = obj.cast::<PyTuple>() {
        if t.len() == 2 {
            return Ok([real(&t.get_item(0)?, "action[0]")?, real(&t.get_item(1)?, "action[1]")?]);
        }
    }
    let v = real_vec(obj, Some("action"))?;
    match v[..] {
        [x, y] => Ok([x, y]),
        _ => Err(input_error(format!("argument 'action': expected 2 numbers, got {}", v.len()))),
    }
}

/// A seed list: one int or None per environment.
fn seeds(obj: &Bound<'_, PyAny>, n: usize) -> PyResult<Vec<Option<u64>>> {
    let Some(items) = crate::convert::list_items(obj, Some("seeds"), n)? else {
        return Err(type_error(format!("argument 'seeds': expected a list of int or None, got {}", type_name(obj))));
    };
    if items.len() != n {
        return Err(input_error(format!(
            "argument 'seeds': expected {n} seeds (one per environment), got {}",
            items.len()
        )));
    }
    items
        .iter()
        .enumerate()
        .map(
            |(i, s)| {
                if s.is_none() {
                    Ok(None)
                } else {
                    crate::convert::seed(s, Some(&format!("seeds[{i}]"))).map(Some)
                }
            },
        )
        .collect()
}

/// N environments sharing one specification, stepped together in Rust.
///
/// The engine behind ``pneuctl.gym``'s environments (which document the
/// arguments); use those. Observations are float32 rows of ``obs_dim``;
/// see ``pneuctl.gym`` for their meaning, the rewards and the terminations.
#[pyclass(frozen, name = "EnvBatch", module = "pneuctl")]
pub struct PyEnvBatch {
    inner: Mutex<VecEnv>,
}

crate::persist::persist_locked!(PyEnvBatch, VecEnv, "EnvBatch", batch);

/// Step `v` with `actions` into `o`, the GIL released; a long step runs on
/// a worker while this thread polls for Ctrl-C.
fn run_step(py: Python<'_>, v: &mut VecEnv, actions: &[f64], o: &mut StepBuffers) -> PyResult<()> {
    let go = AtomicBool::new(true);
    if v.len() * v.spec().work() <= POLL_WORK {
        return py.detach(|| v.step(actions, o.out(), &go)).py();
    }
    sliced(py, ("step", "a worker that does not panic"), |go| v.step(actions, o.out(), go))
}

fn info_of<'py>(py: Python<'py>, flags: u8) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    if flags & flag::END_STOP != 0 {
        d.set_item("end_stop", true)?;
    }
    if flags & flag::DIVERGED != 0 {
        d.set_item("diverged", true)?;
    }
    Ok(d)
}

#[pymethods]
impl PyEnvBatch {
    #[new]
    #[pyo3(signature = (params, num_envs, *, kind, task, reference, reference_amplitude, reference_freq, x_wall,
                        k_env, zeta_env, f_c, initial_x, dt_control, substeps, max_episode_steps, sensors,
                        valve_time_constant, randomize, error_scale, action_cost, termination_penalty,
                        controller, control_per_step, action, force_range, stiffness_range, force_rate,
                        stiffness_rate, autoreset_mode, simd = None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        #[pyo3(from_py_with = arg_class::<PyParams>)] params: Bound<'_, PyParams>,
        #[pyo3(from_py_with = arg_int)] num_envs: i64,
        #[pyo3(from_py_with = arg_str)] kind: String,
        #[pyo3(from_py_with = arg_str)] task: String,
        reference: &Bound<'_, PyAny>,
        #[pyo3(from_py_with = arg_real)] reference_amplitude: f64,
        reference_freq: &Bound<'_, PyAny>,
        #[pyo3(from_py_with = arg_real)] x_wall: f64,
        #[pyo3(from_py_with = arg_real)] k_env: f64,
        #[pyo3(from_py_with = arg_real)] zeta_env: f64,
        f_c: &Bound<'_, PyAny>,
        initial_x: &Bound<'_, PyAny>,
        #[pyo3(from_py_with = arg_real)] dt_control: f64,
        #[pyo3(from_py_with = arg_int)] substeps: i64,
        #[pyo3(from_py_with = arg_int)] max_episode_steps: i64,
        #[pyo3(from_py_with = arg_opt_class::<PySensors>)] sensors: Option<Bound<'_, PySensors>>,
        #[pyo3(from_py_with = arg_opt_real)] valve_time_constant: Option<f64>,
        #[pyo3(from_py_with = arg_opt_dict)] randomize: Option<Bound<'_, PyDict>>,
        #[pyo3(from_py_with = arg_real)] error_scale: f64,
        #[pyo3(from_py_with = arg_real)] action_cost: f64,
        #[pyo3(from_py_with = arg_real)] termination_penalty: f64,
        #[pyo3(from_py_with = arg_opt_class::<PySmc>)] controller: Option<Bound<'_, PySmc>>,
        #[pyo3(from_py_with = arg_opt_int)] control_per_step: Option<i64>,
        #[pyo3(from_py_with = arg_str)] action: String,
        force_range: &Bound<'_, PyAny>,
        stiffness_range: &Bound<'_, PyAny>,
        #[pyo3(from_py_with = arg_real)] force_rate: f64,
        #[pyo3(from_py_with = arg_real)] stiffness_rate: f64,
        #[pyo3(from_py_with = arg_str)] autoreset_mode: String,
        simd: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let path = crate::sim::simd_path(simd)?;
        let p = params.get().0.clone();
        let n = crate::convert::count(num_envs, "num_envs")?;
        let as_usize = |v: i64, name: &str| crate::convert::count(v, name);
        let kind = match kind.as_str() {
            "valves" => Kind::Valves,
            "force_stiffness" => {
                let ctrl = match &controller {
                    Some(c) => c.get().ctrl()?.clone(),
                    None => pneuctl_core::SlidingModeController::new(
                        p.clone(),
                        pneuctl_core::SlidingModeController::DEFAULT_KAPPA,
                        pneuctl_core::SlidingModeController::DEFAULT_PHI,
                        pneuctl_core::Mode::Track,
                    )
                    .py()?,
                };
                if ctrl.mode() != pneuctl_core::Mode::Track {
                    return Err(input_error(
                        "argument 'controller': the force/stiffness environment needs mode \"track\" (the agent sets K_d)",
                    ));
                }
                let rates = match action.as_str() {
                    "value" => false,
                    "rate" => true,
                    other => {
                        return Err(input_error(format!(
                            "argument action = {other:?} is invalid: must be one of \"value\", \"rate\""
                        )))
                    }
                };
                Kind::Demand(DemandSpec {
                    ctrl,
                    control_per_step: as_usize(control_per_step.unwrap_or(10), "control_per_step")?,
                    rates,
                    force: range(force_range, "force_range")?,
                    stiffness: range(stiffness_range, "stiffness_range")?,
                    force_rate,
                    stiffness_rate,
                })
            }
            other => {
                return Err(input_error(format!(
                    "argument kind = {other:?} is invalid: must be one of \"valves\", \"force_stiffness\""
                )))
            }
        };
        let task = match task.as_str() {
            "position" => {
                Task::Position(target(reference, reference_amplitude, range(reference_freq, "reference_freq")?)?)
            }
            "contact" => Task::Contact { x_wall, k_env, zeta_env, f_c: range(f_c, "f_c")? },
            other => {
                return Err(input_error(format!(
                    "argument task = {other:?} is invalid: must be one of \"position\", \"contact\""
                )))
            }
        };
        let spec = EnvSpec {
            params: p,
            kind,
            task,
            dt_control,
            substeps: as_usize(substeps, "substeps")?,
            max_episode_steps: u64::try_from(max_episode_steps).unwrap_or(0),
            sensors: sensors.map(|s| s.get().inner),
            valve_time_constant,
            initial_x: range(initial_x, "initial_x")?,
            randomize: randomization(randomize.as_ref())?,
            error_scale,
            action_cost,
            termination_penalty,
        };
        let mode = Autoreset::parse(&autoreset_mode).py()?;
        let mut batch = VecEnv::new(spec, n, mode).py()?;
        batch.set_simd(path).py()?;
        Ok(Self { inner: Mutex::new(batch) })
    }

    /// Reset the environments (those where ``mask`` is True, or all).
    ///
    /// Args:
    ///     seeds (list[int | None]): one per environment; an int reseeds its
    ///         generator (required at an environment's first reset), None
    ///         draws the next episode from it.
    ///     mask (numpy.ndarray | None): bool (N,): which to reset.
    ///
    /// Returns:
    ///     numpy.ndarray: every environment's observation, float32 (N, obs_dim).
    #[pyo3(signature = (seeds, mask = None))]
    fn reset<'py>(
        &self,
        py: Python<'py>,
        seeds: &Bound<'py, PyAny>,
        mask: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let mut v = self.batch()?;
        let (n, d) = (v.len(), v.obs_dim());
        let seeds = self::seeds(seeds, n)?;
        let mask = mask.filter(|m| !m.is_none()).map(|m| crate::convert::bools(m, "mask", n)).transpose()?;
        let mut obs = vec![0.0f32; n * d];
        v.reset(&seeds, mask.as_deref(), &mut obs).py()?;
        v.observe(&mut obs).py()?;
        drop(v);
        Ok(PyArray1::from_vec(py, obs).reshape([n, d])?.into_any())
    }

    /// Every environment's present observation, float32 (N, obs_dim).
    fn observe<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let v = self.batch()?;
        let (n, d) = (v.len(), v.obs_dim());
        let mut obs = vec![0.0f32; n * d];
        v.observe(&mut obs).py()?;
        Ok(PyArray1::from_vec(py, obs).reshape([n, d])?.into_any())
    }

    /// One agent step of every environment (GIL released).
    ///
    /// Args:
    ///     actions: (N, 2) real array-like, each entry finite (clipped to [-1, 1]).
    ///
    /// Returns:
    ///     tuple: (obs float32 (N, obs_dim), reward float64 (N,), terminated
    ///     bool (N,), truncated bool (N,), flags uint8 (N,) (1 end stop,
    ///     2 diverged, 4 time limit, 8 reset by next-step autoreset),
    ///     final_obs float32 (N, obs_dim): the ending episode's last
    ///     observation where same-step autoreset reset it, else zeros).
    fn step<'py>(&self, py: Python<'py>, actions: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyTuple>> {
        let a = real_array(actions, Some("actions"))?;
        let mut v = self.batch()?;
        let (n, d) = (v.len(), v.obs_dim());
        if a.shape() != [n, 2] && !(n == 1 && a.shape() == [2]) {
            return Err(input_error(format!("argument 'actions': expected shape ({n}, 2), got {:?}", a.shape())));
        }
        let a = a.readonly();
        let mut o = StepBuffers::new(n, d);
        run_step(py, &mut v, a.as_slice()?, &mut o)?;
        drop(v);
        let shape = [n, d];
        (
            PyArray1::from_vec(py, o.obs).reshape(shape)?,
            PyArray1::from_vec(py, o.reward),
            PyArray1::from_vec(py, o.terminated),
            PyArray1::from_vec(py, o.truncated),
            PyArray1::from_vec(py, o.flags),
            PyArray1::from_vec(py, o.final_obs).reshape(shape)?,
        )
            .into_pyobject(py)
    }

    /// Reset environment 0 of a batch of one: the single environment's reset.
    ///
    /// Returns:
    ///     numpy.ndarray: its observation, float32 (obs_dim,).
    #[pyo3(signature = (seed = None))]
    fn reset_one<'py>(&self, py: Python<'py>, seed: Option<&Bound<'py, PyAny>>) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let seed = seed.filter(|s| !s.is_none()).map(|s| crate::convert::seed(s, Some("seed"))).transpose()?;
        let mut v = self.batch()?;
        let d = v.obs_dim();
        if v.len() != 1 {
            return Err(input_error("reset_one is for a batch of one environment"));
        }
        let mut obs = vec![0.0f32; d];
        v.reset(&[seed], None, &mut obs).py()?;
        Ok(PyArray1::from_vec(py, obs))
    }

    /// One step of a batch of one: the single environment's step.
    ///
    /// Args:
    ///     action: 2 real numbers (an array, tuple or list), finite, clipped to [-1, 1].
    ///
    /// Returns:
    ///     tuple: (obs float32 (obs_dim,), reward float, terminated bool,
    ///     truncated bool, info dict: "end_stop" / "diverged" True when so).
    fn step_one<'py>(&self, py: Python<'py>, action: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyTuple>> {
        let a = action_pair(action)?;
        let mut v = self.batch()?;
        if v.len() != 1 {
            return Err(input_error("step_one is for a batch of one environment"));
        }
        let d = v.obs_dim();
        let mut o = StepBuffers::new(1, d);
        if v.spec().work() <= POLL_STEPS {
            let go = AtomicBool::new(true);
            v.step(&a, o.out(), &go).py()?;
        } else {
            run_step(py, &mut v, &a, &mut o)?;
        }
        drop(v);
        let info = info_of(py, o.flags[0])?;
        (PyArray1::from_vec(py, o.obs), o.reward[0], o.terminated[0], o.truncated[0], info).into_pyobject(py)
    }

    /// Environment ``i``'s true plant state and clock: (x m, v m/s, p_a Pa, p_b Pa, t s).
    fn plant_state(&self, #[pyo3(from_py_with = arg_int)] i: i64) -> PyResult<(f64, f64, f64, f64, f64)> {
        let v = self.batch()?;
        let p = usize::try_from(i).ok().and_then(|i| v.plant(i)).ok_or_else(|| index_error(i, v.len()))?;
        let s = p.state();
        Ok((s.x, s.v, s.p_a, s.p_b, p.t()))
    }

    /// Environment ``i``'s reference and its rate now (x_d m, dx_d/dt m/s;
    /// or F_c N, 0) and its true tracking error (x - x_d m, or F_env - F_c N).
    fn reference(&self, #[pyo3(from_py_with = arg_int)] i: i64) -> PyResult<(f64, f64, f64)> {
        let v = self.batch()?;
        let (r, e) = usize::try_from(i).ok().and_then(|i| v.reference(i)).ok_or_else(|| index_error(i, v.len()))?;
        Ok((r[0], r[1], e))
    }

    /// Environment ``i``'s demands (F_d N, K_d N/m) (force/stiffness kind), else None.
    fn demand(&self, #[pyo3(from_py_with = arg_int)] i: i64) -> PyResult<Option<(f64, f64)>> {
        let v = self.batch()?;
        let k = usize::try_from(i).ok().filter(|&k| k < v.len()).ok_or_else(|| index_error(i, v.len()))?;
        Ok(v.demand(k).map(|d| (d[0], d[1])))
    }

    /// Environment ``i``'s episode: (plant parameters (randomised), valve
    /// time constant s or None, wall (x_wall, k_env, b_env) or None).
    fn episode(
        &self,
        py: Python<'_>,
        #[pyo3(from_py_with = arg_int)] i: i64,
    ) -> PyResult<(Py<PyParams>, Option<f64>, Option<(f64, f64, f64)>)> {
        let v = self.batch()?;
        let p = usize::try_from(i).ok().and_then(|i| v.plant(i)).ok_or_else(|| index_error(i, v.len()))?;
        let wall = p.wall().map(|w| (w.x_w, w.k_env, w.b_env));
        Ok((Py::new(py, PyParams(p.params().clone()))?, p.valve_lag(), wall))
    }

    /// Whether environment ``i`` has started an episode, and whether it has ended.
    fn status(&self, #[pyo3(from_py_with = arg_int)] i: i64) -> PyResult<(bool, bool)> {
        let v = self.batch()?;
        usize::try_from(i).ok().and_then(|i| v.status(i)).ok_or_else(|| index_error(i, v.len()))
    }

    /// Number of environments.
    #[getter]
    fn num_envs(&self) -> PyResult<usize> {
        Ok(self.batch()?.len())
    }

    /// Entries of one observation.
    #[getter]
    fn obs_dim(&self) -> PyResult<usize> {
        Ok(self.batch()?.obs_dim())
    }

    /// Every observation entry lies within [-obs_bound, obs_bound].
    #[classattr]
    fn obs_bound() -> f64 {
        OBS_BOUND
    }

    /// How the plants step: "scalar" (one environment at a time), or
    /// "sse2", "avx2", "avx512" (groups side by side in SIMD lanes; see
    /// ``pneuctl.simd_paths()``). Every path gives the same results, bit
    /// for bit.
    #[getter]
    fn simd(&self) -> PyResult<&'static str> {
        Ok(self.batch()?.simd().name())
    }

    /// The autoreset mode: "next_step", "same_step" or "disabled".
    #[getter]
    fn autoreset_mode(&self) -> PyResult<&'static str> {
        Ok(match self.batch()?.autoreset() {
            Autoreset::NextStep => "next_step",
            Autoreset::SameStep => "same_step",
            Autoreset::Disabled => "disabled",
        })
    }

    fn __repr__(&self) -> PyResult<String> {
        let v = self.batch()?;
        Ok(format!("EnvBatch(num_envs={}, obs_dim={})", v.len(), v.obs_dim()))
    }
}

fn index_error(i: i64, n: usize) -> PyErr {
    input_error(format!("argument i = {i} is invalid: must be an environment index within [0, {n})"))
}

/// Rebuild an ``EnvBatch`` from a pickle of an earlier pneuctl, whose
/// ``EnvBatch`` pickles named this function (they now name ``_restore``, as
/// every class's do); raises InputError for a foreign, newer or corrupted
/// pickle.
#[pyfunction]
pub fn _restore_env_batch(py: Python<'_>, data: &Bound<'_, PyAny>) -> PyResult<Py<PyAny>> {
    data.cast::<PyBytes>().map_err(|_| type_error("an EnvBatch pickle holds bytes"))?;
    crate::persist::restore(py, "EnvBatch", data)
}
