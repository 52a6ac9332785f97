"""pneuctl.rt: the loop keeps its period (no drift), counts overruns
exactly, stops on Ctrl-C, refuses bad rates; one closed loop runs unchanged
against SimBench and a test double of a hardware bench; and the Fig. 4 run
through SimBench at 1 kHz reproduces simulate()'s trajectory within the
sampling jitter's effect. Wall time: 14-18 s on the shared 2-core machine
(load average 6-13), of which 4 s are the two 2 s runs the issue asks for,
1 s the two benches' 0.5 s runs and about 5 s the two Ctrl-C subprocesses."""

from __future__ import annotations

import copy
import os
import pickle
import re
import subprocess
import sys
import textwrap
import threading
import time
from typing import Any

import numpy as np
import pytest

import pneuctl as pc
from pneuctl import rt
from pneuctl.scenarios import SCENARIOS, initial_state

P = pc.ActuatorParams()


# --- the loop -------------------------------------------------------------------------------------------------------

def test_the_loop_keeps_its_period_over_two_seconds() -> None:
    # catch_up: every tick runs, however loaded the machine (other work may delay single ticks by ms)
    loop = rt.Loop(500.0, duration=2.0, on_overrun="catch_up")
    wake = np.empty(1000)
    sched = np.empty(1000)
    for k, t in loop:
        wake[k] = time.monotonic()
        sched[k] = t
    np.testing.assert_array_equal(sched, np.arange(1000) * (1 / 500.0))
    late = (wake - loop.epoch) - sched
    # absolute deadlines: the typical lateness at the end is that at the start (drift < one period over
    # 2 s); a loop paced by relative sleeps would drift by its overshoot and body time every tick
    drift = np.median(late[-100:]) - np.median(late[:100])
    assert abs(drift) < loop.period, f"drift {drift * 1e6:.0f} us over 2 s"
    s = loop.stats()
    assert s.ticks == s.recorded == 1000 and s.missed == 0
    assert 0.0 <= s.latency_p50 <= s.latency_p99 <= s.latency_p999 <= s.latency_max


def test_an_injected_overrun_is_counted_exactly() -> None:
    # 20 Hz: a 50 ms period, far above the stalls a loaded machine gives a tick
    loop = rt.Loop(20.0, duration=0.6)
    seen = []
    for k, _ in loop:
        seen.append(k)
        if k == 3:
            time.sleep(0.125)  # 2.5 periods: ticks 4 and 5 are missed
    s = loop.stats()
    assert (s.overruns, s.missed, s.longest_streak) == (1, 2, 1), s
    assert seen == [0, 1, 2, 3, *range(6, 12)]
    rec = loop.records()
    np.testing.assert_array_equal(rec["index"][rec["overrun"]], [3])
    assert rec["compute"][3] >= 0.125


def test_catch_up_runs_the_late_ticks_back_to_back() -> None:
    loop = rt.Loop(20.0, duration=0.4, on_overrun="catch_up")
    seen = []
    for k, _ in loop:
        seen.append(k)
        if k == 3:
            time.sleep(0.125)
    assert seen == list(range(8))
    rec = loop.records()
    # ticks 4 and 5 woke late (after 3's long body), at once
    assert rec["latency"][4] > 0.05 and rec["latency"][5] > 0.02
    assert loop.stats().missed == 0 and loop.stats().overruns >= 1


def test_on_overrun_raise() -> None:
    loop = rt.Loop(20.0, duration=0.5, on_overrun="raise")

    def run() -> None:
        for k, _ in loop:
            if k == 3:
                time.sleep(0.075)

    with pytest.raises(rt.OverrunError, match="tick 3 ran past the next deadline"):
        run()
    assert isinstance(rt.OverrunError("x"), pc.PneuctlError)


SIGINT_SCRIPT = textwrap.dedent("""
    import os, signal, threading, time
    from pneuctl import rt
    sent = []
    def fire():
        time.sleep(0.6)
        sent.append(time.perf_counter())
        os.kill(os.getpid(), signal.SIGINT)
    threading.Thread(target=fire, daemon=True).start()
    loop = rt.Loop({rate})
    try:
        for k, t in loop:
            pass
        print("FINISHED")
    except KeyboardInterrupt:
        lag = time.perf_counter() - sent[0]
        again = sum(1 for _ in rt.Loop(1000.0, duration=0.01, on_overrun="catch_up"))
        print(f"INTERRUPTED {{lag:.4f}} {{loop.stats().ticks}} {{again}}")
""")


