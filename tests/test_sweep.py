"""pneuctl.sweep: chunks on any executor give, bitwise, one simulate_batch
call over every run; reductions run on the workers; a failed chunk names its
runs; seeds derived per run do not depend on the chunking or the workers.

Executors tested: none (this process), ThreadPoolExecutor, ProcessPoolExecutor
(spawn), a multiprocessing Pool (the apply_async interface Ray's
ray.util.multiprocessing.Pool shares), and a real dask.distributed
LocalCluster (2 worker processes, 1 thread each) started here, skipped when
dask is not installed (CI installs the extra)."""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import functools
import multiprocessing as mp
import os
import pickle
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

import pneuctl as pc
from pneuctl.sweep import METRIC_NAMES, auto_chunk_size, batch_metrics, chunk_bounds, run_seeds

P = pc.ActuatorParams()
X = pc.Reference.sine(0.04, 0.5)
K = pc.Reference.sine(3000.0, 0.5, offset=8000.0)
N = 12


def mixed() -> dict:
    """12 runs that differ in everything simulate_batch takes per run:
    controllers (3-way in every mode, 4-way), contact laws (proposed, PI,
    impedance), sensors, walls (fixed and moving), valve lags, states,
    plant overrides (model overrides, k and phi: see the conversions' test,
    they apply to a 3-way controller only)."""
    laws = [pc.ContactForceLaw(50.0, 987.0, release=1.0), pc.ContactForceLaw(50.0, 987.0, release=1.0,
                                                                             keep_damping=True),
            pc.ContactForceLaw(50.0, 987.0, release=1.0, force_p=0.5, force_i=30.0),
            pc.ImpedanceLaw(P, pc.Reference.linear([0.0, 0.8], [-0.02, 0.01]), 6e3, 500.0, 1.0, 50.0)] * 3
    ctrls = [pc.SlidingModeController(P, mode="track"), pc.FourWayForceController(P),
             pc.SlidingModeController(P, mode="min_stiffness"), pc.SlidingModeController(P, k=(3e3, 3e5))] * 3
    sensors = [pc.Sensors(pressure_noise=200.0, force_noise=0.2, delay=True, seed=1), None,
               pc.Sensors(delay=True), pc.Sensors(pressure_noise=50.0, force_noise=0.5, seed=9)] * 3
    walls = np.array([[0.0, 1e5, 200.0, 0.0, 0.0], [0.005, 1e6, 600.0, 1e-5, 40.0], [0.0, 1e4, 60.0, 0.0, 0.0],
                      [0.002, 3e5, 300.0, 2e-5, 15.0]] * 3)
    return {"controller": ctrls, "force_law": laws, "k_ref": 6000.0, "walls": walls, "sensors": sensors,
            "valve_time_constant": np.linspace(1e-4, 3e-3, N),
            "states": np.tile([-0.02, 0.0, 3e5, 2.8e5], (N, 1)) + np.linspace(0, 1e-3, N)[:, None] * [1, 0, 0, 0],
            "plant": {"mass": np.linspace(9.0, 12.0, N), "coulomb_friction": np.linspace(0.0, 5.0, N)},
            "duration": 0.3, "substeps": 10}


def assert_same_batch(s: pc.BatchResult, b: pc.BatchResult) -> None:
    assert set(s.arrays) == set(b.arrays)
    for name, col in b.arrays.items():
        assert s.arrays[name].dtype == col.dtype, name
        np.testing.assert_array_equal(s.arrays[name], col, err_msg=name)
    np.testing.assert_array_equal(s.final_state, b.final_state)
    assert s.dt_control == b.dt_control


def reference(kw: dict) -> pc.BatchResult:
    kw = dict(kw)
    return pc.simulate_batch(P, kw.pop("controller"), **kw)


def run(kw: dict, **opts) -> pc.SweepResult:
    kw = dict(kw)
    return pc.sweep(P, kw.pop("controller"), **opts, **kw)


# ------------------------------------------------------------------------------------------------ executors

@pytest.fixture(scope="module")
def process_pool():
    with cf.ProcessPoolExecutor(2, mp_context=mp.get_context("spawn")) as ex:
        yield ex


@pytest.fixture(scope="module")
def mp_pool():
    with mp.get_context("spawn").Pool(2) as pool:
        yield pool


@pytest.fixture(params=["none", "threads", "processes", "mp_pool", "dask", "dask_executor"])
def executor(request):
    if request.param == "threads":
        with cf.ThreadPoolExecutor(2) as ex:
            yield ex
    elif request.param == "processes":
        yield request.getfixturevalue("process_pool")
    elif request.param == "mp_pool":
        yield request.getfixturevalue("mp_pool")
    elif request.param.startswith("dask"):
        client = request.getfixturevalue("dask_client")  # conftest.py: a real LocalCluster
        yield client if request.param == "dask" else client.get_executor()
    else:
        yield None


