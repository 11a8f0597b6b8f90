"""The public surface: every public definition is documented and its Examples run.

The public surface is what the three package ``__all__`` lists name
(``lqrlib``, ``lqrlib.sampling``, ``lqrlib.systems``); the other modules are
the implementation. As python-control's ``docstrings_test.py`` does, each
public function and class must document every parameter of its signature
(numpydoc ``Parameters``), and must carry an ``Examples`` section, which
runs here as a doctest.
"""

from __future__ import annotations

import doctest
import importlib
import inspect
import re

import pytest

PACKAGES = ["lqrlib", "lqrlib.sampling", "lqrlib.systems"]
FLAGS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE


def _public():
    seen = {}
    for pkg in PACKAGES:
        module = importlib.import_module(pkg)
        for name in module.__all__:
            obj = getattr(module, name)
            if inspect.isfunction(obj) or inspect.isclass(obj):
                seen.setdefault(f"{pkg}.{name}", obj)
    return seen


PUBLIC = _public()


def _documented_parameters(doc, sections=("Parameters",)):
    """Names listed in numpydoc ``Parameters`` (or, for a dataclass, ``Attributes``) sections."""
    names = set()
    for section in sections:
        match = re.search(rf"^{section}\n-{{3,}}\n(.*?)(?=^\w[\w ]*\n-{{3,}}\n|\Z)", doc, re.M | re.S)
        if match:
            names |= _names(match.group(1))
    return names


def _names(body):
    names = set()
    for line in body.splitlines():
        head = re.match(r"^\s{0,8}(\*{0,2}[A-Za-z_][\w, *]*?)\s*(:|$)", line)
        if head and not line.startswith(" " * 9):
            names.update(n.strip().lstrip("*") for n in head.group(1).split(","))
    return names


def _parameters(obj):
    target = obj.__init__ if inspect.isclass(obj) else obj
    if not inspect.isfunction(target):  # an exception class: BaseException's (*args)
        return []
    try:
        sig = inspect.signature(target)
    except (TypeError, ValueError):
        return []
    return [p for p in sig.parameters if p not in ("self", "cls")]


def test_the_public_surface_is_small():
    names = set()
    for pkg in PACKAGES:
        names.update(importlib.import_module(pkg).__all__)
    assert len(names) <= 60, sorted(names)


@pytest.mark.parametrize("qualname", sorted(PUBLIC))
def test_every_parameter_is_documented(qualname):
    obj = PUBLIC[qualname]
    doc = inspect.getdoc(obj) or ""
    sections = ("Parameters", "Attributes") if inspect.isclass(obj) else ("Parameters",)
    missing = [p for p in _parameters(obj) if p not in _documented_parameters(doc, sections)]
    assert not missing, f"{qualname}: parameters {missing} are not in its Parameters section"


@pytest.mark.parametrize("qualname", sorted(PUBLIC))
def test_examples_run(qualname):
    obj = PUBLIC[qualname]
    doc = inspect.getdoc(obj) or ""
    assert re.search(r"^Examples\n-{3,}", doc, re.M), f"{qualname} has no Examples section"
    module = importlib.import_module(obj.__module__)
    finder = doctest.DocTestFinder(recurse=False)
    tests = [t for t in finder.find(obj, qualname, module=module, globs=vars(module).copy()) if t.examples]
    assert tests, f"{qualname}: its Examples section has no doctest"
    runner = doctest.DocTestRunner(optionflags=FLAGS)
    for t in tests:
        runner.run(t)
    assert runner.failures == 0, f"{qualname}: {runner.failures} example(s) failed"


@pytest.mark.parametrize("name", ["lqrlib.fuzz", "lqrlib.optimizers", "lqrlib.linalg", "lqrlib.lqr"])
def test_module_examples_run(name):
    # Methods' examples (LQR.at, SteinSolver.solve, ...) as well.
    result = doctest.testmod(importlib.import_module(name), optionflags=FLAGS)
    assert result.failed == 0
