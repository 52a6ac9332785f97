"""The contact study against MuJoCo's contact solver: the piston's rod (a
slide joint carrying the Table 1 mass, joint damping B) pressing on a
MuJoCo geom whose contact is given stiffness K_env and damping B_env
directly (``solref="-K_env -B_env"``), the proposed controller and the
contact study's strongest baseline, every wall of the contact study's
grid, every seed; and, side by side, the contact study's own runs of the
same cells on pneuctl's wall (:func:`pneuctl.studies.contact.experiments.run_cells`).

Two couplings of the chambers to MuJoCo's body (``backend``):

- ``"plugin"`` (the default where it loads): the native actuator plugin
  (``pneuctl.mujoco``), MuJoCo integrating chambers and body together. Both
  contenders drive it in ``valves`` mode with the contact study's own
  controllers in Python per control period (the same
  :class:`~pneuctl.Sensors`, the same one-sample command delay, the same
  laws from :func:`pneuctl.studies.bench.build`): only the contact differs
  from the contact study's bench. The proposed law also runs with its
  sliding-mode loop inside the plugin (``force_stiffness`` mode: F_d from the
  contact law in Python, the loop on the chambers' exact pressures, no
  command delay).
- ``"cosim"``: pneuctl's :class:`~pneuctl.Chambers` stepped in Python at
  every MuJoCo step with the rod's (x, v), their piston force (Eq. (1))
  applied through a plain motor (:class:`CosimCylinder`); the controllers
  as above. The fallback where the plugin is not built.

The report's method: :data:`METHOD`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._core import ActuatorParams, Sensors, SlidingModeController, force
from ..errors import InputError
from ..mujoco_cosim import CosimCylinder, cosim_steps, mujoco_module, plugin_available, plugin_module
from ..sweep import integer_argument
from .bench import (
    CONTROLLERS,
    K_GRID,
    SEEDS_MAX,
    STRONGEST_BASELINE,
    ContactSetup,
    Contender,
    build,
    contact_metrics,
    fractions_differ,
    summarize,
)
from .harness import Progress, machine, method_section, report_written, table, write_results

__all__ = [
    "CONTENDERS",
    "DEFAULT_SOLIMP",
    "HARD_SOLIMP",
    "QUICK_GRID",
    "MjCell",
    "findings",
    "impedance_steady_force",
    "rod_model",
    "run_mujoco",
    "run_study",
    "static_stiffness",
    "write_study",
]

#: The two contenders: the proposed law and the contact study's strongest baseline (its name in contact.json).
CONTENDERS: dict[str, Contender] = {"proposed": CONTROLLERS["proposed"], "baseline": STRONGEST_BASELINE}

#: MuJoCo's default solimp (d_min, d_max, width m, midpoint, power).
DEFAULT_SOLIMP = (0.9, 0.95, 0.001, 0.5, 2.0)

#: solimp near its hard limit: the impedance d at 0.9999 from the first micrometre.
HARD_SOLIMP = (0.9999, 0.9999, 1e-6, 0.5, 2.0)

#: The walls of ``--quick``: a soft and a stiff one.
QUICK_GRID = (1e4, 1e6)

#: Radius of the rod's tip sphere, m (the contact is sphere on box).
TIP_RADIUS = 0.01


def rod_model(k_env: float, b_env: float, x_w: float, params: ActuatorParams | None = None,
              solimp: Sequence[float] = DEFAULT_SOLIMP, timestep: float = 5e-5, motor: bool = True,
              impratio: float = 1.0, condim: int = 1, per_mass: bool = False) -> str:
    """The MJCF of the rod on a wall: a body of the Table 1 mass on a slide
    joint along x (no joint limit: the chambers' soft-stop rule holds the
    stroke; joint damping B, N s/m), a tip sphere touching a box whose face
    is at x = x_w when the joint is at x_w, the contact's ``solref`` the
    direct stiffness and damping ``-K_env -B_env`` and the given
    ``solimp``; frictionless (condim 1) unless ``condim`` says otherwise.
    With ``motor`` a plain force actuator on the joint (gear 1, N, no
    ctrlrange) carries the co-simulated piston force. ``per_mass``: solref
    ``-K_env/M -B_env/M`` instead (MuJoCo's direct solref is an acceleration
    per metre and per m/s: divided by the mass it gives pneuctl's wall mode,
    sqrt(K_env/M), and damping ratio, in the hard limit)."""
    p = params or ActuatorParams()
    if per_mass:
        k_env, b_env = k_env / p.mass, b_env / p.mass
    si = " ".join(f"{v:.17g}" for v in solimp)
    act = ('<actuator><motor name="piston" joint="rod" gear="1" ctrllimited="false"/></actuator>'
           if motor else "")
    return f"""<mujoco model="pneuctl-rod-on-wall">
  <option timestep="{timestep:.17g}" gravity="0 0 0" impratio="{impratio:.17g}"/>
  <worldbody>
    <geom name="wall" type="box" size="0.01 0.05 0.05" pos="{x_w + TIP_RADIUS + 0.01:.17g} 0 0"
          condim="{condim}" solref="{-k_env:.17g} {-b_env:.17g}" solimp="{si}" friction="0.5 0.005 0.0001"/>
    <body name="rod">
      <joint name="rod" type="slide" axis="1 0 0" damping="{p.damping:.17g}" limited="false"/>
      <geom name="tip" type="sphere" size="{TIP_RADIUS}" mass="{p.mass:.17g}" condim="{condim}"
            solref="{-k_env:.17g} {-b_env:.17g}" solimp="{si}" friction="0.5 0.005 0.0001"/>
    </body>
  </worldbody>
  {act}
