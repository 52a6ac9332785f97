"""Contact stability on a stiff wall: which mechanism gives stability, and
what the second valve (the stiffness degree of freedom) buys.

The paper (Sec. I, VIII) claims that controlling stiffness and force
independently, with two 3-way valves, removes the contact instability of
stiffness and impedance control: the contact force becomes an exogenous
input instead of a high-gain position feedback through the wall. This
module tests that claim against the strongest fair alternatives, one
change at a time, on a simulated bench with the imperfections a real one
has, and runs the analysis that predicts its verdicts
(:mod:`pneuctl.contact_analysis`).

The task: start at rest 40 mm before the stroke's end, approach a
unilateral wall at a set speed, make contact, hold F_c. The bench: the
Table 1 actuator, a 1 kHz controller with one sample of computation
delay, 1.6 ms valve spool lag, noisy and quantized pressure transducers, a
1 µm encoder with a filtered-difference velocity estimate, a noisy load
cell, a 50 µs plant step. The wall's damping is a damping ratio of the mass
on the wall, ``B_env = 2 ζ_env sqrt(K_env M)``; ζ_env = 0.1 and a nearly
undamped 0.01 are both run. Every cell is run with several noise seeds.

Contenders (every one on the same plant and sensors, approaching at the
same speed, and offered the same advantages: the contact detection on the
load cell that switches the damping off, and, for the impedance law, the
knowledge of K_env):

- the **exogenous law** ``F_d = F_c - w B_d v̂`` (the paper's: F_c is an
  exogenous input; B_d sets the approach speed v_a = F_c/(B_d + B)), on two
  3-way valves with the stiffness tracked at 3, 6 or 12 kN/m or held at
  the minimum or the maximum of the feasible band, and on one 4-way valve
  (the same law, one control degree of freedom);
- the **impedance law** ``F_d = K_d (x_0 - x̂) + w B_d (ẋ_0 - v̂) + k_f (F_c -
  F_meas)`` (An and Hollerbach's setting, K_d = 6 kN/m, the exogenous law's B_d),
  with x_0 placed for a rigid wall or for the known K_env, with and without
  explicit force feedback (k_f = 0, 1);
- an explicit **PI force controller on the load cell**: the exogenous law
  plus k_p e + k_i ∫e, e = F_c - F_meas, in contact only (gains tuned
  here: the largest that stay stable);
- each with the damping **released** in contact (w = 0 once the load cell
  reads F_c) or **kept** (w = 1).

Metrics on the true wall force F_env: steady oscillation amplitude (half
the peak-to-peak over the last 0.5 s) and mean; the same amplitude of the
actuator force (Eq. (1)); settling time to ±5 %;
contact losses; the first impact's peak and the largest re-impact's, both
at the samples and at the plant's fine steps. Verdict (on the larger of the
wall's and the actuator's amplitudes: a limit cycle of the actuator that a
soft wall filters out is not stable): **stable** when the steady amplitude
is below max(5 % of F_c, 0.5 N) and no contact is lost in the last second;
**unstable** when contact is lost in the last second or the amplitude
grows: a line through log(amplitude) in eight 0.25 s windows ending at the
run's end (from 0.5 s after first contact) rises by more than 1.5x over
them, its slope is more than 3 standard errors above zero (the windows'
own scatter: a stationary ripple from sensor noise wanders from window to
window without a trend) and the last 0.5 s stand above the cell's noise
floor (the amplitude, 3 σ, that the sensors' noise alone drives through
the cell's linearised loop, :func:`noise_floor`; where the analysis cannot
give one, the trend alone decides); **sustained oscillation** otherwise. A cell is reported as the fraction of its seeds
stable with its 95 % Wilson interval; its word verdict has one rule,
used by the study, the analysis and every report: **stable** when more
than half of its seeds are stable (a tie is not), else the most common of
the other verdicts (a tie to the worse). Two contenders differ on a cell
only where their intervals do not overlap. Amplitudes are the median and
range over seeds.

Every law has the same B_d = F_c/v_a - B (987 N s/m), in free space and,
when kept, in contact. The rate sweep runs with the 1 kHz boundary layers
(fixed gains) and retuned (boundary layers scaled with the period, the same
k T / phi), the rate and valve-lag sweeps at both ζ_env.
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np

from . import _core, _json
from ._core import (
    ActuatorParams,
    ContactForceLaw,
    FourWayForceController,
    ImpedanceLaw,
    Reference,
    Sensors,
    SlidingModeController,
)
from .sim import SimResult, simulate, simulate_batch
from .sweep import _integer

__all__ = [
    "CONTROLLERS",
    "K_GRID",
    "ContactSetup",
    "Contender",
    "ablation_contenders",
    "contact_metrics",
    "impact_metrics",
    "impact_peak",
    "run_cells",
    "run_contact",
    "run_study",
    "summarize",
    "verdict",
    "write_study",
]

#: Wall stiffnesses of the study, N/m: a 1-3-10 grid (labels are the values).
K_GRID = (1e3, 3e3, 1e4, 3e4, 1e5, 3e5, 1e6, 3e6, 1e7)
#: Most noise seeds per cell (10 make the full study, ~3 min of CPU; the command line has the same bound).
SEEDS_MAX = 1_000
#: The reduced grid of ``--quick`` (a smoke test: two walls, two seeds).
QUICK_GRID = (1e4, 3e6)
#: Walls of the impact study, down to the actuator's own stiffness (~3-12 kN/m) and below.
IMPACT_GRID = (1e2, 3e2, 1e3, 3e3, 1e4, 3e4, 1e5, 3e5, 1e6, 3e6, 1e7)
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
        parts = [self.law, self.valves.replace(" ", ""), _stiffness_tag(self.stiffness), self.damping]
        if self.law == "impedance":
            parts += [f"x0={self.x0}", f"kf={self.k_f:g}"]
        if self.law == "pi":
            parts += [f"kp={self.k_p:g}", f"ki={self.k_i:g}"]
        return "|".join(parts)

    @property
    def label(self) -> str:
        """A short human-readable label."""
        valves = "4-way" if self.valves == "4-way" else f"3-way, K {_stiffness_tag(self.stiffness)}"
        law = {"exogenous": "exogenous F_c",
               "impedance": f"impedance, x0 {self.x0}, k_f {self.k_f:g}",
               "pi": f"PI on load cell ({self.k_p:g}, {self.k_i:g}/s)"}[self.law]
        return f"{law}; {valves}; damping {self.damping}"


def _stiffness_tag(s: str | float) -> str:
    return s if isinstance(s, str) else f"{s / 1e3:g}k"


#: The four contenders of the first study, by their old names (kept for the CLI and the tests).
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


def ablation_contenders(pi_gains: tuple[float, float] = (0.05, 5.0)) -> list[Contender]:
    """The ablation, one change at a time: the exogenous law on every valve
    and stiffness setting; the impedance law (rigid / known x_0, k_f 0 / 1)
    and the PI law on both valve sets at 6 kN/m; each with the damping
    released and kept."""
    out = []
    for damping in ("released", "kept"):
        for valves, stiffness in STIFFNESS_SETTINGS:
            out.append(Contender("exogenous", valves, stiffness, damping))
        for x0 in ("rigid", "known"):
            for k_f in (0.0, 1.0):
                for valves, stiffness in (("4-way", "4-way"), ("3-way x2", 6000.0)):
                    out.append(Contender("impedance", valves, stiffness, damping, x0=x0, k_f=k_f))
        for valves, stiffness in (("4-way", "4-way"), ("3-way x2", 6000.0)):
            out.append(Contender("pi", valves, stiffness, damping, k_p=pi_gains[0], k_i=pi_gains[1]))
    return out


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
        raise _core.InputError(f"unknown contact law {c.law!r}: expected exogenous, impedance or pi")
    return {"controller": ctrl, "force_law": law, "k_ref": k_ref}


# ------------------------------------------------------------------------------------------------ metrics

#: Windows of the growth test: their length, s, and how many, ending at the run's end.
GROWTH_WINDOW = 0.25
GROWTH_WINDOWS = 8
#: A trend counts as growth when the amplitude grows by this factor over the windows' span ...
GROWTH_FACTOR = 1.5
#: ... and the fitted slope stands this many standard errors above zero (the windows' own scatter).
GROWTH_T = 3.0


def verdict(a_last: float, grows: bool, lost_contact_late: bool, f_c: float) -> str:
    """'stable', 'sustained oscillation' or 'unstable' (thresholds in the
    module doc): ``a_last`` the steady amplitude (N), ``grows`` the growth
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
    """Metrics of one run from its time and wall-force samples (see the
    module doc). With ``f_act`` (the actuator force, Eq. (1)) the verdict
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


def noise_floor(c: Contender, cs: ContactSetup, k_env: float) -> float | None:
    """The cell's noise floor, N: the steady amplitude (3 σ) of the wall
    force and of the actuator force, the larger, that the sensors' noise
    alone drives through the linearised loop of contender ``c`` on this
    wall (:func:`pneuctl.contact_analysis.noise_response`); None where the
    analysis cannot say (the loop predicted unstable, the operating point
    out of reach, or scipy missing), and the growth test then stands on the
    trend alone. Moving walls (the disturbance study) have no floor here."""
    try:
        from .contact_analysis import config_for, noise_response

        nr = noise_response(config_for(c, cs), k_env, cs.zeta_env, cs.sensors)
    except (ImportError, ValueError, ArithmeticError, np.linalg.LinAlgError):
        return None
    return float(max(nr.contact_amplitude, 3.0 * nr.actuator_std))


def _floor(cache: dict[tuple[Contender, str, float], float | None], c: Cell) -> float | None:
    """A cell's noise floor, computed once per contender, setup and wall (the
    seeds share it); a moving wall has none."""
    if c.motion != (0.0, 0.0):
        return None
    key = (c.contender, repr(c.cs), c.k_env)
    if key not in cache:
        cache[key] = noise_floor(c.contender, c.cs, c.k_env)
    return cache[key]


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


# ------------------------------------------------------------------------------------------------ runs

@dataclass(frozen=True)
class Cell:
    """One run: a contender on a wall with a seed, on a setup."""

    contender: Contender
    k_env: float
    seed: int
    cs: ContactSetup
    motion: tuple[float, float] = (0.0, 0.0)   # wall motion (amplitude m, freq Hz)


def run_cells(cells: Sequence[Cell], progress: Callable[[int, int], None] | None = None,
              chunk_samples: int = 500_000, keep_trace: Callable[[int], bool] | None = None
              ) -> list[dict[str, Any]]:
    """Run every cell with simulate_batch (runs sharing a controller period
    and duration in one call, in chunks of at most ``chunk_samples``
    recorded samples: a chunk's traces, every channel at every sample, are
    held at once, about 0.2 GB per 5e5 samples); for each, the contact
    metrics, the impact metrics and, where ``keep_trace(i)`` (default: every
    cell), the run's trace (``trace``: t, f, f_env, f_env_peak,
    contact_losses, v, x, k, copied out of the batch so that its other
    channels are freed with it)."""
    p = ActuatorParams()
    out: list[dict[str, Any] | None] = [None] * len(cells)
    floors: dict[tuple[Contender, str, float], float | None] = {}
    groups: dict[tuple[float, float, float], list[int]] = {}
    for i, c in enumerate(cells):
        groups.setdefault((c.cs.dt_control, c.cs.run_duration(c.k_env), c.cs.plant_step), []).append(i)
    done = 0
    for (dt_control, duration, _), idx in groups.items():
        chunk = max(1, int(chunk_samples // max(1.0, duration / dt_control)))
        for start in range(0, len(idx), chunk):
            part = idx[start:start + chunk]
            kws = [build(cells[i].contender, cells[i].cs, p, cells[i].k_env) for i in part]
            walls = np.array([[*cells[i].cs.wall(cells[i].k_env), *cells[i].motion] for i in part])
            cs0 = cells[part[0]].cs
            b = simulate_batch(
                p, [k["controller"] for k in kws], force_law=[k["force_law"] for k in kws],
                k_ref=[k["k_ref"] for k in kws], walls=walls,
                sensors=[Sensors(**{**cells[i].cs.sensors, "seed": cells[i].seed}) for i in part],
                valve_time_constant=np.array([cells[i].cs.valve_time_constant for i in part]),
                states=np.array([cells[i].cs.start_state(p) for i in part]),
                duration=cs0.run_duration(cells[part[0]].k_env), dt_control=cs0.dt_control, substeps=cs0.substeps)
            for j, i in enumerate(part):
                c = cells[i]
                r = {k: b.arrays[k][j] for k in ("t", "f", "f_env", "f_env_peak", "contact_losses", "v", "x", "k")}
                m = contact_metrics(r["t"], r["f_env"], c.cs.f_c, r["v"], r["f"],
                                    _floor(floors, c))
                m |= impact_metrics(r, c.k_env, p.mass, c.cs.dt_control)
                if keep_trace is None or keep_trace(i):
                    m["trace"] = {k: v.copy() for k, v in r.items()}
                out[i] = m
            done += len(part)
            if progress:
                progress(done, len(cells))
    return [m for m in out if m is not None]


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


def _seeds(n: int) -> list[int]:
    return [1000 + 7919 * i for i in range(n)]


class _Progress:
    """Progress lines on stderr: phase, runs done, elapsed."""

    def __init__(self, quiet: bool) -> None:
        self.quiet = quiet
        self.t0 = time.perf_counter()

    def phase(self, name: str) -> Callable[[int, int], None]:
        t1 = time.perf_counter()
        last = [-math.inf]

        def say(done: int, total: int) -> None:
            now = time.perf_counter()
            if not self.quiet and (now - last[0] >= 5.0 or done == total):
                last[0] = now
                print(f"  {name}: {done}/{total} runs, {time.perf_counter() - t1:.1f} s "
                      f"(study {time.perf_counter() - self.t0:.0f} s)", file=sys.stderr, flush=True)
        return say

    def say(self, msg: str) -> None:
        if not self.quiet:
            print(msg, file=sys.stderr, flush=True)


def _grid_runs(contenders: Sequence[Contender], k_envs: Sequence[float], setups: Sequence[ContactSetup],
               n_seeds: int, progress: Callable[[int, int], None] | None) -> list[dict[str, Any]]:
    """Every contender x setup x feasible wall x seed, summarised per cell."""
    cells, keys = [], []
    for c in contenders:
        for cs in setups:
            for k in k_envs:
                if not cs.feasible(k):
                    continue
                for s in _seeds(n_seeds):
                    cells.append(Cell(c, k, s, cs))
                keys.append((c, cs, k))
    # Only the first seed's trace is kept (the plots draw it): a full study
    # holds thousands of runs.
    ms = run_cells(cells, progress, keep_trace=lambda i: i % n_seeds == 0)
    rows, i = [], 0
    for c, cs, k in keys:
        part = ms[i:i + n_seeds]
        i += n_seeds
        rows.append({"contender": c, "cs": cs, "k_env": k, "summary": summarize(part), "runs": part})
    return rows


# ------------------------------------------------------------------------------------------------ the study parts

#: The PI gains tried, (k_p, k_i 1/s).
PI_GRID = ((0.0, 1.0), (0.0, 3.0), (0.0, 10.0), (0.0, 30.0), (0.03, 3.0), (0.1, 3.0), (0.1, 0.0), (0.3, 0.0),
           (1.0, 0.0))


def pi_tuning(k_envs: Sequence[float], n_seeds: int, progress: _Progress,
              grid: Sequence[tuple[float, float]] = PI_GRID) -> dict[str, Any]:
    """The PI baseline's gains: each (k_p, k_i) on every wall at both ζ_env;
    the chosen pair is the one stable on the most cells, ties to the larger
    integral gain (the most force-feedback action that stays stable)."""
    cs = ContactSetup()
    rows = _grid_runs([Contender("pi", "3-way x2", 6000.0, "released", k_p=kp, k_i=ki) for kp, ki in grid],
                      k_envs, [ContactSetup(zeta_env=z) for z in ZETAS], n_seeds, progress.phase("PI tuning"))
    table = []
    for kp, ki in grid:
        mine = [r for r in rows if (r["contender"].k_p, r["contender"].k_i) == (kp, ki)]
        stable = [r["k_env"] for r in mine if r["summary"]["verdict"] == "stable"]
        errs = [abs(r["summary"]["steady_force_median"] - cs.f_c) for r in mine
                if r["summary"]["verdict"] == "stable"]
        table.append({"k_p": kp, "k_i": ki, "walls_stable": len(stable), "walls": len(mine),
                      "worst_steady_error_where_stable": max(errs) if errs else float("nan")})
    best = max(table, key=lambda r: (r["walls_stable"], r["k_i"], r["k_p"]))
    return {"grid": table, "chosen": (best["k_p"], best["k_i"]),
            "rule": "the gains stable (in more than half the seeds) on the most walls x ζ_env, ties to the larger "
                    "k_i, then k_p"}


def ablation(k_envs: Sequence[float], n_seeds: int, pi_gains: tuple[float, float], progress: _Progress
             ) -> list[dict[str, Any]]:
    """Every contender of :func:`ablation_contenders` on every wall at both ζ_env."""
    setups = [ContactSetup(zeta_env=z) for z in ZETAS]
    return _grid_runs(ablation_contenders(pi_gains), k_envs, setups, n_seeds, progress.phase("ablation"))


def _lockin(t: np.ndarray, y: np.ndarray, f: float) -> float:
    """Peak-to-peak of y's component at frequency f (least squares on sin, cos and an offset)."""
    a = np.column_stack([np.cos(2 * np.pi * f * t), np.sin(2 * np.pi * f * t), np.ones_like(t)])
    co, *_ = np.linalg.lstsq(a, y, rcond=None)
    return float(2.0 * math.hypot(co[0], co[1]))


