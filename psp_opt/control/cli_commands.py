"""CLI sub-commands of the recovery controller: ``policy``, ``recover`` and ``push``.

The main CLI calls :func:`add_commands` on its sub-parser collection; every command
sets ``func(args) -> int`` and raises :class:`psp_opt.errors.PspError` subclasses on
bad input (the main CLI prints them on one line and exits 2).

``psp policy [--config F.toml] --out policy.npz``
    Build the sagittal DP policy (Table I defaults; the TOML file's top-level keys, or
    those of a ``[dp]`` table, override :class:`DPParameters` fields by name) and write
    it; prints the build time and the table size.

``psp recover --initial X XDOT [--policy policy.npz] --out rec.json [--plot rec.png]``
    Closed-loop recovery of one step from (X m, XDOT m/s) with the policy (built with
    Table I defaults if none is given), written as ``psp-recovery/1`` JSON.

``psp push --terrain KIND --steps N [--seed S] --push-step K (--delta-v DV | --force F
--duration D) --direction {sagittal,lateral} --out push.json [--plot push.png]``
    Plan a walk, push the robot at mid-stance of step K by a velocity impulse of DV m/s or
    a force pulse of F N lasting D s, and run the two-stage robust controller in closed
    loop
    (:func:`psp_opt.control.closed_loop.simulate_plan_closed_loop`); writes the run as
    psp-plan/1 with ``disturbances`` (and ``recovery``, ``controls``,
    ``nominal_footholds``; a force pulse adds ``samples.external_force``). A push that no
    recovery within the limits absorbs is an :class:`~psp_opt.errors.InfeasiblePlanError`
    naming the limit (exit 2).
"""

from __future__ import annotations

import argparse
import json
import math
import time
import tomllib

from psp_opt.control.closed_loop_1d import ClosedLoopResult, simulate_closed_loop
from psp_opt.control.dp import DPParameters
from psp_opt.control.policy import Policy, build_policy, load_policy
from psp_opt.errors import FileFormatError, InvalidParameterError
from psp_opt.validation import finite

RECOVERY_FORMAT = "psp-recovery/1"


def load_dp_config(path: str) -> DPParameters:
    """DPParameters from a TOML file (top level or a ``[dp]`` table)."""
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError as exc:
        raise FileFormatError(f"config file {path!r} does not exist") from exc
    except tomllib.TOMLDecodeError as exc:
        raise FileFormatError(f"config file {path!r} is not valid TOML: {exc}") from exc
    if "dp" in data and isinstance(data["dp"], dict):
        data = data["dp"]
    try:
        return DPParameters.from_dict(data)
    except TypeError as exc:
        raise InvalidParameterError(f"config file {path!r}: {exc}") from exc


def recovery_document(policy: Policy, result: ClosedLoopResult, initial, build_s: float) -> dict:
    """The psp-recovery/1 JSON document (``stages`` = [start, stop, step] in m)."""
    p = policy.parameters
    return {
        "format": RECOVERY_FORMAT,
        "mass": p.mass_kg,
        "gravity": p.gravity_mps2,
        "parameters": {
            "axis": p.axis,
            "foot": p.foot_m,
            "omega_ref": p.omega_ref,
            "apex_velocity": p.apex_velocity_mps,
            "omega_range": list(p.omega_range),
            "tau_range": list(p.tau_range),
            "stages": [p.stage_start_m, p.stage_stop_m, p.stage_step_m],
            "epsilon": p.epsilon,
            "discount": p.discount,
            "weights": {"alpha": p.alpha, "beta": p.beta, "gamma1": p.gamma1, "gamma2": p.gamma2},
        },
        "initial": [float(initial[0]), float(initial[1])],
        "trajectory": result.to_dict(),
        "cost": result.cost if math.isfinite(result.cost) else None,
        "recovered": result.recovered,
        "build_seconds": build_s,
    }


def _cmd_policy(args: argparse.Namespace) -> int:
    params = load_dp_config(args.config) if args.config else DPParameters()
    t0 = time.perf_counter()
    policy = build_policy(params)
    dt = time.perf_counter() - t0
    policy.save(args.out)
    print(
        f"built {args.out} in {dt:.3f} s: {policy.n_stages} stages x "
        f"{len(policy.states_mps)} states ({policy.table_size} entries), "
        f"{params.control_resolution[0]}x{params.control_resolution[1]} controls"
    )
    return 0


def _cmd_recover(args: argparse.Namespace) -> int:
    x0, xd0 = args.initial
    if args.policy:
        policy = load_policy(args.policy)
        build_s = float(policy.build_seconds)
    else:
        t0 = time.perf_counter()
        policy = build_policy(DPParameters())
        build_s = time.perf_counter() - t0
    result = simulate_closed_loop(policy, x0, xd0)
    doc = recovery_document(policy, result, (x0, xd0), build_s)
    with open(args.out, "w", encoding="utf-8") as fh:
        json.dump(doc, fh, indent=1)
    if args.plot:
        from psp_opt.viz.recovery import plot_recoveries

        plot_recoveries(policy, [result], path=args.plot)
    state = "recovered" if result.recovered else "NOT recovered"
    print(
        f"{state}: sigma {result.sigma[0]:.3g} -> {result.sigma[-1]:.3g} "
        f"(epsilon {result.epsilon:.3g}), J = {result.cost:.4g}; wrote {args.out}"
    )
    return 0


