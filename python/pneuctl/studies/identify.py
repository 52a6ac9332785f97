"""The identify-study: log a bench, fit the model, control with it, verify.

The study's method (the last section of identify.md) is :data:`METHOD`.
"""

from __future__ import annotations

import math
import sys
import time
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from .. import experiments
from .._core import ActuatorParams, Chambers, Fidelity, FidelityPlant, Plant, Sensors, SlidingModeController
from ..errors import InputError, PneuctlWarning
from ..fit import FREE_BOUNDS, fit
from ..log import Log
from ..sim import simulate
from .harness import Progress, method_section, report_written, table, write_results
from .robustness import Uncertainty
from .scenarios import BENCH_SENSORS, SCENARIOS, SKIP, initial_state

__all__ = ["BENCH", "FULL", "QUICK", "Config", "draw_bench", "findings", "predict", "run_bench", "run_study",
           "write_study"]

F64 = npt.NDArray[np.float64]

#: The study's method, the last section of identify.md (a module-level string: ``python -OO`` keeps it).
METHOD = """The loop closed: log a bench, fit the model, control with the fit, verify.

Each seed is one bench: the full plant (`Fidelity.full_plant` on the
bench's parameters: ISO 6358 valve with b = 0.3, the energy equation with
wall heat transfer, Stribeck seal friction F_s 15 N / F_c 10 N, 0.3 m x
4 mm tubes with delay and resistance) with parameters drawn from
`BENCH` (numpy's default_rng(seed), as a real bench differs from
Table 1: the valves' discharge coefficient, the dead length, the moving
mass, the viscous friction, the supply, the spool's lag), read through the
bench's sensors (`scenarios.BENCH_SENSORS`: 200 Pa pressure noise, 50 Pa
quantisation, 1 um encoder, filtered-difference velocity, one sample of
computation delay; the noise seeded per log). The fitter knows none of it:
it starts from the Table 1 defaults and sees only the logs.

1. Logs: two excitation experiments of `pneuctl.experiments`, designed on
   the Table 1 model and run on the bench with the same PD loop (the
   experiment's commands plus its PD gains on the error between the
   experiment's nominal trajectory and the bench's measured one: the
   experiment's own loop, run on the bench's sensors). The chirp (0.2 to
   2 Hz, a PD position loop) is fitted; the PRBS (valve steps around mid
   stroke, another seed) is held out.
2. Fit, in pieces (`pneuctl.fit`): the chambers first (method "chambers",
   the pressures driven by the logged motion: discharge coefficient, dead
   length, polytropic n, valve lag, supply), then the piston (method
   "replay" in 0.2 s shooting windows, the chamber parameters fixed at the
   first fit: viscous damping, Coulomb friction, mass).
3. Prediction of the held-out log by the fitted ideal model and by the
   Table 1 defaults: the pressures from the chambers driven by the logged
   motion (`pneuctl.Chambers`, motion linear between samples), x and v
   from the whole plant (`pneuctl.Plant`) restarted from the logged state
   every 0.2 s; NRMSE per channel, ||prediction - measured|| / ||measured -
   its mean||.
4. The loop closed: the paper's controller (`SlidingModeController` with its
   default gains, mode "track", the position loop on the same model) with
   the fitted parameters and with the defaults, tracking Fig. 4 (x_d a 40
   mm sine at 0.5 Hz, K_d a 3 kN/m sine around 8 kN/m) on the bench (full
   plant, its valve lag, its sensors), from the scenario's consistent
   start; RMS errors after the first second: position, force, the stiffness
   of Eq. (18) at the true state on the bench's parameters (n = 1: the
   paper's isothermal stiffness, which the bench's energy equation does not
   follow) and the true plant's stiffness -dF/dx, each against K_d; and the
   time K_d lay outside the controller's feasible band.

A cell's result is the fraction of seeds on which the fitted model is
strictly better (lower error) than the defaults; a tie is no win, so the
two fractions need not add to 1. The spread over seeds is given as median
and range.
"""

