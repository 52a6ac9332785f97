"""The linearised sampled-data contact model (item 4 of "Contact study, made
rigorous"): its generic machinery on textbook loops with closed-form
boundaries, its controller maps against the compiled controllers, and the
predictions the study relies on."""

from __future__ import annotations

import math

import numpy as np
import pytest

import pneuctl as pc
from pneuctl.studies.bench import ContactSetup
from pneuctl.studies.contact.analysis import (
    ContinuousPlant,
    DiscreteController,
    LoopConfig,
    closed_loop,
    disturbance_ripple,
    dominant_mode,
    equilibrium,
    inner_law_jacobian,
    k_env_boundary,
    loop_matrices,
    noise_response,
    outer_law_jacobian,
    predict,
    ripple_nonlinear,
    simulate_linear,
    sinusoid_response,
    stability_boundary_k_f,
    study_config,
    unstable_k_env,
    velocity_phase_lag,
    velocity_term_boundaries,
    wall_mode_damping,
)

P = pc.ActuatorParams()
M, K_SPRING = 10.43, 6000.0
OMEGA = math.sqrt(K_SPRING / M)


def _radius(plant: ContinuousPlant, ctrl: DiscreteController, dt: float, delay: bool = False) -> float:
    return dominant_mode(closed_loop(plant, ctrl, dt, delay), dt)[0]


def _bisect(stable, lo: float, hi: float, rtol: float = 1e-12) -> float:
    """The boundary of a stable interval [lo, b) inside [lo, hi]."""
    assert stable(lo) and not stable(hi)
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return 0.5 * (lo + hi)


def _mass_spring(dt_unused: float = 0.0) -> ContinuousPlant:
    # x, v; force input; the velocity is the measurement.
    return ContinuousPlant.of([[0.0, 1.0], [-K_SPRING / M, 0.0]], [[0.0], [1.0 / M]], [[0.0, 1.0]])


def _damper(b_d: float) -> DiscreteController:
    return DiscreteController.of([], [], [], [[-b_d]])


# ------------------------------------------------------------ textbook checks

@pytest.mark.parametrize("wt", [0.3, 1.0, 2.5])
def test_sampled_damper_on_mass_spring_matches_closed_form_boundary(wt: float) -> None:
    # u_k = -B_d v_k, ZOH: with β = B_d sin(ωT)/(Mω) the characteristic
    # polynomial is z² - (2 cos ωT - β) z + (1 - β); Jury: 0 < β < 1 + cos ωT,
    # i.e. 0 < B_d < M ω cot(ωT/2).
    dt = wt / OMEGA
    plant = _mass_spring()
    b_max = M * OMEGA / math.tan(wt / 2.0)
    found = _bisect(lambda b: _radius(plant, _damper(b), dt) < 1.0, 1e-9 * b_max, 2.0 * b_max)
    assert found == pytest.approx(b_max, rel=1e-6)
    # The polynomial itself, at one gain.
    b_d = 0.4 * b_max
    beta = b_d * math.sin(wt) / (M * OMEGA)
    coeffs = np.poly(closed_loop(plant, _damper(b_d), dt))
    np.testing.assert_allclose(coeffs, [1.0, -(2.0 * math.cos(wt) - beta), 1.0 - beta], atol=1e-12)
    # Negative damping is unstable, as the lower Jury bound says.
    assert _radius(plant, _damper(-1e-3 * b_max), dt) > 1.0


@pytest.mark.parametrize(("a", "dt"), [(50.0, 0.01), (3.0, 0.5)])
def test_sampled_proportional_control_of_a_first_order_lag(a: float, dt: float) -> None:
    # ẏ = -a y + u, u = -K y_k, ZOH: z = e^{-aT} - K (1 - e^{-aT})/a, stable iff
    # K < a (1 + e^{-aT})/(1 - e^{-aT}).
    plant = ContinuousPlant.of([[-a]], [[1.0]], [[1.0]])
    e = math.exp(-a * dt)
    k_max = a * (1.0 + e) / (1.0 - e)
    found = _bisect(lambda k: _radius(plant, DiscreteController.of([], [], [], [[-k]]), dt) < 1.0,
                    0.0, 3.0 * k_max)
    assert found == pytest.approx(k_max, rel=1e-6)


