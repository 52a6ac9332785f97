//! The core's one error type. The Python binding converts it, once, into the
//! package's exception classes (`ParameterError`, `InputError`,
//! `InfeasibleError`, all `ValueError` subclasses of `PneuctlError`).
//!
//! Numbers in messages are printed like C's `%.6g` ([`g`]), so a message
//! stays short whatever the value.

#[allow(unused_imports)]
use crate::prelude::*;

use thiserror::Error;

/// Everything that can go wrong in the core is bad input (or a stop the
/// caller asked for); nothing panics.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum CoreError {
    /// A physical parameter broke its declared bound.
    #[error("parameter {name} = {} is invalid: must be {bound}", fmt_g(*.value))]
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
    #[error("argument {name} = {} is invalid: must be {bound}", fmt_g(*.value))]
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
    /// Saved state (a snapshot, a pickle) that this build cannot restore:
    /// another format version, another type, or corrupted bytes.
    #[error("cannot restore {what}: {why}")]
    BadSnapshot {
        /// What was being restored.
        what: &'static str,
        /// Why not.
        why: String,
    },
    /// An environment of a batch asked to step with no episode to step: never
    /// reset, or its episode ended while autoreset is disabled. The message
    /// says which and that `reset()` comes first.
    #[error("{0}")]
    NeedsReset(String),
    /// The caller's stop check asked a long call to stop (Ctrl-C from Python).
    #[error("interrupted")]
    Interrupted,
}

impl CoreError {
    /// Shorthand for [`CoreError::InvalidArgument`].
    pub fn arg(name: impl Into<String>, value: f64, bound: impl Into<String>) -> Self {
        Self::InvalidArgument { name: name.into(), value, bound: bound.into() }
    }
}

/// Result alias of the core.
pub type Result<T> = core::result::Result<T, CoreError>;

/// `v` printed like C's `%.6g`: six significant digits, exponent form for
/// very large or small magnitudes, trailing zeros dropped (`1e+308`,
/// `0.001`, `123457`, `nan`, `inf`).
pub fn fmt_g(v: f64) -> String {
    if !v.is_finite() {
        return if v.is_nan() {
            "nan".into()
        } else if v > 0.0 {
            "inf".into()
        } else {
            "-inf".into()
        };
    }
    if v == 0.0 {
        return if v.is_sign_negative() { "-0".into() } else { "0".into() };
    }
    // The exponent after rounding to 6 significant digits decides the form.
    let sci = format!("{v:.5e}");
    let (mantissa, exp) = sci.split_once('e').unwrap_or((&sci, "0"));
    let exp: i32 = exp.parse().unwrap_or(0);
    let trim = |s: &str| -> String {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s.to_string()
        }
    };
    if (-4..6).contains(&exp) {
        let decimals = usize::try_from(5 - exp).unwrap_or(0);
        trim(&format!("{v:.decimals$}"))
    } else {
        let sign = if exp < 0 { '-' } else { '+' };
        format!("{}e{sign}{:02}", trim(mantissa), exp.abs())
    }
}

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

/// `Ok(v)` when `lo <= v <= hi` (and finite); `unit` is appended to the bound.
// Inline, the error built out of line: the controllers check every sample's
// arguments with it, and the check itself is two comparisons.
#[inline]
pub fn within(name: &str, v: f64, lo: f64, hi: f64, unit: &str) -> Result<f64> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(v)
    } else {
        Err(outside(name, v, lo, hi, unit))
    }
}

/// The error of [`within`].
#[cold]
#[inline(never)]
fn outside(name: &str, v: f64, lo: f64, hi: f64, unit: &str) -> CoreError {
    CoreError::arg(name, v, format!("finite and within [{}, {}]{}", fmt_g(lo), fmt_g(hi), unit_suffix(unit)))
}

/// `Ok(v)` when `0 <= v <= hi` (and finite).
#[inline]
pub fn at_most(name: &str, v: f64, hi: f64, unit: &str) -> Result<f64> {
    within(name, v, 0.0, hi, unit)
}

/// `Ok(v)` when `0 < v <= hi` (and finite).
pub fn positive_at_most(name: &str, v: f64, hi: f64, unit: &str) -> Result<f64> {
    if v.is_finite() && v > 0.0 && v <= hi {
        Ok(v)
    } else {
        Err(CoreError::arg(name, v, format!("finite and within (0, {}]{}", fmt_g(hi), unit_suffix(unit))))
    }
}

/// `Ok(v)` when `|v| <= hi` (and finite).
#[inline]
pub fn bounded(name: &str, v: f64, hi: f64, unit: &str) -> Result<f64> {
    within(name, v, -hi, hi, unit)
}

fn unit_suffix(unit: &str) -> String {
    if unit.is_empty() {
        String::new()
    } else {
        format!(" {unit}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn g_prints_like_c() {
        for (v, want) in [
            (1e308, "1e+308"),
            (-1e-308, "-1e-308"),
            (0.001, "0.001"),
            (123_456.7, "123457"),
            (1_234_567.0, "1.23457e+06"),
            (0.0001, "0.0001"),
            (0.000_012_345_678, "1.23457e-05"),
            (653e3, "653000"),
            (12.57e-6, "1.257e-05"),
            (2.5, "2.5"),
            (1.0, "1"),
            (f64::NAN, "nan"),
            (f64::NEG_INFINITY, "-inf"),
            (-0.0, "-0"),
            (5e-324, "4.94066e-324"),
            (999_999.5, "1e+06"),
        ] {
            assert_eq!(fmt_g(v), want, "{v:e}");
        }
    }

    #[test]
    fn messages_are_short() {
        let e = CoreError::arg("x", 1.0e300 / 3.0, "finite");
        assert_eq!(e.to_string(), "argument x = 3.33333e+299 is invalid: must be finite");
    }
}
