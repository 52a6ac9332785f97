"""A generic fuzzer of pneuctl's public API (used by tests/test_fuzz.py; run
it alone for long campaigns: ``python tests/fuzz_api.py --calls 1000000``;
docs/data.md, "Hostile input: the fuzzer").

It introspects the signature of every public callable (the functions of
``pneuctl.__all__``, the constructors and methods of its classes, the
property setters), builds one valid call from a table of valid values by
argument name, then replaces arguments with hostile values: NaN, inf, -0.0,
subnormals, 1e308, 2**64, numpy scalars, 0-d and misaligned arrays, bools,
strings, None, complex numbers, objects whose ``__float__`` raises or
re-enters the library, objects whose ``__len__`` lies, broadcast
(zero-stride) views of huge shapes, ``np.matrix`` and masked arrays. The
Python layers' callables (sweep helpers, interop, gym, result methods) are
fuzzed too, each in its group (``--only``); every class is also restored
from pickles with mutated fields (``mutate_pickles``), and memory-hungry
calls run in a worker capped by ``RLIMIT_AS`` (``capped``). Each call must
either return results with no
non-finite number in them (but for the documented NaN columns of a trace),
or raise a ``pneuctl.PneuctlError`` (or the hostile object's own
exception). Anything else (another exception, a non-finite number, a
crash) is a finding.
"""

from __future__ import annotations

import argparse
import importlib
import inspect
import math
import pickle
import random
import signal
import struct
import subprocess
import sys
import time
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

import pneuctl as pc


class CallTimeout(BaseException):
    """Raised (by SIGALRM) in a call that outlived ``CALL_SECONDS``: unbounded work."""


#: Longest a call may run in a worker (``isolated``), s: past it the call is a finding (work that should have
#: been refused before it started). 0: no limit (the in-process runs of the CI test).
CALL_SECONDS = 0.0


def _alarm(signum: int, frame: Any) -> None:
    raise CallTimeout


class HostileError(Exception):
    """Raised by a hostile object's own ``__float__``: the user's exception, allowed through."""


class RaisingFloat:
    def __float__(self) -> float:
        raise HostileError("float() refused")

    def __index__(self) -> int:
        raise HostileError("index() refused")


class ReentrantFloat:
    """A number whose conversion calls back into the library first."""

    def __init__(self, value: float, target: Any = None) -> None:
        self.value = value
        self.target = target

    def __float__(self) -> float:
        pc.force((0.0, 0.0, 3e5, 3e5), P)
        if self.target is not None:
            # re-enter the very object being called, if it has a step
            step = getattr(self.target, "step", None)
            if isinstance(self.target, pc.Plant):
                self.target.step(0.0, 0.0)
            elif isinstance(self.target, pc.SlidingModeController) and step is not None:
                step((0.0, 0.0, 3e5, 3e5), 0.0, k_d=6000.0)
        return self.value


def misaligned(n: int = 4, value: float = 3e5) -> np.ndarray:
    buf = np.zeros(n * 8 + 2, dtype=np.uint8)
    a = buf[2:2 + n * 8].view(np.float64)
    a[:] = value
    assert not a.flags.aligned
    return a


class LyingLength:
    """A sequence whose ``__len__`` claims far more items than it has (3)."""

    def __init__(self, claimed: int = 10**18) -> None:
        self.claimed = claimed

    def __len__(self) -> int:
        return self.claimed

    def __getitem__(self, i: int) -> float:
        if i < 3:
            return 0.0
        raise IndexError(i)

    def __repr__(self) -> str:
        return f"LyingLength({self.claimed})"


def _matrix() -> Any:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PendingDeprecationWarning)  # numpy's, about np.matrix itself
        return np.matrix([[3e5, 2e5]])


P = pc.ActuatorParams()
REST = (0.0, 0.0, 3e5, 3e5)

#: Hostile values, by kind; every argument gets all of them.
HOSTILE: list[Any] = [
    math.nan, math.inf, -math.inf, -0.0, 5e-324, -5e-324, 1e308, -1e308, 1e-300, 1e16, -1e16,
    2**64, -(2**63) - 1, 2**63, -1, 0, 1.5, True, False,
    np.float32(math.nan), np.float64(1e308), np.int64(-7), np.uint64(2**64 - 1), np.bool_(True),
    np.array(1.0), np.array(math.nan), np.array([math.nan] * 4), misaligned(), misaligned(2, 1e-6),
    np.zeros((2, 2)), np.array([1 + 2j]), np.complex128(1.0), 1j,
    "3", "", b"\x01\x02", None, [], [math.nan], [1.0, 2.0, 3.0], (0.0, 0.0, 3e5), {"a": 1}, object(),
    RaisingFloat(), ReentrantFloat(0.01), ReentrantFloat(math.nan),
    # sizes that lie or would expand (none may be trusted to size an allocation)
    LyingLength(), LyingLength(2**70), np.broadcast_to(3e5, (10**9,)), np.broadcast_to(REST, (10**9, 4)),
    # ndarray subclasses and more subnormal / tiny positives (divided by somewhere?)
    _matrix(), np.ma.masked_array([3e5, 2e5], mask=[False, True]), 1e-310, 2.2250738585072014e-308, 1e-320,
]

