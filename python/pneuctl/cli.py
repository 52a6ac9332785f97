"""The ``pneuctl`` command line.

    pneuctl demo                      open-loop valve sequence, printed as a table
    pneuctl reproduce [--out DIR]     the paper's experiments and the contact study: plots + summary
    pneuctl contact [--quick]         the contact study alone: which mechanism gives stability
    pneuctl mujoco-contact [--quick]  the contact study against MuJoCo's contact solver (extra mujoco)
    pneuctl robustness [--runs N]     Monte Carlo over a bench's uncertainty, on any executor
    pneuctl bench-loop [--rate HZ]    a kHz loop's timing here: pneuctl.rt.Loop against time.sleep
    pneuctl identify-study [--quick]  log a bench, fit the model, control with the fit, verify

Every option is checked by its argparse type, with its bound, before any
work starts or anything is written: a bad value ends in one
``pneuctl: error: argument --NAME: ...`` line and exit status 2. The output
directory is checked (and made) before the work, and removed again when it
was made for a run that then failed before writing into it. Ctrl-C ends a
command with exit status 130; a closed pipe (``pneuctl demo | head``)
quietly with 141, as a command killed by SIGPIPE.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import math
import os
import re
import sys
import tempfile
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import NoReturn

from . import _core
from .physics import force, stiffness

#: The demo's RK4 step, s: its bounds (the plant takes (0, 1]; past 1 ms the
#: demo's fully open valves make RK4 diverge, below 1 us a phase takes long).
DEMO_DT = (1e-6, 1e-3)
#: The demo's phase duration, s, at most (4 phases, 4 table rows each).
DEMO_PHASE_MAX = 10.0
#: Plant steps one demo runs at most (4 phases; about 2 us each on this shared 2-core machine: ~20 s).
DEMO_STEPS_MAX = 10_000_000
#: Benches of the robustness study: at least (its statistics) and at most (two runs each, ~24 ms of CPU per run).
RUNS_MIN, RUNS_MAX = 10, 1_000_000
#: Base seeds of the robustness study (it derives seed + 1 and seed + 2 from it).
SEED_MAX = 2**32 - 1
#: A closed pipe's exit status: 128 + SIGPIPE, what a shell reports for a command SIGPIPE killed.
EXIT_BROKEN_PIPE = 141


class _Parser(argparse.ArgumentParser):
    """argparse with the project's error line: ``pneuctl: error: ...`` (the
    sub-commands' own parsers would say ``pneuctl demo: error:``), exit 2."""

    def error(self, message: str) -> NoReturn:
        self.print_usage(sys.stderr)
        self.exit(2, f"pneuctl: error: {message}\n")


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None


def real(lo: float, hi: float, *, lo_open: bool = False, unit: str = "") -> Callable[[str], float]:
    """An argparse type: a finite number within [lo, hi] (``lo_open``: (lo, hi])."""
    left = "(" if lo_open else "["

    def parse(text: str) -> float:
        v = _number(text)
        if not (math.isfinite(v) and (lo < v if lo_open else lo <= v) and v <= hi):
            raise argparse.ArgumentTypeError(f"{text!r} is out of range: must be a finite number within "
                                             f"{left}{lo:g}, {hi:g}]{unit}")
        return v

    parse.__name__ = "number"
    return parse


def integer(lo: int, hi: int) -> Callable[[str], int]:
    """An argparse type: a whole number within [lo, hi] (``1e5`` reads as 100000)."""

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            f = _number(text)
            if not (math.isfinite(f) and f == int(f)):
                raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
            v = int(f)
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"{text!r} is out of range: must be a whole number within "
                                             f"[{lo}, {hi}]")
        return v

    parse.__name__ = "integer"
    return parse


_HOST_PORT = re.compile(r"^dask://([A-Za-z0-9._-]+|\[[0-9A-Fa-f:.]+\]):(\d{1,5})$")


def executor_spec(text: str) -> str:
    """An argparse type: threads, processes or dask://HOST:PORT (port 1-65535)."""
    if text in ("threads", "processes"):
        return text
    m = _HOST_PORT.match(text)
    if m is None or not 1 <= int(m.group(2)) <= 65535:
        raise argparse.ArgumentTypeError(f"executor = {text!r} is invalid: expected threads, processes or "
                                         "dask://HOST:PORT (port 1-65535)")
    return text


