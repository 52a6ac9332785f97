//! `pneuctl.Fidelity`: the plant's fidelity options (all off by default),
//! the controllers' valve model keywords, and `pneuctl.FidelityPlant`, the
//! full plant stepped from Python.

use pneuctl_core::fidelity::extended::FIDELITY_POLL_STEPS;
use pneuctl_core::fidelity::{
    Deadband, ExtFull, ExtState, Fidelity, FidelityPlant, FlowLaw, Friction, HeatTransfer, Iso6358, Leakage, LuGre,
    Stribeck, Tube, Valve, ValveModel,
};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{arg_bool, arg_class, arg_opt_int, arg_opt_real, arg_real, real, real_vec, type_name};
use crate::errors::{input_error, type_error, IntoPyResult};
use crate::params::PyParams;
use crate::persist::persist_cloned;

/// Options of the plant beyond the paper's model, each off unless given
/// (``Fidelity()`` is the paper's plant, bitwise). Sources, validity and
/// the meaning of "stiffness" for the true plant: the documentation's
/// "Model" page, section "Fidelity options".
///
/// Valve (ISO 6358-1:2013 flow; Sanville 1971):
///     iso6358 (tuple[float, float, float] | None): the valve fully open as
///         (C m^3/(s Pa) of ANR air, b, m): sonic conductance in (0, 1e-4],
///         critical pressure ratio in [0, 1), subsonic index in (0, 2]; a
///         port opened to area a has conductance C a / valve_area_max. None:
///         the isentropic orifice of Eq. (4). See the ``iso6358_from_*``
///         conversions. With any valve option, the energy equation or a
///         tube resistance on, either law is linear in the pressure drop
///         within 0.1 % of pressure ratio 1 (a laminar region, as ISO 6358
///         tools have: an open port at its source's pressure then settles
///         under RK4; the "Model" page). Otherwise Eq. (4) is the paper's.
///     deadband (float): spool overlap as a fraction of valve_area_max, in
///         [0, 1): the valve stays shut while |command| is below it (default 0).
///     leakage (float | tuple[float, float]): leakage areas of the closed
///         spool to supply and to exhaust, as fractions of valve_area_max in
///         [0, 1] (one number: both; default 0). 1e-3 leaks 0.785 l/min ANR
///         from supply into a chamber below 0.53 p_supply.
///
/// Chambers (energy equation, after Richer & Hurmuzlu, ASME JDSMC 122, 2000):
///     heat_transfer (float | None): convective coefficient h, W/(m^2 K), in
///         [0, 1e6] (0: adiabatic walls). Turns the energy equation on: the
///         chamber temperatures become states. None: Eq. (3) with the
///         parameters' polytropic n.
///     wall_temperature (float): T_wall, K, in [1, 2000] (default 293.15).
///     supply_temperature (float): T_s of supply and ambient air, K, in
///         [1, 2000] (default 293.15).
///
/// Friction (replaces the parameters' damping and coulomb_friction):
///     friction (str | None): "stribeck" (static curve, Armstrong-Hélouvry
///         1991) or "lugre" (dynamic, Canudas de Wit et al., IEEE TAC 1995).
///     friction_static (float): break-away level F_s, N (default 15).
///     friction_coulomb (float): Coulomb level F_c <= F_s, N (default 10).
///     friction_viscous (float): viscous B (stribeck) or σ2 (lugre), N s/m
///         (default 13.1, Table 1's B).
///     stribeck_velocity (float): v_s, m/s, in (0, 100] (default 0.01).
///     friction_smoothing (float): stribeck only: sign smoothing v_ε, m/s,
///         in (0, 100] (default 1e-3).
///     bristle_stiffness (float): lugre only: σ0, N/m (default 1e5).
///     bristle_damping (float): lugre only: σ1, N s/m (default 1e3: the
///         bristle mode on 10.43 kg damped at ζ = 0.49).
///     Levels and coefficients are within [0, 1e9]; the defaults are
///     assumptions for a 27 mm cylinder, to be identified.
///
/// Tubes (lumped: dead volume, transport delay L/c, Blasius /
/// Hagen-Poiseuille resistance; or a segmented line):
///     tube_length (float | None): length L_t of each valve-to-chamber
///         tube, m, in (0, 100]. None: no tubes.
///     tube_diameter (float): inner diameter D_t, m, in (0, 0.1] (default 4e-3).
///     tube_delay (bool): delay the valve flow by L_t/c, as a first-order
///         lag of that time constant (a lumped tube has no waves, and so no
///         resonance; default True).
///     tube_resistance (bool): the friction pressure drop in series with
///         the valve (default True); with tube_segments, the friction of
///         the line (False: a frictionless line).
///     tube_segments (int | None): the tube as a segmented line of N
///         control volumes, N in [2, 32]: pressure waves travel along it,
///         reflect at its ends and ring near its quarter-wave frequency
///         c/(4 L_t) (the lumped tube has none of this). None (default): the
///         lumped tube. The air of the line follows the chambers' process,
///         so c = sqrt(n R T) (290 m/s at polytropic_n = 1), or about
///         sqrt(kappa R T) (343 m/s) with the energy equation. The plant
///         step must satisfy dt <= 1.3 L_t/(N c) (RK4 on the line's
///         waves): 0.3 m tubes take N <= 26 at dt = 5e-5 s, N <= 13 at 1e-4
///         s (22 and 11 with the energy equation); a longer step is refused
///         (InputError naming tube_segments). Needs tube_delay (the line
///         delays by its own waves). Validity: tube Mach number well below
///         1, the lumped law's friction (smooth tube, fully developed flow)
///         at every segment; resolves frequencies up to about c N/(4 L_t).
///
/// A ``Fidelity`` is immutable; it copies and pickles. ``simulate`` and
/// ``simulate_batch`` take it as ``fidelity=``.
///
/// Raises:
///     InputError: a value out of its bounds (the message names it), or
///         friction or tube keywords given without friction / tube_length,
///         or tube_segments with tube_delay=False.
#[pyclass(frozen, eq, name = "Fidelity", module = "pneuctl")]
#[derive(PartialEq)]
pub struct PyFidelity {
    pub inner: Fidelity,
}

