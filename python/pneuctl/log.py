"""Logs of a bench or a simulation: :class:`Log`, the one format that
recording (``pneuctl.rt.Recorder``) writes and fitting reads.

A log is a table of samples in SI units with pressures absolute: time,
the two valve commands (signed areas), the measured position and chamber
pressures, and optional velocity, environment force, supply pressure and
temperature. It checks what it is given (time increasing, values finite,
units plausible: a log in bar, gauge or mm gets the same
``PneuctlWarning`` the parameters give) and never resamples silently:
uneven sampling is kept as it is, reported by :attr:`Log.uniform`, and
evened out only by :meth:`Log.resample`.
"""

from __future__ import annotations

import csv
import importlib
import math
import os
import re
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._core import ActuatorParams, InputError, PneuctlTypeError, PneuctlWarning

if TYPE_CHECKING:
    import pandas as pd

    from .sim import SimResult

__all__ = ["COLUMNS", "OPTIONAL", "REQUIRED", "UNITS", "Log"]

F64 = NDArray[np.float64]

#: Columns every log has, in order.
REQUIRED = ("t", "area_a", "area_b", "x", "p_a", "p_b")
#: Columns a log may have (None when absent).
OPTIONAL = ("v", "f_env", "p_supply", "temperature")
#: All columns, in the order files are written.
COLUMNS = REQUIRED + OPTIONAL
#: The unit of each column (pressures absolute).
UNITS: dict[str, str] = {"t": "s", "area_a": "m^2", "area_b": "m^2", "x": "m", "p_a": "Pa", "p_b": "Pa",
                         "v": "m/s", "f_env": "N", "p_supply": "Pa", "temperature": "K"}
#: What each column holds, for docs and file headers.
MEANING: dict[str, str] = {
    "t": "time", "area_a": "signed valve area, chamber a (> 0 to supply)",
    "area_b": "signed valve area, chamber b (> 0 to supply)", "x": "piston position",
    "p_a": "chamber a pressure, absolute", "p_b": "chamber b pressure, absolute", "v": "piston velocity",
    "f_env": "environment force on the piston", "p_supply": "supply pressure, absolute",
    "temperature": "air temperature",
}


def _plausible() -> dict[str, tuple[float, float, str]]:
    """Each column's plausible range and the slip outside it: the
    parameters' own ranges (``ActuatorParams.fields()``), so a log and the
    parameters warn alike."""
    f = {d["name"]: d["plausible"] for d in ActuatorParams.fields()}

    def rng(name: str) -> tuple[float, float]:
        r = f[name]
        assert r is not None
        return r

    p_lo, p_hi = rng("p_supply")
    pressure = (p_lo, p_hi, "bar, kPa or a gauge pressure given as Pa absolute? (gauge + 101325 Pa = absolute)")
    a_hi = rng("valve_area_max")[1]
    stroke = rng("stroke")[1]
    t_lo, t_hi = rng("temperature")
    return {
        "p_a": pressure, "p_b": pressure, "p_supply": pressure,
        "area_a": (-a_hi, a_hi, "mm^2 given as m^2?"), "area_b": (-a_hi, a_hi, "mm^2 given as m^2?"),
        "x": (-stroke, stroke, "mm given as m?"), "temperature": (t_lo, t_hi, "degrees Celsius given as K?"),
    }


_PLAUSIBLE: dict[str, tuple[float, float, str]] | None = None
_HEADER = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*(?:\[\s*([^\]]*?)\s*\])?\s*$")


def _column(name: str, value: ArrayLike) -> F64:
    try:
        a = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise PneuctlTypeError(f"column '{name}': numbers ({UNITS[name]}), not {type(value).__name__}") from None
    if a.ndim != 1:
        raise InputError(f"column '{name}': a 1-d array of samples, got shape {a.shape}")
    a.setflags(write=False)
    return a