class _OutDir:
    """The ``--out`` directory: checked and made before the work (a file, an
    unwritable or impossible path is an error naming --out), and removed
    again if it was made here and the command failed before writing into it."""

    def __init__(self, text: str) -> None:
        self.path = Path(text)
        self.made: list[Path] = []

    def prepare(self, ap: argparse.ArgumentParser) -> None:
        p = self.path
        if p.exists() and not p.is_dir():
            ap.error(f"argument --out: {str(p)!r} exists and is not a directory")
        missing = [q for q in (p, *p.parents) if not q.exists()]
        try:
            p.mkdir(parents=True, exist_ok=True)
            self.made = missing  # the deepest first
            with tempfile.TemporaryFile(dir=p):
                pass
        except OSError as e:
            self.cleanup()
            ap.error(f"argument --out: cannot write into {str(p)!r}: {e.strerror or e}")

    def cleanup(self) -> None:
        """Remove the directories made here, when still empty."""
        for q in self.made:
            with contextlib.suppress(OSError):
                q.rmdir()
        self.made = []


@contextlib.contextmanager
def _keep_if_written(out: _OutDir) -> Iterator[None]:
    """Keep the made --out directory only if the command got to write into it."""
    try:
        yield
    except BaseException:
        out.cleanup()
        raise


def _need_matplotlib(ap: argparse.ArgumentParser, what: str) -> None:
    """Refuse, before the work, a run whose plots could not be drawn."""
    try:
        importlib.import_module("matplotlib")
    except ImportError:
        ap.error(f"{what} needs matplotlib for its plots: pip install \"pneuctl[plot]\", or give --no-plots")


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
    rows_per_phase = 4
    per_row = round(args.phase / args.dt) // rows_per_phase
    lines = [f"pneuctl {_core.__version__}: open-loop demo, Table 1 actuator, RK4 dt = {args.dt:g} s, "
             f"valve opening {args.opening:.0%} of {p.valve_area_max * 1e6:.2f} mm^2"]
    header = f"{'t [s]':>7} {'phase':<22} {'x [mm]':>8} {'v [m/s]':>8} {'p_a [kPa]':>9} {'p_b [kPa]':>9} " \
             f"{'F [N]':>8} {'K [kN/m]':>8}"
    lines += [header, "-" * len(header)]
    for name, area_a, area_b in phases:
        for _ in range(rows_per_phase):
            s = plant.step(area_a, area_b, n=per_row)
            lines.append(f"{plant.t:7.3f} {name:<22} {s[0] * 1e3:8.2f} {s[1]:8.3f} {s[2] / 1e3:9.1f} "
                         f"{s[3] / 1e3:9.1f} {force(s, p):8.1f} {stiffness(s, p) / 1e3:8.2f}")
    ma, mb = plant.mass_in
    lines.append(f"net air into chamber a {ma * 1e3:+.3f} g, into chamber b {mb * 1e3:+.3f} g")
    # Printed once it all ran: an error (the plant diverging) prints no half table.
    print("\n".join(lines))
    return 0


