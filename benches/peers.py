"""Peers of pneuctl's closed loop (the "Fig. 4" scenario), for benches/run.py.

Every peer replicates, operation for operation, what the Rust core does in
``rust/core/src/{params,model,plant,control,reference,sim}.rs`` so that it
reaches the same final state (to rounding; most are bitwise identical):

* the folded constants of ``Params::fold`` (C_r, choked/unchoked prefactors, 1/k, x_mid,
  n R T / A_a, n R T / A_b, 1/M, 1/P_s, P_atm / C_r);
* the orifice law (4) with one power in the unchoked branch, q = r^(1/k) computed as
  ``exp(log(r) * (1/k))``, r^(2/k) = q*q, r^((k+1)/k) = r*q, ``max(q*q - r*q, 0)``;
* the per-port gains of ``model.rs`` (``supply_gain``: r = p_c * (1/P_s);
  ``exhaust_gain``: a vent is choked when p_c >= P_atm / C_r, no division);
* the 3-way valve ``PortGains`` (flow, bounds (36)-(37), inversion ``area_for``) and
  ``valve_flow``, which evaluates only the port that is open;
* the plant derivative (SPEC 2: one reciprocal per chamber length, 1/M as a multiply)
  and classical RK4 with the inputs held;
* the sliding-mode law (30)-(32) with the Fig. 3 allocation (force line
  against the box, Cramer's solution clamped onto segment AB);
* the PD position loop of Sec. VII with the analytic dF_d;
* the sine references.

The scenario has no Coulomb friction, no external load and no wall (all
exactly 0 in pneuctl, so adding them is an exact no-op and the peers leave
them out).

Peers:
    python_api_loop     2. Python loop over pneuctl's public Plant / controllers / Reference
    pure_python_loop    3. the closed loop in pure Python floats + math
    numba kernels       4. the same source, ``numba.njit``-ed (whole loop jitted),
                           plus one-call kernels (one RK4 step, one controller step)
    scipy_ivp_loop      5. scipy ``solve_ivp`` between controller samples (ZOH)
    numpy_batch         6. numpy vectorised over N instances
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

# --------------------------------------------------------------------------
# The scenario


FIG4 = {
    "k": (5e3, 5e5),
    "phi": (10.0, 1000.0),
    "mode": "track",
    "lam": 20.0,
    "x_amp": 0.04,
    "x_freq": 0.5,
    "k_amp": 3000.0,
    "k_freq": 0.5,
    "k_off": 8000.0,
    "dt_control": 1e-3,
    "substeps": 10,
}


def n_ticks(duration: float, dt_control: float = FIG4["dt_control"]) -> int:
    """Controller samples in a run, as ``Setup::check`` rounds them."""
    return int(round(duration / dt_control))


def pneuctl_objects(pc, params=None):
    """(params, SlidingModeController, PositionController, x_ref, k_ref) of the scenario."""
    p = pc.ActuatorParams() if params is None else params
    ctrl = pc.SlidingModeController(p, k=FIG4["k"], phi=FIG4["phi"], mode=FIG4["mode"])
    pos = pc.PositionController(p, lam=FIG4["lam"])
    x_ref = pc.Reference.sine(FIG4["x_amp"], FIG4["x_freq"])
    k_ref = pc.Reference.sine(FIG4["k_amp"], FIG4["k_freq"], offset=FIG4["k_off"])
    return p, ctrl, pos, x_ref, k_ref


def constants(p) -> dict:
    """Raw parameter values of a ``pneuctl.ActuatorParams`` and the constants
    ``Params::fold`` derives from them, computed with the same operations."""
    c = {
        "p_s": p.p_supply,
        "p_atm": p.p_atm,
        "a_a": p.area_a,
        "a_b": p.area_b,
        "a_r": p.area_rod,
        "a_v_max": p.valve_area_max,
        "c_f": p.discharge_coeff,
        "m": p.mass,
        "b": p.damping,
        "l": p.stroke,
        "l_dead": p.dead_length,
        "t": p.temperature,
        "r": p.gas_constant,
        "k": p.kappa,
        "n": p.polytropic_n,
        "k_stop": p.stop_stiffness,
        "c_stop": p.stop_damping,
        "f_coulomb": p.coulomb_friction,
    }
    k = c["k"]
    rt = c["r"] * c["t"]
    c["rt"] = rt
    c["c_r"] = (2.0 / (k + 1.0)) ** (k / (k - 1.0))
    c["choked_coef"] = c["c_f"] * math.sqrt(k / rt * (2.0 / (k + 1.0)) ** ((k + 1.0) / (k - 1.0)))
    c["unchoked_coef"] = c["c_f"] * math.sqrt(2.0 * k / (rt * (k - 1.0)))
    x_mid = 0.5 * c["l"] + c["l_dead"]
    c["x_mid_a"] = x_mid
    c["x_mid_b"] = x_mid
    c["inv_k"] = 1.0 / k
    nrt = c["n"] * rt
    c["nrt_a"] = nrt / c["a_a"]
    c["nrt_b"] = nrt / c["a_b"]
    c["inv_m"] = 1.0 / c["m"]
    c["inv_p_s"] = 1.0 / c["p_s"]
    c["p_choke_exhaust"] = c["p_atm"] / c["c_r"]
    c["half"] = 0.5 * c["l"]
    # Scenario constants.
    c["lam"] = FIG4["lam"]
    c["k1"], c["k2"] = FIG4["k"]
    c["phi1"], c["phi2"] = FIG4["phi"]
    c["x_amp"] = FIG4["x_amp"]
    c["x_w"] = 2.0 * math.pi * FIG4["x_freq"]  # Reference::eval: w = 2.0 * PI * freq
    c["k_amp"] = FIG4["k_amp"]
    c["k_w"] = 2.0 * math.pi * FIG4["k_freq"]
    c["k_off"] = FIG4["k_off"]
    c["dt_control"] = FIG4["dt_control"]
    c["substeps"] = FIG4["substeps"]
    c["dt"] = FIG4["dt_control"] / FIG4["substeps"]  # Plant dt = dt_control / substeps as f64
    # Cross-check against what the bindings expose.
    assert c["c_r"] == p.critical_ratio, (c["c_r"], p.critical_ratio)
    assert c["x_mid_a"] == p.x_mid_a and c["x_mid_b"] == p.x_mid_b
    if c["f_coulomb"] != 0.0:
        raise ValueError("the peers implement the Fig. 4 scenario without Coulomb friction")
    return c


def rest_state(c) -> tuple:
    """``State::rest``."""
    p_a = 0.5 * (c["p_atm"] + c["p_s"])
    p_b = (p_a * c["a_a"] - c["p_atm"] * c["a_r"]) / c["a_b"]
    return (0.0, 0.0, p_a, p_b)


# --------------------------------------------------------------------------
# Scalar kernels: one source, run as pure Python (jit = identity) or njit-ed.


def build(c: dict, jit=None) -> SimpleNamespace:
    """Scalar kernels of the closed loop with the constants of ``c`` baked in
    (closure constants: numba freezes them at compile time, the fastest
    choice for the numba peer). ``jit`` wraps every function (``numba.njit``
    or None for plain Python)."""
    if jit is None:
        def jit(f):
            return f

    P_S = c["p_s"]
    P_ATM = c["p_atm"]
    A_A = c["a_a"]
    A_B = c["a_b"]
    A_R = c["a_r"]
    A_V_MAX = c["a_v_max"]
    M = c["m"]
    B = c["b"]
    N = c["n"]
    RT = c["rt"]
    C_R = c["c_r"]
    CHOKED = c["choked_coef"]
    UNCHOKED = c["unchoked_coef"]
    INV_K = c["inv_k"]
    NRT_A = c["nrt_a"]
    NRT_B = c["nrt_b"]
    INV_M = c["inv_m"]
    INV_P_S = c["inv_p_s"]
    P_CHOKE_EXHAUST = c["p_choke_exhaust"]
    X_MID_A = c["x_mid_a"]
    X_MID_B = c["x_mid_b"]
    HALF = c["half"]
    K_STOP = c["k_stop"]
    C_STOP = c["c_stop"]
    LAM = c["lam"]
    K1 = c["k1"]
    K2 = c["k2"]
    PHI1 = c["phi1"]
    PHI2 = c["phi2"]
    X_AMP = c["x_amp"]
    X_W = c["x_w"]
    K_AMP = c["k_amp"]
    K_W = c["k_w"]
    K_OFF = c["k_off"]
    DT_CONTROL = c["dt_control"]
    SUBSTEPS = c["substeps"]
    DT = c["dt"]

    # model.rs: unchoked_root, the pressure-ratio factor of (4) above C_r
    @jit
    def unchoked_root(r):
        q = math.exp(math.log(r) * INV_K)
        return math.sqrt(max(q * q - r * q, 0.0))

    # model.rs: orifice_forward with area = 1 (the ports), x * 1.0 == x.
    @jit
    def orifice_forward(p_u, p_d):
        r = p_d / p_u
        if r <= C_R:
            return CHOKED * p_u
        return UNCHOKED * p_u * unchoked_root(r)

    @jit
    def mass_flow(p_up, p_down):
        if p_up >= p_down:
            return orifice_forward(p_up, p_down)
        return -orifice_forward(p_down, p_up)

    # model.rs: supply_gain, exhaust_gain (NaN p_c never occurs here: 0.0 * p_c == 0.0)
    @jit
    def supply_gain(p_c):
        if p_c < P_S:
            r = p_c * INV_P_S
            if r <= C_R:
                return CHOKED * P_S
            return UNCHOKED * P_S * unchoked_root(r)
        if p_c > P_S:
            return -orifice_forward(p_c, P_S)
        return 0.0

    @jit
    def exhaust_gain(p_c):
        if p_c > P_ATM:
            if p_c >= P_CHOKE_EXHAUST:
                return -(CHOKED * p_c)
            return -(UNCHOKED * p_c * unchoked_root(P_ATM / p_c))
        if p_c < P_ATM:
            return orifice_forward(P_ATM, p_c)
        return 0.0

    # PortGains::at(p_c) = (g_s, g_e)
    @jit
    def gains(p_c):
        return supply_gain(p_c), exhaust_gain(p_c)

    @jit
    def clamp(x, lo, hi):  # f64::clamp for lo <= hi
        if x < lo:
            return lo
        if x > hi:
            return hi
        return x

    @jit
    def area_for(mdot, g_s, g_e):
        supply_ok = mdot * g_s > 0.0
        exhaust_ok = mdot * g_e > 0.0
        if supply_ok and exhaust_ok and abs(g_e) > abs(g_s):
            a = -mdot / g_e
        elif supply_ok:
            a = mdot / g_s
        elif exhaust_ok:
            a = -mdot / g_e
        else:
            a = 0.0
        return clamp(a, -A_V_MAX, A_V_MAX)

    @jit
    def stop_force(x, v):
        if x > HALF:
            return max(K_STOP * (x - HALF) + C_STOP * v, 0.0)
        if x < -HALF:
            return min(K_STOP * (x + HALF) + C_STOP * v, 0.0)
        return 0.0

    # model.rs: valve_flow, only the port that is open
    @jit
    def valve_flow(a_v, p_c):
        if a_v > 0.0:
            return a_v * supply_gain(p_c)
        if a_v < 0.0:
            return -a_v * exhaust_gain(p_c)
        return 0.0

    # plant.rs: rates / derivative (no Coulomb, no f_ext, no wall in this scenario)
    @jit
    def derivative(x, v, p_a, p_b, area_a, area_b):
        mdot_a = valve_flow(area_a, p_a)
        mdot_b = valve_flow(area_b, p_b)
        l_a = X_MID_A + x
        l_b = X_MID_B - x
        ia = 1.0 / l_a
        ib = 1.0 / l_b
        nv = N * v
        dp_a = (NRT_A * mdot_a - nv * p_a) * ia
        dp_b = (NRT_B * mdot_b + nv * p_b) * ib
        f = p_a * A_A - p_b * A_B - P_ATM * A_R
        resist = B * v + stop_force(x, v)
        dv = (f - resist) * INV_M
        return v, dv, dp_a, dp_b

    # plant.rs: rk4_step (state part)
    @jit
    def rk4_step(x, v, p_a, p_b, area_a, area_b):
        h = 0.5 * DT
        k1x, k1v, k1a, k1b = derivative(x, v, p_a, p_b, area_a, area_b)
        k2x, k2v, k2a, k2b = derivative(x + k1x * h, v + k1v * h, p_a + k1a * h, p_b + k1b * h, area_a, area_b)
        k3x, k3v, k3a, k3b = derivative(x + k2x * h, v + k2v * h, p_a + k2a * h, p_b + k2b * h, area_a, area_b)
        k4x, k4v, k4a, k4b = derivative(x + k3x * DT, v + k3v * DT, p_a + k3a * DT, p_b + k3b * DT,
                                        area_a, area_b)
        w = DT / 6.0
        return (x + (k1x + (k2x + k3x) * 2.0 + k4x) * w,
                v + (k1v + (k2v + k3v) * 2.0 + k4v) * w,
                p_a + (k1a + (k2a + k3a) * 2.0 + k4a) * w,
                p_b + (k1b + (k2b + k3b) * 2.0 + k4b) * w)

    @jit
    def sat(s, phi):
        if phi > 0.0:
            return clamp(s / phi, -1.0, 1.0)
        if s > 0.0:
            return 1.0
        if s < 0.0:
            return -1.0
        return 0.0

    # control.rs: SlidingModeController::step_unchecked, mode "track"
    # (diagnostics and the feasible band do not change the command; left out)
    @jit
    def smc(x, v, p_a, p_b, f_d, df_d, k_d, dk_d):
        l_a = X_MID_A + x
        l_b = X_MID_B - x
        f = p_a * A_A - p_b * A_B - P_ATM * A_R
        k = N * (p_a * A_A / l_a + p_b * A_B / l_b)
        s1 = f - f_d
        s2 = k - k_d
        # control_matrices: one reciprocal per chamber length
        ia = 1.0 / l_a
        ib = 1.0 / l_b
        ka = p_a * A_A * ia
        kb = p_b * A_B * ib
        t1 = N * (-ka * v - kb * v)
        t2 = N * (N + 1.0) * (-ka * v * ia + kb * v * ib)
        nrt = N * RT
        b11 = nrt * ia
        b12 = -nrt * ib
        b21 = N * nrt * ia * ia
        b22 = N * nrt * ib * ib
        c1 = df_d - t1 - K1 * sat(s1, PHI1)
        c2 = dk_d - t2 - K2 * sat(s2, PHI2)
        gs_a, ge_a = gains(p_a)
        gs_b, ge_b = gains(p_b)
        ma_lo = A_V_MAX * min(min(gs_a, ge_a), 0.0)
        ma_hi = A_V_MAX * max(max(gs_a, ge_a), 0.0)
        mb_lo = A_V_MAX * min(min(gs_b, ge_b), 0.0)
        mb_hi = A_V_MAX * max(max(gs_b, ge_b), 0.0)
        h_max = b11 * ma_hi + b12 * mb_lo
        h_min = b11 * ma_lo + b12 * mb_hi
        if c1 > h_max:
            mdot_a = ma_hi
            mdot_b = mb_lo
        elif c1 < h_min:
            mdot_a = ma_lo
            mdot_b = mb_hi
        else:
            lo = max(ma_lo, (c1 - b12 * mb_lo) / b11)
            hi = min(ma_hi, (c1 - b12 * mb_hi) / b11)
            ma_exact = (c1 * b22 - b12 * c2) / (b11 * b22 - b12 * b21)
            mdot_a = min(max(ma_exact, lo), hi)  # ma_exact.max(lo).min(hi): lo may exceed hi by 1 ulp
            mdot_b = clamp((c1 - b11 * mdot_a) / b12, mb_lo, mb_hi)
        return area_for(mdot_a, gs_a, ge_a), area_for(mdot_b, gs_b, ge_b)

    # control.rs: PositionController::step
    @jit
    def position(x, v, p_a, p_b, r0, r1, r2, r3):
        e = x - r0
        de = v - r1
        f_d = M * (r2 - 2.0 * LAM * de - LAM * LAM * e) + B * v
        a = (p_a * A_A - p_b * A_B - P_ATM * A_R - B * v) / M
        df_d = M * (r3 - 2.0 * LAM * (a - r2) - LAM * LAM * de) + B * a
        return f_d, df_d

    # reference.rs: Reference::Sine::eval (phase 0)
    @jit
    def sine(amp, w, offset, t):
        arg = w * t + 0.0
        s = math.sin(arg)
        co = math.cos(arg)
        return offset + amp * s, amp * w * co, -amp * w * w * s, -amp * w * w * w * co

    # sim.rs: simulate, the closed loop (no trace recorded)
    @jit
    def closed_loop(ticks, x, v, p_a, p_b):
        for i in range(ticks):
            t = i * DT_CONTROL
            r0, r1, r2, r3 = sine(X_AMP, X_W, 0.0, t)
            f_d, df_d = position(x, v, p_a, p_b, r0, r1, r2, r3)
            k_d, dk_d, _, _ = sine(K_AMP, K_W, K_OFF, t)
            area_a, area_b = smc(x, v, p_a, p_b, f_d, df_d, k_d, dk_d)
            for _ in range(SUBSTEPS):
                x, v, p_a, p_b = rk4_step(x, v, p_a, p_b, area_a, area_b)
        return x, v, p_a, p_b

    # One-call kernels for the per-call latency peers, called as pneuctl's are.
    @jit
    def plant_step(x, v, p_a, p_b, area_a, area_b):
        return rk4_step(x, v, p_a, p_b, area_a, area_b)

    @jit
    def smc_step(state, f_d, df_d, k_d, dk_d):
        return smc(state[0], state[1], state[2], state[3], f_d, df_d, k_d, dk_d)

    @jit
    def smc_step_flat(x, v, p_a, p_b, f_d, df_d, k_d, dk_d):
        return smc(x, v, p_a, p_b, f_d, df_d, k_d, dk_d)

    return SimpleNamespace(
        orifice_forward=orifice_forward, mass_flow=mass_flow, gains=gains, derivative=derivative,
        rk4_step=rk4_step, smc=smc, position=position, sine=sine, closed_loop=closed_loop,
        plant_step=plant_step, smc_step=smc_step, smc_step_flat=smc_step_flat,
    )


# --------------------------------------------------------------------------
# 2. Python loop over pneuctl's public API


def python_api_loop(pc, p, ctrl, pos, x_ref, k_ref, duration, state=None):
    """The loop of ``sim.rs::simulate`` written in Python around pneuctl's
    ``Plant.step``, ``PositionController.step``, ``SlidingModeController.step``
    and ``Reference.__call__``. Returns the final state."""
    dt_c = FIG4["dt_control"]
    sub = FIG4["substeps"]
    plant = pc.Plant(p, dt=dt_c / sub, state=state)
    ticks = n_ticks(duration)
    s = plant.state
    step, pstep, cstep = plant.step, pos.step, ctrl.step
    for i in range(ticks):
        t = i * dt_c
        r0, r1, r2, r3 = x_ref(t)
        f_d, df_d = pstep(s, r0, r1, r2, r3)
        kr = k_ref(t)
        a, b = cstep(s, f_d, df_d, kr[0], kr[1])
        s = step(a, b, 0.0, sub)
    return s


# --------------------------------------------------------------------------
# 3. / 4. pure Python and numba: `build(c).closed_loop` / `build(c, njit).closed_loop`


def pure_python_loop(kernels, c, duration, state=None):
    s = rest_state(c) if state is None else state
    return kernels.closed_loop(n_ticks(duration), *s)


def numba_kernels(c):
    """The same kernels njit-ed (numba default: no fastmath, so no FMA
    contraction and the same rounding as the Rust core; nogil so that the
    machine-ceiling check of run.py can run two loops in two threads)."""
    import numba

    return build(c, numba.njit(cache=False, nogil=True))


# --------------------------------------------------------------------------
# 5. scipy solve_ivp between controller samples


def scipy_ivp_loop(kernels, c, duration, state=None, method="RK45", rtol=1e-10, atol=None):
    """Controller at 1 kHz (same position loop, references and sliding-mode
    law as pneuctl, pure-Python kernels), its valve command held while
    ``scipy.integrate.solve_ivp`` integrates the plant over each sample
    period with an adaptive method. Returns (final state, RHS evaluations)."""
    from scipy.integrate import solve_ivp

    if atol is None:
        atol = np.array([1e-12, 1e-10, 1e-4, 1e-4])  # m, m/s, Pa, Pa
    deriv = kernels.derivative
    dt_c = c["dt_control"]
    x, v, p_a, p_b = rest_state(c) if state is None else state
    nfev = 0
    for i in range(n_ticks(duration)):
        t = i * dt_c
        r0, r1, r2, r3 = kernels.sine(c["x_amp"], c["x_w"], 0.0, t)
        f_d, df_d = kernels.position(x, v, p_a, p_b, r0, r1, r2, r3)
        k_d, dk_d, _, _ = kernels.sine(c["k_amp"], c["k_w"], c["k_off"], t)
        aa, ab = kernels.smc(x, v, p_a, p_b, f_d, df_d, k_d, dk_d)

        def rhs(_t, y, aa=aa, ab=ab):
            return deriv(y[0], y[1], y[2], y[3], aa, ab)

        sol = solve_ivp(rhs, (t, t + dt_c), [x, v, p_a, p_b], method=method, rtol=rtol, atol=atol)
        if not sol.success:
            raise RuntimeError(f"solve_ivp failed at t = {t}: {sol.message}")
        nfev += sol.nfev
        x, v, p_a, p_b = (float(y) for y in sol.y[:, -1])
    return (x, v, p_a, p_b), nfev


# --------------------------------------------------------------------------
# 6. numpy, vectorised over N instances


class NumpyBatch:
    """The closed loop over N instances at once, numpy arrays of shape (N,),
    the same operations as the scalar kernels elementwise (branches as
    ``np.where`` over both sides)."""

    def __init__(self, c: dict):
        self.c = c

    def _root(self, r):
        q = np.exp(np.log(r) * self.c["inv_k"])
        return np.sqrt(np.maximum(q * q - r * q, 0.0))

    def _supply_gain(self, p_c):
        c = self.c
        with np.errstate(divide="ignore", invalid="ignore"):
            r_in = p_c * c["inv_p_s"]
            g_in = np.where(r_in <= c["c_r"], c["choked_coef"] * c["p_s"],
                            c["unchoked_coef"] * c["p_s"] * self._root(r_in))
            r_out = c["p_s"] / p_c
            g_out = -np.where(r_out <= c["c_r"], c["choked_coef"] * p_c,
                              c["unchoked_coef"] * p_c * self._root(r_out))
        return np.where(p_c < c["p_s"], g_in, np.where(p_c > c["p_s"], g_out, 0.0))

    def _exhaust_gain(self, p_c):
        c = self.c
        with np.errstate(divide="ignore", invalid="ignore"):
            g_out = -np.where(p_c >= c["p_choke_exhaust"], c["choked_coef"] * p_c,
                              c["unchoked_coef"] * p_c * self._root(c["p_atm"] / p_c))
            r_in = p_c / c["p_atm"]
            g_in = np.where(r_in <= c["c_r"], c["choked_coef"] * c["p_atm"],
                            c["unchoked_coef"] * c["p_atm"] * self._root(r_in))
        return np.where(p_c > c["p_atm"], g_out, np.where(p_c < c["p_atm"], g_in, 0.0))

    def _gains(self, p_c):
        return self._supply_gain(p_c), self._exhaust_gain(p_c)

    @staticmethod
    def _flow(a_v, g_s, g_e):
        return np.where(a_v > 0.0, a_v * g_s, np.where(a_v < 0.0, -a_v * g_e, 0.0))

    def _derivative(self, x, v, p_a, p_b, area_a, area_b):
        c = self.c
        gs_a, ge_a = self._gains(p_a)
        gs_b, ge_b = self._gains(p_b)
        mdot_a = self._flow(area_a, gs_a, ge_a)
        mdot_b = self._flow(area_b, gs_b, ge_b)
        l_a = c["x_mid_a"] + x
        l_b = c["x_mid_b"] - x
        ia = 1.0 / l_a
        ib = 1.0 / l_b
        nv = c["n"] * v
        dp_a = (c["nrt_a"] * mdot_a - nv * p_a) * ia
        dp_b = (c["nrt_b"] * mdot_b + nv * p_b) * ib
        f = p_a * c["a_a"] - p_b * c["a_b"] - c["p_atm"] * c["a_r"]
        h = c["half"]
        stop = np.where(x > h, np.maximum(c["k_stop"] * (x - h) + c["c_stop"] * v, 0.0),
                        np.where(x < -h, np.minimum(c["k_stop"] * (x + h) + c["c_stop"] * v, 0.0), 0.0))
        resist = c["b"] * v + stop
        dv = (f - resist) * c["inv_m"]
        return v, dv, dp_a, dp_b

    def _rk4(self, y, area_a, area_b):
        dt = self.c["dt"]
        h = 0.5 * dt
        d = self._derivative
        k1 = d(*y, area_a, area_b)
        k2 = d(*(yi + ki * h for yi, ki in zip(y, k1)), area_a, area_b)
        k3 = d(*(yi + ki * h for yi, ki in zip(y, k2)), area_a, area_b)
        k4 = d(*(yi + ki * dt for yi, ki in zip(y, k3)), area_a, area_b)
        w = dt / 6.0
        return tuple(yi + (a + (b + cc) * 2.0 + e) * w for yi, a, b, cc, e in zip(y, k1, k2, k3, k4))

    def _area_for(self, mdot, g_s, g_e):
        supply_ok = mdot * g_s > 0.0
        exhaust_ok = mdot * g_e > 0.0
        use_e = (supply_ok & exhaust_ok & (np.abs(g_e) > np.abs(g_s))) | (~supply_ok & exhaust_ok)
        with np.errstate(divide="ignore", invalid="ignore"):
            a = np.where(use_e, -mdot / g_e, np.where(supply_ok, mdot / g_s, 0.0))
        amax = self.c["a_v_max"]
        return np.minimum(np.maximum(a, -amax), amax)

    def _smc(self, x, v, p_a, p_b, f_d, df_d, k_d, dk_d):
        c = self.c
        n, a_a, a_b = c["n"], c["a_a"], c["a_b"]
        l_a = c["x_mid_a"] + x
        l_b = c["x_mid_b"] - x
        f = p_a * a_a - p_b * a_b - c["p_atm"] * c["a_r"]
        k = n * (p_a * a_a / l_a + p_b * a_b / l_b)
        s1 = f - f_d
        s2 = k - k_d
        ia = 1.0 / l_a
        ib = 1.0 / l_b
        ka = p_a * a_a * ia
        kb = p_b * a_b * ib
        t1 = n * (-ka * v - kb * v)
        t2 = n * (n + 1.0) * (-ka * v * ia + kb * v * ib)
        nrt = n * c["rt"]
        b11 = nrt * ia
        b12 = -nrt * ib
        b21 = n * nrt * ia * ia
        b22 = n * nrt * ib * ib
        c1 = df_d - t1 - c["k1"] * np.minimum(np.maximum(s1 / c["phi1"], -1.0), 1.0)
        c2 = dk_d - t2 - c["k2"] * np.minimum(np.maximum(s2 / c["phi2"], -1.0), 1.0)
        gs_a, ge_a = self._gains(p_a)
        gs_b, ge_b = self._gains(p_b)
        amax = c["a_v_max"]
        ma_lo = amax * np.minimum(np.minimum(gs_a, ge_a), 0.0)
        ma_hi = amax * np.maximum(np.maximum(gs_a, ge_a), 0.0)
        mb_lo = amax * np.minimum(np.minimum(gs_b, ge_b), 0.0)
        mb_hi = amax * np.maximum(np.maximum(gs_b, ge_b), 0.0)
        h_max = b11 * ma_hi + b12 * mb_lo
        h_min = b11 * ma_lo + b12 * mb_hi
        lo = np.maximum(ma_lo, (c1 - b12 * mb_lo) / b11)
        hi = np.minimum(ma_hi, (c1 - b12 * mb_hi) / b11)
        ma_exact = (c1 * b22 - b12 * c2) / (b11 * b22 - b12 * b21)
        ma_in = np.minimum(np.maximum(ma_exact, lo), hi)
        mb_in = np.minimum(np.maximum((c1 - b11 * ma_in) / b12, mb_lo), mb_hi)
        above = c1 > h_max
        below = c1 < h_min
        mdot_a = np.where(above, ma_hi, np.where(below, ma_lo, ma_in))
        mdot_b = np.where(above, mb_lo, np.where(below, mb_hi, mb_in))
        return self._area_for(mdot_a, gs_a, ge_a), self._area_for(mdot_b, gs_b, ge_b)

    def run(self, states: np.ndarray, duration: float) -> np.ndarray:
        """Final states (N, 4) of N closed loops started at ``states`` (N, 4)."""
        c = self.c
        lam, m, b = c["lam"], c["m"], c["b"]
        y = tuple(np.array(states[:, j], dtype=np.float64) for j in range(4))
        dt_c = c["dt_control"]
        ref = build(c)  # scalar references: the same for every instance
        for i in range(n_ticks(duration)):
            t = i * dt_c
            x, v, p_a, p_b = y
            r0, r1, r2, r3 = ref.sine(c["x_amp"], c["x_w"], 0.0, t)
            e = x - r0
            de = v - r1
            f_d = m * (r2 - 2.0 * lam * de - lam * lam * e) + b * v
            acc = (p_a * c["a_a"] - p_b * c["a_b"] - c["p_atm"] * c["a_r"] - b * v) / m
            df_d = m * (r3 - 2.0 * lam * (acc - r2) - lam * lam * de) + b * acc
            k_d, dk_d, _, _ = ref.sine(c["k_amp"], c["k_w"], c["k_off"], t)
            area_a, area_b = self._smc(x, v, p_a, p_b, f_d, df_d, k_d, dk_d)
            for _ in range(c["substeps"]):
                y = self._rk4(y, area_a, area_b)
        return np.stack(y, axis=1)


def batch_states(c: dict, n: int, span: float = 0.03) -> np.ndarray:
    """(n, 4) initial states: at rest, x evenly spaced in [-span, span] m."""
    s = np.tile(np.array(rest_state(c), dtype=np.float64), (n, 1))
    s[:, 0] = np.linspace(-span, span, n) if n > 1 else 0.0
    return s
