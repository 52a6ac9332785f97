"""Plots of the contact study (matplotlib, the ``plot`` extra): the ablation
map, force ripple against disturbance frequency, impacts, the sweep verdict
maps with their seed spread, and the analysis' predicted boundaries over
the simulated verdicts. Legends sit outside the data."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..bench import CONTROLLERS, STRONGEST_BASELINE, ZETAS
from .experiments import cell_summary

__all__ = ["plot_all"]


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _on(fraction: float) -> str:
    """Text colour on a RdYlGn cell of a fraction stable: white on its dark ends, black in between."""
    return "w" if fraction >= 0.85 or fraction <= 0.15 else "k"


def _klabels(ks: list[float]) -> list[str]:
    return [f"{k:.0e}".replace("e+0", "e") for k in ks]


def plot_ablation(study: dict[str, Any], path: Path) -> None:
    """Rows: contenders; columns: walls; colour: fraction of seeds stable;
    text: median oscillation amplitude (N). One panel per ζ_env."""
    plt = _plt()
    rows, ks = study["ablation_rows"], study["k_env"]
    contenders = list(dict.fromkeys(r["contender"] for r in rows))
    fig, axes = plt.subplots(1, len(ZETAS), figsize=(7.5 * len(ZETAS), 0.36 * len(contenders) + 2.2),
                             constrained_layout=True, squeeze=False)
    for ax, z in zip(axes[0], ZETAS, strict=True):
        grid = np.full((len(contenders), len(ks)), np.nan)
        for i, c in enumerate(contenders):
            for j, k in enumerate(ks):
                s = cell_summary(rows, c, k, z)
                if s is not None:
                    grid[i, j] = s["fraction_stable"]
                    ax.text(j, i, f"{s['osc_amplitude_median']:.1f}", ha="center", va="center", fontsize=6.5,
                            color=_on(s["fraction_stable"]))
        im = ax.imshow(grid, cmap="RdYlGn", vmin=0, vmax=1, aspect="auto")
        ax.set_xticks(range(len(ks)), _klabels(ks), fontsize=8)
        ax.set_yticks(range(len(contenders)), [c.label for c in contenders] if z == ZETAS[0] else [""] * len(
            contenders), fontsize=7)
        ax.set_xlabel("wall stiffness K_env [N/m]")
        ax.set_title(f"ζ_env = {z:g}: fraction of seeds stable (colour), median amplitude [N] (text)", fontsize=9)
    fig.colorbar(im, ax=axes[0].tolist(), shrink=0.6, label="fraction stable")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_disturbance(study: dict[str, Any], path: Path) -> None:
    """Actuator and contact force ripple against the wall's frequency, one
    line per stiffness setting; a row per wall."""
    plt = _plt()
    dist = study["disturbance"]
    walls = sorted({r["k_env"] for r in dist})
    fig, axes = plt.subplots(len(walls), 2, figsize=(12, 3.3 * len(walls)), constrained_layout=True, squeeze=False)
    styles = ["o-", "s-", "^-", "v-", "D-", "x--"]
    for i, k_env in enumerate(walls):
        sub = [r for r in dist if r["k_env"] == k_env]
        for st, sty in zip(dict.fromkeys(r["stiffness"] for r in sub), styles, strict=False):
            mine = sorted((r for r in sub if r["stiffness"] == st), key=lambda r: r["freq_hz"])
            f = [r["freq_hz"] for r in mine]
            lab = st if isinstance(st, str) else f"track {st / 1e3:g} kN/m"
            axes[i][0].loglog(f, [max(r["actuator_force_ripple"], 1e-4) for r in mine], sty, ms=4, label=lab)
            axes[i][1].loglog(f, [max(r["contact_force_ripple"], 1e-4) for r in mine], sty, ms=4, label=lab)
        axes[i][0].set_ylabel(f"K_env {k_env:.0e} N/m,\na = {sub[0]['amplitude_m'] * 1e6:g} µm\nripple p-p [N]")
        for a in axes[i]:
            a.grid(alpha=0.3, which="both")
    axes[0][0].set_title("actuator force (Eq. (1), pressures)", fontsize=10)
    axes[0][1].set_title("contact force (what the wall feels; the settings overlap)", fontsize=10)
    for a in axes[-1]:
        a.set_xlabel("wall motion frequency [Hz]")
    axes[0][1].legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, title="stiffness")
    fig.suptitle("Moving wall x_w0 + a sin(2πft) under a held 50 N contact: ripple at f", fontsize=11)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_impacts(study: dict[str, Any], path: Path) -> None:
    """First-impact peak (fine steps, samples, prediction) and bounces per wall."""
    plt = _plt()
    imp = study["impacts"]
    ks = sorted({r["k_env"] for r in imp})
    fig, ax = plt.subplots(1, 2, figsize=(12, 4), constrained_layout=True)
    for st in dict.fromkeys(r["stiffness"] for r in imp):
        mine = sorted((r for r in imp if r["stiffness"] == st), key=lambda r: r["k_env"])
        lab = st if isinstance(st, str) else f"track {st / 1e3:g} kN/m"
        ax[0].loglog([r["k_env"] for r in mine], [r["impact_peak_fine"] for r in mine], "o-", ms=3, lw=0.8, label=lab)
        ax[1].semilogx([r["k_env"] for r in mine], [r["bounces_median"] for r in mine], "o-", ms=3, lw=0.8, label=lab)
    first = [next(r for r in imp if r["k_env"] == k) for k in ks]
    ax[0].loglog(ks, [r["predicted_impact_peak"] for r in first], "k--", lw=1.2, label="momentum prediction")
    ax[0].loglog(ks, [r["impact_peak_sampled"] for r in first], "k:", lw=1.0, label="sampled (1 kHz), 3-way min")
    ax[0].set_ylabel("first impact peak [N]")
    ax[1].set_ylabel("contact losses after first contact (median)")
    for a in ax:
        a.set_xlabel("wall stiffness K_env [N/m]")
        a.grid(alpha=0.3, which="both")
    ax[1].legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8)
    ax[0].legend(loc="upper left", fontsize=7)
    fig.suptitle("Impact at the approach speed and re-impacts, per stiffness setting (ζ_env 0.1)", fontsize=11)
    fig.savefig(path, dpi=110)
    plt.close(fig)


#: The sweep variables' axis labels, with their units.
SWEEP_LABELS = {"rate_hz": "controller rate [Hz]\n(1 kHz gains)", "rate_hz_retuned": "controller rate [Hz]\n(retuned)",
                "valve_time_constant_ms": "valve time constant [ms]", "f_c_n": "F_c [N]",
                "approach_speed_m_s": "approach speed [m/s]"}


def sweep_panels(study: dict[str, Any]) -> list[tuple[str, float]]:
    """The (variable, ζ_env) rows of the sweep figure, in the study's order."""
    return [(var, z) for var, rows in study["sweeps"].items()
            for z in sorted({r.get("zeta_env", 0.1) for r in rows}, reverse=True)]


