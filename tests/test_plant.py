"""pneuctl.Plant: the fixed-step RK4 plant.

Physical properties under random valve sequences, air-mass bookkeeping, an
independent high-accuracy integration of the documented model (scipy Radau), and
the documented errors.
"""

from __future__ import annotations

import contextlib
import math
import warnings

import numpy as np
import pytest
from conftest import Spec
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

import pneuctl
from pneuctl import ActuatorParams, InputError, Plant, PneuctlError, PneuctlTypeError

P0 = ActuatorParams()
AMAX = P0.valve_area_max
HALF = P0.stroke / 2


def rest_state(spec: Spec):
    """The documented default initial state, written out: at rest at x = 0,
    p_a halfway between p_atm and p_s, p_b such that F = 0 in (1)."""
    p_a = 0.5 * (spec.p_atm + spec.p_s)
    p_b = (p_a * spec.A_a - spec.p_atm * spec.A_r) / spec.A_b
    return (0.0, 0.0, p_a, p_b)


# ---------------------------------------------------------------------------
# random valve sequences: areas in [-A_max, A_max] (with the fully open and
# closed corners over-represented), each held 1-8 ms, ~0.3 s in total.
# ---------------------------------------------------------------------------
valve_area = st.one_of(
    st.sampled_from([-AMAX, 0.0, AMAX]),
    st.floats(min_value=-AMAX, max_value=AMAX, allow_nan=False),
)
segment = st.tuples(st.integers(min_value=10, max_value=80), valve_area, valve_area)  # (steps of 0.1 ms, a, b)
sequences = st.lists(segment, min_size=5, max_size=60)
T_RANDOM = 0.3  # s


def expand(seq, dt, t_total=T_RANDOM, base_dt=1e-4):
    """The sequence (hold in units of base_dt) cycled to t_total, as (steps at dt, a, b)."""
    out, steps, total = [], 0, round(t_total / dt)
    per = round(base_dt / dt)
    i = 0
    while steps < total:
        hold, a, b = seq[i % len(seq)]
        k = min(hold * per, total - steps)
        out.append((k, a, b))
        steps += k
        i += 1
    return out


def run_recorded(plant: Plant, segments):
    """Step one RK4 step at a time; return states (N+1, 4), areas (N, 2), mass_in (N+1, 2)."""
    S = [plant.state]
    M = [plant.mass_in]
    U = []
    for k, a, b in segments:
        for _ in range(k):
            S.append(plant.step(a, b))
            M.append(plant.mass_in)
            U.append((a, b))
    return np.array(S), np.array(U), np.array(M)


# ---------------------------------------------------------------------------
# A smooth, reproducible valve sequence that keeps the piston off the end
# stops and both pressures well inside (p_atm, p_s): a slow position loop
# makes pressure targets, a proportional pressure loop makes the valve areas,
# updated every `seg` plant steps (zero-order hold). The areas are recorded,
# so the same input can be replayed into an independent integrator.
# ---------------------------------------------------------------------------
def smooth_sequence(params: ActuatorParams, dt: float, t_end: float, seg_time=5e-3, amp=0.025, freq=1.0):
    spec = Spec(params)
    plant = Plant(params, dt=dt)
    seg = round(seg_time / dt)
    p_mid = 3.5e5
    pb_mid = (p_mid * spec.A_a - spec.p_atm * spec.A_r) / spec.A_b
    segments = []
    for _ in range(round(t_end / seg_time)):
        t = plant.t
        x, v, p_a, p_b = plant.state
        x_d = amp * math.sin(2 * math.pi * freq * t)
        f_d = -2000.0 * (x - x_d) - 100.0 * v
        pa_t = p_mid + f_d / (2 * spec.A_a)
        pb_t = pb_mid - f_d / (2 * spec.A_b)
        a = float(np.clip(1e-10 * (pa_t - p_a), -AMAX, AMAX))
        b = float(np.clip(1e-10 * (pb_t - p_b), -AMAX, AMAX))
        segments.append((seg, a, b))
        plant.step(a, b, n=seg)
    return segments


