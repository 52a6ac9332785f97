"""The paper's scenarios as the reproduce job runs them: a start consistent
with the references, true steps, figures that show the error, an index."""

from __future__ import annotations

import re

import numpy as np
import pytest

import pneuctl as pc
from pneuctl.physics import stiffness
from pneuctl.studies import reproduce as R
from pneuctl.studies import scenarios as S


@pytest.mark.parametrize("name", ["fig4", "fig5", "fig6", "fig7", "fig8", "robust"])
def test_initial_state_matches_the_references(name: str) -> None:
    sc = S.SCENARIOS[name]
    plant, model = sc.params()
    x0, v0, p_a, p_b = S.initial_state(sc)
    x_d, v_d, a_d, _ = sc.x_ref(0.0)
    assert (x0, v0) == (x_d, v_d)
    # The force is the one the PD loop demands at t = 0, on the model.
    f = p_a * model.area_a - p_b * model.area_b - model.p_atm * model.area_rod
    assert f == pytest.approx(model.mass * a_d + model.damping * v_d, abs=1e-6)
    k = float(stiffness(np.array([[x0, v0, p_a, p_b]]), model)[0])
    lo, hi = pc.stiffness_band(x0, f, model)
    want = {"min_stiffness": lo, "max_stiffness": hi}.get(sc.mode)
    if want is None:
        want = sc.k_ref(0.0)[0] if sc.k_ref is not None else k
    assert k == pytest.approx(want, rel=1e-9)
    # Inside the pressure box (the min mode puts one chamber on p_atm, to rounding).
    assert plant.p_atm * (1 - 1e-12) <= min(p_a, p_b) and max(p_a, p_b) <= plant.p_supply * (1 + 1e-12)


def test_fig4_starts_without_a_transient() -> None:
    sc = S.SCENARIOS["fig4"]
    r = S.run_scenario(sc)
    early = r.t < 0.2
    # From a consistent start the tracking error is small from the first
    # sample: no start-up spike for the plot axes to hide.
    assert np.max(np.abs(r.x - r.x_d)[early]) < 2e-4
    assert np.max(np.abs(r.f - r.f_d)[early]) < 5.0


def test_fig6_steps_are_true_steps_and_the_pd_loop_answers_critically_damped() -> None:
    sc = S.SCENARIOS["fig6"]
    r = S.run_scenario(sc)
    i = np.searchsorted(r.t, 1.0005)
    assert r.x_d[i - 1] == 0.0 and r.x_d[i] == 0.02  # a jump between two samples
    # e(t) = e0 (1 + λt) exp(-λt), λ = 20 1/s: within 2 % of 20 mm after 0.3 s,
    # never overshooting by more than a fraction of it.
    after = (r.t > 1.0005 + 0.3) & (r.t < 2.0)
    assert np.max(np.abs(r.x - r.x_d)[after]) < 0.02 * 0.02 * 1.5
    assert np.max(r.x[(r.t > 1.0) & (r.t < 2.0)]) < 0.02 * 1.05
    assert sc.note and "critically damped" in sc.note


def test_scenario_figures_and_the_index(tmp_path) -> None:
    pytest.importorskip("matplotlib")
    R.reproduce(out=tmp_path, only=["fig4", "fig8"], quiet=True)
    for name in ("fig4", "fig8"):
        assert (tmp_path / f"{name}.png").stat().st_size > 20_000
    index = (tmp_path / "index.html").read_text()
    assert "<img src='fig4.png'" in index and "<img src='fig8.png'" in index
    assert "<table>" in index and "fig8" in index
    # Fig. 8's stiffness leaves the band where p_b exceeds supply: the figure
    # says so instead of leaving the reader to guess.
    sc = S.SCENARIOS["fig8"]
    r = S.run_scenario(sc)
    import matplotlib

    matplotlib.use("Agg")
    captured: dict[str, object] = {}
    real = S.plot_result

    def spy(*args, **kw):
        captured.update(kw)
        return real(*args, **kw)

    S.plot_result = spy
    try:
        S.plot_scenario(sc, r, tmp_path / "again.png")
    finally:
        S.plot_result = real
    assert captured["band_edge"] == "max"
    notes = captured["notes"]
    if np.any(r.k > r.k_max * 1.001):
        assert any("p_b above supply" in n for n in notes)


