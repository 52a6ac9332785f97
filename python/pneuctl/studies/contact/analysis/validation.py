"""The contact model against the simulator: predicted and simulated
verdicts cell by cell (:func:`validate`, :func:`write_validation`), the
study's predictions and their agreement (:func:`study_predictions`) and the
analysis section of contact.md (:func:`report_lines`)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike

from .... import _core, _json
from ...._core import ImpedanceLaw, Sensors
from ...bench import CONTROLLERS, STRONGEST_BASELINE, ContactSetup, Contender, contact_metrics, run_contact, sweep_setup
from ...harness import Progress
from .linear import (
    Array,
)
from .model import (
    LoopConfig,
    Ripple,
    config_for,
    disturbance_ripple,
    equilibrium,
    k_env_boundary,
    noise_response,
    predict,
    predict_stable,
    stability_boundary_k_f,
    study_config,
    unstable_k_env,
    velocity_term_boundaries,
)

_SMC_MODES: dict[str, Literal["track", "min_stiffness", "max_stiffness"]] = {
    "track": "track", "min": "min_stiffness", "max": "max_stiffness"}


def ripple_nonlinear(cfg: LoopConfig, k_env: float, freqs: ArrayLike, amplitude: float = 2e-6,
                     zeta_env: float = 0.1, substeps: int = 20, settle: float = 0.5) -> Ripple:
    """The ripple of :func:`disturbance_ripple` measured on the nonlinear
    plant (:class:`pneuctl.Plant`: flow (4), valve lag, wall) with the
    compiled inner controller in a Python loop, the wall moved every plant
    step, exact sensors but the filtered-difference velocity, the contact
    law with its damping released (F_d = F_c). Not run in CI: a check of
    the linearisation, in particular of the pinned chamber at points A/B
    (compare with ``disturbance_ripple(..., relative_damping=False)``)."""

    p = cfg.params
    eq = equilibrium(cfg, k_env)
    t_c = cfg.dt_control
    h = t_c / substeps
    b_env = 2.0 * zeta_env * math.sqrt(k_env * p.mass)
    alpha = math.exp(-2.0 * math.pi * cfg.velocity_cutoff * t_c)
    act, con = [], []
    fs = np.asarray(freqs, dtype=np.float64).ravel()
    for f in fs:
        om = 2.0 * math.pi * float(f)
        plant = _core.Plant(p, dt=h, state=(eq.x, 0.0, eq.p_a, eq.p_b))
        plant.valve_time_constant = cfg.valve_tau
        if cfg.controller == "4-way":
            four = _core.FourWayForceController(p, k=cfg.smc_k[0], phi=cfg.smc_phi[0])
            smc = None
        else:
            smc = _core.SlidingModeController(p, k=cfg.smc_k, phi=cfg.smc_phi, mode=_SMC_MODES[cfg.controller])
        periods = max(1, math.ceil(0.1 * f))
        n = round((settle + periods / f) / t_c)
        x_prev, v_hat = eq.x, 0.0
        pending = (0.0, 0.0)
        f_act, f_con = [], []
        for k in range(n):
            x, _, pa, pb = plant.state
            v_hat = alpha * v_hat + (1.0 - alpha) * (x - x_prev) / t_c
            x_prev = x
            meas = (x, v_hat, pa, pb)
            if smc is not None:
                area = smc.step(meas, cfg.f_c, 0.0, cfg.k_d, 0.0)
            else:
                area = four.step(meas, cfg.f_c, 0.0)
            applied, pending = (pending, area) if cfg.delay else (area, area)
            for i in range(substeps):
                t = k * t_c + i * h
                x_w = eq.x_wall + amplitude * math.sin(om * (t + 0.5 * h))
                plant.wall = (x_w, k_env, b_env)
                s = plant.step(applied[0], applied[1], n=1)
                if t >= settle:
                    f_act.append(_core.force(s, p))
                    f_con.append(_core.wall_force(s[0], s[1], eq.x_wall + amplitude * math.sin(om * (t + h)),
                                                  k_env, b_env))
        act.append(float(np.ptp(f_act)))
        con.append(float(np.ptp(f_con)))
    return Ripple(fs, amplitude, np.array(act), np.array(con), 2.0 * eq.k_passive * amplitude)


def _sim_cell(name: str, k_env: float, zeta_env: float, dt_control: float, from_rest: bool = False,
              noise: bool = True) -> dict[str, Any]:
    """One simulated cell with today's simulator and verdict thresholds,
    the plant step held at 50 µs. ``from_rest``: start at rest on the wall
    at the linear model's operating point (no approach, no impact);
    ``noise``: False makes every sensor exact (the velocity estimate stays
    a filtered difference)."""

    cs = ContactSetup(zeta_env=zeta_env, dt_control=dt_control)
    cfg = _cell_config(name, dt_control)
    p = cfg.params
    over: dict[str, Any] = {}
    sim: Contender | str = name
    if name.startswith("impedance_kf_"):
        sim = Contender("impedance", "4-way", "4-way", "kept", x0="rigid", k_f=cfg.force_gain)
    elif name.startswith("proposed_four_way"):
        sim = Contender("exogenous", "4-way", "4-way", "kept" if cfg.damping_kept else "released")
    elif name.startswith("proposed_pi_"):
        sim = Contender("pi", "3-way x2", cs.k_d, "released", k_p=cfg.k_p, k_i=cfg.k_i)
    else:
        sim = CONTROLLERS[name]
    if from_rest:
        eq = equilibrium(cfg, k_env)
        over["state"] = (eq.x, 0.0, eq.p_a, eq.p_b)
        if cfg.law == "impedance":
            over["force_law"] = ImpedanceLaw(p, eq.x_wall + cs.f_c / cs.imp_stiffness, cfg.imp_stiffness,
                                             cfg.damping, cfg.force_gain, cs.f_c)
    if not noise:
        exact: dict[str, Any] = {"pressure_noise": 0.0, "pressure_resolution": 0.0, "encoder_resolution": 0.0,
                 "force_noise": 0.0, "force_resolution": 0.0}
        over["sensors"] = Sensors(**(cs.sensors | exact))
    r = run_contact(sim, k_env, cs, **over)
    m = contact_metrics(r.t, r.f_env, cs.f_c, r.v)
    last = r.t >= r.t[-1] - 0.5
    f = r.f[last] - np.mean(r.f[last])
    spec = np.abs(np.fft.rfft(f))
    m["actuator_amplitude"] = 0.5 * float(np.ptp(r.f[last]))
    m["actuator_hz"] = float(np.fft.rfftfreq(f.size, dt_control)[int(np.argmax(spec))])
    m["saturated_late"] = float(np.mean(r.saturated[last]))
    # The contact law's latch, replayed on the load cell (contact at F_meas >= release F_c,
    # lost after hold s below): in detected contact at the end of the run?
    latched, below, drops = False, 0.0, 0
    late = r.t[-1] - 2.0
    for t, fm in zip(r.t, r.f_meas, strict=True):
        if fm >= cs.release * cs.f_c:
            latched, below = True, 0.0
        elif latched:
            below += dt_control
            latched = below < cs.hold
            drops += int(not latched and t >= late)
    m["latched_end"] = latched
    m["latch_drops_late"] = drops
    return m


def _cell_config(name: str, dt_control: float) -> LoopConfig:
    if name.startswith("impedance_kf_"):
        return study_config("impedance_force_feedback", dt_control,
                            force_gain=float(name.removeprefix("impedance_kf_")))
    return study_config(name, dt_control)


#: The validation's controllers: the study's proposed law (damping released
#: and kept), the baseline's k_f sweep (k_f = 0 is "impedance", 1 is
#: "impedance_force_feedback"), the contact law on the 4-way valve, and the
#: proposed law with a PI on the load cell ("proposed_pi_<k_p>_<k_i>").
VALIDATION_CONTROLLERS = ("proposed", "proposed_damping_kept", "impedance_kf_0", "impedance_kf_0.1",
                          "impedance_kf_0.3", "impedance_kf_1", "impedance_kf_3", "proposed_four_way",
                          "proposed_four_way_damping_kept", "proposed_pi_0_3", "proposed_pi_0_10",
                          "proposed_pi_0_30", "proposed_pi_0.3_3", "proposed_pi_1_3")


def _least_damped(cfg: LoopConfig, k_env: float, zeta_env: float) -> tuple[float, float]:
    """(Hz, damping ratio) of the least damped oscillating closed-loop mode."""
    ev = predict(cfg, k_env, zeta_env).eigenvalues
    ev = ev[(np.abs(ev) > 1e-12) & (np.abs(ev.imag) > 1e-12)]
    if ev.size == 0:
        return math.nan, math.nan
    s = np.log(ev.astype(np.complex128)) / cfg.dt_control
    zeta = -s.real / np.abs(s)
    i = int(np.argmin(zeta))
    return float(abs(s[i].imag) / (2.0 * math.pi)), float(zeta[i])


def _diagnose(row: dict[str, Any], name: str, k: float, zeta: float, dt: float, f_c: float) -> str:
    """Why the simulator and the linear model disagree on one cell, found by
    re-running it (see :func:`validate`)."""
    small = 0.05 * f_c
    cfg = _cell_config(name, dt)
    hz, zz = _least_damped(cfg, k, zeta)
    if row["predicted"] == "unstable":
        latch_law = cfg.law in ("contact", "pi") and not (cfg.damping_kept and cfg.k_p == 0.0 and cfg.k_i == 0.0)
        if row["actuator_amplitude"] > small:
            latch = f"; latch dropped {row['latch_drops_late']} times in the last 2 s" if latch_law else ""
            return (f"limit cycle in the actuator force ({row['actuator_amplitude']:.0f} N at "
                    f"{row['actuator_hz']:.0f} Hz; predicted unstable mode {row['mode_hz']:.0f} Hz), bounded by "
                    f"the nonlinearities (|s1| past the boundary layer φ1; valve allocation saturated "
                    f"{100 * row['saturated_late']:.0f} % of samples{latch}); the verdict reads the wall force, "
                    "which the mass filters on a soft wall")
        if row["slow"]:
            return (f"growth too slow to show: spectral radius {row['radius']:.6f} ({hz:.1f} Hz, ζ = {zz:.4f}) "
                    "grows less than 2x over the run")
        if latch_law and not row["latched_end"]:
            # The law the simulator ends with: no contact detected, damping on, no feedback.
            running = cfg.replace(law="contact", damping_kept=True, k_p=0.0, k_i=0.0)
            alt = "stable" if predict(running, k, zeta).stable else "unstable"
            return (f"contact latch not set at the end (the load cell under F_c, {row['latch_drops_late']} "
                    "drops in the last 2 s): the simulator runs the law with its damping on and no force "
                    f"feedback, which the model predicts {alt}")
        if latch_law and row["latch_drops_late"] > 0:
            return (f"contact latch toggles ({row['latch_drops_late']} times in the last 2 s): the growing "
                    f"{hz:.0f} Hz ringing (ζ = {zz:.3f}) keeps the load cell under F_c for longer than the hold "
                    "time, which switches the force feedback off and restarts its integrator (or puts the "
                    "damping back), so the growth never builds")
        return "predicted unstable, simulated stable with a quiet actuator: unexplained"
    if row["slow"]:
        return (f"slow decay: spectral radius {row['radius']:.5f} leaves the impact transient above "
                f"{small:.1f} N when the verdict's window opens")
    rest = _sim_cell(name, k, zeta, dt, from_rest=True)
    if rest["verdict"] == "stable":
        return (f"impact and loss of contact: {row['bounces']} bounces after the impact; started at rest "
                "on the wall it is stable")
    quiet = _sim_cell(name, k, zeta, dt, from_rest=True, noise=False)
    if quiet["verdict"] == "stable":
        return (f"sensor noise keeps a lightly damped mode ringing (ζ = {zz:.3f} at {hz:.0f} Hz; linear "
                f"noise estimate {row['noise_amplitude']:.1f} N against the {small:.1f} N threshold); with "
                "exact sensors it is stable")
    return "stable in the linear model, not in the simulator even from rest without noise: unexplained"


def validate(controllers: Sequence[str] = VALIDATION_CONTROLLERS, k_envs: ArrayLike | None = None,
             zetas: Sequence[float] = (0.1, 0.01), rates: Sequence[float] = (500.0, 1000.0, 2000.0),
             diagnose: bool = True, progress: bool = False) -> list[dict[str, Any]]:
    """Predicted against simulated verdicts, cell by cell (not run in CI:
    a minute or two on two cores).

    Each cell (controller, ζ_env, rate Hz, K_env N/m) gets the simulator's
    verdict (:func:`pneuctl.studies.bench.contact_metrics` on today's simulator,
    plant step held at 50 µs) and the linear prediction; ``agree`` compares
    "stable" with spectral radius < 1 (section 9 of docs/contact-analysis.md). With
    ``diagnose``, each disagreement gets its cause: a predicted-unstable
    cell whose actuator force (not the wall force) oscillates is a limit
    cycle hidden from the verdict; one that grows too
    slowly is "slow"; one whose contact latch (replayed on the load cell)
    is off at the end, or dropped in the last 2 s, ran without its force
    feedback. A predicted-stable cell is "slow", or is re-run at rest on the
    wall (no impact: if now stable, the cause is the impact and loss of
    contact) and then also with exact sensors (if now stable, sensor noise
    rings a lightly damped mode).

    Returns:
        one dict per cell: controller, zeta_env, rate, k_env, sim (verdict),
        sim_amplitude (N), bounces, actuator_amplitude (N), actuator_hz,
        saturated_late (fraction), latched_end (the contact law's latch was
        set at the end), latch_drops_late (times it dropped in the last 2 s), radius, mode_hz, mode_damping, predicted
        ("stable" / "unstable"), slow (stable: the impact transient
        v_a sqrt(K_env M) would still exceed 5 % of F_c when the verdict's
        window opens; unstable: it grows less than 2x over the contact),
        noise_amplitude (N, :func:`noise_response`;
        NaN when unstable), agree, agree_refined (the prediction "stable"
        means: stable, not slow and a noise amplitude under 5 % of F_c; or
        unstable but slow),
        reason (of a disagreement, with ``diagnose``).
    """
    say = Progress(quiet=not progress).say
    ks = np.logspace(3.0, 7.0, 9) if k_envs is None else np.asarray(k_envs, dtype=np.float64)
    cs = ContactSetup()
    rows = []
    for zeta in zetas:
        for rate in rates:
            dt = 1.0 / rate
            for name in controllers:
                cfg = _cell_config(name, dt)
                for k in ks:
                    kf = float(k)
                    m = _sim_cell(name, kf, zeta, dt)
                    pr = predict(cfg, kf, zeta)
                    a0 = cs.v_approach * math.sqrt(kf * cfg.params.mass)
                    t_c = m["t_contact"] if math.isfinite(m["t_contact"]) else 1.0
                    n_dec = max(0.0, (cs.duration - 0.5 - t_c) / dt)
                    # Stable but decaying too slowly for the verdict, or unstable but growing too slowly.
                    if pr.stable:
                        slow = a0 * pr.spectral_radius ** n_dec > 0.05 * cs.f_c
                    else:
                        slow = n_dec * math.log(pr.spectral_radius) < math.log(2.0)
                    noise = noise_response(cfg, kf, zeta).contact_amplitude if pr.stable else math.nan
                    row: dict[str, Any] = {
                        "controller": name, "zeta_env": zeta, "rate": rate, "k_env": kf, "sim": m["verdict"],
                        "sim_amplitude": m["osc_amplitude"], "bounces": m["bounces"],
                        "actuator_amplitude": m["actuator_amplitude"], "actuator_hz": m["actuator_hz"],
                        "saturated_late": m["saturated_late"], "latched_end": m["latched_end"],
                        "latch_drops_late": m["latch_drops_late"],
                        "radius": pr.spectral_radius,
                        "mode_hz": pr.mode_hz, "mode_damping": pr.mode_damping,
                        "predicted": "stable" if pr.stable else "unstable", "slow": bool(slow),
                        "noise_amplitude": noise, "agree": (m["verdict"] == "stable") == pr.stable,
                        "agree_refined": (m["verdict"] == "stable")
                        == ((pr.stable and not slow and not noise > 0.05 * cs.f_c) or (not pr.stable and slow)),
                        "reason": ""}
                    if diagnose and not row["agree"]:
                        row["reason"] = _diagnose(row, name, kf, zeta, dt, cs.f_c)
                    rows.append(row)
                if progress:
                    done = [r for r in rows if r["controller"] == name and r["zeta_env"] == zeta
                            and r["rate"] == rate]
                    say(f"zeta {zeta:g} {rate:g} Hz {name}: " + " ".join("." if r["agree"] else "X" for r in done))
    return rows


def _fmt_k(k: float | None) -> str:
    return "none" if k is None else f"{k:.2g}"


def _short(verdict: str) -> str:
    return {"stable": "S", "sustained oscillation": "osc", "unstable": "U", "no contact": "nc"}[verdict]


def write_validation(out: str = "pneuctl-results", rows: list[dict[str, Any]] | None = None,
                     plots: bool = True, quiet: bool = False) -> list[dict[str, Any]]:
    """Run :func:`validate` (unless ``rows`` are given) and write
    ``contact_analysis.md``, ``contact_analysis.json`` and, with ``plots``,
    ``contact_analysis.png`` (predicted-unstable K_env bands under the
    simulated verdicts), ``contact_force_gain.png`` (the impedance's k_f
    sweep over its predicted boundary) and ``contact_ripple.png`` into
    ``out``."""
    import sys
    from pathlib import Path

    path = Path(out)
    path.mkdir(parents=True, exist_ok=True)
    rows = validate(progress=not quiet) if rows is None else rows
    n = len(rows)

    def aware(r: dict[str, Any]) -> bool:
        return bool(r["sim"] == "stable" and r["actuator_amplitude"] < 0.05 * 50.0)

    frac = sum(r["agree"] for r in rows) / n
    frac_aware = sum(aware(r) == (r["predicted"] == "stable") for r in rows) / n
    md = ["# Contact stability: the linear sampled-data model against the simulator", "",
          "Generated by `python -m pneuctl.studies.contact.analysis` (see docs/contact-analysis.md "
          "for the model).", "",
          "Each cell: simulated verdict / predicted (S stable, osc sustained oscillation, U unstable; the "
          "prediction is stable iff the spectral radius < 1). **Bold**: they disagree.", "",
          f"Agreement: **{sum(r['agree'] for r in rows)} of {n} cells ({100 * frac:.1f} %)**; "
          f"with a verdict that also reads the actuator force (stable only if its half peak-to-peak over the "
          f"last 0.5 s is under 5 % of F_c): {100 * frac_aware:.1f} %.", ""]
    refined = sum(r["agree_refined"] for r in rows)
    md.append(f"Refined prediction (stable also requires no slow decay and a noise amplitude under 5 % of F_c; "
              f"an unstable loop growing less than 2x over the run counts as stable): {refined} of {n} "
              f"({100 * refined / n:.1f} %).")
    md.append("")
    by_rate = {rate: [r for r in rows if r["rate"] == rate] for rate in sorted({r["rate"] for r in rows})}
    md.append("By controller rate: " + "; ".join(
        f"{rate:g} Hz {sum(r['agree'] for r in sub)}/{len(sub)}" for rate, sub in by_rate.items()) + ". "
        "By controller: " + "; ".join(
        f"{name} {sum(r['agree'] for r in rows if r['controller'] == name)}/"
        f"{sum(r['controller'] == name for r in rows)}" for name in dict.fromkeys(r["controller"] for r in rows))
        + ".")
    causes: dict[str, int] = {}
    for r in rows:
        if not r["agree"]:
            key = r["reason"].split(" (")[0].split(":")[0] or "not diagnosed"
            causes[key] = causes.get(key, 0) + 1
    if causes:
        md += ["", "Causes of the disagreements: " + "; ".join(f"{v} × {k}" for k, v in causes.items()) + "."]
    md.append("")
    ks = sorted({r["k_env"] for r in rows})
    keys = sorted({(r["zeta_env"], r["rate"]) for r in rows}, key=lambda t: (-t[0], t[1]))
    names = list(dict.fromkeys(r["controller"] for r in rows))
    for zeta, rate in keys:
        sub = [r for r in rows if r["zeta_env"] == zeta and r["rate"] == rate]
        md += [f"## zeta_env = {zeta:g}, controller at {rate:g} Hz "
               f"({sum(r['agree'] for r in sub)} of {len(sub)} agree)", "",
               "| controller | " + " | ".join(f"{k:.0e}" for k in ks) + " |", "|---|" + "---|" * len(ks)]
        for name in names:
            cells = []
            for k in ks:
                r = next(r for r in sub if r["controller"] == name and r["k_env"] == k)
                c = f"{_short(r['sim'])}/{_short(r['predicted'])}"
                cells.append(c if r["agree"] else f"**{c}**")
            md.append(f"| {name} | " + " | ".join(cells) + " |")
        md.append("")
    md += ["## Disagreements and their causes", "",
           "Found by re-running each disagreeing cell: at rest on the wall (no impact), then also with exact "
           "sensors; see `validate`.", "",
           "| controller | zeta_env | rate [Hz] | K_env [N/m] | simulated | spectral radius | cause |",
           "|---|---|---|---|---|---|---|"]
    for r in rows:
        if not r["agree"]:
            md.append(f"| {r['controller']} | {r['zeta_env']:g} | {r['rate']:g} | {r['k_env']:.2g} | {r['sim']} | "
                      f"{r['radius']:.4f} | {r['reason']} |")
    md += ["", "## The velocity term: closed form against the full model", "",
           "Damping kept in contact (B_d = 986.9 N s/m). Closed form: the lag of the v̂ path at the wall mode "
           "sqrt((K_env + K)/M), inner force loop closed (`wall_mode_damping`); full: `k_env_boundary`.", "",
           "| zeta_env | rate [Hz] | b_eff < 0 from K_env | B + B_env + b_eff < 0 from | full model unstable from |",
           "|---|---|---|---|---|"]
    for zeta, rate in keys:
        cfg = study_config("proposed_damping_kept", 1.0 / rate)
        neg, net = velocity_term_boundaries(cfg, zeta)
        full = k_env_boundary(cfg, zeta)
        md.append(f"| {zeta:g} | {rate:g} | {_fmt_k(neg)} | {_fmt_k(net)} | {_fmt_k(full)} |")
    kf_grid = np.logspace(3.0, 7.0, 9)
    md += ["", "## Impedance: the largest stable force-feedback gain k_f (`stability_boundary_k_f`)", "",
           "| zeta_env | rate [Hz] | " + " | ".join(f"{k:.0e}" for k in kf_grid) + " |",
           "|---|---|" + "---|" * len(kf_grid)]
    kf_star: dict[tuple[float, float], Array] = {}
    for zeta, rate in keys:
        kf_star[(zeta, rate)] = stability_boundary_k_f(study_config("impedance", 1.0 / rate), kf_grid, zeta)
        md.append(f"| {zeta:g} | {rate:g} | " + " | ".join(
            "unstable at 0" if math.isnan(v) else ("> 100" if math.isinf(v) else f"{v:.3g}")
            for v in kf_star[(zeta, rate)]) + " |")
    grid = np.logspace(3.0, 7.0, 9)
    md += ["", "## PI force law on the load cell (`ContactForceLaw(force_p, force_i)`)", "",
           "`F_d = F_c - w B_d v̂ + k_p e + k_i ∫e`, e = F_c - F_meas, sliding-mode track 6 kN/m, 1 kHz, "
           "zeta_env = 0.1: the walls of the study's grid predicted unstable.", "",
           "| damping in contact | k_p | k_i [1/s] | unstable at K_env [N/m] |", "|---|---|---|---|"]
    for kept in (False, True):
        for k_p in (0.0, 0.3, 1.0):
            for k_i in (0.0, 3.0, 10.0, 30.0):
                bad = unstable_k_env(LoopConfig(law="pi", k_p=k_p, k_i=k_i, damping_kept=kept), grid, 0.1)
                md.append(f"| {'kept' if kept else 'released'} | {k_p:g} | {k_i:g} | "
                          + (", ".join(f"{k:.0e}" for k in bad) or "none") + " |")
    freqs = np.array([1, 2, 5, 10, 20, 30, 50, 70, 100, 150, 200, 300, 500], dtype=np.float64)
    settings = _ripple_settings()
    a_rip = 1e-5
    ripples = {k_rip: {label: disturbance_ripple(cfg, k_rip, freqs, a_rip) for label, cfg in settings.items()}
               for k_rip in (1e7, 1e9)}
    for k_rip, by_setting in ripples.items():
        md += ["", f"## Wall motion ripple (K_env = {k_rip:.0e} N/m, zeta_env = 0.1, a = {a_rip * 1e6:g} µm, "
               "1 kHz)", "",
               "Peak-to-peak actuator force / contact force [N] against the wall's frequency; 2Ka is the "
               "ripple of the bare passive air spring (K of the chambers that are closed).", "",
               "| setting | 2Ka [N] | " + " | ".join(f"{f:g} Hz" for f in freqs) + " |",
               "|---|---|" + "---|" * len(freqs)]
        for label, rp in by_setting.items():
            md.append(f"| {label} | {rp.air_spring:.3f} | " + " | ".join(
                f"{a:.3f} / {c:.1f}" for a, c in zip(rp.actuator, rp.contact, strict=True)) + " |")
    check_f = np.array([5.0, 30.0, 60.0, 100.0, 300.0])
    md += ["", "## The linearisation against the nonlinear plant (wall motion, a = 2 µm, K_env = 1e7 N/m)", "",
           "Actuator force peak-to-peak [N], linear (`disturbance_ripple`, wall damping on the absolute "
           "velocity as in the plant) / nonlinear (`ripple_nonlinear`: flow (4), valve lag, the compiled "
           "controller, exact sensors). The min/max rows test the pinned chamber.", "",
           "| setting | " + " | ".join(f"{f:g} Hz" for f in check_f) + " |", "|---|" + "---|" * len(check_f)]
    for label in ("min stiffness", "track 6 kN/m", "max stiffness", "4-way (K ≈ 9.5 kN/m)"):
        lin = disturbance_ripple(settings[label], 1e7, check_f, 2e-6, relative_damping=False)
        nl = ripple_nonlinear(settings[label], 1e7, check_f, 2e-6)
        md.append(f"| {label} | " + " | ".join(
            f"{a:.4f} / {b:.4f}" for a, b in zip(lin.actuator, nl.actuator, strict=True)) + " |")
    (path / "contact_analysis.md").write_text("\n".join(md) + "\n")
    _json.write(path / "contact_analysis.json",
                {"cells": rows, "ripple": {f"{k:.0e}": {label: {"freqs": v.freqs, "actuator": v.actuator,
                                                                "contact": v.contact, "air_spring": v.air_spring}
                                                        for label, v in by.items()} for k, by in ripples.items()}})
    if plots:
        _plot_validation(rows, keys, names, path / "contact_analysis.png")
        _plot_force_gain(rows, keys, path / "contact_force_gain.png")
        _plot_ripple(ripples, path / "contact_ripple.png")
    if not quiet:
        print(f"wrote {path / 'contact_analysis.md'} ({100 * frac:.1f} % of {n} cells agree)", file=sys.stderr)
    return rows


def _ripple_settings() -> dict[str, LoopConfig]:
    return {"min stiffness": LoopConfig(controller="min"), "track 3 kN/m": LoopConfig(k_d=3e3),
            "track 6 kN/m": LoopConfig(k_d=6e3), "track 12 kN/m": LoopConfig(k_d=12e3),
            "max stiffness": LoopConfig(controller="max"), "4-way (K ≈ 9.5 kN/m)": study_config("proposed_four_way")}


def _plot_validation(rows: list[dict[str, Any]], keys: list[tuple[float, float]], names: list[str],
                     path: Any) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fine = np.logspace(3.0, 7.0, 61)
    fig, axes = plt.subplots(len(keys) // 3 if len(keys) % 3 == 0 else len(keys), 3 if len(keys) % 3 == 0 else 1,
                             figsize=(16, 9), sharex=True, sharey=True, squeeze=False, constrained_layout=True)
    marker = {"stable": ("o", "tab:green"), "sustained oscillation": ("s", "tab:orange"),
              "unstable": ("X", "tab:red"), "no contact": ("d", "0.5")}
    for ax, (zeta, rate) in zip(axes.ravel(), keys, strict=False):
        for j, name in enumerate(names):
            cfg = _cell_config(name, 1.0 / rate)
            bad = np.array([not predict(cfg, float(k), zeta).stable for k in fine])
            edges = np.sqrt(fine[1:] * fine[:-1])
            lo_e = np.concatenate([[fine[0]], edges])
            hi_e = np.concatenate([edges, [fine[-1]]])
            for a, b, u in zip(lo_e, hi_e, bad, strict=True):
                if u:
                    ax.fill_between([a, b], j - 0.4, j + 0.4, color="tab:red", alpha=0.18, lw=0)
            for r in rows:
                if r["controller"] == name and r["zeta_env"] == zeta and r["rate"] == rate:
                    m, c = marker[r["sim"]]
                    ax.plot(r["k_env"], j, m, color=c, ms=7, mec="k" if not r["agree"] else c,
                            mew=1.8 if not r["agree"] else 0.5)
        ax.set_xscale("log")
        ax.set_title(f"zeta_env = {zeta:g}, {rate:g} Hz", fontsize=10)
        ax.grid(alpha=0.3, which="both", axis="x")
    for ax in axes[:, 0]:
        ax.set_yticks(range(len(names)), names, fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("wall stiffness K_env [N/m]")
    fig.suptitle("Simulated verdicts (green o stable, orange square sustained, red X unstable; black edge: "
                 "disagrees) over the linear model's predicted-unstable K_env (red bands)", fontsize=11)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _plot_force_gain(rows: list[dict[str, Any]], keys: list[tuple[float, float]], path: Any) -> None:
    """The impedance law's k_f sweep: simulated verdicts over the predicted
    largest stable k_f (k_f = 0 drawn at the bottom of the axis)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    zero = 0.02
    fine = np.logspace(3.0, 7.0, 25)
    ncol = 3 if len(keys) % 3 == 0 else 1
    fig, axes = plt.subplots(len(keys) // ncol, ncol, figsize=(15, 8), sharex=True, sharey=True, squeeze=False,
                             constrained_layout=True)
    marker = {"stable": ("o", "tab:green"), "sustained oscillation": ("s", "tab:orange"),
              "unstable": ("X", "tab:red"), "no contact": ("d", "0.5")}
    for ax, (zeta, rate) in zip(axes.ravel(), keys, strict=False):
        star = stability_boundary_k_f(study_config("impedance", 1.0 / rate), fine, zeta)
        y = np.where(np.isinf(star), 100.0, np.where(np.isnan(star), zero, np.maximum(star, zero)))
        ax.fill_between(fine, y, 100.0, color="tab:red", alpha=0.15, lw=0)
        ax.plot(fine, y, "r-", lw=1.2, label="predicted largest stable k_f")
        for r in rows:
            if r["zeta_env"] == zeta and r["rate"] == rate and r["controller"].startswith("impedance_kf_"):
                kf = float(r["controller"].removeprefix("impedance_kf_"))
                m, c = marker[r["sim"]]
                ax.plot(r["k_env"], max(kf, zero), m, color=c, ms=7, mec="k" if not r["agree"] else c,
                        mew=1.8 if not r["agree"] else 0.5)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_ylim(zero / 1.5, 10.0)
        ax.set_title(f"zeta_env = {zeta:g}, {rate:g} Hz", fontsize=10)
        ax.grid(alpha=0.3, which="both")
    for ax in axes[:, 0]:
        ax.set_ylabel(f"force gain k_f (k_f = 0 drawn at {zero})")
    for ax in axes[-1]:
        ax.set_xlabel("wall stiffness K_env [N/m]")
    axes[0][0].legend(fontsize=8, loc="lower left")
    fig.suptitle("Impedance with force feedback: simulated verdicts (green o stable, orange square sustained, "
                 "red X unstable; black edge: disagrees) over the predicted unstable region (red)", fontsize=11)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _plot_ripple(ripples: dict[float, dict[str, Ripple]], path: Any) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(len(ripples), 2, figsize=(12, 4.2 * len(ripples)), constrained_layout=True,
                           squeeze=False)
    for row, (k_env, by_setting) in zip(ax, ripples.items(), strict=True):
        for label, r in by_setting.items():
            line, = row[0].loglog(r.freqs, r.actuator / r.air_spring, "o-", ms=3, label=label)
            row[1].loglog(r.freqs, r.contact, "o-", ms=3, color=line.get_color(), label=label)
        row[0].axhline(1.0, color="k", ls=":", lw=1)
        row[0].set_ylabel("actuator force p-p / (2 K a)")
        row[1].set_ylabel("contact force p-p [N]")
        for a in row:
            a.set_title(f"K_env = {k_env:.0e} N/m", fontsize=10)
            a.set_xlabel("wall motion frequency [Hz]")
            a.grid(alpha=0.3, which="both")
    ax[0][0].legend(fontsize=8)
    amp = next(iter(next(iter(ripples.values())).values())).amplitude
    fig.suptitle(f"Wall moving a sin(2π f t), a = {amp * 1e6:g} µm, zeta_env = 0.1, 1 kHz: linear sampled-data "
                 "prediction", fontsize=11)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _likely_cause(c: dict[str, Any]) -> str:
    """What the linear model leaves out that most likely explains a
    disagreement, read from the simulated runs of the cell."""
    if not c["predicted_stable"]:
        return ("linearly unstable, bounded in the simulation (valve saturation, the port kink) or growing too "
                "slowly to show in the run")
    if c.get("stiffness") in ("min", "max"):
        return "the one-sided flow of the valve held open at a reservoir (the model pins that chamber)"
    if c.get("bounces", 0.0) >= 1.0:
        return "the impact and the losses of contact after it (the model starts in contact)"
    if c["spectral_radius"] > 0.99:
        return "a lightly damped mode (spectral radius above 0.99) kept ringing by sensor noise"
    if c.get("amplitude", 0.0) < max(0.1 * c.get("f_c", 50.0), 1.0):
        return "a residual ripple just over the verdict's threshold (noise and quantisation, not a linear mode)"
    return "a nonlinear limit cycle (saturation, contact latch)"


