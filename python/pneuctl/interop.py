"""python-control adapters (extra ``control``: control >= 0.10).

- :func:`plant_nlsys`: the continuous plant as a ``control.NonlinearIOSystem``
  on the full right-hand side (:func:`pneuctl.derivative`: end stops, wall,
  valve lag), ready for ``control.linearize`` and ``input_output_response``;
- :func:`plant_dsys`: the same plant sampled at the control period, its
  update the plant's own RK4 substeps (``Plant.full_state`` set, ``step``,
  get), so that it steps exactly as :func:`pneuctl.simulate`'s plant;
- :func:`controller_nlsys`: the sliding-mode controller (Eqs. (30)-(32)),
  with the PD position loop of Sec. VII in front when given, as a
  discrete-time system (memoryless: inputs held per sample, as
  :func:`pneuctl.simulate` holds them);
- :func:`closed_loop_nlsys`: plant, controller and references joined with
  ``control.interconnect``.

python-control cannot join continuous and discrete timebases in one
interconnection, so the closed loop uses :func:`plant_dsys`; it reproduces
:func:`pneuctl.simulate` bit for bit (tested to 1e-9) for a fixed wall or
none (a moving wall's clock differs by rounding), without sensors.

Signals (SI units): plant states ``x, v, p_a, p_b`` (+ ``area_a_actual,
area_b_actual`` with a valve lag), inputs ``area_a, area_b, f_ext``,
outputs ``x, v, p_a, p_b, F, K`` (the measured quantities and the force (1)
and stiffness (18) they give).
"""

from __future__ import annotations

import copy
import warnings
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

try:
    import control
except ImportError as e:  # pragma: no cover - exercised without the extra only
    raise ImportError("pneuctl.interop needs python-control >= 0.10: pip install 'pneuctl[control]'") from e

from . import _core
from ._core import ActuatorParams, Plant, PositionController, Reference, SlidingModeController

__all__ = ["closed_loop_nlsys", "controller_nlsys", "plant_dsys", "plant_nlsys"]

#: ``outer=`` not given (it is deprecated; ``position=`` names the loop).
_UNSET: Any = object()

_STATES = ["x", "v", "p_a", "p_b"]
_LAG_STATES = ["area_a_actual", "area_b_actual"]
_OUTPUTS = ["x", "v", "p_a", "p_b", "F", "K"]
ValveInput = Literal["area", "fraction"]


def _names(valve_time_constant: float | None) -> list[str]:
    return _STATES + (_LAG_STATES if valve_time_constant is not None else [])


def _instance(obj: Any, cls: type | tuple[type, ...], name: str, what: str, optional: bool = False) -> None:
    """PneuctlTypeError naming the argument unless ``obj`` is a ``cls`` (or None when optional)."""
    if not (isinstance(obj, cls) or (optional and obj is None)):
        raise _core.PneuctlTypeError(f"argument '{name}': expected {what}{' or None' if optional else ''}, "
                                     f"got {type(obj).__name__}")


def _scale(params: ActuatorParams, valve_input: ValveInput) -> float:
    if isinstance(valve_input, str) and valve_input == "area":
        return 1.0
    if isinstance(valve_input, str) and valve_input == "fraction":
        return params.valve_area_max
    shown = valve_input if isinstance(valve_input, str) else type(valve_input).__name__
    raise _core.InputError(f"argument valve_input = {shown!r} is invalid: must be 'area' or 'fraction'")


def _check_plant(params: Any, wall: Any, valve_time_constant: Any, valve_input: Any, name: Any) -> float:
    """The plant adapters' arguments, checked at their entry by the
    binding's own intake (a scratch Plant takes the wall and the valve
    lag); returns the input scale (1, or valve_area_max for "fraction")."""
    _instance(params, ActuatorParams, "params", "ActuatorParams")
    _instance(name, str, "name", "a str (the system's name)")
    scratch = Plant(params)
    scratch.wall = wall
    scratch.valve_time_constant = valve_time_constant
    return _scale(params, valve_input)


def _check_dt(dt: Any, name: str) -> float:
    """A sample period, s: finite, within (0, 1]."""
    value = _core._real(dt, name)
    if not 0.0 < value <= 1.0:
        raise _core.InputError(f"argument {name} = {value:g} is invalid: must be finite and within (0, 1] s")
    return value