persist_cloned!(PyFidelity, Fidelity);

/// (C, b, m) from a Python value named `name`.
pub fn iso_triple(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Iso6358> {
    let v = real_vec(obj, Some(name))?;
    match v.as_slice() {
        [c, b, m] => Iso6358::new(*c, *b, *m).py(),
        _ => Err(input_error(format!("argument '{name}': expected (C m^3/(s Pa), b, m), got {} numbers", v.len()))),
    }
}

/// The controllers' valve model from their `iso6358` and `deadband` keywords.
pub fn valve_model(iso6358: Option<&Bound<'_, PyAny>>, deadband: f64) -> PyResult<ValveModel> {
    let law = match iso6358 {
        Some(o) if !o.is_none() => FlowLaw::Iso6358(iso_triple(o, "iso6358")?),
        _ => FlowLaw::Isentropic,
    };
    let deadband = if deadband == 0.0 { None } else { Some(Deadband { fraction: deadband }) };
    let v = ValveModel { law, deadband };
    v.validate().py()?;
    Ok(v)
}

/// The (C, b, m) of a flow law, None for Eq. (4).
pub fn law_tuple(law: &FlowLaw) -> Option<(f64, f64, f64)> {
    match law {
        FlowLaw::Isentropic => None,
        FlowLaw::Iso6358(i) => Some((i.c, i.b, i.m)),
    }
}

fn iso_out(i: &Iso6358) -> (f64, f64, f64) {
    (i.c, i.b, i.m)
}

#[pymethods]
impl PyFidelity {
    #[new]
    #[pyo3(signature = (*, iso6358 = None, deadband = 0.0, leakage = None, heat_transfer = None,
                        wall_temperature = 293.15, supply_temperature = 293.15, friction = None,
                        friction_static = None, friction_coulomb = None, friction_viscous = None,
                        stribeck_velocity = None, friction_smoothing = None, bristle_stiffness = None,
                        bristle_damping = None, tube_length = None, tube_diameter = None, tube_delay = true,
                        tube_resistance = true, tube_segments = None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        iso6358: Option<&Bound<'_, PyAny>>,
        #[pyo3(from_py_with = arg_real)] deadband: f64,
        leakage: Option<&Bound<'_, PyAny>>,
        #[pyo3(from_py_with = arg_opt_real)] heat_transfer: Option<f64>,
        #[pyo3(from_py_with = arg_real)] wall_temperature: f64,
        #[pyo3(from_py_with = arg_real)] supply_temperature: f64,
        friction: Option<&Bound<'_, PyAny>>,
        #[pyo3(from_py_with = arg_opt_real)] friction_static: Option<f64>,
        #[pyo3(from_py_with = arg_opt_real)] friction_coulomb: Option<f64>,
        #[pyo3(from_py_with = arg_opt_real)] friction_viscous: Option<f64>,
        #[pyo3(from_py_with = arg_opt_real)] stribeck_velocity: Option<f64>,
        #[pyo3(from_py_with = arg_opt_real)] friction_smoothing: Option<f64>,
        #[pyo3(from_py_with = arg_opt_real)] bristle_stiffness: Option<f64>,
        #[pyo3(from_py_with = arg_opt_real)] bristle_damping: Option<f64>,
        #[pyo3(from_py_with = arg_opt_real)] tube_length: Option<f64>,
        #[pyo3(from_py_with = arg_opt_real)] tube_diameter: Option<f64>,
        #[pyo3(from_py_with = arg_bool)] tube_delay: bool,
        #[pyo3(from_py_with = arg_bool)] tube_resistance: bool,
        #[pyo3(from_py_with = arg_opt_int)] tube_segments: Option<i64>,
    ) -> PyResult<Self> {
        let law = match iso6358 {
            Some(o) if !o.is_none() => FlowLaw::Iso6358(iso_triple(o, "iso6358")?),
            _ => FlowLaw::Isentropic,
        };
        let deadband = if deadband == 0.0 { None } else { Some(Deadband { fraction: deadband }) };
        let leakage = match leakage {
            None => None,
            Some(o) if o.is_none() => None,
            Some(o) => {
                let (s, e) = if let Ok(v) = real(o, "leakage") {
                    (v, v)
                } else {
                    let v = real_vec(o, Some("leakage"))?;
                    match v.as_slice() {
                        [s, e] => (*s, *e),
                        _ => {
                            return Err(input_error(format!(
                                "argument 'leakage': expected a fraction or (supply, exhaust), got {} numbers",
                                v.len()
                            )))
                        }
                    }
                };
                if s == 0.0 && e == 0.0 {
                    None
                } else {
                    Some(Leakage { supply: s, exhaust: e })
                }
            }
        };
        let heat = heat_transfer.map(|h| HeatTransfer { h, t_wall: wall_temperature, t_supply: supply_temperature });
        // The temperatures are checked even when the energy equation is off.
        HeatTransfer { h: 0.0, t_wall: wall_temperature, t_supply: supply_temperature }.validate().py()?;
        let friction = parse_friction(
            friction,
            [
                ("friction_static", friction_static),
                ("friction_coulomb", friction_coulomb),
                ("friction_viscous", friction_viscous),
                ("stribeck_velocity", stribeck_velocity),
                ("friction_smoothing", friction_smoothing),
                ("bristle_stiffness", bristle_stiffness),
                ("bristle_damping", bristle_damping),
            ],
        )?;
        let tube = match tube_length {
            None => {
                for (name, given) in
                    [("tube_diameter", tube_diameter.is_some()), ("tube_segments", tube_segments.is_some())]
                {
                    if given {
                        return Err(input_error(format!(
                            "argument {name} needs tube_length (no tube without a length)"
                        )));
                    }
                }
                None
            }
            Some(length) => Some(Tube {
                length,
                diameter: tube_diameter.unwrap_or(4e-3),
                viscosity: pneuctl_core::fidelity::tube::MU_AIR,
                delay: tube_delay,
                resistance: tube_resistance,
                segments: tube_segments.map(|n| Tube::segments_from(i128::from(n))).transpose().py()?,
            }),
        };
        let inner = Fidelity { valve: Valve { law, deadband, leakage }, heat, friction, tube };
        inner.validate().py()?;
        Ok(Self { inner })
    }

    /// The study's full plant on ``params``: ISO 6358 valve with the
    /// orifice's sonic conductance and b = 0.3, m = 0.5; the energy equation
    /// (h = 30 W/(m^2 K)); Stribeck friction (F_s 15 N, F_c 10 N, v_s 10
    /// mm/s, B of params); 0.3 m x 4 mm tubes with delay and resistance.
    /// Each value is an assumption for the paper's bench (the "Model" page).
    ///
    /// Args:
    ///     params (ActuatorParams): the plant's parameters.
    ///
    /// Returns:
    ///     Fidelity
    #[staticmethod]
    fn full_plant(#[pyo3(from_py_with = arg_class::<PyParams>)] params: Bound<'_, PyParams>) -> PyResult<Self> {
        Ok(Self { inner: Fidelity::full(&params.get().0).py()? })
    }

    /// ISO 6358 (C, b, m) with the choked flow of Eq. (4)'s orifice of
    /// area ``area`` (m^2, default valve_area_max) and the discharge
    /// coefficient of ``params``: C = C_f A sqrt(k/(R T0) (2/(k+1))^((k+1)/(k-1)))/ρ0,
    /// b = C_r, m = 0.5 (within 0.16 % of Eq. (4) subsonic).
    ///
    /// Returns:
    ///     tuple[float, float, float]: (C m^3/(s Pa), b, m).
    #[staticmethod]
    #[pyo3(signature = (params, area = None))]
    fn iso6358_from_orifice(
        #[pyo3(from_py_with = arg_class::<PyParams>)] params: Bound<'_, PyParams>,
        #[pyo3(from_py_with = arg_opt_real)] area: Option<f64>,
    ) -> PyResult<(f64, f64, f64)> {
        let p = &params.get().0;
        Ok(iso_out(&Iso6358::from_orifice(p, area.unwrap_or(p.a_v_max)).py()?))
    }

    /// ISO 6358 (C, b, m = 0.5) of flow coefficient Kv (m^3/h of water at
    /// 1 bar, in (0, 1e3]) for critical ratio ``b``, matched in the
    /// incompressible limit (a derivation, not an ISO figure).
    #[staticmethod]
    #[pyo3(signature = (kv, b = 0.3))]
    fn iso6358_from_kv(
        #[pyo3(from_py_with = arg_real)] kv: f64,
        #[pyo3(from_py_with = arg_real)] b: f64,
    ) -> PyResult<(f64, f64, f64)> {
        Ok(iso_out(&Iso6358::from_kv(kv, b).py()?))
    }

    /// ISO 6358 (C, b, m = 0.5) of flow coefficient Cv (US gal/min of water
    /// at 1 psi, in (0, 1e3]): ``iso6358_from_kv`` with Kv = 0.865 Cv.
    #[staticmethod]
    #[pyo3(signature = (cv, b = 0.3))]
    fn iso6358_from_cv(
        #[pyo3(from_py_with = arg_real)] cv: f64,
        #[pyo3(from_py_with = arg_real)] b: f64,
    ) -> PyResult<(f64, f64, f64)> {
        Ok(iso_out(&Iso6358::from_cv(cv, b).py()?))
    }

    /// ISO 6358 (C, b, m) of standard nominal flow Qn (l/min ANR at 6 bar
    /// gauge upstream and 1 bar drop, VDI 3290; in (0, 1e6]). A datasheet
    /// Qn in Nl/min (DIN 1343, 0 °C) is 9.1 % more mass per litre than ANR:
    /// pass 1.0905 times it.
    #[staticmethod]
    #[pyo3(signature = (qn, b = 0.3, m = 0.5))]
    fn iso6358_from_qn(
        #[pyo3(from_py_with = arg_real)] qn: f64,
        #[pyo3(from_py_with = arg_real)] b: f64,
        #[pyo3(from_py_with = arg_real)] m: f64,
    ) -> PyResult<(f64, f64, f64)> {
        Ok(iso_out(&Iso6358::from_qn(qn, b, m).py()?))
    }

    /// Every option off (the paper's plant).
    #[getter]
    fn is_off(&self) -> bool {
        self.inner.is_off()
    }

    /// The options as a dict of plain values (None where an option is off).
    fn options<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let f = &self.inner;
        let d = PyDict::new(py);
        d.set_item("iso6358", law_tuple(&f.valve.law))?;
        d.set_item("deadband", f.valve.deadband.map_or(0.0, |x| x.fraction))?;
        d.set_item("leakage", f.valve.leakage.map_or((0.0, 0.0), |l| (l.supply, l.exhaust)))?;
        d.set_item("heat_transfer", f.heat.map(|h| h.h))?;
        d.set_item("wall_temperature", f.heat.map(|h| h.t_wall))?;
        d.set_item("supply_temperature", f.heat.map(|h| h.t_supply))?;
        match f.friction {
            None => d.set_item("friction", None::<&str>)?,
            Some(Friction::Stribeck(s)) => {
                d.set_item("friction", "stribeck")?;
                d.set_item("friction_static", s.f_s)?;
                d.set_item("friction_coulomb", s.f_c)?;
                d.set_item("friction_viscous", s.b)?;
                d.set_item("stribeck_velocity", s.v_s)?;
                d.set_item("friction_smoothing", s.v_eps)?;
            }
            Some(Friction::LuGre(l)) => {
                d.set_item("friction", "lugre")?;
                d.set_item("friction_static", l.f_s)?;
                d.set_item("friction_coulomb", l.f_c)?;
                d.set_item("friction_viscous", l.sigma2)?;
                d.set_item("stribeck_velocity", l.v_s)?;
                d.set_item("bristle_stiffness", l.sigma0)?;
                d.set_item("bristle_damping", l.sigma1)?;
            }
        }
        d.set_item("tube_length", f.tube.map(|t| t.length))?;
        d.set_item("tube_diameter", f.tube.map(|t| t.diameter))?;
        d.set_item("tube_delay", f.tube.is_some_and(|t| t.delay))?;
        d.set_item("tube_resistance", f.tube.is_some_and(|t| t.resistance))?;
        d.set_item("tube_segments", f.tube.and_then(|t| t.segments))?;
        Ok(d)
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        if self.inner.is_off() {
            return Ok("Fidelity()".to_string());
        }
        let d = self.options(py)?;
        let mut parts = Vec::new();
        for (k, v) in d.iter() {
            let key: String = k.extract()?;
            let off = v.is_none()
                || (key == "deadband" && v.extract::<f64>().is_ok_and(|x| x == 0.0))
                || (key == "leakage" && v.extract::<(f64, f64)>().is_ok_and(|x| x == (0.0, 0.0)))
                || (key.starts_with("tube_") && key != "tube_length" && self.inner.tube.is_none());
            if !off {
                parts.push(format!("{key}={}", v.repr()?));
            }
        }
        Ok(format!("Fidelity({})", parts.join(", ")))
    }
}

