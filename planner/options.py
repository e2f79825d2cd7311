"""How to plan: the options of :func:`planner.plan.plan`, validated on construction."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .bounds import MAX_DURATION_S, MAX_SEED, MIN_INTERVAL_S
from .controllers import CONTROL_RATES_HZ, RATES_TEXT
from .errors import PlannerError, ResourceLimitExceeded
from .feasibility import MODES
from .optimize import GeneticSettings
from .path import DEGREES, MAX_EXTRA_KNOTS

OPTIMIZERS: tuple[str, ...] = ("exact", "ga", "smooth")


@dataclass(frozen=True)
class PlanOptions:
    """How to plan.

    Attributes:
        optimizer: ``exact`` (closed-form T, search over ratios) or ``ga`` (the paper's GA).
        feasibility: ``exact`` (dense analytic samples) or ``hull`` (the paper's bounds).
        seed: GA seed, 0 .. :data:`~planner.bounds.MAX_SEED`.
        intervals_s: evaluate these intervals (seconds) instead of optimizing; each at least
            :data:`~planner.bounds.MIN_INTERVAL_S`, their sum at most
            :data:`~planner.bounds.MAX_DURATION_S`.
        rate_hz: control rate of the output, Hz (one of
            :data:`planner.controllers.CONTROL_RATES_HZ`); None: scenario, then robot default.
        ga: GA settings.
        degree: spline degree (3 or 5); None: 5 for ``smooth``, else 3.
        extra_knots: knots inside every interval (0-3); None: 2 for ``smooth``, else 0.
        margin: ``smooth`` keeps this fraction free below every velocity/acceleration/jerk limit.
        corridor_mm: ``smooth`` keeps the path within this distance (mm) of the plain cubic.
    """

    optimizer: str = "exact"
    feasibility: str = "exact"
    seed: int = 0
    intervals_s: tuple[float, ...] | None = None
    rate_hz: float | None = None
    ga: GeneticSettings = field(default_factory=GeneticSettings)
    degree: int | None = None
    extra_knots: int | None = None
    margin: float = 0.0
    corridor_mm: float | None = None

    def __post_init__(self) -> None:
        if isinstance(self.seed, bool) or not isinstance(self.seed, int):
            raise PlannerError(f"the seed must be an integer 0 .. {MAX_SEED}, got {self.seed!r}")
        if not 0 <= self.seed <= MAX_SEED:
            raise PlannerError(
                f"the seed {self.seed} is outside 0 .. {MAX_SEED} (planner.bounds.MAX_SEED)"
            )
        if self.optimizer not in OPTIMIZERS:
            raise PlannerError(
                f"unknown optimizer {self.optimizer!r} (expected exact, ga or smooth)"
            )
        if self.degree is not None and self.degree not in DEGREES:
            raise PlannerError(f"spline degree must be 3 or 5, got {self.degree}")
        if self.extra_knots is not None and not 0 <= self.extra_knots <= MAX_EXTRA_KNOTS:
            raise PlannerError(f"extra knots must be 0-{MAX_EXTRA_KNOTS}, got {self.extra_knots}")
        if self.optimizer != "smooth" and (self.margin or self.corridor_mm is not None):
            raise PlannerError("margin and corridor apply to the smooth optimizer only")
        if self.optimizer == "smooth":  # (the others have no margin and no corridor)
            from .smooth import SmoothSettings

            SmoothSettings(
                margin=self.margin,
                corridor_m=None if self.corridor_mm is None else self.corridor_mm * 1e-3,
            )
        if self.feasibility not in MODES:
            raise PlannerError(
                f"unknown feasibility mode {self.feasibility!r} (expected exact or hull)"
            )
        if self.rate_hz is not None and self.rate_hz not in CONTROL_RATES_HZ:
            raise PlannerError(f"rate {self.rate_hz} Hz is not a UR control rate ({RATES_TEXT} Hz)")
        if self.intervals_s is not None:
            if self.optimizer == "smooth":
                raise PlannerError("the smooth optimizer chooses its own intervals")
            for i, v in enumerate(self.intervals_s):
                if not (math.isfinite(v) and v > 0):
                    raise PlannerError(
                        f"interval {i + 1} is {v} s: intervals must be positive seconds"
                    )
                if v < MIN_INTERVAL_S:
                    raise PlannerError(
                        f"interval {i + 1} is {v:.6g} s, shorter than one control period "
                        f"{MIN_INTERVAL_S:g} s (planner.bounds.MIN_INTERVAL_S)"
                    )
            total = float(sum(self.intervals_s))  # inf on overflow, refused below
            if not total <= MAX_DURATION_S:
                raise ResourceLimitExceeded(
                    "the sum of the given intervals", value=total, limit=MAX_DURATION_S,
                    unit="s", name="MAX_DURATION_S",
                )  # fmt: skip


def spline_degree(opts: PlanOptions) -> int:
    """Degree of the spline the options ask for (5 for ``smooth``, else 3 unless set)."""
    return opts.degree if opts.degree is not None else (5 if opts.optimizer == "smooth" else 3)


def spline_extra_knots(opts: PlanOptions) -> int:
    """Extra knots per interval the options ask for (2 for ``smooth``, else 0 unless set)."""
    if opts.extra_knots is not None:
        return opts.extra_knots
    return 2 if opts.optimizer == "smooth" else 0