def agreement_scores(pairs: Sequence[tuple[bool, bool]]) -> dict[str, Any]:
    """How well predicted verdicts match simulated ones, against the base
    rate: ``pairs`` of (predicted stable, simulated stable). Returns the
    confusion matrix (``pred_stable_sim_stable``, ``pred_stable_sim_not``,
    ``pred_not_sim_stable``, ``pred_not_sim_not``), the ``accuracy``, the
    ``base_rate`` (the accuracy of always predicting the more common
    simulated verdict, and ``base_verdict`` which that is), the
    ``balanced_accuracy`` (the mean of the hit rates on simulated-stable and
    simulated-not cells; nan when one class is empty) and Cohen's ``kappa``
    (agreement beyond chance: 0 is no better than guessing with the same
    rates, 1 perfect; nan when chance agreement is 1)."""
    n = len(pairs)
    tt = sum(p and q for p, q in pairs)
    tf = sum(p and not q for p, q in pairs)
    ft = sum(q and not p for p, q in pairs)
    ff = n - tt - tf - ft
    nan = float("nan")
    out: dict[str, Any] = {"cells": n, "pred_stable_sim_stable": tt, "pred_stable_sim_not": tf,
                           "pred_not_sim_stable": ft, "pred_not_sim_not": ff}
    if not n:
        return out | {"accuracy": nan, "base_rate": nan, "base_verdict": "-", "balanced_accuracy": nan, "kappa": nan}
    sim_stable = tt + ft
    acc = (tt + ff) / n
    base = max(sim_stable, n - sim_stable) / n
    bal = (0.5 * (tt / sim_stable + ff / (n - sim_stable)) if 0 < sim_stable < n else nan)
    chance = ((tt + tf) * sim_stable + (ft + ff) * (n - sim_stable)) / (n * n)
    kappa = (acc - chance) / (1.0 - chance) if chance < 1.0 else nan
    return out | {"accuracy": acc, "base_rate": base,
                  "base_verdict": "stable" if sim_stable * 2 >= n else "not stable",
                  "balanced_accuracy": bal, "kappa": kappa}