@pytest.mark.parametrize("rate", [2.0, 10.0])
def test_ctrl_c_stops_the_loop_within_one_period(rate: float) -> None:
    out = subprocess.run([sys.executable, "-c", SIGINT_SCRIPT.format(rate=rate)], capture_output=True, text=True,
                         timeout=60)
    line = out.stdout.strip().splitlines()[-1]
    assert line.startswith("INTERRUPTED"), (out.stdout, out.stderr)
    _, lag, ticks, again = line.split()
    # within one period (500 ms, 100 ms), and, whatever the period, within the 5 ms sleep slice plus the
    # time a loaded machine takes to schedule the process (100 ms allowed, as the house's Ctrl-C tests do)
    assert float(lag) < 0.1, f"{float(lag) * 1e3:.1f} ms"
    assert int(ticks) >= 1 and int(again) == 10


def test_a_loop_on_a_worker_thread_stops_on_a_stop_request() -> None:
    # Ctrl-C reaches only the main thread; a loop on another thread (a sweep's worker) stops when its
    # thread is asked to, as every other long call of the binding does (pneuctl.sweep's mechanism)
    from pneuctl import _core

    out: dict[str, Any] = {}
    ready = threading.Event()

    def run() -> None:
        out["token"] = _core._stop_token()
        ready.set()
        loop = rt.Loop(0.5, duration=60.0)  # a 2 s period: without the request the first wait alone takes 2 s
        try:
            for _ in loop:
                pass
            out["end"] = "finished"
        except KeyboardInterrupt:
            out["end"] = "stopped"
            out["at"] = time.perf_counter()

    th = threading.Thread(target=run)
    th.start()
    assert ready.wait(10)
    time.sleep(0.3)
    asked = time.perf_counter()
    _core._request_stop(out["token"], True)
    try:
        th.join(10)
    finally:
        _core._request_stop(out["token"], False)
    assert out.get("end") == "stopped", out
    assert out["at"] - asked < 0.1, f"{(out['at'] - asked) * 1e3:.1f} ms"


@pytest.mark.parametrize(("rate", "error", "match"), [
    (0.0, pc.InputError, r"argument 'rate_hz': 0 Hz, a loop rate must lie within \(0, 100000\] Hz"),
    (-1000.0, pc.InputError, r"argument 'rate_hz': -1000 Hz"),
    (1.0e6, pc.InputError, r"argument 'rate_hz': 1e\+06 Hz, .*\(0, 100000\]"),
    (float("nan"), pc.InputError, r"argument 'rate_hz': nan is not finite"),
    (float("inf"), pc.InputError, r"argument 'rate_hz': inf is not finite"),
    (True, pc.PneuctlTypeError, r"argument 'rate_hz': a real number, not bool"),
    ("1000", pc.PneuctlTypeError, r"argument 'rate_hz': a real number, not str"),
])
def test_bad_rates_are_refused(rate: Any, error: type[Exception], match: str) -> None:
    with pytest.raises(error, match=match):
        rt.Loop(rate)
    assert rt.MAX_RATE_HZ == 1e5


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"duration": 0.0}, "argument 'duration'"),
    ({"duration": -1.0}, "argument 'duration'"),
    ({"spin_us": -1.0}, "argument 'spin_us'"),
    ({"on_overrun": "wait"}, "argument 'on_overrun'"),
    ({"capacity": 0}, "argument 'capacity'"),
    ({"cpus": [100000]}, "argument 'cpus'"),
    ({"priority": 1000}, "argument 'priority'"),
])
def test_bad_options_are_refused(kwargs: dict[str, Any], match: str) -> None:
    with pytest.raises(pc.InputError, match=match):
        rt.Loop(100.0, **kwargs)


def test_the_default_spin_is_200_us_capped_at_a_quarter_period() -> None:
    # with or without a real-time priority (the priority applies when the loop runs)
    assert rt.Loop(1000.0).spin_us == 200.0
    assert rt.Loop(10_000.0).spin_us == 25.0
    assert rt.Loop(1000.0, priority=10).spin_us == 200.0
    assert rt.Loop(10_000.0, priority=10).spin_us == 25.0
    assert rt.Loop(1000.0, priority=10, spin_us=0.0).spin_us == 0.0