</mujoco>"""


def static_stiffness(k_env: float, b_env: float, solimp: Sequence[float] = DEFAULT_SOLIMP,
                     force: float = 50.0, seconds: float = 2.0) -> dict[str, float]:
    """What MuJoCo's contact is, measured: the rod pushed on the wall with a
    constant ``force`` N (no chambers) until it rests; the penetration r
    (m), the static stiffness force / r (N/m) against K_env, and the
    impedance d the solver used (``efc_KBIP``'s ratio is not exposed, so d
    from solimp at r)."""
    mj = mujoco_module()
    m = mj.MjModel.from_xml_string(rod_model(k_env, b_env, 0.0, solimp=solimp))
    d = mj.MjData(m)
    d.ctrl[0] = force
    steps = int(seconds / m.opt.timestep)
    mj.mj_step(m, d, nstep=steps)
    r = float(d.qpos[0])
    f = float(-d.qfrc_constraint[0])
    return {"k_env": k_env, "b_env": b_env, "force": force, "penetration": r, "contact_force": f,
            "static_stiffness": force / r if r > 0 else math.inf, "impedance": _impedance(solimp, r)}


def _impedance(solimp: Sequence[float], r: float) -> float:
    """MuJoCo's impedance d(r) of solimp (d0, dwidth, width, midpoint, power) at violation r, m."""
    d0, d1, width, mid, power = solimp
    if r >= width:
        return float(d1)
    x = max(r, 0.0) / width
    if x <= mid:
        y = x ** power / mid ** (power - 1.0)
    else:
        y = 1.0 - (1.0 - x) ** power / (1.0 - mid) ** (power - 1.0)
    return float(d0 + y * (d1 - d0))


@dataclass(frozen=True)
class ShortSetup(ContactSetup):
    """The bench with runs of ``duration`` s exactly (the quick variant's
    short horizon; the study's own runs last the approach plus 3 s at least)."""

    def run_duration(self, k_env: float) -> float:
        """The run's length, s: ``duration``."""
        return self.duration


@dataclass(frozen=True)
class MjCell:
    """One MuJoCo run: a contender on a wall with a seed, with solimp and a backend."""

    contender: Contender
    k_env: float
    seed: int
    cs: ContactSetup
    solimp: tuple[float, ...] = DEFAULT_SOLIMP
    backend: str = "cosim"
    per_mass: bool = False
    # the proposed law's inner loop: "python" (the contact study's, per control period, on the measured
    # pressures, through the valves) or "plugin" (the plugin's force_stiffness mode: its own sliding-mode
    # controller on the chambers' exact pressures, no command delay)
    inner: str = "python"


def run_mujoco(c: MjCell, duration: float | None = None) -> dict[str, np.ndarray]:
    """One approach-and-hold run of cell ``c`` in MuJoCo: the trace at the
    controller's samples (t s, f_env N: MuJoCo's contact force on the rod,
    f N: the piston force, v m/s, x m)."""
    mj = mujoco_module()
    cs, p = c.cs, ActuatorParams()
    x_w, k_env, b_env = cs.wall(c.k_env)
    xml = rod_model(k_env, b_env, x_w, p, c.solimp, cs.plant_step, motor=c.backend == "cosim", per_mass=c.per_mass)
    kw = build(c.contender, cs, p, c.k_env)
    if c.backend == "cosim":
        return _run_cosim(mj, mj.MjModel.from_xml_string(xml), c, p, kw, duration)
    if c.backend == "plugin":
        return _run_plugin(mj, xml, c, p, kw, duration)
    raise InputError(f"argument backend: {c.backend!r} is not 'cosim' or 'plugin'")


