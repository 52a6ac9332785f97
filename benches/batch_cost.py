"""Where a batch's time goes, per instance-step: the run.py batch (N runs of
the Fig. 4 scenario from x0 in ±0.03 m, 0.2 s each) timed as

- the runs alone: ``simulate`` of each run, one Python call per run (every
  ``--stride``-th run, to keep it short);
- ``simulate_batch(threads=1, simd="scalar")``: the runs one at a time in Rust;
- ``simulate_batch(threads=1)`` on every SIMD path this CPU has;

each with the full trace (``record_every=1``: ~356 MB of (N, T) arrays for
N = 10,000, written in place by the runs) and with final states only
(``record_every=0``): the difference is what recording costs, page faults on
the outputs' fresh memory included. Rounds interleaved, best of
``--rounds``, wall time and process CPU time (the latter robust to other
jobs taking the core away). Each round also times ``simulate`` of the Fig. 4
scenario (2 s, the run.py loop; 5 calls, the first after a batch runs cold)
and the batch rows are given as a ratio to its cost per control step (issue
14's target: <= 0.5).

    python benches/batch_cost.py [--n N] [--rounds K] [--stride S]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import peers

import pneuctl as pc


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=10_000)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--stride", type=int, default=10)
    args = ap.parse_args(argv)
    p, ctrl, pos, x_ref, k_ref = peers.pneuctl_objects(pc)
    states = peers.batch_states(peers.constants(p), args.n)
    ticks = peers.n_ticks(0.2)
    steps = args.n * ticks
    kw = {"duration": 0.2, "x_ref": x_ref, "k_ref": k_ref, "position": pos}

    def alone(rec: int) -> None:
        for s in states[:: args.stride]:
            pc.simulate(p, ctrl, state=tuple(s), record_every=rec, **kw)

    def batch(simd: str, rec: int) -> None:
        pc.simulate_batch(p, ctrl, states=states, threads=1, record_every=rec, simd=simd, **kw)

    cands: dict[str, tuple[object, int]] = {}
    fig4 = "simulate, the Fig. 4 run (2 s)"
    cands[fig4] = (lambda: pc.simulate(p, ctrl, duration=2.0, x_ref=x_ref, k_ref=k_ref, position=pos),
                   peers.n_ticks(2.0))
    for rec in (1, 0):
        cands[f"runs alone (simulate), record_every={rec}"] = (lambda rec=rec: alone(rec), steps // args.stride)
        for simd in pc.simd_paths()["available"]:
            cands[f"simulate_batch threads=1 simd={simd}, record_every={rec}"] = (
                lambda simd=simd, rec=rec: batch(simd, rec), steps)
    best = {k: [float("inf"), float("inf")] for k in cands}
    for _ in range(args.rounds):
        for k, (f, n) in cands.items():
            # the short Fig. 4 run 5 times a round: the first call after a batch runs cold
            for _ in range(5 if k == fig4 else 1):
                w0, c0 = time.perf_counter(), time.process_time()
                f()  # type: ignore[operator]
                w1, c1 = time.perf_counter(), time.process_time()
                best[k][0] = min(best[k][0], (w1 - w0) / n * 1e9)
                best[k][1] = min(best[k][1], (c1 - c0) / n * 1e9)
    print(f"N = {args.n} runs x {ticks} samples; ns per instance-step, best of {args.rounds} (wall / CPU):")
    sim_w, sim_c = best[fig4]
    for k, (w, c) in best.items():
        ratio = f"   x{w / sim_w:.3f} / x{c / sim_c:.3f} vs Fig. 4" if k.startswith("simulate_batch") else ""
        print(f"  {k:<58} {w:7.0f} / {c:7.0f}{ratio}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
