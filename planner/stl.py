"""Triangle meshes as collision input: an STL reader (binary and ASCII) and the enclosing
shapes the collision world uses for a mesh (an oriented box, a capsule). Positions in the
file's units; no shape is smaller than the vertices it encloses (tested)."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .errors import ScenarioError

FloatArray = NDArray[np.float64]

MAX_MESH_BYTES = 64 * 1024 * 1024
"""Largest STL file read, bytes."""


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
