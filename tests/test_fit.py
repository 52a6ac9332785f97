"""Fitting from logs: recovery on synthetic logs with the bench's sensors,
the unidentifiable warning, bad logs, the result's round trip."""

import json
import re
import warnings

import numpy as np
import pytest

import pneuctl
from pneuctl import ActuatorParams, FitResult, InputError, Log, PneuctlWarning, experiments

TRUTH = {"discharge_coeff": 0.7, "dead_length": 7e-3, "polytropic_n": 1.25}
TAU = 2.5e-3


def bench_log(seed, duration=3.0, rate=1000.0, params=None, tau=TAU):
    """A PRBS experiment on the true plant, read through the bench's sensors:
    pressure transducers with 300 Pa noise quantised to 50 Pa, an encoder
    of 1 µm."""
    p = params or ActuatorParams(**TRUTH)
    ex = experiments.prbs(p, duration=duration, rate=rate, seed=seed, valve_time_constant=tau)
    lg = ex.log
    rng = np.random.default_rng(seed)

    def q(a, step):
        return np.round(a / step) * step

    return Log(t=lg.t, area_a=lg.area_a, area_b=lg.area_b, x=q(lg.x, 1e-6),
               p_a=q(lg.p_a + rng.normal(0, 300.0, len(lg)), 50.0),
               p_b=q(lg.p_b + rng.normal(0, 300.0, len(lg)), 50.0))


def test_recovery_the_truth_inside_the_95_percent_intervals():
    free = ("discharge_coeff", "dead_length", "polytropic_n", "valve_time_constant")
    truth = {**TRUTH, "valve_time_constant": TAU}
    p0 = ActuatorParams(discharge_coeff=0.85, dead_length=4e-3, polytropic_n=1.05)
    covered, total = 0, 0
    for seed in range(10):
        with warnings.catch_warnings(record=True) as said:
            warnings.simplefilter("always", PneuctlWarning)
            res = pneuctl.fit(bench_log(seed), p0, free=free, valve_time_constant=1.5e-3)
        # dead_length and polytropic_n are correlated near the 0.95 line on a 3 s PRBS log (said, when over)
        assert all("dead_length and polytropic_n" in str(w.message) for w in said), [str(w.message) for w in said]
        assert res.success
        assert len(res.p_start) == 1 and abs(res.p_start[0][0] - res.measured["p_a"][0]) < 2e3
        lo_hi = res.interval(0.95)
        for n in free:
            lo, hi = lo_hi[n]
            covered += lo <= truth[n] <= hi
            total += 1
            assert abs(res.values[res.free.index(n)] - truth[n]) < 0.1 * truth[n], (n, res.values)
        assert min(res.fit_percent.values()) > 95.0
        assert res.params.discharge_coeff == res.values[0]
    # The issue's >= 90 %, tested on 40 intervals with its binomial margin: a one-sided 5 % test of "coverage
    # >= 0.90" rejects below 33 of 40 (P(X < 33) = 0.042 at 0.90; 0.0007 at the nominal 0.95). The 50-seed
    # study (pneuctl fit-recovery) gives each parameter's coverage with its Clopper-Pearson interval.
    # Measured: 34 of 40 here; 184 of 200 (92 %) on seeds 100-149. Before (central differences of x, x and v
    # both linear between samples, the logged first pressures as the start): 17 of 20 on seeds 0-4.
    assert covered >= 33, f"{covered} of {total} intervals cover the truth"


def test_noise_free_log_gives_the_truth_to_well_inside_a_standard_error():
    # With the true v and noise-free pressures, what is left is the replay's own error: the motion between
    # samples (the cubic Hermite through x and v; x and v both linear before, which biased discharge_coeff
    # by -5.8e-5, 0.4 of the noisy log's standard error, measured over 20 seeds).
    ex = experiments.prbs(ActuatorParams(**TRUTH), duration=3.0, seed=1, valve_time_constant=TAU)
    res = pneuctl.fit(ex.log, ActuatorParams(**TRUTH), free=("discharge_coeff",), valve_time_constant=TAU)
    assert abs(res.values[0] - TRUTH["discharge_coeff"]) < 1e-5, res.values


def test_the_velocity_from_x_is_the_splines_derivative():
    # No logged v: the cubic spline's derivative of x, O(dt^3), not a central difference's O(dt^2).
    from pneuctl.fit import _velocity

    t = np.arange(0.0, 0.5, 1e-3)
    x = 0.01 * np.sin(2 * np.pi * 20 * t)
    lg = Log(t=t, area_a=np.zeros_like(t), area_b=np.zeros_like(t), x=x, p_a=np.full_like(t, 2e5),
             p_b=np.full_like(t, 2e5))
    v = 0.01 * 2 * np.pi * 20 * np.cos(2 * np.pi * 20 * t)
    err = np.max(np.abs(_velocity(lg) - v)[5:-5])
    assert err < 0.2 * np.max(np.abs(np.gradient(x, t) - v)[5:-5]), err


def test_what_the_log_cannot_tell_apart_warns():
    # A log of valve areas in m^2 does not depend on valve_area_max (only a bound on them).
    with pytest.warns(PneuctlWarning, match="cannot tell these parameters apart: valve_area_max \\(the log does not"):
        pneuctl.fit(bench_log(0, duration=1.0), ActuatorParams(**TRUTH), free=("discharge_coeff", "valve_area_max"),
                    valve_time_constant=TAU)
    # Nor, from the chambers alone, on the piston's friction: warned before the fit, and singular after it.
    with pytest.warns(PneuctlWarning) as said:
        pneuctl.fit(bench_log(0, duration=1.0), ActuatorParams(**TRUTH), free=("discharge_coeff", "damping"),
                    valve_time_constant=TAU)
    text = " | ".join(str(w.message) for w in said)
    assert "do not enter it" in text and "damping (the log does not depend on it)" in text, text