def _position_loop(position: PositionController | None, outer: Any, owner: str) -> PositionController | None:
    """``position=``, or the deprecated ``outer=`` (DeprecationWarning)."""
    if outer is not _UNSET:
        warnings.warn(f"{owner}(outer=...) is deprecated and goes in the next release: pass position=... (the "
                      "name pneuctl.simulate and simulate_batch give the position loop)", DeprecationWarning,
                      stacklevel=3)
        if position is not None:
            raise _core.InputError("give the position loop once: as position= (outer= is its deprecated name)")
        position = outer
    _instance(position, PositionController, "position", "a PositionController", optional=True)
    return position


def _measured(params: ActuatorParams, s: NDArray[np.float64]) -> NDArray[np.float64]:
    """The outputs x, v, p_a, p_b, F (1), K (18) of a state."""
    state = (float(s[0]), float(s[1]), float(s[2]), float(s[3]))
    return np.array([*state, _core.force(state, params), _core.stiffness(state, params)])


def plant_nlsys(
    params: ActuatorParams,
    *,
    wall: Any = None,
    valve_time_constant: float | None = None,
    valve_input: ValveInput = "area",
    name: str = "plant",
) -> control.NonlinearIOSystem:
    """The continuous plant as a ``control.NonlinearIOSystem``.

    The update is the whole right-hand side, :func:`pneuctl.derivative`:
    Eq. (3) per chamber with the flows (4), M dv/dt = F - B v - F_ext -
    F_wall - F_stop with F from (1); with a valve lag the actual areas are
    states too, tau dA/dt = A_cmd - A.

    Args:
        params: the plant's parameters.
        wall: (x_wall, k_env, b_env) or a moving (.., amplitude, freq), as
            for ``Plant.wall``; default none.
        valve_time_constant: valve spool lag tau, s (default ideal valves).
        valve_input: "area": inputs area_a, area_b in m^2; "fraction": as
            fractions of valve_area_max in [-1, 1] (the gym action). Use
            "fraction" with ``control.linearize``, whose finite-difference
            step (eps = 1e-6) is absolute: 1e-6 m^2 is a tenth of the valve.
        name: the system's name.

    Returns:
        control.NonlinearIOSystem: states x, v, p_a, p_b (+ area_a_actual,
        area_b_actual), inputs area_a, area_b, f_ext, outputs x, v, p_a,
        p_b, F, K.
    """
    scale = _check_plant(params, wall, valve_time_constant, valve_input, name)
    if valve_time_constant is not None:
        valve_time_constant = _core._real(valve_time_constant, "valve_time_constant")

    def update(t: float, x: NDArray[np.float64], u: NDArray[np.float64], _p: Any) -> NDArray[np.float64]:
        state = (float(x[0]), float(x[1]), float(x[2]), float(x[3]))
        actual = None if valve_time_constant is None else (float(x[4]), float(x[5]))
        d = _core.derivative(state, float(u[0]) * scale, float(u[1]) * scale, params, float(u[2]), wall=wall,
                             t=float(t), valve_time_constant=valve_time_constant, valve_area=actual)
        return np.asarray(d, dtype=np.float64)

    def output(_t: float, x: NDArray[np.float64], _u: NDArray[np.float64], _p: Any) -> NDArray[np.float64]:
        return _measured(params, x)

    return control.nlsys(update, output, states=_names(valve_time_constant), inputs=["area_a", "area_b", "f_ext"],
                         outputs=_OUTPUTS, name=name)