def _run_cosim(mj: Any, m: Any, c: MjCell, p: ActuatorParams, kw: dict[str, Any],
               duration: float | None) -> dict[str, np.ndarray]:
    cs = c.cs
    x0, v0, pa0, pb0 = cs.start_state(p)
    d = mj.MjData(m)
    d.qpos[0], d.qvel[0] = x0, v0
    cyl = CosimCylinder(mj, m, "piston", p, pa0, pb0, cs.valve_time_constant)
    sn = Sensors(**{**cs.sensors, "seed": c.seed})
    ctrl, law, k_ref = kw["controller"], kw["force_law"], kw["k_ref"]
    n = round((duration if duration is not None else cs.run_duration(c.k_env)) / cs.dt_control)
    out = {k: np.empty(n) for k in ("t", "f_env", "f", "v", "x")}
    f_env = 0.0
    for i in range(n):
        t = i * cs.dt_control
        r = cyl.read(m, d)
        meas, f_meas = sn.measure((r["x"], r["v"], r["p_a"], r["p_b"]), f_env, cs.dt_control)
        f_d, df_d = law.demand(t, meas, f_meas, cs.dt_control)
        if isinstance(ctrl, SlidingModeController):
            area = ctrl.step(meas, f_d, df_d, k_ref)
        else:
            area = ctrl.step(meas, f_d, df_d)
        cyl.area = sn.delay_command(*area)
        for k, val in (("t", t), ("f_env", f_env), ("f", r["force"]), ("v", r["v"]), ("x", r["x"])):
            out[k][i] = val
        cosim_steps(mj, m, d, [cyl], cs.substeps)
        # the contact force of the last step's solve (at the state one plant step before the sample)
        f_env = max(0.0, float(-d.qfrc_constraint[0]))
    return out


def _run_plugin(mj: Any, xml: str, c: MjCell, p: ActuatorParams, kw: dict[str, Any],
                duration: float | None) -> dict[str, np.ndarray]:
    pm = plugin_module()
    cs = c.cs
    spec = mj.MjSpec.from_string(xml)
    ctrl, law, k_ref = kw["controller"], kw["force_law"], kw["k_ref"]
    inside = c.inner == "plugin"
    if inside and not isinstance(ctrl, SlidingModeController):
        raise InputError(f"argument inner: 'plugin' runs the sliding-mode controller; {c.contender.name} has none")
    cyl = pm.add_cylinder(spec, joint="rod", params=p, mode="force_stiffness" if inside else "valves",
                          control_period=cs.dt_control, valve_time_constant=cs.valve_time_constant,
                          controller={"phi": cs.boundary_layer} if inside else None)
    m = spec.compile()
    d = mj.MjData(m)
    x0, v0, pa0, pb0 = cs.start_state(p)
    d.qpos[0], d.qvel[0] = x0, v0
    ia, ib = m.actuator(cyl.name).id, m.actuator(cyl.companion).id
    adr = int(m.actuator_actadr[ia])
    d.act[adr:adr + 2] = (pa0, pb0)
    mj.mj_forward(m, d)
    sn = Sensors(**{**cs.sensors, "seed": c.seed})
    n = round((duration if duration is not None else cs.run_duration(c.k_env)) / cs.dt_control)
    out = {k: np.empty(n) for k in ("t", "f_env", "f", "v", "x")}
    f_env = 0.0
    half = 0.5 * p.stroke
    for i in range(n):
        t = i * cs.dt_control
        # what Cylinder.read gives, read directly (x, v through the transmission; the pressures from act)
        x, v, pa, pb = float(d.actuator_length[ia]), float(d.actuator_velocity[ia]), float(d.act[adr]), \
            float(d.act[adr + 1])
        r = {"x": x, "v": v, "force": force((min(max(x, -half), half), v, pa, pb), p)}
        meas, f_meas = sn.measure((x, v, pa, pb), f_env, cs.dt_control)
        f_d, df_d = law.demand(t, meas, f_meas, cs.dt_control)
        if inside:
            d.ctrl[ia], d.ctrl[ib] = f_d, k_ref
        else:
            area = ctrl.step(meas, f_d, df_d, k_ref) if isinstance(ctrl, SlidingModeController) else \
                ctrl.step(meas, f_d, df_d)
            a_a, a_b = sn.delay_command(*area)
            d.ctrl[ia], d.ctrl[ib] = a_a / p.valve_area_max, a_b / p.valve_area_max
        for k, val in (("t", t), ("f_env", f_env), ("f", r["force"]), ("v", r["v"]), ("x", r["x"])):
            out[k][i] = val
        mj.mj_step(m, d, nstep=cs.substeps)
        f_env = max(0.0, float(-d.qfrc_constraint[0]))
    return out