def plot_sweeps(study: dict[str, Any], path: Path | None) -> Any:
    """Verdict maps (variable x K_env), a row per variable and ζ_env:
    colour the fraction of seeds stable, text the stable seeds and the
    amplitude range; with the analysis' predicted stable/unstable cells
    marked (o predicted stable, x predicted unstable). Hatched grey: a wall
    that does not fit the stroke at that setting (not run). Written to
    ``path``, or returned as a matplotlib Figure when it is None."""
    from matplotlib.patches import Patch

    from .analysis.validation import sweep_key

    plt = _plt()
    sw = study["sweeps"]
    names = [CONTROLLERS["proposed"].name, STRONGEST_BASELINE.name]
    pred = study.get("analysis", {}).get("sweep_predictions", {})
    panels = sweep_panels(study)
    fig, axes = plt.subplots(len(panels), len(names), figsize=(7.2 * len(names), 2.3 * len(panels) + 1.6),
                             constrained_layout=True, squeeze=False)
    ks = study["k_env"]
    for i, (var, z) in enumerate(panels):
        rows = [r for r in sw[var] if r.get("zeta_env", 0.1) == z]
        vals = sorted({r[var] for r in rows})
        for j, name in enumerate(names):
            ax = axes[i][j]
            grid = np.full((len(vals), len(ks)), np.nan)
            for r in rows:
                if r["controller"] != name:
                    continue
                a, b = vals.index(r[var]), ks.index(r["k_env"])
                grid[a, b] = r["fraction_stable"]
                lo, hi = r["osc_amplitude_min"], r["osc_amplitude_max"]
                spread = f"{lo:.1f}-{hi:.1f} N" if np.isfinite(lo) and np.isfinite(hi) else "no contact"
                ax.text(b, a + 0.12, f"{r.get('stable_seeds', '?')}/{r['seeds']}\n{spread}", ha="center",
                        va="center", fontsize=6, color=_on(r["fraction_stable"]))
                mark = pred.get(var, {}).get(name, {}).get(sweep_key(r[var], r["k_env"], z))
                if mark is not None:
                    ax.plot(b, a - 0.3, "o" if mark else "x", ms=5, mfc="none", mec="k", mew=1.2)
            ax.set_facecolor("0.85")
            ax.imshow(grid, cmap="RdYlGn", vmin=0, vmax=1, aspect="auto")
            for a, b in zip(*np.nonzero(np.isnan(grid)), strict=True):
                ax.add_patch(plt.Rectangle((b - 0.5, a - 0.5), 1, 1, fill=False, hatch="///", ec="0.55", lw=0))
            ax.set_xticks(range(len(ks)), _klabels(ks), fontsize=7)
            ax.set_yticks(range(len(vals)), [f"{v:g}" for v in vals], fontsize=7)
            ax.set_ylabel(f"{SWEEP_LABELS.get(var, var)}\nζ_env = {z:g}", fontsize=8)
            if i == 0:
                ax.set_title(("proposed" if j == 0 else "strongest baseline") + ": colour fraction of seeds stable; "
                             "text stable/seeds, amplitude range", fontsize=8)
            if i == len(panels) - 1:
                ax.set_xlabel("K_env [N/m]")
    handles = [Patch(fc="0.85", ec="0.55", hatch="///", label="not run: the wall does not fit the stroke"),
               plt.Line2D([], [], ls="", marker="o", mfc="none", mec="k", label="analysis predicts stable"),
               plt.Line2D([], [], ls="", marker="x", mec="k", label="analysis predicts unstable")]
    fig.legend(handles=handles, loc="outside lower center", ncol=3, fontsize=8)
    if path is None:
        return fig
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return None


