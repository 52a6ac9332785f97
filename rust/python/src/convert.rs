//! Argument extraction with the project's own errors: every number, flag,
//! count, seed, array and state a Python caller passes comes in here.
//!
//! Arrays have one intake path, [`real_array`]: lists, tuples, ints,
//! float32, strided, Fortran-ordered and misaligned buffers (as dask hands
//! them over) are all converted, once, to an aligned C-contiguous float64
//! array; complex, boolean, text and object data are refused.

use std::sync::{Mutex, MutexGuard, TryLockError};

use numpy::{PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pneuctl_core::State;
use pyo3::exceptions::{PyMemoryError, PyOverflowError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyBool, PyByteArray, PyBytes, PyComplex, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};

use crate::errors::{in_use, input_error, type_error};

/// A real number named `name` (a field of a tuple, a keyword of a dict):
/// [`arg_real`], with `name` in the message.
pub fn real(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<f64> {
    to_real(obj, Some(name))
}

/// `#[pyo3(from_py_with = arg_real)]`: a real-number argument (float, int,
/// numpy scalar or 0-d array, anything with `__float__`; not a bool, not a
/// complex number) or the project's `PneuctlTypeError`. PyO3 names the
/// argument: it adds the note "while processing '<argument>'", which
/// `PneuctlError` folds into its message (`errors::ADD_NOTE`).
#[inline]
pub fn arg_real(obj: &Bound<'_, PyAny>) -> PyResult<f64> {
    to_real(obj, None)
}

#[inline]
fn to_real(obj: &Bound<'_, PyAny>, name: Option<&str>) -> PyResult<f64> {
    const WHAT: &str = "a real number (float or int)";
    if let Ok(f) = obj.cast_exact::<PyFloat>() {
        return Ok(f.value());
    }
    if obj.is_instance_of::<PyBool>() {
        return Err(not_a(obj, PyTypeError::new_err("bool"), WHAT, name));
    }
    if obj.is_instance_of::<PyComplex>() || is_complex_numpy(obj) {
        return Err(not_a(obj, PyTypeError::new_err("complex"), WHAT, name));
    }
    // PyFloat_AsDouble (ints, `__float__`), as PyO3 does for an f64 argument.
    obj.extract::<f64>().map_err(|e| not_a(obj, e, WHAT, name))
}

/// A numpy complex scalar or array (which `__float__` would silently
/// truncate to its real part).
fn is_complex_numpy(obj: &Bound<'_, PyAny>) -> bool {
    if obj.is_instance_of::<PyInt>() {
        return false;
    }
    obj.getattr("dtype").and_then(|d| d.getattr("kind")).and_then(|k| k.extract::<String>()).is_ok_and(|k| k == "c")
}

/// The error of an argument (`name`, when PyO3 does not name it) that did
/// not convert to `what`: a `TypeError` becomes `PneuctlTypeError`, an
/// `OverflowError` (an int too large) `InputError`; anything else (raised
/// by the object's own `__float__` or `__index__`, or an interrupt) goes on
/// unchanged.
fn not_a(obj: &Bound<'_, PyAny>, e: PyErr, what: &str, name: Option<&str>) -> PyErr {
    let py = obj.py();
    let label = name.map_or_else(String::new, |n| format!("argument '{n}': "));
    if e.is_instance_of::<PyTypeError>(py) {
        type_error(format!("{label}expected {what}, got {}", type_name(obj)))
    } else if e.is_instance_of::<PyOverflowError>(py) {
        input_error(format!("{label}expected {what} in range, got {}", short_repr(obj)))
    } else {
        e
    }
}

/// `#[pyo3(from_py_with = arg_opt_real)]`: [`arg_real`] or None.
pub fn arg_opt_real(obj: &Bound<'_, PyAny>) -> PyResult<Option<f64>> {
    if obj.is_none() {
        Ok(None)
    } else {
        arg_real(obj).map(Some)
    }
}

/// `#[pyo3(from_py_with = arg_reals)]`: a sequence or 1-D array of real
/// numbers (through [`real_array`]), or the project's error.
pub fn arg_reals(obj: &Bound<'_, PyAny>) -> PyResult<Vec<f64>> {
    real_vec(obj, None)
}

/// `#[pyo3(from_py_with = arg_int)]`: an integer argument (int, numpy
/// integer, anything with `__index__`; not a float, not a bool) or
/// `PneuctlTypeError`; one beyond i64 is an `InputError`.
pub fn arg_int(obj: &Bound<'_, PyAny>) -> PyResult<i64> {
    to_int(obj, None)
}

fn to_int(obj: &Bound<'_, PyAny>, name: Option<&str>) -> PyResult<i64> {
    const WHAT: &str = "an integer";
    if obj.is_instance_of::<PyBool>() {
        return Err(not_a(obj, PyTypeError::new_err("bool"), WHAT, name));
    }
    obj.extract::<i64>().map_err(|e| not_a(obj, e, WHAT, name))
}

/// `#[pyo3(from_py_with = arg_opt_int)]`: [`arg_int`] or None.
pub fn arg_opt_int(obj: &Bound<'_, PyAny>) -> PyResult<Option<i64>> {
    if obj.is_none() {
        Ok(None)
    } else {
        arg_int(obj).map(Some)
    }
}

/// `#[pyo3(from_py_with = arg_seed)]`: a noise seed, an integer within
/// [0, 2^64 - 1] (not a float, not a bool).
pub fn arg_seed(obj: &Bound<'_, PyAny>) -> PyResult<u64> {
    seed(obj, None)
}

/// A seed named `name` (see [`arg_seed`]).
pub fn seed(obj: &Bound<'_, PyAny>, name: Option<&str>) -> PyResult<u64> {
    const WHAT: &str = "an integer seed within [0, 2**64 - 1]";
    if obj.is_instance_of::<PyBool>() {
        return Err(not_a(obj, PyTypeError::new_err("bool"), WHAT, name));
    }
    let label = name.map_or_else(String::new, |n| format!("argument '{n}': "));
    match obj.extract::<u64>() {
        Ok(s) => Ok(s),
        Err(e) if e.is_instance_of::<PyOverflowError>(obj.py()) => {
            Err(input_error(format!("{label}expected {WHAT}, got {}", short_repr(obj))))
        }
        Err(e) => Err(not_a(obj, e, WHAT, name)),
    }
}

/// `#[pyo3(from_py_with = arg_bool)]`: True or False (a Python or numpy
/// bool), or `PneuctlTypeError`.
pub fn arg_bool(obj: &Bound<'_, PyAny>) -> PyResult<bool> {
    if let Ok(b) = obj.cast::<PyBool>() {
        return Ok(b.is_true());
    }
    if type_name(obj) == "bool" || type_name(obj) == "bool_" {
        return obj.is_truthy();
    }
    Err(type_error(format!("expected True or False, got {}", type_name(obj))))
}

/// `#[pyo3(from_py_with = arg_class::<T>)]`: an instance of the pneuctl class
/// `T`, or `PneuctlTypeError`.
pub fn arg_class<'py, T: pyo3::PyClass>(obj: &Bound<'py, PyAny>) -> PyResult<Bound<'py, T>> {
    obj.cast::<T>().cloned().map_err(|_| type_error(format!("expected {}, got {}", T::NAME, type_name(obj))))
}