def test_sweep_is_bitwise_one_simulate_batch(executor) -> None:
    kw = mixed()
    b = reference(kw)
    s = run(kw, executor=executor, chunk_size=5)  # 5 + 5 + 2: a short last chunk
    assert isinstance(s, pc.BatchResult) and s.chunks == ((0, 5), (5, 10), (10, 12))
    assert_same_batch(s, b)
    assert np.all(s.chunk_seconds > 0) and s.elapsed > 0
    # the per-run arguments became columns
    assert list(s.overrides["controller"][:2]) == ["SlidingModeController(track)", "FourWayForceController"]
    np.testing.assert_array_equal(s.overrides["plant.mass"], kw["plant"]["mass"])
    np.testing.assert_array_equal(s.overrides["wall_freq"], kw["walls"][:, 4])


def test_reductions_on_the_workers(executor) -> None:
    kw = mixed()
    b = reference(kw)
    final = run(kw, executor=executor, chunk_size=4, reduce="final")
    np.testing.assert_array_equal(final.final_state, b.final_state)
    assert final.arrays == {} and final.reduce == "final"
    with pytest.raises(pc.InputError, match="no trace kept"):
        final[0]
    met = run(kw, executor=executor, chunk_size=7, reduce="metrics")
    for i in range(N):  # bitwise each run's SimResult.metrics()
        for k, v in b[i].metrics().items():
            np.testing.assert_array_equal(met.metrics[k][i], v, err_msg=f"run {i} {k}")
    got = run(kw, executor=executor, chunk_size=5, reduce=functools.partial(_peaks, scale=2.0))
    np.testing.assert_array_equal(got.value["peak"], 2.0 * np.max(b.f_env_peak, axis=1))
    assert got.value["runs"] == list(range(N))  # lists concatenated in run order
    assert len(got) == N and got.final_state.shape == (N, 0)  # it keeps only what the callable returns


def _peaks(batch: pc.BatchResult, runs: np.ndarray, scale: float) -> dict:
    """A callable reduction (module level: it pickles to process workers)."""
    return {"peak": scale * np.max(batch.f_env_peak, axis=1), "runs": [int(i) for i in runs]}


def _bad_length(batch: pc.BatchResult, runs: np.ndarray) -> list:
    return [0.0]


def _raises(batch: pc.BatchResult, runs: np.ndarray) -> list:
    if 7 in runs:
        raise ZeroDivisionError("my reduction failed")
    return list(runs)


@pytest.mark.parametrize("executor", ["none", "processes", "dask"], indirect=True)
def test_a_failed_chunk_names_its_runs_and_keeps_its_class(executor) -> None:
    kw = {"duration": 0.05, "x_ref": X, "k_ref": K, "plant": {"mass": np.r_[np.full(25, 10.0), -1.0, np.ones(4)]}}
    with pytest.raises(pc.ParameterError, match=r"^runs 20-29: run 25: parameter mass = -1 is invalid") as info:
        pc.sweep(P, pc.SlidingModeController(P), executor=executor, chunk_size=10, **kw)
    assert isinstance(info.value, pc.PneuctlError) and isinstance(info.value, ValueError)
    with pytest.raises(ZeroDivisionError, match=r"^runs 5-9: my reduction failed"):
        pc.sweep(P, pc.SlidingModeController(P), executor=executor, chunk_size=5, reduce=_raises, n=12,
                 duration=0.01, x_ref=0.0, k_ref=6000.0)
    # (every chunk fails here: the first to finish is named)
    with pytest.raises(pc.InputError, match=r"^runs (0-3|4-7): reduce _bad_length returned 1 entries for 4 runs"):
        pc.sweep(P, pc.SlidingModeController(P), executor=executor, chunk_size=4, reduce=_bad_length, n=8,
                 duration=0.01, x_ref=0.0, k_ref=6000.0)
    # a shared argument wrong: the first chunk's runs are named, the class kept
    with pytest.raises(pc.InputError, match=r"^runs (0-9|10-19): argument duration"):
        pc.sweep(P, pc.SlidingModeController(P), executor=executor, chunk_size=10, n=20, duration=-1.0, x_ref=X,
                 k_ref=K)


# ------------------------------------------------------------------------------------------------ seeds

def test_run_seeds_are_seedsequence_spawn_per_global_index() -> None:
    kids = np.random.SeedSequence(1234).spawn(40)
    want = [int(k.generate_state(1, np.uint64)[0]) for k in kids]
    assert run_seeds(1234, 0, 40) == want
    assert run_seeds(1234, 17, 23) == want[17:23]
    assert len(set(want)) == 40 and max(want) > 2**53  # 64-bit seeds, every run its own


def _noise_kw(n: int) -> dict:
    return {"duration": 0.1, "x_ref": X, "k_ref": K, "sensors": pc.Sensors(pressure_noise=300.0, force_noise=0.3),
            "plant": {"mass": np.linspace(9.0, 12.0, n)}}


