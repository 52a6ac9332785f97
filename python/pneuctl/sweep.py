"""Sweeps of many closed-loop runs on any executor: :func:`sweep`.

:func:`pneuctl.simulate_batch` runs up to 1e6 runs on the cores of one
process. :func:`sweep` splits a larger set of runs into chunks, runs each
chunk with ``simulate_batch`` on a worker of an executor (a process pool, a
thread pool, a Dask cluster, Ray), reduces it there (final states, metrics,
or your own function) and streams the reductions back as chunks finish, so
that 1e8 runs need neither one machine nor the memory of 1e8 traces.

The executor is anything that runs a function elsewhere:

- ``None``: in this process, one chunk after the other, each on every core
  (simulate_batch's own threads);
- a :class:`concurrent.futures.Executor`: ``ThreadPoolExecutor`` (the runs
  release the GIL), ``ProcessPoolExecutor``, Dask's
  ``Client.get_executor()``, Ray's ``RayExecutor`` where your Ray has one;
- a ``dask.distributed.Client`` (its ``get_executor(pure=False)`` is used);
- a pool with ``apply_async`` (``multiprocessing.Pool``,
  ``ray.util.multiprocessing.Pool``).

pneuctl never imports an engine: it calls the methods of the object it is
given. Every pneuctl object pickles with its whole state, so any of them
ships to a worker.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import importlib
import inspect
import math
import operator
import os
import re
import sys
import tempfile
import threading
import time
import uuid
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from . import _core
from ._core import ActuatorParams
from .sim import BatchResult, SimResult, run_metrics, simulate_batch

if TYPE_CHECKING:  # the frames extra; pneuctl imports neither unless to_pandas/to_xarray is called
    import pandas as pd
    import xarray as xr

__all__ = ["SweepResult", "auto_chunk_size", "batch_metrics", "chunk_bounds", "run_seeds", "sweep"]

#: simulate_batch's run arguments by how they may vary per run, from their one definition
#: (``_core.RUN_ARGUMENTS``): the run arguments after ``controller``.
_VARY = {a["name"]: a["vary"] for a in _core.RUN_ARGUMENTS if a["simulate_batch"] and a["name"] != "controller"}
#: Per-run array arguments: N rows along axis 0.
_ROWS = tuple(k for k, v in _VARY.items() if v == "rows")
#: Arguments that are per run when given as a list (or a tuple) of N, shared otherwise.
_LISTS = tuple(k for k, v in _VARY.items() if v == "list")
#: Per-run parameter overrides: {keyword: (N,) values}.
_DICTS = tuple(k for k, v in _VARY.items() if v == "dict")
#: One number shared, or an (N,) array of them per run.
_VALUES = tuple(k for k, v in _VARY.items() if v == "values")
#: Arguments shared by every run, and how the batch runs (n, threads, simd).
_SHARED = tuple(k for k, v in _VARY.items() if v in ("shared", "batch"))
_KNOWN = frozenset(_VARY)
# Every keyword of simulate_batch has its place above (checked by the tests).
_BATCH_KEYWORDS = frozenset(inspect.signature(simulate_batch).parameters) - {"params", "controller"}
_REDUCTIONS = ("trace", "final", "metrics")
_STATE = ("x", "v", "p_a", "p_b")

#: Auto chunk size: plant steps of work per chunk, at least (the per-chunk
#: overhead, a few ms, stays ~1 %) and at most (about 1-2 s on one core here:
#: chunks stream back, and the last ones balance across workers).
CHUNK_STEPS_MIN = 2_000_000
CHUNK_STEPS_MAX = 25_000_000
#: Auto chunk size: at least this many chunks per worker (load balance, progress).
CHUNKS_PER_WORKER = 4
#: Most recorded samples one chunk keeps while it is reduced (all 24 channels:
#: ~48 MB per chunk on its worker).
CHUNK_RECORDED_MAX = 250_000
#: Most runs one sweep takes (its outputs are allocated per run in the caller).
MAX_SWEEP_RUNS = 10_000_000_000
#: Most chunks one sweep cuts its runs into (each costs ~0.1-10 ms of overhead).
MAX_CHUNKS = 1_000_000
#: Most bytes of per-run results (final states, metrics, seeds) one sweep
#: keeps in the caller's memory: a larger sweep is refused before any work.
MAX_KEPT_BYTES = 8 * 2**30
#: The keys of :func:`batch_metrics` (and of :meth:`SimResult.metrics`).
METRIC_NAMES = ("rms_x", "max_x", "rms_f", "max_f", "rms_k", "max_k", "rms_k_rel", "time_saturated",
                "time_infeasible")
#: reduce="trace" keeps every trace in the caller's memory: at most this many
#: recorded samples in all (~19 GB of the 24 channels).
MAX_TRACE_SAMPLES = 100_000_000


# ------------------------------------------------------------------------------------------------ results

@dataclass(frozen=True)
class SweepResult(BatchResult):
    """What :func:`sweep` returns: a :class:`BatchResult` (with
    ``reduce="trace"`` the traces are bitwise those of one
    ``simulate_batch`` call over every run) plus what the reduction kept.

    Attributes:
        arrays: the (N, T) traces (``reduce="trace"``; empty otherwise).
        final_state: (N, 4) final plant states ("trace", "final",
            "metrics"; a callable reduction keeps only what it returns:
            (N, 0)).
        dt_control: the spacing of the recorded samples, s.
        reduce: "trace", "final", "metrics" or "callable".
        metrics: ``reduce="metrics"``: {name: (N,) float64 array} as
            :meth:`SimResult.metrics` gives per run (the keys of
            :data:`METRIC_NAMES`); an empty dict otherwise.
        value: a callable reduction's results concatenated in run order.
        overrides: the numeric per-run arguments as {column: (N,) array}
            (``plant.mass``, ``model.damping``, ``k1``, ``phi2``, ``x0``,
            ``wall_k_env``, ``valve_time_constant``, ``seed``, ...), and the
            class of per-run controllers and laws (``controller``,
            ``force_law``): the columns of :meth:`to_pandas`.
        chunks: (start, stop) of every chunk, in run order.
        chunk_seconds: each chunk's wall time on its worker, s.
        elapsed: the sweep's wall time, s.
        workers: the worker count the chunk size was chosen for.
    """

    reduce: str = "trace"
    metrics: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    value: Any = None
    overrides: dict[str, np.ndarray] = field(default_factory=dict)
    chunks: tuple[tuple[int, int], ...] = ()
    chunk_seconds: np.ndarray = field(default_factory=lambda: np.zeros(0))
    elapsed: float = 0.0
    workers: int = 1

    def __repr__(self) -> str:
        t = self.arrays.get("t")
        samples = f" x {t.shape[1]} samples" if t is not None else ""
        return (f"SweepResult({len(self)} runs{samples}, reduce={self.reduce!r}, {len(self.chunks)} chunks, "
                f"{self.elapsed:.3g} s)")

    def __getitem__(self, i: int) -> SimResult:
        if "t" not in self.arrays:
            raise _core.InputError(f"run {i}: no trace kept (reduce={self.reduce!r}); use reduce='trace'")
        return super().__getitem__(i)

    def _per_run(self, skip: float | None) -> dict[str, np.ndarray]:
        """Metrics (kept, or computed from the traces), final states and a
        callable's dict of per-run columns: {column: (N,) array}."""
        cols: dict[str, np.ndarray] = {}
        if self.metrics:
            cols |= self.metrics
        elif "t" in self.arrays and self.arrays["t"].shape[1] > 0:
            cols |= batch_metrics(self, skip)
        for j, name in enumerate(_STATE[:self.final_state.shape[1]]):
            cols[f"{name}_final"] = self.final_state[:, j]
        if isinstance(self.value, dict):
            cols |= {k: np.asarray(v) for k, v in self.value.items()
                     if np.ndim(v) == 1 and len(v) == len(self)}
        return cols

    def to_pandas(self, skip: float | None = None) -> pd.DataFrame:
        """One row per run: the per-run overrides, then the metrics (kept by
        ``reduce="metrics"``, or computed from the traces after ``skip``
        seconds), the final state and a callable's dict of per-run values.

        Returns:
            pandas.DataFrame, indexed by run.

        Raises:
            PneuctlError (and ImportError): pandas is not installed.
        """
        pd_ = _optional("pandas", "to_pandas")
        df: pd.DataFrame = pd_.DataFrame({**self.overrides, **self._per_run(skip)})
        df.index.name = "run"
        return df

    def to_xarray(self, skip: float | None = None) -> xr.Dataset:
        """The sweep as an ``xarray.Dataset``: each trace channel a variable
        of dims (run, time) (time: the sample instants, s), the final state
        (run, state), metrics and a callable's per-run values (run,), every
        per-run override a coordinate along ``run``.

        Every variable and coordinate pneuctl knows carries ``units`` (SI,
        "1" for a ratio, a count or a flag, "" for a label) and a
        ``long_name`` (so plots label their axes); a callable's own values
        carry a ``long_name`` only. Override coordinates have plain names,
        usable as attributes and as ``sel`` keywords: ``plant.mass`` is
        ``mass``, ``model.mass`` is ``model_mass``; the original column name
        is their ``path`` attribute (:meth:`to_pandas` keeps it as the
        column name).

        Raises:
            PneuctlError (and ImportError): xarray is not installed.
        """
        xr_ = _optional("xarray", "to_xarray")
        data: dict[str, Any] = {}
        coords: dict[str, Any] = {"run": ("run", np.arange(len(self)), _attrs("run"))}
        if "t" in self.arrays:
            coords["time"] = ("time", self.arrays["t"][0] if len(self) else np.zeros(0), _attrs("t"))
            data |= {k: (("run", "time"), v, _attrs(k)) for k, v in self.arrays.items() if k != "t"}
        per_run = self._per_run(skip)
        data |= {k: ("run", v, _attrs(k)) for k, v in per_run.items() if not k.endswith("_final")}
        if self.final_state.shape[1]:
            data["final_state"] = (("run", "state"), self.final_state,
                                   {"long_name": "final plant state", "units": "m, m/s, Pa, Pa (see state_units)"})
            coords["state"] = ("state", list(_STATE), {"long_name": "plant state", "units": ""})
            coords["state_units"] = ("state", [_attrs(k)["units"] for k in _STATE],
                                     {"long_name": "unit of each plant state", "units": ""})
        for k, v in self.overrides.items():
            name = _coord_name(k)
            if name in data or name in coords:  # plant.area_a beside the trace channel area_a
                name = k.replace(".", "_")
            coords[name] = ("run", v, {**_attrs(k), "path": k})
        ds: xr.Dataset = xr_.Dataset(data, coords=coords, attrs={"dt_control": self.dt_control, "reduce": self.reduce})
        return ds