def _seeds(n: int) -> list[int]:
    return [1000 + 7919 * i for i in range(n)]


def _metrics(tr: dict[str, np.ndarray], c: MjCell, floors: dict[tuple[str, float], float | None]) -> dict[str, Any]:
    from .contact.experiments import noise_floor

    key = (c.contender.name, c.k_env)
    if key not in floors:
        floors[key] = noise_floor(c.contender, c.cs, c.k_env)
    return contact_metrics(tr["t"], tr["f_env"], c.cs.f_c, tr["v"], tr["f"], floors[key])


def run_grid(k_envs: Sequence[float], n_seeds: int, cs: ContactSetup, solimp: tuple[float, ...], backend: str,
             progress: Callable[[int, int], None] | None = None, contenders: Sequence[str] = tuple(CONTENDERS),
             keep: int = 1, per_mass: bool = False, inner: str = "python") -> list[dict[str, Any]]:
    """Every contender x wall x seed in MuJoCo; one row per cell (its
    summary, its runs' metrics, the first ``keep`` seeds' traces)."""
    floors: dict[tuple[str, float], float | None] = {}
    rows: list[dict[str, Any]] = []
    total, done = len(contenders) * len(k_envs) * n_seeds, 0
    for name in contenders:
        for k in k_envs:
            runs: list[dict[str, Any]] = []
            traces: list[dict[str, np.ndarray]] = []
            for s in _seeds(n_seeds):
                cell = MjCell(CONTENDERS[name], k, s, cs, solimp, backend, per_mass, inner)
                tr = run_mujoco(cell)
                runs.append(_metrics(tr, cell, floors))
                if len(traces) < keep:
                    traces.append(tr)
                done += 1
                if progress:
                    progress(done, total)
            rows.append({"controller": name, "k_env": k, "summary": summarize(runs), "runs": runs,
                         "traces": traces})
    return rows


def pneuctl_grid(k_envs: Sequence[float], n_seeds: int, cs: ContactSetup,
                 progress: Callable[[int, int], None] | None = None) -> list[dict[str, Any]]:
    """The contact study's own runs of the same cells (pneuctl's wall, the
    batch simulator), summarised per cell the same way."""
    from .contact.experiments import Cell, run_cells

    keys = [(name, k) for name in CONTENDERS for k in k_envs]
    cells = [Cell(CONTENDERS[name], k, s, cs) for name, k in keys for s in _seeds(n_seeds)]
    ms = run_cells(cells, progress, keep_trace=lambda i: i % n_seeds == 0)
    rows = []
    for j, (name, k) in enumerate(keys):
        part = ms[j * n_seeds:(j + 1) * n_seeds]
        tr = part[0].pop("trace")
        for m in part[1:]:
            m.pop("trace", None)
        rows.append({"controller": name, "k_env": k, "summary": summarize(part), "runs": part,
                     "traces": [{k2: tr[k2] for k2 in ("t", "f_env", "f", "v", "x")}]})
    return rows


#: The checks of where MuJoCo and pneuctl's wall differ, each on the softest and stiffest walls: (label,
#: solimp, solref divided by the mass).
CHECKS: tuple[tuple[str, tuple[float, ...], bool], ...] = (
    ("solimp near hard", HARD_SOLIMP, False),
    ("solref per unit mass", DEFAULT_SOLIMP, True),
    ("solref per unit mass, solimp near hard", HARD_SOLIMP, True),
)


