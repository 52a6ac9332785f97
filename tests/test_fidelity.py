"""The fidelity options from Python: the paper's plant bitwise unchanged,
the options and their errors, the columns a fidelity run adds, per-run
options in a batch, the controllers' valve model, copies and pickles, and
the fidelity study of ``pneuctl reproduce``. (The physics itself is tested
in Rust: ``cargo test -p pneuctl-core --test fidelity``.)"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import pickle
import struct

import numpy as np
import pytest

import pneuctl as pc
from pneuctl.sim import _ARRAYS
from pneuctl.studies import bench, scenarios
from pneuctl.studies import fidelity as F
from pneuctl.studies.contact.experiments import Cell, run_cells
from pneuctl.studies.reproduce import reproduce

P = pc.ActuatorParams()
SIM = {"duration": 0.3, "x_ref": pc.Reference.sine(0.02, 1.0), "k_ref": 7000.0}


def _digest(arrays: dict[str, np.ndarray], final: object, cols: tuple[str, ...] = _ARRAYS) -> str:
    h = hashlib.sha256()
    for c in cols:
        h.update(np.ascontiguousarray(arrays[c]).tobytes())
    if final is not None:
        h.update(np.asarray(final, dtype=np.float64).tobytes())
    return h.hexdigest()[:16]


#: Digests of every trace column and the final state, recorded with main's
#: build (8872ce3) before the fidelity options were merged: the paper's plant
#: must give these bits, whatever the options add beside it. The eight
#: impedance runs were re-recorded when the contact study gave every law the
#: same B_d (issue 20, item 5: the impedance law's damping 350 -> 987 N s/m,
#: an input of the law, not the plant). All re-recorded when the control path's math became
#: libm's in both builds (issue 23: the flow table's fit, the references' sin_cos): on the Fig. 4
#: scenario, max |change| / max |column| 1.8e-13 (the valve areas), 8.3e-16 on x, v, p_a, p_b.
MAIN_DIGESTS = {
    "scenario/fig4": "2bf866a7cb089f9b",
    "scenario/fig5": "548eb1f590cbd422",
    "scenario/fig6": "cd25fc532accc678",
    "scenario/fig7": "be3e9c7f88721c0e",
    "scenario/fig8": "f7f0f38eca7c54b9",
    "scenario/robust": "0a61dfd50cef535b",
    "scenario/robust_fig5": "caf284ee92e1f5cb",
    "scenario/fig4_bench": "42647d2cbefe970b",
    "scenario/fig5_bench": "3198028c286401cc",
    "contact/proposed/10000": "585d0bf13d09c6f8",
    "contact/proposed/3e+06": "3966f8a49ce30a6b",
    "contact/proposed_damping_kept/10000": "bbc6f69e915617b8",
    "contact/proposed_damping_kept/3e+06": "d1e62c69269e6fbd",
    "contact/impedance_force_feedback/10000": "a1164c3087bb102d",
    "contact/impedance_force_feedback/3e+06": "f34489314a2cea8f",
    "contact/impedance/10000": "50791f9d5f42c6be",
    "contact/impedance/3e+06": "71d4faff480aaa00",
    "cells/exogenous|3-wayx2|6k|released/300000/1000": "a727961593098f1f",
    "cells/exogenous|3-wayx2|6k|released/300000/8919": "2a2776523a924e2c",
    "cells/exogenous|3-wayx2|6k|released/1e+07/1000": "6b1b7f07eb068cc6",
    "cells/exogenous|3-wayx2|6k|released/1e+07/8919": "f180dbf1afc112f4",
    "cells/impedance|4-way|4-way|released|x0=known|kf=0/300000/1000": "b07d3c15e50af98f",
    "cells/impedance|4-way|4-way|released|x0=known|kf=0/300000/8919": "c9e228700a8335b5",
    "cells/impedance|4-way|4-way|released|x0=known|kf=0/1e+07/1000": "38396d53fdf40b12",
    "cells/impedance|4-way|4-way|released|x0=known|kf=0/1e+07/8919": "8d230e108be8cf19",
}


def _default_plant_digests() -> dict[str, str]:
    out = {}
    for name, sc in scenarios.SCENARIOS.items():
        r = scenarios.run_scenario(sc)
        out[f"scenario/{name}"] = _digest(r.arrays(), r.final_state)
    for name in bench.CONTROLLERS:
        for k in (1e4, 3e6):
            r = bench.run_contact(name, k)
            out[f"contact/{name}/{k:g}"] = _digest(r.arrays(), r.final_state)
    cells = [Cell(c, k, s, bench.ContactSetup())
             for c in (bench.CONTROLLERS["proposed"], bench.STRONGEST_BASELINE)
             for k in (3e5, 1e7) for s in (1000, 8919)]
    for c, m in zip(cells, run_cells(cells), strict=True):
        cols = ("t", "f", "f_env", "f_env_peak", "contact_losses", "v", "x", "k")
        out[f"cells/{c.contender.name}/{c.k_env:g}/{c.seed}"] = _digest(m["trace"], None, cols)
    return out


def test_the_papers_plant_is_bitwise_mains() -> None:
    got = _default_plant_digests()
    assert set(got) == set(MAIN_DIGESTS)
    differ = {k: (got[k], v) for k, v in MAIN_DIGESTS.items() if got[k] != v}
    assert not differ, f"the default plant's traces changed: {differ}"


#: Digests of every column and the final state of full-plant runs: the lumped tubes and the full plant
#: preset must give these bits. Recorded again when the fidelity valve got its laminar region next to
#: pressure ratio 1 and the lumped tube's delay became a lag (issue 20, items 9 and 10). Against main's
#: build (728884a), max |change| over the 0.3 s: fig4 sine x 6.5 um, f 1.5 N, k 1.7 %, T_a 1.4 K; iso
#: ctrl + lag x 33 um, f 9.6 N, k 1.4 %; the 1 m tube without resistance (L/c = 2.9 ms) x 108 um, f 17.8 N,
#: p_a 60 kPa. The full plant's distance to its segmented-line version is unchanged (RMS x 0.190 vs
#: 0.192 mm, f 7.79 N both). Re-recorded with MAIN_DIGESTS (libm on the control path, issue 23).
FULL_PLANT_DIGESTS = {
    "fig4 sine": "78dd744cc67962cc",
    "iso ctrl + lag": "f4c344a19e780ab7",
    "tube no resistance": "a7ef7e5f753a04a5",
}


def test_the_full_plant_and_the_lumped_tube_are_bitwise_mains() -> None:
    def digest(r: pc.SimResult) -> str:
        a = r.arrays()
        return _digest(a, r.final_state, tuple(sorted(a)))

    full = pc.Fidelity.full_plant(P)
    c = pc.SlidingModeController(P)
    iso = pc.SlidingModeController(P, iso6358=full.options()["iso6358"], deadband=0.02)
    runs = {
        "fig4 sine": lambda: pc.simulate(P, c, **SIM, fidelity=full),
        "iso ctrl + lag": lambda: pc.simulate(P, iso, **SIM, fidelity=full, valve_time_constant=1.6e-3),
        "tube no resistance": lambda: pc.simulate(
            P, c, **SIM, fidelity=pc.Fidelity(tube_length=1.0, tube_resistance=False, heat_transfer=30.0)),
    }
    got = {name: digest(run()) for name, run in runs.items()}
    assert got == FULL_PLANT_DIGESTS


def test_fidelity_off_is_the_papers_plant_bitwise() -> None:
    c = pc.SlidingModeController(P)
    a = pc.simulate(P, c, **SIM)
    for off in (None, pc.Fidelity(), pc.Fidelity(deadband=0.0, leakage=0.0)):
        b = pc.simulate(P, c, **SIM, fidelity=off)
        assert b.t_a is None and b.k_true is None
        for k in _ARRAYS:
            assert np.array_equal(getattr(a, k), getattr(b, k)), k
    assert pc.Fidelity().is_off and not pc.Fidelity.full_plant(P).is_off


def test_a_fidelity_run_has_temperatures_and_the_true_stiffness() -> None:
    r = pc.simulate(P, pc.SlidingModeController(P), **SIM, fidelity=pc.Fidelity(heat_transfer=30.0))
    assert r.t_a is not None and r.t_b is not None and r.z is not None and r.k_true is not None
    assert len(r.t_a) == len(r.t) and np.all(r.z == 0.0)
    assert np.ptp(r.t_a) > 0.1, "the air heats and cools as the piston moves"
    # with the energy equation and no tube the true stiffness is the adiabatic one, k times Eq. (18)
    assert np.allclose(r.k_true, P.kappa * r.k, rtol=1e-12)
    m = r.metrics(0.1)
    assert m["rms_k_true_rel"] > m["rms_k_rel"]
    # LuGre's bristles move; Stribeck has none
    lg = pc.simulate(P, pc.SlidingModeController(P), **SIM, fidelity=pc.Fidelity(friction="lugre"))
    assert lg.z is not None and np.max(np.abs(lg.z)) > 0.0
    # only friction on: the chambers stay at T, K_true is Eq. (18)
    st = pc.simulate(P, pc.SlidingModeController(P), **SIM, fidelity=pc.Fidelity(friction="stribeck"))
    assert st.t_a is not None and np.all(st.t_a == P.temperature) and np.array_equal(st.k_true, st.k)


def test_options_are_checked_and_the_errors_name_them() -> None:
    bad = [
        ({"iso6358": (0.0, 0.3, 0.5)}, "iso6358.c"),
        ({"iso6358": (2e-8, 1.0, 0.5)}, "iso6358.b"),
        ({"iso6358": (2e-8, 0.3, 5.0)}, "iso6358.m"),
        ({"iso6358": (2e-8, 0.3)}, "iso6358"),
        ({"deadband": 1.0}, "deadband"),
        ({"leakage": 1.5}, "leakage.supply"),
        ({"leakage": (0.0, -1e-3)}, "leakage.exhaust"),
        ({"leakage": (0.1, 0.2, 0.3)}, "leakage"),
        ({"heat_transfer": -1.0}, "heat.h"),
        ({"heat_transfer": math.inf}, "heat.h"),
        ({"wall_temperature": 0.0}, "heat.t_wall"),
        ({"heat_transfer": 30.0, "supply_temperature": 5e3}, "heat.t_supply"),
        ({"friction": "coulomb"}, "friction"),
        ({"friction_static": 5.0}, "friction_static"),
        ({"friction": "stribeck", "bristle_stiffness": 1e5}, "bristle_stiffness"),
        ({"friction": "lugre", "friction_smoothing": 1e-3}, "friction_smoothing"),
        ({"friction": "stribeck", "friction_static": 5.0}, "stribeck.f_s"),
        ({"friction": "lugre", "bristle_stiffness": 0.0}, "lugre.sigma0"),
        ({"friction": "stribeck", "stribeck_velocity": 1e3}, "stribeck.v_s"),
        ({"tube_diameter": 4e-3}, "tube_diameter"),
        ({"tube_length": -1.0}, "tube.length"),
        ({"tube_length": 1.0, "tube_diameter": 1.0}, "tube.diameter"),
    ]
    for kw, name in bad:
        with pytest.raises(pc.InputError, match=name.replace(".", r"\.")):
            pc.Fidelity(**kw)
    with pytest.raises(pc.PneuctlTypeError):
        pc.Fidelity(friction=3)
    with pytest.raises(pc.PneuctlTypeError):
        pc.Fidelity(tube_delay="yes")
    with pytest.raises(TypeError):
        pc.Fidelity(0.5)  # keyword-only
    # the tube's delay is a lag, not a buffer of steps: a 100 m tube at a fine step builds
    long = pc.FidelityPlant(P, pc.Fidelity(tube_length=100.0), dt=1e-6)
    assert long.delay_steps == round(100.0 / math.sqrt(P.kappa * P.gas_constant * P.temperature) / 1e-6)
    with pytest.raises(pc.PneuctlTypeError, match="fidelity"):
        pc.simulate(P, pc.SlidingModeController(P), **SIM, fidelity="full")


def test_options_read_back() -> None:
    f = pc.Fidelity(iso6358=(2e-8, 0.3, 0.5), deadband=0.02, leakage=(1e-3, 2e-3), heat_transfer=30.0,
                    friction="lugre", bristle_stiffness=2e5, tube_length=0.5, tube_delay=False)
    o = f.options()
    assert o["iso6358"] == (2e-8, 0.3, 0.5) and o["deadband"] == 0.02 and o["leakage"] == (1e-3, 2e-3)
    assert o["heat_transfer"] == 30.0 and o["friction"] == "lugre" and o["bristle_stiffness"] == 2e5
    assert o["tube_length"] == 0.5 and o["tube_diameter"] == 4e-3 and not o["tube_delay"] and o["tube_resistance"]
    assert pc.Fidelity(**{k: v for k, v in o.items() if v is not None and k not in ("tube_delay",)},
                       tube_delay=False) == f
    assert repr(pc.Fidelity()) == "Fidelity()" and "tube_length=0.5" in repr(f)


def test_iso6358_conversions() -> None:
    c, b, m = pc.Fidelity.iso6358_from_orifice(P)
    assert (b, m) == (pytest.approx(0.528, abs=1e-3), 0.5)
    # the same choked flow as Eq. (4) through the full valve: C rho0 p1 sqrt(T0/T1)
    choked = pc.valve_flow(1.2e5, P.valve_area_max, P)
    assert c * 1.185 * P.p_supply * math.sqrt(293.15 / P.temperature) == pytest.approx(choked, rel=1e-12)
    c2, _, _ = pc.Fidelity.iso6358_from_orifice(P, 0.5 * P.valve_area_max)
    assert c2 == pytest.approx(0.5 * c, rel=1e-14)
    kv = pc.Fidelity.iso6358_from_kv(1.0, 0.3)
    cv = pc.Fidelity.iso6358_from_cv(1.0, 0.3)
    assert cv[0] == pytest.approx(0.865 * kv[0], rel=1e-14)
    qn = pc.Fidelity.iso6358_from_qn(100.0, 0.3, 0.5)
    # Qn at its definition: 7 bar abs -> 6 bar abs, ANR air, l/min
    phi = math.sqrt(1.0 - ((6.0 / 7.0 - 0.3) / 0.7) ** 2)
    assert qn[0] * 7e5 * phi * 60_000.0 == pytest.approx(100.0, rel=1e-12)
    for f, arg in [(pc.Fidelity.iso6358_from_kv, -1.0), (pc.Fidelity.iso6358_from_cv, math.nan),
                   (pc.Fidelity.iso6358_from_qn, 0.0)]:
        with pytest.raises(pc.InputError):
            f(arg)


def test_a_batch_takes_one_fidelity_per_run_and_each_run_is_simulate_alone() -> None:
    c = pc.SlidingModeController(P)
    full = pc.Fidelity.full_plant(P)
    per_run = [None, full, pc.Fidelity(friction="lugre")]
    b = pc.simulate_batch(P, c, **SIM, fidelity=per_run)
    assert b.arrays["t_a"].shape == (3, len(b.arrays["t"][0]))
    for i, f in enumerate(per_run):
        alone = pc.simulate(P, c, **SIM, fidelity=f)
        row = b[i]
        for k in _ARRAYS:
            assert np.array_equal(getattr(row, k), getattr(alone, k), equal_nan=True), (i, k)
        if f is None:
            # the paper's plant in a batch with fidelity runs: constant T, K_true = Eq. (18)
            assert row.t_a is not None and np.all(row.t_a == P.temperature) and np.all(row.z == 0.0)
            assert np.array_equal(row.k_true, row.k)
        else:
            assert alone.k_true is not None and np.array_equal(row.k_true, alone.k_true)
    shared = pc.simulate_batch(P, c, **SIM, fidelity=full, n=2)
    assert np.array_equal(shared.arrays["k_true"][1], b.arrays["k_true"][1])
    plain = pc.simulate_batch(P, c, **SIM, n=2)
    assert "t_a" not in plain.arrays
    with pytest.raises(pc.InputError, match="fidelity"):
        pc.simulate_batch(P, c, **SIM, fidelity=[None, full], n=3)
    with pytest.raises(pc.PneuctlTypeError, match=r"fidelity'\[1\]"):
        pc.simulate_batch(P, c, **SIM, fidelity=[None, 3])


def test_the_controllers_valve_model() -> None:
    iso = pc.Fidelity.full_plant(P).options()["iso6358"]
    c = pc.SlidingModeController(P, iso6358=iso, deadband=0.05)
    assert c.iso6358 == iso and c.deadband == 0.05
    plain = pc.SlidingModeController(P)
    assert plain.iso6358 is None and plain.deadband == 0.0
    s = (0.0, 0.0, 3e5, 3.1e5)
    a = c.step(s, 20.0, k_d=7000.0)
    b = plain.step(s, 20.0, k_d=7000.0)
    assert a != b
    # the deadband is compensated: a commanded opening is at least the band
    assert all(abs(x) >= 0.05 * P.valve_area_max or x == 0.0 for x in a)
    fw = pc.FourWayForceController(P, iso6358=iso, deadband=0.1)
    assert fw.iso6358 == iso and fw.deadband == 0.1
    u = fw.step(s, 20.0)
    assert abs(u[0]) >= 0.1 * P.valve_area_max
    for kw, name in [({"iso6358": (1.0, 0.3, 0.5)}, "iso6358.c"), ({"deadband": 1.0}, "deadband"),
                     ({"deadband": math.nan}, "deadband")]:
        with pytest.raises(pc.InputError, match=name.replace(".", r"\.")):
            pc.SlidingModeController(P, **kw)
        with pytest.raises(pc.InputError, match=name.replace(".", r"\.")):
            pc.FourWayForceController(P, **kw)
    # the default model is the paper's controller: the same bits as before the option existed
    r1 = pc.simulate(P, plain, **SIM)
    r2 = pc.simulate(P, pc.SlidingModeController(P, iso6358=None, deadband=0.0), **SIM)
    assert np.array_equal(r1.area_a, r2.area_a) and np.array_equal(r1.x, r2.x)


@pytest.mark.parametrize("proto", [2, pickle.HIGHEST_PROTOCOL])
def test_copies_and_pickles_of_a_fidelity_run(proto: int) -> None:
    full = pc.Fidelity.full_plant(P)
    for f in (full, pc.Fidelity(), pc.Fidelity(friction="lugre", leakage=1e-3)):
        assert pickle.loads(pickle.dumps(f, proto)) == f and copy.copy(f) == f and copy.deepcopy(f) == f
    iso = full.options()["iso6358"]
    c = pc.SlidingModeController(P, iso6358=iso, deadband=0.02)
    c.step((0.0, 0.0, 3e5, 3e5), 5.0, k_d=7000.0)
    d = pickle.loads(pickle.dumps(c, proto))
    assert d.iso6358 == iso and d.deadband == 0.02
    assert d.step((0.01, 0.0, 3.1e5, 2.9e5), 6.0, k_d=7100.0) == c.step((0.01, 0.0, 3.1e5, 2.9e5), 6.0, k_d=7100.0)
    fw = pc.FourWayForceController(P, iso6358=iso, deadband=0.02)
    assert pickle.loads(pickle.dumps(fw, proto)).step((0.0, 0.0, 3e5, 3e5), 5.0) == fw.step((0.0, 0.0, 3e5, 3e5), 5.0)
    # a run from copies equals the original, and its result pickles with the fidelity columns
    r = pc.simulate(P, c, **SIM, fidelity=full)
    r2 = pc.simulate(P, copy.deepcopy(c), **SIM, fidelity=pickle.loads(pickle.dumps(full, proto)))
    assert r.k_true is not None and r2.k_true is not None and np.array_equal(r.k_true, r2.k_true)
    q = pickle.loads(pickle.dumps(r, proto))
    assert q.t_a is not None and r.t_a is not None and np.array_equal(q.t_a, r.t_a)
    assert set(r.arrays()) == set(_ARRAYS) | {"t_a", "t_b", "z", "k_true"}


def test_the_fidelity_study_writes_its_report(tmp_path) -> None:
    study = F.write_study(tmp_path, quick=True, plots=True)
    for name in ("fidelity.md", "fidelity.json", "fidelity.png"):
        assert (tmp_path / name).stat().st_size > 0
    data = json.loads((tmp_path / "fidelity.json").read_text(), parse_constant=lambda c: pytest.fail(c))
    assert set(data["fig4"]) == {v.name for v in F.VARIANTS}
    assert data["findings"] and "Fig. 4 on the full plant" in data["findings"][0]
    ideal, full = study["fig4"]["ideal"], study["fig4"]["full"]
    # the paper's plant with its own controller tracks; the full plant's Coulomb friction costs position
    assert ideal["rms_x"] < 1e-4 < full["rms_x"]
    assert full["t_max"] > full["t_min"] + 10.0, "the energy equation is on"
    assert full["k_true_over_k18"] > 1.05, "adiabatic stiffness exceeds the isothermal Eq. (18)"
    assert all(r["ideal"]["verdict"] in ("stable", "sustained oscillation", "unstable") for r in study["contact"])
    md = (tmp_path / "fidelity.md").read_text()
    assert "## Fig. 4" in md and "## Contact task" in md


def test_reproduce_runs_the_fidelity_study_alone(tmp_path) -> None:
    assert reproduce(tmp_path, only=["fidelity"], quiet=True, plots=False, fidelity="quick") == 0
    assert (tmp_path / "fidelity.md").exists() and (tmp_path / "fidelity.json").exists()
    summary = (tmp_path / "summary.md").read_text()
    assert "The paper's tasks on the full plant" in summary
    with pytest.raises(pc.InputError, match="unknown scenario"):
        reproduce(tmp_path, only=["fidelty"], quiet=True, plots=False)


def test_the_full_plant_steps_from_python() -> None:
    # every option off: bitwise the default plant, valve lag and moving wall included
    a, b = pc.Plant(P, dt=1e-4), pc.FidelityPlant(P, pc.Fidelity(), dt=1e-4)
    for pl in (a, b):
        pl.valve_time_constant = 1.6e-3
        pl.wall = (0.02, 1e5, 50.0, 1e-3, 5.0)
    for k in range(50):
        u = (1e-5 * math.sin(0.2 * k), -1e-5 * math.cos(0.3 * k))
        assert a.step(*u, f_ext=2.0, n=13) == b.step(*u, f_ext=2.0, n=13)
    assert a.t == b.t and a.valve_area == b.valve_area and b.ext_state[4:] == (P.temperature, P.temperature, 0.0)
    assert b.stiffness == pc.stiffness(b.state, P)
    # the full plant: temperatures move, the ledgers fill, full_state continues a twin bitwise
    f = pc.FidelityPlant(P, pc.Fidelity.full_plant(P), dt=5e-5)
    assert f.delay_steps == round(0.3 / math.sqrt(P.kappa * P.gas_constant * P.temperature) / 5e-5)
    f.step(6e-6, -6e-6, n=400)
    assert f.ext_state[4] != P.temperature and f.totals()["valve"][0] > 0.0
    assert f.stiffness > pc.stiffness(f.state, P)
    twin = pc.FidelityPlant(P, pc.Fidelity(heat_transfer=30.0, friction="stribeck"), dt=5e-5)
    g = pc.FidelityPlant(P, pc.Fidelity(heat_transfer=30.0, friction="stribeck"), dt=5e-5)
    g.step(6e-6, -6e-6, n=100)
    twin.full_state = g.full_state
    assert twin.step(1e-6, 0.0, n=50) == g.step(1e-6, 0.0, n=50)
    assert dict(zip(pc.FidelityPlant.full_state_fields, g.full_state, strict=True))["t"] == g.t
    with pytest.raises(pc.InputError, match="full_state"):
        g.full_state = [0.0] * 9
    with pytest.raises(pc.InputError, match=r"state\.t_a"):
        g.reset((0.0, 0.0, 3e5, 3e5, -1.0, 293.0, 0.0))
    with pytest.raises(pc.InputError, match="area_a"):
        g.step(1.0, 0.0)
    with pytest.raises(pc.PneuctlTypeError):
        pc.FidelityPlant(P, None)


def test_a_segmented_tube_from_python() -> None:
    f = pc.Fidelity(tube_length=0.3, tube_segments=8)
    o = f.options()
    assert o["tube_segments"] == 8 and pc.Fidelity(**{k: v for k, v in o.items() if v is not None}) == f
    assert "tube_segments=8" in repr(f) and pc.Fidelity(tube_length=0.3).options()["tube_segments"] is None
    assert pickle.loads(pickle.dumps(f)) == f and copy.deepcopy(f) == f and f != pc.Fidelity(tube_length=0.3)
    for kw, match in [({"tube_segments": 4}, "tube_segments needs tube_length"),
                      ({"tube_length": 0.3, "tube_segments": 1}, r"tube\.segments = 1"),
                      ({"tube_length": 0.3, "tube_segments": 33}, r"tube\.segments = 33"),
                      ({"tube_length": 0.3, "tube_segments": -2}, r"tube\.segments = -2"),
                      ({"tube_length": 0.3, "tube_segments": 4, "tube_delay": False}, r"tube\.delay")]:
        with pytest.raises(pc.InputError, match=match):
            pc.Fidelity(**kw)
    for bad in (8.0, True, "8"):
        with pytest.raises(pc.PneuctlTypeError, match="tube_segments"):
            pc.Fidelity(tube_length=0.3, tube_segments=bad)
    # the step limit: refused with the number of segments that fit, from the plant and from simulate
    with pytest.raises(pc.InputError, match=r"tube_segments = 32 is invalid: must be <= 13 at dt = 0\.0001 s"):
        pc.FidelityPlant(P, pc.Fidelity(tube_length=0.3, tube_segments=32), dt=1e-4)
    with pytest.raises(pc.InputError, match="tube_segments"):
        pc.simulate(P, pc.SlidingModeController(P), **SIM, substeps=2,
                    fidelity=pc.Fidelity(tube_length=0.3, tube_segments=8))
    # the lines' state: N nodes, all of the line's air in mass_in_transit, waves running after a valve step
    plant = pc.FidelityPlant(P, f, dt=5e-5)
    assert plant.line_state is not None and pc.FidelityPlant(P, pc.Fidelity(tube_length=0.3)).line_state is None
    plant.step(P.valve_area_max, 0.0, n=10)
    ls = plant.line_state
    assert ls is not None and set(ls) == {"p", "m", "q"} and all(len(v[0]) == len(v[1]) == 8 for v in ls.values())
    assert plant.mass_in_transit == pytest.approx((sum(ls["m"][0]), sum(ls["m"][1])), rel=1e-14)
    assert ls["p"][0][0] > ls["p"][0][-1] and ls["q"][0][0] > 0.0 and plant.delay_steps == 0
    # copies and pickles carry the lines: a copy steps on bitwise
    twin = pickle.loads(pickle.dumps(plant))
    other = copy.copy(plant)
    for pl in (plant, twin, other):
        pl.step(2e-6, -3e-6, n=37)
    assert plant.ext_state == twin.ext_state == other.ext_state and plant.line_state == twin.line_state
    plant.reset()
    ls = plant.line_state
    assert ls is not None and set(ls["p"][0]) == {plant.state[2]} and set(ls["q"][1]) == {0.0}


def test_the_papers_loop_rings_at_the_lines_quarter_wave() -> None:
    # The full plant with its 0.3 m tubes as lines: the sliding-mode loop (1 kHz) excites the lines'
    # first resonance, which the lumped tubes (a pure delay) do not have: the stiffness error rings
    # near c/(4L), c = sqrt(kappa R T) with the energy equation (measured: 2.8 % RMS at 261 Hz here,
    # 0.01 % with the lumped tubes; the same at 25 us steps and 16 segments, see docs/model.md).
    full = pc.Fidelity.full_plant(P)
    lines = pc.Fidelity(**{k: v for k, v in full.options().items() if v is not None}, tube_segments=8)
    c = pc.SlidingModeController(P)
    a, b = pc.simulate(P, c, **SIM, fidelity=full), pc.simulate(P, c, **SIM, fidelity=lines)
    assert b.t_a is not None and np.all(np.isfinite(b.f))
    assert np.max(np.abs(a.x - b.x)) < 1e-3, "the same task, tracked alike"

    def stiffness_error(r: pc.SimResult) -> tuple[float, float]:
        """RMS relative stiffness error after 0.1 s, and the frequency of its spectrum's peak (Hz)."""
        m = r.t > 0.1
        e = (r.k[m] - r.k_d[m]) / r.k_d[m]
        spectrum = np.abs(np.fft.rfft((e - e.mean()) * np.hanning(e.size)))
        return float(np.sqrt(np.mean(e**2))), float(np.fft.rfftfreq(e.size, r.t[1] - r.t[0])[np.argmax(spectrum)])

    (rms_lumped, _), (rms_lines, f_ring) = stiffness_error(a), stiffness_error(b)
    quarter = math.sqrt(P.kappa * P.gas_constant * P.temperature) / (4.0 * 0.3)
    assert rms_lines > 10.0 * rms_lumped and rms_lines > 0.01
    assert 0.8 * quarter < f_ring < 1.1 * quarter, (f_ring, quarter)


