"""The run's arguments are defined once (``pneuctl._core.RUN_ARGUMENTS``):
the signatures of simulate and simulate_batch (compiled, stub, Python
wrappers) and sweep's per-run table agree with it, and each argument
varies per run exactly as the table says."""

from __future__ import annotations

import ast
import inspect
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import pneuctl as pc
from pneuctl import _core

P = pc.ActuatorParams()
TABLE = {a["name"]: a for a in _core.RUN_ARGUMENTS}
STUB = Path(pc.__file__).with_name("_core.pyi")


def want(call: str) -> dict[str, Any]:
    """{keyword: default} of ``call`` by the table (``inspect.Parameter.empty`` for a required one)."""
    return {a["name"]: inspect.Parameter.empty if a["required"] else a["default"]
            for a in _core.RUN_ARGUMENTS if a[call] and a["name"] != "controller"}


def keywords(sig: inspect.Signature) -> dict[str, Any]:
    ps = list(sig.parameters.values())
    assert [p.name for p in ps[:2]] == ["params", "controller"]
    assert all(p.kind is inspect.Parameter.KEYWORD_ONLY for p in ps[2:])
    return {p.name: p.default for p in ps[2:]}


def stub_keywords(name: str) -> dict[str, Any]:
    tree = ast.parse(STUB.read_text())
    (fn,) = [n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == name]
    assert [a.arg for a in fn.args.args] == ["params", "controller"]
    out = {}
    for a, d in zip(fn.args.kwonlyargs, fn.args.kw_defaults, strict=True):
        out[a.arg] = inspect.Parameter.empty if d is None else ast.literal_eval(d)
    return out


@pytest.mark.parametrize("call", ["simulate", "simulate_batch"])
def test_every_signature_is_the_tables(call: str) -> None:
    expected = want(call)
    assert keywords(inspect.signature(getattr(_core, call))) == expected
    assert keywords(inspect.signature(getattr(pc, call))) == expected
    assert stub_keywords(call) == expected
    # Same order too, where help() shows it: the compiled call and its stub.
    assert list(keywords(inspect.signature(getattr(_core, call)))) == list(expected)
    assert list(stub_keywords(call)) == list(expected)


def test_the_table_is_well_formed() -> None:
    assert len(TABLE) == len(_core.RUN_ARGUMENTS)
    assert {a["vary"] for a in _core.RUN_ARGUMENTS} <= {"shared", "list", "rows", "dict", "values", "batch"}
    # What varies per run only (rows, dicts) and how a batch runs belong to simulate_batch alone.
    for a in _core.RUN_ARGUMENTS:
        if a["vary"] in ("rows", "dict", "batch"):
            assert a["simulate_batch"] and not a["simulate"], a["name"]
        assert a["simulate"] or a["simulate_batch"], a["name"]


def test_sweeps_table_is_built_from_it() -> None:
    import importlib

    sw = importlib.import_module("pneuctl.sweep")
    assert sw._KNOWN == set(want("simulate_batch")) == sw._BATCH_KEYWORDS
    for kind, names in [("rows", sw._ROWS), ("list", sw._LISTS), ("dict", sw._DICTS), ("values", sw._VALUES)]:
        assert set(names) == {k for k, a in TABLE.items() if a["vary"] == kind and k != "controller"}, kind


C = pc.SlidingModeController(P)
#: One value per run of every argument that may vary per run (2 runs), by the table's kind.
PER_RUN: dict[str, Any] = {
    "controller": [C, pc.SlidingModeController(P, k=[20.0, 2e4])],
    "x_ref": [0.0, 0.01], "k_ref": [3000.0, 4000.0], "f_ext": [0.0, 5.0],
    "sensors": [pc.Sensors(seed=1), None], "fidelity": [None, pc.Fidelity(heat_transfer=30.0)],
    "states": np.array([pc.Plant(P).state, pc.Plant(P).state]), "k": [[20.0, 2e4], [30.0, 3e4]],
    "phi": [[10.0, 1e3], [20.0, 2e3]], "walls": [[0.05, 1e5, 10.0], [0.06, 1e5, 10.0]], "seeds": [1, 2],
    "plant": {"mass": [1.0, 2.0]}, "model": {"mass": [1.0, 2.0]}, "valve_time_constant": [1e-3, 2e-3],
}


def test_each_argument_varies_per_run_as_the_table_says() -> None:
    base: dict[str, Any] = {"duration": 0.01, "x_ref": 0.0, "k_ref": 3000.0}
    varying = {k for k, a in TABLE.items() if a["vary"] in ("list", "rows", "dict", "values")} - {"f_ref", "force_law"}
    assert varying == set(PER_RUN)
    for name, v in PER_RUN.items():
        kw = base | ({"sensors": pc.Sensors()} if name == "seeds" else {})
        if name == "controller":
            b = pc.simulate_batch(P, v, **kw)
        else:
            b = pc.simulate_batch(P, C, **(kw | {name: v}))
        assert len(b) == 2, name
    # A list of a shared argument is refused, naming it.
    for name in [k for k, a in TABLE.items() if a["vary"] == "shared" and a["simulate_batch"]]:
        with pytest.raises((pc.PneuctlTypeError, pc.InputError), match=name):
            pc.simulate_batch(P, C, n=2, **(base | {name: [base.get(name, 1e-3), base.get(name, 1e-3)]}))
