"""Monte-Carlo robustness: the paper's controller on benches it was not tuned for.

The study's method (the last section of robustness.md) is :data:`METHOD`.
"""

from __future__ import annotations

import functools
import math
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._core import ActuatorParams, Sensors, SlidingModeController
from ..errors import InputError
from ..sim import BatchResult
from ..sweep import SweepResult, make_executor, sweep
from .bench import CONTROLLERS, ContactSetup, build, contact_metrics
from .harness import Progress, method_section, report_written, write_results
from .scenarios import BENCH_SENSORS, SCENARIOS

__all__ = ["TOLERANCES", "UNCERTAIN", "Uncertainty", "findings", "make_executor", "run_study", "sample",
           "sensitivity", "write_study"]

#: The study's method, the last section of robustness.md (a module-level string: ``python -OO`` keeps it).
METHOD = """Monte-Carlo robustness: the paper's controller on benches it was not tuned for.

A real bench differs from Table 1 in ways nobody measures exactly: the
payload, the valves' discharge coefficient, how adiabatic the chambers
are, friction, the bore, the supply pressure, the valve spool's lag, the
noise of its sensors. This study draws N such benches at random (the
distributions in :data:`UNCERTAIN`), one parameter vector per run, and runs
two tasks on each, with :func:`pneuctl.sweep`:

- **Fig. 4** (``scenarios.SCENARIOS["fig4"]``): x_d a 40 mm sine at
  0.5 Hz, K_d a 3 kN/m sine around 8 kN/m, 6 s, 1 kHz controller with 10
  RK4 substeps, the bench's sensors (noisy, quantized pressures, 1 µm
  encoder, one sample of delay; ``scenarios.BENCH_SENSORS``); metrics after
  the first second.
- **Contact** (the contact bench's proposed controller, ``bench.build`` on
  ``ContactSetup()``): approach a 1e5 N/m wall (ζ_env 0.1) at 5 cm/s from
  rest 40 mm before it, hold F_c = 50 N; the contact study's sensors and
  metrics (``bench.contact_metrics``: the verdict, the steady force and
  the oscillation amplitude over the last 0.5 s).

The controller keeps its nominal model (Table 1) in every run: it is tuned
once and meets every bench as it is. Each run's sensors get their own noise
seed, derived from one base seed by :func:`pneuctl.sweep.run_seeds` (the
results do not depend on the chunking or the executor). Both tasks run on
the same N parameter vectors.

Tolerances (:data:`TOLERANCES`, paper level: the errors Sec. VII shows):
Fig. 4 RMS position error < 0.5 mm, RMS force error < 2 N, RMS stiffness
error < 10 % of the mean demand; contact: the verdict "stable" and the
steady wall force within 5 % of F_c.

Sensitivity: for every metric, each parameter's Spearman rank correlation
with it (monotone effects, with their sign), and its first-order share of
the metric's rank variance, ``Var(E[rank Y | X_i]) / Var(rank Y)``
estimated by binning X_i into equal-count bins (a given-data estimate of
the first-order Sobol index of the rank-transformed metric, which also sees
non-monotone effects, such as an error whose magnitude grows with a
parameter's deviation either way; corrected for its bias under no effect,
(bins - 1) / (N - 1), and clipped at 0). Parameters are ranked by that
first-order share; ρ gives the direction of the monotone part.
"""


@dataclass(frozen=True)
class Uncertainty:
    """One uncertain bench parameter: drawn uniformly (or log-uniformly)
    between ``lo`` and ``hi``, in ``unit``."""

    name: str
    lo: float
    hi: float
    unit: str
    doc: str
    log: bool = False

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """n values."""
        if self.log:
            return np.exp(rng.uniform(math.log(self.lo), math.log(self.hi), n))
        return rng.uniform(self.lo, self.hi, n)


