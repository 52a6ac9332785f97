"""pneuctl.Log: construction and its checks (time, finiteness, units),
explicit resampling, and the round trips through CSV, Parquet, pandas and
pickle; a log of a simulate() run."""

from __future__ import annotations

import copy
import pickle
import re
import warnings

import numpy as np
import pytest

import pneuctl as pc

P = pc.ActuatorParams()


def columns(n: int = 50, rate: float = 1000.0) -> dict[str, np.ndarray]:
    t = np.arange(n) / rate
    return {"t": t, "area_a": 1e-6 * np.sin(t), "area_b": -1e-6 * np.cos(t), "x": 0.01 * np.sin(3 * t),
            "p_a": 3e5 + 1e4 * t, "p_b": 2.5e5 - 1e4 * t}


def test_a_log_keeps_its_columns_read_only_and_states_units() -> None:
    log = pc.Log(**columns(), v=np.zeros(50))
    assert len(log) == 50 and log.columns == ("t", "area_a", "area_b", "x", "p_a", "p_b", "v")
    assert log.f_env is None and log.temperature is None
    assert log.dt == pytest.approx(1e-3) and log.uniform
    with pytest.raises(ValueError):
        log.x[0] = 1.0
    assert pc.log.UNITS["p_a"] == "Pa" and pc.log.UNITS["area_a"] == "m^2" and pc.log.UNITS["temperature"] == "K"


@pytest.mark.parametrize(("change", "match"), [
    ({"t": np.r_[0.0, 1e-3, 1e-3, np.arange(3, 50) * 1e-3]}, r"column 't': row 2 has t = 0\.001 s"),
    ({"t": np.r_[0.0, 2e-3, 1e-3, np.arange(3, 50) * 1e-3]}, r"column 't': row 2 .* time must increase"),
    ({"p_a": np.r_[3e5, np.nan, np.full(48, 3e5)]}, r"column 'p_a': row 1 is nan"),
    ({"x": np.r_[np.zeros(49), np.inf]}, r"column 'x': row 49 is inf"),
    ({"p_b": np.full(49, 2e5)}, r"column 'p_b': 49 samples, but t has 50"),
    ({"x": np.zeros((50, 2))}, r"column 'x': a 1-d array"),
])
def test_bad_logs_are_refused_naming_the_column_and_the_row(change: dict[str, np.ndarray], match: str) -> None:
    with pytest.raises(pc.InputError, match=match):
        pc.Log(**{**columns(), **change})


def test_one_sample_is_not_a_log() -> None:
    with pytest.raises(pc.InputError, match="at least 2"):
        pc.Log(**{k: v[:1] for k, v in columns().items()})


def test_a_column_of_strings_is_a_type_error() -> None:
    with pytest.raises(pc.PneuctlTypeError, match="column 'x'"):
        pc.Log(**{**columns(), "x": ["a"] * 50})


@pytest.mark.parametrize(("change", "column", "hint"), [
    ({"p_a": np.full(50, 3.0)}, "p_a", "bar"),                   # bar given as Pa
    ({"p_b": np.linspace(0.0, 4e5, 50)}, "p_b", "gauge"),  # gauge: the exhausted chamber reads about 0
    ({"x": np.linspace(-40.0, 40.0, 50)}, "x", "mm given as m"),
    ({"area_a": np.full(50, 12.0)}, "area_a", "mm^2"),
])
def test_unit_slips_warn_as_the_parameters_do(change: dict[str, np.ndarray], column: str, hint: str) -> None:
    with pytest.warns(pc.PneuctlWarning, match=rf"column '{column}': row \d+ .*far outside.*{re.escape(hint)}"):
        pc.Log(**{**columns(), **change})


def test_a_temperature_in_celsius_warns() -> None:
    with pytest.warns(pc.PneuctlWarning, match=r"column 'temperature'.*Celsius"):
        pc.Log(**columns(), temperature=np.full(50, 20.0))


def test_a_plausible_log_does_not_warn() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        pc.Log(**columns(), temperature=np.full(50, 293.15), p_supply=np.full(50, 6.53e5))


def test_from_normalised_scales_commands_and_refuses_them_outside_the_unit_interval() -> None:
    c = columns()
    u = np.linspace(-1.0, 1.0, 50)
    rest = {k: v for k, v in c.items() if k not in ("area_a", "area_b")}
    log = pc.Log.from_normalised(valve_area_max=P, u_a=u, u_b=-u, **rest)
    np.testing.assert_array_equal(log.area_a, u * P.valve_area_max)
    np.testing.assert_array_equal(log.area_b, -u * P.valve_area_max)
    with pytest.raises(pc.InputError, match=r"column 'u_b': row 3 is 1\.5"):
        pc.Log.from_normalised(valve_area_max=1e-5, u_a=u, u_b=np.r_[0, 0, 0, 1.5, np.zeros(46)], **rest)