# ---------------------------------------------------------------------------
# construction, stepping, reset
# ---------------------------------------------------------------------------
def test_default_plant(spec):
    pl = Plant(spec.params)
    assert pl.dt == 1e-4
    assert pl.t == 0.0
    assert pl.mass_in == (0.0, 0.0)
    assert pl.wall is None
    x, v, p_a, p_b = pl.state
    ex = rest_state(spec)
    assert x == 0.0 and v == 0.0
    assert p_a == pytest.approx(ex[2], rel=1e-15)
    assert p_b == pytest.approx(ex[3], rel=1e-14)
    assert abs(spec.force(pl.state)) < 1e-10
    assert isinstance(pl.state, tuple) and len(pl.state) == 4


@pytest.mark.parametrize("n", [1.0, 1.4])
def test_default_state_follows_params(n):
    prm = ActuatorParams(p_supply=800e3, p_atm=90e3, area_a=700e-6, area_b=600e-6, area_rod=100e-6, polytropic_n=n)
    spec = Spec(prm)
    pl = Plant(prm, dt=2e-5)
    assert pl.dt == 2e-5
    assert pl.state[2] == pytest.approx((90e3 + 800e3) / 2, rel=1e-15)
    assert abs(spec.force(pl.state)) < 1e-9


def test_rest_is_an_equilibrium(spec):
    pl = Plant(spec.params)
    s0 = pl.state
    s = pl.step(0.0, 0.0, n=2000)
    # Closed valves, F = 0, v = 0: nothing moves (up to F's rounding ~1e-13 N).
    assert abs(s[0]) < 1e-9 and abs(s[1]) < 1e-8
    assert s[2] == pytest.approx(s0[2], rel=1e-9) and s[3] == pytest.approx(s0[3], rel=1e-9)
    assert pl.mass_in == (0.0, 0.0)


def test_step_returns_state_and_advances_time(spec):
    pl = Plant(spec.params, dt=1e-4)
    s = pl.step(3e-6, -2e-6)
    assert isinstance(s, tuple) and len(s) == 4 and all(isinstance(c, float) for c in s)
    assert s == pl.state
    assert pl.t == pytest.approx(1e-4, rel=1e-15)
    pl.step(3e-6, -2e-6, n=9)
    assert pl.t == pytest.approx(10 * 1e-4, rel=1e-14)
    # t is steps x dt, no accumulated rounding
    pl.step(0.0, 0.0, n=9990)
    assert pl.t == pytest.approx(1.0, rel=1e-15)


def test_n_steps_equal_n_single_steps(spec):
    a, b = Plant(spec.params), Plant(spec.params)
    sa = a.step(5e-6, -4e-6, f_ext=3.0, n=37)
    for _ in range(37):
        sb = b.step(5e-6, -4e-6, f_ext=3.0)
    assert sa == sb and a.t == b.t and a.mass_in == b.mass_in


def test_step_moves_the_piston_the_right_way(spec):
    pl = Plant(spec.params)
    s = pl.step(AMAX, -AMAX, n=200)  # fill a, vent b: x grows (x > 0 grows chamber a)
    assert s[0] > 0 and s[1] > 0
    ma, mb = pl.mass_in
    assert ma > 0 and mb < 0
    pl.reset()
    s = pl.step(-AMAX, AMAX, n=200)
    assert s[0] < 0 and s[1] < 0
    # an external load opposing +x pushes the piston to -x
    pl.reset()
    s = pl.step(0.0, 0.0, f_ext=50.0, n=200)
    assert s[0] < 0 and s[1] < 0


def test_reset(spec):
    pl = Plant(spec.params)
    pl.step(AMAX, -AMAX, n=100)
    pl.reset()
    assert pl.t == 0.0 and pl.mass_in == (0.0, 0.0)
    assert pl.state == Plant(spec.params).state
    s1 = (0.01, -0.2, 2e5, 4e5)
    pl.reset(s1)
    assert pl.state == s1 and pl.t == 0.0
    pl.reset([0.0, 0.0, 3e5, 3e5])
    assert pl.state == (0.0, 0.0, 3e5, 3e5)
    pl.reset(np.array([0.02, 0.0, 3e5, 3e5]))
    assert pl.state == (0.02, 0.0, 3e5, 3e5)


