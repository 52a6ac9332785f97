"""The single environments: ``CylinderEnv`` ("pneuctl/Cylinder-v0") and
``ForceStiffnessEnv`` ("pneuctl/ForceStiffness-v0").

Each is a batch of one of the Rust engine (:class:`pneuctl.EnvBatch`),
so a step is one call into Rust, and a vector environment of N steps bitwise
like N of these.
"""

from __future__ import annotations

import copy
from typing import Any, ClassVar, Self, SupportsFloat

import gymnasium
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from .. import _core
from .._core import EnvBatch
from . import _config
from ._render import History, frame, record

ObsType = NDArray[np.float32]
ActType = NDArray[np.float32]

_OPTIONS_DOC = """
    Options (keywords; SI units):
        params (ActuatorParams): the plant (default: Table 1).
        task: "position" (track x_d(t)) or "contact" (press on a wall with F_c).
        reference: the position reference: "fig4" (0.04 sin(2 pi 0.5 t) m,
            the default), "random" (a smooth reference per episode: three
            sines, amplitudes adding up to reference_amplitude m, frequencies
            uniform in reference_freq Hz, random phases), a
            pneuctl.Reference or a number.
        x_wall, k_env, zeta_env: the contact task's wall, at x_wall m (0),
            K_env N/m (1e5), damping B_env = 2 zeta_env sqrt(K_env M) (0.1).
        f_c: contact force F_c, N (50), or a range (lo, hi) drawn per episode.
        initial_x: start position at rest with F = 0, m, or a range drawn per
            episode (default 0; -0.02 for contact).
        dt_control: controller period, s (1e-3); substeps: RK4 steps per
            period (10).
        max_episode_steps: truncation, in agent steps (default 2 s: 2000
            steps, 200 for ForceStiffness); None: no limit of its own.
            ``gymnasium.make`` registers the default as the id's
            ``max_episode_steps``: its TimeLimit wrapper truncates (at
            ``make(id, max_episode_steps=n)``'s n if given) and the
            environment it builds has no limit of its own, so the two
            never disagree; ``gymnasium.make_vec`` passes the limit to the
            vector environment.
        sensors (pneuctl.Sensors): measure through them (noise seeded per
            episode from the environment's generator); default exact.
        valve_time_constant: valve spool lag tau, s (default ideal valves).
        randomize: domain randomisation, {name: (lo, hi)} drawn uniformly per
            episode, names "mass", "damping", "coulomb_friction",
            "discharge_coeff", "valve_time_constant" and (contact) "k_env"
            (log-uniform).
        error_scale: e_s of the reward, m (0.01) or N for contact (10),
            within [1e-9, 1e9] (1 nm or 1 nN at least: the error is
            divided by it).
        action_cost: c of the reward (1e-3); termination_penalty: taken off
            at a termination (100).
        simd: how a vector environment steps its plants: "scalar" (one at
            a time) or a SIMD path ("sse2", "avx2", "avx512": groups of
            environments side by side in lanes); default the widest this
            CPU has (pneuctl.simd_paths()). Every path gives the same
            results, bit for bit. A single environment steps alone.

    Observation (float32, each entry clipped to [-10, 10]): measured
    x/(L/2), v/(0.5 m/s), p_a/p_supply, p_b/p_supply, load cell F_env/(100 N),
    then the reference and its rate: x_d/(L/2), (dx_d/dt)/(0.5 m/s); or
    F_c/(100 N), 0.

    Reward per step, at the sample that ends it: -(e/e_s)^2 - c |a|^2/2 with
    e = x - x_d (position) or F_env - F_c (contact; the true wall force),
    minus termination_penalty when the episode terminates. Terminated: the
    piston touches an end stop (|x| >= L/2; info["end_stop"]) or the
    integration diverges (info["diverged"]). Truncated: after
    max_episode_steps steps. Stepping a finished episode without reset
    raises InputError.

    Seeding: ``reset(seed=s)`` seeds the environment's own generator
    (xoshiro256++, in Rust), from which every episode draws its randomised
    parameters, reference, start and sensor noise seed; ``reset()`` draws
    the next episode from it. The same seed gives the same episodes bit for
    bit, alone or inside a vector environment.

    ``render()`` (render_mode="rgb_array") draws the cylinder (chambers
    shaded by pressure, the reference, the wall) over the traces of the
    tracked quantity and its reference, as a (360, 480, 3) uint8 image.
    One frame per step: ``metadata["render_fps"]`` is the step rate (1000
    frames per simulated second at the default 1 ms step, 100 for
    ForceStiffness), so a video recorded with it (gymnasium's
    RecordVideo) plays in real time.

    ``copy.copy`` and ``copy.deepcopy`` both give an independent copy (its
    own engine, generator and render history) that continues bitwise like
    the original; so does pickling.
"""