def test_uneven_sampling_is_kept_and_resampled_only_when_asked() -> None:
    c = columns()
    rng = np.random.default_rng(0)
    c["t"] = c["t"] + rng.uniform(0, 2e-4, 50)
    log = pc.Log(**c)
    assert not log.uniform
    np.testing.assert_array_equal(log.t, c["t"])  # nothing moved
    with pytest.raises(pc.InputError, match=r"column 't': sampled unevenly .* log\.resample\(rate\)"):
        _ = log.dt
    even = log.resample(1000.0)
    assert even.uniform and even.dt == pytest.approx(1e-3)
    assert even.t[0] == log.t[0] and even.t[-1] <= log.t[-1]
    # measured columns interpolate; commands are held (zero-order hold)
    np.testing.assert_allclose(even.p_a, np.interp(even.t, log.t, log.p_a))
    held = np.searchsorted(log.t, even.t, side="right") - 1
    np.testing.assert_array_equal(even.area_a, log.area_a[held])
    with pytest.raises(pc.InputError, match="argument 'rate'"):
        log.resample(0.0)


def test_csv_round_trip_is_exact_and_states_units(tmp_path) -> None:
    log = pc.Log(**columns(), v=np.linspace(-0.1, 0.1, 50), f_env=np.zeros(50))
    path = log.save(tmp_path / "log.csv")
    header = path.read_text().splitlines()[0]
    assert header == "t [s],area_a [m^2],area_b [m^2],x [m],p_a [Pa],p_b [Pa],v [m/s],f_env [N]"
    assert pc.Log.load(path) == log


def test_csv_in_another_unit_is_refused(tmp_path) -> None:
    path = tmp_path / "bar.csv"
    path.write_text("t [s],area_a,area_b,x [m],p_a [bar],p_b [bar]\n0,0,0,0,3,2\n0.001,0,0,0,3,2\n")
    with pytest.raises(pc.InputError, match=r"column 'p_a': in 'bar', but a log takes 'Pa' absolute"):
        pc.Log.from_csv(path)


def test_csv_with_a_cell_that_is_not_a_number_names_it(tmp_path) -> None:
    path = tmp_path / "bad.csv"
    path.write_text("t,area_a,area_b,x,p_a,p_b\n0,0,0,0,3e5,2e5\n0.001,0,0,oops,3e5,2e5\n")
    with pytest.raises(pc.InputError, match=r"column 'x': row 1 is 'oops'"):
        pc.Log.from_csv(path)


def test_unknown_and_missing_columns_are_refused() -> None:
    with pytest.raises(pc.InputError, match=r"unknown"):
        pc.Log.from_arrays({**columns(), "pressure": np.zeros(50)})
    with pytest.raises(pc.InputError, match=r"missing"):
        pc.Log.from_arrays({k: v for k, v in columns().items() if k != "p_b"})


def test_parquet_round_trip_keeps_units(tmp_path) -> None:
    pq = pytest.importorskip("pyarrow.parquet")
    log = pc.Log(**columns(), temperature=np.full(50, 293.15))
    path = log.save(tmp_path / "log.parquet")
    assert pq.read_table(path).schema.field("p_a").metadata[b"unit"] == b"Pa"
    assert pc.Log.load(path) == log


def test_pandas_round_trip() -> None:
    pytest.importorskip("pandas")
    log = pc.Log(**columns(), v=np.ones(50))
    df = log.to_pandas()
    assert df.attrs["units"]["v"] == "m/s"
    assert pc.Log.from_pandas(df) == log
    assert pc.Log.from_pandas(df.set_index("t")) == log


def test_pickle_and_copy_keep_every_column() -> None:
    log = pc.Log(**columns(), f_env=np.ones(50))
    for other in (pickle.loads(pickle.dumps(log)), copy.copy(log), copy.deepcopy(log)):
        assert other == log and other.v is None
    assert log != pc.Log(**columns())


def test_a_log_of_a_simulate_run_looks_like_a_bench_log(tmp_path) -> None:
    c = pc.SlidingModeController(P)
    r = pc.simulate(P, c, duration=0.2, x_ref=pc.Reference.sine(0.02, 1.0), k_ref=6000.0)
    log = pc.Log.from_result(r)
    assert len(log) == len(r) and log.uniform and log.dt == pytest.approx(1e-3)
    np.testing.assert_array_equal(log.p_a, r.p_a)
    np.testing.assert_array_equal(log.area_b, r.area_b)
    assert pc.Log.load(log.save(tmp_path / "sim.csv")) == log
