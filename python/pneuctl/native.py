"""Where the C/C++ package inside the installed pneuctl lives (numpy's
``get_include()`` habit): the header ``pneuctl.h``, the libraries
``libpneuctl.so`` and ``libpneuctl.a``, a CMake package config and a
pkg-config file, built from the same Rust code as the extension.

    cc loop.c -I"$(python -c 'import pneuctl; print(pneuctl.get_include())')" \\
       -L"$LIB" -lpneuctl -Wl,-rpath,"$LIB"   # LIB=$(python -c '...get_library_dir()')
    cmake -DCMAKE_PREFIX_PATH="$(python -c 'import pneuctl; print(pneuctl.get_cmake_dir())')" ..
    PKG_CONFIG_PATH="$(python -c 'import pneuctl; print(pneuctl.get_pkgconfig_dir())')" \\
        pkg-config --cflags --libs pneuctl

See ``docs/deploy.md``.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["get_cmake_dir", "get_include", "get_library_dir", "get_pkgconfig_dir"]

_ROOT = Path(__file__).resolve().parent / "_capi"


def _dir(*parts: str) -> str:
    d = _ROOT.joinpath(*parts)
    if not d.is_dir():
        raise FileNotFoundError(
            f"{d} does not exist: this pneuctl was installed without its C package (build it with "
            f"`pip install .` from the source tree, or `python build_backend/pneuctl_build.py`)"
        )
    return str(d)


def get_include() -> str:
    """The directory holding ``pneuctl.h`` (for ``-I``)."""
    return _dir("include")


def get_library_dir() -> str:
    """The directory holding ``libpneuctl.so`` and ``libpneuctl.a`` (for ``-L`` and an rpath)."""
    return _dir("lib")


def get_cmake_dir() -> str:
    """The directory holding ``pneuctlConfig.cmake``: give it to CMake as
    ``-DCMAKE_PREFIX_PATH`` (or ``-Dpneuctl_DIR``) for ``find_package(pneuctl CONFIG)``."""
    return _dir("lib", "cmake", "pneuctl")


def get_pkgconfig_dir() -> str:
    """The directory holding ``pneuctl.pc`` (for ``PKG_CONFIG_PATH``)."""
    return _dir("lib", "pkgconfig")