_P = ActuatorParams()
#: The bench's parameters the fitter does not know, drawn per seed; unit "x": a factor on Table 1.
BENCH: tuple[Uncertainty, ...] = (
    Uncertainty("discharge_coeff", 0.65, 0.95, "1", "valve discharge coefficient C_f (Table 1: 0.8)"),
    Uncertainty("dead_length", 0.5, 2.0, "x", "dead length: Table 1's x0.5 to x2 (fittings, ports)", log=True),
    Uncertainty("mass", 0.9, 1.2, "x", "moving mass M: Table 1 -10 % to +20 % (payload, fixtures)"),
    Uncertainty("damping", 0.7, 2.0, "x", "viscous friction B: Table 1 x0.7 to x2", log=True),
    Uncertainty("p_supply", 0.95, 1.05, "x", "supply pressure P_s: Table 1 ±5 % (the regulator)"),
    Uncertainty("valve_time_constant", 1e-3, 3e-3, "s", "valve spool lag τ: 1 to 3 ms", log=True),
)
#: What the two fits free, in order (chambers first, then the piston).
FREE_CHAMBERS = ("discharge_coeff", "dead_length", "polytropic_n", "valve_time_constant", "p_supply")
FREE_PISTON = ("damping", "coulomb_friction", "mass")
#: Shooting window of the piston fit and of the held-out x, v prediction, s.
WINDOW_S = 0.2
#: The log's rate, Hz, and the bench plant's RK4 steps per sample.
RATE = 1000.0
BENCH_SUBSTEPS = 10
#: The predicted channels.
CHANNELS = ("x", "v", "p_a", "p_b")
#: Fig. 4's metrics: key of SimResult.metrics, label, unit, factor from SI.
TRACKING: tuple[tuple[str, str, str, float], ...] = (
    ("rms_x", "position", "mm", 1e3),
    ("rms_f", "force", "N", 1.0),
    ("rms_k_rel", "stiffness, Eq. (18) on the bench's parameters (n = 1)", "%", 100.0),
    ("rms_k_true_rel", "stiffness, the true plant's -dF/dx", "%", 100.0),
    ("time_infeasible", "time K_d was outside the model's feasible band", "s", 1.0),
)
#: The experiments' PD gains (kp, kd), as given to pneuctl.experiments and used again on the bench.
CHIRP_GAINS = (20.0, 2.0)
PRBS_GAINS = (40.0, 1.0)


@dataclass(frozen=True)
class Config:
    """A run's size: seeds (benches), the fitted chirp's and the held-out PRBS's length, Fig. 4's, s."""

    seeds: int
    chirp_s: float
    prbs_s: float
    fig4_s: float


FULL = Config(seeds=10, chirp_s=10.0, prbs_s=5.0, fig4_s=6.0)
QUICK = Config(seeds=2, chirp_s=5.0, prbs_s=3.0, fig4_s=3.0)


def draw_bench(seed: int) -> tuple[ActuatorParams, float]:
    """The bench of ``seed``: its ActuatorParams and valve lag τ, s (the full
    plant's options are ``Fidelity.full_plant`` of these parameters)."""
    rng = np.random.default_rng(seed)
    d = {u.name: float(u.draw(rng, 1)[0]) for u in BENCH}
    tau = d.pop("valve_time_constant")
    kw = {k: v if k == "discharge_coeff" else v * float(getattr(_P, k)) for k, v in d.items()}
    return _P.replace(**kw), tau


