"""The ``psp`` command line: argument parsing only; every command calls the Python API.

One module per command group, each with ``add_commands(subparsers)`` and ``cmd_*``
functions: :mod:`~psp_opt.cli.plan` (``plan``), :mod:`~psp_opt.cli.demo` (``demo``),
:mod:`~psp_opt.cli.control` (``policy``, ``recover``, ``push``),
:mod:`~psp_opt.cli.optimize` (``optimize``), :mod:`~psp_opt.cli.sim` (``simulate``,
``playback``) and :mod:`~psp_opt.cli.campaign` (``sweep``, ``sweep-report``).
:mod:`~psp_opt.cli.args` is the one parser of numbers and terrain kinds, and
:mod:`~psp_opt.cli.app` builds the parser and runs a command.

Any :class:`~psp_opt.errors.PspError` (and any argument error) is printed as one line
on stderr and exits with code 2.
"""

from psp_opt.cli.app import build_parser, main
from psp_opt.cli.args import finite_float, number, positive_int

__all__ = ["build_parser", "finite_float", "main", "number", "positive_int"]
