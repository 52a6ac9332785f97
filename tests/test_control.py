"""Issue 3: the sliding-mode controller, the PD loop, references, the
closed loop in Rust against the same loop in Python, and the paper's
scenarios with their tracking bounds."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import pneuctl as pc
from pneuctl.studies.scenarios import SCENARIOS, run_scenario

P = pc.ActuatorParams()
X_SINE = pc.Reference.sine(0.04, 0.5)
K_SINE = pc.Reference.sine(3000.0, 0.5, offset=8000.0)


def _after(r: pc.SimResult, skip: float = 1.0) -> np.ndarray:
    return r.t >= skip


# ---------------------------------------------------------------- scenarios


def test_fig4_matched_model_tracks_position_force_and_stiffness() -> None:
    r = run_scenario(SCENARIOS["fig4"])
    m = r.metrics(1.0)
    assert m["rms_x"] < 0.5e-3
    assert m["rms_f"] < 2.0
    assert m["rms_k"] < 0.03 * np.mean(r.k_d[_after(r)])
    assert m["time_infeasible"] == 0.0


def test_fig5_fast_motion_still_tracks() -> None:
    r = run_scenario(SCENARIOS["fig5"])
    m = r.metrics(1.0)
    assert m["rms_x"] < 2e-3
    assert m["rms_k"] < 0.10 * np.mean(r.k_d[_after(r)])


def test_all_scenarios_keep_stiffness_demand_feasible() -> None:
    for name in ("fig4", "fig5", "fig6"):
        r = run_scenario(SCENARIOS[name])
        sel = _after(r, 0.1)
        assert np.all(r.k_d[sel] >= r.k_min[sel]) and np.all(r.k_d[sel] <= r.k_max[sel]), name


def test_stiffness_demand_does_not_disturb_position() -> None:
    ctrl = pc.SlidingModeController(P)
    const = pc.simulate(P, ctrl, duration=5.0, x_ref=X_SINE, k_ref=8000.0).metrics(1.0)["rms_x"]
    sine = pc.simulate(P, ctrl, duration=5.0, x_ref=X_SINE, k_ref=K_SINE).metrics(1.0)["rms_x"]
    assert abs(const - sine) < 0.1e-3


def test_modes_order_stiffness_at_every_sample() -> None:
    k = {}
    for mode in ("min_stiffness", "track", "max_stiffness"):
        r = pc.simulate(P, pc.SlidingModeController(P, mode=mode), duration=4.0, x_ref=X_SINE, k_ref=K_SINE)
        assert r.metrics(1.0)["rms_x"] < 0.5e-3, mode
        k[mode] = r.k
    assert np.all(k["max_stiffness"] >= k["track"])
    assert np.all(k["track"] >= k["min_stiffness"])
    assert np.mean(k["max_stiffness"] - k["min_stiffness"]) > 5e3


def test_min_mode_stays_at_the_band_floor() -> None:
    r = run_scenario(SCENARIOS["fig7"])
    sel = _after(r)
    dev = r.k[sel] / r.k_min[sel] - 1.0
    # Never more than 5 % above the floor of the band.
    assert np.max(dev) < 0.05
    # The band assumes both pressures >= p_atm; where they are, K is within 5 % of K_min.
    at_or_above_atm = (r.p_a[sel] >= P.p_atm) & (r.p_b[sel] >= P.p_atm)
    assert np.count_nonzero(at_or_above_atm) > 100
    assert np.max(np.abs(dev[at_or_above_atm])) < 0.05
    # Below it (a vented chamber expanding), K may only fall under the floor, never rise.
    assert np.all(dev[~at_or_above_atm] <= 0.05)


def test_max_mode_stays_near_the_band_ceiling() -> None:
    r = run_scenario(SCENARIOS["fig8"])
    sel = _after(r)
    assert np.median(np.abs(r.k[sel] / r.k_max[sel] - 1.0)) < 0.05


@pytest.mark.parametrize("k_d", [20000.0, 1000.0])
def test_infeasible_stiffness_is_flagged_and_force_still_tracks(k_d: float) -> None:
    if k_d < 2000.0:
        # below the band at every sample (its floor is ~2 kN/m, both chambers near p_atm): said as a likely slip
        with pytest.warns(pc.PneuctlWarning, match=r"below anything this actuator reaches"):
            r = pc.simulate(P, pc.SlidingModeController(P), duration=4.0, x_ref=X_SINE, k_ref=k_d)
    else:
        r = pc.simulate(P, pc.SlidingModeController(P), duration=4.0, x_ref=X_SINE, k_ref=k_d)
    sel = _after(r)
    outside = (k_d < r.k_min) | (k_d > r.k_max)
    assert np.count_nonzero(outside[sel]) > 100
    # Flagged exactly where the demand leaves the band.
    assert np.array_equal(r.infeasible[sel], outside[sel])
    m = r.metrics(1.0)
    assert m["rms_f"] < 2.0
    assert m["rms_x"] < 0.5e-3


def test_robust_variant_mismatched_plant_still_tracks_position() -> None:
    r = run_scenario(SCENARIOS["robust"])
    m = r.metrics(1.0)
    assert m["rms_x"] < 1e-3
    assert m["rms_f"] < 5.0


# ---------------------------------------------------- the loop in Python


def test_python_loop_equals_simulate() -> None:
    dt_c, sub, dur = 1e-3, 10, 0.6
    ctrl = pc.SlidingModeController(P)
    outer = pc.PositionController(P, lam=20.0)
    r = pc.simulate(P, ctrl, duration=dur, x_ref=X_SINE, k_ref=K_SINE, position=outer, dt_control=dt_c,
                    substeps=sub)
    plant = pc.Plant(P, dt=dt_c / sub)
    ctrl2 = pc.SlidingModeController(P)
    xs, areas = [], []
    for i in range(len(r)):
        t = i * dt_c
        s = plant.state
        f_d, df_d = outer.step(s, *X_SINE(t))
        k_d, dk_d, _, _ = K_SINE(t)
        a = ctrl2.step(s, f_d, df_d, k_d, dk_d)
        xs.append(s)
        areas.append(a)
        plant.step(*a, n=sub)
    xs_arr = np.array(xs)
    np.testing.assert_allclose(xs_arr, np.column_stack([r.x, r.v, r.p_a, r.p_b]), rtol=1e-12, atol=0)
    np.testing.assert_allclose(np.array(areas), np.column_stack([r.area_a, r.area_b]), rtol=1e-12, atol=1e-22)
    np.testing.assert_allclose(plant.state, r.final_state, rtol=1e-12, atol=0)


def test_force_control_mode_tracks_force_reference() -> None:
    f_ref = pc.Reference.sine(30.0, 1.0)
    r = pc.simulate(P, pc.SlidingModeController(P), duration=1.0, f_ref=f_ref, k_ref=8000.0,
                    f_ext=pc.Reference.constant(0.0), state=(0.0, 0.0, 3.0e5, 3.1e5))
    assert np.all(np.isnan(r.x_d))
    # The piston moves freely under the force; the force tracks until it hits a stop.
    sel = (r.t > 0.1) & (np.abs(r.x) < 0.045)
    assert np.count_nonzero(sel) > 100
    assert np.sqrt(np.mean((r.f - r.f_d)[sel] ** 2)) < 2.0


# ------------------------------------------------ the controller's contract

states = st.tuples(
    st.floats(-0.05, 0.05), st.floats(-2.0, 2.0), st.floats(P.p_atm * 0.5, P.p_supply * 1.2),
    st.floats(P.p_atm * 0.5, P.p_supply * 1.2),
)


@settings(max_examples=300, deadline=None)
@given(
    s=states,
    f_d=st.floats(-500, 500), df_d=st.floats(-1e5, 1e5), k_d=st.floats(0, 5e4), dk_d=st.floats(-1e6, 1e6),
    k=st.tuples(st.floats(0, 1e7), st.floats(0, 1e9)), phi=st.tuples(st.floats(0, 1e3), st.floats(0, 1e5)),
    mode=st.sampled_from(["track", "max_stiffness", "min_stiffness"]),
)
def test_controller_returns_finite_bounded_areas(s, f_d, df_d, k_d, dk_d, k, phi, mode) -> None:
    c = pc.SlidingModeController(P, k=k, phi=phi, mode=mode)
    a = c.step(s, f_d, df_d, k_d, dk_d)
    assert all(math.isfinite(v) and abs(v) <= P.valve_area_max for v in a)
    (lo_a, hi_a), (lo_b, hi_b) = pc.flow_bounds(s, P)
    md = c.mdot
    assert lo_a - 1e-15 <= md[0] <= hi_a + 1e-15 and lo_b - 1e-15 <= md[1] <= hi_b + 1e-15
    assert c.band[0] <= c.band[1]


@settings(max_examples=100, deadline=None)
@given(s=states, f_d=st.floats(-200, 200), df_d=st.floats(-1e3, 1e3))
def test_track_mode_meets_the_force_row_unless_saturated(s, f_d, df_d) -> None:
    c = pc.SlidingModeController(P, k=(100.0, 0.0), phi=(10.0, 1.0))
    c.step(s, f_d, df_d, 8000.0, 0.0)
    if not c.force_saturated:
        t, b = pc.control_matrices(s, P)
        f = pc.force(s, P)
        want = df_d - 100.0 * max(-1.0, min(1.0, (f - f_d) / 10.0))
        got = t[0] + b[0] @ np.array(c.mdot)
        assert got == pytest.approx(want, rel=1e-9, abs=1e-6 * (abs(t[0]) + 1.0))


@pytest.mark.parametrize(
    ("kwargs", "word"),
    [
        ({"k": (-1.0, 1.0)}, "k[0]"),
        ({"k": (1.0, float("nan"))}, "k[1]"),
        ({"phi": (-1.0, 1.0)}, "phi[0]"),
        ({"phi": (1.0, float("inf"))}, "phi[1]"),
        ({"mode": "fastest"}, "mode"),
    ],
)
def test_bad_controller_arguments_raise(kwargs, word) -> None:
    with pytest.raises(pc.InputError, match=word.replace("[", r"\[")):
        pc.SlidingModeController(P, **kwargs)


def test_bad_step_arguments_raise() -> None:
    c = pc.SlidingModeController(P)
    s = pc.Plant(P).state
    for bad in [{"f_d": float("nan")}, {"df_d": float("inf")}, {"k_d": float("nan")}, {"dk_d": float("-inf")}]:
        kw = {"f_d": 0.0, "df_d": 0.0, "k_d": 8000.0, "dk_d": 0.0} | bad
        with pytest.raises(ValueError, match=next(iter(bad))):
            c.step(s, **kw)
    with pytest.raises(pc.InputError, match=r"state\.p_a"):
        c.step((0.0, 0.0, -1.0, 2e5), 0.0)
    with pytest.raises(pc.InputError, match="'state'"):
        c.step((0.0, 0.0, 2e5), 0.0, k_d=8000.0)
    with pytest.raises(pc.PneuctlTypeError):
        c.step("abcd", 0.0, k_d=8000.0)
    with pytest.raises(pc.InputError, match="k_d is required"):
        c.step(s, 0.0)
    assert pc.SlidingModeController(P, mode="min_stiffness").step(s, 0.0) == pc.SlidingModeController(
        P, mode="min_stiffness").step(s, 0.0, k_d=1234.0)
    with pytest.raises(pc.PneuctlTypeError, match="k"):
        pc.SlidingModeController(P, k="fast")
    with pytest.raises(pc.InputError, match="lam"):
        pc.PositionController(P, lam=0.0)


def test_simulate_bad_arguments_raise() -> None:
    c = pc.SlidingModeController(P)
    with pytest.raises(pc.InputError, match="exactly one"):
        pc.simulate(P, c, duration=1.0, k_ref=8000.0)
    with pytest.raises(pc.InputError, match="k_ref"):
        pc.simulate(P, c, duration=1.0, x_ref=0.0)
    with pytest.raises(pc.InputError, match="duration"):
        pc.simulate(P, c, duration=-1.0, x_ref=0.0, k_ref=8000.0)
    with pytest.raises(pc.InputError, match="substeps"):
        pc.simulate(P, c, duration=1.0, x_ref=0.0, k_ref=8000.0, substeps=0)
    with pytest.raises(pc.InputError, match=r"state\.x"):
        pc.simulate(P, c, duration=1.0, x_ref=0.0, k_ref=8000.0, state=(0.07, 0.0, 2e5, 2e5))
    with pytest.raises(pc.PneuctlTypeError, match="x_ref"):
        pc.simulate(P, c, duration=1.0, x_ref="sine", k_ref=8000.0)


# --------------------------------------------------------------- references


def test_references_and_their_derivatives() -> None:
    t = np.linspace(0.0, 3.0, 30001)
    for ref in [X_SINE, pc.Reference.steps([0.5, 1.5], [0.02, -0.01], rise=0.3),
                pc.Reference.samples(np.linspace(0, 3, 31), np.sin(np.linspace(0, 3, 31)))]:
        r = ref.sample(t)
        assert r.shape == (30001, 4)
        for j in range(3):
            # Each column integrates (trapezoid) to the one before it.
            integ = np.concatenate([[0.0], np.cumsum(0.5 * (r[1:, j + 1] + r[:-1, j + 1]) * np.diff(t))])
            # Trapezoid error: O(dt^2) where smooth, O(dt) at the spline knots (d3 jumps there).
            np.testing.assert_allclose(r[:, j] - r[0, j], integ, rtol=0, atol=5e-4 * (np.ptp(r[:, j]) + 1e-3))
        assert ref(1.0) == tuple(ref.sample(np.array([1.0]))[0])
    with pytest.raises(pc.InputError, match="rise"):
        pc.Reference.steps([1.0], [1.0], rise=-0.1)
    # rise=0 is a true step: the value jumps, the derivatives are zero.
    jump = pc.Reference.steps([1.0], [2.0], rise=0.0)
    assert jump(0.999999)[0] == 0.0 and jump(1.0)[0] == 2.0
    assert jump.sample(np.linspace(0, 2, 101))[:, 1:].max() == 0.0
    with pytest.raises(pc.InputError, match="times"):
        pc.Reference.steps([1.0, 0.5], [1.0, 2.0])
    with pytest.raises(pc.InputError, match="t"):
        pc.Reference.samples(np.array([0.0, 0.0]), np.array([1.0, 2.0]))


def test_force_line_on_the_box_edge_does_not_panic() -> None:
    # Found by the benchmark suite: c1 within rounding of the box edge left
    # the segment AB inverted by one ulp, and clamp() panicked.
    state = (0.010956934985716343, -0.09208531449445188, 141306.23244682123, 128594.37047483513)
    c = pc.SlidingModeController(P, k=(5e3, 5e5), phi=(10.0, 1000.0), mode="track")
    a = c.step(state, 0.0, 28979.60342871592, 8000.0, 0.0)
    assert all(math.isfinite(v) and abs(v) <= P.valve_area_max for v in a)


@pytest.mark.parametrize(("name", "rms_x", "rms_k_rel"), [("fig4_bench", 0.5e-3, 0.03), ("fig5_bench", 2e-3, 0.10)])
def test_scenarios_through_bench_sensors_keep_the_paper_bounds(name: str, rms_x: float, rms_k_rel: float) -> None:
    r = run_scenario(SCENARIOS[name])
    m = r.metrics(1.0)
    assert m["rms_x"] < rms_x
    assert m["rms_k_rel"] < rms_k_rel
    # The controller really saw noisy, delayed measurements.
    assert not np.array_equal(r.v_meas, r.v)


def test_record_every_thins_the_trace_and_keeps_the_run() -> None:
    c = pc.SlidingModeController(P)
    kw = {"duration": 1.0, "x_ref": X_SINE, "k_ref": K_SINE}
    full = pc.simulate(P, c, **kw)
    thin = pc.simulate(P, c, record_every=10, **kw)
    none = pc.simulate(P, c, record_every=0, **kw)
    np.testing.assert_array_equal(thin.x, full.x[::10])
    assert thin.final_state == full.final_state == none.final_state
    assert len(none) == 0
    assert thin.dt_control == pytest.approx(10 * full.dt_control)
    with pytest.raises(pc.InputError, match="record_every"):
        none.metrics()
    with pytest.raises(pc.InputError, match="record_every"):
        pc.simulate(P, c, record_every=-1, **kw)
    b = pc.simulate_batch(P, c, n=3, record_every=0, **kw)
    assert b.x.shape == (3, 0)
    np.testing.assert_array_equal(b.final_state[0], full.final_state)


def test_result_plots_to_a_file(tmp_path) -> None:
    r = pc.simulate(P, pc.SlidingModeController(P), duration=0.3, x_ref=X_SINE, k_ref=K_SINE)
    out = tmp_path / "run.png"
    assert r.plot("Fig. 4, short", out) is None
    assert out.stat().st_size > 10_000
    fig = r.plot(steady_from=0.1)
    labels = [a.get_ylabel() for a in fig.axes]
    assert labels == ["position [mm]", labels[1], "force [N]", "error [N]", "stiffness [kN/m]", "error [N/m]"]
    assert labels[1].startswith("error [")
    # The force axis is scaled to the run after start-up, not to the
    # start-up transient: it holds the steady force with a small margin.
    steady = r.t >= 0.1
    lo, hi = fig.axes[2].get_ylim()
    assert lo <= r.f[steady].min() and hi >= r.f[steady].max()
    assert hi - lo < 1.5 * (max(r.f[steady].max(), r.f_d.max()) - min(r.f[steady].min(), r.f_d.min()))
    # The error panel shows the error itself, not the quantity.
    np.testing.assert_allclose(fig.axes[3].lines[0].get_ydata(), r.f - r.f_d)


def test_oversized_traces_are_refused_not_allocated() -> None:
    c = pc.SlidingModeController(P)
    kw = {"x_ref": X_SINE, "k_ref": K_SINE, "dt_control": 1e-5, "substeps": 1}
    with pytest.raises(pc.InputError, match="record_every"):
        pc.simulate(P, c, duration=1000.0, **kw)  # 1e8 samples
    with pytest.raises(pc.InputError, match="record_every"):
        pc.simulate_batch(P, c, duration=100.0, n=3, **kw)  # 3e7 samples in all
    with pytest.raises(pc.InputError, match="t"):
        X_SINE(float("nan"))


def test_a_diverging_closed_loop_names_substeps() -> None:
    p = pc.ActuatorParams(valve_area_max=1e-4, dead_length=1e-4)
    with pytest.raises(pc.InputError, match="substeps"):
        pc.simulate(p, pc.SlidingModeController(p), duration=1.0, x_ref=pc.Reference.sine(0.04, 2.0),
                    k_ref=5000.0, substeps=1, dt_control=2e-2)


def test_unit_slips_in_demands_and_durations_warn() -> None:
    # x_d = 10 (mm) gave F_d = 41,720 N, duration = 6000 (ms) ran 6 million samples and a k_d of
    # 50 kN/m outside the band ran: each silently.
    with pytest.warns(pc.PneuctlWarning, match=r"x_d = 10 m, outside the stroke \[-0\.05, 0\.05\] m.*mm given as m\?"):
        pc.PositionController(P).step((0.0, 0.0, 3e5, 3e5), x_d=10.0)
    c = pc.SlidingModeController(P)
    # warned before the run (an error here, as pytest is configured), so the 6e6 samples never run
    with pytest.raises(pc.PneuctlWarning, match=r"duration = 6000 s is 6e\+06 controller samples.*ms given as s\?"):
        pc.simulate(P, c, duration=6000.0, x_ref=0.0, k_ref=6000.0, record_every=0)
    with pytest.raises(pc.PneuctlWarning, match=r"duration = 6000 s"):
        pc.simulate_batch(P, c, n=2, duration=6000.0, x_ref=0.0, k_ref=6000.0, record_every=0)
    band = r"k_d \(within \[50000, 50000\] N/m\) was outside the feasible stiffness band .* at every recorded sample"
    with pytest.warns(pc.PneuctlWarning, match=band):
        r = pc.simulate(P, c, duration=0.2, x_ref=0.0, k_ref=5e4)
    assert np.all(r.k_d > r.k_max)
    with pytest.warns(pc.PneuctlWarning, match="run 0: " + band):
        pc.simulate_batch(P, c, n=2, duration=0.2, x_ref=0.0, k_ref=5e4)
    # inside the band at times (a demand the actuator reaches), and no band at all (force control with
    # a 4-way valve): silent
    pc.simulate(P, c, duration=0.2, x_ref=0.0, k_ref=pc.Reference.steps([0.1], [5e4], initial=6000.0))
    pc.simulate(P, pc.FourWayForceController(P), duration=0.2, f_ref=20.0)


def _documented_nans() -> set[str]:
    """The result fields docs/data.md's "NaN by design" table lists."""
    import pathlib
    import re

    text = (pathlib.Path(__file__).parent.parent / "docs" / "data.md").read_text()
    table = text.split("### NaN by design", 1)[1].split("\n## ", 1)[0]
    names: set[str] = set()
    for row in table.splitlines():
        if row.startswith("| ") and not row.startswith(("| Result", "| ---")):
            first = row.split("|")[1]
            names |= {a or b for a, b in re.findall(r'`(?:metrics\(\)\["(\w+)"\]|(\w+))`', first)}
    return names


