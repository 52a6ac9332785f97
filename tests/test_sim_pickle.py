"""Every class pickles through one registry, ``_core._restore``: EnvBatch
too (its pickles of the previous format still load), and a name the
registry does not know is refused."""

from __future__ import annotations

import pickle
from typing import Any

import pytest

import pneuctl as pc
from pneuctl import _core
from pneuctl.gym import _config

P = pc.ActuatorParams()


def objects() -> dict[str, object]:
    return {
        "ActuatorParams": P, "Plant": pc.Plant(P), "SlidingModeController": pc.SlidingModeController(P),
        "PositionController": pc.PositionController(P, 20.0), "Reference": pc.Reference.sine(0.01, 1.0),
        "FourWayForceController": pc.FourWayForceController(P), "ContactForceLaw": pc.ContactForceLaw(30.0, 0.01),
        "ImpedanceLaw": pc.ImpedanceLaw(P, 0.01, 5e3, 400.0, 1.0, 50.0), "Sensors": pc.Sensors(),
        "Fidelity": pc.Fidelity(heat_transfer=30.0),
        "FidelityPlant": pc.FidelityPlant(P, fidelity=pc.Fidelity(heat_transfer=30.0)),
        "EnvBatch": _config.make_batch("valves", 2, "next_step"),
    }


@pytest.mark.parametrize("name", list(objects()))
def test_every_class_pickles_through_the_one_registry(name: str) -> None:
    obj: Any = objects()[name]
    restore, (tag, data) = obj.__reduce__()
    assert restore is _core._restore and isinstance(data, bytes)
    twin = pickle.loads(pickle.dumps(obj))
    assert type(twin) is type(obj) and pickle.dumps(twin) == pickle.dumps(obj)
    assert _core._restore(tag, data).__reduce__() == obj.__reduce__()


def test_an_env_batch_pickled_the_old_way_still_loads() -> None:
    v: Any = _config.make_batch("valves", 2, "next_step")
    _, (_, data) = v.__reduce__()
    old = _core._restore_env_batch(data)
    assert pickle.dumps(old) == pickle.dumps(v)
    with pytest.raises(pc.PneuctlTypeError, match="an EnvBatch pickle holds bytes"):
        _core._restore_env_batch("text")  # type: ignore[arg-type]


def test_an_unknown_name_is_refused() -> None:
    with pytest.raises(pc.InputError, match='cannot restore "Nothing": not a pneuctl class'):
        _core._restore("Nothing", b"PNEU")
    with pytest.raises(pc.InputError, match="EnvBatch"):
        _core._restore("EnvBatch", b"PNEU garbage")