#: The hostile values a memory-capped worker gets (sizes and counts past their bounds: what would allocate;
#: a count within its bound, 1e10 plant steps or 1e6 runs, is long work that Ctrl-C stops, not a finding).
MEMORY_HOSTILE: list[Any] = [
    LyingLength(), LyingLength(2**62), np.broadcast_to(3e5, (10**9,)), np.broadcast_to(REST, (10**9, 4)),
    np.broadcast_to(0.0, (3 * 10**8,)), np.broadcast_to(1.0, (10**8, 2)), 2**62, 10**10 + 1, 10**6 + 1,
]


def _ref() -> pc.Reference:
    return pc.Reference.sine(0.01, 1.0)


def _pull_test() -> dict[str, Any]:
    """A pull test's columns, from the Stribeck curve itself (no simulation: fast at import)."""
    v = np.concatenate([np.full(200, s * d) for s in (0.002, 0.005, 0.01, 0.02, 0.05, 0.1) for d in (1.0, -1.0)])
    t = np.arange(len(v)) * 1e-3
    x = np.concatenate([[0.0], np.cumsum(v[:-1]) * 1e-3])
    friction = (10.0 + 5.0 * np.exp(-((v / 0.01) ** 2))) * np.sign(v) + 20.0 * v
    return {"x": x, "t": t, "v": v, "force": -friction, "p_a": np.full(len(v), P.p_atm),
            "p_b": np.full(len(v), P.p_atm)}


#: A valid value for each argument name (callable-specific entries first, "Class.method.arg").
VALID: dict[str, Any] = {
    "params": P, "state": REST, "area_a": 1e-6, "area_b": -1e-6, "f_ext": 0.0, "p_up": 3e5, "p_down": 2e5,
    "area": 1e-5, "p_chamber": 3e5, "mdot": 1e-4, "area_signed": 1e-6, "x": 0.0, "f": 0.0, "v": 0.0,
    "x_wall": 0.0, "k_env": 1e5, "b_env": 10.0, "amplitude": 0.001, "freq": 1.0, "t": 0.1, "dt": 1e-3,
    "n": 3, "mode": "track", "lam": 20.0, "f_d": 1.0, "df_d": 0.0, "k_d": 6000.0, "dk_d": 0.0, "x_d": 0.0,
    "dx_d": 0.0, "ddx_d": 0.0, "dddx_d": 0.0, "value": 1.0, "offset": 0.0, "phase": 0.0,
    "times": [0.1, 0.2], "values": [1.0, 2.0], "initial": 0.0, "rise": 0.05, "y": [0.0, 1.0, 0.5],
    "f_c": 50.0, "damping": 900.0, "release": 1.0, "hold": 0.05, "keep_damping": False, "force_p": 0.1,
    "force_i": 1.0, "x0": 0.01, "stiffness": 5e3, "force_gain": 1.0, "f_meas": 10.0, "seed": 3,
    "pressure_noise": 100.0, "pressure_resolution": 10.0, "encoder_resolution": 1e-6, "velocity_cutoff": 200.0,
    "force_noise": 0.1, "force_resolution": 0.01, "delay": True, "f_env": 5.0, "skip": 0.005,
    "wall": None, "valve_time_constant": None, "valve_area": None,
    "Plant.dt": 1e-4, "ActuatorParams.dt": 1e-4,
    "SlidingModeController.k": (5e3, 5e5), "SlidingModeController.phi": (10.0, 1e3),
    "FourWayForceController.k": 5e3, "FourWayForceController.phi": 10.0,
    "Reference.samples.t": [0.0, 0.5, 1.0], "Reference.linear.t": [0.0, 0.5, 1.0],
    "Reference.sample.t": [0.0, 0.1], "Reference.sine.amplitude": 0.01,
    "wall_force.x": 0.001,
    # the fidelity options and the controllers' valve model
    "iso6358": (2e-8, 0.3, 0.5), "deadband": 0.02, "leakage": 1e-3, "heat_transfer": 30.0,
    "wall_temperature": 300.0, "supply_temperature": 293.15, "friction": "stribeck", "friction_static": 15.0,
    "friction_coulomb": 10.0, "friction_viscous": 13.1, "stribeck_velocity": 0.01, "friction_smoothing": 1e-3,
    "tube_length": 0.3, "tube_diameter": 4e-3, "tube_delay": True, "tube_resistance": True, "tube_segments": 4,
    "kv": 1.0, "cv": 1.0, "qn": 100.0, "b": 0.3, "m": 0.5,
    "FidelityPlant.fidelity": pc.Fidelity.full_plant(P), "FidelityPlant.dt": 1e-4,
    # the Python layers
    "run_seeds.seed": 1, "run_seeds.start": 0, "run_seeds.stop": 4, "chunk_bounds.n_runs": 10,
    "chunk_bounds.chunk_size": 3, "controller": pc.SlidingModeController(P), "outer": None, "name": "fuzz",
    "x_ref": 0.0, "k_ref": 6000.0, "f_ref": None, "substeps": 10, "dt_control": 1e-3, "valve_input": "area",
    "action": np.zeros(2, dtype=np.float32), "actions": np.zeros((2, 2), dtype=np.float32), "num_envs": 2,
    "index": 0, "options": None, "render_mode": None,
    # the chamber-only component and the fit (a short synthetic log)
    "Chambers.p_a": 3e5, "Chambers.p_b": 3e5, "Chambers.dt": 1e-4,
    "fit.log": pc.experiments.prbs(P, duration=0.3, valve_time_constant=2e-3).log, "fit.free": ("discharge_coeff",),
    # fit_friction: a synthetic pull test (6 speeds both ways, chambers at p_atm, the rig's force the friction)
    **{f"fit_friction.{k}": v for k, v in _pull_test().items()},
}

