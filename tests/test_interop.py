"""pneuctl.interop: the python-control closed loop reproduces simulate, the
continuous plant is the model's right-hand side, and its linearisation gives
the control-affine form (21)-(29)."""

from __future__ import annotations

import re
from collections.abc import Callable

import numpy as np
import pytest

control = pytest.importorskip("control")

import pneuctl as pc  # noqa: E402
from pneuctl import interop  # noqa: E402
from pneuctl.studies.scenarios import SCENARIOS, initial_state, run_scenario  # noqa: E402

FLOORS = np.array([1e-3, 1e-3, 1e3, 1e3])  # x m, v m/s, p_a Pa, p_b Pa: relative errors above these


def rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b) / np.maximum(np.abs(b), FLOORS[:, None])))


def test_closed_loop_reproduces_simulate_for_fig4() -> None:
    sc = SCENARIOS["fig4"]
    plant, model = sc.params()
    ctrl = pc.SlidingModeController(model, mode=sc.mode)
    r = run_scenario(sc, ctrl)
    sys = interop.closed_loop_nlsys(plant, ctrl, x_ref=sc.x_ref, k_ref=sc.k_ref, dt_control=sc.dt_control,
                                    substeps=sc.substeps)
    T = np.arange(len(r.t)) * sc.dt_control
    # The scenario starts consistently with its references (scenarios.initial_state).
    resp = control.input_output_response(sys, T, 0.0, X0=list(initial_state(sc)))
    want = np.vstack([r.x, r.v, r.p_a, r.p_b])
    assert rel(resp.states, want) <= 1e-9
    # It is in fact the same arithmetic: bitwise, commands and demands included.
    assert np.array_equal(resp.states, want)
    names = list(resp.output_labels)
    for key, trace in (("area_a", r.area_a), ("area_b", r.area_b), ("F_d", r.f_d)):
        assert np.array_equal(resp.outputs[names.index(key)], trace), key
    assert np.allclose(resp.outputs[names.index("K")], r.k, rtol=1e-12)


def test_closed_loop_with_valve_lag_wall_and_force_control() -> None:
    p = pc.ActuatorParams()
    ctrl = pc.SlidingModeController(p, mode="max_stiffness")
    wall = (0.005, 1e5, 2 * 0.1 * np.sqrt(1e5 * p.mass))
    f_ref = pc.Reference.steps([0.05], [40.0], initial=10.0)
    kw = {"wall": wall, "valve_time_constant": 1.6e-3}
    r = pc.simulate(p, ctrl, duration=0.3, f_ref=f_ref, **kw)
    sys = interop.closed_loop_nlsys(p, ctrl, f_ref=f_ref, **kw)
    assert sys.nstates == 6
    T = np.arange(len(r.t)) * 1e-3
    resp = control.input_output_response(sys, T, 0.0, X0=[*pc.Plant(p).state, 0.0, 0.0])
    assert np.array_equal(resp.states[:4], np.vstack([r.x, r.v, r.p_a, r.p_b]))
    assert np.max(r.f_env) > 0.0, "the piston reached the wall"


