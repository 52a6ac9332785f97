"""What the pneuctl.cylinder MuJoCo plugin costs: MuJoCo steps per second of
the one-cylinder slide model (Table 1 mass, joint damping B, dt = 1e-4 s)

- with the plugin (valves mode, chambers integrated in ``act`` by MuJoCo's integrator),
- the same model with a plain motor actuator instead (the rigid body alone),
- both also in one ``mujoco.rollout`` call (MuJoCo's C loop: no Python per step),
- the Python co-simulation a user writes without the plugin: the chambers
  from ``pc.derivative`` integrated by hand (RK4 per step, motion held), the
  force through ``qfrc_applied``,

in one process, rounds interleaved, best of ``--rounds`` (wall time of
``--steps`` ``mj_step`` calls each; the co-simulation runs ``--steps // 10``
steps, it is slow). Each for the RK4 and the Euler integrator. Also prints
the equivalence table of docs/mujoco.md (``--equivalence``: the plugin's
trajectory against ``pneuctl.simulate`` per integrator).

    python benches/mujoco_cost.py [--steps N] [--rounds K] [--equivalence]
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

import pneuctl as pc
import pneuctl.mujoco as pm

P = pc.ActuatorParams()


def spec(integrator: str, actuator: str) -> Any:
    import mujoco

    s = mujoco.MjSpec()
    s.option.timestep = 1e-4
    s.option.gravity = [0, 0, 0]
    s.option.integrator = {"RK4": mujoco.mjtIntegrator.mjINT_RK4, "Euler": mujoco.mjtIntegrator.mjINT_EULER,
                           "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST}[integrator]
    b = s.worldbody.add_body(name="piston")
    b.add_joint(name="slide", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[1, 0, 0], damping=P.damping)
    b.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.01, 0.01, 0.01], mass=P.mass, contype=0, conaffinity=0)
    if actuator == "plugin":
        pm.add_cylinder(s, joint="slide")
    elif actuator == "motor":
        s.add_actuator(name="motor", target="slide", trntype=mujoco.mjtTrn.mjTRN_JOINT, gear=[1, 0, 0, 0, 0, 0])
    return s


def time_steps(m: Any, d: Any, n: int, ctrl: list[float]) -> float:
    import mujoco

    d.ctrl[:] = ctrl
    step = mujoco.mj_step
    t0 = time.perf_counter()
    for _ in range(n):
        step(m, d)
    return time.perf_counter() - t0


def time_rollout(m: Any, d: Any, n: int, ctrl: list[float]) -> float:
    """n steps in one ``mujoco.rollout`` call: MuJoCo's own C loop, no Python per step."""
    import mujoco
    from mujoco import rollout

    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    x0 = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, x0, spec)
    control = np.tile(np.asarray(ctrl, dtype=float), (1, n, 1))
    t0 = time.perf_counter()
    rollout.rollout(m, d, x0[None, :], control)
    return time.perf_counter() - t0


def cosim(m: Any, d: Any, n: int) -> float:
    """The user's co-simulation: chambers by hand (RK4 on pc.derivative's
    pressure rates with x, v held over the step), force via qfrc_applied."""
    import mujoco

    dt = m.opt.timestep
    rest = pc.Plant(P).state
    pa, pb = float(rest[2]), float(rest[3])
    aa, ab = 0.3 * P.valve_area_max, -0.3 * P.valve_area_max
    t0 = time.perf_counter()
    for _ in range(n):
        # clamped to the stroke as the plugin does (past L/2 + l_dead pc.derivative refuses x: issue 24's crash)
        h = 0.5 * P.stroke
        x, v = min(max(float(d.qpos[0]), -h), h), float(d.qvel[0])

        def rates(pa: float, pb: float, x: float = x, v: float = v) -> tuple[float, float]:
            r = pc.derivative((x, v, pa, pb), aa, ab, P)
            return r[2], r[3]

        k1 = rates(pa, pb)
        k2 = rates(pa + 0.5 * dt * k1[0], pb + 0.5 * dt * k1[1])
        k3 = rates(pa + 0.5 * dt * k2[0], pb + 0.5 * dt * k2[1])
        k4 = rates(pa + dt * k3[0], pb + dt * k3[1])
        pa += dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        pb += dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        d.qfrc_applied[0] = pc.force((x, v, pa, pb), P)
        mujoco.mj_step(m, d)
    return time.perf_counter() - t0


def cost(steps: int, rounds: int) -> dict[str, dict[str, float]]:
    import mujoco

    models = {(i, a): spec(i, a).compile() for i in ("RK4", "Euler") for a in ("plugin", "motor", "none")}
    best: dict[str, dict[str, float]] = {}
    for _ in range(rounds):
        for integ in ("RK4", "Euler"):
            row = best.setdefault(integ, {})
            for kind in ("plugin", "motor"):
                m = models[(integ, kind)]
                d = mujoco.MjData(m)
                ctrl = [0.3, -0.3] if kind == "plugin" else [5.0]
                rate = steps / time_steps(m, d, steps, ctrl)
                row[kind] = max(row.get(kind, 0.0), rate)
                rate = steps / time_rollout(m, mujoco.MjData(m), steps, ctrl)
                row[kind + "_c"] = max(row.get(kind + "_c", 0.0), rate)
            m = models[(integ, "none")]
            d = mujoco.MjData(m)
            n = max(1, steps // 10)
            row["cosim"] = max(row.get("cosim", 0.0), n / cosim(m, d, n))
    return best


def equivalence(n: int = 1000) -> dict[str, dict[str, float]]:
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
    import mujoco
    import test_mujoco as tm

    r = tm.simulate_run(n)
    out = {}
    for name, integ in (("RK4", mujoco.mjtIntegrator.mjINT_RK4), ("Euler", mujoco.mjtIntegrator.mjINT_EULER),
                        ("implicitfast", mujoco.mjtIntegrator.mjINT_IMPLICITFAST)):
        out[name] = tm.rel_diff(tm.mujoco_run(integ, n), r, n)
    return out


def cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20_000)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--equivalence", action="store_true")
    a = ap.parse_args(argv)
    import mujoco

    pm.load_plugin()
    print(f"CPU: {cpu()}; MuJoCo {mujoco.__version__}; {a.steps} steps, best of {a.rounds} interleaved rounds")
    print("| integrator | loop | plugin (steps/s) | plain motor (steps/s) | plugin / motor "
          "| Python co-sim (steps/s) | plugin / co-sim |")
    print("|---|---|---|---|---|---|---|")
    for integ, row in cost(a.steps, a.rounds).items():
        print(f"| {integ} | mj_step from Python | {row['plugin']:,.0f} | {row['motor']:,.0f} "
              f"| {row['plugin'] / row['motor']:.2f}x | {row['cosim']:,.0f} | {row['plugin'] / row['cosim']:.1f}x |")
        print(f"| {integ} | mujoco.rollout (C loop) | {row['plugin_c']:,.0f} | {row['motor_c']:,.0f} "
              f"| {row['plugin_c'] / row['motor_c']:.2f}x | | |")
    if a.equivalence:
        print("\n| integrator (dt = 1e-4 s) | max rel. diff. x | p_a | p_b |")
        print("|---|---|---|---|")
        for name, dd in equivalence().items():
            print(f"| {name} | {dd['x']:.1e} | {dd['p_a']:.1e} | {dd['p_b']:.1e} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