@pytest.mark.parametrize("executor", ["none", "processes", "dask"], indirect=True)
def test_seeded_results_do_not_depend_on_chunks_or_workers(executor) -> None:
    n = 23
    kw = _noise_kw(n)
    c = pc.SlidingModeController(P)
    want = pc.simulate_batch(P, c, seeds=run_seeds(77, 0, n), **kw)
    assert not np.array_equal(want.p_a[0], want.p_a[1])  # every run its own noise
    for size in (1, 6, 23, None):
        s = pc.sweep(P, c, executor=executor, chunk_size=size, seed=77, **kw)
        assert_same_batch(s, want)
        np.testing.assert_array_equal(s.overrides["seed"], np.array(run_seeds(77, 0, n), dtype=np.uint64))
    # one worker, the other chunking: the same runs
    with cf.ThreadPoolExecutor(1) as one:
        assert_same_batch(pc.sweep(P, c, executor=one, chunk_size=4, seed=77, **kw), want)
    # without seed=, the seeds simulate_batch would use (here: the shared sensors' seed on every run)
    assert_same_batch(pc.sweep(P, c, executor=executor, chunk_size=5, **kw), pc.simulate_batch(P, c, **kw))


def test_seed_arguments_are_checked() -> None:
    c = pc.SlidingModeController(P)
    with pytest.raises(pc.InputError, match="seed needs sensors"):
        pc.sweep(P, c, seed=1, n=2, duration=0.01, x_ref=0.0, k_ref=6000.0)
    with pytest.raises(pc.InputError, match="not both"):
        pc.sweep(P, c, seed=1, seeds=[1, 2], sensors=pc.Sensors(), duration=0.01, x_ref=0.0, k_ref=6000.0)
    with pytest.raises(pc.PneuctlTypeError, match="'seed'"):
        pc.sweep(P, c, seed=1.5, n=2, sensors=pc.Sensors(), duration=0.01, x_ref=0.0, k_ref=6000.0)
    with pytest.raises(pc.InputError, match="seed = -1"):
        pc.sweep(P, c, seed=-1, n=2, sensors=pc.Sensors(), duration=0.01, x_ref=0.0, k_ref=6000.0)


