"""Plots of closed-loop runs (matplotlib, installed with the ``plot`` extra)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ._core import PneuctlTypeError

if TYPE_CHECKING:
    from .sim import SimResult

__all__ = ["plot_result"]


def _pyplot() -> Any:
    try:
        import matplotlib
    except ImportError:  # pragma: no cover - depends on the environment
        raise PneuctlTypeError('plotting needs matplotlib: pip install "pneuctl[plot]"') from None
    if matplotlib.get_backend().lower() not in ("agg", "pdf", "svg", "cairo") and not _interactive():
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _interactive() -> bool:
    import sys

    return hasattr(sys, "ps1") or "IPython" in sys.modules


def plot_result(r: SimResult, title: str = "", path: str | Path | None = None, stiffness_demand: bool = True) -> Any:
    """Three panels laid out like the paper's figures: position (mm), force
    (N), stiffness (kN/m); desired dashed, actual solid, the feasible band
    shaded on the stiffness panel (and the wall force, if any, on the force
    panel).

    Args:
        r: the run.
        title: figure title.
        path: write the figure there (PNG, PDF, ... by suffix) and close it.
        stiffness_demand: draw K_d (off for the min/max stiffness modes).

    Returns:
        the matplotlib Figure (None when written to ``path``).
    """
    plt = _pyplot()
    fig, ax = plt.subplots(3, 1, figsize=(8, 8.5), sharex=True, constrained_layout=True)
    if np.any(np.isfinite(r.x_d)):
        ax[0].plot(r.t, r.x_d * 1e3, "k--", lw=1.2, label="desired")
    ax[0].plot(r.t, r.x * 1e3, "C0", lw=1.2, label="actual")
    ax[0].set_ylabel("position [mm]")
    ax[1].plot(r.t, r.f_d, "k--", lw=1.2, label="desired")
    ax[1].plot(r.t, r.f, "C1", lw=1.2, label="actual")
    if np.any(r.f_env != 0.0):
        ax[1].plot(r.t, r.f_env, "C3", lw=0.9, label="wall")
    ax[1].set_ylabel("force [N]")
    if np.any(np.isfinite(r.k_min)):
        ax[2].fill_between(r.t, r.k_min / 1e3, r.k_max / 1e3, color="0.85", label="feasible band")
    if stiffness_demand:
        ax[2].plot(r.t, r.k_d / 1e3, "k--", lw=1.2, label="desired")
    ax[2].plot(r.t, r.k / 1e3, "C2", lw=1.2, label="actual")
    ax[2].set_ylabel("stiffness [kN/m]")
    ax[2].set_xlabel("time [s]")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(loc="upper right", fontsize=8, ncols=3)
    if title:
        fig.suptitle(title, fontsize=11)
    if path is None:
        return fig
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return None