def test_initial_state_forms(spec):
    for s in [(0.01, 0.0, 2e5, 3e5), [0.01, 0.0, 2e5, 3e5], np.array([0.01, 0.0, 2e5, 3e5])]:
        assert Plant(spec.params, state=s).state == (0.01, 0.0, 2e5, 3e5)
    # the stroke ends themselves are valid
    assert Plant(spec.params, state=(HALF, 0.0, 2e5, 2e5)).state[0] == HALF
    assert Plant(spec.params, state=(-HALF, 0.0, 2e5, 2e5)).state[0] == -HALF


def test_deterministic(spec):
    segs = [(30, AMAX, -0.5 * AMAX), (50, -AMAX, 0.3 * AMAX), (20, 0.0, AMAX)]
    r1 = run_recorded(Plant(spec.params), segs)
    r2 = run_recorded(Plant(spec.params), segs)
    assert np.array_equal(r1[0], r2[0]) and np.array_equal(r1[2], r2[2])


def test_wall_property(spec):
    pl = Plant(spec.params)
    assert pl.wall is None
    pl.wall = (0.02, 1e5, 500.0)
    assert pl.wall == (0.02, 1e5, 500.0)
    pl.wall = None
    assert pl.wall is None
    for bad in [(0.02, 0.0, 1.0), (0.02, -1e5, 1.0), (0.02, 1e5, -1.0), (math.nan, 1e5, 1.0), (0.02, math.inf, 1.0)]:
        with pytest.raises(InputError):
            pl.wall = bad
    assert pl.wall is None


def test_wall_holds_the_piston(spec):
    """Driven into a wall, the piston settles where the wall force balances F."""
    k_env, x_w = 1e5, 0.02
    b_env = 2 * 0.7 * math.sqrt(k_env * spec.M)  # damping ratio 0.7 on the wall
    pl = Plant(spec.params)
    pl.wall = (x_w, k_env, b_env)
    s = pl.step(AMAX, -AMAX, n=8000)
    F = spec.force(s)
    assert x_w < s[0] < HALF
    assert abs(s[1]) < 1e-4
    # static balance F = K_env (x - x_w) + B v (viscous and stop forces vanish)
    assert k_env * (s[0] - x_w) == pytest.approx(F, rel=1e-3)
    # chamber a at supply, b at exhaust at the end
    assert s[2] == pytest.approx(spec.p_s, rel=1e-3) and s[3] == pytest.approx(spec.p_atm, rel=1e-3)


# ---------------------------------------------------------------------------
# physical bounds under random valve sequences
# ---------------------------------------------------------------------------
def _rk4_sqrt_law_never_overshoots():
    """Justification helper: near r = 1 the flow law is dp/dt = -c sign(d) sqrt|d|
    (d = p - p_s). In units of (c h)^2 one RK4 step is a fixed map; check it
    never changes the sign of d (it may chatter within ~0.1 (c h)^2 on its own
    side), so fixed-step RK4 does not push a chamber past the pressure of the
    port it is connected to."""
    f = lambda u: -np.sign(u) * np.sqrt(np.abs(u))  # noqa: E731
    u0 = np.concatenate([-np.geomspace(1e-12, 1e4, 4000), np.geomspace(1e-12, 1e4, 4000)])
    u = u0.copy()
    for _ in range(300):
        k1 = f(u)
        k2 = f(u + k1 / 2)
        k3 = f(u + k2 / 2)
        k4 = f(u + k3)
        u1 = u + (k1 + 2 * k2 + 2 * k3 + k4) / 6
        if not (np.all(np.sign(u1) == np.sign(u0)) and np.all(np.abs(u1) <= np.maximum(np.abs(u0), 0.2))):
            return False
        u = u1
    return True


