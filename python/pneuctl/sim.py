"""Closed-loop simulation: :func:`simulate` and its result object."""

from __future__ import annotations

import operator
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import NDArray

from . import _core
from ._core import (
    ActuatorParams,
    ContactForceLaw,
    Fidelity,
    FourWayForceController,
    ImpedanceLaw,
    PositionController,
    Reference,
    Sensors,
    SlidingModeController,
)

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["BatchResult", "SimResult", "simulate", "simulate_batch"]

#: A trace: float64 samples.
F64 = NDArray[np.float64]
#: A trace of flags (``saturated``, ``infeasible``).
Flags = NDArray[np.bool_]

_ARRAYS = (
    "t", "x", "v", "p_a", "p_b", "x_d", "f", "f_d", "k", "k_d", "k_min", "k_max",
    "area_a", "area_b", "mdot_a", "mdot_b", "f_env", "x_meas", "v_meas", "f_meas", "f_env_peak", "contact_losses",
    "saturated", "infeasible",
)
#: The columns a run on a plant with fidelity options adds.
_EXTENDED = ("t_a", "t_b", "z", "k_true")
#: The keyword arguments of ``_core.simulate`` and ``_core.simulate_batch``: the run arguments
#: (``_core.RUN_ARGUMENTS``, their one definition) each call takes, after ``params`` and ``controller``.
_KEYWORDS = {call: tuple(a["name"] for a in _core.RUN_ARGUMENTS if a[call] and a["name"] != "controller")
             for call in ("simulate", "simulate_batch")}
#: The per-run parameter overrides ({keyword: (N,) values}).
_OVERRIDES = tuple(a["name"] for a in _core.RUN_ARGUMENTS if a["vary"] == "dict")


def _run_arguments(call: Literal["simulate", "simulate_batch"], given: Mapping[str, Any]) -> dict[str, Any]:
    """The keyword arguments ``_core.<call>`` takes, from a wrapper's own (its ``locals()``): the wrappers
    forward every run argument by the table, so none is written out twice."""
    return {name: given[name] for name in _KEYWORDS[call]}


