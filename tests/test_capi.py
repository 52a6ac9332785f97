"""The C package in the installed pneuctl: examples/c compiled with ``cc``
against ``pneuctl.get_include()`` and ``pneuctl.get_library_dir()``, their
numbers equal to the Python API's bit for bit; the CMake config and the
pkg-config file found and usable. Skipped (saying why) without a C compiler."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import pneuctl
from pneuctl import Reference

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"
CC = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler (cc, gcc or clang) on PATH")

# The columns examples/c/loop.c writes, as pneuctl.simulate names them.
COLUMNS = ["t", "x", "v", "p_a", "p_b", "x_d", "f", "f_d", "k", "k_d", "k_min", "k_max", "area_a", "area_b",
           "mdot_a", "mdot_b", "x_meas", "v_meas", "f_meas"]
# loop.c's setup: Fig. 4 through a bench's sensors and valve lag.
BENCH = {"pressure_noise": 200.0, "pressure_resolution": 50.0, "encoder_resolution": 1e-6,
         "velocity_cutoff": 200.0, "delay": True, "seed": 1}


def compile_c(src: Path, out: Path, *, static: bool = False) -> Path:
    """``cc`` ``src`` against the installed package's header and library."""
    assert CC is not None
    inc, lib = pneuctl.get_include(), pneuctl.get_library_dir()
    link = ([str(Path(lib) / "libpneuctl.a"), "-lpthread", "-ldl", "-lm"] if static
            else [f"-L{lib}", "-lpneuctl", f"-Wl,-rpath,{lib}"])
    cmd = [CC, "-std=c11", "-O2", "-Wall", "-Wextra", "-Werror", "-ffp-contract=off", str(src), f"-I{inc}",
           *link, "-o", str(out)]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    return out


