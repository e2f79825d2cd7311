"""Path moves of ur_rtde (``moveJ(path)``, ``moveL(path)``, ``movePath``): parse and execute.

ur_rtde 1.6.5 does not send a path over RTDE. It stops its control script, injects the path
as URScript into the script's ``exec_move_path()`` (after the line ``# inject move path``),
uploads the script again and then sends command 45 (MOVE_PATH, ``input_int_register_1`` = 1
for asynchronous). Each waypoint arrives as two lines::

    signal_async_progress(3)
    movej([0.3,-1.3,1.4,-1.7,-1.4,0.5],a=1.2,v=0.5,r=0.02)

(``movel(p[...])``/``movep(p[...])`` for poses), the numbers printed by a C++ ``ostream`` with
its default 6 significant digits, so the controller (and the mock) receive the waypoints
rounded that way. :func:`parse_move_path` reads them from the uploaded script;
:class:`PathMove` runs them.

Approximation (documented): blends are not rounded. The arm goes **through every waypoint in
sequence**, each segment a rest-to-rest ``movej`` (:class:`mocks.motion.JointMove`, the
waypoint's ``v`` rad/s and ``a`` rad/s^2) or ``movel`` (:class:`mocks.motion.LinearMove`,
``v`` m/s and ``a`` m/s^2; ``movep`` is run as ``movel``). The blend radius ``r`` (m) is
recorded with each waypoint but does not shape the motion; a real controller starts the next
segment up to ``r`` before the waypoint, so the mock's path takes longer and passes the
waypoints exactly. A path with a blend radius > 0 leaves one WARNING ``not_modelled`` event
saying so (``mocks.urcontrol``), so the approximation is never a silent success.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .motion import JointMove, LinearMove

FloatArray = NDArray[np.float64]

MOVE_PATH_INJECTION = "# inject move path"
"""The marker line after which ur_rtde injects a path into ``exec_move_path()``."""

_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|[-+]?(?:inf|nan)"
_WAYPOINT = re.compile(
    rf"^\s*(?P<kind>movej|movel|movep)\(\s*(?P<pose>p?)\[(?P<values>[^\]]*)\]\s*,"
    rf"\s*a\s*=\s*(?P<a>{_NUMBER})\s*,\s*v\s*=\s*(?P<v>{_NUMBER})\s*,"
    rf"\s*r\s*=\s*(?P<r>{_NUMBER})\s*\)\s*$",
    re.IGNORECASE,
)
_EXEC_MOVE_PATH = re.compile(r"^\s*def\s+exec_move_path\s*\(\s*\)\s*:\s*$")


class MovePathError(ValueError):
    """An injected path line the mock cannot read (the controller would not compile it).

    Attributes:
        line: the offending script line.
    """

    def __init__(self, line: str, reason: str) -> None:
        self.line = line
        super().__init__(f"move path line {line.strip()!r}: {reason}")


@dataclass(frozen=True)
class PathWaypoint:
    """One waypoint of an injected path.

    Attributes:
        kind: ``"movej"``, ``"movel"`` or ``"movep"``.
        target: joints (rad) when ``is_pose`` is False, else a TCP pose (m, rad), (6,).
        is_pose: the target is a pose ``p[...]``.
        speed: ``v`` (rad/s for a joint target of ``movej``, else m/s).
        acceleration: ``a`` (rad/s^2, or m/s^2).
        blend_m: ``r``, blend radius (m); recorded, not modelled (see the module docstring).
    """

    kind: str
    target: tuple[float, ...]
    is_pose: bool
    speed: float
    acceleration: float
    blend_m: float

    def __post_init__(self) -> None:
        if len(self.target) != 6 or not all(math.isfinite(x) for x in self.target):
            raise ValueError(f"waypoint target must be 6 finite numbers, got {self.target}")


def _injected_lines(source: str) -> list[str]:
    """The body of ``exec_move_path()`` after the injection marker, up to its ``end``."""
    lines = source.splitlines()
    for i, line in enumerate(lines):
        if _EXEC_MOVE_PATH.match(line):
            body: list[str] = []
            for inner in lines[i + 1 :]:
                if inner.strip() == "end":
                    return body
                body.append(inner)
            return body
    return []


def parse_move_path(source: str) -> tuple[PathWaypoint, ...]:
    """Waypoints injected into the uploaded control script (empty when none were).

    Raises :class:`MovePathError` for an injected line that is neither a waypoint nor
    ``signal_async_progress(i)``/``textmsg(...)``/a comment.
    """
    waypoints: list[PathWaypoint] = []
    injected = False
    for line in _injected_lines(source):
        stripped = line.strip()
        if stripped == MOVE_PATH_INJECTION:
            injected = True
            continue
        if not injected or not stripped or stripped.startswith(("#", "textmsg(")):
            continue
        if re.fullmatch(r"signal_async_progress\(\s*\d+\s*\)", stripped):
            continue
        match = _WAYPOINT.match(line)
        if match is None:
            raise MovePathError(line, "not a movej/movel/movep waypoint")
        try:
            target = tuple(float(x) for x in match["values"].split(","))
            waypoints.append(
                PathWaypoint(
                    kind=match["kind"].lower(),
                    target=target,
                    is_pose=bool(match["pose"]),
                    speed=float(match["v"]),
                    acceleration=float(match["a"]),
                    blend_m=float(match["r"]),
                )  # fmt: skip
            )
        except ValueError as exc:
            raise MovePathError(line, str(exc)) from exc
    return tuple(waypoints)


PoseOf = Callable[[FloatArray], FloatArray]
"""``tcp_pose(q (6,)) -> pose (6,)``: the active TCP's pose at joints ``q``."""
IkOf = Callable[[FloatArray, FloatArray], FloatArray]
"""``ik(pose (6,), q_ref (6,)) -> q (6,)``; raises on an unreachable pose."""