def _jury_cubic_stable(c: np.ndarray) -> bool:
    """Jury's conditions for a3 z³ + a2 z² + a1 z + a0 (a3 > 0)."""
    a3, a2, a1, a0 = c
    p1 = a3 + a2 + a1 + a0
    pm1 = -a3 + a2 - a1 + a0
    return bool(p1 > 0 and pm1 < 0 and abs(a0) < a3 and abs(a0**2 - a3**2) > abs(a0 * a2 - a1 * a3))


@pytest.mark.parametrize("wt", [0.2, 0.6])
def test_sampled_damper_with_one_sample_delay_matches_jury(wt: float) -> None:
    # With u_k = -B_d v_{k-1}: P(z) = z³ - 2c z² + (1 + β) z - β, c = cos ωT;
    # Jury's determinant condition gives β < 2c - 1.
    dt = wt / OMEGA
    plant = _mass_spring()
    c = math.cos(wt)

    def jury_stable(b_d: float) -> bool:
        return _jury_cubic_stable(np.poly(closed_loop(plant, _damper(b_d), dt, delay=True)).real)

    scale = M * OMEGA / math.sin(wt)
    jury = _bisect(jury_stable, 1e-9 * scale, 2.0 * scale)
    machinery = _bisect(lambda b: _radius(plant, _damper(b), dt, delay=True) < 1.0, 1e-9 * scale, 2.0 * scale)
    assert machinery == pytest.approx(jury, rel=1e-6)
    assert jury == pytest.approx((2.0 * c - 1.0) * scale, rel=1e-6)
    # The delay costs margin: the boundary is below the undelayed M ω cot(ωT/2).
    assert jury < M * OMEGA / math.tan(wt / 2.0)


def test_dominant_mode_frequency_and_damping() -> None:
    # A sampled continuous mode s = -ζω ± jω sqrt(1-ζ²) comes back exactly.
    zeta, w, dt = 0.05, 300.0, 1e-3
    s = complex(-zeta * w, w * math.sqrt(1.0 - zeta**2))
    z = np.exp(s * dt)
    a = np.array([[z.real, -z.imag], [z.imag, z.real]])
    r, hz, zz = dominant_mode(a, dt)
    assert r == pytest.approx(abs(z)) and hz == pytest.approx(w * math.sqrt(1 - zeta**2) / (2 * math.pi))
    assert zz == pytest.approx(zeta)


# ------------------------------------------------------------ operating point

def test_equilibrium_pressures_of_each_stiffness_setting() -> None:
    eq = equilibrium(LoopConfig(), 1e7)  # x ≈ 5 µm
    assert eq.mode == "track"
    assert eq.p_a == pytest.approx(335e3, rel=2e-3) and eq.p_b == pytest.approx(256e3, rel=2e-3)
    assert pc.force((eq.x, 0.0, eq.p_a, eq.p_b), P) == pytest.approx(50.0, abs=1e-9)
    assert pc.stiffness((eq.x, 0.0, eq.p_a, eq.p_b), P) == pytest.approx(6000.0, rel=1e-12)
    lo = equilibrium(LoopConfig(controller="min"), 1e7)
    hi = equilibrium(LoopConfig(controller="max"), 1e7)
    assert lo.p_b == P.p_atm and hi.p_a == P.p_supply
    assert lo.k_passive == lo.k_a and hi.k_passive == hi.k_b
    assert pc.force((lo.x, 0.0, lo.p_a, lo.p_b), P) == pytest.approx(50.0)
    # A demand above the band falls back to point B.
    assert equilibrium(LoopConfig(k_d=20e3), 1e7).mode == "max"
    # The impedance's steady force on a soft wall (x_0 placed for a rigid one).
    imp = equilibrium(study_config("impedance"), 1e3)
    k_d = ContactSetup().imp_stiffness
    assert imp.f == pytest.approx(50.0 / (1.0 + k_d / 1e3))