def run_bench(exp: experiments.Experiment, truth: ActuatorParams, fidelity: Fidelity, tau: float | None,
              sensors: Sensors,
              gains: tuple[float, float], substeps: int = BENCH_SUBSTEPS) -> Log:
    """Run experiment ``exp`` on the bench (``truth`` under ``fidelity``, valve
    lag ``tau`` s, read through ``sensors``) and return what the bench logs.

    The experiment's PD loop u = kp (r - x) - kd v (+ its excitation),
    designed on the nominal model, runs on the bench's measured x, v: it is
    the experiment's command u_e plus kp (x_e - x) - kd (v - v_e) on the
    experiment's nominal trajectory x_e, v_e (the same law, clipped to
    [-1, 1]). The log holds the commands as the controller sent them (the
    sensors' delay applies them a sample later), the measured x, v, p_a, p_b.
    """
    kp, kd = gains
    amax = truth.valve_area_max
    n, dt = len(exp.t), 1.0 / RATE
    ve = exp.log.v
    assert ve is not None  # an Experiment's log has the true velocity
    plant = FidelityPlant(truth, fidelity, dt=dt / substeps,
                          state=(exp.log.x[0], ve[0], exp.log.p_a[0], exp.log.p_b[0]))
    plant.valve_time_constant = tau
    sens = sensors.with_seed(sensors.seed)
    meas = np.empty((n, 4))
    u = np.empty(n)
    s = plant.state
    for i in range(n):
        m, _ = sens.measure(s, 0.0, dt)
        meas[i] = m
        u[i] = min(1.0, max(-1.0, exp.area_a[i] / amax + kp * (exp.log.x[i] - m[0]) - kd * (m[1] - ve[i])))
        applied = sens.delay_command(u[i] * amax, -u[i] * amax)
        if i + 1 < n:
            s = plant.step(*applied, n=substeps)
    return Log(t=exp.t, area_a=u * amax, area_b=-u * amax, x=meas[:, 0], v=meas[:, 1], p_a=meas[:, 2],
               p_b=meas[:, 3])


def predict(log: Log, params: ActuatorParams, tau: float | None, substeps: int = 4,
            window: float = WINDOW_S) -> dict[str, F64]:
    """The ideal model's prediction of ``log`` (its commands zero-order held):
    p_a, p_b from the chambers driven by the logged motion (linear between
    samples), x, v from the whole plant restarted from the logged state every
    ``window`` s (the valves' actual areas carried on)."""
    if log.v is None:
        raise InputError("argument 'log': predict needs the logged velocity (column 'v')")
    dt, n = log.dt, len(log)
    x, v, aa, ab = log.x, log.v, log.area_a, log.area_b
    ch = Chambers(params, float(log.p_a[0]), float(log.p_b[0]), dt=dt / substeps, valve_time_constant=tau)
    ch.valve_area = (float(aa[0]), float(ab[0]))
    plant = Plant(params, dt=dt / substeps, state=(x[0], v[0], log.p_a[0], log.p_b[0]))
    plant.valve_time_constant = tau
    plant.full_state = [x[0], v[0], log.p_a[0], log.p_b[0], aa[0], ab[0], *plant.full_state[6:]]
    every = max(2, round(window / dt))
    out = np.empty((n, 4))
    out[0] = x[0], v[0], log.p_a[0], log.p_b[0]
    for k in range(n - 1):
        ch.step(float(x[k]), float(v[k]), float(aa[k]), float(ab[k]), n=substeps, x_end=float(x[k + 1]),
                v_end=float(v[k + 1]))
        if k % every == 0:
            plant.full_state = [x[k], v[k], log.p_a[k], log.p_b[k], *plant.full_state[4:]]
        out[k + 1, :2] = plant.step(float(aa[k]), float(ab[k]), n=substeps)[:2]
        out[k + 1, 2:] = ch.pressures
    return {c: out[:, j] for j, c in enumerate(CHANNELS)}


def nrmse(pred: Mapping[str, F64], log: Log) -> dict[str, float]:
    """Per channel, ||pred - measured|| / ||measured - mean(measured)||."""
    out = {}
    for c in CHANNELS:
        y = np.asarray(getattr(log, c))
        out[c] = float(np.linalg.norm(pred[c] - y) / (np.linalg.norm(y - y.mean()) or 1.0))
    return out


