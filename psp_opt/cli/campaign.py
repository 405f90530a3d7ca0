"""``psp sweep`` and ``psp sweep-report``: robustness campaigns on Dask.

``psp sweep CONFIG.toml --out DIR [--workers N] [--scheduler ADDRESS] [--limit N]
[--no-progress] [--robot robot.toml]``
    Run the campaign of CONFIG (:mod:`psp_opt.campaign.config`) for its robot (the config's
    ``campaign.robot`` file or ``[robot]`` section, replaced by ``--robot``; default the
    built-in robot) on Dask: a LocalCluster
    of N worker processes on 127.0.0.1 (default: the number of cores) or the existing
    scheduler at ADDRESS (``tcp://host:port``; Dask's TLS configuration applies). Trials
    already in DIR are skipped; ``--limit`` runs at most N of the missing ones. Writes
    ``DIR/trials.parquet``.

``psp sweep-report DIR [--report-dir R] [--dv-bins 6] [--phase-bins 3] [--error-bins 4]``
    Fragility curves, heatmap, model-error success and ``summary.md`` into R (default
    ``DIR/report``).

Bad configs (unknown keys, empty or inverted ranges, negative noise, unknown directions
or kinds) raise :class:`~psp_opt.errors.InvalidParameterError`: one line, exit code 2.
"""

from __future__ import annotations

import argparse

from psp_opt.cli.args import add_robot, positive_int, robot_from_args
from psp_opt.errors import InvalidParameterError


def cmd_sweep(args: argparse.Namespace) -> int:
    """``psp sweep``: run (or resume) a campaign."""
    from psp_opt.campaign.cluster import require_dask
    from psp_opt.campaign.config import load_config
    from psp_opt.files import check_output_dir

    check_output_dir(args.out, "--out", ("trials.parquet",))
    config = load_config(args.config)
    if args.robot:  # replaces the config's robot, if it names one
        config = config.with_robot(robot_from_args(args))
    require_dask()
    if args.scheduler is not None and not args.scheduler.strip():
        raise InvalidParameterError("--scheduler needs an address, e.g. tcp://host:8786")
    from psp_opt.campaign.sweep import run_campaign

    run = run_campaign(
        config,
        args.out,
        workers=args.workers,
        scheduler=args.scheduler,
        limit=args.limit,
        progress=not args.no_progress,
    )
    outcomes = ", ".join(f"{k} {v}" for k, v in run.outcomes)
    print(
        f"ran {run.ran} trials ({run.skipped} already done) of {run.total} on "
        f"{run.workers} workers in {run.wall_s:.1f} s ({run.trials_per_minute:.1f} "
        f"trials/min); {outcomes} -> {run.path}"
    )
    return 0


def cmd_sweep_report(args: argparse.Namespace) -> int:
    """``psp sweep-report``: figures and a summary of a campaign."""
    from pathlib import Path

    from psp_opt.campaign.report import write_report
    from psp_opt.files import check_output_dir

    report_dir = args.report_dir if args.report_dir is not None else Path(args.dir) / "report"
    names = ("fragility.png", "heatmap.png", "model_errors.png", "summary.md")
    check_output_dir(report_dir, "--report-dir", names)
    paths = write_report(
        args.dir,
        args.report_dir,
        dv_bins=args.dv_bins,
        phase_bins=args.phase_bins,
        error_bins=args.error_bins,
    )
    print("wrote " + ", ".join(str(p) for p in paths))
    return 0


def add_commands(subparsers) -> None:
    """Add ``sweep`` and ``sweep-report`` to the ``psp`` sub-parsers."""
    s = subparsers.add_parser("sweep", help="run a robustness campaign on Dask (Parquet rows)")
    s.add_argument("config", metavar="CONFIG.toml", help="campaign config (TOML)")
    s.add_argument("--out", required=True, metavar="DIR", help="results directory")
    s.add_argument(
        "--workers", type=positive_int, metavar="N", help="LocalCluster workers (default: cores)"
    )
    s.add_argument(
        "--scheduler", metavar="ADDRESS", help="use this Dask scheduler (tcp://host:port)"
    )
    s.add_argument("--limit", type=positive_int, metavar="N", help="run at most N missing trials")
    s.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_robot(s)
    s.set_defaults(func=cmd_sweep)

    r = subparsers.add_parser("sweep-report", help="fragility plots and a summary of a campaign")
    r.add_argument("dir", metavar="DIR", help="results directory of psp sweep")
    r.add_argument("--report-dir", metavar="R", help="output folder (default DIR/report)")
    r.add_argument("--dv-bins", type=positive_int, default=6, help="delta-v bins (default 6)")
    r.add_argument("--phase-bins", type=positive_int, default=3, help="phase bins (default 3)")
    r.add_argument(
        "--error-bins", type=positive_int, default=4, help="model-error bins (default 4)"
    )
    r.set_defaults(func=cmd_sweep_report)
