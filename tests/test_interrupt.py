"""Ctrl-C stops every long call: SIGINT 1 s into simulate, simulate_batch,
a long Plant.step and the command-line study ends them with
KeyboardInterrupt within 0.1 s (measured inside the process, from the
signal to the exception), and the objects are usable afterwards. Each case
runs in its own subprocess (a signal must reach a main thread)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

SCRIPT = textwrap.dedent("""
    import os, signal, threading, time, sys, warnings
    import pneuctl as pc
    P = pc.ActuatorParams()
    c = pc.SlidingModeController(P)
    plant = pc.Plant(P)
    sent = []
    def fire():
        time.sleep(1.0)
        sent.append(time.perf_counter())
        os.kill(os.getpid(), signal.SIGINT)
    threading.Thread(target=fire, daemon=True).start()
    t0 = time.perf_counter()
    try:
        {call}
        print("FINISHED")
    except KeyboardInterrupt:
        lag = time.perf_counter() - sent[0]
        # the objects are usable afterwards
        r = pc.simulate(P, c, duration=0.05, x_ref=0.0, k_ref=6000.0)
        s = plant.step(0.0, 0.0, n=10)
        print(f"INTERRUPTED {{lag:.4f}} {{len(r)}} {{plant.t:.6g}}")
""")

CALLS = {
    "simulate": "pc.simulate(P, c, duration=20000.0, x_ref=0.0, k_ref=6000.0, record_every=0)",
    "simulate_long_trace": ("pc.simulate(P, c, duration=3000.0, x_ref=pc.Reference.sine(0.02, 1.0), k_ref=6000.0, "
                            "record_every=10)"),
    "simulate_batch": "pc.simulate_batch(P, c, duration=20.0, x_ref=0.0, k_ref=6000.0, n=4000, record_every=0)",
    "plant_step": "plant.step(0.0, 0.0, n=2 * 10**9)",
    "simulate_full_plant": ("pc.simulate(P, c, duration=20000.0, x_ref=0.0, k_ref=6000.0, record_every=0, "
                            "fidelity=pc.Fidelity.full_plant(P))"),
}


@pytest.mark.parametrize("name", sorted(CALLS))
def test_sigint_stops_the_call_within_a_tenth_of_a_second(name: str) -> None:
    code = SCRIPT.format(call=CALLS[name])
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert "Traceback" not in out.stderr and "PanicException" not in out.stderr, out.stderr
    line = out.stdout.strip().splitlines()[-1]
    assert line.startswith("INTERRUPTED"), (out.stdout, out.stderr)
    _, lag, samples, t = line.split()
    assert float(lag) < 0.1, f"{name}: KeyboardInterrupt {float(lag) * 1e3:.1f} ms after SIGINT"
    assert int(samples) == 50
    assert float(t) > 0.0


def test_the_command_line_study_stops_on_sigint(tmp_path) -> None:
    p = subprocess.Popen([sys.executable, "-m", "pneuctl.cli", "contact", "--quick", "--quiet", "--out",
                          str(tmp_path)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(3.0)
    assert p.poll() is None, "the study finished before it could be interrupted"
    t0 = time.perf_counter()
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=30)
    lag = time.perf_counter() - t0
    assert p.returncode == 130, err
    assert "pneuctl: interrupted" in err and "Traceback" not in err
    # process teardown included: the work itself stops within a slice (a few ms)
    assert lag < 1.0, f"{lag:.2f} s"


@pytest.mark.skipif(os.name != "posix", reason="signals")
def test_sigint_during_the_first_simulate_of_a_process_is_a_clean_interrupt() -> None:
    """Once, the first result conversion of a process ran with the interrupt
    pending and panicked in rust-numpy; now the numpy API is loaded at import."""
    code = SCRIPT.format(call=CALLS["simulate_long_trace"])
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert "PanicException" not in out.stderr and "capsule" not in out.stderr
    assert out.stdout.strip().splitlines()[-1].startswith("INTERRUPTED")


@pytest.mark.skipif(os.name != "posix", reason="signals")
def test_an_interrupt_inside_an_exec_still_exits_130_under_python_m(tmp_path) -> None:
    """CPython marks a KeyboardInterrupt that passed through an exec of a
    string as unhandled (dataclasses build methods that way), and under
    ``python -m`` it then killed itself with SIGINT (-2) after the command
    had printed "interrupted": the study's SIGINT test failed that way when
    the signal landed in an import. Here the interrupt is raised inside an
    exec on purpose, from a command the CLI runs."""
    code = textwrap.dedent("""
        import sys
        def boom(*a, **k):
            exec("raise KeyboardInterrupt")
        import pneuctl.studies.contact.report
        pneuctl.studies.contact.report.write_study = boom
        sys.argv = ["pneuctl", "contact", "--quick", "--quiet", "--out", sys.argv[1]]
        import runpy
        runpy.run_module("pneuctl.cli", run_name="__main__")
    """)
    (tmp_path / "runner.py").write_text(code)
    # the runner as a module: python -m is where the exit code was lost
    p = subprocess.run([sys.executable, "-m", "runner", str(tmp_path)], cwd=tmp_path, capture_output=True, text=True,
                       timeout=60)
    assert "pneuctl: interrupted" in p.stderr, p.stderr
    assert p.returncode == 130, (p.returncode, p.stderr)