def _held_open_ptp(fid: pc.Fidelity, dt: float = 1e-4) -> tuple[float, float]:
    """p_a's peak to peak (Pa) and T_a's mean (K) over the last 0.1 s of 4 s,
    valve a held open to supply and b to exhaust, from rest."""
    plant = pc.FidelityPlant(P, fid, dt=dt)
    n, m = round(4.0 / dt), round(0.1 / dt)
    plant.step(P.valve_area_max, -P.valve_area_max, n=n - m)
    p_a, t_a = [], []
    for _ in range(m):
        plant.step(P.valve_area_max, -P.valve_area_max)
        s = plant.ext_state
        p_a.append(s[2])
        t_a.append(s[4])
    return float(np.ptp(p_a)), float(np.mean(t_a))


def test_a_steady_open_valve_settles_through_the_lumped_tube() -> None:
    # Review (issue 20, item 10): the tube's pure delay held p_a in a 790-890 Pa limit
    # cycle at 280 Hz (1.5 kPa on the full plant). The delay is now a lag: it settles.
    tube = pc.Fidelity(tube_length=0.3)
    full = pc.Fidelity.full_plant(P)
    for fid in (tube, full):
        ptp, t_a = _held_open_ptp(fid)
        undelayed = pc.Fidelity(**{**{k: v for k, v in fid.options().items() if v is not None}, "tube_delay": False})
        _, t_ref = _held_open_ptp(undelayed)
        assert ptp < 1.0, f"{fid!r}: p_a swings {ptp:.3g} Pa"
        assert abs(t_a - t_ref) < 0.05, "no warm air pumped in"