def sweep_key(value: float, k_env: float, zeta_env: float) -> str:
    """The key of a sweep cell in ``sweep_predictions``: value, K_env and ζ_env."""
    return f"{value:g}|{k_env:g}|{zeta_env:g}"


def study_predictions(study: dict[str, Any]) -> dict[str, Any]:
    """The analysis of a :func:`pneuctl.studies.contact.run_study` result: the
    predicted verdict of every simulated cell of the ablation and the
    sweeps (stable iff the linearised loop's spectral radius < 1; a
    simulated cell counts as stable by :func:`pneuctl.studies.bench.cell_verdict`: more than half its seeds), the
    agreement, the disagreeing cells, the impedance law's predicted k_f
    boundary and the wall mode's predicted damping with the velocity damping
    released and kept."""

    cells: list[dict[str, Any]] = []
    for r in study["ablation_rows"]:
        stable, rho = predict_stable(r["contender"], r["cs"], r["k_env"])
        if stable is None:
            continue
        runs = r["runs"]
        cells.append({"part": "ablation", "contender": r["contender"].name, "k_env": r["k_env"],
                      "zeta_env": r["cs"].zeta_env, "spectral_radius": rho, "predicted_stable": stable,
                      "simulated": r["summary"]["verdict"], "fraction_stable": r["summary"]["fraction_stable"],
                      "bounces": float(np.median([m["bounces_fine"] for m in runs])),
                      "amplitude": r["summary"]["osc_amplitude_median"],
                      "actuator_amplitude": float(np.nanmedian([m["actuator_amplitude"] for m in runs])),
                      "stiffness": str(r["contender"].stiffness), "f_c": r["cs"].f_c})
    sweep_pred: dict[str, dict[str, dict[str, bool]]] = {}
    contenders = {c.name: c for c in (CONTROLLERS["proposed"], STRONGEST_BASELINE)}
    for var, rows in study["sweeps"].items():
        for r in rows:
            who = contenders.get(r["controller"])
            if who is None:
                continue
            cs = sweep_setup(var, r[var], r.get("zeta_env", 0.1))
            stable, rho = predict_stable(who, cs, r["k_env"])
            if stable is None:
                continue
            sweep_pred.setdefault(var, {}).setdefault(who.name, {})[sweep_key(r[var], r["k_env"], cs.zeta_env)] = stable
            cells.append({"part": f"sweep {var}", "contender": who.name, var: r[var], "k_env": r["k_env"],
                          "zeta_env": cs.zeta_env, "spectral_radius": rho, "predicted_stable": stable,
                          "simulated": r["verdict"], "fraction_stable": r["fraction_stable"],
                          "amplitude": r["osc_amplitude_median"], "f_c": cs.f_c, "stiffness": str(who.stiffness)})
    for cell in cells:
        cell["agrees"] = cell["predicted_stable"] == (cell["simulated"] == "stable")
        if not cell["agrees"]:
            cell["cause"] = _likely_cause(cell)
    agreeing = sum(cell["agrees"] for cell in cells)
    # the predicted boundaries on 41 walls (9 on a quick run: the k_f boundary's bisection is most of its cost)
    ks = np.logspace(3, 7, 9 if study.get("quick") else 41)
    cs0 = ContactSetup()
    kf = stability_boundary_k_f(config_for(STRONGEST_BASELINE, cs0), ks, cs0.zeta_env)
    lag = {"k_env": ks.tolist(), "damping_released": [], "damping_kept": []}
    for kind in ("released", "kept"):
        cfg = config_for(Contender("exogenous", "3-way x2", 6000.0, kind), cs0)
        lag[f"damping_{kind}"] = [float(predict(cfg, k, cs0.zeta_env).mode_damping) for k in ks]
    by_part: dict[str, list[int]] = {}
    for cell in cells:
        by_part.setdefault(cell["part"], [0, 0])
        by_part[cell["part"]][0] += cell["agrees"]
        by_part[cell["part"]][1] += 1
    pairs = [(c["predicted_stable"], c["simulated"] == "stable") for c in cells]
    parts = dict.fromkeys(c["part"] for c in cells)
    scores = {"all": agreement_scores(pairs),
              "without the min/max modes": agreement_scores(
                  [(c["predicted_stable"], c["simulated"] == "stable") for c in cells
                   if c["stiffness"] not in ("min", "max")]),
              **{part: agreement_scores([(c["predicted_stable"], c["simulated"] == "stable") for c in cells
                                         if c["part"] == part]) for part in parts}}
    return {"cells": len(cells), "agreeing": agreeing, "agreement": agreeing / len(cells) if cells else float("nan"),
            "agreement_by_part": {k: v[0] / v[1] for k, v in by_part.items()}, "scores": scores,
            "min_max_misses": sum(not c["agrees"] for c in cells if c["stiffness"] in ("min", "max")),
            "disagreements": [cell for cell in cells if not cell["agrees"]], "predictions": cells,
            "sweep_predictions": sweep_pred,
            "k_f_boundary": {"k_env": ks.tolist(), "k_f_max": [float(v) for v in np.asarray(kf)]},
            "velocity_lag": lag,
            "mapping": "predicted stable iff the spectral radius of the linearised sampled-data loop is < 1; a "
                       "simulated cell is stable when more than half its seeds are (pneuctl.contact.cell_verdict, the "
                       "rule of the whole study)"}