def disturbance(freqs: Sequence[float], walls: Sequence[tuple[float, float]], n_seeds: int, progress: _Progress
                ) -> list[dict[str, Any]]:
    """The wall moving as x_w0 + a sin(2 pi f t) under a held contact, for
    every stiffness setting: the ripple (peak to peak at f, over the last
    2 s) of the actuator force (Eq. (1), from the true pressures) and of the
    contact force, the piston's motion and the air spring's share K x."""
    cs = ContactSetup(duration=4.0)
    cells = []
    for k_env, a in walls:
        for valves, stiffness in STIFFNESS_SETTINGS:
            for f in freqs:
                for s in _seeds(n_seeds):
                    cells.append(Cell(Contender("exogenous", valves, stiffness, "released"), k_env, s, cs, (a, f)))
    ms = run_cells(cells, progress.phase("disturbance"))
    rows = []
    for i in range(0, len(cells), n_seeds):
        c = cells[i]
        vals: dict[str, list[float]] = {k: [] for k in ("act", "con", "act_raw", "con_raw", "x", "k", "lost")}
        for m in ms[i:i + n_seeds]:
            r = m["trace"]
            sel = r["t"] >= 2.0
            t = r["t"][sel]
            vals["act"].append(_lockin(t, r["f"][sel], c.motion[1]))
            vals["con"].append(_lockin(t, r["f_env"][sel], c.motion[1]))
            vals["act_raw"].append(float(np.ptp(r["f"][sel])))
            vals["con_raw"].append(float(np.ptp(r["f_env"][sel])))
            vals["x"].append(_lockin(t, r["x"][sel], c.motion[1]))
            vals["k"].append(float(np.median(r["k"][sel])))
            vals["lost"].append(float(np.sum(r["contact_losses"][sel])))
        med = {k: float(np.median(v)) for k, v in vals.items()}
        rows.append({"controller": "exogenous", "valves": c.contender.valves,
                     "stiffness": _json_stiffness(c.contender.stiffness), "k_env": c.k_env, "freq_hz": c.motion[1],
                     "amplitude_m": c.motion[0], "actuator_force_ripple": med["act"],
                     "contact_force_ripple": med["con"], "actuator_force_ripple_raw": med["act_raw"],
                     "contact_force_ripple_raw": med["con_raw"], "piston_ripple_m": med["x"],
                     "stiffness_measured": med["k"], "air_spring_ripple": med["k"] * med["x"],
                     "contact_lost": med["lost"] > 0, "seeds": n_seeds})
    return rows