_P = ActuatorParams()
#: The bench's uncertain parameters, with their distributions.
UNCERTAIN: tuple[Uncertainty, ...] = (
    Uncertainty("mass", 0.8 * _P.mass, 1.2 * _P.mass, "kg", "moving mass M: Table 1 ±20 % (payload, fixtures)"),
    Uncertainty("discharge_coeff", 0.6, 0.95, "1", "valve discharge coefficient C_f (Table 1: 0.8)"),
    Uncertainty("polytropic_n", 1.0, 1.4, "1", "polytropic exponent n: isothermal (1) to adiabatic (1.4)"),
    Uncertainty("coulomb_friction", 0.0, 20.0, "N", "Coulomb friction of seals and guides (Table 1: none)"),
    Uncertainty("damping", 0.5 * _P.damping, 3.0 * _P.damping, "N s/m", "viscous friction B: Table 1 x0.5 to x3",
                log=True),
    Uncertainty("area_error", -0.03, 0.03, "1", "bore area error e: A_a (1 + e), A_b = A_a (1 + e) - A_r (the "
                "rod as specified)"),
    Uncertainty("p_supply", 0.9 * _P.p_supply, 1.1 * _P.p_supply, "Pa", "supply pressure P_s: Table 1 ±10 %"),
    Uncertainty("valve_time_constant", 0.8e-3, 3.2e-3, "s", "valve spool lag τ: half to twice the contact "
                "study's 1.6 ms", log=True),
)

#: Paper-level tolerances: (metric, bound, unit, words).
TOLERANCES: dict[str, dict[str, Any]] = {
    "fig4.rms_x_mm": {"below": 0.5, "unit": "mm", "words": "RMS position error < 0.5 mm"},
    "fig4.rms_f_n": {"below": 2.0, "unit": "N", "words": "RMS force error < 2 N"},
    "fig4.rms_k_pct": {"below": 10.0, "unit": "%", "words": "RMS stiffness error < 10 % of the mean demand"},
    "contact.stable": {"equals": True, "unit": "", "words": "the contact verdict is 'stable'"},
    "contact.steady_force_error_pct": {"below": 5.0, "unit": "%", "words": "steady wall force within 5 % of F_c"},
}
#: Benches drawn by default; each runs both tasks, so 10,000 closed-loop runs in all: about 120 CPU-seconds
#: (1 min on two free cores of this machine; 2-3 min while its neighbours build).
DEFAULT_RUNS = 5_000
#: The contact task's wall stiffness, N/m.
K_ENV = 1e5
#: Quantiles reported per metric.
QUANTILES = (0.0, 0.01, 0.05, 0.25, 0.5, 0.75, 0.95, 0.99, 1.0)


def sample(n: int, seed: int = 0) -> dict[str, np.ndarray]:
    """n draws of every :data:`UNCERTAIN` parameter (plain Monte Carlo, independent)."""
    rng = np.random.default_rng(seed)
    return {u.name: u.draw(rng, n) for u in UNCERTAIN}


