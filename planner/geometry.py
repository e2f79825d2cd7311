"""The collision world of a cell: obstacles in the base frame, the arm's and the tool's capsules.

Obstacles (``[[obstacle]]`` tables of a scenario, parsed by
:func:`planner.world_parse.parse_obstacles`):

* ``box``: ``size_mm`` (3 edge lengths), ``pose`` (its centre and axes);
* ``cylinder``: ``radius_mm``, ``length_mm``, ``pose`` (centre; axis along the pose's z);
* ``sphere``: ``radius_mm``, ``pose`` (centre);
* ``mesh``: ``file`` (a binary or ASCII STL, relative to the scenario, millimetres unless
  ``scale`` says otherwise), ``pose``; the planner checks its oriented bounding box (principal
  axes of the vertices), which encloses the mesh, so the check is conservative;
* ``plane``: ``pose``; the obstacle is the half-space below the plane through the pose's
  origin, normal along the pose's z (a table top: ``pose = [0, 0, 0, 0, 0, 0]``). With
  ``mounting = true`` it is the plate the arm stands on: the base and the shoulder (which
  only turn about the base axis, at a fixed height) are not checked against it, as UR excludes
  the mounting plate against the base.

Poses are pendant data: ``[x, y, z]`` mm and a rotation vector ``[rx, ry, rz]`` rad in the
base frame. The tool (``[robot] tool_geometry``: boxes, cylinders and spheres in the flange
frame, or an STL file) is enclosed by capsules carried by the flange: a sphere is itself, a
cylinder the capsule of its axis and radius, a box the capsule along its longest edge with
the half-diagonal of its cross-section as radius, an STL mesh the capsule of
:func:`planner.stl.enclosing_capsule`. All lengths in the world are metres.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import ScenarioError
from .link_capsules import EXCLUDED_PAIRS, LINK_NAMES, link_capsules

FloatArray = NDArray[np.float64]

SHAPES: tuple[str, ...] = ("box", "cylinder", "sphere", "mesh", "plane")
TOOL_SHAPES: tuple[str, ...] = ("box", "cylinder", "sphere")
DEFAULT_CLEARANCE_MM = 10.0
DEFAULT_SELF_CLEARANCE_MM = 5.0
MAX_OBSTACLES = 256
MAX_SIZE_MM = 20_000.0
"""Largest edge, radius or length of an obstacle accepted, mm (a cell is smaller than 20 m)."""
MAX_CLEARANCE_MM = 1000.0
TOOL_NAME = "tool"


@dataclass(frozen=True)
class Obstacle:
    """One obstacle, base frame, metres.

    Attributes:
        name: as the scenario names it.
        shape: ``box``, ``cylinder``, ``sphere``, ``plane`` (a ``mesh`` is stored as its box).
        centre: (3,) centre (box, cylinder, sphere) or a point of the plane.
        rotation: (3, 3) axes in the base frame (columns); the plane's normal is column 2.
        half: (3,) box half extents; cylinder (radius, radius, half length); sphere
            (radius, radius, radius); zeros for a plane.
        mounting: a plane the arm stands on (base and shoulder not checked against it).
        source_shape: the shape the scenario gave (``mesh`` for an STL's box).
    """

    name: str
    shape: str
    centre: FloatArray
    rotation: FloatArray
    half: FloatArray
    mounting: bool = False
    source_shape: str = ""

    def to_json(self) -> dict[str, Any]:
        """Plain JSON, metres (the sidecar's form; :func:`obstacle_from_json` reads it)."""
        return {
            "name": self.name,
            "shape": self.shape,
            "centre_m": self.centre.tolist(),
            "rotation": self.rotation.tolist(),
            "half_m": self.half.tolist(),
            "mounting": self.mounting,
            "source_shape": self.source_shape or self.shape,
        }


def obstacle_from_json(d: dict[str, Any]) -> Obstacle:
    """Inverse of :meth:`Obstacle.to_json` (raises ScenarioError on a malformed entry)."""
    try:
        return Obstacle(
            str(d["name"]),
            str(d["shape"]),
            np.asarray(d["centre_m"], dtype=float).reshape(3),
            np.asarray(d["rotation"], dtype=float).reshape(3, 3),
            np.asarray(d["half_m"], dtype=float).reshape(3),
            bool(d.get("mounting", False)),
            str(d.get("source_shape", d["shape"])),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise ScenarioError(
            f"a malformed obstacle entry: {exc}", key="collision.obstacles"
        ) from None


@dataclass(frozen=True)
class RobotCapsules:
    """The capsules of the arm and its tool, each rigid on one DH frame.

    Attributes:
        names: (K,) link names, then ``tool`` / ``tool[i]``.
        frames: (K,) DH frame index 0..6 each capsule moves with.
        p0, p1: (K, 3) segment ends in that frame, metres.
        radius: (K,) radii, metres.
        self_pairs: (P, 2) capsule index pairs checked against each other.
        link: (K,) the link index 0..6 of each capsule (a tool capsule: 7).
    """

    names: tuple[str, ...]
    frames: NDArray[np.int_]
    p0: FloatArray
    p1: FloatArray
    radius: FloatArray
    self_pairs: NDArray[np.int_]
    link: NDArray[np.int_]


@dataclass(frozen=True)
class World:
    """What the arm must not touch, and how far it must keep away.

    Attributes:
        obstacles: the obstacles, base frame.
        clearance_m: least distance between the arm or tool and any obstacle, m.
        self_clearance_m: least distance between checked pairs of the arm's own capsules, m.
        robot: the arm's model name; tool: the tool capsules in the flange frame, as
            (p0 (3,), p1 (3,), radius) metres.
        tool_source: how the tool was given (for the summary).
    """

    obstacles: tuple[Obstacle, ...]
    clearance_m: float = DEFAULT_CLEARANCE_MM * 1e-3
    self_clearance_m: float = DEFAULT_SELF_CLEARANCE_MM * 1e-3
    robot: str = "ur5"
    tool: tuple[tuple[tuple[float, ...], tuple[float, ...], float], ...] = ()
    tool_source: str = ""
    tcp_in_flange: FloatArray = field(default_factory=lambda: np.eye(4))

    def capsules(self) -> RobotCapsules:
        """The link capsules of :attr:`robot` and the tool's, in their DH frames (frame 6 is
        the TCP: a tool capsule is mapped from the flange frame through the TCP's inverse)."""
        rows = link_capsules(self.robot)
        names = list(LINK_NAMES)
        frames = [r[0] for r in rows]
        p0 = [r[1] for r in rows]
        p1 = [r[2] for r in rows]
        rad = [r[3] for r in rows]
        links = list(range(7))
        # frame 6 of frame_chain is the TCP: points given in the flange frame map by TCP^-1,
        # and so do the wrist 3 capsule's (fitted in the flange frame)
        inv = np.linalg.inv(self.tcp_in_flange)
        p0[6] = tuple(inv[:3, :3] @ np.asarray(p0[6]) + inv[:3, 3])
        p1[6] = tuple(inv[:3, :3] @ np.asarray(p1[6]) + inv[:3, 3])
        for i, (a, b, r) in enumerate(self.tool):
            names.append(TOOL_NAME if len(self.tool) == 1 else f"{TOOL_NAME}[{i}]")
            frames.append(6)
            p0.append(tuple(inv[:3, :3] @ np.asarray(a) + inv[:3, 3]))
            p1.append(tuple(inv[:3, :3] @ np.asarray(b) + inv[:3, 3]))
            rad.append(r)
            links.append(7)
        pairs = []
        for i in range(len(names)):
            for j in range(i + 1, len(names)):
                li, lj = links[i], links[j]
                if lj == 7 and li >= 5:  # the tool on the flange: wrist 3 and wrist 2
                    continue
                if li == lj or (li, lj) in EXCLUDED_PAIRS:
                    continue
                pairs.append((i, j))
        return RobotCapsules(
            tuple(names),
            np.asarray(frames),
            np.asarray(p0, dtype=float),
            np.asarray(p1, dtype=float),
            np.asarray(rad, dtype=float),
            np.asarray(pairs, dtype=int).reshape(-1, 2),
            np.asarray(links),
        )

    def to_json(self) -> dict[str, Any]:
        """Plain JSON (the trajectory sidecar's ``collision`` entry), metres."""
        return {
            "robot": self.robot,
            "clearance_m": self.clearance_m,
            "self_clearance_m": self.self_clearance_m,
            "obstacles": [o.to_json() for o in self.obstacles],
            "tool_capsules_m": [[list(a), list(b), r] for a, b, r in self.tool],
            "tool_source": self.tool_source,
            "tcp_in_flange": self.tcp_in_flange.tolist(),
        }


def world_from_json(d: dict[str, Any]) -> World:
    """Inverse of :meth:`World.to_json`."""
    try:
        return World(
            tuple(obstacle_from_json(o) for o in d["obstacles"]),
            float(d["clearance_m"]),
            float(d["self_clearance_m"]),
            str(d["robot"]),
            tuple(
                (tuple(map(float, a)), tuple(map(float, b)), float(r))
                for a, b, r in d.get("tool_capsules_m", [])
            ),
            str(d.get("tool_source", "")),
            np.asarray(d.get("tcp_in_flange", np.eye(4)), dtype=float).reshape(4, 4),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise ScenarioError(f"a malformed collision world: {exc}", key="collision") from None
