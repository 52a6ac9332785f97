"""The pneuctl.cylinder MuJoCo actuator plugin (pneuctl.mujoco): loading,
config errors, state in MjData, equivalence with pneuctl.simulate."""

from __future__ import annotations

import copy
import threading

import numpy as np
import pytest

import pneuctl as pc

mujoco = pytest.importorskip("mujoco")
pm = pytest.importorskip("pneuctl.mujoco")

P = pc.ActuatorParams()

MJCF = """
<mujoco>
  <extension><plugin plugin="pneuctl.cylinder"/></extension>
  <option timestep="1e-4" integrator="RK4" gravity="0 0 0"/>
  <worldbody>
    <body name="piston">
      <joint name="slide" type="slide" axis="1 0 0" damping="13.1"/>
      <geom type="box" size=".01 .01 .01" mass="10.43" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
  <actuator>
    <plugin name="cyl" joint="slide" plugin="pneuctl.cylinder" actdim="{actdim}" ctrlrange="-1 1" ctrllimited="true">
      {config}
    </plugin>
    <general name="cyl_b" joint="slide" gainprm="0" biasprm="0 0 0" ctrlrange="-1 1" ctrllimited="true"/>
  </actuator>
</mujoco>
"""


def mjcf(actdim: int = 2, **config: str) -> str:
    pm.load_plugin()
    cfg = "\n".join(f'<config key="{k}" value="{v}"/>' for k, v in config.items())
    return MJCF.format(actdim=actdim, config=cfg)


def slide_spec(integrator: int | None = None, mass: float = P.mass, damping: float = P.damping) -> object:
    s = mujoco.MjSpec()
    s.option.timestep = 1e-4
    s.option.gravity = [0, 0, 0]
    s.option.integrator = mujoco.mjtIntegrator.mjINT_RK4 if integrator is None else integrator
    b = s.worldbody.add_body(name="piston")
    b.add_joint(name="slide", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[1, 0, 0], damping=damping)
    b.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.01, 0.01, 0.01], mass=mass, contype=0, conaffinity=0)
    return s


def test_load_plugin_is_idempotent_and_returns_the_shipped_library() -> None:
    a = pm.load_plugin()
    assert a == pm.load_plugin()
    assert a.endswith("libpneuctl_mujoco.so")
    assert str(pm.plugin_path()) == a


def test_mjcf_with_config_compiles_and_steps() -> None:
    m = mujoco.MjModel.from_xml_string(mjcf(stroke="0.1", polytropic_n="1.2"))
    assert m.na == 2 and m.nplugin == 1
    d = mujoco.MjData(m)
    d.ctrl[:] = [0.5, -0.5]
    for _ in range(200):
        mujoco.mj_step(m, d)
    (c,) = pm.cylinders(m)
    assert c.name == "cyl" and c.companion == "cyl_b" and c.params.polytropic_n == 1.2
    r = c.read(m, d)
    assert r["p_a"] > 4e5 > r["p_b"], r  # valve a to supply, b to exhaust
    assert r["force"] > 0 and r["v"] > 0 and r["x"] == pytest.approx(float(d.qpos[0]))
    # actuator_force is RK4's last stage's until a forward pass at the new state
    mujoco.mj_forward(m, d)
    assert d.actuator_force[0] == pytest.approx(r["force"], rel=1e-12)


@pytest.mark.parametrize(("key", "value", "text"), [
    ("stroke", "-1", pc.ActuatorParams.__name__),
    ("stroke", "abc", "'stroke'"),
    ("mode", "pid", "'mode'"),
    ("valve_time_constant", "0", "valve_time_constant"),
    ("k", "1", "'k'"),
    ("bogus", "1", "bogus"),
])
def test_bad_config_is_a_compile_error_naming_the_key(key: str, value: str, text: str) -> None:
    with pytest.raises(ValueError) as e:
        mujoco.MjModel.from_xml_string(mjcf(**{key: value}))
    msg = str(e.value)
    if key == "stroke" and value == "-1":
        # The same text as the Python ActuatorParams' error.
        with pytest.raises(pc.ParameterError) as py:
            pc.ActuatorParams(stroke=-1.0)
        assert str(py.value) in msg, (msg, str(py.value))
    else:
        assert text in msg, msg


