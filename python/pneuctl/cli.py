"""The ``pneuctl`` command line.

    pneuctl demo                      open-loop valve sequence, printed as a table
    pneuctl reproduce [--out DIR]     the paper's experiments and the contact study: plots + summary
    pneuctl contact [--quick]         the contact study alone: which mechanism gives stability
    pneuctl robustness [--runs N]     Monte Carlo over a bench's uncertainty, on any executor
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from . import _core
from .physics import force, stiffness


def _demo(args: argparse.Namespace) -> int:
    p = _core.ActuatorParams()
    plant = _core.Plant(p, dt=args.dt)
    a = p.valve_area_max * args.opening
    phases = [
        ("fill a, vent b", a, -a),
        ("hold (valves closed)", 0.0, 0.0),
        ("vent a, fill b", -a, a),
        ("both to supply", a, a),
    ]
    per_phase = round(args.phase / args.dt)
    rows_per_phase = 4
    print(f"pneuctl {_core.__version__}: open-loop demo, Table 1 actuator, RK4 dt = {args.dt:g} s, "
          f"valve opening {args.opening:.0%} of {p.valve_area_max * 1e6:.2f} mm^2")
    header = f"{'t [s]':>7} {'phase':<22} {'x [mm]':>8} {'v [m/s]':>8} {'p_a [kPa]':>9} {'p_b [kPa]':>9} " \
             f"{'F [N]':>8} {'K [kN/m]':>8}"
    print(header)
    print("-" * len(header))
    for name, area_a, area_b in phases:
        for _ in range(rows_per_phase):
            s = plant.step(area_a, area_b, n=per_phase // rows_per_phase)
            print(f"{plant.t:7.3f} {name:<22} {s[0] * 1e3:8.2f} {s[1]:8.3f} {s[2] / 1e3:9.1f} {s[3] / 1e3:9.1f} "
                  f"{force(s, p):8.1f} {stiffness(s, p) / 1e3:8.2f}")
    ma, mb = plant.mass_in
    print(f"net air into chamber a {ma * 1e3:+.3f} g, into chamber b {mb * 1e3:+.3f} g")
    return 0


def _reproduce(args: argparse.Namespace) -> int:
    from .scenarios import reproduce

    contact = "none" if args.no_contact else args.contact
    return reproduce(out=args.out, only=args.only, quiet=args.quiet, contact=contact, fidelity=args.fidelity)


def _contact(args: argparse.Namespace) -> int:
    from .contact import write_study

    write_study(out=args.out, quick=args.quick, quiet=args.quiet, seeds=args.seeds)
    if not args.quiet:
        print(Path(args.out, "contact.md").read_text().split("\n## Ablation")[0])
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``pneuctl`` command."""
    ap = argparse.ArgumentParser(prog="pneuctl",
                                 description="Independent force/stiffness control of pneumatic actuators.")
    ap.add_argument("--version", action="version", version=f"pneuctl {_core.__version__}")
    sub = ap.add_subparsers(dest="cmd")

    d = sub.add_parser("demo", help="open-loop valve sequence on the Table 1 actuator, printed as a table")
    d.add_argument("--dt", type=float, default=1e-4, help="RK4 step, s (default 1e-4)")
    d.add_argument("--phase", type=float, default=0.4, help="duration of each valve phase, s (default 0.4)")
    d.add_argument("--opening", type=float, default=0.15, help="valve opening as a fraction of full (default 0.15)")
    d.set_defaults(func=_demo)

    r = sub.add_parser("reproduce", help="run the paper's experiments (Figs. 4-8 and more), write plots and a summary")
    r.add_argument("--out", default="pneuctl-results", help="output directory (default ./pneuctl-results)")
    r.add_argument("--only", nargs="+", metavar="NAME", help="run only these scenarios (e.g. fig4 fig6)")
    r.add_argument("--quiet", action="store_true", help="no progress display")
    r.add_argument("--contact", choices=("full", "quick", "none"), default="full",
                   help="the contact-stability study: full (default, about 1 min on 2 cores), quick "
                        "(reduced grid, about 6 s) or none")
    r.add_argument("--no-contact", action="store_true", help="skip the contact-stability study (= --contact none)")
    r.add_argument("--fidelity", choices=("full", "quick", "none"), default="full",
                   help="the paper's tasks on the full plant (ISO 6358 valve, energy equation, Stribeck, tubes): "
                        "full (default, about 30 s), quick (one wall), none; --only fidelity runs it alone")
    r.set_defaults(func=_reproduce)

    c = sub.add_parser("contact", help="the contact-stability study: which mechanism gives stability, what the "
                                       "second valve buys (about 1 min on 2 cores; --quick: about 6 s)")
    c.add_argument("--out", default="pneuctl-results", help="output directory (default ./pneuctl-results)")
    c.add_argument("--quick", action="store_true", help="reduced grid: 3 walls, 3 seeds, fewer sweep values")
    c.add_argument("--seeds", type=int, default=None, help="noise seeds per cell (default 10, quick 3)")
    c.add_argument("--quiet", action="store_true", help="no progress display")
    c.set_defaults(func=_contact)

    # ---- robustness: Monte Carlo over a bench's uncertainty (pneuctl.robustness, on pneuctl.sweep)
    rb = sub.add_parser("robustness", help="Monte Carlo over a real bench's uncertainty: the Fig. 4 and the contact "
                                           "task on N random benches (default 5000: 10,000 runs, 1-3 min on 2 cores)")
    rb.add_argument("--runs", type=int, default=5_000, help="benches drawn, i.e. runs per task (default 5000)")
    rb.add_argument("--out", default="pneuctl-results", help="output directory (default ./pneuctl-results)")
    rb.add_argument("--executor", default="threads", metavar="{threads,processes,dask://HOST:PORT}",
                    help="threads: this process, every core (default); processes: a process pool, one worker per "
                         "core; dask://HOST:PORT: the Dask scheduler there (needs pneuctl[dask])")
    rb.add_argument("--seed", type=int, default=0, help="base seed of the draws and the sensor noise (default 0)")
    rb.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    rb.add_argument("--quiet", action="store_true", help="no progress display")

    def _robustness(a: argparse.Namespace) -> int:
        from .robustness import write_study

        write_study(out=a.out, runs=a.runs, seed=a.seed, executor=a.executor, quiet=a.quiet, plots=not a.no_plots)
        if not a.quiet:
            print(Path(a.out, "robustness.md").read_text().split("\n## Tolerances met")[0])
        return 0

    rb.set_defaults(func=_robustness)
    # ---- end robustness

    args = ap.parse_args(argv)
    if args.cmd is None:
        ap.print_help()
        return 0
    try:
        return int(args.func(args))
    except _core.PneuctlError as e:
        print(f"pneuctl: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("pneuctl: interrupted", file=sys.stderr)
        # CPython (3.11, 3.12) marks a KeyboardInterrupt "unhandled" when it
        # passes through an exec of a string (dataclasses and namedtuple make
        # their methods that way), even when it is caught later; under
        # ``python -m`` the interpreter then kills itself with SIGINT at exit
        # instead of returning this code. An exec that finishes clears the mark.
        exec("")
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
