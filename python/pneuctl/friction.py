"""Friction from a pull test: :func:`fit_friction` and the rig's command, :func:`pull_test`.

A friction rig drives the rod at constant speeds, several of them, both
ways, and records position x, the rig's force on the rod and the chamber
pressures. In each constant-speed segment the piston does not accelerate,
so the seal friction is the pneumatic force of Eq. (1) minus the rig's
force: ``F_f = p_a A_a - p_b A_b - p_atm A_r - f_rig - M a`` (f_rig opposing
+x, as ``Plant.step``'s ``f_ext``; M a is 0 at constant speed, kept for the
transients). One mean friction per segment against its speed gives the
steady curve

    F_f(v) = (F_c + (F_s - F_c) exp(-(v/v_s)^2)) sgn(v) + B v

(Coulomb level F_c, static level F_s, Stribeck velocity v_s, viscous B:
the Stribeck curve of ``Fidelity(friction="stribeck")``, Armstrong-Hélouvry
1991), fitted with :func:`scipy.optimize.least_squares` (bounded trust
region), each mean weighted by 1 / its standard error; covariance
``s^2 (J^T J)^-1`` at the optimum, s^2 the weighted residual variance of the
segment means (the intervals are Student's t on its degrees of freedom). LuGre (Canudas de Wit et al., IEEE
TAC 1995) has the same steady curve (sigma2 = B); its bristle stiffness sigma0 and
damping sigma1 show only in the transients (the pre-sliding after each
reversal), so ``model="lugre"`` fits all six parameters to every sample,
the bristle state integrated along the measured velocity, from the curve's
values.
"""

from __future__ import annotations

import itertools
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
from numpy.typing import ArrayLike

from ._core import ActuatorParams
from .errors import InputError, PneuctlWarning

__all__ = ["FrictionFit", "fit_friction", "lugre_friction", "pull_test", "run_pull_test"]

F64 = npt.NDArray[np.float64]

#: The steady curve's parameters, named as Fidelity's keywords (N, N, m/s, N s/m).
CURVE = ("friction_coulomb", "friction_static", "stribeck_velocity", "friction_viscous")
#: LuGre's bristle parameters (N/m, N s/m), after the curve's.
BRISTLES = ("bristle_stiffness", "bristle_damping")
UNITS = {"friction_coulomb": "N", "friction_static": "N", "stribeck_velocity": "m/s", "friction_viscous": "N s/m",
         "bristle_stiffness": "N/m", "bristle_damping": "N s/m"}
#: A segment: a run of one sign of v above min_speed, at least this many samples.
MIN_SEGMENT_SAMPLES = 20
#: Samples a pull test may have, at most.
MAX_SAMPLES = 10**8
#: The share of each constant-speed stretch left out at either end (the rig settling).
TRIM = 0.1
#: A run must hold its speed (within speed_tolerance) over at least this share of its rows.
PLATEAU = 0.3
#: Samples of the moving mean that smooths v for finding the segments.
SMOOTH = 25