def test_wrong_actdim_says_what_to_write() -> None:
    with pytest.raises(ValueError, match='actdim="2"'):
        mujoco.MjModel.from_xml_string(mjcf(actdim=3))
    with pytest.raises(ValueError, match='actdim="4"'):
        mujoco.MjModel.from_xml_string(mjcf(actdim=2, valve_time_constant="2e-3"))


def test_missing_companion_is_an_error() -> None:
    xml = mjcf().replace('name="cyl_b"', 'name="other"')
    with pytest.raises(ValueError, match="companion"):
        mujoco.MjModel.from_xml_string(xml)


def stepped(m: object, d: object, n: int, ctrl: tuple[float, float] = (0.6, -0.3)) -> None:
    d.ctrl[:] = ctrl
    for _ in range(n):
        mujoco.mj_step(m, d)


def test_copy_data_and_get_set_state_carry_the_pneumatic_state() -> None:
    s = slide_spec()
    pm.add_cylinder(s, joint="slide", mode="force_stiffness")
    m = s.compile()
    d = mujoco.MjData(m)
    stepped(m, d, 55, ctrl=(50.0, 8000.0))
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    saved = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, saved, spec)
    d2 = copy.copy(d)  # mj_copyData
    d3 = mujoco.MjData(m)
    mujoco.mj_setState(m, d3, saved, spec)
    d3.ctrl[:] = d.ctrl
    stepped(m, d, 200, ctrl=(50.0, 8000.0))
    for other in (d2, d3):
        stepped(m, other, 200, ctrl=(50.0, 8000.0))
        np.testing.assert_array_equal(other.act, d.act)
        np.testing.assert_array_equal(other.qpos, d.qpos)
        np.testing.assert_array_equal(other.plugin_state, d.plugin_state)
    # The controller's memory is part of the state: a fresh MjData set to the act
    # and qpos alone (no plugin state) takes its next sample at another time.
    assert d.plugin_state[1] > 0


def test_a_nan_chamber_state_warns_and_resets() -> None:
    m = mujoco.MjModel.from_xml_string(mjcf())
    d = mujoco.MjData(m)
    stepped(m, d, 10)
    d.act[0] = np.nan
    mujoco.mj_step(m, d)
    (c,) = pm.cylinders(m)
    r = c.read(m, d)
    assert np.isfinite(d.act).all() and np.isfinite(d.qpos).all()
    assert r["resets"] == 1.0
    rest = pc.Plant(P).state
    # reset to the initial pressures, then one step from there
    assert abs(r["p_b"] - float(rest[3])) < 1e4


def test_add_cylinder_contract() -> None:
    s = slide_spec()
    c = pm.add_cylinder(s, joint="slide", name="cyl", params=P.replace(stroke=0.2))
    assert (c.name, c.companion, c.mode) == ("cyl", "cyl_b", "valves")
    m = s.compile()
    assert pm.cylinders(m) == [c]
    np.testing.assert_array_equal(m.actuator_ctrlrange, [[-1, 1], [-1, 1]])
    s2 = slide_spec()
    pm.add_cylinder(s2, joint="slide", mode="force_stiffness")
    m2 = s2.compile()
    f_lo, f_hi = pc.force_range(P)
    np.testing.assert_allclose(m2.actuator_ctrlrange[0], [f_lo, f_hi])
    with pytest.raises(pc.PneuctlError):
        pm.add_cylinder(slide_spec(), joint="slide", tendon="t")
    with pytest.raises(pc.PneuctlError, match="controller key"):
        pm.add_cylinder(slide_spec(), joint="slide", mode="force_stiffness", controller={"gain": 1})