def test_the_ring_keeps_the_last_ticks() -> None:
    loop = rt.Loop(2000.0, duration=0.015, capacity=10, on_overrun="catch_up")
    assert sum(1 for _ in loop) == 30
    np.testing.assert_array_equal(loop.records()["index"], np.arange(20, 30))
    assert loop.stats().ticks == 30 and loop.stats().recorded == 10


def test_cpu_affinity_applies_while_the_loop_runs_and_is_restored() -> None:
    before = os.sched_getaffinity(0)
    cpu = min(before)
    inside = [os.sched_getaffinity(0) for _ in rt.Loop(1000.0, duration=0.003, cpus=cpu, on_overrun="catch_up")]
    assert inside == [{cpu}] * 3
    assert os.sched_getaffinity(0) == before
    # left with break: restored when the with block closes the run, whatever still holds the iterator
    loop = rt.Loop(1000.0, cpus=cpu)
    with loop:
        it = iter(loop)
        for _ in it:
            break
        assert os.sched_getaffinity(0) == {cpu} or len(before) == 1
    assert os.sched_getaffinity(0) == before and not loop._pacer.running
    del it


def test_sched_fifo_applies_while_the_loop_runs_where_permitted() -> None:
    before = os.sched_getscheduler(0)
    try:
        inside = [os.sched_getscheduler(0) for _ in rt.Loop(1000.0, duration=0.003, priority=10,
                                                            on_overrun="catch_up")]
    except rt.SchedulingError:
        pytest.skip("this process may not use SCHED_FIFO (the next test covers that)")
    assert inside == [os.SCHED_FIFO] * 3
    assert os.sched_getscheduler(0) == before


def test_a_priority_the_process_may_not_have_is_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*_: object) -> None:
        raise PermissionError(1, "Operation not permitted")  # what the kernel answers without rtprio

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    loop = rt.Loop(1000.0, duration=0.01, priority=10, cpus=min(os.sched_getaffinity(0)), on_overrun="catch_up")
    before = os.sched_getaffinity(0)
    with pytest.raises(rt.SchedulingError, match=r"argument 'priority': this process may not run under SCHED_FIFO "
                                                 r"at priority 10 \(RLIMIT_RTPRIO is .*ulimit -r 10"):
        next(iter(loop))
    assert isinstance(rt.SchedulingError("x"), pc.PneuctlError)
    assert os.sched_getaffinity(0) == before  # the affinity set before the refusal is undone
    monkeypatch.undo()
    assert sum(1 for _ in loop) == 10  # and the loop is not left running


def test_a_loop_copies_its_configuration_and_a_running_one_refuses() -> None:
    loop = rt.Loop(250.0, duration=0.02, spin_us=20.0, on_overrun="catch_up")
    for other in (copy.copy(loop), copy.deepcopy(loop), pickle.loads(pickle.dumps(loop))):
        assert repr(other) == repr(loop) and other.ticks == 5
    with loop:
        for _ in loop:
            with pytest.raises(pc.PneuctlTypeError, match="running Loop cannot be pickled"):
                pickle.dumps(loop)
            with pytest.raises(pc.InUseError, match="running already"):
                next(iter(loop))
            break
    unstarted = iter(loop)  # made and dropped without a tick: the loop is not left marked as running
    del unstarted
    assert pickle.loads(pickle.dumps(loop)).ticks == 5
    assert sum(1 for _ in loop) == 5


def test_plot_writes_a_histogram_and_a_time_series(tmp_path) -> None:
    loop = rt.Loop(1000.0, duration=0.05)
    for k, _ in loop:
        if k == 10:
            time.sleep(0.002)
    loop.plot(tmp_path / "loop.png")
    assert (tmp_path / "loop.png").stat().st_size > 10_000


# --- one loop, two benches ------------------------------------------------------------------------------------------

FIG4 = SCENARIOS["fig4"]
PLANT_P, MODEL_P = FIG4.params()


def fig4_loop(bench: rt.Bench, loop: rt.Loop, rec: rt.Recorder) -> None:
    """The closed loop of Fig. 4, written once against the Bench interface."""
    smc = pc.SlidingModeController(MODEL_P)
    pos = pc.PositionController(MODEL_P, lam=20.0)
    assert FIG4.k_ref is not None
    for _, t in loop:
        m = bench.read()
        f_d, df_d = pos.step(m.state, *FIG4.x_ref(t))
        k_d, dk_d, _, _ = FIG4.k_ref(t)
        area_a, area_b = smc.step(m.state, f_d, df_d, k_d, dk_d)
        bench.write(area_a, area_b)
        rec.record(t, m, area_a, area_b)


