"""The chamber-only component: the plant's pressure rates bitwise, a plant's
pressures when driven by its motion, the soft-stop rule, copies and pickles."""

import copy
import pickle

import numpy as np
import pytest

import pneuctl
from pneuctl import ActuatorParams, Chambers, InputError, Plant


@pytest.mark.parametrize("state", [(0.01, 0.2, 3.1e5, 2.7e5), (-0.049, -0.5, 6.0e5, 1.2e5), (0.0, 0.0, 1e5, 1.1e5)])
def test_derivative_is_the_plants_bitwise(state):
    p = ActuatorParams(polytropic_n=1.2)
    x, v, pa, pb = state
    c = Chambers(p, pa, pb)
    d = c.derivative(x, v, 5e-6, -3e-6)
    full = pneuctl.derivative(state, 5e-6, -3e-6, p)
    assert d == (full[2], full[3])  # exact: the same expressions
    assert c.force == pneuctl.force(state, p)


def test_driven_by_a_plants_motion_it_follows_its_pressures():
    p = ActuatorParams()
    plant = Plant(p, dt=1e-4)
    plant.valve_time_constant = 1.6e-3
    s = plant.state
    c = Chambers(p, s[2], s[3], dt=1e-4, valve_time_constant=1.6e-3)
    worst = 0.0
    for k in range(2000):
        u = 1e-6 * np.sin(5e-3 * k)
        a = plant.state
        b = plant.step(u, -u)
        c.step(a[0], a[1], u, -u, x_end=b[0], v_end=b[1])
        assert abs(b[0]) < p.stroke / 2
        assert c.valve_area == plant.valve_area  # the same lag, bitwise
        worst = max(worst, max(abs(q - r) / r for q, r in zip(c.pressures, b[2:], strict=True)))
    # RK4 with x, v linear over the step vs the coupled RK4: the order of the step, not bitwise
    assert 0.0 < worst < 1e-6


def test_past_the_stroke_is_clamped_beyond_the_cylinder_refused():
    p = ActuatorParams()
    c = Chambers(p, 3e5, 3e5)
    h = p.stroke / 2
    assert c.derivative(h + 1e-4, 0.3, 0.0, 0.0) == c.derivative(h, 0.0, 0.0, 0.0)
    assert c.derivative(-h - 1e-4, -0.3, 0.0, 0.0) == c.derivative(-h, 0.0, 0.0, 0.0)
    # moving back in from past the stop keeps its speed
    assert c.derivative(h + 1e-4, -0.3, 0.0, 0.0) == c.derivative(h, -0.3, 0.0, 0.0)
    with pytest.raises(InputError, match=r"x.*stroke/2 \+ dead_length"):
        c.derivative(h + p.dead_length, 0.0, 0.0, 0.0)
    with pytest.raises(InputError, match="area_a"):
        c.step(0.0, 0.0, 1.0, 0.0)
    with pytest.raises(InputError, match="x_end"):
        c.step(0.0, 0.0, 0.0, 0.0, x_end=float("nan"))
    with pytest.raises(InputError, match="p_a"):
        Chambers(p, 3.0, 3e5)
    with pytest.raises(InputError, match="dt"):
        Chambers(p, 3e5, 3e5, dt=0.0)
    with pytest.raises(InputError, match="valve_time_constant"):
        Chambers(p, 3e5, 3e5, valve_time_constant=0.0)
    for n in (0, -1, 10**7 + 1):
        with pytest.raises(InputError, match=r"n.*an integer within \[1, "):
            c.step(0.0, 0.0, 0.0, 0.0, n=n)


@pytest.mark.parametrize("how", ["pickle", "copy", "deepcopy"])
def test_a_copy_keeps_the_whole_state_and_continues_bitwise(how):
    c = Chambers(ActuatorParams(), 3e5, 2e5, valve_time_constant=2e-3)
    c.step(0.01, 0.1, 3e-6, -2e-6, n=7)
    d = {"pickle": lambda o: pickle.loads(pickle.dumps(o)), "copy": copy.copy, "deepcopy": copy.deepcopy}[how](c)
    assert (d.pressures, d.valve_area, d.t, d.valve_time_constant) == (c.pressures, c.valve_area, c.t, 2e-3)
    f1 = c.step(0.01, 0.1, 3e-6, -2e-6, n=5, x_end=0.02, v_end=0.0)
    f2 = d.step(0.01, 0.1, 3e-6, -2e-6, n=5, x_end=0.02, v_end=0.0)
    assert f1 == f2 and c.pressures == d.pressures