def _fit_quietly(warned: list[str], *args: Any, **kw: Any) -> Any:
    """``pneuctl.fit``, its warnings (parameters the log cannot tell apart) recorded into ``warned``."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", PneuctlWarning)
        res = fit(*args, **kw)
    warned += [str(w.message) for w in caught if issubclass(w.category, PneuctlWarning)]
    return res


def fig4_on_bench(model: ActuatorParams, truth: ActuatorParams, fidelity: Fidelity, tau: float, seed: int,
                  duration: float) -> dict[str, float]:
    """Fig. 4 on the bench with the paper's controller on ``model``: the metrics after SKIP s."""
    sc = SCENARIOS["fig4"]
    ctrl = SlidingModeController(model, mode=sc.mode)
    r = simulate(truth, ctrl, duration=duration, x_ref=sc.x_ref, k_ref=sc.k_ref, dt_control=sc.dt_control,
                 substeps=sc.substeps, state=initial_state(sc), fidelity=fidelity,
                 sensors=Sensors(**{**BENCH_SENSORS, "seed": seed}), valve_time_constant=tau)
    return r.metrics(min(SKIP, 0.5 * duration))


def run_seed(seed: int, cfg: Config) -> dict[str, Any]:
    """One bench: its logs, the fit, the held-out prediction and Fig. 4 with either model."""
    t0 = time.perf_counter()
    truth, tau = draw_bench(seed)
    fid = Fidelity.full_plant(truth)
    sensors = Sensors(**BENCH_SENSORS)
    fit_exp = experiments.chirp(_P, duration=cfg.chirp_s, rate=RATE, kp=CHIRP_GAINS[0], kd=CHIRP_GAINS[1])
    held_exp = experiments.prbs(_P, duration=cfg.prbs_s, rate=RATE, kp=PRBS_GAINS[0], kd=PRBS_GAINS[1],
                                seed=seed + 1)
    fit_log = run_bench(fit_exp, truth, fid, tau, sensors.with_seed(4 * seed + 1), CHIRP_GAINS)
    held_log = run_bench(held_exp, truth, fid, tau, sensors.with_seed(4 * seed + 2), PRBS_GAINS)
    warned: list[str] = []
    chambers = _fit_quietly(warned, fit_log, _P, free=FREE_CHAMBERS, method="chambers")
    piston = _fit_quietly(warned, fit_log, chambers.params, free=FREE_PISTON, method="replay", window=WINDOW_S,
                          valve_time_constant=chambers.valve_time_constant)
    fitted, fitted_tau = piston.params, chambers.valve_time_constant
    pred = {"fitted": predict(held_log, fitted, fitted_tau), "defaults": predict(held_log, _P, None)}
    track = {name: fig4_on_bench(model, truth, fid, tau, 4 * seed + 3, cfg.fig4_s)
             for name, model in (("fitted", fitted), ("defaults", _P))}
    values = {}
    for res in (chambers, piston):
        ci = res.interval(0.95)
        for n, v, s in zip(res.free, res.values, res.stderr, strict=True):
            values[n] = {"value": float(v), "stderr": float(s), "ci95": list(ci[n])}
    truth_d = {u.name: (tau if u.name == "valve_time_constant" else float(getattr(truth, u.name))) for u in BENCH}
    return {
        "seed": seed, "truth": truth_d, "fitted": values, "fitted_params": fitted.to_dict(),
        "fit_percent": {"chambers": chambers.fit_percent, "piston": piston.fit_percent},
        "warnings": warned,
        "heldout_nrmse": {k: nrmse(p, held_log) for k, p in pred.items()},
        "fig4": track,
        "seconds": time.perf_counter() - t0,
        # the held-out log and its predictions, for the plot (not in the JSON)
        "_heldout": {"t": held_log.t, **{f"measured.{c}": getattr(held_log, c) for c in CHANNELS},
                     **{f"{k}.{c}": p[c] for k, p in pred.items() for c in CHANNELS}},
    }


