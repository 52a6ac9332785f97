//! Contact-study building blocks: the baseline's 4-way force loop and the
//! two outer laws (the sensor model is [`crate::sensors`]).

use std::sync::Mutex;

use pneuctl_core::control::{check_demand_args, ContactLaw, FourWayController, ImpedanceLaw};
use pyo3::prelude::*;

use crate::control::reference;
use crate::convert::{arg_bool, arg_class, arg_real};
use crate::errors::IntoPyResult;
use crate::params::PyParams;
use crate::persist::{persist_cloned, persist_locked};

/// The baseline's inner loop: sliding-mode force control with one control
/// degree of freedom, a 4-way valve (area_a = u, area_b = -u):
///
///     Ḟ = t1 + u β±  (β₊ = b11 g_s(p_a) + b12 g_e(p_b), β₋ = -(b11 g_e(p_a) + b12 g_s(p_b)))
///     u chosen so that Ḟ = dF_d - k sat((F - F_d)/phi), clipped to ±valve_area_max
///
/// Args:
///     params (ActuatorParams): the controller's model.
///     k (float): robustness gain, N/s, within [0, 1e12] (default 5e3).
///     phi (float): boundary layer, N, within [0, 1e12] (default 10).
///     iso6358 (tuple[float, float, float] | None): the controller's model
///         of its valve, as ``SlidingModeController``'s (None: Eq. (4)).
///     deadband (float): the spool overlap the command compensates, a
///         fraction of valve_area_max in [0, 1) (default 0).
#[pyclass(frozen, name = "FourWayForceController", module = "pneuctl")]
pub struct PyFourWay {
    pub inner: FourWayController,
}

persist_cloned!(PyFourWay, FourWayController);

#[pymethods]
impl PyFourWay {
    #[new]
    #[pyo3(signature = (params, k = 5.0e3, phi = 10.0, *, iso6358 = None, deadband = 0.0))]
    fn new(
        #[pyo3(from_py_with = arg_class::<PyParams>)] params: Bound<'_, PyParams>,
        #[pyo3(from_py_with = arg_real)] k: f64,
        #[pyo3(from_py_with = arg_real)] phi: f64,
        iso6358: Option<&Bound<'_, PyAny>>,
        #[pyo3(from_py_with = arg_real)] deadband: f64,
    ) -> PyResult<Self> {
        let params = params.get();
        let valve = crate::fidelity::valve_model(iso6358, deadband)?;
        Ok(Self { inner: FourWayController::new(params.0.clone(), k, phi).py()?.with_valve(valve).py()? })
    }

    /// The valve model's ISO 6358 (C, b, m), or None for Eq. (4).
    #[getter]
    fn iso6358(&self) -> Option<(f64, f64, f64)> {
        crate::fidelity::law_tuple(&self.inner.valve().law)
    }

    /// The deadband the command compensates, a fraction of valve_area_max.
    #[getter]
    fn deadband(&self) -> f64 {
        self.inner.valve().deadband.map_or(0.0, |d| d.fraction)
    }

