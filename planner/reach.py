"""How far out of reach a pose is: the distance from what the arm needs to its reachable shell.

The closed-form IK (:mod:`planner.ik`) fails for a pose in one of three ways, each a distance:

* ``shoulder``: the wrist centre (origin of frame 5, ``flange - d6 z_flange``) is closer to the
  base axis than ``|d4|``, the offset of the parallel axes: inside that cylinder no joint 1
  points the arm at it. Shortfall ``|d4| - rho`` (rho its distance from the base axis);
* ``wrist``: with joint 1 set, the flange is farther than ``d6`` from the plane of the arm, so
  no joint 5 reaches it. Shortfall ``|p . (sin q1, -cos q1, 0) - d4| - d6``;
* ``elbow``: with joints 1, 5 and 6 set, the wrist (origin of frame 4, joint 4) is at distance
  ``L`` from the shoulder (joint 2) in the arm's plane; the upper arm and forearm reach
  ``| |a2| - |a3| | <= L <= |a2| + |a3|``. Shortfall ``L - (|a2| + |a3|)`` (too far) or
  ``| |a2| - |a3| | - L`` (too close).

:func:`reach_shortfall` takes, over the four shoulder/wrist branches, the branch that gets
farthest through these steps, and within it the first step that fails: the distance the
pose must move (m, the TCP's position, orientation kept) to come within reach of that branch.
On a calibrated arm the nominal structure (:meth:`planner.robot.RobotModel.ur_structure`) is
measured: a few mm off at most, as the calibration's deltas.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .ik import _dh, _inverse_transform, _tail_transform
from .robot import RobotModel

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ReachShortfall:
    """How far out of reach a pose is (:func:`reach_shortfall`).

    Attributes:
        distance_m: the shortfall, m (> 0: out of reach; <= 0: within reach of the closed
            form, so the IK failed for another reason).
        step: ``"shoulder"``, ``"wrist"`` or ``"elbow"`` (module docstring).
        text: the shortfall in words, millimetres.
    """

    distance_m: float
    step: str
    text: str


def reach_shortfall(robot: RobotModel, tcp_in_base: FloatArray) -> ReachShortfall:
    """The shortfall of one TCP pose (4, 4) (m) on ``robot`` (module docstring)."""
    arm = robot.ur_structure()
    t = np.asarray(tcp_in_base, dtype=float)
    if arm.has_tcp:
        t = t @ _inverse_transform(arm.tcp_in_flange)
    d4, d6 = float(arm.d[3]), float(arm.d[5])
    a2, a3 = abs(float(arm.a[1])), abs(float(arm.a[2]))
    r, p = t[:3, :3], t[:3, 3]
    p05 = p - d6 * r[:, 2]
    rho = float(np.hypot(p05[0], p05[1]))
    if rho < abs(d4):
        short = abs(d4) - rho
        return ReachShortfall(short, "shoulder", (
            f"its wrist centre is {short * 1e3:.1f} mm inside the {abs(d4) * 1e3:.1f} mm "
            "cylinder around the base axis that no pose reaches (d4)"))  # fmt: skip
    best: ReachShortfall | None = None
    for shoulder in (1.0, -1.0):
        q1 = np.arctan2(p05[1], p05[0]) + shoulder * np.arccos(d4 / rho) + np.pi / 2.0
        s1, c1 = np.sin(q1), np.cos(q1)
        c5 = (p[0] * s1 - p[1] * c1 - d4) / d6
        if abs(c5) > 1.0:
            short = abs(c5 * d6) - abs(d6)
            found = ReachShortfall(short, "wrist", (
                f"its flange is {short * 1e3:.1f} mm farther from the arm's plane than the "
                f"wrist reaches (d6 = {abs(d6) * 1e3:.1f} mm)"))  # fmt: skip
            best = found if best is None or found.distance_m < best.distance_m else best
            continue
        for wrist in (1.0, -1.0):
            q5 = wrist * np.arccos(c5)
            s5 = np.sin(q5)
            sign5 = -1.0 if s5 < 0.0 else 1.0
            q6 = np.arctan2((-r[0, 1] * s1 + r[1, 1] * c1) * sign5,
                            (r[0, 0] * s1 - r[1, 0] * c1) * sign5)  # fmt: skip
            t14 = _inverse_transform(_dh(arm, 0, q1)) @ t @ _inverse_transform(
                _tail_transform(arm, q5, q6))  # fmt: skip
            length = float(np.hypot(t14[0, 3], t14[1, 3]))
            if length > a2 + a3:
                short = length - (a2 + a3)
                text = (
                    f"its wrist is {short * 1e3:.1f} mm beyond the reach of the upper arm "
                    f"and forearm (|a2| + |a3| = {(a2 + a3) * 1e3:.1f} mm from the shoulder)"
                )
            else:
                short = abs(a2 - a3) - length
                text = (
                    f"its wrist is {short * 1e3:.1f} mm too close to the shoulder for the "
                    f"elbow to fold (||a2| - |a3|| = {abs(a2 - a3) * 1e3:.1f} mm)"
                )
            found = ReachShortfall(short, "elbow", text)
            best = found if best is None or found.distance_m < best.distance_m else best
    if best is None:  # pragma: no cover - the loop always measures
        raise ValueError("no branch measured")
    return best