def test_run_seeds_checks_its_arguments_as_sweep_checks_seed() -> None:
    """np.matrix as a seed crashed the process (SIGSEGV in numpy): in a subprocess, so that the old
    crash fails this test instead of ending pytest."""
    code = textwrap.dedent("""
        import numpy as np, pneuctl as pc
        from pneuctl.sweep import run_seeds
        try:
            run_seeds(np.matrix([[1.0, 2.0]]), 0, 4)
        except pc.PneuctlTypeError as e:
            print("REFUSED", e)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and out.stdout.startswith("REFUSED argument 'seed'"), (out.returncode, out.stderr)
    c = pc.SlidingModeController(P)
    for bad, err in [(-1, pc.InputError), (2**64, pc.InputError), (1.5, pc.PneuctlTypeError),
                     (True, pc.PneuctlTypeError), ("7", pc.PneuctlTypeError)]:
        with pytest.raises(err, match="seed") as a:
            run_seeds(bad, 0, 4)
        with pytest.raises(err, match="seed") as b:
            pc.sweep(P, c, seed=bad, n=2, sensors=pc.Sensors(), duration=0.01, x_ref=0.0, k_ref=6000.0)
        assert str(a.value) == str(b.value)
    assert run_seeds(np.uint64(5), np.int64(1), 3) == run_seeds(5, 1, 3)
    for start, stop, word in [(3, 2, "stop = 2"), (-1, 2, "start = -1"), (0, 1.0, "'stop'")]:
        with pytest.raises(pc.PneuctlError, match=word):
            run_seeds(0, start, stop)


def test_unbounded_work_is_refused_before_it_starts() -> None:
    """run_seeds(0, 0, 1e9) ran for minutes, chunk_bounds(2**62, 1) for a minute, sweep(n=1e9,
    reduce='final') for its first chunk before numpy's MemoryError: each is refused at once now,
    with the bound."""
    import time

    c = pc.SlidingModeController(P)
    t0 = time.perf_counter()
    with pytest.raises(pc.InputError, match="at most 1000000 at once"):
        run_seeds(0, 0, 10**9)
    with pytest.raises(pc.PneuctlTypeError, match="'stop'"):
        run_seeds(0, 0, 1e9)
    with pytest.raises(pc.InputError, match=r"n_runs = 4611686018427387904 .* \[0, 10000000000\]"):
        chunk_bounds(2**62, 1)
    with pytest.raises(pc.InputError, match="more than 1e\\+06 chunks"):
        chunk_bounds(10**9, 1)
    for n in (10**9, 10**10):
        with pytest.raises(pc.InputError, match=r"keeps 32 B per run .* at most 8 GiB"):
            pc.sweep(P, c, n=n, duration=1.0, x_ref=0.0, k_ref=6000.0, reduce="final")
    with pytest.raises(pc.InputError, match="keeps 104 B per run"):
        pc.sweep(P, c, n=10**8, duration=1e-3, x_ref=0.0, k_ref=6000.0, reduce="metrics")
    assert time.perf_counter() - t0 < 1.0


def test_the_helpers_raise_the_projects_errors() -> None:
    with pytest.raises(pc.InputError, match=r"chunk_size = 0 is invalid: must be within \[1, 1000000\]"):
        chunk_bounds(10, 0)
    with pytest.raises(pc.PneuctlTypeError, match="'n_runs'"):
        chunk_bounds(10.0, 2)
    assert chunk_bounds(0, 3) == []
    c = pc.SlidingModeController(P)
    for duration, word in [(None, "'duration': sweep.. needs the run length"), ("1", "'duration'")]:
        with pytest.raises(pc.PneuctlTypeError, match=word):
            pc.sweep(P, c, n=2, duration=duration, x_ref=0.0, k_ref=6000.0)


def test_metric_names_are_batch_metrics_keys() -> None:
    b = pc.simulate_batch(P, pc.SlidingModeController(P), n=2, duration=0.01, x_ref=0.0, k_ref=6000.0)
    assert tuple(batch_metrics(b)) == METRIC_NAMES


# ------------------------------------------------------------------------------------------------ size

def test_more_than_a_million_runs_through_chunks() -> None:
    """1,000,003 runs of one controller sample each (record_every=0,
    reduce="final"): beyond simulate_batch's 1e6 per call, in 4 chunks."""
    c = pc.SlidingModeController(P)
    n = pc._core.MAX_RUNS + 3
    with pytest.raises(pc.InputError, match="at most 1000000"):
        pc.simulate_batch(P, c, n=n, duration=1e-3, x_ref=0.0, k_ref=6000.0, record_every=0)
    s = pc.sweep(P, c, n=n, duration=1e-3, x_ref=0.0, k_ref=6000.0, reduce="final", record_every=0)
    assert len(s) == n and len(s.chunks) >= 2 and all(b - a <= pc._core.MAX_RUNS for a, b in s.chunks)
    one = pc.simulate(P, c, duration=1e-3, x_ref=0.0, k_ref=6000.0, record_every=0).final_state
    assert np.array_equal(s.final_state[0], one) and np.array_equal(s.final_state[-1], one)
    assert np.all(s.final_state == s.final_state[0])


def test_chunking_rule() -> None:
    assert chunk_bounds(10, 4) == [(0, 4), (4, 8), (8, 10)]
    assert chunk_bounds(3, 10) == [(0, 3)]
    # 1e5 runs of 0.2 s (2000 plant steps), 200 samples, on 2 workers: capped by the trace memory
    assert auto_chunk_size(100_000, 2000, 200, 2) == 1250
    assert auto_chunk_size(100_000, 2000, 0, 2) == 12_500        # ceil(N / (4 x 2))
    assert auto_chunk_size(10**8, 10, 0, 1) == pc._core.MAX_RUNS   # simulate_batch's limit
    assert auto_chunk_size(10**8, 10, 0, 64) == 390_625           # 4 chunks per worker
    assert auto_chunk_size(100, 2000, 0, 2) == 100                 # tiny runs: one chunk of >= 2e6 steps
    assert auto_chunk_size(1000, 10**8, 0, 2) == 1                 # a long run: one per chunk
    for n, steps, rec, w in [(1, 1, 1, 1), (10**7, 60_000, 6000, 3), (12345, 2000, 0, 7)]:
        size = auto_chunk_size(n, steps, rec, w)
        assert 1 <= size <= min(n, pc._core.MAX_RUNS)


def test_a_trace_too_large_is_refused_before_running() -> None:
    with pytest.raises(pc.InputError, match="record_every"):
        pc.sweep(P, pc.SlidingModeController(P), n=10**6, duration=200.0, x_ref=0.0, k_ref=6000.0)


# ------------------------------------------------------------------------------------------------ arguments

@pytest.mark.parametrize(("opts", "err", "word"), [
    ({"controller_list": 3, "n": 4}, pc.InputError, "n has 4"),
    ({"plant": {"mass": np.ones(3)}, "states": np.zeros((2, 4))}, pc.InputError, "states has 2 runs"),
    ({"velocity": 1.0, "n": 2}, pc.PneuctlTypeError, "velocity"),
    ({"plant": "heavy"}, pc.PneuctlTypeError, "'plant'"),
    ({"phi": "wide"}, pc.PneuctlTypeError, "'phi'"),
    ({}, pc.InputError, "give the sweep's size"),
    ({"n": 0}, pc.InputError, "at least 1 run"),
    ({"n": 2, "reduce": "mean"}, pc.InputError, "reduce = 'mean'"),
    ({"n": 2, "reduce": 3}, pc.PneuctlTypeError, "'reduce'"),
    ({"n": 2, "chunk_size": 0}, pc.InputError, "chunk_size = 0"),
    ({"n": 2, "chunk_size": 2.5}, pc.PneuctlTypeError, "chunk_size"),
    ({"n": 2, "executor": "dask"}, pc.PneuctlTypeError, "'executor'"),
    ({"n": 2, "reduce": "metrics", "record_every": 0}, pc.InputError, "record_every >= 1"),
])
def test_bad_sweep_arguments_raise_naming_them(opts, err, word) -> None:
    opts = dict(opts)
    ctrl = [pc.SlidingModeController(P)] * opts.pop("controller_list") if "controller_list" in opts else \
        pc.SlidingModeController(P)
    with pytest.raises(err, match=word):
        pc.sweep(P, ctrl, duration=0.01, x_ref=0.0, k_ref=6000.0, **opts)


def test_missing_duration_is_named() -> None:
    with pytest.raises(pc.PneuctlTypeError, match="duration"):
        pc.sweep(P, pc.SlidingModeController(P), n=2, x_ref=0.0, k_ref=6000.0)


# ------------------------------------------------------------------------------------------------ results

def test_results_convert_pickle_and_show_short() -> None:
    kw = {"duration": 0.3, "x_ref": X, "k_ref": K, "plant": {"mass": np.linspace(9.0, 12.0, 6)},
          "k": np.column_stack([np.linspace(2e3, 6e3, 6), np.full(6, 5e5)]),
          "model": {"damping": np.linspace(10.0, 16.0, 6)}}
    c = pc.SlidingModeController(P)
    s = pc.sweep(P, c, chunk_size=4, **kw)
    assert repr(s).startswith("SweepResult(6 runs x 300 samples, reduce='trace', 2 chunks")
    back = pickle.loads(pickle.dumps(s))
    assert_same_batch(back, s)
    assert back.overrides.keys() == s.overrides.keys() and isinstance(back, pc.SweepResult)
    assert_same_batch(s, pc.simulate_batch(P, c, **kw))
    pd = pytest.importorskip("pandas")
    df = s.to_pandas()
    assert isinstance(df, pd.DataFrame) and len(df) == 6 and df.index.name == "run"
    assert {"plant.mass", "model.damping", "k1", "k2", "rms_x", "rms_k_rel", "x_final"} <= set(df.columns)
    np.testing.assert_array_equal(df["rms_f"].to_numpy(), batch_metrics(s)["rms_f"])
    np.testing.assert_array_equal(df["k1"].to_numpy(), kw["k"][:, 0])
    xr = pytest.importorskip("xarray")
    ds = s.to_xarray()
    assert isinstance(ds, xr.Dataset) and ds["x"].dims == ("run", "time") and ds.sizes["time"] == 300
    np.testing.assert_array_equal(ds["x"].values, s.x)
    np.testing.assert_array_equal(ds["mass"].values, kw["plant"]["mass"])
    np.testing.assert_array_equal(ds["time"].values, s.t[0])
    met = pc.sweep(P, c, reduce="metrics", **kw)
    assert list(met.to_pandas()["rms_x"]) == list(met.metrics["rms_x"])
    assert met.to_xarray()["rms_f"].dims == ("run",)


def test_a_missing_library_is_a_clear_pneuctl_error(monkeypatch) -> None:
    s = pc.sweep(P, pc.SlidingModeController(P), n=2, duration=0.01, x_ref=0.0, k_ref=6000.0, reduce="final")
    monkeypatch.setitem(sys.modules, "pandas", None)  # import pandas now raises ImportError
    monkeypatch.setitem(sys.modules, "xarray", None)
    for method, lib in ((s.to_pandas, "pandas"), (s.to_xarray, "xarray")):
        with pytest.raises(pc.PneuctlError, match=f"needs {lib}: pip install {lib}") as info:
            method()
        assert isinstance(info.value, ImportError)


def test_progress_only_on_a_terminal(monkeypatch, capsys) -> None:
    kw = {"n": 8, "duration": 0.01, "x_ref": 0.0, "k_ref": 6000.0, "reduce": "final", "chunk_size": 2}
    pc.sweep(P, pc.SlidingModeController(P), **kw)
    assert capsys.readouterr().err == ""  # pytest's stderr is no terminal
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True, raising=False)
    monkeypatch.setitem(sys.modules, "tqdm", None)  # the plain line
    pc.sweep(P, pc.SlidingModeController(P), **kw)
    assert "sweep: 8/8 runs (100 %)" in capsys.readouterr().err
    pc.sweep(P, pc.SlidingModeController(P), progress=False, **kw)
    assert capsys.readouterr().err == ""