def test_every_nan_a_result_holds_is_the_documented_one() -> None:
    # k_min/k_max with a FourWayForceController and rms_k_rel in the min/max stiffness modes were NaN
    # undocumented: the docs' table now lists each NaN, and the runs hold exactly those.
    x = pc.Reference.sine(0.02, 1.0)
    wall = (0.0, 1e5, 10.0)
    law = pc.ContactForceLaw(50.0, 900.0)
    runs = {
        ("track", "position"): (pc.SlidingModeController(P), {"x_ref": x, "k_ref": 6000.0}),
        ("track", "force"): (pc.SlidingModeController(P), {"f_ref": 20.0, "k_ref": 6000.0}),
        ("track", "law"): (pc.SlidingModeController(P), {"force_law": law, "wall": wall, "k_ref": 6000.0}),
        ("min", "position"): (pc.SlidingModeController(P, mode="min_stiffness"), {"x_ref": x}),
        ("max", "force"): (pc.SlidingModeController(P, mode="max_stiffness"), {"f_ref": 20.0}),
        ("4way", "position"): (pc.FourWayForceController(P), {"x_ref": x}),
        ("4way", "force"): (pc.FourWayForceController(P), {"f_ref": 20.0}),
    }
    expected = {
        ("track", "position"): set(),
        ("track", "force"): {"x_d", "rms_x", "max_x"},
        ("track", "law"): {"x_d", "rms_x", "max_x"},
        ("min", "position"): {"rms_k_rel"},
        ("max", "force"): {"x_d", "rms_x", "max_x", "rms_k_rel"},
        ("4way", "position"): {"k_min", "k_max", "rms_k_rel"},
        ("4way", "force"): {"x_d", "k_min", "k_max", "rms_x", "max_x", "rms_k_rel"},
    }
    seen: set[str] = set()
    for key, (ctrl, kw) in runs.items():
        r = pc.simulate(P, ctrl, duration=1.5, **kw)
        nan_cols = {k for k, v in r.arrays().items() if v.dtype.kind == "f" and np.any(np.isnan(v))}
        # a column is NaN throughout or not at all
        assert all(np.all(np.isnan(r.arrays()[k])) for k in nan_cols), key
        nan_metrics = {k for k, v in r.metrics().items() if isinstance(v, float) and math.isnan(v)}
        assert nan_cols | nan_metrics == expected[key], key
        seen |= nan_cols | nan_metrics
    assert seen == _documented_nans()
