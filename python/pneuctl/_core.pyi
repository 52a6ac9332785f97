"""Type stub of ``pneuctl._core``, the compiled PyO3 module (rust/python/src).

Hand-written signatures; keep them in step with the ``#[pyo3(signature = ...)]``
attributes (the run arguments of ``simulate`` and ``simulate_batch`` are checked
against ``RUN_ARGUMENTS`` by tests/test_run_arguments.py). The docstrings are copied from the compiled module by
``python .ci/stub_docs.py`` (CI checks they match: ``--check``).
Check with ``python -m mypy.stubtest pneuctl._core`` and
``python -m mypy --strict python/pneuctl/_core.pyi``.
SI units everywhere, pressures absolute.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any, Final, Literal, TypeAlias, TypedDict, final, type_check_only

import numpy as np
from numpy.typing import NDArray
from typing_extensions import NotRequired, Self

__all__ = [
    "DEFAULT_K",
    "DEFAULT_PHI",
    "MAX_RECORDED",
    "MAX_RUNS",
    "MAX_STEPS",
    "MAX_SUBSTEPS",
    "MAX_THREADS",
    "RUN_ARGUMENTS",
    "ActuatorParams",
    "Chambers",
    "ContactForceLaw",
    "EnvBatch",
    "Fidelity",
    "FidelityPlant",
    "FourWayForceController",
    "ImpedanceLaw",
    "InUseError",
    "InfeasibleError",
    "InputError",
    "ParameterError",
    "Plant",
    "PneuctlError",
    "PneuctlTypeError",
    "PneuctlWarning",
    "PositionController",
    "Reference",
    "Sensors",
    "SlidingModeController",
    "_Pacer",
    "__version__",
    "_real",
    "_real_array",
    "_replay",
    "_request_stop",
    "_restore",
    "_restore_env_batch",
    "_stop_token",
    "control_matrices",
    "derivative",
    "flow_bounds",
    "force",
    "force_array",
    "force_range",
    "mass_flow",
    "mass_flow_array",
    "simd_paths",
    "simulate",
    "simulate_batch",
    "stiffness",
    "stiffness_array",
    "stiffness_band",
    "valve_area_for",
    "valve_flow",
    "wall_force",
]

State: TypeAlias = tuple[float, float, float, float] | Sequence[float] | NDArray[np.float64]
"""A state (x m, v m/s, p_a Pa abs, p_b Pa abs): a 4-tuple (fast path), a sequence or a 1-D array."""

_Pair: TypeAlias = tuple[float, float] | Sequence[float] | NDArray[np.float64]
"""Two reals, e.g. gains (k1 N/s, k2 N/(m s)) or layers (phi1 N, phi2 N/m)."""

_Triple: TypeAlias = tuple[float, float, float] | Sequence[float] | NDArray[np.float64]
"""ISO 6358 characteristics (C m^3/(s Pa), b, m)."""

_Wall: TypeAlias = tuple[float, float, float] | tuple[float, float, float, float, float] | Sequence[float]
"""A unilateral wall (x_wall m, k_env N/m, b_env N s/m), or a moving one (.., amplitude m, freq Hz)."""

_ArrayLike: TypeAlias = Sequence[float] | Sequence[Sequence[float]] | NDArray[np.floating] | NDArray[np.integer]
"""Real numbers as any array-like: lists, tuples, arrays of any real dtype and layout (converted once)."""

_Reduce: TypeAlias = tuple[Callable[[str, bytes], object], tuple[str, bytes]]
"""What ``__reduce__`` returns: (_restore, (class name, versioned bytes))."""

_RefLike: TypeAlias = Reference | float
"""A reference signal, or a plain number taken as a constant one."""

_Mode: TypeAlias = Literal["track", "max_stiffness", "min_stiffness"]
"""Allocation mode of the sliding-mode controller."""

_Tuple4: TypeAlias = tuple[float, float, float, float]

_Controller: TypeAlias = SlidingModeController | FourWayForceController
"""An inner controller: the proposed force/stiffness one, or the baseline's 4-way loop."""

__version__: Final[str]
"""Version of the Rust crate the module was built from (CARGO_PKG_VERSION)."""

DEFAULT_K: Final[list[float]]
"""Default robustness gains kappa = [k1 N/s, k2 N/(m s)] = [5e3, 5e5]."""

DEFAULT_PHI: Final[list[float]]
"""Default boundary layers Phi = [phi1 N, phi2 N/m] = [10, 1000]."""

MAX_STEPS: Final[int]
"""Most RK4 steps one call may take (Plant.step, one closed-loop run): 1e10."""

MAX_RUNS: Final[int]
"""Most runs one simulate_batch call takes: 1e6 (pneuctl.sweep chunks beyond)."""

MAX_SUBSTEPS: Final[int]
"""Most RK4 substeps per controller sample: 1e5."""

MAX_RECORDED: Final[int]
"""Most trace samples one call may keep (all runs of a batch together): 2e7."""

MAX_THREADS: Final[int]
"""Most worker threads a batch may ask for: 1024."""

RUN_ARGUMENTS: Final[tuple[_RunArgument, ...]]
"""Every argument of a run, once (``controller``, then the keywords in the
order of the signatures of ``simulate`` and ``simulate_batch``): the table
``pneuctl.sweep`` builds its per-run rules from and the tests check the
signatures against."""

# ---------------------------------------------------------------- exceptions

class PneuctlError(Exception):
    """Base class of every error pneuctl raises."""

class ParameterError(PneuctlError, ValueError):
    """A physical parameter broke its bound (the message names it and the bound)."""

class InputError(PneuctlError, ValueError):
    """A call argument (state, valve area, time step, gain, reference, ...) broke its bound."""

class InfeasibleError(PneuctlError, ValueError):
    """A demand no pair of chamber pressures in [p_atm, p_supply] can meet."""

class PneuctlTypeError(PneuctlError, TypeError):
    """An argument of the wrong type."""

class InUseError(PneuctlError, RuntimeError):
    """The object is in use by another call (another thread, or a callback
    re-entering it). pneuctl never waits for the other call (a lock
    would deadlock a callback that re-enters): the call fails at once.
    Retry when that call has returned, or give each thread its own
    object (copy.copy makes one that continues bitwise alike).
    """

class PneuctlWarning(UserWarning):
    """A value pneuctl accepts but that most likely comes from a unit slip
    (mm^2 given as m^2, kPa as Pa, a reference that leaves the stroke).
    Filter it with the warnings module.
    """

# ---------------------------------------------------------------- typed dicts

@type_check_only
class _FieldInfo(TypedDict):
    """Declaration of one parameter, as returned by ``ActuatorParams.fields()``."""

    name: str
    symbol: str
    unit: str
    doc: str
    default: float
    min: float
    max: float
    min_exclusive: bool
    plausible: tuple[float, float] | None

@type_check_only
class _RunArgument(TypedDict):
    """One run argument, an entry of ``RUN_ARGUMENTS``."""

    name: str
    what: str
    default: float | int | None
    required: bool
    vary: Literal["shared", "list", "rows", "dict", "values", "batch"]
    simulate: bool
    simulate_batch: bool

@type_check_only
class _Segments(TypedDict):
    """Piecewise polynomials on [lo, lo + 64/inv_h]: row j of ``rows`` (65, 8)
    is centred on c = lo + j/inv_h, serves z with round((z - lo) inv_h) = j, and
    holds [c, b0, .., b5, 0], the polynomial sum b_i (z - c)^i."""

    lo: float
    inv_h: float
    rows: NDArray[np.float64]

@type_check_only
class _FlowTable(TypedDict):
    """``ActuatorParams.flow_table()``: g(r) on [C_r, 1] (``ratio``) and
    G(w) on [1, 1/C_r] (``inverse``)."""

    tabulated: bool
    verified_error: float
    ratio: _Segments
    inverse: _Segments

@type_check_only
class _Columns(TypedDict):
    """The trajectory columns ``simulate`` (length T) and ``simulate_batch`` ((N, T)) return."""

    t: NDArray[np.float64]
    x: NDArray[np.float64]
    v: NDArray[np.float64]
    p_a: NDArray[np.float64]
    p_b: NDArray[np.float64]
    x_d: NDArray[np.float64]
    f: NDArray[np.float64]
    f_d: NDArray[np.float64]
    k: NDArray[np.float64]
    k_d: NDArray[np.float64]
    k_min: NDArray[np.float64]
    k_max: NDArray[np.float64]
    area_a: NDArray[np.float64]
    area_b: NDArray[np.float64]
    mdot_a: NDArray[np.float64]
    mdot_b: NDArray[np.float64]
    f_env: NDArray[np.float64]
    x_meas: NDArray[np.float64]
    v_meas: NDArray[np.float64]
    f_meas: NDArray[np.float64]
    f_env_peak: NDArray[np.float64]
    contact_losses: NDArray[np.float64]
    saturated: NDArray[np.bool_]
    infeasible: NDArray[np.bool_]

@type_check_only
class _Trace(_Columns):
    """What ``simulate`` returns: 1-D arrays of length T (one entry per recorded controller sample);
    t_a, t_b (K), z (m) and k_true (N/m) only with a fidelity option on."""

    final_state: tuple[float, float, float, float]
    dt_sample: float
    t_a: NotRequired[NDArray[np.float64]]
    t_b: NotRequired[NDArray[np.float64]]
    z: NotRequired[NDArray[np.float64]]
    k_true: NotRequired[NDArray[np.float64]]

@type_check_only
class _BatchTrace(_Columns):
    """What ``simulate_batch`` returns: (N, T) arrays, and final_state shaped (N, 4);
    t_a, t_b, z, k_true when any run has a fidelity option on."""

    final_state: NDArray[np.float64]
    dt_sample: float
    t_a: NotRequired[NDArray[np.float64]]
    t_b: NotRequired[NDArray[np.float64]]
    z: NotRequired[NDArray[np.float64]]
    k_true: NotRequired[NDArray[np.float64]]

# ---------------------------------------------------------------- parameters

