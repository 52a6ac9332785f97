"""The identify-study (pneuctl identify-study): its pieces do what they
say (a bench is seeded and unknown to the fitter, an experiment runs on it
with the experiment's own loop, the prediction of a log by its own model is
close), and on a one-bench quick run its files are written, its JSON is
strict, and its findings say what its tables hold, wins and losses alike."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest

import pneuctl as pc
from pneuctl import experiments
from pneuctl.cli import main
from pneuctl.studies import identify as idf

P = pc.ActuatorParams()


def test_a_bench_is_seeded_and_differs_from_table_1() -> None:
    a, tau_a = idf.draw_bench(3)
    b, tau_b = idf.draw_bench(3)
    c, _ = idf.draw_bench(4)
    assert a == b and tau_a == tau_b
    assert a != c
    for u in idf.BENCH:
        if u.name != "valve_time_constant":
            assert getattr(a, u.name) != getattr(P, u.name), u.name
    assert 1e-3 <= tau_a <= 3e-3


def test_the_bench_runs_the_experiments_own_loop() -> None:
    # On the ideal plant (every Fidelity option off, which steps bitwise as Plant) with exact sensors, the
    # bench's run of the experiment is the experiment's own run: the same loop, bitwise (kd = 0: the
    # bench's velocity is a filtered difference, not the true v the experiment's loop reads).
    exp = experiments.chirp(P, duration=2.0, kd=0.0)
    exact = pc.Sensors(encoder_resolution=0.0, velocity_cutoff=1e9)
    log = idf.run_bench(exp, P, pc.Fidelity(), None, exact, (20.0, 0.0), substeps=4)
    assert len(log) == len(exp.t)
    for c in ("x", "p_a", "p_b", "area_a", "area_b"):
        np.testing.assert_array_equal(getattr(log, c), getattr(exp.log, c), err_msg=c)
    # on another plant the loop is what keeps the run near the experiment's trajectory: without its gains
    # (the commands replayed open loop) the run strays twice as far
    other = P.replace(discharge_coeff=0.6, mass=12.0)
    exp = experiments.chirp(P, duration=3.0)
    closed, open_ = (idf.run_bench(exp, other, pc.Fidelity(), None, exact, g, substeps=4)
                     for g in (idf.CHIRP_GAINS, (0.0, 0.0)))
    assert 2 * np.max(np.abs(closed.x - exp.log.x)) < np.max(np.abs(open_.x - exp.log.x))


def test_predict_with_the_logs_own_model_is_close_and_a_wrong_model_is_not() -> None:
    log = experiments.prbs(P, duration=2.0).log
    own = idf.nrmse(idf.predict(log, P, None), log)
    wrong = idf.nrmse(idf.predict(log, P.replace(discharge_coeff=0.5, dead_length=0.01), None), log)
    for c in idf.CHANNELS:
        assert own[c] < 0.02, (c, own[c])
        assert wrong[c] > 3 * own[c], (c, own[c], wrong[c])


def test_predict_needs_the_velocity() -> None:
    log = experiments.prbs(P, duration=1.0).log
    bare = pc.Log(t=log.t, area_a=log.area_a, area_b=log.area_b, x=log.x, p_a=log.p_a, p_b=log.p_b)
    with pytest.raises(pc.InputError, match=r"'v'"):
        idf.predict(bare, P, None)


def test_run_study_refuses_a_bad_seed_count() -> None:
    with pytest.raises(pc.InputError, match=r"argument 'seeds'.*\[1, 1000\]"):
        idf.run_study(quick=True, seeds=0)
    assert main(["identify-study", "--seeds", "0", "--quiet"]) == 2


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("identify")
    assert main(["identify-study", "--quick", "--seeds", "1", "--quiet", "--out", str(out)]) == 0
    return out


def _strict(path: Path) -> dict:
    def refuse(token: str) -> None:
        raise AssertionError(f"{path.name} holds the non-standard token {token}")

    return json.loads(path.read_text(), parse_constant=refuse)


def test_the_study_writes_its_files_and_strict_json(quick_run: Path) -> None:
    for name in ("identify.md", "identify.json", "identify_heldout.png", "identify_fig4.png"):
        assert (quick_run / name).stat().st_size > 0, name
    d = _strict(quick_run / "identify.json")
    assert {"config", "bench", "full_plant", "runs", "heldout", "tracking"} <= set(d)
    (run,) = d["runs"]
    assert set(run["fitted"]) == set(idf.FREE_CHAMBERS) | set(idf.FREE_PISTON)
    assert set(run["heldout_nrmse"]) == {"fitted", "defaults"}
    md = (quick_run / "identify.md").read_text()
    assert md.index("## Findings") < md.index("## Held-out") < md.index("## Method")


def test_the_fit_beats_the_defaults_on_the_held_out_pressures(quick_run: Path) -> None:
    # The finding the study exists for, on one bench: the fitted ideal model predicts a log it never saw
    # better than Table 1 does (the pressures; the full plant's chambers are what the fit sees best).
    d = _strict(quick_run / "identify.json")
    (run,) = d["runs"]
    for c in ("p_a", "p_b"):
        assert run["heldout_nrmse"]["fitted"][c] < run["heldout_nrmse"]["defaults"][c], c


def test_the_findings_say_what_the_tables_hold(quick_run: Path) -> None:
    d = _strict(quick_run / "identify.json")
    study = {**d, "runs": d["runs"]}
    text = " ".join(idf.findings(study))
    for k, label, _unit, _f in idf.TRACKING:
        won = d["tracking"][k]["fitted_wins"] > 0.5
        said = text.split("do not help")[1] if "do not help" in text else ""
        assert (label in said) != won, (k, won)
    # a loss in the table becomes a loss in the findings
    lost = copy.deepcopy(study)
    for cell in lost["tracking"].values():
        cell["fitted_wins"], cell["defaults_win"] = 0.0, 1.0
    text = " ".join(idf.findings(lost))
    assert "tracks better" not in text and "do not help" in text
    for _k, label, _unit, _f in idf.TRACKING:
        assert label in text