class PathMove:
    """Run ``waypoints`` one after the other from the arm's current target.

    Args:
        waypoints: the parsed path (at least one).
        q_start: joints (rad, (6,)) when the path starts.
        speed_fraction: the speed slider (0..1), scales every ``v``.
        tcp_pose, ik: the controller's kinematics with its active TCP (``ik``: a ``movej``
            pose waypoint's joints, nearest the arm's).
        on_segment: called with the waypoint index as each segment starts (async progress).
        ik_step: the IK a ``movel`` segment calls every tick, for a pose one tick from the
            arm's (the controller's :meth:`~mocks.controller.Controller.ik_track`); ``ik`` when
            not given.

    Raises ``ValueError`` (from :mod:`mocks.motion`) for a non-positive ``v`` or ``a`` and the
    planner's ``UnreachablePoseError`` for a ``movej`` to an unreachable pose, as the segment
    starts.
    """

    def __init__(
        self, waypoints: Sequence[PathWaypoint], q_start: FloatArray, speed_fraction: float,
        tcp_pose: PoseOf, ik: IkOf, on_segment: Callable[[int], None] | None = None,
        ik_step: IkOf | None = None,
    ) -> None:  # fmt: skip
        if not waypoints:
            raise ValueError("a path move needs at least one waypoint")
        self.waypoints = tuple(waypoints)
        self._fraction = speed_fraction
        self._tcp_pose = tcp_pose
        self._ik = ik
        self._ik_step = ik if ik_step is None else ik_step
        self._on_segment = on_segment
        self.index = -1
        """Index of the waypoint the arm is heading to (-1 before the first tick)."""
        self.finished = False
        self._segment: JointMove | LinearMove | None = None
        self._q_start = np.array(q_start, dtype=float)

    def _start_segment(self, q_now: FloatArray) -> None:
        self.index += 1
        w = self.waypoints[self.index]
        target = np.array(w.target)
        v = w.speed * self._fraction
        if w.kind == "movej":
            q_goal = self._ik(target, q_now) if w.is_pose else target
            self._segment = JointMove(q_now, q_goal, v, w.acceleration)
        else:
            goal = target if w.is_pose else self._tcp_pose(target)
            self._segment = LinearMove(
                self._tcp_pose(q_now), goal, v, w.acceleration, self._ik_step
            )
        if self._on_segment is not None:
            self._on_segment(self.index)

    def waypoint_pose(self) -> FloatArray:
        """TCP pose (6,) of the waypoint the arm is heading to (``get_target_waypoint()``)."""
        w = self.waypoints[max(self.index, 0)]
        return np.array(w.target) if w.is_pose else self._tcp_pose(np.array(w.target))

    def step(self, dt_s: float, q_now: FloatArray) -> FloatArray:
        """Next joint target (rad, (6,)); segments follow each other without a pause tick."""
        if self._segment is None:
            self._start_segment(self._q_start)
        segment = self._segment
        if segment is None:  # for the type checker: _start_segment always sets one
            raise RuntimeError("path segment missing")
        q = segment.step(dt_s, q_now)
        if segment.finished:
            if self.index + 1 < len(self.waypoints):
                self._segment = None
                self._q_start = np.array(q, dtype=float)
            else:
                self.finished = True
        return q