def _json_stiffness(s: str | float) -> str | float:
    return s if isinstance(s, str) else float(s)


def impacts(k_envs: Sequence[float], n_seeds: int, progress: _Progress) -> list[dict[str, Any]]:
    """Approach and impact on walls from below the actuator's own stiffness
    to 1e7 N/m, every stiffness setting (ζ_env = 0.1). On soft walls F_c is
    lowered so that its penetration F_c/K_env fits the stroke (at most 35
    mm): F_c = min(50 N, 0.035 m x K_env)."""
    p = ActuatorParams()
    cells = []
    for k in k_envs:
        cs = ContactSetup(f_c=min(50.0, 0.035 * k))
        for valves, stiffness in STIFFNESS_SETTINGS:
            for s in _seeds(n_seeds):
                cells.append(Cell(Contender("exogenous", valves, stiffness, "released"), k, s, cs))
    ms = run_cells(cells, progress.phase("impacts"), keep_trace=lambda i: False)
    rows = []
    for i in range(0, len(cells), n_seeds):
        c = cells[i]
        part = ms[i:i + n_seeds]
        v = float(np.median([m["v_impact"] for m in part]))
        push = float(np.median([m["push_at_impact"] for m in part]))
        # The momentum picture holds for an impact shorter than the force loop's reaction (half a wall period
        # under 15 ms); on softer walls the actuator's force rises to F_c during the "impact".
        fast = math.pi * math.sqrt(p.mass / c.k_env) < 0.015
        pred = impact_peak(v, c.k_env, p.mass, c.cs.zeta_env, push) if fast else float("nan")
        med = {k: float(np.nanmedian([m[k] for m in part])) if any(np.isfinite(m[k]) for m in part)
               else float("nan") for k in ("impact_peak_fine", "impact_peak_sampled", "reimpact_peak_fine",
                                           "reimpact_peak_sampled", "reimpact_after")}
        rows.append({"valves": c.contender.valves, "stiffness": _json_stiffness(c.contender.stiffness),
                     "k_env": c.k_env, "f_c": c.cs.f_c, "v_impact": v, "push_at_impact": push,
                     "predicted_impact_peak": pred, **med,
                     "bounces_median": float(np.median([m["bounces_fine"] for m in part])),
                     "bounces_max": int(max(m["bounces_fine"] for m in part)),
                     "verdict": summarize(part)["verdict"], "seeds": n_seeds})
    return rows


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
#: The wall damping ratios each sweep runs at: the rate and lag sweeps at both (ζ_env 0.01 holds the
#: knife-edge cells), the others at 0.1.
SWEEP_ZETAS: dict[str, tuple[float, ...]] = {"rate_hz": ZETAS, "rate_hz_retuned": ZETAS,
                                             "valve_time_constant_ms": ZETAS, "f_c_n": (0.1,),
                                             "approach_speed_m_s": (0.1,)}
QUICK_SWEEPS = {"rate_hz": (500.0, 1000.0), "rate_hz_retuned": (500.0,), "valve_time_constant_ms": (1.6, 5.0),
                "f_c_n": (20.0, 100.0), "approach_speed_m_s": (0.02, 0.2)}


def sweep_setup(var: str, value: float, zeta_env: float = 0.1) -> ContactSetup:
    """The setup of one sweep cell: ``var`` at ``value`` on a wall damped at ζ_env."""
    return SWEEPS[var][1](ContactSetup(zeta_env=zeta_env), value)


def sweeps(k_envs: Sequence[float], n_seeds: int, contenders: Sequence[Contender], values: dict[str, Sequence[float]],
           progress: _Progress) -> dict[str, list[dict[str, Any]]]:
    """Each swept variable on the wall grid at its ζ_env (SWEEP_ZETAS), every
    seed, for each contender."""
    out: dict[str, list[dict[str, Any]]] = {}
    for var, vals in values.items():
        keys = [(v, z) for z in SWEEP_ZETAS[var] for v in vals]
        setups = [sweep_setup(var, v, z) for v, z in keys]
        rows = _grid_runs(contenders, k_envs, setups, n_seeds, progress.phase(f"sweep {var}"))
        out[var] = []
        for r in rows:
            v, z = keys[setups.index(r["cs"])]
            s = r["summary"]
            out[var].append({var: v, "zeta_env": z, "controller": r["contender"].name, "k_env": r["k_env"], **{
                k: s[k] for k in ("seeds", "stable_seeds", "fraction_stable", "fraction_stable_ci",
                                  "fraction_oscillating", "fraction_unstable", "fraction_no_contact",
                                  "osc_amplitude_median", "osc_amplitude_min", "osc_amplitude_max",
                                  "steady_force_median", "verdict")}})
    return out


def lowest_stable_rate(sweep_rows: dict[str, list[dict[str, Any]]], controller: str, zeta_env: float,
                       retuned: bool) -> float | None:
    """The lowest controller rate, Hz, at which ``controller`` is stable
    (:func:`cell_verdict`) on every wall at ζ_env, with the 1 kHz gains or
    retuned (1 kHz itself counts for both); None when no rate tried is."""
    rows = [r for r in sweep_rows.get("rate_hz", []) if r["controller"] == controller
            and r["zeta_env"] == zeta_env and (not retuned or r["rate_hz"] == 1000.0)]
    if retuned:
        rows += [{**r, "rate_hz": r["rate_hz_retuned"]} for r in sweep_rows.get("rate_hz_retuned", [])
                 if r["controller"] == controller and r["zeta_env"] == zeta_env]
    rates = sorted({r["rate_hz"] for r in rows})
    ok = [f for f in rates if all(r["verdict"] == "stable" for r in rows if r["rate_hz"] == f)]
    return ok[0] if ok else None