#: The gym environments' options (keywords of their constructors), each fuzzed in turn.
GYM_OPTIONS = ("task", "reference", "reference_amplitude", "reference_freq", "x_wall", "k_env", "zeta_env", "f_c",
               "initial_x", "dt_control", "substeps", "max_episode_steps", "sensors", "valve_time_constant",
               "randomize", "error_scale", "action_cost", "termination_penalty", "controller", "control_per_step",
               "action", "force_range", "stiffness_range", "force_rate", "stiffness_rate", "simd")

#: simulate's and simulate_batch's valid keywords (tiny runs).
SIM = {"duration": 0.01, "x_ref": 0.0, "k_ref": 6000.0}

#: Trace columns that are NaN by design: x_d in force control, the band with a 4-way valve.
NAN_BY_DESIGN = {"x_d", "k_min", "k_max"}


def finite_everywhere(obj: Any, path: str = "result") -> str | None:
    """The path of a non-finite number in obj, or None."""
    if isinstance(obj, (bool, np.bool_, str, bytes, type(None), int, np.integer)):
        return None
    if isinstance(obj, (float, np.floating)):
        return None if math.isfinite(obj) else path
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind in "fc" and obj.size and not np.all(np.isfinite(obj)):
            return path
        return None
    if isinstance(obj, dict):
        for k, v in obj.items():
            if k in NAN_BY_DESIGN:
                continue
            bad = finite_everywhere(v, f"{path}[{k!r}]")
            if bad:
                return bad
        return None
    if isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            bad = finite_everywhere(v, f"{path}[{i}]")
            if bad:
                return bad
        return None
    if isinstance(obj, pc.SimResult):
        return finite_everywhere(obj.arrays() | {"final_state": obj.final_state}, path)
    if isinstance(obj, pc.BatchResult):
        return finite_everywhere(dict(obj.arrays) | {"final_state": obj.final_state}, path)
    return None  # pneuctl objects: their getters are fuzzed separately


@dataclass
class Target:
    """One public callable: how to build it fresh and call it, and the
    group it belongs to ("core": the Rust binding's classes and functions;
    "sweep", "interop", "gym", "results": the Python layers)."""

    name: str
    make: Callable[[], Callable[..., Any]]
    params: list[inspect.Parameter]
    valid: dict[str, Any]
    group: str = "core"


#: The groups of callables, in the order they are reported ("physics": the
#: Python wrappers of pneuctl.physics over the binding's functions).
GROUPS = ("core", "physics", "sweep", "interop", "gym", "results", "fit")


def _signature(f: Callable[..., Any]) -> list[inspect.Parameter]:
    try:
        sig = inspect.signature(f)
    except (TypeError, ValueError):
        return []
    return [p for p in sig.parameters.values() if p.name not in ("self", "cls", "/")]


def _valid_for(name: str, params: list[inspect.Parameter]) -> dict[str, Any]:
    out = {}
    for p in params:
        if p.kind in (p.VAR_KEYWORD, p.VAR_POSITIONAL):
            continue
        for key in (f"{name}.{p.name}", f"{name.split('.')[0]}.{p.name}", p.name):
            if key in VALID:
                out[p.name] = VALID[key]
                break
        else:
            if p.default is inspect.Parameter.empty:
                raise KeyError(f"no valid value known for {name}({p.name})")
    return out


