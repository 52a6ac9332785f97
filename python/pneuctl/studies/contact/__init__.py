"""Contact stability on a stiff wall: which mechanism gives stability, and
what the second valve (the stiffness degree of freedom) buys.

The study runs on the shared bench (:mod:`pneuctl.studies.bench`):
:mod:`~pneuctl.studies.contact.experiments` runs its parts,
:mod:`~pneuctl.studies.contact.report` writes contact.md (its method:
:data:`~pneuctl.studies.contact.report.METHOD`) and contact.json,
:mod:`~pneuctl.studies.contact.plots` the figures, and
:mod:`~pneuctl.studies.contact.analysis` predicts the verdicts from the
linearised loops.
"""

from ..bench import (
    CONTROLLERS,
    K_GRID,
    ContactSetup,
    Contender,
    contact_metrics,
    impact_metrics,
    impact_peak,
    run_contact,
    summarize,
    verdict,
)
from .experiments import ablation_contenders, run_cells, run_study
from .report import findings, to_json, write_study

__all__ = [
    "CONTROLLERS",
    "K_GRID",
    "ContactSetup",
    "Contender",
    "ablation_contenders",
    "contact_metrics",
    "findings",
    "impact_metrics",
    "impact_peak",
    "run_cells",
    "run_contact",
    "run_study",
    "summarize",
    "to_json",
    "verdict",
    "write_study",
]