def k_f_sweep(k_envs: Sequence[float], n_seeds: int, progress: _Progress,
              gains: Sequence[float] = (0.0, 0.03, 0.1, 0.3, 1.0, 3.0)) -> list[dict[str, Any]]:
    """The impedance law's force-feedback gain k_f on every wall (x_0 for
    the known K_env, damping released: the strongest form), ζ_env = 0.1."""
    cs = ContactSetup()
    rows = _grid_runs([replace(STRONGEST_BASELINE, k_f=g) for g in gains], k_envs, [cs], n_seeds,
                      progress.phase("k_f sweep"))
    return [{"k_f": r["contender"].k_f, "k_env": r["k_env"], **r["summary"]} for r in rows]


def substep_check(k_env: float = 1e7, cs: ContactSetup | None = None) -> dict[str, dict[str, float]]:
    """Metrics at 50 and 25 µs plant steps on the stiffest wall: how much
    the plant step changes the answer."""
    cs = cs or ContactSetup()
    out = {}
    for name in ("proposed", "impedance_force_feedback"):
        row = {}
        for step in (cs.plant_step, cs.plant_step / 2):
            csx = replace(cs, plant_step=step)
            r = run_contact(name, k_env, csx)
            m = contact_metrics(r.t, r.f_env, cs.f_c, r.v)
            im = impact_metrics({k: getattr(r, k) for k in ("f_env_peak", "f_env", "contact_losses", "v")},
                                k_env, ActuatorParams().mass, cs.dt_control)
            tag = f"{step * 1e6:g}us"
            row[f"steady_force@{tag}"] = m["steady_force"]
            row[f"osc_amplitude@{tag}"] = m["osc_amplitude"]
            row[f"impact_peak_fine@{tag}"] = im["impact_peak_fine"]
        out[name] = row
    return out


# ------------------------------------------------------------------------------------------------ the whole study

