"""The examples in the core's docstrings run and print what they say.

Only modules whose docstrings hold examples that run are cases (a case that runs nothing
cannot fail); the public modules a user learns from must keep theirs.
"""

import doctest
import importlib
import pkgutil

import pytest

import porosim

OPTIONS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE
MODULES = sorted(m.name for m in pkgutil.iter_modules(porosim.__path__, "porosim.")
                 if m.name not in ("porosim.__main__",))
#: public modules whose docstrings must teach by example
REQUIRED = ("porosim.distributions", "porosim.packing", "porosim.units", "porosim.validate")


def examples(name: str) -> int:
    """How many docstring examples ``doctest.testmod`` would run in module ``name`` (those
    marked ``+SKIP`` do not count)."""
    tests = doctest.DocTestFinder().find(importlib.import_module(name))
    return sum(not e.options.get(doctest.SKIP, False) for t in tests for e in t.examples)


WITH_EXAMPLES = [name for name in MODULES if examples(name) > 0]


def test_public_modules_have_examples():
    assert set(REQUIRED) <= set(WITH_EXAMPLES)


@pytest.mark.parametrize("name", WITH_EXAMPLES)
def test_docstring_examples(name):
    result = doctest.testmod(importlib.import_module(name), optionflags=OPTIONS)
    assert result.attempted > 0 and result.failed == 0
