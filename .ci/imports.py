"""The import graph of the Python package and of the Rust core, and its circles.

    python .ci/imports.py            # print every circle; exit 1 if there is one
    python .ci/imports.py --graph    # print every edge too

Python (``python/pneuctl``): a node is a module file (``_core.pyi`` stands
for the compiled module); an edge A -> B is an import of B anywhere in A (at
the top or inside a function: a lazy import hides a circle, it does not
remove it), except under ``if TYPE_CHECKING:`` (annotations only, never
run). ``from package import name`` is an import of the submodule ``name``
when there is one, else of the package.

Layers: the library (every module outside ``pneuctl.studies``) imports
nothing from ``pneuctl.studies``, except ``pneuctl.cli`` (the top layer),
which may import a study inside a function (the command that runs it),
never at module level. The old paths of the moved studies
(``DEPRECATED``: thin modules forwarding to ``pneuctl.studies``) count as
studies.

Rust (``rust/core/src``): a node is a module file; an edge A -> B is a path
``crate::b::...``, ``super::...`` or ``self::...`` in A's code (``use`` lines
and paths in the code; doc comments and ``#[cfg(test)]`` modules left out)
that names module B or an item of it, B neither A's ancestor nor its
descendant (a module's files are one unit: a submodule reading its parent's
constants, or a parent calling its submodules, is no circle). Re-exports
(``pub use``) and ``mod`` declarations are structure, not use.

A circle is a strongly connected component of more than one node.
"""

from __future__ import annotations

import argparse
import ast
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "python" / "pneuctl"
CORE = ROOT / "rust" / "core" / "src"


