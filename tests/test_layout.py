"""The house: the library apart from the studies, the studies' old import
paths (deprecated, still working), one progress printer, reports that keep
their method under ``python -OO``, and the import checker (issue 22)."""

from __future__ import annotations

import ast
import importlib
import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: Old path -> (a name there, the module it moved to).
OLD_PATHS = {
    "pneuctl.contact": ("ContactSetup", "pneuctl.studies.bench"),
    "pneuctl.contact_analysis": ("predict", "pneuctl.studies.contact.analysis"),
    "pneuctl.contact_plots": ("plot_all", "pneuctl.studies.contact.plots"),
    "pneuctl.scenarios": ("reproduce", "pneuctl.studies.reproduce"),
    "pneuctl.fidelity": ("run_study", "pneuctl.studies.fidelity"),
    "pneuctl.robustness": ("make_executor", "pneuctl.studies.robustness"),
}


def _checker():  # the CI script, loaded as a module
    spec = importlib.util.spec_from_file_location("ci_imports", ROOT / ".ci" / "imports.py")
    assert spec and spec.loader
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("old", sorted(OLD_PATHS))
def test_an_old_path_still_works_and_warns_with_the_new_one(old: str) -> None:
    name, new = OLD_PATHS[old]
    mod = importlib.import_module(old)
    with pytest.warns(DeprecationWarning, match=rf"{old}\.{name} moved to {new}\.{name}"):
        got = getattr(mod, name)
    assert got is getattr(importlib.import_module(new), name)
    for n in mod.__all__:  # every public name of the old module still resolves, and warns
        with pytest.warns(DeprecationWarning, match=rf"{old}\.{n} moved to pneuctl\.studies\."):
            getattr(mod, n)
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        mod.nope  # noqa: B018


def test_an_old_private_helper_resolves_to_its_public_name() -> None:
    import pneuctl.contact
    from pneuctl.studies.bench import stiffness_tag
    from pneuctl.studies.contact.experiments import cell_summary

    with pytest.warns(DeprecationWarning, match="stiffness_tag"):
        assert pneuctl.contact._stiffness_tag is stiffness_tag
    with pytest.warns(DeprecationWarning, match="cell_summary"):
        assert pneuctl.contact._cell is cell_summary


def test_the_old_analysis_command_still_runs() -> None:
    out = subprocess.run([sys.executable, "-m", "pneuctl.contact_analysis", "--help"], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "Validate the linear contact model" in out.stdout
    assert "DeprecationWarning" in out.stderr and "pneuctl.studies.contact.analysis" in out.stderr


def test_importing_the_library_loads_no_study() -> None:
    code = ("import sys, pneuctl, pneuctl.cli, pneuctl.sweep, pneuctl.plotting, pneuctl.physics; "
            "print(sorted(m for m in sys.modules if m.startswith('pneuctl.studies')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True)
    assert out.stdout.strip() == "[]"


def test_the_library_imports_no_study_and_the_studies_have_no_circle() -> None:
    ci = _checker()
    assert ci.python_layering() == []
    for comp in ci.circles(ci.python_graph()):
        assert not any(m.startswith(("pneuctl.studies", "pneuctl.gym")) or m in ci.DEPRECATED
                       or m in ("pneuctl", "pneuctl.cli") for m in comp), comp


def test_the_checker_tells_module_level_imports_from_lazy_ones() -> None:
    ci = _checker()
    tree = ast.parse("from . import _core\nfrom .sim import SimResult\nif TYPE_CHECKING:\n    from .gym import x\n"
                     "def f():\n    from .studies import bench\nclass C:\n    from . import physics\n")
    found = ci._imports(tree, "pneuctl.cli", False)
    assert ("pneuctl._core", True) in found  # a submodule, not the package's __init__
    assert ("pneuctl.sim.SimResult", True) in found
    assert ("pneuctl.studies.bench", False) in found
    assert ("pneuctl.physics", True) in found  # a class body runs at import
    assert not any(n.startswith("pneuctl.gym") for n, _ in found)


def test_one_progress_printer(capsys: pytest.CaptureFixture[str]) -> None:
    from pneuctl.studies.harness import Progress

    p = Progress(quiet=False)
    p.say("contact study: 2 walls")
    runs = p.phase("ablation")
    runs(1, 3)  # the first line of a phase always shows
    runs(2, 3)  # within 5 s of it: not shown
    runs(3, 3)  # the last always shows
    lines = capsys.readouterr().err.splitlines()
    assert lines[0] == "contact study: 2 walls"
    assert [ln.split(",")[0] for ln in lines[1:]] == ["  ablation: 1/3 runs", "  ablation: 3/3 runs"]
    assert all(ln.endswith(" s)") and "(study " in ln for ln in lines[1:])
    q = Progress(quiet=True)
    q.say("x")
    q.phase("y")(1, 1)
    assert capsys.readouterr().err == ""


def test_a_report_keeps_its_method_under_python_OO() -> None:
    """python -OO empties docstrings; the reports' method text is a module-level string."""
    code = ("from pneuctl.studies import robustness as rb\n"
            "assert rb.__doc__ is None\n"
            "md = rb.report(rb.run_study(10, quiet=True))\n"
            "method = md.split('## Method', 1)[1]\n"
            "assert 'Sensitivity: for every metric' in method, method[:200]\n"
            "from pneuctl.studies.contact.report import METHOD\n"
            "assert 'Contenders (every one on the same plant' in METHOD\n")
    out = subprocess.run([sys.executable, "-OO", "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr


def test_the_commands_help_works_under_python_OO() -> None:
    for cmd in ("contact", "reproduce", "robustness"):
        out = subprocess.run([sys.executable, "-OO", "-m", "pneuctl.cli", cmd, "--help"], capture_output=True,
                             text=True, timeout=60)
        assert out.returncode == 0 and "--out" in out.stdout, out.stderr


def test_the_contact_study_runs_without_scipy(tmp_path: Path) -> None:
    """scipy (the analysis extra) is optional: without it the study runs and
    writes its report, without the analysis section and the noise floors."""
    code = ("import sys\n"
            "sys.modules['scipy'] = sys.modules['scipy.linalg'] = None  # import scipy now raises ImportError\n"
            "from pneuctl.studies.contact.report import write_study\n"
            f"s = write_study({str(tmp_path)!r}, quick=True, quiet=True, plots=False, k_envs=[1e5], seeds=1)\n"
            "assert 'analysis' not in s, sorted(s)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    md = (tmp_path / "contact.md").read_text()
    assert "## Ablation" in md and "## Analysis" not in md
