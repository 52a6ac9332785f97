"""The documentation site's code runs, its API page covers the package, and
(with the docs extra installed) the site builds with ``--strict``.

Every ```python block of ``docs/*.md`` runs here, in page order, the blocks
of one page sharing one namespace, in a temporary directory. Snippet lines
(``--8<-- "README.md:quickstart"``, pymdownx.snippets) are expanded first,
as the site build expands them, so an included block runs too.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import pneuctl

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGES = sorted(DOCS.glob("*.md"))
SNIPPET = re.compile(r'^[ \t]*--8<--[ \t]+"([^"]+)"[ \t]*$', re.M)
BLOCK = re.compile(r"^```python\n(.*?)^```[ \t]*$", re.S | re.M)
API_ENTRY = re.compile(r"^:::[ \t]+pneuctl\.(\S+)[ \t]*$", re.M)


def expand_snippets(text: str) -> str:
    """Replace each ``--8<-- "path[:section]"`` line by that file (or the
    part of it between ``--8<-- [start:section]`` and ``[end:section]``)."""

    def include(m: re.Match[str]) -> str:
        path, _, section = m.group(1).partition(":")
        body = (ROOT / path).read_text()
        if not section:
            return body
        start = re.search(rf"^.*--8<-- \[start:{re.escape(section)}\].*\n", body, re.M)
        end = re.search(rf"^.*--8<-- \[end:{re.escape(section)}\].*$", body, re.M)
        assert start and end and start.end() <= end.start(), f"section {section!r} not found in {path}"
        return body[start.end():end.start()]

    return SNIPPET.sub(include, text)


def python_blocks(page: Path) -> list[str]:
    return BLOCK.findall(expand_snippets(page.read_text()))


def test_pages_have_code() -> None:
    blocks = {p.name: len(python_blocks(p)) for p in PAGES}
    # The pages that promise runnable code have it (a broken pattern would find none and pass everything).
    for name in ("index.md", "model.md", "controllers.md", "tutorial.md", "experiments.md"):
        assert blocks.get(name, 0) > 0, blocks
    assert "api.md" in blocks


def test_snippet_expansion_includes_the_readme_quick_start() -> None:
    index = expand_snippets((DOCS / "index.md").read_text())
    assert "--8<--" not in index
    assert "pc.simulate_batch(" in index


@pytest.mark.parametrize("page", [p for p in PAGES if python_blocks(p)], ids=lambda p: p.name)
def test_page_code_runs(page: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)  # blocks may write files (a figure)
    namespace: dict[str, object] = {"__name__": f"docs.{page.stem}"}
    for i, code in enumerate(python_blocks(page)):
        exec(compile(code, f"{page.relative_to(ROOT)} (python block {i + 1})", "exec"), namespace)


#: The modules the API page documents by a members list (``::: pneuctl.gym``).
MODULE_ENTRIES = ("plotting", "studies.scenarios", "studies.reproduce", "studies.bench", "studies.contact", "gym",
                  "interop", "mujoco")
#: Modules every one of whose public names (``__all__``) the page lists.
WHOLE_MODULES = ("gym", "interop", "mujoco")


def documented_members(module: str) -> list[str]:
    """The ``members: [...]`` list of api.md's ``::: pneuctl.<module>`` entry."""
    m = re.search(rf"^:::[ \t]+pneuctl\.{module}[ \t]*\n(?:[ \t]+.*\n)*?[ \t]+members:[ \t]*\[([^\]]*)\]",
                  (DOCS / "api.md").read_text(), re.M)
    assert m, f"api.md has no members list for pneuctl.{module}"
    return [n.strip() for n in m.group(1).split(",") if n.strip()]


@pytest.mark.parametrize("module", WHOLE_MODULES)
def test_api_page_lists_every_public_name_of_gym_interop_and_mujoco(module: str) -> None:
    import importlib

    if module != "mujoco":  # pneuctl.mujoco imports without its extra (it raises on use)
        pytest.importorskip({"gym": "gymnasium", "interop": "control"}[module])
    exported = importlib.import_module(f"pneuctl.{module}").__all__
    assert sorted(documented_members(module)) == sorted(exported)


def test_api_page_names_every_public_name_and_nothing_else() -> None:
    entries = API_ENTRY.findall((DOCS / "api.md").read_text())
    # Entries of the pure-Python modules (pneuctl.plotting.plot_result,
    # pneuctl.studies.bench with a members list) name what those modules export.
    import importlib

    for e in (e for e in entries if "." in e or e in MODULE_ENTRIES):
        mod, name = (e, "") if e in MODULE_ENTRIES else (e.rpartition(".")[0], e.rpartition(".")[2])
        m = importlib.import_module(f"pneuctl.{mod}")
        assert not name or name in m.__all__, f"api.md documents {e}, which pneuctl.{mod} does not export"
    named = [e for e in entries if "." not in e and e not in MODULE_ENTRIES]
    assert len(named) == len(set(named)), f"named twice: {sorted({n for n in named if named.count(n) > 1})}"
    missing = sorted(set(pneuctl.__all__) - set(named))
    unknown = sorted(n for n in named if n not in pneuctl.__all__ or not hasattr(pneuctl, n))
    assert not missing, f"api.md does not document {missing}"
    assert not unknown, f"api.md documents names pneuctl does not export: {unknown}"


def test_site_builds_strict(tmp_path: Path) -> None:
    for module in ("mkdocs", "material", "mkdocstrings", "mkdocstrings_handlers.python"):
        pytest.importorskip(module, reason='the docs extra is not installed (pip install ".[docs]")')
    site = tmp_path / "site"
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    r = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)],
                       cwd=ROOT, env=env, capture_output=True, text=True, timeout=600, check=False)
    assert r.returncode == 0, r.stdout + r.stderr
    api = (site / "api" / "index.html").read_text()
    for name in pneuctl.__all__:
        assert f'id="pneuctl.{name}"' in api, f"{name} has no entry in the built API page"
    for module in WHOLE_MODULES:
        for name in documented_members(module):
            assert f'id="pneuctl.{module}.{name}"' in api, f"pneuctl.{module}.{name} has no entry in the API page"
    # A docstring composed from shared parts (docs/griffe_composed_docs.py) is shown whole.
    assert "The cylinder driven through its two 3-way valves" in api and "Options (keywords; SI units)" in api
    # Docstrings and constructor signatures come from the stub of the compiled module.
    assert "Advance <code>n</code> RK4 steps with the valve areas and load held" in api
    text = re.sub(r"<[^>]+>", "", api)
    assert re.search(r"Plant\(\s*params: ActuatorParams,\s*dt: float = 0\.0001,\s*state", text), "no Plant signature"
    # Every equation became math for MathJax: a display block that markdown
    # swallowed into a paragraph (no blank line around it) would show as raw TeX.
    for page in PAGES:
        prose = re.sub(r"^```.*?^```", "", page.read_text(), flags=re.S | re.M)
        html = (site / ("" if page.stem == "index" else page.stem) / "index.html").read_text()
        display = len(re.findall(r"^\\\[", prose, re.M))
        inline = prose.count("\\(")
        assert html.count('<div class="arithmatex">') == display, f"{page.name}: display math lost"
        assert html.count('<span class="arithmatex">') == inline, f"{page.name}: inline math lost"