/// The friction option from its keywords (`given`: name and value of each
/// parameter keyword, None where not given).
fn parse_friction(model: Option<&Bound<'_, PyAny>>, given: [(&str, Option<f64>); 7]) -> PyResult<Option<Friction>> {
    let model = match model {
        None => None,
        Some(o) if o.is_none() => None,
        Some(o) => Some(
            o.extract::<String>()
                .map_err(|_| type_error(format!("argument 'friction': expected a string, got {}", type_name(o))))?,
        ),
    };
    let get =
        |name: &str, default: f64| given.iter().find(|(n, _)| *n == name).and_then(|(_, v)| *v).unwrap_or(default);
    let refuse = |names: &[&str], why: &str| -> PyResult<()> {
        for (n, v) in &given {
            if v.is_some() && names.contains(n) {
                return Err(input_error(format!("argument {n} {why}")));
            }
        }
        Ok(())
    };
    let all = given.map(|(n, _)| n);
    match model.as_deref() {
        None => {
            refuse(&all, "needs friction=\"stribeck\" or \"lugre\"")?;
            Ok(None)
        }
        Some("stribeck") => {
            refuse(&["bristle_stiffness", "bristle_damping"], "applies to friction=\"lugre\" only")?;
            let d = Stribeck::default();
            Ok(Some(Friction::Stribeck(Stribeck {
                f_s: get("friction_static", d.f_s),
                f_c: get("friction_coulomb", d.f_c),
                b: get("friction_viscous", d.b),
                v_s: get("stribeck_velocity", d.v_s),
                v_eps: get("friction_smoothing", d.v_eps),
            })))
        }
        Some("lugre") => {
            refuse(&["friction_smoothing"], "applies to friction=\"stribeck\" only")?;
            let d = LuGre::default();
            Ok(Some(Friction::LuGre(LuGre {
                sigma0: get("bristle_stiffness", d.sigma0),
                sigma1: get("bristle_damping", d.sigma1),
                sigma2: get("friction_viscous", d.sigma2),
                f_c: get("friction_coulomb", d.f_c),
                f_s: get("friction_static", d.f_s),
                v_s: get("stribeck_velocity", d.v_s),
            })))
        }
        Some(other) => Err(input_error(format!(
            "argument friction = {other:?} is invalid: must be \"stribeck\", \"lugre\" or None"
        ))),
    }
}