# ------------------------------------------------------------ controller maps vs the compiled code

_SCALE = np.array([1e-3, 1e-2, 1e3, 1e3, 1.0, 100.0])  # typical x, v̂, p_a, p_b, F_d, Ḟ_d


def _fd(f, base: np.ndarray, steps: np.ndarray) -> np.ndarray:
    cols = []
    for i, h in enumerate(steps):
        dz = np.zeros_like(base)
        dz[i] = h
        cols.append((f(base + dz) - f(base - dz)) / (2.0 * h))
    return np.array(cols).T


@pytest.mark.parametrize(("mode", "name", "cols"), [
    ("track", "track", [0, 1, 2, 3, 4, 5]),
    ("min", "min_stiffness", [0, 1, 2, 4, 5]),   # p_b sits on the vent's square-root kink
    ("max", "max_stiffness", [1, 3, 4, 5]),      # p_a on the supply's
])
def test_sliding_mode_allocation_jacobian_matches_the_compiled_controller(mode, name, cols) -> None:
    cfg = LoopConfig(controller=mode)
    k_env = 1e6
    eq = equilibrium(cfg, k_env)
    ctrl = pc.SlidingModeController(P, k=cfg.smc_k, phi=cfg.smc_phi, mode=name)

    def mdot(z: np.ndarray) -> np.ndarray:
        ctrl.step(tuple(z[:4]), z[4], z[5], cfg.k_d, 0.0)
        return np.array(ctrl.mdot)

    base = np.array([eq.x, 0.0, eq.p_a, eq.p_b, eq.f, 0.0])
    numeric = _fd(mdot, base, np.array([1e-6, 1e-4, 20.0, 20.0, 1e-2, 1.0]))
    analytic, names = inner_law_jacobian(cfg, k_env)
    assert names == ("mdot_a", "mdot_b")
    scale = np.abs(analytic[:, :6] * _SCALE).max()
    np.testing.assert_allclose((numeric * _SCALE)[:, cols], (analytic[:, :6] * _SCALE)[:, cols],
                               rtol=0, atol=1e-6 * scale)


@pytest.mark.parametrize("mode", ["min", "max"])
def test_open_valve_flow_enters_the_force_row_as_modelled(mode: str) -> None:
    # At points A/B the open valve's flow, read at the measured pressure, is
    # taken off the force row: Δṁ_other = J[:, p] Δp + J[:, mdot_open] ṁ_open.
    cfg = LoopConfig(controller=mode)
    eq = equilibrium(cfg, 1e6)
    jac, _ = inner_law_jacobian(cfg, 1e6)
    ctrl = pc.SlidingModeController(P, mode=f"{mode}_stiffness")
    i_p, sign, other = (3, +1.0, 0) if mode == "min" else (2, -1.0, 1)
    area = -P.valve_area_max if mode == "min" else P.valve_area_max
    state = [eq.x, 0.0, eq.p_a, eq.p_b]
    ctrl.step(tuple(state), eq.f, 0.0)
    m0 = np.array(ctrl.mdot)
    dp = sign * 200.0
    state[i_p] += dp
    ctrl.step(tuple(state), eq.f, 0.0)
    m1 = np.array(ctrl.mdot)
    open_flow = pc.valve_flow(state[i_p], area, P)
    assert abs(open_flow) > 1e-5
    assert m1[1 - other] == pytest.approx(open_flow, rel=1e-12)  # the open valve passes its full flow
    expect = jac[other, i_p] * dp + jac[other, 6] * open_flow
    assert m1[other] - m0[other] == pytest.approx(expect, rel=2e-3)


def _gains(p_c: float) -> tuple[float, float]:
    h = 1e-7
    return pc.valve_flow(p_c, h, P) / h, pc.valve_flow(p_c, -h, P) / h  # g_s, g_e (signed inflows)