@pytest.fixture(scope="module")
def loop(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return compile_c(EXAMPLES / "c" / "loop.c", tmp_path_factory.mktemp("c") / "loop")


def fig4_start(p: pneuctl.ActuatorParams) -> tuple[float, float, float, float]:
    """The Fig. 4 scenario's start (pneuctl's scenarios: on x_d(0), the pressures
    for the PD loop's force and K_d(0)), computed as loop.c computes it."""
    x0, v0, a0, _ = Reference.sine(0.04, 0.5)(0.0)
    f0 = p.mass * a0 + p.damping * v0
    pneuctl.stiffness_band(x0, f0, p)
    k0 = Reference.sine(3000.0, 0.5, offset=8000.0)(0.0)[0]
    l_a, l_b = p.x_mid_a + x0, p.x_mid_b - x0
    fp = f0 + p.p_atm * p.area_rod
    y = (k0 / p.polytropic_n - fp / l_a) / (1.0 / l_a + 1.0 / l_b)
    return x0, v0, (fp + y) / p.area_a, y / p.area_b


def python_trace(ctrl: pneuctl.SlidingModeController, duration: float) -> np.ndarray:
    p = pneuctl.ActuatorParams()
    r = pneuctl.simulate(p, ctrl, duration=duration, x_ref=Reference.sine(0.04, 0.5),
                         k_ref=Reference.sine(3000.0, 0.5, offset=8000.0), state=fig4_start(p),
                         sensors=pneuctl.Sensors(**BENCH), valve_time_constant=1.6e-3)
    return np.column_stack([np.asarray(getattr(r, c), dtype=float) for c in COLUMNS])


def c_trace(exe: Path, tmp: Path, duration: float, *extra: str) -> np.ndarray:
    out = tmp / "trace.bin"
    subprocess.run([str(exe), str(out), repr(duration), *extra], check=True, capture_output=True, text=True)
    return np.fromfile(out, dtype=np.float64).reshape(-1, len(COLUMNS))


def assert_bitwise(c: np.ndarray, py: np.ndarray) -> None:
    assert c.shape == py.shape
    for j, name in enumerate(COLUMNS):
        diff = np.flatnonzero(c[:, j].view(np.uint64) != py[:, j].view(np.uint64))
        if diff.size:
            i = diff[0]
            pytest.fail(f"{name} differs first at sample {i}: C {c[i, j]!r}, Python {py[i, j]!r}")


def test_the_c_loop_is_pneuctl_simulate_bitwise(loop: Path, tmp_path: Path) -> None:
    """examples/c/loop.c, 2 s of Fig. 4 at 1 kHz through noisy sensors: every column equals simulate's."""
    c = c_trace(loop, tmp_path, 2.0)
    py = python_trace(pneuctl.SlidingModeController(pneuctl.ActuatorParams()), 2.0)
    assert len(c) == 2000
    assert_bitwise(c, py)
    assert np.ptp(c[:, COLUMNS.index("x")]) > 0.05, "the loop tracked the 40 mm sine"


def test_a_controller_pickled_in_python_continues_in_c(loop: Path, tmp_path: Path) -> None:
    """A tuned controller's pickle bytes, loaded by the C loop: its trace is simulate's with that controller
    (and not the default controller's)."""
    tuned = pneuctl.SlidingModeController(pneuctl.ActuatorParams(), k=(8e3, 3e5), phi=(6.0, 800.0))
    _, (name, snapshot) = tuned.__reduce__()
    assert name == "SlidingModeController"
    (tmp_path / "ctrl.bin").write_bytes(snapshot)
    c = c_trace(loop, tmp_path, 0.5, str(tmp_path / "ctrl.bin"))
    assert_bitwise(c, python_trace(tuned, 0.5))
    default = python_trace(pneuctl.SlidingModeController(pneuctl.ActuatorParams()), 0.5)
    assert not np.array_equal(c, default), "the loaded gains changed nothing: the test would not see a wrong load"


def test_a_statically_linked_loop_gives_the_same_bytes(loop: Path, tmp_path: Path) -> None:
    exe = compile_c(EXAMPLES / "c" / "loop.c", tmp_path / "loop_static", static=True)
    assert_bitwise(c_trace(exe, tmp_path, 0.3), c_trace(loop, tmp_path, 0.3))


def test_the_no_malloc_example_matches_the_python_controller(tmp_path: Path) -> None:
    """examples/c/no_malloc.c (handles in static buffers): each sample's areas are Python's."""
    exe = compile_c(EXAMPLES / "c" / "no_malloc.c", tmp_path / "no_malloc")
    out = subprocess.run([str(exe), "300"], check=True, capture_output=True, text=True).stdout.split("\n")
    p = pneuctl.ActuatorParams()
    ctrl, outer = pneuctl.SlidingModeController(p), pneuctl.PositionController(p, lam=20.0)
    x_ref, k_ref = Reference.sine(0.04, 0.5), Reference.sine(3000.0, 0.5, offset=8000.0)
    for i in range(300):
        t = i * 1e-3
        r, kr = x_ref(t), k_ref(t)
        m = (0.9 * r[0], 0.9 * r[1], 3.8e5 + 2e4 * r[0] / 0.04, 3.4e5 - 2e4 * r[0] / 0.04)
        f_d, df_d = outer.step(m, *r)
        area = ctrl.step(m, f_d, df_d, kr[0], kr[1])
        assert [float.fromhex(v) for v in out[i].split()] == [t, *area], f"sample {i}"


# The message is read in the same printf as the failing call: the argument order is unspecified, and the
# pointer is the thread's fixed buffer (valid either way; printf runs after both).
ERRORS_C = r"""
#include <stdio.h>
#include "pneuctl.h"
int main(void) {
    PneuctlParams *p;
    PneuctlPosition *c;
    const char *names[] = {"mass"};
    const double values[] = {-3.0};
    printf("%d %s\n", pneuctl_params_new(names, values, 1, NULL, 0, &p), pneuctl_last_error_message());
    pneuctl_params_new(NULL, NULL, 0, NULL, 0, &p);
    printf("%d %s\n", pneuctl_position_new(p, -1.0, NULL, 0, &c), pneuctl_last_error_message());
    PneuctlState s = {0.0, 0.0, 3.0, 2.9e5};
    double f;
    printf("%d %s\n", pneuctl_force(p, &s, &f), pneuctl_last_error_message());
    printf("%d %s\n", pneuctl_force(NULL, &s, &f), pneuctl_last_error_message());
    printf("%d %s\n", pneuctl_force((const PneuctlParams *)&s, &s, &f), pneuctl_last_error_message());
    return pneuctl_params_destroy(p);
}
"""


def test_bad_input_in_c_gets_pythons_message(tmp_path: Path) -> None:
    """The status and the text of the C API's errors are Python's exception class and message."""
    (tmp_path / "errors.c").write_text(ERRORS_C)
    exe = compile_c(tmp_path / "errors.c", tmp_path / "errors")
    lines = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout.splitlines()
    status = [int(line.split(" ", 1)[0]) for line in lines]
    text = [line.split(" ", 1)[1] for line in lines]
    p = pneuctl.ActuatorParams()
    with pytest.raises(pneuctl.ParameterError) as e1:
        pneuctl.ActuatorParams(mass=-3.0)
    with pytest.raises(pneuctl.InputError) as e2:
        pneuctl.PositionController(p, lam=-1.0)
    with pytest.raises(pneuctl.InputError) as e3:
        pneuctl.force((0.0, 0.0, 3.0, 2.9e5), p)
    assert text[:3] == [str(e1.value), str(e2.value), str(e3.value)]
    # PNEUCTL_STATUS_INVALID_PARAMETER, _INVALID_ARGUMENT twice, _NULL_POINTER, _WRONG_HANDLE
    assert status == [3, 4, 4, 1, 2]
    assert "params is NULL" in text[3] and "not a live PneuctlParams" in text[4]


def test_pkg_config_finds_the_library(tmp_path: Path) -> None:
    pkg = shutil.which("pkg-config")
    if pkg is None:
        pytest.skip("no pkg-config on PATH")
    env = {"PKG_CONFIG_PATH": pneuctl.get_pkgconfig_dir(), "PATH": "/usr/bin:/bin"}
    flags = subprocess.run([pkg, "--cflags", "--libs", "pneuctl"], check=True, capture_output=True, text=True,
                           env=env).stdout.split()
    assert f"-I{pneuctl.get_include()}" in [f.replace("/lib/pkgconfig/../..", "") for f in flags]
    assert CC is not None
    exe = tmp_path / "loop_pc"
    subprocess.run([CC, "-std=c11", "-ffp-contract=off", str(EXAMPLES / "c" / "loop.c"), *flags, "-o", str(exe)],
                   check=True, capture_output=True, text=True)
    assert c_trace(exe, tmp_path, 0.01).shape == (10, len(COLUMNS))


def test_the_package_dirs_hold_what_they_say() -> None:
    assert (Path(pneuctl.get_include()) / "pneuctl.h").read_bytes() == (ROOT / "include" / "pneuctl.h").read_bytes()
    lib = Path(pneuctl.get_library_dir())
    assert (lib / "libpneuctl.so").is_file() and (lib / "libpneuctl.a").is_file()
    assert (Path(pneuctl.get_cmake_dir()) / "pneuctlConfig.cmake").is_file()
    assert (Path(pneuctl.get_pkgconfig_dir()) / "pneuctl.pc").is_file()


def test_the_cpp_ros2_control_shaped_example_builds_with_cmake_and_matches(loop: Path, tmp_path: Path) -> None:
    """examples/cpp (the RAII wrapper, an update() in ros2_control's shape), configured with
    find_package(pneuctl CONFIG) from pneuctl.get_cmake_dir(): its trace is loop.c's, shared and static."""
    cmake = shutil.which("cmake")
    if cmake is None or shutil.which("c++") is None:
        pytest.skip("no cmake or no C++ compiler on PATH (pip install cmake)")
    build = tmp_path / "build"
    prefix = f"-DCMAKE_PREFIX_PATH={pneuctl.get_cmake_dir()}"
    subprocess.run([cmake, "-S", str(EXAMPLES / "cpp"), "-B", str(build), prefix], check=True, capture_output=True,
                   text=True)
    subprocess.run([cmake, "--build", str(build)], check=True, capture_output=True, text=True)
    want = c_trace(loop, tmp_path, 0.5)
    for exe in ("update_loop", "update_loop_static"):
        assert_bitwise(c_trace(build / exe, tmp_path, 0.5), want)