    /// Valve areas (u, -u), m^2, for force demand f_d (N) and its rate df_d
    /// (N/s), each within ±1e12.
    #[pyo3(signature = (state, f_d, df_d = 0.0))]
    fn step(
        &self,
        state: &Bound<'_, PyAny>,
        #[pyo3(from_py_with = arg_real)] f_d: f64,
        #[pyo3(from_py_with = arg_real)] df_d: f64,
    ) -> PyResult<(f64, f64)> {
        let s = crate::convert::state(state)?;
        pneuctl_core::model::check_state(self.inner.model(), &s).py()?;
        pneuctl_core::control::check_demands(f_d, df_d, 0.0, 0.0).py()?;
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
///     F_d = F_c(t) - w * damping * v + c * (force_p e + force_i ∫e dt),   dF_d = dF_c/dt
///
/// with e = F_c - F_meas the load-cell error. Contact is detected once the
/// load cell reads F_meas >= release * F_c, and lost only after it reads
/// less for ``hold`` seconds on end; release = 0 never detects contact.
/// w = 1, or 0 in detected contact (the damping released) unless
/// keep_damping; c = 1 in detected contact, else 0: the optional explicit
/// force feedback (a PI on the load cell; off by default, the proposed law)
/// acts only in contact, its integrator restarting at each contact. In
/// free space the piston approaches at v = F_c / (damping + B); in contact
/// without feedback the law is a pure force source: nothing depends on
/// position or on the wall force, so the wall stiffness never enters a loop
/// gain.
///
/// The law keeps state (the contact latch, the integrator): ``demand``
/// advances it, ``simulate`` runs on a copy, copies and pickles keep it.
///
/// Args:
///     f_c (Reference | float): contact force reference, N.
///     damping (float): B_d, N s/m, within [0, 1e9].
///     release (float): fraction of F_c that counts as contact, within [0, 10] (0: never).
///     hold (float): time below it that counts as contact lost, s (default 0.05).
///     keep_damping (bool): keep the damping term in detected contact (default False).
///     force_p (float): proportional gain of the force feedback in contact, within [0, 1e6] (default 0).
///     force_i (float): its integral gain, 1/s, within [0, 1e6] (default 0).
#[pyclass(frozen, name = "ContactForceLaw", module = "pneuctl")]
pub struct PyContactLaw {
    pub inner: Mutex<ContactLaw>,
}

persist_locked!(PyContactLaw, ContactLaw, "ContactForceLaw", law);

#[pymethods]
impl PyContactLaw {
    #[new]
    #[pyo3(signature = (f_c, damping, release = 0.0, hold = 0.05, *, keep_damping = false, force_p = 0.0,
                        force_i = 0.0))]
    fn new(
        f_c: &Bound<'_, PyAny>,
        #[pyo3(from_py_with = arg_real)] damping: f64,
        #[pyo3(from_py_with = arg_real)] release: f64,
        #[pyo3(from_py_with = arg_real)] hold: f64,
        #[pyo3(from_py_with = arg_bool)] keep_damping: bool,
        #[pyo3(from_py_with = arg_real)] force_p: f64,
        #[pyo3(from_py_with = arg_real)] force_i: f64,
    ) -> PyResult<Self> {
        let law = ContactLaw::new(reference(f_c, "f_c")?, damping, release, hold)
            .and_then(|l| l.with_feedback(force_p, force_i, keep_damping))
            .py()?;
        Ok(Self { inner: Mutex::new(law) })
    }

    /// (F_d N, dF_d N/s) at time t (s) for a measured state and load-cell
    /// reading f_meas (N), dt (s) after the previous call; advances the
    /// contact latch and the integrator.
    #[pyo3(signature = (t, state, f_meas, dt = 1e-3))]
    fn demand(
        &self,
        #[pyo3(from_py_with = arg_real)] t: f64,
        state: &Bound<'_, PyAny>,
        #[pyo3(from_py_with = arg_real)] f_meas: f64,
        #[pyo3(from_py_with = arg_real)] dt: f64,
    ) -> PyResult<(f64, f64)> {
        let s = crate::convert::state(state)?;
        // The law has no model of its own: the state is checked for sanity only.
        check_demand_args(None, t, &s, f_meas, dt).py()?;
        Ok(self.law()?.demand(t, &s, f_meas, dt))
    }

    /// Back to the state before any contact (latch and integrator cleared).
    fn reset(&self) -> PyResult<()> {
        self.law()?.reset();
        Ok(())
    }

    /// Whether the law has detected contact.
    #[getter]
    fn in_contact(&self) -> PyResult<bool> {
        Ok(self.law()?.in_contact())
    }

    /// B_d, N s/m.
    #[getter]
    fn damping(&self) -> PyResult<f64> {
        Ok(self.law()?.b_d)
    }

    /// Fraction of F_c that counts as contact, dimensionless.
    #[getter]
    fn release(&self) -> PyResult<f64> {
        Ok(self.law()?.latch.release)
    }

    /// Time below the threshold that counts as contact lost, s.
    #[getter]
    fn hold(&self) -> PyResult<f64> {
        Ok(self.law()?.latch.hold)
    }

    /// Whether the damping is kept in detected contact.
    #[getter]
    fn keep_damping(&self) -> PyResult<bool> {
        Ok(self.law()?.keep_damping)
    }

    /// (force_p, force_i 1/s): the load-cell PI gains, active in contact.
    #[getter]
    fn force_gains(&self) -> PyResult<(f64, f64)> {
        let l = self.law()?;
        Ok((l.k_p, l.k_i))
    }

    fn __repr__(&self) -> PyResult<String> {
        let l = self.law()?;
        Ok(format!(
            "ContactForceLaw(damping={}, release={}, hold={}, keep_damping={}, force_p={}, force_i={})",
            l.b_d,
            l.latch.release,
            l.latch.hold,
            if l.keep_damping { "True" } else { "False" },
            l.k_p,
            l.k_i
        ))
    }
}