@settings(max_examples=15)
@given(seq=sequences, n=st.sampled_from([1.0, 1.4]), x0=st.floats(-0.045, 0.045))
def test_pressures_stay_in_supply_range_with_the_piston_held(seq, n, x0):
    """With the piston held (the largest moving mass the parameters allow,
    1e6 kg, and a stiff viscous brake), a chamber can only approach the
    pressure of the port it is connected to: p stays in [p_atm, p_s].

    Tolerance: the residual motion delta = max|x - x0| (~1e-7 m, from
    v <= 400 N / 1e9 N s/m) compresses a chamber by at most
    ((l + delta)/(l - delta))^n; RK4 adds no overshoot (the normalised RK4 map
    of the sqrt law near r = 1 is monotone, checked below); plus 1e-9 relative
    for rounding.
    """
    assert _rk4_sqrt_law_never_overshoots()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", pneuctl.PneuctlWarning)  # a 1e6 kg mass holds the piston here: no slip
        prm = ActuatorParams(mass=1e6, damping=1e9, polytropic_n=n)
    spec = Spec(prm)
    pl = Plant(prm, state=(x0, 0.0, 2.0e5, 2.0e5))
    S, _, _ = run_recorded(pl, expand(seq, pl.dt))
    delta = np.max(np.abs(S[:, 0] - x0))
    assert delta < 1e-6  # the piston is held
    l_min = min(spec.lengths(x0)) - delta
    squeeze = ((l_min + 2 * delta) / l_min) ** n
    hi = spec.p_s * squeeze * (1 + 1e-9)
    lo = spec.p_atm / squeeze * (1 - 1e-9)
    assert S[:, 2:].max() <= hi, S[:, 2:].max() - spec.p_s
    assert S[:, 2:].min() >= lo, spec.p_atm - S[:, 2:].min()


def _excursion_bound_violations(P, l, n, p_ref, tol, above):
    """Largest violation of the excursion bound for one chamber (Pa; <= 0 is fine).

    While p > p_s (above=True) no port can add air, so the polytropic content
    Q = p l^n (proportional to p V^n) cannot grow. A run of samples outside
    the numerical band (p > p_s + tol) therefore obeys
        p_j <= (p_s + tol_e) (l_e / l_j)^n,
    l_e the larger chamber length of the two samples bracketing the entry into
    the run (an upper bound on the length at the crossing), tol_e the larger
    of their tolerances. Mirror image below p_atm (air content cannot shrink).
    """
    worst = -np.inf
    N = len(P)

    def outside(i):
        return P[i] > p_ref + tol[i] if above else P[i] < p_ref - tol[i]

    k = 1
    while k < N:
        if not outside(k):
            k += 1
            continue
        if above:
            l_e, p_e = max(l[k - 1], l[k]), p_ref + max(tol[k - 1], tol[k])
        else:
            l_e, p_e = min(l[k - 1], l[k]), p_ref - max(tol[k - 1], tol[k])
        j = k
        while j < N and outside(j):
            bound = p_e * (l_e / l[j]) ** n
            worst = max(worst, (P[j] - bound * (1 + 1e-9)) if above else (bound * (1 - 1e-9) - P[j]))
            j += 1
        k = j
    return worst


