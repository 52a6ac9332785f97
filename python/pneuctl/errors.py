"""The package's error types and its warning category, for every module to
import from one place (the binding makes them, ``rust/python/src/errors.rs``).

Each error subclasses :class:`PneuctlError` and a builtin, so either can be
caught: ``ParameterError``, ``InputError`` and ``InfeasibleError`` are
ValueErrors, ``PneuctlTypeError`` a TypeError, ``InUseError`` a
RuntimeError. :class:`PneuctlWarning` (a UserWarning) flags a likely unit slip.
"""

from ._core import (
    InfeasibleError,
    InputError,
    InUseError,
    ParameterError,
    PneuctlError,
    PneuctlTypeError,
    PneuctlWarning,
)

__all__ = ["InUseError", "InfeasibleError", "InputError", "ParameterError", "PneuctlError", "PneuctlTypeError",
           "PneuctlWarning"]