def plot_analysis(study: dict[str, Any], path: Path) -> None:
    """The impedance law's predicted k_f boundary against K_env over the
    simulated k_f sweep, and the predicted damping-kept boundary."""
    plt = _plt()
    a = study.get("analysis")
    if not a:
        return
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.2), constrained_layout=True)
    kf = study["k_f_sweep"]
    for r in kf:
        col = "tab:green" if r["verdict"] == "stable" else ("tab:orange" if r["verdict"] != "unstable" else
                                                              "tab:red")
        ax[0].scatter(r["k_env"], max(r["k_f"], 0.01), c=col, s=30, marker="s")
    b = a.get("k_f_boundary", {})
    if b:
        ax[0].loglog(b["k_env"], np.maximum(b["k_f_max"], 0.01), "k-", lw=1.5, label="predicted stability limit")
    ax[0].set_xscale("log")
    ax[0].set_yscale("log")
    ax[0].set_xlabel("K_env [N/m]")
    ax[0].set_ylabel("force-feedback gain k_f (0 drawn at 0.01)")
    ax[0].set_title("impedance law: simulated (green stable, orange osc., red unstable) vs predicted", fontsize=9)
    ax[0].legend(loc="lower left", fontsize=8)
    lag = a.get("velocity_lag", {})
    if lag:
        ax[1].semilogx(lag["k_env"], lag["damping_released"], "-", label="exogenous law, damping released")
        ax[1].semilogx(lag["k_env"], lag["damping_kept"], "--", label="exogenous law, damping kept")
        ax[1].axhline(0.0, color="0.4", lw=0.8)
        ax[1].set_xlabel("K_env [N/m]")
        ax[1].set_ylabel("damping ratio of the slowest-decaying mode")
        ax[1].set_title("dominant mode of the linearised loop (negative: unstable)", fontsize=9)
        ax[1].legend(loc="lower left", fontsize=8)
        ax[1].grid(alpha=0.3, which="both")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_traces(study: dict[str, Any], path: Path) -> None:
    """Wall force after first contact for the first seed of four contenders on three walls."""
    plt = _plt()
    rows, ks = study["ablation_rows"], study["k_env"]
    show = [ks[0], ks[len(ks) // 2], ks[-1]]
    names = ["proposed", "proposed_damping_kept", "impedance_force_feedback"]
    fig, axes = plt.subplots(1, len(show), figsize=(5.2 * len(show), 3.6), constrained_layout=True, squeeze=False)
    for ax, k in zip(axes[0], show, strict=True):
        for n in names:
            c = CONTROLLERS[n]
            r = next((r for r in rows if r["contender"] == c and r["k_env"] == k and r["cs"].zeta_env == 0.1), None)
            if r is None:
                continue
            tr = r["runs"][0]["trace"]
            t0 = r["runs"][0]["t_contact"]
            t0 = 0.0 if not np.isfinite(t0) else t0
            sel = (tr["t"] >= t0 - 0.05) & (tr["t"] <= t0 + 0.6)
            ax.plot(tr["t"][sel] - t0, tr["f_env"][sel], lw=0.9, label=n.replace("_", " "))
        ax.axhline(50.0, color="k", ls="--", lw=0.8)
        ax.set_title(f"K_env = {k:.0e} N/m (ζ_env 0.1)", fontsize=9)
        ax.set_xlabel("time after first contact [s]")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("wall force [N]")
    axes[0][-1].legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_all(study: dict[str, Any], out: Path) -> list[Path]:
    """Every plot of the study into ``out``; the paths written."""
    paths = {"contact_ablation.png": plot_ablation, "contact_disturbance.png": plot_disturbance,
             "contact_impacts.png": plot_impacts, "contact_sweeps.png": plot_sweeps,
             "contact_analysis.png": plot_analysis, "contact_traces.png": plot_traces}
    written = []
    for name, f in paths.items():
        f(study, out / name)
        if (out / name).exists():
            written.append(out / name)
    return written

