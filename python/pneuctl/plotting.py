"""Plots of closed-loop runs (matplotlib, installed with the ``plot`` extra).

The figures follow the paper's (position, force, stiffness, desired dashed,
actual solid), with an error panel under each quantity: the tracking errors
are at the micrometre and millinewton level, so the desired line vanishes
under the actual one and only the error shows how well it tracks. The axes
are scaled to the run after its start-up (``steady_from``); a start-up that
leaves them is shaded and labelled. Legends sit outside the data.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from . import _core
from .errors import PneuctlTypeError

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from .sim import SimResult

__all__ = ["plot_result"]


def pyplot() -> Any:
    """``matplotlib.pyplot``; outside an interactive session (the REPL, IPython) a GUI backend is switched to
    Agg, so that scripts and the studies write files without a display."""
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


def _limits(sel: np.ndarray, *ys: np.ndarray, pad: float = 0.08) -> tuple[float, float] | None:
    """y limits holding every finite value of ys over the selected samples, padded."""
    vals = np.concatenate([y[sel][np.isfinite(y[sel])] for y in ys if y is not None and y.size])
    if not vals.size:
        return None
    lo, hi = float(np.min(vals)), float(np.max(vals))
    span = hi - lo if hi > lo else max(abs(hi), 1e-12)
    return lo - pad * span, hi + pad * span


# What plot_result reads of its run: one SimResult's trajectory. Checked by
# shape, not by class, so that this module (a layer above the results) does
# not import pneuctl.sim, whose SimResult.plot calls it.
_TRAJECTORY = ("t", "x", "x_d", "x_meas", "f", "f_d", "f_env", "k", "k_d", "k_min", "k_max")


def _check_trajectory(r: Any) -> None:
    missing = [name for name in _TRAJECTORY if not hasattr(r, name)]
    if missing:
        raise PneuctlTypeError(f"argument 'r': expected a SimResult, got {type(r).__name__} "
                               f"(it has no {', '.join(missing)})")
    n = np.shape(r.t)
    for name in _TRAJECTORY:
        shape = np.shape(getattr(r, name))
        if len(shape) != 1 or shape != n:
            raise PneuctlTypeError(f"argument 'r': expected a SimResult (one run), got {type(r).__name__} whose "
                                   f"'{name}' has shape {shape}, not {n} like 't'; a batch's run i is batch[i]")


def _check_arguments(r: Any, title: Any, path: Any, stiffness_demand: Any, band_edge: Any, k_model: Any,
                     measured: Any, notes: Any, steady_from: Any) -> tuple[np.ndarray | None, float]:
    """The arguments of :func:`plot_result` checked at its entry, as the
    binding checks its own (PneuctlTypeError / InputError naming the
    argument); returns k_model as a float64 array (or None) and steady_from."""
    _check_trajectory(r)
    if not isinstance(title, str):
        raise PneuctlTypeError(f"argument 'title': expected a str, got {type(title).__name__}")
    if path is not None and not isinstance(path, (str, os.PathLike)):
        raise PneuctlTypeError(f"argument 'path': expected a str, a path or None, got {type(path).__name__}")
    for name, flag in (("stiffness_demand", stiffness_demand), ("measured", measured)):
        if not isinstance(flag, (bool, np.bool_)):
            raise PneuctlTypeError(f"argument '{name}': expected a bool, got {type(flag).__name__}")
    if band_edge is not None and (not isinstance(band_edge, str) or band_edge not in ("min", "max")):
        raise _core.InputError(f"argument band_edge = {band_edge!r} is invalid: must be None, 'min' or 'max'")
    if isinstance(notes, str) or not isinstance(notes, Sequence) or not all(isinstance(n, str) for n in notes):
        raise PneuctlTypeError("argument 'notes': expected a sequence of str (lines under the figure)")
    if k_model is not None:
        k_model = np.asarray(_core._real_array(k_model, "k_model"), dtype=np.float64)
        if k_model.shape != r.t.shape:
            raise _core.InputError(f"argument 'k_model': expected {len(r.t)} values (one per sample), got shape "
                                   f"{k_model.shape}")
    steady = _core._real(steady_from, "steady_from")
    if not np.isfinite(steady):
        raise _core.InputError(f"argument steady_from = {steady} is invalid: must be finite (s)")
    return k_model, steady


def band_label(r: SimResult) -> str:
    """The legend label of the shaded stiffness band: what the band is (the
    K of Eq. (18) reachable with chamber pressures between p_atm and
    p_supply) and, when K leaves it, how often, so that a reader does not
    take it for the stiffness the plant can have."""
    ok = np.isfinite(r.k_min) & np.isfinite(r.k_max)
    if not np.any(ok):
        return "band for p_atm <= p <= p_s"
    k_min, k_max = r.k_min[ok], r.k_max[ok]
    outside = float(np.mean((r.k[ok] < k_min * 0.999) | (r.k[ok] > k_max * 1.001)))
    if outside < 0.005:
        return "feasible band (p_atm <= p <= p_s)"
    return f"band for p_atm <= p <= p_s (K outside {outside * 100:.0f} % of the time)"


def plot_result(r: SimResult, title: str = "", path: str | os.PathLike[str] | None = None,
                stiffness_demand: bool = True, band_edge: str | None = None, k_model: np.ndarray | None = None,
                measured: bool = False, notes: Sequence[str] = (), steady_from: float = 0.3) -> Figure | None:
    """Six panels: position (mm), force (N), stiffness (kN/m), each above
    its tracking error; desired dashed, actual solid, the feasible band
    shaded on the stiffness panel (and the wall force, if any, on the force
    panel).

    Args:
        r: the run.
        title: figure title.
        path: write the figure there (PNG, PDF, ... by suffix) and close it.
        stiffness_demand: draw K_d and its error K - K_d (off for the
            min/max stiffness modes, which have no K_d).
        band_edge: "min" or "max": draw the band edge the mode aims at and
            the error K - K_edge.
        k_model: the stiffness the controller's model sees (Eq. (18) with its
            own n), drawn beside the plant's true K when they differ.
        measured: the controller saw sensors: draw the encoder's position
            beside the true one, and say which is which.
        notes: text put under the figure (what a reader should know about it).
        steady_from: the axes are scaled to the samples from this time on,
            s; an earlier start-up outside them is shaded.

    Returns:
        the matplotlib Figure (None when written to ``path``).
    """
    k_model, steady_from = _check_arguments(r, title, path, stiffness_demand, band_edge, k_model, measured, notes,
                                            steady_from)
    plt = pyplot()
    t = r.t
    steady = t >= min(steady_from, float(t[-1]) / 2) if len(t) else t.astype(bool)
    fig: Figure = plt.figure(figsize=(11, 10.5), constrained_layout=True)
    grid = fig.add_gridspec(6, 1, height_ratios=[3, 1.2, 3, 1.2, 3, 1.2])
    ax = [fig.add_subplot(grid[0])]
    for i in range(1, 6):
        ax.append(fig.add_subplot(grid[i], sharex=ax[0]))
    has_x = bool(np.any(np.isfinite(r.x_d)))
    true = "actual (true)" if measured else "actual"
    # position
    if has_x:
        ax[0].plot(t, r.x_d * 1e3, "k--", lw=1.2, label="desired x_d")
    ax[0].plot(t, r.x * 1e3, "C0", lw=1.2, label=true + " x")
    if measured:
        ax[0].plot(t, r.x_meas * 1e3, "C0:", lw=0.9, label="measured (encoder)")
    ax[0].set_ylabel("position [mm]")
    err_x = r.x - r.x_d
    big = has_x and np.nanmax(np.abs(err_x[steady] if np.any(steady) else err_x)) > 1e-3
    scale, unit = (1e3, "mm") if big else (1e6, "µm")
    if has_x:
        ax[1].plot(t, err_x * scale, "C0", lw=0.9, label="x - x_d" + (" (true)" if measured else ""))
        if measured:
            ax[1].plot(t, (r.x_meas - r.x_d) * scale, "C0:", lw=0.8, label="measured - x_d")
    ax[1].set_ylabel(f"error [{unit}]")
    # force
    ax[2].plot(t, r.f_d, "k--", lw=1.2, label="desired F_d")
    ax[2].plot(t, r.f, "C1", lw=1.2, label=true + " F")
    if np.any(r.f_env != 0.0):
        ax[2].plot(t, r.f_env, "C3", lw=0.9, label="wall force")
    ax[2].set_ylabel("force [N]")
    ax[3].plot(t, r.f - r.f_d, "C1", lw=0.9, label="F - F_d")
    ax[3].set_ylabel("error [N]")
    # stiffness
    band = bool(np.any(np.isfinite(r.k_min)))
    if band:
        ax[4].fill_between(t, r.k_min / 1e3, r.k_max / 1e3, color="0.88", label=band_label(r), lw=0)
    edge = None
    if band_edge in ("min", "max"):
        edge = r.k_min if band_edge == "min" else r.k_max
        ax[4].plot(t, edge / 1e3, color="0.35", ls="--", lw=1.1, label=f"band edge aimed at (K_{band_edge})")
    if stiffness_demand:
        ax[4].plot(t, r.k_d / 1e3, "k--", lw=1.2, label="desired K_d")
    ax[4].plot(t, r.k / 1e3, "C2", lw=1.2, label=(true + " K") if k_model is None else "plant's true K")
    if k_model is not None:
        ax[4].plot(t, k_model / 1e3, "C4", lw=1.0, ls="-.", label="K the controller's model sees")
    ax[4].set_ylabel("stiffness [kN/m]")
    if stiffness_demand:
        ax[5].plot(t, r.k - r.k_d, "C2", lw=0.9, label="K - K_d" + (" (true)" if k_model is not None else ""))
        if k_model is not None:
            ax[5].plot(t, k_model - r.k_d, "C4", lw=0.9, ls="-.", label="model's K - K_d")
    elif edge is not None:
        ax[5].plot(t, r.k - edge, "C2", lw=0.9, label=f"K - K_{band_edge}")
    ax[5].set_ylabel("error [N/m]")
    ax[5].set_xlabel("time [s]")
    # axes scaled to the run after its start-up; a start-up outside them is shaded
    series: list[tuple[int, list[np.ndarray | None]]] = [(0, [r.x * 1e3, r.x_d * 1e3]), (1, [ax_line for ax_line in (
        err_x * scale, (r.x_meas - r.x_d) * scale if measured else None) if ax_line is not None]),
        (2, [r.f, r.f_d, r.f_env]), (3, [r.f - r.f_d]),
        (4, [r.k / 1e3, r.k_d / 1e3 if stiffness_demand else None, edge / 1e3 if edge is not None else None,
             k_model / 1e3 if k_model is not None else None, r.k_min / 1e3 if band else None,
             r.k_max / 1e3 if band else None]),
        (5, [r.k - r.k_d if stiffness_demand else (r.k - edge if edge is not None else None),
             k_model - r.k_d if k_model is not None and stiffness_demand else None])]
    clipped = False
    for i, maybe in series:
        ys = [y for y in maybe if y is not None]
        lim = _limits(steady, *ys) if ys and np.any(steady) else None
        if lim is None:
            continue
        ax[i].set_ylim(*lim)
        early = ~steady
        if np.any(early) and any(np.any((y[early] < lim[0]) | (y[early] > lim[1])) for y in ys):
            clipped = True
    if clipped:
        t0 = float(t[np.argmax(steady)])
        for a in ax:
            a.axvspan(float(t[0]), t0, color="0.93", zorder=0)
        ax[0].text(0.5 * t0, 0.98, "start-up\n(off scale)", transform=ax[0].get_xaxis_transform(), ha="center",
                   va="top", fontsize=7, color="0.4")
    for a in ax:
        a.grid(alpha=0.3)
        handles, _ = a.get_legend_handles_labels()
        if handles:
            a.legend(loc="upper left", bbox_to_anchor=(1.005, 1.0), fontsize=7.5, frameon=False)
    for a in ax[:-1]:
        a.tick_params(labelbottom=False)
    if title:
        fig.suptitle(title, fontsize=11)
    if notes:
        fig.text(0.01, -0.005, "\n".join(notes), fontsize=7.5, va="top", wrap=True)
    if path is None:
        return fig
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return None
