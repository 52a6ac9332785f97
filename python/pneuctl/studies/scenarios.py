"""The paper's experiments (Sec. VII, Figs. 4-8), reproduced in simulation,
plus a robustness variant; :mod:`pneuctl.studies.reproduce` runs them and
writes plots and a summary. Stiffness demands are chosen inside the feasible band (docs/model.md)
along the reference trajectory.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from .. import _core
from .._core import ActuatorParams, Reference, Sensors, SlidingModeController
from ..physics import stiffness
from ..plotting import plot_result
from ..sim import SimResult, simulate

__all__ = ["SCENARIOS", "Scenario", "run_scenario"]

#: Metrics are taken after this settling time, s.
SKIP = 1.0


#: The controller's allocation modes.
Mode = Literal["track", "max_stiffness", "min_stiffness"]


@dataclass(frozen=True)
class Scenario:
    """One experiment: references, mode and plant/model parameters."""

    name: str
    title: str
    x_ref: Reference
    k_ref: Reference | None
    mode: Mode = "track"
    duration: float = 6.0
    plant: dict[str, float] = field(default_factory=dict)
    model: dict[str, float] = field(default_factory=dict)
    dt_control: float = 1e-3
    substeps: int = 10
    #: keyword arguments of pneuctl.Sensors (None: the controller sees the true state)
    sensors: dict[str, Any] | None = None
    #: valve spool lag, s (None: ideal valves)
    valve_time_constant: float | None = None
    #: what a reader of the figure should know, printed under it
    note: str = ""
    #: times of the true steps in x_d and in K_d, s (their response times are measured and printed)
    x_steps: tuple[float, ...] = ()
    k_steps: tuple[float, ...] = ()

    def params(self) -> tuple[ActuatorParams, ActuatorParams]:
        """(plant parameters, controller model parameters)."""
        return ActuatorParams(**self.plant), ActuatorParams(**self.model)


_SINE_X = Reference.sine(0.04, 0.5)
#: A bench's measurement chain (as in the contact study): noisy, quantized
#: pressure transducers, a 1 µm encoder with a filtered-difference velocity,
#: one sample of computation delay.
BENCH_SENSORS: dict[str, Any] = {"pressure_noise": 200.0, "pressure_resolution": 50.0, "encoder_resolution": 1e-6,
                                 "velocity_cutoff": 200.0, "delay": True, "seed": 1}
BENCH_VALVE_TAU = 1.6e-3
# Fig. 5: the band's floor peaks at the stroke ends (twice per motion period,
# i.e. at 4 Hz), so the 4 Hz stiffness sine is phased to peak there too.
_FIG5_K = Reference.sine(3000.0, 4.0, offset=9000.0, phase=-math.pi / 2)
# Fig. 6's step times, s: between samples.
_FIG6_X_STEPS = (1.0005, 3.0005, 5.0005)
_FIG6_K_STEPS = (2.0005, 4.0005)

SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in [
        Scenario("fig4", "Fig. 4: x_d sine 0.5 Hz, K_d sine 0.5 Hz", _SINE_X,
                 Reference.sine(3000.0, 0.5, offset=8000.0)),
        Scenario("fig5", "Fig. 5: x_d sine 2 Hz, K_d sine 4 Hz", Reference.sine(0.04, 2.0), _FIG5_K),
        # True steps (rise 0): the PD loop sees a jump of x_d with zero derivatives and answers with its
        # critically damped response e(t) = e0 (1 + λt) exp(-λt) (settles to 2 % in ~0.3 s at λ = 20);
        # the stiffness steps go straight to the sliding-mode law. The step times sit between samples.
        Scenario("fig6", "Fig. 6: true steps in x_d and K_d",
                 Reference.steps(list(_FIG6_X_STEPS), [0.02, -0.02, 0.0], rise=0.0),
                 Reference.steps(list(_FIG6_K_STEPS), [10000.0, 5000.0], initial=6000.0, rise=0.0),
                 note="True steps: the PD loop sees x_d jump with zero derivatives, demands F_d = -M λ² e (83 N for "
                      "20 mm), and answers with its critically damped response e(t) = e0 (1 + λt) exp(-λt), λ = 20 "
                      "1/s (2 % in about 0.3 s). The stiffness steps go straight to the sliding-mode law.",
                 x_steps=_FIG6_X_STEPS, k_steps=_FIG6_K_STEPS),
        Scenario("fig7", "Fig. 7: x_d sine 0.5 Hz, force control with minimum stiffness", _SINE_X, None,
                 mode="min_stiffness"),
        Scenario("fig8", "Fig. 8: x_d sine 0.5 Hz, force control with maximum stiffness", _SINE_X, None,
                 mode="max_stiffness"),
        Scenario("robust", "Robustness: Fig. 4 on an adiabatic plant (n = 1.4), C_f -20 %, M +10 %",
                 _SINE_X, Reference.sine(3000.0, 0.5, offset=8000.0),
                 plant={"polytropic_n": 1.4, "discharge_coeff": 0.64, "mass": 10.43 * 1.1}),
        Scenario("robust_fig5", "Robustness: Fig. 5 on the same mismatched plant", Reference.sine(0.04, 2.0),
                 _FIG5_K, plant={"polytropic_n": 1.4, "discharge_coeff": 0.64, "mass": 10.43 * 1.1}),
        Scenario("fig4_bench", "Fig. 4 through a bench's sensors (noise, quantization, encoder, 1-sample delay) "
                 "and 1.6 ms valve lag", _SINE_X, Reference.sine(3000.0, 0.5, offset=8000.0),
                 sensors=BENCH_SENSORS, valve_time_constant=BENCH_VALVE_TAU),
        Scenario("fig5_bench", "Fig. 5 through the same sensors and valve lag", Reference.sine(0.04, 2.0), _FIG5_K,
                 sensors=BENCH_SENSORS, valve_time_constant=BENCH_VALVE_TAU),
    ]
}


def initial_state(sc: Scenario) -> tuple[float, float, float, float]:
    """A start consistent with the references, so that no start-up
    transient hides the tracking: the piston on x_d(0) at ẋ_d(0), the
    chamber pressures giving the force the PD loop demands there, F_d(0) =
    M ẍ_d(0) + B ẋ_d(0), and the stiffness demanded (K_d(0), or the band
    edge the min/max mode aims at), by solving (1) and (18) for p_a, p_b on
    the controller's model."""
    _, model = sc.params()
    x0, v0, a0, _ = sc.x_ref(0.0)
    f0 = model.mass * a0 + model.damping * v0
    lo, hi = _core.stiffness_band(x0, f0, model)
    k0 = {"min_stiffness": lo, "max_stiffness": hi}.get(sc.mode, sc.k_ref(0.0)[0] if sc.k_ref else 0.5 * (lo + hi))
    n = model.polytropic_n
    l_a, l_b = model.x_mid_a + x0, model.x_mid_b - x0
    fp = f0 + model.p_atm * model.area_rod
    y = (k0 / n - fp / l_a) / (1.0 / l_a + 1.0 / l_b)  # p_b A_b
    return x0, v0, (fp + y) / model.area_a, y / model.area_b


