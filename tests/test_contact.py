"""Contact realism (wall, valve lag, sensors, laws) and the contact study's
central findings, on a reduced grid."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import pneuctl as pc
from pneuctl.studies.bench import ContactSetup, contact_metrics, run_contact, verdict

P = pc.ActuatorParams()


# ------------------------------------------------------------------ the wall

@settings(max_examples=200, deadline=None)
@given(x_w=st.floats(-0.04, 0.04), k=st.floats(1e3, 1e7), b=st.floats(0, 1e5), v=st.floats(-2, 2),
       gap=st.floats(1e-9, 0.05))
def test_wall_force_is_zero_out_of_contact_and_never_pulls(x_w, k, b, v, gap) -> None:
    assert pc.wall_force(x_w - gap, v, x_w, k, b) == 0.0
    assert pc.wall_force(x_w, v, x_w, k, b) == 0.0
    assert pc.wall_force(x_w + gap, v, x_w, k, b) >= 0.0


@pytest.mark.parametrize("v", [-1.0, 0.0, 0.05, 1.0])
def test_wall_force_is_continuous_at_the_wall(v: float) -> None:
    x_w, k, b = 0.01, 1e7, 2 * 0.1 * math.sqrt(1e7 * P.mass)
    f = [pc.wall_force(x_w + eps, v, x_w, k, b) for eps in (1e-11, 1e-13, 1e-15)]
    # F(x_w + eps) -> 0 linearly in eps: no jump even when arriving with speed.
    assert f[0] < 5.0
    assert f[1] <= f[0] / 50 + 1e-12 and f[2] <= f[1] / 50 + 1e-12
    # Deep in contact it is the wall law K δ + B v.
    d = 1e-4
    assert pc.wall_force(x_w + d, v, x_w, k, b) == pytest.approx(max(0.0, k * d + b * v), rel=1e-12)


def test_plant_with_wall_rests_on_it() -> None:
    plant = pc.Plant(P, dt=2e-5, state=(0.0, 0.0, 3e5, 3e5))
    plant.wall = (0.01, 1e6, 2 * 0.3 * math.sqrt(1e6 * P.mass))
    s = plant.step(4e-6, -4e-6, n=50_000)
    f = pc.force(s, P)
    # The actuator's force is taken up by the wall: K_env δ = F (to the viscous and stop terms).
    assert s[0] > 0.01
    assert pc.wall_force(s[0], s[1], *plant.wall) == pytest.approx(f, rel=1e-3)
    with pytest.raises(pc.InputError, match="k_env"):
        plant.wall = (0.0, -1.0, 0.0)


# --------------------------------------------------------------- valve lag

def test_valve_lag_is_exact_first_order() -> None:
    dt, tau = 1e-4, 1.6e-3
    plant = pc.Plant(P, dt=dt)
    plant.valve_time_constant = tau
    cmd = 0.5 * P.valve_area_max
    for n in (1, 5, 16, 100):
        plant.reset()
        plant.step(cmd, -cmd, n=n)
        a = plant.valve_area
        expect = cmd * (1.0 - math.exp(-n * dt / tau))
        assert a[0] == pytest.approx(expect, rel=1e-12) and a[1] == pytest.approx(-expect, rel=1e-12)
    # A slower valve fills the chamber more slowly.
    ideal = pc.Plant(P, dt=dt)
    lagged = pc.Plant(P, dt=dt)
    lagged.valve_time_constant = 5e-3
    assert ideal.step(cmd, 0.0, n=20)[2] > lagged.step(cmd, 0.0, n=20)[2]
    with pytest.raises(pc.InputError, match="valve_time_constant"):
        lagged.valve_time_constant = 0.0


# ----------------------------------------------------------------- sensors

def _fig4(**kw):
    ctrl = pc.SlidingModeController(P)
    return pc.simulate(P, ctrl, duration=1.0, x_ref=pc.Reference.sine(0.03, 1.0),
                       k_ref=pc.Reference.constant(7000.0), **kw)


def test_noise_is_reproducible_by_seed() -> None:
    s = pc.Sensors(pressure_noise=500.0, pressure_resolution=100.0, force_noise=0.5, seed=42)
    a, b, c = _fig4(sensors=s), _fig4(sensors=s), _fig4(sensors=s.with_seed(43))
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.area_a, b.area_a)
    assert not np.array_equal(a.area_a, c.area_a)
    # The noise is there: the commands differ from the noise-free run.
    clean = _fig4(sensors=pc.Sensors(encoder_resolution=0.0))
    assert np.max(np.abs(a.area_a - clean.area_a)) > 1e-8


def test_noise_free_sampled_controller_converges_to_continuous_measurement() -> None:
    quiet = pc.Sensors(encoder_resolution=0.0, velocity_cutoff=30_000.0)
    err = {}
    for dt_c, sub in ((1e-3, 10), (1e-4, 1), (1e-5, 1)):
        ideal = _fig4(dt_control=dt_c, substeps=sub)
        sampled = _fig4(dt_control=dt_c, substeps=sub, sensors=quiet)
        err[dt_c] = float(np.max(np.abs(sampled.x - ideal.x)))
        assert np.all(np.isfinite(sampled.v_meas))
    # The only difference left is the velocity estimate's lag (half a sample
    # plus the filter's): it shrinks with the controller period.
    assert err[1e-3] > err[1e-4] > err[1e-5]
    assert err[1e-5] < 2e-6


def test_velocity_is_estimated_not_true_and_encoder_quantizes() -> None:
    r = _fig4(sensors=pc.Sensors(encoder_resolution=1e-5))
    np.testing.assert_allclose(r.x_meas, np.round(r.x / 1e-5) * 1e-5, atol=1e-15)
    assert not np.array_equal(r.v_meas, r.v)
    assert np.max(np.abs(r.v_meas - r.v)) < 0.05


def test_delay_applies_each_command_one_sample_late() -> None:
    s = pc.Sensors(encoder_resolution=0.0, delay=True)
    r = _fig4(sensors=s)
    assert r.area_a[0] == 0.0 and r.area_b[0] == 0.0


@pytest.mark.parametrize("field", ["pressure_noise", "pressure_resolution", "encoder_resolution", "force_noise",
                                   "force_resolution"])
def test_bad_sensor_arguments_raise(field: str) -> None:
    with pytest.raises(pc.InputError, match=field):
        pc.Sensors(**{field: -1.0})
    with pytest.raises(pc.InputError, match="velocity_cutoff"):
        pc.Sensors(velocity_cutoff=0.0)


# -------------------------------------------------------------- controllers

@settings(max_examples=200, deadline=None)
@given(x=st.floats(-0.05, 0.05), v=st.floats(-1, 1), pa=st.floats(5e4, 8e5), pb=st.floats(5e4, 8e5),
       f_d=st.floats(-400, 400), df_d=st.floats(-1e5, 1e5))
def test_four_way_controller_drives_the_chambers_in_opposition(x, v, pa, pb, f_d, df_d) -> None:
    a, b = pc.FourWayForceController(P).step((x, v, pa, pb), f_d, df_d)
    assert a == -b and abs(a) <= P.valve_area_max and math.isfinite(a)


def test_contact_laws() -> None:
    law = pc.ContactForceLaw(50.0, 1000.0, release=1.0, hold=0.05)
    assert (law.damping, law.release, law.hold) == (1000.0, 1.0, 0.05)
    imp = pc.ImpedanceLaw(P, 0.01, 5000.0, 300.0, 1.0, 50.0)
    f_d, _ = imp.demand(0.0, (0.0, 0.0, 2e5, 2e5), 20.0)
    assert f_d == pytest.approx(5000.0 * 0.01 + 1.0 * (50.0 - 20.0))
    with pytest.raises(pc.InputError, match="damping"):
        pc.ContactForceLaw(50.0, -1.0)
    with pytest.raises(pc.InputError, match="force_gain"):
        pc.ImpedanceLaw(P, 0.0, 5000.0, 300.0, -1.0, 50.0)


# ---------------------------------------------------------- metrics, verdict

def test_metrics_and_verdicts_on_synthetic_signals() -> None:
    t = np.arange(0.0, 3.0, 1e-3)
    f_c = 50.0
    settled = np.where(t < 0.5, 0.0, f_c * (1 - np.exp(-(t - 0.5) / 0.05)))
    m = contact_metrics(t, settled, f_c)
    assert m["verdict"] == "stable" and m["bounces"] == 0
    assert m["settling_time"] == pytest.approx(0.05 * math.log(20), abs=2e-3)
    ringing = np.where(t < 0.5, 0.0, f_c + 30.0 * np.sin(2 * np.pi * 50 * t))
    assert contact_metrics(t, ringing, f_c)["verdict"] == "sustained oscillation"
    growing = np.where(t < 0.5, 0.0, np.maximum(0.0, f_c + 5.0 * np.exp(t) * np.sin(2 * np.pi * 50 * t)))
    m = contact_metrics(t, growing, f_c)
    assert m["verdict"] == "unstable" and m["bounces"] > 3
    assert verdict(1.0, 1.0, False, f_c) == "stable"


# ----------------------------------------------------- the central findings, on a reduced grid

def _cells(contender, k_envs, setups, seeds=3):
    from pneuctl.studies.bench import summarize
    from pneuctl.studies.contact.experiments import Cell, run_cells

    cells = [Cell(contender, k, 1000 + 7919 * s, cs) for cs in setups for k in k_envs for s in range(seeds)]
    ms = run_cells(cells)
    return [summarize(ms[i:i + seeds]) for i in range(0, len(ms), seeds)]


@pytest.fixture(scope="module")
def ablation_small():
    from pneuctl.studies.bench import CONTROLLERS, Contender

    setups = [ContactSetup(zeta_env=0.1), ContactSetup(zeta_env=0.01)]
    walls = [1e4, 1e6]
    named = {"3-way": CONTROLLERS["proposed"], "4-way": Contender("exogenous", "4-way", "4-way", "released"),
             "kept": CONTROLLERS["proposed_damping_kept"],
             "k_f=1": Contender("impedance", "4-way", "4-way", "released", x0="known", k_f=1.0),
             "known": Contender("impedance", "4-way", "4-way", "released", x0="known", k_f=0.0),
             "rigid": Contender("impedance", "4-way", "4-way", "released", x0="rigid", k_f=0.0)}
    return {name: _cells(c, walls, setups) for name, c in named.items()}


def test_the_same_law_on_one_4_way_valve_matches_two_3_way_valves(ablation_small) -> None:
    """The paper credits the second valve; the exogenous law on a 4-way
    valve has the same verdict and the same ripple (within 0.5 N)."""
    for a, b in zip(ablation_small["3-way"], ablation_small["4-way"], strict=True):
        assert a["verdict"] == b["verdict"] == "stable"
        assert abs(a["osc_amplitude_median"] - b["osc_amplitude_median"]) < 0.5
        assert abs(a["steady_force_median"] - b["steady_force_median"]) < 0.5


def test_force_feedback_and_kept_damping_destabilize_and_known_k_env_makes_impedance_as_good(ablation_small) -> None:
    f_c = ContactSetup().f_c
    # cells: (1e4, ζ 0.1), (1e6, ζ 0.1), (1e4, ζ 0.01), (1e6, ζ 0.01)
    kf1, kept, known, rigid = (ablation_small[k] for k in ("k_f=1", "kept", "known", "rigid"))
    assert kf1[0]["verdict"] == "stable" and kf1[1]["fraction_stable"] == 0.0 and kf1[3]["fraction_stable"] == 0.0
    assert kf1[1]["osc_amplitude_median"] > 0.5 * f_c
    assert kept[0]["verdict"] == "stable" and kept[1]["fraction_stable"] == 0.0
    assert kept[1]["osc_amplitude_median"] > 0.3 * f_c
    for s in known:
        assert s["verdict"] == "stable" and abs(s["steady_force_median"] - f_c) < 0.02 * f_c
    # the rigid-wall x_0 misses F_c on the soft wall by K_d/(K_d + K_env) of it
    assert rigid[0]["verdict"] == "stable" and abs(rigid[0]["steady_force_median"] - f_c) > 0.25 * f_c


def test_above_the_force_loop_bandwidth_the_ripple_orders_by_stiffness() -> None:
    """A wall moving at 200 Hz under a held contact: the actuator force
    ripples as its air spring, more the stiffer it is set; the contact
    force (what the wall feels) is the same for every setting."""
    from pneuctl.studies.contact.experiments import disturbance
    from pneuctl.studies.harness import Progress

    rows = disturbance([200.0], [(1e5, 5e-5)], 1, Progress(True))
    act = {str(r["stiffness"]): r["actuator_force_ripple"] for r in rows}
    con = {str(r["stiffness"]): r["contact_force_ripple"] for r in rows}
    assert act["3000.0"] < act["6000.0"] < act["12000.0"]
    assert act["12000.0"] > 2.0 * act["3000.0"]
    assert act["min"] < act["6000.0"] < act["max"]
    assert max(con.values()) < 1.05 * min(con.values())
    assert all(not r["contact_lost"] for r in rows)


def test_a_sweep_cell_over_its_seeds() -> None:
    """At 500 Hz the inner force loop itself rings (predicted unstable, seen
    as an actuator-force limit cycle) on every seed; at 1 kHz no seed does."""
    from dataclasses import replace

    from pneuctl.studies.bench import CONTROLLERS

    slow, fast = _cells(CONTROLLERS["proposed"], [1e5], [replace(ContactSetup(), dt_control=2e-3),
                                                          ContactSetup()], seeds=4)
    assert slow["seeds"] == 4 and slow["fraction_stable"] == 0.0
    assert slow["fraction_oscillating"] + slow["fraction_unstable"] == 1.0
    assert fast["fraction_stable"] == 1.0


def test_impacts_match_the_momentum_prediction_on_a_stiff_wall() -> None:
    from pneuctl.studies.contact.experiments import impacts
    from pneuctl.studies.harness import Progress

    rows = impacts([1e7], 1, Progress(True))
    for r in rows:
        assert r["impact_peak_fine"] == pytest.approx(r["predicted_impact_peak"], rel=0.05)
        assert r["impact_peak_sampled"] <= r["impact_peak_fine"]
        assert r["bounces_median"] >= 1
    peaks = [r["impact_peak_fine"] for r in rows]
    assert max(peaks) < 1.05 * min(peaks)  # no stiffness setting changes the impact


def test_the_quick_study_writes_its_report_and_json(tmp_path) -> None:
    import json

    from pneuctl.studies.contact.report import write_study

    write_study(tmp_path, quick=True, quiet=True, plots=False, k_envs=[1e5], seeds=1)
    md = (tmp_path / "contact.md").read_text()
    assert md.index("## Findings") < md.index("## Ablation") < md.index("## Method")
    data = json.loads((tmp_path / "contact.json").read_text())
    for key in ("studies", "ablation", "disturbance", "sweeps", "analysis"):
        assert key in data, key
    row = data["ablation"][0]
    for key in ("controller", "valves", "stiffness", "damping", "k_env", "zeta_env", "verdict", "osc_amplitude",
                "steady_force"):
        assert key in row, key
    assert {r["valves"] for r in data["ablation"]} == {"3-way x2", "4-way"}
    assert {r["damping"] for r in data["ablation"]} == {"released", "kept"}
    d = data["disturbance"][0]
    for key in ("controller", "stiffness", "freq_hz", "amplitude_m", "actuator_force_ripple", "contact_force_ripple"):
        assert key in d, key
    for var, rows in data["sweeps"].items():
        for key in (var, "k_env", "seeds", "fraction_stable", "fraction_oscillating", "fraction_unstable",
                    "osc_amplitude_median", "osc_amplitude_min", "osc_amplitude_max"):
            assert key in rows[0], (var, key)
    assert 0.0 <= data["analysis"]["agreement"] <= 1.0 and "k_f_boundary" in data["analysis"]
    # finding 1's count is the table's: the proposed law's cells whose word verdict is stable
    from pneuctl.studies.bench import CONTROLLERS

    mine = [r for r in data["ablation"] if r["contender"] == CONTROLLERS["proposed"].name]
    n_stable = sum(r["verdict"] == "stable" for r in mine)
    assert f"stable (more than half of its seeds) on {n_stable} of {len(mine)} cells" in md
    for r in mine:
        lo, hi = r["fraction_stable_ci"]
        assert lo <= r["fraction_stable"] <= hi
    sc = data["analysis"]["scores"]["all"]
    assert f"Cohen's kappa {sc['kappa']:.2f}" in md or math.isnan(sc["kappa"])
    assert "CPU" in md and data["machine"]["cpus"] >= 1 and data["cpu_s"] > 0


def test_a_single_run_matches_the_batch() -> None:
    from pneuctl.studies.bench import CONTROLLERS
    from pneuctl.studies.contact.experiments import Cell, run_cells

    cs = ContactSetup()
    m = run_cells([Cell(CONTROLLERS["proposed"], 1e6, 7, cs)])[0]
    r = run_contact("proposed", 1e6, cs, seed=7)
    np.testing.assert_array_equal(r.f_env, m["trace"]["f_env"])


# ----------------------------------------------- a cell's verdict: fractions, intervals, one rule

def _fake_runs(*verdicts: str) -> list[dict]:
    return [{"verdict": v, "contact": v != "no contact", "osc_amplitude": 1.0, "steady_force": 50.0}
            for v in verdicts]


def test_a_tie_or_a_plurality_is_not_stable() -> None:
    from pneuctl.studies.bench import summarize

    tie = summarize(_fake_runs(*["stable"] * 5, *["sustained oscillation"] * 5))
    assert tie["verdict"] != "stable" and tie["verdict"] == "sustained oscillation"
    plural = summarize(_fake_runs(*["stable"] * 4, *["sustained oscillation"] * 3, *["unstable"] * 3))
    assert plural["verdict"] != "stable" and plural["verdict"] == "unstable"  # a 3/3 tie goes to the worse
    assert summarize(_fake_runs(*["stable"] * 6, *["unstable"] * 4))["verdict"] == "stable"
    assert (tie["stable_seeds"], tie["seeds"], tie["fraction_stable"]) == (5, 10, 0.5)


def test_wilson_interval_and_when_two_cells_differ() -> None:
    from pneuctl.studies.bench import fractions_differ, summarize, wilson_interval

    # textbook values: 5/10 -> 0.2366-0.7634, 0/3 -> 0-0.5615, 10/10 -> 0.7225-1
    assert wilson_interval(5, 10) == pytest.approx((0.23659, 0.76341), abs=1e-5)
    assert wilson_interval(0, 3) == pytest.approx((0.0, 0.56150), abs=1e-5)
    assert wilson_interval(10, 10) == pytest.approx((0.72246, 1.0), abs=1e-5)
    half = summarize(_fake_runs(*["stable"] * 5, *["unstable"] * 5))
    full = summarize(_fake_runs(*["stable"] * 10))
    none = summarize(_fake_runs(*["unstable"] * 10))
    assert half["fraction_stable_ci"] == pytest.approx(list(wilson_interval(5, 10)))
    assert not fractions_differ(half, full) and not fractions_differ(half, none)  # 5/10 is no finding either way
    assert fractions_differ(full, none)


def test_the_analysis_counts_a_cell_stable_by_the_same_rule() -> None:
    from pneuctl.studies.bench import cell_verdict

    assert cell_verdict({"stable": 5, "sustained oscillation": 5}) == "sustained oscillation"
    assert cell_verdict({"stable": 3, "no contact": 0}) == "stable"
    from pneuctl.studies.contact.analysis.validation import study_predictions

    src = __import__("inspect").getsource(study_predictions)
    assert "fraction_stable\"] >= 0.5" not in src and "== \"stable\"" in src


# ----------------------------------------------- the growth test

def test_stationary_noise_is_not_growth() -> None:
    """Issue 20's reproducer: the last 0.5 s at 4.07 N against 2.14 N before
    is a wander of a stationary ripple (1.4-4.1 N over 10 s), not growth."""
    from pneuctl.studies.bench import CONTROLLERS

    cs = ContactSetup(zeta_env=0.01)
    r = run_contact(CONTROLLERS["proposed"], 3e6, cs, seed=617)
    m = contact_metrics(r.t, r.f_env, cs.f_c, r.v, r.f)
    assert m["osc_amplitude"] > 1.5 * m["osc_amplitude_before"]  # what the old test read as growth
    assert m["verdict"] != "unstable"
    long = run_contact(CONTROLLERS["proposed"], 3e6, replace_setup(cs, duration=10.0), seed=617)
    assert contact_metrics(long.t, long.f_env, cs.f_c, long.v, long.f)["verdict"] != "unstable"


def replace_setup(cs: ContactSetup, **kw) -> ContactSetup:
    from dataclasses import replace

    return replace(cs, **kw)


def test_growth_trend_on_synthetic_ripples() -> None:
    from pneuctl.studies.bench import growth_trend

    rng = np.random.default_rng(5)
    t = np.arange(0.0, 5.0, 1e-3)
    # a ripple whose amplitude wanders 1.4-4.1 N at random, no trend, the last window the largest
    amps = np.repeat(rng.uniform(1.4, 4.1, 20), 250)
    amps[-250:] = 4.1
    y = 50.0 + amps * np.sin(2 * np.pi * 47 * t)
    g = growth_trend(t, [y], 1.0)
    assert not g["grows"]
    assert contact_metrics(t, y, 50.0)["verdict"] == "sustained oscillation"
    # a ripple that doubles every second grows
    y = 50.0 + 1.0 * 2.0 ** (t - 3.0) * np.sin(2 * np.pi * 47 * t) + rng.normal(0, 0.05, t.size)
    g = growth_trend(t, [y], 1.0)
    assert g["grows"] and g["growth_factor"] == pytest.approx(2.0 ** 1.75, rel=0.1)
    assert contact_metrics(t, y, 50.0)["verdict"] == "unstable"
    # ... unless it is still inside the cell's noise floor (what the sensors' noise alone drives)
    assert contact_metrics(t, y, 50.0, noise_floor=10.0)["verdict"] == "sustained oscillation"
    assert contact_metrics(t, y, 50.0, noise_floor=1.0)["verdict"] == "unstable"


def test_a_cell_has_its_noise_floor_from_the_linear_loop() -> None:
    """The floor is the sensors' noise through the cell's linearised loop: it
    grows with the wall's stiffness, it reaches the 3e6 N/m, ζ 0.01 cell's
    few newtons, and a loop predicted unstable has none."""
    from pneuctl.studies.bench import CONTROLLERS, Contender
    from pneuctl.studies.contact.experiments import Cell, noise_floor, run_cells

    cs = ContactSetup(zeta_env=0.01)
    floors = [noise_floor(CONTROLLERS["proposed"], cs, k) for k in (1e4, 1e6, 3e6)]
    assert all(f is not None for f in floors) and floors[0] < floors[1] < floors[2]
    assert 2.5 < floors[2] < 4.5
    assert noise_floor(Contender("impedance", "4-way", "4-way", "released", x0="known", k_f=1.0), cs, 3e6) is None
    m = run_cells([Cell(CONTROLLERS["proposed"], 3e6, 617, cs)])[0]
    assert m["noise_floor"] == pytest.approx(floors[2]) and m["verdict"] != "unstable"


# ----------------------------------------------- tuning per rate, one B_d

def test_a_retuned_500_hz_loop_is_stable_where_the_1_khz_gains_fail() -> None:
    """At 500 Hz the 1 kHz boundary layer gives k1 T / phi1 = 1, the limit
    with one sample of delay; scaled with the period (the same k T / phi) the
    loop is stable."""
    from pneuctl.studies.bench import CONTROLLERS, summarize
    from pneuctl.studies.contact.experiments import Cell, run_cells

    cs = ContactSetup()
    slow = cs.retuned(2e-3)
    assert slow.dt_control == 2e-3 and slow.boundary_layer == pytest.approx((20.0, 2000.0))
    assert cs.retuned(1e-3) == cs
    ms = run_cells([Cell(CONTROLLERS["proposed"], 1e5, s, c) for c in (slow, replace_setup(cs, dt_control=2e-3))
                    for s in (1, 2)])
    assert summarize(ms[:2])["verdict"] == "stable"
    assert summarize(ms[2:])["fraction_stable"] == 0.0


def test_every_law_gets_the_same_damping() -> None:
    from pneuctl.studies.bench import STRONGEST_BASELINE, Contender, build

    cs = ContactSetup()
    b_d = cs.approach_damping(P)
    assert b_d == pytest.approx(cs.f_c / cs.v_approach - P.damping)
    assert build(Contender("exogenous", "3-way x2", 6000.0, "kept"), cs, P, 1e6)["force_law"].damping == \
        pytest.approx(b_d)
    for c in (Contender("impedance", "4-way", "4-way", "kept"), STRONGEST_BASELINE):
        stiffness, damping, *_ = build(c, cs, P, 1e6)["force_law"].gains
        assert (stiffness, damping) == pytest.approx((cs.imp_stiffness, b_d))


def test_lowest_stable_rate() -> None:
    from pneuctl.studies.contact.experiments import lowest_stable_rate

    def row(var, rate, verdict):
        return {var: rate, "controller": "c", "zeta_env": 0.1, "verdict": verdict}

    sw = {"rate_hz": [row("rate_hz", 500.0, "unstable"), row("rate_hz", 1000.0, "stable"),
                      row("rate_hz", 2000.0, "stable")],
          "rate_hz_retuned": [row("rate_hz_retuned", 500.0, "stable"), row("rate_hz_retuned", 2000.0, "stable")]}
    assert lowest_stable_rate(sw, "c", 0.1, retuned=False) == 1000.0
    assert lowest_stable_rate(sw, "c", 0.1, retuned=True) == 500.0
    sw["rate_hz"][1]["verdict"] = "sustained oscillation"
    assert lowest_stable_rate(sw, "c", 0.1, retuned=False) == 2000.0
    assert lowest_stable_rate(sw, "c", 0.01, retuned=False) is None


# ----------------------------------------------- headlines follow their tables

def _synthetic_study(prop_stable: int, four_stable: int) -> dict:
    """A study whose ablation holds the proposed law at (3e6, ζ 0.01) with
    ``prop_stable`` of 10 seeds stable and the 4-way with ``four_stable``;
    every other cell of the two (and of the strongest baseline) all stable."""
    from pneuctl.studies.bench import CONTROLLERS, STRONGEST_BASELINE, ZETAS, Contender, summarize

    prop, four = CONTROLLERS["proposed"], Contender("exogenous", "4-way", "4-way", "released")
    rows = []
    for c in (prop, four, STRONGEST_BASELINE):
        for z in ZETAS:
            for k in (1e4, 3e6):
                n = 10
                if (k, z) == (3e6, 0.01):
                    n = prop_stable if c == prop else four_stable if c == four else 10
                runs = _fake_runs(*["stable"] * n, *["sustained oscillation"] * (10 - n))
                rows.append({"contender": c, "cs": ContactSetup(zeta_env=z), "k_env": k, "summary": summarize(runs),
                             "runs": runs})
    return {"ablation_rows": rows, "k_env": [1e4, 3e6], "disturbance": [], "impacts": [], "sweeps": {},
            "pi_tuning": {"chosen": (0.0, 1.0), "grid": [{"k_p": 0.0, "k_i": 1.0, "walls_stable": 4, "walls": 4}]}}


def test_finding_one_says_what_its_table_says() -> None:
    from pneuctl.studies.contact.report import findings

    tie = findings(_synthetic_study(5, 5))[0]
    assert "every wall" not in tie
    assert "stable (more than half of its seeds) on 3 of 4 cells" in tie
    assert "K_env 3e+06 at ζ 0.01 (5/10 seeds stable, 95 % interval 24-76 %)" in tie
    assert tie.startswith("**The second valve does not give contact stability")
    # 10/10 on the 4-way against 1/10 on the two 3-way valves: the intervals separate, and the headline says so
    apart = findings(_synthetic_study(1, 10))[0]
    assert not apart.startswith("**The second valve gives a higher stable fraction")
    assert "they separate at K_env 3e+06 at ζ 0.01" in apart and "in 3 of 4 cells" in apart
    better = findings(_synthetic_study(10, 1))[0]
    assert better.startswith("**The second valve gives a higher stable fraction on some walls.**")
    # the baseline finding compares fractions the same way
    assert "within the proposed's 95 % interval in 3 of 4 cells" in findings(_synthetic_study(1, 10))[1]
    assert "within the proposed's 95 % interval in 4 of 4 cells" in findings(_synthetic_study(5, 5))[1]


def test_the_sweep_figure_labels_its_axes_with_units_and_explains_empty_cells() -> None:
    pytest.importorskip("matplotlib")
    import matplotlib.pyplot as plt

    from pneuctl.studies.bench import CONTROLLERS, STRONGEST_BASELINE
    from pneuctl.studies.contact.plots import plot_sweeps

    def row(var, v, z, name, k):
        return {var: v, "zeta_env": z, "controller": name, "k_env": k, "fraction_stable": 0.5, "stable_seeds": 1,
                "seeds": 2, "osc_amplitude_min": 0.5, "osc_amplitude_max": 3.0, "verdict": "sustained oscillation"}

    names = (CONTROLLERS["proposed"].name, STRONGEST_BASELINE.name)
    sw = {"rate_hz": [row("rate_hz", v, z, n, k) for v in (500.0, 1000.0) for z in (0.1, 0.01) for n in names
                      for k in (1e4, 3e6)],
          "f_c_n": [row("f_c_n", 20.0, 0.1, n, 1e4) for n in names]}  # 3e6 not run: a white cell
    fig = plot_sweeps({"sweeps": sw, "k_env": [1e4, 3e6]}, None)
    try:
        labels = [ax.get_ylabel() for ax in fig.axes[::2]]
        assert labels == ["controller rate [Hz]\n(1 kHz gains)\nζ_env = 0.1", "controller rate [Hz]\n(1 kHz gains)\n"
                          "ζ_env = 0.01", "F_c [N]\nζ_env = 0.1"]
        legend = [t.get_text() for t in fig.legends[0].get_texts()]
        assert any("not run" in t for t in legend)
        assert len(fig.axes[-1].patches) == 1  # the hatched cell of the wall that was not run
    finally:
        plt.close(fig)


def test_the_rate_table_puts_fixed_and_retuned_side_by_side() -> None:
    from pneuctl.studies.contact.report import SWEEP_NAMES, rate_table

    name = next(iter(SWEEP_NAMES))

    def row(var, rate, z, verdict):
        return {var: rate, "controller": name, "zeta_env": z, "verdict": verdict}

    sw = {"rate_hz": [row("rate_hz", 500.0, 0.1, "unstable"), row("rate_hz", 500.0, 0.1, "unstable"),
                      row("rate_hz", 1000.0, 0.1, "stable"), row("rate_hz", 1000.0, 0.1, "sustained oscillation")],
          "rate_hz_retuned": [row("rate_hz_retuned", 500.0, 0.1, "stable")] * 2}
    lines = rate_table(sw)
    assert lines[0] == "ζ_env = 0.1:"
    assert lines[2].startswith("| rate [Hz] | proposed, 1 kHz gains | proposed, retuned |")
    assert lines[4].startswith("| 500 | 0/2 | 2/2 |") and lines[5].startswith("| 1000 | 1/2 | 1/2 |")


@pytest.mark.parametrize("seeds", [0, -3, 1001, 2.5, True])
def test_the_study_refuses_a_seed_count_outside_its_bound_before_work(seeds: object) -> None:
    # seeds=0 used to print "3 walls x 0 seeds" and die in a ZeroDivisionError
    from pneuctl.studies.contact.experiments import run_study

    with pytest.raises((pc.InputError, pc.PneuctlTypeError), match="seeds"):
        run_study(quick=True, quiet=True, seeds=seeds)


def test_the_command_line_takes_the_studys_seed_bound() -> None:
    """One definition of the bound: ``pneuctl contact --seeds`` reads the study's SEEDS_MAX."""
    from pneuctl.cli import parser
    from pneuctl.studies.bench import SEEDS_MAX

    assert parser().parse_args(["contact", "--seeds", str(SEEDS_MAX)]).seeds == SEEDS_MAX
    with pytest.raises(SystemExit):
        parser().parse_args(["contact", "--seeds", str(SEEDS_MAX + 1)])