def test_no_engine_is_imported_unless_passed() -> None:
    code = textwrap.dedent("""
        import sys, concurrent.futures as cf
        import pneuctl as pc
        P = pc.ActuatorParams()
        c = pc.SlidingModeController(P)
        pc.sweep(P, c, n=4, duration=0.01, x_ref=0.0, k_ref=6000.0, chunk_size=2)
        with cf.ThreadPoolExecutor(2) as ex:
            pc.sweep(P, c, n=4, duration=0.01, x_ref=0.0, k_ref=6000.0, chunk_size=2, executor=ex)
        print(sorted(m for m in ("dask", "distributed", "ray", "pandas", "xarray", "tqdm") if m in sys.modules))
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr


def test_ctrl_c_stops_a_sweep() -> None:
    """SIGINT 1 s into a sweep raises KeyboardInterrupt at once: in this
    process the running chunk stops (simulate_batch polls for it); on an
    executor the pending chunks are cancelled and the running ones stopped
    (see test_ctrl_c_stops_the_work_on_executors)."""
    code = textwrap.dedent("""
        import concurrent.futures as cf, os, signal, threading, time
        import pneuctl as pc
        P = pc.ActuatorParams()
        c = pc.SlidingModeController(P)
        sent = []
        def fire():
            time.sleep(1.0)
            sent.append(time.perf_counter())
            os.kill(os.getpid(), signal.SIGINT)
        for name in ("none", "threads"):
            ex = None if name == "none" else cf.ThreadPoolExecutor(2)
            sent.clear()
            threading.Thread(target=fire, daemon=True).start()
            try:
                r = pc.sweep(P, c, executor=ex, n=64, chunk_size=2, duration=200.0, x_ref=0.0, k_ref=6000.0,
                             record_every=0, reduce="final", progress=False)
                print(name, "FINISHED")
            except KeyboardInterrupt:
                print(name, f"INTERRUPTED {time.perf_counter() - sent[0]:.4f}")
            if ex is not None:
                ex.shutdown(wait=True, cancel_futures=True)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    lines = out.stdout.split("\n")
    assert len([x for x in lines if "INTERRUPTED" in x]) == 2, out.stdout + out.stderr
    for line in lines:
        if line:
            name, _, lag = line.split()
            assert float(lag) < 0.5, f"{name}: KeyboardInterrupt {float(lag):.3f} s after SIGINT"


STOP_SCRIPT = textwrap.dedent("""
    import concurrent.futures as cf, multiprocessing as mp, os, signal, sys, threading, time
    import pneuctl as pc

    def cpu(pid):
        with open(f"/proc/{pid}/stat") as f:
            v = f.read().rsplit(")", 1)[1].split()
        return (int(v[11]) + int(v[12])) / os.sysconf("SC_CLK_TCK")

    def alive_cpu(pids):
        out = 0.0
        for p in pids:
            try:
                out += cpu(p)
            except (FileNotFoundError, ProcessLookupError):
                pass
        return out

    if __name__ == "__main__":
        P = pc.ActuatorParams()
        c = pc.SlidingModeController(P)
        kind, use_with = sys.argv[1], sys.argv[2] == "with"
        make = (lambda: cf.ThreadPoolExecutor(2)) if kind == "threads" else (
            lambda: cf.ProcessPoolExecutor(2, mp_context=mp.get_context(kind)))
        kw = dict(n=64, chunk_size=2, duration=200.0, x_ref=0.0, k_ref=6000.0, record_every=0, reduce="final",
                  progress=False)
        sent = []
        def fire():
            time.sleep(float(sys.argv[3]))
            sent.append(time.perf_counter())
            os.kill(os.getpid(), signal.SIGINT)
        threading.Thread(target=fire, daemon=True).start()
        pids = []
        try:
            if use_with:
                with make() as ex:
                    pc.sweep(P, c, executor=ex, **kw)
            else:
                ex = make()
                pc.sweep(P, c, executor=ex, **kw)
            print("FINISHED")
        except KeyboardInterrupt:
            lag = time.perf_counter() - sent[0]
            pids = list(getattr(ex, "_processes", None) or {})
            time.sleep(0.3)  # the work stops within ~0.05 s; then nothing may compute
            a = time.process_time() + alive_cpu(pids)
            time.sleep(1.0)
            b = time.process_time() + alive_cpu(pids)
            print(f"INTERRUPTED {lag:.4f} {b - a:.4f}")
""")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize(("kind", "use_with"), [("threads", "with"), ("threads", "bare"), ("spawn", "with"),
                                                ("spawn", "bare"), ("fork", "bare")])
def test_ctrl_c_stops_the_work_on_executors(tmp_path, kind, use_with) -> None:
    """Ctrl-C stops the chunks in flight, not only the waiting: 0.3 s after
    the KeyboardInterrupt this process and the pool's workers use less than
    0.05 s of CPU over a second (before: the running chunks went on for
    ~2.6 s on threads and >= 10 s on processes; a ``with`` block delayed the
    interrupt by 2.3-3.3 s, waiting for them)."""
    (tmp_path / "stop.py").write_text(STOP_SCRIPT)
    delay = "1.0" if kind == "threads" else "4.0"  # spawned workers import pneuctl first
    out = subprocess.run([sys.executable, str(tmp_path / "stop.py"), kind, use_with, delay], capture_output=True,
                         text=True, timeout=180)
    line = out.stdout.strip().splitlines()[-1] if out.stdout.strip() else ""
    assert line.startswith("INTERRUPTED"), out.stdout + out.stderr
    _, lag, busy = line.split()
    assert float(lag) < 0.5, f"{kind} {use_with}: KeyboardInterrupt {float(lag):.3f} s after SIGINT"
    assert float(busy) < 0.05, f"{kind} {use_with}: {float(busy):.3f} s of CPU in the second after"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc, signals a process group")
def test_a_terminals_ctrl_c_stops_the_workers_batches(tmp_path) -> None:
    """A terminal's Ctrl-C reaches the whole process group: each worker stops
    its batch and the chunks still queued on it return at once."""
    code = STOP_SCRIPT.replace("threading.Thread(target=fire, daemon=True).start()",
                               "sent.append(time.perf_counter())")
    (tmp_path / "stop.py").write_text(code)
    p = subprocess.Popen([sys.executable, str(tmp_path / "stop.py"), "spawn", "bare", "0"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, start_new_session=True)
    time.sleep(5.0)
    os.killpg(p.pid, signal.SIGINT)
    out, err = p.communicate(timeout=60)
    line = out.strip().splitlines()[-1] if out.strip() else ""
    assert line.startswith("INTERRUPTED"), out + err
    assert float(line.split()[2]) < 0.05, line


@pytest.mark.filterwarnings("ignore:duration = :pneuctl.PneuctlWarning")  # a long run on purpose: it is stopped
def test_a_stopped_sweeps_queued_chunk_returns_at_once() -> None:
    from pneuctl.sweep import SweepStopped, _run_chunk, _Stop, _Task

    stop = _Stop()
    kw = {"duration": 3000.0, "x_ref": 0.0, "k_ref": 6000.0, "record_every": 0, "n": 1, "threads": 1}
    task = _Task(4, 6, P, pc.SlidingModeController(P), kw, "final", None, stop.path)
    stop.set()
    try:
        with pytest.raises(SweepStopped, match="runs 4-5: not run"):
            _run_chunk(task)
        with cf.ThreadPoolExecutor(1) as ex:  # a chunk running when the flag appears stops within ~20 ms
            other = _Stop()
            f = ex.submit(_run_chunk, _Task(0, 1, P, pc.SlidingModeController(P), kw, "final", None, other.path))
            time.sleep(0.3)
            t0 = time.perf_counter()
            other.set()
            with pytest.raises(SweepStopped, match="stopped, the sweep was stopped"):
                f.result(timeout=5)
            assert time.perf_counter() - t0 < 0.2
            # the thread runs later work as usual: its stop request was cleared
            assert len(ex.submit(pc.simulate, P, pc.SlidingModeController(P), duration=0.01, x_ref=0.0,
                                 k_ref=6000.0).result()) == 10
    finally:
        for s in (stop, other):
            with contextlib.suppress(OSError):
                os.remove(s.path)


def test_progress_bar_is_tqdm_where_installed(monkeypatch, capsys) -> None:
    pytest.importorskip("tqdm")
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True, raising=False)
    pc.sweep(P, pc.SlidingModeController(P), n=8, duration=0.01, x_ref=0.0, k_ref=6000.0, reduce="final",
             chunk_size=2)
    err = capsys.readouterr().err
    assert "sweep: 100%" in err and "8/8" in err and "runs (100 %)" not in err


class _RefLike:
    """A Ray ObjectRef's shape: not a Future, but ``.future()`` gives one."""

    def __init__(self, fut: cf.Future) -> None:
        self._fut = fut

    def future(self) -> cf.Future:
        return self._fut


class _SubmitOnly:
    """An executor that is no concurrent.futures.Executor (as ``ray.remote``
    wrappers are): ``submit`` returns ObjectRef-like handles."""

    def __init__(self) -> None:
        self.pool = cf.ThreadPoolExecutor(2)

    def submit(self, fn, *args):
        return _RefLike(self.pool.submit(fn, *args))


def test_any_object_with_submit_is_an_executor() -> None:
    kw = {"duration": 0.2, "x_ref": X, "k_ref": K, "plant": {"mass": np.linspace(9.0, 12.0, 7)}}
    c = pc.SlidingModeController(P)
    ex = _SubmitOnly()
    try:
        s = pc.sweep(P, c, executor=ex, chunk_size=3, **kw)
    finally:
        ex.pool.shutdown()
    assert_same_batch(s, pc.simulate_batch(P, c, **kw))
    assert s.workers == (os.cpu_count() or 1)  # it says nothing of its size: one guess per core


def test_a_map_like_callable_is_an_executor() -> None:
    """scipy's workers= convention: any f(fn, iterable) giving results in order."""
    kw = {"duration": 0.2, "x_ref": X, "k_ref": K, "plant": {"mass": np.linspace(9.0, 12.0, 7)}}
    c = pc.SlidingModeController(P)
    want = pc.simulate_batch(P, c, **kw)
    assert_same_batch(pc.sweep(P, c, executor=map, chunk_size=3, **kw), want)
    with cf.ThreadPoolExecutor(2) as ex:
        s = pc.sweep(P, c, executor=ex.map, chunk_size=2, **kw)
    assert_same_batch(s, want)
    assert s.workers == 2  # read from the bound map's pool
    bad = {**kw, "plant": {"mass": np.r_[np.full(5, 10.0), -1.0, 10.0]}}
    with pytest.raises(pc.ParameterError, match=r"^runs 3-5: run 5: parameter mass"):
        pc.sweep(P, c, executor=map, chunk_size=3, **bad)


def test_every_simulate_batch_keyword_is_known_to_sweep() -> None:
    import importlib

    sw = importlib.import_module("pneuctl.sweep")  # the module: pneuctl.sweep is also the function
    assert sw._BATCH_KEYWORDS <= sw._KNOWN, sorted(sw._BATCH_KEYWORDS - sw._KNOWN)


def test_per_run_fidelity_through_chunks() -> None:
    c = pc.SlidingModeController(P)
    fid = [None, pc.Fidelity(friction="stribeck"), None, pc.Fidelity.full_plant(P), None]
    kw = {"duration": 0.05, "x_ref": pc.Reference.sine(0.02, 1.0), "k_ref": 6000.0, "fidelity": fid}
    b = pc.simulate_batch(P, c, **kw)
    s = pc.sweep(P, c, chunk_size=2, progress=False, **kw)
    np.testing.assert_array_equal(s.x, b.x)
    np.testing.assert_array_equal(s.final_state, b.final_state)


@pytest.mark.parametrize("fidelity_first", [False, True])
def test_chunks_with_and_without_fidelity_runs_keep_every_trace_column(fidelity_first: bool) -> None:
    # A chunk of the paper's plant alone records no T_a, T_b, z, k_true; one batch over every run records them
    # for each run (its plant's T, z = 0, k_true = k): the sweep's trace is that batch's, whichever chunk comes
    # first (a KeyError 't_a' once), with a per-run plant temperature too.
    c = pc.SlidingModeController(P)
    full = pc.Fidelity.full_plant(P)
    fid = [full, full, None, None] if fidelity_first else [None, None, full, full]
    kw = {"duration": 0.05, "x_ref": pc.Reference.sine(0.02, 1.0), "k_ref": 6000.0, "fidelity": fid,
          "plant": {"temperature": np.array([300.0, 310.0, 280.0, 293.15])}}
    b = pc.simulate_batch(P, c, **kw)
    s = pc.sweep(P, c, chunk_size=2, progress=False, **kw)
    assert set(s.arrays) == set(b.arrays)
    for k, v in b.arrays.items():
        np.testing.assert_array_equal(s.arrays[k], v, err_msg=k)


def test_to_xarray_names_and_units_everything() -> None:
    """Every variable and coordinate has units and a long_name (plots label their axes with them);
    override coordinates have plain names (attribute access, keyword sel), the column in 'path'."""
    xr = pytest.importorskip("xarray")
    n = 4
    kw = {"duration": 0.05, "x_ref": 0.0, "k_ref": 6000.0, "k": np.tile([5e3, 5e5], (n, 1)),
          "plant": {"mass": np.linspace(9.0, 12.0, n), "area_a": np.full(n, 5.8e-4)},
          "model": {"mass": np.full(n, 10.0)}, "sensors": pc.Sensors(force_noise=0.1)}
    for reduce in ("trace", "metrics", "final"):
        ds = pc.sweep(P, pc.SlidingModeController(P), reduce=reduce, seed=3, **kw).to_xarray()
        assert isinstance(ds, xr.Dataset)
        for name, v in {**ds.data_vars, **ds.coords}.items():
            assert "units" in v.attrs and v.attrs.get("long_name"), (reduce, name, v.attrs)
        assert ds.mass.attrs == {"units": "kg", "long_name": "moving mass", "path": "plant.mass"}
        assert ds.model_mass.attrs["path"] == "model.mass" and ds.seed.attrs["units"] == "1"
        np.testing.assert_array_equal(ds.sel(run=2).mass.values, kw["plant"]["mass"][2])
        assert float(ds.swap_dims(run="mass").sel(mass=10.0).k1) == 5e3  # keyword sel on a plain name
        assert {"mass", "model_mass", "k1", "k2", "seed"} <= set(ds.coords)
        assert not [c for c in ds.coords if "." in str(c)]
        if reduce == "trace":
            assert ds.x.attrs == {"units": "m", "long_name": "piston position"}
            assert ds.time.attrs["units"] == "s" and ds.rms_f.attrs["units"] == "N"
            # the plant's piston area beside the trace channel area_a (a valve area): no clash
            assert ds.area_a.attrs["units"] == "m^2" and ds.plant_area_a.attrs["path"] == "plant.area_a"
        else:
            assert ds.area_a.attrs["path"] == "plant.area_a"
    s = pc.sweep(P, pc.SlidingModeController(P), n=3, duration=0.02, x_ref=0.0, k_ref=6000.0,
                 reduce=_named_value)
    ds = s.to_xarray()
    assert ds["score"].attrs == {"long_name": "score"}  # a callable's own values: units unknown to pneuctl


def _named_value(batch, runs):
    return {"score": np.asarray(runs, dtype=float)}


def test_results_type_check_under_mypy_strict(tmp_path) -> None:
    """metrics after reduce="metrics" indexes without a None check, to_pandas and to_xarray return
    pandas' and xarray's types (not Any)."""
    pytest.importorskip("mypy")
    pytest.importorskip("xarray")
    import importlib.metadata

    try:
        importlib.metadata.version("pandas-stubs")
    except importlib.metadata.PackageNotFoundError:
        pytest.skip("pandas-stubs is not installed")
    (tmp_path / "snippet.py").write_text(textwrap.dedent("""
        import numpy as np
        from numpy.typing import NDArray
        import pneuctl as pc

        P = pc.ActuatorParams()
        r = pc.sweep(P, pc.SlidingModeController(P), n=2, duration=0.01, x_ref=0.0, k_ref=6000.0,
                     reduce="metrics")
        rms: NDArray[np.float64] = r.metrics["rms_f"]
        print(float(rms[0]) + 1.0)
        reveal_type(r.to_pandas())
        reveal_type(r.to_xarray())
    """))
    out = subprocess.run([sys.executable, "-m", "mypy", "--strict", "--no-incremental", "snippet.py"],
                         cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    assert 'Revealed type is "pandas.core.frame.DataFrame"' in out.stdout, out.stdout
    assert 'Revealed type is "xarray.core.dataset.Dataset"' in out.stdout, out.stdout
