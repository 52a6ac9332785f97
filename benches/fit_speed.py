"""Speed of pneuctl.fit: 6 free parameters, 60 s of a 1 kHz log (a PRBS
experiment on the true plant with the bench's sensors).

    python benches/fit_speed.py [--seconds 60] [--threads 2] [--method replay|chambers]

The six (``--method replay``, the default, shooting windows of 0.5 s): the
discharge coefficient, dead length, polytropic exponent, valve lag, supply
pressure and viscous damping, the issue's list less what a log cannot tell
apart: the valve size (a log of areas in m^2 does not depend on it) and the
temperature (the flow (4) and the chamber model (21)-(29) see only
C_d sqrt(T): correlation -0.999 with C_d, measured). ``--method chambers``
fits the first five (the chambers do not see the piston's damping).

Prints the wall time of the fit, its evaluations and the recovered values.
(The comparison against scipy solve_ivp inside least_squares is not written yet.)
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

import pneuctl
from pneuctl import ActuatorParams, Log, experiments

FREE = ("discharge_coeff", "dead_length", "polytropic_n", "valve_time_constant", "p_supply", "damping")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--method", choices=("replay", "chambers"), default="replay")
    a = ap.parse_args()
    free = FREE if a.method == "replay" else FREE[:5]
    truth = ActuatorParams(discharge_coeff=0.7, dead_length=7e-3, polytropic_n=1.25)
    lg = experiments.prbs(truth, duration=a.seconds, seed=0, valve_time_constant=2.5e-3).log
    rng = np.random.default_rng(0)
    lg = Log(t=lg.t, area_a=lg.area_a, area_b=lg.area_b, x=np.round(lg.x / 1e-6) * 1e-6,
             p_a=lg.p_a + rng.normal(0, 300.0, len(lg)), p_b=lg.p_b + rng.normal(0, 300.0, len(lg)))
    p0 = ActuatorParams(discharge_coeff=0.85, dead_length=4e-3, polytropic_n=1.05, p_supply=6.0e5, damping=8.0)
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as said:
        warnings.simplefilter("always")
        res = pneuctl.fit(lg, p0, free=free, valve_time_constant=1.5e-3, threads=a.threads, method=a.method,
                          window=0.5 if a.method == "replay" else None)
    wall = time.perf_counter() - t0
    print(f"{len(lg)} samples, {len(free)} free ({a.method}), threads={a.threads}: {wall:.2f} s wall, "
          f"{res.nfev} evaluations")
    for n, v, s in zip(res.free, res.values, res.stderr, strict=True):
        print(f"  {n} = {v:.6g} ± {s:.2g}")
    for w in said:
        print("  warned:", w.message)


if __name__ == "__main__":
    main()
