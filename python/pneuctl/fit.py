"""Fitting the model's parameters to logs (identification).

``fit`` stands on :func:`scipy.optimize.least_squares` (bounded trust
region, ``method="trf"``); the library supplies the residuals and the
finite-difference Jacobian, both computed in Rust: one batch of
``len(free) + 1`` replays per Jacobian (``pneuctl._core._replay``).

Two ways to compare the model with a log:

- ``method="chambers"`` (the default): the chambers alone, driven by the
  logged valve commands (zero-order hold) and the logged motion x, v
  (the cubic Hermite through the samples; v, if not logged, is the
  derivative of the cubic spline through x). Pressures are the outputs; this fit
  "in pieces" does not drift, and it sees the valve and chamber parameters
  (discharge coefficient, valve size, dead length, polytropic exponent,
  supply, valve lag) but not the piston's (friction, damping, mass).
- ``method="replay"``: the whole plant from the commands, restarted from
  the logged state every ``window`` seconds (multiple shooting: an
  open-loop replay of an integrating plant drifts). Outputs x, v (when
  logged) and the pressures; it sees the piston's parameters too.
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from . import _core
from ._core import ActuatorParams
from .errors import InputError, PneuctlTypeError, PneuctlWarning
from .log import Log

F64 = npt.NDArray[np.float64]

#: The parameters a fit may free, with default bounds (SI units): those of
#: ActuatorParams that the model uses, and the valve spool time constant
#: (a plant option, not a field of ActuatorParams).
FREE_BOUNDS: dict[str, tuple[float, float]] = {
    "discharge_coeff": (0.05, 1.0),
    "valve_area_max": (1e-8, 1e-3),
    "dead_length": (1e-4, 0.1),
    "polytropic_n": (1.0, 1.4),
    "p_supply": (1.2e5, 2.0e6),
    "temperature": (200.0, 400.0),
    "coulomb_friction": (0.0, 1000.0),
    "damping": (0.0, 5000.0),
    "mass": (1e-3, 1000.0),
    "valve_time_constant": (1e-5, 0.1),
}
#: What the chamber-only comparison cannot see (the piston's parameters).
PISTON_ONLY = ("coulomb_friction", "damping", "mass")
#: |correlation| above which two parameters are reported as not told apart.
CORR_LIMIT = 0.95
#: Consecutive samples per block of the covariance's block sandwich.
BLOCK_SAMPLES = 100


@dataclass
class FitResult:
    """The outcome of :func:`fit`.

    Attributes:
        params: the fitted ActuatorParams (params0 with the free ones replaced).
        valve_time_constant: the fitted (or given) valve lag τ, s (None: ideal).
        free: the freed parameters' names, in order.
        values: their fitted values (SI units).
        stderr: their standard errors from the Jacobian at the optimum
            (weighted least squares, each channel weighted by the inverse
            of its residual RMS), same units.
        corr: their correlation matrix.
        channels: the compared channels ("x", "v", "p_a", "p_b").
        residuals: per channel, simulated - measured at the log's samples
            (all logs joined).
        nrmse: per channel, ``||r|| / ||y - mean(y)||``.
        fit_percent: per channel, ``100 (1 - nrmse)`` (100: perfect).
        method, cost, nfev, success, message: as least_squares reports them.
        unidentifiable: pairs (name, name, corr) with |corr| > 0.95, and names
            in a near-singular direction of J.
        p_start: per log, the fitted starting pressures (p_a, p_b), Pa
            absolute, of a whole-log chambers replay (estimated with the
            parameters; their uncertainty is in the others' standard
            errors); empty for shooting windows and method="replay".
    """

    params: ActuatorParams
    valve_time_constant: float | None
    free: tuple[str, ...]
    values: F64
    stderr: F64
    corr: F64
    channels: tuple[str, ...]
    residuals: dict[str, F64]
    nrmse: dict[str, float]
    fit_percent: dict[str, float]
    method: str
    cost: float
    nfev: int
    success: bool
    message: str
    unidentifiable: list[tuple[str, str, float]] = field(default_factory=list)
    t: F64 = field(default_factory=lambda: np.zeros(0))
    measured: dict[str, F64] = field(default_factory=dict)
    simulated: dict[str, F64] = field(default_factory=dict)
    p_start: list[tuple[float, float]] = field(default_factory=list)

    def interval(self, level: float = 0.95) -> dict[str, tuple[float, float]]:
        """Normal-approximation confidence intervals per free parameter."""
        from scipy.stats import norm

        z = float(norm.ppf(0.5 + level / 2.0))
        return {n: (float(v - z * s), float(v + z * s))
                for n, v, s in zip(self.free, self.values, self.stderr, strict=True)}

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able data (``from_dict`` rebuilds the result)."""
        return {
            "params": self.params.to_dict(),
            "valve_time_constant": self.valve_time_constant,
            "free": list(self.free),
            "values": self.values.tolist(),
            "stderr": self.stderr.tolist(),
            "corr": self.corr.tolist(),
            "channels": list(self.channels),
            "residuals": {k: v.tolist() for k, v in self.residuals.items()},
            "nrmse": dict(self.nrmse),
            "fit_percent": dict(self.fit_percent),
            "method": self.method,
            "cost": self.cost,
            "nfev": self.nfev,
            "success": self.success,
            "message": self.message,
            "unidentifiable": [list(u) for u in self.unidentifiable],
            "t": self.t.tolist(),
            "measured": {k: v.tolist() for k, v in self.measured.items()},
            "simulated": {k: v.tolist() for k, v in self.simulated.items()},
            "p_start": [list(ps) for ps in self.p_start],
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> FitResult:
        """The result ``to_dict`` gave."""
        arr = np.asarray
        return cls(
            params=ActuatorParams(**d["params"]),
            valve_time_constant=d["valve_time_constant"],
            free=tuple(d["free"]),
            values=arr(d["values"], float),
            stderr=arr(d["stderr"], float),
            corr=arr(d["corr"], float).reshape(len(d["free"]), len(d["free"])),
            channels=tuple(d["channels"]),
            residuals={k: arr(v, float) for k, v in d["residuals"].items()},
            nrmse=dict(d["nrmse"]),
            fit_percent=dict(d["fit_percent"]),
            method=d["method"],
            cost=float(d["cost"]),
            nfev=int(d["nfev"]),
            success=bool(d["success"]),
            message=str(d["message"]),
            unidentifiable=[(str(a), str(b), float(c)) for a, b, c in d["unidentifiable"]],
            t=arr(d["t"], float),
            measured={k: arr(v, float) for k, v in d["measured"].items()},
            simulated={k: arr(v, float) for k, v in d["simulated"].items()},
            p_start=[(float(a), float(b)) for a, b in d.get("p_start", [])],
        )

    def plot(self, path: str | os.PathLike[str] | None = None) -> Any:
        """Measured vs simulated, one panel per channel; saved to ``path``
        if given. Returns the matplotlib Figure."""
        from .plotting import pyplot

        plt = pyplot()
        fig, axes = plt.subplots(len(self.channels), 1, sharex=True, figsize=(8, 2.2 * len(self.channels)))
        axes = np.atleast_1d(axes)
        units = {"x": "m", "v": "m/s", "p_a": "Pa", "p_b": "Pa"}
        for ax, c in zip(axes, self.channels, strict=True):
            ax.plot(self.t, self.measured[c], lw=0.8, label="measured")
            ax.plot(self.t, self.simulated[c], lw=0.8, label="simulated")
            ax.set_ylabel(f"{c} [{units[c]}]")
            ax.set_title(f"{c}: fit {self.fit_percent[c]:.1f} %", fontsize=9)
        axes[0].legend(fontsize=8)
        axes[-1].set_xlabel("t [s]")
        fig.tight_layout()
        if path is not None:
            fig.savefig(path, dpi=120)
        return fig


def _velocity(log: Log) -> F64:
    """The logged v, or the derivative of the cubic spline through x (not
    a central difference: its O(dt^2) truncation error, largest where the
    valves step, biases the fit by more than its standard error; the
    spline's is O(dt^3), and its noise gain on a quantised x about the same)."""
    if log.v is not None:
        return log.v
    from scipy.interpolate import CubicSpline

    return np.asarray(CubicSpline(log.t, log.x)(log.t, 1), dtype=np.float64)


def _slowest_time_constant(p: ActuatorParams, tau: float | None, method: str) -> float:
    """The model's slowest time constant, s: the valve lag, a chamber's
    fill time at choked flow through the fully open valve (p V / (n R T
    ṁ_max)), and for the whole plant the piston's M / B."""
    psi = math.sqrt(p.kappa / (p.gas_constant * p.temperature) * (2.0 / (p.kappa + 1.0))
                    ** ((p.kappa + 1.0) / (p.kappa - 1.0)))
    mdot_per_pa = p.discharge_coeff * p.valve_area_max * psi
    v_max = p.area_a * (p.stroke + p.dead_length)
    fill = v_max / (p.polytropic_n * p.gas_constant * p.temperature * mdot_per_pa)
    out = max(tau or 0.0, fill)
    if method == "replay" and p.damping > 0.0:
        out = max(out, min(p.mass / p.damping, 1.0))
    return out


def _check_log(log: Log, p: ActuatorParams, tau: float | None, method: str, i: int) -> float:
    if not isinstance(log, Log):
        raise PneuctlTypeError(f"argument 'log': item {i} is not a pneuctl.Log but a {type(log).__name__}")
    if not log.uniform:
        raise InputError(f"log {i}, column 't': unevenly sampled; resample it explicitly (log.resample(rate))")
    duration = float(log.t[-1] - log.t[0])
    slow = _slowest_time_constant(p, tau, method)
    if duration < slow:
        raise InputError(
            f"log {i}, column 't': row {len(log) - 1} ends the log at {duration:g} s, shorter than the model's "
            f"slowest time constant ({slow:g} s): the log cannot show it; record at least a few of them")
    for col in ("area_a", "area_b"):
        a = getattr(log, col)
        bad = np.flatnonzero(~(np.abs(a) <= p.valve_area_max))
        if len(bad):
            raise InputError(f"log {i}, column '{col}': row {bad[0]} is {a[bad[0]]:g} m^2, outside "
                             f"[-valve_area_max, valve_area_max] = ±{p.valve_area_max:g} m^2")
    return float(log.dt)


class _Problem:
    """The residual and Jacobian of one fit, in scaled coordinates z = θ / scale."""

    def __init__(self, logs: Sequence[Log], params0: ActuatorParams, tau0: float | None, free: tuple[str, ...],
                 method: str, weights: Mapping[str, float] | None, window: float | None, substeps: int,
                 threads: int) -> None:
        self.logs = list(logs)
        self.params0 = params0
        self.tau0 = tau0
        self.free = free
        self.method = method
        self.substeps = substeps
        self.threads = threads
        self.channels: tuple[str, ...] = ("p_a", "p_b") if method == "chambers" else (
            ("x", "v", "p_a", "p_b") if all(lg.v is not None for lg in logs) else ("x", "p_a", "p_b"))
        self.cols = {"x": 0, "v": 1, "p_a": 2, "p_b": 3}
        self.dts = [_check_log(lg, params0, tau0, method, i) for i, lg in enumerate(logs)]
        self.v = [_velocity(lg) for lg in logs]
        self.windows = [len(lg) if window is None else max(2, round(window / dt))
                        for lg, dt in zip(logs, self.dts, strict=True)]
        meas = {c: np.concatenate([getattr(lg, c) if c != "v" else v for lg, v in zip(logs, self.v, strict=True)])
                for c in self.channels}
        self.measured = meas
        if weights is None:
            scale = {c: float(np.std(meas[c])) or 1.0 for c in self.channels}
        else:
            unknown = set(weights) - set(self.channels)
            if unknown:
                raise InputError(f"argument 'weights': channel(s) {sorted(unknown)} not compared; the channels "
                                 f"are {list(self.channels)}")
            scale = {c: 1.0 / float(weights.get(c, 1.0 / (float(np.std(meas[c])) or 1.0))) for c in self.channels}
        self.w = {c: 1.0 / scale[c] for c in self.channels}
        theta0 = np.array([self._get(params0, tau0, n) for n in free])
        lo = np.array([FREE_BOUNDS[n][0] for n in free])
        hi = np.array([FREE_BOUNDS[n][1] for n in free])
        # The chambers replayed over a whole log start from its first logged
        # pressures, as noisy as every other sample: an error there decays
        # with the fill time, like a change of the discharge coefficient or
        # the valve lag, and (measured) makes the spread of those estimates
        # 1.2-1.5 times the standard error. So those starts are estimated
        # too (nuisance parameters, two per log, scaled by the logged value).
        self.n_free = len(free)
        self.fit_start = method == "chambers" and window is None
        self.start_names = [f"log {i} {c}[0]" for i in range(len(logs)) for c in ("p_a", "p_b")] \
            if self.fit_start else []
        p_first = [float(getattr(lg, c)[0]) for lg in logs for c in ("p_a", "p_b")] if self.fit_start else []
        self.scale = np.concatenate([np.where(np.abs(theta0) > 0, np.abs(theta0), hi - lo), p_first])

    @staticmethod
    def _get(p: ActuatorParams, tau: float | None, name: str) -> float:
        if name == "valve_time_constant":
            return 1.6e-3 if tau is None else tau
        return float(getattr(p, name))

    def model(self, z: F64) -> tuple[ActuatorParams, float | None]:
        theta = z[:self.n_free] * self.scale[:self.n_free]
        ch = {n: float(v) for n, v in zip(self.free, theta, strict=True) if n != "valve_time_constant"}
        tau = float(theta[self.free.index("valve_time_constant")]) if "valve_time_constant" in self.free \
            else self.tau0
        if "polytropic_n" in ch:
            ch["polytropic_n"] = min(ch["polytropic_n"], self.params0.kappa)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", PneuctlWarning)
            return self.params0.replace(**ch), tau

    def simulate(self, zs: Sequence[F64]) -> list[dict[str, F64]]:
        """Per parameter set, the simulated channels over all logs, joined."""
        models = [self.model(z) for z in zs]
        ps = [m[0] for m in models]
        taus = [m[1] for m in models]
        parts: list[F64] = []
        for i, (lg, dt, v, win) in enumerate(zip(self.logs, self.dts, self.v, self.windows, strict=True)):
            k = self.n_free + 2 * i
            starts: list[tuple[float, float] | None] | None = [
                (float(z[k] * self.scale[k]), float(z[k + 1] * self.scale[k + 1])) for z in zs] \
                if self.fit_start else None
            out, _ = _core._replay(ps, taus, dt, lg.area_a, lg.area_b, lg.x, v, lg.p_a, lg.p_b, lg.f_env,
                                   self.method, self.substeps, win, self.threads, starts)
            parts.append(out)
        return [{c: np.concatenate([o[k, :, self.cols[c]] for o in parts]) for c in self.channels}
                for k in range(len(zs))]

    def residual_of(self, sim: Mapping[str, F64]) -> F64:
        return np.concatenate([(sim[c] - self.measured[c]) * self.w[c] for c in self.channels])

    def fun(self, z: F64) -> F64:
        return self.residual_of(self.simulate([z])[0])

    def jac(self, z: F64, lo: F64, hi: F64) -> F64:
        """Forward differences, the n_free + 1 runs in one Rust batch; a
        step that would leave the bounds goes the other way."""
        h = 1e-6 * np.maximum(np.abs(z), 1.0)
        step = np.where(z + h <= hi, h, -h)
        zs = [z] + [z + step[j] * np.eye(len(z))[j] for j in range(len(z))]
        sims = self.simulate(zs)
        r0 = self.residual_of(sims[0])
        return np.column_stack([(self.residual_of(s) - r0) / step[j] for j, s in enumerate(sims[1:])])


def fit(log: Log | Sequence[Log], params0: ActuatorParams | None = None, *,
        free: Sequence[str] = ("discharge_coeff", "dead_length", "polytropic_n", "valve_time_constant"),
        bounds: Mapping[str, tuple[float, float]] | None = None, weights: Mapping[str, float] | None = None,
        method: str = "chambers", window: float | None = None, multistart: int = 0,
        valve_time_constant: float | None = None, substeps: int = 4, threads: int | None = None,
        seed: int = 0) -> FitResult:
    """Fit the free parameters of ``params0`` to one log or several (jointly).

    Args:
        log: a ``pneuctl.Log`` or a list of them, each uniformly sampled.
        params0: the starting parameters (default: ActuatorParams()).
        free: names to fit, from ``FREE_BOUNDS`` (the ActuatorParams fields
            the model uses, and ``valve_time_constant``).
        bounds: per name, (lo, hi) overriding ``FREE_BOUNDS``.
        weights: per channel, the weight of its residual (default: 1 / the
            channel's standard deviation).
        method: "chambers" (pressures from the logged motion) or "replay"
            (the whole plant, in shooting windows).
        window: shooting window, s (default: the whole log).
        multistart: extra starts drawn uniformly within the bounds; the best is kept.
        valve_time_constant: the valve lag τ, s, of params0 (None: ideal,
            unless freed: then it starts at 1.6e-3).
        substeps: RK4 steps per log sample.
        threads: threads of the replay batches (default: the CPU count).
        seed: seed of the multistart draws.

    Returns:
        FitResult.

    Raises:
        InputError: an unknown or duplicate free name, bounds that do not
            contain the start, a bad log (uneven, too short, commands out of range).

    Warns:
        PneuctlWarning: parameters the logs cannot tell apart (|corr| > 0.95
            or a near-singular Jacobian).
    """
    from scipy.optimize import least_squares  # scipy only when fitting (the library imports without it)

    if isinstance(log, Log):
        logs = [log]
    elif isinstance(log, (list, tuple)):
        logs = list(log)
    else:  # not iterated: a lying __len__ or a huge array is refused by its type, before any work
        raise PneuctlTypeError(f"argument 'log': a pneuctl.Log or a list of them, not {type(log).__name__}")
    if not logs:
        raise InputError("argument 'log': no logs given")
    p0 = ActuatorParams() if params0 is None else params0
    if not isinstance(p0, ActuatorParams):
        raise InputError(f"argument 'params0': an ActuatorParams, got {type(p0).__name__}")
    if method not in ("chambers", "replay"):
        raise InputError(f"argument 'method': {method!r}, expected 'chambers' or 'replay'")
    free_t = tuple(free)
    for n in free_t:
        if n not in FREE_BOUNDS:
            raise InputError(f"argument 'free': {n!r} is not a parameter a fit can free; choose from "
                             f"{sorted(FREE_BOUNDS)}")
    if len(set(free_t)) != len(free_t) or not free_t:
        raise InputError(f"argument 'free': {list(free_t)}, at least one name, each once")
    if method == "chambers" and any(n in PISTON_ONLY for n in free_t):
        warnings.warn(f"method='chambers' compares pressures driven by the measured motion: "
                      f"{[n for n in free_t if n in PISTON_ONLY]} do not enter it (use method='replay')",
                      PneuctlWarning, stacklevel=2)
    tau0 = valve_time_constant
    bnd = dict(FREE_BOUNDS)
    for n, b in (bounds or {}).items():
        if n not in free_t:
            raise InputError(f"argument 'bounds': {n!r} is not free")
        lo_, hi_ = float(b[0]), float(b[1])
        if not lo_ < hi_:
            raise InputError(f"argument 'bounds': {n!r} = {b}, need lo < hi")
        bnd[n] = (lo_, hi_)
    prob = _Problem(logs, p0, tau0, free_t, method, weights, window, int(substeps),
                    int(threads or os.cpu_count() or 1))
    nf = len(free_t)
    lo = np.array([bnd[n][0] for n in free_t]) / prob.scale[:nf]
    hi = np.array([bnd[n][1] for n in free_t]) / prob.scale[:nf]
    z0 = np.array([prob._get(p0, tau0, n) for n in free_t]) / prob.scale[:nf]
    for n, z, a, b in zip(free_t, z0, lo, hi, strict=True):
        if not a <= z <= b:
            raise InputError(f"argument 'params0': {n} = {z * prob.scale[free_t.index(n)]:g} is outside its "
                             f"bounds [{a * prob.scale[free_t.index(n)]:g}, {b * prob.scale[free_t.index(n)]:g}]")
    rng = np.random.default_rng(seed)
    starts = [z0] + [lo + (hi - lo) * rng.uniform(size=len(z0)) for _ in range(int(multistart))]
    # The starting pressures (scaled by the logged ones) start as logged, within ±50 %.
    ns = len(prob.start_names)
    starts = [np.concatenate([zs, np.ones(ns)]) for zs in starts]
    lo, hi = np.concatenate([lo, np.full(ns, 0.5)]), np.concatenate([hi, np.full(ns, 1.5)])
    best = None
    for zs in starts:
        sol = least_squares(prob.fun, zs, jac=lambda z: prob.jac(z, lo, hi), bounds=(lo, hi), method="trf",
                            x_scale="jac")
        if best is None or sol.cost < best.cost:
            best = sol
    assert best is not None
    return _result(prob, best, lo, hi)


def _result(prob: _Problem, sol: Any, lo: F64, hi: F64) -> FitResult:
    z = sol.x
    sim = prob.simulate([z])[0]
    resid = {c: sim[c] - prob.measured[c] for c in prob.channels}
    # Weighted least squares, each channel's noise taken as its residual RMS;
    # the covariance the block sandwich (cluster-robust, blocks of
    # BLOCK_SAMPLES consecutive samples of all channels): the residual of a
    # log is not white (the measured motion drives the chambers with its own
    # noise), and the plain (J^T J)^-1 s^2 understates the spread.
    jw = prob.jac(z, lo, hi)
    rw = prob.residual_of(sim)
    n = len(z)
    nf = prob.n_free
    names = [*prob.free, *prob.start_names]
    _, s, vt = np.linalg.svd(jw, full_matrices=False)
    unident: list[tuple[str, str, float]] = []
    tol = s[0] * 1e-8 if len(s) and s[0] > 0 else 1.0
    sinv = np.where(s > tol, 1.0 / np.where(s > 0, s, 1.0), 0.0)
    bread = (vt.T * sinv**2) @ vt
    m = len(prob.measured[prob.channels[0]])
    block = np.tile(np.arange(m) // BLOCK_SAMPLES, len(prob.channels))
    g = np.zeros((int(block.max()) + 1, n))
    np.add.at(g, block, jw * rw[:, None])
    cov_z = bread @ (g.T @ g) @ bread
    stderr_all = np.sqrt(np.maximum(np.diag(cov_z), 0.0)) * prob.scale
    stderr = stderr_all[:nf]
    d = np.sqrt(np.maximum(np.diag(cov_z), 1e-300))
    corr = (cov_z / np.outer(d, d))[:nf, :nf]
    for j in range(n):
        if s[j] <= tol:
            weak = [names[k] for k in np.flatnonzero(np.abs(vt[j]) > 0.3)] or [
                names[int(np.argmax(abs(vt[j])))]]
            unident.append((", ".join(weak), "the log does not depend on it" if len(weak) == 1
                            else "only a combination of them is seen", float("nan")))
    for i in range(nf):
        for j in range(i + 1, nf):
            if abs(corr[i, j]) > CORR_LIMIT:
                unident.append((prob.free[i], prob.free[j], float(corr[i, j])))
    if unident:
        said = "; ".join(f"{a} ({b})" if math.isnan(c) else f"{a} and {b} (corr {c:+.3f})" for a, b, c in unident)
        warnings.warn(f"the log(s) cannot tell these parameters apart: {said}; their standard errors are not "
                      "meaningful (excite the bench differently, or fix one of them)", PneuctlWarning, stacklevel=3)
    nrmse = {c: float(np.linalg.norm(resid[c]) / (np.linalg.norm(prob.measured[c] - prob.measured[c].mean())
                                                 or 1.0)) for c in prob.channels}
    p, tau = prob.model(z)
    t = np.concatenate([lg.t for lg in prob.logs])
    p_start = [(float(a), float(b)) for a, b in (z[nf:] * prob.scale[nf:]).reshape(-1, 2)]
    return FitResult(params=p, valve_time_constant=tau, free=prob.free, values=z[:nf] * prob.scale[:nf],
                     stderr=stderr,
                     corr=corr, channels=prob.channels, residuals=resid, nrmse=nrmse,
                     fit_percent={c: 100.0 * (1.0 - v) for c, v in nrmse.items()}, method=prob.method,
                     cost=float(sol.cost), nfev=int(sol.nfev), success=bool(sol.success), message=str(sol.message),
                     unidentifiable=unident, t=t, measured=dict(prob.measured), simulated=sim, p_start=p_start)


def write_report(res: FitResult, out: str | os.PathLike[str], *, plots: bool = True) -> list[str]:
    """Write ``fit.md`` (findings first), ``fit.json`` (``to_dict``) and,
    with ``plots``, ``fit.png`` (measured vs simulated) into ``out``.
    Returns the paths written."""
    import json
    from pathlib import Path

    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    ci = res.interval(0.95)
    worst = min(res.fit_percent, key=lambda c: res.fit_percent[c])
    lines = ["# Fit", "", "## Findings", ""]
    lines.append("- Fit (100 (1 - NRMSE)) per channel: "
                 + ", ".join(f"{c} {res.fit_percent[c]:.1f} %" for c in res.channels)
                 + f"; the worst is {worst}.")
    for n, v, s in zip(res.free, res.values, res.stderr, strict=True):
        lo, hi = ci[n]
        lines.append(f"- {n} = {v:.6g} ± {s:.3g} (95 %: [{lo:.6g}, {hi:.6g}])")
    if res.unidentifiable:
        lines.append("- Not told apart by this log: " + "; ".join(
            f"{a} ({b})" if math.isnan(c) else f"{a} and {b} (corr {c:+.3f})" for a, b, c in res.unidentifiable))
    else:
        lines.append(f"- Every pair of free parameters has |corr| <= {CORR_LIMIT}.")
    lines += ["", "## Details", "", f"- method: {res.method}; least_squares (trf): {res.message} "
              f"({res.nfev} evaluations, cost {res.cost:.6g})", "", "Correlation matrix:", "",
              "| | " + " | ".join(res.free) + " |", "|---" * (len(res.free) + 1) + "|"]
    for n, row in zip(res.free, res.corr, strict=True):
        lines.append(f"| {n} | " + " | ".join(f"{c:+.3f}" for c in row) + " |")
    written = []
    md = d / "fit.md"
    md.write_text("\n".join(lines) + "\n", encoding="utf-8")
    js = d / "fit.json"
    js.write_text(json.dumps(res.to_dict()), encoding="utf-8")
    written += [str(md), str(js)]
    if plots:
        png = d / "fit.png"
        fig = res.plot(png)
        from .plotting import pyplot

        pyplot().close(fig)
        written.append(str(png))
    return written