def plant_dsys(
    params: ActuatorParams,
    dt: float = 1e-3,
    substeps: int = 10,
    *,
    wall: Any = None,
    valve_time_constant: float | None = None,
    valve_input: ValveInput = "area",
    name: str = "plant",
) -> control.NonlinearIOSystem:
    """The plant sampled every ``dt`` s: a discrete-time
    ``control.NonlinearIOSystem`` whose update is ``substeps`` RK4 steps of
    :class:`pneuctl.Plant` (step dt/substeps) with the inputs held, the
    state carried in and out through ``Plant.full_state`` (so it steps
    bitwise as :func:`pneuctl.simulate`'s plant). Signals as
    :func:`plant_nlsys`'s; the plant's clock is set to t at each update
    (it matters only for a moving wall)."""
    scale = _check_plant(params, wall, valve_time_constant, valve_input, name)
    dt = _check_dt(dt, "dt")
    if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)):
        raise _core.PneuctlTypeError(f"argument 'substeps': expected an integer, got {type(substeps).__name__}")
    if not 1 <= substeps <= 100_000:
        raise _core.InputError(f"argument substeps = {substeps} is invalid: must be within [1, 100000]")
    substeps = int(substeps)
    plant = Plant(params, dt=dt / substeps)
    plant.wall = wall
    plant.valve_time_constant = valve_time_constant
    lag = valve_time_constant is not None

    def update(t: float, x: NDArray[np.float64], u: NDArray[np.float64], _p: Any) -> NDArray[np.float64]:
        a_a, a_b = float(u[0]) * scale, float(u[1]) * scale
        areas = (float(x[4]), float(x[5])) if lag else (a_a, a_b)
        plant.full_state = [x[0], x[1], x[2], x[3], areas[0], areas[1], 0.0, 0.0, float(t)]
        s = plant.step(a_a, a_b, float(u[2]), n=substeps)
        return np.array([*s, *plant.valve_area] if lag else s, dtype=np.float64)

    def output(_t: float, x: NDArray[np.float64], _u: NDArray[np.float64], _p: Any) -> NDArray[np.float64]:
        return _measured(params, x)

    return control.nlsys(update, output, states=_names(valve_time_constant), inputs=["area_a", "area_b", "f_ext"],
                         outputs=_OUTPUTS, dt=dt, name=name)


def controller_nlsys(
    controller: SlidingModeController,
    position: PositionController | None = None,
    dt: float = 1e-3,
    *,
    name: str = "controller",
    outer: PositionController | None = _UNSET,
) -> control.NonlinearIOSystem:
    """The sliding-mode controller (30)-(32) as a discrete-time system of
    sample period ``dt``, with the PD position loop ``position`` (Sec. VII)
    in front when given (``outer=``, its former name, still works for one
    release, with a DeprecationWarning). Memoryless: each sample's output
    depends on that sample's inputs alone (the controller works on its own
    copy).

    Inputs: the measured x, v, p_a, p_b, then with ``position`` the position
    reference x_d, dx_d, ddx_d, dddx_d (m, m/s, m/s^2, m/s^3), else the
    force demand f_d, df_d (N, N/s), then k_d, dk_d (N/m, N/(m s)).
    Outputs: area_a, area_b (m^2), and F_d, dF_d (the force demand used,
    N and N/s; capitalised so that they never connect back to the inputs
    f_d, df_d).

    A measured state with a non-positive pressure gives zero outputs
    instead of an error: python-control starts resolving an
    interconnection's signals from zeros, before the plant's outputs reach
    the controller (NaN would spread through its connection matrix). No
    plant state has such a pressure (the plant refuses them).
    """
    _instance(controller, SlidingModeController, "controller", "a SlidingModeController")
    position = _position_loop(position, outer, "controller_nlsys")
    dt = _check_dt(dt, "dt")
    _instance(name, str, "name", "a str (the system's name)")
    ctrl = copy.copy(controller)
    loop = None if position is None else copy.copy(position)
    refs = ["x_d", "dx_d", "ddx_d", "dddx_d"] if loop is not None else ["f_d", "df_d"]

    def output(_t: float, _x: NDArray[np.float64], u: NDArray[np.float64], _p: Any) -> NDArray[np.float64]:
        state = (float(u[0]), float(u[1]), float(u[2]), float(u[3]))
        if not (state[2] > 0.0 and state[3] > 0.0):
            return np.zeros(4)
        if loop is not None:
            f_d, df_d = loop.step(state, float(u[4]), float(u[5]), float(u[6]), float(u[7]))
            k_d, dk_d = float(u[8]), float(u[9])
        else:
            f_d, df_d, k_d, dk_d = float(u[4]), float(u[5]), float(u[6]), float(u[7])
        a_a, a_b = ctrl.step(state, f_d, df_d, k_d, dk_d)
        return np.array([a_a, a_b, f_d, df_d])

    return control.nlsys(None, output, inputs=[*_STATES, *refs, "k_d", "dk_d"],
                         outputs=["area_a", "area_b", "F_d", "dF_d"], dt=dt, name=name)