def _cell(fitted: Sequence[float], defaults: Sequence[float]) -> dict[str, Any]:
    """The fraction of seeds on which the fitted model is strictly better (and
    the defaults strictly better; ties count for neither), medians and ranges."""
    f, d = np.asarray(fitted, float), np.asarray(defaults, float)
    return {"fitted_wins": float(np.mean(f < d)), "defaults_win": float(np.mean(d < f)),
            "fitted": {"median": float(np.median(f)), "min": float(f.min()), "max": float(f.max())},
            "defaults": {"median": float(np.median(d)), "min": float(d.min()), "max": float(d.max())}}


def run_study(quick: bool = False, seeds: int | None = None, quiet: bool = True) -> dict[str, Any]:
    """Run the study (``quick``: :data:`QUICK`, else :data:`FULL`; ``seeds`` overrides the count)."""
    cfg = QUICK if quick else FULL
    if seeds is not None:
        if isinstance(seeds, bool) or not isinstance(seeds, int) or not 1 <= seeds <= 1000:
            raise InputError(f"argument 'seeds': {seeds!r}, an int within [1, 1000]")
        cfg = Config(seeds, cfg.chirp_s, cfg.prbs_s, cfg.fig4_s)
    say = Progress(quiet)
    runs = []
    for s in range(cfg.seeds):
        runs.append(run_seed(s, cfg))
        say.say(f"  identify: bench {s + 1}/{cfg.seeds}, {runs[-1]['seconds']:.1f} s (study {say.elapsed():.0f} s)")
    heldout = {c: _cell([r["heldout_nrmse"]["fitted"][c] for r in runs],
                        [r["heldout_nrmse"]["defaults"][c] for r in runs]) for c in CHANNELS}
    tracking = {k: _cell([r["fig4"]["fitted"][k] for r in runs], [r["fig4"]["defaults"][k] for r in runs])
                for k, *_ in TRACKING}
    return {"quick": quick, "config": cfg.__dict__, "bench": [u.__dict__ for u in BENCH],
            "full_plant": Fidelity.full_plant(_P).options(), "runs": runs, "heldout": heldout,
            "tracking": tracking, "seconds": say.elapsed()}


def _frac(x: float, n: int) -> str:
    return f"{round(x * n)}/{n}"


def _tube_dead_length(study: Mapping[str, Any]) -> float:
    """The tubes' volume as a length of chamber a, m (what an ideal model's dead length absorbs)."""
    opts = study["full_plant"]
    return float(math.pi * opts["tube_diameter"] ** 2 / 4.0 * opts["tube_length"] / _P.area_a)


