//! `pneuctl.SlidingModeController`, `pneuctl.PositionController`, `pneuctl.Reference`.

use numpy::{PyArray2, PyReadonlyArray1};
use pneuctl_core::control::{Mode, PositionController, SlidingModeController};
use pneuctl_core::reference::{Reference, Spline};
use pyo3::prelude::*;

use crate::convert::{arg_class, arg_real, arg_reals, arg_str, pair, real, type_name};
use crate::errors::{type_error, IntoPyResult};
use crate::params::PyParams;

/// Default robustness gains κ = (k1 N/s, k2 N/(m s)).
pub const DEFAULT_K: [f64; 2] = SlidingModeController::DEFAULT_KAPPA;
/// Default boundary layers Φ = (φ1 N, φ2 N/m).
pub const DEFAULT_PHI: [f64; 2] = SlidingModeController::DEFAULT_PHI;

/// MIMO sliding-mode force/stiffness controller, Eqs. (30)-(32):
///
///     U = B̂⁻¹ (Ẋ_d - T̂ - κ sat(S/Φ)),  S = (F - F_d, K - K_d)
///
/// with U = (mdot_a, mdot_b) allocated inside the valve box (36)-(37) by the
/// geometry of Fig. 3 (force has priority over stiffness), then inverted to
/// signed valve areas clipped to ±valve_area_max.
///
/// Args:
///     params (ActuatorParams): the controller's model (B̂, T̂); may differ
///         from the plant's.
///     k (tuple[float, float]): robustness gains κ = (k1 N/s, k2 N/(m s)), >= 0.
///     phi (tuple[float, float]): boundary layers Φ = (φ1 N, φ2 N/m), >= 0;
///         0 gives the paper's sgn.
///     mode (str): "track" (follow K_d), "max_stiffness" (point B of Fig. 3)
///         or "min_stiffness" (point A).
///
/// Raises:
///     InputError: negative or non-finite gains or layers, unknown mode.
#[pyclass(name = "SlidingModeController", module = "pneuctl")]
pub struct PySmc {
    pub inner: SlidingModeController,
    params: Py<PyParams>,
}

#[pymethods]
impl PySmc {
    #[new]
    // The default is spelled for Python in text_signature: PyO3 renders only
    // literal defaults, and `mode` is converted by `arg_str` into a String.
    #[pyo3(signature = (params, k = None, phi = None, mode = "track".to_owned()),
           text_signature = "(params, k=None, phi=None, mode='track')")]
    fn new(
        #[pyo3(from_py_with = arg_class::<PyParams>)] params: Bound<'_, PyParams>,
        k: Option<&Bound<'_, PyAny>>,
        phi: Option<&Bound<'_, PyAny>>,
        #[pyo3(from_py_with = arg_str)] mode: String,
    ) -> PyResult<Self> {
        let k = k.map(|o| pair(o, "k")).transpose()?.unwrap_or(DEFAULT_K);
        let phi = phi.map(|o| pair(o, "phi")).transpose()?.unwrap_or(DEFAULT_PHI);
        let mode = Mode::parse(&mode).py()?;
        let inner = SlidingModeController::new(params.get().0.clone(), k, phi, mode).py()?;
        Ok(Self { inner, params: params.unbind() })
    }

    /// One controller sample.
    ///
    /// Args:
    ///     state (tuple): measured (x m, v m/s, p_a Pa, p_b Pa).
    ///     f_d (float): force demand F_d, N.
    ///     df_d (float): its rate, N/s (default 0).
    ///     k_d (float): stiffness demand K_d, N/m (ignored by the min/max modes).
    ///     dk_d (float): its rate, N/(m s) (default 0).
    ///
    /// Returns:
    ///     tuple[float, float]: signed valve areas (area_a, area_b), m^2.
    #[pyo3(signature = (state, f_d, df_d = 0.0, k_d = 0.0, dk_d = 0.0))]
    fn step(
        &mut self,
        state: &Bound<'_, PyAny>,
        #[pyo3(from_py_with = arg_real)] f_d: f64,
        #[pyo3(from_py_with = arg_real)] df_d: f64,
        #[pyo3(from_py_with = arg_real)] k_d: f64,
        #[pyo3(from_py_with = arg_real)] dk_d: f64,
    ) -> PyResult<(f64, f64)> {
        let s = crate::convert::state(state)?;
        let a = self.inner.step(&s, f_d, df_d, k_d, dk_d).py()?;
        Ok((a[0], a[1]))
    }

    /// The controller's model parameters.
    #[getter]
    fn params(&self, py: Python<'_>) -> Py<PyParams> {
        self.params.clone_ref(py)
    }
    /// Robustness gains κ = (k1, k2).
    #[getter]
    fn k(&self) -> (f64, f64) {
        let k = self.inner.kappa();
        (k[0], k[1])
    }
    /// Boundary layers Φ = (φ1, φ2).
    #[getter]
    fn phi(&self) -> (f64, f64) {
        let p = self.inner.phi();
        (p[0], p[1])
    }
    /// Allocation mode name.
    #[getter]
    fn mode(&self) -> &'static str {
        self.inner.mode().name()
    }
    /// Last step: sliding variables (s1 N, s2 N/m) of (30).
    #[getter]
    fn s(&self) -> (f64, f64) {
        let d = self.inner.last();
        (d.s[0], d.s[1])
    }
    /// Last step: measured force F (N) and stiffness K (N/m) on the model.
    #[getter]
    fn measured(&self) -> (f64, f64) {
        let d = self.inner.last();
        (d.f, d.k)
    }
    /// Last step: allocated net inflows (mdot_a, mdot_b), kg/s.
    #[getter]
    fn mdot(&self) -> (f64, f64) {
        let d = self.inner.last();
        (d.mdot[0], d.mdot[1])
    }
    /// Last step: the exact solution of (31) lay outside the valve box.
    #[getter]
    fn saturated(&self) -> bool {
        self.inner.last().saturated
    }
    /// Last step: even the force row (35) could not be met.
    #[getter]
    fn force_saturated(&self) -> bool {
        self.inner.last().force_saturated
    }
    /// Last step: K_d outside the feasible band at (x, F_d), or F_d out of reach.
    #[getter]
    fn infeasible(&self) -> bool {
        self.inner.last().infeasible
    }
    /// Last step: feasible stiffness band (K_min, K_max) at (x, F_d), N/m.
    #[getter]
    fn band(&self) -> (f64, f64) {
        self.inner.last().band
    }

    fn __repr__(&self) -> String {
        let (k, p) = (self.inner.kappa(), self.inner.phi());
        format!(
            "SlidingModeController(k=({}, {}), phi=({}, {}), mode={:?})",
            k[0],
            k[1],
            p[0],
            p[1],
            self.inner.mode().name()
        )
    }
}

