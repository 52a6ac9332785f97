"""Deprecated: the contact study moved to :mod:`pneuctl.studies.contact`
(its bench, shared with the other studies, to :mod:`pneuctl.studies.bench`).
This path works for one more release; each name used warns with its new path."""

from .studies import bench, harness
from .studies.contact import experiments, report
from .studies.contact.analysis import validation
from .studies.moved import forward

__all__ = ["CONTROLLERS", "K_GRID", "ContactSetup", "Contender", "ablation_contenders", "contact_metrics",
           "impact_metrics", "impact_peak", "run_cells", "run_contact", "run_study", "summarize", "verdict",
           "write_study"]

__getattr__, __dir__ = forward(__name__, (bench, experiments, report, harness, validation), {
    "_stiffness_tag": "stiffness_tag", "_cell": "cell_summary", "_Progress": "Progress", "_table": "table",
    "_json_stiffness": "json_stiffness", "analyse": "study_predictions"})
del bench, experiments, harness, report, validation, forward