/// `#[pyo3(from_py_with = arg_opt_class::<T>)]`: an instance of `T`, None,
/// or `PneuctlTypeError`.
pub fn arg_opt_class<'py, T: pyo3::PyClass>(obj: &Bound<'py, PyAny>) -> PyResult<Option<Bound<'py, T>>> {
    if obj.is_none() {
        return Ok(None);
    }
    arg_class::<T>(obj).map(Some)
}

/// `#[pyo3(from_py_with = arg_opt_wall)]`: a wall `(x_wall, k_env, b_env)`
/// or a moving one `(x_wall, k_env, b_env, amplitude, freq)`, or None.
pub fn arg_opt_wall(obj: &Bound<'_, PyAny>) -> PyResult<Option<pneuctl_core::Wall>> {
    if obj.is_none() {
        return Ok(None);
    }
    // PyO3 names the argument (it may be "wall" or a setter's value).
    let v = real_vec(obj, None)?;
    wall_from(&v, "wall").map(Some)
}

/// A wall as Python gets it back: (x_wall, k_env, b_env), or with
/// (amplitude, freq) when it moves; None for no wall.
pub fn wall_tuple<'py>(py: Python<'py>, wall: Option<pneuctl_core::Wall>) -> PyResult<Option<Bound<'py, PyTuple>>> {
    wall.map(|w| {
        if w.amplitude == 0.0 {
            PyTuple::new(py, [w.x_w, w.k_env, w.b_env])
        } else {
            PyTuple::new(py, [w.x_w, w.k_env, w.b_env, w.amplitude, w.freq])
        }
    })
    .transpose()
}

