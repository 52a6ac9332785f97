"""Excitation experiments that make good logs for :func:`pneuctl.fit`.

Each experiment runs the nominal model (``Plant`` with the given
parameters) and returns an :class:`Experiment`: the valve commands (signed
areas over time, m^2), the run's log, and the coverage it reached (stroke,
speed and pressure ranges). The two closed-loop experiments (a PD position
loop, with a chirp or multisine reference, or PRBS steps added to its
command) keep the piston inside the stroke on the bench only when the same
loop runs there: replaying their commands open loop drifts (use the PD
gains given, on the bench's own x). The stop experiment is open loop.

The valves are driven antagonistically: a normalised command u in [-1, 1]
opens valve a by u and valve b by -u (times valve_area_max).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ._core import ActuatorParams, Plant
from .errors import InputError
from .log import Log

F64 = npt.NDArray[np.float64]


@dataclass
class Experiment:
    """Commands and what they cover.

    Attributes:
        name: which experiment.
        t: sample times, s.
        area_a, area_b: the signed valve areas commanded, m^2 (held from sample to sample).
        log: the nominal model's run of it (true states, no sensor noise).
        coverage: ``{"x": (lo, hi) m, "v": (lo, hi) m/s, "p_a": ..., "p_b": ... Pa}``.
    """

    name: str
    t: F64
    area_a: F64
    area_b: F64
    log: Log
    coverage: dict[str, tuple[float, float]]


def _check(name: str, value: float, lo: float, hi: float) -> float:
    v = float(value)
    if not lo <= v <= hi:
        raise InputError(f"argument '{name}': {value!r}, must be within [{lo:g}, {hi:g}]")
    return v


def _run(name: str, params: ActuatorParams, duration: float, rate: float, substeps: int,
         command: Callable[[float, tuple[float, float, float, float]], tuple[float, float]],
         valve_time_constant: float | None, state: tuple[float, float, float, float] | None = None) -> Experiment:
    duration = _check("duration", duration, 1e-3, 3600.0)
    rate = _check("rate", rate, 1.0, 1e5)
    n = round(duration * rate) + 1
    plant = Plant(params, dt=1.0 / rate / substeps, state=state)
    plant.valve_time_constant = valve_time_constant
    rows = np.empty((n, 4))
    aa, ab = np.empty(n), np.empty(n)
    s = plant.state
    # The valves start settled at the first command, as a replay assumes of a log.
    a0 = command(0.0, s)
    plant.full_state = (*s, a0[0], a0[1], 0.0, 0.0, 0.0)
    for i in range(n):
        rows[i] = s
        aa[i], ab[i] = command(i / rate, s)
        if i + 1 < n:
            s = plant.step(aa[i], ab[i], n=substeps)
    t = np.arange(n) / rate
    log = Log(t=t, area_a=aa, area_b=ab, x=rows[:, 0], v=rows[:, 1], p_a=rows[:, 2], p_b=rows[:, 3])
    cov = {c: (float(rows[:, j].min()), float(rows[:, j].max())) for j, c in enumerate(("x", "v", "p_a", "p_b"))}
    return Experiment(name, t, aa, ab, log, cov)


def _pd(params: ActuatorParams, kp: float, kd: float) -> Callable[..., tuple[float, float]]:
    amax = params.valve_area_max

    def law(x_ref: float, x: float, v: float, extra: float = 0.0) -> tuple[float, float]:
        u = float(np.clip(kp * (x_ref - x) - kd * v + extra, -1.0, 1.0))
        return u * amax, -u * amax

    return law


def chirp(params: ActuatorParams | None = None, *, duration: float = 10.0, rate: float = 1000.0,
          amplitude: float = 0.5, f0: float = 0.2, f1: float = 2.0, multisine: bool = False, kp: float = 20.0,
          kd: float = 2.0, substeps: int = 4, valve_time_constant: float | None = None) -> Experiment:
    """A PD position loop tracking a chirp (f0 to f1 Hz, linear sweep) or a
    multisine (``multisine=True``: 8 log-spaced sines in [f0, f1], Schroeder
    phases) of ``amplitude`` times the half stroke (< 1: inside the stroke)."""
    p = ActuatorParams() if params is None else params
    amplitude = _check("amplitude", amplitude, 0.0, 0.95)
    f0 = _check("f0", f0, 1e-3, 1e3)
    f1 = _check("f1", f1, f0, 1e3)
    h = amplitude * p.stroke / 2.0
    duration_ = float(duration)
    if multisine:
        fs = np.geomspace(f0, f1, 8)
        ph = -np.pi * np.arange(8) * (np.arange(8) + 1) / 8

        def ref(t: float) -> float:
            return float(h * np.sum(np.sin(2 * np.pi * fs * t + ph)) / 8 * 2.5)
    else:
        def ref(t: float) -> float:
            return float(h * np.sin(2 * np.pi * (f0 * t + (f1 - f0) * t * t / (2 * duration_))))
    law = _pd(p, kp, kd)
    return _run("multisine" if multisine else "chirp", p, duration, rate, substeps,
                lambda t, s: law(float(np.clip(ref(t), -h, h)), s[0], s[1]), valve_time_constant)


def prbs(params: ActuatorParams | None = None, *, duration: float = 10.0, rate: float = 1000.0,
         level: float = 0.3, hold: float = 0.05, kp: float = 40.0, kd: float = 1.0, seed: int = 0,
         substeps: int = 4, valve_time_constant: float | None = None) -> Experiment:
    """PRBS valve steps of ±``level`` (normalised), each held ``hold`` s (a
    random binary sequence), added to a PD loop holding mid-stroke."""
    p = ActuatorParams() if params is None else params
    level = _check("level", level, 0.0, 1.0)
    hold = _check("hold", hold, 1.0 / rate, float(duration))
    bits = np.random.default_rng(seed).integers(0, 2, size=int(duration / hold) + 2) * 2.0 - 1.0
    law = _pd(p, kp, kd)
    return _run("prbs", p, duration, rate, substeps,
                lambda t, s: law(0.0, s[0], s[1], level * bits[int(t / hold)]), valve_time_constant)


def stop_steps(params: ActuatorParams | None = None, *, duration: float = 2.0, rate: float = 1000.0,
               levels: tuple[float, ...] = (0.05, -1.0, 0.1, -0.3, 0.02, -1.0), substeps: int = 4,
               valve_time_constant: float | None = None) -> Experiment:
    """Pressure steps with the piston against the x = +L/2 stop: valve a
    fully open to supply holds it there (at p_a = p_supply the force (1) is
    (A_a - A_b) (p_supply) - A_r p_atm = A_r (p_supply - p_atm) > 0 whatever
    p_b is, as A_a - A_b = A_r), and valve b steps through ``levels``
    (normalised, each for an equal share of the duration), filling and venting
    chamber b at its dead volume. Open loop."""
    p = ActuatorParams() if params is None else params
    lv = np.asarray(levels, float)
    if lv.size == 0 or np.any(np.abs(lv) > 1.0):
        raise InputError(f"argument 'levels': {levels!r}, normalised commands in [-1, 1], at least one")
    amax = p.valve_area_max
    share = float(duration) / lv.size
    return _run("stop_steps", p, duration, rate, substeps,
                lambda t, s: (amax, lv[min(int(t / share), lv.size - 1)] * amax), valve_time_constant,
                state=(p.stroke / 2.0, 0.0, p.p_supply, p.p_atm))
