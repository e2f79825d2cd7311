"""Collision geometry: the link capsules enclose the UR meshes (measured), every distance
function agrees with coal (an independent implementation), gradients with finite differences,
and the between-sample speed bound holds."""

from __future__ import annotations

import math
import struct
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.collision import CollisionModel
from planner.distance import (
    capsule_box,
    capsule_capsule,
    capsule_cylinder,
    capsule_halfspace,
    capsule_sphere,
)
from planner.geometry import Obstacle, World
from planner.kinematics import frame_chain
from planner.link_capsules import EXCLUDED_PAIRS, LINK_CAPSULES
from planner.robot import ROBOTS, UR5
from planner.stl import bounding_box, enclosing_capsule, read_stl

coal = pytest.importorskip("coal")


def _mesh_vertices(name: str) -> list[np.ndarray]:
    """Every link's collision-mesh vertices in its DH frame (pinocchio's geometry model)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "fit_link_capsules", Path(__file__).parents[1] / "benchmarks" / "fit_link_capsules.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    out: list[np.ndarray] = module.link_vertices(name)
    return out


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = b - a
    dd = float(d @ d)
    t = np.clip((p - a) @ d / dd, 0.0, 1.0) if dd > 0 else np.zeros(len(p))
    return np.linalg.norm(p - (a + t[:, None] * d), axis=1)


@pytest.mark.parametrize("name", sorted(LINK_CAPSULES))
def test_every_mesh_vertex_is_inside_its_capsule(name: str) -> None:
    meshes = _mesh_vertices(name)
    for (frame, p0, p1, radius), vertices in zip(LINK_CAPSULES[name], meshes, strict=True):
        dist = _segment_distance(vertices, np.asarray(p0), np.asarray(p1))
        assert vertices.shape[0] > 100
        # inside, by at least 0.4 mm (the radius is padded by 0.5 mm)
        assert np.max(dist) <= radius - 4e-4, (name, frame, np.max(dist), radius)
        # and the capsule is not absurdly loose: some vertex within 15 mm of its surface
        assert np.max(dist) >= radius - 0.015


def test_excluded_pairs_overlap_through_their_joint() -> None:
    """The pairs one joint apart that are excluded are within 10 mm of each other at >= 80 %
    of random configurations, or within 20 mm at all of them: their capsules cannot be told
    apart from the enclosure."""
    rng = np.random.default_rng(7)
    q = rng.uniform(-math.pi, math.pi, size=(400, 6))
    for name, caps in LINK_CAPSULES.items():
        frames = frame_chain(ROBOTS[name], q)
        ends = [
            (
                frames[:, f, :3, :3] @ np.asarray(a) + frames[:, f, :3, 3],
                frames[:, f, :3, :3] @ np.asarray(b) + frames[:, f, :3, 3],
                r,
            )
            for f, a, b, r in caps
        ]
        for i, j in EXCLUDED_PAIRS:
            if j == i + 1:
                continue
            d = capsule_capsule(*ends[i], *ends[j])[0]
            overlapping = np.mean(d < 0.01) >= 0.8
            assert overlapping or np.max(d) < 0.02, (name, i, j, np.mean(d < 0.01), np.max(d))


def _frame(p0: np.ndarray, p1: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    d = p1 - p0
    length = float(np.linalg.norm(d))
    z = d / length if length > 1e-12 else np.array([0.0, 0.0, 1.0])
    x = np.cross(z, [1.0, 0.0, 0.0])
    if np.linalg.norm(x) < 0.1:
        x = np.cross(z, [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1), 0.5 * (p0 + p1), length


def _coal_distance(shape_a, tf_a, shape_b, tf_b) -> float:  # type: ignore[no-untyped-def]
    return float(
        coal.distance(shape_a, tf_a, shape_b, tf_b, coal.DistanceRequest(), coal.DistanceResult())
    )


def _rotation(v: list[float]) -> np.ndarray:
    from planner.so3 import rotvec_to_matrix

    out: np.ndarray = rotvec_to_matrix(np.asarray(v))
    return out


vec = st.lists(st.floats(-0.4, 0.4), min_size=3, max_size=3)
rotv = st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3)


@settings(max_examples=150, deadline=None, derandomize=True)
@given(
    a=vec,
    b=vec,
    r=st.floats(0.005, 0.1),
    c=vec,
    rv=rotv,
    h=st.lists(st.floats(0.01, 0.3), min_size=3, max_size=3),
)
def test_capsule_distances_match_coal(a, b, r, c, rv, h) -> None:  # type: ignore[no-untyped-def]
    """Positive distances equal coal's to 1e-6 m; when coal finds contact, so do we."""
    p0, p1, centre = np.asarray(a), np.asarray(b), np.asarray(c)
    rot, half = _rotation(rv), np.asarray(h)
    r_cap, mid, length = _frame(p0, p1)
    cap, tf_cap = coal.Capsule(r, length), coal.Transform3s(r_cap, mid)
    tf = coal.Transform3s(rot, centre)
    cases = {
        "box": (capsule_box(p0, p1, r, centre, rot, half)[0], coal.Box(*(2 * half))),
        "cylinder": (
            capsule_cylinder(p0, p1, r, centre, rot, half[0], half[2])[0],
            coal.Cylinder(half[0], 2 * half[2]),
        ),
        "sphere": (capsule_sphere(p0, p1, r, centre, half[0])[0], coal.Sphere(half[0])),
    }
    for name, (ours, shape) in cases.items():
        theirs = _coal_distance(cap, tf_cap, shape, tf)
        if theirs > 1e-6:
            assert float(ours) == pytest.approx(theirs, abs=2e-6), name
        else:
            assert float(ours) <= 2e-6, name