@dataclass
class FrictionFit:
    """The outcome of :func:`fit_friction`.

    Attributes:
        model: "stribeck" or "lugre".
        names: the fitted parameters (Fidelity's keywords), in order.
        values: their values (SI units: N, N, m/s, N s/m, and N/m, N s/m).
        stderr: their standard errors, same units.
        corr: their correlation matrix.
        speeds: each constant-speed segment's mean velocity, m/s (signed).
        forces: each segment's mean friction, N.
        residual_rms: RMS of the fitted model's residual, N (segment means,
            or with "lugre" every sample).
        dof: the residual's degrees of freedom (points - parameters).
        segments: each segment's (first, last + 1) row, after trimming.
    """

    model: str
    names: tuple[str, ...]
    values: F64
    stderr: F64
    corr: F64
    speeds: F64
    forces: F64
    residual_rms: float
    dof: int
    segments: list[tuple[int, int]] = field(default_factory=list)

    def __getitem__(self, name: str) -> float:
        return float(self.values[self.names.index(name)])

    def interval(self, level: float = 0.95) -> dict[str, tuple[float, float]]:
        """Confidence intervals per parameter: Student's t with ``dof`` degrees
        of freedom (the residual variance is estimated from few segments)."""
        from scipy.stats import t as student

        z = float(student.ppf(0.5 + level / 2.0, max(self.dof, 1)))
        return {n: (float(v - z * s), float(v + z * s)) for n, v, s in zip(self.names, self.values, self.stderr,
                                                                            strict=True)}

    def fidelity_options(self) -> dict[str, Any]:
        """The fit as ``pneuctl.Fidelity`` keywords (``Fidelity(**fit.fidelity_options())``)."""
        return {"friction": self.model, **{n: float(v) for n, v in zip(self.names, self.values, strict=True)}}

    def curve(self, v: ArrayLike) -> F64:
        """The steady friction F_f(v), N, at velocities v (m/s)."""
        return _curve(np.asarray([self[n] for n in CURVE]), np.asarray(v, float))


def _curve(theta: F64, v: F64) -> F64:
    f_c, f_s, v_s, b = (float(c) for c in theta)
    out: F64 = (f_c + (f_s - f_c) * np.exp(-((v / v_s) ** 2))) * np.sign(v) + b * v
    return out


def _array(name: str, value: ArrayLike, n: int | None) -> F64:
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError) as e:
        raise InputError(f"argument '{name}': not an array of numbers ({e})") from None
    if a.ndim != 1:
        raise InputError(f"argument '{name}': a 1-D array, got shape {a.shape}")
    if a.size > MAX_SAMPLES:
        raise InputError(f"argument '{name}': {a.size} samples, at most {MAX_SAMPLES:.0e}")
    if n is not None and len(a) != n:
        raise InputError(f"argument '{name}': {len(a)} samples, but x has {n}")
    bad = np.flatnonzero(~np.isfinite(a))
    if len(bad):
        raise InputError(f"argument '{name}': row {bad[0]} is {a[bad[0]]} ({len(bad)} non-finite rows)")
    return a