def run_study(quick: bool = False, quiet: bool = False, seeds: int | None = None,
              k_envs: Sequence[float] | None = None, backend: str | None = None,
              duration: float | None = None, check_seeds: int | None = None) -> dict[str, Any]:
    """The study (its method: :data:`METHOD`): MuJoCo and pneuctl's wall on
    every cell, MuJoCo's contact measured statically, the checks of
    :data:`CHECKS`. ``quick``: 2 walls, 2 seeds, 1.5 s runs from 2 cm
    before the wall, the first check only, on the stiffer wall, one seed."""
    if seeds is not None:
        seeds = integer_argument(seeds, "seeds", 1, SEEDS_MAX)
    prog = Progress(quiet)
    cpu0, mach = time.process_time(), machine()
    k_envs = tuple(k_envs) if k_envs is not None else (QUICK_GRID if quick else K_GRID)
    n = seeds if seeds is not None else (2 if quick else 10)
    n_check = check_seeds if check_seeds is not None else (1 if quick else 3)
    cs = (ShortSetup(x_start=-0.02, duration=duration or 1.5) if quick
          else ContactSetup(duration=duration or ContactSetup().duration))
    if backend is None:
        backend = "plugin" if plugin_available() else "cosim"
    if backend not in ("cosim", "plugin"):
        raise InputError(f"argument backend: {backend!r} is not 'cosim' or 'plugin'")
    prog.say(f"MuJoCo contact study ({backend}): {len(k_envs)} walls x {n} seeds x {len(CONTENDERS)} controllers"
             f"{' (quick)' if quick else ''}")
    mj_rows = run_grid(k_envs, n, cs, DEFAULT_SOLIMP, backend, prog.phase("MuJoCo, solref -K -B"))
    fs_rows = run_grid(k_envs, n, cs, DEFAULT_SOLIMP, backend, prog.phase("MuJoCo, proposed in force_stiffness mode"),
                       contenders=("proposed",), inner="plugin") if backend == "plugin" else []
    own_rows = pneuctl_grid(k_envs, n, cs, prog.phase("pneuctl's wall"))
    check_walls = (max(k_envs),) if quick else (min(k_envs), max(k_envs))
    checks = [{"label": label, "solimp": list(si), "per_mass": pm, "seeds": n_check,
               "rows": run_grid(check_walls, n_check, cs, si, backend, prog.phase(f"MuJoCo, {label}"), keep=0,
                                per_mass=pm)}
              for label, si, pm in (CHECKS[:1] if quick else CHECKS)]
    mass = ActuatorParams().mass
    statics = []
    for si in (DEFAULT_SOLIMP, HARD_SOLIMP):
        for k in k_envs:
            row = static_stiffness(k, 2.0 * cs.zeta_env * math.sqrt(k * mass), si)
            statics.append({**row, "solimp": list(si)})
    study = {"quick": quick, "seeds": n, "k_env": list(k_envs), "backend": backend, "setup": asdict(cs),
             "solimp_default": list(DEFAULT_SOLIMP), "solimp_hard": list(HARD_SOLIMP),
             "contenders": {k: v.name for k, v in CONTENDERS.items()}, "mass": mass,
             "mujoco": mj_rows, "mujoco_force_stiffness": fs_rows, "pneuctl": own_rows, "checks": checks,
             "static": statics,
             "mujoco_version": mujoco_module().__version__}
    study["elapsed_s"] = prog.elapsed()
    study["cpu_s"] = time.process_time() - cpu0
    study["machine"] = mach
    return study


def _cell(rows: Sequence[dict[str, Any]], name: str, k: float) -> dict[str, Any] | None:
    for r in rows:
        if r["controller"] == name and r["k_env"] == k:
            return r["summary"]  # type: ignore[no-any-return]
    return None


def _frac(s: dict[str, Any] | None) -> str:
    if s is None:
        return "-"
    return f"{s['stable_seeds']}/{s['seeds']} {s['verdict']}"


def _force(s: dict[str, Any] | None) -> str:
    return "-" if s is None else f"{s['steady_force_median']:.2f}"


def _amp(s: dict[str, Any] | None) -> str:
    return "-" if s is None else f"{s['osc_amplitude_median']:.2f}"