def test_threads_give_the_serial_results() -> None:
    s = slide_spec()
    pm.add_cylinder(s, joint="slide")
    m = s.compile()
    ctrls = [(0.2 * k - 0.5, 0.4 - 0.1 * k) for k in range(4)]

    def run(ctrl: tuple[float, float]) -> np.ndarray:
        d = mujoco.MjData(m)
        stepped(m, d, 2000, ctrl)
        return np.concatenate([d.qpos, d.act])

    serial = [run(c) for c in ctrls]
    out: list[np.ndarray | None] = [None] * len(ctrls)

    def worker(i: int) -> None:
        out[i] = run(ctrls[i])

    ts = [threading.Thread(target=worker, args=(i,)) for i in range(len(ctrls))]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    for a, b in zip(serial, out, strict=True):
        np.testing.assert_array_equal(a, b)


def demands(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sample times, F_d (N) and K_d (N/m) per 1 ms controller sample: a
    force cosine that keeps the piston inside the stroke and Fig. 4's
    stiffness sine, held over each period (zero rates)."""
    t = np.arange(n) * 1e-3
    f_d = 30.0 * np.cos(2 * np.pi * 2.0 * t)
    k_d = 8000.0 + 2000.0 * np.sin(2 * np.pi * 0.5 * t)
    return t, f_d, k_d


def mujoco_run(integrator: int, n: int) -> dict[str, np.ndarray]:
    """The slide model with the plugin in force_stiffness mode, stepped at
    1e-4 s, 10 steps per sample; the state at each sample."""
    s = slide_spec(integrator)
    c = pm.add_cylinder(s, joint="slide", mode="force_stiffness", controller={"demand_rates": "zero"})
    m = s.compile()
    d = mujoco.MjData(m)
    _, f_d, k_d = demands(n)
    out = {k: np.empty(n) for k in ("x", "p_a", "p_b")}
    for k in range(n):
        r = c.read(m, d)
        for key in out:
            out[key][k] = r[key]
        d.ctrl[:] = [f_d[k], k_d[k]]
        for _ in range(10):
            mujoco.mj_step(m, d)
    return out


def simulate_run(n: int) -> pc.SimResult:
    t, f_d, k_d = demands(n)
    ctrl = pc.SlidingModeController(P)
    return pc.simulate(P, ctrl, duration=n * 1e-3, f_ref=pc.Reference.steps(t[1:], f_d[1:], initial=f_d[0], rise=0),
                       k_ref=pc.Reference.steps(t[1:], k_d[1:], initial=k_d[0], rise=0), dt_control=1e-3,
                       substeps=10)


def rel_diff(a: dict[str, np.ndarray], r: pc.SimResult, n: int) -> dict[str, float]:
    """Largest difference over the run, relative to the signal's range (x) or value (pressures)."""
    x = r.x[:n]
    return {"x": float(np.max(np.abs(a["x"] - x)) / np.max(np.abs(x))),
            "p_a": float(np.max(np.abs(a["p_a"] - r.p_a[:n]) / r.p_a[:n])),
            "p_b": float(np.max(np.abs(a["p_b"] - r.p_b[:n]) / r.p_b[:n]))}


def test_rk4_equals_pneuctl_simulate() -> None:
    """Table 1's mass on a slide joint with joint damping b = Table 1's
    viscous friction (Coulomb friction off on both sides: its default), RK4
    at 1e-4 s, the sliding-mode controller in the plugin at 1 kHz: MuJoCo's
    trajectory is pneuctl.simulate's to 1e-8 relative."""
    n = 1000
    r = simulate_run(n)
    assert len(r.x) >= n and np.max(np.abs(r.x)) < 0.5 * P.stroke
    a = mujoco_run(mujoco.mjtIntegrator.mjINT_RK4, n)
    diff = rel_diff(a, r, n)
    assert max(diff.values()) <= 1e-8, diff
    # and the run is not trivial: the force followed its demand
    assert np.ptp(r.x) > 0.01


def test_rollout_in_threads_equals_serial() -> None:
    from mujoco import rollout

    s = slide_spec()
    pm.add_cylinder(s, joint="slide")
    m = s.compile()
    d0 = mujoco.MjData(m)
    stepped(m, d0, 30)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    x0 = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d0, x0, spec)
    nbatch, nstep = 6, 400
    rng = np.random.default_rng(3)
    control = rng.uniform(-1, 1, size=(nbatch, 1, m.nu)).repeat(nstep, axis=1)
    serial, _ = rollout.rollout(m, mujoco.MjData(m), np.tile(x0, (nbatch, 1)), control)
    threaded, _ = rollout.rollout(m, [mujoco.MjData(m) for _ in range(3)], np.tile(x0, (nbatch, 1)), control)
    np.testing.assert_array_equal(serial, threaded)
    # and each row is what mj_step gives on its own
    d = mujoco.MjData(m)
    mujoco.mj_setState(m, d, x0, spec)
    stepped(m, d, nstep, tuple(control[2, 0]))
    last = np.empty_like(x0)
    mujoco.mj_getState(m, d, last, spec)
    np.testing.assert_array_equal(serial[2, -1], last)
    assert np.ptp(serial[:, -1, 1]) > 0  # the controls made the runs differ