/// Names of the entries of ``FidelityPlant.full_state``, in order.
const FULL_STATE_FIELDS: [&str; 10] = ["x", "v", "p_a", "p_b", "t_a", "t_b", "z", "valve_area_a", "valve_area_b", "t"];

/// The full plant, stepped from Python: the extended state (x m, v m/s,
/// p_a Pa, p_b Pa, t_a K, t_b K, z m) under the options of a ``Fidelity``,
/// fixed-step RK4 with the valve areas and load held over each step (the
/// counterpart of ``Plant``; with every option off it steps bitwise like it).
///
/// Args:
///     params (ActuatorParams): the plant's physics.
///     fidelity (Fidelity): its options.
///     dt (float): RK4 step, s, within (0, 1] (default 1e-4); a segmented
///         line's step limit must hold (``Fidelity``'s tube_segments).
///     state (tuple | None): initial (x, v, p_a, p_b) (chambers at the
///         parameters' temperature, z = 0) or (x, v, p_a, p_b, t_a, t_b, z),
///         temperatures in [1, 2000] K; default at rest as ``Plant``'s.
///
/// The whole changing state (the extended state, the lagged valve areas,
/// the clock, and the tubes' flows in transit and the mass and energy
/// ledgers) copies and pickles: a copy continues bitwise. ``full_state``
/// gets and sets the first three (the tubes and ledgers stay). A long
/// ``step`` releases the GIL and stops on Ctrl-C.
///
/// Raises:
///     InputError: an option, dt or state out of its bounds.
#[pyclass(frozen, name = "FidelityPlant", module = "pneuctl")]
pub struct PyFidelityPlant {
    pub inner: std::sync::Mutex<FidelityPlant>,
}

