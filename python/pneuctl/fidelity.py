"""Deprecated: the fidelity study moved to :mod:`pneuctl.studies.fidelity`.
This path works for one more release; each name used warns with its new path."""

from .studies import fidelity
from .studies.moved import forward

__all__ = ["VARIANTS", "Variant", "contact_task", "fig4_task", "findings", "run_study", "write_study"]

__getattr__, __dir__ = forward(__name__, (fidelity,))
del fidelity, forward
