"""Deprecated: the robustness study moved to :mod:`pneuctl.studies.robustness`
(its executors to :func:`pneuctl.sweep.make_executor`; ``python -m
pneuctl.robustness`` is ``pneuctl robustness``).
This path works for one more release; each name used warns with its new path."""

from .studies import robustness
from .studies.moved import forward, warn_moved

__all__ = ["TOLERANCES", "UNCERTAIN", "Uncertainty", "findings", "make_executor", "run_study", "sample",
           "sensitivity", "write_study"]

__getattr__, __dir__ = forward(__name__, (robustness,))

if __name__ == "__main__":
    import sys

    from .cli import main

    warn_moved("python -m pneuctl.robustness", "pneuctl robustness", stacklevel=1)
    raise SystemExit(main(["robustness", *sys.argv[1:]]))
del robustness, forward
