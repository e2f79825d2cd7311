"""The cell's collision world from a scenario: ``[[obstacle]]`` tables, ``[robot]
tool_geometry`` and ``[limits.collision]`` (see :mod:`planner.geometry` for the meaning of
each shape). Every problem raises :class:`~planner.errors.ScenarioError` naming the file,
the key, the value and its unit."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import ScenarioError
from .geometry import (
    DEFAULT_CLEARANCE_MM,
    DEFAULT_SELF_CLEARANCE_MM,
    MAX_CLEARANCE_MM,
    MAX_OBSTACLES,
    MAX_SIZE_MM,
    SHAPES,
    TOOL_SHAPES,
    Obstacle,
)
from .so3 import pose_rotvec_to_matrix
from .stl import bounding_box, enclosing_capsule, read_stl

FloatArray = NDArray[np.float64]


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
