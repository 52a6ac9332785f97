"""Batch scaling 1 -> 2 threads, with and without trace output.

    python benches/scaling.py [--rounds K] [--n N]

The Fig. 4 batch of run.py (N instances, 0.2 s each), timed best of K rounds
with the four variants interleaved round by round: threads 1 and 2, each
with the full 22-channel trace (record_every=1) and with final states only
(record_every=0). On a shared machine the spread between runs is larger than
any difference between the variants; this script separates "the code does
not scale" from "the second core was busy".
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
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--n", type=int, default=10_000)
    args = ap.parse_args(argv)
    p, ctrl, pos, x_ref, k_ref = peers.pneuctl_objects(pc)
    states = peers.batch_states(peers.constants(p), args.n)

    def batch(threads: int, record_every: int) -> None:
        pc.simulate_batch(p, ctrl, duration=0.2, x_ref=x_ref, k_ref=k_ref, position=pos, dt_control=1e-3,
                          substeps=10, states=states, threads=threads, record_every=record_every)

    times: dict[tuple[int, int], list[float]] = {(th, rec): [] for rec in (1, 0) for th in (1, 2)}
    for _ in range(args.rounds):
        for key in times:
            t0 = time.perf_counter()
            batch(*key)
            times[key].append(time.perf_counter() - t0)
    for rec, what in ((1, "22-channel trace"), (0, "final states only")):
        t1, t2 = min(times[(1, rec)]), min(times[(2, rec)])
        print(f"record_every={rec} ({what}): 1 thread {t1:.3f} s, 2 threads {t2:.3f} s, x{t1 / t2:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
