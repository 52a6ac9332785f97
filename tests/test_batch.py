"""Issue 5: simulate_batch is every run alone, in parallel; its per-run
arguments are validated with clear errors."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import pneuctl as pc

P = pc.ActuatorParams()
X = pc.Reference.sine(0.04, 0.5)
K = pc.Reference.sine(3000.0, 0.5, offset=8000.0)
KW = {"duration": 0.4, "x_ref": X, "k_ref": K}


def _states(n: int) -> np.ndarray:
    s = np.tile(np.array(pc.Plant(P).state), (n, 1))
    s[:, 0] = np.linspace(-0.03, 0.03, n)
    return s


@pytest.mark.parametrize("threads", [None, 1, 2])
def test_batch_is_bitwise_each_run_alone(threads) -> None:
    c = pc.SlidingModeController(P)
    st = _states(5)
    masses = np.linspace(9.5, 11.5, 5)
    gains = np.column_stack([np.linspace(2e3, 6e3, 5), np.full(5, 5e5)])
    b = pc.simulate_batch(P, c, states=st, plant={"mass": masses}, k=gains, threads=threads, **KW)
    assert b.x.shape == (5, 400) and b.final_state.shape == (5, 4) and b.saturated.dtype == bool
    for i in range(5):
        ci = pc.SlidingModeController(P, k=tuple(gains[i]), phi=c.phi)
        r = pc.simulate(P.replace(mass=masses[i]), ci, state=tuple(st[i]), **KW)
        cols = r.arrays()
        assert set(cols) == set(pc.sim._ARRAYS) and len(cols) == 24
        for name, col in cols.items():  # every column lands in its own place
            np.testing.assert_array_equal(getattr(b, name)[i], col, err_msg=name)
            assert getattr(b, name).dtype == col.dtype, name
        assert tuple(b.final_state[i]) == r.final_state
        np.testing.assert_array_equal(b[i].x, r.x)


def test_many_runs_thinned_traces_land_in_their_rows() -> None:
    # More runs than threads and a thinned trace: each run's rows are written
    # in place by the worker that ran it.
    c = pc.SlidingModeController(P)
    st = _states(37)
    b = pc.simulate_batch(P, c, states=st, threads=2, record_every=7, **KW)
    assert b.x.shape == (37, 58)  # ceil(400 / 7)
    for i in (0, 1, 18, 36):
        r = pc.simulate(P, c, state=tuple(st[i]), record_every=7, **KW)
        for name, col in r.arrays().items():
            np.testing.assert_array_equal(getattr(b, name)[i], col, err_msg=f"run {i} {name}")
        assert tuple(b.final_state[i]) == r.final_state


def test_per_run_references_walls_and_model() -> None:
    c = pc.SlidingModeController(P)
    refs = [pc.Reference.sine(a, 0.5) for a in (0.01, 0.02, 0.03)]
    b = pc.simulate_batch(P, c, duration=0.4, x_ref=refs, k_ref=8000.0, model={"damping": np.array([10.0, 13.1, 16.0])})
    for i, ref in enumerate(refs):
        ci = pc.SlidingModeController(P.replace(damping=[10.0, 13.1, 16.0][i]), k=c.k, phi=c.phi)
        r = pc.simulate(P, ci, duration=0.4, x_ref=ref, k_ref=8000.0)
        np.testing.assert_array_equal(b.x[i], r.x)
    law = pc.ContactForceLaw(50.0, 1000.0, release=1.0)
    walls = np.array([[0.0, 1e4, 60.0], [0.0, 1e6, 600.0]])
    bw = pc.simulate_batch(P, c, duration=0.5, force_law=law, k_ref=6000.0, walls=walls,
                           states=np.array([[-0.02, 0.0, 3e5, 3.1e5]] * 2))
    r1 = pc.simulate(P, c, duration=0.5, force_law=law, k_ref=6000.0, wall=tuple(walls[1]),
                     state=(-0.02, 0.0, 3e5, 3.1e5))
    np.testing.assert_array_equal(bw.f_env[1], r1.f_env)


def test_integer_arrays_are_accepted() -> None:
    c = pc.SlidingModeController(P)
    b = pc.simulate_batch(P, c, k=np.array([[5000, 500000], [2000, 200000]]), **KW)
    assert b.x.shape == (2, 400)


@pytest.mark.parametrize(
    ("kwargs", "err", "word"),
    [
        # wrong shapes are InputErrors naming the argument; wrong types PneuctlTypeErrors
        ({"states": np.zeros((3, 3))}, pc.InputError, "'states': expected shape"),
        ({"states": [[0.0, 0.0, 2e5]]}, pc.InputError, "'states': expected shape"),
        ({"k": np.ones(3)}, pc.InputError, "'k': expected shape"),
        ({"phi": "wide"}, pc.PneuctlTypeError, "phi"),
        ({"walls": np.zeros((2, 2))}, pc.InputError, "'walls': expected shape"),
        ({"plant": {"mass": np.ones((2, 2))}}, pc.InputError, "mass.*1-D"),
        ({"plant": {"mass": np.ones(2)}, "states": _states(3)}, pc.InputError, "same length"),
        # a bad per-run parameter is the ParameterError it is, tagged with its run
        ({"plant": {"mass": np.array([10.0, -1.0])}}, pc.ParameterError, "^run 1: parameter mass"),
        ({"model": {"mass": np.array([10.0, -1.0])}}, pc.ParameterError, "^run 1: parameter mass"),
        ({"states": np.zeros((0, 4))}, pc.InputError, "states gives 0 runs"),
        ({"plant": "heavy"}, pc.PneuctlTypeError, "plant"),
        ({"plant": {"nonsense": np.ones(2)}}, pc.ParameterError, "nonsense"),
        ({"states": np.array([[0.09, 0.0, 2e5, 2e5]])}, pc.InputError, "^run 0: argument state.x"),
        ({"n": 0}, pc.InputError, "n"),
        ({"n": 2, "threads": 0}, pc.InputError, "threads"),
        ({}, pc.InputError, "batch size"),
    ],
)
def test_bad_batch_arguments_raise(kwargs, err, word) -> None:
    with pytest.raises(err, match=word):
        pc.simulate_batch(P, pc.SlidingModeController(P), **KW, **kwargs)


def test_shared_arguments_are_not_blamed_on_a_run() -> None:
    c = pc.SlidingModeController(P)
    for kwargs, word in [({"valve_time_constant": -1.0}, "valve_time_constant"),
                         ({"duration": 0.0, "x_ref": X, "k_ref": K}, "duration")]:
        with pytest.raises(pc.InputError, match=f"^argument {word}") as info:
            pc.simulate_batch(P, c, n=3, **{**KW, **kwargs})
        assert "run" not in str(info.value)


@pytest.mark.parametrize(("kwargs", "word"), [
    # 10,000 runs x 2e6 samples: refused before the (N, T) outputs are allocated
    ({"duration": 2000.0, "n": 10_000}, "record_every"),
    ({"n": 10**9, "record_every": 0}, "at most 1000000"),
    ({"n": 2**62, "record_every": 0}, "at most 1000000"),
])
def test_a_batch_too_large_is_refused_before_allocating(kwargs, word) -> None:
    with pytest.raises(pc.InputError, match=word):
        pc.simulate_batch(P, pc.SlidingModeController(P), **{**KW, **kwargs})


def test_results_have_short_reprs() -> None:
    c = pc.SlidingModeController(P)
    r = pc.simulate(P, c, **KW)
    assert repr(r).startswith("SimResult(400 samples") and len(repr(r)) < 200
    b = pc.simulate_batch(P, c, n=2, **KW)
    assert repr(b) == "BatchResult(2 runs x 400 samples, every 0.001 s)"


@pytest.mark.parametrize("threads", [None, 1, 2])
def test_per_run_controllers_laws_sensors_and_walls_are_bitwise_single_runs(threads) -> None:
    """One batch holding different controllers (3-way and 4-way, every
    mode), contact laws (proposed, PI, impedance), sensors, seeds, valve
    lags and fixed or moving walls equals running each alone."""
    laws = [pc.ContactForceLaw(50.0, 987.0, release=1.0),
            pc.ContactForceLaw(50.0, 987.0, release=1.0, keep_damping=True),
            pc.ContactForceLaw(50.0, 987.0, release=1.0, force_p=0.5, force_i=30.0),
            pc.ImpedanceLaw(P, pc.Reference.linear([0.0, 0.8], [-0.02, 0.01]), 6e3, 500.0, 1.0, 50.0),
            pc.ContactForceLaw(20.0, 387.0, release=1.0),
            pc.ImpedanceLaw(P, 0.005, 6e3, 500.0, 0.0, 50.0, release=1.0)]
    ctrls = [pc.SlidingModeController(P, mode="track"), pc.FourWayForceController(P),
             pc.SlidingModeController(P, mode="min_stiffness"), pc.SlidingModeController(P, mode="max_stiffness"),
             pc.SlidingModeController(P, k=(3e3, 3e5)), pc.FourWayForceController(P, k=4e3)]
    sensors = [pc.Sensors(pressure_noise=200.0, force_noise=0.2, delay=True, seed=1), None,
               pc.Sensors(delay=True), pc.Sensors(pressure_noise=50.0), pc.Sensors(force_noise=1.0),
               pc.Sensors(pressure_noise=200.0, delay=True)]
    walls = np.array([[0.0, 1e5, 200.0, 0.0, 0.0], [0.005, 1e6, 600.0, 1e-5, 40.0], [0.0, 1e4, 60.0, 0.0, 0.0],
                      [0.002, 3e5, 300.0, 2e-5, 15.0], [0.0, 1e7, 2e3, 0.0, 0.0], [0.001, 1e5, 200.0, 1e-4, 5.0]])
    taus = np.array([1.6e-3, 1e-3, 5e-3, 1e-4, 2e-3, 1.6e-3])
    states = np.tile([-0.02, 0.0, 3e5, 2.8e5], (6, 1))
    kw = {"duration": 0.8, "dt_control": 1e-3, "substeps": 20}
    b = pc.simulate_batch(P, ctrls, force_law=laws, k_ref=6000.0, walls=walls, sensors=sensors,
                          valve_time_constant=taus, states=states, threads=threads, **kw)
    for i in range(6):
        r = pc.simulate(P, ctrls[i], force_law=laws[i], k_ref=6000.0, wall=tuple(walls[i]), sensors=sensors[i],
                        valve_time_constant=float(taus[i]), state=tuple(states[i]), **kw)
        for name, col in r.arrays().items():
            np.testing.assert_array_equal(getattr(b, name)[i], col, err_msg=f"run {i}: {name}")
        assert tuple(b.final_state[i]) == r.final_state
        assert np.any(r.f_env_peak > 0), f"run {i} touched its wall"
    # per-run seeds replace the sensors' seed, run by run
    sb = pc.simulate_batch(P, ctrls[0], force_law=laws[0], k_ref=6000.0, wall=(0.0, 1e5, 200.0),
                           sensors=sensors[0], seeds=[5, 6, 2**64 - 1], states=states[:3], **kw)
    for i, s in enumerate([5, 6, 2**64 - 1]):
        r = pc.simulate(P, ctrls[0], force_law=laws[0], k_ref=6000.0, wall=(0.0, 1e5, 200.0),
                        sensors=sensors[0].with_seed(s), state=tuple(states[i]), **kw)
        np.testing.assert_array_equal(sb.f_meas[i], r.f_meas)
    assert not np.array_equal(sb.f_meas[0], sb.f_meas[1])
    # the objects passed in are untouched: their latches are still open
    assert not any(law.in_contact for law in laws)
    with pytest.raises(pc.InputError, match="force_law has 6 runs but controller has 2"):
        pc.simulate_batch(P, ctrls[:2], force_law=laws, k_ref=6000.0, **kw)
    with pytest.raises(pc.PneuctlTypeError, match=r"'controller'\[1\]"):
        pc.simulate_batch(P, [ctrls[0], "fast"], force_law=laws[0], k_ref=6000.0, **kw)
    with pytest.raises(pc.InputError, match="seeds needs sensors"):
        pc.simulate_batch(P, ctrls[0], force_law=laws[0], k_ref=6000.0, seeds=[1, 2], **kw)


def _mixed_batch(n: int) -> dict:
    """A batch of n runs (n no lane count divides) mixing every controller
    and mode, contact laws (proposed, PI, impedance with latch), sensors
    with noise and delay, valve lags and fixed or moving walls."""
    laws = [pc.ContactForceLaw(50.0, 987.0, release=1.0),
            pc.ContactForceLaw(50.0, 987.0, release=1.0, force_p=0.5, force_i=30.0),
            pc.ImpedanceLaw(P, pc.Reference.linear([0.0, 0.8], [-0.02, 0.01]), 6e3, 500.0, 1.0, 50.0),
            pc.ImpedanceLaw(P, 0.005, 6e3, 500.0, 0.0, 50.0, release=1.0),
            pc.ContactForceLaw(20.0, 387.0, release=1.0, keep_damping=True)]
    ctrls = [pc.SlidingModeController(P, mode="track"), pc.FourWayForceController(P),
             pc.SlidingModeController(P, mode="min_stiffness"), pc.SlidingModeController(P, mode="max_stiffness"),
             pc.SlidingModeController(P, k=(3e3, 3e5))]
    sensors = [pc.Sensors(pressure_noise=200.0, force_noise=0.2, delay=True, seed=1), None,
               pc.Sensors(delay=True), pc.Sensors(pressure_noise=50.0, seed=4)]
    rng = np.random.default_rng(7)
    walls = np.column_stack([rng.uniform(-0.005, 0.01, n), 10 ** rng.uniform(4, 6.5, n), rng.uniform(50, 600, n),
                             np.where(np.arange(n) % 3 == 0, rng.uniform(0, 1e-4, n), 0.0), rng.uniform(1, 30, n)])
    return {
        "controller": [ctrls[i % len(ctrls)] for i in range(n)],
        "force_law": [laws[i % len(laws)] for i in range(n)],
        "sensors": [sensors[i % len(sensors)] for i in range(n)],
        "walls": walls,
        "valve_time_constant": rng.uniform(2e-4, 3e-3, n),
        "states": np.column_stack([rng.uniform(-0.03, -0.01, n), np.zeros(n), rng.uniform(2e5, 4e5, n),
                                   rng.uniform(2e5, 4e5, n)]),
        "plant": {"mass": rng.uniform(8.0, 12.0, n), "kappa": np.where(np.arange(n) % 2 == 0, 1.4, 1.3)},
        "k_ref": 6000.0, "duration": 0.3, "substeps": 20,
    }


@pytest.mark.parametrize("threads", [1, 2])
def test_every_simd_path_is_bitwise_the_scalar_one_and_the_runs_alone(threads) -> None:
    kw = _mixed_batch(23)
    paths = pc.simd_paths()
    assert paths["available"][:2] == ["scalar", "sse2"] and paths["default"] in paths["available"]
    scalar = pc.simulate_batch(P, simd="scalar", threads=threads, **kw)
    for path in paths["available"]:
        b = pc.simulate_batch(P, simd=path, threads=threads, **kw)
        for name, col in scalar.arrays.items():
            np.testing.assert_array_equal(b.arrays[name], col, err_msg=f"{path}: {name}")
        np.testing.assert_array_equal(b.final_state, scalar.final_state, err_msg=path)
    for i in (0, 7, 22):
        r = pc.simulate(P.replace(mass=kw["plant"]["mass"][i], kappa=kw["plant"]["kappa"][i]), kw["controller"][i],
                        force_law=kw["force_law"][i], sensors=kw["sensors"][i], wall=tuple(kw["walls"][i]),
                        valve_time_constant=float(kw["valve_time_constant"][i]), state=tuple(kw["states"][i]),
                        k_ref=6000.0, duration=0.3, substeps=20)
        for name, col in r.arrays().items():
            np.testing.assert_array_equal(getattr(scalar, name)[i], col, err_msg=f"run {i}: {name}")


def test_simd_paths_are_chosen_by_name_or_environment(monkeypatch) -> None:
    kw = {"n": 3, **KW}
    with pytest.raises(pc.InputError, match="simd"):
        pc.simulate_batch(P, pc.SlidingModeController(P), simd="neon", **kw)
    with pytest.raises(pc.PneuctlTypeError, match="simd"):
        pc.simulate_batch(P, pc.SlidingModeController(P), simd=4, **kw)
    monkeypatch.setenv("PNEUCTL_SIMD", "scalar")
    assert pc.simd_paths()["default"] == "scalar"
    b = pc.simulate_batch(P, pc.SlidingModeController(P), **kw)
    monkeypatch.setenv("PNEUCTL_SIMD", "sse2")
    np.testing.assert_array_equal(pc.simulate_batch(P, pc.SlidingModeController(P), **kw).x, b.x)
    monkeypatch.setenv("PNEUCTL_SIMD", "nonsense")
    with pytest.raises(pc.InputError, match="simd"):
        pc.simulate_batch(P, pc.SlidingModeController(P), **kw)


def test_fidelity_runs_beside_lane_runs_on_every_path() -> None:
    """Default-plant runs go in SIMD lanes, full-plant runs alone on their
    own plant: both are still each run alone, on every path, and the
    default runs' extra columns are their constants (T, T, 0, Eq. (18))."""
    c = pc.SlidingModeController(P)
    fid = [pc.Fidelity.full_plant(P) if i % 5 == 2 else None for i in range(13)]
    kw = {"duration": 0.1, "x_ref": pc.Reference.sine(0.02, 1.0), "k_ref": 6000.0, "fidelity": fid,
          "states": np.column_stack([np.linspace(-0.02, 0.02, 13), np.zeros(13), np.full(13, 3.5e5),
                                     np.full(13, 3.4e5)])}
    for path in pc.simd_paths()["available"]:
        b = pc.simulate_batch(P, c, simd=path, **kw)
        for i in (0, 2, 7, 12):
            r = pc.simulate(P, c, duration=0.1, x_ref=kw["x_ref"], k_ref=6000.0, fidelity=fid[i],
                            state=tuple(kw["states"][i]))
            np.testing.assert_array_equal(b.x[i], r.x, err_msg=f"{path}: run {i}")
            if fid[i] is not None:
                np.testing.assert_array_equal(b.k_true[i], r.k_true, err_msg=f"{path}: run {i}")
            else:
                np.testing.assert_array_equal(b.k_true[i], b.k[i])
                assert np.all(b.t_a[i] == P.temperature) and np.all(b.z[i] == 0.0)


