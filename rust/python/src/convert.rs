//! Argument extraction with the project's own errors.

use pneuctl_core::State;
use pyo3::exceptions::{PyOverflowError, PyTypeError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyByteArray, PyBytes, PyDict, PyFloat, PyString, PyTuple};

use crate::errors::{input_error, type_error};

/// A real number named `name` (a field of a tuple, a keyword of a dict):
/// [`arg_real`], with `name` in the message.
pub fn real(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<f64> {
    to_real(obj, Some(name))
}

/// `#[pyo3(from_py_with = arg_real)]`: a real-number argument (float, int,
/// numpy scalar, anything with `__float__`; not a bool) or the project's
/// `PneuctlTypeError`. PyO3 names the argument: it adds the note
/// "while processing '<argument>'", which `PneuctlError` folds into its
/// message (`errors::ADD_NOTE`).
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
    // PyFloat_AsDouble (ints, `__float__`), as PyO3 does for an f64 argument.
    obj.extract::<f64>().map_err(|e| not_a(obj, e, WHAT, name))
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
        input_error(format!("{label}expected {what} in range, got {} ({})", type_name(obj), e.value(py)))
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
/// numbers, or `PneuctlTypeError`.
pub fn arg_reals(obj: &Bound<'_, PyAny>) -> PyResult<Vec<f64>> {
    const WHAT: &str = "a sequence of real numbers";
    if obj.is_instance_of::<PyString>() || obj.is_instance_of::<PyBytes>() || obj.is_instance_of::<PyByteArray>() {
        return Err(not_a(obj, PyTypeError::new_err("text"), WHAT, None));
    }
    obj.extract::<Vec<f64>>().map_err(|e| not_a(obj, e, WHAT, None))
}

/// `#[pyo3(from_py_with = arg_int)]`: an integer argument (int, numpy
/// integer, anything with `__index__`; not a float) or `PneuctlTypeError`.
pub fn arg_int(obj: &Bound<'_, PyAny>) -> PyResult<i64> {
    const WHAT: &str = "an integer";
    if obj.is_instance_of::<PyBool>() {
        return Err(not_a(obj, PyTypeError::new_err("bool"), WHAT, None));
    }
    obj.extract::<i64>().map_err(|e| not_a(obj, e, WHAT, None))
}

/// `#[pyo3(from_py_with = arg_opt_int)]`: [`arg_int`] or None.
pub fn arg_opt_int(obj: &Bound<'_, PyAny>) -> PyResult<Option<i64>> {
    if obj.is_none() {
        Ok(None)
    } else {
        arg_int(obj).map(Some)
    }
}

/// `#[pyo3(from_py_with = arg_class::<T>)]`: an instance of the pneuctl class
/// `T`, or `PneuctlTypeError`.
pub fn arg_class<'py, T: pyo3::PyClass>(obj: &Bound<'py, PyAny>) -> PyResult<Bound<'py, T>> {
    obj.cast::<T>().cloned().map_err(|_| type_error(format!("expected {}, got {}", T::NAME, type_name(obj))))
}

/// `#[pyo3(from_py_with = arg_opt_class::<T>)]`: an instance of `T`, None,
/// or `PneuctlTypeError`.
pub fn arg_opt_class<'py, T: pyo3::PyClass>(obj: &Bound<'py, PyAny>) -> PyResult<Option<PyRef<'py, T>>> {
    if obj.is_none() {
        return Ok(None);
    }
    let b = arg_class::<T>(obj)?;
    b.try_borrow().map(Some).map_err(|e| type_error(format!("{} is in use elsewhere: {e}", T::NAME)))
}

/// `#[pyo3(from_py_with = arg_opt_triple)]`: three real numbers (a tuple,
/// list or length-3 array), None, or `PneuctlTypeError`.
pub fn arg_opt_triple(obj: &Bound<'_, PyAny>) -> PyResult<Option<(f64, f64, f64)>> {
    if obj.is_none() {
        return Ok(None);
    }
    let v = arg_reals(obj)
        .map_err(|_| type_error(format!("expected three real numbers (a tuple), got {}", type_name(obj))))?;
    match v[..] {
        [a, b, c] => Ok(Some((a, b, c))),
        _ => Err(type_error(format!("expected three real numbers (a tuple), got {} of them", v.len()))),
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

/// A state `(x, v, p_a, p_b)` from a tuple (fast path), sequence or 1-D array.
pub fn state(obj: &Bound<'_, PyAny>) -> PyResult<State> {
    if let Ok(t) = obj.cast::<PyTuple>() {
        if t.len() == 4 {
            return Ok(State::new(
                real(&t.get_item(0)?, "state.x")?,
                real(&t.get_item(1)?, "state.v")?,
                real(&t.get_item(2)?, "state.p_a")?,
                real(&t.get_item(3)?, "state.p_b")?,
            ));
        }
    }
    let v: Vec<f64> = obj
        .extract()
        .map_err(|_| type_error("state must be a sequence of 4 real numbers (x m, v m/s, p_a Pa, p_b Pa)"))?;
    match v.as_slice() {
        [x, vel, p_a, p_b] => Ok(State::new(*x, *vel, *p_a, *p_b)),
        _ => Err(type_error(format!("state must have 4 entries (x, v, p_a, p_b), got {}", v.len()))),
    }
}

/// A pair of real numbers named `name`.
pub fn pair(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<[f64; 2]> {
    let v: Vec<f64> = obj.extract().map_err(|_| type_error(format!("{name} must be a pair of real numbers")))?;
    match v.as_slice() {
        [a, b] => Ok([*a, *b]),
        _ => Err(type_error(format!("{name} must have 2 entries, got {}", v.len()))),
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
