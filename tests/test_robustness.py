"""The robustness study (pneuctl robustness): on a small N its files are
written, its JSON is strict with the documented keys, every number of its
findings is what its runs give, and it gives the same runs on every
executor (threads, processes, a real Dask cluster)."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

import pneuctl as pc
from pneuctl.cli import main
from pneuctl.studies import robustness as rb

RUNS = 40


def _strict(path: Path) -> dict:
    def refuse(token: str) -> None:
        raise AssertionError(f"{path.name} holds the non-standard token {token}")

    return json.loads(path.read_text(), parse_constant=refuse)


@pytest.fixture(scope="module")
def threads_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("robustness")
    assert main(["robustness", "--runs", str(RUNS), "--quiet", "--out", str(out), "--seed", "3"]) == 0
    return out


def test_the_study_writes_its_files_and_strict_json(threads_run: Path) -> None:
    for name in ("robustness.md", "robustness.json", "robustness_runs.npz", "robustness_fig4.png",
                 "robustness_contact.png", "robustness_sensitivity.png"):
        assert (threads_run / name).stat().st_size > 0, name
    d = _strict(threads_run / "robustness.json")
    assert {"runs", "parameters", "metrics", "sensitivity"} <= set(d)
    assert d["runs"] == RUNS and d["executor"] == "threads"
    assert set(d["parameters"]) == {u.name for u in rb.UNCERTAIN}
    assert d["parameters"]["polytropic_n"] == {"distribution": "uniform", "lo": 1.0, "hi": 1.4, "unit": "1",
                                               "doc": rb.UNCERTAIN[2].doc}
    for key in ("fig4.rms_x_mm", "fig4.rms_f_n", "fig4.rms_k_pct", "contact.steady_force_error_n",
                "contact.osc_amplitude_n"):
        q = d["metrics"][key]
        assert q["q00"] <= q["q05"] <= q["q50"] <= q["q95"] <= q["q100"], key
    for metric, s in d["sensitivity"].items():
        ranked = [r["first_order"] for r in s["ranking"] if r["first_order"] is not None]
        assert ranked == sorted(ranked, reverse=True), metric
        assert {r["parameter"] for r in s["ranking"]} == {u.name for u in rb.UNCERTAIN}
    md = (threads_run / "robustness.md").read_text()
    assert md.index("## Findings") < md.index("## Method")


def test_findings_are_computed_from_the_runs(threads_run: Path) -> None:
    d = _strict(threads_run / "robustness.json")
    runs = np.load(threads_run / "robustness_runs.npz")
    draws = {u.name: runs[f"draw.{u.name}"] for u in rb.UNCERTAIN}
    # the draws are the documented distributions, and the tasks saw them
    for u in rb.UNCERTAIN:
        assert np.all((draws[u.name] >= u.lo) & (draws[u.name] <= u.hi)), u.name
    np.testing.assert_array_equal(draws["mass"], rb.sample(RUNS, 3)["mass"])
    # pass fractions, from the per-run metrics and the tolerances
    meets_x = runs["fig4.rms_x_mm"] < 0.5
    meets_f = runs["fig4.rms_f_n"] < 2.0
    meets_k = runs["fig4.rms_k_pct"] < 10.0
    fig4 = meets_x & meets_f & meets_k
    contact = (runs["verdict"] == "stable") & (runs["contact.steady_force_error_pct"] < 5.0)
    assert d["passes"]["fig4"] == pytest.approx(np.mean(fig4), abs=0)
    assert d["passes"]["contact"] == pytest.approx(np.mean(contact), abs=0)
    np.testing.assert_array_equal(runs["fig4.meets_all"], fig4.astype(float))
    findings = "\n".join(d["findings"])
    assert f"{100 * np.mean(fig4):.1f} % meet all three tolerances" in findings
    assert f"{100 * np.mean(meets_k):.1f} % under 10 % RMS" in findings
    assert f"{100 * np.mean(contact):.1f} % of the benches are stable and hold F_c within 5 %" in findings
    assert f"median {np.median(runs['fig4.rms_x_mm']):.3f} mm" in findings
    # quantiles and sensitivity, recomputed
    assert d["metrics"]["fig4.rms_f_n"]["q99"] == pytest.approx(np.quantile(runs["fig4.rms_f_n"], 0.99), rel=1e-12)
    for metric in ("fig4.rms_k_pct", "contact.osc_amplitude_n"):
        got = {r["parameter"]: r for r in d["sensitivity"][metric]["ranking"]}
        for p, x in draws.items():
            assert got[p]["spearman"] == pytest.approx(rb.spearman(x, runs[metric]), abs=1e-12), (metric, p)
    # the top driver named in the findings is the first of its ranking
    top = d["sensitivity"]["fig4.rms_k_pct"]["ranking"][0]["parameter"]
    assert re.search(rf"stiffness: {top} \(first-order share", findings)


def test_the_stiffness_error_is_the_polytropic_n(threads_run: Path) -> None:
    """A physical check the study must pass on any N: the controller's
    isothermal model cannot see n, so K is off by about the factor n."""
    runs = np.load(threads_run / "robustness_runs.npz")
    n = runs["draw.polytropic_n"]
    assert rb.spearman(n, runs["fig4.rms_k_pct"]) > 0.8
    slope = np.polyfit(n - 1.0, runs["fig4.rms_k_pct"], 1)[0]
    assert 70.0 < slope < 130.0  # about 100 % of (n - 1)


@pytest.mark.parametrize("executor", ["processes", "dask"])
def test_every_executor_gives_the_same_runs(executor: str, threads_run: Path, tmp_path: Path, request) -> None:
    if executor == "dask":
        client = request.getfixturevalue("dask_client")
        executor = "dask://" + client.scheduler.address.removeprefix("tcp://")
    assert main(["robustness", "--runs", str(RUNS), "--quiet", "--no-plots", "--out", str(tmp_path),
                 "--seed", "3", "--executor", executor]) == 0
    a, b = np.load(threads_run / "robustness_runs.npz"), np.load(tmp_path / "robustness_runs.npz")
    assert set(a.files) == set(b.files)
    for k in a.files:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    assert _strict(tmp_path / "robustness.json")["executor"] == executor


def test_bad_executor_is_refused(capsys, tmp_path: Path) -> None:
    assert main(["robustness", "--runs", "20", "--quiet", "--out", str(tmp_path), "--executor", "cloud"]) == 2
    assert "executor = 'cloud' is invalid" in capsys.readouterr().err
    with pytest.raises(pc.InputError, match="runs = 5"):
        rb.run_study(runs=5)


def test_rank_statistics() -> None:
    scipy_stats = pytest.importorskip("scipy.stats")
    rng = np.random.default_rng(1)
    x = rng.uniform(-1, 1, 2000)
    y = np.round(x + 0.3 * rng.standard_normal(2000), 1)  # ties
    assert rb.spearman(x, y) == pytest.approx(scipy_stats.spearmanr(x, y).statistic, abs=1e-12)
    assert rb.spearman(x, np.exp(x)) == pytest.approx(1.0)
    assert math.isnan(rb.spearman(x, np.ones_like(x)))
    # a V-shaped effect: no monotone part, but a large first-order share
    v = np.abs(x) + 0.05 * rng.standard_normal(2000)
    assert abs(rb.spearman(x, v)) < 0.1 and rb.first_order(x, v) > 0.8
    # no effect: a first-order share near 0 (bias corrected)
    assert rb.first_order(x, rng.standard_normal(2000)) < 0.02
    assert rb.first_order(x, x) > 0.95


def test_the_report_says_which_plant_it_runs(threads_run: Path) -> None:
    md = (threads_run / "robustness.md").read_text()
    assert rb.PLANT_NOTE in md and md.index(rb.PLANT_NOTE) < md.index("## Findings")
    assert "paper's plant model" in rb.PLANT_NOTE and "fidelity.md" in rb.PLANT_NOTE


def test_sensitivity_map_text_is_white_on_dark_cells() -> None:
    assert [rb.text_color(r) for r in (-0.9, -0.6, -0.2, 0.0, 0.4, 0.7, 1.0)] == ["w", "w", "k", "k", "k", "w", "w"]
