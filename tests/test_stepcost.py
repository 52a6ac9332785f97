"""The step() fast paths (issue 27: the binding leaves the checks the core
repeats to the core) report the same errors, in the same order, as before."""

from __future__ import annotations

import math

import pytest

import pneuctl as pc

P = pc.ActuatorParams()
BAD_STATES = [
    ((0.0, 0.0, -1.0, 2e5), r"state\.p_a"),
    ((0.0, 0.0, 2e5, math.nan), r"state\.p_b"),
    ((0.0, 1e9, 2e5, 2e5), r"state\.v"),
    ((10.0, 0.0, 2e5, 2e5), r"state\.x"),
]


@pytest.mark.parametrize("mode", ["track", "max_stiffness", "min_stiffness"])
@pytest.mark.parametrize(("state", "field"), BAD_STATES)
def test_smc_bad_state_reported_first_with_or_without_k_d(mode: str, state: tuple, field: str) -> None:
    c = pc.SlidingModeController(P, mode=mode)
    msgs = []
    for kw in ({}, {"k_d": 8000.0}, {"k_d": 8000.0, "dk_d": math.nan}, {"df_d": math.inf}):
        with pytest.raises(pc.InputError, match=field) as e:
            c.step(state, 0.0, **kw)
        msgs.append(str(e.value))
    assert len(set(msgs)) == 1, msgs  # one message, whichever path found it


def test_smc_missing_k_d_after_a_good_state() -> None:
    c = pc.SlidingModeController(P)
    with pytest.raises(pc.InputError, match="k_d is required"):
        c.step(pc.Plant(P).state, 0.0)


def test_plant_step_checks_n_before_the_areas() -> None:
    pl = pc.Plant(P)
    s0 = pl.full_state
    with pytest.raises(pc.InputError, match=r"\bn\b"):
        pl.step(math.nan, 1.0, n=0)
    with pytest.raises(pc.InputError, match="area_a"):
        pl.step(math.nan, 0.0)
    with pytest.raises(pc.InputError, match="area_b"):
        pl.step(0.0, 1.0)
    with pytest.raises(pc.InputError, match="f_ext"):
        pl.step(0.0, 0.0, f_ext=math.inf)
    assert pl.full_state == s0  # refused calls leave the plant as it was
    assert pl.step(0.0, 0.0) == pc.Plant(P).step(0.0, 0.0, n=1)