@settings(max_examples=25)
@given(seq=sequences, n=st.sampled_from([1.0, 1.2, 1.4]))
def test_pressures_and_position_bounds_under_random_valves(seq, n):
    """Free piston, random valves, ~0.3 s.

    Pressures. The model says a chamber can exceed supply "after a fast
    compression" (reverse flow is physical): the piston's momentum squeezes a
    chamber whose valve cannot vent fast enough, and the mirror image drops a
    chamber below p_atm. So the checked bound is the physical one: a chamber
    leaves [p_atm, p_s] only by compression/expansion at (at most) constant
    air content, p <= p_s (l_e/l)^n (see _excursion_bound_violations).
    Numerical tolerance: a fixed step h cannot resolve the sqrt(1 - r) flow
    law on pressure scales below (c h)^2, c = n C_f A_max sqrt(2 R T p_s)/V,
    V the present chamber volume (about 100 Pa at mid stroke, ~1e4 Pa in the
    5 mm dead volume), plus 1e-9 relative rounding.

    Position. The stop is a spring-damper k_s = stop_stiffness at x = +-L/2
    that never pulls; damping and viscous friction only remove energy, so
    from contact at speed v_c to the deepest point d:
        k_s d^2 / 2 <= M v_c^2 / 2 + F_max d
    with F_max the largest pneumatic force. Hence
        d <= (F_max + sqrt(F_max^2 + k_s M v_c^2)) / k_s,
    with v_c <= the largest speed on the trajectory (5 % margin for peaks
    between samples). (About 1 mm for 1 m/s; 2.6 mm for the fastest possible
    approach, a full stroke at full force.) This is far inside the dead
    length, so no chamber volume ever collapses.
    """
    prm = ActuatorParams(polytropic_n=n)
    spec = Spec(prm)
    pl = Plant(prm)
    S, _U, _ = run_recorded(pl, expand(seq, pl.dt))
    x, v, p_a, p_b = S.T
    assert np.all(np.isfinite(S))
    assert np.all(p_a > 0) and np.all(p_b > 0)

    # --- pressures
    l_a, l_b = spec.lengths(x)
    V_a, V_b = spec.volumes(x)
    c_num = n * spec.C_f * spec.A_vmax * math.sqrt(2 * spec.R * spec.T * spec.p_s)
    for P, l, V in ((p_a, l_a, V_a), (p_b, l_b, V_b)):
        tol = (c_num / V * pl.dt) ** 2
        assert _excursion_bound_violations(P, l, n, spec.p_s, tol, above=True) <= 0
        assert _excursion_bound_violations(P, l, n, spec.p_atm, tol, above=False) <= 0

    # --- position
    k_s = prm.stop_stiffness
    F = spec.force(S.T)
    F_max = np.max(np.abs(F)) * 1.05
    v_c = np.max(np.abs(v)) * 1.05
    d_max = (F_max + math.sqrt(F_max**2 + k_s * spec.M * v_c**2)) / k_s
    # a-priori: with p in [p_atm, p_s] |F| <= ~316 N; a full stroke at full
    # force gives M v^2/2 <= 316 N * 0.1 m, i.e. d <= ~2.6 mm
    assert d_max < spec.l_dead
    assert np.all(np.abs(x) <= HALF + d_max), (np.abs(x).max() - HALF, d_max)


# ---------------------------------------------------------------------------
# air-mass bookkeeping (n = 1: m = P V / (R T), (8) and (13))
# ---------------------------------------------------------------------------
def _mass_change(spec, S):
    m0 = np.array(spec.air_mass(S[0]))
    m1 = np.array(spec.air_mass(S[-1]))
    return m1 - m0, np.maximum(m0, m1)


def test_mass_in_equals_air_mass_change_smooth(spec):
    """Smooth trajectory at the default step: RK4-accurate to 1e-9."""
    segs = smooth_sequence(spec.params, 1e-4, 0.5)
    pl = Plant(spec.params)
    S, _, M = run_recorded(pl, segs)
    dm, scale = _mass_change(spec, S)
    assert np.all(np.abs(M[-1]) > 1e-3 * scale)  # air really moved
    assert np.all(np.abs(dm - np.array(pl.mass_in)) <= 1e-9 * scale)
    # ...and all along the way, not just at the end
    m = np.array([spec.air_mass(s) for s in S])
    err = np.abs((m - m[0]) - M)
    assert err.max() <= 1e-9 * m.max()


@settings(max_examples=12)
@given(seq=sequences)
def test_mass_in_equals_air_mass_change_random(seq):
    """Random valves (end-stop impacts and chambers pinned at supply
    included). There the right-hand side is not smooth (the stop's kink, the
    sqrt(1 - r) flow law), which lowers RK4's order, so the step is refined to
    5e-6 s; the bookkeeping error is then < 1e-9 of the chamber mass."""
    spec = Spec(P0)
    dt = 5e-6
    pl = Plant(P0, dt=dt)
    S = [pl.state]
    for k, a, b in expand(seq, dt):
        S.append(pl.step(a, b, n=k))
    dm, scale = _mass_change(spec, S)
    assert np.all(np.abs(dm - np.array(pl.mass_in)) <= 1e-9 * scale), (dm - np.array(pl.mass_in)) / scale


