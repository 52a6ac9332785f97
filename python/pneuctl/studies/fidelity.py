"""The fidelity study: the paper's Fig. 4 task and the contact task run on
the full plant (ISO 6358 valve, chamber energy equation with wall heat
transfer, Stribeck seal friction, 0.3 m connecting tubes with delay and
resistance: :meth:`pneuctl.Fidelity.full_plant`) with the paper's
controller, beside the ideal plant the controller was designed on.

Four variants of each run:

- ``ideal``: the paper's plant (isothermal chambers, Eq. (4) valves,
  viscous friction), the paper's controller: the reference;
- ``full``: the full plant, the same controller (it still inverts
  Eq. (4) and computes K with Eq. (18), n = 1): what the model's
  simplifications cost it;
- ``full, ISO valve model``: the full plant, the controller inverting the
  plant's ISO 6358 valve (``SlidingModeController(..., iso6358=...)``):
  how much of the cost is the valve law;
- ``full, adiabatic model``: the full plant, the controller's model with
  polytropic n = k (the chambers' fast response is near adiabatic):
  how much is the isothermal assumption of Eq. (3).

A last ablation switches the full plant's options on one at a time (and the
energy equation with the tubes together) for the proposed law on one wall:
which option changes the contact verdict.

Reported: position, force and stiffness tracking on Fig. 4 (stiffness both
as Eq. (18) of the measured state, which the controller tracks, and as the
true plant's -dF/dx at fixed masses and entropies), the chamber
temperatures, and on the contact task the verdicts (stable, sustained
oscillation, unstable), steady force and ringing of the contact study's
metrics (:func:`pneuctl.studies.bench.contact_metrics`), one run per cell.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._core import ActuatorParams, Fidelity, FourWayForceController, SlidingModeController
from ..sim import SimResult, simulate
from .bench import CONTROLLERS, STRONGEST_BASELINE, ContactSetup, Contender, build, contact_metrics, run_contact
from .harness import Progress, write_results
from .scenarios import SCENARIOS, SKIP, initial_state

__all__ = ["VARIANTS", "Variant", "contact_task", "fig4_task", "findings", "run_study", "write_study"]


@dataclass(frozen=True)
class Variant:
    """A plant and the controller's valve model and polytropic n."""

    name: str
    full_plant: bool
    iso_controller: bool
    #: the controller's model's polytropic n (None: the scenario's, 1)
    model_n: float | None = None

    def model(self, base: dict[str, float] | None = None) -> ActuatorParams:
        """The controller's model parameters."""
        kw = dict(base or {})
        if self.model_n is not None:
            kw["polytropic_n"] = self.model_n
        return ActuatorParams(**kw)

    def fidelity(self, p: ActuatorParams) -> Fidelity | None:
        """The plant's options (None: the paper's plant)."""
        return Fidelity.full_plant(p) if self.full_plant else None

    def iso6358(self, p: ActuatorParams) -> tuple[float, float, float] | None:
        """The controller's valve model: the full plant's ISO 6358 characteristics, or None (Eq. (4))."""
        if not self.iso_controller:
            return None
        iso = Fidelity.full_plant(p).options()["iso6358"]
        return None if iso is None else (float(iso[0]), float(iso[1]), float(iso[2]))


VARIANTS = (
    Variant("ideal", False, False),
    Variant("full", True, False),
    Variant("full, ISO valve model", True, True),
    Variant("full, adiabatic model", True, False, model_n=1.4),
)
#: Contenders of the contact task: the proposed law, the classic impedance
#: law with force feedback, and the strongest baseline of the contact study.
CONTENDERS: dict[str, Contender] = {
    "proposed": CONTROLLERS["proposed"],
    "impedance_force_feedback": CONTROLLERS["impedance_force_feedback"],
    "strongest_baseline": STRONGEST_BASELINE,
}
#: Wall stiffnesses of the contact task, N/m.
K_ENVS = (1e4, 3e5, 3e6, 1e7)
QUICK_K_ENVS = (3e5,)


def _with_valve_model(ctrl: Any, iso: tuple[float, float, float] | None) -> Any:
    """The same controller inverting the valve model ``iso``."""
    if iso is None:
        return ctrl
    if isinstance(ctrl, SlidingModeController):
        return SlidingModeController(ctrl.params, k=ctrl.k, phi=ctrl.phi, mode=ctrl.mode, iso6358=iso)
    if isinstance(ctrl, FourWayForceController):
        k, phi = ctrl.gains
        # contact.build makes its 4-way controllers on the default parameters
        return FourWayForceController(ActuatorParams(), k, phi, iso6358=iso)
    return ctrl