@pytest.mark.parametrize("law", ["isentropic", "iso6358"])
@pytest.mark.filterwarnings("ignore:parameter mass:pneuctl.PneuctlWarning")  # 1e6 kg holds the piston: no slip
def test_an_open_port_at_its_source_keeps_the_first_law(law: str) -> None:
    # Review (issue 20, item 9): a rigid adiabatic chamber 1 kPa below supply at 400 K
    # fell to 349.7 K in 1 s at dt = 1e-4 with the valve open (400.02 K by the first
    # law); vented from 1 kPa above P_atm at 250 K it warmed to 262.7 K.
    p = P.replace(mass=1e6)
    iso = {"iso6358": pc.Fidelity.iso6358_from_orifice(p)} if law == "iso6358" else {}
    fid = pc.Fidelity(heat_transfer=0.0, **iso)
    k, r, t_s = p.kappa, p.gas_constant, 293.15
    for fill, t0 in ((True, 400.0), (False, 250.0)):
        p_a, area = (p.p_supply - 1e3, p.valve_area_max) if fill else (p.p_atm + 1e3, -p.valve_area_max)
        p_b = (p_a * p.area_a - p.p_atm * p.area_rod) / p.area_b  # balanced: a rigid chamber
        plant = pc.FidelityPlant(p, fid, dt=1e-4, state=(0.0, 0.0, p_a, p_b, t0, t_s, 0.0))
        plant.step(area, 0.0, n=10_000)
        x, _, p1, _, t1, _, _ = plant.ext_state
        v = p.area_a * (p.x_mid_a + x)
        if fill:  # U = P V/(k - 1) grows by the enthalpy of the air let in at T_s
            t_first = p1 * v / ((p_a * v / (r * t0) + v * (p1 - p_a) / (k * r * t_s)) * r)
        else:  # the air left expands in place: isentropic
            t_first = t0 * (p1 / p_a) ** ((k - 1.0) / k)
        assert abs(t1 - t_first) < 0.1, (fill, t1, t_first)
        moved = plant.totals()["valve"][0]
        assert moved == pytest.approx(p1 * v / (r * t1) - p_a * p.area_a * p.x_mid_a / (r * t0), rel=1e-3)


