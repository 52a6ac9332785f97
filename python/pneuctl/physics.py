"""Model functions that broadcast over numpy arrays (for plotting maps).

Scalars go straight to the compiled core; arrays are broadcast here and
evaluated in Rust in one call.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import _core
from ._core import ActuatorParams, PneuctlTypeError

__all__ = ["force", "mass_flow", "stiffness"]


def _is_scalar(*xs: Any) -> bool:
    return all(np.ndim(x) == 0 for x in xs)


def mass_flow(p_up: Any, p_down: Any, area: Any, params: ActuatorParams) -> Any:
    """Eq. (4): mass flow through an orifice from ``p_up`` to ``p_down``, kg/s.

    Choked when p_down/p_up <= C_r, unchoked otherwise; negative when
    p_down > p_up (the flow runs from the higher to the lower pressure).

    Args:
        p_up: upstream pressure, Pa absolute (> 0); float or array.
        p_down: downstream pressure, Pa absolute (> 0); float or array.
        area: orifice area, m^2 (>= 0); float or array.
        params: gas and valve constants.

    Returns:
        float, or an array of the broadcast shape.
    """
    if _is_scalar(p_up, p_down, area):
        return _core.mass_flow(p_up, p_down, area, params)
    named = ((p_up, "p_up"), (p_down, "p_down"), (area, "area"))
    u, d, a = np.broadcast_arrays(*(real_array(v, name) for v, name in named))
    flat = [np.ascontiguousarray(v).ravel() for v in (u, d, a)]
    return _core.mass_flow_array(flat[0], flat[1], flat[2], params).reshape(u.shape)


def real_array(v: Any, name: str) -> np.ndarray:
    """``v`` as a float64 array, if it holds integers or floats (not strings,
    objects or bools); else PneuctlTypeError naming the argument. The one
    conversion of array arguments in the package."""
    try:
        arr = np.asarray(v)
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.dtype.kind not in "iuf":
        raise PneuctlTypeError(f"argument '{name}': expected real numbers (a float or an array of them)")
    return arr.astype(np.float64, copy=False)


def _states(state: Any) -> np.ndarray | None:
    """An (N, 4) float64 array when ``state`` is a 2-D batch of states, else
    None (one state: the core checks it and raises the project's errors)."""
    if isinstance(state, (tuple, str, bytes, dict)) or np.ndim(state) != 2:
        return None
    arr = real_array(state, "state")
    if arr.shape[1] != 4:
        raise PneuctlTypeError(f"states must have shape (N, 4) (x, v, p_a, p_b), got {arr.shape}")
    return np.ascontiguousarray(arr)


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
