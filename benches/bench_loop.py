"""The real-time loop's targets (issue 26), measured side by side:

1. at 1 kHz, the p99 wake-up latency of pneuctl.rt.Loop against the same
   loop paced with time.sleep (target: >= 10x lower), bare and with the
   controller and the simulated bench in the body, repeated (a shared
   machine's load changes from run to run);
2. at 5 kHz with the controller and the simulated bench in the body, the
   overruns over 10 s.

Each is run under the default scheduler (SCHED_OTHER) and, where the
process may, under SCHED_FIFO (both pacers alike). Writes
benches/results/bench_loop/summary.md and each run's
bench-loop.{md,json,png} beside it.

    python benches/bench_loop.py [--seconds 5] [--repeats 3]
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path
from typing import Any

from pneuctl import rt
from pneuctl.studies.bench_loop import bench_loop
from pneuctl.studies.harness import machine

OUT = Path(__file__).resolve().parent / "results" / "bench_loop"


def fifo_allowed() -> bool:
    try:
        for _ in rt.Loop(1000.0, duration=0.001, priority=10):
            pass
    except rt.SchedulingError:
        return False
    return True


def row(r: dict[str, Any], pacer: str, body: str) -> dict[str, Any]:
    return next(x for x in r["rows"] if x["pacer"] == pacer and x["body"] == body)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=5.0, help="seconds per 1 kHz row (the 5 kHz rows take 10)")
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    quiet = lambda _: None  # noqa: E731
    m = machine()
    lines = [f"# pneuctl.rt.Loop against time.sleep: {m['cpu']}, {m['cpus']} cores, kernel {m['kernel']}", "",
             "Wake-up latency p99 in us (load average: 1-minute, before each run).", "",
             "| rate | scheduler | body | run | load | Loop p99 | time.sleep p99 | ratio | Loop overruns (skipped) "
             "| time.sleep overruns (skipped) |",
             "|---|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    ratios: dict[tuple[str, str], list[float]] = {}
    for prio in ([None, 50] if fifo_allowed() else [None]):
        sched = f"SCHED_FIFO {prio}" if prio else "SCHED_OTHER"
        runs = [(1000.0, a.seconds, i) for i in range(a.repeats)] + [(5000.0, 10.0, 0)]
        for rate, seconds, i in runs:
            r = bench_loop(rate, seconds, "controller+plant", OUT / f"{rate / 1e3:g}khz-{sched.split()[0]}-{i}",
                           priority=prio, say=quiet)
            for body in ("none", "controller+plant"):
                lo, sl = row(r, "pneuctl.rt.Loop", body), row(r, "time.sleep", body)
                ratio = sl["latency_p99"] / lo["latency_p99"]
                if rate == 1000.0:
                    ratios.setdefault((sched, body), []).append(ratio)
                lines.append(f"| {rate:g} Hz | {sched} | {body} | {i + 1} | {r['machine_before']['load_avg_1min']:g} "
                             f"| {lo['latency_p99'] * 1e6:.1f} | {sl['latency_p99'] * 1e6:.1f} | {ratio:.1f}x "
                             f"| {lo['overruns']} ({lo['missed']}) | {sl['overruns']} ({sl['missed']}) |")
            print(lines[-2], lines[-1], sep="\n", flush=True)
    lines += ["", "Median ratio (time.sleep p99 / Loop p99) over the 1 kHz runs:", ""]
    lines += [f"- {s}, body {b}: {statistics.median(v):.1f}x (runs: {', '.join(f'{x:.1f}' for x in v)})"
              for (s, b), v in ratios.items()]
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "summary.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines[-len(ratios) - 2:]))


if __name__ == "__main__":
    main()