@final
class ActuatorParams:
    """Parameters of the actuator (the paper's Table 1 and the model's other
    constants), validated and immutable. SI units, pressures absolute.

    Every keyword is optional and overrides one default:

    Args:
        p_supply: supply pressure P_s, Pa absolute (653e3)
        p_atm: ambient / exhaust pressure P_atm, Pa absolute (101325)
        area_a: cap-side piston area A_a, m^2 (572e-6)
        area_b: rod-side piston area A_b, m^2 (540e-6)
        area_rod: rod cross-section A_r, m^2 (32e-6)
        valve_area_max: valve orifice area fully open A_v,max, m^2 (12.57e-6)
        discharge_coeff: discharge coefficient C_f, in (0, 1] (0.8)
        mass: moving mass M, kg (10.43)
        damping: viscous friction B, N s/m (13.1)
        stroke: stroke L, m; x in [-L/2, L/2] (0.10)
        dead_length: dead length of each chamber l_dead, m (5e-3)
        temperature: air temperature T, K (293.15)
        gas_constant: gas constant of air R, J/(kg K) (287.0)
        kappa: ratio of specific heats k, > 1 (1.4)
        polytropic_n: polytropic exponent n, in [1, kappa] (1 = isothermal)
        stop_stiffness: end-stop contact stiffness, N/m (1e7)
        stop_damping: end-stop contact damping, N s/m (2e4)
        coulomb_friction: Coulomb friction level, N, smoothed by tanh (0 = off)
        coulomb_velocity: velocity scale of the Coulomb smoothing, m/s (1e-3)

    Every parameter has a lower and an upper bound (see ``fields()``), so
    that nothing computed from it can overflow; values far outside what any
    real pneumatic actuator has (an area above 0.01 m^2, a pressure below
    1e4 Pa, a temperature below 150 K, ...) are accepted with a
    ``PneuctlWarning``: they most likely come from a unit slip.

    Raises:
        ParameterError: a value is non-finite or breaks its bound (the
            message names the keyword and the bound), or p_supply <= p_atm,
            polytropic_n outside [1, kappa], area_rod >= area_a.
        PneuctlTypeError: a value is not a real number.
    """

    def __new__(cls, **overrides: float) -> Self:
        """Defaults overridden by keyword (p_supply Pa, area_a m^2, mass kg, ...); raises ParameterError."""
    def replace(self, **changes: float) -> ActuatorParams:
        """A new parameter set equal to this one but for the given keywords.

        Returns:
            ActuatorParams: validated, like the constructor.
        """
    def to_dict(self) -> dict[str, float]:
        """The parameters as a dict of keyword -> value (SI units)."""
    @staticmethod
    def fields() -> list[_FieldInfo]:
        """Declarations of every parameter: a list of dicts with keys name,
        symbol, unit, doc, default, min, max (the bounds checked at
        construction; min_exclusive says whether min itself is refused) and
        plausible (the (lo, hi) range outside which a value draws a
        PneuctlWarning, or None).
        """
    @property
    def p_supply(self) -> float:
        """Supply pressure P_s, Pa absolute."""
    @property
    def p_atm(self) -> float:
        """Ambient (exhaust) pressure P_atm, Pa absolute."""
    @property
    def area_a(self) -> float:
        """Cap-side piston area A_a, m^2."""
    @property
    def area_b(self) -> float:
        """Rod-side piston area A_b, m^2."""
    @property
    def area_rod(self) -> float:
        """Rod cross-section A_r, m^2."""
    @property
    def valve_area_max(self) -> float:
        """Valve orifice area fully open A_v,max, m^2."""
    @property
    def discharge_coeff(self) -> float:
        """Discharge coefficient C_f, dimensionless, in (0, 1]."""
    @property
    def mass(self) -> float:
        """Moving mass M, kg."""
    @property
    def damping(self) -> float:
        """Viscous friction B, N s/m."""
    @property
    def stroke(self) -> float:
        """Stroke L, m; x in [-L/2, L/2]."""
    @property
    def dead_length(self) -> float:
        """Dead length of each chamber l_dead, m."""
    @property
    def temperature(self) -> float:
        """Air temperature T, K."""
    @property
    def gas_constant(self) -> float:
        """Gas constant of air R, J/(kg K)."""
    @property
    def kappa(self) -> float:
        """Ratio of specific heats k, dimensionless (> 1)."""
    @property
    def polytropic_n(self) -> float:
        """Polytropic exponent n, dimensionless, in [1, kappa] (1: isothermal)."""
    @property
    def stop_stiffness(self) -> float:
        """End-stop contact stiffness, N/m."""
    @property
    def stop_damping(self) -> float:
        """End-stop contact damping, N s/m."""
    @property
    def coulomb_friction(self) -> float:
        """Coulomb friction level, N (0 = off)."""
    @property
    def coulomb_velocity(self) -> float:
        """Velocity scale of the tanh Coulomb smoothing, m/s."""
    @property
    def x_mid_a(self) -> float:
        """Chamber a length at x = 0, x_mid,a = L/2 + l_dead, m (Eq. (9))."""
    @property
    def x_mid_b(self) -> float:
        """Chamber b length at x = 0, x_mid,b = L/2 + l_dead, m (Eq. (14))."""
    @property
    def critical_ratio(self) -> float:
        """Critical pressure ratio C_r = (2/(k+1))^(k/(k-1)), dimensionless."""
    def flow_table(self) -> _FlowTable:
        """The tabulated unchoked factor of Eq. (4) for this kappa, for
        inspection and for ports of the core's arithmetic.

        ``psi(r) = sqrt(r^(2/k) - r^((k+1)/k))`` is evaluated as
        ``sqrt(1 - r) g(r)`` for r = p_d/p_u and, venting, as
        ``sqrt(w - 1) G(w)`` for w = p_u/p_d, with g and G piecewise
        polynomials of degree 5 around the 65 points of an equal grid.

        Returns:
            dict: ``tabulated`` (bool: False means the polynomials failed
            their accuracy check, as for kappa above about 2.86, and psi is
            computed with one power), ``verified_error`` (worst relative error
            of the polynomials found at construction), ``ratio`` and
            ``inverse`` (each a dict with ``lo``, ``inv_h`` and ``rows``, a
            (65, 8) float64 array; row j is centred on c = lo + j/inv_h, covers
            [c - h/2, c + h/2] (h = 1/inv_h; z goes to row round((z - lo) inv_h))
            and holds [c, b0, .., b5, 0] with the polynomial sum b_i (z - c)^i).
        """
    def __eq__(self, value: object, /) -> bool:
        """Equal when every parameter value is equal."""
    def __ne__(self, value: object, /) -> bool:
        """Not equal when some parameter value differs."""
    def __hash__(self) -> int:
        """Hash of the parameter values (equal sets hash alike, -0.0 as 0.0)."""
    def __reduce__(self) -> _Reduce:
        """Pickle support: the whole state, versioned."""
    def __copy__(self) -> ActuatorParams:
        """A copy."""
    def __deepcopy__(self, memo: object, /) -> ActuatorParams:
        """A copy."""

def _restore(name: str, data: bytes) -> object:
    """Rebuild a pickled pneuctl object (what `__reduce__` names); raises InputError for a foreign, newer or
    corrupted pickle.
    """

def _stop_token() -> int:
    """The calling thread's stop token, for :func:`_request_stop`: a number
    unique in the process.
    """

def _request_stop(token: int, stop: bool) -> None:
    """Ask the long calls (simulate, simulate_batch, Plant.step, ...) of the
    thread with this token to stop, ``stop=True``: the running one raises
    KeyboardInterrupt within its next poll (~20 ms), and so does every later
    one on that thread until the request is cleared (``stop=False``).
    """

def _real(obj: object, name: str) -> float:
    """The one number intake, for the package's Python code: ``obj`` as a
    float (a real number, numpy scalar, 0-d array or anything with
    ``__float__``; not a bool or a complex number), else PneuctlTypeError
    naming ``name``.
    """

def _real_array(obj: object, name: str | None = None) -> NDArray[np.float64]:
    """The one array intake, for the package's Python code: ``obj`` as an
    aligned, C-contiguous float64 array (see ``pneuctl.physics``).
    """

# ---------------------------------------------------------------- plant

@final
class Plant:
    """A simulated actuator: fixed-step classical RK4 of the state
    (x m, v m/s, p_a Pa, p_b Pa), valve areas and load held over each step.

    Args:
        params (ActuatorParams): the plant's physics.
        dt (float): RK4 step, s, within (0, 1] (default 1e-4).
        state (tuple | None): initial (x, v, p_a, p_b); default at rest at
            x = 0 with p_a halfway between p_atm and p_supply and p_b giving F = 0.

    The plant's whole changing state (the four states, the actual valve
    areas of the spool lag, the air let in, the clock) is ``full_state``:
    get it and set it to step the plant from any point, as a stateless
    wrapper (python-control, a gymnasium env) does. ``copy.copy``,
    ``copy.deepcopy`` and pickle keep all of it, so a copy continues bitwise
    like the original. One call of ``step`` takes at most 1e10 steps; a long
    one releases the GIL and stops on Ctrl-C (KeyboardInterrupt, the plant
    left at a consistent state).

    Raises:
        InputError: dt out of range, or a state outside the stroke, with a
            non-finite entry or an implausible pressure or speed.
    """

    full_state_fields: Final[list[str]]
    """Names of the 9 entries of ``full_state``."""

    def __new__(cls, params: ActuatorParams, dt: float = 1e-4, state: State | None = None) -> Self:
        """Plant with RK4 step dt (s) from state (default: at rest at x = 0 with F = 0); raises InputError."""
    def step(
        self, area_a: float, area_b: float, f_ext: float = 0.0, n: int = 1
    ) -> tuple[float, float, float, float]:
        """Advance ``n`` RK4 steps with the valve areas and load held.

        Args:
            area_a (float): signed valve area of chamber a, m^2, in
                [-valve_area_max, valve_area_max]; > 0 opens to supply, < 0 to exhaust.
            area_b (float): the same for chamber b.
            f_ext (float): external load opposing +x, N, |f_ext| <= 1e9 (default 0).
            n (int): number of steps, 1 to 1e10 (default 1). Past 32768
                steps the GIL is released and Ctrl-C stops the call.

        Returns:
            tuple[float, float, float, float]: the new state (x, v, p_a, p_b).

        Raises:
            InputError: an area out of range or non-finite, n out of range,
                or the integration diverged (dt too long, or a load the end
                stops cannot hold); the plant keeps its last good state.
            KeyboardInterrupt: Ctrl-C during a long call (the plant stops at
                the end of a slice of steps, usable).
        """
    def reset(self, state: State | None = None) -> None:
        """Back to t = 0 at ``state`` (default: at rest, as at construction),
        valves closed, no air let in. To continue from a saved point with
        the valve lag's state and the clock, set ``full_state`` instead.
        """
    @property
    def full_state(self) -> list[float]:
        """Everything that changes as the plant runs, as a tuple of 9 floats
        named by ``Plant.full_state_fields``: (x m, v m/s, p_a Pa, p_b Pa,
        valve_area_a m^2, valve_area_b m^2 (the actual, lagged areas),
        mass_in_a kg, mass_in_b kg (air let in), t s (the clock)).

        Set it (any sequence of 9 numbers) to continue from that point:
        the plant then steps exactly as the one it was taken from. The state
        may be a little past the stroke (an end stop compressed) but must be
        inside the cylinder and plausible; areas within ±valve_area_max.
        """
    @full_state.setter
    def full_state(self, value: _ArrayLike) -> None: ...
    @property
    def state(self) -> tuple[float, float, float, float]:
        """Present state (x m, v m/s, p_a Pa, p_b Pa). Read-only: start from
        a state with ``reset(state=...)``, or continue from a point with
        ``full_state``.
        """
    @property
    def t(self) -> float:
        """The clock, s: time since the last reset (or since the t of the last
        full_state set).
        """
    @property
    def dt(self) -> float:
        """RK4 step, s."""
    @property
    def params(self) -> ActuatorParams:
        """The plant's parameters."""
    @property
    def mass_in(self) -> tuple[float, float]:
        """Net air mass that entered chambers (a, b) through their valves since
        the last reset, kg (integrated with the same RK4 weights as the state).
        """
    @property
    def wall(self) -> tuple[float, ...] | None:
        """The wall in the piston's way as (x_wall m, k_env N/m, b_env N s/m),
        or (x_wall, k_env, b_env, amplitude m, freq Hz) for a moving one, or None.
        """
    @wall.setter
    def wall(self, wall: _Wall | None) -> None: ...
    @property
    def valve_time_constant(self) -> float | None:
        """Valve spool time constant τ, s (None: ideal valves). The actual area
        then follows the command through τ dA/dt = A_cmd - A, solved exactly per step.
        """
    @valve_time_constant.setter
    def valve_time_constant(self, tau: float | None) -> None: ...
    @property
    def valve_area(self) -> tuple[float, float]:
        """Actual signed valve areas (a, b) after the last step, m^2."""
    def __reduce__(self) -> _Reduce:
        """Pickle support: the whole state, versioned."""
    def __copy__(self) -> Plant:
        """A copy that continues bitwise like the original."""
    def __deepcopy__(self, memo: object, /) -> Plant:
        """A copy that continues bitwise like the original."""

