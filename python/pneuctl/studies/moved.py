"""The old import paths of the studies (``pneuctl.contact``,
``pneuctl.scenarios`` ...), kept for one release: each is a thin module
whose names resolve, through :func:`forward`, to the modules the study
moved to, with a :class:`DeprecationWarning` naming the new path."""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping, Sequence
from types import ModuleType
from typing import Any

__all__ = ["forward", "warn_moved"]


def warn_moved(old: str, new: str, stacklevel: int = 2) -> None:
    """Warn that ``old`` (a module or one of its names) is now ``new``."""
    warnings.warn(f"{old} moved to {new} ({old} is removed in the next release)",
                  DeprecationWarning, stacklevel=stacklevel + 1)


def forward(old: str, new: Sequence[ModuleType], renames: Mapping[str, str] | None = None
            ) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """A module ``__getattr__`` and ``__dir__`` for the old module ``old``:
    a name is looked up in the ``new`` modules in order (``renames`` maps an
    old name to its new one), and each lookup warns with the new path."""
    renames = dict(renames or {})

    def __getattr__(name: str) -> Any:
        target = renames.get(name, name)
        for module in new:
            if hasattr(module, target):
                warn_moved(f"{old}.{name}", f"{module.__name__}.{target}")
                return getattr(module, target)
        raise AttributeError(f"module {old!r} has no attribute {name!r}")

    def __dir__() -> list[str]:
        return sorted({n for m in new for n in dir(m)} | set(renames))

    return __getattr__, __dir__
