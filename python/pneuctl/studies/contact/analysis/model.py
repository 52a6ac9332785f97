"""The contact-loop model: the operating point on the wall, the
linearised actuator, valves, sensors and contact laws, and the predictions
built on them (stability against K_env and k_f, the wall mode's damping,
the disturbance ripple, the noise floor). The derivation is in the
documentation's "Contact analysis" page (docs/contact-analysis.md)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ...._core import ActuatorParams, InfeasibleError, InputError
from ...bench import ContactSetup
from .linear import (
    Array,
    ContinuousPlant,
    DiscreteController,
    assemble,
    closed_loop,
    dominant_mode,
    lyapunov_doubling,
    peak_to_peak,
    sinusoid_response,
)

ControllerKind = Literal["track", "min", "max", "4-way"]


LawKind = Literal["contact", "impedance", "pi"]


#: Columns of :func:`inner_law_jacobian`: measured x (m), v̂ (m/s), P_a, P_b
#: (Pa), the demands F_d (N) and Ḟ_d (N/s), and the flow read through the
#: fully open valve of the min/max modes (kg/s).
INNER_COLUMNS = ("x", "v_hat", "p_a", "p_b", "f_d", "df_d", "mdot_open")


#: Columns of :func:`outer_law_jacobian`: measured x (m), v̂ (m/s), P_a, P_b
#: (Pa), the load cell F_meas (N) and the PI integral I_{k-1} (N s).
OUTER_COLUMNS = ("x", "v_hat", "p_a", "p_b", "f_meas", "integral")


@dataclass(frozen=True)
class LoopConfig:
    """One contact loop: inner controller, outer law, sampling, sensors.

    Attributes:
        controller: "track" (sliding mode tracking K_d), "min" / "max"
            (force control at minimum / maximum stiffness, Fig. 3 points A /
            B), or "4-way" (the baseline's single-DOF force loop).
        k_d: track: stiffness demand K_d, N/m; 4-way: the air-spring
            stiffness the uncontrolled pressures are assumed to rest at, N/m;
            ignored by min / max.
        law: outer law, "contact" (F_d = F_c - w B_d v̂), "impedance" or "pi".
        damping: B_d, N s/m (contact and PI laws: the damping on v̂;
            impedance: its damping). Study value F_c/v_a - B = 986.9.
        damping_kept: contact / PI: keep w = 1 in contact (False: released, w = 0).
        imp_stiffness: impedance K_d, N/m.
        force_gain: impedance k_f, dimensionless.
        k_p: PI proportional gain on F_c - F_meas, dimensionless.
        k_i: PI integral gain, 1/s.
        dt_control: controller period T, s.
        delay: one sample of computation delay.
        valve_tau: valve spool time constant τ, s (None: ideal valves).
        velocity_cutoff: velocity low-pass cutoff f_c, Hz.
        smc_k: sliding-mode gains κ = (k1 N/s, k2 N/(m s)); the 4-way uses k1.
        smc_phi: boundary layers Φ = (φ1 N, φ2 N/m); the 4-way uses φ1.
        f_c: contact force demand F_c, N.
        x_wall: wall position, m (None: the study's placement, ``ContactSetup.wall``).
        params: the actuator (plant and controller model alike).
    """

    controller: ControllerKind = "track"
    k_d: float = 6000.0
    law: LawKind = "contact"
    damping: float = 986.9
    damping_kept: bool = False
    imp_stiffness: float = 5000.0
    force_gain: float = 0.0
    k_p: float = 0.0
    k_i: float = 0.0
    dt_control: float = 1e-3
    delay: bool = True
    valve_tau: float | None = 1.6e-3
    velocity_cutoff: float = 200.0
    smc_k: tuple[float, float] = (5.0e3, 5.0e5)
    smc_phi: tuple[float, float] = (10.0, 1000.0)
    f_c: float = 50.0
    x_wall: float | None = None
    params: ActuatorParams = field(default_factory=ActuatorParams)

    def __post_init__(self) -> None:
        if self.controller not in ("track", "min", "max", "4-way"):
            raise InputError(f"controller = {self.controller!r}: one of 'track', 'min', 'max', '4-way'")
        if self.law not in ("contact", "impedance", "pi"):
            raise InputError(f"law = {self.law!r}: one of 'contact', 'impedance', 'pi'")
        for name in ("dt_control", "velocity_cutoff"):
            if not (getattr(self, name) > 0.0 and math.isfinite(getattr(self, name))):
                raise InputError(f"{name} = {getattr(self, name)}: must be finite and > 0")
        for name in ("k_d", "damping", "imp_stiffness", "force_gain", "k_p", "k_i"):
            if not (getattr(self, name) >= 0.0 and math.isfinite(getattr(self, name))):
                raise InputError(f"{name} = {getattr(self, name)}: must be finite and >= 0")
        if self.valve_tau is not None and not self.valve_tau > 0.0:
            raise InputError(f"valve_tau = {self.valve_tau}: must be > 0 s, or None")
        if min(self.smc_phi) <= 0.0 or min(self.smc_k) < 0.0:
            raise InputError("smc_phi must be > 0 (the model is the law inside its boundary layer) and smc_k >= 0")

    def replace(self, **changes: Any) -> LoopConfig:
        """A copy with some fields changed."""
        return replace(self, **changes)


def study_config(name: str, dt_control: float = 1e-3, **changes: Any) -> LoopConfig:
    """The :class:`LoopConfig` of one of the study's controllers
    (:data:`pneuctl.studies.bench.CONTROLLERS`, plus "proposed_four_way" and
    "proposed_four_way_damping_kept": the contact law on the baseline's
    4-way valve, and "proposed_pi_<k_p>_<k_i>": the proposed law with a PI
    on the load cell in contact) with the study's defaults (``ContactSetup()``), at
    controller period ``dt_control`` s; ``changes`` override fields."""
    cs = ContactSetup()
    p = ActuatorParams()
    sens = cs.sensors
    base: dict[str, Any] = {"dt_control": dt_control, "delay": bool(sens["delay"]),
                            "valve_tau": cs.valve_time_constant, "velocity_cutoff": float(sens["velocity_cutoff"]),
                            "f_c": cs.f_c, "params": p}
    b_d = cs.f_c / cs.v_approach - p.damping
    four_way_k = 9.5e3
    if name in ("proposed", "proposed_damping_kept"):
        base |= {"controller": "track", "k_d": cs.k_d, "law": "contact", "damping": b_d,
                 "damping_kept": name == "proposed_damping_kept"}
    elif name in ("proposed_four_way", "proposed_four_way_damping_kept"):
        base |= {"controller": "4-way", "k_d": four_way_k, "law": "contact", "damping": b_d,
                 "damping_kept": name.endswith("kept")}
    elif name.startswith("proposed_pi_"):
        k_p, k_i = (float(v) for v in name.removeprefix("proposed_pi_").split("_"))
        base |= {"controller": "track", "k_d": cs.k_d, "law": "pi", "damping": b_d, "k_p": k_p, "k_i": k_i}
    elif name in ("impedance", "impedance_force_feedback"):
        base |= {"controller": "4-way", "k_d": four_way_k, "law": "impedance",
                 "damping": cs.approach_damping(p),
                 "imp_stiffness": cs.imp_stiffness,
                 "force_gain": 1.0 if name == "impedance_force_feedback" else 0.0}
    else:
        raise InputError(f"unknown controller {name!r}")
    return LoopConfig(**(base | changes))


@dataclass(frozen=True)
class Equilibrium:
    """The operating point of a loop on a wall.

    Attributes:
        mode: the allocation actually linearised ("track" becomes "min" or
            "max" when K_d lies outside the feasible band there).
        x: piston position, m.
        x_wall: wall position, m.
        f: actuator force = wall force, N.
        p_a: chamber a pressure, Pa absolute.
        p_b: chamber b pressure, Pa absolute.
        k_a: chamber a air spring n P_a A_a/l_a, N/m.
        k_b: chamber b air spring n P_b A_b/l_b, N/m.
        k: K = k_a + k_b, Eq. (18), N/m (what the controller's T̂ assumes).
        k_passive: the air spring the piston feels: k, or k_a (min: b
            pinned), or k_b (max: a pinned), N/m.
        dk_dx: ∂K/∂x at fixed pressures, N/m².
        l_a: chamber a length, m.
        l_b: chamber b length, m.
    """

    mode: ControllerKind
    x: float
    x_wall: float
    f: float
    p_a: float
    p_b: float
    k_a: float
    k_b: float
    k: float
    k_passive: float
    dk_dx: float
    l_a: float
    l_b: float


def _wall_x(cfg: LoopConfig, k_env: float) -> float:
    if cfg.x_wall is not None:
        return cfg.x_wall
    return ContactSetup(f_c=cfg.f_c).wall(k_env)[0]


def equilibrium(cfg: LoopConfig, k_env: float) -> Equilibrium:
    """The contact operating point of ``cfg`` on a wall of stiffness
    ``k_env`` (N/m); see section 1 of docs/contact-analysis.md.

    Raises:
        InfeasibleError: the force is out of reach of the pressures.
    """
    if not (k_env > 0.0 and math.isfinite(k_env)):
        raise InputError(f"k_env = {k_env}: must be finite and > 0 N/m")
    p = cfg.params
    n = p.polytropic_n
    x_w = _wall_x(cfg, k_env)
    if cfg.law == "impedance":
        f = cfg.f_c * (1.0 + cfg.force_gain) / (1.0 + cfg.force_gain + cfg.imp_stiffness / k_env)
    else:
        f = cfg.f_c
    x = x_w + f / k_env
    l_a, l_b = p.x_mid_a + x, p.x_mid_b - x
    fp = f + p.p_atm * p.area_rod
    y_lo = max(p.p_atm * p.area_b, p.p_atm * p.area_a - fp)
    y_hi = min(p.p_supply * p.area_b, p.p_supply * p.area_a - fp)
    if y_lo > y_hi:
        raise InfeasibleError(f"force {f} N is out of reach of pressures in [p_atm, p_supply]")
    mode: ControllerKind = cfg.controller
    if mode in ("track", "4-way"):
        y = (cfg.k_d / n - fp / l_a) / (1.0 / l_a + 1.0 / l_b)
        if y < y_lo:
            if mode == "4-way":
                raise InfeasibleError(f"4-way: stiffness {cfg.k_d} N/m is below the band at F = {f} N")
            mode, y = "min", y_lo
        elif y > y_hi:
            if mode == "4-way":
                raise InfeasibleError(f"4-way: stiffness {cfg.k_d} N/m is above the band at F = {f} N")
            mode, y = "max", y_hi
    else:
        y = y_lo if mode == "min" else y_hi
    p_b = y / p.area_b
    p_a = (fp + y) / p.area_a
    # The pinned chamber sits exactly at its reservoir (y_lo, y_hi round).
    if mode == "min" and y_lo == p.p_atm * p.area_b:
        p_b = p.p_atm
    elif mode == "max" and y_hi == p.p_supply * p.area_a - fp:
        p_a = p.p_supply
    k_a = n * p_a * p.area_a / l_a
    k_b = n * p_b * p.area_b / l_b
    k_pass = {"min": k_a, "max": k_b}.get(mode, k_a + k_b)
    dk_dx = n * (-p_a * p.area_a / l_a**2 + p_b * p.area_b / l_b**2)
    return Equilibrium(mode, x, x_w, f, p_a, p_b, k_a, k_b, k_a + k_b, k_pass, dk_dx, l_a, l_b)


# Measurement vector y of the contact plants (all kinds): x, v (true: read
# through the open valve's flow in the pinned modes), F (from the measured
# pressures), K (18) with its x-dependence, F_meas (load cell).
_Y = {"x": 0, "v": 1, "f": 2, "k": 3, "fm": 4}


_NY = 5


def _inner_rows(cfg: LoopConfig, eq: Equilibrium) -> tuple[Array, tuple[str, ...]]:
    """The linearised inner law over (x, v̂, F, K, F_d, Ḟ_d, ṁ_open): rows
    of its outputs (section 4 of docs/contact-analysis.md)."""
    p = cfg.params
    n, rt = p.polytropic_n, p.gas_constant * p.temperature
    lam1 = cfg.smc_k[0] / cfg.smc_phi[0]
    lam2 = cfg.smc_k[1] / cfg.smc_phi[1]
    b11, b12 = n * rt / eq.l_a, -n * rt / eq.l_b
    b21, b22 = n * n * rt / eq.l_a**2, n * n * rt / eq.l_b**2
    #        x    v̂       F      K      F_d    Ḟ_d  ṁ_open
    c1 = np.array([0.0, eq.k, -lam1, 0.0, lam1, 1.0, 0.0])
    if eq.mode == "4-way":
        return c1[None, :], ("force_rate",)
    if eq.mode == "track":
        c2 = np.array([0.0, -(n + 1.0) * eq.dk_dx, 0.0, -lam2, 0.0, 0.0, 0.0])
        binv = np.linalg.inv(np.array([[b11, b12], [b21, b22]]))
        return binv @ np.vstack([c1, c2]), ("mdot_a", "mdot_b")
    open_flow = np.zeros(7)
    open_flow[6] = 1.0
    if eq.mode == "min":
        return np.vstack([(c1 - b12 * open_flow) / b11, open_flow]), ("mdot_a", "mdot_b")
    return np.vstack([open_flow, (c1 - b11 * open_flow) / b12]), ("mdot_a", "mdot_b")


def _outer_rows(cfg: LoopConfig) -> Array:
    """The linearised outer law over (x, v̂, F, F_meas, I_{k-1}): rows (F_d, Ḟ_d)
    (section 5 of docs/contact-analysis.md)."""
    p = cfg.params
    t = cfg.dt_control
    w = 1.0 if cfg.damping_kept else 0.0
    if cfg.law == "contact":
        return np.array([[0.0, -w * cfg.damping, 0.0, 0.0, 0.0], [0.0] * 5])
    if cfg.law == "impedance":
        kd, bd, kf = cfg.imp_stiffness, cfg.damping, cfg.force_gain
        return np.array([[-kd, -bd, 0.0, -kf, 0.0],
                         [0.0, -kd + bd * p.damping / p.mass, -bd / p.mass, bd / p.mass, 0.0]])
    # PI: I_k = I_{k-1} - T F_meas (deviation of e = F_c - F_meas is -F_meas); Ḟ_d = Ḟ_c.
    return np.array([[0.0, -w * cfg.damping, 0.0, -cfg.k_p - cfg.k_i * t, cfg.k_i],
                     [0.0] * 5])


def _pressure_chain(cfg: LoopConfig, eq: Equilibrium) -> Array:
    """d(x, v̂, F, K)/d(x, v̂, P_a, P_b): the measured force (1) and stiffness (18)."""
    p = cfg.params
    n = p.polytropic_n
    return np.array([[1.0, 0.0, 0.0, 0.0],
                     [0.0, 1.0, 0.0, 0.0],
                     [0.0, 0.0, p.area_a, -p.area_b],
                     [eq.dk_dx, 0.0, n * p.area_a / eq.l_a, n * p.area_b / eq.l_b]])


def inner_law_jacobian(cfg: LoopConfig, k_env: float) -> tuple[Array, tuple[str, ...]]:
    """The linearised inner law at the contact operating point, in the
    compiled controllers' own arguments: rows are the outputs (allocated
    ``ṁ_a, ṁ_b`` kg/s of the sliding-mode controller, or the 4-way's force
    rate ``w = b11 ṁ_a + b12 ṁ_b`` N/s), columns :data:`INNER_COLUMNS`
    (measured x, v̂, P_a, P_b, F_d, Ḟ_d, flow of the open valve). For checking
    against ``SlidingModeController.step`` / ``FourWayForceController.step``.

    Returns:
        (matrix, output names)
    """
    eq = equilibrium(cfg, k_env)
    rows, names = _inner_rows(cfg, eq)
    chain = _pressure_chain(cfg, eq)
    out = np.hstack([rows[:, :4] @ chain, rows[:, 4:]])
    return out, names


def outer_law_jacobian(cfg: LoopConfig, k_env: float) -> Array:
    """The linearised outer law at the operating point: rows (F_d N, Ḟ_d
    N/s), columns :data:`OUTER_COLUMNS` (measured x, v̂, P_a, P_b, F_meas,
    integral). For checking against ``ImpedanceLaw.demand``."""
    eq = equilibrium(cfg, k_env)
    rows = _outer_rows(cfg)
    chain = _pressure_chain(cfg, eq)[:3]  # (x, v̂, F) from (x, v̂, P_a, P_b)
    return np.hstack([rows[:, :3] @ chain, rows[:, 3:]])


def _plant(cfg: LoopConfig, eq: Equilibrium, k_env: float, zeta_env: float) -> ContinuousPlant:
    """The linearised plant of section 2; disturbance d = [x_w, ẋ_w]."""
    p = cfg.params
    n, rt = p.polytropic_n, p.gas_constant * p.temperature
    m = p.mass
    b_env = 2.0 * zeta_env * math.sqrt(k_env * m)
    lag = cfg.valve_tau is not None
    # Pressure-like states and how each enters F, with its flow gain and v-coefficient.
    if eq.mode == "4-way":
        chambers = [("f", 1.0, 1.0, -eq.k)]                     # Ḟ = w - K v
    else:
        ga, ca = n * rt / (p.area_a * eq.l_a), -n * eq.p_a / eq.l_a
        gb, cb = n * rt / (p.area_b * eq.l_b), n * eq.p_b / eq.l_b
        chambers = {"track": [("pa", p.area_a, ga, ca), ("pb", -p.area_b, gb, cb)],
                    "min": [("pa", p.area_a, ga, ca)],
                    "max": [("pb", -p.area_b, gb, cb)]}[eq.mode]
    nch = len(chambers)
    nx = 2 + nch + (nch if lag else 0)
    nu = 2 if eq.mode == "track" else 1
    a = np.zeros((nx, nx))
    b = np.zeros((nx, nu))
    e = np.zeros((nx, 2))
    a[0, 1] = 1.0
    a[1, 0] = -k_env / m
    a[1, 1] = -(p.damping + b_env) / m
    e[1] = [k_env / m, b_env / m]
    c = np.zeros((_NY, nx))
    d = np.zeros((_NY, 2))
    c[_Y["x"], 0] = 1.0
    c[_Y["v"], 1] = 1.0
    c[_Y["fm"], 0], c[_Y["fm"], 1] = k_env, b_env
    d[_Y["fm"]] = [-k_env, -b_env]
    c[_Y["k"], 0] = eq.dk_dx
    for j, (name, f_coef, gain, v_coef) in enumerate(chambers):
        i = 2 + j
        a[1, i] = f_coef / m
        a[i, 1] = v_coef
        c[_Y["f"], i] = f_coef
        if name == "pa":
            c[_Y["k"], i] = n * p.area_a / eq.l_a
        elif name == "pb":
            c[_Y["k"], i] = n * p.area_b / eq.l_b
        # Which input drives this chamber: track (ṁ_a, ṁ_b); others one input.
        u = j if eq.mode == "track" else 0
        if cfg.valve_tau is not None:
            il = 2 + nch + j
            tau = cfg.valve_tau
            a[i, il] = gain
            a[il, il] = -1.0 / tau
            b[il, u] = 1.0 / tau
        else:
            b[i, u] = gain
    return ContinuousPlant(a, b, c, e, d)


def _controller(cfg: LoopConfig, eq: Equilibrium) -> DiscreteController:
    """The sampled controller of sections 3-5 on measurement y (see _Y):
    states (x_{k-1}, v̂_{k-1}, [I_{k-1}])."""
    p = cfg.params
    t = cfg.dt_control
    alpha = math.exp(-2.0 * math.pi * cfg.velocity_cutoff * t)
    pi = cfg.law == "pi" and cfg.k_i > 0.0  # k_i = 0: no integrator state (it would sit at z = 1, unused)
    nc = 3 if pi else 2
    width = nc + _NY

    def unit(i: int) -> Array:
        r = np.zeros(width)
        r[i] = 1.0
        return r

    x, v_true = unit(nc + _Y["x"]), unit(nc + _Y["v"])
    f, k, fm = unit(nc + _Y["f"]), unit(nc + _Y["k"]), unit(nc + _Y["fm"])
    v_hat = alpha * unit(1) + (1.0 - alpha) / t * (x - unit(0))
    integral = unit(2) if pi else np.zeros(width)
    outer = _outer_rows(cfg)
    basis_o = np.vstack([x, v_hat, f, fm, integral])
    f_d, df_d = outer @ basis_o
    # The open valve's flow (pinned chamber, volume change at v_k), kg/s.
    rt = p.gas_constant * p.temperature
    if eq.mode == "min":
        m_open = -p.area_b * eq.p_b / rt * v_true
    elif eq.mode == "max":
        m_open = p.area_a * eq.p_a / rt * v_true
    else:
        m_open = np.zeros(width)
    inner, _ = _inner_rows(cfg, eq)
    u = inner @ np.vstack([x, v_hat, f, k, f_d, df_d, m_open])
    if eq.mode == "min":
        u = u[:1]
    elif eq.mode == "max":
        u = u[1:]
    nxt = [x, v_hat] + ([integral - t * fm] if pi else [])
    nxt_m = np.vstack(nxt)
    return DiscreteController(nxt_m[:, :nc], nxt_m[:, nc:], u[:, :nc], u[:, nc:])


@dataclass(frozen=True)
class Prediction:
    """The linear model's verdict on one loop and wall.

    Attributes:
        stable: spectral radius < 1.
        spectral_radius: largest |z| of the closed-loop matrix.
        mode_hz: frequency of that dominant mode, Hz.
        mode_damping: its damping ratio (negative: growing).
        equilibrium: the operating point linearised.
        eigenvalues: every closed-loop eigenvalue z.
    """

    stable: bool
    spectral_radius: float
    mode_hz: float
    mode_damping: float
    equilibrium: Equilibrium
    eigenvalues: NDArray[np.complex128]


def loop_matrices(cfg: LoopConfig, k_env: float, zeta_env: float = 0.1
                  ) -> tuple[ContinuousPlant, DiscreteController, Equilibrium]:
    """The linearised plant, controller and operating point of ``cfg`` on a
    wall (k_env N/m, damping ratio zeta_env)."""
    if not (zeta_env >= 0.0 and math.isfinite(zeta_env)):
        raise InputError(f"zeta_env = {zeta_env}: must be finite and >= 0")
    eq = equilibrium(cfg, k_env)
    return _plant(cfg, eq, k_env, zeta_env), _controller(cfg, eq), eq


def predict(cfg: LoopConfig, k_env: float, zeta_env: float = 0.1) -> Prediction:
    """Linear sampled-data stability of loop ``cfg`` resting on a wall of
    stiffness ``k_env`` (N/m) and damping ratio ``zeta_env``
    (B_env = 2 ζ_env sqrt(K_env M)); see docs/contact-analysis.md."""
    plant, ctrl, eq = loop_matrices(cfg, k_env, zeta_env)
    acl = closed_loop(plant, ctrl, cfg.dt_control, cfg.delay)
    r, hz, zeta = dominant_mode(acl, cfg.dt_control)
    return Prediction(bool(r < 1.0), r, hz, zeta, eq, np.asarray(np.linalg.eigvals(acl), dtype=np.complex128))


def unstable_k_env(cfg: LoopConfig, k_envs: ArrayLike, zeta_env: float = 0.1) -> Array:
    """The walls of ``k_envs`` (N/m) on which ``cfg`` is predicted unstable."""
    ks = np.asarray(k_envs, dtype=np.float64).ravel()
    return ks[[not predict(cfg, float(k), zeta_env).stable for k in ks]]


def k_env_boundary(cfg: LoopConfig, zeta_env: float = 0.1, lo: float = 1e3, hi: float = 1e7,
                   points: int = 41, rtol: float = 1e-4) -> float | None:
    """The lowest K_env in [lo, hi] (N/m) at which ``cfg`` turns unstable:
    a log-spaced scan of ``points`` walls, then bisection (in log K_env) of
    the first stable-to-unstable step to relative width ``rtol``. None when
    stable on the whole scan; ``lo`` when already unstable there."""
    ks = np.logspace(math.log10(lo), math.log10(hi), points)
    ok = [predict(cfg, float(k), zeta_env).stable for k in ks]
    if all(ok):
        return None
    i = ok.index(False)
    if i == 0:
        return float(ks[0])
    a, b = float(ks[i - 1]), float(ks[i])
    while b / a - 1.0 > rtol:
        mid = math.sqrt(a * b)
        if predict(cfg, mid, zeta_env).stable:
            a = mid
        else:
            b = mid
    return b


def stability_boundary_k_f(cfg: LoopConfig, k_envs: ArrayLike, zeta_env: float = 0.1,
                           k_f_max: float = 100.0, rtol: float = 1e-4) -> Array:
    """For each K_env (N/m), the largest force-feedback gain k_f of the
    impedance law for which the loop is stable: scan k_f on a log grid up to
    ``k_f_max``, bisect the first stable-to-unstable step to ``rtol``. NaN
    where unstable already at k_f = 0, ``inf`` where stable up to k_f_max
    (the stable set is taken to be an interval [0, k_f*], as the scan checks
    from below)."""
    if cfg.law != "impedance":
        raise InputError("stability_boundary_k_f needs law = 'impedance'")
    grid = np.concatenate([[0.0], np.logspace(-3.0, math.log10(k_f_max), 31)])
    out = []
    for k in np.asarray(k_envs, dtype=np.float64).ravel():
        def stable(kf: float, k: float = float(k)) -> bool:
            return predict(cfg.replace(force_gain=kf), k, zeta_env).stable
        ok = [stable(float(g)) for g in grid]
        if not ok[0]:
            out.append(math.nan)
            continue
        if all(ok):
            out.append(math.inf)
            continue
        i = ok.index(False)
        a, b = float(grid[i - 1]), float(grid[i])
        while b - a > rtol * b:
            mid = 0.5 * (a + b)
            if stable(mid):
                a = mid
            else:
                b = mid
        out.append(a)
    return np.array(out)


@dataclass(frozen=True)
class PhaseLag:
    """Phase lag (rad) and gain of the path from the true velocity v to the
    force the damping term B_d v̂ makes, at angular frequency ``omega``.

    Open chain (each exact at the fundamental, for a sampled sinusoid):

    - ``difference``: the backward difference (1 - e^{-jωT})/T against jω:
      lag ωT/2, gain sin(ωT/2)/(ωT/2);
    - ``filter``: the low-pass (1 - α)/(1 - α e^{-jωT}):
      lag atan(α sin ωT / (1 - α cos ωT)) (less than the continuous
      filter's atan(ω/(2π f_c)): at f_c = 200 Hz, T = 1 ms, 80 Hz it is
      0.18 rad against 0.38; the numerator z of (1 - α) z/(z - α) leads);
    - ``zoh``: the hold, lag ωT/2, gain sin(ωT/2)/(ωT/2);
    - ``delay``: the computation delay, lag ωT (0 without);
    - ``valve``: the spool lag, atan(ωτ) (0 without).

    ``force_loop``: when the inner loop's bandwidth λ1 = k1/φ1 is given, the
    lag of the closed inner force loop ``H = L/(1 + L)``, ``L = λ1
    e^{-jω(T/2 + T_d)}/(jω (1 + jωτ))`` (the hold, delay and valve lag sit
    inside it, so they are then not added again); NaN otherwise.

    ``total`` = difference + filter + (force_loop, or zoh + delay + valve);
    ``gain`` the matching product of magnitudes.
    """

    omega: float
    difference: float
    filter: float
    zoh: float
    delay: float
    valve: float
    force_loop: float
    total: float
    gain: float


def velocity_phase_lag(omega: float, dt: float, velocity_cutoff: float, delay: bool = True,
                       valve_tau: float | None = None, force_bandwidth: float | None = None) -> PhaseLag:
    """Closed-form phase lag of the v̂ damping path at ω (rad/s); see
    :class:`PhaseLag`. ``dt`` the controller period (s), ``velocity_cutoff``
    f_c (Hz), ``valve_tau`` τ (s), ``force_bandwidth`` λ1 (1/s)."""
    wt = omega * dt
    alpha = math.exp(-2.0 * math.pi * velocity_cutoff * dt)
    sinc = math.sin(wt / 2.0) / (wt / 2.0) if wt > 0 else 1.0
    lp = (1.0 - alpha) / (1.0 - alpha * complex(math.cos(wt), -math.sin(wt)))
    lag_f = -math.atan2(lp.imag, lp.real)
    t_d = dt if delay else 0.0
    lag_v = math.atan(omega * valve_tau) if valve_tau else 0.0
    gain_v = 1.0 / math.hypot(1.0, omega * valve_tau) if valve_tau else 1.0
    if force_bandwidth is not None:
        s = 1j * omega
        loop = force_bandwidth * np.exp(-s * (dt / 2.0 + t_d)) / (s * (1.0 + s * (valve_tau or 0.0)))
        h = complex(loop / (1.0 + loop))
        lag_h = -math.atan2(h.imag, h.real)
        if lag_h < -0.5 * math.pi:  # keep the lag continuous past π
            lag_h += 2.0 * math.pi
        total = wt / 2.0 + lag_f + lag_h
        gain = sinc * abs(lp) * abs(h)
    else:
        lag_h = math.nan
        total = wt / 2.0 + lag_f + wt / 2.0 + omega * t_d + lag_v
        gain = sinc * abs(lp) * sinc * gain_v
    return PhaseLag(omega, wt / 2.0, lag_f, wt / 2.0, omega * t_d, lag_v, lag_h, total, gain)


@dataclass(frozen=True)
class WallModeDamping:
    """The damping term's effect at the wall mode, from the closed form.

    Attributes:
        omega_w: wall mode sqrt((K_env + K)/M), rad/s (K the passive air spring).
        lag: the phase lag of the v̂ path there (inner force loop closed).
        b_eff: effective damping it adds, w B_d gain cos(lag), N s/m.
        b_net: B + B_env + b_eff, N s/m: negative predicts growth.
    """

    omega_w: float
    lag: PhaseLag
    b_eff: float
    b_net: float


def wall_mode_damping(cfg: LoopConfig, k_env: float, zeta_env: float = 0.1) -> WallModeDamping:
    """The closed-form damping the term w B_d v̂ adds at the wall mode
    ω_w = sqrt((K_env + K)/M): ``b_eff = w B_d |H| cos φ`` with φ, |H| from
    :func:`velocity_phase_lag` (inner loop λ1 = k1/φ1 closed). It turns
    negative where φ passes π/2, and the loop is predicted to grow where
    ``B + B_env + b_eff < 0`` (a first-order, single-mode estimate: it
    ignores what the air-spring compensation K v̂ and the impedance's
    position terms do; :func:`predict` has them all)."""
    eq = equilibrium(cfg, k_env)
    p = cfg.params
    omega = math.sqrt((k_env + eq.k_passive) / p.mass)
    lag = velocity_phase_lag(omega, cfg.dt_control, cfg.velocity_cutoff, cfg.delay, cfg.valve_tau,
                             cfg.smc_k[0] / cfg.smc_phi[0])
    w = 1.0 if (cfg.damping_kept or cfg.law == "impedance") else 0.0
    b_eff = w * cfg.damping * lag.gain * math.cos(lag.total)
    b_env = 2.0 * zeta_env * math.sqrt(k_env * p.mass)
    return WallModeDamping(omega, lag, b_eff, p.damping + b_env + b_eff)


@dataclass(frozen=True)
class Ripple:
    """Steady-state response to a wall moving as x_w0 + a sin(2π f t).

    Attributes:
        freqs: f, Hz.
        amplitude: a, m.
        actuator: peak-to-peak of the actuator force (1), N.
        contact: peak-to-peak of the wall (contact) force, N.
        air_spring: 2 K a, the peak-to-peak an uncontrolled air spring
            (the passive K of the operating point) would give, N.
    """

    freqs: Array
    amplitude: float
    actuator: Array
    contact: Array
    air_spring: float


def _output_rows(cfg: LoopConfig, plant: ContinuousPlant, k_env: float, zeta_env: float) -> tuple[Array, Array]:
    """Rows of (actuator force, contact force) over the plant state and d."""
    b_env = 2.0 * zeta_env * math.sqrt(k_env * cfg.params.mass)
    c = np.vstack([plant.c[_Y["f"]], plant.c[_Y["fm"]]])
    d = np.array([[0.0, 0.0], [-k_env, -b_env]])
    return c, d


def disturbance_ripple(cfg: LoopConfig, k_env: float, freqs: ArrayLike, amplitude: float = 1e-5,
                       zeta_env: float = 0.1, points: int = 32, relative_damping: bool = True) -> Ripple:
    """Predicted steady-state peak-to-peak ripple of the actuator force and
    of the contact force when the wall moves as ``x_w0 + a sin(2π f t)``
    (a = ``amplitude`` m, f in ``freqs`` Hz), from the sampled-data loop
    computed exactly (:func:`sinusoid_response`; ``points`` instants per
    controller period resolve the ripple between samples).

    Expected physics: below the force loop's bandwidth (λ1 = k1/φ1 = 500
    1/s, about 80 Hz, less its lags) the controller holds F, so the actuator
    ripple is small and the piston rides the wall; above it the actuator
    force follows the air spring, ripple → 2 K a (``air_spring``; K the
    passive stiffness: low in min mode, high in max); the contact force
    adds the mass's inertia and peaks at the wall mode sqrt((K_env + K)/M).
    All of this holds while the piston rides the wall, i.e. below the wall
    mode: above it the mass stays put and the actuator sees no motion.
    What it gives at 1 kHz (:func:`write_validation` tabulates it): the
    actuator ripple over 2 K a is about the same for every stiffness
    setting, so the ripple scales with K (min stiffness rejects wall motion
    best, about 6x better than 12 kN/m); it grows as f² below ~30 Hz (about
    1 % of 2 K a at 5 Hz, 3 % at 10 Hz), passes 2 K a near 50 Hz, is 5-9x
    2 K a between 70 and 150 Hz (the inner loop's own lightly damped mode
    near 70 Hz and, on 1e7 N/m, the wall mode at 156 Hz), falls above the
    wall mode, and on a rigid wall (1e9 N/m) settles near 1.1-1.4 x 2 K a
    at 300-500 Hz.

    ``relative_damping``: the wall's damping acts on v - ẋ_w (a moving
    surface); False: on v (as :class:`pneuctl.Plant`'s wall, whose damping
    knows no wall velocity).

    Raises:
        InputError: the loop is not stable (no steady state).
    """
    plant, ctrl, eq = loop_matrices(cfg, k_env, zeta_env)
    acl = closed_loop(plant, ctrl, cfg.dt_control, cfg.delay)
    if dominant_mode(acl, cfg.dt_control)[0] >= 1.0:
        raise InputError("the loop is predicted unstable on this wall: no steady-state ripple")
    c_out, d_out = _output_rows(cfg, plant, k_env, zeta_env)
    fs = np.asarray(freqs, dtype=np.float64).ravel()
    act, con = [], []
    for f in fs:
        om = 2.0 * math.pi * float(f)
        # x_w = a sin Ωt, ẋ_w = a Ω cos Ωt (0: the damping sees the absolute v)
        w = amplitude * np.array([-1j, om if relative_damping else 0.0], dtype=np.complex128)
        y = sinusoid_response(plant, ctrl, cfg.dt_control, cfg.delay, c_out, d_out, om, w, points)
        pp = peak_to_peak(y, om, cfg.dt_control)
        act.append(pp[0])
        con.append(pp[1])
    return Ripple(fs, amplitude, np.array(act), np.array(con), 2.0 * eq.k_passive * amplitude)


@dataclass(frozen=True)
class NoiseResponse:
    """Steady-state response of the linear loop to white sensor noise.

    Attributes:
        contact_std: standard deviation of the wall force at the samples, N.
        actuator_std: standard deviation of the actuator force (1), N.
        contact_amplitude: 3 contact_std, N: about the half peak-to-peak a
            0.5 s window of a narrow-band ringing shows (compare with the
            verdict's 5 % of F_c).
    """

    contact_std: float
    actuator_std: float
    contact_amplitude: float


def noise_response(cfg: LoopConfig, k_env: float, zeta_env: float = 0.1,
                   sensors: dict[str, Any] | None = None) -> NoiseResponse:
    """Steady-state force fluctuation the sensors' noise drives through the
    linear loop: discrete Lyapunov equation ``P = A_cl P A_clᵀ + B_n Σ B_nᵀ``
    for the closed loop of :func:`closed_loop`, with independent, white,
    per-sample noise on the encoder (quantisation, variance q_x²/12), both
    pressure transducers (σ_p² + q_p²/12 each, entering the measured F and
    K) and the load cell (σ_f² + q_f²/12). ``sensors`` takes the keywords of
    :class:`pneuctl.Sensors` (default: the study's). Neglected: the noise of
    the open valve's flow in the min/max modes (a square root of the
    measured pressure drop, not linear), and that quantisation is not white
    when the signal is still.

    Raises:
        InputError: the loop is not stable (no steady state).
    """
    sp = dict(ContactSetup().sensors if sensors is None else sensors)
    var_x = float(sp.get("encoder_resolution", 0.0)) ** 2 / 12.0
    var_p = float(sp.get("pressure_noise", 0.0)) ** 2 + float(sp.get("pressure_resolution", 0.0)) ** 2 / 12.0
    var_f = float(sp.get("force_noise", 0.0)) ** 2 + float(sp.get("force_resolution", 0.0)) ** 2 / 12.0
    plant, ctrl, eq = loop_matrices(cfg, k_env, zeta_env)
    p = cfg.params
    n = p.polytropic_n
    # Noise (n_x, n_pa, n_pb, n_f) into y = (x, v, F, K, F_meas).
    ny = np.zeros((_NY, 4))
    ny[_Y["x"], 0] = 1.0
    ny[_Y["k"], 0] = eq.dk_dx
    ny[_Y["f"], 1:3] = [p.area_a, -p.area_b]
    ny[_Y["k"], 1:3] = [n * p.area_a / eq.l_a, n * p.area_b / eq.l_b]
    ny[_Y["fm"], 3] = 1.0
    noisy = ContinuousPlant(plant.a, plant.b, plant.c, np.zeros((plant.a.shape[0], 4)), ny)
    acl, bn = assemble(noisy, ctrl, cfg.dt_control, cfg.delay, None)
    if dominant_mode(acl, cfg.dt_control)[0] >= 1.0:
        raise InputError("the loop is predicted unstable on this wall: no steady-state noise response")
    b = bn.real
    q = b @ np.diag([var_x, var_p, var_p, var_f]) @ b.T
    cov = lyapunov_doubling(acl, q)
    nz = acl.shape[0]
    c_out, _ = _output_rows(cfg, plant, k_env, zeta_env)
    rows = np.zeros((2, nz))
    rows[:, :plant.a.shape[0]] = c_out
    # The load cell reads F_env; its own noise is not part of the force.
    var = np.einsum("ij,jk,ik->i", rows, cov, rows)
    s_act, s_con = (math.sqrt(max(0.0, float(v))) for v in var)
    return NoiseResponse(s_con, s_act, 3.0 * s_con)


def velocity_term_boundaries(cfg: LoopConfig, zeta_env: float = 0.1, lo: float = 1e3, hi: float = 1e7,
                             points: int = 81) -> tuple[float | None, float | None]:
    """From the closed form (:func:`wall_mode_damping`): the lowest K_env
    in [lo, hi] (N/m) at which the damping term's effective damping b_eff
    turns negative, and the lowest at which the net damping B + B_env + b_eff
    does (the closed form's prediction of the "damping kept" instability);
    each None if it does not happen on the scan (log-spaced, ``points``
    walls, then bisected to 1e-4)."""
    def first(f: Callable[[float], bool]) -> float | None:
        ks = np.logspace(math.log10(lo), math.log10(hi), points)
        hit = [f(float(k)) for k in ks]
        if not any(hit):
            return None
        i = hit.index(True)
        if i == 0:
            return float(ks[0])
        a, b = float(ks[i - 1]), float(ks[i])
        while b / a - 1.0 > 1e-4:
            mid = math.sqrt(a * b)
            a, b = (a, mid) if f(mid) else (mid, b)
        return b

    return (first(lambda k: wall_mode_damping(cfg, k, zeta_env).b_eff < 0.0),
            first(lambda k: wall_mode_damping(cfg, k, zeta_env).b_net < 0.0))


def config_for(contender: Any, cs: Any) -> LoopConfig:
    """The :class:`LoopConfig` of a :class:`pneuctl.studies.bench.Contender` on the
    setup ``cs`` (a :class:`pneuctl.studies.bench.ContactSetup`).

    The impedance law's damping switch is modelled as its damping: released
    in contact means B_d = 0 there. x_0's placement (rigid or known K_env)
    moves only the operating force F_eq, which the model takes from the
    law; the 4-way valve's uncontrolled pressures rest at the 9.5 kN/m its
    runs end at.
    """
    p = ActuatorParams()
    if contender.valves == "4-way":
        controller, k_d = "4-way", 9.5e3
    elif contender.stiffness in ("min", "max"):
        controller, k_d = str(contender.stiffness), cs.k_d
    else:
        controller, k_d = "track", float(contender.stiffness)
    base: dict[str, Any] = {"controller": controller, "k_d": k_d, "dt_control": cs.dt_control,
                            "delay": bool(cs.sensors["delay"]), "valve_tau": cs.valve_time_constant,
                            "velocity_cutoff": float(cs.sensors["velocity_cutoff"]), "f_c": cs.f_c, "params": p,
                            "smc_phi": tuple(cs.boundary_layer)}
    kept = contender.damping == "kept"
    if contender.law == "impedance":
        base |= {"law": "impedance", "damping": cs.approach_damping(p) if kept else 0.0,
                 "imp_stiffness": cs.imp_stiffness,
                 "force_gain": contender.k_f}
    else:
        base |= {"law": "pi" if contender.law == "pi" else "contact", "damping": cs.approach_damping(p),
                 "damping_kept": kept, "k_p": contender.k_p, "k_i": contender.k_i}
    return LoopConfig(**base)


def predict_stable(contender: Any, cs: Any, k_env: float) -> tuple[bool | None, float]:
    """(predicted stable, spectral radius) of a cell; (None, nan) when the
    operating point is out of reach (an infeasible force)."""
    try:
        pr = predict(config_for(contender, cs), k_env, cs.zeta_env)
    except (InfeasibleError, InputError, np.linalg.LinAlgError):
        return None, float("nan")
    return bool(pr.stable), float(pr.spectral_radius)
