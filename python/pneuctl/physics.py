"""Model functions that broadcast over numpy arrays (for plotting maps).

Scalars go straight to the compiled core; arrays are broadcast here and
evaluated in Rust in one call.
"""

from __future__ import annotations

import numbers
from typing import Any

import numpy as np

from . import _core
from ._core import ActuatorParams
from .errors import InputError

__all__ = ["force", "mass_flow", "stiffness"]


def _ndim(x: Any) -> int:
    """Dimensions of a number, an ndarray or a (nested) list or tuple, read
    without converting it; -1 for anything else (the core's intake, which
    trusts no ``__len__``, names what it is: numpy's ``np.ndim`` would
    build an array from any object with a ``__len__``, however large it
    claims to be)."""
    if isinstance(x, np.ndarray):
        return x.ndim
    if isinstance(x, (numbers.Number, np.generic)):
        return 0
    if isinstance(x, (list, tuple)):
        return 1 + (max(_ndim(x[0]), 0) if x and isinstance(x[0], (list, tuple, np.ndarray)) else 0)
    return -1


def _is_scalar(*xs: Any) -> bool:
    return all(_ndim(x) == 0 for x in xs)


def mass_flow(p_up: Any, p_down: Any, area: Any, params: ActuatorParams) -> Any:
    """Eq. (4): mass flow through an orifice from ``p_up`` to ``p_down``, kg/s.

    Choked when p_down/p_up <= C_r, unchoked otherwise; negative when
    p_down > p_up (the flow runs from the higher to the lower pressure).

    Args:
        p_up: upstream pressure, Pa absolute, within (0, 1e10]; float or array.
        p_down: downstream pressure, Pa absolute, within (0, 1e10]; float or array.
        area: orifice area, m^2, within [0, 1e3]; float or array.
        params: gas and valve constants.

    Returns:
        float, or an array of the broadcast shape.

    Raises:
        InputError: a value out of range, or shapes that do not broadcast.
        PneuctlTypeError: something that is not a real number or an array of them.
    """
    if _is_scalar(p_up, p_down, area):
        return _core.mass_flow(p_up, p_down, area, params)
    arrays = [real_array(v, name) for v, name in ((p_up, "p_up"), (p_down, "p_down"), (area, "area"))]
    try:
        u, d, a = np.broadcast_arrays(*arrays)
    except ValueError:
        shapes = ", ".join(str(x.shape) for x in arrays)
        raise InputError(f"arguments p_up, p_down and area must broadcast together, got shapes {shapes}") from None
    flat = [np.ascontiguousarray(v).ravel() for v in (u, d, a)]
    return _core.mass_flow_array(flat[0], flat[1], flat[2], params).reshape(u.shape)


def real_array(v: Any, name: str) -> np.ndarray:
    """``v`` as an aligned, C-contiguous float64 array: the package's one
    array intake (in the compiled core, shared with every array argument).
    Lists, ints, float32, strided, Fortran-ordered and misaligned arrays are
    converted; complex, bool, text and object data raise PneuctlTypeError
    naming the argument."""
    return np.asarray(_core._real_array(v, name))


def _states(state: Any) -> Any:
    """The argument for the (N, 4) array path when ``state`` is a 2-D batch
    of states, else None (one state: the core checks it)."""
    if isinstance(state, (tuple, str, bytes, dict)):
        return None
    return state if _ndim(state) == 2 else None


def force(state: Any, params: ActuatorParams) -> Any:
    """Eq. (1): F = p_a A_a - p_b A_b - p_atm A_r, N.

    Args:
        state: one state (x, v, p_a, p_b) or an (N, 4) array of states.
        params: the actuator.

    Returns:
        float for one state, a length-N array for N states.
    """
    arr = _states(state)
    return _core.force(state, params) if arr is None else _core.force_array(arr, params)


def stiffness(state: Any, params: ActuatorParams) -> Any:
    """Eq. (18), general n: K = n (p_a A_a / l_a + p_b A_b / l_b), N/m.

    Args:
        state: one state (x, v, p_a, p_b) or an (N, 4) array of states.
        params: the actuator.

    Returns:
        float for one state, a length-N array for N states.
    """
    arr = _states(state)
    return _core.stiffness(state, params) if arr is None else _core.stiffness_array(arr, params)
