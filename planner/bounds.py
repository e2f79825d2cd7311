"""What the planner accepts: the size and magnitude bounds of its inputs, in one place.

Every bound is checked before the work it protects starts, and a value outside it raises
:class:`~planner.errors.ResourceLimitExceeded` (a size: file, key poses, samples, duration) or
:class:`~planner.errors.ScenarioError` / :class:`~planner.errors.PlannerError` (a magnitude),
naming the value, the bound and their unit. The CLI turns both into one line and exit code 2.

Why these numbers:

* ``MAX_SCENARIO_BYTES``: a scenario at ``MAX_KEY_POSES`` poses is ~5 kB; 1 MiB leaves room
  for comments and is parsed in well under a second. The file is read only up to this size
  (``/dev/zero`` is refused after 1 MiB, not after filling the memory).
* ``MAX_KEY_POSES``: the exact optimizer's gradient is a fixed number of path evaluations
  (:data:`planner.optimize.COLOR_SPACING` + 1) whatever the number of key poses, so time grows
  about linearly; the interpolation system and the per-sample rows keep memory at
  O(n**2) floats (500 key poses: ~100 MB). Before issue 13 the bound was 50 (dense gradients:
  50 key poses took 192 s, 100 did not finish in 23 min); ``benchmarks/plan_scaling.py``
  measures 200 key poses.
* ``MAX_DURATION_S``: the optimizer's search stops at this duration (its stand-in for "no
  feasible duration"); a trajectory that needs longer is refused with the duration it needs.
* ``MAX_SAMPLES``: samples of the output trajectory (duration x control rate + 1). The
  trajectory takes 200 bytes per sample in memory and ~520 bytes per sample as CSV, so 2e6
  samples are 0.4 GB of arrays and a 1 GB file (66 min at 500 Hz, 4.4 h at 125 Hz).
* ``MIN_INTERVAL_S``: one control period at 500 Hz; a shorter key-pose interval would pass a
  key pose between two consecutive setpoints.
* ``MAX_POSITION_MM``: |x|, |y|, |z| of a key pose. UR arms reach 0.5-1.75 m; 10 m keeps an
  order of magnitude of slack while every later product stays far from overflow.
* ``MAX_ROTATION_VECTOR_RAD``: the norm of a key pose's rotation vector. A pendant shows norms
  up to pi; rotation vectors kept continuous from pose to pose (``rotvec_continuous``) grow by
  2 pi per extra turn, and four turns exceed what the wrist's +-2 pi range can turn.
* ``MAX_SEED``: the GA seeds numpy's generator with a 32-bit unsigned integer.
"""

from __future__ import annotations

import math

from .controllers import CONTROLLERS
from .errors import ResourceLimitExceeded

MAX_SCENARIO_BYTES = 1 << 20
"""Largest scenario file, bytes (1 MiB)."""
MAX_KEY_POSES = 500
"""Most key poses in a scenario."""
MAX_DURATION_S = 1e4
"""Longest trajectory the optimizer searches and the planner plans, seconds."""
MAX_SAMPLES = 2_000_000
"""Most samples (rows) of a planned trajectory: duration x control rate + 1."""
MIN_INTERVAL_S = min(g.control_period_s for g in CONTROLLERS.values())
"""Shortest key-pose interval accepted by ``intervals_s``, seconds (the shortest control
period: 2 ms, e-Series)."""
MAX_POSITION_MM = 10_000.0
"""Largest |x|, |y|, |z| of a key pose, millimetres."""
MAX_ROTATION_VECTOR_RAD = 8.0 * math.pi
"""Largest norm of a key pose's rotation vector, radians (four turns)."""
MAX_SEED = 2**32 - 1
"""Largest GA seed (seeds are 0 .. MAX_SEED)."""


def check_samples(duration_s: float, rate_hz: float) -> int:
    """Samples (rows) of a trajectory of ``duration_s`` seconds at ``rate_hz``.

    Raises :class:`ResourceLimitExceeded` when that is above :data:`MAX_SAMPLES` or the
    duration is above :data:`MAX_DURATION_S`; call it before sampling anything.
    """
    if not duration_s <= MAX_DURATION_S:  # also catches NaN
        raise ResourceLimitExceeded(
            "the trajectory's duration", value=duration_s, limit=MAX_DURATION_S, unit="s",
            name="MAX_DURATION_S",
        )  # fmt: skip
    samples = math.ceil(duration_s * rate_hz - 1e-9) + 1
    if samples > MAX_SAMPLES:
        raise ResourceLimitExceeded(
            f"the number of samples of a {duration_s:.6g} s trajectory at {rate_hz:g} Hz",
            value=samples, limit=MAX_SAMPLES, unit="samples", name="MAX_SAMPLES",
        )  # fmt: skip
    return samples