def _instances() -> dict[str, Callable[[], Any]]:
    return {
        "ActuatorParams": lambda: pc.ActuatorParams(),
        "Plant": lambda: pc.Plant(P),
        "SlidingModeController": lambda: pc.SlidingModeController(P),
        "PositionController": lambda: pc.PositionController(P),
        "FourWayForceController": lambda: pc.FourWayForceController(P),
        "ContactForceLaw": lambda: pc.ContactForceLaw(50.0, 900.0, release=1.0),
        "ImpedanceLaw": lambda: pc.ImpedanceLaw(P, 0.01, 5e3, 400.0, 1.0, 50.0, release=1.0),
        "Reference": _ref,
        "Sensors": lambda: pc.Sensors(pressure_noise=100.0, seed=1),
        "SimResult": lambda: pc.simulate(P, pc.SlidingModeController(P), **SIM),
        "Fidelity": lambda: pc.Fidelity.full_plant(P),
        "FidelityPlant": lambda: pc.FidelityPlant(P, pc.Fidelity.full_plant(P)),
        "Chambers": lambda: pc.Chambers(P, 3e5, 3e5),
    }


def targets() -> list[Target]:
    """Every public callable of pneuctl, with a valid call for each."""
    out: list[Target] = []
    inst = _instances()
    for name in pc.__all__:
        obj = getattr(pc, name)
        if name in ("simulate", "simulate_batch", "sweep"):
            continue
        if inspect.isclass(obj) and issubclass(obj, BaseException):
            continue
        if inspect.isclass(obj):
            if name in inst and name not in ("SimResult", "Reference"):
                params = _signature(obj)
                out.append(Target(name, lambda obj=obj: obj, params, _valid_for(name, params)))
            for meth, f in inspect.getmembers(obj):
                if (meth.startswith("_") and meth != "__call__") or meth == "plot":
                    continue
                make_inst = inst.get(name)
                if not callable(f) or (make_inst is None and not isinstance(
                        inspect.getattr_static(obj, meth, None), staticmethod)):
                    continue
                is_static = isinstance(inspect.getattr_static(obj, meth, None), staticmethod)
                if is_static:
                    params = _signature(f)
                    out.append(Target(f"{name}.{meth}", lambda f=f: f, params, _valid_for(f"{name}.{meth}", params)))
                elif make_inst is not None:
                    params = _signature(f)
                    if meth == "__call__":
                        params = [inspect.Parameter("t", inspect.Parameter.POSITIONAL_OR_KEYWORD)]
                    try:
                        valid = _valid_for(f"{name}.{meth}", params)
                    except KeyError:
                        continue
                    out.append(Target(f"{name}.{meth}", lambda mk=make_inst, m=meth: getattr(mk(), m),
                                      params, valid))
        elif callable(obj):
            params = _signature(obj)
            out.append(Target(name, lambda obj=obj: obj, params, _valid_for(name, params)))
    # the property setters
    value = inspect.Parameter("value", inspect.Parameter.POSITIONAL_ONLY)
    for cls, prop, good in [("Plant", "wall", (0.02, 1e5, 100.0)), ("Plant", "valve_time_constant", 1.6e-3),
                            ("Plant", "full_state", [0.0, 0.0, 3e5, 3e5, 0.0, 0.0, 0.0, 0.0, 0.0]),
                            ("FidelityPlant", "wall", (0.02, 1e5, 100.0)),
                            ("FidelityPlant", "valve_time_constant", 1.6e-3),
                            ("FidelityPlant", "full_state", [0.0, 0.0, 3e5, 3e5, 293.15, 293.15, 0.0, 0.0, 0.0, 0.0])]:
        make_inst = inst[cls]

        def setter(mk: Callable[[], Any] = make_inst, p: str = prop) -> Callable[[Any], None]:
            target = mk()
            return lambda value: setattr(target, p, value)

        out.append(Target(f"{cls}.{prop}=", setter, [value], {"value": good}))
    for name in ("simulate", "simulate_batch", "sweep"):
        f = getattr(pc, name)
        params = _signature(f)
        valid = {"params": P, "controller": pc.SlidingModeController(P)} | SIM
        if name != "simulate":
            valid["n"] = 2
        group = "sweep" if name == "sweep" else "core"
        if name == "sweep":
            valid["progress"] = False
        out.append(Target(name, lambda f=f: f, params, valid, group))
        # the same on the full plant, the controller inverting its ISO 6358 valve
        full = pc.Fidelity.full_plant(P)
        ctrl = pc.SlidingModeController(P, iso6358=full.options()["iso6358"], deadband=0.01)
        out.append(Target(f"{name}[full plant]", lambda f=f: f, params,
                          valid | {"controller": ctrl, "fidelity": full}, group))
    for t in out:
        if t.name.startswith(("SimResult.", "BatchResult.", "SweepResult.")):
            t.group = "results"
        elif getattr(getattr(pc, t.name, None), "__module__", "") == "pneuctl.physics":
            t.group = "physics"
        elif t.name in ("fit", "fit_friction"):  # a least-squares fit per call: the long campaign's, own group
            t.group = "fit"
    return out + python_layer_targets()