class _PneuctlEnv(gymnasium.Env[ObsType, ActType]):
    """What both single environments share."""

    # gymnasium declares metadata an instance attribute (not a ClassVar) on
    # Env; each instance sets its own render_fps (its step rate).
    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 1000.0}  # noqa: RUF012
    _kind: ClassVar[_config.Kind]

    def __init__(self, render_mode: str | None = None, **options: Any) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise _core.InputError(f"argument render_mode = {render_mode!r} is invalid: must be None or 'rgb_array'")
        _config.check_option_names(options, type(self).__name__)
        self._core = _config.make_batch(self._kind, 1, "disabled", **options)
        self._contact = options.get("task") == "contact"  # a str by now: the batch took it
        self.metadata = {**self.metadata, "render_fps": 1.0 / _config.agent_step(self._kind, options)}
        low, high = _config.obs_box(self._core.obs_dim)
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.render_mode = render_mode
        self._seeded = False
        self._history = History() if render_mode is not None else None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[ObsType, dict[str, Any]]:
        """Start an episode (see the class docstring for seeding); ``options``
        takes no keys. Returns (observation, {})."""
        seed = _config.check_seed(seed)
        _config.check_options(options)
        super().reset(seed=seed)
        if seed is None and not self._seeded:
            seed = _config.random_seed(self.np_random)
        obs = self._core.reset_one(seed)
        self._seeded = True
        if self._history is not None:
            self._history.clear()
            self._record()
        return obs, {}

    def step(self, action: ActType) -> tuple[ObsType, SupportsFloat, bool, bool, dict[str, Any]]:
        """One agent step (see the class docstring): (observation, reward,
        terminated, truncated, info)."""
        out = self._core.step_one(action)
        if self._history is not None:
            self._record()
        return out

    def _record(self) -> None:
        assert self._history is not None
        record(self._history, self._core, 0, self._contact)

    def __copy__(self) -> Self:
        """An independent copy (as ``copy.deepcopy``): a shallow one would
        share the Rust engine, and the two would step one plant."""
        return copy.deepcopy(self)

    def render(self) -> NDArray[np.uint8] | None:
        """The frame (render_mode "rgb_array"), or None without a render mode."""
        if self.render_mode is None or self._history is None:
            return None
        return frame(self._history, self._core, 0, self._contact)

    @property
    def batch(self) -> EnvBatch:
        """The Rust engine (a batch of one): its ``plant_state(0)``,
        ``reference(0)``, ``demand(0)`` and ``episode(0)`` show the true state."""
        return self._core


class CylinderEnv(_PneuctlEnv):
    __doc__ = (
        """The cylinder driven through its two 3-way valves ("pneuctl/Cylinder-v0").

    Action: the two signed valve areas normalised, a in [-1, 1]^2 (float32
    or any real pair; clipped), A_v = a valve_area_max, held over the
    controller period dt_control (1 kHz by default) while the plant takes
    ``substeps`` RK4 steps. One step = one controller period.
"""
        + _OPTIONS_DOC
    )

    _kind = "valves"


class ForceStiffnessEnv(_PneuctlEnv):
    __doc__ = (
        """An outer policy on top of the paper's controller ("pneuctl/ForceStiffness-v0").

    Action: the force and stiffness demands (F_d, K_d) of the sliding-mode
    controller of Eqs. (30)-(32) (mode "track"), a in [-1, 1]^2 mapped onto
    ``force_range`` (N, default (-300, 300)) and ``stiffness_range`` (N/m,
    default (3000, 12000)) and held (dF_d = dK_d = 0); or, with
    ``action="rate"``, their rates a force_rate N/s (5e3) and
    a stiffness_rate N/(m s) (1e5), integrated inside (and told to the
    controller as Ẋ_d of (32)), the demands clipped to their ranges. The
    controller runs at dt_control, ``control_per_step`` samples (10) per
    agent step (a 100 Hz policy by default), on its own model
    (``controller``: a SlidingModeController; default one on ``params``).

    The observation gains the demands (F_d, K_d) mapped from their ranges
    onto [-1, 1] (9 entries); the action cost uses a.
"""
        + _OPTIONS_DOC
    )

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 100.0}  # noqa: RUF012
    _kind = "force_stiffness"


def registered_cylinder(**options: Any) -> CylinderEnv:
    """``gymnasium.make("pneuctl/Cylinder-v0")``'s entry point: a
    :class:`CylinderEnv` with no step limit of its own (``make``'s
    TimeLimit wrapper truncates)."""
    return CylinderEnv(**{"max_episode_steps": None, **options})


def registered_force_stiffness(**options: Any) -> ForceStiffnessEnv:
    """``gymnasium.make("pneuctl/ForceStiffness-v0")``'s entry point: a
    :class:`ForceStiffnessEnv` with no step limit of its own (``make``'s
    TimeLimit wrapper truncates)."""
    return ForceStiffnessEnv(**{"max_episode_steps": None, **options})
