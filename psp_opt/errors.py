"""The package's exception hierarchy: one root, :class:`PspError`.

Every error raised on purpose by psp-opt derives from :class:`PspError`, so a
script can ``except PspError`` and the CLI can turn any of them into a one-line
message with exit code 2.
"""

from __future__ import annotations


class PspError(Exception):
    """Root of all psp-opt errors."""


class InvalidParameterError(PspError, ValueError):
    """A parameter or input value is out of its domain (NaN, negative, wrong shape...)."""


class TerrainError(PspError):
    """A terrain description is malformed, or a query falls on no block."""


class InfeasiblePlanError(PspError):
    """A plan cannot satisfy one of its constraints.

    Attributes:
        constraint: short name of the violated constraint (e.g. ``"orbit_intersection"``).
        step: index of the step where it failed, or ``None``.
    """

    def __init__(self, message: str, *, constraint: str, step: int | None = None):
        where = f" at step {step}" if step is not None else ""
        super().__init__(f"infeasible plan ({constraint}{where}): {message}")
        self.constraint = constraint
        self.step = step


class KeyframeError(InfeasiblePlanError):
    """An explicit keyframe (paper Def. 4) cannot be met.

    Attributes:
        constraint: the violated constraint (e.g. ``"apex_height"``, ``"leg_length"``).
        step: index of the step whose keyframe cannot be met.
        limit: the robot limit or planner rule in the way (e.g. ``"leg_length_max_m"``).
    """

    def __init__(self, message: str, *, step: int, limit: str, constraint: str | None = None):
        super().__init__(message, constraint=constraint or limit, step=step)
        self.limit = limit


class FileFormatError(PspError):
    """A file (terrain, keyframes, plan, policy) is missing or malformed."""


class OutputError(PspError):
    """An output path cannot be written (a folder, a read-only place, a full disk, ...)."""


class SizeLimitError(InvalidParameterError):
    """A job would exceed a size limit (samples, DP table entries, NLP variables, ...).

    Attributes:
        quantity: what was estimated (e.g. ``"plan samples"``).
        estimate: the estimate for the job asked for.
        limit: the limit it exceeds; an explicit override (``--allow-large``) lifts it.
    """

    def __init__(self, quantity: str, estimate: float, limit: float, hint: str = "--allow-large"):
        super().__init__(
            f"{quantity}: the estimate {estimate:.3g} exceeds the limit {limit:.3g} "
            f"(pass {hint} to run it anyway)"
        )
        self.quantity = quantity
        self.estimate = estimate
        self.limit = limit


class SolverError(PspError):
    """A numerical solver stopped without success (e.g. IPOPT ``Invalid_Number_Detected``).

    Attributes:
        status: the solver's return status.
    """

    def __init__(self, message: str, *, status: str):
        super().__init__(message)
        self.status = status


class MissingDependencyError(PspError):
    """An optional dependency (e.g. Drake, the ``sim`` extra) is not installed."""