def fig4_task(v: Variant, duration: float | None = None) -> tuple[SimResult, dict[str, float]]:
    """Fig. 4 (x_d and K_d sines at 0.5 Hz, from the scenario's consistent
    start) on variant ``v``: the run and its metrics after SKIP s."""
    sc = SCENARIOS["fig4"]
    plant, model = sc.params()[0], v.model(sc.model)
    ctrl = SlidingModeController(model, mode=sc.mode, iso6358=v.iso6358(plant))
    r = simulate(plant, ctrl, duration=duration or sc.duration, x_ref=sc.x_ref, k_ref=sc.k_ref,
                 dt_control=sc.dt_control, substeps=sc.substeps, state=initial_state(sc), fidelity=v.fidelity(plant))
    skip = min(SKIP, 0.5 * float(r.t[-1]))
    m = r.metrics(skip)
    if r.k_true is None:
        # the paper's plant: Eq. (18) is its true stiffness
        m["rms_k_true"], m["rms_k_true_rel"] = m["rms_k"], m["rms_k_rel"]
    sel = r.t >= skip
    temps = np.concatenate([r.t_a[sel], r.t_b[sel]]) if r.t_a is not None and r.t_b is not None else None
    m["t_min"] = float(np.min(temps)) if temps is not None else float(plant.temperature)
    m["t_max"] = float(np.max(temps)) if temps is not None else float(plant.temperature)
    k_true = r.k_true if r.k_true is not None else r.k
    m["k_true_over_k18"] = float(np.mean(k_true[sel] / r.k[sel]))
    return r, m


def contact_task(v: Variant, contender: Contender, k_env: float, cs: ContactSetup | None = None,
                 fidelity: Fidelity | None = None) -> dict[str, Any]:
    """One approach-and-hold run of the contact study on variant ``v`` (or
    on the plant options ``fidelity``, with v's controller): its contact metrics."""
    cs = cs or ContactSetup()
    p = ActuatorParams()
    kw = build(contender, cs, v.model(), k_env)
    ctrl = _with_valve_model(kw["controller"], v.iso6358(p))
    r = run_contact(contender, k_env, cs, controller=ctrl, force_law=kw["force_law"],
                    fidelity=fidelity if fidelity is not None else v.fidelity(p))
    m = contact_metrics(r.t, r.f_env, cs.f_c, r.v, r.f)
    return {k: m[k] for k in ("verdict", "steady_force", "osc_amplitude", "actuator_amplitude", "settling_time",
                              "peak_force", "t_contact", "bounces")}


