//! `pneuctl.Sensors`: the sampled, imperfect sensors a closed loop reads
//! (pressure transducers, encoder, velocity estimate, load cell, delay).

use std::sync::Mutex;

use pneuctl_core::sensors::{SensorSpec, Sensors};
use pneuctl_core::snapshot::Snapshot;
use pyo3::prelude::*;
use serde::{Deserialize, Serialize};

use crate::convert::{arg_bool, arg_real, arg_seed, lock, state_tuple};
use crate::errors::IntoPyResult;
use crate::persist::{persist_methods, Persist};

/// Sampled, imperfect sensors (read once per controller sample):
/// pressure transducers with Gaussian noise then quantization, an encoder
/// (position quantized), velocity from the encoder by a backward difference
/// through a first-order low-pass (v̂_k = α v̂_{k-1} + (1-α)(x_k - x_{k-1})/T,
/// α = exp(-2π f_c T)), a load cell on the environment force; optional
/// one-sample computation delay. Seeded: the same seed gives the same run.
///
/// ``simulate`` starts the sensors afresh from their seed on every run; in
/// a hand-written loop, ``measure`` and ``delay_command`` run them (noise
/// generator, velocity filter, pending command), and copies and pickles
/// keep that running state.
///
/// Args:
///     pressure_noise (float): σ, Pa (within [0, 1e7]).
///     pressure_resolution (float): step, Pa (0: none, else within [1e-12, 1e7]).
///     encoder_resolution (float): m (0: exact, else within [1e-12, 1e7]).
///     velocity_cutoff (float): f_c, Hz (within (0, 1e9]).
///     force_noise (float): σ, N.  force_resolution (float): step, N (as above).
///     delay (bool): apply each command one sample late.
///     seed (int): noise seed, within [0, 2**64 - 1].
#[pyclass(frozen, name = "Sensors", module = "pneuctl")]
pub struct PySensors {
    pub inner: SensorSpec,
    run: Mutex<Option<Sensors>>,
}

/// The whole state of a Python `Sensors`: the spec and, once `measure` or
/// `delay_command` ran, the running sensors.
#[derive(Serialize, Deserialize)]
pub struct SensorsState {
    spec: SensorSpec,
    run: Option<Sensors>,
}

impl Snapshot for SensorsState {
    const NAME: &'static str = "Sensors";
    fn validate(&self) -> pneuctl_core::Result<()> {
        self.spec.check()?;
        match &self.run {
            Some(r) if r.spec() != &self.spec => Err(pneuctl_core::CoreError::BadSnapshot {
                what: "Sensors",
                why: "the running sensors' spec differs from the object's".into(),
            }),
            _ => Ok(()),
        }
    }
}

impl Persist for PySensors {
    type Core = SensorsState;
    fn to_core(&self) -> PyResult<SensorsState> {
        Ok(SensorsState { spec: self.inner, run: lock(&self.run, "Sensors")?.clone() })
    }
    fn from_core(_py: Python<'_>, core: SensorsState) -> PyResult<Self> {
        Ok(Self { inner: core.spec, run: Mutex::new(core.run) })
    }
}

persist_methods!(PySensors);

impl PySensors {
    fn with_spec(spec: SensorSpec) -> Self {
        Self { inner: spec, run: Mutex::new(None) }
    }
}

