"""The contact study's report: the findings, contact.md (with its method,
:data:`METHOD`), contact.json and the plots, written by :func:`write_study`."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from ..._core import ActuatorParams
from ..bench import (
    CONTROLLERS,
    STIFFNESS_SETTINGS,
    STRONGEST_BASELINE,
    ZETAS,
    ContactSetup,
    Contender,
    fractions_differ,
    stiffness_tag,
)
from ..harness import method_section, report_written, table, write_results
from .experiments import cell_summary, json_stiffness, lowest_stable_rate, run_study

#: The study's method, the last section of contact.md (a module-level string: ``python -OO`` keeps it).
METHOD = """Contact stability on a stiff wall: which mechanism gives stability, and
what the second valve (the stiffness degree of freedom) buys.

The paper (Sec. I, VIII) claims that controlling stiffness and force
independently, with two 3-way valves, removes the contact instability of
stiffness and impedance control: the contact force becomes an exogenous
input instead of a high-gain position feedback through the wall. This
study tests that claim against the strongest fair alternatives, one
change at a time, on a simulated bench with the imperfections a real one
has, and runs the analysis that predicts its verdicts
(:mod:`pneuctl.studies.contact.analysis`).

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


def _ablation_json(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    out = []
    for r in rows:
        c, s = r["contender"], r["summary"]
        out.append({"controller": c.law if c.law != "impedance" else f"impedance (x0 {c.x0}, k_f {c.k_f:g})",
                    "contender": c.name, "valves": c.valves, "stiffness": json_stiffness(c.stiffness),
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
             if (sa := cell_summary(rows, a, k, z)) is not None and (sb := cell_summary(rows, b, k, z)) is not None]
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
    not_stable = [(k, z, s) for z in ZETAS for k in ks
                  if (s := cell_summary(rows, prop, k, z)) and s["verdict"] != "stable"]
    n_prop = sum(1 for z in ZETAS for k in ks if cell_summary(rows, prop, k, z))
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
    pairs = [(k, z, b) for z in ZETAS for k in ks if (b := cell_summary(rows, strong, k, z)) is not None]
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
    first_bad = [min((k for k in ks if (s := cell_summary(rows, c, k, 0.1)) and s["verdict"] != "stable"), default=None)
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
    kept_bad = [(k, z, s) for z in ZETAS for k in ks
                if (s := cell_summary(rows, kept, k, z)) and s["verdict"] != "stable"]
    imp_kept = Contender("impedance", "4-way", "4-way", "kept", x0="known", k_f=0.0)
    imp_bad = [(k, z, s) for z in ZETAS for k in ks
               if (s := cell_summary(rows, imp_kept, k, z)) and s["verdict"] != "stable"]
    released_too = [1 for k, z, _ in kept_bad if (s := cell_summary(rows, prop, k, z)) and s["verdict"] != "stable"]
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
            if (s := cell_summary(rows, c, k, z)) and s["verdict"] == "stable"]
    return max(errs) if errs else float("nan")


def _pi_sentence(study: dict[str, Any], rows: Sequence[dict[str, Any]], ks: Sequence[float]) -> str:
    kp, ki = study["pi_tuning"]["chosen"]
    c = Contender("pi", "3-way x2", 6000.0, "released", k_p=kp, k_i=ki)
    bad = [k for k in ks if (s := cell_summary(rows, c, k, 0.1)) and s["verdict"] != "stable"]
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
        mine = [s for z in ZETAS for k in ks if (s := cell_summary(rows, c, k, z))]
        cells = len(mine)
        worst[stiffness_tag(c.stiffness)] = max(s["osc_amplitude_median"] for s in mine) if mine else float("nan")
        stable[stiffness_tag(c.stiffness)] = sum(s["verdict"] == "stable" for s in mine)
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
    track = cell_summary(rows, CONTROLLERS["proposed"], wall, 0.1)
    mx = cell_summary(rows, Contender("exogenous", "3-way x2", "max", "released"), wall, 0.1)
    mn = cell_summary(rows, Contender("exogenous", "3-way x2", "min", "released"), wall, 0.1)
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
        out += table(["rate [Hz]", *(f"{SWEEP_NAMES[c]}, {'retuned' if t else '1 kHz gains'}" for c, t in cols)],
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
        md += table(["contender", *map(_fk, ks)],
                     [[c.label, *(_cell_text(cell_summary(rows, c, k, z)) for k in ks)] for c in contenders])
        md.append("")
    md += ["### Steady wall force (median over seeds, N; stable cells only)", ""]
    md += table(["contender (ζ_env 0.1)", *map(_fk, ks)], [[c.label, *(
        f"{s['steady_force_median']:.1f}" if (s := cell_summary(rows, c, k, 0.1)) and s["verdict"] == "stable" else "-"
        for k in ks)] for c in contenders])
    md += ["", "## PI tuning (both ζ_env)", "", study["pi_tuning"]["rule"] + ".", ""]
    md += table(["k_p", "k_i [1/s]", "cells stable", "worst steady error where stable [N]"],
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
        md += table(["stiffness", *(f"{f:g} Hz" for f in freqs)], [[str(st), *(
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
    md += table(["K_env", "F_c", "stiffness", "first peak fine / sampled / predicted", "bounces", "re-impact"], [[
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
                md += table([var, *map(_fk, ks)], [[f"{v:g}", *(
                    next((_cell_text(r) for r in mine if r[var] == v and r["k_env"] == k), "n/a") for k in ks)]
                    for v in vals])
                md.append("")
    md += ["## Impedance force-feedback gain (x_0 for the known K_env, damping released, ζ_env 0.1)", ""]
    kf = study["k_f_sweep"]
    md += table(["k_f", *map(_fk, ks)], [[f"{g:g}", *(
        next((_cell_text(r) for r in kf if r["k_f"] == g and r["k_env"] == k), "n/a") for k in ks)]
        for g in sorted({r["k_f"] for r in kf})])
    if "analysis" in study:
        from .analysis.validation import report_lines

        md += ["", "## Analysis: the linearised loops", "", *report_lines(study["analysis"])]
    md += method_section(METHOD)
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
    written = write_results(out, "contact", report(study), to_json(study))
    if plots:
        from .plots import plot_all

        written += plot_all(study, out)
    report_written(written, quiet)
    return study