def run_study(quick: bool = False, quiet: bool = False, seeds: int | None = None,
              k_envs: Sequence[float] | None = None) -> dict[str, Any]:
    """Every part of the study (see the module doc); ``quick`` runs a reduced
    grid (2 walls, 2 seeds, fewer sweep values and frequencies)."""
    if seeds is not None:
        seeds = _integer(seeds, "seeds", 1, SEEDS_MAX)
    prog = _Progress(quiet)
    cpu0, mach = time.process_time(), machine()
    k_envs = tuple(k_envs) if k_envs is not None else (QUICK_GRID if quick else K_GRID)
    n = seeds if seeds is not None else (2 if quick else 10)
    prog.say(f"contact study: {len(k_envs)} walls x {n} seeds{' (quick)' if quick else ''}")
    tuning = pi_tuning(k_envs, max(1 if quick else 2, n // 3), prog)
    abl = ablation(k_envs, n, tuning["chosen"], prog)
    freqs = (2.0, 20.0, 200.0) if quick else (1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 400.0)
    dist_walls = ((1e5, 5e-5),) if quick else ((1e4, 5e-4), (1e5, 5e-5), (1e6, 5e-6))
    dist = disturbance(freqs, dist_walls, 1 if quick else 3, prog)
    imp = impacts((1e3, 1e5, 1e7) if quick else IMPACT_GRID, 2 if quick else 5, prog)
    values: dict[str, Sequence[float]] = dict(QUICK_SWEEPS) if quick else {k: v[0] for k, v in SWEEPS.items()}
    # The sweeps run half the ablation's seeds (at least 2): they cover 2x more cells (the rate and lag sweeps at
    # both ζ_env, the rate retuned) in the same compute.
    n_sweep = max(2, n // 2)
    sw = sweeps(k_envs, n_sweep, (CONTROLLERS["proposed"], STRONGEST_BASELINE), values, prog)
    kf = k_f_sweep(k_envs, max(1 if quick else 2, n // 3), prog)
    study = {"quick": quick, "seeds": n, "sweep_seeds": n_sweep, "k_env": list(k_envs), "setup": asdict(ContactSetup()),
             "pi_tuning": tuning, "ablation_rows": abl, "disturbance": dist, "impacts": imp, "sweeps": sw,
             "k_f_sweep": kf, "elapsed_s": time.perf_counter() - prog.t0}
    try:
        from . import contact_analysis
    except ImportError:  # pragma: no cover - the module ships with the package
        contact_analysis = None  # type: ignore[assignment]
    if contact_analysis is not None:
        prog.say("  analysis: linearised sampled-data loops")
        study["analysis"] = analyse(study)
    study["elapsed_s"] = time.perf_counter() - prog.t0
    study["cpu_s"] = time.process_time() - cpu0
    study["machine"] = mach
    return study


def analyse(study: dict[str, Any]) -> dict[str, Any]:
    """Predicted verdicts of the linear analysis for the simulated cells, the
    agreement, and the predicted boundaries (filled in by
    :mod:`pneuctl.contact_analysis`)."""
    from .contact_analysis import study_predictions

    return study_predictions(study)


# ------------------------------------------------------------------------------------------------ report

def _ablation_json(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    out = []
    for r in rows:
        c, s = r["contender"], r["summary"]
        out.append({"controller": c.law if c.law != "impedance" else f"impedance (x0 {c.x0}, k_f {c.k_f:g})",
                    "contender": c.name, "valves": c.valves, "stiffness": _json_stiffness(c.stiffness),
                    "damping": c.damping, "k_env": r["k_env"], "zeta_env": r["cs"].zeta_env,
                    "verdict": s["verdict"], "osc_amplitude": s["osc_amplitude_median"],
                    "steady_force": s["steady_force_median"], **{k: s[k] for k in (
                        "seeds", "stable_seeds", "fraction_stable", "fraction_stable_ci", "fraction_oscillating",
                        "fraction_unstable",
                        "osc_amplitude_min", "osc_amplitude_max", "steady_force_min", "steady_force_max")}})
    return out


def _legacy_studies(rows: Sequence[dict[str, Any]], k_envs: Sequence[float]) -> dict[str, Any]:
    """The first study's layout: per ζ_env, the old four contenders' metrics
    (of the first seed) per wall."""
    out: dict[str, Any] = {}
    for z in ZETAS:
        res = {}
        for name, c in CONTROLLERS.items():
            mine = {r["k_env"]: r for r in rows if r["contender"] == c and r["cs"].zeta_env == z}
            res[name] = [{k: v for k, v in mine[k]["runs"][0].items() if k != "trace"} for k in k_envs if k in mine]
        out[f"zeta_env = {z:g}"] = {"setup": asdict(ContactSetup(zeta_env=z)), "k_env": list(k_envs),
                                    "results": res}
    return out


def _cell(rows: Sequence[dict[str, Any]], c: Contender, k: float, z: float) -> dict[str, Any] | None:
    for r in rows:
        if r["contender"] == c and r["k_env"] == k and r["cs"].zeta_env == z:
            return r["summary"]  # type: ignore[no-any-return]
    return None


def machine() -> dict[str, Any]:
    """The machine a study ran on: CPU model (``lscpu``'s model name, from
    /proc/cpuinfo), logical CPUs and the 1-minute load average when it
    started (other work competes for the CPUs: wall time is not CPU time)."""
    model = "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        load = os.getloadavg()[0]
    except OSError:
        load = float("nan")
    return {"cpu": model, "cpus": os.cpu_count() or 1, "load_avg_1min": load}


def _time_line(study: dict[str, Any]) -> str:
    m = study.get("machine")
    if not m or "cpu_s" not in study:
        return f"Study time {study['elapsed_s']:.0f} s."
    return (f"Study time {study['elapsed_s']:.0f} s wall, {study['cpu_s']:.0f} s CPU (this process, every thread) on "
            f"{m['cpus']} x {m['cpu']}, load average {m['load_avg_1min']:.1f} when it started.")


def _fk(k: float) -> str:
    return f"{k:.3g}"


def _frac(s: dict[str, Any]) -> str:
    """A cell's stable seeds as 'k/n (lo-hi %)': the fraction and its 95 % Wilson interval."""
    lo, hi = s["fraction_stable_ci"]
    return f"{s['stable_seeds']}/{s['seeds']} seeds stable, 95 % interval {lo * 100:.0f}-{hi * 100:.0f} %"


def _where(cells: Sequence[tuple[float, float, dict[str, Any]]]) -> str:
    return "; ".join(f"K_env {_fk(k)} at ζ {z:g} ({_frac(s)})" for k, z, s in cells)


def compare_cells(rows: Sequence[dict[str, Any]], a: Contender, b: Contender, ks: Sequence[float]
                  ) -> dict[str, Any]:
    """Two contenders cell by cell (walls x ζ_env) by their fractions of
    stable seeds: ``cells`` compared, ``separate`` the cells where the 95 %
    Wilson intervals do not overlap as (K_env, ζ, a's summary, b's summary),
    ``a_better`` / ``b_better`` those of them where a's / b's fraction is the
    larger, ``amplitude_gap`` the largest difference of median amplitudes, N."""
    pairs = [(k, z, sa, sb) for z in ZETAS for k in ks
             if (sa := _cell(rows, a, k, z)) is not None and (sb := _cell(rows, b, k, z)) is not None]
    sep = [(k, z, sa, sb) for k, z, sa, sb in pairs if fractions_differ(sa, sb)]
    gaps = [abs(sa["osc_amplitude_median"] - sb["osc_amplitude_median"]) for _, _, sa, sb in pairs
            if np.isfinite(sa["osc_amplitude_median"]) and np.isfinite(sb["osc_amplitude_median"])]
    return {"cells": len(pairs), "separate": sep,
            "a_better": [x for x in sep if x[2]["fraction_stable"] > x[3]["fraction_stable"]],
            "b_better": [x for x in sep if x[3]["fraction_stable"] > x[2]["fraction_stable"]],
            "amplitude_gap": max(gaps) if gaps else float("nan")}


def _separations(cmp: dict[str, Any], na: str, nb: str) -> str:
    return "; ".join(f"K_env {_fk(k)} at ζ {z:g}: {na} {_frac(sa)}, {nb} {_frac(sb)}"
                     for k, z, sa, sb in cmp["separate"])


def findings(study: dict[str, Any]) -> list[str]:
    """The study's findings in plain words, each computed from the runs, so
    that no headline can say more than its table: cells are compared by
    their fractions of stable seeds (a difference counts only where the 95 %
    Wilson intervals separate), and a cell is "stable" by :func:`cell_verdict`."""
    rows, ks = study["ablation_rows"], study["k_env"]
    f_c = ContactSetup().f_c
    out = []
    prop = CONTROLLERS["proposed"]
    four = Contender("exogenous", "4-way", "4-way", "released")
    cmp4 = compare_cells(rows, prop, four, ks)
    not_stable = [(k, z, s) for z in ZETAS for k in ks if (s := _cell(rows, prop, k, z)) and s["verdict"] != "stable"]
    n_prop = sum(1 for z in ZETAS for k in ks if _cell(rows, prop, k, z))
    head = ("**The second valve does not give contact stability; the outer law does.**" if not cmp4["a_better"] else
            "**The second valve gives a higher stable fraction on some walls.**")
    out.append(
        f"{head} The exogenous law's fractions of stable seeds on one 4-way valve and on two 3-way valves are within "
        f"each other's 95 % intervals in {cmp4['cells'] - len(cmp4['separate'])} of {cmp4['cells']} cells (walls x "
        f"ζ_env)" + (f"; they separate at {_separations(cmp4, 'two 3-way', '4-way')}" if cmp4["separate"] else "")
        + f"; median oscillation amplitudes within {cmp4['amplitude_gap']:.2f} N of each other. The proposed "
        f"controller is stable (more than half of its seeds) on {n_prop - len(not_stable)} of {n_prop} cells"
        + (f", not on {_where(not_stable)}" if not_stable else "") + ".")
    strong = STRONGEST_BASELINE
    cmps = compare_cells(rows, prop, strong, ks)
    pairs = [(k, z, b) for z in ZETAS for k in ks if (b := _cell(rows, strong, k, z)) is not None]
    strong_err = max((abs(b["steady_force_median"] - f_c) for _, _, b in pairs if b["verdict"] == "stable"),
                     default=float("nan"))
    head = ("**A classic impedance controller does as well when it is given the same advantages.**"
            if not cmps["a_better"] else
            "**A classic impedance controller given the same advantages does as well on most walls, not all.**")
    out.append(
        f"{head} With x_0 placed for the known K_env, no force feedback, the same B_d and its damping released on "
        f"contact, its fraction of stable seeds is within the proposed's 95 % interval in "
        f"{cmps['cells'] - len(cmps['separate'])} of {cmps['cells']} cells"
        + (f" (they separate at {_separations(cmps, 'proposed', 'impedance')})" if cmps["separate"] else "")
        + f", with a worst steady error of {strong_err:.2f} N where stable. What it needs that the exogenous law "
        "does not is K_env: with x_0 placed for a rigid wall it misses F_c on soft walls by up to "
        + f"{_worst_error(rows, Contender('impedance', '4-way', '4-way', 'released', x0='rigid'), ks, f_c):.1f} N.")
    kf1 = [Contender("impedance", "4-way", "4-way", d, x0=x, k_f=1.0) for d in ("released", "kept")
           for x in ("rigid", "known")]
    first_bad = [min((k for k in ks if (s := _cell(rows, c, k, 0.1)) and s["verdict"] != "stable"), default=None)
                 for c in kf1]
    fb = [k for k in first_bad if k is not None]
    out.append(
        ("**Explicit force feedback through the load cell is what destabilizes.** " if fb else
         "**Explicit force feedback through the load cell stays stable here.** ")
        + "The impedance law with k_f = 1 "
        + (f"loses stability from K_env = {_fk(min(fb))} N/m" if fb else "stays stable")
        + " (ζ_env 0.1) whatever its x_0 and its damping switch: its force term is a position feedback of gain "
        "k_f K_env. " + _pi_sentence(study, rows, ks))
    cs0 = ContactSetup()
    b_d = cs0.approach_damping(ActuatorParams())
    kept = Contender("exogenous", "3-way x2", 6000.0, "kept")
    kept_bad = [(k, z, s) for z in ZETAS for k in ks if (s := _cell(rows, kept, k, z)) and s["verdict"] != "stable"]
    imp_kept = Contender("impedance", "4-way", "4-way", "kept", x0="known", k_f=0.0)
    imp_bad = [(k, z, s) for z in ZETAS for k in ks if (s := _cell(rows, imp_kept, k, z)) and s["verdict"] != "stable"]
    released_too = [1 for k, z, _ in kept_bad if (s := _cell(rows, prop, k, z)) and s["verdict"] != "stable"]
    out.append(
        ("**Keeping the sampled velocity damping in contact destabilizes the stiff walls**: " if kept_bad else
         "**Keeping the sampled velocity damping in contact costs nothing here**: ")
        + f"with the same B_d = {b_d:.0f} N s/m for every law (F_c/v_a - B), the exogenous law with its damping "
        "kept is " + ("stable everywhere" if not kept_bad else "not stable at " + _where(kept_bad))
        + ", where the same law with it released is " + ("stable" if not released_too else "not always stable either")
        + "; the impedance law (x_0 for the known K_env, k_f 0) with it kept is "
        + ("stable everywhere" if not imp_bad else "not stable at " + _where(imp_bad))
        + ". The damping term acts through the delayed, filtered velocity estimate; near the wall mode its phase lag "
        "passes 90° and it pumps energy in (see the analysis).")
    out += _stiffness_findings(study)
    out += _sweep_findings(study)
    if "analysis" in study:
        a = study["analysis"]
        sc = a["scores"]["all"]
        good = np.isfinite(sc["kappa"]) and sc["kappa"] >= 0.6
        out.append(
            (f"**The linear analysis predicts {a['agreement'] * 100:.0f} % of the simulated verdicts**" if good else
             f"**The linear analysis' {a['agreement'] * 100:.0f} % agreement is little above the base rate**")
            + f" ({a['agreeing']} of {a['cells']} cells; always predicting \"{sc['base_verdict']}\" scores "
            f"{sc['base_rate'] * 100:.0f} %): Cohen's kappa {sc['kappa']:.2f}, balanced accuracy "
            f"{sc['balanced_accuracy'] * 100:.0f} %; of its misses {sc['pred_stable_sim_not']} are predicted stable "
            f"and simulated not, {sc['pred_not_sim_stable']} the reverse, {a['min_max_misses']} in the min/max "
            "stiffness modes (whose one-sided open valve the model does not capture)"
            + (f"; in {', '.join(chance)} its agreement is no better than the base rate (kappa <= 0.05)" if (chance := [
                part for part, v in a["scores"].items() if part.startswith(("ablation", "sweep"))
                and not (np.isfinite(v["kappa"]) and v["kappa"] > 0.05)]) else "")
            + ". See the analysis section.")
    return out


def _span(lo: float, hi: float, fmt: str) -> str:
    return fmt.format(lo) if fmt.format(lo) == fmt.format(hi) else f"{fmt.format(lo)}-{fmt.format(hi)}"


def _worst_error(rows: Sequence[dict[str, Any]], c: Contender, ks: Sequence[float], f_c: float) -> float:
    errs = [abs(s["steady_force_median"] - f_c) for z in ZETAS for k in ks
            if (s := _cell(rows, c, k, z)) and s["verdict"] == "stable"]
    return max(errs) if errs else float("nan")


def _pi_sentence(study: dict[str, Any], rows: Sequence[dict[str, Any]], ks: Sequence[float]) -> str:
    kp, ki = study["pi_tuning"]["chosen"]
    c = Contender("pi", "3-way x2", 6000.0, "released", k_p=kp, k_i=ki)
    bad = [k for k in ks if (s := _cell(rows, c, k, 0.1)) and s["verdict"] != "stable"]
    grid = study["pi_tuning"]["grid"]
    unstable_gains = [f"({g['k_p']:g}, {g['k_i']:g}/s)" for g in grid if g["walls_stable"] < g["walls"]]
    where = "every wall" if not bad else "all walls but " + ", ".join(map(_fk, bad))
    best = next(g for g in grid if (g["k_p"], g["k_i"]) == (kp, ki))
    return (f"An explicit PI force loop on the load cell is stable only with small gains: the best pair tried "
            f"(k_p {kp:g}, k_i {ki:g}/s) holds {best['walls_stable']} of {best['walls']} cells of its tuning "
            f"(and {where} at ζ_env 0.1 in the ablation); " + (
                f"larger gains hold fewer ({min(g['walls_stable'] for g in grid)}-"
                f"{max(g['walls_stable'] for g in grid if g is not best)} of {best['walls']}): k_p acts like k_f, "
                "and integral action rings on the wall mode" if unstable_gains else "every pair tried was stable")
            + ". At rest it adds nothing the exogenous law lacks: that law already holds F_d = F_c exactly.")


def _stiffness_findings(study: dict[str, Any]) -> list[str]:
    out = []
    rows, ks = study["ablation_rows"], study["k_env"]
    settings = [Contender("exogenous", v, s, "released") for v, s in STIFFNESS_SETTINGS]
    worst: dict[str, float] = {}
    stable: dict[str, int] = {}
    cells = 0
    for c in settings:
        mine = [s for z in ZETAS for k in ks if (s := _cell(rows, c, k, z))]
        cells = len(mine)
        worst[_stiffness_tag(c.stiffness)] = max(s["osc_amplitude_median"] for s in mine) if mine else float("nan")
        stable[_stiffness_tag(c.stiffness)] = sum(s["verdict"] == "stable" for s in mine)
    tracked = [k for k in worst if k not in ("min", "max")]
    out.append(
        "**For stability, the stiffness setting matters only at its extremes.** With the exogenous law (damping "
        f"released), tracking 3, 6 or 12 kN/m and the 4-way valve are stable in "
        f"{_span(min(stable[k] for k in tracked), max(stable[k] for k in tracked), '{:d}')} of {cells} cells, with "
        "the same worst residual ripple "
        f"({_span(min(worst[k] for k in tracked), max(worst[k] for k in tracked), '{:.1f}')} N); the minimum-stiffness "
        "mode in "
        f"{stable['min']} (worst {worst['min']:.1f} N) and the maximum-stiffness mode in {stable['max']} (worst "
        f"{worst['max']:.1f} N): holding one valve fully open at a reservoir leaves the force loop one-sided.")
    out += _stiffness_cost_benefit(study)
    dist = study["disturbance"]
    if dist:
        top_f = max(r["freq_hz"] for r in dist)
        lines = []
        for k_env in sorted({r["k_env"] for r in dist}):
            at = {str(r["stiffness"]): r for r in dist if r["k_env"] == k_env and r["freq_hz"] == top_f}
            lo, hi = at.get("3000.0"), at.get("12000.0")
            if lo and hi and lo["actuator_force_ripple"] > 0:
                lines.append(f"at K_env {_fk(k_env)} the actuator force ripples "
                             f"{hi['actuator_force_ripple'] / lo['actuator_force_ripple']:.1f}x more at 12 kN/m than "
                             f"at 3 kN/m ({hi['actuator_force_ripple']:.3f} vs {lo['actuator_force_ripple']:.3f} N), "
                             f"the contact force by {abs(hi['contact_force_ripple'] - lo['contact_force_ripple']):.2f}"
                             f" N of {lo['contact_force_ripple']:.1f} N")
        soft = min(x["k_env"] for x in dist)
        low = sorted({r["freq_hz"] for r in dist})[:2]
        reg = {str(r["stiffness"]): r["actuator_force_ripple"] for r in dist
               if r["freq_hz"] in low and r["k_env"] == soft}
        air = {str(r["stiffness"]): r["air_spring_ripple"] for r in dist if r["freq_hz"] in low and r["k_env"] == soft}
        out.append(f"**Under a moving wall the stiffness setting shapes the actuator force, not the contact "
                   "force:** above the force loop's "
                   f"bandwidth the actuator force follows its air spring, so the ripple scales with K "
                   f"({top_f:g} Hz: " + "; ".join(lines) + "). The contact force, which the environment feels, is "
                   "set by the environment's own stiffness and damping against the moving mass and barely changes. "
                   f"Below the bandwidth every setting's force loop rejects the motion: at {low[0]:g}-{low[-1]:g} Hz "
                   f"on K_env {_fk(soft)}, where the piston follows the wall, the actuator force ripples at most "
                   f"{max(reg.values()):.2f} N against the {min(air.values()):.1f}-{max(air.values()):.1f} N its air "
                   "spring alone would give (K times the piston's motion).")
    imp = study["impacts"]
    if imp:
        spread = []
        walls = sorted({r["k_env"] for r in imp if r["f_c"] >= 50.0})
        for k in walls:
            pk = [r["impact_peak_fine"] for r in imp if r["k_env"] == k]
            spread.append(max(pk) / min(pk) - 1.0 if min(pk) > 0 else 0.0)
        fast = [r for r in imp if np.isfinite(r["predicted_impact_peak"])]
        ratio = [r["impact_peak_fine"] / r["predicted_impact_peak"] for r in fast]
        bounces = {r["k_env"]: r["bounces_median"] for r in imp}
        bouncing = sorted(k for k, b in bounces.items() if b > 0)
        re = [r for r in imp if np.isfinite(r["reimpact_peak_fine"]) and r["k_env"] == max(bouncing, default=0)]
        worst_k = walls[int(np.argmax(spread))]
        out.append(
            f"**Impacts and re-impacts do not depend on the stiffness setting**: across the six settings the first "
            f"impact's peak differs by at most {max(spread) * 100:.0f} % (K_env {_fk(worst_k)}; walls at F_c = 50 N). "
            f"Where the impact is shorter than the force loop can react to (half a wall period under 15 ms, K_env >= "
            f"{_fk(min(r['k_env'] for r in fast)) if fast else '-'}) its fine-step peak is "
            + (f"{min(ratio):.2f}-{max(ratio):.2f}" if ratio else "-")
            + " x the momentum prediction (the mass at its approach speed hitting a spring-damper), and the 1 kHz "
            f"samples miss up to {_sample_miss(imp) * 100:.0f} % of it on the stiffest wall. The piston "
            + (f"bounces from K_env = {_fk(bouncing[0])} N/m on, equally for every setting" if bouncing else
               "never bounces")
            + (f"; there the largest re-impact ({min(r['reimpact_peak_fine'] for r in re):.0f}-"
               f"{max(r['reimpact_peak_fine'] for r in re):.0f} N, "
               f"{np.median([r['reimpact_after'] for r in re]) * 1e3:.0f} ms after first contact) is as large as the "
               "first impact: once the damping is released the law pushes the piston back with F_c." if re else "."))
    return out


def _stiffness_cost_benefit(study: dict[str, Any]) -> list[str]:
    """What the stiffness degree of freedom costs (the min/max modes' force
    and ripple on a stiff wall against tracking 6 kN/m) and buys (the moving
    wall's actuator-force ripple at 3 against 12 kN/m, and the contact force's)."""
    rows, ks = study["ablation_rows"], study["k_env"]
    wall = 1e6 if 1e6 in ks else max(ks)
    track = _cell(rows, CONTROLLERS["proposed"], wall, 0.1)
    mx = _cell(rows, Contender("exogenous", "3-way x2", "max", "released"), wall, 0.1)
    mn = _cell(rows, Contender("exogenous", "3-way x2", "min", "released"), wall, 0.1)
    if track is None or mx is None or mn is None:
        return []
    seeds = track["seeds"]

    def held(s: dict[str, Any]) -> str:
        return f"{s['steady_force_median']:.2f} N with {2 * s['osc_amplitude_median']:.1f} N peak to peak"

    cost = (f"**What the stiffness degree of freedom costs and buys.** Cost: on K_env {_fk(wall)} N/m (ζ_env 0.1, "
            f"medians over {seeds} seeds, last 0.5 s) holding the band's maximum holds {held(mx)} "
            f"and its minimum {held(mn)}, against {held(track)} when tracking 6 kN/m.")
    dist = study["disturbance"]
    gains = []
    for r in dist:
        if r["stiffness"] != 3000.0:
            continue
        hi = next((x for x in dist if x["stiffness"] == 12000.0 and x["k_env"] == r["k_env"]
                   and x["freq_hz"] == r["freq_hz"]), None)
        if hi is not None:
            gains.append((hi["actuator_force_ripple"] - r["actuator_force_ripple"],
                          abs(hi["contact_force_ripple"] - r["contact_force_ripple"]), r))
    if not gains:
        return [cost]
    d_act, _, at = max(gains, key=lambda g: g[0])
    d_con = max(g[1] for g in gains)
    n_dist = at["seeds"]
    return [cost + f" Benefit: under a moving wall, 3 kN/m instead of 12 kN/m lowers the actuator force's ripple by "
            f"at most {d_act * 1e3:.0f} mN (K_env {_fk(at['k_env'])} at {at['freq_hz']:g} Hz, "
            f"{at['actuator_force_ripple'] * 1e3:.0f} against {(at['actuator_force_ripple'] + d_act) * 1e3:.0f} mN "
            f"peak to peak; medians over {n_dist} seeds), while the contact force's ripple, what the environment "
            f"feels, changes by at most {d_con:.3f} N across every wall and frequency."]


def _sample_miss(imp: Sequence[dict[str, Any]]) -> float:
    stiff = [r for r in imp if r["k_env"] == max(x["k_env"] for x in imp)]
    return float(max(1.0 - r["impact_peak_sampled"] / r["impact_peak_fine"] for r in stiff
                     if r["impact_peak_fine"] > 0))


#: How the sweeps read in words: the variable's name and unit.
SWEEP_WORDS = {"rate_hz": ("controller rate, 1 kHz gains", "Hz"),
               "rate_hz_retuned": ("controller rate, retuned (same k T / phi)", "Hz"),
               "valve_time_constant_ms": ("valve time constant", "ms"),
               "f_c_n": ("contact force F_c", "N"), "approach_speed_m_s": ("approach speed", "m/s")}
SWEEP_NAMES = {CONTROLLERS["proposed"].name: "proposed", STRONGEST_BASELINE.name: "strongest baseline"}


def _rate_finding(sw: dict[str, list[dict[str, Any]]]) -> str | None:
    """The lowest stable rate per contender and ζ_env, with the 1 kHz gains and retuned."""
    if "rate_hz" not in sw:
        return None
    items = []
    for cname, short in SWEEP_NAMES.items():
        for z in sorted({r["zeta_env"] for r in sw["rate_hz"]}, reverse=True):
            got = [lowest_stable_rate(sw, cname, z, retuned) for retuned in (False, True)]
            tried = sorted({r["rate_hz"] for r in sw["rate_hz"]} | {r["rate_hz_retuned"] for r in sw.get(
                "rate_hz_retuned", [])})
            txt = ["none of " + ", ".join(f"{f:g}" for f in tried) + " Hz" if g is None else f"{g:g} Hz" for g in got]
            items.append(f"{short} at ζ {z:g}: {txt[0]} with the 1 kHz gains, {txt[1]} retuned")
    return ("**The lowest controller rate stable on every wall** (a cell stable when more than half its seeds are; "
            "retuned: the boundary layers scaled with the period, the same k T / phi as at 1 kHz, so that a slower "
            "rate does not reach the one-sample limit k T / phi = 1): " + "; ".join(items) + ".")


def rate_table(sw: dict[str, list[dict[str, Any]]]) -> list[str]:
    """contact.md's table of the rate sweep: per ζ_env and rate, each
    contender's walls stable with the 1 kHz gains and retuned."""
    if "rate_hz" not in sw:
        return []
    cols = [(cname, retuned) for cname in SWEEP_NAMES for retuned in (False, True)]

    def cell(cname: str, retuned: bool, rate: float, z: float) -> str:
        var = "rate_hz_retuned" if retuned and rate != 1000.0 else "rate_hz"
        rows = [r for r in sw.get(var, []) if r["controller"] == cname and r["zeta_env"] == z and r[var] == rate]
        return f"{sum(r['verdict'] == 'stable' for r in rows)}/{len(rows)}" if rows else "-"

    rates = sorted({r["rate_hz"] for r in sw["rate_hz"]} | {r["rate_hz_retuned"] for r in sw.get("rate_hz_retuned",
                                                                                                   [])})
    out = []
    for z in sorted({r["zeta_env"] for r in sw["rate_hz"]}, reverse=True):
        out += [f"ζ_env = {z:g}:", ""]
        out += _table(["rate [Hz]", *(f"{SWEEP_NAMES[c]}, {'retuned' if t else '1 kHz gains'}" for c, t in cols)],
                      [[f"{f:g}", *(cell(c, t, f, z) for c, t in cols)] for f in rates])
        out.append("")
    return out


def _sweep_findings(study: dict[str, Any]) -> list[str]:
    parts = []
    sw = study["sweeps"]
    for var, rows in sw.items():
        words, unit = SWEEP_WORDS[var]
        per = []
        for z in sorted({r["zeta_env"] for r in rows}, reverse=True):
            for cname, short in SWEEP_NAMES.items():
                mine = [r for r in rows if r["controller"] == cname and r["zeta_env"] == z]
                items = []
                for v in sorted({r[var] for r in mine}):
                    cells = [r for r in mine if r[var] == v]
                    bad = [_fk(r["k_env"]) for r in cells if r["verdict"] != "stable"]
                    none = sum(r["verdict"] == "no contact" for r in cells)
                    note = (f" (never touched {none} of {len(cells)} walls: the free-space velocity loop oscillated)"
                            if none else f" (not at {', '.join(bad)})" if bad and len(bad) < len(cells) else "")
                    items.append(f"{v:g} {unit}: {len(cells) - len(bad)}/{len(cells)}{note}")
                if items:
                    per.append(f"{short} at ζ {z:g} " + ", ".join(items))
        parts.append(f"{words}, walls stable: " + "; ".join(per))
    out = []
    rate = _rate_finding(sw)
    if rate:
        out.append(rate)
    out.append("**Sweeps (walls where more than half the seeds are stable, of the walls run):** "
               + ". ".join(parts) + ".")
    fc = [r for r in sw.get("f_c_n", []) if r["f_c_n"] < 50.0 and r["verdict"] != "stable"]
    if fc:
        out.append("At small F_c the verdict is strict by construction: the residual ripple on stiff walls (median "
                   f"{np.median([r['osc_amplitude_median'] for r in fc]):.1f} N where not stable) is set by the "
                   "sensors and the valves, not by F_c, and exceeds max(5 % of F_c, 0.5 N).")
    speed = sw.get("approach_speed_m_s", [])
    if speed:
        slow = min(r["approach_speed_m_s"] for r in speed)
        at = {n: [r for r in speed if r["approach_speed_m_s"] == slow and r["controller"] == n] for n in SWEEP_NAMES}
        prop_ok = [sum(r["verdict"] == "stable" for r in rs) for rs in at.values()]
        if prop_ok[0] < prop_ok[1]:
            out.append(f"At {slow:g} m/s the exogenous law is stable on fewer walls ({prop_ok[0]}) than the impedance "
                       f"law ({prop_ok[1]}): its approach speed is B_d = F_c/v_a - B, so a slow approach needs a "
                       "large B_d, which the sampled, delayed velocity loop cannot carry in free space; the impedance "
                       "law approaches on x_0 instead.")
    return out


def _table(headers: Sequence[str], rows: Iterable[Sequence[str]]) -> list[str]:
    return ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)] + [
        "| " + " | ".join(r) + " |" for r in rows]


def _cell_text(s: dict[str, Any] | None) -> str:
    if s is None:
        return "n/a"
    tag = {"stable": "", "sustained oscillation": "osc ", "unstable": "**UNST** ", "no contact": "none "}
    lo, hi = s["fraction_stable_ci"]
    return (f"{tag[s['verdict']]}{s['stable_seeds']}/{s['seeds']} [{lo * 100:.0f}-{hi * 100:.0f}%] "
            f"{s['osc_amplitude_median']:.1f} N")


def report(study: dict[str, Any]) -> str:
    """contact.md: findings first, then the tables, then the method."""
    cs = ContactSetup()
    ks = study["k_env"]
    md = ["# Contact stability: which mechanism gives it, and what the second valve buys", "",
          f"{'Quick run (reduced grid). ' if study['quick'] else ''}Approach at {cs.v_approach} m/s, F_c = "
          f"{cs.f_c:g} N, controller {1 / cs.dt_control:g} Hz with one sample of delay, valve lag "
          f"{cs.valve_time_constant * 1e3:g} ms, plant step {cs.plant_step * 1e6:g} µs, {cs.duration:g} s per run, "
          f"{study['seeds']} noise seeds per cell ({study.get('sweep_seeds', study['seeds'])} in the sweeps), "
          f"walls K_env = {', '.join(map(_fk, ks))} N/m. {_time_line(study)}", "", "## Findings", ""]
    md += [f"{i}. {f}" for i, f in enumerate(findings(study), 1)]
    md += ["", "## Ablation", "",
           "Each cell: the word verdict's tag (none: stable, more than half the seeds stable; osc: sustained "
           "oscillation; UNST: unstable; the most common of them where half or fewer seeds are stable, a tie to the "
           "worse), stable seeds of seeds run, the 95 % Wilson interval of the fraction stable, the median steady "
           "oscillation amplitude. Two cells differ only where their intervals do not overlap.", ""]
    rows = study["ablation_rows"]
    contenders = list(dict.fromkeys(r["contender"] for r in rows))
    for z in ZETAS:
        md += [f"### ζ_env = {z:g}", ""]
        md += _table(["contender", *map(_fk, ks)],
                     [[c.label, *(_cell_text(_cell(rows, c, k, z)) for k in ks)] for c in contenders])
        md.append("")
    md += ["### Steady wall force (median over seeds, N; stable cells only)", ""]
    md += _table(["contender (ζ_env 0.1)", *map(_fk, ks)], [[c.label, *(
        f"{s['steady_force_median']:.1f}" if (s := _cell(rows, c, k, 0.1)) and s["verdict"] == "stable" else "-"
        for k in ks)] for c in contenders])
    md += ["", "## PI tuning (both ζ_env)", "", study["pi_tuning"]["rule"] + ".", ""]
    md += _table(["k_p", "k_i [1/s]", "cells stable", "worst steady error where stable [N]"],
                 [[f"{g['k_p']:g}", f"{g['k_i']:g}", f"{g['walls_stable']}/{g['walls']}",
                   f"{g['worst_steady_error_where_stable']:.2f}"] for g in study["pi_tuning"]["grid"]])
    md += ["", "## Moving wall: force ripple against disturbance frequency", "",
           "Peak-to-peak at the disturbance frequency, over the last 2 s (median over seeds): actuator force "
           "(Eq. (1), true pressures) / contact force, N. `*`: contact lost.", ""]
    dist = study["disturbance"]
    for k_env in sorted({r["k_env"] for r in dist}):
        sub = [r for r in dist if r["k_env"] == k_env]
        freqs = sorted({r["freq_hz"] for r in sub})
        md += [f"K_env = {_fk(k_env)} N/m, amplitude {sub[0]['amplitude_m'] * 1e6:g} µm:", ""]
        md += _table(["stiffness", *(f"{f:g} Hz" for f in freqs)], [[str(st), *(
            f"{r['actuator_force_ripple']:.3f} / {r['contact_force_ripple']:.2f}{'*' if r['contact_lost'] else ''}"
            for f in freqs for r in sub if r["freq_hz"] == f and r["stiffness"] == st)]
            for st in dict.fromkeys(r["stiffness"] for r in sub)])
        md.append("")
    cs0 = ContactSetup()
    toggled = sorted({(r["k_env"], r["freq_hz"]) for r in dist
                      if 0.5 * r["contact_force_ripple"] > (1.0 - cs0.release) * cs0.f_c
                      and 0.5 / r["freq_hz"] > cs0.hold})
    if toggled:
        md += ["Where the contact force dips below the contact latch's threshold (release x F_c) for longer than its "
               "hold time, the exogenous law switches its damping back on each cycle and its actuator force follows "
               "B_d v, for every setting alike: " + ", ".join(f"K_env {_fk(k)} at {f:g} Hz" for k, f in toggled)
               + ".", ""]
    md += ["## Impacts and re-impacts (ζ_env 0.1)", "",
           "First-impact peak at the fine steps / at the samples / predicted from momentum (N; only where half a wall "
           "period is under 15 ms, faster than the force loop reacts); bounces (median); largest re-impact peak "
           "(fine) and its delay after first contact. On soft walls F_c is lowered so that F_c/K_env fits the "
           "stroke.", ""]
    imp = study["impacts"]
    md += _table(["K_env", "F_c", "stiffness", "first peak fine / sampled / predicted", "bounces", "re-impact"], [[
        _fk(r["k_env"]), f"{r['f_c']:g}", str(r["stiffness"]),
        f"{r['impact_peak_fine']:.0f} / {r['impact_peak_sampled']:.0f} / "
        + (f"{r['predicted_impact_peak']:.0f}" if np.isfinite(r["predicted_impact_peak"]) else "-"),
        f"{r['bounces_median']:g}",
        "-" if not np.isfinite(r["reimpact_peak_fine"]) else
        f"{r['reimpact_peak_fine']:.0f} N after {r['reimpact_after'] * 1e3:.0f} ms"] for r in imp])
    md += ["", "## Controller rate: the 1 kHz gains and retuned, side by side", "",
           "Walls stable (more than half the seeds) of the walls run; retuned: the boundary layers scaled with the "
           "period (the same k T / phi as at 1 kHz; at 1 kHz the two are the same runs).", ""]
    md += rate_table(study["sweeps"])
    md += ["", "## Sweeps (per wall: tag, stable seeds, 95 % interval, median amplitude)", "",
           "`rate_hz` keeps the 1 kHz boundary layers (10 N, 1000 N/m); `rate_hz_retuned` scales them with the "
           "period (the same k T / phi as at 1 kHz). n/a: the wall does not fit the stroke at that setting.", ""]
    for var, rows_v in study["sweeps"].items():
        for z in sorted({r["zeta_env"] for r in rows_v}, reverse=True):
            for cname in dict.fromkeys(r["controller"] for r in rows_v):
                mine = [r for r in rows_v if r["controller"] == cname and r["zeta_env"] == z]
                vals = sorted({r[var] for r in mine})
                md += [f"{var} [{SWEEP_WORDS[var][1]}], {SWEEP_NAMES.get(cname, cname)}, ζ_env {z:g}:", ""]
                md += _table([var, *map(_fk, ks)], [[f"{v:g}", *(
                    next((_cell_text(r) for r in mine if r[var] == v and r["k_env"] == k), "n/a") for k in ks)]
                    for v in vals])
                md.append("")
    md += ["## Impedance force-feedback gain (x_0 for the known K_env, damping released, ζ_env 0.1)", ""]
    kf = study["k_f_sweep"]
    md += _table(["k_f", *map(_fk, ks)], [[f"{g:g}", *(
        next((_cell_text(r) for r in kf if r["k_f"] == g and r["k_env"] == k), "n/a") for k in ks)]
        for g in sorted({r["k_f"] for r in kf})])
    if "analysis" in study:
        from .contact_analysis import report_lines

        md += ["", "## Analysis: the linearised loops", "", *report_lines(study["analysis"])]
    doc = (__doc__ or "").strip().splitlines()
    md += ["", "## Method", "", *doc]
    return "\n".join(md) + "\n"


def to_json(study: dict[str, Any]) -> dict[str, Any]:
    """contact.json's content: ``studies`` (the first study's layout),
    ``ablation``, ``disturbance``, ``sweeps``, ``analysis`` and the rest."""
    return {"studies": _legacy_studies(study["ablation_rows"], study["k_env"]),
            "ablation": _ablation_json(study["ablation_rows"]), "disturbance": study["disturbance"],
            "sweeps": study["sweeps"], "analysis": study.get("analysis", {}), "impacts": study["impacts"],
            "pi_tuning": study["pi_tuning"], "k_f_sweep": study["k_f_sweep"],
            "setup": study["setup"], "k_env": study["k_env"], "seeds": study["seeds"],
            "sweep_seeds": study.get("sweep_seeds", study["seeds"]), "quick": study["quick"],
            "elapsed_s": study["elapsed_s"], "cpu_s": study.get("cpu_s"), "machine": study.get("machine")}


def write_study(out: str | Path = "pneuctl-results", quick: bool = False, quiet: bool = False, plots: bool = True,
                seeds: int | None = None, k_envs: Sequence[float] | None = None) -> dict[str, Any]:
    """Run the study and write contact.md, contact.json and the plots into out."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    study = run_study(quick=quick, quiet=quiet, seeds=seeds, k_envs=k_envs)
    written = [out / "contact.md", out / "contact.json"]
    (out / "contact.md").write_text(report(study))
    _json.write(out / "contact.json", to_json(study))
    if plots:
        from .contact_plots import plot_all

        written += plot_all(study, out)
    if not quiet:
        print("wrote " + ", ".join(str(p) for p in written), file=sys.stderr)
    return study