#: units and long_name of the result columns pneuctl makes (traces, metrics, overrides).
_COLUMN_ATTRS: dict[str, tuple[str, str]] = {
    "run": ("1", "run index"),
    "t": ("s", "time"),
    "x": ("m", "piston position"),
    "v": ("m/s", "piston velocity"),
    "p_a": ("Pa", "chamber a pressure (absolute)"),
    "p_b": ("Pa", "chamber b pressure (absolute)"),
    "x_d": ("m", "desired position"),
    "f": ("N", "actuator force"),
    "f_d": ("N", "desired force"),
    "k": ("N/m", "actuator stiffness, Eq. (18)"),
    "k_d": ("N/m", "desired stiffness"),
    "k_min": ("N/m", "feasible stiffness band, lower edge"),
    "k_max": ("N/m", "feasible stiffness band, upper edge"),
    "area_a": ("m^2", "commanded signed valve area, chamber a"),
    "area_b": ("m^2", "commanded signed valve area, chamber b"),
    "mdot_a": ("kg/s", "allocated mass inflow, chamber a"),
    "mdot_b": ("kg/s", "allocated mass inflow, chamber b"),
    "f_env": ("N", "wall force"),
    "x_meas": ("m", "measured position (encoder)"),
    "v_meas": ("m/s", "measured velocity (estimate)"),
    "f_meas": ("N", "measured force (load cell)"),
    "f_env_peak": ("N", "peak wall force until the next sample"),
    "contact_losses": ("1", "contact losses until the next sample"),
    "saturated": ("1", "a valve saturated (flag)"),
    "infeasible": ("1", "stiffness demand outside the feasible band (flag)"),
    "t_a": ("K", "chamber a temperature"),
    "t_b": ("K", "chamber b temperature"),
    "z": ("m", "LuGre bristle deflection"),
    "k_true": ("N/m", "true plant stiffness -dF/dx"),
    "rms_x": ("m", "RMS position error"),
    "max_x": ("m", "largest position error"),
    "rms_f": ("N", "RMS force error"),
    "max_f": ("N", "largest force error"),
    "rms_k": ("N/m", "RMS stiffness error"),
    "max_k": ("N/m", "largest stiffness error"),
    "rms_k_rel": ("1", "RMS stiffness error / mean |K_d|"),
    "time_saturated": ("s", "time with a valve saturated"),
    "time_infeasible": ("s", "time with the stiffness demand infeasible"),
    "x0": ("m", "initial position"),
    "v0": ("m/s", "initial velocity"),
    "p_a0": ("Pa", "initial chamber a pressure (absolute)"),
    "p_b0": ("Pa", "initial chamber b pressure (absolute)"),
    "k1": ("N/s", "robustness gain k1 (force)"),
    "k2": ("N/(m s)", "robustness gain k2 (stiffness)"),
    "phi1": ("N", "boundary layer phi1 (force)"),
    "phi2": ("N/m", "boundary layer phi2 (stiffness)"),
    "wall_x": ("m", "wall position"),
    "wall_k_env": ("N/m", "wall stiffness K_env"),
    "wall_b_env": ("N s/m", "wall damping B_env"),
    "wall_amplitude": ("m", "wall motion amplitude"),
    "wall_freq": ("Hz", "wall motion frequency"),
    "valve_time_constant": ("s", "valve spool time constant"),
    "seed": ("1", "sensor noise seed"),
    "controller": ("", "controller (class and mode)"),
    "force_law": ("", "contact force law (class)"),
}


def _param_attrs() -> dict[str, tuple[str, str]]:
    """units and long_name of every ActuatorParams keyword, from its declaration."""
    out: dict[str, tuple[str, str]] = {}
    for f in ActuatorParams.fields():
        unit = str(f.get("unit", ""))
        out[str(f["name"])] = ("1" if unit in ("", "-", "1") else unit, str(f.get("doc", f["name"])))
    return out


