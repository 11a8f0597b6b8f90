"""The ``Examples`` sections of lqrlib's public entry points run as doctests."""

from __future__ import annotations

import doctest
import importlib

import pytest

MODULES = ["lqrlib.lqr", "lqrlib.optimizers", "lqrlib.linalg", "lqrlib.fuzz"]


@pytest.mark.parametrize("name", MODULES)
def test_examples_run(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0, f"{name} has no examples"
    assert result.failed == 0