def report_lines(a: dict[str, Any]) -> list[str]:
    """The analysis section of contact.md."""
    sc = a["scores"]
    al = sc["all"]
    out = [f"The linearised sampled-data model of each loop (module `pneuctl.studies.contact.analysis`: the plant "
           f"in contact at its operating point, the valve lag, the sampled controller with its delay, velocity filter "
           f"and outer law) predicts {a['agreeing']} of {a['cells']} simulated cells ({a['agreement'] * 100:.0f} %), "
           f"against a base rate of {al['base_rate'] * 100:.0f} % (always predicting \"{al['base_verdict']}\"): "
           f"balanced accuracy {_pct(al['balanced_accuracy'])}, Cohen's kappa {_num(al['kappa'])}. Rule: "
           + a["mapping"] + ".", "",
           "| cells | n | predicted stable, simulated stable | predicted stable, simulated not | predicted not, "
           "simulated stable | predicted not, simulated not | accuracy | base rate | balanced accuracy | kappa |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    out += [f"| {part} | {v['cells']} | {v['pred_stable_sim_stable']} | {v['pred_stable_sim_not']} | "
            f"{v['pred_not_sim_stable']} | {v['pred_not_sim_not']} | {_pct(v['accuracy'])} | {_pct(v['base_rate'])} | "
            f"{_pct(v['balanced_accuracy'])} | {_num(v['kappa'])} |" for part, v in sc.items()]
    out += ["", "Where the base rate equals the accuracy the model adds nothing over guessing the common verdict. The "
            "minimum- and maximum-stiffness modes are modelled with the chamber whose valve is held open at a "
            "reservoir pinned at that reservoir's pressure; the one-sided flow of that valve is not modelled, and "
            f"{a['min_max_misses']} of the misses are in those modes.", "",
           "Where they disagree, the linear model cannot see: impacts and loss of contact after them (a cell "
           "predicted stable that bounces), the valves' saturation and port kink that bound a linearly unstable "
           "loop into a limit cycle, sensor noise exciting a lightly damped but stable mode, the contact latch "
           "switching the damping back on. Disagreeing cells:", ""]
    dis = a["disagreements"]
    causes: dict[str, int] = {}
    for c in dis:
        causes[c["cause"]] = causes.get(c["cause"], 0) + 1
    out += [f"- {n} cells: {cause}" for cause, n in sorted(causes.items(), key=lambda kv: -kv[1])]
    out += ["", "The disagreeing cells:", ""]
    skip = ("part", "contender", "k_env", "zeta_env", "spectral_radius", "predicted_stable", "simulated",
            "fraction_stable", "agrees", "cause", "bounces", "amplitude", "actuator_amplitude", "stiffness", "f_c")
    out += [f"- {c['part']}, {c['contender']}, K_env {c['k_env']:.3g}"
            + "".join(f", {k} {v:g}" for k, v in c.items() if k not in skip)
            + f", ζ {c['zeta_env']:g}: predicted {'stable' if c['predicted_stable'] else 'unstable'} (spectral "
              f"radius {c['spectral_radius']:.3f}), simulated {c['simulated']} ({c['fraction_stable'] * 100:.0f} % "
              f"of seeds stable): {c['cause']}" for c in dis[:60]]
    if len(dis) > 60:
        out.append(f"- ... and {len(dis) - 60} more (contact.json, analysis.disagreements)")
    kf = a["k_f_boundary"]
    out += ["", "Predicted largest stable force-feedback gain k_f of the impedance law (x_0 for the known K_env, "
            "damping released), against K_env: " + ", ".join(f"{k:.0e}: {g:.2g}" for k, g in list(
                zip(kf["k_env"], kf["k_f_max"], strict=True))[::5]) + "."]
    lag = a["velocity_lag"]
    neg = [k for k, d in zip(lag["k_env"], lag["damping_kept"], strict=True) if d < 0]
    out.append("Predicted wall-mode damping with the velocity damping kept turns negative "
               + (f"from K_env = {min(neg):.2g} N/m" if neg else "nowhere on 1e3-1e7 N/m")
               + "; released, it stays " + ("positive" if min(lag["damping_released"]) > 0 else "negative somewhere")
               + " (the delayed, filtered velocity estimate's phase lag passes 90 degrees near the wall mode).")
    return out


def _pct(v: float) -> str:
    return "-" if not np.isfinite(v) else f"{v * 100:.0f} %"


def _num(v: float) -> str:
    return "-" if not np.isfinite(v) else f"{v:.2f}"


def main(argv: Sequence[str] | None = None) -> int:
    import argparse
    import json
    from pathlib import Path

    ap = argparse.ArgumentParser(prog="python -m pneuctl.studies.contact.analysis",
                                 description="Validate the linear contact model against the simulator.")
    ap.add_argument("--out", default="pneuctl-results", help="output folder")
    ap.add_argument("--rows", help="reuse the cells of a previous contact_analysis.json instead of simulating")
    ap.add_argument("--no-plots", action="store_true")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    rows = json.loads(Path(args.rows).read_text())["cells"] if args.rows else None
    write_validation(args.out, rows, plots=not args.no_plots, quiet=args.quiet)
    return 0
