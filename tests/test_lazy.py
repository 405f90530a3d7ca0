"""The lazy re-exports of the package facades (:mod:`psp_opt.lazy`)."""

from __future__ import annotations

import math
import sys
import types

import pytest

from psp_opt.lazy import lazy_attributes


@pytest.fixture
def package():
    """A throwaway package ``lazy_demo`` re-exporting ``math.sqrt`` and ``math.pi`` lazily."""
    mod = types.ModuleType("lazy_demo")
    mod.__getattr__, mod.__dir__ = lazy_attributes("lazy_demo", {"sqrt": "math", "pi": "math"})
    sys.modules["lazy_demo"] = mod
    yield mod
    del sys.modules["lazy_demo"]


def test_a_name_is_imported_on_first_use_and_cached(package):
    assert "sqrt" not in vars(package)
    assert package.sqrt is math.sqrt
    assert vars(package)["sqrt"] is math.sqrt
    assert "pi" not in vars(package)


def test_an_unknown_name_raises_attribute_error(package):
    with pytest.raises(AttributeError, match="module 'lazy_demo' has no attribute 'cos'"):
        package.cos  # noqa: B018


def test_dir_lists_the_lazy_names_before_they_are_read(package):
    names = dir(package)
    assert {"sqrt", "pi", "__getattr__"} <= set(names)
    assert names == sorted(names)


def test_the_facades_use_it():
    import psp_opt
    import psp_opt.viz

    assert psp_opt.plan_walk is sys.modules["psp_opt.planning"].plan_walk
    assert "plot_plan_summary" in dir(psp_opt.viz)
    with pytest.raises(AttributeError, match="module 'psp_opt.viz' has no attribute"):
        psp_opt.viz.no_such_plot  # noqa: B018