/// A wall from 3 or 5 numbers (see [`arg_opt_wall`]).
pub fn wall_from(v: &[f64], name: &str) -> PyResult<pneuctl_core::Wall> {
    use crate::errors::IntoPyResult;
    match *v {
        [x, k, b] => pneuctl_core::Wall::new(x, k, b).py(),
        [x, k, b, a, f] => pneuctl_core::Wall::new(x, k, b).and_then(|w| w.moving(a, f)).py(),
        _ => Err(input_error(format!(
            "argument '{name}': expected (x_wall m, k_env N/m, b_env N s/m) or (x_wall, k_env, b_env, amplitude m, \
             freq Hz), got {} numbers",
            v.len()
        ))),
    }
}

/// `#[pyo3(from_py_with = arg_opt_dict)]`: a dict, None, or `PneuctlTypeError`.
pub fn arg_opt_dict<'py>(obj: &Bound<'py, PyAny>) -> PyResult<Option<Bound<'py, PyDict>>> {
    if obj.is_none() {
        return Ok(None);
    }
    obj.cast::<PyDict>()
        .map(|d| Some(d.clone()))
        .map_err(|_| type_error(format!("expected a dict of parameter name -> values, got {}", type_name(obj))))
}

/// `#[pyo3(from_py_with = arg_str)]`: a string, or `PneuctlTypeError`.
pub fn arg_str(obj: &Bound<'_, PyAny>) -> PyResult<String> {
    obj.cast::<PyString>()
        .map_err(|_| type_error(format!("expected a string, got {}", type_name(obj))))?
        .to_str()
        .map(str::to_owned)
}

/// The Python type name of `obj`, for messages.
pub fn type_name(obj: &Bound<'_, PyAny>) -> String {
    obj.get_type().name().map_or_else(|_| "?".to_string(), |n| n.to_string())
}

/// A short `repr` of `obj` for messages (at most 40 characters).
fn short_repr(obj: &Bound<'_, PyAny>) -> String {
    let r = obj.repr().map_or_else(|_| type_name(obj), |r| r.to_string());
    if r.chars().count() > 40 {
        format!("{}...", r.chars().take(37).collect::<String>())
    } else {
        r
    }
}

static REQUIRE: PyOnceLock<Py<PyAny>> = PyOnceLock::new();
static ASARRAY: PyOnceLock<Py<PyAny>> = PyOnceLock::new();

fn numpy_fn<'py>(py: Python<'py>, cell: &PyOnceLock<Py<PyAny>>, name: &str) -> PyResult<Bound<'py, PyAny>> {
    Ok(cell.get_or_try_init(py, || py.import("numpy")?.getattr(name).map(Bound::unbind))?.bind(py).clone())
}

/// Most numbers one array argument may hold (800 MB as float64): past
/// that, an argument is refused before anything is copied or allocated
/// for it. Arguments with a tighter bound of their own (per-run arguments,
/// a reference's times) state it where they are read.
pub const MAX_INTAKE: usize = 100_000_000;