crate::persist::persist_locked!(PyFidelityPlant, FidelityPlant, "FidelityPlant", plant);

/// An extended state from 4 or 7 numbers (chambers at `p`'s T, z = 0 for 4).
fn ext_state(p: &pneuctl_core::Params, obj: &Bound<'_, PyAny>) -> PyResult<ExtState> {
    let v = real_vec(obj, Some("state"))?;
    match v[..] {
        [x, vel, p_a, p_b] => Ok(ExtState::from_state(p, &pneuctl_core::State::new(x, vel, p_a, p_b))),
        [x, v, p_a, p_b, t_a, t_b, z] => Ok(ExtState { x, v, p_a, p_b, t_a, t_b, z }),
        _ => Err(input_error(format!(
            "argument 'state': expected 4 numbers (x, v, p_a, p_b) or 7 (with t_a K, t_b K, z m), got {}",
            v.len()
        ))),
    }
}

fn ext_tuple(s: &ExtState) -> (f64, f64, f64, f64, f64, f64, f64) {
    (s.x, s.v, s.p_a, s.p_b, s.t_a, s.t_b, s.z)
}

#[pymethods]
impl PyFidelityPlant {
    #[new]
    #[pyo3(signature = (params, fidelity, dt = 1e-4, state = None))]
    fn new(
        #[pyo3(from_py_with = arg_class::<PyParams>)] params: Bound<'_, PyParams>,
        #[pyo3(from_py_with = arg_class::<PyFidelity>)] fidelity: Bound<'_, PyFidelity>,
        #[pyo3(from_py_with = arg_real)] dt: f64,
        state: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let p = params.get().0.clone();
        let s0 = state.filter(|s| !s.is_none()).map(|s| ext_state(&p, s)).transpose()?;
        let inner = FidelityPlant::new(p, fidelity.get().inner, dt, s0).py()?;
        Ok(Self { inner: std::sync::Mutex::new(inner) })
    }

