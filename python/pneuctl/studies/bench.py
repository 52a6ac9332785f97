"""The contact bench the studies share: the task and the bench
(:class:`ContactSetup`), the controllers compared (:class:`Contender`,
:func:`build`), one run (:func:`run_contact`) and the contact metrics and
verdicts (:func:`contact_metrics`, :func:`summarize`, :func:`cell_verdict`).

The contact study (:mod:`pneuctl.studies.contact`), the fidelity study and
the robustness study all run on it; docs/contact.md describes the bench.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np

from .._core import (
    ActuatorParams,
    ContactForceLaw,
    FourWayForceController,
    ImpedanceLaw,
    Reference,
    Sensors,
    SlidingModeController,
)
from ..errors import InputError
from ..sim import SimResult, simulate

__all__ = [
    "CONTROLLERS",
    "K_GRID",
    "SEEDS_MAX",
    "STRONGEST_BASELINE",
    "ZETAS",
    "ContactSetup",
    "Contender",
    "build",
    "cell_verdict",
    "contact_metrics",
    "fractions_differ",
    "impact_metrics",
    "impact_peak",
    "run_contact",
    "stiffness_tag",
    "summarize",
    "sweep_setup",
    "verdict",
    "wilson_interval",
]


#: Wall stiffnesses of the study, N/m: a 1-3-10 grid (labels are the values).
K_GRID = (1e3, 3e3, 1e4, 3e4, 1e5, 3e5, 1e6, 3e6, 1e7)


#: Most noise seeds per cell (10 make the full study, ~3 min of CPU); ``pneuctl contact --seeds`` takes this bound.
SEEDS_MAX = 1_000


#: Wall damping ratios.
ZETAS = (0.1, 0.01)


@dataclass(frozen=True)
class ContactSetup:
    """The task and the bench: every number of the study in one place (SI units)."""

    f_c: float = 50.0                 # desired contact force, N
    v_approach: float = 0.05          # approach speed, m/s
    x_start: float = -0.04            # start position, m (at rest)
    x_wall_max: float = 0.0           # wall position, m, moved back on soft walls
    x_limit: float = 0.04             # equilibrium penetration must end before this, m
    zeta_env: float = 0.1             # wall damping ratio of the mass on the wall
    duration: float = 5.0             # s
    dt_control: float = 1e-3          # controller period, s (1 kHz)
    plant_step: float = 5e-5          # RK4 step, s (substeps = dt_control / plant_step)
    valve_time_constant: float = 1.6e-3  # spool lag, s (about 100 Hz, MPYE-class)
    k_d: float = 6000.0               # stiffness demand of the 3-way "track" contenders, N/m
    # load-cell fraction of F_c that counts as contact: 0.9, not 1, so that a steady shortfall of a few
    # tenths of a newton (the min/max modes hold 49.2-49.7 N) or a moving wall's ripple does not read as
    # contact lost and switch the damping back on
    release: float = 0.9
    hold: float = 0.05                # time below it that counts as contact lost, s
    imp_stiffness: float = 6000.0     # impedance law: K_d, N/m (the same stiffness as the proposed's)
    # sliding-mode boundary layers (phi1 N, phi2 N/m; the 4-way uses phi1): the controller's defaults at 1 kHz;
    # `retuned` scales them with the period so that k T / phi stays as at 1 kHz
    boundary_layer: tuple[float, float] = (10.0, 1000.0)
    sensors: dict[str, Any] = field(default_factory=lambda: {
        "pressure_noise": 200.0, "pressure_resolution": 50.0, "encoder_resolution": 1e-6,
        "velocity_cutoff": 200.0, "force_noise": 0.2, "force_resolution": 0.05, "delay": True, "seed": 1,
    })

    @property
    def substeps(self) -> int:
        """RK4 steps per controller period."""
        return max(1, round(self.dt_control / self.plant_step))

    def wall_position(self, k_env: float) -> float:
        """x_w: the wall placed so that the equilibrium penetration F_c/K_env
        ends inside the stroke (at x_limit)."""
        return min(self.x_wall_max, self.x_limit - self.f_c / k_env)

    def feasible(self, k_env: float) -> bool:
        """Whether the wall fits: at least 10 mm of approach before it."""
        return self.wall_position(k_env) >= self.x_start + 0.01

    def wall(self, k_env: float) -> tuple[float, float, float]:
        """(x_w, K_env, B_env) with B_env = 2 ζ_env sqrt(K_env M)."""
        m = ActuatorParams().mass
        return self.wall_position(k_env), k_env, 2.0 * self.zeta_env * math.sqrt(k_env * m)

    def start_state(self, p: ActuatorParams) -> tuple[float, float, float, float]:
        """At rest at x_start, both chambers near 300 kPa with F = 0."""
        p_a = 3.0e5
        return self.x_start, 0.0, p_a, (p_a * p.area_a - p.p_atm * p.area_rod) / p.area_b

    def run_duration(self, k_env: float) -> float:
        """The run's length, s: ``duration``, or the approach time to the
        wall plus 3 s when that is longer (slow approaches)."""
        return max(self.duration, (self.wall_position(k_env) - self.x_start) / self.v_approach + 3.0)

    def approach_damping(self, p: ActuatorParams) -> float:
        """B_d, N s/m, of every law (the exogenous law's and the impedance
        law's, in free space and when kept in contact): F_c / v_a - B, so that
        the exogenous law's free space is a velocity loop at v_a. One B_d for
        all, so that "damping kept" compares the same damping."""
        return self.f_c / self.v_approach - p.damping

    def retuned(self, dt_control: float) -> ContactSetup:
        """This setup at controller period ``dt_control`` s with the
        boundary layers scaled by dt_control / 1 ms: the same k T / phi as
        the defaults at 1 kHz (the gains k stay), so that a slower rate does
        not bring the sampled sliding loop to its one-sample limit k T / phi = 1."""
        scale = dt_control / 1e-3
        return replace(self, dt_control=dt_control,
                       boundary_layer=(10.0 * scale, 1000.0 * scale))


@dataclass(frozen=True)
class Contender:
    """One controller of the ablation: outer law, valves and stiffness, damping switch."""

    law: str                          # "exogenous", "impedance" or "pi"
    valves: str = "3-way x2"          # "3-way x2" or "4-way"
    stiffness: str | float = 6000.0   # K_d (N/m, tracked), "min", "max", or "4-way"
    damping: str = "released"         # "released" (w = 0 in contact) or "kept"
    x0: str = "rigid"                 # impedance: x_0 placed for a "rigid" wall or for the "known" K_env
    k_f: float = 0.0                  # impedance: explicit force-feedback gain
    k_p: float = 0.0                  # PI: proportional gain on the load-cell error
    k_i: float = 0.0                  # PI: integral gain, 1/s

    @property
    def name(self) -> str:
        """A stable identifier (used as the key in contact.json)."""
        parts = [self.law, self.valves.replace(" ", ""), stiffness_tag(self.stiffness), self.damping]
        if self.law == "impedance":
            parts += [f"x0={self.x0}", f"kf={self.k_f:g}"]
        if self.law == "pi":
            parts += [f"kp={self.k_p:g}", f"ki={self.k_i:g}"]
        return "|".join(parts)

    @property
    def label(self) -> str:
        """A short human-readable label."""
        valves = "4-way" if self.valves == "4-way" else f"3-way, K {stiffness_tag(self.stiffness)}"
        law = {"exogenous": "exogenous F_c",
               "impedance": f"impedance, x0 {self.x0}, k_f {self.k_f:g}",
               "pi": f"PI on load cell ({self.k_p:g}, {self.k_i:g}/s)"}[self.law]
        return f"{law}; {valves}; damping {self.damping}"


def stiffness_tag(s: str | float) -> str:
    """A stiffness setting as a label: "min", "max", "4-way" as they are, a tracked N/m as "6k"."""
    return s if isinstance(s, str) else f"{s / 1e3:g}k"


#: The four contenders of the first study, by name (the fidelity and robustness studies and the analysis run them).
CONTROLLERS = {
    "proposed": Contender("exogenous", "3-way x2", 6000.0, "released"),
    "proposed_damping_kept": Contender("exogenous", "3-way x2", 6000.0, "kept"),
    "impedance_force_feedback": Contender("impedance", "4-way", "4-way", "kept", x0="rigid", k_f=1.0),
    "impedance": Contender("impedance", "4-way", "4-way", "kept", x0="rigid", k_f=0.0),
}


#: The strongest baseline found: impedance with x_0 placed for the known K_env, no force feedback, damping released.
STRONGEST_BASELINE = Contender("impedance", "4-way", "4-way", "released", x0="known", k_f=0.0)


#: The stiffness settings compared where stiffness might matter.
STIFFNESS_SETTINGS: tuple[tuple[str, str | float], ...] = (
    ("3-way x2", "min"), ("3-way x2", 3000.0), ("3-way x2", 6000.0), ("3-way x2", 12000.0), ("3-way x2", "max"),
    ("4-way", "4-way"))


def build(c: Contender, cs: ContactSetup, p: ActuatorParams, k_env: float) -> dict[str, Any]:
    """simulate() keywords of contender ``c`` on a wall of stiffness k_env (placed by ``cs``)."""
    x_w = cs.wall_position(k_env)
    phi = cs.boundary_layer
    if c.valves == "4-way":
        ctrl: SlidingModeController | FourWayForceController = FourWayForceController(p, phi=phi[0])
        k_ref = 0.0
    else:
        mode: Literal["track", "max_stiffness", "min_stiffness"] = (
            "min_stiffness" if c.stiffness == "min" else "max_stiffness" if c.stiffness == "max" else "track")
        ctrl = SlidingModeController(p, phi=phi, mode=mode)
        k_ref = float(c.stiffness) if mode == "track" else 0.0
    release = cs.release
    if c.law in ("exogenous", "pi"):
        law: ContactForceLaw | ImpedanceLaw = ContactForceLaw(
            cs.f_c, cs.approach_damping(p), release=release, hold=cs.hold, keep_damping=c.damping == "kept",
            force_p=c.k_p, force_i=c.k_i)
    elif c.law == "impedance":
        x_end = x_w + cs.f_c / cs.imp_stiffness + (cs.f_c / k_env if c.x0 == "known" else 0.0)
        t_end = (x_end - cs.x_start) / cs.v_approach
        x0 = Reference.linear([0.0, t_end], [cs.x_start, x_end])
        law = ImpedanceLaw(p, x0, cs.imp_stiffness, cs.approach_damping(p), c.k_f, cs.f_c,
                           release=release if c.damping == "released" else 0.0, hold=cs.hold)
    else:
        raise InputError(f"unknown contact law {c.law!r}: expected exogenous, impedance or pi")
    return {"controller": ctrl, "force_law": law, "k_ref": k_ref}


#: Swept variables: name, values, how a value changes the setup. ``rate_hz``
#: keeps the 1 kHz boundary layers (fixed gains); ``rate_hz_retuned`` scales
#: them with the period (:meth:`ContactSetup.retuned`: the same k T / phi).
SWEEPS: dict[str, tuple[tuple[float, ...], Callable[[ContactSetup, float], ContactSetup]]] = {
    "rate_hz": ((500.0, 1000.0, 2000.0, 5000.0), lambda cs, v: replace(cs, dt_control=1.0 / v)),
    "rate_hz_retuned": ((500.0, 2000.0, 5000.0), lambda cs, v: cs.retuned(1.0 / v)),
    "valve_time_constant_ms": ((0.1, 0.3, 1.0, 1.6, 3.0, 5.0),
                               lambda cs, v: replace(cs, valve_time_constant=v * 1e-3)),
    "f_c_n": ((10.0, 20.0, 50.0, 100.0, 200.0), lambda cs, v: replace(cs, f_c=v)),
    "approach_speed_m_s": ((0.01, 0.02, 0.05, 0.1, 0.2), lambda cs, v: replace(cs, v_approach=v)),
}


def sweep_setup(var: str, value: float, zeta_env: float = 0.1) -> ContactSetup:
    """The setup of one sweep cell: ``var`` at ``value`` on a wall damped at ζ_env."""
    return SWEEPS[var][1](ContactSetup(zeta_env=zeta_env), value)


#: Windows of the growth test: their length, s, and how many, ending at the run's end.
GROWTH_WINDOW = 0.25


GROWTH_WINDOWS = 8


#: A trend counts as growth when the amplitude grows by this factor over the windows' span ...
GROWTH_FACTOR = 1.5


#: ... and the fitted slope stands this many standard errors above zero (the windows' own scatter).
GROWTH_T = 3.0


def verdict(a_last: float, grows: bool, lost_contact_late: bool, f_c: float) -> str:
    """'stable', 'sustained oscillation' or 'unstable' (thresholds in the
    method, :data:`pneuctl.studies.contact.report.METHOD`): ``a_last`` the steady amplitude (N), ``grows`` the growth
    test of :func:`growth_trend`."""
    small = max(0.05 * f_c, 0.5)
    if a_last < small and not lost_contact_late:
        return "stable"
    if lost_contact_late or (grows and a_last >= small):
        return "unstable"
    return "sustained oscillation"


def growth_trend(t: np.ndarray, signals: Sequence[np.ndarray], t_from: float,
                 window: float = GROWTH_WINDOW, n_windows: int = GROWTH_WINDOWS) -> dict[str, float | bool]:
    """The growth test: the oscillation amplitude (half the peak-to-peak,
    the largest over ``signals``) in up to ``n_windows`` windows of
    ``window`` s ending at the run's end and starting no earlier than
    ``t_from``; a least-squares line through log(amplitude) against time.
    Its residual scatter is the cell's own noise floor: how much the
    amplitude of a stationary ripple (sensor noise through a stable loop)
    wanders from window to window. "Grows" when the line rises by more than
    GROWTH_FACTOR over the windows' span and its slope is more than GROWTH_T
    standard errors above zero, so that a ripple that wanders without a
    trend is not read as growth. Fewer than 3 windows: no trend (never grows).

    Returns:
        ``growth_factor`` (the line's rise over the span), ``growth_t`` (its
        slope over its standard error), ``windows`` and ``grows``.
    """
    dt = float(t[1] - t[0])
    end = float(t[-1]) + dt
    n = int(min(n_windows, math.floor((end - t_from) / window + 1e-9)))
    if n < 3:
        return {"growth_factor": float("nan"), "growth_t": float("nan"), "windows": max(n, 0), "grows": False}
    amps, mids = [], []
    for i in range(n):
        lo, hi = end - (n - i) * window, end - (n - i - 1) * window
        sel = (t >= lo - 1e-12) & (t < hi - 1e-12)
        amps.append(max(0.5 * float(np.ptp(y[sel])) for y in signals))
        mids.append(0.5 * (lo + hi))
    la = np.log(np.maximum(np.array(amps), 1e-9))
    tm = np.array(mids) - np.mean(mids)
    slope = float(np.dot(tm, la - la.mean()) / np.dot(tm, tm))
    resid = la - la.mean() - slope * tm
    se = math.sqrt(float(np.dot(resid, resid)) / (n - 2) / float(np.dot(tm, tm)))
    t_stat = slope / se if se > 0 else (math.inf if slope > 0 else 0.0)
    factor = math.exp(slope * (mids[-1] - mids[0]))
    return {"growth_factor": factor, "growth_t": t_stat, "windows": n,
            "grows": bool(factor > GROWTH_FACTOR and t_stat > GROWTH_T)}


def contact_metrics(t: np.ndarray, f_env: np.ndarray, f_c: float, v: np.ndarray | None = None,
                    f_act: np.ndarray | None = None, noise_floor: float | None = None) -> dict[str, Any]:
    """Metrics of one run from its time and wall-force samples (see the study's
    method). With ``f_act`` (the actuator force, Eq. (1)) the verdict
    judges it too: a loop whose actuator force rings in a limit cycle that a
    soft wall filters out is not stable. With ``noise_floor`` (N: the
    amplitude the sensors' noise alone drives through this cell's loop,
    :func:`noise_floor`) a trend counts as growth only once the last 0.5 s
    stand above it."""
    dt = float(t[1] - t[0])
    in_contact = f_env > 0.0
    idx = np.flatnonzero(in_contact)
    end = float(t[-1]) + dt
    out: dict[str, Any] = {"contact": bool(idx.size)}
    if not idx.size:
        out |= {"t_contact": float("nan"), "peak_overshoot": float("nan"), "peak_force": 0.0,
                "settling_time": float("inf"), "osc_amplitude": float("nan"), "osc_amplitude_before": float("nan"),
                "steady_force": 0.0, "actuator_amplitude": float("nan"), "bounces": 0, "lost_contact_late": False,
                "v_contact": float("nan"), "growth_factor": float("nan"), "growth_t": float("nan"),
                "verdict": "no contact"}
        return out
    i0 = int(idx[0])
    band = np.abs(f_env - f_c) > 0.05 * f_c
    outside = np.flatnonzero(band[i0:])
    if outside.size == 0:
        settle = 0.0
    elif outside[-1] + i0 + 1 >= len(t):
        settle = float("inf")
    else:
        settle = float(t[i0 + outside[-1] + 1] - t[i0])
    last = t >= end - 0.5
    prev = (t >= end - 1.0) & ~last
    a_last = 0.5 * float(np.ptp(f_env[last]))
    a_prev = 0.5 * float(np.ptp(f_env[prev]))
    act_last = 0.5 * float(np.ptp(f_act[last])) if f_act is not None else 0.0
    losses = np.flatnonzero(in_contact[i0:-1] & ~in_contact[i0 + 1:]) + i0 + 1
    lost_late = bool(np.any(t[losses] >= end - 1.0)) if losses.size else False
    # the growth windows open 0.5 s after first contact (past the impact)
    trend = growth_trend(t, [f_env] if f_act is None else [f_env, f_act], float(t[i0]) + 0.5)
    out |= {
        "t_contact": float(t[i0]),
        "v_contact": float(v[i0 - 1]) if v is not None and i0 > 0 else float("nan"),
        "peak_overshoot": float(np.max(f_env) - f_c),
        "peak_force": float(np.max(f_env)),
        "settling_time": settle,
        "osc_amplitude": a_last,
        "osc_amplitude_before": a_prev,
        "steady_force": float(np.mean(f_env[last])),
        "actuator_amplitude": act_last,
        "bounces": int(losses.size),
        "lost_contact_late": lost_late,
        "growth_factor": trend["growth_factor"],
        "growth_t": trend["growth_t"],
    }
    above = noise_floor is None or not np.isfinite(noise_floor) or max(a_last, act_last) > noise_floor
    out["noise_floor"] = float("nan") if noise_floor is None else float(noise_floor)
    out["verdict"] = verdict(max(a_last, act_last), bool(trend["grows"]) and above, lost_late, f_c)
    return out


def impact_peak(v: float, k_env: float, m: float, zeta: float, f_c: float = 0.0) -> float:
    """Predicted first-impact peak of the wall force, N: a mass m arriving
    at speed v on a spring-damper wall (K_env, ζ) with a steady push f_c
    (the actuator's force as the impact starts),
    ``F = K x + B ẋ`` over the first half-period of x'' + 2ζω x' + ω² x =
    f_c/m, x(0) = 0, ẋ(0) = v (closed form, evaluated on a fine grid). For
    f_c << v sqrt(K m) it is about g(ζ) v sqrt(K m), g(0.1) ≈ 0.87."""
    w = math.sqrt(k_env / m)
    wd = w * math.sqrt(1.0 - zeta * zeta)
    b = 2.0 * zeta * math.sqrt(k_env * m)
    ts = np.linspace(0.0, math.pi / wd, 2001)
    x_ss = f_c / k_env
    a0 = -x_ss
    b0 = (v + zeta * w * a0) / wd
    env = np.exp(-zeta * w * ts)
    x = x_ss + env * (a0 * np.cos(wd * ts) + b0 * np.sin(wd * ts))
    xd = env * ((-zeta * w * a0 + wd * b0) * np.cos(wd * ts) + (-zeta * w * b0 - wd * a0) * np.sin(wd * ts))
    return float(np.max(k_env * x + b * xd))


def impact_metrics(r: dict[str, np.ndarray], k_env: float, m: float, dt: float) -> dict[str, Any]:
    """First impact and re-impacts of one run: the wall force's peak over
    the first half-period of the wall mode after first contact (at the
    samples and at the fine plant steps), the contact losses after it
    (bounces), the largest later peak (a re-impact) and when it came."""
    peak, f, losses = r["f_env_peak"], r["f_env"], r["contact_losses"]
    idx = np.flatnonzero(peak > 0.0)
    if not idx.size:
        return {"impact_peak_fine": float("nan"), "impact_peak_sampled": float("nan"), "bounces_fine": 0,
                "reimpact_peak_fine": float("nan"), "reimpact_peak_sampled": float("nan"),
                "reimpact_after": float("nan"), "v_impact": float("nan"), "push_at_impact": float("nan")}
    i0 = int(idx[0])
    half = max(2, math.ceil(math.pi * math.sqrt(m / k_env) / dt) + 1)
    lost = np.flatnonzero(losses[i0:] > 0)
    first_end = i0 + (min(half, int(lost[0]) + 1) if lost.size else half)
    out = {"impact_peak_fine": float(np.max(peak[i0:first_end])),
           "impact_peak_sampled": float(np.max(f[i0:first_end + 1])),
           "bounces_fine": int(np.sum(losses[i0:])),
           "v_impact": float(r["v"][i0]),
           "push_at_impact": float(r["f"][i0]) if "f" in r else float("nan")}
    after = np.flatnonzero(losses[i0:] > 0)
    if after.size:
        j = i0 + int(after[0]) + 1
        k = j + int(np.argmax(peak[j:])) if j < len(peak) else j
        out |= {"reimpact_peak_fine": float(np.max(peak[j:])) if j < len(peak) else 0.0,
                "reimpact_peak_sampled": float(np.max(f[j:])) if j < len(f) else 0.0,
                "reimpact_after": float((k - i0) * dt)}
    else:
        out |= {"reimpact_peak_fine": float("nan"), "reimpact_peak_sampled": float("nan"),
                "reimpact_after": float("nan")}
    return out


#: The verdicts a run can get, the worse first (a tie between two of them goes to the worse).
VERDICTS = ("unstable", "sustained oscillation", "no contact", "stable")


#: z of the two-sided 95 % interval.
Z95 = 1.959963984540054


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a proportion: k successes of n trials,
    95 % by default (Wilson 1927). n = 0 gives (0, 1)."""
    if n <= 0:
        return 0.0, 1.0
    ph = k / n
    den = 1.0 + z * z / n
    mid = (ph + z * z / (2 * n)) / den
    half = z * math.sqrt(ph * (1.0 - ph) / n + z * z / (4 * n * n)) / den
    return max(0.0, mid - half), min(1.0, mid + half)


def cell_verdict(counts: dict[str, int]) -> str:
    """The one rule for a cell's word verdict, used by the study, the
    analysis and the reports: **stable** when more than half of its seeds
    are stable (a tie is not stable); otherwise the most common of the other
    verdicts, a tie going to the worse (unstable, then sustained
    oscillation, then no contact)."""
    n = sum(counts.values())
    if counts.get("stable", 0) * 2 > n:
        return "stable"
    rest = [v for v in VERDICTS if v != "stable"]
    return max(rest, key=lambda v: (counts.get(v, 0), -rest.index(v)))


def fractions_differ(a: dict[str, Any], b: dict[str, Any]) -> bool:
    """Whether two cells' fractions of stable seeds differ: their 95 %
    Wilson intervals do not overlap (a difference inside them is no finding)."""
    (alo, ahi), (blo, bhi) = a["fraction_stable_ci"], b["fraction_stable_ci"]
    return bool(ahi < blo or bhi < alo)


def summarize(ms: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """A cell over its seeds: the fraction of seeds in each verdict, the
    fraction stable's 95 % Wilson interval, the word verdict of
    :func:`cell_verdict`, amplitude and steady force median and range (only
    seeds that made contact count)."""
    n = len(ms)
    verdicts = [m["verdict"] for m in ms]
    amp = np.array([m["osc_amplitude"] for m in ms if m["contact"]], dtype=float)
    sf = np.array([m["steady_force"] for m in ms if m["contact"]], dtype=float)

    def stat(a: np.ndarray, f: Callable[[np.ndarray], Any]) -> float:
        return float(f(a)) if a.size else float("nan")

    counts = {v: verdicts.count(v) for v in VERDICTS}
    frac = {v: c / n if n else float("nan") for v, c in counts.items()}
    return {"seeds": n, "stable_seeds": counts["stable"], "fraction_stable": frac["stable"],
            "fraction_stable_ci": list(wilson_interval(counts["stable"], n)),
            "fraction_oscillating": frac["sustained oscillation"],
            "fraction_unstable": frac["unstable"], "fraction_no_contact": frac["no contact"],
            "verdict": cell_verdict(counts),
            "osc_amplitude_median": stat(amp, np.median), "osc_amplitude_min": stat(amp, np.min),
            "osc_amplitude_max": stat(amp, np.max), "steady_force_median": stat(sf, np.median),
            "steady_force_min": stat(sf, np.min), "steady_force_max": stat(sf, np.max)}


def run_contact(name: str | Contender, k_env: float, cs: ContactSetup | None = None, seed: int | None = None,
                **overrides: Any) -> SimResult:
    """One approach-and-hold run of a contender (or one of the old names in
    CONTROLLERS) on a wall of stiffness k_env (N/m), with ``simulate``."""
    cs = cs or ContactSetup()
    c = CONTROLLERS[name] if isinstance(name, str) else name
    p = ActuatorParams()
    kw: dict[str, Any] = {"duration": cs.run_duration(k_env), "dt_control": cs.dt_control, "substeps": cs.substeps,
                          "wall": cs.wall(k_env), "state": cs.start_state(p), "valve_time_constant":
                          cs.valve_time_constant, "sensors": Sensors(**{**cs.sensors, **(
                              {} if seed is None else {"seed": seed})})}
    kw |= build(c, cs, p, k_env)
    kw |= overrides
    ctrl = kw.pop("controller")
    r = simulate(p, ctrl, **kw)
    return SimResult._from_core({**r.arrays(), "final_state": r.final_state}, r.dt_control,
                                meta={"controller": c.name, "k_env": k_env, "wall": kw["wall"]})
