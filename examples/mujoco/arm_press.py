#!/usr/bin/env python3
"""A 2-DOF planar arm pressing its tip on a table with F_c while sliding along it.

    python examples/mujoco/arm_press.py [--seconds S] [--out DIR] [--backend plugin|cosim]

The arm (arm.xml, the model of pneuctl/ArmPress-v0 too: the x-z plane, gravity on) has its shoulder and elbow
hinges driven by two pneumatic cylinders (Table 1) on lever arms r_i = 5 cm:
the piston's position is x_i = r_i q_i and its force a joint torque r_i F_i.
Each cylinder runs the paper's sliding-mode force/stiffness controller
(Eqs. (30)-(32)) on its own force and stiffness demands (F_d,i, K_d,i),
which an outer task-space law sets every 1 ms from the tip's:

- the tip force wanted, F = (F_x, F_z): along the table a spring-damper on
  the sliding reference, F_x = K_x (x_d - x) + B_x (dx_d/dt - dx/dt); into
  the table the contact force as an exogenous input (the proposed law of
  the contact study), F_z = -F_c - w B_z dz/dt, w = 1 in free space (an
  approach at F_c / B_z) and 0 once the contact force reads 0.9 F_c;
- the joint torques through the tip Jacobian J (MuJoCo's ``mj_jacSite``, the
  x and z rows), plus gravity and Coriolis (``qfrc_bias``):
  tau = J^T F + g(q, q̇); per cylinder F_d,i = tau_i / r_i;
- the stiffness: the task stiffness K_task = diag(K_x, K_z) seen at the
  joints is J^T K_task J; a cylinder can give only its own joint's diagonal
  term, so K_d,i = (J^T K_task J)_ii / r_i^2 (N/m at the piston), clipped to
  [1, 30] kN/m, the band the cylinder reaches at these pressures.

With the native plugin (``pneuctl.mujoco``, backend ``plugin``) the
cylinders are MuJoCo actuators in ``force_stiffness`` mode and MuJoCo
integrates the chambers; without it (``cosim``) pneuctl's ``Chambers`` are
stepped in Python alongside MuJoCo and the controllers run in Python.
Writes arm_press.png (contact force, tracking, per-cylinder demands) and
prints the settled contact force.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

import pneuctl as pc
from pneuctl.gym.arm import LEVER, build, tip_contact_force
from pneuctl.mujoco_cosim import cosim_steps, plugin_available

HERE = Path(__file__).resolve().parent

F_C = 20.0                  # contact force, N
V_APPROACH = 0.05           # approach speed, m/s (B_z = F_c / v_a)
K_TASK = (1000.0, 200.0)    # task stiffness (K_x along the table, K_z), N/m
B_X = 40.0                  # tangential damping, N s/m
SLIDE = (0.04, 0.5)         # sliding reference: amplitude m, frequency Hz, from contact on
K_BAND = (1.0e3, 3.0e4)     # per-cylinder stiffness demand clip, N/m
DT_CONTROL = 1e-3           # s
RELEASE, HOLD = 0.9, 0.05   # contact detection: fraction of F_c, hold time s


class TaskLaw:
    """The outer task-space law (see the module's text): per cylinder (F_d N, K_d N/m) from the tip's state."""

    def __init__(self, m: Any) -> None:
        self.site = m.site("tip").id
        self.jac = np.zeros((3, m.nv))
        self.in_contact = False
        self.below = 0.0
        self.t_contact = math.nan
        self.x0 = math.nan

    def reference(self, t: float) -> tuple[float, float]:
        """(x_d m, dx_d/dt m/s): held at the start until contact, then the sine."""
        if not self.in_contact or not math.isfinite(self.t_contact):
            return self.x0, 0.0
        a, f = SLIDE
        w = 2.0 * math.pi * f
        s = t - self.t_contact
        return self.x0 + a * math.sin(w * s), a * w * math.cos(w * s)

    def demands(self, m: Any, d: Any, t: float, f_meas: float) -> tuple[np.ndarray, np.ndarray, float]:
        """(F_d per cylinder N, K_d per cylinder N/m, x_d m)."""
        mujoco.mj_jacSite(m, d, self.jac, None, self.site)
        j = self.jac[[0, 2], :]
        pos = d.site_xpos[self.site]
        vel = j @ d.qvel
        if math.isnan(self.x0):
            self.x0 = float(pos[0])
        if f_meas >= RELEASE * F_C:
            if not self.in_contact:
                self.t_contact = t if math.isnan(self.t_contact) else self.t_contact
            self.in_contact, self.below = True, 0.0
        elif self.in_contact:
            self.below += DT_CONTROL
            if self.below >= HOLD:
                self.in_contact = False
        x_d, dx_d = self.reference(t)
        w = 0.0 if self.in_contact else 1.0
        b_z = F_C / V_APPROACH
        f_tip = np.array([K_TASK[0] * (x_d - pos[0]) + B_X * (dx_d - vel[0]), -F_C - w * b_z * vel[1]])
        tau = j.T @ f_tip + d.qfrc_bias
        r = np.array(LEVER)
        k_q = j.T @ np.diag(K_TASK) @ j
        return tau / r, np.clip(np.diag(k_q) / r**2, *K_BAND), x_d


def run(seconds: float = 4.0, backend: str | None = None) -> dict[str, Any]:
    """The run: its trace (t s, contact force N, tip x and x_d m, tip z m, demands and forces per cylinder)."""
    backend = backend or ("plugin" if plugin_available() else "cosim")
    p = pc.ActuatorParams()
    m, d, cyls = build(backend, p, DT_CONTROL, (HERE / "arm.xml").read_text())
    law = TaskLaw(m)
    smc = [pc.SlidingModeController(p) for _ in cyls]
    sub = max(1, round(DT_CONTROL / m.opt.timestep))
    n = round(seconds / DT_CONTROL)
    keys = ("t", "f_contact", "x", "x_d", "z", "f_d1", "f_d2", "k_d1", "k_d2", "f1", "f2")
    tr = {k: np.empty(n) for k in keys}
    mujoco.mj_forward(m, d)
    f_meas = 0.0
    for i in range(n):
        t = i * DT_CONTROL
        f_d, k_d, x_d = law.demands(m, d, t, f_meas)
        reads = [c.read(m, d) for c in cyls]
        if backend == "plugin":
            for c, fd, kd in zip(cyls, f_d, k_d, strict=True):
                d.ctrl[m.actuator(c.name).id] = fd
                d.ctrl[m.actuator(c.name + "_b").id] = kd
            mujoco.mj_step(m, d, nstep=sub)
        else:
            for c, ctl, rd, fd, kd in zip(cyls, smc, reads, f_d, k_d, strict=True):
                c.area = ctl.step((rd["x"], rd["v"], rd["p_a"], rd["p_b"]), float(fd), 0.0, float(kd))
            cosim_steps(mujoco, m, d, cyls, sub)
        f_meas = tip_contact_force(m, d)
        site = d.site_xpos[law.site]
        row = (t, f_meas, site[0], x_d, site[2], f_d[0], f_d[1], k_d[0], k_d[1], reads[0]["force"], reads[1]["force"])
        for k, v in zip(keys, row, strict=True):
            tr[k][i] = v
    return {"backend": backend, "trace": tr, "t_contact": law.t_contact, **summary(tr, law.t_contact)}


def summary(tr: dict[str, np.ndarray], t_contact: float) -> dict[str, float]:
    """The settled contact force (mean and peak to peak over the last 0.5 s, N) and the tangential tracking
    error (RMS from 0.5 s after contact, m)."""
    last = tr["t"] >= tr["t"][-1] - 0.5
    after = tr["t"] >= t_contact + 0.5 if math.isfinite(t_contact) else np.zeros_like(last)
    err = tr["x"][after] - tr["x_d"][after]
    return {"f_contact_mean": float(np.mean(tr["f_contact"][last])),
            "f_contact_ptp": float(np.ptp(tr["f_contact"][last])),
            "tracking_rms": float(np.sqrt(np.mean(err**2))) if err.size else math.nan}


def plot(res: dict[str, Any], path: Path) -> None:
    """Contact force, tangential tracking and the per-cylinder demands against the forces."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tr = res["trace"]
    fig, ax = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    ax[0].plot(tr["t"], tr["f_contact"], lw=0.8, label="contact force")
    ax[0].axhline(F_C, color="k", ls=":", label="F_c")
    ax[0].set_ylabel("N")
    ax[0].legend(fontsize=8)
    ax[1].plot(tr["t"], tr["x"] * 1e3, lw=0.8, label="tip x")
    ax[1].plot(tr["t"], tr["x_d"] * 1e3, "--", lw=0.8, label="x_d")
    ax[1].set_ylabel("mm")
    ax[1].legend(fontsize=8)
    for i in (1, 2):
        ax[2].plot(tr["t"], tr[f"f_d{i}"], "--", lw=0.8, label=f"F_d, cylinder {i}")
        ax[2].plot(tr["t"], tr[f"f{i}"], lw=0.8, label=f"F, cylinder {i}")
    ax[2].set_ylabel("N")
    ax[2].set_xlabel("t, s")
    ax[2].legend(fontsize=7, ncol=2)
    fig.suptitle(f"arm pressing with F_c = {F_C:g} N while sliding ({res['backend']})")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=4.0, help="simulated time, s, within (0.5, 60] (default 4)")
    ap.add_argument("--out", type=Path, default=Path("."), help="where arm_press.png goes (default .)")
    ap.add_argument("--backend", choices=("plugin", "cosim"), default=None,
                    help="the native plugin (default when it loads) or the Python co-simulation")
    a = ap.parse_args(argv)
    if not 0.5 < a.seconds <= 60.0:
        ap.error(f"argument --seconds: {a.seconds:g} is not within (0.5, 60]")
    res = run(a.seconds, a.backend)
    a.out.mkdir(parents=True, exist_ok=True)
    plot(res, a.out / "arm_press.png")
    print(f"backend {res['backend']}: contact at {res['t_contact']:.3f} s; contact force over the last 0.5 s "
          f"{res['f_contact_mean']:.2f} N (F_c {F_C:g} N), {res['f_contact_ptp']:.2f} N peak to peak; "
          f"tangential tracking error {res['tracking_rms'] * 1e3:.2f} mm RMS; wrote {a.out / 'arm_press.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
