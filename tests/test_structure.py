"""The library's structure: no import inside a function, no import cycle, no function over 80 code lines."""

from __future__ import annotations

import ast
from pathlib import Path

LIB = Path(__file__).resolve().parents[1] / "lqrlib"
FILES = sorted(LIB.rglob("*.py"))


def _module(path):
    rel = path.relative_to(LIB.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _package(path):
    mod = _module(path)
    return mod if path.name == "__init__.py" else mod.rpartition(".")[0]


def _code_lines(node, source_lines):
    """Lines of a function that hold code (no blank lines, comments or docstring)."""
    body = node.body
    start = body[0].lineno
    if isinstance(body[0], ast.Expr) and isinstance(getattr(body[0], "value", None), ast.Constant):
        if len(body) == 1:
            return 0
        start = body[1].lineno
    lines = source_lines[start - 1 : node.end_lineno]
    return sum(1 for line in lines if line.strip() and not line.strip().startswith("#"))


def test_no_function_level_imports():
    found = []
    for path in FILES:
        tree = ast.parse(path.read_text())
        for fn in ast.walk(tree):
            if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                for node in ast.walk(fn):
                    if isinstance(node, (ast.Import, ast.ImportFrom)):
                        found.append(f"{path.relative_to(LIB.parent)}:{node.lineno} in {fn.name}")
    assert not found, found


def test_no_function_over_80_code_lines():
    long = []
    for path in FILES:
        text = path.read_text()
        for fn in ast.walk(ast.parse(text)):
            if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = _code_lines(fn, text.splitlines())
                if n > 80:
                    long.append(f"{path.relative_to(LIB.parent)}:{fn.lineno} {fn.name} ({n} lines)")
    assert not long, long


def _imports():
    """Module -> set of lqrlib modules it imports at import time."""
    graph = {}
    known = {_module(p) for p in FILES}
    for path in FILES:
        mod, pkg = _module(path), _package(path)
        deps = set()
        for node in ast.parse(path.read_text()).body:
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = pkg.rsplit(".", node.level - 1)[0] if node.level > 1 else pkg
                    target = f"{base}.{node.module}" if node.module else base
                else:
                    target = node.module or ""
                if target in known:
                    deps.add(target)
                for alias in node.names:  # `from . import structured`
                    if f"{target}.{alias.name}" in known:
                        deps.add(f"{target}.{alias.name}")
            elif isinstance(node, ast.Import):
                deps |= {a.name for a in node.names if a.name in known}
        graph[mod] = deps - {mod}
    return graph


def test_no_import_cycle():
    graph = _imports()
    assert "lqrlib.lqr" in graph and "lqrlib.conditioning" in graph["lqrlib.lqr"]  # the graph is read
    state, cycles = {}, []

    def visit(node, stack):
        state[node] = "open"
        for dep in sorted(graph.get(node, ())):
            if dep.startswith(node + ".") or node.startswith(dep + "."):
                continue  # a package and its own submodules
            if state.get(dep) == "open":
                cycles.append(stack[stack.index(dep):] + [dep] if dep in stack else [node, dep])
            elif dep not in state:
                visit(dep, stack + [dep])
        state[node] = "done"

    for mod in sorted(graph):
        if mod not in state:
            visit(mod, [mod])
    assert not cycles, cycles
