//! Contact-study building blocks: the baseline's 4-way force loop, the two
//! outer laws, and the sensor model.

use pneuctl_core::control::{ContactLaw, FourWayController, ImpedanceLaw};
use pneuctl_core::sensors::SensorSpec;
use pyo3::prelude::*;

use crate::control::reference;
use crate::convert::{arg_class, arg_real};
use crate::errors::IntoPyResult;
use crate::params::PyParams;

/// The baseline's inner loop: sliding-mode force control with one control
/// degree of freedom, a 4-way valve (area_a = u, area_b = -u):
///
///     Ḟ = t1 + u β±  (β₊ = b11 g_s(p_a) + b12 g_e(p_b), β₋ = -(b11 g_e(p_a) + b12 g_s(p_b)))
///     u chosen so that Ḟ = dF_d - k sat((F - F_d)/phi), clipped to ±valve_area_max
///
/// Args:
///     params (ActuatorParams): the controller's model.
///     k (float): robustness gain, N/s (>= 0).
///     phi (float): boundary layer, N (>= 0).
#[pyclass(frozen, name = "FourWayForceController", module = "pneuctl")]
pub struct PyFourWay {
    pub inner: FourWayController,
}

#[pymethods]
impl PyFourWay {
    #[new]
    #[pyo3(signature = (params, k = 5.0e3, phi = 10.0))]
    fn new(
        #[pyo3(from_py_with = arg_class::<PyParams>)] params: Bound<'_, PyParams>,
        #[pyo3(from_py_with = arg_real)] k: f64,
        #[pyo3(from_py_with = arg_real)] phi: f64,
    ) -> PyResult<Self> {
        let params = params.get();
        Ok(Self { inner: FourWayController::new(params.0.clone(), k, phi).py()? })
    }

    /// Valve areas (u, -u), m^2, for force demand f_d (N) and its rate df_d (N/s).
    #[pyo3(signature = (state, f_d, df_d = 0.0))]
    fn step(
        &self,
        state: &Bound<'_, PyAny>,
        #[pyo3(from_py_with = arg_real)] f_d: f64,
        #[pyo3(from_py_with = arg_real)] df_d: f64,
    ) -> PyResult<(f64, f64)> {
        let s = crate::convert::state(state)?;
        pneuctl_core::model::check_state(self.inner.model(), &s).py()?;
        pneuctl_core::error::finite("f_d", f_d).py()?;
        pneuctl_core::error::finite("df_d", df_d).py()?;
        let a = self.inner.step(&s, f_d, df_d);
        Ok((a[0], a[1]))
    }

    /// (k N/s, phi N).
    #[getter]
    fn gains(&self) -> (f64, f64) {
        self.inner.gains()
    }

    fn __repr__(&self) -> String {
        let (k, phi) = self.inner.gains();
        format!("FourWayForceController(k={k}, phi={phi})")
    }
}

/// The proposed controller's force demand in contact: the contact force is
/// an exogenous input, plus passive damping on the measured velocity,
///
///     F_d = F_c(t) - w * damping * v,   dF_d = dF_c/dt
///
/// with w = 1 (release = 0: damping always on) or w = 0 once the load cell
/// has read F_meas >= release * F_c, back to 1 only after it reads less for
/// ``hold`` seconds on end (contact lost). In free space the piston
/// approaches at v = F_c / (damping + B); in contact the law is a pure
/// force source. Nothing depends on position, so the wall stiffness never
/// enters a loop gain.
///
/// Args:
///     f_c (Reference | float): contact force reference, N.
///     damping (float): B_d, N s/m (>= 0).
///     release (float): fraction of F_c that counts as contact (0: never release).
///     hold (float): time below it that counts as contact lost, s.
#[pyclass(frozen, name = "ContactForceLaw", module = "pneuctl")]
pub struct PyContactLaw {
    pub inner: ContactLaw,
}

#[pymethods]
impl PyContactLaw {
    #[new]
    #[pyo3(signature = (f_c, damping, release = 0.0, hold = 0.05))]
    fn new(
        f_c: &Bound<'_, PyAny>,
        #[pyo3(from_py_with = arg_real)] damping: f64,
        #[pyo3(from_py_with = arg_real)] release: f64,
        #[pyo3(from_py_with = arg_real)] hold: f64,
    ) -> PyResult<Self> {
        Ok(Self { inner: ContactLaw::new(reference(f_c, "f_c")?, damping, release, hold).py()? })
    }

    /// B_d, N s/m.
    #[getter]
    fn damping(&self) -> f64 {
        self.inner.b_d
    }

