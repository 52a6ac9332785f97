"""The contact study against MuJoCo's contact solver (pneuctl.studies.mujoco_contact), the arm example
(examples/mujoco/arm_press.py) and the pneuctl/ArmPress-v0 environment."""

from __future__ import annotations

import copy
import importlib.util
import json
import math
import pickle
import sys
from pathlib import Path

import numpy as np
import pytest

import pneuctl as pc

mujoco = pytest.importorskip("mujoco")

from pneuctl import mujoco_cosim  # noqa: E402
from pneuctl.cli import main  # noqa: E402
from pneuctl.gym.arm import ARM_XML, start_pressures  # noqa: E402
from pneuctl.studies import mujoco_contact as mc  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def test_cosim_coupling_matches_the_plant_in_free_space() -> None:
    # The co-simulated chambers on MuJoCo's slide joint against pneuctl's own Plant (RK4, coupled), open-loop
    # valves, no contact: measured 1.5e-4 to 3.3e-4 relative in x and up to 6.3e-4 in the pressures over 0.15 s.
    p = pc.ActuatorParams()
    m = mujoco.MjModel.from_xml_string(mc.rod_model(1e5, 100.0, 1.0, p))
    d = mujoco.MjData(m)
    pa, pb = start_pressures(p)
    cyl = mujoco_cosim.CosimCylinder(mujoco, m, "piston", p, pa, pb)
    area = (0.05 * p.valve_area_max, -0.05 * p.valve_area_max)
    cyl.area = area
    plant = pc.Plant(p, dt=5e-5, state=(0.0, 0.0, pa, pb))
    for _ in range(3):
        mujoco_cosim.cosim_steps(mujoco, m, d, [cyl], 1000)
        for _ in range(1000):
            plant.step(*area)
        x, _, p_a, p_b = plant.state
        assert float(d.qpos[0]) == pytest.approx(x, rel=1e-3)
        assert cyl.chambers.pressures[0] == pytest.approx(p_a, rel=1e-3)
        assert cyl.chambers.pressures[1] == pytest.approx(p_b, rel=1e-3)


@pytest.mark.parametrize("k_env", [1e3, 1e5])
def test_mujoco_direct_solref_is_per_unit_mass_and_regularised(k_env: float) -> None:
    # At rest MuJoCo's soft constraint gives d K r = (1 - d) F / M: the static stiffness F / r is
    # M d K / (1 - d), not K (measured within 1.7 % at 1e3 N/m, 0.3 % at 1e5, d from solimp at the rest
    # penetration); near the hard limit far stiffer still.
    mass = pc.ActuatorParams().mass
    r = mc.static_stiffness(k_env, 2.0 * 0.1 * math.sqrt(k_env * mass))
    d = r["impedance"]
    assert r["contact_force"] == pytest.approx(50.0, rel=1e-6)
    assert r["static_stiffness"] == pytest.approx(mass * d * k_env / (1.0 - d), rel=0.03)
    hard = mc.static_stiffness(k_env, 2.0 * 0.1 * math.sqrt(k_env * mass), mc.HARD_SOLIMP)
    assert hard["static_stiffness"] > 10.0 * r["static_stiffness"]   # measured 115x (1e3 N/m), 21.5x (1e5)


def test_impedance_steady_force_formula() -> None:
    # On the wall it was placed for, the impedance law holds F_c; on a rigid one F_c (1 + K_d / K_env).
    assert mc.impedance_steady_force(50.0, 6000.0, 1e4, 1e4) == pytest.approx(50.0)
    assert mc.impedance_steady_force(50.0, 6000.0, 1e4, math.inf) == pytest.approx(80.0)


def test_bad_backend_is_an_input_error() -> None:
    cell = mc.MjCell(mc.CONTENDERS["proposed"], 1e5, 1, mc.ShortSetup(duration=0.01), backend="bullet")
    with pytest.raises(pc.InputError, match="backend"):
        mc.run_mujoco(cell)
    with pytest.raises(pc.InputError, match="backend"):
        mc.run_study(quick=True, quiet=True, backend="bullet")


def test_quick_study_writes_findings_first(tmp_path: Path) -> None:
    assert main(["mujoco-contact", "--quick", "--quiet", "--out", str(tmp_path)]) == 0
    md = (tmp_path / "mujoco-contact.md").read_text()
    assert md.index("## Findings") < md.index("## Cells") < md.index("## Method")
    data = json.loads((tmp_path / "mujoco-contact.json").read_text())
    assert {(r["controller"], r["k_env"]) for r in data["mujoco"]} == {
        (c, k) for c in mc.CONTENDERS for k in mc.QUICK_GRID}
    assert len(data["pneuctl"]) == len(data["mujoco"])
    for name in ("mujoco_contact_force.png", "mujoco_contact_verdicts.png"):
        assert (tmp_path / name).stat().st_size > 10_000
    # The proposed law holds F_c on MuJoCo's walls (measured within 0.1 N); the baseline holds what its x_0,
    # placed for F_c / K_env, gives on MuJoCo's statically stiffer wall (measured within 0.03 N of the formula).
    k_s = {r["k_env"]: r["static_stiffness"] for r in data["static"] if r["solimp"] == list(mc.DEFAULT_SOLIMP)}
    for r in data["mujoco"]:
        if r["controller"] == "proposed":
            assert r["steady_force_median"] == pytest.approx(50.0, abs=0.5)
        else:
            pred = mc.impedance_steady_force(50.0, 6000.0, r["k_env"], k_s[r["k_env"]])
            assert r["steady_force_median"] == pytest.approx(pred, abs=0.5)
    assert data["checks"][0]["label"] == "solimp near hard"
    assert data["backend"] == ("plugin" if mujoco_cosim.plugin_available() else "cosim")
    if data["backend"] == "plugin":
        assert [r["controller"] for r in data["mujoco_force_stiffness"]] == ["proposed"] * len(mc.QUICK_GRID)