def _attrs(column: str) -> dict[str, str]:
    """{"units", "long_name"} of a result column; a column pneuctl does not
    know (a callable's) gets its name as long_name and no units."""
    if column in _COLUMN_ATTRS:
        unit, name = _COLUMN_ATTRS[column]
        return {"units": unit, "long_name": name}
    if column.endswith("_final") and column[:-6] in _STATE:
        unit, name = _COLUMN_ATTRS[column[:-6]]
        return {"units": unit, "long_name": f"final {name}"}
    prefix, _, key = column.partition(".")
    if prefix in _DICTS and key:
        unit, name = _param_attrs().get(key, ("", key))
        return {"units": unit, "long_name": name if prefix == "plant" else f"controller model's {name}"}
    return {"long_name": column}


def _coord_name(column: str) -> str:
    """An override column as a plain coordinate name: ``plant.mass`` -> ``mass``, ``model.mass`` -> ``model_mass``."""
    prefix, _, key = column.partition(".")
    if prefix == "plant" and key:
        return key
    if prefix == "model" and key:
        return f"model_{key}"
    return column


class _MissingDependency(_core.PneuctlError, ImportError):
    """An optional library a method needs is not installed."""


def _optional(module: str, what: str) -> Any:
    try:
        return importlib.import_module(module)
    except ImportError as e:
        raise _MissingDependency(f"{what}() needs {module}: pip install {module}") from e


def batch_metrics(batch: BatchResult, skip: float | None = None) -> dict[str, np.ndarray]:
    """:meth:`SimResult.metrics` of every run of a batch at once, vectorised
    over the runs (equal, bitwise, to calling it run by run).

    Args:
        batch: a BatchResult with traces (record_every >= 1).
        skip: settling time left out, s (default: 1 s, or half the run when
            the run is shorter than 2 s).

    Returns:
        {name: (N,) array} with the keys of :meth:`SimResult.metrics`.
    """
    return run_metrics(batch.arrays, batch.dt_control, skip)


#: The metrics of a fidelity run only, and what they equal on the paper's plant (whose true stiffness is the
#: Eq. (18) stiffness the batch records as k_true: bitwise the same numbers).
_TRUE_STIFFNESS_METRICS = {"rms_k_true": "rms_k", "rms_k_true_rel": "rms_k_rel"}


def _true_stiffness_everywhere(dst: dict[str, np.ndarray] | None, src: Mapping[str, np.ndarray],
                               ) -> tuple[dict[str, np.ndarray] | None, Mapping[str, np.ndarray]]:
    """The kept metrics and a chunk's with the same keys when only some chunks have fidelity runs: a chunk of
    the paper's plant alone gets the true-stiffness metrics one batch over every run would give it."""
    if dst is None:
        return dst, src
    if set(_TRUE_STIFFNESS_METRICS) <= set(src) and not set(_TRUE_STIFFNESS_METRICS) <= set(dst):
        dst = dst | {k: dst[v].copy() for k, v in _TRUE_STIFFNESS_METRICS.items()}
    elif set(_TRUE_STIFFNESS_METRICS) <= set(dst) and not set(_TRUE_STIFFNESS_METRICS) <= set(src):
        src = {**src, **{k: src[v] for k, v in _TRUE_STIFFNESS_METRICS.items()}}
    return dst, src


#: A fidelity run's extra trace columns. A batch has them for every run when any run has a fidelity; a run of
#: the paper's plant there records its plant's temperature T as T_a and T_b, no bristle state (z = 0) and the
#: Eq. (18) stiffness as the true one (k_true = k, bitwise).
_EXTENDED_TRACE = ("t_a", "t_b", "z", "k_true")


def _paper_plant_columns(arrays: Mapping[str, np.ndarray], temperature: np.ndarray) -> dict[str, np.ndarray]:
    """The extended columns of runs of the paper's plant, as one batch over every run would record them."""
    k = np.asarray(arrays["k"])
    t = np.broadcast_to(np.asarray(temperature, dtype=np.float64)[:, None], k.shape).copy()
    return {"t_a": t, "t_b": t.copy(), "z": np.zeros_like(k), "k_true": k.copy()}


def _extended_everywhere(dst: dict[str, np.ndarray] | None, src: Mapping[str, np.ndarray],
                         temperature: np.ndarray, a: int, b: int,
                         ) -> tuple[dict[str, np.ndarray] | None, Mapping[str, np.ndarray]]:
    """The kept traces and a chunk's with the same columns when only some chunks have fidelity runs
    (``temperature``: every run's plant T, K, filled up to run ``b``; the chunk is runs a..b-1)."""
    if dst is None:
        return dst, src
    has_src, has_dst = set(_EXTENDED_TRACE) <= set(src), set(_EXTENDED_TRACE) <= set(dst)
    if has_src and not has_dst:
        dst = dst | _paper_plant_columns(dst, temperature)
    elif has_dst and not has_src:
        src = {**src, **_paper_plant_columns(src, temperature[a:b])}
    return dst, src


def _run_temperatures(params: ActuatorParams, kwargs: Mapping[str, Any], n: int) -> np.ndarray:
    """Each run's plant temperature T, K: a per-run ``plant`` override's, else the sweep's parameters'."""
    plant = kwargs.get("plant")
    t = plant.get("temperature", params.temperature) if isinstance(plant, Mapping) else params.temperature
    return np.broadcast_to(np.asarray(t, dtype=np.float64), (n,)).copy()


# ------------------------------------------------------------------------------------------------ seeds, chunks

def integer_argument(v: Any, name: str, lo: int, hi: int) -> int:
    """``v`` as a Python int within [lo, hi], else the project's error naming ``name`` and the bound."""
    if isinstance(v, (bool, np.bool_)):
        raise _core.PneuctlTypeError(f"argument '{name}': expected an integer, got bool")
    try:
        i = operator.index(v)
    except TypeError:
        raise _core.PneuctlTypeError(f"argument '{name}': expected an integer, got {type(v).__name__}") from None
    if not lo <= i <= hi:
        raise _core.InputError(f"argument {name} = {i} is invalid: must be within [{lo}, {hi}]")
    return i


def _seed(seed: Any, name: str = "seed") -> int:
    """A base noise seed: an integer in [0, 2**64) (what numpy's SeedSequence and the sensors take)."""
    return integer_argument(seed, name, 0, 2**64 - 1)


def run_seeds(seed: int, start: int, stop: int) -> list[int]:
    """The noise seeds of runs ``start .. stop - 1`` of a sweep with base
    seed ``seed``: run i gets ``SeedSequence(seed).spawn(N)[i]``'s first
    64-bit word (numpy's ``SeedSequence(seed, spawn_key=(i,))``), whatever
    the chunk or worker it runs on. Python ints in [0, 2**64).

    Raises:
        PneuctlTypeError, InputError: ``seed`` not an integer in [0, 2**64),
            ``start``/``stop`` not integers with 0 <= start <= stop <=
            MAX_SWEEP_RUNS, or more than ``MAX_RUNS`` (1e6, a chunk's most)
            seeds asked for at once (about 10 us each).
    """
    seed = _seed(seed)
    start = integer_argument(start, "start", 0, MAX_SWEEP_RUNS)
    stop = integer_argument(stop, "stop", start, MAX_SWEEP_RUNS)
    if stop - start > _core.MAX_RUNS:
        raise _core.InputError(f"arguments start = {start}, stop = {stop} ask for {stop - start} seeds: at most "
                               f"{_core.MAX_RUNS} at once (one chunk's runs)")
    return [int(np.random.SeedSequence(seed, spawn_key=(i,)).generate_state(1, np.uint64)[0])
            for i in range(start, stop)]


