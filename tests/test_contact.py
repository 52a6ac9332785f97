"""Issue 4: contact realism (wall, valve lag, sensors) and the study's
central finding, on a reduced grid."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import pneuctl as pc
from pneuctl.contact import ContactSetup, contact_metrics, run_contact, run_study, verdict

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
    # Deep in contact it is the SPEC law K δ + B v.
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


# ----------------------------------------------------- the central finding

@pytest.fixture(scope="module")
def reduced_study():
    return run_study([1e4, 1e6], controllers=("proposed", "impedance_force_feedback"))


def test_proposed_holds_the_stiff_wall_and_the_force_feedback_baseline_does_not(reduced_study) -> None:
    f_c = ContactSetup().f_c
    prop = reduced_study["results"]["proposed"][1]
    base = reduced_study["results"]["impedance_force_feedback"][1]
    # K_env = 1e6 N/m: the proposed settles to ±5 % of F_c and stays there.
    assert prop["verdict"] == "stable"
    assert prop["settling_time"] < 1.0
    assert prop["osc_amplitude"] < 0.02 * f_c
    assert abs(prop["steady_force"] - f_c) < 0.02 * f_c
    # The baseline, whose force term is position feedback of gain k_f K_env, keeps oscillating.
    assert base["verdict"] != "stable"
    assert base["osc_amplitude"] > 0.5 * f_c


def test_on_a_soft_wall_both_are_stable_and_force_feedback_is_less_accurate(reduced_study) -> None:
    f_c = ContactSetup().f_c
    prop = reduced_study["results"]["proposed"][0]
    base = reduced_study["results"]["impedance_force_feedback"][0]
    assert prop["verdict"] == base["verdict"] == "stable"
    assert abs(prop["steady_force"] - f_c) < 0.02 * f_c
    assert abs(base["steady_force"] - f_c) > 0.1 * f_c


def test_both_approach_at_the_set_speed(reduced_study) -> None:
    v_a = ContactSetup().v_approach
    for name in ("proposed", "impedance_force_feedback"):
        m = reduced_study["results"][name][0]
        assert m["v_contact"] == pytest.approx(v_a, rel=0.1), name


def test_a_single_run_matches_the_batch(reduced_study) -> None:
    r = run_contact("proposed", 1e6)
    np.testing.assert_array_equal(r.f_env, reduced_study["traces"]["proposed"].arrays["f_env"][1])