# ---------------------------------------------------------------- controllers

@final
class SlidingModeController:
    """MIMO sliding-mode force/stiffness controller, Eqs. (30)-(32):

        U = B̂⁻¹ (Ẋ_d - T̂ - κ sat(S/Φ)),  S = (F - F_d, K - K_d)

    with U = (mdot_a, mdot_b) allocated inside the valve box (36)-(37) by the
    geometry of Fig. 3 (force has priority over stiffness), then inverted to
    signed valve areas clipped to ±valve_area_max.

    Args:
        params (ActuatorParams): the controller's model (B̂, T̂); may differ
            from the plant's.
        k (tuple[float, float] | None): robustness gains κ = (k1 N/s,
            k2 N/(m s)), >= 0; None: (5e3, 5e5), which with the default
            layers gives sliding loops of bandwidth k/φ = 500 1/s.
        phi (tuple[float, float] | None): boundary layers Φ = (φ1 N,
            φ2 N/m), >= 0; 0 gives the paper's sgn; None: (10, 1000).
        mode (str): "track" (follow K_d), "max_stiffness" (point B of Fig. 3)
            or "min_stiffness" (point A).
        iso6358 (tuple[float, float, float] | None): the controller's own
            model of its valves: ISO 6358 (C m^3/(s Pa), b, m) of the valve
            fully open, inverted in place of Eq. (4) (None, the default: the
            paper's Eq. (4) with the model's C_f and valve_area_max). Air is
            taken at the model's temperature. See ``Fidelity``.
        deadband (float): the spool overlap the command compensates, a
            fraction of valve_area_max in [0, 1) (default 0): a wanted area
            a is commanded as sign(a) (δ A_max + (1 - δ)|a|).

    The diagnostics of the last ``step`` (``s``, ``measured``, ``mdot``,
    ``saturated``, ``force_saturated``, ``infeasible``, ``band``) are part of
    the controller's state: copies and pickles keep them.

    Raises:
        InputError: gains or layers negative, above 1e12 or non-finite; unknown mode.
    """

    def __new__(
        cls,
        params: ActuatorParams,
        k: _Pair | None = None,
        phi: _Pair | None = None,
        mode: _Mode = "track",
        *,
        iso6358: _Triple | None = None,
        deadband: float = 0.0,
    ) -> Self:
        """Controller on model params, gains k (N/s, N/(m s); DEFAULT_K), layers phi (N, N/m; DEFAULT_PHI),
        inverting its own valve model: ISO 6358 (C, b, m) or Eq. (4) (None), with a deadband fraction."""
    def step(
        self,
        state: State,
        f_d: float,
        df_d: float = 0.0,
        k_d: float | None = None,
        dk_d: float = 0.0,
    ) -> tuple[float, float]:
        """One controller sample.

        Args:
            state (tuple): measured (x m, v m/s, p_a Pa, p_b Pa).
            f_d (float): force demand F_d, N.
            df_d (float): its rate, N/s (default 0).
            k_d (float | None): stiffness demand K_d, N/m: required in mode
                "track"; the min/max modes ignore it (default None).
            dk_d (float): its rate, N/(m s) (default 0).

        Demands and rates must lie within ±1e12 (in their units).

        Returns:
            tuple[float, float]: signed valve areas (area_a, area_b), m^2.

        Raises:
            InputError: k_d missing in mode "track", an implausible state,
                a demand out of range.
        """
    @property
    def params(self) -> ActuatorParams:
        """The controller's model parameters."""
    @property
    def k(self) -> tuple[float, float]:
        """Robustness gains κ = (k1 N/s, k2 N/(m s))."""
    @property
    def phi(self) -> tuple[float, float]:
        """Boundary layers Φ = (φ1 N, φ2 N/m)."""
    @property
    def mode(self) -> _Mode:
        """Allocation mode name: "track", "max_stiffness" or "min_stiffness"."""
    @property
    def iso6358(self) -> tuple[float, float, float] | None:
        """The valve model's ISO 6358 (C, b, m), or None for Eq. (4)."""
    @property
    def deadband(self) -> float:
        """The deadband the command compensates, a fraction of valve_area_max."""
    @property
    def s(self) -> tuple[float, float]:
        """Last step: sliding variables (s1 N, s2 N/m) of (30)."""
    @property
    def measured(self) -> tuple[float, float]:
        """Last step: measured force F (N) and stiffness K (N/m) on the model."""
    @property
    def mdot(self) -> tuple[float, float]:
        """Last step: allocated net inflows (mdot_a, mdot_b), kg/s."""
    @property
    def saturated(self) -> bool:
        """Last step: the exact solution of (31) lay outside the valve box."""
    @property
    def force_saturated(self) -> bool:
        """Last step: even the force row (35) could not be met."""
    @property
    def infeasible(self) -> bool:
        """Last step: K_d outside the feasible band at (x, F_d), or F_d out of reach."""
    @property
    def band(self) -> tuple[float, float]:
        """Last step: feasible stiffness band (K_min, K_max) at (x, F_d), N/m."""
    def __reduce__(self) -> _Reduce:
        """Pickle support: the whole state (diagnostics included), versioned."""
    def __copy__(self) -> SlidingModeController:
        """A copy with the same state."""
    def __deepcopy__(self, memo: object, /) -> SlidingModeController:
        """A copy with the same state."""

@final
class PositionController:
    """Outer PD position loop of Sec. VII, making the force demand:

        F_d = M (ẍ_d - 2λ ė - λ² e) + B v,  e = x - x_d

    and its rate analytically, with the acceleration from the model and the
    measured force, a = (F - B v)/M (no numerical differentiation):

        Ḟ_d = M (x_d''' - 2λ (a - ẍ_d) - λ² (v - ẋ_d)) + B a

    Args:
        params (ActuatorParams): the model (M, B and the force law).
        lam (float): bandwidth λ, 1/s, within (0, 1e6] (Table 1: 20).
    """

    def __new__(cls, params: ActuatorParams, lam: float = 20.0) -> Self:
        """Position loop on model params with bandwidth lam, 1/s."""
    def step(
        self,
        state: State,
        x_d: float,
        dx_d: float = 0.0,
        ddx_d: float = 0.0,
        dddx_d: float = 0.0,
    ) -> tuple[float, float]:
        """Force demand and its rate.

        Args:
            state (tuple): measured (x, v, p_a, p_b).
            x_d, dx_d, ddx_d, dddx_d (float): position reference and its
                first three derivatives, m, m/s, m/s², m/s³.

        Returns:
            tuple[float, float]: (F_d N, dF_d N/s).

        Warns:
            PneuctlWarning: x_d outside the stroke [-L/2, L/2] (mm given as m?).
        """
    @property
    def lam(self) -> float:
        """Bandwidth λ, 1/s."""
    def __reduce__(self) -> _Reduce:
        """Pickle support, versioned."""
    def __copy__(self) -> PositionController:
        """A copy."""
    def __deepcopy__(self, memo: object, /) -> PositionController:
        """A copy."""

