"""The ``psp`` parser refuses a lone ``--`` given as an option's value (``--steps=--``):
argparse would pass the option an empty list, unconverted (found by tests/test_fuzz_cli.py)."""

from __future__ import annotations

import pytest
from fuzz_support import assert_refused, prepare_outputs


@pytest.mark.parametrize(
    "argv",
    [
        ["plan", "--terrain", "flat", "--steps", "3", "--steps=--"],
        ["simulate", "--steps", "3", "--seed=--"],
        ["push", "--terrain", "flat", "--steps", "4", "--push-step", "1", "--delta-v=--"],
    ],
)
def test_a_lone_double_dash_value_is_a_usage_error(tmp_path, argv):
    prepare_outputs(tmp_path)
    option = argv[-1].split("=")[0]
    err = assert_refused([*argv, "--out", tmp_path / "keep.json"], tmp_path)
    assert f"argument {option}: expected one argument" in err
