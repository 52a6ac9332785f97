"""The real-time loop's targets (issue 26), measured side by side in one run:

1. at 1 kHz, the p99 wake-up latency of pneuctl.rt.Loop against the same
   loop paced with time.sleep (target: >= 10x lower), bare and with the
   controller and the simulated bench in the body;
2. at 5 kHz with the controller and the simulated bench in the body, the
   overruns over 10 s.

Each is run under the default scheduler (SCHED_OTHER) and, where the
process may, under SCHED_FIFO (both pacers alike). Writes
benches/results/bench_loop/<case>/bench-loop.{md,json,png}.

    python benches/bench_loop.py [--seconds 10]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from pneuctl import rt
from pneuctl.rt_bench import bench_loop

OUT = Path(__file__).resolve().parent / "results" / "bench_loop"


def fifo_allowed() -> bool:
    try:
        for _ in rt.Loop(1000.0, duration=0.001, priority=10):
            pass
    except rt.SchedulingError:
        return False
    return True


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=10.0)
    a = ap.parse_args()
    priorities = [None, 50] if fifo_allowed() else [None]
    for prio in priorities:
        tag = "fifo" if prio else "other"
        bench_loop(1000.0, a.seconds, "controller+plant", OUT / f"1khz-{tag}", priority=prio)
        bench_loop(5000.0, a.seconds, "controller+plant", OUT / f"5khz-{tag}", priority=prio)


if __name__ == "__main__":
    main()