    /// Advance ``n`` RK4 steps with the valve areas and load held (as
    /// ``Plant.step``: areas within ±valve_area_max, |f_ext| <= 1e9 N, n
    /// within [1, 1e10]; past 512 steps the GIL is released and Ctrl-C
    /// stops the call).
    ///
    /// Returns:
    ///     tuple[float, float, float, float]: the new (x, v, p_a, p_b);
    ///     ``ext_state`` has the temperatures and z.
    ///
    /// Raises:
    ///     InputError: an argument out of range, or the integration
    ///         diverged (the plant keeps its last good state).
    ///     KeyboardInterrupt: Ctrl-C during a long call.
    #[pyo3(signature = (area_a, area_b, f_ext = 0.0, n = 1))]
    fn step(
        &self,
        py: Python<'_>,
        #[pyo3(from_py_with = arg_real)] area_a: f64,
        #[pyo3(from_py_with = arg_real)] area_b: f64,
        #[pyo3(from_py_with = arg_real)] f_ext: f64,
        #[pyo3(from_py_with = crate::convert::arg_int)] n: i64,
    ) -> PyResult<(f64, f64, f64, f64)> {
        let n = pneuctl_core::Plant::check_steps(u64::try_from(n).unwrap_or(0)).py()?;
        let u = pneuctl_core::Input { area_a, area_b, f_ext };
        let mut plant = self.plant()?;
        let s = if n <= FIDELITY_POLL_STEPS {
            plant.step(&u, n).py()?
        } else {
            let p: &mut FidelityPlant = &mut plant;
            crate::interrupt::polled(py, |poll| p.step_polled(&u, n, poll))?
        };
        Ok(crate::convert::state_tuple(&s.state()))
    }

