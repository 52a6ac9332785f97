"""Pneumatic cylinders inside MuJoCo: the ``pneuctl.cylinder`` actuator plugin.

The plugin (a shared library built from ``rust/mujoco``, shipped in
``pneuctl/_mujoco/``) puts the core's chamber model (``pneuctl.Chambers``'
Eq. (3) rates and Eq. (1) force) into a MuJoCo actuator: the chamber
pressures (and, with a valve lag, the lagged valve areas) are the
actuator's activation ``act``, so MuJoCo's own integrator (Euler,
implicitfast, RK4) integrates chambers and bodies together. x and v are
the actuator's transmission length and velocity (a slide joint, a hinge
with a lever arm ``gear`` in m, a tendon).

Inputs (``ctrl``): in ``mode="valves"`` the plugin actuator's ctrl is valve
a and the companion actuator's (``name + "_b"``) valve b, each in [-1, 1]
(the signed area over valve_area_max: +1 open to supply, -1 to exhaust).
In ``mode="force_stiffness"`` they are F_d (N) and K_d (N/m), and the
sliding-mode controller runs inside the plugin at ``control_period``
(sample and hold; its memory is the plugin state).

Needs the ``mujoco`` extra: ``pip install "pneuctl[mujoco]"`` (exactly MuJoCo
3.3.7: the plugin is compiled against its headers, and another version's
mjModel/mjData layout would be read wrongly, so it is refused).
"""

from __future__ import annotations

import ctypes
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pneuctl._core import ActuatorParams, Plant, PneuctlError, force, force_range, stiffness

__all__ = [
    "MUJOCO_VERSION",
    "PLUGIN_NAME",
    "Cylinder",
    "MujocoUnavailableError",
    "add_cylinder",
    "cylinders",
    "load_plugin",
    "plugin_path",
]

#: The MuJoCo the plugin is compiled against, the only one it loads into.
MUJOCO_VERSION = "3.3.7"
#: The plugin's registered name (``<plugin plugin="pneuctl.cylinder">``).
PLUGIN_NAME = "pneuctl.cylinder"
#: Plugin state layout (see rust/mujoco/src/lib.rs): index of the reset count.
_S_RESETS = 7
#: Largest K_d the force_stiffness ctrlrange allows, N/m.
K_D_MAX = 1.0e7

_EXTRA = 'pip install "pneuctl[mujoco]"'
_lock = threading.Lock()
_loaded: str | None = None


class MujocoUnavailableError(PneuctlError, ImportError):
    """MuJoCo is not installed, or not the version the plugin is built for."""


def _mujoco() -> Any:
    try:
        import mujoco
    except ImportError as e:
        raise MujocoUnavailableError(f"pneuctl.mujoco needs MuJoCo {MUJOCO_VERSION}: {_EXTRA}") from e
    return mujoco


def plugin_path() -> Path:
    """Path of the shipped plugin library (``pneuctl/_mujoco/libpneuctl_mujoco.so``)."""
    return Path(__file__).resolve().parent / "_mujoco" / "libpneuctl_mujoco.so"


def load_plugin() -> str:
    """Load the plugin library into MuJoCo (once; later calls return at
    once) with ``mujoco.mj_loadPluginLibrary``; returns its path.

    Raises:
        MujocoUnavailableError: MuJoCo is missing or is not version
            ``MUJOCO_VERSION`` (the plugin reads mjModel/mjData through that
            version's headers; another layout would be undefined behaviour).
        PneuctlError: the library is missing from this install, or it did
            not register (the reason it gives).
    """
    global _loaded
    mj = _mujoco()
    with _lock:
        if _loaded is not None:
            return _loaded
        if mj.__version__ != MUJOCO_VERSION:
            raise MujocoUnavailableError(
                f"MuJoCo {mj.__version__} is installed, but pneuctl's plugin is compiled against MuJoCo "
                f"{MUJOCO_VERSION}'s headers (mjModel/mjData change layout between versions): "
                f'pip install "mujoco=={MUJOCO_VERSION}" (or {_EXTRA})')
        path = plugin_path()
        if not path.is_file():
            raise PneuctlError(f"the MuJoCo plugin library is missing from this install ({path}): "
                               "rebuild pneuctl (pip install .) so that it is staged")
        mj.mj_loadPluginLibrary(str(path))
        lib = ctypes.CDLL(str(path))  # the same, already loaded: its status and compiled version
        lib.pneuctl_mujoco_status.restype = ctypes.c_char_p
        status = lib.pneuctl_mujoco_status().decode()
        if status:
            raise PneuctlError(f"the plugin {PLUGIN_NAME} did not register: {status}")
        _loaded = str(path)
        return _loaded


