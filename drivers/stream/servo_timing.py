"""Pacing a servoJ stream by the controller's clock, and what its timestamps tell afterwards.

The servoJ worker (:mod:`drivers.stream.servoj_worker`) sends one setpoint per control period.
A controller executes the newest servo target once per tick: two setpoints arriving within one
tick lose the first (it is overwritten before the tick), and a tick without a new one *holds*
(the previous target again: a stall and an acceleration spike on both sides). A client's own
sleep cannot prevent either on a busy PC, nor on a controller whose ticks the client's clock
does not match. So the worker also paces itself by the ``timestamp`` of the controller's output
packages (one per tick, seconds of controller time):

* setpoint k is sent only once the controller has published a tick after the one that
  triggered setpoint k-1, and after the one that was current when k-1 had been sent
  (:func:`next_trigger_s`): at most one setpoint per controller tick, so a stall costs holds,
  never a lost setpoint;
* the timestamp that triggered each send is kept; :func:`inferred_holds` counts the ticks
  between consecutive triggers that got no setpoint. That is what a real controller lets a
  client know about its holds (it does not count them; the mock does, see
  :data:`drivers.wire.rtde_fields.MOCK_SERVO_HOLDS_FIELD`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

TICK_TOLERANCE = 0.5
"""A timestamp counts as the next tick when it is at least this fraction of a period past the
previous one (timestamps are multiples of the period, up to float rounding)."""


def next_trigger_s(trigger_s: float, after_send_s: float, period_s: float) -> float:
    """The earliest controller timestamp (s) that may trigger the next setpoint: one period
    after the later of the timestamp that triggered the previous send and the one current
    right after it (less :data:`TICK_TOLERANCE` of a period)."""
    return max(trigger_s, after_send_s) + (1.0 - TICK_TOLERANCE) * period_s


def inferred_holds(trigger_s: ArrayLike, period_s: float) -> int:
    """Control periods without a new setpoint, from the timestamps (s, (N,)) that triggered
    each send: each gap of g periods between two triggers leaves g - 1 ticks holding."""
    t = np.asarray(trigger_s, dtype=float)
    if t.size < 2:
        return 0
    gaps = np.rint(np.diff(t) / period_s)
    return int(np.sum(np.maximum(gaps - 1, 0)))


@dataclass(frozen=True)
class ServoTiming:
    """How a servoJ stream went by the controller's clock.

    Attributes:
        samples: setpoints sent.
        inferred_holds: ticks without a new setpoint (:func:`inferred_holds`).
        paced_waits: sends that waited for the controller's next tick (the client's own
            schedule would have sent them too early: within the tick of the previous one).
        max_wait_s: longest such wait, s.
        controller_periods: controller ticks from the first send's trigger to the last's, + 1.
    """

    samples: int
    inferred_holds: int
    paced_waits: int
    max_wait_s: float
    controller_periods: int

    @classmethod
    def from_triggers(cls, trigger_s: ArrayLike, period_s: float, paced_waits: int,
                      max_wait_s: float) -> ServoTiming:  # fmt: skip
        t = np.asarray(trigger_s, dtype=float)
        periods = int(np.rint((t[-1] - t[0]) / period_s)) + 1 if t.size else 0
        return cls(int(t.size), inferred_holds(t, period_s), int(paced_waits),
                   float(max_wait_s), periods)  # fmt: skip

    def as_stats(self) -> dict[str, Any]:
        """``servoj.*`` keys for a run's stats."""
        return {f"servoj.{k}": v for k, v in asdict(self).items()}


def holds_text(stats: dict[str, Any]) -> str:
    """``holds: ...`` for a servoJ run's summary from its stats: the controller's own count
    when it gave one (the mock), else the count inferred from its timestamps ("" when the run
    has neither)."""
    counted = stats.get("servoj.controller_holds")
    inferred = stats.get("servoj.inferred_holds")
    if counted is not None:
        extra = "" if inferred is None else f"; {inferred} inferred from its timestamps"
        return f"holds: {counted} (counted by the controller{extra})"
    if inferred is not None:
        return (f"holds: {inferred} inferred from the controller's timestamps (the controller "
                "does not count them)")  # fmt: skip
    return ""