def test_four_way_force_rate_jacobian_and_port_kink() -> None:
    cfg = study_config("proposed_four_way")
    k_env = 1e6
    eq = equilibrium(cfg, k_env)
    ctrl = pc.FourWayForceController(P, k=cfg.smc_k[0], phi=cfg.smc_phi[0])

    def flows(z: np.ndarray) -> np.ndarray:
        u = ctrl.step(tuple(z[:4]), z[4], z[5])
        ma, mb = pc.valve_flow(z[2], u[0], P), pc.valve_flow(z[3], u[1], P)
        _, b = pc.control_matrices(tuple(z[:4]), P)
        return np.array([b[0, 0] * ma + b[0, 1] * mb, ma])

    base = np.array([eq.x, 0.0, eq.p_a, eq.p_b, eq.f, 0.0])
    steps = np.array([1e-6, 1e-4, 20.0, 20.0, 1e-2, 1.0])
    numeric = _fd(lambda z: flows(z)[:1], base, steps)
    analytic, names = inner_law_jacobian(cfg, k_env)
    assert names == ("force_rate",)
    np.testing.assert_allclose(numeric * _SCALE, analytic[:, :6] * _SCALE, rtol=0,
                               atol=1e-6 * np.abs(analytic[:, :6] * _SCALE).max())
    # The flows themselves kink at zero opening: one-sided slopes of ṁ_a in
    # Ḟ_d follow the fill and vent port gains, the force rate does not.
    h = 1.0
    step = np.zeros(6)
    step[5] = h
    up = (flows(base + step) - flows(base)) / h
    down = (flows(base) - flows(base - step)) / h
    gs_a, ge_a = _gains(eq.p_a)
    gs_b, ge_b = _gains(eq.p_b)
    _, b = pc.control_matrices((eq.x, 0.0, eq.p_a, eq.p_b), P)
    beta_p = b[0, 0] * gs_a + b[0, 1] * ge_b
    beta_m = -(b[0, 0] * ge_a + b[0, 1] * gs_b)
    assert up[0] == pytest.approx(1.0, rel=1e-6) and down[0] == pytest.approx(1.0, rel=1e-6)
    assert up[1] == pytest.approx(gs_a / beta_p, rel=1e-4)
    assert down[1] == pytest.approx(-ge_a / beta_m, rel=1e-4)
    assert abs(up[1] / down[1] - 1.0) > 0.1  # fill and vent gains differ: the linear model's kink


def test_impedance_demand_jacobian_matches_the_compiled_law() -> None:
    cfg = study_config("impedance_force_feedback")
    k_env = 1e5
    eq = equilibrium(cfg, k_env)
    x0 = eq.x_wall + cfg.f_c / cfg.imp_stiffness
    law = pc.ImpedanceLaw(P, x0, cfg.imp_stiffness, cfg.damping, cfg.force_gain, cfg.f_c)

    def demand(z: np.ndarray) -> np.ndarray:
        return np.array(law.demand(10.0, tuple(z[:4]), z[4]))

    base = np.array([eq.x, 0.0, eq.p_a, eq.p_b, eq.f])
    numeric = _fd(demand, base, np.array([1e-6, 1e-4, 20.0, 20.0, 1e-2]))
    analytic = outer_law_jacobian(cfg, k_env)
    np.testing.assert_allclose(numeric, analytic[:, :5], rtol=1e-6, atol=1e-9)
    assert analytic[0, 0] == -cfg.imp_stiffness and analytic[0, 4] == -cfg.force_gain