@pytest.mark.parametrize("name", ["fig4", "fig5", "fig6", "fig7", "fig8", "robust", "fig4_bench"])
def test_every_scenario_figure_has_error_panels_and_steady_axes(name: str) -> None:
    pytest.importorskip("matplotlib")
    import matplotlib.pyplot as plt

    sc = S.SCENARIOS[name]
    r = S.run_scenario(sc)
    fig = S.plot_scenario(sc, r)
    try:
        ax = fig.axes
        assert [a.get_ylabel().split(" [")[0] for a in ax] == ["position", "error", "force", "error", "stiffness",
                                                               "error"]
        # Error panels hold the errors (the first line of each).
        np.testing.assert_allclose(ax[3].lines[0].get_ydata(), r.f - r.f_d)
        # Each quantity's axis is set by the run after its start-up (0.3 s):
        # it holds those samples and is no more than ~1.3x their span, so a
        # start-up excursion cannot squash the steady signal.
        steady = r.t >= 0.3
        for a, y in ((ax[0], np.concatenate([r.x, r.x_d]) * 1e3), (ax[2], np.concatenate([r.f, r.f_d]))):
            ys = np.concatenate([y[: len(r.t)][steady], y[len(r.t):][steady]])
            ys = ys[np.isfinite(ys)]
            lo, hi = a.get_ylim()
            assert lo <= ys.min() and hi >= ys.max()
            assert hi - lo <= 1.3 * (ys.max() - ys.min()) + 1e-9
    finally:
        plt.close(fig)


def test_fig6_caption_quotes_the_measured_step_responses() -> None:
    """The force reaches a jump of F_d at the sliding loop's reaching rate
    k1 (17 ms for 83 N at 5 kN/s), not "within 2 ms"; the caption says what
    the run measures."""
    sc = S.SCENARIOS["fig6"]
    r = S.run_scenario(sc)
    st = S.step_response_times(sc, r)
    k1 = S.SlidingModeController(sc.params()[1]).k[0]
    assert len(st["force_follow"]) == 3 and len(st["stiffness_settle"]) == 2
    for jump, follow in zip(st["force_jump"], st["force_follow"], strict=True):
        assert follow == pytest.approx(abs(jump) / k1, rel=0.15)
    assert all(0.005 < s < 0.03 for s in st["stiffness_settle"])
    note = S.step_note(sc, r)
    assert f"{st['force_follow'][1] * 1e3:.0f} ms after a jump of {abs(st['force_jump'][1]):.0f} N" in note
    assert not re.search(r"(?<!\d)2 ms", note + sc.note) and "few samples" not in sc.note
    assert S.scenario_metrics(sc, r)["step_force_follow"] == st["force_follow"]


def test_figs_7_8_band_label_says_what_the_band_is() -> None:
    from pneuctl.plotting import band_label

    r = S.run_scenario(S.SCENARIOS["fig8"])
    ok = np.isfinite(r.k_max)
    outside = np.mean((r.k[ok] < r.k_min[ok] * 0.999) | (r.k[ok] > r.k_max[ok] * 1.001))
    assert outside > 0.3
    label = band_label(r)
    assert "feasible" not in label and f"K outside {outside * 100:.0f} % of the time" in label
    assert band_label(S.run_scenario(S.SCENARIOS["fig4"])).startswith("feasible band")


def test_fidelity_headline_on_the_contact_force_follows_its_table() -> None:
    """fidelity.md said "holds the contact force within 0.32 N ... every
    wall" beside "50.3 N ± 10.69, sustained oscillation": 0.32 N was only
    the mean. The sentence is made from the table's verdicts and amplitudes."""
    from pneuctl.studies import fidelity as F

    def cell(verdict: str, force: float, amp: float) -> dict:
        return {"full": {"verdict": verdict, "steady_force": force, "osc_amplitude": amp}}

    rows = [{"contender": "proposed", "k_env": 1e4, **cell("stable", 50.01, 0.2)},
            {"contender": "proposed", "k_env": 3e5, **cell("sustained oscillation", 50.32, 10.69)},
            {"contender": "impedance_force_feedback", "k_env": 3e5, **cell("unstable", 20.0, 40.0)}]
    (line,) = F._proposed_on_full(rows)
    assert "holds" not in line and "not held" in line
    assert "within 0.32 N" in line and "not stable on 1 of 2 walls (3e+05 N/m: sustained oscillation, ±10.69 N)" in line
    (line,) = F._proposed_on_full(rows[:1])
    assert line.startswith("The proposed law holds the contact force within 0.01 N") and "±0.20 N" in line