    /// Fraction of F_c that counts as contact.
    #[getter]
    fn release(&self) -> f64 {
        self.inner.release
    }

    /// Time below the threshold that counts as contact lost, s.
    #[getter]
    fn hold(&self) -> f64 {
        self.inner.hold
    }

    fn __repr__(&self) -> String {
        let i = &self.inner;
        format!("ContactForceLaw(damping={}, release={}, hold={})", i.b_d, i.release, i.hold)
    }
}

/// The baseline's outer law: a classic stiffness/impedance controller with
/// explicit force feedback (An and Hollerbach's setting):
///
///     F_d = K_d (x0(t) - x) + B_d (dx0/dt - v) + k_f (F_c - F_meas)
///     dF_d = K_d (dx0/dt - v) + B_d (d²x0/dt² - a),  a = (F - B v - F_meas)/M
///
/// with F_meas the load cell. On a wall of stiffness K_env the force term
/// is a position feedback of gain k_f K_env.
///
/// Args:
///     params (ActuatorParams): the model (for the acceleration estimate).
///     x0 (Reference | float): virtual equilibrium, m.
///     stiffness (float): K_d, N/m.  damping (float): B_d, N s/m.
///     force_gain (float): k_f.  f_c (float): desired contact force, N.
#[pyclass(frozen, name = "ImpedanceLaw", module = "pneuctl")]
pub struct PyImpedanceLaw {
    pub inner: ImpedanceLaw,
}

#[pymethods]
impl PyImpedanceLaw {
    #[new]
    #[pyo3(signature = (params, x0, stiffness, damping, force_gain, f_c))]
    fn new(
        #[pyo3(from_py_with = arg_class::<PyParams>)] params: Bound<'_, PyParams>,
        x0: &Bound<'_, PyAny>,
        #[pyo3(from_py_with = arg_real)] stiffness: f64,
        #[pyo3(from_py_with = arg_real)] damping: f64,
        #[pyo3(from_py_with = arg_real)] force_gain: f64,
        #[pyo3(from_py_with = arg_real)] f_c: f64,
    ) -> PyResult<Self> {
        let params = params.get();
        let x0 = reference(x0, "x0")?;
        Ok(Self { inner: ImpedanceLaw::new(params.0.clone(), x0, stiffness, damping, force_gain, f_c).py()? })
    }

    /// (F_d N, dF_d N/s) at time t for a measured state and load-cell reading f_meas (N).
    fn demand(
        &self,
        #[pyo3(from_py_with = arg_real)] t: f64,
        state: &Bound<'_, PyAny>,
        #[pyo3(from_py_with = arg_real)] f_meas: f64,
    ) -> PyResult<(f64, f64)> {
        Ok(self.inner.demand(t, &crate::convert::state(state)?, f_meas))
    }

    /// (K_d N/m, B_d N s/m, k_f, F_c N).
    #[getter]
    fn gains(&self) -> (f64, f64, f64, f64) {
        (self.inner.k_d, self.inner.b_d, self.inner.k_f, self.inner.f_c)
    }

    fn __repr__(&self) -> String {
        let i = &self.inner;
        format!("ImpedanceLaw(stiffness={}, damping={}, force_gain={}, f_c={})", i.k_d, i.b_d, i.k_f, i.f_c)
    }
}

/// Sampled, imperfect sensors (read once per controller sample):
/// pressure transducers with Gaussian noise then quantization, an encoder
/// (position quantized), velocity from the encoder by a backward difference
/// through a first-order low-pass (v̂_k = α v̂_{k-1} + (1-α)(x_k - x_{k-1})/T,
/// α = exp(-2π f_c T)), a load cell on the environment force; optional
/// one-sample computation delay. Seeded: the same seed gives the same run.
///
/// Args:
///     pressure_noise (float): σ, Pa.  pressure_resolution (float): step, Pa (0: none).
///     encoder_resolution (float): m (0: exact).  velocity_cutoff (float): f_c, Hz.
///     force_noise (float): σ, N.  force_resolution (float): step, N.
///     delay (bool): apply each command one sample late.  seed (int): noise seed.
#[pyclass(frozen, name = "Sensors", module = "pneuctl")]
#[derive(Clone)]
pub struct PySensors {
    pub inner: SensorSpec,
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
        delay: bool,
        seed: u64,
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
        Ok(Self { inner })
    }

    /// The same sensors with another seed.
    fn with_seed(&self, seed: u64) -> Self {
        Self { inner: SensorSpec { seed, ..self.inner } }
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
