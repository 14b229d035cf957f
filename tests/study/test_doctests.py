"""The examples in porosim.study's docstrings (every submodule) run as written, and each
module has at least one."""

import doctest
import importlib
import pkgutil

import pytest

import porosim.study

MODULES = ["porosim.study"] + sorted(m.name for m in pkgutil.iter_modules(porosim.study.__path__, "porosim.study."))


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0, f"{name} has no docstring example"
    assert result.failed == 0
