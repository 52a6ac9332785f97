"""The fixed cost of one ``step()`` call from Python (issue 27), two ways:

1. **Instructions** (load-independent): each call is run in a loop of N
   and of 2N calls, each loop in its own ``python`` under
   ``valgrind --tool=callgrind``; instructions per call are
   (Ir(2N) - Ir(N)) / N, so interpreter start-up and imports cancel. The
   loop's own cost (``for``, the attribute lookup, the vectorcall) is in
   the count, as it is in a user's loop; ``Plant.t`` (a getter, the PyO3
   call floor) is measured the same way for reference. With
   ``--annotate`` the 2N run's functions are listed, inclusive, per call.
2. **CPU time** (process time, medians of ``--repeats`` x ``--calls``,
   interleaved), with numba's peers (``benches/peers.py``) called the same
   way in the same run, when numba is installed.

    python benches/stepcost.py [--calls 200000] [--repeats 7] [--ir-calls 20000] [--annotate]
    python benches/stepcost.py --no-callgrind     # CPU times only
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import timeit
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

#: What is timed: a name and the statement (run with the globals of `setup`).
CALLS: dict[str, str] = {
    "Plant.t (getter: PyO3 call floor)": "pl.t",
    "Plant.step(a, b)": "pl.step(0.0, 0.0)",
    "SlidingModeController.step(state, f_d, df_d, k_d, dk_d)": "ctrl.step(s, 1.0, 0.0, 8000.0, 0.0)",
    "SlidingModeController.step(state, f_d, k_d=...)": "ctrl.step(s, 1.0, k_d=8000.0)",
    "PositionController.step(state, x_d, dx_d, ddx_d, dddx_d)": "pos.step(s, 0.01, 0.0, 0.0, 0.0)",
}


def setup() -> dict[str, object]:
    """The objects the statements use: a default plant and the Fig. 4 controllers, at rest."""
    import pneuctl as pc

    p = pc.ActuatorParams()
    pl = pc.Plant(p, dt=1e-4)
    return {"pl": pl, "ctrl": pc.SlidingModeController(p), "pos": pc.PositionController(p), "s": pl.state}


def loop(stmt: str, n: int) -> None:
    """Run `stmt` n times in a plain ``for`` loop (the callgrind child)."""
    g = setup()
    code = compile(f"for _ in range({n}):\n    {stmt}\n", "<stepcost>", "exec")
    exec(code, g)  # our own statement table


def instructions(stmt: str, n: int, out: Path) -> int:
    """Total instructions (Ir) of a python running `stmt` n times, under callgrind."""
    cmd = ["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", sys.executable, __file__,
           "--child", stmt, str(n)]
    # One BLAS thread: numpy's OpenBLAS threads spin at start-up and made the count vary by run.
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    subprocess.run(cmd, check=True, capture_output=True, env=env)
    m = re.search(r"^summary:\s+(\d+)", out.read_text(), re.M)
    if m is None:
        raise SystemExit(f"no summary line in {out}")
    return int(m.group(1))


def annotate(out: Path, n: int, top: int) -> None:
    """The 2N run's functions with their inclusive instructions per call."""
    text = subprocess.run(["callgrind_annotate", "--inclusive=yes", str(out)], check=True,
                          capture_output=True, text=True).stdout
    rows = []
    for line in text.splitlines():
        m = re.match(r"^\s*([\d,]+)\s+\([^)]*\)\s+(?:\*\s+)?(.+)$", line)
        if m:
            rows.append((int(m.group(1).replace(",", "")), m.group(2)))
    for ir, fn in rows[:top]:
        if ir / n >= 5:
            print(f"      {ir / n:8.1f}  {fn[:140]}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--calls", type=int, default=200_000, help="calls per timing repeat")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--ir-calls", type=int, default=20_000, help="N of the callgrind loops (N and 2N)")
    ap.add_argument("--annotate", action="store_true", help="list the functions of each 2N loop")
    ap.add_argument("--top", type=int, default=60, help="rows of --annotate")
    ap.add_argument("--no-callgrind", action="store_true")
    ap.add_argument("--child", nargs=2, metavar=("STMT", "N"), help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child:
        loop(a.child[0], int(a.child[1]))
        return 0

    load0 = os.getloadavg()
    print(f"python {sys.version.split()[0]}; load average before: {load0[0]:.2f} / {load0[1]:.2f} / {load0[2]:.2f}")
    if not a.no_callgrind:
        if shutil.which("valgrind") is None:
            raise SystemExit("valgrind not found (or pass --no-callgrind)")
        n = a.ir_calls
        print(f"\ninstructions per call, callgrind, (Ir({2 * n}) - Ir({n})) / {n}:")
        with tempfile.TemporaryDirectory() as tmp:
            for i, (name, stmt) in enumerate(CALLS.items()):
                out1, out2 = Path(tmp, f"{i}.1"), Path(tmp, f"{i}.2")
                ir = (instructions(stmt, 2 * n, out2) - instructions(stmt, n, out1)) / n
                print(f"  {name:<58} {ir:8.1f}")
                if a.annotate:
                    annotate(out2, 2 * n, a.top)

    g = setup()
    specs = dict(CALLS)
    try:
        import numba  # noqa: F401
    except ImportError:
        print("\n(numba not installed: no numba peers)")
    else:
        import peers

        import pneuctl as pc

        p = pc.ActuatorParams()
        nb = peers.numba_kernels(peers.constants(p), p.flow_table())
        rest = g["s"]
        assert isinstance(rest, tuple)
        nb.plant_step(*rest, 0.0, 0.0), nb.smc_step(rest, 1.0, 0.0, 8000.0, 0.0)  # compile
        nb.smc_step_flat(*rest, 1.0, 0.0, 8000.0, 0.0)
        g.update(nb=nb, x=rest[0], v=rest[1], pa=rest[2], pb=rest[3])
        specs["numba plant_step(x, v, p_a, p_b, a, b)"] = "nb.plant_step(x, v, pa, pb, 0.0, 0.0)"
        specs["numba smc_step(state, f_d, df_d, k_d, dk_d)"] = "nb.smc_step(s, 1.0, 0.0, 8000.0, 0.0)"
        specs["numba smc_step_flat(x, v, p_a, p_b, ...)"] = "nb.smc_step_flat(x, v, pa, pb, 1.0, 0.0, 8000.0, 0.0)"
    raw: dict[str, list[float]] = {k: [] for k in specs}
    for _ in range(a.repeats):
        for name, stmt in specs.items():
            t = timeit.timeit(stmt, timer=time.process_time, globals=g, number=a.calls)
            raw[name].append(t / a.calls * 1e9)
    med = {k: statistics.median(v) for k, v in raw.items()}
    print(f"\nper call, process CPU time, median of {a.repeats} x {a.calls:,} calls (interleaved):")
    for k, v in med.items():
        print(f"  {k:<58} {v:8.1f} ns")
    if "numba smc_step(state, f_d, df_d, k_d, dk_d)" in med:
        nb_smc = min(med["numba smc_step(state, f_d, df_d, k_d, dk_d)"],
                     med["numba smc_step_flat(x, v, p_a, p_b, ...)"])
        smc = med["SlidingModeController.step(state, f_d, df_d, k_d, dk_d)"]
        plant = med["Plant.step(a, b)"]
        print(f"  numba / pneuctl: controller x{nb_smc / smc:.2f}, "
              f"plant x{med['numba plant_step(x, v, p_a, p_b, a, b)'] / plant:.2f}")
    load1 = os.getloadavg()
    print(f"\nload average after: {load1[0]:.2f} / {load1[1]:.2f} / {load1[2]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
