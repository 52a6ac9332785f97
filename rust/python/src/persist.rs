//! `copy.copy`, `copy.deepcopy` and pickle for every class (`EnvBatch`
//! included), from one place: each class says how it turns into its core
//! value and back ([`Persist`]), [`persist_methods!`] gives it `__reduce__`,
//! `__copy__` and `__deepcopy__`, and [`_restore`] rebuilds any of them from
//! one registry ([`REGISTRY`]). A pickle is `_restore(name, bytes)` with the bytes of
//! `pneuctl_core::snapshot` (magic, format version, type name, value), so a
//! restored object continues bitwise like the original and a foreign,
//! newer or corrupted pickle raises `InputError`, never a crash.

use pneuctl_core::snapshot::{self, Snapshot};
use pyo3::prelude::*;
use pyo3::types::PyBytes;
use pyo3::PyClass;

use crate::errors::{input_error, type_error, IntoPyResult};

/// A class that can be copied and pickled whole.
pub trait Persist: PyClass + Sized {
    /// The core value that holds the object's whole state.
    type Core: Snapshot;
    /// The whole state (taken under the object's lock, if it has one).
    fn to_core(&self) -> PyResult<Self::Core>;
    /// A new object from a state.
    fn from_core(py: Python<'_>, core: Self::Core) -> PyResult<Self>;
}

/// `__reduce__`: `(_restore, (name, bytes))`.
pub fn reduce<'py, T>(slf: &Bound<'py, T>) -> PyResult<(Bound<'py, PyAny>, (&'static str, Bound<'py, PyBytes>))>
where
    T: Persist + PyClass<Frozen = pyo3::pyclass::boolean_struct::True> + Sync,
{
    let py = slf.py();
    let bytes = snapshot::save(&slf.get().to_core()?).py()?;
    let restore = py.import("pneuctl._core")?.getattr("_restore")?;
    Ok((restore, (T::Core::NAME, PyBytes::new(py, &bytes))))
}

/// `__copy__` / `__deepcopy__`: a new object with the same whole state
/// (sampled references share their immutable samples).
pub fn copy<T>(slf: &Bound<'_, T>) -> PyResult<T>
where
    T: Persist + PyClass<Frozen = pyo3::pyclass::boolean_struct::True> + Sync,
{
    T::from_core(slf.py(), slf.get().to_core()?)
}

/// Give a frozen `Persist` class its `__reduce__`, `__copy__` and `__deepcopy__`.
macro_rules! persist_methods {
    ($t:ty) => {
        #[pymethods]
        impl $t {
            /// Pickle support: the object's whole state, versioned.
            fn __reduce__<'py>(
                slf: &Bound<'py, Self>,
            ) -> PyResult<(Bound<'py, PyAny>, (&'static str, Bound<'py, pyo3::types::PyBytes>))> {
                crate::persist::reduce(slf)
            }

            /// A copy with the same whole state.
            fn __copy__(slf: &Bound<'_, Self>) -> PyResult<Self> {
                crate::persist::copy(slf)
            }

            /// A copy with the same whole state (nothing mutable is shared).
            fn __deepcopy__(slf: &Bound<'_, Self>, _memo: &Bound<'_, PyAny>) -> PyResult<Self> {
                crate::persist::copy(slf)
            }
        }
    };
}
pub(crate) use persist_methods;

/// `Persist` and the copy/pickle methods for a frozen class whose whole
/// state is `inner: Mutex<$core>`, with `$getter()` locking it (an
/// `InUseError` when another call holds it).
macro_rules! persist_locked {
    ($t:ty, $core:ty, $name:literal, $getter:ident) => {
        impl $t {
            /// The object's state, locked (an `InUseError` if another call holds it).
            pub fn $getter(&self) -> PyResult<std::sync::MutexGuard<'_, $core>> {
                crate::convert::lock(&self.inner, $name)
            }
        }

        impl crate::persist::Persist for $t {
            type Core = $core;
            fn to_core(&self) -> PyResult<$core> {
                Ok(self.$getter()?.clone())
            }
            fn from_core(_py: Python<'_>, core: $core) -> PyResult<Self> {
                Ok(Self { inner: std::sync::Mutex::new(core) })
            }
        }

        crate::persist::persist_methods!($t);
    };
}
pub(crate) use persist_locked;

/// `Persist` and the copy/pickle methods for a frozen, immutable class whose
/// whole state is `inner: $core`.
macro_rules! persist_cloned {
    ($t:ty, $core:ty) => {
        impl crate::persist::Persist for $t {
            type Core = $core;
            fn to_core(&self) -> PyResult<$core> {
                Ok(self.inner.clone())
            }
            fn from_core(_py: Python<'_>, core: $core) -> PyResult<Self> {
                Ok(Self { inner: core })
            }
        }

        crate::persist::persist_methods!($t);
    };
}
pub(crate) use persist_cloned;

/// A registry entry: the class's snapshot name and its rebuilder.
type Entry = (&'static str, fn(Python<'_>, &[u8]) -> PyResult<Py<PyAny>>);

fn entry<T>() -> Entry
where
    T: Persist + Into<PyClassInitializer<T>>,
{
    (<T::Core as Snapshot>::NAME, restore_as::<T>)
}

fn restore_as<T>(py: Python<'_>, bytes: &[u8]) -> PyResult<Py<PyAny>>
where
    T: Persist + Into<PyClassInitializer<T>>,
{
    let core = snapshot::load::<T::Core>(bytes).py()?;
    Ok(Py::new(py, T::from_core(py, core)?)?.into_any())
}

/// Every class that pickles: the one list `_restore` reads (a class added
/// to the module and given [`persist_methods!`] is added here).
const REGISTRY: [fn() -> Entry; 13] = [
    entry::<crate::params::PyParams>,
    entry::<crate::plant::PyPlant>,
    entry::<crate::control::PySmc>,
    entry::<crate::control::PyPosition>,
    entry::<crate::control::PyReference>,
    entry::<crate::contact::PyFourWay>,
    entry::<crate::contact::PyContactLaw>,
    entry::<crate::contact::PyImpedanceLaw>,
    entry::<crate::sensors::PySensors>,
    entry::<crate::fidelity::PyFidelity>,
    entry::<crate::fidelity::PyFidelityPlant>,
    entry::<crate::vecenv::PyEnvBatch>,
    entry::<crate::chambers::PyChambers>,
];

/// Rebuild a pickled pneuctl object (what `__reduce__` names); raises InputError for a foreign, newer or
/// corrupted pickle.
#[pyfunction]
pub fn _restore(py: Python<'_>, name: &str, data: &Bound<'_, PyAny>) -> PyResult<Py<PyAny>> {
    restore(py, name, data)
}

/// [`_restore`]: the object named `name` from the pickle's bytes `data`.
pub fn restore(py: Python<'_>, name: &str, data: &Bound<'_, PyAny>) -> PyResult<Py<PyAny>> {
    let bytes = data.cast::<PyBytes>().map_err(|_| type_error("a pneuctl pickle holds bytes"))?.as_bytes();
    match REGISTRY.iter().map(|e| e()).find(|(n, _)| *n == name) {
        Some((_, restore)) => restore(py, bytes),
        None => Err(input_error(format!("cannot restore {name:?}: not a pneuctl class this version knows"))),
    }
}