def plant_overrides(draws: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The draws as simulate_batch ``plant=`` overrides (the bore error applied to both areas)."""
    area_a = _P.area_a * (1.0 + draws["area_error"])
    return {"mass": draws["mass"], "discharge_coeff": draws["discharge_coeff"],
            "polytropic_n": draws["polytropic_n"], "coulomb_friction": draws["coulomb_friction"],
            "damping": draws["damping"], "area_a": area_a, "area_b": area_a - _P.area_rod,
            "p_supply": draws["p_supply"]}


def _contact_reduce(batch: BatchResult, runs: np.ndarray, f_c: float) -> dict[str, np.ndarray]:
    """The contact metrics of each run of a chunk (runs on the worker)."""
    a = batch.arrays
    ms = [contact_metrics(a["t"][j], a["f_env"][j], f_c, a["v"][j], a["f"][j]) for j in range(len(batch))]
    return {"steady_force": np.array([m["steady_force"] for m in ms]),
            "osc_amplitude": np.array([max(m["osc_amplitude"], m["actuator_amplitude"]) for m in ms]),
            "peak_force": np.array([m["peak_force"] for m in ms]),
            "settling_time": np.array([m["settling_time"] for m in ms]),
            "verdict": np.array([m["verdict"] for m in ms])}


def run_fig4(draws: Mapping[str, np.ndarray], executor: Any, seed: int, progress: bool) -> SweepResult:
    """The Fig. 4 task on every drawn bench (metrics reduced on the workers)."""
    sc = SCENARIOS["fig4"]
    return sweep(_P, SlidingModeController(_P), executor=executor, reduce="metrics", seed=seed, progress=progress,
                 duration=sc.duration, x_ref=sc.x_ref, k_ref=sc.k_ref, dt_control=sc.dt_control,
                 substeps=sc.substeps, plant=plant_overrides(draws), sensors=Sensors(**BENCH_SENSORS),
                 valve_time_constant=draws["valve_time_constant"])


def run_contact(draws: Mapping[str, np.ndarray], executor: Any, seed: int, progress: bool) -> SweepResult:
    """The contact task on every drawn bench: the proposed controller and law
    built once on the nominal model, the start state at rest with F = 0 on
    each bench's own areas."""
    cs = ContactSetup()
    kw = build(CONTROLLERS["proposed"], cs, _P, K_ENV)
    plant = plant_overrides(draws)
    p_a = 3.0e5
    n = len(draws["mass"])
    states = np.column_stack([np.full(n, cs.x_start), np.zeros(n), np.full(n, p_a),
                              (p_a * plant["area_a"] - _P.p_atm * _P.area_rod) / plant["area_b"]])
    return sweep(_P, kw["controller"], executor=executor, reduce=functools.partial(_contact_reduce, f_c=cs.f_c),
                 seed=seed, progress=progress, force_law=kw["force_law"], k_ref=kw["k_ref"], wall=cs.wall(K_ENV),
                 states=states, plant=plant, sensors=Sensors(**cs.sensors),
                 valve_time_constant=draws["valve_time_constant"], duration=cs.run_duration(K_ENV),
                 dt_control=cs.dt_control, substeps=cs.substeps)


# ------------------------------------------------------------------------------------------------ statistics

def _ranks(y: np.ndarray) -> np.ndarray:
    """Ranks 0..n-1 with ties averaged (NaN ranks last, as +inf)."""
    y = np.where(np.isnan(y), np.inf, y)
    order = np.argsort(y, kind="stable")
    ys = y[order]
    r = np.empty(len(y))
    start = 0
    edges = np.flatnonzero(np.diff(ys) != 0) + 1
    for stop in [*edges.tolist(), len(y)]:
        r[order[start:stop]] = 0.5 * (start + stop - 1)
        start = stop
    return r


def spearman(x: np.ndarray, y: np.ndarray) -> float:
    """Spearman's rank correlation (ties averaged; NaN if either is constant)."""
    rx, ry = _ranks(np.asarray(x, float)), _ranks(np.asarray(y, float))
    sx, sy = np.std(rx), np.std(ry)
    if sx == 0 or sy == 0:
        return float("nan")
    return float(np.mean((rx - rx.mean()) * (ry - ry.mean())) / (sx * sy))


def first_order(x: np.ndarray, y: np.ndarray, bins: int | None = None) -> float:
    """First-order share of y's rank variance explained by x: Var(E[rank y
    | x bin]) / Var(rank y) over equal-count bins of x, less its bias under
    no effect ((bins - 1) / (N - 1)), clipped at 0 (NaN if y is constant)."""
    n = len(x)
    ry = _ranks(np.asarray(y, float))
    var = np.var(ry)
    if var == 0 or n < 4:
        return float("nan")
    k = bins or int(np.clip(n // 50, 4, 20))
    which = np.minimum((_ranks(np.asarray(x, float)) * k / n).astype(int), k - 1)
    counts = np.bincount(which, minlength=k)
    means = np.bincount(which, weights=ry, minlength=k) / np.maximum(counts, 1)
    explained = float(np.sum(counts * (means - ry.mean()) ** 2) / n) / float(var)
    return max(0.0, explained - (k - 1) / (n - 1))


def sensitivity(draws: Mapping[str, np.ndarray], metrics: Mapping[str, np.ndarray]) -> dict[str, Any]:
    """Per metric, the parameters ranked by their first-order share, with their Spearman ρ."""
    out: dict[str, Any] = {}
    for m, y in metrics.items():
        y = np.asarray(y, float)
        rows: list[dict[str, Any]] = [{"parameter": p, "spearman": spearman(x, y), "first_order": first_order(x, y)}
                                      for p, x in draws.items()]
        rows.sort(key=lambda r: -r["first_order"] if np.isfinite(r["first_order"]) else 1.0)
        out[m] = {"ranked_by": "first_order", "ranking": rows}
    return out


def quantiles(y: np.ndarray) -> dict[str, float]:
    """The :data:`QUANTILES` of y and its mean (over its finite values), and how many were not finite."""
    y = np.asarray(y, float)
    f = y[np.isfinite(y)]
    q = {f"q{round(p * 100):02d}": float(np.quantile(f, p)) if f.size else float("nan") for p in QUANTILES}
    q |= {"mean": float(np.mean(f)) if f.size else float("nan"), "non_finite": int(y.size - f.size)}
    return q


# ------------------------------------------------------------------------------------------------ the study



def run_study(runs: int = DEFAULT_RUNS, seed: int = 0, executor: Any = None, quiet: bool = False) -> dict[str, Any]:
    """Draw ``runs`` benches, run both tasks on each, and summarise: the
    per-run values (``per_run``), quantiles, pass fractions, sensitivity."""
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 10:
        raise InputError(f"argument runs = {runs!r} is invalid: must be an integer >= 10")

    say = Progress(quiet).say
    t0 = time.perf_counter()
    draws = sample(runs, seed)
    say(f"robustness: {runs} benches, Fig. 4 task ({SCENARIOS['fig4'].duration:g} s each)")
    fig4 = run_fig4(draws, executor, seed + 1, not quiet)
    t_fig4 = time.perf_counter() - t0
    say(f"  {t_fig4:.1f} s; contact task ({ContactSetup().run_duration(K_ENV):g} s each)")
    con = run_contact(draws, executor, seed + 2, not quiet)
    t_con = time.perf_counter() - t0 - t_fig4
    say(f"  {t_con:.1f} s")
    cs = ContactSetup()
    m = fig4.metrics
    v = con.value
    per_run: dict[str, np.ndarray] = {
        "fig4.rms_x_mm": m["rms_x"] * 1e3, "fig4.rms_f_n": m["rms_f"], "fig4.rms_k_pct": m["rms_k_rel"] * 100,
        "fig4.max_x_mm": m["max_x"] * 1e3, "fig4.time_saturated_s": m["time_saturated"],
        "contact.steady_force_error_n": v["steady_force"] - cs.f_c,
        "contact.steady_force_error_pct": np.abs(v["steady_force"] - cs.f_c) / cs.f_c * 100,
        "contact.osc_amplitude_n": v["osc_amplitude"], "contact.peak_force_n": v["peak_force"],
        "contact.settling_time_s": v["settling_time"],
    }
    passes = _passes(per_run, v["verdict"])
    per_run |= {"fig4.meets_all": passes["fig4"].astype(float), "contact.meets_all": passes["contact"].astype(float)}
    verdicts = {w: float(np.mean(v["verdict"] == w)) for w in ("stable", "sustained oscillation", "unstable",
                                                               "no contact")}
    study = {
        "runs": runs, "seed": seed, "draws": draws, "per_run": per_run, "verdicts": verdicts,
        "passes": {k: float(np.mean(x)) for k, x in passes.items()},
        "elapsed_s": {"fig4": t_fig4, "contact": t_con, "total": time.perf_counter() - t0},
        "sweeps": {"fig4": _sweep_info(fig4), "contact": _sweep_info(con)},
        "verdict": v["verdict"],
    }
    study["sensitivity"] = sensitivity(draws, {k: x for k, x in per_run.items() if k in _SENSITIVITY})
    return study


#: Metrics whose drivers the study ranks.
_SENSITIVITY = ("fig4.rms_x_mm", "fig4.rms_f_n", "fig4.rms_k_pct", "fig4.meets_all",
                "contact.steady_force_error_n", "contact.osc_amplitude_n", "contact.meets_all")


def _passes(per_run: Mapping[str, np.ndarray], verdict: np.ndarray) -> dict[str, np.ndarray]:
    """Per run and tolerance, whether it is met; and all of a task's at once."""
    out: dict[str, np.ndarray] = {}
    for name, tol in TOLERANCES.items():
        if name == "contact.stable":
            out[name] = verdict == "stable"
        else:
            y = per_run[name]
            out[name] = np.isfinite(y) & (y < tol["below"])
    out["fig4"] = out["fig4.rms_x_mm"] & out["fig4.rms_f_n"] & out["fig4.rms_k_pct"]
    out["contact"] = out["contact.stable"] & out["contact.steady_force_error_pct"]
    return out


def _sweep_info(r: SweepResult) -> dict[str, Any]:
    return {"chunks": len(r.chunks), "chunk_size": r.chunks[0][1] - r.chunks[0][0], "workers": r.workers,
            "elapsed_s": r.elapsed, "chunk_seconds_median": float(np.median(r.chunk_seconds))}


def _top(study: Mapping[str, Any], metric: str, k: int = 2) -> str:
    rows = [r for r in study["sensitivity"][metric]["ranking"] if np.isfinite(r["first_order"])][:k]
    return ", ".join(f"{r['parameter']} (first-order share {r['first_order']:.2f}, ρ = {r['spearman']:+.2f})"
                     for r in rows) or "none"


def findings(study: Mapping[str, Any]) -> list[str]:
    """The study's findings in plain words, every number computed from its runs."""
    n = study["runs"]
    pr = study["per_run"]
    ps = study["passes"]
    q = {k: quantiles(v) for k, v in pr.items()}

    def pct(f: float) -> str:
        return f"{100 * f:.1f} %"

    out = [
        f"**Fig. 4 on {n} random benches: {pct(ps['fig4'])} meet all three tolerances.** Position: "
        f"{pct(ps['fig4.rms_x_mm'])} have an RMS error under 0.5 mm (median {q['fig4.rms_x_mm']['q50']:.3f} mm, "
        f"99th percentile {q['fig4.rms_x_mm']['q99']:.3f} mm). Force: {pct(ps['fig4.rms_f_n'])} under 2 N RMS "
        f"(median {q['fig4.rms_f_n']['q50']:.2f} N, 99th percentile {q['fig4.rms_f_n']['q99']:.2f} N). Stiffness: "
        f"{pct(ps['fig4.rms_k_pct'])} under 10 % RMS (median {q['fig4.rms_k_pct']['q50']:.1f} %, 99th percentile "
        f"{q['fig4.rms_k_pct']['q99']:.1f} %).",
        f"**What drives the Fig. 4 errors:** stiffness: {_top(study, 'fig4.rms_k_pct')}; position: "
        f"{_top(study, 'fig4.rms_x_mm')}; force: {_top(study, 'fig4.rms_f_n')}; meeting all three: "
        f"{_top(study, 'fig4.meets_all')}.",
    ]
    rho_n = _rho(study, "fig4.rms_k_pct", "polytropic_n")
    if np.isfinite(rho_n) and rho_n > 0.5:
        n_draw = study["draws"]["polytropic_n"]
        ok = pr["fig4.rms_k_pct"] < TOLERANCES["fig4.rms_k_pct"]["below"]
        n_ok = float(np.max(n_draw[ok])) if np.any(ok) else float("nan")
        out.append(
            f"The stiffness error follows the plant's polytropic n (ρ = {rho_n:+.2f}): the controller's isothermal "
            "model (n = 1) computes K = n (p_a A_a / l_a + p_b A_b / l_b) (18) with the wrong n, so it holds its own "
            "estimate on the demand while the true stiffness is off by about the factor n. The 10 % tolerance "
            f"holds only for n up to about {n_ok:.2f} here (the largest n among the runs that meet it); a bench "
            "whose chambers are far from isothermal needs n identified, or the stiffness measured, to track K.")
    rho_c = _rho(study, "fig4.rms_x_mm", "coulomb_friction")
    if np.isfinite(rho_c) and rho_c > 0.5:
        lam = 20.0  # the default PositionController's bandwidth, 1/s
        x = study["draws"]["coulomb_friction"]
        slope = float(np.polyfit(x, pr["fig4.rms_x_mm"], 1)[0])
        zero = pr["fig4.rms_x_mm"][x < 0.1 * x.max()]
        tail = (f" On the benches with the least friction (under {0.1 * x.max():.0f} N) the median RMS error is "
                f"{np.median(zero):.3f} mm." if zero.size else "")
        out.append(
            f"The position error follows the Coulomb friction (ρ = {rho_c:+.2f}): the Sec. VII position loop is a "
            "PD law without integral action, so a friction force F_C leaves a lag of about F_C / (M λ²) "
            f"({1e3 / (_P.mass * lam * lam):.3f} mm per N at λ = {lam:g}/s and the nominal M); the runs give "
            f"{slope:.3f} mm of RMS error per N (least squares).{tail}")
    miss_f = ~(pr["fig4.rms_f_n"] < TOLERANCES["fig4.rms_f_n"]["below"])
    if 0 < np.count_nonzero(miss_f) < len(miss_f):
        top = _contrast(study["draws"], miss_f)[:3]
        osc = {r["parameter"] for r in study["sensitivity"]["contact.osc_amplitude_n"]["ranking"][:3]}
        shared = [u.name for u, _, _ in top if u.name in osc]
        out.append(
            f"The runs that miss the force tolerance ({pct(float(np.mean(miss_f)))}) differ from the others most in "
            + ", ".join(f"{u.name} ({_fmt(a, u)} against {_fmt(b, u)} on average)" for u, a, b in top) + "."
            + (f" {_and(shared)} also drive{'s' if len(shared) == 1 else ''} the contact task's oscillation: "
               "where the plant's flow gain exceeds the model's (C_f above its 0.8, n above 1)"
               + (" and the valves lag more" if "valve_time_constant" in shared else "")
               + ", the force loop rings." if shared else ""))
    v = study["verdicts"]
    out += [
        f"**Contact on a 1e5 N/m wall: {pct(ps['contact'])} of the benches are stable and hold F_c within 5 %** "
        f"(stable {pct(v['stable'])}, sustained oscillation {pct(v['sustained oscillation'])}, unstable "
        f"{pct(v['unstable'])}, no contact {pct(v['no contact'])}). Steady force error (steady wall force - F_c): "
        f"1st to 99th percentile {q['contact.steady_force_error_n']['q01']:+.2f} to "
        f"{q['contact.steady_force_error_n']['q99']:+.2f} N (median {q['contact.steady_force_error_n']['q50']:+.2f} "
        f"N) of F_c = 50 N; oscillation amplitude (the larger of wall and actuator force): median "
        f"{q['contact.osc_amplitude_n']['q50']:.2f} N, 99th percentile {q['contact.osc_amplitude_n']['q99']:.2f} N.",
        f"**What drives the contact errors:** steady force error: {_top(study, 'contact.steady_force_error_n')}; "
        f"oscillation: {_top(study, 'contact.osc_amplitude_n')}; meeting both tolerances: "
        f"{_top(study, 'contact.meets_all')}.",
    ]
    for task, metric in (("Fig. 4", "fig4.rms_x_mm"), ("contact", "contact.steady_force_error_pct")):
        y = pr[metric]
        if np.any(np.isfinite(y)):
            i = int(np.nanargmax(y))
            desc = ", ".join(f"{u.name} {_fmt(study['draws'][u.name][i], u)}" for u in UNCERTAIN)
            out.append(f"The worst {task} run by {metric.split('.', 1)[1]} ({y[i]:.3g}) had {desc}.")
    return out


def _and(words: Sequence[str]) -> str:
    return words[0] if len(words) == 1 else ", ".join(words[:-1]) + " and " + words[-1]


def _contrast(draws: Mapping[str, np.ndarray], mask: np.ndarray) -> list[tuple[Uncertainty, float, float]]:
    """The parameters, most different first between the runs in ``mask``
    and the others (difference of the means over the parameter's standard
    deviation): (parameter, mean in mask, mean outside)."""
    rows = []
    for u in UNCERTAIN:
        x = draws[u.name]
        a, b = float(np.mean(x[mask])), float(np.mean(x[~mask]))
        rows.append((abs(a - b) / (float(np.std(x)) or 1.0), u, a, b))
    rows.sort(key=lambda r: -r[0])
    return [(u, a, b) for _, u, a, b in rows]


def _rho(study: Mapping[str, Any], metric: str, param: str) -> float:
    for r in study["sensitivity"][metric]["ranking"]:
        if r["parameter"] == param:
            return float(r["spearman"])
    return float("nan")


def _fmt(x: float, u: Uncertainty) -> str:
    if u.unit == "Pa":
        return f"{x / 1e3:.0f} kPa"
    if u.unit == "s":
        return f"{x * 1e3:.2f} ms"
    if u.name == "area_error":
        return f"{x * 100:+.1f} %"
    return f"{x:.3g}{'' if u.unit == '1' else ' ' + u.unit}"


def to_json(study: Mapping[str, Any]) -> dict[str, Any]:
    """robustness.json's content: ``runs``, ``parameters`` (the
    distributions), ``metrics`` (quantiles per metric), ``sensitivity``
    (per metric, the parameters ranked), and the tolerances, pass fractions,
    verdicts, timings and findings."""
    return {
        "runs": study["runs"], "seed": study["seed"],
        "parameters": {u.name: {"distribution": "log-uniform" if u.log else "uniform", "lo": u.lo, "hi": u.hi,
                                "unit": u.unit, "doc": u.doc} for u in UNCERTAIN},
        "metrics": {k: quantiles(v) for k, v in study["per_run"].items()},
        "sensitivity": study["sensitivity"],
        "tolerances": TOLERANCES, "passes": study["passes"], "verdicts": study["verdicts"],
        "elapsed_s": study["elapsed_s"], "sweeps": study["sweeps"], "findings": findings(study),
        "scenarios": {"fig4": SCENARIOS["fig4"].title, "contact": f"proposed controller, K_env {K_ENV:g} N/m, "
                      f"approach {ContactSetup().v_approach} m/s, F_c {ContactSetup().f_c:g} N"},
    }


def report(study: Mapping[str, Any]) -> str:
    """robustness.md: findings first, then the numbers, then the method."""
    n = study["runs"]
    el = study["elapsed_s"]
    md = ["# Robustness: the controller on random benches", "",
          f"{n} benches per task, {el['total']:.0f} s in all (Fig. 4 {el['fig4']:.0f} s, contact "
          f"{el['contact']:.0f} s; executor {study.get('executor', 'threads')}, "
          f"{study['sweeps']['fig4']['workers']} worker(s), "
          f"{study['sweeps']['fig4']['chunks']} + {study['sweeps']['contact']['chunks']} chunks), base seed "
          f"{study['seed']}.", "", PLANT_NOTE, "", "## Findings", ""]
    md += [f"{i}. {f}" for i, f in enumerate(findings(study), 1)]
    md += ["", "## Tolerances met", "", "| tolerance | runs meeting it |", "|---|---:|"]
    md += [f"| {t['words']} | {100 * study['passes'][k]:.1f} % |" for k, t in TOLERANCES.items()]
    md += ["", "## Error distributions", "", "| metric | min | 1 % | 5 % | median | 95 % | 99 % | max | mean |",
           "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for k, v in study["per_run"].items():
        q = quantiles(v)
        md.append(f"| {k} | " + " | ".join(f"{q[c]:.4g}" for c in ("q00", "q01", "q05", "q50", "q95", "q99", "q100",
                                                                    "mean")) + " |")
    md += ["", "## Sensitivity (Spearman ρ; first-order share of the rank variance in brackets)", "",
           "| metric | " + " | ".join(u.name for u in UNCERTAIN) + " |", "|---|" + "---:|" * len(UNCERTAIN)]
    for metric, s in study["sensitivity"].items():
        by = {r["parameter"]: r for r in s["ranking"]}
        md.append(f"| {metric} | " + " | ".join(
            f"{by[u.name]['spearman']:+.2f} ({by[u.name]['first_order']:.2f})" if np.isfinite(by[u.name]['spearman'])
            else "-" for u in UNCERTAIN) + " |")
    md += ["", "## Parameters", "", "| parameter | distribution | range | meaning |", "|---|---|---|---|"]
    md += [f"| {u.name} | {'log-uniform' if u.log else 'uniform'} | {_fmt(u.lo, u)} .. {_fmt(u.hi, u)} | {u.doc} |"
           for u in UNCERTAIN]
    md += method_section(METHOD)
    return "\n".join(md) + "\n"


def text_color(rho: float) -> str:
    """The text colour on a cell of the sensitivity map (RdBu_r over -1..1):
    white where the cell is dark (|ρ| above 0.5), black elsewhere."""
    return "w" if abs(rho) > 0.5 else "k"


#: Which plant this study runs, said where its findings are read (fidelity.md runs another one).
PLANT_NOTE = ("Every bench here is the paper's plant model (isothermal chambers, Eq. (4) valves, viscous friction) "
              "with its parameters drawn as below; it is not the full plant of fidelity.md (ISO 6358 valve, energy "
              "equation, Stribeck friction, tubes), on which the actuator force rings in contact. The two studies "
              "answer different questions: this one how the paper's model tolerates a bench's parameter spread, "
              "fidelity.md what the model's simplifications cost.")


def plot(study: Mapping[str, Any], out: Path) -> list[Path]:
    """robustness_fig4.png, robustness_contact.png (error histograms with the
    tolerances) and robustness_sensitivity.png (Spearman, metric x parameter)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pr = study["per_run"]
    written = []
    for name, panels in (
        ("robustness_fig4.png", [("fig4.rms_x_mm", "RMS position error [mm]"), ("fig4.rms_f_n", "RMS force error [N]"),
                                 ("fig4.rms_k_pct", "RMS stiffness error [% of mean demand]")]),
        ("robustness_contact.png", [("contact.steady_force_error_n", "steady wall force - F_c [N]"),
                                    ("contact.osc_amplitude_n", "oscillation amplitude [N]")]),
    ):
        fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.4))
        for ax, (key, label) in zip(np.atleast_1d(axes), panels, strict=True):
            y = pr[key][np.isfinite(pr[key])]
            ax.hist(y, bins=60, color="tab:blue", alpha=0.8)
            if key == "contact.steady_force_error_n":
                f = TOLERANCES["contact.steady_force_error_pct"]["below"] / 100 * ContactSetup().f_c
                bounds = [-f, f]
            else:
                bounds = [TOLERANCES[key]["below"]] if key in TOLERANCES else []
            for i, bound in enumerate(bounds):
                ax.axvline(bound, color="tab:red", ls="--", label="tolerance" if i == 0 else None)
            if bounds:
                ax.legend(fontsize=8)
            ax.set_xlabel(label)
            ax.set_ylabel("runs")
            if key in ("contact.osc_amplitude_n", "fig4.rms_f_n"):
                ax.set_yscale("log")  # the tail is the point
        fig.suptitle(f"{study['runs']} random benches", fontsize=10)
        fig.tight_layout()
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
        written.append(out / name)
    sens = study["sensitivity"]
    metrics = list(sens)
    params = [u.name for u in UNCERTAIN]
    grid = np.array([[next(r["spearman"] for r in sens[m]["ranking"] if r["parameter"] == p) for p in params]
                     for m in metrics])
    fig, ax = plt.subplots(figsize=(9, 4))
    im = ax.imshow(np.nan_to_num(grid), cmap="RdBu_r", vmin=-1, vmax=1, aspect="auto")
    ax.set_xticks(range(len(params)), params, rotation=30, ha="right", fontsize=8)
    ax.set_yticks(range(len(metrics)), metrics, fontsize=8)
    for i in range(len(metrics)):
        for j in range(len(params)):
            if np.isfinite(grid[i, j]):
                # white on the dark ends of RdBu_r, black on its light middle
                ax.text(j, i, f"{grid[i, j]:+.2f}", ha="center", va="center", fontsize=7,
                        color=text_color(grid[i, j]))
    fig.colorbar(im, ax=ax, label="Spearman ρ")
    ax.set_title("Which uncertain parameters drive the errors")
    fig.tight_layout()
    fig.savefig(out / "robustness_sensitivity.png", dpi=110)
    plt.close(fig)
    written.append(out / "robustness_sensitivity.png")
    return written


def write_study(out: str | Path = "pneuctl-results", runs: int = DEFAULT_RUNS, seed: int = 0, executor: str = "threads",
                quiet: bool = False, plots: bool = True) -> dict[str, Any]:
    """Run the study on the executor named and write robustness.md,
    robustness.json, robustness_runs.npz (every run's draws and metrics)
    and the plots into ``out``."""
    out = Path(out)
    ex, close = make_executor(executor)  # a bad or unreachable executor: an error before the folder is made
    try:
        out.mkdir(parents=True, exist_ok=True)
        study = run_study(runs, seed, ex, quiet)
    finally:
        close()
    study["executor"] = executor
    written = write_results(out, "robustness", report(study), {**to_json(study), "executor": executor})
    np.savez_compressed(out / "robustness_runs.npz", verdict=study["verdict"],
                        **{f"draw.{k}": v for k, v in study["draws"].items()}, **study["per_run"])
    written.append(out / "robustness_runs.npz")
    if plots:
        try:
            written += plot(study, out)
        except ImportError:
            if not quiet:
                print("robustness: matplotlib is not installed: no plots", file=sys.stderr)
    report_written(written, quiet)
    return study
