"""Griffe extension for the API reference: read a class docstring composed
as ``__doc__ = "..." + SHARED`` (a literal joined with module-level
string constants).

The gym environments share one long options section (``_OPTIONS_DOC`` in
``pneuctl.gym.envs``), which ``help()`` shows on each; griffe reads the
source without running it and sees no docstring there. This evaluates such
an assignment: string literals and the names of the module's string
constants joined with ``+``, nothing else.
"""

from __future__ import annotations

import ast
import inspect
from typing import Any

import griffe


def _value(node: ast.expr, module: griffe.Module) -> str | None:
    """The string ``node`` spells, or None when it is anything else."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    if isinstance(node, ast.Name):
        attr = module.members.get(node.id)
        if isinstance(attr, griffe.Attribute) and attr.value is not None:
            try:
                text = ast.literal_eval(str(attr.value))
            except (ValueError, SyntaxError):
                return None
            return text if isinstance(text, str) else None
        return None
    if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Add):
        left, right = _value(node.left, module), _value(node.right, module)
        return None if left is None or right is None else left + right
    return None


class ComposedDocs(griffe.Extension):
    def on_class_members(self, *, cls: griffe.Class, **kwargs: Any) -> None:
        doc = cls.members.get("__doc__")
        if cls.docstring is not None or not isinstance(doc, griffe.Attribute) or doc.value is None:
            return
        text = _value(ast.parse(str(doc.value), mode="eval").body, cls.module)
        if text is not None:
            cls.docstring = griffe.Docstring(inspect.cleandoc(text), lineno=doc.lineno, parent=cls)