class Log:
    """A log: samples of one run of a bench (or a simulation of one).

    Args (1-d arrays of equal length; SI units, pressures absolute):
        t: time, s, strictly increasing.
        area_a, area_b: the signed valve areas commanded, m^2 (> 0 opens
            the chamber to supply, < 0 to exhaust), held from each sample
            to the next (zero-order hold); ``from_normalised`` takes
            commands in [-1, 1].
        x: measured piston position, m.
        p_a, p_b: measured chamber pressures, Pa absolute.
        v: velocity, m/s (optional).
        f_env: environment force on the piston, N (optional).
        p_supply: supply pressure, Pa absolute (optional).
        temperature: air temperature, K (optional).

    Raises:
        InputError: columns of unequal length, fewer than two samples, a
            non-finite value or time not strictly increasing (the message
            names the column and the row).
        PneuctlTypeError: a column that is not numbers.

    Warns:
        PneuctlWarning: a column outside the range real actuators have (the
            parameters' ranges): a pressure in bar, kPa or gauge, a
            position in mm, an area in mm^2, a temperature in degrees Celsius.

    Logs compare with ``==`` (same columns, same values), copy and pickle.
    """

    t: F64
    area_a: F64
    area_b: F64
    x: F64
    p_a: F64
    p_b: F64
    v: F64 | None
    f_env: F64 | None
    p_supply: F64 | None
    temperature: F64 | None

    def __init__(self, *, t: ArrayLike, area_a: ArrayLike, area_b: ArrayLike, x: ArrayLike, p_a: ArrayLike,
                 p_b: ArrayLike, v: ArrayLike | None = None, f_env: ArrayLike | None = None,
                 p_supply: ArrayLike | None = None, temperature: ArrayLike | None = None) -> None:
        given = {"t": t, "area_a": area_a, "area_b": area_b, "x": x, "p_a": p_a, "p_b": p_b, "v": v,
                 "f_env": f_env, "p_supply": p_supply, "temperature": temperature}
        cols = {k: (None if val is None else _column(k, val)) for k, val in given.items()}
        t_col = cols["t"]
        assert t_col is not None
        n = len(t_col)
        for k, a in cols.items():
            if a is None:
                continue
            if len(a) != n:
                raise InputError(f"column '{k}': {len(a)} samples, but t has {n}: columns must be of equal length")
            bad = np.flatnonzero(~np.isfinite(a))
            if len(bad):
                raise InputError(f"column '{k}': row {bad[0]} is {a[bad[0]]} ({len(bad)} non-finite rows): a log "
                                 "takes finite values only (drop or fill the rows explicitly)")
        if n < 2:
            raise InputError(f"column 't': {n} samples; a log needs at least 2")
        back = np.flatnonzero(np.diff(t_col) <= 0.0)
        if len(back):
            i = int(back[0]) + 1
            tt = t_col
            raise InputError(f"column 't': row {i} has t = {tt[i]:g} s after t = {tt[i - 1]:g} s at row {i - 1}: "
                             "time must increase strictly")
        self.__dict__.update(cols)
        _warn_units(self)

    @classmethod
    def from_normalised(cls, *, valve_area_max: float | ActuatorParams, u_a: ArrayLike, u_b: ArrayLike,
                        **columns: Any) -> Log:
        """A log whose commands are normalised, in [-1, 1] (1: fully open
        to supply), scaled by ``valve_area_max`` (m^2, or the parameters
        whose valve_area_max it is); the other columns as for ``Log``.

        Raises:
            InputError: a command outside [-1, 1] (naming the row).
        """
        amax = valve_area_max.valve_area_max if isinstance(valve_area_max, ActuatorParams) else valve_area_max
        if isinstance(amax, bool) or not isinstance(amax, (int, float, np.floating)) or not 0.0 < amax <= 1.0:
            raise InputError(f"argument 'valve_area_max': {amax!r}, a valve area in (0, 1] m^2 or ActuatorParams")
        out = {}
        for name, u in (("u_a", u_a), ("u_b", u_b)):
            a = _column("area_a" if name == "u_a" else "area_b", u)
            bad = np.flatnonzero(~(np.abs(a) <= 1.0))
            if len(bad):
                raise InputError(f"column '{name}': row {bad[0]} is {a[bad[0]]}: normalised commands lie in [-1, 1]")
            out[name] = a * float(amax)
        return cls(area_a=out["u_a"], area_b=out["u_b"], **columns)

    @classmethod
    def from_result(cls, result: SimResult, *, measured: bool = False) -> Log:
        """The log a bench would have recorded of a ``simulate`` run: the
        true state (or, ``measured=True``, what the controller's sensors
        read: x_meas, v_meas, f_meas; pressures as simulated), the commands
        as applied, the wall force."""
        x, v, f = (result.x_meas, result.v_meas, result.f_meas) if measured else (result.x, result.v, result.f_env)
        return cls(t=result.t, area_a=result.area_a, area_b=result.area_b, x=x, p_a=result.p_a, p_b=result.p_b,
                   v=v, f_env=f, temperature=None)

    @classmethod
    def from_arrays(cls, columns: Mapping[str, ArrayLike]) -> Log:
        """A log from a mapping of column name to samples (a dict of numpy
        arrays, an ``np.load`` archive, ...); unknown names are refused."""
        unknown = sorted(set(columns) - set(COLUMNS))
        if unknown:
            raise InputError(f"columns {unknown}: unknown; a log's columns are {list(COLUMNS)}")
        missing = [k for k in REQUIRED if k not in columns]
        if missing:
            raise InputError(f"columns {missing}: missing; a log needs {list(REQUIRED)}")
        return cls(**{k: columns[k] for k in columns})

    @classmethod
    def from_pandas(cls, df: pd.DataFrame) -> Log:
        """A log from a DataFrame with the column names (a ``t`` index is
        taken as the time column). Units are as ``Log`` states them."""
        if "t" not in df.columns and df.index.name == "t":
            df = df.reset_index()
        return cls.from_arrays({k: df[k].to_numpy(dtype=np.float64) for k in df.columns})

    def to_pandas(self) -> pd.DataFrame:
        """A DataFrame of the present columns (units in ``df.attrs["units"]``)."""
        import pandas as pd

        df = pd.DataFrame(self.arrays())
        df.attrs["units"] = {k: UNITS[k] for k in df.columns}
        return df

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Log:
        """Read a CSV or (``.parquet``) Parquet file as ``save`` writes it."""
        p = Path(path)
        return cls.from_parquet(p) if p.suffix == ".parquet" else cls.from_csv(p)

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write a CSV or (``.parquet``) Parquet file; returns the path."""
        p = Path(path)
        if p.suffix == ".parquet":
            self.to_parquet(p)
        else:
            self.to_csv(p)
        return p

    @classmethod
    def from_csv(cls, path: str | os.PathLike[str]) -> Log:
        """Read a CSV file: a header row of column names, each optionally
        with its unit in brackets (``p_a [Pa]``), as ``to_csv`` writes it.

        Raises:
            InputError: a column in another unit than the log's (``p_a [bar]``:
                convert it first), an unknown column, a cell that is not a
                number (naming the column and the row).
        """
        with open(path, newline="") as fh:
            rows = list(csv.reader(row for row in fh if not row.startswith("#")))
        if not rows:
            raise InputError(f"{os.fspath(path)}: empty file; a log needs a header row and samples")
        names = []
        for cell in rows[0]:
            m = _HEADER.match(cell)
            if m is None:
                raise InputError(f"{os.fspath(path)}: header cell {cell!r} is not a column name like 'p_a [Pa]'")
            name, unit = m.group(1), m.group(2)
            if name in UNITS and unit is not None and unit != UNITS[name]:
                raise InputError(f"column '{name}': in {unit!r}, but a log takes {UNITS[name]!r}"
                                 f"{' absolute' if UNITS[name] == 'Pa' else ''}: convert the column first")
            names.append(name)
        data: dict[str, list[float]] = {k: [] for k in names}
        for i, row in enumerate(rows[1:]):
            if len(row) != len(names):
                raise InputError(f"{os.fspath(path)}: row {i} has {len(row)} cells, the header {len(names)}")
            for k, cell in zip(names, row, strict=True):
                try:
                    data[k].append(float(cell))
                except ValueError:
                    raise InputError(f"column '{k}': row {i} is {cell!r}, not a number") from None
        return cls.from_arrays(data)

    def to_csv(self, path: str | os.PathLike[str]) -> None:
        """Write a CSV file: a header of ``name [unit]`` cells, then one row per sample (17 significant digits)."""
        cols = self.arrays()
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow([f"{k} [{UNITS[k]}]" for k in cols])
            for row in zip(*(a.tolist() for a in cols.values()), strict=True):
                w.writerow([repr(v) for v in row])

    @classmethod
    def from_parquet(cls, path: str | os.PathLike[str]) -> Log:
        """Read a Parquet file (needs pyarrow: ``pip install "pneuctl[parquet]"``);
        units in the fields' metadata are checked as ``from_csv`` checks them."""
        pq = _pyarrow()
        table = pq.read_table(path)
        for field in table.schema:
            unit = (field.metadata or {}).get(b"unit")
            if field.name in UNITS and unit is not None and unit.decode() != UNITS[field.name]:
                raise InputError(f"column '{field.name}': in {unit.decode()!r}, but a log takes "
                                 f"{UNITS[field.name]!r}: convert the column first")
        return cls.from_arrays({name: table.column(name).to_numpy() for name in table.column_names})

    def to_parquet(self, path: str | os.PathLike[str]) -> None:
        """Write a Parquet file, each column's unit in its field metadata (needs pyarrow)."""
        pq = _pyarrow()
        pa = importlib.import_module("pyarrow")
        cols = self.arrays()
        schema = pa.schema([pa.field(k, pa.float64(), metadata={"unit": UNITS[k]}) for k in cols])
        pq.write_table(pa.table(cols, schema=schema), path)

    def arrays(self) -> dict[str, F64]:
        """The present columns, in order (read-only arrays)."""
        return {k: a for k in COLUMNS if (a := getattr(self, k)) is not None}

    @property
    def columns(self) -> tuple[str, ...]:
        """Names of the present columns."""
        return tuple(self.arrays())

    def __len__(self) -> int:
        return len(self.t)

    @property
    def uniform(self) -> bool:
        """Whether the samples are evenly spaced (every interval within
        1e-6 of the mean interval, relative): what :attr:`dt` needs."""
        d = np.diff(self.t)
        return bool(np.all(np.abs(d - d.mean()) <= 1e-6 * d.mean()))

    @property
    def dt(self) -> float:
        """The sampling period, s, of an evenly sampled log.

        Raises:
            InputError: the sampling is uneven (naming the widest
                interval's row): resample it explicitly with ``resample(rate)``.
        """
        d = np.diff(self.t)
        if not self.uniform:
            i = int(np.argmax(np.abs(d - d.mean())))
            raise InputError(f"column 't': sampled unevenly (interval {d[i]:g} s at row {i + 1}, mean "
                             f"{d.mean():g} s): resample it explicitly, log.resample(rate)")
        return float(d.mean())

    def resample(self, rate: float) -> Log:
        """The log sampled evenly at ``rate`` (Hz) from its first sample to
        its last: measured columns interpolated linearly, the commands held
        (zero-order hold, as the valves saw them).

        Raises:
            InputError: rate not within (0, 1e7] Hz, or giving fewer than two samples.
        """
        if isinstance(rate, bool) or not isinstance(rate, (int, float, np.integer, np.floating)) or \
                not 0.0 < float(rate) <= 1e7:
            raise InputError(f"argument 'rate': {rate!r}, a rate in (0, 1e7] Hz")
        n = math.floor((self.t[-1] - self.t[0]) * float(rate) * (1 + 1e-12)) + 1
        if n < 2:
            raise InputError(f"argument 'rate': {rate:g} Hz gives {n} sample over the log's "
                             f"{self.t[-1] - self.t[0]:g} s; a log needs at least 2")
        t = self.t[0] + np.arange(n) / float(rate)
        held = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, len(self.t) - 1)
        out: dict[str, Any] = {"t": t}
        for k, a in self.arrays().items():
            if k == "t":
                continue
            out[k] = a[held] if k in ("area_a", "area_b") else np.interp(t, self.t, a)
        return Log(**out)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Log):
            return NotImplemented
        a, b = self.arrays(), other.arrays()
        return a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        span = f"t = {self.t[0]:g} .. {self.t[-1]:g} s"
        rate = f"{1.0 / self.dt:g} Hz" if self.uniform else "uneven"
        return f"Log({len(self)} samples, {span}, {rate}, columns {list(self.columns)})"

    def __getstate__(self) -> dict[str, Any]:
        return {"version": 1, "columns": self.arrays()}

    def __setstate__(self, state: dict[str, Any]) -> None:
        if state.get("version") != 1:
            raise InputError(f"a Log pickled by a newer pneuctl (format {state.get('version')}); this one reads 1")
        self.__dict__.update(dict.fromkeys(COLUMNS))
        self.__dict__.update(state["columns"])


def _warn_units(log: Log) -> None:
    global _PLAUSIBLE
    if _PLAUSIBLE is None:
        _PLAUSIBLE = _plausible()
    for k, (lo, hi, hint) in _PLAUSIBLE.items():
        a = getattr(log, k)
        if a is None:
            continue
        out = np.flatnonzero((a < lo) | (a > hi))
        if len(out):
            i = int(out[0])
            warnings.warn(f"column '{k}': row {i} = {a[i]:g} {UNITS[k]} ({len(out)} rows) is far outside the range "
                          f"of real pneumatic actuators [{lo:g}, {hi:g}] {UNITS[k]}: {hint}", PneuctlWarning,
                          stacklevel=3)


def _pyarrow() -> Any:
    try:
        return importlib.import_module("pyarrow.parquet")
    except ImportError:
        raise PneuctlTypeError('Parquet needs pyarrow: pip install "pneuctl[parquet]"') from None
