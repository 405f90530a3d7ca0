"""The ``psp`` command line starts without its heavy dependencies.

``python -X importtime`` lists every module a process imports (on stderr); the help of every
command must not import numpy, scipy, casadi, Drake, matplotlib or tqdm (they are imported
when a command runs), and a whole ``psp plan`` imports numpy but none of the others. Checks
of what is imported, not of how long it takes (bench/bench_cli_startup.py times it).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

HEAVY = ("numpy", "scipy", "casadi", "pydrake", "matplotlib", "tqdm")
"""Top-level packages the command line's start-up must not import."""


def imported_modules(*args: str) -> set[str]:
    """The modules a ``python -X importtime ARGS`` process imports (it must succeed)."""
    proc = subprocess.run(
        [sys.executable, "-X", "importtime", *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    names = set()
    for line in proc.stderr.splitlines():
        if line.startswith("import time:") and line.count("|") == 2:
            name = line.rsplit("|", 1)[1].strip()
            if name != "package":  # the header line
                names.add(name)
    return names


def heavy_among(modules: set[str]) -> list[str]:
    """The modules of :data:`HEAVY` packages among ``modules``."""
    return sorted(m for m in modules if m.split(".")[0] in HEAVY)


def test_the_import_listing_sees_a_heavy_import():
    # the check below could fail: a process that imports numpy is seen to
    mods = imported_modules("-c", "import psp_opt.planning")
    assert "numpy" in mods and "psp_opt.planning" in mods
    assert "numpy" in heavy_among(mods)


def test_importing_the_cli_and_building_its_parser_imports_nothing_heavy():
    code = "import psp_opt.cli; psp_opt.cli.build_parser()"
    mods = imported_modules("-c", code)
    assert "psp_opt.cli.app" in mods
    assert heavy_among(mods) == []


COMMANDS = (
    "plan",
    "demo",
    "policy",
    "recover",
    "push",
    "optimize",
    "simulate",
    "playback",
    "sweep",
    "sweep-report",
)


def test_psp_help_imports_nothing_heavy():
    mods = imported_modules("-m", "psp_opt.cli", "--help")
    assert "psp_opt.cli.plan" in mods
    assert heavy_among(mods) == []


@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_help_imports_nothing_heavy(command):
    mods = imported_modules("-m", "psp_opt.cli", command, "--help")
    assert heavy_among(mods) == []


def test_a_whole_psp_plan_imports_numpy_but_no_scipy_casadi_drake_or_matplotlib(tmp_path):
    out = tmp_path / "plan.json"
    argv = ("-m", "psp_opt.cli", "plan", "--terrain", "circular", "--steps", "25")
    mods = imported_modules(*argv, "--out", str(out))
    assert out.stat().st_size > 0 and "psp_opt.planning.planner" in mods
    assert heavy_among(mods) and {m.split(".")[0] for m in heavy_among(mods)} == {"numpy"}
    # the other commands' modules are imported (their parsers), not what they run
    assert "psp_opt.cli.sim" in mods and "psp_opt.sim.simulate" not in mods
    # nor shutil (with bz2 and lzma), which argparse imports to find the terminal's width
    assert not {"shutil", "lzma", "bz2"} & mods


def test_the_help_is_as_wide_as_the_terminal(monkeypatch):
    """The parsers' formatter is told the width (COLUMNS) as shutil would tell argparse: the
    help is argparse's own, at 50 and at 120 columns."""
    import argparse
    import shutil

    from psp_opt.cli import build_parser
    from psp_opt.cli.args import terminal_columns

    helps = []
    for columns in ("50", "120"):
        monkeypatch.setenv("COLUMNS", columns)
        assert terminal_columns() == shutil.get_terminal_size().columns == int(columns)
        plan = build_parser("plan")._subparsers._group_actions[0].choices["plan"]
        ours = plan.format_help()
        plan.formatter_class = argparse.HelpFormatter
        assert ours == plan.format_help()
        helps.append(ours)
    assert helps[0] != helps[1]


def test_a_command_runs_with_the_same_parser_as_the_whole_one():
    from psp_opt.cli import build_parser

    argv = ["plan", "--terrain", "stairs", "--steps", "7", "--out", "p.json", "--dt", "0.01"]
    alone, whole = build_parser("plan").parse_args(argv), build_parser().parse_args(argv)
    assert vars(alone) == vars(whole) and alone.func is whole.func
    only = build_parser("plan")._subparsers._group_actions[0].choices
    assert list(only) == ["plan"]
    # a name that is no command gets the whole parser, whose error lists every command
    assert "simulate" in build_parser("no-such-command")._subparsers._group_actions[0].choices


def test_the_help_lists_every_command():
    from psp_opt.cli import build_parser

    text = build_parser().format_help()
    for command in COMMANDS:
        assert command in text


def test_the_package_facade_is_lazy_and_complete():
    import psp_opt

    for name in psp_opt.__all__:
        assert getattr(psp_opt, name) is not None, name
    from psp_opt.planning import plan_walk

    assert psp_opt.plan_walk is plan_walk
    with pytest.raises(AttributeError, match="no_such_name"):
        psp_opt.no_such_name  # noqa: B018


def test_the_cli_copies_of_defaults_match_their_sources():
    from psp_opt.cli.optimize import HELP_DEFAULT_ROBUSTNESS_WEIGHT
    from psp_opt.optim.keyframe.options import DEFAULT_ROBUSTNESS_WEIGHT
    from psp_opt.terrain import generators, kinds

    assert HELP_DEFAULT_ROBUSTNESS_WEIGHT == DEFAULT_ROBUSTNESS_WEIGHT
    assert generators.TERRAIN_KINDS is kinds.TERRAIN_KINDS