def test_passive_viewer_api_imports_headless() -> None:
    import mujoco.viewer

    assert callable(mujoco.viewer.launch_passive)


def test_valve_lag_is_a_first_order_lag_in_act() -> None:
    tau = 2e-3
    s = slide_spec()
    pm.add_cylinder(s, joint="slide", valve_time_constant=tau)
    m = s.compile()
    assert m.na == 4
    d = mujoco.MjData(m)
    stepped(m, d, 20, ctrl=(1.0, -1.0))  # t = 2 ms = tau
    (c,) = pm.cylinders(m)
    r = c.read(m, d)
    expected = P.valve_area_max * (1 - np.exp(-d.time / tau))
    assert r["area_a"] == pytest.approx(expected, rel=1e-6)
    assert r["area_b"] == pytest.approx(-expected, rel=1e-6)


def test_gear_sign_and_a_hinge_lever_arm() -> None:
    # gear -1 on a slide: x = -qpos and the force pushes qpos the other way
    ends = []
    for gear in (1.0, -1.0):
        s = slide_spec()
        c = pm.add_cylinder(s, joint="slide", gear=gear)
        m = s.compile()
        d = mujoco.MjData(m)
        stepped(m, d, 300, ctrl=(0.5, -0.5))
        r = c.read(m, d)
        assert r["x"] == pytest.approx(gear * float(d.qpos[0]))
        assert r["x"] > 0 and r["force"] > 0
        ends.append(float(d.qpos[0]))
    assert ends[0] == pytest.approx(-ends[1], rel=1e-12)
    # a hinge with a 0.1 m lever arm: x = r theta, torque = r F
    s = mujoco.MjSpec()
    s.option.timestep = 1e-4
    s.option.gravity = [0, 0, 0]
    b = s.worldbody.add_body(name="arm")
    b.add_joint(name="hinge", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1])
    b.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[0, 0, 0, 0.5, 0, 0], size=[0.02, 0, 0], mass=2.0,
               contype=0, conaffinity=0)
    c = pm.add_cylinder(s, joint="hinge", gear=0.1)
    m = s.compile()
    d = mujoco.MjData(m)
    stepped(m, d, 100, ctrl=(0.5, -0.5))
    mujoco.mj_forward(m, d)
    r = c.read(m, d)
    assert r["x"] == pytest.approx(0.1 * float(d.qpos[0]))
    assert d.qfrc_actuator[0] == pytest.approx(0.1 * r["force"], rel=1e-12)


def test_load_plugin_refuses_another_mujoco_version(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(pm, "_loaded", None)
    monkeypatch.setattr(mujoco, "__version__", "3.4.0")
    with pytest.raises(pm.MujocoUnavailableError, match=r"3\.4\.0.*mujoco==3\.3\.7"):
        pm.load_plugin()
    assert issubclass(pm.MujocoUnavailableError, ImportError)
    assert issubclass(pm.MujocoUnavailableError, pc.PneuctlError)


def test_without_mujoco_the_error_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    import sys

    monkeypatch.setitem(sys.modules, "mujoco", None)
    with pytest.raises(ImportError, match=r'pip install "pneuctl\[mujoco\]"'):
        pm.load_plugin()