def test_mass_in_converges_with_step_on_a_rough_trajectory(spec):
    """On a violent trajectory (full valves, stop impacts) the discrepancy is
    integration error: it shrinks as dt is refined."""
    rng = np.random.default_rng(5)
    seq = [(int(rng.integers(10, 60)), *rng.choice([-AMAX, AMAX, *rng.uniform(-AMAX, AMAX, 2)], 2)) for _ in range(60)]
    errs = []
    for dt in (1e-4, 2.5e-5, 6.25e-6):
        pl = Plant(spec.params, dt=dt)
        S = [pl.state]
        for k, a, b in expand(seq, dt):
            S.append(pl.step(a, b, n=k))
        assert max(abs(s[0]) for s in S) > 0.9 * HALF  # it does go (near) the stops
        dm, scale = _mass_change(spec, S)
        errs.append(np.max(np.abs(dm - np.array(pl.mass_in)) / scale))
    assert errs[-1] < 1e-9
    assert errs[0] > errs[1] > errs[2] or errs[0] < 1e-10


def test_mass_change_equals_trapezoid_integrated_valve_flow(spec):
    """Independently of mass_in: integrate valve_flow along a fine-step
    trajectory with the trapezoid rule (areas held per segment).

    Tolerance: on a segment where the areas are held, mdot(t) is smooth and
    the composite trapezoid error is at most h^2/12 * T_seg * max|mdot''|;
    mdot'' is estimated from second differences of the samples (doubled for
    safety), plus the RK4 bookkeeping floor 1e-12 of the chamber mass.
    """
    dt = 1e-5
    segs = smooth_sequence(spec.params, dt, 0.3, seg_time=2e-3)
    pl = Plant(spec.params, dt=dt)
    S, U, _ = run_recorded(pl, segs)
    mdot = np.array(
        [[pneuctl.valve_flow(S[i][2], U[i][0], spec.params), pneuctl.valve_flow(S[i][3], U[i][1], spec.params)]
         for i in range(len(U))]
    )
    mdot_end = np.array(
        [[pneuctl.valve_flow(S[i + 1][2], U[i][0], spec.params), pneuctl.valve_flow(S[i + 1][3], U[i][1], spec.params)]
         for i in range(len(U))]
    )
    trap = 0.5 * dt * (mdot + mdot_end).sum(axis=0)
    # error bound, segment by segment
    bound = np.zeros(2)
    i = 0
    for k, _, _ in segs:
        f = np.vstack([mdot[i : i + k], mdot_end[i + k - 1 : i + k]])
        if k >= 3:
            d2 = np.abs(np.diff(f, n=2, axis=0)).max(axis=0) / dt**2
            bound += 2.0 * dt**2 / 12 * (k * dt) * d2
        i += k
    dm, scale = _mass_change(spec, S)
    assert np.all(np.abs(trap) > 1e-3 * scale)  # a real exchange of air
    err = np.abs(dm - trap)
    assert np.all(err <= bound + 1e-12 * scale), (err, bound)
    assert np.all(bound < 1e-5 * scale)  # and the bound itself is tight


# ---------------------------------------------------------------------------
# agreement with an independent integration of the documented model
# ---------------------------------------------------------------------------
def test_one_second_agrees_with_radau(spec):
    """One second of plant vs scipy Radau (rtol 1e-10) on the documented model
    written out in conftest.Spec.rhs, with the same zero-order-held areas.
    The piston stays off the end stops (so F_stop = 0 in both), pressures
    away from the flow law's sqrt(1 - r) corner. Agreement: 1e-6 of each
    component's scale (its largest magnitude on the trajectory) at every
    segment boundary."""
    segs = smooth_sequence(spec.params, 1e-4, 1.0, seg_time=5e-3, amp=0.025, freq=1.5)
    pl = Plant(spec.params)
    Y = [pl.state]
    for k, a, b in segs:
        Y.append(pl.step(a, b, n=k))
    Y = np.array(Y)
    assert pl.t == pytest.approx(1.0, rel=1e-12)
    assert np.abs(Y[:, 0]).max() < 0.9 * HALF
    assert np.abs(Y[:, 0]).max() > 0.01  # it really moves
    assert Y[:, 2:].min() > 1.2 * spec.p_atm and Y[:, 2:].max() < 0.9 * spec.p_s

    y = np.array(rest_state(spec))
    R = [y]
    t = 0.0
    for k, a, b in segs:
        t1 = t + k * 1e-4
        sol = solve_ivp(
            lambda _t, yy, a=a, b=b: spec.rhs(yy, a, b),
            (t, t1),
            y,
            method="Radau",
            rtol=1e-10,
            atol=[1e-13, 1e-11, 1e-6, 1e-6],
        )
        assert sol.success
        y = sol.y[:, -1]
        R.append(y)
        t = t1
    R = np.array(R)
    scale = np.abs(R).max(axis=0)
    rel = np.abs(Y - R) / scale
    assert rel.max(axis=0).max() < 1e-6, rel.max(axis=0)
    # and the trajectory stayed off the stops in the reference too
    assert np.abs(R[:, 0]).max() < HALF


