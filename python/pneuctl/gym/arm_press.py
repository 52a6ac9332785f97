"""``pneuctl/ArmPress-v0``: the 2-DOF arm of :mod:`pneuctl.gym.arm` in
MuJoCo, its tip on a table; the agent sets each cylinder's force and
stiffness demands and is rewarded for the contact force it holds.

Needs mujoco >= 3.3 (extra ``mujoco``) as well as gymnasium.
"""

from __future__ import annotations

import copy
import math
from typing import Any, SupportsFloat

import gymnasium
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from .._core import ActuatorParams, InputError, SlidingModeController
from . import arm

__all__ = ["ArmPressEnv", "registered_arm_press"]

ObsType = NDArray[np.float32]
ActType = NDArray[np.float32]

#: Observation scales: q rad, q̇ (5 rad/s), tip x - x_0 (0.1 m), tip z (0.05 m), forces (100 N), pressures
#: (p_supply), piston forces (400 N).
OBS_DIM = 14


class ArmPressEnv(gymnasium.Env[ObsType, ActType]):
    """The arm pressing on the table ("pneuctl/ArmPress-v0").

    Action: a in [-1, 1]^4, (F_d,1, F_d,2, K_d,1, K_d,2): each cylinder's
    force demand mapped onto ``force_range`` (N, default (-400, 400)) and
    stiffness demand onto ``stiffness_range`` (N/m, default (1e3, 3e4)),
    held over ``control_per_step`` controller periods of ``dt_control`` s
    (10 x 1 ms: a 100 Hz policy); the sliding-mode controller of Eqs.
    (30)-(32) (mode "track") runs on them at each period (inside the native
    plugin, or in Python with the co-simulated chambers: ``backend``).

    Observation (float32, clipped to [-10, 10]): q_1, q_2 (rad), q̇/(5
    rad/s), the tip's (x - x_0)/(0.1 m) and z/(0.05 m), the contact force
    and F_c over 100 N, each cylinder's p_a, p_b over p_supply and piston
    force over 400 N.

    Reward per step: -((F_env - F_c)/error_scale)^2 - action_cost |a|^2/2,
    F_env the tip's normal force at the step's end (error_scale 10 N,
    action_cost 1e-3); minus termination_penalty (100) when a piston
    leaves its stroke or the state stops being finite (terminated).
    Truncated after ``max_episode_steps`` (200: 2 s).

    Options: f_c N (20) or a range drawn per episode; q_noise: the start
    posture q = 0 + U(-q_noise, q_noise) rad (0.01); backend "plugin" or
    "cosim" (default: the plugin where it loads).

    Seeding: ``reset(seed=s)`` seeds the environment's generator, from which
    each episode draws F_c and its start. ``copy.copy``, ``copy.deepcopy``
    and pickling give an independent environment that continues bitwise
    like the original.
    """

    metadata: dict[str, Any] = {"render_modes": [], "render_fps": 100.0}  # noqa: RUF012

    def __init__(self, f_c: float | tuple[float, float] = 20.0, force_range: tuple[float, float] = (-400.0, 400.0),
                 stiffness_range: tuple[float, float] = (1.0e3, 3.0e4), control_per_step: int = 10,
                 dt_control: float = 1e-3, max_episode_steps: int | None = 200, q_noise: float = 0.01,
                 error_scale: float = 10.0, action_cost: float = 1e-3, termination_penalty: float = 100.0,
                 backend: str | None = None, render_mode: str | None = None) -> None:
        if render_mode is not None:
            raise InputError(f"argument render_mode = {render_mode!r} is invalid: ArmPress-v0 renders nothing")
        lo_f, hi_f = (f_c, f_c) if isinstance(f_c, (int, float)) else f_c
        if not (0.0 < lo_f <= hi_f <= 200.0):
            raise InputError(f"argument f_c = {f_c!r} is invalid: must be a force or a range within (0, 200] N")
        for name, (lo, hi) in (("force_range", force_range), ("stiffness_range", stiffness_range)):
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise InputError(f"argument {name} = {(lo, hi)!r} is invalid: must be finite with lo < hi")
        if stiffness_range[0] < 0.0:
            raise InputError(f"argument stiffness_range = {stiffness_range!r} is invalid: must be >= 0 N/m")
        if not (isinstance(control_per_step, int) and 1 <= control_per_step <= 1000):
            raise InputError(f"argument control_per_step = {control_per_step!r} is invalid: must be an int in "
                             "[1, 1000]")
        if not (1e-4 <= dt_control <= 0.1):
            raise InputError(f"argument dt_control = {dt_control!r} is invalid: must be within [1e-4, 0.1] s")
        if max_episode_steps is not None and not (isinstance(max_episode_steps, int) and max_episode_steps >= 1):
            raise InputError(f"argument max_episode_steps = {max_episode_steps!r} is invalid: must be an int >= 1 "
                             "or None")
        if not (0.0 <= q_noise <= 0.1):
            raise InputError(f"argument q_noise = {q_noise!r} is invalid: must be within [0, 0.1] rad")
        if not (1e-9 <= error_scale <= 1e9):
            raise InputError(f"argument error_scale = {error_scale!r} is invalid: must be within [1e-9, 1e9] N")
        from ..mujoco_cosim import plugin_available

        self.backend = backend or ("plugin" if plugin_available() else "cosim")
        self.params = ActuatorParams()
        self.model, self.data, self.cylinders = arm.build(self.backend, self.params, dt_control)
        self.options: dict[str, Any] = {"f_c": (lo_f, hi_f), "force_range": tuple(force_range),
                        "stiffness_range": tuple(stiffness_range), "control_per_step": control_per_step,
                        "dt_control": dt_control, "max_episode_steps": max_episode_steps, "q_noise": q_noise,
                        "error_scale": error_scale, "action_cost": action_cost,
                        "termination_penalty": termination_penalty}
        self.substeps = max(1, round(dt_control / self.model.opt.timestep))
        self.smc = [SlidingModeController(self.params) for _ in self.cylinders]
        self.observation_space = spaces.Box(-10.0, 10.0, shape=(OBS_DIM,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)
        self.render_mode = None
        self._site = self.model.site("tip").id
        self._x0 = 0.0
        self._f_c = lo_f
        self._steps = 0
        self._done = True
        self._init_state = self._full_state()

    # ---- state: MuJoCo's integration state (physics, plugin state, warm start, controls) plus the co-simulated
    # chambers (the plugin's are in MuJoCo's act and plugin state)
    def _full_state(self) -> tuple[NDArray[np.float64], list[Any]]:
        import mujoco

        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        st = np.empty(mujoco.mj_stateSize(self.model, spec))
        mujoco.mj_getState(self.model, self.data, st, spec)
        extra = [(copy.deepcopy(c.chambers), c.force, c.area) for c in self.cylinders] \
            if self.backend == "cosim" else []
        return st, extra

    def _set_full_state(self, state: tuple[NDArray[np.float64], list[Any]]) -> None:
        import mujoco

        st, extra = state
        mujoco.mj_resetData(self.model, self.data)
        mujoco.mj_setState(self.model, self.data, st, mujoco.mjtState.mjSTATE_INTEGRATION)
        for c, (ch, force, area) in zip(self.cylinders, extra, strict=False):
            c.chambers, c.force, c.area = copy.deepcopy(ch), force, area
        mujoco.mj_forward(self.model, self.data)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[ObsType, dict[str, Any]]:
        """Start an episode: F_c and the start posture drawn; returns (observation, {})."""
        import mujoco

        if options:
            raise InputError(f"argument options = {options!r} is invalid: ArmPress-v0's reset takes no options")
        super().reset(seed=seed)
        self._set_full_state(self._init_state)
        qn = self.options["q_noise"]
        self.data.qpos[:] = self.np_random.uniform(-qn, qn, size=self.model.nq)
        lo, hi = self.options["f_c"]
        self._f_c = float(self.np_random.uniform(lo, hi)) if hi > lo else lo
        self.smc = [SlidingModeController(self.params) for _ in self.cylinders]
        mujoco.mj_forward(self.model, self.data)
        self._x0 = float(self.data.site_xpos[self._site][0])
        self._steps = 0
        self._done = False
        return self._observe(), {}

    def _reads(self) -> list[dict[str, float]]:
        return [c.read(self.model, self.data) for c in self.cylinders]

    def _observe(self) -> ObsType:
        d, p = self.data, self.params
        site = d.site_xpos[self._site]
        obs = [*d.qpos[:2], *(d.qvel[:2] / 5.0), (site[0] - self._x0) / 0.1, site[2] / 0.05,
               arm.tip_contact_force(self.model, d) / 100.0, self._f_c / 100.0]
        for r in self._reads():
            obs += [r["p_a"] / p.p_supply, r["p_b"] / p.p_supply, r["force"] / 400.0]
        return np.clip(np.nan_to_num(np.array(obs, dtype=np.float64), nan=10.0), -10.0, 10.0).astype(np.float32)

    def demands(self, action: NDArray[Any] | Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The action as (F_d per cylinder N, K_d per cylinder N/m)."""
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(4), -1.0, 1.0)
        (flo, fhi), (klo, khi) = self.options["force_range"], self.options["stiffness_range"]
        return flo + (a[:2] + 1.0) * 0.5 * (fhi - flo), klo + (a[2:] + 1.0) * 0.5 * (khi - klo)

    def step(self, action: ActType) -> tuple[ObsType, SupportsFloat, bool, bool, dict[str, Any]]:
        """One agent step: (observation, reward, terminated, truncated, info)."""
        import mujoco

        from ..mujoco_cosim import cosim_steps

        if self._done:
            raise InputError("ArmPress-v0: step() after the episode ended; call reset()")
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (4,) or not np.all(np.isfinite(a)):
            raise InputError(f"argument action = {action!r} is invalid: must be 4 finite numbers")
        f_d, k_d = self.demands(a)
        m, d = self.model, self.data
        bad = False
        for _ in range(self.options["control_per_step"]):
            if self.backend == "plugin":
                for c, fd, kd in zip(self.cylinders, f_d, k_d, strict=True):
                    d.ctrl[m.actuator(c.name).id] = fd
                    d.ctrl[m.actuator(c.name + "_b").id] = kd
                mujoco.mj_step(m, d, nstep=self.substeps)
            else:
                try:
                    for c, ctl, r, fd, kd in zip(self.cylinders, self.smc, self._reads(), f_d, k_d, strict=True):
                        c.area = ctl.step((r["x"], r["v"], r["p_a"], r["p_b"]), float(fd), 0.0, float(kd))
                    cosim_steps(mujoco, m, d, self.cylinders, self.substeps)
                except InputError:   # a piston left its cylinder, or the integration diverged
                    bad = True
                    break
        reads = self._reads()
        half = 0.5 * self.params.stroke
        bad = bad or not np.all(np.isfinite(d.qpos)) or any(abs(r["x"]) >= half for r in reads)
        f_env = arm.tip_contact_force(m, d)
        o = self.options
        reward = -((f_env - self._f_c) / o["error_scale"]) ** 2 - o["action_cost"] * float(np.dot(a, a)) / 2.0
        if bad:
            reward -= o["termination_penalty"]
        self._steps += 1
        truncated = o["max_episode_steps"] is not None and self._steps >= o["max_episode_steps"]
        self._done = bad or truncated
        info = {"f_env": f_env, "f_c": self._f_c, "f_d": f_d, "k_d": k_d}
        return self._observe(), float(reward), bool(bad), bool(truncated and not bad), info

    def __getstate__(self) -> dict[str, Any]:
        # MuJoCo's model and data go as the options that rebuild them plus the full physics state
        st = {k: v for k, v in self.__dict__.items() if k not in ("model", "data", "cylinders", "_init_state")}
        st["_physics"] = self._full_state()
        st["_init"] = self._init_state
        return st

    def __setstate__(self, st: dict[str, Any]) -> None:
        physics, init = st.pop("_physics"), st.pop("_init")
        self.__dict__.update(st)
        self.model, self.data, self.cylinders = arm.build(self.backend, self.params, self.options["dt_control"])
        self._init_state = init
        self._set_full_state(physics)

    def __copy__(self) -> ArmPressEnv:
        """An independent copy (as ``copy.deepcopy``)."""
        return copy.deepcopy(self)

    def __deepcopy__(self, memo: dict[int, Any]) -> ArmPressEnv:
        new = ArmPressEnv.__new__(ArmPressEnv)
        new.__setstate__(copy.deepcopy(self.__getstate__(), memo))
        return new


def registered_arm_press(**options: Any) -> ArmPressEnv:
    """``gymnasium.make("pneuctl/ArmPress-v0")``'s entry point: an
    :class:`ArmPressEnv` with no step limit of its own (``make``'s TimeLimit
    wrapper truncates)."""
    kw: dict[str, Any] = {"max_episode_steps": None, **options}
    return ArmPressEnv(**kw)
