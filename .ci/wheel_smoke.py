"""Smoke test of an installed pneuctl wheel, independent of pytest.

Run by the python of a clean virtualenv that has only numpy and the wheel,
from outside the source tree and with no Rust on PATH (``.ci/run`` does
``cd /tmp && PATH=/usr/bin:/bin venv/bin/python .ci/wheel_smoke.py``).
Exits non-zero, saying what failed, if the package is not the venv's own
copy, does not compute, or its command line does not run.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from typing import Any


def main() -> int:
    assert sys.prefix != sys.base_prefix, f"not in a virtualenv: {sys.prefix}"
    for tool in ("cargo", "rustc"):
        assert shutil.which(tool) is None, f"{tool} is on PATH ({shutil.which(tool)}): the check needs it absent"

    import pneuctl
    from pneuctl import _core

    prefix = os.path.realpath(sys.prefix) + os.sep
    for mod in (pneuctl, _core):
        where = os.path.realpath(mod.__file__ or "")
        assert where.startswith(prefix), f"{mod.__name__} imported from {where}, not from the venv {prefix}"
    assert _core.__file__ is not None and _core.__file__.endswith(".abi3.so"), _core.__file__

    p = pneuctl.ActuatorParams()
    assert p.replace(p_supply=700e3).p_supply == 700e3
    plant = pneuctl.Plant(p, dt=1e-4)
    rest = plant.state
    s = plant.step(1e-6, -1e-6, n=100)  # 10 ms filling chamber a, venting b
    assert abs(plant.t - 0.01) < 1e-12, plant.t
    assert s[2] > rest[2] and s[3] < rest[3], f"pressures did not move as the valves say: {rest} -> {s}"
    assert pneuctl.force(s, p) > pneuctl.force(rest, p), "force did not rise"

    cli = os.path.join(os.path.dirname(sys.executable), "pneuctl")
    out = subprocess.run([cli, "demo", "--phase", "0.05"], check=True, capture_output=True, text=True).stdout
    assert "net air into chamber a" in out, out

    capi = c_package(pneuctl)

    print(f"wheel ok on Python {sys.version.split()[0]} ({sys.executable}): "
          f"pneuctl {pneuctl.__version__} from {os.path.dirname(pneuctl.__file__ or '')}, step -> {s}; {capi}")
    return 0


def c_package(pneuctl: Any) -> str:
    """The wheel's C package: its files where get_include() and its siblings say, and, with a C compiler,
    examples/c/loop.c built against them giving pneuctl.simulate's Fig. 4 trace bit for bit."""
    import tempfile
    from pathlib import Path

    import numpy as np

    inc, lib = Path(pneuctl.get_include()), Path(pneuctl.get_library_dir())
    for f in (inc / "pneuctl.h", lib / "libpneuctl.so", lib / "libpneuctl.a",
              Path(pneuctl.get_cmake_dir()) / "pneuctlConfig.cmake", Path(pneuctl.get_pkgconfig_dir()) / "pneuctl.pc"):
        assert f.is_file(), f"the wheel's C package lacks {f}"
    cc = shutil.which("cc")
    if cc is None:
        return "C package present (no cc here to build against it)"
    src = Path(__file__).resolve().parent.parent / "examples" / "c" / "loop.c"
    with tempfile.TemporaryDirectory() as tmp:
        exe, out = Path(tmp) / "loop", Path(tmp) / "trace.bin"
        subprocess.run([cc, "-std=c11", "-O2", "-ffp-contract=off", str(src), f"-I{inc}", f"-L{lib}", "-lpneuctl",
                        f"-Wl,-rpath,{lib}", "-o", str(exe)], check=True)
        subprocess.run([str(exe), str(out), "0.3"], check=True)
        c = np.fromfile(out, dtype=np.float64).reshape(-1, 19)
    # loop.c's setup (tests/test_capi.py states it at length): Fig. 4 through a bench's sensors and valve lag.
    p = pneuctl.ActuatorParams()
    x_ref, k_ref = pneuctl.Reference.sine(0.04, 0.5), pneuctl.Reference.sine(3000.0, 0.5, offset=8000.0)
    x0, v0, a0, _ = x_ref(0.0)
    f0 = p.mass * a0 + p.damping * v0
    l_a, l_b = p.x_mid_a + x0, p.x_mid_b - x0
    fp = f0 + p.p_atm * p.area_rod
    y = (k_ref(0.0)[0] / p.polytropic_n - fp / l_a) / (1.0 / l_a + 1.0 / l_b)
    sensors = pneuctl.Sensors(pressure_noise=200.0, pressure_resolution=50.0, encoder_resolution=1e-6,
                              velocity_cutoff=200.0, delay=True, seed=1)
    r = pneuctl.simulate(p, pneuctl.SlidingModeController(p), duration=0.3, x_ref=x_ref, k_ref=k_ref,
                         state=(x0, v0, (fp + y) / p.area_a, y / p.area_b), sensors=sensors,
                         valve_time_constant=1.6e-3)
    py = np.column_stack([r.t, r.x, r.v, r.p_a, r.p_b, r.x_d, r.f, r.f_d, r.k, r.k_d, r.k_min, r.k_max, r.area_a,
                          r.area_b, r.mdot_a, r.mdot_b, r.x_meas, r.v_meas, r.f_meas])
    assert c.shape == py.shape and np.array_equal(c.view(np.uint64), py.view(np.uint64)), \
        "examples/c/loop.c against the wheel's libpneuctl does not give pneuctl.simulate's trace bitwise"
    return f"examples/c/loop.c built with {cc} against the wheel's libpneuctl: {len(c)} samples, simulate's bitwise"


if __name__ == "__main__":
    raise SystemExit(main())
