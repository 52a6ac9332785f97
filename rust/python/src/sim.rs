//! `pneuctl._core.simulate`: the closed loop run in Rust with the GIL released.

use numpy::PyArray1;
use pneuctl_core::control::PositionController;
use pneuctl_core::plant::Wall;
use pneuctl_core::sim::{simulate as core_simulate, ForceDemand, Setup, Trace};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::control::{reference, PyPosition, PySmc};
use crate::errors::{input_error, IntoPyResult};
use crate::params::PyParams;

/// Build a [`Setup`] from the Python arguments (shared with the batch runner).
#[allow(clippy::too_many_arguments)]
pub fn setup(
    params: &PyParams,
    controller: &PySmc,
    duration: f64,
    k_ref: Option<&Bound<'_, PyAny>>,
    x_ref: Option<&Bound<'_, PyAny>>,
    f_ref: Option<&Bound<'_, PyAny>>,
    position: Option<&PyPosition>,
    dt_control: f64,
    substeps: usize,
    state: Option<&Bound<'_, PyAny>>,
    f_ext: Option<&Bound<'_, PyAny>>,
    wall: Option<(f64, f64, f64)>,
) -> PyResult<Setup> {
    let ctrl = controller.inner.clone();
    let demand = match (x_ref, f_ref) {
        (Some(x), None) => {
            let outer = match position {
                Some(p) => p.inner,
                None => PositionController::new(*ctrl.model(), 20.0).py()?,
            };
            ForceDemand::Position {
                outer,
                x_ref: reference(x, "x_ref")?,
            }
        }
        (None, Some(f)) => ForceDemand::Direct {
            f_ref: reference(f, "f_ref")?,
        },
        _ => {
            return Err(input_error(
                "give exactly one of x_ref (position control) and f_ref (force control)",
            ))
        }
    };
    let k_ref = match k_ref {
        Some(k) => reference(k, "k_ref")?,
        None if ctrl.mode() == pneuctl_core::Mode::Track => {
            return Err(input_error(
                "k_ref is required in mode \"track\" (a stiffness demand, N/m)",
            ));
        }
        None => pneuctl_core::Reference::Constant(0.0),
    };
    let initial = state.map(crate::convert::state).transpose()?;
    let f_ext = f_ext.map(|o| reference(o, "f_ext")).transpose()?;
    let wall = wall.map(|(x, k, b)| Wall::new(x, k, b)).transpose().py()?;
    let s = Setup {
        plant: params.0,
        initial,
        ctrl,
        demand,
        k_ref,
        f_ext,
        wall,
        dt_control,
        substeps,
        duration,
    };
    s.check().py()?;
    Ok(s)
}

/// The trace as a dict of numpy arrays (moved, not copied).
pub fn trace_dict<'py>(py: Python<'py>, tr: Trace) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let fs = tr.final_state;
    macro_rules! put {
        ($($f:ident),*) => { $( d.set_item(stringify!($f), PyArray1::from_vec(py, tr.$f))?; )* };
    }
    put!(
        t, x, v, p_a, p_b, x_d, f, f_d, k, k_d, k_min, k_max, area_a, area_b, mdot_a, mdot_b,
        f_env, saturated, infeasible
    );
    d.set_item("final_state", (fs.x, fs.v, fs.p_a, fs.p_b))?;
    Ok(d)
}

/// Run one closed loop in Rust (GIL released); see ``pneuctl.simulate``.
#[pyfunction]
#[pyo3(signature = (params, controller, *, duration, k_ref = None, x_ref = None, f_ref = None, position = None,
                    dt_control = 1e-3, substeps = 10, state = None, f_ext = None, wall = None))]
#[allow(clippy::too_many_arguments)]
pub fn simulate<'py>(
    py: Python<'py>,
    params: &PyParams,
    controller: &PySmc,
    duration: f64,
    k_ref: Option<&Bound<'py, PyAny>>,
    x_ref: Option<&Bound<'py, PyAny>>,
    f_ref: Option<&Bound<'py, PyAny>>,
    position: Option<PyRef<'py, PyPosition>>,
    dt_control: f64,
    substeps: usize,
    state: Option<&Bound<'py, PyAny>>,
    f_ext: Option<&Bound<'py, PyAny>>,
    wall: Option<(f64, f64, f64)>,
) -> PyResult<Bound<'py, PyDict>> {
    let s = setup(
        params,
        controller,
        duration,
        k_ref,
        x_ref,
        f_ref,
        position.as_deref(),
        dt_control,
        substeps,
        state,
        f_ext,
        wall,
    )?;
    let tr = py.detach(|| core_simulate(&s)).py()?;
    trace_dict(py, tr)
}