@settings(max_examples=150, deadline=None, derandomize=True)
@given(a=vec, b=vec, r=st.floats(0.005, 0.1), c=vec, d=vec, r2=st.floats(0.005, 0.1))
def test_capsule_capsule_matches_coal(a, b, r, c, d, r2) -> None:  # type: ignore[no-untyped-def]
    p0, p1, q0, q1 = map(np.asarray, (a, b, c, d))
    ra, ma, la = _frame(p0, p1)
    rb, mb, lb = _frame(q0, q1)
    theirs = _coal_distance(
        coal.Capsule(r, la),
        coal.Transform3s(ra, ma),
        coal.Capsule(r2, lb),
        coal.Transform3s(rb, mb),
    )
    ours = float(capsule_capsule(p0, p1, r, q0, q1, r2)[0])
    if theirs > 1e-6:
        assert ours == pytest.approx(theirs, abs=1e-7)
    else:
        assert ours <= 1e-7


@settings(max_examples=60, deadline=None, derandomize=True)
@given(a=vec, b=vec, r=st.floats(0.005, 0.1), n=rotv, off=st.floats(-0.3, 0.3))
def test_capsule_halfspace_matches_coal(a, b, r, n, off) -> None:  # type: ignore[no-untyped-def]
    normal = np.asarray(n)
    if np.linalg.norm(normal) < 1e-3:
        return
    normal = normal / np.linalg.norm(normal)
    p0, p1 = np.asarray(a), np.asarray(b)
    ra, ma, la = _frame(p0, p1)
    theirs = _coal_distance(
        coal.Capsule(r, la),
        coal.Transform3s(ra, ma),
        coal.Halfspace(normal, off),
        coal.Transform3s(),
    )
    ours = float(capsule_halfspace(p0, p1, r, normal * off, normal)[0])
    if theirs > 1e-6:
        assert ours == pytest.approx(theirs, abs=1e-7)
    else:
        assert ours <= 1e-7


def _world() -> World:
    obstacles = (
        Obstacle(
            "box",
            "box",
            np.array([0.35, -0.3, 0.3]),
            _rotation([0.2, 0.1, 0.4]),
            np.array([0.05, 0.08, 0.1]),
        ),
        Obstacle(
            "post",
            "cylinder",
            np.array([0.1, -0.5, 0.2]),
            _rotation([1.0, 0.0, 0.0]),
            np.array([0.04, 0.04, 0.2]),
        ),
        Obstacle("ball", "sphere", np.array([-0.3, -0.3, 0.4]), np.eye(3), np.full(3, 0.06)),
        Obstacle("table", "plane", np.array([0.0, 0.0, -0.02]), np.eye(3), np.zeros(3), True),
    )
    return World(obstacles, robot="ur5")


