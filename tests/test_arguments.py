"""Every public callable, given an argument of the wrong type, raises the
project's PneuctlTypeError (a TypeError) whose message names the argument;
numbers of any numeric type (int, numpy scalars) are accepted."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

import pneuctl as pc

P = pc.ActuatorParams()
S = pc.Plant(P).state
CTRL = pc.SlidingModeController(P)
X = pc.Reference.sine(0.04, 0.5)
SIM = {"duration": 0.01, "x_ref": X, "k_ref": 8000.0}

# (label, argument name, call with the argument replaced by `bad`)
CASES: list[tuple[str, str, Callable[[Any], object]]] = [
    ("mass_flow", "p_up", lambda b: pc.mass_flow(b, 1e5, 1e-6, P)),
    ("mass_flow", "area", lambda b: pc.mass_flow(np.full(3, 2e5), 1e5, b, P)),
    ("valve_flow", "p_chamber", lambda b: pc.valve_flow(b, 1e-6, P)),
    ("valve_flow", "params", lambda b: pc.valve_flow(3e5, 1e-6, b)),
    ("valve_area_for", "mdot", lambda b: pc.valve_area_for(3e5, b, P)),
    ("stiffness_band", "x", lambda b: pc.stiffness_band(b, 0.0, P)),
    ("wall_force", "x", lambda b: pc.wall_force(b, 0.0, 0.0, 1e5, 10.0)),
    ("force_range", "params", lambda b: pc.force_range(b)),
    ("derivative", "area_a", lambda b: pc.derivative(S, b, 0.0, P)),
    ("derivative", "f_ext", lambda b: pc.derivative(S, 0.0, 0.0, P, f_ext=b)),
    ("Plant", "params", lambda b: pc.Plant(b)),
    ("Plant", "dt", lambda b: pc.Plant(P, dt=b)),
    ("Plant.step", "area_b", lambda b: pc.Plant(P).step(0.0, b)),
    ("Plant.step", "n", lambda b: pc.Plant(P).step(0.0, 0.0, 0.0, b)),
    ("SlidingModeController", "params", lambda b: pc.SlidingModeController(b)),
    ("SlidingModeController.step", "f_d", lambda b: CTRL.step(S, b)),
    ("SlidingModeController.step", "dk_d", lambda b: CTRL.step(S, 0.0, dk_d=b)),
    ("PositionController", "lam", lambda b: pc.PositionController(P, lam=b)),
    ("PositionController.step", "x_d", lambda b: pc.PositionController(P).step(S, b)),
    ("Reference.constant", "value", lambda b: pc.Reference.constant(b)),
    ("Reference.sine", "amplitude", lambda b: pc.Reference.sine(b, 0.5)),
    ("Reference.steps", "times", lambda b: pc.Reference.steps(b, [1.0])),
    ("Reference.__call__", "t", lambda b: X(b)),
    ("FourWayForceController", "k", lambda b: pc.FourWayForceController(P, k=b)),
    ("FourWayForceController.step", "f_d", lambda b: pc.FourWayForceController(P).step(S, b)),
    ("ContactForceLaw", "damping", lambda b: pc.ContactForceLaw(50.0, b)),
    ("ImpedanceLaw", "x0", lambda b: pc.ImpedanceLaw(P, b, 1e3, 10.0, 1.0, 50.0)),
    ("Sensors", "pressure_noise", lambda b: pc.Sensors(pressure_noise=b)),
    ("simulate", "params", lambda b: pc.simulate(b, CTRL, **SIM)),
    ("simulate", "duration", lambda b: pc.simulate(P, CTRL, **{**SIM, "duration": b})),
    ("simulate", "dt_control", lambda b: pc.simulate(P, CTRL, dt_control=b, **SIM)),
    ("simulate", "substeps", lambda b: pc.simulate(P, CTRL, substeps=b, **SIM)),
    ("simulate", "valve_time_constant", lambda b: pc.simulate(P, CTRL, valve_time_constant=b, **SIM)),
    ("simulate", "position", lambda b: pc.simulate(P, CTRL, position=b, **SIM)),
    ("simulate", "sensors", lambda b: pc.simulate(P, CTRL, sensors=b, **SIM)),
    ("simulate", "wall", lambda b: pc.simulate(P, CTRL, wall=b, **SIM)),
    ("simulate_batch", "plant", lambda b: pc.simulate_batch(P, CTRL, n=2, plant=b, **SIM)),
    ("simulate_batch", "model", lambda b: pc.simulate_batch(P, CTRL, n=2, model=b, **SIM)),
    ("SlidingModeController", "mode", lambda b: pc.SlidingModeController(P, mode=b)),
    ("Reference.samples", "t", lambda b: pc.Reference.samples(b, [0.0, 1.0])),
    ("Reference.linear", "y", lambda b: pc.Reference.linear([0.0, 1.0], b)),
    ("Plant.wall", "wall", lambda b: setattr(pc.Plant(P), "wall", b)),
    ("simulate_batch", "duration", lambda b: pc.simulate_batch(P, CTRL, n=2, **{**SIM, "duration": b})),
    ("simulate_batch", "threads", lambda b: pc.simulate_batch(P, CTRL, n=2, threads=b, **SIM)),
    ("simulate_batch", "record_every", lambda b: pc.simulate_batch(P, CTRL, n=2, record_every=b, **SIM)),
]

BAD = {"str": "1.0", "array": np.ones(3), "dict": {"a": 1}}
# arguments for which an array is a valid value (broadcast, or a list of times)
TAKES_ARRAYS = {("mass_flow", "p_up"), ("mass_flow", "area"), ("Reference.steps", "times"),
                ("Reference.samples", "t"), ("Reference.linear", "y"), ("simulate", "wall"), ("Plant.wall", "wall")}
# arguments for which the dict {"a": 1} has the right type (the error is then a bad key)
TAKES_DICTS = {("simulate_batch", "plant"), ("simulate_batch", "model")}

@pytest.mark.parametrize("bad", BAD.values(), ids=BAD.keys())
@pytest.mark.parametrize(("label", "arg", "call"), CASES, ids=[f"{c[0]}:{c[1]}" for c in CASES])
def test_a_wrong_type_is_a_pneuctl_type_error_naming_the_argument(label, arg, call, bad) -> None:
    if isinstance(bad, np.ndarray) and (label, arg) in TAKES_ARRAYS:
        pytest.skip("an array is a valid value here")
    if isinstance(bad, str) and (label, arg) == ("SlidingModeController", "mode"):
        pytest.skip("a string is the right type here (an unknown one is an InputError)")
    if isinstance(bad, dict) and (label, arg) in TAKES_DICTS:
        pytest.skip("a dict is the right type here")
    with pytest.raises(pc.PneuctlTypeError) as info:
        call(bad)
    assert isinstance(info.value, TypeError) and isinstance(info.value, pc.PneuctlError)
    assert arg in str(info.value), (label, str(info.value))


NOT_NUMBERS = {("valve_flow", "params"), ("force_range", "params"), ("Plant", "params"),
               ("SlidingModeController", "params"), ("simulate", "params"), ("simulate", "position"),
               ("simulate", "sensors"), ("simulate", "wall"), ("simulate_batch", "plant"),
               ("simulate_batch", "model"), ("SlidingModeController", "mode"), ("Reference.steps", "times"),
               ("Reference.samples", "t"), ("Reference.linear", "y"), ("Plant.wall", "wall")}


@pytest.mark.parametrize(("label", "arg", "call"), [c for c in CASES if c[:2] in NOT_NUMBERS],
                         ids=[f"{c[0]}:{c[1]}" for c in CASES if c[:2] in NOT_NUMBERS])
def test_a_number_where_an_object_belongs_is_a_pneuctl_type_error(label, arg, call) -> None:
    with pytest.raises(pc.PneuctlTypeError, match=arg):
        call(7)


def test_the_message_says_what_was_expected() -> None:
    with pytest.raises(pc.PneuctlTypeError, match=r"^argument 'f_ext': expected a real number .*got str$"):
        pc.Plant(P).step(0.0, 0.0, "0")
    with pytest.raises(pc.PneuctlTypeError, match=r"^argument 'n': expected an integer, got float$"):
        pc.Plant(P).step(0.0, 0.0, 0.0, 2.0)
    with pytest.raises(pc.PneuctlTypeError, match=r"^argument 'params': expected ActuatorParams, got dict$"):
        pc.Plant({"mass": 1.0})


def test_numbers_of_any_numeric_type_are_accepted() -> None:
    ref = pc.Plant(P).step(1e-6, -1e-6, 0.0, 2)
    for a, f, n in [(np.float64(1e-6), 0, np.int64(2)), (np.float32(1e-6), np.float64(0.0), 2)]:
        got = pc.Plant(P).step(a, -1e-6, f, n)
        np.testing.assert_allclose(got, ref, rtol=1e-6)
    assert pc.Reference.steps(np.array([0.5]), (1,))(1.0)[0] == 1.0
    assert pc.wall_force(0, 0, 0, 1, 0) == 0.0
    # sampled references take sequences as well as arrays
    assert pc.Reference.linear([0, 1], (0.0, 2.0))(0.5)[0] == pc.Reference.linear(np.array([0.0, 1.0]),
                                                                                  np.array([0.0, 2.0]))(0.5)[0]
    assert pc.Reference.samples([0.0, 1.0, 2.0], [0, 1, 0])(1.0)[0] == 1.0


def test_bools_bytes_and_huge_ints_are_not_numbers() -> None:
    with pytest.raises(pc.PneuctlTypeError, match=r"argument 'p_up': .*got bool"):
        pc.mass_flow(True, 2e5, 1e-5, P)
    with pytest.raises(pc.PneuctlTypeError, match=r"argument 'n': .*got bool"):
        pc.Plant(P).step(0.0, 0.0, 0.0, True)
    with pytest.raises(pc.PneuctlTypeError, match=r"argument 'wall': .*got bytes"):
        pc.Plant(P).wall = b"\x01\x02\x03"
    # an int too large for a float64 / int64 is a value out of range, named
    with pytest.raises(pc.InputError, match=r"argument 'p_up': .*in range"):
        pc.mass_flow(10**400, 2e5, 1e-5, P)
    with pytest.raises(pc.InputError, match=r"argument 'record_every': .*in range"):
        pc.simulate(P, CTRL, record_every=2**63, **SIM)


def test_an_objects_own_conversion_error_is_not_hidden() -> None:
    # What a user's __float__ raises (or an interrupt) goes on unchanged.
    class Broken:
        def __float__(self) -> float:
            raise ZeroDivisionError("my sensor read failed")

    with pytest.raises(ZeroDivisionError, match="my sensor read failed"):
        pc.valve_flow(Broken(), 1e-6, P)


def test_bound_errors_keep_their_type_and_message() -> None:
    # A value of the right type but out of bounds is still an InputError naming it.
    with pytest.raises(pc.InputError, match="area_a"):
        pc.Plant(P).step(1.0, 0.0)
    with pytest.raises(pc.InputError, match="n"):
        pc.Plant(P).step(0.0, 0.0, 0.0, 0)


# --- Sizes: no intake trusts __len__ or expands a broadcast view before its bound ---------------------------------

def _isolated(code: str, address_space_gib: float | None = None) -> subprocess.CompletedProcess[str]:
    """Run `code` in a fresh interpreter (a crash there is a return code here, not a dead test run),
    its address space capped at `address_space_gib` GiB if given (RLIMIT_AS)."""
    prelude = "import resource, warnings\n"
    if address_space_gib is not None:
        cap = int(address_space_gib * 2**30)
        prelude += f"resource.setrlimit(resource.RLIMIT_AS, ({cap}, {cap}))\n"
    prelude += "import numpy as np\nimport pneuctl as pc\nP = pc.ActuatorParams()\nC = pc.SlidingModeController(P)\n"
    return subprocess.run([sys.executable, "-c", prelude + textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=120, check=False)


class LyingLength:
    """A sequence whose __len__ claims 1e18 items (it has 3)."""

    def __len__(self) -> int:
        return 10**18

    def __getitem__(self, i: int) -> bool:
        if i < 3:
            return True
        raise IndexError(i)


def test_a_lying_len_is_refused_not_allocated() -> None:
    # EnvBatch.reset(seeds, mask) with a mask claiming 1e18 items aborted the process
    # ("memory allocation of 1000000000000000000 bytes failed", SIGABRT).
    out = _isolated("""
        import sys
        sys.path.insert(0, "tests")
        from test_arguments import LyingLength
        from pneuctl.gym._config import make_batch
        b = make_batch("valves", 3, "next_step")
        for call in (lambda: b.reset([None] * 3, LyingLength()),
                     lambda: b.reset(LyingLength(), None),
                     lambda: pc.Reference.sample(pc.Reference.sine(0.01, 1.0), LyingLength()),
                     lambda: pc.simulate_batch(P, C, duration=0.01, x_ref=0.0, k_ref=6000.0,
                                               plant={"mass": LyingLength()}),
                     lambda: pc.simulate_batch(P, C, duration=0.01, x_ref=0.0, k_ref=6000.0,
                                               sensors=pc.Sensors(), seeds=LyingLength())):
            try:
                call()
                print("ACCEPTED")
            except pc.PneuctlError as e:
                print(type(e).__name__, e)
    """)
    assert out.returncode == 0, out.stderr[-2000:]
    lines = out.stdout.splitlines()
    assert len(lines) == 5, out.stdout
    assert all(line.startswith(("InputError", "PneuctlTypeError")) for line in lines), out.stdout
    assert "argument 'mask'" in lines[0] and "at most 3" in lines[0], lines[0]
    assert "argument 'seeds'" in lines[1], lines[1]


def test_huge_broadcast_views_are_refused_before_any_copy_under_a_memory_cap() -> None:
    # Under an 8 GiB address-space cap a zero-stride view of 1e9 masses was copied (8 GB) before the
    # 1e6-run check, and Reference.sample of 3e8 times had no bound: both aborted the process.
    out = _isolated("""
        import time
        t0 = time.perf_counter()
        for name, call in [
            ("mass", lambda: pc.simulate_batch(P, C, duration=0.01, x_ref=0.0, k_ref=6000.0,
                                               plant={"mass": np.broadcast_to(10.0, (10**9,))})),
            ("sample", lambda: pc.Reference.sine(0.01, 1.0).sample(np.broadcast_to(0.0, (3 * 10**8,)))),
            ("states", lambda: pc.simulate_batch(P, C, duration=0.01, x_ref=0.0, k_ref=6000.0,
                                                 states=np.broadcast_to([0.0, 0.0, 3e5, 3e5], (10**9, 4)))),
            ("steps", lambda: pc.Reference.steps(np.broadcast_to(1.0, (10**9,)), [1.0])),
            ("flow", lambda: pc.mass_flow(np.broadcast_to(3e5, (10**9,)), 1e5, 1e-6, P)),
        ]:
            try:
                call()
                print(name, "ACCEPTED")
            except (pc.PneuctlError, MemoryError) as e:
                print(name, type(e).__name__, e)
        print("seconds", time.perf_counter() - t0)
    """, address_space_gib=8)
    assert out.returncode == 0, out.stderr[-2000:]
    got = dict(line.split(" ", 1) for line in out.stdout.splitlines())
    assert set(got) == {"mass", "sample", "states", "steps", "flow", "seconds"}, out.stdout
    for name in ("mass", "sample", "states", "steps"):
        assert got[name].startswith("InputError") and "at most" in got[name], (name, got[name])
    assert "argument 'plant[\"mass\"]'" in got["mass"] and "1e+06" in got["mass"], got["mass"]
    assert "argument 't'" in got["sample"] and "1e+07" in got["sample"], got["sample"]
    assert not got["flow"].startswith("ACCEPTED"), got["flow"]
    assert float(got["seconds"]) < 10.0, out.stdout  # refused before the work, not after it


def test_an_ndarray_subclass_is_read_as_its_data() -> None:
    # np.matrix (always 2-D) and a masked array go through np.asarray: the data, never the subclass.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PendingDeprecationWarning)  # numpy's about np.matrix itself
        m = np.matrix([[3e5, 2e5]])
    with pytest.raises(pc.InputError, match=r"argument 't': expected a 1-D sequence"):
        pc.Reference.sine(0.01, 1.0).sample(m)
    got = pc.mass_flow(m, 1e5, 1e-6, P)
    assert type(got) is np.ndarray and got.shape == (1, 2) and np.all(got > 0)
    out = pc.Reference.sine(0.01, 1.0).sample(np.ma.masked_array([0.0, 0.1], mask=[False, True]))
    assert out.shape == (2, 4) and type(out) is np.ndarray


def test_threads_are_capped_at_the_runs_and_the_cores() -> None:
    # simulate_batch(threads=1024) started about 880 OS threads for 4 runs.
    out = _isolated("""
        import os, threading
        def threads_now():
            return len(os.listdir("/proc/self/task"))
        seen = []
        stop = threading.Event()
        def watch():
            while not stop.is_set():
                seen.append(threads_now())
        before = threads_now()
        w = threading.Thread(target=watch)
        w.start()
        r = pc.simulate_batch(P, C, n=4, duration=0.5, x_ref=0.0, k_ref=6000.0, threads=1024, record_every=0)
        stop.set()
        w.join()
        print(before, max(seen), os.cpu_count())
    """)
    assert out.returncode == 0, out.stderr[-2000:]
    before, most, cores = map(int, out.stdout.split())
    # the watcher and the batch's waiting thread besides the workers
    assert most - before <= min(4, cores) + 2, out.stdout


def test_record_every_is_at_most_the_runs_samples() -> None:
    # record_every = 2**62 gave one sample and dt_sample = 4.6e15 s.
    with pytest.raises(pc.InputError, match=r"record_every = 4\.6\d*e\+18 .*within \[0, 10\]"):
        pc.simulate(P, CTRL, duration=0.01, x_ref=0.0, k_ref=6000.0, record_every=2**62)
    with pytest.raises(pc.InputError, match=r"record_every = 11 .*within \[0, 10\]"):
        pc.simulate_batch(P, CTRL, n=2, duration=0.01, x_ref=0.0, k_ref=6000.0, record_every=11)
    r = pc.simulate(P, CTRL, duration=0.01, x_ref=0.0, k_ref=6000.0, record_every=10)
    assert len(r.t) == 1 and r.dt_control == pytest.approx(0.01)


@pytest.mark.parametrize("tiny", [5e-324, 1e-320, 1e-300, 9e-7])
def test_tiny_positives_are_refused_where_they_divide(tiny: float) -> None:
    # derivative(valve_time_constant=1e-320) returned +-inf: every lower bound is a stated, physical one.
    with pytest.raises(pc.InputError, match=r"valve_time_constant = .*within \[1e-06, 1000\] s"):
        pc.derivative(S, 1e-6, -1e-6, P, valve_time_constant=tiny, valve_area=(0.0, 0.0))
    with pytest.raises(pc.InputError, match=r"valve_time_constant = .*within \[1e-06, 1000\] s"):
        pc.Plant(P).valve_time_constant = tiny
    with pytest.raises(pc.InputError, match=r"valve_time_constant = .*within \[1e-06, 1000\] s"):
        pc.simulate(P, CTRL, valve_time_constant=tiny, **SIM)
    with pytest.raises(pc.InputError, match=r"argument dt = .*within \[1e-09, 1\] s"):
        pc.Plant(P, dt=tiny * 1e-3)
    with pytest.raises(pc.InputError, match=r"dt_control = .*within \[1e-06, 1000\] s"):
        pc.simulate(P, CTRL, duration=tiny, dt_control=tiny, x_ref=0.0, k_ref=6000.0)
    # the stated minimum itself is accepted and its numbers are finite
    d = pc.derivative(S, 1e-6, -1e-6, P, valve_time_constant=1e-6, valve_area=(0.0, 0.0))
    assert all(np.isfinite(d))


def test_an_objects_own_len_error_is_not_hidden() -> None:
    class Broken:
        def __len__(self) -> int:
            raise ZeroDivisionError("my container failed")

        def __getitem__(self, i: int) -> float:
            return 0.0

    with pytest.raises(ZeroDivisionError, match="my container failed"):
        pc.Reference.sine(0.01, 1.0).sample(Broken())
    # a length past what Python can hold (OverflowError) is refused as too many
    with pytest.raises(pc.InputError, match=r"argument 't': expected at most .* length past 2\*\*63"):
        pc.Reference.sine(0.01, 1.0).sample(LyingLength.__new__(type("Huge", (LyingLength,), {
            "__len__": lambda self: 2**70})))