def run_scenario(sc: Scenario, controller: SlidingModeController | None = None) -> SimResult:
    """Simulate one scenario (default controller gains on its model) from
    :func:`initial_state`."""
    plant, model = sc.params()
    ctrl = controller or SlidingModeController(model, mode=sc.mode)
    sensors = None if sc.sensors is None else Sensors(**sc.sensors)
    return simulate(plant, ctrl, duration=sc.duration, x_ref=sc.x_ref, k_ref=sc.k_ref,
                    dt_control=sc.dt_control, substeps=sc.substeps, sensors=sensors,
                    valve_time_constant=sc.valve_time_constant, state=initial_state(sc))


def _follow_time(t: np.ndarray, y: np.ndarray, y_d: np.ndarray, t_step: float, tol: float = 0.05,
                 hold: float = 0.02) -> tuple[float, float]:
    """(the jump of y_d at t_step, the time after t_step until |y - y_d|
    falls within ``tol`` of that jump and stays there for ``hold`` s); nan
    when it never does before the next 0.5 s are out."""
    i = int(np.searchsorted(t, t_step))
    jump = float(y_d[i] - y_d[i - 1]) if 0 < i < len(t) else float("nan")
    if not np.isfinite(jump) or jump == 0.0:
        return jump, float("nan")
    dt = float(t[1] - t[0])
    n_hold = max(1, round(hold / dt))
    inside = np.abs(y[i:] - y_d[i:]) <= tol * abs(jump)
    for j in range(min(len(inside) - n_hold, round(0.5 / dt))):
        if inside[j:j + n_hold].all():
            return jump, float(t[i + j] - t_step)
    return jump, float("nan")


def step_response_times(sc: Scenario, r: SimResult) -> dict[str, list[float]]:
    """Response times of a scenario's true steps (measured on the run):
    ``force_jump`` (the jump of F_d at each x_d step, N) and
    ``force_follow`` (s until F is within 5 % of that jump of F_d, staying
    20 ms); ``stiffness_jump`` (N/m) and ``stiffness_settle`` (s, the same
    for K against K_d)."""
    out: dict[str, list[float]] = {"force_jump": [], "force_follow": [], "stiffness_jump": [], "stiffness_settle": []}
    for ts in sc.x_steps:
        jump, follow = _follow_time(r.t, r.f, r.f_d, ts)
        out["force_jump"].append(jump)
        out["force_follow"].append(follow)
    for ts in sc.k_steps:
        jump, settle = _follow_time(r.t, r.k, r.k_d, ts)
        out["stiffness_jump"].append(jump)
        out["stiffness_settle"].append(settle)
    return out