def run_study(quick: bool = False, quiet: bool = True,
              progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Every variant on Fig. 4 and on the contact grid (``quick``: one wall,
    two contenders, Fig. 4 for 3 s). Returns the study as plain data (and
    the Fig. 4 runs under ``"_runs"`` for the plot)."""
    say = progress or Progress(quiet).say
    fig4: dict[str, dict[str, float]] = {}
    runs: dict[str, SimResult] = {}
    for v in VARIANTS:
        t0 = time.perf_counter()
        r, m = fig4_task(v, duration=3.0 if quick else None)
        m["wall_time"] = time.perf_counter() - t0
        fig4[v.name], runs[v.name] = m, r
        say(f"fidelity: fig4 on {v.name}: RMS x {m['rms_x'] * 1e3:.3f} mm, RMS F {m['rms_f']:.2f} N, "
            f"RMS K {m['rms_k_rel'] * 100:.2f} % (true {m['rms_k_true_rel'] * 100:.2f} %), {m['wall_time']:.2f} s")
    k_envs: Sequence[float] = QUICK_K_ENVS if quick else K_ENVS
    names = ("proposed", "impedance_force_feedback") if quick else tuple(CONTENDERS)
    contact: list[dict[str, Any]] = []
    for name in names:
        for k_env in k_envs:
            row: dict[str, Any] = {"contender": name, "k_env": k_env}
            for v in VARIANTS:
                row[v.name] = contact_task(v, CONTENDERS[name], k_env)
            contact.append(row)
            say(f"fidelity: contact {name} on {k_env:.0e} N/m: "
                + ", ".join(f"{v.name} {row[v.name]['verdict']}" for v in VARIANTS))
    full = Fidelity.full_plant(ActuatorParams())
    causes = [] if quick else cause_ablation(say)
    return {"quick": quick, "full_plant": full.options(), "fig4": fig4, "contact": contact, "causes": causes,
            "_runs": runs}


#: The wall of the cause ablation, N/m.
CAUSE_WALL = 3e5


def cause_ablation(say: Callable[[str], None]) -> list[dict[str, Any]]:
    """The proposed law on the CAUSE_WALL wall, the paper's controller, on
    the full plant's options one at a time, the energy equation with the
    tubes, and all of them: which option moves the verdict."""
    full = Fidelity.full_plant(ActuatorParams()).options()
    parts: dict[str, dict[str, Any]] = {
        "ISO 6358 valve": {"iso6358": full["iso6358"]},
        "energy equation": {"heat_transfer": full["heat_transfer"]},
        "Stribeck friction": {"friction": "stribeck"},
        "tubes": {"tube_length": full["tube_length"], "tube_diameter": full["tube_diameter"]},
        "energy equation + tubes": {"heat_transfer": full["heat_transfer"], "tube_length": full["tube_length"],
                                    "tube_diameter": full["tube_diameter"]},
        "all (the full plant)": {},
    }
    out = []
    for name, kw in parts.items():
        f = Fidelity(**kw) if kw else Fidelity.full_plant(ActuatorParams())
        m = contact_task(VARIANTS[1], CONTENDERS["proposed"], CAUSE_WALL, fidelity=f)
        out.append({"options": name} | m)
        say(f"fidelity: cause ablation, {name}: {m['verdict']}, actuator ±{m['actuator_amplitude']:.2f} N")
    return out


def findings(study: dict[str, Any]) -> list[str]:
    """What changes from the ideal plant to the full plant, in plain words, computed from the runs."""
    f = study["fig4"]
    ideal, full, iso, adia = f["ideal"], f["full"], f["full, ISO valve model"], f["full, adiabatic model"]
    opts = study["full_plant"]
    p = ActuatorParams()
    # The outer PD loop models B v only: Coulomb friction F_c is an unmodelled force, x error F_c/(M λ²).
    x_fric = opts["friction_coulomb"] / (p.mass * 20.0**2)
    out = [
        f"Fig. 4 on the full plant with the paper's controller: RMS position error {ideal['rms_x'] * 1e3:.3f} → "
        f"{full['rms_x'] * 1e3:.3f} mm, RMS force error {ideal['rms_f']:.2f} → {full['rms_f']:.2f} N, "
        f"RMS stiffness error (Eq. (18), what the controller tracks) {ideal['rms_k_rel'] * 100:.2f} → "
        f"{full['rms_k_rel'] * 100:.2f} % of the demand. The position error is the seals' Coulomb friction, which "
        f"the outer loop does not model: F_c/(M λ²) = {x_fric * 1e3:.2f} mm for F_c = "
        f"{opts['friction_coulomb']:g} N, λ = 20 1/s.",
        f"The true plant's stiffness -dF/dx is {full['k_true_over_k18']:.2f} × Eq. (18) on average (adiabatic "
        f"at fixed entropy, n = k, with the tubes' dead volume), so against the demand its RMS error is "
        f"{full['rms_k_true_rel'] * 100:.1f} %: the paper's controller tracks the isothermal K it computes, "
        f"not the plant's instantaneous one. Chamber air ranges over {full['t_min']:.1f}-{full['t_max']:.1f} K.",
        f"Inverting the plant's ISO 6358 valve instead of Eq. (4) gives RMS errors of {iso['rms_x'] * 1e3:.3f} mm, "
        f"{iso['rms_f']:.2f} N and {iso['rms_k_rel'] * 100:.2f} %; a controller model with n = k (adiabatic) "
        f"{adia['rms_x'] * 1e3:.3f} mm, {adia['rms_f']:.2f} N, and its K (18) with n = k tracks the true "
        f"stiffness to {adia['rms_k_true_rel'] * 100:.1f} % RMS.",
    ]
    changed = [(r["contender"], r["k_env"], r["ideal"]["verdict"], r["full"]["verdict"]) for r in study["contact"]
               if r["ideal"]["verdict"] != r["full"]["verdict"]]
    n = len(study["contact"])
    if changed:
        out.append(f"Contact verdicts: {n - len(changed)} of {n} cells keep their verdict on the full plant; "
                   + "; ".join(f"{c} on {k:.0e} N/m: {a} → {b}" for c, k, a, b in changed) + ".")
    else:
        out.append(f"Contact verdicts: all {n} cells keep their verdict on the full plant.")
    for v in VARIANTS[2:]:
        same = sum(r[v.name]["verdict"] == r["ideal"]["verdict"] for r in study["contact"])
        out.append(f"With the controller variant \"{v.name}\": {same} of {n} cells have the ideal plant's verdict.")
    if study.get("causes"):
        by = {c["options"]: c for c in study["causes"]}
        alone = [k for k in by if k not in ("energy equation + tubes", "all (the full plant)")]
        out.append(
            f"Cause (proposed law, {CAUSE_WALL:.0e} N/m): each option alone gives "
            + ", ".join(f"{k}: {by[k]['verdict']} (actuator ±{by[k]['actuator_amplitude']:.1f} N)" for k in alone)
            + f"; the energy equation with the tubes: {by['energy equation + tubes']['verdict']} (actuator "
            f"±{by['energy equation + tubes']['actuator_amplitude']:.1f} N). The near-adiabatic chambers answer a "
            "flow k times faster than the isothermal model of Eq. (3) predicts (b11, b12 of (26)-(27) times n), and "
            "the tubes add their delay L/c to the force loop: together they take its margin.")
    out += _proposed_on_full(study["contact"])
    return out


def _proposed_on_full(contact: Sequence[dict[str, Any]]) -> list[str]:
    """The proposed law's contact force on the full plant, from the contact
    table: the mean's distance from F_c and the oscillation about it, with
    the walls where it is not stable named."""
    prop = [r for r in contact if r["contender"] == "proposed"]
    if not prop:
        return []
    f_c = ContactSetup().f_c
    worst = max(abs(r["full"]["steady_force"] - f_c) for r in prop)
    amps = [r["full"]["osc_amplitude"] for r in prop]
    bad = [r for r in prop if r["full"]["verdict"] != "stable"]
    walls = "the wall" if len(prop) == 1 else f"all {len(prop)} walls"
    if not bad:
        return [f"The proposed law holds the contact force within {worst:.2f} N of F_c = {f_c:g} N on the full plant "
                f"on {walls}, stable, oscillating by at most ±{max(amps):.2f} N (last 0.5 s)."]
    return [f"On the full plant the proposed law's mean contact force (last 0.5 s) is within {worst:.2f} N of F_c = "
            f"{f_c:g} N on {walls}, but the force is not held: it is not stable on {len(bad)} of {len(prop)} walls ("
            + ", ".join(f"{r['k_env']:.0e} N/m: {r['full']['verdict']}, ±{r['full']['osc_amplitude']:.2f} N"
                        for r in bad) + ")."]


def report(study: dict[str, Any]) -> str:
    """fidelity.md: the findings and the tables."""
    full = study["full_plant"]
    lines = [
        "# Fidelity: the paper's tasks on the full plant",
        "",
        "The full plant (`Fidelity.full_plant`; each value an assumption for the paper's bench, see the Model "
        "page, section \"Fidelity options\"): ISO 6358 valve with the orifice's sonic conductance "
        f"C = {full['iso6358'][0]:.3e} m^3/(s Pa), b = {full['iso6358'][1]:g}, m = {full['iso6358'][2]:g}; "
        f"energy equation, h = {full['heat_transfer']:g} W/(m^2 K); Stribeck friction F_s = "
        f"{full['friction_static']:g} N, F_c = {full['friction_coulomb']:g} N, v_s = "
        f"{full['stribeck_velocity']:g} m/s, B = {full['friction_viscous']:g} N s/m; tubes "
        f"{full['tube_length']:g} m x {full['tube_diameter'] * 1e3:g} mm with delay and resistance. The controller is "
        "the paper's (default gains; it models the plant as isothermal with Eq. (4) valves) unless it is given the "
        "ISO valve model. robustness.md runs another plant: the paper's model with its parameters drawn at random, "
        "so its contact verdicts are the ideal plant's, not this one's.",
        "",
        *[f"- {s}" for s in findings(study)],
        "",
        f"## Fig. 4 (metrics after {SKIP:g} s)" if not study["quick"] else "## Fig. 4 (3 s, metrics after 1 s)",
        "",
        "| plant, controller | RMS x [mm] | RMS F [N] | RMS K (18) [%] | RMS K true [%] | K true / K (18) "
        "| T range [K] | saturated [s] | wall time [s] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, m in study["fig4"].items():
        lines.append(f"| {name} | {m['rms_x'] * 1e3:.3f} | {m['rms_f']:.2f} | {m['rms_k_rel'] * 100:.2f} | "
                     f"{m['rms_k_true_rel'] * 100:.2f} | {m['k_true_over_k18']:.3f} | "
                     f"{m['t_min']:.1f}-{m['t_max']:.1f} | {m['time_saturated']:.3f} | {m['wall_time']:.2f} |")
    lines += ["", "## Contact task (one run per cell: the contact study's bench, seed 1)", "",
              "| contender | K_env [N/m] | " + " | ".join(v.name for v in VARIANTS) + " |",
              "|---|---|" + "---|" * len(VARIANTS)]
    for r in study["contact"]:
        cells = [f"{r[v.name]['verdict']}, {r[v.name]['steady_force']:.1f} N ± {r[v.name]['osc_amplitude']:.2f}"
                 for v in VARIANTS]
        lines.append(f"| {r['contender']} | {r['k_env']:.0e} | " + " | ".join(cells) + " |")
    lines += ["", "Cells: verdict, steady wall force over the last 0.5 s ± half its peak-to-peak there. The verdict "
              "also judges the actuator force (Eq. (1)): friction can hold the piston while the actuator force rings.",
              ""]
    if study.get("causes"):
        lines += [f"## Which option changes the verdict (proposed law, {CAUSE_WALL:.0e} N/m, paper's controller)", "",
                  "| plant options | verdict | actuator force ± [N] | wall force ± [N] |", "|---|---|---|---|"]
        lines += [f"| {c['options']} | {c['verdict']} | {c['actuator_amplitude']:.2f} | {c['osc_amplitude']:.2f} |"
                  for c in study["causes"]]
        lines.append("")
    return "\n".join(lines)


def plot_study(study: dict[str, Any], path: Path) -> None:
    """Fig. 4 on the ideal and the full plant: position, force, stiffness (Eq. (18) and true), temperatures."""
    from ..plotting import pyplot

    plt = pyplot()
    runs: dict[str, SimResult] = study["_runs"]
    fig, ax = plt.subplots(4, 1, figsize=(8, 10), sharex=True)
    ideal, full = runs["ideal"], runs["full"]
    ax[0].plot(ideal.t, ideal.x_d * 1e3, "k--", lw=1, label="x_d")
    ax[1].plot(ideal.t, ideal.f_d, "k--", lw=1, label="F_d (ideal)")
    ax[1].plot(full.t, full.f_d, "--", color="C3", lw=1, alpha=0.7, label="F_d (full: friction makes it)")
    ax[2].plot(ideal.t, ideal.k_d / 1e3, "k--", lw=1, label="K_d")
    for name, r, c in (("ideal", ideal, "C0"), ("full", full, "C3")):
        ax[0].plot(r.t, r.x * 1e3, c, lw=1, label=name)
        ax[1].plot(r.t, r.f, c, lw=1, label=name)
        ax[2].plot(r.t, r.k / 1e3, c, lw=1, label=f"{name}: K (18)")
    if full.k_true is not None:
        ax[2].plot(full.t, full.k_true / 1e3, "C1", lw=1, label="full: true -dF/dx")
    if full.t_a is not None and full.t_b is not None:
        ax[3].plot(full.t, full.t_a, "C3", lw=1, label="full: T_a")
        ax[3].plot(full.t, full.t_b, "C2", lw=1, label="full: T_b")
    for a, unit in zip(ax, ("x [mm]", "F [N]", "K [kN/m]", "T [K]"), strict=True):
        a.set_ylabel(unit)
        a.legend(fontsize=7, loc="upper right")
        a.grid(alpha=0.3)
    ax[-1].set_xlabel("t [s]")
    fig.suptitle("Fig. 4 on the ideal plant and on the full plant (paper's controller)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def to_json(study: dict[str, Any]) -> dict[str, Any]:
    """The study without the runs, for fidelity.json."""
    return {k: v for k, v in study.items() if not k.startswith("_")} | {"findings": findings(study)}


def write_study(out: str | Path = "pneuctl-results", quick: bool = False, quiet: bool = True, plots: bool = True,
                progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run the study and write fidelity.md, fidelity.json (strict JSON) and fidelity.png into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    study = run_study(quick=quick, quiet=quiet, progress=progress)
    write_results(out, "fidelity", report(study), to_json(study))
    if plots:
        plot_study(study, out / "fidelity.png")
    return study