def findings(study: dict[str, Any]) -> list[str]:
    """The findings, generated from the study's numbers (each a markdown paragraph)."""
    ks, cs = study["k_env"], ContactSetup(**{k: v for k, v in study["setup"].items() if k != "boundary_layer"})
    out = []
    for name in CONTENDERS:
        same, differ, f_gap = 0, [], []
        for k in ks:
            a, b = _cell(study["mujoco"], name, k), _cell(study["pneuctl"], name, k)
            if a is None or b is None:
                continue
            if a["verdict"] == b["verdict"] and not fractions_differ(a, b):
                same += 1
            else:
                differ.append(f"{k:.0e} N/m (MuJoCo {_frac(a)}, pneuctl {_frac(b)})")
            if np.isfinite(a["steady_force_median"]) and np.isfinite(b["steady_force_median"]):
                f_gap.append(abs(a["steady_force_median"] - b["steady_force_median"]))
        stable_mj = sum(1 for k in ks if (_cell(study["mujoco"], name, k) or {}).get("verdict") == "stable")
        text = (f"**{name}** ({CONTENDERS[name].label}): stable on {stable_mj} of {len(ks)} MuJoCo walls; "
                f"MuJoCo and pneuctl's wall agree (same word verdict, 95 % intervals overlapping) on {same} of "
                f"{len(ks)} walls")
        text += "." if not differ else f"; they differ on {', '.join(differ)}."
        if f_gap:
            text += (f" Steady force (median over seeds, last 0.5 s) differs by at most {max(f_gap):.2f} N "
                     f"(F_c = {cs.f_c:g} N).")
        out.append(text)
    fs = study.get("mujoco_force_stiffness") or []
    if fs:
        agree = 0
        for k in ks:
            a, b = _cell(fs, "proposed", k), _cell(study["mujoco"], "proposed", k)
            agree += a is not None and b is not None and a["verdict"] == b["verdict"] and not fractions_differ(a, b)
        stable = sum(1 for k in ks if (_cell(fs, "proposed", k) or {}).get("verdict") == "stable")
        gap = max(abs((_cell(fs, "proposed", k) or {})["steady_force_median"] - cs.f_c) for k in ks)
        out.append(f"**The proposed law with its sliding-mode loop inside the plugin** (force_stiffness mode: exact "
                   f"pressures, no command delay, F_d from the contact law in Python): stable on {stable} of "
                   f"{len(ks)} walls, the same verdict as the Python loop on {agree} of {len(ks)}; its steady "
                   f"force within {gap:.2f} N of F_c.")
    st = [r for r in study["static"] if r["solimp"] == study["solimp_default"]]
    hd = [r for r in study["static"] if r["solimp"] == study["solimp_hard"]]
    if st:
        ratios = [r["static_stiffness"] / r["k_env"] for r in st]
        ratios_h = [r["static_stiffness"] / r["k_env"] for r in hd]
        out.append(
            f"**MuJoCo's contact is not the spring K_env.** Pushed with a constant {st[0]['force']:g} N, the "
            f"rod rests at a penetration whose static stiffness F/r is {min(ratios):.3g}-{max(ratios):.3g} x "
            f"K_env with the default solimp (impedance d = {st[0]['impedance']:.4g}) and "
            f"{min(ratios_h):.3g}-{max(ratios_h):.3g} x K_env near the hard limit (d = {hd[0]['impedance']:.6g}): "
            "MuJoCo's soft constraint solves a1 + d (B v + K r) = (1 - d) a0 (a0 the unconstrained "
            "acceleration), so at rest d K r = (1 - d) F / M: the solref stiffness is an acceleration per metre "
            "(per unit mass), and the regularisation d / (1 - d) multiplies it statically. The wall mode keeps "
            "the frequency sqrt(d K) but is driven by only (1 - d) of the actuator's force: the contact force "
            "follows the actuator's force almost at once (a feedthrough of d).")
    if st:
        k_s = {r["k_env"]: r["static_stiffness"] for r in st}
        p = ActuatorParams()
        parts = []
        for k in ks:
            a = _cell(study["mujoco"], "baseline", k)
            if a is None or k not in k_s:
                continue
            # capped at the actuator's largest force, Eq. (1) at p_a = p_s, p_b = p_atm
            f_max = force((0.0, 0.0, p.p_supply, p.p_atm), p)
            pred = min(impedance_steady_force(cs.f_c, cs.imp_stiffness, k, k_s[k]), f_max)
            parts.append(f"{k:.0e} N/m: {a['steady_force_median']:.2f} N held, {pred:.2f} N predicted")
        out.append(
            "**The baseline needs K_env, and MuJoCo's K_env is not the wall's N/m.** Its x_0 is placed for a "
            f"penetration F_c / K_env; on MuJoCo's wall, statically stiffer (finding above), its spring K_d = "
            f"{cs.imp_stiffness:g} N/m then holds F = F_c (1 + K_d/K_env) / (1 + K_d/K_s), K_s the measured static "
            "stiffness (at most the actuator's largest force, Eq. (1) at p_a = p_s, p_b = p_atm): " + "; ".join(parts)
            + ". The proposed law, which never uses K_env, holds F_c on every wall.")
    for chk in study["checks"]:
        parts = []
        for r in chk["rows"]:
            a = _cell(study["mujoco"], r["controller"], r["k_env"])
            h = r["summary"]
            act = float(np.median([m["actuator_amplitude"] for m in r["runs"]]))
            lost = sum(1 for m in r["runs"] if m["lost_contact_late"])
            parts.append(f"{r['controller']} on {r['k_env']:.0e} N/m {_frac(h)} (default {_frac(a)}), steady force "
                         f"{_force(h)} N (default {_force(a)} N), contact-force amplitude {_amp(h)} N (default "
                         f"{_amp(a)} N), the actuator force's {act:.2f} N, contact lost in the last second in "
                         f"{lost} of {len(r['runs'])} seeds")
        out.append(f"**{chk['label']}** ({chk['seeds']} seeds): " + "; ".join(parts) + ".")
    return out