def python_layer_targets() -> list[Target]:
    """The Python layers' callables: the sweep helpers, the interop
    functions, the gym environments and the results' methods."""
    out: list[Target] = []
    sw = importlib.import_module("pneuctl.sweep")
    for name in ("run_seeds", "chunk_bounds"):
        f = getattr(sw, name)
        params = _signature(f)
        out.append(Target(f"sweep.{name}", lambda f=f: f, params, _valid_for(name, params), "sweep"))
    try:
        io = importlib.import_module("pneuctl.interop")
    except ImportError:  # python-control is optional
        io = None
    if io is not None:
        valid = {"plant_nlsys": {"params": P}, "plant_dsys": {"params": P},
                 "controller_nlsys": {"controller": pc.SlidingModeController(P)},
                 "closed_loop_nlsys": {"params": P, "controller": pc.SlidingModeController(P), "x_ref": 0.0,
                                       "k_ref": 6000.0}}
        for name in io.__all__:
            f = getattr(io, name)
            out.append(Target(f"interop.{name}", lambda f=f: f, _signature(f), valid[name], "interop"))
    try:
        gym = importlib.import_module("pneuctl.gym")
    except ImportError:  # gymnasium is optional
        gym = None
    if gym is not None:
        kw = inspect.Parameter.KEYWORD_ONLY
        options = [inspect.Parameter(o, kw) for o in GYM_OPTIONS]
        for name in ("CylinderEnv", "ForceStiffnessEnv"):
            cls = getattr(gym, name)
            out.append(Target(f"gym.{name}", lambda c=cls: c, options, {}, "gym"))

            def env(c: Any = cls) -> Any:
                e = c()
                e.reset(seed=0)
                return e

            out.append(Target(f"gym.{name}.step", lambda e=env: e().step,
                              [inspect.Parameter("action", inspect.Parameter.POSITIONAL_ONLY)],
                              {"action": np.zeros(2, dtype=np.float32)}, "gym"))
            out.append(Target(f"gym.{name}.reset", lambda c=cls: c().reset,
                              [inspect.Parameter("seed", kw), inspect.Parameter("options", kw)], {}, "gym"))
        for name in ("CylinderVectorEnv", "ForceStiffnessVectorEnv"):
            cls = getattr(gym, name)
            out.append(Target(f"gym.{name}", lambda c=cls: c,
                              [inspect.Parameter("num_envs", inspect.Parameter.POSITIONAL_OR_KEYWORD), *options],
                              {"num_envs": 2}, "gym"))

            def venv(c: Any = cls) -> Any:
                e = c(2)
                e.reset(seed=0)
                return e

            out.append(Target(f"gym.{name}.step", lambda e=venv: e().step,
                              [inspect.Parameter("actions", inspect.Parameter.POSITIONAL_ONLY)],
                              {"actions": np.zeros((2, 2), dtype=np.float32)}, "gym"))
    batch = pc.simulate_batch(P, pc.SlidingModeController(P), n=2, **SIM)
    out.append(Target("BatchResult[]", lambda: batch.__getitem__,
                      [inspect.Parameter("index", inspect.Parameter.POSITIONAL_ONLY)], {"index": 0}, "results"))
    return out


#: Hostile per-run arguments of simulate_batch (mixed lists, wrong lengths, wrong kinds).
STRUCTURED: list[Callable[[Any], dict[str, Any]]] = [
    lambda c: {"controller": [c, "x"]},
    lambda c: {"controller": [c, pc.FourWayForceController(P)]},
    lambda c: {"controller": [c, c, c]},
    lambda c: {"controller": []},
    lambda c: {"sensors": [None, pc.Sensors()]},
    lambda c: {"sensors": [pc.Sensors(), 3]},
    lambda c: {"seeds": [1, 2]},
    lambda c: {"seeds": [1, -2], "sensors": pc.Sensors()},
    lambda c: {"seeds": [1.5, 2], "sensors": pc.Sensors()},
    lambda c: {"seeds": np.array([2**63, 1], dtype=np.uint64), "sensors": pc.Sensors()},
    lambda c: {"valve_time_constant": [1e-3, math.nan]},
    lambda c: {"valve_time_constant": misaligned(2, 1e-3)},
    lambda c: {"walls": misaligned(6, 1e3).reshape(2, 3)},
    lambda c: {"walls": [[0.02, 1e5, 10.0, 1e-3, 1e308], [0.02, 1e5, 10.0, 0.0, 0.0]]},
    lambda c: {"states": np.asfortranarray(np.tile([0.0, 0.0, 3e5, 3e5], (2, 1)))},
    lambda c: {"states": np.tile([0.0, 0.0, 3e5, 3e5], (2, 2))[:, ::2]},
    lambda c: {"states": np.tile(np.float32([0.0, 0.0, 3e5, 3e5]), (2, 1))},
    lambda c: {"plant": {"temperature": [1e308, 1e308]}},
    lambda c: {"model": {"temperature": [293.0, 5e-324]}},
    lambda c: {"plant": {"mass": misaligned(2, 10.0)}},
    lambda c: {"k": [[1e308, 1.0], [1.0, 1.0]]},
    lambda c: {"x_ref": [0.0, 1e308]},
    lambda c: {"x_ref": [pc.Reference.sine(0.01, 1.0), "a"]},
    lambda c: {"force_law": [pc.ContactForceLaw(50.0, 900.0), pc.ContactForceLaw(50.0, 900.0)],
               "x_ref": None},
    lambda c: {"threads": 10**9},
    lambda c: {"n": 2**64},
    lambda c: {"record_every": RaisingFloat()},
    lambda c: {"fidelity": [None, pc.Fidelity.full_plant(P)]},
    lambda c: {"fidelity": [pc.Fidelity(friction="lugre"), "full"]},
    lambda c: {"fidelity": [pc.Fidelity(tube_length=100.0), None], "substeps": 1000},
    lambda c: {"fidelity": [pc.Fidelity(heat_transfer=1e6, tube_length=0.01)] * 2, "substeps": 1},
    lambda c: {"fidelity": [pc.Fidelity(tube_length=0.3, tube_segments=32), None], "substeps": 1},
    lambda c: {"fidelity": [pc.Fidelity(tube_length=0.05, tube_segments=2, heat_transfer=1e6)] * 2, "substeps": 50},
    lambda c: {"fidelity": [pc.Fidelity(tube_length=100.0, tube_diameter=0.1, tube_segments=32)] * 2},
    lambda c: {"fidelity": (pc.Fidelity(),)},
]