def run_metrics(arrays: Mapping[str, NDArray[Any]], dt_control: float,
            skip: float | None = None) -> dict[str, NDArray[np.float64]]:
    """Tracking errors of N runs after the first ``skip`` seconds, vectorised
    over the runs: what :meth:`SimResult.metrics` gives for one run (N = 1)
    and :func:`pneuctl.sweep.batch_metrics` for a batch.

    Args:
        arrays: (N, T) traces with a common time base (``t``, ``x``, ``x_d``,
            ``f``, ``f_d``, ``k``, ``k_d``, ``saturated``, ``infeasible``,
            and ``k_true`` on fidelity runs).
        dt_control: the spacing of the recorded samples, s.
        skip: settling time left out, s (default: 1 s, or half the run
            when the run is shorter than 2 s).

    Returns:
        {name: (N,) array}: rms_x, max_x (m; NaN in force control), rms_f,
        max_f (N), rms_k, max_k (N/m), rms_k_rel (RMS stiffness error over
        the mean demand), time_saturated and time_infeasible (s, over the
        whole run); with ``k_true`` also rms_k_true and rms_k_true_rel (the
        true plant's stiffness against the demand).
    """
    a = arrays
    if "t" not in a or a["t"].shape[1] == 0:
        raise _core.InputError("no samples were recorded (record_every = 0): only final_state is known")
    t = a["t"][0]
    skip = min(1.0, 0.5 * float(t[-1])) if skip is None else _core._real(skip, "skip")
    sel = t >= skip
    if not np.isfinite(skip) or not np.any(sel):
        raise _core.InputError(f"argument skip = {skip:.6g} is invalid: must be < the run length "
                               f"{float(t[-1]):.6g} s")

    def rms(e: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.asarray(np.sqrt(np.mean(e * e, axis=1)))

    # t rises, so the kept samples are a suffix: slices keep every row C-contiguous, and numpy then sums
    # each row pairwise, as it sums one run's 1-D array (a boolean mask would give an F-ordered copy).
    i0 = int(np.argmax(sel))
    nan = np.full(a["t"].shape[0], np.nan)
    ex = a["x"][:, i0:] - a["x_d"][:, i0:]
    ef = a["f"][:, i0:] - a["f_d"][:, i0:]
    ek = a["k"][:, i0:] - a["k_d"][:, i0:]
    has_x = np.all(np.isfinite(ex), axis=1)
    mean_kd = np.mean(np.abs(a["k_d"][:, i0:]), axis=1)

    def rel(e: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.asarray(np.divide(e, mean_kd, out=nan.copy(), where=mean_kd > 0))

    rms_k = rms(ek)
    out = {
        "rms_x": np.where(has_x, rms(ex), nan),
        "max_x": np.where(has_x, np.max(np.abs(ex), axis=1), nan),
        "rms_f": rms(ef),
        "max_f": np.max(np.abs(ef), axis=1),
        "rms_k": rms_k,
        "max_k": np.max(np.abs(ek), axis=1),
        "rms_k_rel": rel(rms_k),
        "time_saturated": np.count_nonzero(a["saturated"], axis=1).astype(np.float64) * dt_control,
        "time_infeasible": np.count_nonzero(a["infeasible"], axis=1).astype(np.float64) * dt_control,
    }
    if a.get("k_true") is not None:
        rms_k_true = rms(a["k_true"][:, i0:] - a["k_d"][:, i0:])
        out |= {"rms_k_true": rms_k_true, "rms_k_true_rel": rel(rms_k_true)}
    return out


@dataclass(frozen=True)
class SimResult:
    """A sampled closed-loop trajectory: one entry per controller sample,
    taken at the sample instant, before the command it produced acts.

    Attributes (numpy arrays of equal length, SI units):
        t (s), x (m), v (m/s), p_a and p_b (Pa absolute), x_d (m; NaN in
        force control), f and f_d (N), k and k_d (N/m), k_min and k_max (the
        feasible band at (x, F_d), N/m), area_a and area_b (commanded signed
        valve areas, m^2, as applied), mdot_a and mdot_b (allocated inflows,
        kg/s), f_env (true wall force, N), x_meas, v_meas, f_meas (what the
        controller measured: encoder, velocity estimate, load cell),
        f_env_peak (the largest wall force over the plant steps from this
        sample to the next, N: an impact's true peak, which the samples
        miss) and contact_losses (the contact losses among those steps),
        saturated and infeasible (bool flags).
        final_state: plant state after the last command.
        dt_control: the spacing of the recorded samples, s (the controller
            period times ``record_every``).
        t_a, t_b, z, k_true: with a ``fidelity`` option on (else None): the
            chamber temperatures (K), the LuGre bristle deflection (m; 0
            without LuGre) and the true plant's instantaneous stiffness
            -dF/dx at fixed chamber masses (and entropies, with the energy
            equation), N/m, beside ``k``, the stiffness (18) the controller
            computes from the measured state (they agree on the paper's plant).

    Results pickle and copy like any dataclass of numpy arrays.
    """

    t: F64
    x: F64
    v: F64
    p_a: F64
    p_b: F64
    x_d: F64
    f: F64
    f_d: F64
    k: F64
    k_d: F64
    k_min: F64
    k_max: F64
    area_a: F64
    area_b: F64
    mdot_a: F64
    mdot_b: F64
    f_env: F64
    x_meas: F64
    v_meas: F64
    f_meas: F64
    f_env_peak: F64
    contact_losses: F64
    saturated: Flags
    infeasible: Flags
    final_state: tuple[float, float, float, float]
    dt_control: float
    meta: dict[str, Any] = field(default_factory=dict)
    t_a: F64 | None = None
    t_b: F64 | None = None
    z: F64 | None = None
    k_true: F64 | None = None

    @classmethod
    def _from_core(cls, d: Mapping[str, Any], dt_control: float, meta: dict[str, Any] | None = None) -> SimResult:
        # The fields are set on the instance's __dict__ directly: a frozen
        # dataclass's __init__ sets each of its 27 fields through
        # object.__setattr__, half of a short simulate() call's fixed cost.
        # The instance is the same (equality, repr, pickling and
        # dataclasses.replace see the same fields).
        obj = object.__new__(cls)
        fields = {k: d[k] for k in _ARRAYS}
        fields["final_state"] = tuple(d["final_state"])
        fields["dt_control"] = dt_control
        fields["meta"] = dict(meta or {})
        for k in _EXTENDED:
            fields[k] = d.get(k)
        obj.__dict__.update(fields)
        return obj

    def __len__(self) -> int:
        return len(self.t)

    def __repr__(self) -> str:
        span = f"t = {self.t[0]:g} .. {self.t[-1]:g} s" if len(self.t) else "no samples recorded"
        return (f"SimResult({len(self.t)} samples, {span}, every {self.dt_control:g} s, "
                f"final_state={tuple(round(v, 6) for v in self.final_state)})")

    def metrics(self, skip: float | None = None) -> dict[str, float]:
        """Tracking errors after the first ``skip`` seconds.

        Args:
            skip: settling time left out, s (default: 1 s, or half the run
                when the run is shorter than 2 s).

        Returns:
            dict with rms_x, max_x (m; NaN in force control), rms_f, max_f
            (N), rms_k, max_k (N/m), rms_k_rel (RMS stiffness error over the
            mean demand), time_saturated and time_infeasible (s, over the
            whole run); on a fidelity run also rms_k_true and rms_k_true_rel
            (the true plant's stiffness against the demand).
        """
        one = run_metrics({k: v[np.newaxis] for k, v in self.arrays().items()}, self.dt_control, skip)
        return {k: float(v[0]) for k, v in one.items()}

    def plot(self, title: str = "", path: str | os.PathLike[str] | None = None, **options: Any) -> Figure | None:
        """Position, force and stiffness panels like the paper's figures
        (desired dashed, actual solid, feasible band shaded), each above its
        tracking error; written to ``path`` if given, else the matplotlib
        Figure is returned. ``options`` go to
        [`plot_result`][pneuctl.plotting.plot_result] (``steady_from``,
        ``band_edge``, ``notes``, ...)."""
        from .plotting import plot_result

        return plot_result(self, title, path, **options)

    def arrays(self) -> dict[str, NDArray[Any]]:
        """The trajectory as a dict of arrays (for numpy.savez, pandas, ...),
        with the fidelity columns when the run has them."""
        out = {k: getattr(self, k) for k in _ARRAYS}
        return out | {k: getattr(self, k) for k in _EXTENDED if getattr(self, k) is not None}


def simulate(
    params: ActuatorParams,
    controller: SlidingModeController | FourWayForceController,
    *,
    duration: float,
    x_ref: Reference | float | None = None,
    f_ref: Reference | float | None = None,
    force_law: ContactForceLaw | ImpedanceLaw | None = None,
    k_ref: Reference | float | None = None,
    position: PositionController | None = None,
    dt_control: float = 1e-3,
    substeps: int = 10,
    state: Any = None,
    f_ext: Reference | float | None = None,
    wall: Any = None,
    sensors: Sensors | None = None,
    valve_time_constant: float | None = None,
    fidelity: Fidelity | None = None,
    record_every: int = 1,
) -> SimResult:
    """Run plant and controllers in Rust (GIL released) and sample the loop.

    Every ``dt_control`` seconds the controller reads the plant state, the
    position loop (if ``x_ref``) turns the position reference into (F_d,
    dF_d), the sliding-mode controller turns (F_d, dF_d, K_d, dK_d) into
    valve areas, and those are held over ``substeps`` RK4 steps of
    ``dt_control / substeps`` (zero-order hold).

    The run works on copies: the controller, the laws and the sensors
    passed in are not changed (the sensors start afresh from their seed).
    Ctrl-C stops it within a few milliseconds (KeyboardInterrupt). A run
    takes at most 1e9 controller samples, 1e5 substeps per sample and 1e10
    plant steps in all; longer ones are refused before they start.

    Args:
        params: the plant's parameters (the controller carries its own model).
        controller: the inner controller: the proposed force/stiffness
            SlidingModeController, or the baseline's FourWayForceController.
        duration: simulated time, s (whole controller samples).
        x_ref: position reference, m (position control), or
        f_ref: force reference, N (force control), or
        force_law: a contact law (ContactForceLaw, ImpedanceLaw); exactly one of the three.
        k_ref: stiffness reference, N/m (required in mode "track").
        position: the outer loop (default: PositionController(controller.params, lam=20)).
        dt_control: controller period, s (default 1e-3, 1 kHz).
        substeps: RK4 steps per controller period (default 10).
        state: initial plant state (default: at rest at x = 0, F = 0).
        f_ext: external load on the plant, N (opposing +x).
        wall: (x_wall m, k_env N/m, b_env N s/m), or a moving wall
            (x_wall, k_env, b_env, amplitude m, freq Hz): a unilateral wall.
        sensors: sampled, noisy sensors (default: the controller sees the true state).
        valve_time_constant: valve spool lag τ, s (default: ideal valves).
        fidelity: the plant's options beyond the paper's model (a
            :class:`Fidelity`; default None: the paper's plant, bitwise as
            without the argument). The controller keeps its own model:
            give it the valve law with ``SlidingModeController(...,
            iso6358=...)``. The result then has ``t_a``, ``t_b``, ``z``,
            ``k_true``.
        record_every: keep every k-th controller sample (default 1: all;
            0: none, only ``final_state``).

    Returns:
        SimResult

    Warns:
        PneuctlWarning: x_ref leaves the stroke (a unit slip, most likely).
    """
    d = _core.simulate(params, controller, **_run_arguments("simulate", locals()))
    return SimResult._from_core(d, float(d["dt_sample"]))


class RunIndexError(_core.InputError, IndexError):
    """A run index outside the batch: an InputError, and an IndexError so
    that iterating a batch by index stops there."""


@dataclass(frozen=True)
class BatchResult:
    """N closed-loop runs stacked: every trajectory attribute of
    :class:`SimResult` as an (N, T) array (``t`` too), ``final_state`` as
    (N, 4). ``batch[i]`` is run i as a :class:`SimResult`.
    """

    arrays: dict[str, NDArray[Any]]
    final_state: F64
    dt_control: float

    if TYPE_CHECKING:
        # Typed for mypy: __getattr__ gives these (N, T) flags, the other
        # traces are float64.
        @property
        def saturated(self) -> Flags: ...
        @property
        def infeasible(self) -> Flags: ...

    def __len__(self) -> int:
        return int(self.final_state.shape[0])

    def __repr__(self) -> str:
        t = self.arrays.get("t")
        samples = 0 if t is None else t.shape[1]
        return f"BatchResult({len(self)} runs x {samples} samples, every {self.dt_control:g} s)"

    def __getattr__(self, name: str) -> F64:
        arrays: dict[str, F64] = self.__dict__.get("arrays", {})
        if name in arrays:
            return arrays[name]
        raise AttributeError(name)

    def __getitem__(self, i: int) -> SimResult:
        """Run ``i`` (an integer, negative from the end) as a SimResult;
        PneuctlTypeError for anything else, IndexError (also an
        InputError) outside [-N, N)."""
        try:
            if isinstance(i, (bool, np.bool_)):
                raise TypeError
            i = operator.index(i)  # an array (even of one integer) has no single index
        except TypeError:
            raise _core.PneuctlTypeError(
                f"argument 'i': expected an integer run index, got {type(i).__name__}") from None
        n = len(self)
        if not -n <= i < n:
            raise RunIndexError(f"argument i = {i} is invalid: must be within [-{n}, {n}) (the batch has {n} runs)")
        d = {k: v[i] for k, v in self.arrays.items()}
        d["final_state"] = tuple(float(x) for x in self.final_state[i])
        return SimResult._from_core(d, self.dt_control)


def _overrides(d: Any, name: str) -> dict[str, Any] | None:
    """Per-run parameter overrides {name: (N,) values}; a non-dict raises
    PneuctlTypeError naming the argument (the values go through the core's
    array intake)."""
    if d is None:
        return None
    if not isinstance(d, dict):
        raise _core.PneuctlTypeError(
            f"argument '{name}': expected a dict of parameter name -> (N,) values, got {type(d).__name__}")
    return d


def simulate_batch(
    params: ActuatorParams,
    controller: Any,
    *,
    duration: float,
    x_ref: Any = None,
    f_ref: Any = None,
    force_law: Any = None,
    k_ref: Any = None,
    position: PositionController | None = None,
    dt_control: float = 1e-3,
    substeps: int = 10,
    states: Any = None,
    plant: dict[str, Any] | None = None,
    model: dict[str, Any] | None = None,
    k: Any = None,
    phi: Any = None,
    f_ext: Any = None,
    wall: Any = None,
    walls: Any = None,
    sensors: Any = None,
    seeds: Any = None,
    valve_time_constant: Any = None,
    fidelity: Any = None,
    record_every: int = 1,
    n: int | None = None,
    threads: int | None = None,
    simd: str | None = None,
) -> BatchResult:
    """Run N independent closed loops in parallel over cores (rayon, GIL
    released); each run is bitwise what :func:`simulate` gives alone.

    Shared arguments are as in :func:`simulate`. Per-run ones (all of the
    same length N; ``n`` gives N when none is per-run):

    Args:
        controller: one controller for every run, or a list of N
            (SlidingModeController and FourWayForceController may mix).
        force_law: one contact law, or a list of N (each run gets its own copy).
        states: (N, 4) initial states.
        plant: {parameter keyword: (N,) values} overriding ``params`` per run.
        model: {parameter keyword: (N,) values} overriding the controller's
            model per run (the default position loop follows it).
        k, phi: (N, 2) robustness gains / boundary layers per run.
        walls: (N, 3) walls (x_wall, k_env, b_env), or (N, 5) moving walls
            (with amplitude, freq) per run.
        x_ref, f_ref, k_ref, f_ext: a Reference or number shared by all
            runs, or a list of N of them.
        sensors: one Sensors, or a list of N (None entries: exact sensing).
        seeds: (N,) integer noise seeds replacing the sensors' seed per run.
        valve_time_constant: one τ (s) or (N,) values.
        fidelity: one :class:`Fidelity` for every run, or a list of N
            (None entries: the paper's plant); when any run has an option
            on, every run's trace has ``t_a``, ``t_b``, ``z``, ``k_true``
            (constant temperatures and Eq. (18) for the paper's plant).
        record_every: keep every k-th sample (default 1; 0: only the final
            states, for sweeps that need no trajectories).
        threads: worker threads, 1 to 1024 (default: one per core).
        simd: how the runs are stepped: ``"scalar"`` (one at a time),
            ``"sse2"``, ``"avx2"`` or ``"avx512"`` (runs side by side in SIMD
            lanes, 4, 8 or 16 at a time), or ``"auto"``; default: the
            ``PNEUCTL_SIMD`` environment variable, else the widest this CPU
            has (:func:`pneuctl.simd_paths`). Every path gives bitwise the
            same results.

    Array arguments may be any real array-likes (lists, ints, float32,
    strided or misaligned buffers); shared references and sampled tables
    are shared between the runs, not copied. At most 1e6 runs and 2e7
    recorded samples in all per call (:func:`pneuctl.sweep` goes further).
    Ctrl-C stops every run within a few milliseconds (KeyboardInterrupt).

    Returns:
        BatchResult
    """
    kw = _run_arguments("simulate_batch", locals())
    for name in _OVERRIDES:
        kw[name] = _overrides(kw[name], name)
    d: dict[str, Any] = dict(_core.simulate_batch(params, controller, **kw))
    fs = d.pop("final_state")
    dt_sample = float(d.pop("dt_sample"))
    return BatchResult(arrays=d, final_state=fs, dt_control=dt_sample)