#[pymethods]
impl PySensors {
    #[new]
    #[pyo3(signature = (pressure_noise = 0.0, pressure_resolution = 0.0, encoder_resolution = 1e-6,
                        velocity_cutoff = 200.0, force_noise = 0.0, force_resolution = 0.0, delay = false, seed = 0))]
    fn new(
        #[pyo3(from_py_with = arg_real)] pressure_noise: f64,
        #[pyo3(from_py_with = arg_real)] pressure_resolution: f64,
        #[pyo3(from_py_with = arg_real)] encoder_resolution: f64,
        #[pyo3(from_py_with = arg_real)] velocity_cutoff: f64,
        #[pyo3(from_py_with = arg_real)] force_noise: f64,
        #[pyo3(from_py_with = arg_real)] force_resolution: f64,
        #[pyo3(from_py_with = arg_bool)] delay: bool,
        #[pyo3(from_py_with = arg_seed)] seed: u64,
    ) -> PyResult<Self> {
        let inner = SensorSpec {
            pressure_noise,
            pressure_resolution,
            encoder_resolution,
            velocity_cutoff,
            force_noise,
            force_resolution,
            delay,
            seed,
        };
        inner.check().py()?;
        Ok(Self::with_spec(inner))
    }

    /// The same sensors with another noise seed (an int in [0, 2**64)), not yet running.
    fn with_seed(&self, #[pyo3(from_py_with = arg_seed)] seed: u64) -> Self {
        Self::with_spec(SensorSpec { seed, ..self.inner })
    }

    /// Read a true state and wall force as the controller would see them
    /// (advancing the noise generator and the velocity filter).
    ///
    /// Args:
    ///     state (tuple): the true (x m, v m/s, p_a Pa, p_b Pa).
    ///     f_env (float): the true wall force, N (default 0).
    ///     dt (float): the sample period, s (default 1e-3; fixed by the
    ///         first call until ``reset``).
    ///
    /// Returns:
    ///     tuple: ((x, v_hat, p_a, p_b) measured, f_meas N).
    #[pyo3(signature = (state, f_env = 0.0, dt = 1e-3))]
    fn measure(
        &self,
        state: &Bound<'_, PyAny>,
        #[pyo3(from_py_with = arg_real)] f_env: f64,
        #[pyo3(from_py_with = arg_real)] dt: f64,
    ) -> PyResult<((f64, f64, f64, f64), f64)> {
        let s = crate::convert::state(state)?;
        pneuctl_core::control::check_state_loosely(&s).py()?;
        pneuctl_core::error::bounded("f_env", f_env, pneuctl_core::control::F_MEAS_MAX, "N").py()?;
        let mut run = lock(&self.run, "Sensors")?;
        let sensors = match run.as_mut() {
            Some(r) if r.period() == dt => r,
            Some(r) => {
                return Err(crate::errors::input_error(format!(
                    "argument dt = {} is invalid: these sensors run at dt = {} s (reset() them to change it)",
                    pneuctl_core::error::fmt_g(dt),
                    pneuctl_core::error::fmt_g(r.period())
                )))
            }
            None => run.insert(Sensors::new(self.inner, dt).py()?),
        };
        let m = sensors.measure(&s, f_env);
        Ok((state_tuple(&m.state), m.f_env))
    }

    /// The command to apply now: with ``delay``, the one given at the
    /// previous call (valves closed at the first), and this one waits for
    /// the next; without, the command itself. Signed valve areas, m^2.
    fn delay_command(
        &self,
        #[pyo3(from_py_with = arg_real)] area_a: f64,
        #[pyo3(from_py_with = arg_real)] area_b: f64,
    ) -> PyResult<(f64, f64)> {
        for (name, a) in [("area_a", area_a), ("area_b", area_b)] {
            pneuctl_core::error::bounded(name, a, 1.0, "m^2").py()?;
        }
        let mut run = lock(&self.run, "Sensors")?;
        let sensors = match run.as_mut() {
            Some(r) => r,
            None => run.insert(Sensors::new(self.inner, 1e-3).py()?),
        };
        let a = sensors.delay_command([area_a, area_b]);
        Ok((a[0], a[1]))
    }

    /// Back to the state at construction (the seed's first draw, no pending command).
    fn reset(&self) -> PyResult<()> {
        *lock(&self.run, "Sensors")? = None;
        Ok(())
    }

    /// The noise seed.
    #[getter]
    fn seed(&self) -> u64 {
        self.inner.seed
    }

    /// Whether each command is applied one sample late.
    #[getter]
    fn delay(&self) -> bool {
        self.inner.delay
    }

    /// The specification as a dict of the constructor's keywords.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
        let s = &self.inner;
        let d = pyo3::types::PyDict::new(py);
        d.set_item("pressure_noise", s.pressure_noise)?;
        d.set_item("pressure_resolution", s.pressure_resolution)?;
        d.set_item("encoder_resolution", s.encoder_resolution)?;
        d.set_item("velocity_cutoff", s.velocity_cutoff)?;
        d.set_item("force_noise", s.force_noise)?;
        d.set_item("force_resolution", s.force_resolution)?;
        d.set_item("delay", s.delay)?;
        d.set_item("seed", s.seed)?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        let s = &self.inner;
        format!(
            "Sensors(pressure_noise={}, pressure_resolution={}, encoder_resolution={}, velocity_cutoff={}, \
             force_noise={}, force_resolution={}, delay={}, seed={})",
            s.pressure_noise,
            s.pressure_resolution,
            s.encoder_resolution,
            s.velocity_cutoff,
            s.force_noise,
            s.force_resolution,
            if s.delay { "True" } else { "False" },
            s.seed
        )
    }
}