/// The number of items `obj` would hand over, checked against `max` before
/// anything is copied: an array's size (its shape's product: a broadcast,
/// zero-stride view of a huge shape is refused, not expanded), a list's or
/// tuple's true length, and for any other object its `__len__`, if it has
/// one. `__len__` is never trusted to size an allocation: it only decides
/// an early refusal (a lying one that is too large), and the items are
/// counted as they come.
pub fn check_len(obj: &Bound<'_, PyAny>, name: Option<&str>, max: usize) -> PyResult<()> {
    let label = name.map_or_else(String::new, |n| format!("argument '{n}': "));
    let n = if let Ok(a) = obj.cast::<numpy::PyUntypedArray>() {
        Some(a.shape().iter().try_fold(1usize, |acc, &d| acc.checked_mul(d)).unwrap_or(usize::MAX))
    } else if let Ok(l) = obj.cast::<PyList>() {
        Some(l.len())
    } else if let Ok(t) = obj.cast::<PyTuple>() {
        Some(t.len())
    } else if obj.hasattr("__len__").unwrap_or(false) {
        match obj.len() {
            Ok(n) => Some(n),
            // A length beyond isize raises OverflowError in Python: also too many.
            Err(e) if e.is_instance_of::<PyOverflowError>(obj.py()) => Some(usize::MAX),
            // What the object's own __len__ raised goes on unchanged.
            Err(e) => return Err(e),
        }
    } else {
        None
    };
    match n {
        Some(n) if n > max => Err(input_error(format!(
            "{label}expected at most {} numbers, got {} (an object of length {})",
            pneuctl_core::error::fmt_g(max as f64),
            type_name(obj),
            if n == usize::MAX { "past 2**63".to_string() } else { n.to_string() }
        ))),
        _ => Ok(()),
    }
}

/// A vector of `n` items made fallibly: a `MemoryError` (naming the
/// argument) when the allocation fails, never an abort.
pub fn try_vec<T>(n: usize, name: Option<&str>) -> PyResult<Vec<T>> {
    let mut v = Vec::new();
    v.try_reserve_exact(n).map_err(|_| {
        let label = name.map_or_else(String::new, |n| format!("argument '{n}': "));
        PyMemoryError::new_err(format!("{label}cannot allocate {n} items"))
    })?;
    Ok(v)
}

/// The items of a list or tuple (their true number, not `__len__`),
/// at most `max` of them, or None for any other object.
pub fn list_items<'py>(
    obj: &Bound<'py, PyAny>,
    name: Option<&str>,
    max: usize,
) -> PyResult<Option<Vec<Bound<'py, PyAny>>>> {
    if !(obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>()) {
        return Ok(None);
    }
    check_len(obj, name, max)?;
    let mut out = try_vec(obj.len()?, name)?;
    // Iterate by the list's own iterator (its length hint is the true size);
    // a list that grows while it is read stops at `max`.
    for item in obj.try_iter()? {
        if out.len() == max {
            check_len(obj, name, max)?;
            break;
        }
        out.push(item?);
    }
    Ok(Some(out))
}

/// The one intake of array arguments: `obj` (a numpy array of any real
/// dtype, layout and alignment, a list or tuple of numbers, nested for 2-D,
/// or a number) as an aligned, C-contiguous float64 array. An aligned
/// C-contiguous float64 array is taken as it is (no copy). Complex, bool,
/// text or object data, and ragged lists, raise `PneuctlTypeError` naming
/// the argument; more than [`MAX_INTAKE`] numbers an `InputError`.
pub fn real_array<'py>(obj: &Bound<'py, PyAny>, name: Option<&str>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    real_array_max(obj, name, MAX_INTAKE)
}