def test_bad_logs_are_refused_naming_column_and_row():
    lg = bench_log(0, duration=1.0)
    cols = lg.arrays()
    short = Log(**{k: v[:5] for k, v in cols.items()})
    with pytest.raises(InputError, match=r"column 't': row 4.*slowest time constant"):
        pneuctl.fit(short, ActuatorParams(**TRUTH))
    t = cols["t"].copy()
    t[10:] += 1e-4
    with pytest.raises(InputError, match=r"column 't'.*unevenly sampled"):
        pneuctl.fit(Log(**{**cols, "t": t}), ActuatorParams(**TRUTH))
    bad = cols["p_a"].copy()
    bad[17] = np.nan
    with pytest.raises(InputError, match="column 'p_a': row 17"):
        Log(**{**cols, "p_a": bad})
    with pytest.raises(InputError, match=r"free.*'mass_flow'"):
        pneuctl.fit(lg, free=("mass_flow",))
    with pytest.raises(InputError, match="method"):
        pneuctl.fit(lg, method="magic")


class _LyingLength:
    def __len__(self) -> int:
        return 10**18


@pytest.mark.parametrize("log", [float("nan"), None, 3, "log.csv", np.zeros(10**6), _LyingLength(), {"t": []}])
def test_a_log_of_the_wrong_type_is_a_type_error_naming_the_argument(log):
    # found by tests/fuzz_api.py: these used to escape as a bare TypeError ('float' object is not
    # iterable), a MemoryError or an out-of-memory kill from iterating a huge array
    with pytest.raises(pneuctl.PneuctlTypeError, match=r"argument 'log': a pneuctl.Log or a list of them, not "):
        pneuctl.fit(log)


def test_a_list_with_something_else_than_logs_names_the_item():
    lg = bench_log(0, duration=1.0)
    with pytest.raises(pneuctl.PneuctlTypeError, match=r"argument 'log': item 1 is not a pneuctl.Log but a float"):
        pneuctl.fit([lg, 1.5])


def test_replay_method_fits_friction_and_the_result_round_trips(tmp_path):
    truth = ActuatorParams(damping=40.0)
    lg = experiments.chirp(truth, duration=2.0).log
    res = pneuctl.fit(lg, ActuatorParams(damping=20.0), free=("damping",), method="replay", window=0.2)
    assert res.channels == ("x", "v", "p_a", "p_b")
    assert abs(res.values[0] - 40.0) < 0.5
    d = json.loads(json.dumps(res.to_dict()))
    back = FitResult.from_dict(d)
    assert back.to_dict() == res.to_dict()
    assert back.params == res.params
    res.plot(tmp_path / "fit.png")
    assert (tmp_path / "fit.png").stat().st_size > 0


def test_experiments_stay_inside_the_stroke():
    p = ActuatorParams()
    h = p.stroke / 2
    for ex in (experiments.chirp(p, duration=2.0), experiments.chirp(p, duration=2.0, multisine=True),
               experiments.prbs(p, duration=2.0)):
        lo, hi = ex.coverage["x"]
        assert -h < lo < hi < h, (ex.name, ex.coverage)
        assert ex.coverage["v"][1] - ex.coverage["v"][0] > 0.05
        assert np.all(np.abs(ex.area_a) <= p.valve_area_max)
    st = experiments.stop_steps(p)
    assert st.coverage["x"][0] > h - 1e-4  # against the stop throughout
    assert st.coverage["p_b"][1] - st.coverage["p_b"][0] > 3e5


def test_the_fit_command_writes_findings_first(tmp_path):
    from pneuctl.cli import main

    path = tmp_path / "log.csv"
    bench_log(1, duration=1.5).to_csv(path)
    out = tmp_path / "out"
    assert main(["fit", str(path), "--free", "discharge_coeff", "valve_time_constant", "--out", str(out)]) == 0
    md = (out / "fit.md").read_text()
    assert md.index("## Findings") < md.index("## Details")
    assert re.search(r"- discharge_coeff = [0-9.e-]+ ± [0-9.e-]+ \(95 %: \[", md), md
    d = json.loads((out / "fit.json").read_text())
    assert d["free"] == ["discharge_coeff", "valve_time_constant"]
    assert (out / "fit.png").stat().st_size > 0
    assert main(["fit", str(tmp_path / "missing.csv"), "--out", str(out)]) != 0


def test_the_recovery_study_quick(tmp_path):
    from pneuctl.cli import main
    from pneuctl.studies.recovery import clopper_pearson

    assert main(["fit-recovery", "--quick", "--out", str(tmp_path)]) == 0
    md = (tmp_path / "recovery.md").read_text()
    assert md.index("## Findings") < md.index("## Details")
    d = json.loads((tmp_path / "recovery.json").read_text())
    assert d["seeds"] == 3 and d["intervals"] == 12
    assert set(d["per_parameter"]) == {"discharge_coeff", "dead_length", "polytropic_n", "valve_time_constant"}
    for p in d["per_parameter"].values():
        lo, hi = p["clopper_pearson"]
        assert lo <= p["coverage"] <= hi
    # The exact interval: 18 of 20 gives [0.683, 0.988] (scipy's beta quantiles), 0 and n the one-sided ends.
    lo, hi = clopper_pearson(18, 20)
    assert abs(lo - 0.6830) < 1e-3 and abs(hi - 0.9877) < 1e-3
    assert clopper_pearson(0, 5)[0] == 0.0 and clopper_pearson(5, 5)[1] == 1.0