@pytest.mark.parametrize("kept", [False, True])
def test_contact_and_pi_law_jacobian_matches_the_compiled_law(kept: bool) -> None:
    # F_d = F_c - w B_d v̂ + k_p e + k_i (I_{k-1} + T e), Ḟ_d = Ḟ_c, e = F_c - F_meas,
    # in detected contact (release 0.5: the perturbations do not toggle the latch).
    cfg = LoopConfig(law="pi", k_p=0.5, k_i=20.0, damping_kept=kept, dt_control=1e-3)
    eq = equilibrium(cfg, 1e6)
    j = outer_law_jacobian(cfg, 1e6)
    w = 1.0 if kept else 0.0
    np.testing.assert_allclose(j[0], [0, -w * cfg.damping, 0, 0, -0.5 - 20.0 * 1e-3, 20.0])
    np.testing.assert_allclose(j[1], 0.0)

    def demand(z: np.ndarray, integral: float = 0.0) -> np.ndarray:
        law = pc.ContactForceLaw(cfg.f_c, cfg.damping, release=0.5, keep_damping=kept, force_p=0.5, force_i=20.0)
        if integral:  # enter contact with a load cell above F_c: I_{k-1} = integral < 0
            law.demand(0.0, tuple(z[:4]), cfg.f_c - integral / cfg.dt_control, cfg.dt_control)
        return np.array(law.demand(cfg.dt_control, tuple(z[:4]), z[4], cfg.dt_control))

    base = np.array([eq.x, 0.0, eq.p_a, eq.p_b, eq.f])
    numeric = _fd(demand, base, np.array([1e-6, 1e-4, 20.0, 20.0, 1e-2]))
    np.testing.assert_allclose(numeric, j[:, :5], rtol=1e-6, atol=1e-9)
    # The integral column: a stored I_{k-1} enters F_d with k_i.
    assert demand(base, -0.3)[0] - demand(base)[0] == pytest.approx(j[0, 5] * -0.3, rel=1e-9)


# ------------------------------------------------------------ predictions

def test_damping_kept_goes_unstable_at_lower_k_env_than_released() -> None:
    kept = k_env_boundary(study_config("proposed_damping_kept"), zeta_env=0.01, points=17)
    released = k_env_boundary(study_config("proposed"), zeta_env=0.01, points=17)
    assert kept is not None and 3e5 < kept < 2e6
    assert released is None  # a pure force source in contact: stable on every wall of the range
    grid = np.logspace(3, 7, 9)
    assert unstable_k_env(study_config("proposed"), grid, 0.01).size == 0
    assert set(unstable_k_env(study_config("proposed_damping_kept"), grid, 0.01)) >= {1e6, grid[7]}


def test_force_feedback_costs_stiff_walls() -> None:
    # Impedance: closing the force term through the load cell (k_f > 0) puts
    # k_f K_env into the position loop; the stiffest stable wall drops. With
    # the damping released in contact (damping 0: the force term alone) the law
    # without it is stable on every wall of the range, with it only on soft ones.
    b0 = k_env_boundary(study_config("impedance", damping=0.0), zeta_env=0.01, points=17)
    b1 = k_env_boundary(study_config("impedance_force_feedback", damping=0.0), zeta_env=0.01, points=17)
    assert b0 is None and b1 is not None and b1 < 1e5
    # kept, the study's B_d (the exogenous law's) adds the damping's own limit on stiff walls
    b0_kept = k_env_boundary(study_config("impedance"), zeta_env=0.01, points=17)
    b1_kept = k_env_boundary(study_config("impedance_force_feedback"), zeta_env=0.01, points=17)
    assert b0_kept is not None and b1_kept is not None and b1_kept < b0_kept
    k_f = stability_boundary_k_f(study_config("impedance", damping=0.0), [3e4, 3e5, 1e6], zeta_env=0.1,
                                 k_f_max=30.0)
    assert np.all(np.isfinite(k_f)) and k_f[0] > k_f[1] > k_f[2] > 0.0
    assert k_f[2] < 1.0 < k_f[0]  # the study's k_f = 1 holds 3e4 N/m but not 1e6 N/m


def test_pi_law_limits() -> None:
    # The integral closes a force loop through the mass on the wall: on a
    # soft wall that mode is slow and lightly damped (the force loop cancels
    # the air spring), so k_i is bounded there unless the damping stays on;
    # k_p on the load cell is position feedback of gain k_p K_env.
    soft, stiff = 1e3, 1e6
    assert predict(LoopConfig(law="pi", k_i=3.0), soft).stable
    assert not predict(LoopConfig(law="pi", k_i=10.0), soft).stable
    assert predict(LoopConfig(law="pi", k_i=10.0, damping_kept=True), soft).stable
    assert predict(LoopConfig(law="pi", k_i=3.0), stiff).stable
    assert not predict(LoopConfig(law="pi", k_p=0.3, k_i=3.0), stiff).stable
    # k_i = 0 leaves no integrator behind (no spurious mode at z = 1).
    assert predict(LoopConfig(law="pi"), soft).spectral_radius < 1.0