/// Outer PD position loop of Sec. VII, making the force demand:
///
///     F_d = M (ẍ_d - 2λ ė - λ² e) + B v,  e = x - x_d
///
/// and its rate analytically, with the acceleration from the model and the
/// measured force, a = (F - B v)/M (no numerical differentiation):
///
///     Ḟ_d = M (x_d''' - 2λ (a - ẍ_d) - λ² (v - ẋ_d)) + B a
///
/// Args:
///     params (ActuatorParams): the model (M, B and the force law).
///     lam (float): bandwidth λ, 1/s (Table 1: 20).
#[pyclass(name = "PositionController", module = "pneuctl")]
pub struct PyPosition {
    pub inner: PositionController,
}

#[pymethods]
impl PyPosition {
    #[new]
    #[pyo3(signature = (params, lam = 20.0))]
    fn new(
        #[pyo3(from_py_with = arg_class::<PyParams>)] params: Bound<'_, PyParams>,
        #[pyo3(from_py_with = arg_real)] lam: f64,
    ) -> PyResult<Self> {
        let params = params.get();
        Ok(Self { inner: PositionController::new(params.0.clone(), lam).py()? })
    }

    /// Force demand and its rate.
    ///
    /// Args:
    ///     state (tuple): measured (x, v, p_a, p_b).
    ///     x_d, dx_d, ddx_d, dddx_d (float): position reference and its
    ///         first three derivatives, m, m/s, m/s², m/s³.
    ///
    /// Returns:
    ///     tuple[float, float]: (F_d N, dF_d N/s).
    #[pyo3(signature = (state, x_d, dx_d = 0.0, ddx_d = 0.0, dddx_d = 0.0))]
    fn step(
        &self,
        state: &Bound<'_, PyAny>,
        #[pyo3(from_py_with = arg_real)] x_d: f64,
        #[pyo3(from_py_with = arg_real)] dx_d: f64,
        #[pyo3(from_py_with = arg_real)] ddx_d: f64,
        #[pyo3(from_py_with = arg_real)] dddx_d: f64,
    ) -> PyResult<(f64, f64)> {
        let s = crate::convert::state(state)?;
        pneuctl_core::model::check_state(self.inner.model(), &s).py()?;
        for (n, v) in [("x_d", x_d), ("dx_d", dx_d), ("ddx_d", ddx_d), ("dddx_d", dddx_d)] {
            pneuctl_core::error::finite(n, v).py()?;
        }
        Ok(self.inner.step(&s, &[x_d, dx_d, ddx_d, dddx_d]))
    }

    /// Bandwidth λ, 1/s.
    #[getter]
    fn lam(&self) -> f64 {
        self.inner.lam()
    }

    fn __repr__(&self) -> String {
        format!("PositionController(lam={})", self.inner.lam())
    }
}