/// [`real_array`] with at most `max` numbers, refused before any copy.
pub fn real_array_max<'py>(
    obj: &Bound<'py, PyAny>,
    name: Option<&str>,
    max: usize,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let py = obj.py();
    let label = name.map_or_else(String::new, |n| format!("argument '{n}': "));
    // Only a base-class ndarray is taken as it is: a subclass (np.matrix,
    // a masked array) goes through np.asarray, which hands over its data
    // as a plain array.
    if let Ok(a) = obj.cast::<PyArrayDyn<f64>>() {
        if a.is_c_contiguous() && a.is_aligned() && obj.is_exact_instance_of::<numpy::PyUntypedArray>() {
            check_len(obj, name, max)?;
            return Ok(a.clone());
        }
    }
    if obj.is_instance_of::<PyString>() || obj.is_instance_of::<PyBytes>() || obj.is_instance_of::<PyByteArray>() {
        return Err(type_error(format!(
            "{label}expected real numbers (an array or a sequence), got {}",
            type_name(obj)
        )));
    }
    check_len(obj, name, max)?;
    let arr = numpy_fn(py, &ASARRAY, "asarray")?.call1((obj,)).map_err(|e| {
        if e.is_instance_of::<PyValueError>(py) || e.is_instance_of::<PyTypeError>(py) {
            type_error(format!("{label}expected real numbers (an array or a sequence), got {}", type_name(obj)))
        } else {
            e
        }
    })?;
    // What numpy made of it (nested sequences, a lying __len__ it read past).
    check_len(&arr, name, max)?;
    let kind: String = arr.getattr("dtype")?.getattr("kind")?.extract()?;
    if !matches!(kind.as_str(), "f" | "i" | "u") {
        let what = match kind.as_str() {
            "c" => "complex numbers".to_string(),
            "b" => "booleans".to_string(),
            _ => format!("{} data", arr.getattr("dtype")?.str()?),
        };
        return Err(type_error(format!("{label}expected real numbers (an array or a sequence), got {what}")));
    }
    let req = numpy_fn(py, &REQUIRE, "require")?;
    let out = req.call1((arr, "float64", "CA"))?;
    Ok(out.cast_into::<PyArrayDyn<f64>>()?)
}

/// [`real_array`] as a 1-D vector: a single number is a
/// `PneuctlTypeError`, other shapes an `InputError`.
pub fn real_vec(obj: &Bound<'_, PyAny>, name: Option<&str>) -> PyResult<Vec<f64>> {
    real_vec_max(obj, name, MAX_INTAKE)
}

/// [`real_vec`] with at most `max` numbers, refused before any copy; the
/// vector is allocated fallibly (a `MemoryError`, never an abort).
pub fn real_vec_max(obj: &Bound<'_, PyAny>, name: Option<&str>, max: usize) -> PyResult<Vec<f64>> {
    let a = real_array_max(obj, name, max)?;
    if a.ndim() != 1 {
        let label = name.map_or_else(String::new, |n| format!("argument '{n}': "));
        if a.ndim() == 0 {
            return Err(type_error(format!("{label}expected a sequence of real numbers, got a single number")));
        }
        return Err(input_error(format!("{label}expected a 1-D sequence of real numbers, got shape {:?}", a.shape())));
    }
    let flat = a.readonly();
    let flat = flat.as_slice()?;
    let mut v = try_vec(flat.len(), name)?;
    v.extend_from_slice(flat);
    Ok(v)
}

/// [`real_array`] as rows of `M` numbers: an (N, M) array, 0 <= N <=
/// `max_rows`. Other shapes are an `InputError` naming the argument.
pub fn real_rows<const M: usize>(obj: &Bound<'_, PyAny>, name: &str, max_rows: usize) -> PyResult<Vec<[f64; M]>> {
    let a = real_array_max(obj, Some(name), max_rows.saturating_mul(M))?;
    if a.ndim() == 0 {
        return Err(type_error(format!("argument '{name}': expected an (N, {M}) array, got a single number")));
    }
    if a.ndim() != 2 || a.shape()[1] != M {
        return Err(input_error(format!("argument '{name}': expected shape (N, {M}), got {:?}", a.shape())));
    }
    let flat = a.readonly();
    let flat = flat.as_slice()?;
    let mut rows = try_vec(flat.len() / M, Some(name))?;
    rows.extend(flat.chunks_exact(M).map(|c| core::array::from_fn(|j| c[j])));
    Ok(rows)
}