def step_note(sc: Scenario, r: SimResult) -> str:
    """The caption's sentence on the step responses, from the measured times
    (:func:`step_response_times`) and the sliding-mode loop's reaching rate
    k1 (N/s): a jump ΔF_d takes about |ΔF_d| / k1."""
    st = step_response_times(sc, r)
    if not st["force_jump"] and not st["stiffness_jump"]:
        return ""
    k1 = SlidingModeController(sc.params()[1], mode=sc.mode).k[0]
    parts = []
    if st["force_jump"]:
        parts.append("Measured: the force reaches F_d (within 5 % of its jump) " + ", ".join(
            f"{f * 1e3:.0f} ms after a jump of {abs(j):.0f} N" for j, f in zip(st["force_jump"], st["force_follow"],
                                                                         strict=True))
            + f", at the sliding-mode loop's reaching rate k1 = {k1 / 1e3:g} kN/s (|ΔF_d| / k1 = "
            + ", ".join(f"{abs(j) / k1 * 1e3:.0f} ms" for j in st["force_jump"]) + ")")
    if st["stiffness_jump"]:
        parts.append("the stiffness steps settle (within 5 %) in " + ", ".join(
            f"{s * 1e3:.0f} ms" for s in st["stiffness_settle"]))
    return "; ".join(parts) + "."


def scenario_metrics(sc: Scenario, r: SimResult) -> dict[str, Any]:
    """Metrics of a run (after SKIP s), with the stiffness the controller's
    model sees beside the plant's true one (they differ when n differs)."""
    m: dict[str, Any] = dict(r.metrics(SKIP))
    _, model = sc.params()
    states = np.column_stack([r.x, r.v, r.p_a, r.p_b])
    sel = r.t >= SKIP
    k_model = stiffness(states, model)
    if sc.k_ref is not None:
        ek = (k_model - r.k_d)[sel]
        m["rms_k_model_rel"] = float(np.sqrt(np.mean(ek * ek)) / np.mean(np.abs(r.k_d[sel])))
    if sc.mode != "track":
        edge = r.k_min if sc.mode == "min_stiffness" else r.k_max
        dev = (r.k / edge - 1.0)[sel]
        m["k_vs_band_edge_median"] = float(np.median(dev))
        m["k_vs_band_edge_max_abs"] = float(np.max(np.abs(dev)))
        for key in ("rms_k", "max_k", "rms_k_rel"):
            m[key] = float("nan")
    if sc.x_steps or sc.k_steps:
        m |= {f"step_{k}": v for k, v in step_response_times(sc, r).items()}
    m["duration"] = sc.duration
    return m


def plot_scenario(sc: Scenario, r: SimResult, path: Path | None = None) -> Any:
    """The scenario's figure, laid out like the paper's with an error panel
    under each quantity (see :func:`pneuctl.plotting.plot_result`): the band
    edge the min/max modes aim at, the model's stiffness beside the plant's
    when they differ (robustness), the measured signals beside the true ones
    on the bench, and a note where the stiffness leaves the band. Written
    to ``path``, or returned as a matplotlib Figure."""
    plant, model = sc.params()
    states = np.column_stack([r.x, r.v, r.p_a, r.p_b])
    k_model = stiffness(states, model) if sc.plant.get("polytropic_n", 1.0) != model.polytropic_n else None
    notes = [sc.note] if sc.note else []
    if sc.x_steps or sc.k_steps:
        notes.append(step_note(sc, r))
    if sc.mode == "max_stiffness":
        above = r.k > r.k_max * 1.001
        if np.any(above):
            over = r.p_b > plant.p_supply
            notes.append(f"K above the band {np.mean(above) * 100:.0f} % of the time, "
                         f"{np.mean(over[above]) * 100:.0f} % of it with p_b above supply (up to "
                         f"{np.max(r.p_b) / 1e3:.0f} kPa): chamber b is compressed near the stroke end and the max "
                         "mode keeps its valve shut (the band assumes p <= p_supply); the force steps where p_b falls "
                         "back through p_supply and the valve can fill it again")
    if sc.mode == "min_stiffness":
        below = r.k < r.k_min * 0.999
        if np.any(below):
            notes.append(f"K below the band {np.mean(below) * 100:.0f} % of the time: a vented chamber expands "
                         f"below atmosphere (down to {min(np.min(r.p_a), np.min(r.p_b)) / 1e3:.0f} kPa; the band "
                         "assumes p >= p_atm)")
    return plot_result(r, sc.title, path, stiffness_demand=sc.k_ref is not None and sc.mode == "track",
                band_edge={"min_stiffness": "min", "max_stiffness": "max"}.get(sc.mode), k_model=k_model,
                measured=sc.sensors is not None, notes=notes)