def valid_call_fails(t: Target) -> str | None:
    """The error of target t's valid call, or None when it succeeds (a
    fuzzer whose valid calls fail would test nothing but the first check)."""
    f = t.make()
    pos = [p for p in t.params if p.kind == p.POSITIONAL_ONLY]
    try:
        _invoke(f, pos, dict(t.valid))
    except Exception as e:
        return f"{t.name}: {type(e).__name__}: {e}"
    return None


def call(t: Target, args: dict[str, Any], memory_ok: bool = False) -> str | None:
    """Call target t with args: the finding, or None if it behaved
    (``memory_ok``: a MemoryError is an answer too, in a memory-capped worker)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", pc.PneuctlWarning)  # unit-slip warnings are expected here
        try:
            f = t.make()
        except Exception as e:
            return f"building the target failed: {type(e).__name__}: {e}"
        me = getattr(f, "__self__", None)
        args = {k: (ReentrantFloat(v.value, me) if isinstance(v, ReentrantFloat) else v) for k, v in args.items()}
        pos = [p for p in t.params if p.kind == p.POSITIONAL_ONLY]
        if CALL_SECONDS:
            signal.signal(signal.SIGALRM, _alarm)
            signal.setitimer(signal.ITIMER_REAL, CALL_SECONDS)
        try:
            try:
                result = _invoke(f, pos, args)
            finally:
                if CALL_SECONDS:
                    signal.setitimer(signal.ITIMER_REAL, 0.0)
        except CallTimeout:
            return f"still running after {CALL_SECONDS:g} s (work not refused before it started)"
        except pc.PneuctlError:
            return None
        except HostileError:
            return None
        except MemoryError as e:
            return None if memory_ok else f"MemoryError: {e}"
        except Exception as e:
            return f"{type(e).__name__}: {str(e)[:300]}"
    bad = finite_everywhere(result)
    return f"non-finite number at {bad}" if bad else None


def _invoke(f: Callable[..., Any], pos: list[inspect.Parameter], args: dict[str, Any]) -> Any:
    if pos:
        names = {p.name for p in pos}
        return f(*[args[p.name] for p in pos if p.name in args], **{k: v for k, v in args.items() if k not in names})
    return f(**args)


def cases(ts: list[Target], rng: random.Random, budget: int) -> Iterator[tuple[Target, dict[str, Any]]]:
    """Every target with every argument set to every hostile value in turn,
    then random calls with one to three hostile arguments, until budget."""
    n = 0
    for t in ts:
        yield t, dict(t.valid)
        n += 1
        for p in t.params:
            if p.kind == p.VAR_KEYWORD:
                continue
            for h in HOSTILE:
                yield t, {**t.valid, p.name: h}
                n += 1
    fields = [f["name"] for f in pc.ActuatorParams.fields()]
    params_targets = [t for t in ts if t.name in ("ActuatorParams", "ActuatorParams.replace")]
    for t in params_targets:
        for field in fields:
            for h in HOSTILE:
                yield t, {field: h}
                n += 1
    c = pc.SlidingModeController(P)
    for batch in (t for t in ts if t.name in ("simulate_batch", "sweep")):  # sweep slices the same per-run args
        for extra in STRUCTURED:
            yield batch, {**batch.valid, **extra(c)}
            n += 1
    while n < budget:
        t = rng.choice(ts)
        args = dict(t.valid)
        names = [p.name for p in t.params if p.kind != p.VAR_KEYWORD]
        if t.name in ("ActuatorParams", "ActuatorParams.replace"):
            names = fields
        if not names:
            continue
        for name in rng.sample(names, min(len(names), rng.randint(1, 3))):
            args[name] = rng.choice(HOSTILE)
        yield t, args
        n += 1


def _shown(t: Target, args: dict[str, Any]) -> dict[str, Any]:
    """The arguments of a call that differ from the valid call (arrays by shape)."""
    return {k: (v if not isinstance(v, np.ndarray) else f"{type(v).__name__}{v.shape}") for k, v in args.items()
            if t.valid.get(k, "<none>") is not v}


def run(budget: int, seed: int = 0, progress: bool = False, groups: tuple[str, ...] = GROUPS,
        trace: bool = False) -> tuple[int, list[str]]:
    """Run about ``budget`` calls on the targets of ``groups``; the number
    made and the findings, each "[group] name(args): what came out"
    (``trace``: print each call before making it, so that a worker that
    dies names the call that killed it; see ``isolated``)."""
    ts = [t for t in targets() if t.group in groups]
    rng = random.Random(seed)
    findings: list[str] = []
    calls = 0
    t0 = time.perf_counter()
    for t, args in cases(ts, rng, budget):
        if trace:
            print(f"CALL [{t.group}] {t.name}({_shown(t, args)})", flush=True)
        bad = call(t, args)
        calls += 1
        if bad:
            findings.append(f"[{t.group}] {t.name}({_shown(t, args)}): {bad}")
            if trace:
                print(findings[-1], flush=True)
        if progress and calls % 20000 == 0:
            print(f"{calls} calls, {len(findings)} findings, {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    if trace:
        print(f"CALLS {calls}", flush=True)
    return calls, findings


def _worker(body: str, gib: float | None = None, timeout: float = 3600.0) -> tuple[int, list[str]]:
    """Run ``body`` (calls into this module, printing "CALL ..." before each
    call, each finding, and "CALLS n" at the end) in a fresh interpreter,
    its address space capped at ``gib`` GiB if given: the calls made and
    the findings, with the worker's death (a signal: a segfault, an abort)
    a finding that names the call it died in."""
    pre = "import sys\n"
    if gib is not None:
        cap = int(gib * 2**30)
        pre += f"import resource\nresource.setrlimit(resource.RLIMIT_AS, ({cap}, {cap}))\n"
    pre += f"sys.path.insert(0, {str(__file__.rsplit('/', 1)[0])!r})\nimport fuzz_api\n"
    out = subprocess.run([sys.executable, "-c", pre + body], capture_output=True, text=True, timeout=timeout,
                         check=False)
    lines = out.stdout.splitlines()
    findings = [ln for ln in lines if ln.startswith("[")]
    done = next((int(ln.split()[1]) for ln in lines if ln.startswith("CALLS ")), -1)
    if done < 0:  # no "CALLS n": the worker died (a signal) or a traceback ended it
        last = next((ln[5:] for ln in reversed(lines) if ln.startswith("CALL ")), "? (before the first call)")
        group = last[1:last.index("]")] if last.startswith("[") else "core"
        done = sum(ln.startswith("CALL ") for ln in lines)
        findings.append(f"[{group}] the worker died (return code {out.returncode}) in {last}: "
                        f"{out.stderr.strip()[-300:]}")
    return done, findings


def isolated(budget: int, seed: int, group: str) -> tuple[int, list[str]]:
    """``run`` on one group in a worker process (a crash there is a finding, not the end of the campaign)."""
    return _worker(f"fuzz_api.CALL_SECONDS = 10.0\nfuzz_api.run({budget}, {seed}, groups=({group!r},), trace=True)")


#: Specials written over each 8-byte window of a pickled object's state.
MUTATIONS = [struct.pack("<d", v) for v in (math.nan, math.inf, -1.0, 5e-324, 1e308, -1e308)] + [b"\xff" * 8]


def _env_batch() -> Any:
    from pneuctl.gym._config import make_batch

    return make_batch("valves", 2, "next_step")


def _probe_env_batch(env: Any) -> Any:
    """A restored EnvBatch's observation, then a step and a reset."""
    n = env.num_envs
    out = [env.observe(), env.step(np.zeros((n, 2), dtype=np.float32))]
    out.append(env.reset([None] * n))
    return out