def test_distance_gradient_matches_finite_differences() -> None:
    model = CollisionModel(_world(), UR5)
    rng = np.random.default_rng(3)
    q = rng.uniform(-math.pi, math.pi, size=(40, 6))
    pd = model.distances(q, cull=False)
    s, p = np.meshgrid(np.arange(40), np.arange(model.n_pairs), indexing="ij")
    s, p = s.ravel(), p.ravel()
    grad = model.gradient(pd, s, p)
    h = 1e-7
    fd = np.empty_like(grad)
    for j in range(6):
        dq = np.zeros(6)
        dq[j] = h
        plus = model.distances(q + dq, cull=False).distance_m
        minus = model.distances(q - dq, cull=False).distance_m
        fd[:, j] = ((plus - minus) / (2 * h))[s, p]
    # the distance is not differentiable where the witness jumps (edges, faces): compare
    # where both agree on a smooth neighbourhood, i.e. the large majority
    close = np.all(np.abs(fd - grad) < 1e-4 + 1e-3 * np.abs(fd), axis=1)
    assert np.mean(close) > 0.97, np.mean(close)


def test_speed_bound_covers_every_capsule_point() -> None:
    """|d p / dt| of capsule surface points (finite differences) never exceeds the bound."""
    model = CollisionModel(_world(), UR5.with_tcp((0.0, 0.02, 0.15, 0.3, 0.0, 0.0)))
    rng = np.random.default_rng(11)
    q = rng.uniform(-math.pi, math.pi, size=(300, 6))
    qd = rng.uniform(-3.0, 3.0, size=(300, 6))
    h = 1e-7
    e0, e1 = model.capsule_ends(frame_chain(model.robot, q))
    f0, f1 = model.capsule_ends(frame_chain(model.robot, q + h * qd))
    bound = np.abs(qd) @ model.reach_m.T  # (N, K): rest of the formula with zero acceleration
    for t in (0.0, 0.5, 1.0):
        a = e0 + t * (e1 - e0)
        b = f0 + t * (f1 - f0)
        speed = np.linalg.norm(b - a, axis=-1) / h
        # a surface point is the axis point plus a radius vector turning at most |w| r;
        # reach_m includes the radius, so speed + |w| r <= bound as well
        assert np.all(speed <= bound + 1e-6)


