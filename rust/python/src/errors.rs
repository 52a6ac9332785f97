//! The one conversion from `CoreError` to Python exceptions.
//!
//! The classes are made once, at import, with multiple inheritance so users
//! can catch either the project's base or the builtin:
//! `PneuctlError(Exception)`, `ParameterError(PneuctlError, ValueError)`,
//! `InputError(PneuctlError, ValueError)`,
//! `InfeasibleError(PneuctlError, ValueError)`,
//! `PneuctlTypeError(PneuctlError, TypeError)`,
//! `InUseError(PneuctlError, RuntimeError)`; and the warning category
//! `PneuctlWarning(UserWarning)` for likely unit slips.

use pneuctl_core::CoreError;
use pyo3::exceptions::{PyException, PyKeyboardInterrupt, PyRuntimeError, PyTypeError, PyUserWarning, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyTuple, PyType};

static BASE: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static PARAMETER: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static INPUT: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static INFEASIBLE: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static TYPE: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static IN_USE: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static WARNING: PyOnceLock<Py<PyType>> = PyOnceLock::new();

/// `PneuctlError.add_note` (inherited by every pneuctl error). When an
/// argument fails to convert, PyO3 adds the note "while processing
/// '<argument>'" to the error (for ours: raised by the `convert::arg_*`
/// converters); this folds it into the message, so `str(error)` names the
/// argument, as every other pneuctl error does.
const ADD_NOTE: &std::ffi::CStr = cr#"
_PREFIX = "while processing '"


def add_note(self, note, /):
    if (isinstance(note, str) and note.startswith(_PREFIX) and note.endswith("'")
            and len(self.args) == 1 and isinstance(self.args[0], str)):
        self.args = (f"argument '{note[len(_PREFIX):-1]}': {self.args[0]}",)
    else:
        BaseException.add_note(self, note)
"#;

fn make<'py>(py: Python<'py>, name: &str, bases: &Bound<'py, PyTuple>, doc: &str) -> PyResult<Bound<'py, PyType>> {
    let ns = PyDict::new(py);
    if name == "PneuctlError" {
        let code = PyModule::from_code(py, ADD_NOTE, c"pneuctl/_errors.py", c"pneuctl._errors")?;
        ns.set_item("add_note", code.getattr("add_note")?)?;
    }
    ns.set_item("__doc__", doc)?;
    ns.set_item("__module__", "pneuctl")?;
    let ty = py.get_type::<PyType>().call1((name, bases, ns))?;
    Ok(ty.cast_into::<PyType>()?)
}

/// Create the classes, remember them, and add them to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    let base = make(
        py,
        "PneuctlError",
        &PyTuple::new(py, [py.get_type::<PyException>()])?,
        "Base class of every error pneuctl raises.",
    )?;
    let value = py.get_type::<PyValueError>();
    let kinds = [
        (
            &PARAMETER,
            "ParameterError",
            value.clone(),
            "A physical parameter broke its bound (the message names it and the bound).",
        ),
        (
            &INPUT,
            "InputError",
            value.clone(),
            "A call argument (state, valve area, time step, gain, reference, ...) broke its bound.",
        ),
        (&INFEASIBLE, "InfeasibleError", value, "A demand no pair of chamber pressures in [p_atm, p_supply] can meet."),
        (&TYPE, "PneuctlTypeError", py.get_type::<PyTypeError>(), "An argument of the wrong type."),
        (
            &IN_USE,
            "InUseError",
            py.get_type::<PyRuntimeError>(),
            "The object is in use by another call (another thread, or a callback\n\
             re-entering it). pneuctl never waits for the other call (a lock\n\
             would deadlock a callback that re-enters): the call fails at once.\n\
             Retry when that call has returned, or give each thread its own\n\
             object (copy.copy makes one that continues bitwise alike).",
        ),
    ];
    for (cell, name, builtin, doc) in kinds {
        let bases = PyTuple::new(py, [base.clone(), builtin])?;
        let ty = make(py, name, &bases, doc)?;
        m.add(name, &ty)?;
        let _ = cell.set(py, ty.unbind());
    }
    m.add("PneuctlError", &base)?;
    let _ = BASE.set(py, base.unbind());
    let warning = make(
        py,
        "PneuctlWarning",
        &PyTuple::new(py, [py.get_type::<PyUserWarning>()])?,
        "A value pneuctl accepts but that most likely comes from a unit slip\n\
         (mm^2 given as m^2, kPa as Pa, a reference that leaves the stroke).\n\
         Filter it with the warnings module.",
    )?;
    m.add("PneuctlWarning", &warning)?;
    let _ = WARNING.set(py, warning.unbind());
    Ok(())
}

