"""``pneuctl reproduce``: the paper's experiments (:mod:`pneuctl.studies.scenarios`),
their plots, summary.md, summary.json and index.html, and with them the
contact and the fidelity studies."""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .. import _json
from ..errors import InputError
from .harness import Progress
from .scenarios import SCENARIOS, SKIP, Scenario, plot_scenario, run_scenario, scenario_metrics

__all__ = ["reproduce", "write_index", "write_summary"]


def _fmt(v: float, scale: float = 1.0, digits: int = 3) -> str:
    return "-" if not np.isfinite(v) else f"{v * scale:.{digits}f}"


def write_summary(rows: list[tuple[Scenario, dict[str, Any]]], out: Path, extra_md: str = "") -> None:
    """summary.json (every metric, SI units) and summary.md (a table)."""
    data = {sc.name: {"title": sc.title, "mode": sc.mode, "plant": sc.plant, "model": sc.model, "metrics": m}
            for sc, m in rows}
    _json.write(out / "summary.json", data)
    lines = [
        "# pneuctl: the paper's experiments in simulation",
        "",
        f"Table 1 actuator, controller at 1 kHz with 10 RK4 substeps, metrics after the first {SKIP:g} s.",
        "Stiffness errors are of the plant's true stiffness (18) against the demand; `K model` is the",
        "stiffness the controller's own model sees (they differ when the plant's polytropic n does).",
        "",
        "| scenario | RMS x [mm] | max x [mm] | RMS F [N] | max F [N] | RMS K [N/m] | RMS K [%] "
        "| RMS K model [%] | saturated [s] | infeasible [s] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for sc, m in rows:
        lines.append(
            f"| {sc.name} | {_fmt(m['rms_x'], 1e3)} | {_fmt(m['max_x'], 1e3)} | {_fmt(m['rms_f'])} | "
            f"{_fmt(m['max_f'])} | {_fmt(m['rms_k'], 1, 1)} | {_fmt(m['rms_k_rel'], 100, 2)} | "
            f"{_fmt(m.get('rms_k_model_rel', float('nan')), 100, 2)} | {m['time_saturated']:.3f} | "
            f"{m['time_infeasible']:.3f} |")
    lines += ["", "Scenarios:", ""] + [f"- **{sc.name}**: {sc.title}" for sc, _ in rows]
    edge_rows = [(sc, m) for sc, m in rows if "k_vs_band_edge_median" in m]
    if edge_rows:
        lines += ["", "Min / max stiffness modes, K against the band edge it aims at (K/K_edge - 1):", ""]
        lines += [f"- {sc.name}: median {m['k_vs_band_edge_median'] * 100:+.2f} %, "
                  f"max |.| {m['k_vs_band_edge_max_abs'] * 100:.2f} %" for sc, m in edge_rows]
    (out / "summary.md").write_text("\n".join(lines) + "\n" + extra_md)


#: Results the studies write into the output folder, as index.html shows or lists them.
_STUDY_FILES = ("contact.md", "fidelity.md", "robustness.md")


def write_index(out: Path, rows: list[tuple[Scenario, dict[str, Any]]], plots: bool = True,
                since: float | None = None) -> Path:
    """``index.html``: one page with the summary table, every figure of the
    run and the contact study's findings, so a reader can look instead of
    opening files.

    It shows this run's results only: with ``since`` (a ``time.time()``,
    when the run began), a file older than that is an earlier run's and is
    not embedded but listed apart, under "Older results in this folder",
    with its date (a partial run, ``--only fig4``, over a full one leaves
    the full run's plots and studies there). Without ``since`` every file
    counts as this run's."""
    import html

    def fresh(path: Path) -> bool:
        return path.exists() and (since is None or path.stat().st_mtime >= since)

    def table(headers: Sequence[str], body: Sequence[Sequence[str]]) -> str:
        head = "".join(f"<th>{html.escape(h)}</th>" for h in headers)
        cells = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>" for r in body)
        return f"<table><thead><tr>{head}</tr></thead><tbody>{cells}</tbody></table>"

    def figure(png: str, caption: str) -> str:
        return (f"<figure><img src='{html.escape(png)}' alt='{html.escape(caption)}'><figcaption>"
                f"{html.escape(caption)}</figcaption></figure>")

    cols = [("rms_x", 1e3, 3), ("max_x", 1e3, 3), ("rms_f", 1.0, 3), ("max_f", 1.0, 3), ("rms_k_rel", 100.0, 2),
            ("rms_k_model_rel", 100.0, 2)]
    summary = table(["scenario", "RMS x [mm]", "max x [mm]", "RMS F [N]", "max F [N]", "RMS K [%]",
                     "RMS K model [%]", "title"],
                    [[sc.name, *(_fmt(m.get(k, float("nan")), f, d) for k, f, d in cols), sc.title] for sc, m in rows])
    parts = ["<!doctype html><html><head><meta charset='utf-8'><title>pneuctl: results</title><style>"
             "body{font-family:sans-serif;max-width:1250px;margin:auto;padding:1em}table{border-collapse:collapse;"
             "font-size:13px}td,th{border:1px solid #ccc;padding:3px 6px;text-align:right}td:last-child{text-align:"
             "left}img{max-width:100%;border:1px solid #eee}figure{margin:1.5em 0}</style></head><body>",
             "<h1>pneuctl: the paper's experiments in simulation</h1>",
             f"<p>Metrics after the first {SKIP:g} s; the full tables are in <a href='summary.md'>summary.md</a> and "
             "<a href='summary.json'>summary.json</a>.</p>", summary]
    shown: set[str] = {"index.html", "summary.md", "summary.json"}
    if plots:
        for sc, _ in rows:
            if fresh(out / f"{sc.name}.png"):
                parts.append(figure(f"{sc.name}.png", sc.title))
                shown.add(f"{sc.name}.png")
    contact = out / "contact.md"
    if fresh(contact):
        text = contact.read_text()
        findings = text.split("## Findings", 1)[-1].split("\n## ", 1)[0].strip().splitlines()
        items = "".join(f"<li>{html.escape(f.split('. ', 1)[-1]).replace('**', '')}</li>" for f in findings if f)
        parts += ["<h2>Contact stability (details: <a href='contact.md'>contact.md</a>)</h2>", f"<ol>{items}</ol>"]
        shown |= {"contact.md", "contact.json"}
        for png in sorted(out.glob("contact_*.png")):
            if fresh(png):
                parts.append(figure(png.name, png.stem))
                shown.add(png.name)
    if fresh(out / "fidelity.md"):
        parts.append("<h2>The paper's tasks on the full plant (details: <a href='fidelity.md'>fidelity.md</a>)</h2>")
        shown |= {"fidelity.md", "fidelity.json"}
        if fresh(out / "fidelity.png"):
            parts.append(figure("fidelity.png", "The paper's tasks on the full plant"))
            shown.add("fidelity.png")
    if fresh(out / "robustness.md"):
        parts.append("<p>See also <a href='robustness.md'>robustness.md</a>.</p>")
        shown.add("robustness.md")
    older = sorted(f for f in out.iterdir()
                   if f.is_file() and f.name not in shown and not fresh(f)
                   and (f.suffix == ".png" or f.name in _STUDY_FILES or f.suffix == ".json"))
    if older:
        def date(f: Path) -> str:
            return time.strftime("%Y-%m-%d %H:%M", time.localtime(f.stat().st_mtime))

        parts += ["<h2>Older results in this folder (not from this run)</h2>",
                  "<p>Written by an earlier run, before this one began; not shown above.</p>",
                  "<ul>" + "".join(f"<li><a href='{html.escape(f.name)}'>{html.escape(f.name)}</a>, "
                                   f"{date(f)}</li>" for f in older) + "</ul>"]
    parts.append("</body></html>")
    path = out / "index.html"
    path.write_text("\n".join(parts) + "\n")
    return path


def reproduce(out: str | Path = "pneuctl-results", only: Sequence[str] | None = None, quiet: bool = False,
              plots: bool = True, contact: str = "full", fidelity: str = "full") -> int:
    """Run the scenarios (all, or ``only``), write ``<name>.png``,
    ``summary.md`` and ``summary.json`` into ``out``; with ``contact``
    "quick" or "full" (and no ``only``) also the contact-stability study
    (``contact.md`` ...), on its reduced or its full grid; "none" skips it.
    With ``fidelity`` "quick" or "full" (and no ``only``, or "fidelity" in
    it) also the fidelity study (``fidelity.md`` ...: the paper's tasks on
    the full plant, :mod:`pneuctl.studies.fidelity`). Returns 0."""
    run_fidelity = fidelity != "none" and (not only or "fidelity" in only)
    names = [n for n in only if n != "fidelity"] if only else list(SCENARIOS)
    unknown = [n for n in names if n not in SCENARIOS]
    if unknown:
        raise InputError(f"argument only: unknown scenario(s) {unknown}; known: "
                               f"{', '.join([*SCENARIOS, 'fidelity'])}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    # Files older than this are an earlier run's: index.html does not show them as this run's. (Whole
    # seconds down: a file system with coarse times never dates this run's files before it.)
    started = math.floor(time.time())
    say = Progress(quiet).say
    rows = []
    for i, name in enumerate(names, 1):
        sc = SCENARIOS[name]
        t0 = time.perf_counter()
        r = run_scenario(sc)
        t_sim = time.perf_counter() - t0
        m = scenario_metrics(sc, r)
        if plots:
            plot_scenario(sc, r, out / f"{name}.png")
        rows.append((sc, m))
        say(f"[{i}/{len(names)}] {name:<12} {sc.duration:g} s simulated in {t_sim * 1e3:.0f} ms; "
            f"RMS x {_fmt(m['rms_x'], 1e3)} mm, RMS F {_fmt(m['rms_f'])} N, "
            f"RMS K {_fmt(m['rms_k_rel'], 100, 2)} %")
    extra = ""
    if contact != "none" and not only:
        from .contact import findings, write_study

        say(f"contact stability study ({contact}; see contact.md):")
        study = write_study(out, quick=contact == "quick", quiet=quiet, plots=plots)
        extra = ("\n## Contact stability on a stiff wall (details: contact.md)\n\n"
                 + "\n".join(f"- {f}" for f in findings(study)) + "\n")
    if run_fidelity:
        from .fidelity import findings as fidelity_findings
        from .fidelity import write_study as write_fidelity

        say(f"fidelity study ({fidelity}; see fidelity.md):")
        fid = write_fidelity(out, quick=fidelity == "quick", plots=plots, progress=say)
        extra += ("\n## The paper's tasks on the full plant (details: fidelity.md)\n\n"
                  + "\n".join(f"- {f}" for f in fidelity_findings(fid)) + "\n")
    write_summary(rows, out, extra)
    write_index(out, [(sc, m) for sc, m in rows], plots=plots, since=started)
    say(f"wrote {out / 'summary.md'}, {out / 'summary.json'}, {out / 'index.html'}"
        + (f" and one PNG per scenario in {out}" if plots else ""))
    if not quiet:
        print((out / "summary.md").read_text())
    return 0
