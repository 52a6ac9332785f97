"""The package's types as a user's ``mypy --strict`` sees them: trace arrays
are float64 (flags bool), results and figures have their own types, not
``Any``; and the annotations say what the objects are at run time."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import pneuctl as pc

ROOT = Path(__file__).resolve().parents[1]

# A user's script: every assert_type must hold under mypy --strict (a
# trace typed ndarray[Any, dtype[Any]], or a result typed Any, fails it).
USER_CODE = '''
from typing import assert_type

import numpy as np
from matplotlib.figure import Figure
from numpy.typing import NDArray

import pneuctl as pc

p = pc.ActuatorParams()
c = pc.SlidingModeController(p)
r = pc.simulate(p, c, duration=0.01, x_ref=0.0, k_ref=5000.0)
assert_type(r, pc.SimResult)
assert_type(r.x, NDArray[np.float64])
assert_type(r.f_env_peak, NDArray[np.float64])
assert_type(r.saturated, NDArray[np.bool_])
assert_type(r.t_a, NDArray[np.float64] | None)
assert_type(r.metrics(), dict[str, float])
assert_type(r.final_state, tuple[float, float, float, float])
assert_type(r.plot(), Figure | None)
b = pc.simulate_batch(p, c, duration=0.01, x_ref=0.0, k_ref=5000.0, n=2)
assert_type(b, pc.BatchResult)
assert_type(b.x, NDArray[np.float64])
assert_type(b.infeasible, NDArray[np.bool_])
assert_type(b.final_state, NDArray[np.float64])
assert_type(b[0], pc.SimResult)
assert_type(b[0].k, NDArray[np.float64])
'''


def test_user_code_type_checks_under_mypy_strict(tmp_path: Path) -> None:
    pytest.importorskip("mypy")
    pytest.importorskip("matplotlib")
    script = tmp_path / "user.py"
    script.write_text(USER_CODE)
    # mypy finds pneuctl where a user's mypy does: installed, with its py.typed (errors inside an installed
    # package are not the user's, e.g. the frames extra's pandas missing from its TYPE_CHECKING import)
    env = {k: v for k, v in os.environ.items() if k != "MYPYPATH"}
    r = subprocess.run([sys.executable, "-m", "mypy", "--strict", "--no-error-summary", "--cache-dir",
                        str(tmp_path / "cache"), str(script)], cwd=tmp_path, env=env, capture_output=True, text=True,
                       timeout=600, check=False)
    assert r.returncode == 0, r.stdout + r.stderr


def test_the_annotated_dtypes_are_the_run_time_ones() -> None:
    p = pc.ActuatorParams()
    c = pc.SlidingModeController(p)
    r = pc.simulate(p, c, duration=0.01, x_ref=0.0, k_ref=5000.0, fidelity=pc.Fidelity(heat_transfer=10.0))
    b = pc.simulate_batch(p, c, duration=0.01, x_ref=0.0, k_ref=5000.0, n=2)
    dtypes = {"F64": np.float64, "F64 | None": np.float64, "Flags": np.bool_}
    checked = 0
    for f in dataclasses.fields(pc.SimResult):
        if f.type in dtypes:
            assert getattr(r, f.name).dtype == dtypes[str(f.type)], f.name
            if f.name in b.arrays:
                assert getattr(b, f.name).dtype == dtypes[str(f.type)], f.name
            checked += 1
    assert checked == 28, "every trace (24, and the 4 fidelity columns) is annotated F64 or Flags"
    assert b.final_state.dtype == np.float64