def test_500_hz_inner_force_loop_is_unstable_on_any_wall() -> None:
    # λ1 = k1/φ1 = 500 1/s against a 2 ms period, 2 ms delay and 1.6 ms valve lag.
    for k in (1e3, 1e5, 1e7):
        pr = predict(study_config("proposed", dt_control=2e-3), k, 0.1)
        assert not pr.stable and 40.0 < pr.mode_hz < 80.0
    assert predict(study_config("proposed", dt_control=1e-3), 1e3, 0.1).stable


def test_phase_lag_components_and_the_full_model_agree() -> None:
    dt, fc = 1e-3, 200.0
    w = 2 * math.pi * 80.0
    lag = velocity_phase_lag(w, dt, fc, delay=True, valve_tau=1.6e-3)
    assert lag.zoh == pytest.approx(w * dt / 2) and lag.difference == pytest.approx(w * dt / 2)
    assert lag.delay == pytest.approx(w * dt) and lag.valve == pytest.approx(math.atan(w * 1.6e-3))
    alpha = math.exp(-2 * math.pi * fc * dt)
    exact = math.atan(alpha * math.sin(w * dt) / (1 - alpha * math.cos(w * dt)))
    assert lag.filter == pytest.approx(exact)
    # The sampled filter (1 - α) z/(z - α) lags less than its continuous
    # counterpart a/(s + a) (its numerator z is a one-sample lead).
    assert lag.filter < math.atan(w / (2 * math.pi * fc))
    # The v̂ filter of the loop model, driven by a sampled sinusoid, lags by
    # exactly difference + filter (its own frequency response).
    cfg = LoopConfig()
    _, ctrl, _ = loop_matrices(cfg, 1e6)
    z = np.exp(1j * w * dt)
    # v̂ = C_v (zI - A_c)⁻¹ B_c y restricted to the x channel; state 1 is v̂_{k-1}.
    resp = (np.linalg.solve(z * np.eye(2) - ctrl.a, ctrl.b[:, 0]))[1] * z  # v̂_k per unit x_k
    per_v = resp / (1j * w)
    assert -np.angle(per_v) == pytest.approx(lag.difference + lag.filter, abs=1e-9)
    # The damping the term adds at the wall mode, closed form against the
    # full model's wall-mode eigenvalue shift (kept minus released), for a
    # small B_d (first-order perturbation) on two walls: same sign, 25 %.
    for k_env, sign in ((1e5, +1.0), (3e6, -1.0)):
        kept = study_config("proposed_damping_kept", damping=20.0)
        released = study_config("proposed")
        closed = wall_mode_damping(kept, k_env, 0.1)

        def wall_s(cfg: LoopConfig, k_env: float = k_env, w_w: float = closed.omega_w) -> complex:
            ev = predict(cfg, k_env, 0.1).eigenvalues
            ev = ev[np.abs(ev) > 1e-12]
            s = np.log(ev.astype(complex)) / cfg.dt_control
            return complex(s[np.argmin(np.abs(s - 1j * w_w))])

        full = -2.0 * P.mass * (wall_s(kept).real - wall_s(released).real)
        assert math.copysign(1.0, closed.b_eff) == sign == math.copysign(1.0, full)
        assert closed.b_eff == pytest.approx(full, rel=0.25)


