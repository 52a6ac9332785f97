"""Issue 27's three ratios on this CPU, measured in one process, interleaved:

1. ``simulate_batch`` per instance-step / ``simulate`` per control step (no
   trace), for every SIMD path this CPU has (``simd=`` forced): the batch of
   benches/run.py (``--n`` runs of 0.2 s, x0 evenly spaced in ±0.03 m,
   threads=1, ``record_every=0``) against the Fig. 4 run (2 s, 1 kHz
   controller, 10 RK4 substeps, ``record_every=0``);
2. ``simulate`` per control step / the plain C loop of the same scenario
   (benches/fig4.c, ``cc -O3 -march=native``, peer 7 of run.py);
3. ``SlidingModeController.step`` and ``Plant.step`` / numba's, called the
   same way from Python (the per-call latencies of run.py; skipped without
   numba).

Loops are best of ``--rounds`` (each candidate once per round, in turn), with
wall time and process CPU time; the CPU time is the one to read on a shared
machine (other jobs take the core away from the wall clock, not from the
process). Latencies are medians of ``timeit`` repeats of process CPU time,
interleaved. The CPU
(vendor, family, model) and the load average before and after are printed
with the numbers.

    python benches/issue27.py [--n N] [--rounds K] [--calls C]
    python benches/issue27.py --quick      # CI smoke mode, well under 20 s
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
import timeit
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import cpeer
import peers

import pneuctl as pc


def cpu() -> str:
    """``vendor, family F model M (model name)`` from /proc/cpuinfo, and its widest vector set."""
    info: dict[str, str] = {}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            k, _, v = line.partition(":")
            info.setdefault(k.strip(), v.strip())
    except OSError:
        return "unknown CPU"
    flags = set(info.get("flags", "").split())
    isa = next((f for f in ("avx512f", "avx2", "sse2") if f in flags), "?")
    return (f"{info.get('vendor_id', '?')}, family {info.get('cpu family', '?')} model {info.get('model', '?')} "
            f"({info.get('model name', '?')}), widest: {isa}")


def best_of(cands: dict[str, tuple[Callable[[], object], int]], rounds: int) -> dict[str, tuple[float, float]]:
    """(wall, CPU) ns per step of each candidate, best of ``rounds`` interleaved rounds."""
    best = {k: (float("inf"), float("inf")) for k in cands}
    for _ in range(rounds):
        for k, (f, steps) in cands.items():
            w0, c0 = time.perf_counter(), time.process_time()
            f()
            w, c = (time.perf_counter() - w0) / steps * 1e9, (time.process_time() - c0) / steps * 1e9
            best[k] = (min(best[k][0], w), min(best[k][1], c))
    return best


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=2000, help="runs in the batch (issue 27: 2,000)")
    ap.add_argument("--rounds", type=int, default=5, help="interleaved rounds, best of (issue 27: 5)")
    ap.add_argument("--calls", type=int, default=20_000, help="calls per timeit repeat")
    ap.add_argument("--quick", action="store_true", help="smoke mode: small sizes, 2 rounds")
    args = ap.parse_args(argv)
    n, rounds, calls, repeats = args.n, args.rounds, args.calls, 9
    if args.quick:
        n, rounds, calls, repeats = 100, 2, 1000, 3
    load0 = os.getloadavg()
    print(f"CPU: {cpu()}; load average {load0[0]:.2f} / {load0[1]:.2f} / {load0[2]:.2f}")
    p, ctrl, pos, x_ref, k_ref = peers.pneuctl_objects(pc)
    c = peers.constants(p)
    rest = peers.rest_state(c)
    states = peers.batch_states(c, n)
    kw = {"x_ref": x_ref, "k_ref": k_ref, "position": pos, "record_every": 0}
    ticks_fig4, ticks_batch = peers.n_ticks(2.0), peers.n_ticks(0.2)
    c_loop = cpeer.CLoop(c)

    def simulate() -> object:
        return pc.simulate(p, ctrl, duration=2.0, **kw)

    # the C loop reaches pneuctl's final state to rounding (run.py's gate 7)
    want, got = simulate().final_state, c_loop.run(ticks_fig4, rest)
    floors = (1e-3, 1e-3, 1e3, 1e3)
    err = max(abs(a - b) / max(abs(b), f) for a, b, f in zip(got, want, floors, strict=True))
    if err > 1e-9:
        raise SystemExit(f"the C loop's final state is {err:.1e} (relative) from simulate's")

    cands: dict[str, tuple[Callable[[], object], int]] = {
        "simulate (Fig. 4, 2 s, no trace)": (simulate, ticks_fig4),
        f"C loop ({c_loop.command})": (lambda: c_loop.run(ticks_fig4, rest), ticks_fig4),
    }
    paths = pc.simd_paths()["available"]
    for simd in paths:
        cands[f"simulate_batch simd={simd}"] = (
            lambda simd=simd: pc.simulate_batch(p, ctrl, states=states, duration=0.2, threads=1, simd=simd, **kw),
            n * ticks_batch,
        )
    loops = best_of(cands, rounds)
    sim_w, sim_c = loops["simulate (Fig. 4, 2 s, no trace)"]
    print(f"\nns per control step (batch: per instance-step; N = {n} x 0.2 s), best of {rounds} (wall / CPU):")
    for k, (w, cp) in loops.items():
        ratio = f"x{w / sim_w:.3f} / x{cp / sim_c:.3f} of simulate's" if k != next(iter(loops)) else ""
        print(f"  {k:<40} {w:8.0f} / {cp:8.0f}   {ratio}")

    # per-call latency from Python
    g: dict[str, object] = {"pl": pc.Plant(p, dt=1e-4), "ctrl": ctrl, "s": rest}
    specs = [
        ("Plant.step(a, b)", "pl.step(0.0, 0.0)"),
        ("SlidingModeController.step(state, ...)", "ctrl.step(s, 1.0, 0.0, 8000.0, 0.0)"),
        ("Plant.t (getter: PyO3 call floor)", "pl.t"),
    ]
    try:
        import numba  # noqa: F401
    except ImportError:
        print("\n(numba not installed: per-call latencies without its peers)")
    else:
        nb = peers.numba_kernels(c, p.flow_table())
        nb.plant_step(*rest, 0.0, 0.0), nb.smc_step(rest, 1.0, 0.0, 8000.0, 0.0)  # compile
        nb.smc_step_flat(*rest, 1.0, 0.0, 8000.0, 0.0)
        g.update(nb=nb, x=rest[0], v=rest[1], pa=rest[2], pb=rest[3])
        specs += [
            ("numba plant_step(x, v, p_a, p_b, a, b)", "nb.plant_step(x, v, pa, pb, 0.0, 0.0)"),
            ("numba smc_step(state, ...)", "nb.smc_step(s, 1.0, 0.0, 8000.0, 0.0)"),
            ("numba smc_step_flat(x, v, p_a, p_b, ...)", "nb.smc_step_flat(x, v, pa, pb, 1.0, 0.0, 8000.0, 0.0)"),
        ]
    raw: dict[str, list[float]] = {name: [] for name, _ in specs}
    for _ in range(repeats):
        for name, stmt in specs:
            ts = timeit.repeat(stmt, timer=time.process_time, globals=g, number=calls, repeat=1)
            raw[name] += [t / calls * 1e9 for t in ts]
    med = {k: statistics.median(v) for k, v in raw.items()}
    print(f"\nper-call latency (process CPU time), median of {repeats} x {calls:,} calls:")
    for k, v in med.items():
        print(f"  {k:<44} {v:6.0f} ns")
    if "numba smc_step(state, ...)" in med:
        nb_smc = min(med["numba smc_step(state, ...)"], med["numba smc_step_flat(x, v, p_a, p_b, ...)"])
        print(f"  numba / pneuctl: controller x{nb_smc / med['SlidingModeController.step(state, ...)']:.2f}, "
              f"plant x{med['numba plant_step(x, v, p_a, p_b, a, b)'] / med['Plant.step(a, b)']:.2f}")
    load1 = os.getloadavg()
    print(f"\nload average after: {load1[0]:.2f} / {load1[1]:.2f} / {load1[2]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
