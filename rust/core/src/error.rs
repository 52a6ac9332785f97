//! The core's one error type. The Python binding converts it, once, into the
//! package's exception classes (`ParameterError`, `InputError`,
//! `InfeasibleError`, all `ValueError` subclasses of `PneuctlError`).

use thiserror::Error;

/// Everything that can go wrong in the core is bad input; nothing panics.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum CoreError {
    /// A physical parameter broke its declared bound.
    #[error("parameter {name} = {value} is invalid: must be {bound}")]
    InvalidParameter {
        /// Public (Python keyword) name of the parameter.
        name: &'static str,
        /// The rejected value.
        value: f64,
        /// The bound it broke, in words.
        bound: String,
    },
    /// No parameter of that name exists.
    #[error("unknown parameter {name:?}; known: {known}")]
    UnknownParameter {
        /// The name given.
        name: String,
        /// Comma-separated list of valid names.
        known: String,
    },
    /// A call argument (state, valve area, time step, gain, ...) broke its bound.
    #[error("argument {name} = {value} is invalid: must be {bound}")]
    InvalidArgument {
        /// Name of the argument, as the public API spells it.
        name: String,
        /// The rejected value.
        value: f64,
        /// The bound it broke, in words.
        bound: String,
    },
    /// A string argument that is not one of its choices.
    #[error("argument {name} = {given:?} is invalid: must be one of {choices}")]
    InvalidChoice {
        /// Name of the argument.
        name: &'static str,
        /// The value given.
        given: String,
        /// The accepted values, in words.
        choices: &'static str,
    },
    /// A demand that no pair of chamber pressures in [p_atm, p_supply] meets.
    #[error("{0}")]
    Infeasible(String),
}

impl CoreError {
    /// Shorthand for [`CoreError::InvalidArgument`].
    pub fn arg(name: impl Into<String>, value: f64, bound: impl Into<String>) -> Self {
        Self::InvalidArgument { name: name.into(), value, bound: bound.into() }
    }
}

/// Result alias of the core.
pub type Result<T> = core::result::Result<T, CoreError>;

/// `Ok(v)` when `v` is finite, else an [`CoreError::InvalidArgument`] naming `name`.
pub fn finite(name: &str, v: f64) -> Result<f64> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(CoreError::arg(name, v, "finite"))
    }
}

/// `Ok(v)` when `v` is finite and `> 0`.
pub fn positive(name: &str, v: f64) -> Result<f64> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(CoreError::arg(name, v, "finite and > 0"))
    }
}

/// `Ok(v)` when `v` is finite and `>= 0`.
pub fn non_negative(name: &str, v: f64) -> Result<f64> {
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(CoreError::arg(name, v, "finite and >= 0"))
    }
}

/// `Ok(v)` when `lo <= v <= hi` (and finite).
pub fn within(name: &str, v: f64, lo: f64, hi: f64, unit: &str) -> Result<f64> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(v)
    } else {
        Err(CoreError::arg(name, v, format!("finite and within [{lo}, {hi}] {unit}")))
    }
}