def test_temperatures_have_a_physical_floor() -> None:
    # Review (issue 21, item 5): 5e-324 K was accepted, and -inf / inf reached the ledgers.
    plant = pc.FidelityPlant(P, pc.Fidelity.full_plant(P))
    for t in (5e-324, 1e-300, 0.5):
        fs = list(plant.full_state)
        fs[4] = t
        with pytest.raises(pc.InputError, match=r"state\.t_a.*\[1, 2000\] K"):
            plant.full_state = fs
        for kw, name in (("supply_temperature", "t_supply"), ("wall_temperature", "t_wall")):
            with pytest.raises(pc.InputError, match=rf"heat\.{name}.*\[1, 2000\] K"):
                pc.Fidelity(heat_transfer=30.0, **{kw: t})
    plant.step(P.valve_area_max, -P.valve_area_max, n=100)
    assert all(math.isfinite(v) for pair in plant.totals().values() for v in pair)
    assert all(math.isfinite(m) for m in plant.mass_in_transit)


def test_the_lugre_default_is_one_number() -> None:
    # Review (issue 20, item 11): 1e3 in Python's docstring, 316 in Rust's default.
    opts = pc.Fidelity(friction="lugre").options()
    assert opts["bristle_damping"] == 1e3 and opts["bristle_stiffness"] == 1e5
    assert "bristle_damping (float): lugre only: σ1, N s/m (default 1e3" in (pc.Fidelity.__doc__ or "")