/// The baseline's outer law: a classic stiffness/impedance controller with
/// explicit force feedback (An and Hollerbach's setting):
///
///     F_d = K_d (x0(t) - x) + w B_d (dx0/dt - v) + k_f (F_c - F_meas)
///     dF_d = K_d (dx0/dt - v) + w B_d (d²x0/dt² - a),  a = (F - B v - F_meas)/M
///
/// with F_meas the load cell. On a wall of stiffness K_env the force term
/// is a position feedback of gain k_f K_env. w = 1, or 0 once contact is
/// detected when release > 0 (the same damping switch as
/// ``ContactForceLaw``'s: the load cell reads F_meas >= release F_c; lost
/// after ``hold`` s below).
///
/// Args:
///     params (ActuatorParams): the model (for the acceleration estimate).
///     x0 (Reference | float): virtual equilibrium, m.
///     stiffness (float): K_d, N/m, within [0, 1e9].
///     damping (float): B_d, N s/m, within [0, 1e9].
///     force_gain (float): k_f, within [0, 1e6].
///     f_c (float): desired contact force, N.
///     release (float): fraction of F_c that counts as contact and releases the damping (0: never).
///     hold (float): time below it that counts as contact lost, s.
#[pyclass(frozen, name = "ImpedanceLaw", module = "pneuctl")]
pub struct PyImpedanceLaw {
    pub inner: Mutex<ImpedanceLaw>,
}

persist_locked!(PyImpedanceLaw, ImpedanceLaw, "ImpedanceLaw", law);

#[pymethods]
impl PyImpedanceLaw {
    #[new]
    #[pyo3(signature = (params, x0, stiffness, damping, force_gain, f_c, release = 0.0, hold = 0.05))]
    fn new(
        #[pyo3(from_py_with = arg_class::<PyParams>)] params: Bound<'_, PyParams>,
        x0: &Bound<'_, PyAny>,
        #[pyo3(from_py_with = arg_real)] stiffness: f64,
        #[pyo3(from_py_with = arg_real)] damping: f64,
        #[pyo3(from_py_with = arg_real)] force_gain: f64,
        #[pyo3(from_py_with = arg_real)] f_c: f64,
        #[pyo3(from_py_with = arg_real)] release: f64,
        #[pyo3(from_py_with = arg_real)] hold: f64,
    ) -> PyResult<Self> {
        let params = params.get();
        let x0 = reference(x0, "x0")?;
        let law = ImpedanceLaw::new(params.0.clone(), x0, stiffness, damping, force_gain, f_c)
            .and_then(|l| l.with_release(release, hold))
            .py()?;
        Ok(Self { inner: Mutex::new(law) })
    }

    /// (F_d N, dF_d N/s) at time t (s) for a measured state and load-cell
    /// reading f_meas (N), dt (s) after the previous call (advances the
    /// contact latch).
    #[pyo3(signature = (t, state, f_meas, dt = 1e-3))]
    fn demand(
        &self,
        #[pyo3(from_py_with = arg_real)] t: f64,
        state: &Bound<'_, PyAny>,
        #[pyo3(from_py_with = arg_real)] f_meas: f64,
        #[pyo3(from_py_with = arg_real)] dt: f64,
    ) -> PyResult<(f64, f64)> {
        let s = crate::convert::state(state)?;
        let mut law = self.law()?;
        check_demand_args(Some(law.model()), t, &s, f_meas, dt).py()?;
        Ok(law.demand(t, &s, f_meas, dt))
    }

    /// Back to the state before any contact.
    fn reset(&self) -> PyResult<()> {
        self.law()?.reset();
        Ok(())
    }

    /// Whether the law has detected contact.
    #[getter]
    fn in_contact(&self) -> PyResult<bool> {
        Ok(self.law()?.in_contact())
    }

    /// (K_d N/m, B_d N s/m, k_f dimensionless, F_c N).
    #[getter]
    fn gains(&self) -> PyResult<(f64, f64, f64, f64)> {
        let l = self.law()?;
        Ok((l.k_d, l.b_d, l.k_f, l.f_c))
    }

    fn __repr__(&self) -> PyResult<String> {
        let i = self.law()?;
        Ok(format!(
            "ImpedanceLaw(stiffness={}, damping={}, force_gain={}, f_c={}, release={}, hold={})",
            i.k_d, i.b_d, i.k_f, i.f_c, i.latch.release, i.latch.hold
        ))
    }
}