def _probe(obj: Any, cls: str, all_targets: list[Target]) -> str | None:
    """Call a restored object's methods (their valid calls): the finding, or None."""
    if cls == "EnvBatch":
        return call(Target("EnvBatch", lambda: _probe_env_batch, [inspect.Parameter("env", 0)], {}), {"env": obj})
    ts = [t for t in all_targets if t.name.startswith(f"{cls}.") and not t.name.endswith("=") and t.group == "core"]
    for t in ts:
        meth = t.name.split(".", 1)[1]
        f = getattr(obj, meth, None)
        if f is None or isinstance(inspect.getattr_static(type(obj), meth, None), staticmethod):
            continue
        probe = Target(t.name, lambda f=f: f, t.params, t.valid)
        bad = call(probe, dict(t.valid))
        if bad:
            return f"{t.name} after restore: {bad}"
    return None


def mutate_pickles(step: int = 1, limit: int | None = None) -> tuple[int, list[str]]:
    """Restore every pickled class with each 8-byte window of its state
    overwritten by each of ``MUTATIONS`` (every ``step``-th offset, at most
    ``limit`` restores per class), then call the restored object: a restore
    must raise ``InputError`` or give an object whose calls behave. The
    number of restores and the findings."""
    findings: list[str] = []
    n = 0
    all_targets = targets()
    for cls, mk in {**_instances(), "EnvBatch": _env_batch}.items():
        obj = mk()
        reduced = obj.__reduce__() if hasattr(type(obj), "__reduce__") else None
        if not (isinstance(reduced, tuple) and len(reduced) == 2 and isinstance(reduced[1], tuple)
                and reduced[1] and isinstance(reduced[1][-1], bytes)):
            continue  # a Python dataclass: pickled by Python
        restore, args = reduced
        data = args[-1]
        done = 0
        for at in range(8, max(8, len(data) - 7), step):
            for m in MUTATIONS:
                if limit is not None and done >= limit:
                    break
                bad_bytes = data[:at] + m + data[at + 8:]
                n += 1
                done += 1
                try:
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore", pc.PneuctlWarning)
                        back = restore(*args[:-1], bad_bytes)
                except pc.PneuctlError:
                    continue
                except Exception as e:
                    findings.append(f"[core] {cls} restored from bytes mutated at {at}: {type(e).__name__}: {e}")
                    continue
                bad = _probe(back, cls, all_targets)
                if bad:
                    findings.append(f"[core] {cls} mutated at {at} ({m.hex()}): {bad}")
        # and a pickle of it, through pickle itself
        pickle.loads(pickle.dumps(obj))
    return n, findings


