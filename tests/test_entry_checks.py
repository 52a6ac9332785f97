"""The Python layers check their arguments at their entry as the binding
does: the project's errors (PneuctlTypeError / InputError) naming the
argument, never an AttributeError, a numpy IndexError or a bare TypeError
from somewhere inside."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

import pneuctl as pc

P = pc.ActuatorParams()
C = pc.SlidingModeController(P)


@pytest.fixture(scope="module")
def batch() -> pc.BatchResult:
    return pc.simulate_batch(P, C, duration=0.01, x_ref=0.0, k_ref=5000.0, n=3)


@pytest.mark.parametrize("bad", [1.0, "0", True, np.bool_(False), None, slice(0, 2), [0], np.float64(1.0),
                                 np.array([0, 1]), np.array([1])])
def test_a_run_index_that_is_no_integer_is_a_type_error(batch: pc.BatchResult, bad: Any) -> None:
    # batch[1.0] raised numpy's IndexError ("only integers, slices ...").
    with pytest.raises(pc.PneuctlTypeError, match=r"argument 'i': expected an integer run index"):
        batch[bad]


@pytest.mark.parametrize("bad", [3, -4, 2**70])
def test_a_run_index_outside_the_batch_is_an_input_error_and_an_index_error(batch: pc.BatchResult, bad: int) -> None:
    with pytest.raises(pc.InputError, match=rf"argument i = {bad} is invalid: must be within \[-3, 3\)") as e:
        batch[bad]
    assert isinstance(e.value, IndexError), "iteration by index stops at it"


def test_runs_index_and_iterate(batch: pc.BatchResult) -> None:
    runs = list(batch)
    assert len(runs) == 3 and all(isinstance(r, pc.SimResult) for r in runs)
    assert np.array_equal(batch[-1].x, batch.x[2]) and np.array_equal(batch[np.int64(1)].x, batch.x[1])
    assert batch[np.array(0)].final_state == tuple(batch.final_state[0])


@pytest.mark.parametrize(("options", "error", "name"), [
    ({"path": 3}, pc.PneuctlTypeError, "path"),
    ({"path": [b"x.png"]}, pc.PneuctlTypeError, "path"),
    ({"title": 5}, pc.PneuctlTypeError, "title"),
    ({"band_edge": "middle"}, pc.InputError, "band_edge"),
    ({"band_edge": np.array(["min"])}, pc.InputError, "band_edge"),
    ({"stiffness_demand": "yes"}, pc.PneuctlTypeError, "stiffness_demand"),
    ({"measured": 1}, pc.PneuctlTypeError, "measured"),
    ({"notes": "one line"}, pc.PneuctlTypeError, "notes"),
    ({"notes": [1, 2]}, pc.PneuctlTypeError, "notes"),
    ({"k_model": np.zeros(3)}, pc.InputError, "k_model"),
    ({"k_model": "k"}, pc.PneuctlError, "k_model"),
    ({"steady_from": "soon"}, pc.PneuctlError, "steady_from"),
    ({"steady_from": float("nan")}, pc.InputError, "steady_from"),
])
def test_plot_checks_its_arguments_first(batch: pc.BatchResult, options: dict[str, Any], error: type,
                                         name: str) -> None:
    pytest.importorskip("matplotlib")
    # plot(path=3) got as far as savefig: AttributeError, after drawing the figure.
    with pytest.raises(error, match=name):
        batch[0].plot(**options)


def test_plot_refuses_what_is_no_result() -> None:
    pytest.importorskip("matplotlib")
    from pneuctl.plotting import plot_result

    with pytest.raises(pc.PneuctlTypeError, match="argument 'r': expected a SimResult"):
        plot_result({"t": np.zeros(3)})  # type: ignore[arg-type]


def test_plot_refuses_a_whole_batch(batch: pc.BatchResult) -> None:
    # A BatchResult has every attribute of a run, as (N, T) arrays: refused by
    # shape, naming the way to one run.
    pytest.importorskip("matplotlib")
    from pneuctl.plotting import plot_result

    with pytest.raises(pc.PneuctlTypeError, match=r"argument 'r': expected a SimResult \(one run\).*batch\[i\]"):
        plot_result(batch)  # type: ignore[arg-type]


def test_plot_takes_a_path_like(batch: pc.BatchResult, tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    batch[0].plot(path=tmp_path / "run.png", notes=("a note",), k_model=batch[0].k)
    assert (tmp_path / "run.png").stat().st_size > 0


class _LyingLength:
    """Claims 1e18 items (numpy's np.ndim would try to allocate them)."""

    def __len__(self) -> int:
        return 10**18

    def __getitem__(self, i: int) -> float:
        if i < 3:
            return 0.0
        raise IndexError(i)


@pytest.mark.parametrize("call", [
    lambda v: pc.physics.force(v, P), lambda v: pc.physics.stiffness(v, P),
    lambda v: pc.physics.mass_flow(v, 1e5, 1e-6, P), lambda v: pc.physics.mass_flow(6e5, v, 1e-6, P),
    lambda v: pc.physics.mass_flow(6e5, 1e5, v, P),
])
def test_the_physics_helpers_trust_no_len(call: Any) -> None:
    # a MemoryError from np.ndim building an array of 1e18 items (fuzz_api, lying __len__)
    with pytest.raises((pc.InputError, pc.PneuctlTypeError)):
        call(_LyingLength())


@pytest.mark.parametrize("env", ["CylinderEnv", "ForceStiffnessEnv"])
def test_an_array_task_is_refused_at_once_by_name(env: str) -> None:
    # a ValueError ("truth value of an array"), and a broadcast view of 4e9 entries compared for 10 s
    pytest.importorskip("gymnasium")
    from pneuctl import gym

    class NeverCompared:
        def __eq__(self, other: object) -> bool:  # an array compares element by element: 4e9 of them here
            raise AssertionError("the task was compared before it was checked")

        __hash__ = object.__hash__

    for task in (np.array(["position", "contact"]), np.broadcast_to(0.0, (10**9, 4)), NeverCompared()):
        with pytest.raises((pc.InputError, pc.PneuctlTypeError), match="task"):
            getattr(gym, env)(task=task)


def test_control_per_step_none_is_its_default() -> None:
    # the batch took None as the default, the render rate's int(None) did not
    pytest.importorskip("gymnasium")
    from pneuctl import gym

    env = gym.ForceStiffnessEnv(control_per_step=None)
    assert env.metadata["render_fps"] == gym.ForceStiffnessEnv().metadata["render_fps"]