def test_a_restored_fidelity_plants_clock_is_bounded() -> None:
    # Review (issue 21, item 8): a saved step count of 2^64 - 1 was restored (the clock read
    # 1.8e15 s and wrapped 10 steps later). Bounded as Plant's: <= 2^53 steps, |t| <= t_max.
    plant = pc.FidelityPlant(P, pc.Fidelity.full_plant(P))
    fs = list(plant.full_state)
    fs[9] = 1.2345678901  # a clock whose bytes are unique in the snapshot
    plant.full_state = fs
    plant.step(0.0, 0.0, n=300)
    restore, (name, data) = plant.__reduce__()
    anchor = struct.pack("<d", fs[9]) + bytes([0xAC, 0x02])  # t0, then the step count 300 (varint)
    assert data.count(anchor) == 1
    assert restore(name, data).t == plant.t  # untouched bytes restore
    for steps in (2**64 - 1, 2**53 + 1):
        varint = bytearray()
        while True:
            varint.append((steps & 0x7F) | (0x80 if steps > 0x7F else 0))
            steps >>= 7
            if not steps:
                break
        bad = data.replace(anchor, struct.pack("<d", fs[9]) + bytes(varint))
        with pytest.raises(pc.InputError, match="cannot restore FidelityPlant"):
            restore(name, bad)