# ---------------------------------------------------------------------------
# documented errors
# ---------------------------------------------------------------------------
def _raises_value(cls, fn):
    with pytest.raises(cls) as ei:
        fn()
    assert isinstance(ei.value, PneuctlError)
    with contextlib.suppress(ValueError):  # the contract: InputError is a ValueError
        fn()
    return ei.value


@pytest.mark.parametrize("dt", [0.0, -1e-4, math.nan, math.inf, -math.inf])
def test_bad_dt(dt):
    e = _raises_value(InputError, lambda: Plant(P0, dt=dt))
    assert "dt" in str(e)


BAD_STATES = {
    "beyond +L/2": (HALF + 1e-6, 0.0, 3e5, 3e5),
    "beyond -L/2": (-HALF - 1e-6, 0.0, 3e5, 3e5),
    "far": (1.0, 0.0, 3e5, 3e5),
    "p_a=0": (0.0, 0.0, 0.0, 3e5),
    "p_a<0": (0.0, 0.0, -1e5, 3e5),
    "p_b=0": (0.0, 0.0, 3e5, 0.0),
    "x nan": (math.nan, 0.0, 3e5, 3e5),
    "v inf": (0.0, math.inf, 3e5, 3e5),
    "p_b nan": (0.0, 0.0, 3e5, math.nan),
}


@pytest.mark.parametrize("case", sorted(BAD_STATES))
def test_bad_initial_state(case):
    s = BAD_STATES[case]
    e = _raises_value(InputError, lambda: Plant(P0, state=s))
    assert "state" in str(e)
    pl = Plant(P0)
    pl.step(1e-6, 1e-6, n=3)
    before = (pl.state, pl.t)
    _raises_value(InputError, lambda: pl.reset(s))
    assert (pl.state, pl.t) == before


BAD_STATE_SHAPES = {
    "len3": (0.0, 0.0, 3e5),
    "len5": (0.0, 0.0, 3e5, 3e5, 0.0),
    "2d array": np.zeros((2, 4)),
}

BAD_STATE_TYPES = {
    "str": "abcd",
    "str entry": (0.0, 0.0, "high", 3e5),
    "list str entry": [0.0, 0.0, "high", 3e5],
    "number": 3.0,
    "dict": {"x": 0.0},
}


@pytest.mark.parametrize("case", sorted(BAD_STATE_SHAPES))
def test_bad_state_shape_is_an_input_error_naming_state(case):
    s = BAD_STATE_SHAPES[case]
    with pytest.raises(InputError, match="'state'"):
        Plant(P0, state=s)
    with pytest.raises(InputError, match="'state'"):
        Plant(P0).reset(s)


@pytest.mark.parametrize("case", sorted(BAD_STATE_TYPES))
def test_bad_state_type(case):
    s = BAD_STATE_TYPES[case]
    with pytest.raises(PneuctlTypeError) as ei:
        Plant(P0, state=s)
    assert isinstance(ei.value, TypeError)
    with pytest.raises(PneuctlTypeError):
        Plant(P0).reset(s)