def test_cosim_and_plugin_backends_hold_the_same_force() -> None:
    # The same cell on the two couplings of the chambers to MuJoCo: the mean contact force over the last 0.3 s
    # of a 1.2 s run (contact at 0.413 s on both) agrees within 0.5 N (measured: 50.018 and 50.019 N).
    if not mujoco_cosim.plugin_available():
        pytest.skip("the native plugin is not built")
    cs = mc.ShortSetup(x_start=-0.02, duration=1.2)
    means = []
    for backend in ("cosim", "plugin"):
        tr = mc.run_mujoco(mc.MjCell(mc.CONTENDERS["proposed"], 1e5, 1000, cs, backend=backend))
        means.append(float(tr["f_env"][tr["t"] >= 0.9].mean()))
    assert means[0] == pytest.approx(means[1], abs=0.5)
    assert means[1] == pytest.approx(50.0, abs=2.0)


def _example() -> object:
    spec = importlib.util.spec_from_file_location("arm_press", ROOT / "examples" / "mujoco" / "arm_press.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules["arm_press"] = mod
    spec.loader.exec_module(mod)
    return mod


def test_example_mjcf_is_the_envs_model() -> None:
    assert (ROOT / "examples" / "mujoco" / "arm.xml").read_text() == ARM_XML


def test_arm_example_settles_on_the_contact_force(tmp_path: Path) -> None:
    # 1.5 s: contact at 0.21 s, then sliding; over the last 0.5 s measured 19.76 N (plugin) and 19.94 N (cosim),
    # 0.30 N peak to peak, the tangential tracking error 0.23 mm RMS: the tolerances are about twice those.
    ex = _example()
    res = ex.run(1.5)  # type: ignore[attr-defined]
    assert res["t_contact"] == pytest.approx(0.21, abs=0.03)
    assert res["f_contact_mean"] == pytest.approx(ex.F_C, abs=0.5)  # type: ignore[attr-defined]
    assert res["f_contact_ptp"] < 1.0
    assert res["tracking_rms"] < 1e-3
    ex.plot(res, tmp_path / "arm_press.png")  # type: ignore[attr-defined]
    assert (tmp_path / "arm_press.png").stat().st_size > 10_000
    with pytest.raises(SystemExit):
        ex.main(["--seconds", "0.1", "--out", str(tmp_path)])  # type: ignore[attr-defined]


@pytest.mark.parametrize("backend", ["plugin", "cosim"])
def test_arm_press_env_passes_check_env_and_copies_bitwise(backend: str) -> None:
    gymnasium = pytest.importorskip("gymnasium")
    from gymnasium.utils.env_checker import check_env

    import pneuctl.gym  # noqa: F401  (registers the ids)

    env = gymnasium.make("pneuctl/ArmPress-v0", backend=backend)
    check_env(env.unwrapped, skip_render_check=True)
    e = env.unwrapped
    e.reset(seed=3)
    a = np.array([0.2, 0.1, 0.0, 0.0], dtype=np.float32)
    for _ in range(3):
        e.step(a)
    twins = [copy.copy(e), copy.deepcopy(e), pickle.loads(pickle.dumps(e))]
    ref = [e.step(a) for _ in range(3)]
    for t in twins:
        for (o1, r1, *_), (o2, r2, *_) in zip(ref, [t.step(a) for _ in range(3)], strict=True):
            assert np.array_equal(o1, o2) and r1 == r2


def test_arm_press_env_reward_steps_and_errors() -> None:
    gymnasium = pytest.importorskip("gymnasium")
    import pneuctl.gym  # noqa: F401

    env = gymnasium.make("pneuctl/ArmPress-v0", max_episode_steps=4)
    env.reset(seed=1)
    a = np.array([0.1, -0.1, 0.5, -0.5], dtype=np.float32)
    for i in range(4):
        _, r, term, trunc, info = env.step(a)
        assert r == pytest.approx(-((info["f_env"] - info["f_c"]) / 10.0) ** 2 - 1e-3 * float(a @ a) / 2.0)
        assert not term and trunc == (i == 3)
    e = env.unwrapped
    assert e.demands(np.array([1.0, -1.0, -1.0, 1.0]))[0].tolist() == [400.0, -400.0]
    assert e.demands(np.array([1.0, -1.0, -1.0, 1.0]))[1].tolist() == [1e3, 3e4]
    with pytest.raises(pc.InputError, match="action"):
        e.step(np.array([0.0, np.nan, 0.0, 0.0]))
    with pytest.raises(pc.InputError, match="f_c"):
        gymnasium.make("pneuctl/ArmPress-v0", f_c=-1.0)
    with pytest.raises(pc.InputError, match="stiffness_range"):
        gymnasium.make("pneuctl/ArmPress-v0", stiffness_range=(5e3, 1e3))
