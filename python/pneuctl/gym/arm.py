"""The 2-DOF planar arm of ``pneuctl/ArmPress-v0`` and of the example
examples/mujoco/arm_press.py: its MJCF (:data:`ARM_XML`, the text of
examples/mujoco/arm.xml), the model with its two cylinders (:func:`build`)
and the tip's contact force (:func:`tip_contact_force`).

Needs mujoco >= 3.3 (extra ``mujoco``). The cylinders are the native plugin's
(``pneuctl.mujoco``, backend ``"plugin"``) where it loads, else pneuctl's
:class:`~pneuctl.Chambers` co-simulated in Python (backend ``"cosim"``,
:class:`pneuctl.mujoco_cosim.CosimCylinder`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._core import ActuatorParams
from ..errors import InputError

__all__ = ["ARM_XML", "JOINTS", "LEVER", "build", "start_pressures", "tip_contact_force"]

#: The hinges the cylinders drive.
JOINTS = ("shoulder", "elbow")

#: Their lever arms r_i, m: the piston's x_i = r_i q_i, its force a torque r_i F_i.
LEVER = (0.05, 0.05)

#: The arm's MJCF (examples/mujoco/arm.xml is this text).
ARM_XML = """<!-- A 2-DOF planar arm (the x-z plane, gravity on) whose shoulder and elbow hinges are each driven by a
     pneumatic cylinder on a lever arm of 5 cm, pressing its tip on a table. At q = 0 the tip is 1 cm above the
     table top (z = 0) at x = 0.35 m. The cylinders are not in this file: examples/mujoco/arm_press.py adds
     them (pneuctl.mujoco.add_cylinder with gear = the lever arm, or plain motors for the Python
     co-simulation), and sets each joint's armature and damping to the piston's mass and viscous friction
     seen through the lever (M r^2, B r^2, from ActuatorParams). -->
<mujoco model="pneuctl-arm-press">
  <compiler angle="degree"/>
  <option timestep="1e-4" gravity="0 0 -9.81" integrator="Euler"/>
  <default>
    <joint type="hinge" axis="0 1 0" limited="false"/>
    <!-- frictionless (condim 1): with friction (condim 3, mu 0.1) the sliding tip chatters on MuJoCo's soft
         friction constraint (contact lost at 190 of 1600 samples over 2 s, measured; see docs/mujoco-contact.md) -->
    <geom contype="1" conaffinity="1" condim="1" solref="0.004 1"/>
  </default>
  <worldbody>
    <light pos="0.3 -1 1" dir="0 1 -1"/>
    <geom name="table" type="box" size="0.25 0.1 0.02" pos="0.35 0 -0.02" rgba="0.6 0.5 0.4 1"/>
    <geom name="base" type="cylinder" size="0.03 0.125" pos="0 0 0.125" contype="0" conaffinity="0"/>
    <body name="upper" pos="0 0 0.25" euler="0 -2.84 0">
      <joint name="shoulder"/>
      <geom name="upper" type="capsule" fromto="0 0 0 0.3 0 0" size="0.015" mass="0.8" contype="0" conaffinity="0"/>
      <body name="fore" pos="0.3 0 0" euler="0 81.22 0">
        <joint name="elbow"/>
        <geom name="fore" type="capsule" fromto="0 0 0 0.24 0 0" size="0.012" mass="0.4" contype="0" conaffinity="0"/>
        <geom name="tip" type="sphere" size="0.01" pos="0.25 0 0" mass="0.05" rgba="0.8 0.2 0.2 1"/>
        <site name="tip" pos="0.25 0 0" size="0.012"/>
      </body>
    </body>
  </worldbody>
  <sensor>
    <touch name="tip_touch" site="tip"/>
  </sensor>
</mujoco>
"""


def start_pressures(p: ActuatorParams, p_a: float = 3.0e5) -> tuple[float, float]:
    """(p_a, p_b) Pa with the piston force F = 0 (Eq. (1)) at p_a."""
    return p_a, (p_a * p.area_a - p.p_atm * p.area_rod) / p.area_b


def build(backend: str, params: ActuatorParams | None = None, dt_control: float = 1e-3, xml: str | None = None
          ) -> tuple[Any, Any, list[Any]]:
    """(model, data, cylinders): the arm with a cylinder on each of
    :data:`JOINTS` at gear :data:`LEVER` in ``force_stiffness`` mode (ctrl: F_d
    N on ``cyl_<joint>``, K_d N/m on ``cyl_<joint>_b``) for ``backend``
    "plugin"; for "cosim" a motor of that gear per joint (ctrl: the piston
    force, N) and a :class:`~pneuctl.mujoco_cosim.CosimCylinder`
    each, starting at F = 0. Each joint's armature and damping are the
    piston's mass and viscous friction through the lever (M r^2 kg m^2,
    B r^2 N m s/rad). ``xml``: the MJCF text (default :data:`ARM_XML`)."""
    from ..mujoco_cosim import CosimCylinder, mujoco_module, plugin_module

    mujoco = mujoco_module()
    p = params or ActuatorParams()
    spec = mujoco.MjSpec.from_string(ARM_XML if xml is None else xml)
    for j, r in zip(JOINTS, LEVER, strict=True):
        spec.joint(j).armature = p.mass * r * r
        spec.joint(j).damping = p.damping * r * r
    if backend == "plugin":
        cyls = [plugin_module().add_cylinder(spec, joint=j, gear=r, params=p, mode="force_stiffness", name=f"cyl_{j}",
                                control_period=dt_control) for j, r in zip(JOINTS, LEVER, strict=True)]
        m = spec.compile()
        return m, mujoco.MjData(m), cyls
    if backend != "cosim":
        raise InputError(f"argument backend: {backend!r} is not 'plugin' or 'cosim'")
    for j, r in zip(JOINTS, LEVER, strict=True):
        a = spec.add_actuator()
        a.name, a.target, a.trntype = f"cyl_{j}", j, mujoco.mjtTrn.mjTRN_JOINT
        a.gear[0] = r
    m = spec.compile()
    p_a, p_b = start_pressures(p)
    return m, mujoco.MjData(m), [CosimCylinder(mujoco, m, f"cyl_{j}", p, p_a, p_b) for j in JOINTS]


def tip_contact_force(m: Any, d: Any) -> float:
    """The normal force between the tip and the table, N (MuJoCo's ``mj_contactForce``, summed)."""
    from ..mujoco_cosim import mujoco_module

    mujoco = mujoco_module()
    tip, table = m.geom("tip").id, m.geom("table").id
    f6 = np.zeros(6)
    total = 0.0
    for i in range(d.ncon):
        c = d.contact[i]
        if {int(c.geom1), int(c.geom2)} == {tip, table}:
            mujoco.mj_contactForce(m, d, i, f6)
            total += float(f6[0])
    return total