class FakeDaq:
    """A test double of a hardware bench, in a DAQ driver's terms: encoder
    counts, pressure-transducer volts and valve-driver volts; the "hardware"
    behind it is a plant stepped one period per command (no wall clock)."""

    COUNTS_PER_M = 1.0e6  # a 1 um encoder
    PA_PER_V = 1.0e5  # 0-10 V transducers over 0-10 bar absolute

    def __init__(self, params: pc.ActuatorParams, state: Any, period: float) -> None:
        self._plant = pc.Plant(params, 1e-4, state)
        self._n = round(period / 1e-4)
        self._period = period
        self._volts_per_m2 = 10.0 / params.valve_area_max  # +-10 V drives
        self._counts = self._encoder()
        self._v = state[1]
        self._cmd = (0.0, 0.0)
        self.reads = 0

    def _encoder(self) -> int:
        return round(self._plant.state[0] * self.COUNTS_PER_M)

    def read(self) -> rt.Measurement:
        counts = self._encoder()
        self._v = (counts - self._counts) / self.COUNTS_PER_M / self._period if self.reads else self._v
        self._counts = counts
        volts = [p / self.PA_PER_V for p in self._plant.state[2:]]
        self.reads += 1
        return rt.Measurement(counts / self.COUNTS_PER_M, self._v, volts[0] * self.PA_PER_V,
                              volts[1] * self.PA_PER_V, self._plant.t)

    def write(self, area_a: float, area_b: float) -> None:
        volts = (area_a * self._volts_per_m2, area_b * self._volts_per_m2)
        self._cmd = (volts[0] / self._volts_per_m2, volts[1] / self._volts_per_m2)
        self._plant.step(*self._cmd, n=self._n)


def test_one_closed_loop_runs_unchanged_against_simbench_and_a_hardware_double() -> None:
    x0 = initial_state(FIG4)
    runs = {}
    for name, bench in (("sim", rt.SimBench(PLANT_P, 1e-4, state=x0)), ("daq", FakeDaq(PLANT_P, x0, 1e-3))):
        assert isinstance(bench, rt.Bench)
        loop = rt.Loop(1000.0, duration=0.5, on_overrun="catch_up")
        rec = rt.Recorder(loop)
        fig4_loop(bench, loop, rec)
        runs[name] = rec.log(clock="scheduled")
    for name, log in runs.items():
        err = log.x - FIG4.x_ref.sample(log.t)[:, 0]
        assert len(log) == 500 and np.max(np.abs(err[100:])) < 2e-3, (name, np.max(np.abs(err)))


def test_the_recorder_makes_a_log_and_saves_it(tmp_path) -> None:
    loop = rt.Loop(200.0, duration=0.05, on_overrun="catch_up")
    bench = rt.SimBench(P, 1e-4, loop=loop)
    rec = rt.Recorder(loop)
    a = 0.2 * P.valve_area_max
    for _, t in loop:
        m = bench.read()
        bench.write(a, -a)
        rec.record(t, m, a, -a)
    log = rec.log()
    assert len(log) == 10 and log.uniform and log.dt == pytest.approx(5e-3)
    # chamber a filling, b venting: the piston moves on in real time (two catch-up ticks within one plant
    # step see the same x)
    assert np.all(np.diff(log.x) >= -1e-12) and log.x[-1] - log.x[0] > 1e-3
    assert pc.Log.load(rec.save(tmp_path / "rec.csv")) == log
    stamped = rec.log(clock="timestamp")
    np.testing.assert_array_equal(stamped.t, rec.arrays()["timestamp"])
    with pytest.raises(pc.InputError, match="Recorder full: it was made for 10 rows"):
        rec.record(1.0, m, 0.0, 0.0)
    twice = rt.Recorder(2)
    twice.record(0.0, m, 0.0, 0.0)
    twice.record(1e-3, m, 0.0, 0.0)  # two ticks caught up within one stamp
    with pytest.raises(pc.InputError, match="column 't': row 1"):
        twice.log(clock="timestamp")
    with pytest.raises(pc.InputError, match="argument 'area_a'"):
        bench.write(1.0, 0.0)


