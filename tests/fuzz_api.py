"""A generic fuzzer of pneuctl's public API (used by tests/test_fuzz.py; run
it alone for long campaigns: ``python tests/fuzz_api.py --calls 1000000``).

It introspects the signature of every public callable (the functions of
``pneuctl.__all__``, the constructors and methods of its classes, the
property setters), builds one valid call from a table of valid values by
argument name, then replaces arguments with hostile values: NaN, inf, -0.0,
subnormals, 1e308, 2**64, numpy scalars, 0-d and misaligned arrays, bools,
strings, None, complex numbers, objects whose ``__float__`` raises or
re-enters the library. Each call must either return results with no
non-finite number in them (but for the documented NaN columns of a trace),
or raise a ``pneuctl.PneuctlError`` (or the hostile object's own
exception). Anything else (another exception, a non-finite number, a
crash) is a finding.
"""

from __future__ import annotations

import argparse
import inspect
import math
import random
import sys
import time
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

import pneuctl as pc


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
]


def _ref() -> pc.Reference:
    return pc.Reference.sine(0.01, 1.0)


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
}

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
    """One public callable: how to build it fresh and call it."""

    name: str
    make: Callable[[], Callable[..., Any]]
    params: list[inspect.Parameter]
    valid: dict[str, Any]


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
        out.append(Target(name, lambda f=f: f, params, valid))
        # the same on the full plant, the controller inverting its ISO 6358 valve
        full = pc.Fidelity.full_plant(P)
        ctrl = pc.SlidingModeController(P, iso6358=full.options()["iso6358"], deadband=0.01)
        out.append(Target(f"{name}[full plant]", lambda f=f: f, params,
                          valid | {"controller": ctrl, "fidelity": full}))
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


def call(t: Target, args: dict[str, Any]) -> str | None:
    """Call target t with args: the finding, or None if it behaved."""
    f = t.make()
    me = getattr(f, "__self__", None)
    args = {k: (ReentrantFloat(v.value, me) if isinstance(v, ReentrantFloat) else v) for k, v in args.items()}
    pos = [p for p in t.params if p.kind == p.POSITIONAL_ONLY]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", pc.PneuctlWarning)  # unit-slip warnings are expected here
        try:
            result = _invoke(f, pos, args)
        except pc.PneuctlError:
            return None
        except HostileError:
            return None
        except Exception as e:
            return f"{type(e).__name__}: {e}"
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


def run(budget: int, seed: int = 0, progress: bool = False) -> tuple[int, list[str]]:
    """Run about ``budget`` calls; the number made and the findings."""
    ts = targets()
    rng = random.Random(seed)
    findings: list[str] = []
    calls = 0
    t0 = time.perf_counter()
    for t, args in cases(ts, rng, budget):
        bad = call(t, args)
        calls += 1
        if bad:
            shown = {k: (v if not isinstance(v, np.ndarray) else f"array{v.shape}") for k, v in args.items()
                     if t.valid.get(k, "<none>") is not v}
            findings.append(f"{t.name}({shown}): {bad}")
        if progress and calls % 20000 == 0:
            print(f"{calls} calls, {len(findings)} findings, {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    return calls, findings


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=1_000_000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    broken = [e for t in targets() if (e := valid_call_fails(t))]
    for e in broken:
        print("valid call fails:", e)
    calls, findings = run(args.calls, args.seed, progress=True)
    print(f"{calls} calls, {len(targets())} callables, {len(findings)} findings")
    for f in findings[:50]:
        print(" ", f)
    return 1 if findings else 0


if __name__ == "__main__":
    raise SystemExit(main())
