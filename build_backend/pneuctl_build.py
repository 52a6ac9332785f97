"""The package's PEP 517 backend: maturin's, after building the C library.

Before maturin builds the extension, ``cargo build -p pneuctl-capi`` builds
``libpneuctl`` with the same profile and target directory (so the core's
compiled crates are shared, as far as cargo allows), and the library, the
header and a CMake package config and pkg-config file are staged into
``python/pneuctl/_capi/``; maturin then packs them with the Python sources
(and an editable install finds them in place). ``pneuctl.get_include()``
and its siblings (``pneuctl/native.py``) point there.

Run as a script (``python build_backend/pneuctl_build.py [--profile P]
[--target-dir D] [--target T] [--cargo CMD]``) it builds and stages only:
``.ci/wheel`` does that with ``cargo zigbuild`` for the portable wheel.
"""

from __future__ import annotations

import argparse
import os
import shlex
import shutil
import subprocess
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover (the build-system requires tomli there)
    import tomli as tomllib

# maturin's hooks that this backend passes through unchanged (PEP 562: looked
# up when a frontend asks, so that the script mode needs no maturin).
_PASSED = frozenset({
    "build_sdist",
    "get_requires_for_build_editable",
    "get_requires_for_build_sdist",
    "get_requires_for_build_wheel",
    "prepare_metadata_for_build_editable",
    "prepare_metadata_for_build_wheel",
})


def __getattr__(name: str) -> Any:
    if name in _PASSED:
        import maturin

        return getattr(maturin, name)
    raise AttributeError(name)


ROOT = Path(__file__).resolve().parent.parent
STAGE = ROOT / "python" / "pneuctl" / "_capi"
HEADER = ROOT / "include" / "pneuctl.h"
MUJOCO_STAGE = ROOT / "python" / "pneuctl" / "_mujoco"
MUJOCO_PLUGIN = "libpneuctl_mujoco.so"

CMAKE_CONFIG = """\
# pneuctl's CMake package config: find_package(pneuctl CONFIG) with
# CMAKE_PREFIX_PATH=$(python -c "import pneuctl; print(pneuctl.get_cmake_dir())").
# Targets: pneuctl::pneuctl (the shared library), pneuctl::pneuctl_static.
get_filename_component(_pneuctl_prefix "${CMAKE_CURRENT_LIST_DIR}/../../.." ABSOLUTE)
set(pneuctl_INCLUDE_DIRS "${_pneuctl_prefix}/include")
set(pneuctl_LIBRARY "${_pneuctl_prefix}/lib/libpneuctl.so")
if(NOT TARGET pneuctl::pneuctl)
  add_library(pneuctl::pneuctl SHARED IMPORTED)
  set_target_properties(pneuctl::pneuctl PROPERTIES
    IMPORTED_LOCATION "${_pneuctl_prefix}/lib/libpneuctl.so"
    IMPORTED_NO_SONAME TRUE
    INTERFACE_INCLUDE_DIRECTORIES "${_pneuctl_prefix}/include")
  add_library(pneuctl::pneuctl_static STATIC IMPORTED)
  set_target_properties(pneuctl::pneuctl_static PROPERTIES
    IMPORTED_LOCATION "${_pneuctl_prefix}/lib/libpneuctl.a"
    INTERFACE_INCLUDE_DIRECTORIES "${_pneuctl_prefix}/include"
    INTERFACE_LINK_LIBRARIES "@STATIC_LIBS@")
endif()
set(pneuctl_LIBRARIES pneuctl::pneuctl)
set(pneuctl_FOUND TRUE)
"""

CMAKE_VERSION = """\
set(PACKAGE_VERSION "@VERSION@")
if(PACKAGE_FIND_VERSION VERSION_GREATER PACKAGE_VERSION)
  set(PACKAGE_VERSION_COMPATIBLE FALSE)
else()
  set(PACKAGE_VERSION_COMPATIBLE TRUE)
  if(PACKAGE_FIND_VERSION STREQUAL PACKAGE_VERSION)
    set(PACKAGE_VERSION_EXACT TRUE)
  endif()
endif()
"""

PKGCONFIG = """\
prefix=${pcfiledir}/../..
includedir=${prefix}/include
libdir=${prefix}/lib

Name: pneuctl
Description: Independent force and stiffness control of pneumatic actuators (C API)
Version: @VERSION@
Cflags: -I${includedir}
Libs: -L${libdir} -Wl,-rpath,${libdir} -lpneuctl
Libs.private: @STATIC_FLAGS@
"""

# What a Rust staticlib needs from the system on Linux (rustc
# --print native-static-libs for x86_64-unknown-linux-gnu).
STATIC_LIBS = ["gcc_s", "util", "rt", "pthread", "m", "dl", "c"]


def version() -> str:
    with open(ROOT / "Cargo.toml", "rb") as f:
        return str(tomllib.load(f)["workspace"]["package"]["version"])


