"""The library code the chapters show (``literalinclude`` with ``:pyobject:``) is code, not docstring.

A chapter shows a function of lqrlib with ``:pyobject:`` and a ``:lines:``
range that skips its docstring. When a docstring grows or shrinks, the range
would silently show the wrong lines; this test recomputes each excerpt as
Sphinx does and checks that it is not empty and holds no docstring line.
"""

from __future__ import annotations

import ast
import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BLOCK = re.compile(r"```\{literalinclude\}\s+(\S+)\n((?::[\w-]+:.*\n)*)```")


def _excerpts():
    for nb in sorted((ROOT / "book").glob("*.ipynb")):
        for cell in json.loads(nb.read_text())["cells"]:
            if cell["cell_type"] != "markdown":
                continue
            for path, opts in BLOCK.findall("".join(cell["source"])):
                options = dict(re.findall(r":([\w-]+):\s*(.*)", opts))
                if "pyobject" in options:
                    yield pytest.param(nb.name, path, options, id=f"{nb.stem}:{options['pyobject']}")


def _object(tree, dotted):
    node = tree
    for name in dotted.split("."):
        node = next(n for n in node.body if isinstance(n, (ast.FunctionDef, ast.ClassDef)) and n.name == name)
    return node


def _selected(spec, count):
    lines = []
    for part in spec.split(","):
        lo, _, hi = part.partition("-")
        lo = int(lo)
        hi = lo if not _ else (int(hi) if hi else count)
        lines.extend(range(lo, hi + 1))
    return lines


@pytest.mark.parametrize("notebook, path, options", list(_excerpts()))
def test_excerpt_shows_code_without_its_docstring(notebook, path, options):
    source = (ROOT / "book" / path).resolve()
    node = _object(ast.parse(source.read_text()), options["pyobject"])
    count = node.end_lineno - node.lineno + 1
    doc = node.body[0]
    has_doc = isinstance(doc, ast.Expr) and isinstance(doc.value, ast.Constant) and isinstance(doc.value.value, str)
    doc_lines = set(range(doc.lineno - node.lineno + 1, doc.end_lineno - node.lineno + 2)) if has_doc else set()
    selected = _selected(options.get("lines", f"1-{count}"), count)
    assert selected and max(selected) <= count, f"{notebook}: :lines: {options.get('lines')} outside the object"
    assert not doc_lines & set(selected), f"{notebook}: the excerpt of {options['pyobject']} shows its docstring"
