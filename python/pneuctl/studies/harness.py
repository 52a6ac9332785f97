"""What every study shares: its progress lines (:class:`Progress`), its
markdown (:func:`table`, :func:`method_section`), writing its results
(:func:`write_results`, :func:`report_written`) and the machine it ran on
(:func:`machine`).

A study's method text is a module-level string of the study (``METHOD``),
never its module docstring: ``python -OO`` empties docstrings, and the
reports would lose their method.
"""

from __future__ import annotations

import math
import os
import platform
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

from .. import _json

__all__ = ["Progress", "machine", "method_section", "report_written", "table", "write_results"]

#: Seconds between two progress lines of one phase (its last line always shows).
PHASE_EVERY_S = 5.0


class Progress:
    """Progress lines on stderr, flushed as they come; none when ``quiet``.

    :meth:`say` prints a line; :meth:`phase` gives the ``(done, total)``
    callback of one phase of runs, which prints the runs done, the phase's
    time and the study's (at most every :data:`PHASE_EVERY_S`, and at the end).
    """

    def __init__(self, quiet: bool = False) -> None:
        self.quiet = quiet
        self.t0 = time.perf_counter()

    def say(self, msg: str) -> None:
        """Print one progress line (unless quiet)."""
        if not self.quiet:
            print(msg, file=sys.stderr, flush=True)

    def elapsed(self) -> float:
        """Seconds since this printer was made (the study's wall time)."""
        return time.perf_counter() - self.t0

    def phase(self, name: str) -> Callable[[int, int], None]:
        """The ``(done, total)`` callback of the phase ``name``."""
        t1 = time.perf_counter()
        last = [-math.inf]

        def runs_done(done: int, total: int) -> None:
            now = time.perf_counter()
            if now - last[0] >= PHASE_EVERY_S or done == total:
                last[0] = now
                self.say(f"  {name}: {done}/{total} runs, {time.perf_counter() - t1:.1f} s "
                         f"(study {time.perf_counter() - self.t0:.0f} s)")
        return runs_done


def table(headers: Sequence[str], rows: Iterable[Sequence[str]]) -> list[str]:
    """A markdown table's lines: the header row, the rule, one line per row."""
    return ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)] + [
        "| " + " | ".join(r) + " |" for r in rows]


def method_section(method: str) -> list[str]:
    """A report's "## Method" section: the study's ``METHOD`` text."""
    return ["", "## Method", "", *method.strip().splitlines()]


def write_results(out: Path, name: str, markdown: str, data: Any) -> list[Path]:
    """``name``.md (the report) and ``name``.json (strict JSON of ``data``) in ``out``; their paths."""
    md, js = out / f"{name}.md", out / f"{name}.json"
    md.write_text(markdown)
    _json.write(js, data)
    return [md, js]


def report_written(paths: Sequence[Path], quiet: bool) -> None:
    """The study's last line: the files it wrote (unless quiet)."""
    if not quiet:
        print("wrote " + ", ".join(str(p) for p in paths), file=sys.stderr)


def machine() -> dict[str, Any]:
    """The machine a study ran on: CPU model (``lscpu``'s model name, from
    /proc/cpuinfo), logical CPUs, the 1-minute load average when it
    started (other work competes for the CPUs: wall time is not CPU time),
    the kernel release and the Python version."""
    model = "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        load = round(os.getloadavg()[0], 2)
    except (OSError, AttributeError):  # pragma: no cover - no load average on this platform
        load = float("nan")
    return {"cpu": model, "cpus": os.cpu_count() or 1, "load_avg_1min": load, "kernel": platform.release(),
            "python": platform.python_version()}
