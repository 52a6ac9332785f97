"""The options every pneuctl environment shares, turned into the Rust batch
(:class:`pneuctl.EnvBatch`) that steps it. The single environments are a
batch of one; the vector environments a batch of ``num_envs``."""

from __future__ import annotations

import enum
import inspect
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from .. import _core
from .._core import ActuatorParams, EnvBatch, Reference, Sensors, SlidingModeController

Kind = Literal["valves", "force_stiffness"]
Autoreset = Literal["next_step", "same_step", "disabled"]
Task = Literal["position", "contact"]

#: Episode length in agent steps, by kind: 2 s either way (1 kHz valve
#: commands; 100 Hz force/stiffness demands with the default control_per_step).
DEFAULT_STEPS: dict[str, int] = {"valves": 2000, "force_stiffness": 200}

#: ``max_episode_steps=None``: no limit of the environment's own, only the
#: engine's bound (1e9 steps: 11.6 days at 1 kHz); gymnasium's TimeLimit
#: wrapper truncates the environments ``gymnasium.make`` builds.
NO_LIMIT = 1_000_000_000

#: The Fig. 4 position reference: x_d = 0.04 sin(2 pi 0.5 t), m.
FIG4 = Reference.sine(0.04, 0.5)


class _Default(enum.Enum):
    """The marker of an option not given (``None`` means something else)."""

    TOKEN = 0


#: ``max_episode_steps`` not given: the kind's default (:data:`DEFAULT_STEPS`).
DEFAULT = _Default.TOKEN


def make_batch(
    kind: Kind,
    num_envs: int,
    autoreset_mode: Autoreset,
    *,
    params: ActuatorParams | None = None,
    task: Task = "position",
    reference: Reference | float | Literal["fig4", "random"] = "fig4",
    reference_amplitude: float = 0.04,
    reference_freq: tuple[float, float] = (0.1, 1.0),
    x_wall: float = 0.0,
    k_env: float = 1.0e5,
    zeta_env: float = 0.1,
    f_c: float | tuple[float, float] = 50.0,
    initial_x: float | tuple[float, float] | None = None,
    dt_control: float = 1e-3,
    substeps: int = 10,
    max_episode_steps: int | _Default | None = DEFAULT,
    sensors: Sensors | None = None,
    valve_time_constant: float | None = None,
    randomize: dict[str, float | tuple[float, float]] | None = None,
    error_scale: float | None = None,
    action_cost: float = 1e-3,
    termination_penalty: float = 100.0,
    controller: SlidingModeController | None = None,
    control_per_step: int = 10,
    action: Literal["value", "rate"] = "value",
    force_range: tuple[float, float] = (-300.0, 300.0),
    stiffness_range: tuple[float, float] = (3000.0, 12000.0),
    force_rate: float = 5.0e3,
    stiffness_rate: float = 1.0e5,
    simd: str | None = None,
) -> EnvBatch:
    """The batch of ``num_envs`` environments of ``kind`` (see the
    environments' docstrings for every option)."""
    if isinstance(reference, str) and reference == "fig4":
        reference = FIG4
    contact = isinstance(task, str) and task == "contact"  # anything else: the batch names it
    if initial_x is None:
        initial_x = -0.02 if contact else 0.0
    if error_scale is None:
        error_scale = 10.0 if contact else 0.01
    if max_episode_steps is DEFAULT:
        max_episode_steps = DEFAULT_STEPS.get(kind, 2000)
    elif max_episode_steps is None:
        max_episode_steps = NO_LIMIT
    return EnvBatch(
        params if params is not None else ActuatorParams(),
        num_envs,
        kind=kind,
        task=task,
        reference=reference,
        reference_amplitude=reference_amplitude,
        reference_freq=reference_freq,
        x_wall=x_wall,
        k_env=k_env,
        zeta_env=zeta_env,
        f_c=f_c,
        initial_x=initial_x,
        dt_control=dt_control,
        substeps=substeps,
        max_episode_steps=max_episode_steps,
        sensors=sensors,
        valve_time_constant=valve_time_constant,
        randomize=randomize,
        error_scale=error_scale,
        action_cost=action_cost,
        termination_penalty=termination_penalty,
        controller=controller,
        control_per_step=control_per_step,
        action=action,
        force_range=force_range,
        stiffness_range=stiffness_range,
        force_rate=force_rate,
        stiffness_rate=stiffness_rate,
        autoreset_mode=autoreset_mode,
        simd=simd,
    )


#: The options (keywords) of every environment, with their defaults.
OPTIONS: dict[str, Any] = {
    name: p.default for name, p in inspect.signature(make_batch).parameters.items()
    if p.kind is inspect.Parameter.KEYWORD_ONLY
}


def check_option_names(options: dict[str, Any], owner: str) -> None:
    """Refuse a keyword that is no option (PneuctlTypeError naming it, as
    Python names an unexpected keyword, with the options there are)."""
    unknown = sorted(set(options) - set(OPTIONS))
    if unknown:
        raise _core.PneuctlTypeError(
            f"{owner}() got an unexpected keyword argument {unknown[0]!r}; its options: {', '.join(OPTIONS)}")


def agent_step(kind: Kind, options: dict[str, Any]) -> float:
    """The simulated time one agent step covers, s: the controller period
    (valves), or ``control_per_step`` of them (force_stiffness)."""
    # called once the batch took the options: each is a valid number, or None for its default
    def given(name: str) -> Any:
        v = options.get(name)
        return OPTIONS[name] if v is None else v

    dt = float(given("dt_control"))
    if kind == "force_stiffness":
        dt *= int(given("control_per_step"))
    return dt


def check_seed(seed: Any, name: str = "seed") -> int | None:
    """A reset seed: None or an int within [0, 2**64) (InputError /
    PneuctlTypeError naming the argument otherwise)."""
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise _core.PneuctlTypeError(f"argument '{name}': expected an int seed or None, got {type(seed).__name__}")
    if not 0 <= int(seed) < 2**64:
        raise _core.InputError(f"argument {name} = {seed} is invalid: must be within [0, 2**64 - 1]")
    return int(seed)


def check_options(options: dict[str, Any] | None, allowed: tuple[str, ...] = ()) -> dict[str, Any]:
    """Reset options: None or a dict with only the ``allowed`` keys."""
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise _core.PneuctlTypeError(f"argument 'options': expected a dict or None, got {type(options).__name__}")
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        known = ", ".join(allowed) if allowed else "none"
        raise _core.InputError(f"argument 'options': unknown key(s) {unknown}; known: {known}")
    return options


def random_seed(rng: np.random.Generator) -> int:
    """A fresh 63-bit seed drawn from a gymnasium generator."""
    return int(rng.integers(0, 2**63))


def obs_box(dim: int) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """(low, high) of an observation of ``dim`` entries."""
    b = np.float32(EnvBatch.obs_bound)
    return np.full(dim, -b, dtype=np.float32), np.full(dim, b, dtype=np.float32)
