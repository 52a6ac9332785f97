"""pneuctl.fit_friction on pull tests of the plant with known friction: the
Stribeck curve's 95 % intervals cover the truth over noise seeds, LuGre's
bristles are recovered from the transients, and a log that is no pull test
(speed not held, one direction only, unequal or non-finite columns) gets an
error or a warning naming the argument."""

from __future__ import annotations

import numpy as np
import pytest

import pneuctl as pc
from pneuctl.friction import pull_test, run_pull_test

P = pc.ActuatorParams()
#: The plant's friction: F_c, F_s, v_s, B (N, N, m/s, N s/m).
TRUTH = {"friction_coulomb": 10.0, "friction_static": 15.0, "stribeck_velocity": 0.01, "friction_viscous": 20.0}
SPEEDS = (0.003, 0.006, 0.012, 0.025, 0.05, 0.1)
SEEDS = 20


def _rig(friction: str, **extra: float) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    t, x_d, v_d = pull_test(P, speeds=SPEEDS, travel=0.4)
    # v_eps 0.1 mm/s: the plant's sign smoothing tanh(v/v_eps) is 1 at every tested speed
    fid = pc.Fidelity(friction=friction, **TRUTH, **extra)
    return t, run_pull_test(pc.FidelityPlant(P, fid, dt=1e-4), t, x_d, v_d)


@pytest.fixture(scope="module")
def stribeck_rig() -> tuple[np.ndarray, dict[str, np.ndarray]]:
    return _rig("stribeck", friction_smoothing=1e-4)


def _noisy(r: dict[str, np.ndarray], seed: int) -> dict[str, np.ndarray]:
    """The rig's sensors: a 0.2 N load cell, 200 Pa transducers, a 1 um encoder."""
    rng = np.random.default_rng(seed)
    n = len(r["x"])
    return {"x": np.round(r["x"] / 1e-6) * 1e-6, "force": r["force"] + rng.normal(0.0, 0.2, n),
            "p_a": r["p_a"] + rng.normal(0.0, 200.0, n), "p_b": r["p_b"] + rng.normal(0.0, 200.0, n)}


def test_stribeck_intervals_cover_the_truth_over_seeds(stribeck_rig) -> None:
    t, r = stribeck_rig
    covered = dict.fromkeys(TRUTH, 0)
    for seed in range(SEEDS):
        res = pc.fit_friction(t=t, params=P, **_noisy(r, seed))
        assert res.names == tuple(TRUTH) and len(res.speeds) == 2 * len(SPEEDS)
        for name, (lo, hi) in res.interval(0.95).items():
            covered[name] += lo <= TRUTH[name] <= hi
            assert hi - lo < 0.2 * TRUTH[name], (name, lo, hi)  # informative, not vacuous
    # 95 % intervals: at least 16 of 20 (P(fewer) = 1.6 % for a true 95 % interval)
    for name, k in covered.items():
        assert k >= 16, (name, k)


def test_the_fit_gives_fidelity_options_and_the_curve(stribeck_rig) -> None:
    t, r = stribeck_rig
    res = pc.fit_friction(t=t, v=r["v"], params=P, **_noisy(r, 0))
    fid = pc.Fidelity(**res.fidelity_options())
    assert fid.options()["friction"] == "stribeck"
    assert fid.options()["friction_static"] == pytest.approx(15.0, rel=0.01)
    np.testing.assert_allclose(res.curve(res.speeds), res.forces, atol=0.1)


def test_lugre_bristles_from_the_transients() -> None:
    t, r = _rig("lugre", bristle_stiffness=1e5, bristle_damping=1e3)
    res = pc.fit_friction(t=t, params=P, model="lugre", **_noisy(r, 1))
    assert res.names[-2:] == ("bristle_stiffness", "bristle_damping")
    assert res["bristle_stiffness"] == pytest.approx(1e5, rel=0.15)
    assert res["bristle_damping"] == pytest.approx(1e3, rel=0.15)
    for name, value in TRUTH.items():
        assert res[name] == pytest.approx(value, rel=0.05), name
    assert np.all(res.stderr > 0)