def impedance_steady_force(f_c: float, k_d: float, k_env: float, k_static: float) -> float:
    """The impedance law's steady force, N, with x_0 placed for a wall of
    stiffness k_env (penetration f_c / k_env) on a wall whose static
    stiffness is k_static (N/m): F = K_d (x_0 - x), x_0 = x_w + f_c/K_d +
    f_c/k_env, x = x_w + F/k_static, so F = f_c (1 + K_d/k_env) / (1 + K_d/k_static)."""
    return f_c * (1.0 + k_d / k_env) / (1.0 + k_d / k_static)


#: The study's method, as the report states it.
METHOD = """
The rod: a body of the Table 1 mass M on a slide joint along x, joint damping B (N s/m), no joint limit (the
chambers' soft-stop rule keeps the stroke), gravity off, MuJoCo's default integrator (semi-implicit Euler) at
the contact study's plant step (50 µs). The wall: a box the rod's tip sphere touches when the joint is at x_w
(the contact study's wall position), frictionless contact (condim 1: impratio scales only friction rows and
plays no part), ``solref="-K_env -B_env"`` (MuJoCo's direct stiffness and damping) with
B_env = 2 ζ_env sqrt(K_env M), ζ_env = 0.1, and MuJoCo's default solimp (0.9, 0.95, 1 mm, 0.5, 2). The contact
force is MuJoCo's constraint force on the joint after each control period's last step (its solve at the state
one plant step before the sample); the load cell's noise acts on it as in the contact study.

The chambers: the native plugin (backend ``plugin``) in valves mode, the contact study's sensors, command
delay, contact law and inner controller in Python per control period, unchanged; the proposed law also in the
plugin's force_stiffness mode (its sliding-mode loop inside, on exact pressures, no command delay). Backend
``cosim``: pneuctl's ``Chambers`` stepped in Python at every MuJoCo step.

The contenders: the proposed controller (the exogenous contact law, two 3-way valves tracking 6 kN/m, damping
released in contact) and the contact study's strongest baseline (the impedance law with x_0 placed for the
known K_env, no force feedback, damping released, one 4-way valve): of the contact study's 32 contenders the
one whose fractions of stable seeds are within the proposed's intervals on all 18 cells (docs/contact.md,
finding 2). Each cell (contender, wall) runs the contact study's seeds (1000 + 7919 i) and run length (5 s)
on MuJoCo and on pneuctl's own wall (the contact study's batch simulator, the same cells); the verdicts are
the contact study's (an instability is growth above the cell's noise floor, the floor from the linearised
loop on pneuctl's wall; a cell is the fraction of its seeds stable, its word verdict stable when more than
half are; two cells differ when their 95 % Wilson intervals do not overlap).

Where they differ, measured: the static check pushes the rod with a constant 50 N (no chambers) for 2 s and
reads the penetration; the checks rerun the softest and stiffest walls (3 seeds) with solimp near its hard
limit (d = 0.9999 from 1 µm), with solref divided by M (the wall mode and damping ratio of pneuctl's wall),
and with both.
"""


def _table_rows(study: dict[str, Any]) -> list[list[str]]:
    rows = []
    for name in CONTENDERS:
        for k in study["k_env"]:
            a, b = _cell(study["mujoco"], name, k), _cell(study["pneuctl"], name, k)
            fs = _cell(study["mujoco_force_stiffness"], name, k)
            rows.append([name, f"{k:.0e}", _frac(a), _frac(b), _frac(fs), _force(a), _force(b), _force(fs), _amp(a),
                         _amp(b), _amp(fs)])
    return rows