/// A reference signal r(t) with its first three derivatives (the PD loop
/// needs x_d''' for its analytic dF_d). Build one with the static methods.
#[pyclass(frozen, name = "Reference", module = "pneuctl")]
#[derive(Clone)]
pub struct PyReference {
    pub inner: Reference,
    desc: String,
}

#[pymethods]
impl PyReference {
    /// r(t) = value.
    #[staticmethod]
    fn constant(#[pyo3(from_py_with = arg_real)] value: f64) -> PyResult<Self> {
        Ok(Self { inner: Reference::constant(value).py()?, desc: format!("Reference.constant({value})") })
    }

    /// r(t) = offset + amplitude sin(2π freq t + phase); freq in Hz, phase in rad.
    #[staticmethod]
    #[pyo3(signature = (amplitude, freq, offset = 0.0, phase = 0.0))]
    fn sine(
        #[pyo3(from_py_with = arg_real)] amplitude: f64,
        #[pyo3(from_py_with = arg_real)] freq: f64,
        #[pyo3(from_py_with = arg_real)] offset: f64,
        #[pyo3(from_py_with = arg_real)] phase: f64,
    ) -> PyResult<Self> {
        Ok(Self {
            inner: Reference::sine(amplitude, freq, offset, phase).py()?,
            desc: format!("Reference.sine(amplitude={amplitude}, freq={freq}, offset={offset}, phase={phase})"),
        })
    }

    /// A staircase: ``initial`` until times[0], then values[i] from times[i];
    /// each transition is a C³ septic smoothstep lasting ``rise`` seconds.
    #[staticmethod]
    #[pyo3(signature = (times, values, initial = 0.0, rise = 0.05))]
    fn steps(
        #[pyo3(from_py_with = arg_reals)] times: Vec<f64>,
        #[pyo3(from_py_with = arg_reals)] values: Vec<f64>,
        #[pyo3(from_py_with = arg_real)] initial: f64,
        #[pyo3(from_py_with = arg_real)] rise: f64,
    ) -> PyResult<Self> {
        let desc = format!("Reference.steps(times={times:?}, values={values:?}, initial={initial}, rise={rise})");
        Ok(Self { inner: Reference::steps(initial, times, values, rise).py()?, desc })
    }

    /// Natural cubic spline through sampled (t, y), held outside the samples.
    #[staticmethod]
    fn samples(
        #[pyo3(from_py_with = arg_reals)] t: Vec<f64>,
        #[pyo3(from_py_with = arg_reals)] y: Vec<f64>,
    ) -> PyResult<Self> {
        let desc = format!("Reference.samples(<{} samples>)", t.len());
        Ok(Self { inner: Reference::Samples(Spline::new(t, y).py()?), desc })
    }

    /// Piecewise-linear interpolation of sampled (t, y), held outside the
    /// samples: a ramp, e.g. a virtual point moving at a set speed.
    #[staticmethod]
    fn linear(
        #[pyo3(from_py_with = arg_reals)] t: Vec<f64>,
        #[pyo3(from_py_with = arg_reals)] y: Vec<f64>,
    ) -> PyResult<Self> {
        let desc = format!("Reference.linear(<{} samples>)", t.len());
        Ok(Self { inner: Reference::linear(t, y).py()?, desc })
    }

    /// (r, dr/dt, d²r/dt², d³r/dt³) at time t (s).
    fn __call__(&self, #[pyo3(from_py_with = arg_real)] t: f64) -> PyResult<(f64, f64, f64, f64)> {
        pneuctl_core::error::finite("t", t).py()?;
        let r = self.inner.eval(t);
        Ok((r[0], r[1], r[2], r[3]))
    }

    /// The reference and its derivatives at many times: an (N, 4) array.
    fn sample<'py>(&self, py: Python<'py>, t: PyReadonlyArray1<'py, f64>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let ts = t.as_slice()?;
        if let Some((i, &bad)) = ts.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(crate::errors::input_error(format!("argument t[{i}] = {bad} is invalid: must be finite")));
        }
        let rows: Vec<Vec<f64>> = ts.iter().map(|&ti| self.inner.eval(ti).to_vec()).collect();
        if rows.is_empty() {
            return Ok(PyArray2::zeros(py, [0, 4], false));
        }
        PyArray2::from_vec2(py, &rows).map_err(|e| type_error(e.to_string()))
    }

    fn __repr__(&self) -> String {
        self.desc.clone()
    }
}

/// A reference from a `Reference` or a plain number (a constant).
pub fn reference(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Reference> {
    if let Ok(r) = obj.cast::<PyReference>() {
        return Ok(r.get().inner.clone());
    }
    let v = real(obj, name).map_err(|e| {
        if e.is_instance_of::<pyo3::exceptions::PyTypeError>(obj.py()) {
            type_error(format!("{name} must be a pneuctl.Reference or a real number, got {}", type_name(obj)))
        } else {
            e
        }
    })?;
    Reference::constant(v).py()
}