def _num(v: float) -> str:
    return repr(float(v))


@dataclass(frozen=True)
class Cylinder:
    """One ``pneuctl.cylinder`` actuator in a model: the plugin actuator
    ``name`` and its ``companion`` (valve b / K_d), the ``mode`` and the
    chambers' ``params``."""

    name: str
    companion: str
    mode: str
    params: ActuatorParams

    def _act(self, model: Any, data: Any) -> tuple[int, list[float]]:
        mj = _mujoco()
        i = mj.mj_name2id(model, mj.mjtObj.mjOBJ_ACTUATOR, self.name)
        if i < 0:
            raise PneuctlError(f"no actuator named {self.name!r} in the model")
        adr, n = int(model.actuator_actadr[i]), int(model.actuator_actnum[i])
        act = [float(a) for a in data.act[adr:adr + n]]
        if all(a == 0.0 for a in act):
            # MuJoCo's reset leaves act zero: the plugin reads that as its initial state.
            rest = Plant(self.params).state
            act = [float(rest[2]), float(rest[3])] + [0.0] * (n - 2)
        return i, act

    def read(self, model: Any, data: Any) -> dict[str, float]:
        """The cylinder's state in ``data``: ``p_a``, ``p_b`` [Pa abs],
        ``area_a``, ``area_b`` [m^2] (the valve areas the chambers see: the
        lagged ones with a valve time constant), ``force`` [N] (Eq. (1)),
        ``stiffness`` [N/m] (Eq. (18)), ``x`` [m], ``v`` [m/s] (through the
        transmission), ``resets`` (chamber-state resets so far).
        """
        i, act = self._act(model, data)
        x, v = float(data.actuator_length[i]), float(data.actuator_velocity[i])
        p_a, p_b = act[0], act[1]
        if len(act) == 4:
            area_a, area_b = act[2], act[3]
        else:
            area_a, area_b = self._commanded(model, data, i)
        h = 0.5 * self.params.stroke
        s = (min(max(x, -h), h), v, p_a, p_b)
        pid = int(model.actuator_plugin[i])
        resets = float(data.plugin_state[int(model.plugin_stateadr[pid]) + _S_RESETS])
        return {"p_a": p_a, "p_b": p_b, "area_a": area_a, "area_b": area_b, "force": force(s, self.params),
                "stiffness": stiffness(s, self.params), "x": x, "v": v, "resets": resets}

    def _commanded(self, model: Any, data: Any, i: int) -> tuple[float, float]:
        """The areas commanded now (ideal valves), m^2."""
        amax = self.params.valve_area_max
        if self.mode == "valves":
            mj = _mujoco()
            j = mj.mj_name2id(model, mj.mjtObj.mjOBJ_ACTUATOR, self.companion)
            return (float(min(max(data.ctrl[i], -1.0), 1.0)) * amax,
                    float(min(max(data.ctrl[j], -1.0), 1.0)) * amax)
        pid = int(model.actuator_plugin[i])
        adr = int(model.plugin_stateadr[pid])
        return float(data.plugin_state[adr + 2]), float(data.plugin_state[adr + 3])