@final
class Reference:
    """A reference signal r(t) with its first three derivatives (the PD loop
    needs x_d''' for its analytic dF_d). Build one with the static methods;
    calling it at t returns (r, dr/dt, d²r/dt², d³r/dt³).

    Values are bounded by 1e15 (in their unit), frequencies by 1e6 Hz,
    sample spacing and step rise times from below by 1e-9 s, sampled
    references by 1e7 samples, so that no evaluation at |t| <= 1e12 s
    overflows. Sampled references share their samples between copies (and
    between the runs of a batch): nothing is copied.
    """

    @staticmethod
    def constant(value: float) -> Reference:
        """r(t) = value."""
    @staticmethod
    def sine(amplitude: float, freq: float, offset: float = 0.0, phase: float = 0.0) -> Reference:
        """r(t) = offset + amplitude sin(2π freq t + phase); freq in Hz, phase in rad."""
    @staticmethod
    def steps(times: _ArrayLike, values: _ArrayLike, initial: float = 0.0, rise: float = 0.05) -> Reference:
        """A staircase: ``initial`` until times[0], then values[i] from times[i];
        each transition is a C³ septic smoothstep lasting ``rise`` seconds
        (default 0.05), or, with ``rise=0``, a true step (the value jumps,
        its derivatives stay 0: a loop sees the step, not its derivative).
        """
    @staticmethod
    def samples(t: _ArrayLike, y: _ArrayLike) -> Reference:
        """Natural cubic spline through sampled (t, y), held outside the samples."""
    @staticmethod
    def linear(t: _ArrayLike, y: _ArrayLike) -> Reference:
        """Piecewise-linear interpolation of sampled (t, y), held outside the
        samples: a ramp, e.g. a virtual point moving at a set speed.
        """
    def __call__(self, t: float) -> tuple[float, float, float, float]:
        """(r, dr/dt, d2r/dt2, d3r/dt3) at time t, s (|t| <= 1e12)."""
    def sample(self, t: _ArrayLike) -> NDArray[np.float64]:
        """The reference and its derivatives at many times.

        Args:
            t: times, s (|t| <= 1e12): any sequence or 1-D array of at most
                1e7 real numbers.

        Returns:
            numpy.ndarray: shape (N, 4), rows (r, dr/dt, d²r/dt², d³r/dt³).

        Raises:
            InputError: a time out of range, or more than 1e7 of them.
            MemoryError: the result does not fit in memory.
        """
    def range(self) -> tuple[float, float]:
        """A range (lo, hi) that holds every value the reference takes (exact
        but for a spline through samples, where it is an upper bound).
        """
    def __reduce__(self) -> _Reduce:
        """Pickle support, versioned."""
    def __copy__(self) -> Reference:
        """A copy (sampled references share their immutable samples)."""
    def __deepcopy__(self, memo: object, /) -> Reference:
        """A copy (sampled references share their immutable samples)."""

@final
class FourWayForceController:
    """The baseline's inner loop: sliding-mode force control with one control
    degree of freedom, a 4-way valve (area_a = u, area_b = -u):

        Ḟ = t1 + u β±  (β₊ = b11 g_s(p_a) + b12 g_e(p_b), β₋ = -(b11 g_e(p_a) + b12 g_s(p_b)))
        u chosen so that Ḟ = dF_d - k sat((F - F_d)/phi), clipped to ±valve_area_max

    Args:
        params (ActuatorParams): the controller's model.
        k (float): robustness gain, N/s, within [0, 1e12] (default 5e3).
        phi (float): boundary layer, N, within [0, 1e12] (default 10).
        iso6358 (tuple[float, float, float] | None): the controller's model
            of its valve, as ``SlidingModeController``'s (None: Eq. (4)).
        deadband (float): the spool overlap the command compensates, a
            fraction of valve_area_max in [0, 1) (default 0).
    """

    def __new__(
        cls,
        params: ActuatorParams,
        k: float = 5.0e3,
        phi: float = 10.0,
        *,
        iso6358: _Triple | None = None,
        deadband: float = 0.0,
    ) -> Self:
        """Controller on model params with robustness gain k (N/s, >= 0) and boundary layer phi (N, >= 0),
        inverting its valve model (ISO 6358 (C, b, m) or Eq. (4)) with a deadband fraction."""
    def step(self, state: State, f_d: float, df_d: float = 0.0) -> tuple[float, float]:
        """Valve areas (u, -u), m^2, for force demand f_d (N) and its rate df_d
        (N/s), each within ±1e12.
        """
    @property
    def gains(self) -> tuple[float, float]:
        """(k N/s, phi N)."""
    @property
    def iso6358(self) -> tuple[float, float, float] | None:
        """The valve model's ISO 6358 (C, b, m), or None for Eq. (4)."""
    @property
    def deadband(self) -> float:
        """The deadband the command compensates, a fraction of valve_area_max."""
    def __reduce__(self) -> _Reduce:
        """Pickle support, versioned."""
    def __copy__(self) -> FourWayForceController:
        """A copy."""
    def __deepcopy__(self, memo: object, /) -> FourWayForceController:
        """A copy."""

@final
class Fidelity:
    """Options of the plant beyond the paper's model, each off unless given
    (``Fidelity()`` is the paper's plant, bitwise). Sources, validity and
    the meaning of "stiffness" for the true plant: the documentation's
    "Model" page, section "Fidelity options".

    Valve (ISO 6358-1:2013 flow; Sanville 1971):
        iso6358 (tuple[float, float, float] | None): the valve fully open as
            (C m^3/(s Pa) of ANR air, b, m): sonic conductance in (0, 1e-4],
            critical pressure ratio in [0, 1), subsonic index in (0, 2]; a
            port opened to area a has conductance C a / valve_area_max. None:
            the isentropic orifice of Eq. (4). See the ``iso6358_from_*``
            conversions. With any valve option, the energy equation or a
            tube resistance on, either law is linear in the pressure drop
            within 0.1 % of pressure ratio 1 (a laminar region, as ISO 6358
            tools have: an open port at its source's pressure then settles
            under RK4; the "Model" page). Otherwise Eq. (4) is the paper's.
        deadband (float): spool overlap as a fraction of valve_area_max, in
            [0, 1): the valve stays shut while |command| is below it (default 0).
        leakage (float | tuple[float, float]): leakage areas of the closed
            spool to supply and to exhaust, as fractions of valve_area_max in
            [0, 1] (one number: both; default 0). 1e-3 leaks 0.785 l/min ANR
            from supply into a chamber below 0.53 p_supply.

    Chambers (energy equation, after Richer & Hurmuzlu, ASME JDSMC 122, 2000):
        heat_transfer (float | None): convective coefficient h, W/(m^2 K), in
            [0, 1e6] (0: adiabatic walls). Turns the energy equation on: the
            chamber temperatures become states. None: Eq. (3) with the
            parameters' polytropic n.
        wall_temperature (float): T_wall, K, in [1, 2000] (default 293.15).
        supply_temperature (float): T_s of supply and ambient air, K, in
            [1, 2000] (default 293.15).

    Friction (replaces the parameters' damping and coulomb_friction):
        friction (str | None): "stribeck" (static curve, Armstrong-Hélouvry
            1991) or "lugre" (dynamic, Canudas de Wit et al., IEEE TAC 1995).
        friction_static (float): break-away level F_s, N (default 15).
        friction_coulomb (float): Coulomb level F_c <= F_s, N (default 10).
        friction_viscous (float): viscous B (stribeck) or σ2 (lugre), N s/m
            (default 13.1, Table 1's B).
        stribeck_velocity (float): v_s, m/s, in (0, 100] (default 0.01).
        friction_smoothing (float): stribeck only: sign smoothing v_ε, m/s,
            in (0, 100] (default 1e-3).
        bristle_stiffness (float): lugre only: σ0, N/m (default 1e5).
        bristle_damping (float): lugre only: σ1, N s/m (default 1e3: the
            bristle mode on 10.43 kg damped at ζ = 0.49).
        Levels and coefficients are within [0, 1e9]; the defaults are
        assumptions for a 27 mm cylinder, to be identified.

    Tubes (lumped: dead volume, transport delay L/c, Blasius /
    Hagen-Poiseuille resistance; or a segmented line):
        tube_length (float | None): length L_t of each valve-to-chamber
            tube, m, in (0, 100]. None: no tubes.
        tube_diameter (float): inner diameter D_t, m, in (0, 0.1] (default 4e-3).
        tube_delay (bool): delay the valve flow by L_t/c, as a first-order
            lag of that time constant (a lumped tube has no waves, and so no
            resonance; default True).
        tube_resistance (bool): the friction pressure drop in series with
            the valve (default True); with tube_segments, the friction of
            the line (False: a frictionless line).
        tube_segments (int | None): the tube as a segmented line of N
            control volumes, N in [2, 32]: pressure waves travel along it,
            reflect at its ends and ring near its quarter-wave frequency
            c/(4 L_t) (the lumped tube has none of this). None (default): the
            lumped tube. The air of the line follows the chambers' process,
            so c = sqrt(n R T) (290 m/s at polytropic_n = 1), or about
            sqrt(kappa R T) (343 m/s) with the energy equation. The plant
            step must satisfy dt <= 1.3 L_t/(N c) (RK4 on the line's
            waves): 0.3 m tubes take N <= 26 at dt = 5e-5 s, N <= 13 at 1e-4
            s (22 and 11 with the energy equation); a longer step is refused
            (InputError naming tube_segments). Needs tube_delay (the line
            delays by its own waves). Validity: tube Mach number well below
            1, the lumped law's friction (smooth tube, fully developed flow)
            at every segment; resolves frequencies up to about c N/(4 L_t).

    A ``Fidelity`` is immutable; it copies and pickles. ``simulate`` and
    ``simulate_batch`` take it as ``fidelity=``.

    Raises:
        InputError: a value out of its bounds (the message names it), or
            friction or tube keywords given without friction / tube_length,
            or tube_segments with tube_delay=False.
    """

    def __new__(
        cls,
        *,
        iso6358: _Triple | None = None,
        deadband: float = 0.0,
        leakage: float | _Pair | None = None,
        heat_transfer: float | None = None,
        wall_temperature: float = 293.15,
        supply_temperature: float = 293.15,
        friction: Literal["stribeck", "lugre"] | None = None,
        friction_static: float | None = None,
        friction_coulomb: float | None = None,
        friction_viscous: float | None = None,
        stribeck_velocity: float | None = None,
        friction_smoothing: float | None = None,
        bristle_stiffness: float | None = None,
        bristle_damping: float | None = None,
        tube_length: float | None = None,
        tube_diameter: float | None = None,
        tube_delay: bool = True,
        tube_resistance: bool = True,
        tube_segments: int | None = None,
    ) -> Self:
        """Options (SI units; bounds and sources in the class docstring and the Model page)."""
    @staticmethod
    def full_plant(params: ActuatorParams) -> Fidelity:
        """The study's full plant on ``params``: ISO 6358 valve with the
        orifice's sonic conductance and b = 0.3, m = 0.5; the energy equation
        (h = 30 W/(m^2 K)); Stribeck friction (F_s 15 N, F_c 10 N, v_s 10
        mm/s, B of params); 0.3 m x 4 mm tubes with delay and resistance.
        Each value is an assumption for the paper's bench (the "Model" page).

        Args:
            params (ActuatorParams): the plant's parameters.

        Returns:
            Fidelity
        """
    @staticmethod
    def iso6358_from_orifice(params: ActuatorParams, area: float | None = None) -> tuple[float, float, float]:
        """ISO 6358 (C, b, m) with the choked flow of Eq. (4)'s orifice of
        area ``area`` (m^2, default valve_area_max) and the discharge
        coefficient of ``params``: C = C_f A sqrt(k/(R T0) (2/(k+1))^((k+1)/(k-1)))/ρ0,
        b = C_r, m = 0.5 (within 0.16 % of Eq. (4) subsonic).

        Returns:
            tuple[float, float, float]: (C m^3/(s Pa), b, m).
        """
    @staticmethod
    def iso6358_from_kv(kv: float, b: float = 0.3) -> tuple[float, float, float]:
        """ISO 6358 (C, b, m = 0.5) of flow coefficient Kv (m^3/h of water at
        1 bar, in (0, 1e3]) for critical ratio ``b``, matched in the
        incompressible limit (a derivation, not an ISO figure).
        """
    @staticmethod
    def iso6358_from_cv(cv: float, b: float = 0.3) -> tuple[float, float, float]:
        """ISO 6358 (C, b, m = 0.5) of flow coefficient Cv (US gal/min of water
        at 1 psi, in (0, 1e3]): ``iso6358_from_kv`` with Kv = 0.865 Cv.
        """
    @staticmethod
    def iso6358_from_qn(qn: float, b: float = 0.3, m: float = 0.5) -> tuple[float, float, float]:
        """ISO 6358 (C, b, m) of standard nominal flow Qn (l/min ANR at 6 bar
        gauge upstream and 1 bar drop, VDI 3290; in (0, 1e6]). A datasheet
        Qn in Nl/min (DIN 1343, 0 °C) is 9.1 % more mass per litre than ANR:
        pass 1.0905 times it.
        """
    @property
    def is_off(self) -> bool:
        """Every option off (the paper's plant)."""
    def options(self) -> dict[str, Any]:
        """The options as a dict of plain values (None where an option is off)."""
    def __eq__(self, value: object, /) -> bool:
        """Equal options."""
    def __reduce__(self) -> _Reduce:
        """Pickle support, versioned."""
    def __copy__(self) -> Fidelity:
        """A copy."""
    def __deepcopy__(self, memo: object, /) -> Fidelity:
        """A copy."""