def _check_demo(ap: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    steps = round(args.phase / args.dt)
    if steps < 4:
        ap.error(f"argument --phase: {args.phase:g} s is {steps} steps of --dt {args.dt:g} s: at least 4 (one per "
                 "table row)")
    if 4 * steps > DEMO_STEPS_MAX:
        ap.error(f"argument --phase: {args.phase:g} s of --dt {args.dt:g} s is {4 * steps} plant steps in all: at "
                 f"most {DEMO_STEPS_MAX:.0e} (a longer --dt, or a shorter --phase)")


def _reproduce(args: argparse.Namespace) -> int:
    from .studies.reproduce import reproduce

    contact = "none" if args.no_contact else args.contact
    return reproduce(out=args.out, only=args.only, quiet=args.quiet, contact=contact, fidelity=args.fidelity,
                     plots=not args.no_plots)


def _contact(args: argparse.Namespace) -> int:
    from .studies.contact.report import write_study

    write_study(out=args.out, quick=args.quick, quiet=args.quiet, seeds=args.seeds, plots=not args.no_plots)
    if not args.quiet:
        print(Path(args.out, "contact.md").read_text().split("\n## Ablation")[0])
    return 0


def _mujoco_contact(a: argparse.Namespace) -> int:
    from .studies.mujoco_contact import write_study

    try:
        importlib.import_module("mujoco")
    except ImportError:
        a.parser.error("pneuctl mujoco-contact needs mujoco >= 3.3: pip install \"pneuctl[mujoco]\"")

    write_study(out=a.out, quick=a.quick, quiet=a.quiet, seeds=a.seeds, plots_too=not a.no_plots, backend=a.backend)
    if not a.quiet:
        print(Path(a.out, "mujoco-contact.md").read_text().split("\n## Cells")[0])
    return 0


def _robustness(a: argparse.Namespace) -> int:
    from .studies.robustness import write_study

    write_study(out=a.out, runs=a.runs, seed=a.seed, executor=a.executor, quiet=a.quiet, plots=not a.no_plots)
    if not a.quiet:
        print(Path(a.out, "robustness.md").read_text().split("\n## Tolerances met")[0])
    return 0


def _bench_loop(a: argparse.Namespace) -> int:
    from .studies.bench_loop import bench_loop

    bench_loop(a.rate, a.seconds, a.body, a.out, spin_us=a.spin_us, priority=a.priority, plots=not a.no_plots,
               say=(lambda _: None) if a.quiet else print)
    return 0


def _fit(a: argparse.Namespace) -> int:
    from .fit import fit, write_report
    from .log import Log

    if not Path(a.log).is_file():
        raise _core.InputError(f"argument log: {a.log!r} is not a file")
    res = fit(Log.load(a.log), free=tuple(a.free), method=a.method, window=a.window, multistart=a.multistart)
    for path in write_report(res, a.out, plots=not a.no_plots):
        print(path)
    return 0


def _identify_study(a: argparse.Namespace) -> int:
    from .studies.identify import write_study

    write_study(out=a.out, quick=a.quick, seeds=a.seeds, quiet=a.quiet, plots=not a.no_plots)
    if not a.quiet:
        print(Path(a.out, "identify.md").read_text().split("\n## Held-out")[0])
    return 0


def _fit_recovery(a: argparse.Namespace) -> int:
    from .studies.recovery import recovery

    recovery(3 if a.quick else a.seeds, a.out, duration=1.5 if a.quick else 3.0)
    return 0


def parser() -> argparse.ArgumentParser:
    """The ``pneuctl`` argument parser (every option typed, with its bound)."""
    # The studies' own names and bounds, read when the parser is built (importing pneuctl.cli imports no study).
    from .studies.bench import SEEDS_MAX
    from .studies.scenarios import SCENARIOS

    ap = _Parser(prog="pneuctl", description="Independent force/stiffness control of pneumatic actuators.")
    ap.add_argument("--version", action="version", version=f"pneuctl {_core.__version__}")
    sub = ap.add_subparsers(dest="cmd", parser_class=_Parser)

    def out_option(p: argparse.ArgumentParser) -> None:
        p.add_argument("--out", type=_OutDir, default=_OutDir("pneuctl-results"),
                       help="output directory (default ./pneuctl-results; made if missing)")

    d = sub.add_parser("demo", help="open-loop valve sequence on the Table 1 actuator, printed as a table")
    d.add_argument("--dt", type=real(*DEMO_DT, unit=" s"), default=1e-4,
                   help=f"RK4 step, s, within [{DEMO_DT[0]:g}, {DEMO_DT[1]:g}] (default 1e-4)")
    d.add_argument("--phase", type=real(0.0, DEMO_PHASE_MAX, lo_open=True, unit=" s"), default=0.4,
                   help=f"duration of each valve phase, s, within (0, {DEMO_PHASE_MAX:g}] and at least 4 steps "
                        "(default 0.4)")
    d.add_argument("--opening", type=real(0.0, 1.0), default=0.15,
                   help="valve opening as a fraction of full, within [0, 1] (default 0.15)")
    d.set_defaults(func=_demo, parser=d)

    r = sub.add_parser("reproduce", help="run the paper's experiments (Figs. 4-8 and more), write plots and a summary")
    out_option(r)
    r.add_argument("--only", nargs="+", metavar="NAME", choices=[*SCENARIOS, "fidelity"],
                   help=f"run only these ({', '.join([*SCENARIOS, 'fidelity'])})")
    r.add_argument("--quiet", action="store_true", help="no progress display")
    r.add_argument("--contact", choices=("full", "quick", "none"), default="full",
                   help="the contact-stability study: full (default, about 3 min of CPU), quick "
                        "(reduced grid, about 30 s of CPU) or none")
    r.add_argument("--no-contact", action="store_true", help="skip the contact-stability study (= --contact none)")
    r.add_argument("--fidelity", choices=("full", "quick", "none"), default="full",
                   help="the paper's tasks on the full plant (ISO 6358 valve, energy equation, Stribeck, tubes): "
                        "full (default, about 30 s), quick (one wall), none; --only fidelity runs it alone")
    r.add_argument("--no-plots", action="store_true", help="skip the PNG plots (no matplotlib needed)")
    r.set_defaults(func=_reproduce, parser=r)

    c = sub.add_parser("contact", help="the contact-stability study: which mechanism gives stability, what the "
                                       "second valve buys (about 3 min of CPU; --quick: about 30 s)")
    out_option(c)
    c.add_argument("--quick", action="store_true", help="reduced grid: 2 walls, 2 seeds, fewer sweep values")
    c.add_argument("--seeds", type=integer(1, SEEDS_MAX), default=None,
                   help=f"noise seeds per cell, 1 to {SEEDS_MAX} (default 10, quick 2)")
    c.add_argument("--quiet", action="store_true", help="no progress display")
    c.add_argument("--no-plots", action="store_true", help="skip the PNG plots (no matplotlib needed)")
    c.set_defaults(func=_contact, parser=c)

    # ---- mujoco-contact: the contact study against MuJoCo's contact solver (pneuctl.studies.mujoco_contact)
    mc = sub.add_parser("mujoco-contact", help="the contact study against MuJoCo's contact solver: the proposed "
                                               "controller and the strongest baseline on MuJoCo walls and on "
                                               "pneuctl's (extra mujoco; --quick: a smoke test)")
    out_option(mc)
    mc.add_argument("--quick", action="store_true", help="2 walls, 2 seeds, 1.5 s runs, one check")
    mc.add_argument("--seeds", type=integer(1, SEEDS_MAX), default=None,
                    help=f"noise seeds per cell, 1 to {SEEDS_MAX} (default 10, quick 2)")
    mc.add_argument("--backend", choices=("plugin", "cosim"), default=None,
                    help="the native actuator plugin (default where it loads) or pneuctl's chambers co-simulated "
                         "in Python")
    mc.add_argument("--quiet", action="store_true", help="no progress display")
    mc.add_argument("--no-plots", action="store_true", help="skip the PNG plots (no matplotlib needed)")
    mc.set_defaults(func=_mujoco_contact, parser=mc)
    # ---- end mujoco-contact

    # ---- robustness: Monte Carlo over a bench's uncertainty (pneuctl.studies.robustness, on pneuctl.sweep)
    rb = sub.add_parser("robustness", help="Monte Carlo over a real bench's uncertainty: the Fig. 4 and the contact "
                                           "task on N random benches (default 5000: 10,000 runs, 1-3 min on 2 cores)")
    rb.add_argument("--runs", type=integer(RUNS_MIN, RUNS_MAX), default=5_000,
                    help=f"benches drawn, i.e. runs per task, {RUNS_MIN} to {RUNS_MAX} (default 5000)")
    out_option(rb)
    rb.add_argument("--executor", type=executor_spec, default="threads",
                    metavar="{threads,processes,dask://HOST:PORT}",
                    help="threads: this process, every core (default); processes: a process pool, one worker per "
                         "core; dask://HOST:PORT: the Dask scheduler there (needs pneuctl[dask])")
    rb.add_argument("--seed", type=integer(0, SEED_MAX), default=0,
                    help=f"base seed of the draws and the sensor noise, 0 to {SEED_MAX} (default 0)")
    rb.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    rb.add_argument("--quiet", action="store_true", help="no progress display")
    rb.set_defaults(func=_robustness, parser=rb)
    # ---- end robustness

    # ---- bench-loop: a kHz loop's timing on this machine (pneuctl.rt, pneuctl.studies.bench_loop)
    from .rt import MAX_RATE_HZ
    from .studies.bench_loop import BODIES

    bl = sub.add_parser("bench-loop", help="a real-time loop's wake-up latency and overruns here: pneuctl.rt.Loop "
                                           "and the same loop paced with time.sleep, bare and with a body")
    bl.add_argument("--rate", type=real(0.0, MAX_RATE_HZ, lo_open=True, unit=" Hz"), default=1000.0,
                    help=f"loop rate, Hz, within (0, {MAX_RATE_HZ:g}] (default 1000)")
    bl.add_argument("--seconds", type=real(0.0, 3600.0, lo_open=True, unit=" s"), default=10.0,
                    help="duration of each of the (up to 4) runs, s, within (0, 3600] (default 10)")
    bl.add_argument("--body", choices=BODIES, default="controller+plant",
                    help="the loop body beside the bare loop: none, controller (Fig. 4's on a fixed measurement) "
                         "or controller+plant (closing the loop on a SimBench; default)")
    bl.add_argument("--spin-us", type=real(0.0, 1e6, unit=" us"), default=None,
                    help="the runner's spin before each deadline, us, within [0, 1e6] (default: the Loop's, 50, "
                         "or 200 with --priority)")
    bl.add_argument("--priority", type=integer(1, 99), default=None,
                    help="run the runner's loops under SCHED_FIFO at this priority, 1 to 99 (needs rtprio)")
    out_option(bl)
    bl.add_argument("--no-plots", action="store_true", help="skip the latency histograms (no matplotlib needed)")
    bl.add_argument("--quiet", action="store_true", help="print nothing (the files are written)")
    bl.set_defaults(func=_bench_loop, parser=bl)
    # ---- end bench-loop

    # ---- fit: identification from a log (pneuctl.fit)
    from .fit import FREE_BOUNDS

    ft = sub.add_parser("fit", help="fit the model's parameters to a log (CSV or Parquet); write fit.md, fit.json "
                                    "and the plots")
    ft.add_argument("log", help="the log: a CSV or Parquet file as pneuctl.Log.load reads it")
    ft.add_argument("--free", nargs="+", choices=sorted(FREE_BOUNDS),
                    default=["discharge_coeff", "dead_length", "polytropic_n", "valve_time_constant"],
                    help="the parameters to fit (default: discharge_coeff dead_length polytropic_n "
                         "valve_time_constant)")
    ft.add_argument("--method", choices=("chambers", "replay"), default="chambers",
                    help="chambers: pressures from the logged motion (default); replay: the whole plant")
    ft.add_argument("--window", type=real(0.0, 3600.0, lo_open=True, unit=" s"), default=None,
                    help="shooting window of --method replay, s (default: the whole log)")
    ft.add_argument("--multistart", type=integer(0, 100), default=0, help="extra random starts, 0 to 100")
    out_option(ft)
    ft.add_argument("--no-plots", action="store_true", help="skip the plots (no matplotlib needed)")
    ft.set_defaults(func=_fit, parser=ft)
    # ---- end fit

    # ---- identify-study: log a bench, fit, control, verify (pneuctl.studies.identify)
    ids = sub.add_parser("identify-study", help="log benches (the full plant, unknown parameters, a bench's "
                                                "sensors), fit the ideal model, compare it with the Table 1 defaults "
                                                "on a held-out log and closing Fig. 4's loop (148 s measured; --quick: "
                                                "2 benches, 20-36 s)")
    out_option(ids)
    ids.add_argument("--quick", action="store_true", help="2 benches, shorter logs and a shorter Fig. 4")
    ids.add_argument("--seeds", type=integer(1, 1000), default=None,
                     help="benches (seeds 0 to N-1), 1 to 1000 (default 10, quick 2)")
    ids.add_argument("--no-plots", action="store_true", help="skip the PNG plots (no matplotlib needed)")
    ids.add_argument("--quiet", action="store_true", help="no progress display")
    ids.set_defaults(func=_identify_study, parser=ids)
    # ---- end identify-study
    # ---- fit-recovery: the 95 % intervals of pneuctl.fit against a known truth
    fr = sub.add_parser("fit-recovery", help="fit synthetic bench logs of known parameters; write recovery.md "
                                             "(coverage per parameter, Clopper-Pearson) and recovery.json")
    fr.add_argument("--seeds", type=integer(2, 10000), default=50, help="seeds, 2 to 10000 (default 50)")
    fr.add_argument("--quick", action="store_true", help="3 seeds of 1.5 s logs (a smoke run)")
    out_option(fr)
    fr.set_defaults(func=_fit_recovery, parser=fr)
    # ---- end fit-recovery
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``pneuctl`` command."""
    ap = parser()
    out: _OutDir | None = None
    try:
        args = ap.parse_args(argv)
        if args.cmd is None:
            ap.print_help()
            return 0
        sub: argparse.ArgumentParser = args.parser
        if args.cmd == "demo":
            _check_demo(sub, args)
        if args.cmd in ("reproduce", "contact", "mujoco-contact", "bench-loop", "fit") and not args.no_plots:
            _need_matplotlib(sub, f"pneuctl {args.cmd}")
        out = getattr(args, "out", None)
        if out is not None:
            out.prepare(sub)
            args.out = out.path
    except SystemExit as e:  # a bad option (2, its error line printed), or --help / --version (0)
        return e.code if isinstance(e.code, int) else 2
    try:
        with _keep_if_written(out) if out is not None else contextlib.nullcontext():
            code = int(args.func(args))
            sys.stdout.flush()  # a closed pipe shows here, not at exit
            return code
    except _core.PneuctlError as e:
        print(f"pneuctl: error: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # The reader left (``pneuctl demo | head -4``): no traceback, and no second error when Python flushes
        # stdout at exit.
        with contextlib.suppress(OSError):
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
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
