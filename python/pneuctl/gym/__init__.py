"""Gymnasium environments of the actuator (extra ``gym``: gymnasium >= 1.0).

Importing ``pneuctl.gym`` registers

- ``"pneuctl/Cylinder-v0"`` (:class:`CylinderEnv`): the agent drives the two
  3-way valves (normalised signed areas) at 1 kHz, the plant integrated by
  RK4 substeps; tasks: position tracking (the Fig. 4 sine, random smooth
  references or any :class:`pneuctl.Reference`) or contact-force regulation
  on a wall;
- ``"pneuctl/ForceStiffness-v0"`` (:class:`ForceStiffnessEnv`): the agent
  sets the force and stiffness demands (F_d, K_d), or their rates, of the
  sliding-mode controller of Eqs. (30)-(32) running inside at its own rate:
  an outer policy on top of the paper's controller.

- ``"pneuctl/ArmPress-v0"`` (:class:`~pneuctl.gym.arm_press.ArmPressEnv`,
  with the extra ``mujoco`` too): a 2-DOF arm in MuJoCo, two cylinders on
  its joints, its tip pressing on a table; the agent sets each cylinder's
  (F_d, K_d) and is rewarded for holding the contact force F_c.

The first two have a vector counterpart (:class:`CylinderVectorEnv`,
:class:`ForceStiffnessVectorEnv`), whose step is one Rust call over all
environments; ``gymnasium.make_vec(id, num_envs, vectorization_mode="vector_entry_point")``
makes it. See the documentation's "Interoperability" page.
"""

from __future__ import annotations

try:
    import gymnasium
except ImportError as e:  # pragma: no cover - exercised without the extra only
    raise ImportError("pneuctl.gym needs gymnasium >= 1.0: pip install 'pneuctl[gym]'") from e

from ._config import DEFAULT_STEPS
from .envs import CylinderEnv, ForceStiffnessEnv
from .vector import CylinderVectorEnv, ForceStiffnessVectorEnv

__all__ = ["ENV_IDS", "CylinderEnv", "CylinderVectorEnv", "ForceStiffnessEnv", "ForceStiffnessVectorEnv"]

#: The registered ids, with their single and vector entry points.
ENV_IDS: dict[str, tuple[str, str]] = {
    "pneuctl/Cylinder-v0": ("pneuctl.gym.envs:registered_cylinder", "pneuctl.gym.vector:CylinderVectorEnv"),
    "pneuctl/ForceStiffness-v0": ("pneuctl.gym.envs:registered_force_stiffness",
                                  "pneuctl.gym.vector:ForceStiffnessVectorEnv"),
}

# Each id is registered with its default episode length (2 s), so that
# gymnasium's TimeLimit wrapper (make), the vector environment (make_vec,
# which passes the limit on) and the spec agree; make's entry points build
# environments without a limit of their own (the wrapper's is the one).
_KINDS = {"pneuctl/Cylinder-v0": "valves", "pneuctl/ForceStiffness-v0": "force_stiffness"}
for _id, (_single, _vector) in ENV_IDS.items():
    if _id not in gymnasium.registry:
        gymnasium.register(id=_id, entry_point=_single, vector_entry_point=_vector,
                           max_episode_steps=DEFAULT_STEPS[_KINDS[_id]])

# pneuctl/ArmPress-v0 (MuJoCo; no vector counterpart): registered here whatever is installed, made only with
# mujoco (gymnasium imports the entry point at make).
ARM_PRESS_ID = "pneuctl/ArmPress-v0"
if ARM_PRESS_ID not in gymnasium.registry:
    gymnasium.register(id=ARM_PRESS_ID, entry_point="pneuctl.gym.arm_press:registered_arm_press",
                       max_episode_steps=200)