def findings(study: Mapping[str, Any]) -> list[str]:
    """The findings, from the tables."""
    runs = study["runs"]
    n = len(runs)
    out = []
    ho = study["heldout"]
    worse = [c for c in CHANNELS if ho[c]["fitted_wins"] <= 0.5]
    parts = [f"{c} in {_frac(ho[c]['fitted_wins'], n)} (median NRMSE {ho[c]['fitted']['median']:.3f} vs "
             f"{ho[c]['defaults']['median']:.3f})" for c in CHANNELS]
    out.append("Held-out prediction (a PRBS log the fit never saw): the fitted ideal model beats the Table 1 "
               "defaults on " + "; ".join(parts) + ".")
    if worse:
        out.append(f"The fit does not help the held-out prediction of {', '.join(worse)} (the fitted model wins "
                   "on half of the benches or fewer).")
    tr = study["tracking"]
    wins: list[str] = []
    losses: list[str] = []
    for k, label, unit, f in TRACKING:
        c = tr[k]
        text = (f"{label} in {_frac(c['fitted_wins'], n)} (median {c['fitted']['median'] * f:.3g} vs "
                f"{c['defaults']['median'] * f:.3g} {unit})")
        (wins if c["fitted_wins"] > 0.5 else losses).append(text)
    if wins:
        out.append("Loop closed (Fig. 4 on the full plant): the paper's controller with the fitted parameters "
                   "tracks better than with the defaults on " + "; ".join(wins) + ".")
    if losses:
        out.append("The fitted parameters do not help (they win on half of the benches or fewer) on "
                   + "; ".join(losses) + ".")
    dl = np.array([r["fitted"]["dead_length"]["value"] for r in runs])
    dl_true = np.array([r["truth"]["dead_length"] for r in runs])
    nn = np.array([r["fitted"]["polytropic_n"]["value"] for r in runs])
    out.append(f"The fitted ideal model absorbs what it lacks: its dead length exceeds the bench's by a median "
               f"{np.median(dl - dl_true) * 1e3:.1f} mm (the 0.3 m tubes hold {_tube_dead_length(study) * 1e3:.1f} "
               f"mm of chamber a), and its polytropic n has a median of {np.median(nn):.2f} (the bench runs the "
               "energy equation, not Eq. (3) with n = 1).")
    at_bound: dict[str, int] = {}
    for name in (*FREE_CHAMBERS, *FREE_PISTON):
        lo, hi = FREE_BOUNDS[name]
        hits = sum(1 for r in runs if min(abs(r["fitted"][name]["value"] - b) for b in (lo, hi)) <= 1e-6 * (hi - lo))
        if hits:
            at_bound[name] = hits
    if at_bound:
        out.append("Fitted values at a bound of the fit (`pneuctl.fit.FREE_BOUNDS`; the ideal model's optimum lies "
                   "beyond them): " + ", ".join(f"{k} on {v}/{n} benches" for k, v in at_bound.items()) + ".")
    pairs: dict[str, int] = {}
    for r in runs:
        for w in set(r["warnings"]):
            said = w.split("apart: ", 1)[-1].split(";", 1)[0]
            pairs[said.split(" (corr")[0]] = pairs.get(said.split(" (corr")[0], 0) + 1
    if pairs:
        out.append("The fit warned that the log cannot tell parameters apart: " + "; ".join(
            f"{k} on {v}/{n} benches" for k, v in pairs.items()) + " (their standard errors are not meaningful).")
    return out


def _row(cell: Mapping[str, Any], n: int, f: float, fmt: str) -> list[str]:
    return [_frac(cell["fitted_wins"], n), _frac(cell["defaults_win"], n), *[
        f"{cell[m]['median'] * f:{fmt}} [{cell[m]['min'] * f:{fmt}}, {cell[m]['max'] * f:{fmt}}]"
        for m in ("fitted", "defaults")]]


def report(study: Mapping[str, Any]) -> str:
    """identify.md: findings first, then the tables, the fitted values and the method."""
    n = len(study["runs"])
    cfg = study["config"]
    lines = ["# Identify: log, fit, control, verify", "",
             f"{n} benches (seeds 0 to {n - 1}){', quick variant' if study['quick'] else ''}: chirp "
             f"{cfg['chirp_s']:g} s fitted, PRBS {cfg['prbs_s']:g} s held out, Fig. 4 {cfg['fig4_s']:g} s; "
             f"{study['seconds']:.0f} s wall.", "", "## Findings", ""]
    lines += [f"- {f}" for f in findings(study)]
    heads = ["fitted better", "defaults better", "fitted: median [range]", "defaults: median [range]"]
    lines += ["", "## Held-out prediction (NRMSE, lower is better)", ""]
    lines += table(["channel", *heads], [[c, *_row(study["heldout"][c], n, 1.0, ".3f")] for c in CHANNELS])
    lines += ["", "## Fig. 4 on the full plant (RMS error after the first second)", ""]
    lines += table(["error", *heads], [[f"{label}, {unit}", *_row(study["tracking"][k], n, f, ".3g")]
                                       for k, label, unit, f in TRACKING])
    lines += ["", "## The benches and the fits", "",
              "Per bench, the drawn value / the fitted one ± its standard error (SI units).", ""]
    names = [u.name for u in BENCH]
    rows = []
    for r in study["runs"]:
        cells = [str(r["seed"])]
        for nm in names:
            t, fv = r["truth"][nm], r["fitted"].get(nm)
            cells.append(f"{t:.4g}" + (f" / {fv['value']:.4g} ± {fv['stderr']:.2g}" if fv else ""))
        cells.append(f"{r['fitted']['polytropic_n']['value']:.3f}")
        cells.append(f"{r['fitted']['coulomb_friction']['value']:.3g}")
        rows.append(cells)
    lines += table(["seed", *names, "fitted n", "fitted F_c, N"], rows)
    lines += method_section(METHOD)
    return "\n".join(lines) + "\n"