def test_wall_mode_damping_turns_negative_where_the_lag_passes_quarter_cycle() -> None:
    cfg = study_config("proposed_damping_kept")
    ks = np.logspace(5, 6.8, 19)
    b = [wall_mode_damping(cfg, k, 0.01).b_eff for k in ks]
    i = next(i for i, v in enumerate(b) if v < 0)
    assert i > 0 and all(v > 0 for v in b[:i])
    lag_before = wall_mode_damping(cfg, ks[i - 1], 0.01).lag.total
    lag_after = wall_mode_damping(cfg, ks[i], 0.01).lag.total
    assert lag_before < math.pi / 2 < lag_after
    # and the net damping B + B_env + b_eff goes negative on the wall range
    # where the full model is unstable (ζ_env = 0.01, 3e6 N/m).
    assert wall_mode_damping(cfg, 3e6, 0.01).b_net < 0 and not predict(cfg, 3e6, 0.01).stable


def test_closed_form_boundary_is_optimistic_against_the_full_model() -> None:
    # The single-mode closed form misses the coupling of the wall mode with
    # the inner force loop's own lightly damped mode (~67 Hz at 1 kHz): the
    # full model fails on softer walls than the closed form says, by less
    # than a factor 4.
    cfg = study_config("proposed_damping_kept")
    neg, net = velocity_term_boundaries(cfg, 0.01, points=41)
    full = k_env_boundary(cfg, 0.01, points=17)
    assert neg is not None and net is not None and full is not None
    assert neg <= net and full < neg < 4.0 * full


# ------------------------------------------------------------ disturbance and noise

def test_sinusoid_response_matches_a_time_simulation() -> None:
    cfg = LoopConfig()
    k_env, zeta, f, a = 1e7, 0.1, 37.0, 1e-5
    plant, ctrl, _ = loop_matrices(cfg, k_env, zeta)
    om = 2 * math.pi * f
    b_env = 2 * zeta * math.sqrt(k_env * P.mass)
    c_out = np.vstack([plant.c[2], plant.c[4]])
    d_out = np.array([[0.0, 0.0], [-k_env, -b_env]])
    y = sinusoid_response(plant, ctrl, cfg.dt_control, cfg.delay, c_out, d_out, om,
                          a * np.array([-1j, om]), points=16)
    t, ys = simulate_linear(plant, ctrl, cfg.dt_control, cfg.delay,
                            lambda t: a * np.array([math.sin(om * t), om * math.cos(om * t)]),
                            duration=1.6, substeps=16, c_out=c_out, d_out=d_out)
    # Steady state: compare the last 100 ms sample by sample with the phasor.
    sel = t >= 1.5 - 1e-12
    k = np.floor(t[sel] / cfg.dt_control + 1e-6).astype(int)
    i = np.round((t[sel] - k * cfg.dt_control) / (cfg.dt_control / 16)).astype(int)
    phasor = np.real(np.exp(1j * om * cfg.dt_control * k)[:, None] * y[i])
    scale = np.abs(ys[sel]).max(axis=0)
    assert np.max(np.abs(phasor - ys[sel]) / scale) < 2e-3


def test_ripple_limits_follow_the_physics() -> None:
    fs = [1.0, 500.0]
    a = 1e-5
    lo = disturbance_ripple(LoopConfig(controller="min"), 1e9, fs, a)
    hi = disturbance_ripple(LoopConfig(k_d=12e3), 1e9, fs, a)
    for r in (lo, hi):
        # Below the force loop's bandwidth the controller holds F ...
        assert r.actuator[0] < 0.01 * r.air_spring
        # ... far above it F follows the air spring, 2 K a peak to peak.
        assert 0.7 * r.air_spring < r.actuator[1] < 1.6 * r.air_spring
    assert hi.actuator[1] > 3.0 * lo.actuator[1]  # min stiffness rejects motion best
    # The contact force on a rigid-ish wall at 1 Hz is the inertia M ω² a·2, small.
    assert lo.contact[0] < 0.05