def delayed_fig4(d: int, n: int) -> np.ndarray:
    """Fig. 4's loop stepped by hand (no wall clock) with every sample and
    command `d` RK4 steps (10 per period) late: the worst the jitter of the
    wall-clock run could do to it. Returns x at the samples."""
    plant = pc.Plant(PLANT_P, 1e-4, initial_state(FIG4))
    smc = pc.SlidingModeController(MODEL_P)
    pos = pc.PositionController(MODEL_P, lam=20.0)
    assert FIG4.k_ref is not None
    x = np.empty(n)
    if d:
        plant.step(0.0, 0.0, n=d)  # valves closed until the first (late) command
    for k in range(n):
        s = plant.state
        x[k] = s[0]
        t = k * 1e-3
        f_d, df_d = pos.step(s, *FIG4.x_ref(t))
        k_d, dk_d, _, _ = FIG4.k_ref(t)
        plant.step(*smc.step(s, f_d, df_d, k_d, dk_d), n=10)
    return x


def test_fig4_through_simbench_at_1khz_reproduces_simulate_within_the_jitters_effect() -> None:
    """"Within" means: the wall-clock run's position stays as close to
    simulate()'s as the same loop stepped by hand with every sample and
    command delayed by the worst delay the run saw (in RK4 steps), twice
    over, plus 1 nm for the floating-point difference of the two loops'
    reference evaluation. With no step of delay, that is 1 nm."""
    x0 = initial_state(FIG4)
    sim = pc.simulate(PLANT_P, pc.SlidingModeController(MODEL_P), duration=2.0, x_ref=FIG4.x_ref,
                      k_ref=FIG4.k_ref, state=x0)
    loop = rt.Loop(1000.0, duration=2.0, on_overrun="catch_up")  # every tick runs, late or not
    bench = rt.SimBench(PLANT_P, 1e-4, state=x0, loop=loop)  # the plant's time 0 is tick 0's deadline
    rec = rt.Recorder(loop)
    fig4_loop(bench, loop, rec)
    a = rec.arrays()
    assert len(a["t"]) == 2000
    # how late (in plant steps) each sample was taken: the jitter as the plant saw it
    late = np.rint((a["timestamp"] - a["t"]) / 1e-4).astype(int)
    assert late.min() >= 0
    d = int(late.max())
    err = np.max(np.abs(a["x"] - sim.x))
    bound = 2.0 * np.max(np.abs(delayed_fig4(d, 2000) - sim.x)) + 1e-9
    print(f"late steps: max {late.max()}, {np.count_nonzero(late)} of 2000 samples; |x - x_sim| max {err:.3g} m, "
          f"bound {bound:.3g} m; {loop.stats()}")
    assert err <= bound


# --- pneuctl bench-loop ---------------------------------------------------------------------------------------------

def test_bench_loop_writes_the_table_the_numbers_and_the_histograms(tmp_path, capsys) -> None:
    from pneuctl.cli import main

    assert main(["bench-loop", "--rate", "500", "--seconds", "0.05", "--body", "controller", "--out",
                 str(tmp_path)]) == 0
    md = (tmp_path / "bench-loop.md").read_text()
    assert md.count("| pneuctl.rt.Loop |") == 2 and md.count("| time.sleep |") == 2 and "load average" in md
    import json

    result = json.loads((tmp_path / "bench-loop.json").read_text())
    assert [(r["pacer"], r["body"]) for r in result["rows"]] == [
        ("pneuctl.rt.Loop", "none"), ("time.sleep", "none"), ("pneuctl.rt.Loop", "controller"),
        ("time.sleep", "controller")]
    assert all(r["ticks"] >= 1 for r in result["rows"]) and result["machine_before"]["cpus"] >= 1
    assert (tmp_path / "bench-loop.png").stat().st_size > 10_000
    assert "time.sleep's p99 wake-up latency is" in capsys.readouterr().out


@pytest.mark.parametrize(("argv", "match"), [
    (["--rate", "0"], r"argument --rate: '0' is out of range: must be a finite number within \(0, 100000\] Hz"),
    (["--rate", "2e5"], r"argument --rate: '2e5' is out of range"),
    (["--seconds", "-1"], r"argument --seconds"),
    (["--body", "plant"], r"argument --body: invalid choice"),
])
def test_bench_loop_refuses_bad_options(argv: list[str], match: str, capsys) -> None:
    from pneuctl.cli import main

    assert main(["bench-loop", *argv]) == 2
    assert re.search(match, capsys.readouterr().err)