def capped(calls: int = 2000, gib: float = 8.0, seed: int = 0,
           groups: tuple[str, ...] = ("core",)) -> tuple[int, list[str]]:
    """Run memory-hungry calls (``MEMORY_HOSTILE`` in each argument of each
    target of ``groups``) in a worker whose address space is capped at
    ``gib`` GiB: each must return, or raise a PneuctlError or MemoryError;
    the worker dying (a Rust allocation abort, a segfault) is a finding."""
    return _worker(f"fuzz_api.CALL_SECONDS = 10.0\nfuzz_api._capped_main({calls}, {seed}, {groups!r})", gib=gib)


def _capped_main(calls: int, seed: int, groups: tuple[str, ...]) -> None:
    """The capped worker's loop (see ``capped``)."""
    ts = [t for t in targets() if t.group in groups]
    rng = random.Random(seed)
    n = 0
    work = [(t, p.name, h) for t in ts for p in t.params if p.kind != p.VAR_KEYWORD for h in MEMORY_HOSTILE]
    rng.shuffle(work)
    for t, name, h in work[:calls]:
        args = {**t.valid, name: h}
        print(f"CALL [{t.group}] {t.name}({_shown(t, args)})", flush=True)
        bad = call(t, args, memory_ok=True)
        n += 1
        if bad:
            print(f"[{t.group}] {t.name}({_shown(t, args)}): {bad}", flush=True)
    print(f"CALLS {n}", flush=True)


def report(findings: list[str], shown: int = 20) -> None:
    """Print the findings grouped by layer, the count of each group first."""
    for g in GROUPS:
        mine = [f for f in findings if f.startswith(f"[{g}]")]
        if mine:
            print(f"{g}: {len(mine)} findings")
            for f in mine[:shown]:
                print("  ", f)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=1_000_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--only", choices=GROUPS, action="append",
                    help="fuzz only this group of callables (repeatable; default: all)")
    ap.add_argument("--no-pickles", action="store_true", help="skip the mutated-pickle restores")
    ap.add_argument("--no-capped", action="store_true", help="skip the memory-capped worker")
    args = ap.parse_args(argv)
    groups = tuple(args.only or GROUPS)
    ts = [t for t in targets() if t.group in groups]
    broken = [e for t in ts if (e := valid_call_fails(t))]
    for e in broken:
        print("valid call fails:", e)
    # each group in its own worker: a crash in one is reported, and the others still run
    calls, findings = 0, []
    for g in groups:
        share = args.calls if g == "core" else max(1000, args.calls // 20)
        n, more = isolated(share, args.seed, g)
        print(f"{g}: {n} calls, {len(more)} findings", file=sys.stderr)
        calls += n
        findings += more
    if "core" in groups and not args.no_pickles:
        restores, more = mutate_pickles()
        calls += restores
        findings += more
    if "core" in groups and not args.no_capped:
        capped_calls, more = capped(seed=args.seed, groups=groups)
        calls += capped_calls
        findings += more
    print(f"{calls} calls, {len(ts)} callables, {len(findings)} findings")
    report(findings)
    return 1 if findings or broken else 0


if __name__ == "__main__":
    raise SystemExit(main())
