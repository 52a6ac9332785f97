"""The vector environments: ``CylinderVectorEnv`` and
``ForceStiffnessVectorEnv``, gymnasium ``VectorEnv`` subclasses whose step
is one Rust call over all environments (GIL released, rayon across cores).
"""

from __future__ import annotations

import copy
from typing import Any, ClassVar, Self

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from .. import _core
from .._core import EnvBatch
from . import _config
from ._render import History, frame, record

_MODES: dict[AutoresetMode, _config.Autoreset] = {
    AutoresetMode.NEXT_STEP: "next_step",
    AutoresetMode.SAME_STEP: "same_step",
    AutoresetMode.DISABLED: "disabled",
}
# Flag bits of EnvBatch.step.
_END_STOP, _DIVERGED = 1, 2


def _mode(mode: AutoresetMode | str) -> AutoresetMode:
    if isinstance(mode, AutoresetMode):
        return mode
    for m, name in _MODES.items():
        if mode in (name, m.value):
            return m
    raise _core.InputError(
        f"argument autoreset_mode = {mode!r} is invalid: must be an AutoresetMode or one of "
        f"{', '.join(repr(n) for n in _MODES.values())}")


class _PneuctlVectorEnv(gymnasium.vector.VectorEnv[NDArray[np.float32], NDArray[np.float32], NDArray[Any]]):
    """What both vector environments share."""

    _kind: ClassVar[_config.Kind]

    def __init__(self, num_envs: int, *, autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                 render_mode: str | None = None, **options: Any) -> None:
        mode = _mode(autoreset_mode)
        if render_mode is not None and render_mode != "rgb_array":
            raise _core.InputError(f"argument render_mode = {render_mode!r} is invalid: must be None or 'rgb_array'")
        _config.check_option_names(options, type(self).__name__)
        self._core = _config.make_batch(self._kind, num_envs, _MODES[mode], **options)
        self._contact = options.get("task", "position") == "contact"
        self.num_envs = self._core.num_envs
        self.metadata = {"autoreset_mode": mode, "render_modes": ["rgb_array"],
                         "render_fps": 1.0 / _config.agent_step(self._kind, options)}
        self.render_mode = render_mode
        low, high = _config.obs_box(self._core.obs_dim)
        self.single_observation_space = spaces.Box(low, high, dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._seeded = np.zeros(self.num_envs, dtype=np.bool_)
        self._history = History() if render_mode is not None else None

    @property
    def autoreset_mode(self) -> AutoresetMode:
        """The gymnasium autoreset mode (``metadata["autoreset_mode"]``)."""
        mode: AutoresetMode = self.metadata["autoreset_mode"]
        return mode

    def reset(self, *, seed: int | list[int | None] | None = None,
              options: dict[str, Any] | None = None) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Reset every environment (or those of ``options["reset_mask"]``, a
        bool (num_envs,) array). ``seed``: None, an int s (environment i gets
        s + i, as SyncVectorEnv does), or a list of int | None per
        environment. Returns (observations (num_envs, obs_dim), {})."""
        opts = _config.check_options(options, ("reset_mask",))
        n = self.num_envs
        if seed is None or (isinstance(seed, (int, np.integer)) and not isinstance(seed, bool)):
            base = _config.check_seed(seed)
            if base is not None and base + n > 2**64:
                raise _core.InputError(f"argument seed = {base} is invalid: seed + num_envs must be <= 2**64")
            seeds: list[int | None] = [None if base is None else base + i for i in range(n)]
            super().reset(seed=base)
        elif isinstance(seed, (list, tuple)):
            if len(seed) != n:
                raise _core.InputError(f"argument 'seed': expected {n} seeds (one per environment), got {len(seed)}")
            seeds = [_config.check_seed(s, f"seed[{i}]") for i, s in enumerate(seed)]
        else:
            raise _core.PneuctlTypeError(f"argument 'seed': expected an int, a list or None, got {type(seed).__name__}")
        mask = opts.get("reset_mask")
        if mask is not None:
            mask = np.asarray(mask)
            if mask.shape != (n,) or mask.dtype != np.bool_ or not mask.any():
                raise _core.InputError(
                    f"argument options['reset_mask']: expected a bool array of shape ({n},) with a True entry")
        chosen = np.ones(n, dtype=np.bool_) if mask is None else mask
        for i in np.flatnonzero(chosen & ~self._seeded):
            if seeds[i] is None:
                seeds[i] = _config.random_seed(self.np_random)
        obs = self._core.reset(seeds, mask)
        self._seeded |= chosen
        if self._history is not None and chosen[0]:
            self._history.clear()
            self._record()
        return obs, {}

    def step(self, actions: NDArray[np.float32]) -> tuple[
            NDArray[np.float32], NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_], dict[str, Any]]:
        """One step of every environment, in one Rust call. Returns
        (observations, rewards, terminations, truncations, infos), the infos
        batched as SyncVectorEnv batches the single envs': "end_stop" and
        "diverged" (bool arrays, with their "_" masks) when an environment
        ended so; with same-step autoreset "final_obs" (an object array of
        the last observations) and "final_info" (those flags) for the
        environments whose episode ended."""
        obs, reward, terminated, truncated, flags, final_obs = self._core.step(actions)
        infos: dict[str, Any] = {}
        same_step = self.autoreset_mode == AutoresetMode.SAME_STEP
        done = terminated | truncated
        if flags.any():
            # As SyncVectorEnv batches the single envs' infos: with same-step
            # autoreset the ending step's info goes to "final_info" (the
            # top level holds the new episode's reset info, empty).
            target: dict[str, Any] = {}
            for name, bit in (("end_stop", _END_STOP), ("diverged", _DIVERGED)):
                hit = (flags & bit) != 0
                if hit.any():
                    target[name], target[f"_{name}"] = hit, hit.copy()
            if not same_step:
                infos.update(target)
            elif target:
                infos["final_info"] = target
        if same_step and done.any():
            fo = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(done):
                fo[i] = final_obs[i]
            infos["final_obs"], infos["_final_obs"] = fo, done
            infos.setdefault("final_info", {})
            infos["_final_info"] = done.copy()
        if self._history is not None:
            self._record()
        return obs, reward, terminated, truncated, infos

    def _record(self) -> None:
        assert self._history is not None
        record(self._history, self._core, 0, self._contact)

    def __copy__(self) -> Self:
        """An independent copy (as ``copy.deepcopy``): a shallow one would
        share the Rust engine, and the two would step the same plants."""
        return copy.deepcopy(self)

    def render(self) -> tuple[NDArray[np.uint8], ...] | None:
        """Environment 0's frame (as the single environment draws it), in a
        1-tuple; None without a render mode."""
        if self._history is None:
            return None
        return (frame(self._history, self._core, 0, self._contact),)

    @property
    def batch(self) -> EnvBatch:
        """The Rust engine: ``plant_state(i)``, ``reference(i)``,
        ``demand(i)``, ``episode(i)`` show environment i's true state."""
        return self._core


class CylinderVectorEnv(_PneuctlVectorEnv):
    """``num_envs`` copies of :class:`pneuctl.gym.CylinderEnv` stepped in
    one Rust call (GIL released, rayon across cores), bitwise each as the
    single environment with seed s + i would step.

    Args:
        num_envs: number of environments (1 to 2**20).
        autoreset_mode: gymnasium's AutoresetMode (or its name:
            "next_step", the default, "same_step", "disabled"). NEXT_STEP:
            the step after an episode ends resets that environment (its
            action ignored, reward 0, not terminated nor truncated) and
            returns the new episode's first observation. SAME_STEP: the
            ending step resets it at once and returns the new observation,
            the last one in infos["final_obs"]. DISABLED: reset finished
            environments yourself with ``reset(options={"reset_mask": m})``;
            stepping one before raises InputError.
        render_mode: None or "rgb_array" (environment 0's frame).
        **options: the single environment's options (the domain
            randomisation draws per environment and per episode, from each
            environment's own seeded generator).
    """

    _kind = "valves"


class ForceStiffnessVectorEnv(_PneuctlVectorEnv):
    """``num_envs`` copies of :class:`pneuctl.gym.ForceStiffnessEnv` (the
    sliding-mode controller inside each) stepped in one Rust call; the
    arguments are :class:`CylinderVectorEnv`'s."""

    _kind = "force_stiffness"
