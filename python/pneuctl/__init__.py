"""pneuctl: independent force and stiffness control of pneumatic actuators.

A Rust core models a double-acting cylinder driven by two 3-way
proportional valves (SPEC 1-3 of the project, after "Independent Stiffness
and Force Control of Pneumatic Actuators for Contact Stability during Robot
Manipulation") and controls its force and stiffness independently with a
MIMO sliding-mode law. SI units everywhere, pressures absolute.
"""

from ._core import (
    ActuatorParams,
    ContactForceLaw,
    FourWayForceController,
    ImpedanceLaw,
    InfeasibleError,
    InputError,
    ParameterError,
    Plant,
    PneuctlError,
    PneuctlTypeError,
    PositionController,
    Reference,
    Sensors,
    SlidingModeController,
    __version__,
    control_matrices,
    derivative,
    flow_bounds,
    force_range,
    stiffness_band,
    valve_area_for,
    valve_flow,
    wall_force,
)
from .physics import force, mass_flow, stiffness
from .sim import BatchResult, SimResult, simulate, simulate_batch

__all__ = [
    "ActuatorParams",
    "BatchResult",
    "ContactForceLaw",
    "FourWayForceController",
    "ImpedanceLaw",
    "InfeasibleError",
    "InputError",
    "ParameterError",
    "Plant",
    "PneuctlError",
    "PneuctlTypeError",
    "PositionController",
    "Reference",
    "Sensors",
    "SimResult",
    "SlidingModeController",
    "__version__",
    "control_matrices",
    "derivative",
    "flow_bounds",
    "force",
    "force_range",
    "mass_flow",
    "simulate",
    "simulate_batch",
    "stiffness",
    "stiffness_band",
    "valve_area_for",
    "valve_flow",
    "wall_force",
]
