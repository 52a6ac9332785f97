//! Argument extraction with the project's own errors.

use pneuctl_core::State;
use pyo3::prelude::*;
use pyo3::types::{PyFloat, PyTuple};

use crate::errors::type_error;

/// A real number named `name`, or a `PneuctlTypeError` saying what it got.
pub fn real(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<f64> {
    if let Ok(f) = obj.cast::<PyFloat>() {
        return Ok(f.value());
    }
    obj.extract::<f64>().map_err(|_| {
        let ty = obj.get_type().name().map_or_else(|_| "?".to_string(), |n| n.to_string());
        type_error(format!("{name} must be a real number, got {ty}"))
    })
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