@final
class FidelityPlant:
    """The full plant, stepped from Python: the extended state (x m, v m/s,
    p_a Pa, p_b Pa, t_a K, t_b K, z m) under the options of a ``Fidelity``,
    fixed-step RK4 with the valve areas and load held over each step (the
    counterpart of ``Plant``; with every option off it steps bitwise like it).

    Args:
        params (ActuatorParams): the plant's physics.
        fidelity (Fidelity): its options.
        dt (float): RK4 step, s, within (0, 1] (default 1e-4); a segmented
            line's step limit must hold (``Fidelity``'s tube_segments).
        state (tuple | None): initial (x, v, p_a, p_b) (chambers at the
            parameters' temperature, z = 0) or (x, v, p_a, p_b, t_a, t_b, z),
            temperatures in [1, 2000] K; default at rest as ``Plant``'s.

    The whole changing state (the extended state, the lagged valve areas,
    the clock, and the tubes' flows in transit and the mass and energy
    ledgers) copies and pickles: a copy continues bitwise. ``full_state``
    gets and sets the first three (the tubes and ledgers stay). A long
    ``step`` releases the GIL and stops on Ctrl-C.

    Raises:
        InputError: an option, dt or state out of its bounds.
    """

    full_state_fields: Final[list[str]]
    """Names of the 10 entries of ``full_state``."""

    def __new__(
        cls,
        params: ActuatorParams,
        fidelity: Fidelity,
        dt: float = 1e-4,
        state: _ArrayLike | None = None,
    ) -> Self:
        """The full plant on params with the options fidelity, RK4 step dt (s); state: 4 or 7 numbers."""
    def step(self, area_a: float, area_b: float, f_ext: float = 0.0, n: int = 1) -> tuple[float, float, float, float]:
        """Advance ``n`` RK4 steps with the valve areas and load held (as
        ``Plant.step``: areas within ±valve_area_max, |f_ext| <= 1e9 N, n
        within [1, 1e10]; past 512 steps the GIL is released and Ctrl-C
        stops the call).

        Returns:
            tuple[float, float, float, float]: the new (x, v, p_a, p_b);
            ``ext_state`` has the temperatures and z.

        Raises:
            InputError: an argument out of range, or the integration
                diverged (the plant keeps its last good state).
            KeyboardInterrupt: Ctrl-C during a long call.
        """
    def reset(self, state: _ArrayLike | None = None) -> None:
        """Back to t = 0 at ``state`` (4 or 7 numbers; default at rest): valves
        shut, tubes empty, ledgers zero.
        """
    @property
    def state(self) -> tuple[float, float, float, float]:
        """Present (x m, v m/s, p_a Pa, p_b Pa)."""
    @property
    def ext_state(self) -> tuple[float, float, float, float, float, float, float]:
        """Present extended state (x m, v m/s, p_a Pa, p_b Pa, t_a K, t_b K, z m)."""
    @property
    def full_state(self) -> list[float]:
        """The extended state, the actual valve areas and the clock, 10 floats
        named by ``FidelityPlant.full_state_fields``. Set it to continue from
        that point (the tubes' flows in transit and the ledgers are kept).
        """
    @full_state.setter
    def full_state(self, value: _ArrayLike) -> None: ...
    @property
    def t(self) -> float:
        """The clock, s."""
    @property
    def dt(self) -> float:
        """RK4 step, s."""
    @property
    def params(self) -> ActuatorParams:
        """The plant's parameters."""
    @property
    def fidelity(self) -> Fidelity:
        """The plant's options."""
    @property
    def stiffness(self) -> float:
        """The true plant's instantaneous stiffness -dF/dx at fixed chamber
        masses (and entropies, with the energy equation), N/m.
        """
    def totals(self) -> dict[str, tuple[float, float]]:
        """Integrals since the last reset, per chamber (a, b): ``valve`` (kg
        left the valves), ``mdot`` (kg entered the chambers), ``enthalpy``,
        ``heat`` (wall heat into the air) and ``work`` (P dV done by it), J;
        the last three are 0 without the energy equation.
        """
    @property
    def mass_in_transit(self) -> tuple[float, float]:
        """Air in each tube (a, b) beyond what the chambers count, kg: a
        lumped tube's air in transit in its transport lag (0 after a reset and
        without a delay), or all of a segmented line's air. Chamber air plus
        this changes by exactly the valves' flow.
        """
    @property
    def line_state(self) -> dict[str, tuple[tuple[float, ...], tuple[float, ...]]] | None:
        """The segmented lines' state, or None without tube_segments: a dict of
        ``p`` (node pressures, Pa), ``m`` (node air masses, kg) and ``q``
        (face flows toward the chamber, kg/s), each a pair (tube a, tube b)
        of N-tuples from the valve end (node 1, a half segment at the valve;
        face N enters the chamber).
        """
    @property
    def delay_steps(self) -> int:
        """The lumped tubes' transport lag (time constant L/c, a first-order
        lag of the chambers' inflow) in plant steps, rounded (0: none, also
        when L/c < dt/2 or with tube_segments).
        """
    @property
    def wall(self) -> tuple[float, ...] | None:
        """The wall, as ``Plant.wall`` (3 or 5 numbers, or None)."""
    @wall.setter
    def wall(self, wall: _Wall | None) -> None: ...
    @property
    def valve_time_constant(self) -> float | None:
        """Valve spool time constant τ, s (None: ideal valves), as ``Plant``'s."""
    @valve_time_constant.setter
    def valve_time_constant(self, tau: float | None) -> None: ...
    @property
    def valve_area(self) -> tuple[float, float]:
        """Actual signed valve areas (a, b) after the last step, m^2."""
    def __reduce__(self) -> _Reduce:
        """Pickle support: the whole state (tubes and ledgers included), versioned."""
    def __copy__(self) -> FidelityPlant:
        """A copy with the same state."""
    def __deepcopy__(self, memo: object, /) -> FidelityPlant:
        """A copy with the same state."""

@final
class ContactForceLaw:
    """The proposed controller's force demand in contact: the contact force is
    an exogenous input, plus passive damping on the measured velocity,

        F_d = F_c(t) - w * damping * v + c * (force_p e + force_i ∫e dt),   dF_d = dF_c/dt

    with e = F_c - F_meas the load-cell error. Contact is detected once the
    load cell reads F_meas >= release * F_c, and lost only after it reads
    less for ``hold`` seconds on end; release = 0 never detects contact.
    w = 1, or 0 in detected contact (the damping released) unless
    keep_damping; c = 1 in detected contact, else 0: the optional explicit
    force feedback (a PI on the load cell; off by default, the proposed law)
    acts only in contact, its integrator restarting at each contact. In
    free space the piston approaches at v = F_c / (damping + B); in contact
    without feedback the law is a pure force source: nothing depends on
    position or on the wall force, so the wall stiffness never enters a loop
    gain.

    The law keeps state (the contact latch, the integrator): ``demand``
    advances it, ``simulate`` runs on a copy, copies and pickles keep it.

    Args:
        f_c (Reference | float): contact force reference, N.
        damping (float): B_d, N s/m, within [0, 1e9].
        release (float): fraction of F_c that counts as contact, within [0, 10] (0: never).
        hold (float): time below it that counts as contact lost, s (default 0.05).
        keep_damping (bool): keep the damping term in detected contact (default False).
        force_p (float): proportional gain of the force feedback in contact, within [0, 1e6] (default 0).
        force_i (float): its integral gain, 1/s, within [0, 1e6] (default 0).
    """

    def __new__(
        cls,
        f_c: _RefLike,
        damping: float,
        release: float = 0.0,
        hold: float = 0.05,
        *,
        keep_damping: bool = False,
        force_p: float = 0.0,
        force_i: float = 0.0,
    ) -> Self:
        """Law for contact force f_c (N), damping (N s/m), contact release fraction (0: never), hold time (s)."""
    def demand(self, t: float, state: State, f_meas: float, dt: float = 1e-3) -> tuple[float, float]:
        """(F_d N, dF_d N/s) at time t (s) for a measured state and load-cell
        reading f_meas (N), dt (s) after the previous call; advances the
        contact latch and the integrator.
        """
    def reset(self) -> None:
        """Back to the state before any contact (latch and integrator cleared)."""
    @property
    def in_contact(self) -> bool:
        """Whether the law has detected contact."""
    @property
    def damping(self) -> float:
        """B_d, N s/m."""
    @property
    def release(self) -> float:
        """Fraction of F_c that counts as contact, dimensionless."""
    @property
    def hold(self) -> float:
        """Time below the threshold that counts as contact lost, s."""
    @property
    def keep_damping(self) -> bool:
        """Whether the damping is kept in detected contact."""
    @property
    def force_gains(self) -> tuple[float, float]:
        """(force_p, force_i 1/s): the load-cell PI gains, active in contact."""
    def __reduce__(self) -> _Reduce:
        """Pickle support: the whole state (latch, integrator), versioned."""
    def __copy__(self) -> ContactForceLaw:
        """A copy with the same state."""
    def __deepcopy__(self, memo: object, /) -> ContactForceLaw:
        """A copy with the same state."""