def _real(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InputError(f"argument '{name}': {value!r}, a real number")
    return float(value)


def _segments(v: F64, min_speed: float, tol: float, vname: str) -> list[tuple[int, int]]:
    """The constant-speed segments: in each run of one sign of v above
    min_speed (v smoothed by a moving mean of SMOOTH samples, for the
    encoder's quantisation), its longest stretch within ``tol`` of the run's
    median speed, trimmed by TRIM at either end (the rig settling); (start,
    stop) rows. A run whose stretch is under PLATEAU of it is not at
    constant speed: InputError naming ``vname`` and its rows."""
    w = max(1, min(SMOOTH, len(v) // 50))
    vsm = np.convolve(v, np.ones(w) / w, mode="same")
    moving = np.where(np.abs(vsm) > min_speed, np.sign(vsm), 0.0)
    edges = np.flatnonzero(np.diff(moving)) + 1
    bounds = np.concatenate([[0], edges, [len(v)]])
    out = []
    for a, b in itertools.pairwise(bounds.tolist()):
        if moving[a] == 0.0 or b - a < MIN_SEGMENT_SAMPLES:
            continue
        med = float(np.median(vsm[a:b]))
        near = np.concatenate([[False], np.abs(vsm[a:b] - med) <= tol * abs(med), [False]])
        step = np.diff(near.astype(int))
        starts, stops = np.flatnonzero(step == 1), np.flatnonzero(step == -1)
        k = int(np.argmax(stops - starts))
        c, d = int(starts[k]), int(stops[k])
        if d - c < PLATEAU * (b - a):
            raise InputError(f"argument '{vname}': rows {a} to {b - 1} are not at constant speed (within "
                             f"{tol:.0%} of their median {med:.4g} m/s for {(d - c) / (b - a):.0%} of the rows, "
                             f"less than {PLATEAU:.0%}); a pull test holds each speed (or raise speed_tolerance)")
        cut = int(TRIM * (d - c))
        if d - c - 2 * cut >= MIN_SEGMENT_SAMPLES:
            out.append((int(a) + c + cut, int(a) + d - cut))
    return out


def fit_friction(*, x: ArrayLike, force: ArrayLike, p_a: ArrayLike, p_b: ArrayLike, v: ArrayLike | None = None,
                 t: ArrayLike | None = None, params: ActuatorParams | None = None, model: str = "stribeck",
                 min_speed: float | None = None, speed_tolerance: float = 0.1) -> FrictionFit:
    """Friction parameters from a pull test (module docs).

    Args:
        x: piston position, m.
        force: the rig's force on the rod, N, opposing +x (``Plant.step``'s
            f_ext: positive when the rig pushes toward -x).
        p_a, p_b: chamber pressures, Pa absolute.
        v: velocity, m/s; or
        t: sample times, s (v is then ``numpy.gradient(x, t)``). With both,
            v is used and t gives the acceleration (M a); "lugre" needs t.
        params: the cylinder (areas, p_atm, mass; default Table 1's).
        model: "stribeck" (the steady curve) or "lugre" (the curve and the
            bristles, from the transients).
        min_speed: below it the rod counts as at rest, m/s (default 0.5 %
            of the largest |v|).
        speed_tolerance: a segment's speed stays within this fraction of
            its median (default 0.1), over at least 30 % of its run.

    Returns:
        FrictionFit.

    Raises:
        InputError: arrays of unequal length or non-finite (naming the
            argument and row), neither v nor t, a segment not at constant
            speed (naming its rows), fewer segments or speeds than the model
            has parameters, an unknown model.

    Warns:
        PneuctlWarning: the rod moved one way only (F_c then cannot be told
            from an offset of the force sensor; a pull test runs both ways).
    """
    from scipy.optimize import least_squares  # scipy only when fitting

    if not isinstance(model, str) or model not in ("stribeck", "lugre"):
        raise InputError(f"argument 'model': {model!r}, expected 'stribeck' or 'lugre'")
    p = ActuatorParams() if params is None else params
    if not isinstance(p, ActuatorParams):
        raise InputError(f"argument 'params': an ActuatorParams, got {type(p).__name__}")
    xs = _array("x", x, None)
    n = len(xs)
    if n < 2 * MIN_SEGMENT_SAMPLES:
        raise InputError(f"argument 'x': {n} samples; a pull test needs at least {2 * MIN_SEGMENT_SAMPLES}")
    fr = _array("force", force, n)
    pa, pb = _array("p_a", p_a, n), _array("p_b", p_b, n)
    for name, pr in (("p_a", pa), ("p_b", pb)):
        low = np.flatnonzero(pr < 0.5 * p.p_atm)
        if len(low):
            warnings.warn(f"argument '{name}': row {low[0]} is {pr[low[0]]:g} Pa, below half an atmosphere: "
                          "pressures are absolute, in Pa (a gauge or bar reading?)", PneuctlWarning, stacklevel=2)
    ts = None if t is None else _array("t", t, n)
    if ts is not None and np.any(np.diff(ts) <= 0.0):
        i = int(np.flatnonzero(np.diff(ts) <= 0.0)[0]) + 1
        raise InputError(f"argument 't': row {i} does not come after row {i - 1}: time must increase strictly")
    if v is not None:
        vs = _array("v", v, n)
        vname = "v"
    elif ts is not None:
        vs = np.gradient(xs, ts)
        vname = "x"
    else:
        raise InputError("arguments 'v' and 't': give the velocity v, or the times t to differentiate x by")
    if model == "lugre" and ts is None:
        raise InputError("argument 't': model='lugre' integrates the bristles in time: give t")
    tol = _real("speed_tolerance", speed_tolerance)
    if not 0.0 < tol < 1.0:
        raise InputError(f"argument 'speed_tolerance': {speed_tolerance!r}, within (0, 1)")
    vmin = 0.005 * float(np.max(np.abs(vs))) if min_speed is None else _real("min_speed", min_speed)
    if not 0.0 < vmin <= 100.0:
        raise InputError(f"argument 'min_speed': {min_speed!r}, a speed within (0, 100] m/s (the rod moved?)")
    accel = np.zeros(n) if ts is None else np.gradient(vs, ts)
    f_f = pa * p.area_a - pb * p.area_b - p.p_atm * p.area_rod - fr - p.mass * accel
    segs = _segments(vs, vmin, tol, vname)
    speeds = np.array([np.mean(vs[a:b]) for a, b in segs])
    forces = np.array([np.mean(f_f[a:b]) for a, b in segs])
    # each mean's standard error (white noise within a segment; the fit's residual variance rescales it)
    spread = np.array([np.std(f_f[a:b]) / math.sqrt(b - a) for a, b in segs])
    sigma = np.maximum(spread, 1e-9 + 1e-6 * float(np.max(spread, initial=0.0)))
    if len(segs) and (np.all(speeds > 0) or np.all(speeds < 0)):
        warnings.warn(f"argument '{vname}': the rod moved one way only ({'+' if speeds[0] > 0 else '-'}x): the "
                      "Coulomb level cannot be told from an offset of the force sensor; a pull test runs both ways",
                      PneuctlWarning, stacklevel=2)
    levels = len(np.unique(np.round(np.abs(speeds) / vmin)))
    if len(segs) <= len(CURVE) or levels < 3:
        raise InputError(f"argument '{vname}': {len(segs)} constant-speed segments at {levels} distinct speeds; the "
                         f"curve's {len(CURVE)} parameters need more than {len(CURVE)} segments at 3 or more speeds")
    theta, cov, rms = _fit_curve(least_squares, speeds, forces, sigma)
    names: tuple[str, ...] = CURVE
    dof = len(segs) - len(CURVE)
    if model == "lugre":
        assert ts is not None
        theta, cov, rms = _fit_lugre(least_squares, theta, ts, vs, f_f)
        names = CURVE + BRISTLES
        dof = n - len(names)
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    d = np.where(se > 0, se, 1.0)
    return FrictionFit(model=model, names=names, values=theta, stderr=se, corr=cov / np.outer(d, d),
                       speeds=speeds, forces=forces, residual_rms=rms, dof=dof, segments=segs)


def _covariance(jac: F64, resid: F64) -> F64:
    """s^2 (J^T J)^-1, s^2 = RSS / (m - p) (pseudo-inverse where J is singular)."""
    m, k = jac.shape
    s2 = float(resid @ resid) / max(m - k, 1)
    return np.linalg.pinv(jac.T @ jac) * s2


def _fit_curve(least_squares: Any, speeds: F64, forces: F64, sigma: F64) -> tuple[F64, F64, float]:
    """The steady curve through the segment means, each weighted by 1 / its
    standard error ``sigma``: (F_c, F_s, v_s, B), covariance, residual RMS (N)."""
    sp = np.abs(speeds)
    fast = sp >= np.median(sp)
    # starts: B and F_c from a line through the faster half, F_s from the slowest, v_s over the speeds tested
    b0, fc0 = np.polyfit(sp[fast], forces[fast] * np.sign(speeds[fast]), 1) if fast.sum() >= 2 else (0.0, 1.0)
    fs0 = float(np.max(np.abs(forces[sp <= sp.min() * 1.5]) - max(b0, 0.0) * sp[sp <= sp.min() * 1.5]))
    hi_f = 10.0 * float(np.max(np.abs(forces))) + 1.0
    lo = np.array([0.0, 0.0, 1e-6, 0.0])
    hi = np.array([hi_f, hi_f, 100.0, 1e9])

    # parametrised as (F_c, F_s - F_c, v_s, B): F_s >= F_c within the bounds
    def fun(z: F64) -> F64:
        return (_curve(np.array([z[0], z[0] + z[1], z[2], z[3]]), speeds) - forces) / sigma

    best = None
    for vs0 in np.geomspace(max(sp.min(), 1e-6), sp.max(), 5):
        z0 = np.clip([max(fc0, 0.0), max(fs0 - max(fc0, 0.0), 0.0), vs0, max(b0, 0.0)], lo, hi - 1e-12)
        sol = least_squares(fun, z0, bounds=(lo, hi), method="trf", x_scale="jac")
        if best is None or sol.cost < best.cost:
            best = sol
    assert best is not None
    z = best.x
    # back to (F_c, F_s, v_s, B): F_s = F_c + dF, a linear map T
    tmat = np.eye(4)
    tmat[1, 0] = 1.0
    cov = tmat @ _covariance(best.jac, best.fun) @ tmat.T
    return np.array([z[0], z[0] + z[1], z[2], z[3]]), cov, float(np.sqrt(np.mean((best.fun * sigma) ** 2)))


def lugre_friction(theta: Sequence[float], t: F64, v: F64) -> F64:
    """LuGre's friction, N, along the velocity v(t) (held over each sample):
    the bristle state z integrated exactly per sample (ż = v - σ0 |v| z / g(v)
    is linear in z at fixed v), starting in steady sliding (or at rest, z = 0).
    theta: (F_c, F_s, v_s, σ2, σ0, σ1)."""
    f_c, f_s, v_s, s2, s0, s1 = (float(c) for c in theta)
    g = f_c + (f_s - f_c) * np.exp(-((v / v_s) ** 2))
    rate = s0 * np.abs(v) / np.maximum(g, 1e-12)
    z_ss = np.sign(v) * g / s0
    decay = np.exp(-rate[:-1] * np.diff(t))
    z = np.empty(len(v))
    z[0] = z_ss[0]
    zk = float(z[0])
    zss, dec = z_ss[:-1].tolist(), decay.tolist()
    zl = [zk]
    for k in range(len(v) - 1):
        zk = zss[k] + (zk - zss[k]) * dec[k]
        zl.append(zk)
    z[:] = zl
    zdot = v - rate * z
    return s0 * z + s1 * zdot + s2 * v


def _fit_lugre(least_squares: Any, curve: F64, t: F64, v: F64, f_f: F64) -> tuple[F64, F64, float]:
    """All six LuGre parameters to every sample, from the curve and σ0 = 1e5 N/m, σ1 = 1e3 N s/m."""
    scale = np.concatenate([np.maximum(np.abs(curve), 1e-6), [1e5, 1e3]])
    lo = np.array([0.0, 0.0, 1e-6, 0.0, 1.0, 0.0]) / scale
    hi = np.array([1e6, 1e6, 100.0, 1e9, 1e9, 1e9]) / scale

    def fun(z: F64) -> F64:
        th = z * scale
        if th[1] < th[0]:  # F_s >= F_c: the curve's own ordering, kept by a penalty-free clamp
            th[1] = th[0]
        return lugre_friction(th, t, v) - f_f

    z0 = np.clip(np.concatenate([curve, [1e5, 1e3]]) / scale, lo, hi)
    sol = least_squares(fun, z0, bounds=(lo, hi), method="trf", x_scale="jac")
    theta = sol.x * scale
    theta[1] = max(theta[1], theta[0])
    cov = _covariance(sol.jac, sol.fun) * np.outer(scale, scale)
    return theta, cov, float(np.sqrt(np.mean(sol.fun ** 2)))


#: The default speeds of :func:`pull_test`, m/s: a decade below and above the default Stribeck velocity (10 mm/s).
PULL_SPEEDS = (0.002, 0.004, 0.008, 0.015, 0.03, 0.06, 0.1)


def pull_test(params: ActuatorParams | None = None, *, speeds: Sequence[float] = PULL_SPEEDS, travel: float = 0.6,
              rate: float = 1000.0, dwell: float = 0.2, ramp: float = 0.05) -> tuple[F64, F64, F64]:
    """The rig's command for a pull test: for each speed, a stroke toward +x
    and one back toward -x, each at that constant speed over ``travel``
    times the stroke (centred), reached in ``ramp`` s and left in ``ramp`` s,
    with ``dwell`` s at rest between strokes.

    Returns:
        (t s, x_d m, v_d m/s), sampled at ``rate`` Hz, from rest at -travel L/2.

    Raises:
        InputError: a speed not within (0, 10] m/s, travel not within (0, 1),
            rate, dwell or ramp out of range.
    """
    p = ActuatorParams() if params is None else params
    sp = np.asarray(speeds, float)
    if sp.ndim != 1 or sp.size == 0 or np.any(~(sp > 0.0)) or np.any(sp > 10.0):
        raise InputError(f"argument 'speeds': {speeds!r}, speeds within (0, 10] m/s, at least one")
    if not 0.0 < travel < 1.0:
        raise InputError(f"argument 'travel': {travel!r}, a fraction of the stroke within (0, 1)")
    if not 1.0 <= rate <= 1e6:
        raise InputError(f"argument 'rate': {rate!r}, within [1, 1e6] Hz")
    if not 0.0 <= dwell <= 60.0 or not 0.0 < ramp <= 10.0:
        raise InputError(f"arguments 'dwell', 'ramp': {dwell!r}, {ramp!r}: dwell within [0, 60] s, ramp (0, 10] s")
    half = 0.5 * travel * p.stroke
    dt = 1.0 / rate
    vel: list[F64] = [np.zeros(round(dwell * rate))]
    for s in sp:
        for sign in (1.0, -1.0):
            t_ramp = min(ramp, 2.0 * half / s / 3.0)
            cruise = (2.0 * half - s * t_ramp) / s  # a ramp up and down of t_ramp each cover s t_ramp
            nr, nc = max(1, round(t_ramp * rate)), max(1, round(cruise * rate))
            up = np.linspace(0.0, s, nr, endpoint=False)
            vel += [sign * up, np.full(nc, sign * s), sign * up[::-1], np.zeros(round(dwell * rate))]
    v_d = np.concatenate(vel)
    x_d: F64 = -half + np.concatenate([[0.0], np.cumsum(v_d[:-1]) * dt])
    t = np.arange(len(v_d), dtype=np.float64) * dt
    return t, x_d, v_d


def run_pull_test(plant: Any, t: F64, x_d: F64, v_d: F64, *, stiffness: float = 1e6, damping: float | None = None,
                  substeps: int = 10) -> dict[str, F64]:
    """A simulated rig: the rod driven along (x_d, v_d) by a stiff spring and
    damper (its force recorded as the rig's load cell reads it), the valves
    open to exhaust, on ``plant`` (a ``Plant`` or ``FidelityPlant``, started at
    rest at x_d[0]). Returns the true x, v, force (opposing +x, as ``f_ext``),
    p_a, p_b per sample, for :func:`fit_friction`."""
    p = plant.params
    k = float(stiffness)
    b = 2.0 * math.sqrt(k * p.mass) if damping is None else float(damping)
    dt = float(t[1] - t[0])
    if not math.isclose(plant.dt * substeps, dt, rel_tol=1e-9):
        raise InputError(f"argument 'substeps': plant.dt ({plant.dt:g} s) x {substeps} is not the sample period "
                         f"{dt:g} s")
    plant.reset((float(x_d[0]), 0.0, p.p_atm, p.p_atm))
    amax = p.valve_area_max
    n = len(t)
    rows = np.empty((n, 5))
    s = plant.state
    for i in range(n):
        f_rig = -(k * (x_d[i] - s[0]) + b * (v_d[i] - s[1]))
        rows[i] = (s[0], s[1], f_rig, s[2], s[3])
        if i + 1 < n:
            s = plant.step(-amax, -amax, f_rig, n=substeps)
    return {c: rows[:, j] for j, c in enumerate(("x", "v", "force", "p_a", "p_b"))}