def to_json(study: Mapping[str, Any]) -> dict[str, Any]:
    """The study as JSON data (without the plotted arrays)."""
    return {**{k: v for k, v in study.items() if k != "runs"},
            "runs": [{k: v for k, v in r.items() if not k.startswith("_")} for r in study["runs"]]}


def plot(study: Mapping[str, Any], out: Path) -> list[Path]:
    """identify_heldout.png (the first bench's held-out log against both
    predictions) and identify_fig4.png (each bench's Fig. 4 errors, fitted vs defaults)."""
    from ..plotting import pyplot

    plt = pyplot()
    h = study["runs"][0]["_heldout"]
    fig, axes = plt.subplots(len(CHANNELS), 1, sharex=True, figsize=(8, 8))
    units = {"x": ("mm", 1e3), "v": ("m/s", 1.0), "p_a": ("bar", 1e-5), "p_b": ("bar", 1e-5)}
    for ax, c in zip(axes, CHANNELS, strict=True):
        u, f = units[c]
        ax.plot(h["t"], h[f"measured.{c}"] * f, lw=0.8, color="k", label="bench (measured)")
        ax.plot(h["t"], h[f"defaults.{c}"] * f, lw=0.8, label="Table 1 defaults")
        ax.plot(h["t"], h[f"fitted.{c}"] * f, lw=0.8, label="fitted")
        ax.set_ylabel(f"{c} [{u}]")
    axes[0].legend(fontsize=8)
    axes[0].set_title("Held-out PRBS log of bench 0: measured and predicted", fontsize=10)
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    p1 = out / "identify_heldout.png"
    fig.savefig(p1, dpi=110)
    plt.close(fig)
    fig, axes = plt.subplots(1, len(TRACKING), figsize=(12, 3.2))
    for ax, (k, label, unit, f) in zip(axes, TRACKING, strict=True):
        d = np.array([r["fig4"]["defaults"][k] for r in study["runs"]]) * f
        fv = np.array([r["fig4"]["fitted"][k] for r in study["runs"]]) * f
        for a, b in zip(d, fv, strict=True):
            ax.plot([0, 1], [a, b], color="0.6", lw=0.8)
        ax.plot(np.zeros_like(d), d, "o", label="defaults")
        ax.plot(np.ones_like(fv), fv, "o", label="fitted")
        ax.set_xticks([0, 1], ["defaults", "fitted"])
        ax.set_title(label, fontsize=8)
        ax.set_ylabel(unit)
    axes[0].legend(fontsize=7)
    fig.suptitle("Fig. 4 on the full plant, per bench: RMS errors with either model", fontsize=10)
    fig.tight_layout()
    p2 = out / "identify_fig4.png"
    fig.savefig(p2, dpi=110)
    plt.close(fig)
    return [p1, p2]


def write_study(out: str | Path = "pneuctl-results", quick: bool = False, seeds: int | None = None,
                quiet: bool = False, plots: bool = True) -> dict[str, Any]:
    """Run the study and write identify.md, identify.json and the plots into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    study = run_study(quick, seeds, quiet)
    written = write_results(out, "identify", report(study), to_json(study))
    if plots:
        try:
            written += plot(study, out)
        except ImportError:
            if not quiet:
                print("identify: matplotlib is not installed: no plots", file=sys.stderr)
    report_written(written, quiet)
    return study
