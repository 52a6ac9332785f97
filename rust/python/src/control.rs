//! `pneuctl.SlidingModeController`, `pneuctl.PositionController`, `pneuctl.Reference`.

use std::sync::Mutex;

use numpy::{PyArray2, PyArrayMethods};
use pneuctl_core::control::{Mode, PositionController, SlidingModeController};
use pneuctl_core::reference::{Reference, Spline};
use pyo3::prelude::*;

use crate::convert::{arg_class, arg_opt_real, arg_real, arg_reals, arg_str, lock, pair, real, type_name};
use crate::errors::{input_error, type_error, IntoPyResult};
use crate::params::PyParams;
use crate::persist::{persist_cloned, persist_methods, Persist};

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
///     k (tuple[float, float] | None): robustness gains κ = (k1 N/s,
///         k2 N/(m s)), >= 0; None: (5e3, 5e5), which with the default
///         layers gives sliding loops of bandwidth k/φ = 500 1/s.
///     phi (tuple[float, float] | None): boundary layers Φ = (φ1 N,
///         φ2 N/m), >= 0; 0 gives the paper's sgn; None: (10, 1000).
///     mode (str): "track" (follow K_d), "max_stiffness" (point B of Fig. 3)
///         or "min_stiffness" (point A).
///     iso6358 (tuple[float, float, float] | None): the controller's own
///         model of its valves: ISO 6358 (C m^3/(s Pa), b, m) of the valve
///         fully open, inverted in place of Eq. (4) (None, the default: the
///         paper's Eq. (4) with the model's C_f and valve_area_max). Air is
///         taken at the model's temperature. See ``Fidelity``.
///     deadband (float): the spool overlap the command compensates, a
///         fraction of valve_area_max in [0, 1) (default 0): a wanted area
///         a is commanded as sign(a) (δ A_max + (1 - δ)|a|).
///
/// The diagnostics of the last ``step`` (``s``, ``measured``, ``mdot``,
/// ``saturated``, ``force_saturated``, ``infeasible``, ``band``) are part of
/// the controller's state: copies and pickles keep them.
///
/// Raises:
///     InputError: gains or layers negative, above 1e12 or non-finite; unknown mode.
#[pyclass(frozen, name = "SlidingModeController", module = "pneuctl")]
pub struct PySmc {
    pub inner: Mutex<SlidingModeController>,
    params: Py<PyParams>,
}

impl PySmc {
    /// The controller, locked (an `InUseError` if another call holds it).
    pub fn ctrl(&self) -> PyResult<std::sync::MutexGuard<'_, SlidingModeController>> {
        lock(&self.inner, "SlidingModeController")
    }
}

impl Persist for PySmc {
    type Core = SlidingModeController;
    fn to_core(&self) -> PyResult<SlidingModeController> {
        Ok(self.ctrl()?.clone())
    }
    fn from_core(py: Python<'_>, core: SlidingModeController) -> PyResult<Self> {
        let params = Py::new(py, PyParams(core.model().clone()))?;
        Ok(Self { inner: Mutex::new(core), params })
    }
}

persist_methods!(PySmc);