@pytest.mark.parametrize(
    "kw",
    [
        {"area_a": AMAX * 1.0001},
        {"area_a": -AMAX * 1.0001},
        {"area_b": 1.0},
        {"area_b": -1.0},
        {"area_a": math.nan},
        {"area_b": math.inf},
        {"area_a": -math.inf},
        {"f_ext": math.nan},
        {"f_ext": math.inf},
    ],
)
def test_bad_step_inputs(kw):
    pl = Plant(P0)
    pl.step(2e-6, -1e-6, n=5)
    before = (pl.state, pl.t, pl.mass_in)
    args = {"area_a": 0.0, "area_b": 0.0, "f_ext": 0.0} | kw
    e = _raises_value(InputError, lambda: pl.step(**args))
    assert next(iter(kw)) in str(e)
    assert (pl.state, pl.t, pl.mass_in) == before  # nothing happened


def test_areas_at_the_limits_are_valid():
    pl = Plant(P0)
    pl.step(AMAX, -AMAX)
    pl.step(-AMAX, AMAX)


@pytest.mark.parametrize("n", [0, -1])
def test_step_count_below_one(n):
    """Plant.step documents "InputError: ... n < 1"."""
    pl = Plant(P0)
    before = (pl.state, pl.t)
    _raises_value(InputError, lambda: pl.step(0.0, 0.0, n=n))
    assert (pl.state, pl.t) == before


def test_step_count_must_be_an_integer():
    with pytest.raises(TypeError):
        Plant(P0).step(0.0, 0.0, n=1.5)


def test_divergence_is_an_error_and_keeps_the_last_good_state():
    """A step far too long for the chamber dynamics diverges: InputError
    naming dt, and the plant keeps its last good state."""
    a = Plant(P0, dt=0.05)
    with pytest.raises(InputError) as ei:
        a.step(-AMAX, AMAX, n=50)
    assert "dt" in str(ei.value)
    assert all(math.isfinite(c) for c in a.state) and a.state[2] > 0 and a.state[3] > 0
    # the same sequence one step at a time: it stops at the same place
    b = Plant(P0, dt=0.05)
    for _ in range(50):
        try:
            b.step(-AMAX, AMAX)
        except InputError:
            break
    else:  # pragma: no cover
        pytest.fail("did not diverge")
    assert a.state == b.state and a.t == b.t


def test_a_gauge_pressure_state_gets_a_gauge_hint():
    # A vented chamber given as 0 (gauge) said "kPa given as Pa?"; a gauge value now says so.
    p = ActuatorParams()
    for state, name in [((0.0, 0.0, 2e5, 0.0), "state.p_b"), ((0.0, 0.0, -2e4, 3e5), "state.p_a")]:
        with pytest.raises(InputError, match=rf"{name} = .*a gauge pressure\? pressures are absolute") as e:
            Plant(p, state=state)
        assert "kPa given as Pa" not in str(e.value)
    with pytest.raises(InputError, match=r"state.p_a = 350 .*kPa given as Pa\?"):
        Plant(p, state=(0.0, 0.0, 350.0, 340.0))
    with pytest.raises(InputError, match=r"state.p_a = 0 .*a gauge pressure\?"):
        pneuctl.SlidingModeController(p).step((0.0, 0.0, 0.0, 3e5), 0.0, k_d=6000.0)


def test_assigning_the_state_points_to_reset_and_full_state():
    plant = Plant(ActuatorParams())
    with pytest.raises(AttributeError, match=r"read-only: use plant\.reset\(state=.*plant\.full_state"):
        plant.state = (0.0, 0.0, 3e5, 3e5)
    assert plant.state == Plant(ActuatorParams()).state


def test_in_use_error_says_it_never_waits():
    # With 8 threads on one Plant, 7 of 8 calls failed at once: the message and the docs now say so.
    import threading

    plant = Plant(ActuatorParams())
    errors: list[pneuctl.InUseError] = []
    start = threading.Barrier(8)

    def call() -> None:
        start.wait()
        try:
            plant.step(0.0, 0.0, n=200_000)
        except pneuctl.InUseError as e:
            errors.append(e)

    threads = [threading.Thread(target=call) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors, "no call overlapped another"
    msg = str(errors[0])
    assert "this Plant is in use by another call" in msg
    assert "does not wait" in msg and "copy.copy" in msg, msg
    assert "never waits" in pneuctl.InUseError.__doc__
