"""The recovery study behind ``pneuctl fit-recovery``: do the 95 %
intervals of :func:`pneuctl.fit` cover the truth in >= 90 % of seeds?

Per seed: a PRBS experiment (:func:`pneuctl.experiments.prbs`) on the ideal
plant with known parameters, read through the bench's sensors (pressure
transducers with 300 Pa noise quantised to 50 Pa, a 1 µm encoder, no
logged v), fitted from a wrong start. Per parameter: the coverage with its
Clopper-Pearson 95 % interval, the mean bias in units of the standard
error, and the spread of the estimates against the mean standard error
(1: the standard errors are right).
"""

from __future__ import annotations

import json
import os
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from .._core import ActuatorParams
from ..errors import PneuctlWarning
from ..experiments import prbs
from ..fit import fit
from ..log import Log

#: The true parameters of the synthetic bench, and its valve lag, s.
TRUTH = {"discharge_coeff": 0.7, "dead_length": 7e-3, "polytropic_n": 1.25}
TAU = 2.5e-3
FREE = ("discharge_coeff", "dead_length", "polytropic_n", "valve_time_constant")
#: The fit's start (wrong on purpose) and its valve lag, s.
START = {"discharge_coeff": 0.85, "dead_length": 4e-3, "polytropic_n": 1.05}
TAU0 = 1.5e-3
TARGET = 0.90


def bench_log(seed: int, duration: float = 3.0, rate: float = 1000.0) -> Log:
    """The seed's PRBS log on the true plant, through the bench's sensors."""
    lg = prbs(ActuatorParams(**TRUTH), duration=duration, rate=rate, seed=seed, valve_time_constant=TAU).log
    rng = np.random.default_rng(seed)

    def q(a: Any, step: float) -> Any:
        return np.round(a / step) * step

    return Log(t=lg.t, area_a=lg.area_a, area_b=lg.area_b, x=q(lg.x, 1e-6),
               p_a=q(lg.p_a + rng.normal(0, 300.0, len(lg)), 50.0),
               p_b=q(lg.p_b + rng.normal(0, 300.0, len(lg)), 50.0))


def clopper_pearson(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """The exact (Clopper-Pearson) interval of a binomial proportion k / n."""
    from scipy.stats import beta

    a = 1.0 - level
    lo = float(beta.ppf(a / 2, k, n - k + 1)) if k > 0 else 0.0
    hi = float(beta.ppf(1 - a / 2, k + 1, n - k)) if k < n else 1.0
    return lo, hi


def recovery(seeds: int = 50, out: str | os.PathLike[str] | None = None, *, duration: float = 3.0,
             say: Callable[[str], None] = print) -> dict[str, Any]:
    """Fit ``seeds`` synthetic bench logs; return (and with ``out``, write
    ``recovery.md``, findings first, and ``recovery.json``) per parameter
    the coverage, its Clopper-Pearson interval, bias / SE and spread / SE."""
    truth = np.array([TRUTH.get(n, TAU) for n in FREE])
    est, se, cov = [], [], []
    for seed in range(seeds):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", PneuctlWarning)  # dead_length and polytropic_n near the 0.95 line
            res = fit(bench_log(seed, duration), ActuatorParams(**START), free=FREE, valve_time_constant=TAU0)
        ci = res.interval(0.95)
        est.append(res.values)
        se.append(res.stderr)
        cov.append([ci[n][0] <= t <= ci[n][1] for n, t in zip(FREE, truth, strict=True)])
    e, s, c = np.array(est), np.array(se), np.array(cov)
    z = (e - truth) / s
    per: dict[str, dict[str, Any]] = {}
    for j, n in enumerate(FREE):
        k = int(c[:, j].sum())
        per[n] = {"covered": k, "seeds": seeds, "coverage": k / seeds, "clopper_pearson": clopper_pearson(k, seeds),
                  "bias_over_se": float(z[:, j].mean()),
                  "spread_over_se": float(e[:, j].std(ddof=1) / s[:, j].mean()) if seeds > 1 else float("nan")}
    k_all = int(c.sum())
    summary = {"seeds": seeds, "duration_s": duration, "free": list(FREE), "truth": truth.tolist(),
               "covered": k_all, "intervals": int(c.size), "coverage": k_all / c.size,
               "clopper_pearson": clopper_pearson(k_all, int(c.size)), "per_parameter": per}
    lo, hi = summary["clopper_pearson"]
    lines = ["# Recovery: the 95 % intervals against the truth", "", "## Findings", "",
             f"- {k_all} of {c.size} intervals cover the truth ({100 * k_all / c.size:.1f} %, Clopper-Pearson 95 %: "
             f"[{100 * lo:.1f}, {100 * hi:.1f}] %); the issue's target is >= {100 * TARGET:.0f} %: "
             + ("met" if k_all / c.size >= TARGET else "NOT met") + ".",
             "- Per parameter (spread / SE above 1: the standard errors are too small by that factor):", ""]
    lines += ["| parameter | covered | coverage | Clopper-Pearson 95 % | bias / SE | spread / SE |",
              "|---|---|---|---|---|---|"]
    for n, d in per.items():
        a, b = d["clopper_pearson"]
        lines.append(f"| {n} | {d['covered']} / {seeds} | {100 * d['coverage']:.0f} % | [{100 * a:.0f}, "
                     f"{100 * b:.0f}] % | {d['bias_over_se']:+.2f} | {d['spread_over_se']:.2f} |")
    lines += ["", "## Details", "",
              f"- {seeds} seeds of a {duration:g} s PRBS log at 1 kHz on the ideal plant (truth {TRUTH}, valve lag "
              f"{TAU:g} s), 300 Pa pressure noise quantised to 50 Pa, a 1 µm encoder, v from x; start {START}, "
              f"valve lag {TAU0:g} s; method='chambers'."]
    text = "\n".join(lines) + "\n"
    if out is not None:
        folder = Path(out)
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "recovery.md").write_text(text, encoding="utf-8")
        (folder / "recovery.json").write_text(json.dumps(summary, indent=1), encoding="utf-8")
    say(text.split("\n## Details")[0])
    return summary