def chunk_bounds(n_runs: int, chunk_size: int) -> list[tuple[int, int]]:
    """(start, stop) of each chunk of ``chunk_size`` runs (the last one shorter), in run order.

    Raises:
        PneuctlTypeError, InputError: ``n_runs`` not an integer in [0,
            MAX_SWEEP_RUNS], ``chunk_size`` not one in [1, MAX_RUNS], or
            more than MAX_CHUNKS chunks.
    """
    n_runs = integer_argument(n_runs, "n_runs", 0, MAX_SWEEP_RUNS)
    chunk_size = integer_argument(chunk_size, "chunk_size", 1, _core.MAX_RUNS)
    if math.ceil(n_runs / chunk_size) > MAX_CHUNKS:
        raise _core.InputError(f"argument chunk_size = {chunk_size} cuts {n_runs} runs into more than "
                               f"{MAX_CHUNKS:.0e} chunks: give a larger chunk_size")
    return [(a, min(a + chunk_size, n_runs)) for a in range(0, n_runs, chunk_size)]


def auto_chunk_size(n_runs: int, steps_per_run: int, recorded_per_run: int, workers: int) -> int:
    """The chunk size :func:`sweep` picks when none is given.

    ``ceil(N / (4 workers))`` (at least 4 chunks per worker, so that chunks
    stream back and the last ones balance), then kept between 2e6 and 2.5e7
    plant steps of work per chunk (``steps_per_run`` = samples x substeps:
    about 0.1 to 1-2 s on one core of this 2-core machine, so that the
    per-chunk overhead stays ~1 % and a chunk is never long), at most 2.5e5
    recorded samples per chunk when traces are kept while reducing (their
    memory on the worker), at most 1e6 runs (simulate_batch's limit) and at
    most N.
    """
    steps = max(1, steps_per_run)
    size = math.ceil(n_runs / (CHUNKS_PER_WORKER * max(1, workers)))
    size = min(size, max(1, CHUNK_STEPS_MAX // steps))
    size = max(size, math.ceil(CHUNK_STEPS_MIN / steps))
    if recorded_per_run > 0:
        size = min(size, max(1, CHUNK_RECORDED_MAX // recorded_per_run))
    return max(1, min(size, _core.MAX_RUNS, n_runs))


# ------------------------------------------------------------------------------------------------ the plan

@dataclass(frozen=True)
class _Task:
    """One chunk, as shipped to a worker (pickled)."""

    start: int
    stop: int
    params: ActuatorParams
    controller: Any
    kwargs: dict[str, Any]
    reduce: Any
    seed: int | None
    #: The sweep's stop flag: a file that appears when the sweep is interrupted or fails (see _Stop).
    flag: str = ""


@dataclass
class _Plan:
    """The runs: their count, which arguments are per run, how to slice them."""

    n: int
    size_from: str                    # the argument that gave n
    per_run: dict[str, Any]           # name -> the per-run value (list, array, dict of arrays)
    shared: dict[str, Any]
    controller_per_run: bool
    overrides: dict[str, np.ndarray]

    def task(self, params: ActuatorParams, controller: Any, a: int, b: int, reduce: Any,
             seed: int | None, flag: str) -> _Task:
        kw = dict(self.shared)
        for name, v in self.per_run.items():
            kw[name] = {k: x[a:b] for k, x in v.items()} if name in _DICTS else v[a:b]
        kw["n"] = b - a
        return _Task(a, b, params, controller[a:b] if self.controller_per_run else controller, kw, reduce, seed,
                     flag)


def _length(v: Any, name: str) -> tuple[Any, int]:
    """A per-run array argument made sliceable (lists kept, arrays as numpy) and its run count."""
    if isinstance(v, (str, bytes)) or not hasattr(v, "__len__"):
        raise _core.PneuctlTypeError(f"argument '{name}': expected per-run rows (a sequence or an array), "
                                     f"got {type(v).__name__}")
    if not isinstance(v, (list, tuple, np.ndarray)):
        v = np.asarray(v)
    if isinstance(v, np.ndarray) and v.ndim == 0:
        raise _core.InputError(f"argument '{name}': expected per-run rows, got a 0-d array")
    return v, len(v)


def _is_list(v: Any) -> bool:
    """Per-run controllers, laws, sensors, references: a list or tuple of them, as simulate_batch takes them."""
    return isinstance(v, (list, tuple))


def _label(obj: Any) -> str:
    if obj is None:
        return "None"
    mode = getattr(obj, "mode", None)
    return f"{type(obj).__name__}({mode})" if isinstance(mode, str) else type(obj).__name__


def _plan(controller: Any, kwargs: dict[str, Any]) -> _Plan:
    unknown = sorted(set(kwargs) - _KNOWN)
    if unknown:
        raise _core.PneuctlTypeError(f"sweep() got unexpected keyword argument(s) {unknown}: the keywords are "
                                     "simulate_batch's")
    if kwargs.get("duration") is None:
        raise _core.PneuctlTypeError("argument 'duration': sweep() needs the run length, s (a number)")
    _core._real(kwargs["duration"], "duration")  # its type here; simulate_batch checks its bounds
    sizes: list[tuple[str, int]] = []
    per_run: dict[str, Any] = {}
    shared: dict[str, Any] = {}
    overrides: dict[str, np.ndarray] = {}
    controller_per_run = _is_list(controller)
    if controller_per_run:
        controller = list(controller)
        sizes.append(("controller", len(controller)))
        overrides["controller"] = np.array([_label(c) for c in controller])
    for name, v in kwargs.items():
        if v is None:
            continue
        if name in _ROWS:
            v, m = _length(v, name)
        elif name in _DICTS:
            if not isinstance(v, Mapping):
                raise _core.PneuctlTypeError(
                    f"argument '{name}': expected a dict of parameter name -> (N,) values, got {type(v).__name__}")
            cols = {}
            for key, col in v.items():
                cols[key], m = _length(col, f"{name}[{key!r}]")
                sizes.append((f"{name}[{key!r}]", m))
            per_run[name] = cols
            continue
        elif name in _LISTS and _is_list(v):
            v, m = (list(v) if isinstance(v, tuple) else v), len(v)
        elif name in _VALUES and np.ndim(v) >= 1:
            v, m = _length(v, name)
        else:
            shared[name] = v
            continue
        per_run[name] = v
        sizes.append((name, m))
    n = kwargs.get("n")
    if n is not None:
        try:
            n = operator.index(n)
        except TypeError:
            raise _core.PneuctlTypeError(f"argument 'n': expected an integer, got {type(n).__name__}") from None
        sizes.insert(0, ("n", n))
        shared.pop("n", None)
    if not sizes:
        raise _core.InputError("give the sweep's size: n, or per-run arguments (states, plant, model, k, phi, "
                               "walls, seeds, lists of controllers, laws, sensors or references)")
    first, count = sizes[0]
    for name, m in sizes[1:]:
        if m != count:
            raise _core.InputError(f"argument {name} has {m} runs but {first} has {count}")
    if count < 1:
        raise _core.InputError(f"argument {first} gives {count} runs: a sweep needs at least 1 run")
    if count > MAX_SWEEP_RUNS:
        raise _core.InputError(f"argument {first} gives {count} runs: at most {MAX_SWEEP_RUNS:.0e} per sweep")
    for name, v in per_run.items():
        overrides |= _columns(name, v)
    if "force_law" in per_run:
        overrides["force_law"] = np.array([_label(x) for x in per_run["force_law"]])
    shared.pop("threads", None)
    return _Plan(count, first, per_run, shared, controller_per_run, overrides)


def _columns(name: str, v: Any) -> dict[str, np.ndarray]:
    """The numeric per-run argument ``name`` as result columns."""
    names = {"states": [f"{s}0" for s in _STATE], "k": ["k1", "k2"], "phi": ["phi1", "phi2"],
             "walls": ["wall_x", "wall_k_env", "wall_b_env", "wall_amplitude", "wall_freq"]}
    try:
        if name in _DICTS:
            return {f"{name}.{k}": np.asarray(x, dtype=np.float64) for k, x in v.items()}
        if name == "seeds":
            return {"seed": np.asarray([int(s) for s in v], dtype=np.uint64)}
        if name == "valve_time_constant":
            return {name: np.asarray(v, dtype=np.float64)}
        if name in names:
            a = np.asarray(v, dtype=np.float64)
            if a.ndim == 2:
                return {c: a[:, j] for j, c in enumerate(names[name][:a.shape[1]])}
    except (TypeError, ValueError, OverflowError):
        pass  # not numeric: simulate_batch names the argument when the chunk runs
    return {}


# ------------------------------------------------------------------------------------------------ the worker

class SweepStopped(_core.PneuctlError):
    """A chunk stopped (or not begun) because its sweep was interrupted or
    failed; what a worker reports for it (the sweep raises its own error)."""


#: How often a chunk looks for its sweep's stop flag, s.
STOP_POLL = 0.01
#: Stop flags older than this are removed by the next sweep that stops, s.
STOP_FLAG_AGE = 3600.0
_STOP_DIR = "pneuctl-stop"
#: The stop flags seen in this process (a worker's own Ctrl-C, or the flag's file).
_STOPPED: set[str] = set()
_STOPPED_LOCK = threading.Lock()


class _Stop:
    """A sweep's stop flag, visible to its chunks wherever they run on this
    machine: in this process (threads) a set entry, in other processes (a
    process pool, a multiprocessing or Ray pool, a local Dask cluster) a
    file in the temporary directory that appears when the sweep stops.
    Each chunk watches it from a thread of its own and asks the batch it
    runs to stop (``_core._request_stop``: the batch raises within ~20 ms);
    a chunk that begins after the flag returns at once."""

    def __init__(self) -> None:
        self.path = os.path.join(tempfile.gettempdir(), _STOP_DIR, f"{uuid.uuid4().hex}.stop")

    def set(self) -> None:
        with _STOPPED_LOCK:
            _STOPPED.add(self.path)
        folder = os.path.dirname(self.path)
        try:
            os.makedirs(folder, exist_ok=True)
            with open(self.path, "wb"):
                pass
            now = time.time()
            for f in os.scandir(folder):  # the flags of sweeps long over
                if f.name.endswith(".stop") and now - f.stat().st_mtime > STOP_FLAG_AGE:
                    os.remove(f.path)
        except OSError:  # no temporary directory: chunks in other processes run to their end
            pass


def _stopped(flag: str) -> bool:
    if not flag:
        return False
    with _STOPPED_LOCK:
        if flag in _STOPPED:
            return True
    if os.path.exists(flag):
        with _STOPPED_LOCK:
            _STOPPED.add(flag)
        return True
    return False


@contextlib.contextmanager
def _stoppable(task: _Task) -> Iterator[None]:
    """Run a chunk so that its sweep's stop flag stops it; a Ctrl-C that
    reaches the worker (a terminal's SIGINT goes to the whole process group)
    stops this chunk and marks the sweep stopped here, so that its chunks
    still queued on this worker return at once."""
    if not task.flag:  # in the sweep's own thread: Ctrl-C reaches the batch itself
        yield
        return
    if _stopped(task.flag):
        raise SweepStopped(f"runs {task.start}-{task.stop - 1}: not run, the sweep was stopped")
    token = _core._stop_token()
    done = threading.Event()
    fired = threading.Event()

    def watch() -> None:
        while not done.wait(STOP_POLL):
            if _stopped(task.flag):
                fired.set()
                _core._request_stop(token, True)
                return

    watcher = threading.Thread(target=watch, name="pneuctl-sweep-stop", daemon=True)
    watcher.start()
    try:
        yield
    except KeyboardInterrupt as e:
        if fired.is_set():
            raise SweepStopped(f"runs {task.start}-{task.stop - 1}: stopped, the sweep was stopped") from e
        if task.flag:
            with _STOPPED_LOCK:
                _STOPPED.add(task.flag)
        raise
    finally:
        done.set()
        watcher.join()
        _core._request_stop(token, False)


def _run_chunk(task: _Task) -> dict[str, Any]:
    """Run one chunk with simulate_batch and reduce it (on the worker); its sweep's stop flag stops it."""
    with _stoppable(task):
        return _run_chunk_now(task)


def _run_chunk_now(task: _Task) -> dict[str, Any]:
    t0 = time.perf_counter()
    kw = dict(task.kwargs)
    if task.seed is not None:
        kw["seeds"] = run_seeds(task.seed, task.start, task.stop)
    if task.reduce == "final":
        kw["record_every"] = 0
    b = simulate_batch(task.params, task.controller, **kw)
    out: dict[str, Any] = {"dt": b.dt_control}
    if not callable(task.reduce):
        out["final_state"] = b.final_state
    if task.seed is not None:
        out["seeds"] = kw["seeds"]
    if task.reduce == "trace":
        out["arrays"] = b.arrays
        out["temperature"] = _run_temperatures(task.params, kw, len(b))
    elif task.reduce == "metrics":
        out["metrics"] = batch_metrics(b)
    elif callable(task.reduce):
        out["value"] = task.reduce(b, np.arange(task.start, task.stop))
    out["seconds"] = time.perf_counter() - t0
    return out


# ------------------------------------------------------------------------------------------------ the client

class _Collector:
    """The results, preallocated when the first chunk arrives, filled in run order."""

    def __init__(self, n: int) -> None:
        self.n = n
        self.final = np.zeros((n, 0))
        self.arrays: dict[str, np.ndarray] | None = None
        self.metrics: dict[str, np.ndarray] | None = None
        self.value: Any = None
        self.seeds: np.ndarray | None = None
        self.temperature = np.zeros(n)
        self.dt = float("nan")
        self.seconds: dict[int, float] = {}

    def add(self, a: int, b: int, part: dict[str, Any], reduce: Any) -> None:
        if "final_state" in part:
            if self.final.shape[1] == 0:
                self.final = np.full((self.n, 4), np.nan)
            self.final[a:b] = part["final_state"]
        self.dt = float(part["dt"])
        self.seconds[a] = float(part["seconds"])
        if "seeds" in part:
            if self.seeds is None:
                self.seeds = np.zeros(self.n, dtype=np.uint64)
            self.seeds[a:b] = np.asarray(part["seeds"], dtype=np.uint64)
        if "arrays" in part:
            self.temperature[a:b] = part["temperature"]
            self.arrays = _fill(*_extended_everywhere(self.arrays, part["arrays"], self.temperature, a, b),
                                a, b, self.n)
        if "metrics" in part:
            self.metrics = _fill(*_true_stiffness_everywhere(self.metrics, part["metrics"]), a, b, self.n)
        if "value" in part:
            self.value = _fill_value(self.value, part["value"], a, b, self.n, reduce)


def _fill(dst: dict[str, np.ndarray] | None, src: Mapping[str, np.ndarray], a: int, b: int,
          n: int) -> dict[str, np.ndarray]:
    if dst is None:
        dst = {k: np.empty((n, *np.shape(v)[1:]), dtype=np.asarray(v).dtype) for k, v in src.items()}
    for k, v in src.items():
        if dst[k].shape[1:] != np.shape(v)[1:]:
            raise _core.InputError(f"runs {a}-{b - 1}: {k} has shape {np.shape(v)}, other chunks "
                                   f"(N, {', '.join(map(str, dst[k].shape[1:]))})")
        dst[k][a:b] = v
    return dst


def _fill_value(dst: Any, v: Any, a: int, b: int, n: int, reduce: Any) -> Any:
    """A callable reduction's chunk result placed at runs a..b-1: lists and
    tuples into one list, arrays into one array, dicts key by key."""
    name = getattr(reduce, "__name__", type(reduce).__name__)
    if isinstance(v, Mapping):
        dst = {} if dst is None else dst
        return {k: _fill_value(dst.get(k), x, a, b, n, reduce) for k, x in v.items()}
    if isinstance(v, np.ndarray) and v.ndim >= 1:
        if len(v) != b - a:
            raise _core.InputError(f"runs {a}-{b - 1}: reduce {name} returned {len(v)} entries for {b - a} runs")
        if dst is None:
            dst = np.empty((n, *v.shape[1:]), dtype=v.dtype)
        elif np.result_type(dst, v) != dst.dtype:
            dst = dst.astype(np.result_type(dst, v))  # wider strings, ints becoming floats: nothing truncated
        dst[a:b] = v
        return dst
    if isinstance(v, (list, tuple)):
        if len(v) != b - a:
            raise _core.InputError(f"runs {a}-{b - 1}: reduce {name} returned {len(v)} entries for {b - a} runs")
        if dst is None:
            dst = [None] * n
        dst[a:b] = list(v)
        return dst
    raise _core.PneuctlTypeError(
        f"runs {a}-{b - 1}: reduce {name} must return one entry per run (a list, tuple, array, or a dict of "
        f"them), got {type(v).__name__}")


_RUN = re.compile(r"^run (\d+): ")


def _tagged(e: BaseException, a: int, b: int) -> BaseException:
    """``e`` with its message led by the chunk's runs ("runs 2000-2999: ...")
    and a run index inside the chunk made global; the class is kept."""
    if not isinstance(e, Exception) or str(e).startswith(f"runs {a}-{b - 1}: "):
        return e
    msg = str(e.args[0]) if len(e.args) == 1 else str(e)
    m = _RUN.match(msg)
    if m:
        msg = f"run {a + int(m.group(1))}: {msg[m.end():]}"
    text = f"runs {a}-{b - 1}: {msg}"
    try:
        new = type(e)(text)
    except Exception:
        e.args = (text,)
        return e
    return new


class _Progress:
    """Runs done, on stderr: a tqdm bar where tqdm is installed, else one
    line rewritten in place; nothing unless stderr is a terminal."""

    def __init__(self, total: int, enabled: bool) -> None:
        self.total = total
        self.done = 0
        self.t0 = time.perf_counter()
        self.last = 0.0
        self.bar: Any = None
        self.enabled = bool(enabled) and sys.stderr.isatty()
        if self.enabled:
            try:
                tqdm = importlib.import_module("tqdm").tqdm
            except ImportError:
                return
            self.bar = tqdm(total=total, unit="run", desc="sweep", file=sys.stderr, dynamic_ncols=True)

    def update(self, k: int) -> None:
        self.done += k
        if not self.enabled:
            return
        if self.bar is not None:
            self.bar.update(k)
            return
        now = time.perf_counter()
        if now - self.last < 0.25 and self.done < self.total:
            return
        self.last = now
        el = now - self.t0
        eta = el / self.done * (self.total - self.done) if self.done else float("nan")
        print(f"\rsweep: {self.done}/{self.total} runs ({100 * self.done / self.total:.0f} %), {el:.0f} s, "
              f"~{eta:.0f} s left   ", end="", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
        elif self.enabled:
            print(file=sys.stderr, flush=True)


def _workers(executor: Any) -> int:
    """How many chunks the executor runs at once (a guess where it does not say)."""
    if executor is None:
        return 1
    if callable(executor) and hasattr(executor, "__self__"):
        executor = executor.__self__  # a bound map: ask its pool
    client = executor if callable(getattr(executor, "nthreads", None)) else getattr(executor, "_client", None)
    if client is not None and callable(getattr(client, "nthreads", None)):
        try:
            return max(1, int(sum(client.nthreads().values())))
        except Exception:  # a client that cannot answer: fall through to a guess
            pass
    for attr in ("_max_workers", "_processes"):
        v = getattr(executor, attr, None)
        if isinstance(v, int) and v > 0:
            return v
    return os.cpu_count() or 1


def _pool_submit(pool: Any) -> Callable[..., cf.Future[Any]]:
    """``submit`` for a pool with ``apply_async`` (multiprocessing, Ray): its result as a Future."""

    def submit(fn: Callable[..., Any], *args: Any) -> cf.Future[Any]:
        fut: cf.Future[Any] = cf.Future()

        def ok(r: Any) -> None:
            if fut.set_running_or_notify_cancel():
                fut.set_result(r)

        def bad(e: BaseException) -> None:
            if fut.set_running_or_notify_cancel():
                fut.set_exception(e)

        pool.apply_async(fn, args, callback=ok, error_callback=bad)
        return fut

    return submit


def _submitter(executor: Any) -> tuple[Callable[..., cf.Future[Any]], Callable[[bool], None]]:
    """(submit, finish) for the executor given: submit returns a
    concurrent.futures.Future; finish(failed) releases what sweep made."""
    if isinstance(executor, cf.Executor):
        return executor.submit, lambda failed: None
    if callable(getattr(executor, "get_executor", None)) and callable(getattr(executor, "submit", None)):
        ex = executor.get_executor(pure=False)  # a dask.distributed Client
        return ex.submit, lambda failed: ex.shutdown(wait=not failed)
    if callable(getattr(executor, "apply_async", None)):
        return _pool_submit(executor), lambda failed: None
    if callable(getattr(executor, "submit", None)):
        def submit(fn: Callable[..., Any], *args: Any) -> cf.Future[Any]:
            fut = executor.submit(fn, *args)
            if not isinstance(fut, cf.Future) and callable(getattr(fut, "future", None)):
                fut = fut.future()  # a Ray ObjectRef
            if not isinstance(fut, cf.Future):
                raise _core.PneuctlTypeError(f"argument 'executor': its submit() returned {type(fut).__name__}, "
                                             "not a concurrent.futures.Future")
            return fut
        return submit, lambda failed: None
    raise _core.PneuctlTypeError(
        f"argument 'executor': expected None, a concurrent.futures.Executor, a dask.distributed Client, a pool "
        f"with apply_async or a map-like callable, got {type(executor).__name__}")


def _is_map(executor: Any) -> bool:
    """A map-like callable ``f(fn, iterable)`` (``map``, ``pool.map``, ``executor.map``), as scipy's ``workers=``."""
    return callable(executor) and not any(callable(getattr(executor, m, None)) for m in
                                          ("submit", "apply_async", "get_executor"))


def _run_mapped(mapper: Callable[..., Any], tasks: Iterator[_Task],
                consume: Callable[[_Task, dict[str, Any]], None]) -> None:
    """Run the chunks through a map-like callable: results in run order, an
    error tagged with the chunk it came with (when the map raises it as it
    yields; one that raises before yielding anything is passed on as it is)."""
    fed: list[_Task | None] = []

    def feed() -> Iterator[_Task]:
        for t in tasks:
            fed.append(t)
            yield t

    results = iter(mapper(_run_chunk, feed()))
    k = 0
    while True:
        try:
            part = next(results)
        except StopIteration:
            return
        except Exception as e:
            t = fed[k] if k < len(fed) else None
            if t is None:
                raise
            raise _tagged(e, t.start, t.stop) from e
        t = fed[k]
        assert t is not None
        consume(t, part)
        fed[k] = None
        k += 1


def _drive(submit: Callable[..., cf.Future[Any]], tasks: Iterator[_Task], window: int,
           consume: Callable[[_Task, dict[str, Any]], None]) -> None:
    """Keep ``window`` chunks in flight, hand each result to ``consume`` as
    it completes; on an error (or Ctrl-C) cancel what is still pending and
    raise it, tagged with its chunk's runs."""
    pending: dict[cf.Future[Any], _Task] = {}
    try:
        for t in tasks:
            try:
                pending[submit(_run_chunk, t)] = t
            except Exception as e:
                raise _tagged(e, t.start, t.stop) from e
            while len(pending) >= window:
                _collect(pending, consume)
        while pending:
            _collect(pending, consume)
    finally:
        for f in pending:
            f.cancel()


def _collect(pending: dict[cf.Future[Any], _Task], consume: Callable[[_Task, dict[str, Any]], None]) -> None:
    done, _ = cf.wait(pending, timeout=0.2, return_when=cf.FIRST_COMPLETED)
    for f in sorted(done, key=lambda f: pending[f].start):
        t = pending.pop(f)
        try:
            part = f.result()
        except Exception as e:
            raise _tagged(e, t.start, t.stop) from e
        consume(t, part)


def sweep(
    params: ActuatorParams,
    controller: Any,
    *,
    executor: Any = None,
    chunk_size: int | None = None,
    progress: bool = True,
    reduce: str | Callable[[BatchResult, np.ndarray], Any] = "trace",
    seed: int | None = None,
    **kwargs: Any,
) -> SweepResult:
    """Run many closed loops in chunks on any executor; with
    ``reduce="trace"`` the result is bitwise what one
    :func:`simulate_batch` call over every run returns (beyond its 1e6 runs
    too).

    Every per-run argument of :func:`simulate_batch` (a list of
    controllers, of laws, of sensors or of references; states, k, phi,
    walls, seeds, valve_time_constant arrays; ``plant=``/``model=``
    overrides) is sliced along its first axis into chunks; each chunk runs
    with ``simulate_batch`` on a worker, is reduced there, and streams back
    as it finishes. Several controllers in one sweep: pass a list of them.

    Args:
        params: the plant's parameters (as simulate_batch).
        controller: one controller, or a list of one per run.
        executor: None (this process, every core), a
            concurrent.futures.Executor (ThreadPoolExecutor,
            ProcessPoolExecutor, Dask's ``client.get_executor()``, Ray's
            RayExecutor), a ``dask.distributed.Client``, or a pool with
            ``apply_async`` (multiprocessing.Pool,
            ``ray.util.multiprocessing.Pool``), or a map-like callable
            ``f(fn, iterable)`` yielding results in order (``map``,
            ``pool.map``), as scipy's ``workers=``. pneuctl imports none
            of them. On an executor each chunk runs on one thread unless
            ``threads=`` says otherwise (the executor gives the
            parallelism); in this process, on one thread per core.
            Forked workers are safe (a child forked after its parent ran
            batches gets a thread pool of its own); prefer the "spawn" or
            "forkserver" start methods for process pools anyway, as for
            any threaded library.
        chunk_size: runs per chunk (default: chosen by
            :func:`auto_chunk_size` from the run cost and the executor's
            worker count).
        progress: show runs done on stderr (a tqdm bar when tqdm is
            installed, else a line), only when stderr is a terminal.
        reduce: what each worker sends back per run: "trace" (the
            traces, thinned by ``record_every``), "final" (final states
            only; runs record nothing), "metrics" (:meth:`SimResult.metrics`
            of each run, default settling time, as a dict of (N,) arrays),
            or a picklable callable ``f(batch, runs)``: ``batch`` the
            chunk's BatchResult, ``runs`` the global indices of its runs
            (an int array); it returns one entry per run (a list, a tuple,
            a numpy array with the runs along axis 0, or a dict of those),
            which the sweep concatenates in run order (lists into one list,
            arrays into one array, dicts key by key) into ``value``.
        seed: a base noise seed: run i's sensors get the seed
            :func:`run_seeds` derives for global index i (numpy's
            ``SeedSequence(seed).spawn(N)[i]``), replacing the sensors'
            own seed, so that every run has its own noise and the results
            do not depend on the chunking or the workers. None (default):
            the seeds simulate_batch would use (the sensors' seeds, or
            ``seeds=``). Needs sensors; excludes ``seeds=``.
        **kwargs: simulate_batch's keyword arguments (duration, x_ref,
            f_ref, force_law, k_ref, position, dt_control, substeps,
            states, plant, model, k, phi, f_ext, wall, walls, sensors,
            seeds, valve_time_constant, record_every, n, threads).

    Returns:
        SweepResult (a BatchResult), with ``metrics``, ``value``, the
        per-run ``overrides``, ``to_pandas()`` and ``to_xarray()``.

    Raises:
        PneuctlError: bad arguments, named; an error inside a chunk is
            re-raised with its class and the chunk's runs leading the
            message ("runs 2000-2999: run 2001: parameter mass ..."), the
            other chunks cancelled. Ctrl-C (KeyboardInterrupt) or such an
            error cancels the pending chunks and stops the running ones
            within ~20-40 ms wherever they run on this machine (threads,
            process pools, a local Dask cluster: they watch the sweep's
            stop flag); chunks running on other machines run to their end
            (docs/sweep.md).
        InputError: results that would take more than MAX_KEPT_BYTES
            (8 GiB) in this process, before any work.
    """
    t0 = time.perf_counter()
    if not isinstance(progress, (bool, np.bool_)):
        raise _core.PneuctlTypeError(f"argument 'progress': expected a bool, got {type(progress).__name__}")
    if isinstance(reduce, str):
        if reduce not in _REDUCTIONS:
            raise _core.InputError(f"argument reduce = {reduce!r} is invalid: expected one of "
                                   f"{', '.join(map(repr, _REDUCTIONS))} or a callable f(batch, runs)")
    elif not callable(reduce):
        raise _core.PneuctlTypeError(f"argument 'reduce': expected a str or a callable, got {type(reduce).__name__}")
    plan = _plan(controller, kwargs)
    if seed is not None:
        seed = _seed(seed)
        if "seeds" in plan.per_run:
            raise _core.InputError("give seed (a base seed) or seeds (one per run), not both")
        sensors = kwargs.get("sensors")
        if sensors is None or (_is_list(sensors) and any(s is None for s in sensors)):
            raise _core.InputError("argument seed needs sensors on every run (the seeds replace the sensors' "
                                   "noise seed)")
    record_every = kwargs.get("record_every", 1)
    steps, recorded = _cost(kwargs)
    if reduce == "metrics" and record_every == 0:
        raise _core.InputError("reduce='metrics' needs recorded samples: record_every >= 1")
    if reduce == "trace" and plan.n * recorded > MAX_TRACE_SAMPLES:
        raise _core.InputError(
            f"reduce='trace' would keep {plan.n} runs x {recorded} samples in memory: at most "
            f"{MAX_TRACE_SAMPLES:.0e} in all; raise record_every, or reduce in the workers ('metrics', 'final' or "
            "a callable)")
    kept = _kept_bytes(plan.n, reduce, seed is not None)
    if kept > MAX_KEPT_BYTES:
        what = reduce if isinstance(reduce, str) else "callable"
        raise _core.InputError(
            f"argument {plan.size_from} gives {plan.n} runs: reduce={what!r} keeps {kept / plan.n:.0f} B per run in "
            f"this process, {kept / 2**30:.1f} GiB for {plan.n} runs: at most {MAX_KEPT_BYTES / 2**30:.0f} GiB "
            f"(<= {MAX_KEPT_BYTES // (kept // plan.n)} runs); split the sweep, or reduce to less per run with a "
            "callable")
    workers = _workers(executor)
    if chunk_size is None:
        keeps = 0 if reduce == "final" else recorded
        size = auto_chunk_size(plan.n, steps, keeps, workers)
    else:
        size = integer_argument(chunk_size, "chunk_size", 1, _core.MAX_RUNS)
    bounds = chunk_bounds(plan.n, size)
    threads = kwargs.get("threads")
    if threads is None:
        # On an executor, one thread per chunk: the executor gives the parallelism. In this process, one per
        # core, simulate_batch's default (its shared pool: a small batch returns from it in ~0.12 ms, from a
        # pool made for the call in ~0.19 ms, measured here).
        threads = 1 if executor is not None else None
    plan.shared["threads"] = threads
    # On an executor the chunks in flight watch this flag: an error or Ctrl-C here stops them, not only the
    # waiting (in this process the running chunk sees Ctrl-C itself).
    stop = _Stop() if executor is not None else None
    tasks = (plan.task(params, controller, a, b, reduce, seed, stop.path if stop else "") for a, b in bounds)
    out = _Collector(plan.n)
    bar = _Progress(plan.n, progress)

    def consume(t: _Task, part: dict[str, Any]) -> None:
        out.add(t.start, t.stop, part, reduce)
        bar.update(t.stop - t.start)

    try:
        if executor is None:
            for t in tasks:
                try:
                    part = _run_chunk(t)
                except Exception as e:
                    raise _tagged(e, t.start, t.stop) from e
                consume(t, part)
        else:
            assert stop is not None
            submit, finish = (None, None) if _is_map(executor) else _submitter(executor)
            failed = True
            try:
                if submit is None:
                    _run_mapped(executor, tasks, consume)
                else:
                    _drive(submit, tasks, 2 * workers + 2, consume)
                failed = False
            finally:
                if failed:
                    stop.set()
                if finish is not None:
                    finish(failed)
    finally:
        bar.close()
    overrides = dict(plan.overrides)
    if out.seeds is not None:
        overrides["seed"] = out.seeds
    return SweepResult(
        arrays=out.arrays or {}, final_state=out.final, dt_control=out.dt,
        reduce=reduce if isinstance(reduce, str) else "callable", metrics=out.metrics or {}, value=out.value,
        overrides=overrides, chunks=tuple(bounds),
        chunk_seconds=np.array([out.seconds[a] for a, _ in bounds]), elapsed=time.perf_counter() - t0,
        workers=workers)


def _kept_bytes(n: int, reduce: Any, seeded: bool) -> int:
    """What the results of n runs take in the caller's memory (traces apart:
    MAX_TRACE_SAMPLES bounds them), B: final states (4 float64) unless a
    callable reduces, the metrics, the seeds (a uint64)."""
    per_run = 0 if callable(reduce) else 4 * 8
    if reduce == "metrics":
        per_run += len(METRIC_NAMES) * 8
    if seeded:
        per_run += 8
    return n * per_run


def _cost(kwargs: Mapping[str, Any]) -> tuple[int, int]:
    """(plant steps, recorded samples) of one run, estimated from the shared
    arguments (simulate_batch checks them for real)."""
    try:
        dt = float(kwargs.get("dt_control", 1e-3))
        samples = max(1, round(float(kwargs["duration"]) / dt))
        substeps = int(kwargs.get("substeps", 10))
        every = int(kwargs.get("record_every", 1))
    except (TypeError, ValueError, OverflowError, ZeroDivisionError):
        return 1, 1
    recorded = 0 if every <= 0 else math.ceil(samples / every)
    return samples * max(1, substeps), recorded


# ------------------------------------------------------------------------------------------------ executors


def make_executor(spec: str) -> tuple[Any, Callable[[], None]]:
    """(executor, close) for an executor named as ``--executor`` names it:
    "threads" (None: this process, simulate_batch's threads on every core),
    "processes" (a ProcessPoolExecutor, one worker per core, spawned) or
    "dask://HOST:PORT" (a dask.distributed Client of that scheduler); for
    :func:`sweep`'s ``executor``. Call ``close()`` when done."""
    if spec == "threads":
        return None, lambda: None
    if spec == "processes":
        import multiprocessing as mp

        ex = cf.ProcessPoolExecutor(os.cpu_count() or 1, mp_context=mp.get_context("spawn"))
        return ex, lambda: ex.shutdown(wait=True)
    if spec.startswith("dask://"):
        try:
            distributed = importlib.import_module("distributed")
        except ImportError as e:
            raise _core.InputError('--executor dask://... needs dask.distributed: pip install "pneuctl[dask]"') from e
        try:
            client = distributed.Client("tcp://" + spec.removeprefix("dask://"), timeout="10s")
        except (OSError, TimeoutError) as e:  # refused, unreachable, no such host: the address is the user's
            raise _core.InputError(f"argument --executor {spec}: no Dask scheduler answered there within 10 s "
                                   f"({type(e).__name__}: {e})") from e
        return client, client.close
    raise _core.InputError(f"argument executor = {spec!r} is invalid: expected threads, processes or "
                           "dask://HOST:PORT")