def test_stl_reader_and_enclosures(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    tris = rng.normal(size=(30, 3, 3)) * [0.3, 0.1, 0.05] + [1.0, 2.0, 3.0]
    binary = tmp_path / "part.stl"
    with binary.open("wb") as fh:
        fh.write(b"\0" * 80 + struct.pack("<I", len(tris)))
        for t in tris:
            fh.write(struct.pack("<12fH", 0, 0, 0, *t.ravel(), 0))
    ascii_ = tmp_path / "part_ascii.stl"
    lines = ["solid part"]
    for t in tris:
        lines += ["facet normal 0 0 0", "outer loop"] + [
            f"vertex {x:.17g} {y:.17g} {z:.17g}" for x, y, z in t
        ]
        lines += ["endloop", "endfacet"]
    ascii_.write_text("\n".join(lines + ["endsolid part"]))
    vb, va = read_stl(binary), read_stl(ascii_)
    assert np.allclose(vb, tris.reshape(-1, 3).astype(np.float32))
    assert np.allclose(va, tris.reshape(-1, 3))
    c, axes, half = bounding_box(va)
    local = (va - c) @ axes
    assert np.all(np.abs(local) <= half + 1e-12)
    a, b, r = enclosing_capsule(va)
    assert np.all(_segment_distance(va, a, b) <= r)


def test_self_pair_bound_covers_the_relative_motion() -> None:
    """A self pair's distance changes at most at the pair's bound: the relative speed of the
    second capsule's points seen from the first's frame (finite differences)."""
    model = CollisionModel(World((), robot="ur5"), UR5)
    rng = np.random.default_rng(12)
    q = rng.uniform(-math.pi, math.pi, size=(200, 6))
    qd = rng.uniform(-3.0, 3.0, size=(200, 6))
    h = 1e-7
    f0, f1 = frame_chain(UR5, q), frame_chain(UR5, q + h * qd)
    e0 = model.capsule_ends(f0)
    e1 = model.capsule_ends(f1)
    bound = np.abs(qd) @ model.pair_reach_m.T  # (N, P)
    for p in np.flatnonzero(model.is_self):
        a, b = int(model.pair_a[p]), int(-1 - model.pair_b[p])
        fa = int(model.caps.frames[a])
        for end in (0, 1):
            # b's point in a's frame, before and after the step
            inv0 = np.linalg.inv(f0[:, fa])
            inv1 = np.linalg.inv(f1[:, fa])
            x0 = np.einsum("nij,nj->ni", inv0[:, :3, :3], e0[end][:, b]) + inv0[:, :3, 3]
            x1 = np.einsum("nij,nj->ni", inv1[:, :3, :3], e1[end][:, b]) + inv1[:, :3, 3]
            speed = np.linalg.norm(x1 - x0, axis=-1) / h
            assert np.all(speed <= bound[:, p] + 1e-6), (model.pair_names[p], end)


def test_tool_and_mesh_obstacle_enclosures(tmp_path: Path) -> None:
    """Tool primitives become capsules that hold them; an STL obstacle becomes a box that
    holds every vertex, placed by its pose."""
    from planner.so3 import pose_rotvec_to_matrix
    from planner.world_parse import parse_obstacles, parse_tool_geometry

    tool, _ = parse_tool_geometry(
        [
            {"shape": "box", "size_mm": [40, 60, 200], "pose": [0, 0, 100, 0.2, 0, 0]},
            {"shape": "cylinder", "radius_mm": 30, "length_mm": 80, "pose": [10, 0, 40, 0, 0.5, 0]},
            {"shape": "sphere", "radius_mm": 25, "pose": [0, 0, 210, 0, 0, 0]},
        ],
        "<test>",
    )
    box_pose = pose_rotvec_to_matrix(np.array([0.0, 0.0, 0.1, 0.2, 0.0, 0.0]))
    corners = np.array(np.meshgrid([-20, 20], [-30, 30], [-100, 100])).reshape(3, -1).T * 1e-3
    world_corners = corners @ box_pose[:3, :3].T + box_pose[:3, 3]
    a, b, r = (np.asarray(v) for v in tool[0])
    assert np.all(_segment_distance(world_corners, a, b) <= float(r) + 1e-12)
    cyl = pose_rotvec_to_matrix(np.array([0.01, 0.0, 0.04, 0.0, 0.5, 0.0]))
    ang = np.linspace(0, 2 * np.pi, 64)
    rim = np.concatenate([np.stack([0.03 * np.cos(ang), 0.03 * np.sin(ang), np.full(64, z)], 1)
                          for z in (-0.04, 0.04)])  # fmt: skip
    rim_world = rim @ cyl[:3, :3].T + cyl[:3, 3]
    a, b, r = (np.asarray(v) for v in tool[1])
    assert np.all(_segment_distance(rim_world, a, b) <= float(r) + 1e-12)
    assert tool[2][2] == pytest.approx(0.025)
    # an STL obstacle
    rng = np.random.default_rng(2)
    tris = rng.normal(size=(20, 3, 3)) * [100.0, 40.0, 10.0]
    stl = tmp_path / "part.stl"
    with stl.open("wb") as fh:
        fh.write(b"\0" * 80 + struct.pack("<I", len(tris)))
        for t in tris:
            fh.write(struct.pack("<12fH", 0, 0, 0, *t.ravel(), 0))
    (obs,) = parse_obstacles(
        [{"shape": "mesh", "file": "part.stl", "pose": [500, 0, 100, 0, 0, 1.0]}],
        str(tmp_path / "cell.toml"),
    )
    place = pose_rotvec_to_matrix(np.array([0.5, 0.0, 0.1, 0.0, 0.0, 1.0]))
    v = read_stl(stl) * 1e-3 @ place[:3, :3].T + place[:3, 3]
    local = (v - obs.centre) @ obs.rotation
    assert obs.shape == "box" and obs.source_shape == "mesh"
    assert np.all(np.abs(local) <= obs.half + 1e-9)


def test_link_capsules_do_not_move_with_the_tcp_setting() -> None:
    """Frame 6 of the chain is the TCP: the wrist 3 capsule (fitted in the flange frame) and a
    tool capsule are mapped through the TCP's inverse, so their base-frame placement is the
    same whatever TCP the model carries."""
    tcp = (0.01, -0.02, 0.15, 0.3, -0.2, 0.1)
    tool = (((0.0, 0.0, 0.0), (0.0, 0.0, 0.1), 0.03),)
    plain = CollisionModel(World((), robot="ur5", tool=tool), UR5)
    from planner.so3 import pose_rotvec_to_matrix

    with_tcp = CollisionModel(
        World((), robot="ur5", tool=tool, tcp_in_flange=pose_rotvec_to_matrix(np.array(tcp))),
        UR5.with_tcp(tcp),
    )
    q = np.random.default_rng(4).uniform(-3, 3, size=(50, 6))
    a = plain.capsule_ends(frame_chain(plain.robot, q))
    b = with_tcp.capsule_ends(frame_chain(with_tcp.robot, q))
    assert np.allclose(a[0], b[0], atol=1e-12) and np.allclose(a[1], b[1], atol=1e-12)
