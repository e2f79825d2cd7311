"""The collision world of a cell: obstacles in the base frame, the arm's and the tool's capsules.

Obstacles (``[[obstacle]]`` tables of a scenario, parsed by :func:`parse_obstacles`):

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
:func:`enclosing_capsule`. All lengths in the world are metres.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import ScenarioError
from .link_capsules import EXCLUDED_PAIRS, LINK_NAMES, link_capsules
from .so3 import pose_rotvec_to_matrix

FloatArray = NDArray[np.float64]

SHAPES: tuple[str, ...] = ("box", "cylinder", "sphere", "mesh", "plane")
TOOL_SHAPES: tuple[str, ...] = ("box", "cylinder", "sphere")
DEFAULT_CLEARANCE_MM = 10.0
DEFAULT_SELF_CLEARANCE_MM = 5.0
MAX_OBSTACLES = 256
MAX_SIZE_MM = 20_000.0
"""Largest edge, radius or length of an obstacle accepted, mm (a cell is smaller than 20 m)."""
MAX_MESH_BYTES = 64 * 1024 * 1024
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

    @property
    def bounding_radius_m(self) -> float:
        """Radius of a sphere about :attr:`centre` holding the body (inf for a plane)."""
        if self.shape == "plane":
            return math.inf
        if self.shape == "box":
            return float(np.linalg.norm(self.half))
        if self.shape == "cylinder":
            return float(math.hypot(self.half[0], self.half[2]))
        return float(self.half[0])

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


# --- parsing -----------------------------------------------------------------------------


def _number(
    entry: dict[str, Any],
    key: str,
    where: str,
    source: str,
    unit: str,
    *,
    required: bool = True,
    default: float = 0.0,
    positive: bool = True,
    maximum: float = MAX_SIZE_MM,
) -> float:
    if key not in entry:
        if required:
            raise ScenarioError(f"is required ({unit})", source=source, key=f"{where}.{key}")
        return default
    v = entry[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ScenarioError(f"{v!r} is not a number of {unit}", source=source, key=f"{where}.{key}")
    f = float(v) if abs(v) < 1e308 else math.inf
    if not math.isfinite(f):
        raise ScenarioError(f"{v} {unit}: must be finite", source=source, key=f"{where}.{key}")
    if positive and not f > 0.0:
        raise ScenarioError(f"{v:g} {unit}: must be positive", source=source, key=f"{where}.{key}")
    if not positive and f < 0.0:
        raise ScenarioError(
            f"{v:g} {unit}: must not be negative", source=source, key=f"{where}.{key}"
        )
    if f > maximum:
        raise ScenarioError(
            f"{v:g} {unit} is above {maximum:g} {unit}", source=source, key=f"{where}.{key}"
        )
    return f


def _numbers(
    entry: dict[str, Any], key: str, size: int, where: str, source: str, unit: str
) -> list[float]:
    if key not in entry:
        raise ScenarioError(
            f"is required ({size} values, {unit})", source=source, key=f"{where}.{key}"
        )
    raw = entry[key]
    if not isinstance(raw, list) or len(raw) != size:
        raise ScenarioError(
            f"needs {size} values ({unit}), got {raw!r}", source=source, key=f"{where}.{key}"
        )
    out = []
    for i, v in enumerate(raw):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ScenarioError(
                f"entry {i} is not a number: {v!r}", source=source, key=f"{where}.{key}"
            )
        f = float(v) if abs(v) < 1e308 else math.inf
        if not math.isfinite(f):
            raise ScenarioError(
                f"entry {i} is {v} {unit}: must be finite", source=source, key=f"{where}.{key}"
            )
        out.append(f)
    return out


def _pose(entry: dict[str, Any], where: str, source: str) -> FloatArray:
    """``pose`` [x, y, z mm, rx, ry, rz rad] -> (4, 4) metres."""
    p = _numbers(entry, "pose", 6, where, source, "mm x3, rad x3")
    if max(abs(v) for v in p[:3]) > MAX_SIZE_MM:
        raise ScenarioError(
            f"the position {p[:3]} mm is beyond +-{MAX_SIZE_MM:g} mm",
            source=source,
            key=f"{where}.pose",
        )
    if math.hypot(*p[3:]) > 4 * math.pi:
        raise ScenarioError(
            f"the rotation vector {p[3:]} rad is longer than 4 pi rad",
            source=source,
            key=f"{where}.pose",
        )
    arr = np.asarray(p)
    arr[:3] *= 1e-3
    out: FloatArray = pose_rotvec_to_matrix(arr)
    return out


def _allowed(entry: dict[str, Any], keys: set[str], where: str, source: str) -> None:
    for k in entry:
        if k not in keys:
            raise ScenarioError(
                f"unknown key (allowed here: {', '.join(sorted(keys))})",
                source=source,
                key=f"{where}.{k}",
            )


_OBSTACLE_KEYS = {
    "box": {"name", "shape", "size_mm", "pose"},
    "cylinder": {"name", "shape", "radius_mm", "length_mm", "pose"},
    "sphere": {"name", "shape", "radius_mm", "pose"},
    "mesh": {"name", "shape", "file", "scale", "pose"},
    "plane": {"name", "shape", "pose", "mounting"},
}


def _relative(source: str, name: str) -> Path:
    path = Path(name)
    if not path.is_absolute() and not source.startswith(("bundled:", "<")):
        path = Path(source).parent / path
    return path


def parse_obstacles(raw: Any, source: str) -> tuple[Obstacle, ...]:
    """The ``[[obstacle]]`` tables of a scenario (see the module docstring).

    Raises:
        ScenarioError: naming the file, the key (``obstacle[2].radius_mm``), value and unit.
    """
    if not isinstance(raw, list) or not all(isinstance(e, dict) for e in raw):
        raise ScenarioError(
            "must be an array of tables ([[obstacle]])", source=source, key="obstacle"
        )
    if len(raw) > MAX_OBSTACLES:
        raise ScenarioError(
            f"{len(raw)} obstacles, more than {MAX_OBSTACLES}", source=source, key="obstacle"
        )
    out: list[Obstacle] = []
    names: set[str] = set()
    for i, e in enumerate(raw):
        where = f"obstacle[{i}]"
        shape = e.get("shape")
        if shape not in SHAPES:
            raise ScenarioError(
                f"{shape!r} is not one of {', '.join(SHAPES)}", source=source, key=f"{where}.shape"
            )
        _allowed(e, _OBSTACLE_KEYS[shape], where, source)
        name = e.get("name", f"obstacle {i + 1}")
        if not isinstance(name, str) or not name:
            raise ScenarioError(f"{name!r} is not a name", source=source, key=f"{where}.name")
        if name in names:
            raise ScenarioError(f"{name!r} names two obstacles", source=source, key=f"{where}.name")
        names.add(name)
        pose = _pose(e, where, source)
        centre, rot = pose[:3, 3].copy(), pose[:3, :3].copy()
        if shape == "box":
            size = _numbers(e, "size_mm", 3, where, source, "mm")
            for k, v in enumerate(size):
                if not 0.0 < v <= MAX_SIZE_MM:
                    raise ScenarioError(
                        f"entry {k} is {v:g} mm: must be in (0, {MAX_SIZE_MM:g}] mm",
                        source=source,
                        key=f"{where}.size_mm",
                    )
            out.append(Obstacle(name, "box", centre, rot, np.asarray(size) * 0.5e-3))
        elif shape == "cylinder":
            r = _number(e, "radius_mm", where, source, "mm") * 1e-3
            h = _number(e, "length_mm", where, source, "mm") * 0.5e-3
            out.append(Obstacle(name, "cylinder", centre, rot, np.array([r, r, h])))
        elif shape == "sphere":
            r = _number(e, "radius_mm", where, source, "mm") * 1e-3
            out.append(Obstacle(name, "sphere", centre, rot, np.array([r, r, r])))
        elif shape == "plane":
            mounting = e.get("mounting", False)
            if not isinstance(mounting, bool):
                raise ScenarioError(
                    f"{mounting!r} is not true or false", source=source, key=f"{where}.mounting"
                )
            out.append(Obstacle(name, "plane", centre, rot, np.zeros(3), mounting))
        else:
            file = e.get("file")
            if not isinstance(file, str) or not file:
                raise ScenarioError(
                    "is required (an STL file, relative to the scenario)",
                    source=source,
                    key=f"{where}.file",
                )
            scale = _number(
                e,
                "scale",
                where,
                source,
                "m per file unit",
                required=False,
                default=1e-3,
                maximum=1.0,
            )
            path = _relative(source, file)
            vertices = read_stl(path, key=f"{where}.file", source=source) * scale
            box_c, box_axes, box_half = bounding_box(vertices)
            out.append(
                Obstacle(
                    name,
                    "box",
                    pose[:3, :3] @ box_c + pose[:3, 3],
                    pose[:3, :3] @ box_axes,
                    box_half,
                    source_shape="mesh",
                )
            )
    return tuple(out)


def parse_tool_geometry(
    raw: Any, source: str
) -> tuple[tuple[tuple[tuple[float, ...], tuple[float, ...], float], ...], str]:
    """``[robot] tool_geometry``: an STL path (mm) or an array of ``{shape, pose, ...}`` tables
    in the flange frame -> enclosing capsules (p0, p1, radius) in metres and a description."""
    key = "robot.tool_geometry"
    if isinstance(raw, str):
        vertices = read_stl(_relative(source, raw), key=key, source=source) * 1e-3
        a, b, r = enclosing_capsule(vertices)
        return ((tuple(a), tuple(b), r),), f"STL {raw} (enclosing capsule)"
    if not isinstance(raw, list) or not raw or not all(isinstance(e, dict) for e in raw):
        raise ScenarioError(
            "must be an STL file name or an array of tables with a shape", source=source, key=key
        )
    caps = []
    for i, e in enumerate(raw):
        where = f"{key}[{i}]"
        shape = e.get("shape")
        if shape not in TOOL_SHAPES:
            raise ScenarioError(
                f"{shape!r} is not one of {', '.join(TOOL_SHAPES)}",
                source=source,
                key=f"{where}.shape",
            )
        _allowed(e, _OBSTACLE_KEYS[shape] - {"name"}, where, source)
        pose = _pose(e, where, source)
        c, rot = pose[:3, 3], pose[:3, :3]
        if shape == "sphere":
            r = _number(e, "radius_mm", where, source, "mm", maximum=1000.0) * 1e-3
            a = b = c
        elif shape == "cylinder":
            r = _number(e, "radius_mm", where, source, "mm", maximum=1000.0) * 1e-3
            h = _number(e, "length_mm", where, source, "mm", maximum=2000.0) * 0.5e-3
            a, b = c - h * rot[:, 2], c + h * rot[:, 2]
        else:
            size = np.asarray(_numbers(e, "size_mm", 3, where, source, "mm"))
            if not np.all((size > 0) & (size <= 2000.0)):
                raise ScenarioError(
                    f"{size.tolist()} mm: every edge must be in (0, 2000] mm",
                    source=source,
                    key=f"{where}.size_mm",
                )
            k = int(np.argmax(size))
            others = np.delete(size, k) * 0.5e-3
            r = float(np.hypot(*others))
            h = size[k] * 0.5e-3
            a, b = c - h * rot[:, k], c + h * rot[:, k]
        caps.append((tuple(map(float, a)), tuple(map(float, b)), float(r)))
    return tuple(caps), f"{len(caps)} primitive(s) (enclosing capsules)"


def parse_collision_limits(raw: Any, source: str) -> tuple[float, float]:
    """``[limits.collision]`` -> (clearance_m, self_clearance_m)."""
    if not isinstance(raw, dict):
        raise ScenarioError("must be a table", source=source, key="limits.collision")
    _allowed(raw, {"clearance_mm", "self_clearance_mm"}, "limits.collision", source)
    c = _number(
        raw,
        "clearance_mm",
        "limits.collision",
        source,
        "mm",
        required=False,
        default=DEFAULT_CLEARANCE_MM,
        positive=False,
        maximum=MAX_CLEARANCE_MM,
    )
    s = _number(
        raw,
        "self_clearance_mm",
        "limits.collision",
        source,
        "mm",
        required=False,
        default=DEFAULT_SELF_CLEARANCE_MM,
        positive=False,
        maximum=MAX_CLEARANCE_MM,
    )
    return c * 1e-3, s * 1e-3


# --- meshes --------------------------------------------------------------------------------


def read_stl(path: Path, *, key: str = "", source: str = "") -> FloatArray:
    """The vertices (3F, 3) of a binary or ASCII STL file, in the file's units.

    Raises:
        ScenarioError: missing, unreadable, too large, malformed or empty (naming ``source``,
            the scenario, and ``key``; the message names the STL file).
    """
    where = source or str(path)
    shown = f"STL file {path}: "
    try:
        size = path.stat().st_size
        if size > MAX_MESH_BYTES:
            raise ScenarioError(
                shown + f"{size} bytes, above {MAX_MESH_BYTES} bytes", source=where, key=key
            )
        data = path.read_bytes()
    except FileNotFoundError:
        raise ScenarioError(shown + "not found", source=where, key=key) from None
    except OSError as exc:
        raise ScenarioError(
            shown + f"cannot read: {exc.strerror or exc}", source=where, key=key
        ) from None
    if len(data) >= 84:
        (count,) = struct.unpack_from("<I", data, 80)
        if 84 + 50 * count == len(data) and count > 0:
            rec = np.frombuffer(
                data,
                dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]),
                offset=84,
            )
            v = rec["v"].reshape(-1, 3).astype(float)
            if not np.all(np.isfinite(v)):
                raise ScenarioError(shown + "a vertex is not finite", source=where, key=key)
            return v
    try:
        text = data.decode("ascii")
    except UnicodeDecodeError:
        raise ScenarioError(
            shown + "neither a binary STL (size does not match its triangle count) nor ASCII STL",
            source=where,
            key=key,
        ) from None
    rows = []
    for line_no, line in enumerate(text.splitlines(), 1):
        parts = line.split()
        if parts[:1] == ["vertex"]:
            try:
                rows.append([float(p) for p in parts[1:4]])
            except ValueError:
                raise ScenarioError(
                    shown + f"line {line_no}: a vertex needs 3 numbers: {line.strip()!r}",
                    source=where,
                    key=key,
                ) from None
            if len(rows[-1]) != 3:
                raise ScenarioError(
                    shown + f"line {line_no}: a vertex needs 3 numbers", source=where, key=key
                )
    if not rows:
        raise ScenarioError(shown + "no triangles in this STL file", source=where, key=key)
    v = np.asarray(rows)
    if not np.all(np.isfinite(v)):
        raise ScenarioError(shown + "a vertex is not finite", source=where, key=key)
    return v


def bounding_box(vertices: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Oriented box (centre (3,), axes (3, 3) columns, half extents (3,)) around the
    vertices (V, 3), axes the principal axes of the vertices; every vertex is inside."""
    centred = vertices - vertices.mean(axis=0)
    _, vecs = np.linalg.eigh(centred.T @ centred)
    if np.linalg.det(vecs) < 0:
        vecs[:, 0] = -vecs[:, 0]
    local = vertices @ vecs
    lo, hi = local.min(axis=0), local.max(axis=0)
    half = np.maximum(0.5 * (hi - lo), 1e-6)
    return vecs @ (0.5 * (lo + hi)), vecs, half


def enclosing_capsule(vertices: FloatArray) -> tuple[FloatArray, FloatArray, float]:
    """A capsule (p0, p1, radius) holding every vertex (V, 3): along the principal axis,
    through the centre of the projected bounding box, radius the largest distance from that
    axis, ends as short as the radius allows."""
    c, axes, _ = bounding_box(vertices)
    axis = axes[:, int(np.argmax(np.var(vertices @ axes, axis=0)))]
    rel = vertices - c
    s = rel @ axis
    rho = np.linalg.norm(rel - s[:, None] * axis, axis=-1)
    r = float(rho.max()) + 1e-9
    h = np.sqrt(np.maximum(r * r - rho * rho, 0.0))
    hi, lo = float(np.max(s - h)), float(np.min(s + h))
    start = min(lo, hi)
    return c + start * axis, c + hi * axis, r