def test_a_speed_not_held_is_refused_naming_v_and_the_rows(stribeck_rig) -> None:
    t, r = stribeck_rig
    # each stroke's speed grows from 0.3 to 1.7 times the rig's
    ramp = r["v"].copy()
    moving = np.flatnonzero(np.abs(ramp) > 1e-4)
    for run in np.split(moving, np.flatnonzero(np.diff(moving) > 1) + 1):
        ramp[run] *= np.linspace(0.3, 1.7, len(run))
    with pytest.raises(pc.InputError, match=r"argument 'v': rows \d+ to \d+ are not at constant speed"):
        pc.fit_friction(v=ramp, t=t, params=P, **_noisy(r, 0))


def test_one_direction_only_warns_naming_the_argument(stribeck_rig) -> None:
    _, r = stribeck_rig
    forward = r["v"] > 0.0
    one_way = {k: v[forward] for k, v in _noisy(r, 0).items()}
    with pytest.warns(pc.PneuctlWarning, match=r"argument 'v': the rod moved one way only"):
        pc.fit_friction(v=r["v"][forward], params=P, **one_way)


def test_bad_columns_are_named() -> None:
    n = 100
    ok = {"x": np.zeros(n), "force": np.zeros(n), "p_a": np.full(n, 2e5), "p_b": np.full(n, 2e5),
          "t": np.arange(n) * 1e-3}
    with pytest.raises(pc.InputError, match=r"argument 'force': 99 samples, but x has 100"):
        pc.fit_friction(**{**ok, "force": np.zeros(n - 1)})
    bad = ok["p_a"].copy()
    bad[7] = np.nan
    with pytest.raises(pc.InputError, match=r"argument 'p_a': row 7 is nan"):
        pc.fit_friction(**{**ok, "p_a": bad})
    with pytest.raises(pc.InputError, match=r"arguments 'v' and 't'"):
        pc.fit_friction(**{k: v for k, v in ok.items() if k != "t"})
    with pytest.raises(pc.InputError, match=r"argument 'model'"):
        pc.fit_friction(**ok, model="dahl")
    with pytest.raises(pc.InputError, match=r"argument 't'.*lugre"):
        pc.fit_friction(**{k: v for k, v in ok.items() if k != "t"}, v=np.zeros(n), model="lugre")
    with pytest.raises(pc.InputError, match=r"argument 't': row 5"):
        pc.fit_friction(**{**ok, "t": np.r_[ok["t"][:5], ok["t"][:95]]})
    # at rest throughout: no segment to fit
    with pytest.raises(pc.InputError, match=r"0 constant-speed segments"):
        pc.fit_friction(**ok, v=np.full(n, 1e-3) * 0.0, min_speed=1e-4)
    with pytest.warns(pc.PneuctlWarning, match=r"argument 'p_b': row 0 .* absolute"), \
            pytest.raises(pc.InputError, match=r"segments"):
        pc.fit_friction(**{**ok, "p_b": np.full(n, 1.0)}, min_speed=1e-4)


def test_pull_test_commands_hold_each_speed_both_ways() -> None:
    t, x_d, v_d = pull_test(P, speeds=(0.01, 0.05), travel=0.5, rate=500.0)
    assert np.all(np.diff(t) == pytest.approx(2e-3))
    assert x_d.min() >= -0.025 - 1e-9 and x_d.max() <= 0.025 + 1e-9
    for s in (0.01, 0.05):
        assert np.any(np.isclose(v_d, s)) and np.any(np.isclose(v_d, -s))
    with pytest.raises(pc.InputError, match=r"argument 'speeds'"):
        pull_test(P, speeds=(0.01, -0.02))
    with pytest.raises(pc.InputError, match=r"argument 'travel'"):
        pull_test(P, travel=1.5)