def test_integer_seed_arrays_keep_every_bit() -> None:
    """Seeds above 2**53 in a uint64 array are the seeds given (a float64
    intake would round their low bits away, and the runs' noise with them)."""
    big = [2**63 + 12345, 2**53 + 1, 7]
    kw = {"duration": 0.02, "x_ref": 0.0, "k_ref": 6000.0, "sensors": pc.Sensors(pressure_noise=300.0)}
    c = pc.SlidingModeController(P)
    from_list = pc.simulate_batch(P, c, seeds=big, **kw)
    from_array = pc.simulate_batch(P, c, seeds=np.array(big, dtype=np.uint64), **kw)
    np.testing.assert_array_equal(from_array.p_a, from_list.p_a)
    alone = pc.simulate(P, c, duration=0.02, x_ref=0.0, k_ref=6000.0, sensors=pc.Sensors(pressure_noise=300.0,
                                                                                           seed=big[0]))
    np.testing.assert_array_equal(from_array.p_a[0], alone.p_a)
    # 2**53 + 1 and 2**53 differ: the low bit reached the generator.
    near = pc.simulate_batch(P, c, seeds=np.array([2**53], dtype=np.uint64), **kw)
    assert not np.array_equal(near.p_a[0], from_array.p_a[1])


@pytest.mark.skipif(not hasattr(os, "fork"), reason="fork")
def test_a_forked_child_runs_batches_after_the_parent_used_the_pool() -> None:
    """rayon's global pool has no threads in a forked child; the child gets a
    pool of its own instead of waiting forever (multiprocessing "fork",
    pre-fork servers, Dask nannies)."""
    script = textwrap.dedent("""
        import os, sys
        import numpy as np
        import pneuctl as pc
        P = pc.ActuatorParams()
        c = pc.SlidingModeController(P)
        # 64 runs one by one (the scalar path): enough parallel work that rayon hands it to its workers
        states = np.column_stack([np.linspace(-0.02, 0.02, 64), np.zeros(64), np.full(64, 3.5e5), np.full(64, 3.4e5)])
        kw = dict(duration=0.05, x_ref=0.0, k_ref=6000.0, states=states, simd="scalar")
        want = pc.simulate_batch(P, c, **kw).final_state      # the parent uses the global pool
        pid = os.fork()
        if pid == 0:
            got = pc.simulate_batch(P, c, **kw).final_state   # the child: its own pool
            again = pc.simulate_batch(P, c, **kw).final_state
            os._exit(0 if (got == want).all() and (again == want).all() else 3)
        _, status = os.waitpid(pid, 0)
        print("CHILD", os.waitstatus_to_exitcode(status))
    """)
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60, check=False)
    assert r.stdout.split() == ["CHILD", "0"], (r.stdout, r.stderr)
