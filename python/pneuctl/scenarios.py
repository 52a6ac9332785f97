"""Deprecated: the scenario catalogue moved to :mod:`pneuctl.studies.scenarios`
and the ``reproduce`` driver to :mod:`pneuctl.studies.reproduce`.
This path works for one more release; each name used warns with its new path."""

from .studies import harness, reproduce, scenarios
from .studies.moved import forward

__all__ = ["SCENARIOS", "Scenario", "reproduce", "run_scenario"]

__getattr__, __dir__ = forward(__name__, (scenarios, reproduce, harness), {"_progress": "Progress"})
del harness, reproduce, scenarios, forward