# ---------------------------------------------------------------- Python
def _py_module(path: Path) -> str:
    rel = path.relative_to(PKG.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


#: The old paths of the moved studies, kept for one release (they forward to pneuctl.studies).
DEPRECATED = frozenset(f"pneuctl.{m}" for m in (
    "contact", "contact_analysis", "contact_plots", "fidelity", "robustness", "scenarios"))
#: The one library module that may import a study, inside a function.
TOP = "pneuctl.cli"


def _imports(tree: ast.AST, module: str, is_pkg: bool) -> list[tuple[str, bool]]:
    """(module named, whether at module level) for every import of a module, leaving out TYPE_CHECKING blocks.
    ``from X import a`` names ``X.a`` (a submodule, or the longest module prefix: X itself)."""
    found: list[tuple[str, bool]] = []
    package = module if is_pkg else module.rpartition(".")[0]

    def visit(node: ast.AST, top: bool) -> None:
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            for n in node.orelse:
                visit(n, top)
            return
        if isinstance(node, ast.Import):
            found.extend((a.name, top) for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                stem = ".".join(base + ([node.module] if node.module else []))
            else:
                stem = node.module or ""
            found.extend((f"{stem}.{a.name}", top) for a in node.names)
        inner = top and not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
        for child in ast.iter_child_nodes(node):
            visit(child, inner)

    visit(tree, True)
    return found


def _python_imports() -> dict[str, set[tuple[str, bool]]]:
    """Every module file's imports of our own modules: {module: {(target, at module level)}}."""
    files = {_py_module(p): p for p in PKG.rglob("*.py")}
    nodes = set(files) | {_py_module(p) for p in PKG.rglob("*.pyi") if _py_module(p) not in files}
    out: dict[str, set[tuple[str, bool]]] = {m: set() for m in nodes}
    for module, path in files.items():
        tree = ast.parse(path.read_text(), str(path))
        for name, top in _imports(tree, module, path.name == "__init__.py"):
            # the longest prefix that is one of our modules
            parts = name.split(".")
            while parts and ".".join(parts) not in nodes:
                parts.pop()
            target = ".".join(parts)
            if target and target != module:
                out[module].add((target, top))
    return out


def python_graph() -> dict[str, set[str]]:
    return {m: {t for t, _ in ts} for m, ts in _python_imports().items()}


def _is_study(module: str) -> bool:
    studies = "pneuctl.studies"
    return module == studies or module.startswith(studies + ".") or module in DEPRECATED


def python_layering() -> list[str]:
    """Library modules that import a study (``TOP`` may, inside a function)."""
    return [
        f"{m} imports {t}" + (" at module level" if top else "")
        for m, ts in sorted(_python_imports().items())
        if not _is_study(m)
        for t, top in sorted(ts)
        if _is_study(t) and (top or m != TOP)
    ]


# ---------------------------------------------------------------- Rust
def _rs_module(path: Path) -> str:
    parts = list(path.relative_to(CORE).with_suffix("").parts)
    if parts[-1] in ("mod", "lib"):
        parts.pop()
    return "::".join(["crate", *parts])


_TEST_MOD = re.compile(r"#\[cfg\(test\)\]\s*(pub(\(\w+\))?\s+)?mod\s+\w+\s*\{")


def _strip(text: str) -> str:
    """The code of a Rust file without comments, strings and test modules."""
    text = re.sub(r"//[^\n]*", "", text)
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    text = re.sub(r'"(\\.|[^"\\])*"', '""', text)
    while m := _TEST_MOD.search(text):
        depth, i = 1, m.end()
        while depth and i < len(text):
            depth += {"{": 1, "}": -1}.get(text[i], 0)
            i += 1
        text = text[: m.start()] + text[i:]
    # structure, not use
    text = re.sub(r"\bpub(\([^)]*\))?\s+use\s[^;]*;", "", text)
    return re.sub(r"\b(pub(\([^)]*\))?\s+)?mod\s+\w+\s*;", "", text)


def _paths(code: str) -> list[list[str]]:
    """Every path that starts at crate/super/self, expanded through use-groups."""
    out: list[list[str]] = []

    def expand(prefix: list[str], body: str) -> None:
        # split a use tree's top-level comma list
        depth, start, items = 0, 0, []
        for i, ch in enumerate(body):
            if ch == "{":
                depth += 1
            elif ch == "}":
                depth -= 1
            elif ch == "," and depth == 0:
                items.append(body[start:i])
                start = i + 1
        items.append(body[start:])
        for item in (s.strip() for s in items):
            if not item:
                continue
            m = re.match(r"^([\w:]*?)(::)?\{(.*)\}$", item, re.S)
            if m:
                head = [p for p in m.group(1).split("::") if p]
                expand(prefix + head, m.group(3))
            else:
                out.append(prefix + [p for p in re.split(r"\s+as\s+", item)[0].split("::") if p])

    for m in re.finditer(r"\buse\s+([^;]*);", code):
        expand([], m.group(1))
    code = re.sub(r"\buse\s+[^;]*;", "", code)
    out.extend(m.group(0).split("::") for m in re.finditer(r"\b(?:crate|super|self)(?:::\w+)+", code))
    return [p for p in out if p and p[0] in ("crate", "super", "self")]


def rust_graph() -> dict[str, set[str]]:
    files = {_rs_module(p): p for p in CORE.rglob("*.rs")}
    graph: dict[str, set[str]] = {m: set() for m in files}
    for module, path in files.items():
        own = module.split("::")
        for p in _paths(_strip(path.read_text())):
            if p[0] == "crate":
                full = p
            else:
                # self:: is the module, each super:: one level up
                base, p = own, p[1:] if p[0] == "self" else p
                while p and p[0] == "super":
                    base, p = base[:-1], p[1:]
                full = base + p
            while full and "::".join(full) not in files:
                full = full[:-1]
            target = "::".join(full)
            if not target or target == module:
                continue
            # ancestors and descendants are one unit with the module
            if module.startswith(target + "::") or target.startswith(module + "::") or target == "crate":
                continue
            graph[module].add(target)
    return graph


# ---------------------------------------------------------------- circles
def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one node (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = [0]
    sys.setrecursionlimit(10_000)

    def strong(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            strong(v)
    return sorted(out)


def _edges_in(graph: dict[str, set[str]], comp: list[str]) -> list[str]:
    s = set(comp)
    return [f"{a} -> {b}" for a in comp for b in sorted(graph[a]) if b in s]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--graph", action="store_true", help="print every edge")
    args = ap.parse_args()
    bad = 0
    for name, graph in (("python/pneuctl", python_graph()), ("rust/core/src", rust_graph())):
        if args.graph:
            for a in sorted(graph):
                for b in sorted(graph[a]):
                    print(f"{name}: {a} -> {b}")
        found = circles(graph)
        for comp in found:
            print(f"{name}: circle of {len(comp)}: " + ", ".join(comp))
            for e in _edges_in(graph, comp):
                print(f"    {e}")
        print(f"{name}: {len(graph)} modules, {sum(map(len, graph.values()))} edges, {len(found)} circles")
        bad += len(found)
        if name == "python/pneuctl":
            for line in python_layering():
                print(f"{name}: the library imports a study: {line}")
                bad += 1
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