def add_cylinder(spec: Any, *, joint: str | None = None, tendon: str | None = None, gear: float = 1.0,
                 params: ActuatorParams | None = None, mode: str = "valves", name: str = "cylinder",
                 control_period: float = 1e-3, controller: dict[str, Any] | None = None,
                 valve_time_constant: float | None = None) -> Cylinder:
    """Add a pneumatic cylinder to ``spec``: the plugin instance, the plugin
    actuator ``name`` (valve a, or F_d, on its ctrl) and the companion
    actuator ``name + "_b"`` (valve b, or K_d; a zero-gain actuator whose
    ctrl the plugin reads), on ``joint`` or ``tendon`` with transmission
    ``gear`` (a lever arm in m on a hinge). ctrlrange: [-1, 1] for valves;
    in ``mode="force_stiffness"`` the reachable force range
    ``pneuctl.force_range(params)`` (N) and [0, ``K_D_MAX``] N/m.

    ``controller`` (force_stiffness mode): the sliding-mode controller's
    options by ``SlidingModeController``'s keyword names: ``k`` (two gains),
    ``phi`` (two boundary layers), ``mode`` ("track", "max_stiffness",
    "min_stiffness"), and ``demand_rates`` ("difference": the demands'
    rates as backward differences over the period, the default; "zero").

    Raises:
        InputError-like PneuctlError: neither or both of joint/tendon, an
            unknown mode or controller key (the plugin checks the values
            when the model compiles).
    """
    mj = _mujoco()
    load_plugin()
    if (joint is None) == (tendon is None):
        raise PneuctlError("add_cylinder: give exactly one of joint= or tendon=")
    if mode not in ("valves", "force_stiffness"):
        raise PneuctlError(f'add_cylinder: mode must be "valves" or "force_stiffness", not {mode!r}')
    p = params if params is not None else ActuatorParams()
    config = {k: _num(v) for k, v in p.to_dict().items()}
    config["mode"] = mode
    config["companion"] = name + "_b"
    if valve_time_constant is not None:
        config["valve_time_constant"] = _num(valve_time_constant)
    if mode == "force_stiffness":
        config["control_period"] = _num(control_period)
        for key, value in (controller or {}).items():
            if key in ("k", "phi"):
                config[key] = " ".join(_num(x) for x in value)
            elif key == "mode":
                config["controller_mode"] = str(value)
            elif key == "demand_rates":
                config["demand_rates"] = str(value)
            else:
                raise PneuctlError(f"add_cylinder: unknown controller key {key!r} (k, phi, mode, demand_rates)")
    elif controller:
        raise PneuctlError('add_cylinder: controller= needs mode="force_stiffness"')
    trn = mj.mjtTrn.mjTRN_JOINT if joint is not None else mj.mjtTrn.mjTRN_TENDON
    target = joint if joint is not None else tendon
    if mode == "valves":
        ranges = ([-1.0, 1.0], [-1.0, 1.0])
    else:
        f_lo, f_hi = force_range(p)
        ranges = ([f_lo, f_hi], [0.0, K_D_MAX])
    spec.activate_plugin(PLUGIN_NAME)
    # A plugin instance (MjSpec's actuator-embedded plugin config is not settable in 3.3.7), then the actuator on it.
    inst = spec.add_plugin(name=name + "_plugin", plugin_name=PLUGIN_NAME, active=True)
    inst.config = config
    # dyntype "user": MuJoCo allows actdim > 1 only so; the plugin writes act_dot (MJCF's
    # <plugin actdim=...> actuator compiles to the same).
    act = spec.add_actuator(name=name, target=target, trntype=trn, gear=[gear, 0, 0, 0, 0, 0],
                            actdim=2 if valve_time_constant is None else 4, ctrlrange=ranges[0],
                            ctrllimited=True, dyntype=mj.mjtDyn.mjDYN_USER)
    act.plugin.name = inst.name
    act.plugin.plugin_name = PLUGIN_NAME
    act.plugin.active = True
    spec.add_actuator(name=name + "_b", target=target, trntype=trn, gear=[gear, 0, 0, 0, 0, 0],
                      gainprm=[0.0] * 10, biasprm=[0.0] * 10, ctrlrange=ranges[1], ctrllimited=True)
    return Cylinder(name=name, companion=name + "_b", mode=mode, params=p)


#: The plugin's config keys in its attribute order (rust/mujoco/src/lib.rs: the parameters, then these).
_OTHER_KEYS = ("mode", "companion", "valve_time_constant", "control_period", "k", "phi", "controller_mode",
               "demand_rates")


def _config(model: Any, pid: int) -> dict[str, str] | None:
    """Instance ``pid``'s config (the given keys), or None when it is not a pneuctl.cylinder."""
    keys = [f["name"] for f in ActuatorParams.fields()] + list(_OTHER_KEYS)
    adr = int(model.plugin_attradr[pid])
    end = int(model.plugin_attradr[pid + 1]) if pid + 1 < model.nplugin else len(model.plugin_attr)
    raw = bytes(model.plugin_attr[adr:end]).split(b"\0")
    if len(raw) < len(keys):
        return None
    values = dict(zip(keys, (r.decode() for r in raw), strict=False))
    if values["mode"] not in ("", "valves", "force_stiffness"):
        return None
    return {k: v for k, v in values.items() if v}


def cylinders(model: Any) -> list[Cylinder]:
    """The ``pneuctl.cylinder`` actuators of a compiled model."""
    mj = _mujoco()
    out = []
    for i in range(model.nu):
        pid = int(model.actuator_plugin[i])
        cfg = _config(model, pid) if pid >= 0 else None
        if cfg is None:
            continue
        name = mj.mj_id2name(model, mj.mjtObj.mjOBJ_ACTUATOR, i) or ""
        fields = {f["name"] for f in ActuatorParams.fields()}
        params = ActuatorParams(**{k: float(v) for k, v in cfg.items() if k in fields})
        out.append(Cylinder(name=name, companion=cfg.get("companion", name + "_b"), mode=cfg.get("mode", "valves"),
                            params=params))
    return out