/// Emit a `PneuctlWarning` with `msg` (an error only if a filter turned warnings into errors).
pub fn warn(py: Python<'_>, msg: &str) -> PyResult<()> {
    let Some(cat) = WARNING.get(py) else { return Ok(()) };
    let text = std::ffi::CString::new(msg.replace('\0', " ")).unwrap_or_default();
    PyErr::warn(py, cat.bind(py), &text, 1)
}

/// An `InUseError` naming the object.
pub fn in_use(what: &str) -> PyErr {
    raise(
        &IN_USE,
        format!(
            "this {what} is in use by another call (another thread, or a callback re-entering it); pneuctl does not \
             wait for it: retry when that call has returned, or give each thread its own {what} (copy.copy)"
        ),
    )
}

/// A `PneuctlWarning` when a position (`what`, the reference or demand
/// that reaches `[lo, hi]` m) leaves the stroke `[-h, h]` m: most likely mm
/// given as m. `single`: one value (said as `what = lo m`), not a range.
pub fn warn_stroke(py: Python<'_>, what: &str, [lo, hi]: [f64; 2], h: f64, single: bool) -> PyResult<()> {
    use pneuctl_core::error::fmt_g;
    if lo < -h || hi > h {
        let span =
            if single { format!(" = {} m", fmt_g(lo)) } else { format!(" reaches [{}, {}] m", fmt_g(lo), fmt_g(hi)) };
        let msg = format!(
            "{what}{span}, outside the stroke [-{0}, {0}] m: the piston will run into an end stop (mm given as m?)",
            fmt_g(h)
        );
        return warn(py, &msg);
    }
    Ok(())
}

fn raise(cell: &PyOnceLock<Py<PyType>>, msg: String) -> PyErr {
    Python::attach(|py| match cell.get(py) {
        Some(ty) => PyErr::from_type(ty.bind(py).clone(), msg),
        None => PyValueError::new_err(msg),
    })
}

/// A `TypeError` subclass of `PneuctlError`.
pub fn type_error(msg: impl Into<String>) -> PyErr {
    raise(&TYPE, msg.into())
}

/// An `InputError` (a `ValueError` subclass of `PneuctlError`).
pub fn input_error(msg: impl Into<String>) -> PyErr {
    raise(&INPUT, msg.into())
}

/// Convert a core error into the matching Python exception.
pub fn to_py(e: CoreError) -> PyErr {
    let msg = e.to_string();
    match e {
        CoreError::InvalidParameter { .. } | CoreError::UnknownParameter { .. } => raise(&PARAMETER, msg),
        CoreError::InvalidArgument { .. }
        | CoreError::InvalidChoice { .. }
        | CoreError::BadSnapshot { .. }
        | CoreError::NeedsReset(_) => raise(&INPUT, msg),
        CoreError::Infeasible(_) => raise(&INFEASIBLE, msg),
        CoreError::Interrupted => PyKeyboardInterrupt::new_err(()),
    }
}

/// `.py()?` on a core result: the one place errors cross into Python.
pub trait IntoPyResult<T> {
    /// Convert the error, keep the value.
    fn py(self) -> PyResult<T>;
}

impl<T> IntoPyResult<T> for Result<T, CoreError> {
    fn py(self) -> PyResult<T> {
        self.map_err(to_py)
    }
}