def _profile_and_target_dir(args: list[str]) -> tuple[str, Path]:
    """The cargo profile and target directory maturin builds with, from its arguments."""
    with open(ROOT / "pyproject.toml", "rb") as f:
        profile = str(tomllib.load(f).get("tool", {}).get("maturin", {}).get("profile", "release"))
    target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    it = iter(args)
    for a in it:
        if a == "--release" or a == "-r":
            profile = "release"
        elif a == "--profile":
            profile = next(it, profile)
        elif a.startswith("--profile="):
            profile = a.split("=", 1)[1]
        elif a == "--target-dir":
            target = Path(next(it, str(target)))
        elif a.startswith("--target-dir="):
            target = Path(a.split("=", 1)[1])
    return profile, target


def build(profile: str, target_dir: Path, cargo: list[str] | None = None, triple: str | None = None) -> Path:
    """``cargo build -p pneuctl-capi``; returns the directory holding the libraries."""
    # pneuctl-mujoco: the MuJoCo actuator plugin (its MuJoCo headers are vendored in rust/mujoco/vendor).
    cmd = [*(cargo or ["cargo", "build"]), "-p", "pneuctl-capi", "-p", "pneuctl-mujoco", "--profile", profile,
           "--target-dir", str(target_dir), "--manifest-path", str(ROOT / "Cargo.toml")]
    if triple:
        cmd += ["--target", triple]
    print("pneuctl_build: " + shlex.join(cmd), file=sys.stderr, flush=True)
    subprocess.run(cmd, check=True)
    out = target_dir
    if triple:
        # cargo zigbuild's "x86_64-unknown-linux-gnu.2.17" names the glibc: the directory has the plain triple.
        out = out / triple.split(".")[0]
    return out / ("debug" if profile == "dev" else profile)


def stage(lib_dir: Path, dest: Path = STAGE) -> Path:
    """Copy the libraries and the header into ``dest`` and write the CMake and pkg-config files there."""
    if dest.exists():
        shutil.rmtree(dest)
    (dest / "include").mkdir(parents=True)
    lib = dest / "lib"
    (lib / "cmake" / "pneuctl").mkdir(parents=True)
    (lib / "pkgconfig").mkdir()
    shutil.copy2(HEADER, dest / "include" / "pneuctl.h")
    for name in ("libpneuctl.so", "libpneuctl.a"):
        shutil.copy2(lib_dir / name, lib / name)
    v = version()
    (lib / "cmake" / "pneuctl" / "pneuctlConfig.cmake").write_text(
        CMAKE_CONFIG.replace("@STATIC_LIBS@", ";".join(STATIC_LIBS)))
    (lib / "cmake" / "pneuctl" / "pneuctlConfigVersion.cmake").write_text(CMAKE_VERSION.replace("@VERSION@", v))
    (lib / "pkgconfig" / "pneuctl.pc").write_text(
        PKGCONFIG.replace("@VERSION@", v).replace("@STATIC_FLAGS@", " ".join(f"-l{n}" for n in STATIC_LIBS)))
    stage_mujoco(lib_dir)
    return dest


def stage_mujoco(lib_dir: Path, dest: Path = MUJOCO_STAGE) -> Path:
    """Copy the MuJoCo plugin library into ``dest`` (``pneuctl/_mujoco/``: ``pneuctl.mujoco.load_plugin`` loads it)."""
    if dest.exists():
        shutil.rmtree(dest)
    dest.mkdir(parents=True)
    shutil.copy2(lib_dir / MUJOCO_PLUGIN, dest / MUJOCO_PLUGIN)
    return dest


def _prepare(config_settings: Mapping[str, Any] | None) -> None:
    import maturin

    profile, target_dir = _profile_and_target_dir(maturin.get_maturin_pep517_args(config_settings))
    stage(build(profile, target_dir))


def build_wheel(wheel_directory: str, config_settings: Mapping[str, Any] | None = None,
                metadata_directory: str | None = None) -> str:
    """PEP 517: the C library staged, then maturin's wheel."""
    import maturin

    _prepare(config_settings)
    return str(maturin.build_wheel(wheel_directory, config_settings, metadata_directory))


def build_editable(wheel_directory: str, config_settings: Mapping[str, Any] | None = None,
                   metadata_directory: str | None = None) -> str:
    """PEP 660: the C library staged in the source tree, then maturin's editable wheel."""
    import maturin

    _prepare(config_settings)
    return str(maturin.build_editable(wheel_directory, config_settings, metadata_directory))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Build libpneuctl and stage it into python/pneuctl/_capi/.")
    ap.add_argument("--profile", default="release")
    ap.add_argument("--target-dir", type=Path, default=Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target")))
    ap.add_argument("--target", default=None, help="a target triple (cargo zigbuild: with a glibc suffix)")
    ap.add_argument("--cargo", default="cargo build", help="the build command (e.g. 'cargo zigbuild')")
    a = ap.parse_args(argv)
    print(stage(build(a.profile, a.target_dir, shlex.split(a.cargo), a.target)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
