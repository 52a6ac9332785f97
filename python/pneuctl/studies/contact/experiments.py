"""The contact study's experiments: the grid of cells (contender x wall x
seed x setup) run in batches (:func:`run_cells`), and each part of the
study (PI tuning, ablation, disturbance, impacts, sweeps, the k_f sweep),
put together by :func:`run_study`. The method: :data:`pneuctl.studies.contact.report.METHOD`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np

from ..._core import ActuatorParams, Sensors
from ...sim import simulate_batch
from ...sweep import integer_argument
from ..bench import (
    CONTROLLERS,
    K_GRID,
    SEEDS_MAX,
    STIFFNESS_SETTINGS,
    STRONGEST_BASELINE,
    SWEEPS,
    ZETAS,
    ContactSetup,
    Contender,
    build,
    contact_metrics,
    impact_metrics,
    impact_peak,
    run_contact,
    summarize,
    sweep_setup,
)
from ..harness import Progress, machine

#: The reduced grid of ``--quick`` (a smoke test: two walls, two seeds).
QUICK_GRID = (1e4, 3e6)


#: Walls of the impact study, down to the actuator's own stiffness (~3-12 kN/m) and below.
IMPACT_GRID = (1e2, 3e2, 1e3, 3e3, 1e4, 3e4, 1e5, 3e5, 1e6, 3e6, 1e7)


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


def noise_floor(c: Contender, cs: ContactSetup, k_env: float) -> float | None:
    """The cell's noise floor, N: the steady amplitude (3 σ) of the wall
    force and of the actuator force, the larger, that the sensors' noise
    alone drives through the linearised loop of contender ``c`` on this
    wall (:func:`pneuctl.studies.contact.analysis.noise_response`); None where the
    analysis cannot say (the loop predicted unstable, the operating point
    out of reach, or scipy missing), and the growth test then stands on the
    trend alone. Moving walls (the disturbance study) have no floor here."""
    try:
        from .analysis.model import config_for, noise_response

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


def _seeds(n: int) -> list[int]:
    return [1000 + 7919 * i for i in range(n)]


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


#: The PI gains tried, (k_p, k_i 1/s).
PI_GRID = ((0.0, 1.0), (0.0, 3.0), (0.0, 10.0), (0.0, 30.0), (0.03, 3.0), (0.1, 3.0), (0.1, 0.0), (0.3, 0.0),
           (1.0, 0.0))


def pi_tuning(k_envs: Sequence[float], n_seeds: int, progress: Progress,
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


def ablation(k_envs: Sequence[float], n_seeds: int, pi_gains: tuple[float, float], progress: Progress
             ) -> list[dict[str, Any]]:
    """Every contender of :func:`ablation_contenders` on every wall at both ζ_env."""
    setups = [ContactSetup(zeta_env=z) for z in ZETAS]
    return _grid_runs(ablation_contenders(pi_gains), k_envs, setups, n_seeds, progress.phase("ablation"))


def _lockin(t: np.ndarray, y: np.ndarray, f: float) -> float:
    """Peak-to-peak of y's component at frequency f (least squares on sin, cos and an offset)."""
    a = np.column_stack([np.cos(2 * np.pi * f * t), np.sin(2 * np.pi * f * t), np.ones_like(t)])
    co, *_ = np.linalg.lstsq(a, y, rcond=None)
    return float(2.0 * math.hypot(co[0], co[1]))


def disturbance(freqs: Sequence[float], walls: Sequence[tuple[float, float]], n_seeds: int, progress: Progress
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
                     "stiffness": json_stiffness(c.contender.stiffness), "k_env": c.k_env, "freq_hz": c.motion[1],
                     "amplitude_m": c.motion[0], "actuator_force_ripple": med["act"],
                     "contact_force_ripple": med["con"], "actuator_force_ripple_raw": med["act_raw"],
                     "contact_force_ripple_raw": med["con_raw"], "piston_ripple_m": med["x"],
                     "stiffness_measured": med["k"], "air_spring_ripple": med["k"] * med["x"],
                     "contact_lost": med["lost"] > 0, "seeds": n_seeds})
    return rows


def json_stiffness(s: str | float) -> str | float:
    return s if isinstance(s, str) else float(s)


def impacts(k_envs: Sequence[float], n_seeds: int, progress: Progress) -> list[dict[str, Any]]:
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
        rows.append({"valves": c.contender.valves, "stiffness": json_stiffness(c.contender.stiffness),
                     "k_env": c.k_env, "f_c": c.cs.f_c, "v_impact": v, "push_at_impact": push,
                     "predicted_impact_peak": pred, **med,
                     "bounces_median": float(np.median([m["bounces_fine"] for m in part])),
                     "bounces_max": int(max(m["bounces_fine"] for m in part)),
                     "verdict": summarize(part)["verdict"], "seeds": n_seeds})
    return rows


#: The wall damping ratios each sweep runs at: the rate and lag sweeps at both (ζ_env 0.01 holds the
#: knife-edge cells), the others at 0.1.
SWEEP_ZETAS: dict[str, tuple[float, ...]] = {"rate_hz": ZETAS, "rate_hz_retuned": ZETAS,
                                             "valve_time_constant_ms": ZETAS, "f_c_n": (0.1,),
                                             "approach_speed_m_s": (0.1,)}


QUICK_SWEEPS = {"rate_hz": (500.0, 1000.0), "rate_hz_retuned": (500.0,), "valve_time_constant_ms": (1.6, 5.0),
                "f_c_n": (20.0, 100.0), "approach_speed_m_s": (0.02, 0.2)}


def sweeps(k_envs: Sequence[float], n_seeds: int, contenders: Sequence[Contender], values: dict[str, Sequence[float]],
           progress: Progress) -> dict[str, list[dict[str, Any]]]:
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


def k_f_sweep(k_envs: Sequence[float], n_seeds: int, progress: Progress,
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


def run_study(quick: bool = False, quiet: bool = False, seeds: int | None = None,
              k_envs: Sequence[float] | None = None) -> dict[str, Any]:
    """Every part of the study (see its method, report.METHOD); ``quick`` runs a reduced
    grid (2 walls, 2 seeds, fewer sweep values and frequencies)."""
    if seeds is not None:
        seeds = integer_argument(seeds, "seeds", 1, SEEDS_MAX)
    prog = Progress(quiet)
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
    # The analysis needs scipy (scipy.linalg.expm: the "analysis" extra), which the package does not require:
    # without it the study runs without its analysis section (and noise_floor gives no floors).
    try:
        from .analysis.validation import study_predictions
    except ImportError:
        study_predictions = None  # type: ignore[assignment]
    if study_predictions is not None:
        prog.say("  analysis: linearised sampled-data loops")
        study["analysis"] = study_predictions(study)
    study["elapsed_s"] = time.perf_counter() - prog.t0
    study["cpu_s"] = time.process_time() - cpu0
    study["machine"] = mach
    return study


def cell_summary(rows: Sequence[dict[str, Any]], c: Contender, k: float, z: float) -> dict[str, Any] | None:
    for r in rows:
        if r["contender"] == c and r["k_env"] == k and r["cs"].zeta_env == z:
            return r["summary"]  # type: ignore[no-any-return]
    return None
