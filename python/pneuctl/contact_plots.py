"""Deprecated: the contact study's plots moved to :mod:`pneuctl.studies.contact.plots`.
This path works for one more release; each name used warns with its new path."""

from .studies.contact import plots
from .studies.moved import forward

__all__ = ["plot_all"]

__getattr__, __dir__ = forward(__name__, (plots,))
del plots, forward
