"""Deprecated: the contact analysis moved to
:mod:`pneuctl.studies.contact.analysis` (``python -m
pneuctl.studies.contact.analysis``; the derivation: docs/contact-analysis.md).
This path works for one more release; each name used warns with its new path."""

from .studies.contact import analysis
from .studies.contact.analysis import linear, model, validation
from .studies.moved import forward, warn_moved

__all__ = list(analysis.__all__)

__getattr__, __dir__ = forward(__name__, (analysis, linear, model, validation), {
    "_assemble": "assemble", "_lyapunov_doubling": "lyapunov_doubling", "_peak_to_peak": "peak_to_peak",
    "_predict_stable": "predict_stable", "_main": "main"})

if __name__ == "__main__":
    warn_moved("python -m pneuctl.contact_analysis", "python -m pneuctl.studies.contact.analysis", stacklevel=1)
    raise SystemExit(validation.main())
del analysis, linear, model, forward