def _reference_source(x_ref: Reference | None, f_ref: Reference | None, k_ref: Reference,
                      dt: float) -> control.NonlinearIOSystem:
    """The references as a discrete-time system with no input."""
    if x_ref is not None:
        names = ["x_d", "dx_d", "ddx_d", "dddx_d"]
        main = x_ref
    else:
        assert f_ref is not None
        names = ["f_d", "df_d"]
        main = f_ref

    def output(t: float, _x: NDArray[np.float64], _u: NDArray[np.float64], _p: Any) -> NDArray[np.float64]:
        r = main(float(t))
        k = k_ref(float(t))
        return np.array([*r[: len(names)], k[0], k[1]])

    return control.nlsys(None, output, inputs=0, outputs=[*names, "k_d", "dk_d"], dt=dt, name="references")


def _as_reference(r: Reference | float | None, name: str) -> Reference | None:
    if r is None or isinstance(r, Reference):
        return r
    return Reference.constant(_core._real(r, name))


def closed_loop_nlsys(
    params: ActuatorParams,
    controller: SlidingModeController,
    *,
    x_ref: Reference | float | None = None,
    f_ref: Reference | float | None = None,
    k_ref: Reference | float | None = None,
    position: PositionController | None = None,
    dt_control: float = 1e-3,
    substeps: int = 10,
    wall: Any = None,
    valve_time_constant: float | None = None,
    name: str = "closed_loop",
    outer: PositionController | None = _UNSET,
) -> control.InterconnectedSystem:
    """Plant (:func:`plant_dsys`), controller (:func:`controller_nlsys`)
    and references joined with ``control.interconnect``: the loop
    :func:`pneuctl.simulate` runs, ready for
    ``control.input_output_response(sys, T, U, X0)`` with
    ``T = np.arange(n) * dt_control`` (sample instants as simulate takes
    them), ``U`` the external load f_ext (N; 0 for none) and ``X0`` the
    initial plant state (x, v, p_a, p_b (+ 0, 0 for a valve lag)).

    Args:
        x_ref: position reference (m) through the PD loop ``position``
            (default ``PositionController(controller.params, lam=20)``, as
            :func:`pneuctl.simulate` takes it; ``outer=``, its former name,
            still works for one release, with a DeprecationWarning), or
        f_ref: force reference (N) given directly; exactly one of the two.
        k_ref: stiffness reference (N/m; required in mode "track"; the
            min/max modes ignore it).
        dt_control, substeps: controller period (s) and RK4 steps per period.
        wall, valve_time_constant: as for :func:`pneuctl.simulate`.

    Returns:
        control.InterconnectedSystem: input f_ext (named so: connect it as
            ``"closed_loop.f_ext"``); outputs x, v, p_a, p_b,
        F, K, area_a, area_b (the command applied over each sample), F_d,
        dF_d (the force demand); states the plant's.
    """
    _instance(params, ActuatorParams, "params", "ActuatorParams")
    _instance(controller, SlidingModeController, "controller", "a SlidingModeController")
    position = _position_loop(position, outer, "closed_loop_nlsys")
    _instance(name, str, "name", "a str (the system's name)")
    x_r, f_r = _as_reference(x_ref, "x_ref"), _as_reference(f_ref, "f_ref")
    if (x_r is None) == (f_r is None):
        raise _core.InputError("give exactly one of x_ref (position control) and f_ref (force control)")
    if f_r is not None and position is not None:
        raise _core.InputError("argument position is the position loop: give it with x_ref, not with f_ref")
    k_r = _as_reference(k_ref, "k_ref")
    if k_r is None:
        if controller.mode == "track":
            raise _core.InputError('k_ref is required in mode "track" (a stiffness demand, N/m)')
        k_r = Reference.constant(0.0)
    if x_r is not None and position is None:
        position = PositionController(controller.params, lam=20.0)
    plant = plant_dsys(params, dt_control, substeps, wall=wall, valve_time_constant=valve_time_constant)
    dt_control = plant.dt
    ctrl = controller_nlsys(controller, position if x_r is not None else None, dt_control)
    refs = _reference_source(x_r, f_r, k_r, dt_control)
    outputs = [*_OUTPUTS, "area_a", "area_b", "F_d", "dF_d"]
    return control.interconnect([plant, refs, ctrl], inplist=["f_ext"], inputs=["f_ext"], outlist=outputs,
                                outputs=outputs, states=plant.state_labels, name=name, dt=dt_control)
