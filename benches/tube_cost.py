"""ns per plant step of the lumped tube against the segmented line
(``Fidelity(tube_segments=N)``), side by side: ``FidelityPlant.step`` with
the valves modulated, every configuration once per round, rounds
interleaved; and ``pneuctl.simulate`` of Fig. 4 on the full plant with
either tube. See BENCHMARKS.md.

    python benches/tube_cost.py [rounds]
"""

from __future__ import annotations

import math
import os
import statistics
import sys
import time

import pneuctl as pc

P = pc.ActuatorParams()
FULL = {k: v for k, v in pc.Fidelity.full_plant(P).options().items() if v is not None}
PLANTS = {
    "lumped 0.3 m (delay + resistance)": pc.Fidelity(tube_length=0.3),
    "line N = 4": pc.Fidelity(tube_length=0.3, tube_segments=4),
    "line N = 8": pc.Fidelity(tube_length=0.3, tube_segments=8),
    "line N = 16": pc.Fidelity(tube_length=0.3, tube_segments=16),
    "full plant, lumped tubes": pc.Fidelity(**FULL),
    "full plant, lines N = 8": pc.Fidelity(**FULL, tube_segments=8),
}
DT = 5e-5
STEPS = 20_000  # plant steps per round and configuration: 1 s of plant time


def step_round(fid: pc.Fidelity) -> float:
    """ns per plant step over STEPS steps, the valves swept in 40 held commands."""
    plant = pc.FidelityPlant(P, fid, dt=DT)
    a_max = P.valve_area_max
    t0 = time.perf_counter_ns()
    for k in range(40):
        a = 0.8 * a_max * math.sin(0.3 * k)
        plant.step(a, -a, n=STEPS // 40)
    return (time.perf_counter_ns() - t0) / STEPS


def main() -> None:
    rounds = int(sys.argv[1]) if len(sys.argv) > 1 else 15
    print(f"load average before: {os.getloadavg()}")
    times: dict[str, list[float]] = {name: [] for name in PLANTS}
    for _ in range(rounds):
        for name, fid in PLANTS.items():
            times[name].append(step_round(fid))
    base = min(times["lumped 0.3 m (delay + resistance)"])
    for name, ts in times.items():
        print(f"{name}: best {min(ts):.0f} ns, median {statistics.median(ts):.0f} ns per plant step "
              f"(x{min(ts) / base:.2f} the lumped tube's best)")
    ctrl = pc.SlidingModeController(P)
    kw = {"duration": 1.0, "x_ref": pc.Reference.sine(0.04, 0.5),
          "k_ref": pc.Reference.sine(3000.0, 0.5, offset=8000.0)}
    loop: dict[str, list[float]] = {"full plant, lumped tubes": [], "full plant, lines N = 8": []}
    for _ in range(max(3, rounds // 3)):
        for name in loop:
            t0 = time.perf_counter_ns()
            pc.simulate(P, ctrl, **kw, fidelity=PLANTS[name])
            loop[name].append((time.perf_counter_ns() - t0) / 1000)
    for name, ts in loop.items():
        print(f"simulate Fig. 4, 1 s, {name}: best {min(ts) / 1e3:.1f} us, median {statistics.median(ts) / 1e3:.1f} us "
              "per control step (10 plant steps of 100 us)")
    print(f"load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