@final
class ImpedanceLaw:
    """The baseline's outer law: a classic stiffness/impedance controller with
    explicit force feedback (An and Hollerbach's setting):

        F_d = K_d (x0(t) - x) + w B_d (dx0/dt - v) + k_f (F_c - F_meas)
        dF_d = K_d (dx0/dt - v) + w B_d (d²x0/dt² - a),  a = (F - B v - F_meas)/M

    with F_meas the load cell. On a wall of stiffness K_env the force term
    is a position feedback of gain k_f K_env. w = 1, or 0 once contact is
    detected when release > 0 (the same damping switch as
    ``ContactForceLaw``'s: the load cell reads F_meas >= release F_c; lost
    after ``hold`` s below).

    Args:
        params (ActuatorParams): the model (for the acceleration estimate).
        x0 (Reference | float): virtual equilibrium, m.
        stiffness (float): K_d, N/m, within [0, 1e9].
        damping (float): B_d, N s/m, within [0, 1e9].
        force_gain (float): k_f, within [0, 1e6].
        f_c (float): desired contact force, N.
        release (float): fraction of F_c that counts as contact and releases the damping (0: never).
        hold (float): time below it that counts as contact lost, s.
    """

    def __new__(
        cls,
        params: ActuatorParams,
        x0: _RefLike,
        stiffness: float,
        damping: float,
        force_gain: float,
        f_c: float,
        release: float = 0.0,
        hold: float = 0.05,
    ) -> Self:
        """Law with x0 (m), stiffness (N/m), damping (N s/m), force_gain (-), f_c (N), damping release (0: never)."""
    def demand(self, t: float, state: State, f_meas: float, dt: float = 1e-3) -> tuple[float, float]:
        """(F_d N, dF_d N/s) at time t (s) for a measured state and load-cell
        reading f_meas (N), dt (s) after the previous call (advances the
        contact latch).
        """
    def reset(self) -> None:
        """Back to the state before any contact."""
    @property
    def in_contact(self) -> bool:
        """Whether the law has detected contact."""
    @property
    def gains(self) -> tuple[float, float, float, float]:
        """(K_d N/m, B_d N s/m, k_f dimensionless, F_c N)."""
    def __reduce__(self) -> _Reduce:
        """Pickle support: the whole state, versioned."""
    def __copy__(self) -> ImpedanceLaw:
        """A copy with the same state."""
    def __deepcopy__(self, memo: object, /) -> ImpedanceLaw:
        """A copy with the same state."""

@final
class Sensors:
    """Sampled, imperfect sensors (read once per controller sample):
    pressure transducers with Gaussian noise then quantization, an encoder
    (position quantized), velocity from the encoder by a backward difference
    through a first-order low-pass (v̂_k = α v̂_{k-1} + (1-α)(x_k - x_{k-1})/T,
    α = exp(-2π f_c T)), a load cell on the environment force; optional
    one-sample computation delay. Seeded: the same seed gives the same run.

    ``simulate`` starts the sensors afresh from their seed on every run; in
    a hand-written loop, ``measure`` and ``delay_command`` run them (noise
    generator, velocity filter, pending command), and copies and pickles
    keep that running state.

    Args:
        pressure_noise (float): σ, Pa (within [0, 1e7]).
        pressure_resolution (float): step, Pa (0: none, else within [1e-12, 1e7]).
        encoder_resolution (float): m (0: exact, else within [1e-12, 1e7]).
        velocity_cutoff (float): f_c, Hz (within (0, 1e9]).
        force_noise (float): σ, N.  force_resolution (float): step, N (as above).
        delay (bool): apply each command one sample late.
        seed (int): noise seed, within [0, 2**64 - 1].
    """

    def __new__(
        cls,
        pressure_noise: float = 0.0,
        pressure_resolution: float = 0.0,
        encoder_resolution: float = 1e-6,
        velocity_cutoff: float = 200.0,
        force_noise: float = 0.0,
        force_resolution: float = 0.0,
        delay: bool = False,
        seed: int = 0,
    ) -> Self:
        """Noise sigma and resolution in Pa / m / N (0: none), velocity cutoff Hz, one-sample delay, seed."""
    def with_seed(self, seed: int) -> Sensors:
        """The same sensors with another noise seed (an int in [0, 2**64)), not yet running."""
    def measure(
        self, state: State, f_env: float = 0.0, dt: float = 1e-3
    ) -> tuple[tuple[float, float, float, float], float]:
        """Read a true state and wall force as the controller would see them
        (advancing the noise generator and the velocity filter).

        Args:
            state (tuple): the true (x m, v m/s, p_a Pa, p_b Pa).
            f_env (float): the true wall force, N (default 0).
            dt (float): the sample period, s (default 1e-3; fixed by the
                first call until ``reset``).

        Returns:
            tuple: ((x, v_hat, p_a, p_b) measured, f_meas N).
        """
    def delay_command(self, area_a: float, area_b: float) -> tuple[float, float]:
        """The command to apply now: with ``delay``, the one given at the
        previous call (valves closed at the first), and this one waits for
        the next; without, the command itself. Signed valve areas, m^2.
        """
    def reset(self) -> None:
        """Back to the state at construction (the seed's first draw, no pending command)."""
    @property
    def seed(self) -> int:
        """The noise seed."""
    @property
    def delay(self) -> bool:
        """Whether each command is applied one sample late."""
    def to_dict(self) -> dict[str, float | bool | int]:
        """The specification as a dict of the constructor's keywords."""
    def __reduce__(self) -> _Reduce:
        """Pickle support: spec and running state, versioned."""
    def __copy__(self) -> Sensors:
        """A copy with the same running state."""
    def __deepcopy__(self, memo: object, /) -> Sensors:
        """A copy with the same running state."""

# ---------------------------------------------------------------- model functions

def mass_flow(p_up: float, p_down: float, area: float, params: ActuatorParams) -> float:
    """Eq. (4): mass flow through an orifice from p_up to p_down, kg/s
    (negative when p_down > p_up: the flow runs backwards).

    Args:
        p_up (float): upstream pressure, Pa absolute, within (0, 1e10].
        p_down (float): downstream pressure, Pa absolute, within (0, 1e10].
        area (float): orifice area, m^2, within [0, 1e3].
        params (ActuatorParams): gas and valve constants (C_f, k, R, T).
    """

def mass_flow_array(
    p_up: _ArrayLike, p_down: _ArrayLike, area: _ArrayLike, params: ActuatorParams
) -> NDArray[np.float64]:
    """Vectorised Eq. (4) over equal-length 1-D arrays (any real array-likes) of p_u Pa, p_d Pa, area m^2: kg/s."""

def valve_flow(p_chamber: float, area_signed: float, params: ActuatorParams) -> float:
    """Net mass flow into a chamber at p_chamber through a 3-way valve, kg/s.

    Args:
        p_chamber (float): chamber pressure, Pa absolute, within (0, 1e10].
        area_signed (float): valve area, m^2, in [-valve_area_max,
            valve_area_max]; > 0 connects to supply, < 0 to exhaust.
        params (ActuatorParams): the actuator.
    """

def force(state: State, params: ActuatorParams) -> float:
    """Eq. (1): F = p_a A_a - p_b A_b - p_atm A_r, N, of one state."""

def force_array(states: _ArrayLike, params: ActuatorParams) -> NDArray[np.float64]:
    """Eq. (1) over an (N, 4) array of states: N forces, N."""

def stiffness(state: State, params: ActuatorParams) -> float:
    """Eq. (18), general n: K = n (p_a A_a / l_a + p_b A_b / l_b), N/m, of one state."""

def stiffness_array(states: _ArrayLike, params: ActuatorParams) -> NDArray[np.float64]:
    """Eq. (18) over an (N, 4) array of states: N stiffnesses, N/m."""