    /// Back to t = 0 at ``state`` (4 or 7 numbers; default at rest): valves
    /// shut, tubes empty, ledgers zero.
    #[pyo3(signature = (state = None))]
    fn reset(&self, state: Option<&Bound<'_, PyAny>>) -> PyResult<()> {
        let mut p = self.plant()?;
        let s0 = state.filter(|s| !s.is_none()).map(|s| ext_state(p.params(), s)).transpose()?;
        p.reset(s0).py()
    }

    /// Present (x m, v m/s, p_a Pa, p_b Pa).
    #[getter]
    fn state(&self) -> PyResult<(f64, f64, f64, f64)> {
        Ok(crate::convert::state_tuple(&self.plant()?.state().state()))
    }

    /// Present extended state (x m, v m/s, p_a Pa, p_b Pa, t_a K, t_b K, z m).
    #[getter]
    fn ext_state(&self) -> PyResult<(f64, f64, f64, f64, f64, f64, f64)> {
        Ok(ext_tuple(&self.plant()?.state()))
    }

    /// The extended state, the actual valve areas and the clock, 10 floats
    /// named by ``FidelityPlant.full_state_fields``. Set it to continue from
    /// that point (the tubes' flows in transit and the ledgers are kept).
    #[getter(full_state)]
    fn get_full_state(&self) -> PyResult<[f64; 10]> {
        let f = self.plant()?.full_state();
        let s = f.state;
        Ok([s.x, s.v, s.p_a, s.p_b, s.t_a, s.t_b, s.z, f.valve_area[0], f.valve_area[1], f.t])
    }

    #[setter(full_state)]
    fn set_full_state(&self, value: &Bound<'_, PyAny>) -> PyResult<()> {
        let v = real_vec(value, Some("full_state"))?;
        let [x, vel, p_a, p_b, t_a, t_b, z, a_a, a_b, t] = v[..] else {
            return Err(input_error(format!(
                "argument 'full_state': expected 10 numbers ({}), got {}",
                FULL_STATE_FIELDS.join(", "),
                v.len()
            )));
        };
        let state = ExtState { x, v: vel, p_a, p_b, t_a, t_b, z };
        self.plant()?.set_full_state(&ExtFull { state, valve_area: [a_a, a_b], t }).py()
    }