/// `True`/`False` flags from a 1-D bool array, a list or a tuple of bools
/// (never sized from `__len__`), exactly `n` of them.
pub fn bools(obj: &Bound<'_, PyAny>, name: &str, n: usize) -> PyResult<Vec<bool>> {
    let wrong = || type_error(format!("argument '{name}': expected a bool array or list, got {}", type_name(obj)));
    check_len(obj, Some(name), n)?;
    let flags: Vec<bool> = if let Ok(arr) = obj.cast::<numpy::PyArrayDyn<bool>>() {
        if arr.ndim() != 1 {
            return Err(input_error(format!("argument '{name}': expected a 1-D array, got shape {:?}", arr.shape())));
        }
        arr.to_vec().map_err(|_| wrong())?
    } else if let Some(items) = list_items(obj, Some(name), n)? {
        let mut v = try_vec(items.len(), Some(name))?;
        for (i, item) in items.iter().enumerate() {
            if !(item.is_instance_of::<PyBool>() || type_name(item) == "bool" || type_name(item) == "bool_") {
                return Err(type_error(format!(
                    "argument '{name}'[{i}]: expected True or False, got {}",
                    type_name(item)
                )));
            }
            v.push(item.is_truthy()?);
        }
        v
    } else {
        return Err(wrong());
    };
    if flags.len() != n {
        return Err(input_error(format!("argument '{name}': expected {n} entries, got {}", flags.len())));
    }
    Ok(flags)
}

/// A state `(x, v, p_a, p_b)` from a tuple (fast path), a sequence or a
/// 1-D array of 4 numbers.
pub fn state(obj: &Bound<'_, PyAny>) -> PyResult<State> {
    if let Ok(t) = obj.cast::<PyTuple>() {
        if t.len() == 4 {
            // Borrowed items: the tuple holds them for the call (no reference count traffic).
            return Ok(State::new(
                real(&*t.get_borrowed_item(0)?, "state.x")?,
                real(&*t.get_borrowed_item(1)?, "state.v")?,
                real(&*t.get_borrowed_item(2)?, "state.p_a")?,
                real(&*t.get_borrowed_item(3)?, "state.p_b")?,
            ));
        }
    }
    let v = real_vec(obj, Some("state"))?;
    match v.as_slice() {
        [x, vel, p_a, p_b] => Ok(State::new(*x, *vel, *p_a, *p_b)),
        _ => Err(input_error(format!(
            "argument 'state': expected 4 numbers (x m, v m/s, p_a Pa, p_b Pa), got {}",
            v.len()
        ))),
    }
}

/// A pair of real numbers named `name`.
pub fn pair(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<[f64; 2]> {
    let v = real_vec(obj, Some(name))?;
    match v.as_slice() {
        [a, b] => Ok([*a, *b]),
        _ => Err(input_error(format!("argument '{name}': expected 2 numbers, got {}", v.len()))),
    }
}

/// The state as a Python tuple.
pub fn state_tuple(s: &State) -> (f64, f64, f64, f64) {
    (s.x, s.v, s.p_a, s.p_b)
}

/// A count >= 1 named `name` (Python ints may be negative; the core's are not).
pub fn count(n: i64, name: &str) -> PyResult<usize> {
    usize::try_from(n)
        .ok()
        .filter(|&k| k >= 1)
        .ok_or_else(|| crate::errors::input_error(format!("argument {name} = {n} is invalid: must be an integer >= 1")))
}

/// Lock `m` without waiting: a lock held elsewhere (another thread, or a
/// callback that re-entered the library) is an `InUseError` naming `what`,
/// never a deadlock or a panic. A poisoned lock (impossible: nothing
/// panics while holding one) is taken as it is.
pub fn lock<'a, T>(m: &'a Mutex<T>, what: &str) -> PyResult<MutexGuard<'a, T>> {
    match m.try_lock() {
        Ok(g) => Ok(g),
        Err(TryLockError::WouldBlock) => Err(in_use(what)),
        Err(TryLockError::Poisoned(p)) => Ok(p.into_inner()),
    }
}
