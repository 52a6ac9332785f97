"""pneuctl: independent force and stiffness control of pneumatic actuators.

A Rust core models a double-acting cylinder driven by two 3-way
proportional valves (after "Independent Stiffness and Force Control of
Pneumatic Actuators for Contact Stability during Robot Manipulation"; the
model is written up in the documentation's "Model" page) and controls its
force and stiffness independently with a MIMO sliding-mode law. SI units
everywhere, pressures absolute.

Every object copies and pickles with its whole state; every long call stops
on Ctrl-C; bad input raises a subclass of :class:`PneuctlError`.
"""

from . import experiments, rt
from ._core import (
    ActuatorParams,
    Chambers,
    ContactForceLaw,
    EnvBatch,
    Fidelity,
    FidelityPlant,
    FourWayForceController,
    ImpedanceLaw,
    Plant,
    PositionController,
    Reference,
    Sensors,
    SlidingModeController,
    __version__,
    control_matrices,
    derivative,
    flow_bounds,
    force_range,
    simd_paths,
    stiffness_band,
    valve_area_for,
    valve_flow,
    wall_force,
)
from .errors import (
    InfeasibleError,
    InputError,
    InUseError,
    ParameterError,
    PneuctlError,
    PneuctlTypeError,
    PneuctlWarning,
)
from .fit import FitResult, fit
from .friction import FrictionFit, fit_friction
from .log import Log
from .native import get_cmake_dir, get_include, get_library_dir, get_pkgconfig_dir
from .physics import force, mass_flow, stiffness
from .sim import BatchResult, SimResult, simulate, simulate_batch
from .sweep import SweepResult, sweep

# ActuatorParams compares with == and != only. CPython gives a compiled type
# with a rich comparison slot all six operator wrappers, so help() showed
# __lt__ ... __ge__ as if parameters were ordered; without them `<` still
# raises TypeError (object's wrappers return NotImplemented) and help() shows
# only what the type does.
for _name in ("__lt__", "__le__", "__gt__", "__ge__"):
    if _name in ActuatorParams.__dict__:
        delattr(ActuatorParams, _name)
del _name

__all__ = [
    "ActuatorParams",
    "BatchResult",
    "Chambers",
    "ContactForceLaw",
    "EnvBatch",
    "Fidelity",
    "FidelityPlant",
    "FitResult",
    "FourWayForceController",
    "FrictionFit",
    "ImpedanceLaw",
    "InUseError",
    "InfeasibleError",
    "InputError",
    "Log",
    "ParameterError",
    "Plant",
    "PneuctlError",
    "PneuctlTypeError",
    "PneuctlWarning",
    "PositionController",
    "Reference",
    "Sensors",
    "SimResult",
    "SlidingModeController",
    "SweepResult",
    "__version__",
    "control_matrices",
    "derivative",
    "experiments",
    "fit",
    "fit_friction",
    "flow_bounds",
    "force",
    "force_range",
    "get_cmake_dir",
    "get_include",
    "get_library_dir",
    "get_pkgconfig_dir",
    "mass_flow",
    "rt",
    "simd_paths",
    "simulate",
    "simulate_batch",
    "stiffness",
    "stiffness_band",
    "sweep",
    "valve_area_for",
    "valve_flow",
    "wall_force",
]