    /// Names of the entries of ``full_state``, in order.
    #[classattr]
    fn full_state_fields() -> [&'static str; 10] {
        FULL_STATE_FIELDS
    }

    /// The clock, s.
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
    fn params(&self) -> PyResult<PyParams> {
        Ok(PyParams(self.plant()?.params().clone()))
    }

    /// The plant's options.
    #[getter]
    fn fidelity(&self) -> PyResult<PyFidelity> {
        Ok(PyFidelity { inner: *self.plant()?.fidelity() })
    }

    /// The true plant's instantaneous stiffness -dF/dx at fixed chamber
    /// masses (and entropies, with the energy equation), N/m.
    #[getter]
    fn stiffness(&self) -> PyResult<f64> {
        Ok(self.plant()?.stiffness())
    }

    /// Integrals since the last reset, per chamber (a, b): ``valve`` (kg
    /// left the valves), ``mdot`` (kg entered the chambers), ``enthalpy``,
    /// ``heat`` (wall heat into the air) and ``work`` (P dV done by it), J;
    /// the last three are 0 without the energy equation.
    fn totals<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let t = *self.plant()?.totals();
        let d = PyDict::new(py);
        for (name, v) in
            [("valve", t.valve), ("mdot", t.mdot), ("enthalpy", t.enthalpy), ("heat", t.heat), ("work", t.work)]
        {
            d.set_item(name, (v[0], v[1]))?;
        }
        Ok(d)
    }

    /// Air in each tube (a, b) beyond what the chambers count, kg: a
    /// lumped tube's air in transit in its transport lag (0 after a reset and
    /// without a delay), or all of a segmented line's air. Chamber air plus
    /// this changes by exactly the valves' flow.
    #[getter]
    fn mass_in_transit(&self) -> PyResult<(f64, f64)> {
        let m = self.plant()?.mass_in_transit();
        Ok((m[0], m[1]))
    }

    /// The segmented lines' state, or None without tube_segments: a dict of
    /// ``p`` (node pressures, Pa), ``m`` (node air masses, kg) and ``q``
    /// (face flows toward the chamber, kg/s), each a pair (tube a, tube b)
    /// of N-tuples from the valve end (node 1, a half segment at the valve;
    /// face N enters the chamber).
    #[getter]
    fn line_state<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let plant = self.plant()?;
        let Some((line, ls)) = plant.line() else { return Ok(None) };
        let d = PyDict::new(py);
        let n = line.n;
        for (name, v) in [("p", &ls.p), ("m", &ls.m), ("q", &ls.q)] {
            let side = |j: usize| pyo3::types::PyTuple::new(py, v[j].iter().take(n));
            d.set_item(name, (side(0)?, side(1)?))?;
        }
        Ok(Some(d))
    }

    /// The lumped tubes' transport lag (time constant L/c, a first-order
    /// lag of the chambers' inflow) in plant steps, rounded (0: none, also
    /// when L/c < dt/2 or with tube_segments).
    #[getter]
    fn delay_steps(&self) -> PyResult<usize> {
        Ok(self.plant()?.delay_steps())
    }

    /// The wall, as ``Plant.wall`` (3 or 5 numbers, or None).
    #[getter(wall)]
    fn get_wall<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, pyo3::types::PyTuple>>> {
        crate::convert::wall_tuple(py, self.plant()?.wall().copied())
    }

    #[setter(wall)]
    fn set_wall(
        &self,
        #[pyo3(from_py_with = crate::convert::arg_opt_wall)] wall: Option<pneuctl_core::Wall>,
    ) -> PyResult<()> {
        self.plant()?.set_wall(wall);
        Ok(())
    }

    /// Valve spool time constant τ, s (None: ideal valves), as ``Plant``'s.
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
            "FidelityPlant(t={:.6}, dt={}, state=(x={:.6}, v={:.6}, p_a={:.1}, p_b={:.1}, t_a={:.2}, t_b={:.2}, z={:.3e}))",
            p.t(),
            p.dt(),
            s.x,
            s.v,
            s.p_a,
            s.p_b,
            s.t_a,
            s.t_b,
            s.z
        ))
    }
}