@pytest.mark.parametrize("mode", ["min", "max"])
def test_pinned_chamber_matches_the_nonlinear_plant(mode: str) -> None:
    # At points A/B the open valve holds its chamber at the reservoir: the
    # linear ripple with that chamber pinned matches the nonlinear plant
    # (flow (4) with its square-root law at zero drop, valve lag) moved by
    # the same wall.
    cfg = LoopConfig(controller=mode)
    fs = [30.0, 100.0]
    lin = disturbance_ripple(cfg, 1e7, fs, 2e-6, relative_damping=False)
    nl = ripple_nonlinear(cfg, 1e7, fs, 2e-6, settle=0.3)
    np.testing.assert_allclose(nl.actuator, lin.actuator, rtol=0.2)
    np.testing.assert_allclose(nl.contact, lin.contact, rtol=0.02)


def test_noise_response_scales_with_the_sensor_noise() -> None:
    cfg = study_config("proposed")
    quiet = {"encoder_resolution": 0.0, "pressure_noise": 0.0, "force_noise": 0.0}
    assert noise_response(cfg, 3e6, 0.01, quiet).contact_std == 0.0
    one = noise_response(cfg, 3e6, 0.01, {"pressure_noise": 100.0})
    two = noise_response(cfg, 3e6, 0.01, {"pressure_noise": 200.0})
    assert two.contact_std == pytest.approx(2.0 * one.contact_std, rel=1e-9)
    # The lightly damped wall mode at 3e6 N/m, ζ_env = 0.01 rings by noise
    # above the verdict's 2.5 N (the simulator, started at rest, shows 3.3 N).
    assert 2.5 < noise_response(cfg, 3.16e6, 0.01).contact_amplitude < 4.5


def test_study_configs() -> None:
    pi = study_config("proposed_pi_0.3_3", dt_control=5e-4)
    assert (pi.law, pi.k_p, pi.k_i, pi.controller, pi.dt_control) == ("pi", 0.3, 3.0, "track", 5e-4)
    kept = study_config("proposed_four_way_damping_kept")
    assert kept.controller == "4-way" and kept.damping_kept and kept.law == "contact"
    imp = study_config("impedance_force_feedback")
    cs = ContactSetup()
    # one B_d for every law: the exogenous law's F_c / v_a - B
    assert imp.force_gain == 1.0 and imp.damping == pytest.approx(cs.f_c / cs.v_approach - P.damping)
    assert imp.damping == study_config("proposed_damping_kept").damping
    with pytest.raises(ValueError, match="unknown"):
        study_config("proposed_backwards")


def test_config_validation() -> None:
    with pytest.raises(ValueError, match="controller"):
        LoopConfig(controller="5-way")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="dt_control"):
        LoopConfig(dt_control=0.0)
    with pytest.raises(ValueError, match="k_env"):
        predict(LoopConfig(), -1.0)
    with pytest.raises(ValueError, match="unstable"):
        disturbance_ripple(study_config("proposed_damping_kept"), 3e6, [10.0], zeta_env=0.01)


def test_agreement_scores_against_the_base_rate() -> None:
    from pneuctl.studies.contact.analysis.validation import agreement_scores

    # "always stable" on 80 stable and 20 not: 80 % right, no better than the base rate
    always = agreement_scores([(True, True)] * 80 + [(True, False)] * 20)
    assert always["accuracy"] == pytest.approx(0.8) and always["base_rate"] == pytest.approx(0.8)
    assert always["balanced_accuracy"] == pytest.approx(0.5) and always["kappa"] == pytest.approx(0.0)
    assert (always["pred_stable_sim_stable"], always["pred_stable_sim_not"], always["pred_not_sim_stable"],
            always["pred_not_sim_not"]) == (80, 20, 0, 0)
    # 70 + 15 right of 100: kappa = (0.85 - 0.65) / 0.35 by hand
    some = agreement_scores([(True, True)] * 70 + [(True, False)] * 5 + [(False, True)] * 10 + [(False, False)] * 15)
    chance = 0.75 * 0.8 + 0.25 * 0.2
    assert some["kappa"] == pytest.approx((0.85 - chance) / (1 - chance))
    assert some["balanced_accuracy"] == pytest.approx(0.5 * (70 / 80 + 15 / 20))
    assert math.isnan(agreement_scores([(True, True)] * 3)["balanced_accuracy"])