def _parse_int(name: str, text: str) -> int:
    try:
        return int(text)
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError(f"{name} must be an integer, got {text!r}") from exc


def _cmd_push(args: argparse.Namespace) -> int:
    from psp_opt.control.closed_loop import Disturbance, simulate_plan_closed_loop
    from psp_opt.planning import plan_walk
    from psp_opt.terrain.generators import make_terrain

    n = _parse_int("--steps", args.steps)
    if n < 2:
        raise InvalidParameterError(f"--steps must be an integer >= 2, got {args.steps!r}")
    k = _parse_int("--push-step", args.push_step)
    if not 0 <= k <= n - 2:
        raise InvalidParameterError(
            f"--push-step {k} out of range: a {n}-step walk can be pushed at steps 0..{n - 2}"
        )
    phase = finite("--phase", args.phase)
    if not 0.0 <= phase <= 1.0:
        raise InvalidParameterError(f"--phase must be in [0, 1], got {args.phase!r}")
    if (args.delta_v is None) == (args.force is None):
        raise InvalidParameterError("give either --delta-v DV or --force F --duration D")
    if args.force is not None:
        if args.duration is None:
            raise InvalidParameterError("--force needs --duration D (s)")
        force = finite("--force", args.force)
        duration = finite("--duration", args.duration)
        if duration <= 0.0:
            raise InvalidParameterError(f"--duration must be > 0, got {args.duration!r}")
        dist = Disturbance.force_pulse(force, duration, args.direction, step=k, phase=phase)
        what = f"{force:+.1f} N x {duration:.3f} s"
    else:
        if args.duration is not None:
            raise InvalidParameterError("--duration goes with --force, not --delta-v")
        dv = finite("--delta-v", args.delta_v)
        dist = Disturbance(dv, args.direction, step=k, phase=phase)
        what = f"{dv:+.3f} m/s"
    seed = _parse_int("--seed", args.seed)
    plan = plan_walk(make_terrain(args.terrain, n, seed), n)
    t0 = time.perf_counter()
    result = simulate_plan_closed_loop(plan, [dist])
    dt = time.perf_counter() - t0
    result.plan.to_json(args.out)
    if args.plot:
        from psp_opt.viz.push import plot_push

        plot_push(result, path=args.plot)
    moved = ", ".join(str(i) for i in result.replaced_steps) or "none"
    print(
        f"recovered from a {what} {args.direction} push at step {k} in {dt:.2f} s; "
        f"re-placed steps: {moved}; max flywheel moment {result.max_flywheel_torque_nm:.1f} N m; "
        f"wrote {args.out}"
    )
    return 0


def add_commands(subparsers) -> None:
    """Add ``policy``, ``recover`` and ``push`` to an ``argparse`` sub-parser collection."""
    from psp_opt.terrain.generators import TERRAIN_KINDS

    p = subparsers.add_parser("policy", help="build a DP recovery policy (Eq. 13) to .npz")
    p.add_argument("--config", metavar="F", help="TOML file with DPParameters fields")
    p.add_argument("--out", required=True, metavar="policy.npz", help="output file")
    p.set_defaults(func=_cmd_policy)

    r = subparsers.add_parser("recover", help="closed-loop recovery of one step (psp-recovery/1)")
    r.add_argument(
        "--initial",
        nargs=2,
        type=float,
        required=True,
        metavar=("X", "XDOT"),
        help="initial CoM position (m) and velocity (m/s)",
    )
    r.add_argument("--policy", metavar="policy.npz", help="policy file (default: Table I)")
    r.add_argument("--out", required=True, metavar="rec.json", help="output JSON")
    r.add_argument("--plot", metavar="rec.png", help="optional figure")
    r.set_defaults(func=_cmd_recover)

    u = subparsers.add_parser(
        "push", help="closed-loop walk with a mid-stance push (psp-plan/1 + disturbances)"
    )
    u.add_argument("--terrain", choices=TERRAIN_KINDS, required=True, help="terrain kind")
    u.add_argument("--steps", required=True, metavar="N", help="number of steps (>= 2)")
    u.add_argument("--seed", default="0", metavar="S", help="terrain seed (default 0)")
    u.add_argument("--push-step", required=True, metavar="K", help="step pushed")
    u.add_argument(
        "--phase",
        default="0.5",
        metavar="F",
        help="when in the push step's single support, 0..1 (default 0.5, mid-stance)",
    )
    u.add_argument("--delta-v", metavar="DV", help="velocity impulse, m/s (< 0: backward or to -y)")
    u.add_argument(
        "--force", metavar="F", help="force pulse on the CoM, N (with --duration; signed)"
    )
    u.add_argument("--duration", metavar="D", help="duration of the force pulse, s")
    u.add_argument("--direction", choices=("sagittal", "lateral"), default="sagittal")
    u.add_argument("--out", required=True, metavar="push.json", help="output JSON")
    u.add_argument("--plot", metavar="push.png", help="optional figure")
    u.set_defaults(func=_cmd_push)