def test_continuous_plant_is_the_models_right_hand_side() -> None:
    p = pc.ActuatorParams(polytropic_n=1.2)
    wall = (0.0, 1e5, 50.0)
    sys = interop.plant_nlsys(p, wall=wall, valve_time_constant=2e-3)
    x = np.array([0.002, 0.05, 3.3e5, 2.9e5, 1e-6, -2e-6])
    u = np.array([4e-6, -3e-6, 5.0])
    want = pc.derivative(tuple(x[:4]), 4e-6, -3e-6, p, 5.0, wall=wall, t=0.0, valve_time_constant=2e-3,
                         valve_area=(1e-6, -2e-6))
    assert np.array_equal(sys._rhs(0.0, x, u), want)
    y = sys._out(0.0, x, u)
    assert y[4] == pc.force(tuple(x[:4]), p) and y[5] == pc.stiffness(tuple(x[:4]), p)
    # It simulates: from rest with the valves shut nothing moves.
    resp = control.input_output_response(interop.plant_nlsys(p), [0.0, 0.01], 0.0, X0=list(pc.Plant(p).state))
    assert np.allclose(resp.states[:, -1], pc.Plant(p).state, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("n", [1.0, 1.4])
def test_linearisation_gives_the_control_affine_form(n: float) -> None:
    """Outputs (F, K) of the linearised plant: C B (per valve-fraction input)
    is B of (23), (26)-(29) times the valves' flow gains, and C f is
    T + B mdot of (21), (24)-(25), at a moving operating point."""
    p = pc.ActuatorParams(polytropic_n=n, kappa=1.4)
    sys = interop.plant_nlsys(p, valve_input="fraction")
    x0 = np.array([0.012, 0.1, 3.6e5, 3.1e5])
    u0 = np.array([0.3, -0.2, 0.0])
    lin = control.linearize(sys, x0, u0)
    t_vec, b_mat = pc.control_matrices(tuple(x0), p)
    a_max = p.valve_area_max
    mdot = np.array([pc.valve_flow(x0[2], 0.3 * a_max, p), pc.valve_flow(x0[3], -0.2 * a_max, p)])
    # d mdot / d fraction: the open port's flow gain (the flow is linear in the area on each side).
    gains = np.diag(mdot / np.array([0.3, -0.2]))
    fk = slice(4, 6)
    # Forward differences with eps = 1e-6: about 1e-4 relative error on K's row.
    np.testing.assert_allclose((lin.C @ lin.B)[fk, :2], b_mat @ gains, rtol=1e-3)
    np.testing.assert_allclose((lin.C @ sys._rhs(0.0, x0, u0))[fk], t_vec + b_mat @ mdot, rtol=1e-3)
    # No direct feedthrough; the load enters the velocity row as -1/M.
    assert np.all(lin.D == 0.0)
    assert lin.B[1, 2] == pytest.approx(-1.0 / p.mass, rel=1e-6)


def test_linearisation_with_valve_lag_has_the_lag_pole() -> None:
    p = pc.ActuatorParams()
    sys = interop.plant_nlsys(p, valve_time_constant=1.6e-3, valve_input="fraction")
    lin = control.linearize(sys, [0.0, 0.0, 3.5e5, 3.3e5, 0.0, 0.0], [0.0, 0.0, 0.0])
    assert lin.A[4, 4] == pytest.approx(-1 / 1.6e-3, rel=1e-6)
    assert lin.A[5, 5] == pytest.approx(-1 / 1.6e-3, rel=1e-6)
    assert lin.B[4, 0] == pytest.approx(p.valve_area_max / 1.6e-3, rel=1e-6)


def test_controller_system_is_the_controllers_step() -> None:
    p = pc.ActuatorParams()
    ctrl = pc.SlidingModeController(p)
    outer = pc.PositionController(p, lam=20.0)
    sys = interop.controller_nlsys(ctrl, outer, dt=1e-3)
    assert sys.dt == 1e-3 and sys.nstates == 0
    s = (0.01, 0.02, 3.4e5, 3.2e5)
    u = np.array([*s, 0.02, 0.01, 0.0, 0.0, 8000.0, 10.0])
    f_d, df_d = outer.step(s, 0.02, 0.01, 0.0, 0.0)
    want = pc.SlidingModeController(p).step(s, f_d, df_d, 8000.0, 10.0)
    y = sys._out(0.0, [], u)
    assert tuple(y[:2]) == want and tuple(y[2:]) == (f_d, df_d)
    # python-control's first guess of an interconnection's signals (zeros) gives zeros, not an error.
    assert np.all(sys._out(0.0, [], np.zeros(10)) == 0.0)


def test_bad_arguments_raise_pneuctl_errors() -> None:
    p = pc.ActuatorParams()
    ctrl = pc.SlidingModeController(p)
    with pytest.raises(pc.InputError, match="exactly one"):
        interop.closed_loop_nlsys(p, ctrl, x_ref=0.0, f_ref=1.0, k_ref=8000.0)
    with pytest.raises(pc.InputError, match="k_ref"):
        interop.closed_loop_nlsys(p, ctrl, x_ref=0.0)
    with pytest.raises(pc.InputError, match="valve_input"):
        interop.plant_nlsys(p, valve_input="percent")  # type: ignore[arg-type]
    with pytest.raises(pc.PneuctlTypeError, match="x_ref"):
        interop.closed_loop_nlsys(p, ctrl, x_ref="sine", k_ref=8000.0)  # type: ignore[arg-type]
    with pytest.raises(pc.InputError, match="dt"):
        interop.plant_dsys(p, dt=-1.0)
    with pytest.raises(pc.InputError, match="substeps"):
        interop.plant_dsys(p, substeps=0)
    with pytest.raises(pc.InputError, match="position"):
        interop.closed_loop_nlsys(p, ctrl, f_ref=10.0, k_ref=8000.0, position=pc.PositionController(p))


def test_the_closed_loops_input_is_named_f_ext_and_connects_by_that_name() -> None:
    # Its input was named u[0]: interconnect(..., connections=[["closed_loop.f_ext", ...]]) failed.
    p = pc.ActuatorParams()
    ctrl = pc.SlidingModeController(p)
    loop = interop.closed_loop_nlsys(p, ctrl, x_ref=0.0, k_ref=8000.0)
    assert list(loop.input_labels) == ["f_ext"]
    load = control.nlsys(None, lambda t, x, u, params: np.array([5.0]), inputs=0, outputs=["f"], dt=1e-3,
                         name="load")
    joined = control.interconnect([loop, load], connections=[["closed_loop.f_ext", "load.f"]],
                                  outlist=["closed_loop.x"], outputs=["x"], dt=1e-3, check_unused=False)
    T = np.arange(50) * 1e-3
    x0 = list(interop_start(p))
    got = np.asarray(control.input_output_response(joined, T, 0.0, X0=x0).outputs).reshape(-1)
    want = control.input_output_response(loop, T, 5.0, X0=x0).outputs[0]
    assert np.array_equal(got, want) and np.any(want != 0.0), "the load reached the plant"
    assert not np.array_equal(want, control.input_output_response(loop, T, 0.0, X0=x0).outputs[0])


def interop_start(p: pc.ActuatorParams) -> tuple[float, float, float, float]:
    """At rest at x = 0 with F = 0: the plant's default start."""
    return pc.Plant(p).state


def test_position_names_the_outer_loop_and_outer_is_deprecated() -> None:
    # simulate and simulate_batch take the loop as position=, the adapters took outer=.
    p = pc.ActuatorParams()
    ctrl = pc.SlidingModeController(p)
    loop = pc.PositionController(p, lam=15.0)
    u = np.array([0.01, 0.02, 3.4e5, 3.2e5, 0.02, 0.01, 0.0, 0.0, 8000.0, 10.0])
    want = interop.controller_nlsys(ctrl, position=loop)._out(0.0, [], u)
    assert np.array_equal(interop.controller_nlsys(ctrl, loop)._out(0.0, [], u), want)
    with pytest.warns(DeprecationWarning, match=r"controller_nlsys\(outer=...\) is deprecated .* position="):
        old = interop.controller_nlsys(ctrl, outer=loop)
    assert np.array_equal(old._out(0.0, [], u), want)
    T = np.arange(20) * 1e-3
    x0 = list(interop_start(p))
    new = interop.closed_loop_nlsys(p, ctrl, x_ref=0.01, k_ref=8000.0, position=loop)
    with pytest.warns(DeprecationWarning, match=r"closed_loop_nlsys\(outer=...\) is deprecated"):
        dep = interop.closed_loop_nlsys(p, ctrl, x_ref=0.01, k_ref=8000.0, outer=loop)
    assert np.array_equal(control.input_output_response(new, T, 0.0, X0=x0).outputs,
                          control.input_output_response(dep, T, 0.0, X0=x0).outputs)
    with pytest.warns(DeprecationWarning, match="outer"), pytest.raises(pc.InputError, match="once"):
        interop.closed_loop_nlsys(p, ctrl, x_ref=0.0, k_ref=8000.0, position=loop, outer=loop)


def test_every_adapter_is_typed_with_its_python_control_class() -> None:
    import typing

    for f, cls in ((interop.plant_nlsys, control.NonlinearIOSystem), (interop.plant_dsys, control.NonlinearIOSystem),
                   (interop.controller_nlsys, control.NonlinearIOSystem),
                   (interop.closed_loop_nlsys, control.InterconnectedSystem)):
        assert typing.get_type_hints(f)["return"] is cls, f.__name__
    p = pc.ActuatorParams()
    assert isinstance(interop.plant_nlsys(p), control.NonlinearIOSystem)
    assert isinstance(interop.closed_loop_nlsys(p, pc.SlidingModeController(p), f_ref=1.0, k_ref=8000.0),
                      control.InterconnectedSystem)


def test_bad_arguments_are_refused_at_the_entry_with_pneuctl_errors() -> None:
    p = pc.ActuatorParams()
    ctrl = pc.SlidingModeController(p)
    cases: list[tuple[Callable[[], object], type, str]] = [
        (lambda: interop.controller_nlsys(3.0), pc.PneuctlTypeError, "argument 'controller': expected a "
                                                                     "SlidingModeController, got float"),
        (lambda: interop.controller_nlsys(ctrl, position=3), pc.PneuctlTypeError, "argument 'position'"),
        (lambda: interop.controller_nlsys(ctrl, dt=0.0), pc.InputError, "argument dt = 0 is invalid"),
        (lambda: interop.controller_nlsys(ctrl, dt="1ms"), pc.PneuctlTypeError, "dt"),
        (lambda: interop.controller_nlsys(ctrl, name=None), pc.PneuctlTypeError, "argument 'name'"),
        (lambda: interop.plant_nlsys(p, name=1), pc.PneuctlTypeError, "argument 'name': expected a str"),
        (lambda: interop.plant_nlsys(3.0), pc.PneuctlTypeError, "argument 'params': expected ActuatorParams"),
        (lambda: interop.plant_nlsys(p, valve_input=np.array(["area", "area"])), pc.InputError,
         "argument valve_input = 'ndarray' is invalid: must be 'area' or 'fraction'"),
        (lambda: interop.plant_nlsys(p, wall="wall"), pc.PneuctlError, "wall"),
        (lambda: interop.plant_nlsys(p, valve_time_constant=-1.0), pc.PneuctlError, "valve_time_constant"),
        (lambda: interop.plant_dsys(p, substeps=2.5), pc.PneuctlTypeError, "argument 'substeps'"),
        (lambda: interop.plant_dsys(p, substeps=True), pc.PneuctlTypeError, "argument 'substeps'"),
        (lambda: interop.plant_dsys(p, wall=(0.0, -1.0, 0.0)), pc.PneuctlError, "k_env"),
        (lambda: interop.closed_loop_nlsys(p, 3.0, f_ref=1.0, k_ref=8000.0), pc.PneuctlTypeError,
         "argument 'controller'"),
        (lambda: interop.closed_loop_nlsys(1, ctrl, f_ref=1.0, k_ref=8000.0), pc.PneuctlTypeError,
         "argument 'params'"),
    ]
    for make, error, message in cases:
        with pytest.raises(error, match=re.escape(message)):
            make()