def control_matrices(state: State, params: ActuatorParams) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Eqs. (21)-(29), general n: d/dt [F, K] = T + B [mdot_a, mdot_b].

    Returns:
        tuple[numpy.ndarray, numpy.ndarray]: T shaped (2,) in (N/s, N/(m s))
        and B shaped (2, 2) in (N/kg, N/(m kg)).
    """

def flow_bounds(state: State, params: ActuatorParams) -> tuple[tuple[float, float], tuple[float, float]]:
    """Eqs. (36)-(37): the net inflow each valve can give at the present
    chamber pressures, from fully open to exhaust to fully open to supply.

    Returns:
        tuple[tuple[float, float], tuple[float, float]]:
        ((mdot_a_min, mdot_a_max), (mdot_b_min, mdot_b_max)), kg/s.
    """

def stiffness_band(x: float, f: float, params: ActuatorParams) -> tuple[float, float]:
    """Feasible stiffness band at position x (m) and force f (N): the range of
    K over chamber pressures in [p_atm, p_supply] giving F = f.

    Returns:
        tuple[float, float]: (K_min, K_max), N/m.

    Raises:
        InfeasibleError: f itself is out of reach.
        InputError: x outside the cylinder or non-finite arguments.
    """

def force_range(params: ActuatorParams) -> tuple[float, float]:
    """Range of force reachable with both pressures in [p_atm, p_supply], N."""

def valve_area_for(p_chamber: float, mdot: float, params: ActuatorParams) -> float:
    """Valve inversion: the signed area (m^2) that yields net inflow mdot
    (kg/s, |mdot| <= 1e6) into a chamber at p_chamber (Pa), clipped to
    ±valve_area_max.
    """

def derivative(
    state: State,
    area_a: float,
    area_b: float,
    params: ActuatorParams,
    f_ext: float = 0.0,
    *,
    wall: _Wall | None = None,
    t: float = 0.0,
    valve_time_constant: float | None = None,
    valve_area: _Pair | None = None,
) -> list[float]:
    """The plant's right-hand side at one state: (ẋ, v̇, ṗ_a, ṗ_b) in
    (m/s, m/s², Pa/s, Pa/s) for valve areas held and external load f_ext
    (N), with the wall and the valve lag when given.

    Args:
        state: (x, v, p_a, p_b).
        area_a, area_b (float): commanded signed valve areas, m^2.
        params (ActuatorParams): the actuator.
        f_ext (float): external load opposing +x, N (default 0).
        wall (tuple | None): (x_wall, k_env, b_env) or a moving
            (x_wall, k_env, b_env, amplitude, freq), as for ``Plant.wall``.
        t (float): time, s (matters only for a moving wall; default 0).
        valve_time_constant (float | None): the valves' spool lag τ, s, within
            [1e-6, 1e3]. With it, the flows see the actual areas
            ``valve_area`` and the result gains their rates
            (dA_a/dt, dA_b/dt) = (A_cmd - A)/τ.
        valve_area (tuple | None): the actual (lagged) areas (A_a, A_b), m^2;
            required with valve_time_constant.

    Returns:
        tuple: 4 floats, or 6 with valve_time_constant.
    """

def wall_force(
    x: float,
    v: float,
    x_wall: float,
    k_env: float,
    b_env: float,
    amplitude: float = 0.0,
    freq: float = 0.0,
    t: float = 0.0,
) -> float:
    """Force of a unilateral wall on the piston (opposing +x), N:
    k_env (x - x_w(t)) + b_env (v - ẋ_w(t)) min(1, (x - x_w(t))/ramp) for
    x > x_w(t), never negative, zero out of contact; the damping ramps in
    over the first 10 nm of penetration so the force is continuous at the
    wall. x_w(t) = x_wall, or x_wall + amplitude sin(2 pi freq t).

    Args:
        x (float): piston position, m (|x| <= 100).
        v (float): piston velocity, m/s (|v| <= 100).
        x_wall (float), k_env (float), b_env (float): the wall (|x_wall| <=
            100 m, k_env within (0, 1e12] N/m, b_env within [0, 1e9] N s/m).
        amplitude (float), freq (float), t (float): its motion (default fixed).
    """

# ---------------------------------------------------------------- simulation

def simulate(
    params: ActuatorParams,
    controller: SlidingModeController | FourWayForceController,
    *,
    duration: float,
    k_ref: _RefLike | None = None,
    x_ref: _RefLike | None = None,
    f_ref: _RefLike | None = None,
    force_law: ContactForceLaw | ImpedanceLaw | None = None,
    position: PositionController | None = None,
    dt_control: float = 1e-3,
    substeps: int = 10,
    state: State | None = None,
    f_ext: _RefLike | None = None,
    wall: _Wall | None = None,
    sensors: Sensors | None = None,
    valve_time_constant: float | None = None,
    fidelity: Fidelity | None = None,
    record_every: int = 1,
) -> _Trace:
    """Run one closed loop in Rust (GIL released, Ctrl-C stops it); see
    ``pneuctl.simulate``.
    """

def simulate_batch(
    params: ActuatorParams,
    controller: _Controller | Sequence[_Controller],
    *,
    duration: float,
    k_ref: _RefLike | Sequence[_RefLike] | None = None,
    x_ref: _RefLike | Sequence[_RefLike] | None = None,
    f_ref: _RefLike | Sequence[_RefLike] | None = None,
    force_law: ContactForceLaw | ImpedanceLaw | Sequence[ContactForceLaw | ImpedanceLaw] | None = None,
    position: PositionController | None = None,
    dt_control: float = 1e-3,
    substeps: int = 10,
    states: _ArrayLike | None = None,
    plant: dict[str, _ArrayLike] | None = None,
    model: dict[str, _ArrayLike] | None = None,
    k: _ArrayLike | None = None,
    phi: _ArrayLike | None = None,
    f_ext: _RefLike | Sequence[_RefLike] | None = None,
    wall: _Wall | None = None,
    walls: _ArrayLike | None = None,
    sensors: Sensors | Sequence[Sensors | None] | None = None,
    seeds: Sequence[int] | NDArray[np.integer] | None = None,
    valve_time_constant: float | _ArrayLike | None = None,
    fidelity: Fidelity | Sequence[Fidelity | None] | None = None,
    record_every: int = 1,
    n: int | None = None,
    threads: int | None = None,
    simd: str | None = None,
) -> _BatchTrace:
    """Run N independent closed loops in parallel (rayon, GIL released,
    Ctrl-C stops them all); see ``pneuctl.simulate_batch``.
    """

# ---------------------------------------------------------------- gym engine

@final
class EnvBatch:
    """N environments sharing one specification, stepped together in Rust.

    The engine behind ``pneuctl.gym``'s environments (which document the
    arguments); use those. Observations are float32 rows of ``obs_dim``;
    see ``pneuctl.gym`` for their meaning, the rewards and the terminations.
    """

    obs_bound: Final[float]
    """Every observation entry lies within [-obs_bound, obs_bound]."""

    def __new__(
        cls,
        params: ActuatorParams,
        num_envs: int,
        *,
        kind: Literal["valves", "force_stiffness"],
        task: Literal["position", "contact"],
        reference: _RefLike | Literal["random"],
        reference_amplitude: float,
        reference_freq: float | _Pair,
        x_wall: float,
        k_env: float,
        zeta_env: float,
        f_c: float | _Pair,
        initial_x: float | _Pair,
        dt_control: float,
        substeps: int,
        max_episode_steps: int,
        sensors: Sensors | None,
        valve_time_constant: float | None,
        randomize: Mapping[str, float | _Pair] | None,
        error_scale: float,
        action_cost: float,
        termination_penalty: float,
        controller: SlidingModeController | None,
        control_per_step: int | None,
        action: Literal["value", "rate"],
        force_range: float | _Pair,
        stiffness_range: float | _Pair,
        force_rate: float,
        stiffness_rate: float,
        autoreset_mode: Literal["next_step", "same_step", "disabled"],
        simd: str | None = None,
    ) -> Self:
        """The batch (see pneuctl.gym for every option); raises InputError / ParameterError naming the argument."""
    def reset(
        self, seeds: Sequence[int | None], mask: NDArray[np.bool_] | Sequence[bool] | None = None
    ) -> NDArray[np.float32]:
        """Reset the environments (those where ``mask`` is True, or all).

        Args:
            seeds (list[int | None]): one per environment; an int reseeds its
                generator (required at an environment's first reset), None
                draws the next episode from it.
            mask (numpy.ndarray | None): bool (N,): which to reset.

        Returns:
            numpy.ndarray: every environment's observation, float32 (N, obs_dim).
        """
    def observe(self) -> NDArray[np.float32]:
        """Every environment's present observation, float32 (N, obs_dim)."""
    def step(
        self, actions: _ArrayLike
    ) -> tuple[
        NDArray[np.float32],
        NDArray[np.float64],
        NDArray[np.bool_],
        NDArray[np.bool_],
        NDArray[np.uint8],
        NDArray[np.float32],
    ]:
        """One agent step of every environment (GIL released).

        Args:
            actions: (N, 2) real array-like, each entry finite (clipped to [-1, 1]).

        Returns:
            tuple: (obs float32 (N, obs_dim), reward float64 (N,), terminated
            bool (N,), truncated bool (N,), flags uint8 (N,) (1 end stop,
            2 diverged, 4 time limit, 8 reset by next-step autoreset),
            final_obs float32 (N, obs_dim): the ending episode's last
            observation where same-step autoreset reset it, else zeros).
        """
    def reset_one(self, seed: int | None = None) -> NDArray[np.float32]:
        """Reset environment 0 of a batch of one: the single environment's reset.

        Returns:
            numpy.ndarray: its observation, float32 (obs_dim,).
        """
    def step_one(
        self, action: NDArray[np.float32] | NDArray[np.float64] | Sequence[float]
    ) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, bool]]:
        """One step of a batch of one: the single environment's step.

        Args:
            action: 2 real numbers (an array, tuple or list), finite, clipped to [-1, 1].

        Returns:
            tuple: (obs float32 (obs_dim,), reward float, terminated bool,
            truncated bool, info dict: "end_stop" / "diverged" True when so).
        """
    def plant_state(self, i: int) -> tuple[float, float, float, float, float]:
        """Environment ``i``'s true plant state and clock: (x m, v m/s, p_a Pa, p_b Pa, t s)."""
    def reference(self, i: int) -> tuple[float, float, float]:
        """Environment ``i``'s reference and its rate now (x_d m, dx_d/dt m/s;
        or F_c N, 0) and its true tracking error (x - x_d m, or F_env - F_c N).
        """
    def demand(self, i: int) -> tuple[float, float] | None:
        """Environment ``i``'s demands (F_d N, K_d N/m) (force/stiffness kind), else None."""
    def episode(self, i: int) -> tuple[ActuatorParams, float | None, tuple[float, float, float] | None]:
        """Environment ``i``'s episode: (plant parameters (randomised), valve
        time constant s or None, wall (x_wall, k_env, b_env) or None).
        """
    def status(self, i: int) -> tuple[bool, bool]:
        """Whether environment ``i`` has started an episode, and whether it has ended."""
    @property
    def num_envs(self) -> int:
        """Number of environments."""
    @property
    def obs_dim(self) -> int:
        """Entries of one observation."""
    @property
    def simd(self) -> str:
        """How the plants step: "scalar" (one environment at a time), or
        "sse2", "avx2", "avx512" (groups side by side in SIMD lanes; see
        ``pneuctl.simd_paths()``). Every path gives the same results, bit
        for bit."""
    @property
    def autoreset_mode(self) -> Literal["next_step", "same_step", "disabled"]:
        """The autoreset mode: "next_step", "same_step" or "disabled"."""
    def __reduce__(self) -> tuple[Callable[[bytes], EnvBatch], tuple[bytes]]:
        """Pickle support: the whole batch, versioned."""
    def __copy__(self) -> EnvBatch:
        """A copy that continues bitwise like the original."""
    def __deepcopy__(self, memo: object, /) -> EnvBatch:
        """A copy that continues bitwise like the original."""