def report(study: dict[str, Any]) -> str:
    """The findings-first markdown report of a study."""
    lines = ["# Contact against MuJoCo's contact solver", "",
             f"MuJoCo {study['mujoco_version']}, backend `{study['backend']}`, {len(study['k_env'])} walls x "
             f"{study['seeds']} seeds{' (quick)' if study['quick'] else ''}; {study['elapsed_s']:.0f} s wall, "
             f"{study['cpu_s']:.0f} s CPU on {study['machine']['cpu']} (load {study['machine']['load_avg_1min']:.1f}"
             " at the start).", "", "## Findings", ""]
    lines += [f"{i}. {t}" for i, t in enumerate(findings(study), 1)]
    lines += ["", "## Cells", "",
              "Stable seeds / seeds and the word verdict, steady force (N, median over seeds of the last 0.5 s "
              "mean) and oscillation amplitude (N, median of half the peak-to-peak over the last 0.5 s). "
              "\"SMC in plugin\": the proposed law's F_d into the plugin's force_stiffness mode (backend plugin "
              "only).", ""]
    lines += table(["controller", "K_env N/m", "MuJoCo", "pneuctl wall", "MuJoCo, SMC in plugin", "F MuJoCo",
                    "F pneuctl", "F SMC in plugin", "amp MuJoCo", "amp pneuctl", "amp SMC in plugin"],
                   _table_rows(study))
    lines += ["", "## MuJoCo's contact, static", ""]
    lines += table(["solimp", "K_env N/m", "penetration µm", "F / r N/m", "(F / r) / K_env", "impedance d"],
                   [[" ".join(f"{v:g}" for v in r["solimp"]), f"{r['k_env']:.0e}", f"{r['penetration'] * 1e6:.4g}",
                     f"{r['static_stiffness']:.4g}", f"{r['static_stiffness'] / r['k_env']:.4g}",
                     f"{r['impedance']:.6g}"] for r in study["static"]])
    lines += method_section(METHOD)
    return "\n".join(lines) + "\n"


def to_json(study: dict[str, Any]) -> dict[str, Any]:
    """The study as strict-JSON-able data (traces and per-run metrics left out)."""
    def rows(rs: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
        return [{"controller": r["controller"], "k_env": r["k_env"], **r["summary"]} for r in rs]

    grids = ("mujoco", "mujoco_force_stiffness", "pneuctl", "checks")
    return {**{k: v for k, v in study.items() if k not in grids},
            "mujoco": rows(study["mujoco"]), "mujoco_force_stiffness": rows(study["mujoco_force_stiffness"]),
            "pneuctl": rows(study["pneuctl"]),
            "checks": [{**{k: v for k, v in c.items() if k != "rows"}, "rows": rows(c["rows"])}
                       for c in study["checks"]]}


def plots(study: dict[str, Any], out: Path) -> list[Path]:
    """The contact force of the first seed on each wall, MuJoCo against pneuctl's wall, per contender; and
    the fraction of seeds stable against K_env."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    ks = study["k_env"]
    fig, axes = plt.subplots(len(CONTENDERS), len(ks), figsize=(2.2 * len(ks) + 1, 5), squeeze=False,
                             sharex=True)
    for i, name in enumerate(CONTENDERS):
        for j, k in enumerate(ks):
            ax = axes[i][j]
            for rows, lab, st in ((study["pneuctl"], "pneuctl wall", "-"), (study["mujoco"], "MuJoCo", "--")):
                r = next(r for r in rows if r["controller"] == name and r["k_env"] == k)
                tr = r["traces"][0]
                ax.plot(tr["t"], tr["f_env"], st, lw=0.8, label=lab)
            ax.set_title(f"{name}, {k:.0e}", fontsize=8)
            ax.tick_params(labelsize=7)
            if j == 0:
                ax.set_ylabel("contact force, N", fontsize=8)
            if i == len(CONTENDERS) - 1:
                ax.set_xlabel("t, s", fontsize=8)
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    paths.append(out / "mujoco_contact_force.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for name in CONTENDERS:
        for rows, lab, st in ((study["pneuctl"], "pneuctl wall", "o-"), (study["mujoco"], "MuJoCo", "s--")):
            ax.semilogx(ks, [(_cell(rows, name, k) or {}).get("fraction_stable", math.nan) for k in ks], st,
                        label=f"{name}, {lab}")
    ax.set_xlabel("K_env, N/m")
    ax.set_ylabel("fraction of seeds stable")
    ax.set_ylim(-0.05, 1.05)
    ax.legend(fontsize=7)
    fig.tight_layout()
    paths.append(out / "mujoco_contact_verdicts.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths


def write_study(out: str | Path, quick: bool = False, quiet: bool = False, seeds: int | None = None,
                plots_too: bool = True, backend: str | None = None) -> dict[str, Any]:
    """Run the study and write mujoco-contact.md, mujoco-contact.json and the plots into ``out``."""
    study = run_study(quick=quick, quiet=quiet, seeds=seeds, backend=backend)
    outp = Path(out)
    outp.mkdir(parents=True, exist_ok=True)
    paths = write_results(outp, "mujoco-contact", report(study), to_json(study))
    if plots_too:
        paths += plots(study, outp)
    report_written(paths, quiet)
    return study
