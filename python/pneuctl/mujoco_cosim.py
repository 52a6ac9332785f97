"""MuJoCo without the native plugin, and finding the plugin: pneuctl's
:class:`~pneuctl.Chambers` co-simulated with a MuJoCo joint in Python
(:class:`CosimCylinder`, :func:`cosim_steps`), and the imports of the
optional ``mujoco`` module and of ``pneuctl.mujoco`` (the plugin's helpers)
by name, so that the package type-checks and imports without them.

Used by the MuJoCo contact study (:mod:`pneuctl.studies.mujoco_contact`),
the arm of ``pneuctl/ArmPress-v0`` (:mod:`pneuctl.gym.arm`) and
examples/mujoco/arm_press.py.
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from typing import Any

from ._core import ActuatorParams, Chambers, PneuctlError

__all__ = ["CosimCylinder", "cosim_steps", "mujoco_module", "plugin_available", "plugin_module"]


def mujoco_module() -> Any:
    """The mujoco module (extra ``mujoco``; imported by name: it ships no type information)."""
    try:
        return importlib.import_module("mujoco")
    except ImportError as e:  # pragma: no cover - exercised without the extra only
        raise ImportError("this needs MuJoCo: pip install 'pneuctl[mujoco]'") from e


def plugin_module() -> Any:
    """pneuctl.mujoco, the native plugin's helpers (imported by name: built only with the extra)."""
    return importlib.import_module("pneuctl.mujoco")


def plugin_available() -> bool:
    """Whether the native plugin loads here (mujoco installed at the version it is built for, its library
    staged); loads it if so."""
    try:
        plugin_module().load_plugin()
    except (ImportError, OSError, PneuctlError):
        return False
    return True


class CosimCylinder:
    """A cylinder co-simulated with MuJoCo in Python (the fallback where the
    native plugin is not built): pneuctl's :class:`~pneuctl.Chambers` on the
    joint of the motor actuator ``actuator`` (a joint transmission: the
    piston's x = gear q m, v = gear q̇ m/s), stepped at every MuJoCo step
    (:func:`cosim_steps`) with the motion MuJoCo gave, its piston force
    (Eq. (1), N) the motor's ``ctrl`` at the next step.

    ``read`` gives what ``pneuctl.mujoco.Cylinder.read`` gives: p_a, p_b
    (Pa), force (N), x (m), v (m/s)."""

    def __init__(self, mj: Any, m: Any, actuator: str, params: ActuatorParams, p_a: float, p_b: float,
                 valve_time_constant: float | None = None) -> None:
        a = m.actuator(actuator)
        self.id = int(a.id)
        self.gear = float(a.gear[0])
        j = m.joint(int(a.trnid[0]))
        self.qpos, self.qvel = int(j.qposadr[0]), int(j.dofadr[0])
        self.params = params
        self.chambers = Chambers(params, p_a, p_b, dt=float(m.opt.timestep), valve_time_constant=valve_time_constant)
        self.force = self.chambers.force
        self.area = (0.0, 0.0)

    def motion(self, d: Any) -> tuple[float, float]:
        """The piston's (x m, v m/s) from the joint."""
        return self.gear * float(d.qpos[self.qpos]), self.gear * float(d.qvel[self.qvel])

    def read(self, m: Any, d: Any) -> dict[str, float]:
        """Pressures (Pa), piston force (N), x (m), v (m/s) now."""
        x, v = self.motion(d)
        pa, pb = self.chambers.pressures
        return {"p_a": pa, "p_b": pb, "force": self.force, "x": x, "v": v}


def cosim_steps(mj: Any, m: Any, d: Any, cylinders: Sequence[CosimCylinder], n: int) -> None:
    """``n`` MuJoCo steps with the cylinders' chambers stepped alongside, each
    at its valve areas ``area`` (m^2, held): the piston force at a step's
    start drives MuJoCo's step, then the chambers follow the motion it gave
    (linear in time from the step's start to its end)."""
    for _ in range(n):
        start = [c.motion(d) for c in cylinders]
        for c in cylinders:
            d.ctrl[c.id] = c.force
        mj.mj_step(m, d)
        for c, (x0, v0) in zip(cylinders, start, strict=True):
            x1, v1 = c.motion(d)
            c.force = c.chambers.step(x0, v0, c.area[0], c.area[1], 1, x1, v1)