def _restore_env_batch(data: bytes) -> EnvBatch:
    """Rebuild an ``EnvBatch`` from a pickle of an earlier pneuctl, whose
    ``EnvBatch`` pickles named this function (they now name ``_restore``, as
    every class's do); raises InputError for a foreign, newer or corrupted
    pickle.
    """

@type_check_only
class _SimdPaths(TypedDict):
    """``simd_paths()``: the paths this CPU has (narrowest first), the default
    one, and how many runs each steps side by side."""

    available: list[str]
    default: str
    runs: dict[str, int]

def simd_paths() -> _SimdPaths:
    """The SIMD paths ``simulate_batch`` can take on this CPU.

    Returns:
        dict: ``"available"``, the path names narrowest first (``"scalar"``,
        ``"sse2"``, then ``"avx2"`` and ``"avx512"`` where the CPU has them);
        ``"default"``, the one a batch takes unless told (the
        ``PNEUCTL_SIMD`` environment variable, else the widest);
        ``"runs"``, for each path, how many runs it steps side by side.
    """

@type_check_only
class _PacerRecords(TypedDict):
    """``_Pacer.records()``: the ring's ticks in order and the run's counters."""

    index: NDArray[np.uint64]
    latency: NDArray[np.float64]
    compute: NDArray[np.float64]
    overrun: NDArray[np.bool_]
    ticks: int
    overruns: int
    missed: int
    longest_streak: int

@final
class _Pacer:
    """The pacing of `pneuctl.rt.Loop` (private: use the Python class).

    Tick k is due at ``epoch + k / rate_hz`` on ``CLOCK_MONOTONIC``. Each
    ``wait`` records the previous tick's body time (from its wake-up to
    this call) and whether it overran (this call came after the next
    deadline), sleeps and spins to the next deadline with the GIL released,
    records the wake-up latency (wake-up minus deadline), and returns
    ``(k, k / rate_hz)``; ``None`` once ``ticks`` ticks have run. The
    records go into a ring of ``capacity`` entries allocated here, once.
    """

    MAX_RATE_HZ: Final[float]
    """Highest rate a loop takes, Hz."""
    MAX_SPIN_US: Final[float]
    """Longest spin, us."""
    MAX_RECORDS: Final[int]
    """Most records a ring holds."""

    def __new__(cls, rate_hz: float, spin_us: float, ticks: int | None, on_overrun: str, capacity: int) -> Self:
        """A pacer at rate_hz (Hz) spinning spin_us (us) before each deadline, for ticks ticks (None: endless)."""
    def start(self) -> None:
        """Start (or restart) the run: tick 0 is due one period from now;
        the counters and the ring start empty.
        """
    def wait(self) -> tuple[int, float] | None:
        """Wait for the next tick (see the class); ``None`` once the run's
        ticks are done. Raises KeyboardInterrupt on Ctrl-C (the run ends).
        """
    def finish(self) -> None:
        """End the run (the last body, if still running, keeps a NaN body
        time) and restore the thread's timer slack.
        """
    def records(self) -> _PacerRecords:
        """The records in tick order (the ring's last ``capacity`` ticks):
        ``index``, ``latency`` (s), ``compute`` (s, NaN while a body runs),
        ``overrun`` (bool), and the run's counters.
        """
    @property
    def epoch(self) -> float:
        """Deadline of tick 0, s on ``CLOCK_MONOTONIC`` (``time.monotonic()``'s clock)."""
    @property
    def ticks(self) -> int:
        """Ticks run so far."""
    @property
    def overruns(self) -> int:
        """Bodies that overran their period so far."""
    @property
    def running(self) -> bool:
        """Whether a run is under way."""
    def __reduce__(self) -> Any:
        """Refused: a pacer cannot be pickled or copied."""

# ---- Chambers and the fit's replays (rust/python/src/chambers.rs, fit.rs)
@final
class Chambers:
    """The two chambers of the cylinder with their valves, without the piston:
    state (p_a Pa, p_b Pa, the actual valve areas of the spool lag, a clock),
    stepped with classical RK4 with the piston's position x (m) and velocity
    v (m/s) given from outside, returning the piston force F of Eq. (1).

    The pressure rates are Eq. (3) (polytropic, V_a = A_a (x_mid,a + x),
    V_b = A_b (x_mid,b - x), Eqs. (9), (14)) with the valve flow (4): bitwise
    the ``Plant``'s at the same (x, v, p_a, p_b) inside the stroke. Over one
    ``step`` the motion is held (x, v constant) or, given ``x_end`` and
    ``v_end``, linear in time from (x, v) to (x_end, v_end); each RK4 stage
    takes the motion at its own time. So a step is not bitwise a coupled
    plant step (whose stages move x with their own slopes): driven by a
    plant's x, v samples the pressures agree to the order of the step.

    Soft stops: a position past the stroke (|x| > stroke/2, an end stop
    pressed) is clamped to it, x_c = clamp(x, -L/2, L/2), each chamber
    keeping its dead volume; the velocity that would shrink a clamped
    chamber further is taken as 0. A position outside the cylinder
    (|x| >= stroke/2 + dead_length) is refused.

    Args:
        params (ActuatorParams): the physics.
        dt (float): RK4 step, s, within [1e-9, 1] (default 1e-4).
        p_a (float): initial chamber a pressure, Pa absolute.
        p_b (float): initial chamber b pressure, Pa absolute.
        valve_time_constant (float | None): valve spool lag τ, s (None: ideal).

    ``copy.copy``, ``copy.deepcopy`` and pickle keep the whole state.

    Raises:
        InputError: dt, a pressure or the time constant out of range.
    """
    def __new__(
        cls,
        params: ActuatorParams,
        p_a: float,
        p_b: float,
        dt: float = 1e-4,
        valve_time_constant: float | None = None,
    ) -> Self: ...
    def step(
        self,
        x: float,
        v: float,
        area_a: float,
        area_b: float,
        n: int = 1,
        x_end: float | None = None,
        v_end: float | None = None,
    ) -> float:
        """Advance ``n`` RK4 steps with the valve commands held and the piston
        moving as given.

        Args:
            x (float): piston position at the start, m, inside the cylinder.
            v (float): piston velocity at the start, m/s, |v| <= 100.
            area_a (float): signed valve area commanded for chamber a, m^2,
                in [-valve_area_max, valve_area_max].
            area_b (float): the same for chamber b.
            n (int): number of steps, 1 to 1e7 (default 1; a call is at
                most a fraction of a second: loop for longer runs).
            x_end (float | None): position at the end of the n steps, m
                (None: x held).
            v_end (float | None): velocity at the end, m/s (None: v held).

        Returns:
            float: the piston force F of Eq. (1) at the end, N.

        Raises:
            InputError: an argument out of range (named), or the
                integration diverged (dt too long; the state kept).
        """
    def derivative(self, x: float, v: float, area_a: float, area_b: float) -> tuple[float, float]:
        """The pressure rates (dp_a/dt, dp_b/dt), Pa/s, Eq. (3), at the present
        pressures with the piston at (x, v) (soft-stop rule applied) and the
        valve areas taken as the actual areas.

        Raises:
            InputError: an argument out of range (named).
        """
    @property
    def pressures(self) -> tuple[float, float]:
        """Chamber pressures (p_a, p_b), Pa absolute; settable."""
    @pressures.setter
    def pressures(self, value: tuple[float, float]) -> None: ...
    @property
    def force(self) -> float:
        """Piston force F = p_a A_a - p_b A_b - p_atm A_r of Eq. (1), N."""
    @property
    def valve_area(self) -> tuple[float, float]:
        """Actual signed valve areas (a, b) after the last step, m^2; settable
        (within ±valve_area_max).
        """
    @valve_area.setter
    def valve_area(self, value: tuple[float, float]) -> None: ...
    @property
    def valve_time_constant(self) -> float | None:
        """Valve spool time constant τ, s (None: ideal valves)."""
    @valve_time_constant.setter
    def valve_time_constant(self, value: float | None) -> None: ...
    @property
    def t(self) -> float:
        """The clock, s."""
    @property
    def dt(self) -> float:
        """RK4 step, s."""
    @property
    def params(self) -> ActuatorParams:
        """The parameters."""
    def __reduce__(self) -> _Reduce:
        """Pickle support: the object's whole state, versioned."""
    def __copy__(self) -> Chambers:
        """A copy with the same whole state."""
    def __deepcopy__(self, memo: object, /) -> Chambers:
        """A copy with the same whole state (nothing mutable is shared)."""

def _replay(
    params: list[ActuatorParams],
    taus: list[float | None],
    dt: float,
    area_a: NDArray[np.float64],
    area_b: NDArray[np.float64],
    x: NDArray[np.float64],
    v: NDArray[np.float64],
    p_a: NDArray[np.float64],
    p_b: NDArray[np.float64],
    f_ext: NDArray[np.float64] | None,
    method: str,
    substeps: int,
    window: int,
    threads: int,
    p_start: list[tuple[float, float] | None] | None = None,
) -> tuple[NDArray[np.float64], list[bool]]:
    """Replay a uniformly sampled log under each parameter set of a batch.

    The logged valve commands are held (zero-order hold) from each sample
    to the next; ``method="plant"`` drives the whole plant from the commands,
    ``method="chambers"`` the chambers with the logged x and v (the cubic
    Hermite through the samples) as input. Every ``window`` samples the replay restarts from the
    logged state (multiple shooting), the actual valve areas carried on.

    Args:
        params (list[ActuatorParams]): the parameter sets.
        taus (list[float | None]): valve time constant per set, s (None: ideal).
        dt (float): the log's sample period, s.
        area_a, area_b, x, v, p_a, p_b (array): the log's columns (SI units).
        f_ext (array | None): external load opposing +x, N.
        method (str): "plant" or "chambers".
        substeps (int): RK4 steps per sample.
        window (int): samples per shooting window, >= 2.
        threads (int): threads to use, >= 1.
        p_start (list[tuple[float, float] | None] | None): per set, the
            pressures (P_a, P_b), Pa absolute, the replay starts from instead
            of the log's first sample (None: as logged).

    Returns:
        tuple[numpy.ndarray, list[bool]]: (x, v, p_a, p_b) per set and sample,
        shape (sets, samples, 4), and per set whether a window diverged.
    """
