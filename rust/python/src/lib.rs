//! Python bindings of `pneuctl-core`: the private module `pneuctl._core`.
//! Only this crate touches Python; every error crosses over through
//! `errors::to_py`.

// pyo3 hands extracted arguments (arrays, errors) over by value.
#![allow(clippy::needless_pass_by_value)]
// pyo3 signatures spell out Bound<'py, ...> lifetimes and tuple returns.
#![allow(clippy::elidable_lifetime_names, clippy::type_complexity)]

use pyo3::prelude::*;

mod chambers;
mod contact;
mod control;
mod convert;
mod errors;
mod fidelity;
mod fit;
mod functions;
mod interrupt;
mod params;
mod persist;
mod plant;
mod rt;
mod run_args;
mod sensors;
mod sim;
mod vecenv;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    errors::register(m)?;
    // Load numpy's C API now, while nothing is pending: loading it first
    // while a KeyboardInterrupt is pending (a result converted after an
    // interrupted run) would fail inside rust-numpy.
    let _ = numpy::PyArray1::<f64>::zeros(m.py(), 0, false);
    m.add_class::<params::PyParams>()?;
    m.add_class::<plant::PyPlant>()?;
    m.add_class::<control::PySmc>()?;
    m.add_class::<control::PyPosition>()?;
    m.add_class::<control::PyReference>()?;
    m.add_class::<contact::PyFourWay>()?;
    m.add_class::<contact::PyContactLaw>()?;
    m.add_class::<contact::PyImpedanceLaw>()?;
    m.add_class::<sensors::PySensors>()?;
    m.add_class::<fidelity::PyFidelity>()?;
    m.add_class::<fidelity::PyFidelityPlant>()?;
    m.add_function(wrap_pyfunction!(persist::_restore, m)?)?;
    m.add_function(wrap_pyfunction!(functions::_real_array, m)?)?;
    m.add_function(wrap_pyfunction!(functions::_real, m)?)?;
    m.add_function(wrap_pyfunction!(functions::mass_flow, m)?)?;
    m.add_function(wrap_pyfunction!(functions::mass_flow_array, m)?)?;
    m.add_function(wrap_pyfunction!(functions::valve_flow, m)?)?;
    m.add_function(wrap_pyfunction!(functions::force, m)?)?;
    m.add_function(wrap_pyfunction!(functions::force_array, m)?)?;
    m.add_function(wrap_pyfunction!(functions::stiffness, m)?)?;
    m.add_function(wrap_pyfunction!(functions::stiffness_array, m)?)?;
    m.add_function(wrap_pyfunction!(functions::control_matrices, m)?)?;
    m.add_function(wrap_pyfunction!(functions::flow_bounds, m)?)?;
    m.add_function(wrap_pyfunction!(functions::stiffness_band, m)?)?;
    m.add_function(wrap_pyfunction!(functions::force_range, m)?)?;
    m.add_function(wrap_pyfunction!(functions::valve_area_for, m)?)?;
    m.add_function(wrap_pyfunction!(functions::derivative, m)?)?;
    m.add_function(wrap_pyfunction!(functions::wall_force, m)?)?;
    m.add_function(wrap_pyfunction!(sim::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(interrupt::_stop_token, m)?)?;
    m.add_function(wrap_pyfunction!(interrupt::_request_stop, m)?)?;
    m.add_function(wrap_pyfunction!(sim::simulate_batch, m)?)?;
    m.add_class::<vecenv::PyEnvBatch>()?;
    m.add_class::<rt::PyPacer>()?;
    m.add_function(wrap_pyfunction!(vecenv::_restore_env_batch, m)?)?;
    m.add_function(wrap_pyfunction!(sim::simd_paths, m)?)?;
    m.add("RUN_ARGUMENTS", run_args::table(m.py())?)?;
    m.add_class::<chambers::PyChambers>()?;
    m.add_function(wrap_pyfunction!(fit::_replay, m)?)?;
    m.add("DEFAULT_K", control::DEFAULT_K)?;
    m.add("DEFAULT_PHI", control::DEFAULT_PHI)?;
    m.add("MAX_STEPS", pneuctl_core::plant::MAX_STEPS)?;
    m.add("MAX_RUNS", pneuctl_core::batch::MAX_RUNS)?;
    m.add("MAX_SUBSTEPS", pneuctl_core::sim::MAX_SUBSTEPS)?;
    m.add("MAX_RECORDED", pneuctl_core::sim::MAX_RECORDED)?;
    m.add("MAX_THREADS", pneuctl_core::sim::MAX_THREADS)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