#[pymethods]
impl PySmc {
    #[new]
    // The default is spelled for Python in text_signature: PyO3 renders only
    // literal defaults, and `mode` is converted by `arg_str` into a String.
    #[pyo3(signature = (params, k = None, phi = None, mode = "track".to_owned(), *, iso6358 = None, deadband = 0.0),
           text_signature = "(params, k=None, phi=None, mode='track', *, iso6358=None, deadband=0.0)")]
    fn new(
        #[pyo3(from_py_with = arg_class::<PyParams>)] params: Bound<'_, PyParams>,
        k: Option<&Bound<'_, PyAny>>,
        phi: Option<&Bound<'_, PyAny>>,
        #[pyo3(from_py_with = arg_str)] mode: String,
        iso6358: Option<&Bound<'_, PyAny>>,
        #[pyo3(from_py_with = arg_real)] deadband: f64,
    ) -> PyResult<Self> {
        let k = k.map(|o| pair(o, "k")).transpose()?.unwrap_or(DEFAULT_K);
        let phi = phi.map(|o| pair(o, "phi")).transpose()?.unwrap_or(DEFAULT_PHI);
        let mode = Mode::parse(&mode).py()?;
        let valve = crate::fidelity::valve_model(iso6358, deadband)?;
        let inner = SlidingModeController::new(params.get().0.clone(), k, phi, mode).py()?.with_valve(valve).py()?;
        Ok(Self { inner: Mutex::new(inner), params: params.unbind() })
    }

    /// The valve model's ISO 6358 (C, b, m), or None for Eq. (4).
    #[getter]
    fn iso6358(&self) -> PyResult<Option<(f64, f64, f64)>> {
        Ok(crate::fidelity::law_tuple(&self.ctrl()?.valve().law))
    }

    /// The deadband the command compensates, a fraction of valve_area_max.
    #[getter]
    fn deadband(&self) -> PyResult<f64> {
        Ok(self.ctrl()?.valve().deadband.map_or(0.0, |d| d.fraction))
    }

    /// One controller sample.
    ///
    /// Args:
    ///     state (tuple): measured (x m, v m/s, p_a Pa, p_b Pa).
    ///     f_d (float): force demand F_d, N.
    ///     df_d (float): its rate, N/s (default 0).
    ///     k_d (float | None): stiffness demand K_d, N/m: required in mode
    ///         "track"; the min/max modes ignore it (default None).
    ///     dk_d (float): its rate, N/(m s) (default 0).
    ///
    /// Demands and rates must lie within ±1e12 (in their units).
    ///
    /// Returns:
    ///     tuple[float, float]: signed valve areas (area_a, area_b), m^2.
    ///
    /// Raises:
    ///     InputError: k_d missing in mode "track", an implausible state,
    ///         a demand out of range.
    #[pyo3(signature = (state, f_d, df_d = 0.0, k_d = None, dk_d = 0.0))]
    fn step(
        &self,
        state: &Bound<'_, PyAny>,
        #[pyo3(from_py_with = arg_real)] f_d: f64,
        #[pyo3(from_py_with = arg_real)] df_d: f64,
        #[pyo3(from_py_with = arg_opt_real)] k_d: Option<f64>,
        #[pyo3(from_py_with = arg_real)] dk_d: f64,
    ) -> PyResult<(f64, f64)> {
        let s = crate::convert::state(state)?;
        let mut c = self.ctrl()?;
        // The core's `step` checks the state first (Eq. (1)'s domain); it is
        // checked here only when the call fails before reaching the core, so
        // that a bad state is reported ahead of a missing k_d, as it always was.
        let k_d = match (k_d, c.mode()) {
            (Some(k), _) => k,
            (None, Mode::Track) => {
                pneuctl_core::model::check_state(c.model(), &s).py()?;
                return Err(input_error(
                    "argument k_d is required in mode \"track\" (the stiffness demand, N/m); the min/max modes \
                     ignore it",
                ));
            }
            (None, _) => 0.0,
        };
        let a = c.step(&s, f_d, df_d, k_d, dk_d).py()?;
        Ok((a[0], a[1]))
    }

    /// The controller's model parameters.
    #[getter]
    fn params(&self, py: Python<'_>) -> Py<PyParams> {
        self.params.clone_ref(py)
    }
    /// Robustness gains κ = (k1 N/s, k2 N/(m s)).
    #[getter]
    fn k(&self) -> PyResult<(f64, f64)> {
        let k = self.ctrl()?.kappa();
        Ok((k[0], k[1]))
    }
    /// Boundary layers Φ = (φ1 N, φ2 N/m).
    #[getter]
    fn phi(&self) -> PyResult<(f64, f64)> {
        let p = self.ctrl()?.phi();
        Ok((p[0], p[1]))
    }
    /// Allocation mode name: "track", "max_stiffness" or "min_stiffness".
    #[getter]
    fn mode(&self) -> PyResult<&'static str> {
        Ok(self.ctrl()?.mode().name())
    }
    /// Last step: sliding variables (s1 N, s2 N/m) of (30).
    #[getter]
    fn s(&self) -> PyResult<(f64, f64)> {
        let d = *self.ctrl()?.last();
        Ok((d.s[0], d.s[1]))
    }
    /// Last step: measured force F (N) and stiffness K (N/m) on the model.
    #[getter]
    fn measured(&self) -> PyResult<(f64, f64)> {
        let d = *self.ctrl()?.last();
        Ok((d.f, d.k))
    }
    /// Last step: allocated net inflows (mdot_a, mdot_b), kg/s.
    #[getter]
    fn mdot(&self) -> PyResult<(f64, f64)> {
        let d = *self.ctrl()?.last();
        Ok((d.mdot[0], d.mdot[1]))
    }
    /// Last step: the exact solution of (31) lay outside the valve box.
    #[getter]
    fn saturated(&self) -> PyResult<bool> {
        Ok(self.ctrl()?.last().saturated)
    }
    /// Last step: even the force row (35) could not be met.
    #[getter]
    fn force_saturated(&self) -> PyResult<bool> {
        Ok(self.ctrl()?.last().force_saturated)
    }
    /// Last step: K_d outside the feasible band at (x, F_d), or F_d out of reach.
    #[getter]
    fn infeasible(&self) -> PyResult<bool> {
        Ok(self.ctrl()?.last().infeasible)
    }
    /// Last step: feasible stiffness band (K_min, K_max) at (x, F_d), N/m.
    #[getter]
    fn band(&self) -> PyResult<(f64, f64)> {
        Ok(self.ctrl()?.last().band)
    }

    fn __repr__(&self) -> PyResult<String> {
        let c = self.ctrl()?;
        let (k, p) = (c.kappa(), c.phi());
        Ok(format!(
            "SlidingModeController(k=({}, {}), phi=({}, {}), mode={:?})",
            k[0],
            k[1],
            p[0],
            p[1],
            c.mode().name()
        ))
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
///     lam (float): bandwidth λ, 1/s, within (0, 1e6] (Table 1: 20).
#[pyclass(frozen, name = "PositionController", module = "pneuctl")]
pub struct PyPosition {
    pub inner: PositionController,
}

persist_cloned!(PyPosition, PositionController);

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
    ///
    /// Warns:
    ///     PneuctlWarning: x_d outside the stroke [-L/2, L/2] (mm given as m?).
    #[pyo3(signature = (state, x_d, dx_d = 0.0, ddx_d = 0.0, dddx_d = 0.0))]
    fn step(
        &self,
        py: Python<'_>,
        state: &Bound<'_, PyAny>,
        #[pyo3(from_py_with = arg_real)] x_d: f64,
        #[pyo3(from_py_with = arg_real)] dx_d: f64,
        #[pyo3(from_py_with = arg_real)] ddx_d: f64,
        #[pyo3(from_py_with = arg_real)] dddx_d: f64,
    ) -> PyResult<(f64, f64)> {
        let s = crate::convert::state(state)?;
        pneuctl_core::model::check_state(self.inner.model(), &s).py()?;
        let lim = pneuctl_core::reference::VALUE_MAX;
        for (n, v) in [("x_d", x_d), ("dx_d", dx_d), ("ddx_d", ddx_d), ("dddx_d", dddx_d)] {
            pneuctl_core::error::bounded(n, v, lim, "").py()?;
        }
        crate::errors::warn_stroke(py, "x_d", [x_d, x_d], self.inner.model().half_stroke(), true)?;
        let (f_d, df_d) = self.inner.step(&s, &[x_d, dx_d, ddx_d, dddx_d]);
        pneuctl_core::control::check_demands(f_d, df_d, 0.0, 0.0).map_err(|_| {
            input_error("argument x_d (or a derivative) is so far off that the force demand would pass 1e12 N")
        })?;
        Ok((f_d, df_d))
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
/// needs x_d''' for its analytic dF_d). Build one with the static methods;
/// calling it at t returns (r, dr/dt, d²r/dt², d³r/dt³).
///
/// Values are bounded by 1e15 (in their unit), frequencies by 1e6 Hz,
/// sample spacing and step rise times from below by 1e-9 s, sampled
/// references by 1e7 samples, so that no evaluation at |t| <= 1e12 s
/// overflows. Sampled references share their samples between copies (and
/// between the runs of a batch): nothing is copied.
#[pyclass(frozen, name = "Reference", module = "pneuctl")]
#[derive(Clone)]
pub struct PyReference {
    pub inner: Reference,
    desc: String,
}

impl Persist for PyReference {
    type Core = Reference;
    fn to_core(&self) -> PyResult<Reference> {
        Ok(self.inner.clone())
    }
    fn from_core(_py: Python<'_>, core: Reference) -> PyResult<Self> {
        let desc = describe(&core);
        Ok(Self { inner: core, desc })
    }
}

persist_methods!(PyReference);

/// The repr of a reference (as its constructor spells it).
fn describe(r: &Reference) -> String {
    match r {
        Reference::Constant(v) => format!("Reference.constant({v})"),
        Reference::Sine { amplitude, freq, offset, phase } => {
            format!("Reference.sine(amplitude={amplitude}, freq={freq}, offset={offset}, phase={phase})")
        }
        Reference::Steps { initial, times, values, rise } if times.len() <= 8 => {
            format!("Reference.steps(times={times:?}, values={values:?}, initial={initial}, rise={rise})")
        }
        Reference::Steps { times, .. } => format!("Reference.steps(<{} steps>)", times.len()),
        Reference::Samples(sp) => format!("Reference.samples(<{} samples>)", sp.len()),
        Reference::Linear { t, .. } => format!("Reference.linear(<{} samples>)", t.len()),
    }
}

#[pymethods]
impl PyReference {
    /// r(t) = value.
    #[staticmethod]
    fn constant(#[pyo3(from_py_with = arg_real)] value: f64) -> PyResult<Self> {
        let inner = Reference::constant(value).py()?;
        Ok(Self { desc: describe(&inner), inner })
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
        let inner = Reference::sine(amplitude, freq, offset, phase).py()?;
        Ok(Self { desc: describe(&inner), inner })
    }

    /// A staircase: ``initial`` until times[0], then values[i] from times[i];
    /// each transition is a C³ septic smoothstep lasting ``rise`` seconds
    /// (default 0.05), or, with ``rise=0``, a true step (the value jumps,
    /// its derivatives stay 0: a loop sees the step, not its derivative).
    #[staticmethod]
    #[pyo3(signature = (times, values, initial = 0.0, rise = 0.05))]
    fn steps(
        #[pyo3(from_py_with = arg_reals)] times: Vec<f64>,
        #[pyo3(from_py_with = arg_reals)] values: Vec<f64>,
        #[pyo3(from_py_with = arg_real)] initial: f64,
        #[pyo3(from_py_with = arg_real)] rise: f64,
    ) -> PyResult<Self> {
        let inner = Reference::steps(initial, times, values, rise).py()?;
        Ok(Self { desc: describe(&inner), inner })
    }

    /// Natural cubic spline through sampled (t, y), held outside the samples.
    #[staticmethod]
    fn samples(
        #[pyo3(from_py_with = arg_reals)] t: Vec<f64>,
        #[pyo3(from_py_with = arg_reals)] y: Vec<f64>,
    ) -> PyResult<Self> {
        let inner = Reference::Samples(Spline::new(t, y).py()?);
        Ok(Self { desc: describe(&inner), inner })
    }

    /// Piecewise-linear interpolation of sampled (t, y), held outside the
    /// samples: a ramp, e.g. a virtual point moving at a set speed.
    #[staticmethod]
    fn linear(
        #[pyo3(from_py_with = arg_reals)] t: Vec<f64>,
        #[pyo3(from_py_with = arg_reals)] y: Vec<f64>,
    ) -> PyResult<Self> {
        let inner = Reference::linear(t, y).py()?;
        Ok(Self { desc: describe(&inner), inner })
    }

    /// The reference at time t (s, |t| <= 1e12).
    ///
    /// Returns:
    ///     tuple[float, float, float, float]: (r, dr/dt, d²r/dt², d³r/dt³),
    ///     in the reference's unit per s^0..3.
    fn __call__(&self, #[pyo3(from_py_with = arg_real)] t: f64) -> PyResult<(f64, f64, f64, f64)> {
        pneuctl_core::error::bounded("t", t, pneuctl_core::plant::T_MAX, "s").py()?;
        let r = self.inner.eval(t);
        Ok((r[0], r[1], r[2], r[3]))
    }

    /// The reference and its derivatives at many times.
    ///
    /// Args:
    ///     t: times, s (|t| <= 1e12): any sequence or 1-D array of at most
    ///         1e7 real numbers.
    ///
    /// Returns:
    ///     numpy.ndarray: shape (N, 4), rows (r, dr/dt, d²r/dt², d³r/dt³).
    ///
    /// Raises:
    ///     InputError: a time out of range, or more than 1e7 of them.
    ///     MemoryError: the result does not fit in memory.
    fn sample<'py>(&self, py: Python<'py>, t: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let ts = crate::convert::real_vec_max(t, Some("t"), pneuctl_core::reference::MAX_SAMPLES)?;
        for (i, &v) in ts.iter().enumerate() {
            pneuctl_core::error::bounded(&format!("t[{i}]"), v, pneuctl_core::plant::T_MAX, "s").py()?;
        }
        let mut flat = crate::convert::try_vec(4 * ts.len(), Some("t"))?;
        flat.extend(ts.iter().flat_map(|&ti| self.inner.eval(ti)));
        numpy::PyArray1::from_vec(py, flat).reshape([ts.len(), 4])
    }

    /// A range (lo, hi) that holds every value the reference takes (exact
    /// but for a spline through samples, where it is an upper bound).
    fn range(&self) -> (f64, f64) {
        self.inner.range()
    }

    fn __repr__(&self) -> String {
        self.desc.clone()
    }
}

/// A reference from a `Reference` or a plain number (a constant), the
/// argument named `name` in errors.
pub fn reference(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Reference> {
    if let Ok(r) = obj.cast::<PyReference>() {
        return Ok(r.get().inner.clone());
    }
    let v = real(obj, name).map_err(|e| {
        if e.is_instance_of::<pyo3::exceptions::PyTypeError>(obj.py()) {
            type_error(format!(
                "argument '{name}': expected a pneuctl.Reference or a real number, got {}",
                type_name(obj)
            ))
        } else {
            e
        }
    })?;
    Reference::constant_named(v, name).py()
}
