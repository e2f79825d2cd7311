"""The servo safety check's float fast path decides exactly as the numpy checks.

:meth:`mocks.safety.ServoSetpointChecker.check` accepts the common setpoint in plain floats
(:meth:`~mocks.safety.ServoSetpointChecker._within_limits`); every other one goes through the
numpy checks. Seeded random streams, with setpoints placed on and around each limit (joint
range, speed, acceleration), get the same verdicts and the same remembered state from a
checker whose fast path is switched off.
"""

from __future__ import annotations

import numpy as np
import pytest

from mocks.safety import ServoSetpointChecker
from planner.controllers import CONTROLLERS


class NumpyOnlyChecker(ServoSetpointChecker):
    """The reference: the fast path never decides."""

    def _within_limits(self, q: list[float], servo_time_s: float) -> list[float] | None:
        return None


def _checkers() -> tuple[ServoSetpointChecker, ServoSetpointChecker]:
    robot = CONTROLLERS["e-series"].default_robot
    args = (robot.max_joint_velocity, robot.joint_min, robot.joint_max)
    return ServoSetpointChecker(*args), NumpyOnlyChecker(*args)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
@pytest.mark.parametrize("tolerate", [False, True])
def test_fast_path_agrees_with_numpy_checks(seed: int, tolerate: bool) -> None:
    rng = np.random.default_rng(seed)
    fast, ref = _checkers()
    dt = CONTROLLERS["e-series"].control_period_s
    vmax = fast.speed_limit_rad_s
    amax = fast.limits.acceleration_limit_rad_s2
    q = np.zeros(6)
    qd = np.zeros(6)
    fast.reset(q)
    ref.reset(q)
    fast_accepts = []
    within = fast._within_limits

    def counted(q_list: list[float], servo_time_s: float) -> list[float] | None:
        qd_fast = within(q_list, servo_time_s)
        fast_accepts.append(qd_fast is not None)
        return qd_fast

    fast._within_limits = counted  # type: ignore[method-assign]
    verdicts = {"none": 0, "speed": 0, "acceleration": 0, "position": 0}
    for _ in range(3000):
        kind = rng.integers(5)
        if kind == 0:  # the speed limit, exactly or just above/below, on one joint
            j = rng.integers(6)
            v = qd.copy()
            v[j] = vmax[j] * rng.choice([1.0, 1.0 - 1e-12, 1.0 + 1e-9]) * rng.choice([-1, 1])
            target = q + v * dt
        elif kind == 1:  # an acceleration step near the limit
            target = q + (qd + rng.choice([0.999, 1.001]) * amax * dt * rng.choice([-1, 1])) * dt
        elif kind == 2:  # beyond the joint range
            target = q.copy()
            target[rng.integers(6)] = fast.limits.joint_max_rad[0] + 0.1
        else:  # a smooth setpoint
            target = q + (qd + rng.uniform(-0.5, 0.5, 6) * amax * dt) * dt
        got = fast.check(target, dt, tolerate_undone_steps=tolerate)
        want = ref.check(target, dt, tolerate_undone_steps=tolerate)
        assert got == want
        verdicts["none" if want is None else want.quantity] += 1
        assert np.array_equal(fast.last_setpoint, ref.last_setpoint)  # type: ignore[arg-type]
        assert np.array_equal(fast._last_qd, ref._last_qd)
        if want is None:
            q, qd = np.array(target), np.array(ref._last_qd)
    assert all(n > 0 for n in verdicts.values()), verdicts  # every branch was exercised
    assert any(fast_accepts) and not all(fast_accepts)  # the fast path decided, and declined
