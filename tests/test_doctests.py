"""Run every docstring example of the package."""

import doctest
import importlib
import pkgutil

import pytest

import torchladar

MODULES = sorted(m.name for m in pkgutil.iter_modules(torchladar.__path__, "torchladar.")
                 if m.name not in ("torchladar.__main__",))


@pytest.mark.parametrize("name", MODULES)
def test_doctests(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0
