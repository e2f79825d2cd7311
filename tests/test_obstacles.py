"""Obstacles in scenarios: every bad input one line (exit 2), paper-cell's collision found and
avoided with a certificate, a colliding key pose refused, a failed avoidance one line (exit 3),
seeded random worlds, and a self-collision."""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from planner import avoid
from planner.avoid import CollisionUnavoidable, KeyPoseCollision
from planner.bspline import evaluate_derivatives
from planner.collision import CollisionModel, certify_clearance
from planner.errors import ScenarioError
from planner.geometry import World
from planner.kinematics import frame_chain, tcp_pose_rotvec
from planner.plan import plan
from planner.robot import UR5
from planner.scenario import load_scenario, parse_scenario
from tests.helpers import random_reachable_poses, scenario_toml
from urtraj.cli import main

PAPER_MM = load_scenario("paper").key_poses * np.array([1e3, 1e3, 1e3, 1, 1, 1])
CELL_TEXT = (resources.files("planner") / "scenarios" / "paper-cell.toml").read_text()


def _cli(
    tmp_path: Path,
    text: str,
    capsys: pytest.CaptureFixture[str],
    files: dict[str, bytes] | None = None,
) -> tuple[int, str]:
    for name, data in (files or {}).items():
        (tmp_path / name).write_bytes(data)
    scen = tmp_path / "cell.toml"
    scen.write_text(text)
    out = tmp_path / "traj.csv"
    code = main(["plan", str(scen), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert not out.exists(), "nothing may be written"
    assert "Traceback" not in err and err.count("\n") == 1, err
    return code, err


BASE = scenario_toml(PAPER_MM)
BOX = (
    '\n[[obstacle]]\nname = "b"\nshape = "box"\nsize_mm = [100, 100, 100]\n'
    "pose = [0, -900, 300, 0, 0, 0]\n"
)
BAD_INPUTS = {
    "unknown shape": (
        BASE + '\n[[obstacle]]\nshape = "cone"\npose = [0,0,0,0,0,0]\n',
        "obstacle[0].shape",
        "'cone'",
    ),
    "box size count": (BOX.replace("[100, 100, 100]", "[100, 100]"), "obstacle[0].size_mm", "mm"),
    "box size zero": (
        BOX.replace("[100, 100, 100]", "[100, 0, 100]"),
        "obstacle[0].size_mm",
        "0 mm",
    ),
    "box size not a number": (
        BOX.replace("[100, 100, 100]", '[100, "a", 100]'),
        "obstacle[0].size_mm",
        "'a'",
    ),
    "pose length": (
        BOX.replace("[0, -900, 300, 0, 0, 0]", "[0, -900, 300]"),
        "obstacle[0].pose",
        "mm x3, rad x3",
    ),
    "pose infinite": (
        BOX.replace("[0, -900, 300, 0, 0, 0]", "[0, -900, inf, 0, 0, 0]"),
        "obstacle[0].pose",
        "inf",
    ),
    "pose far": (
        BOX.replace("[0, -900, 300, 0, 0, 0]", "[0, -90000, 300, 0, 0, 0]"),
        "obstacle[0].pose",
        "mm",
    ),
    "unknown obstacle key": (BOX + 'colour = "red"\n', "obstacle[0].colour", "allowed here"),
    "duplicate names": (BOX + BOX, "obstacle[1].name", "'b'"),
    "cylinder radius negative": (
        BASE + '\n[[obstacle]]\nshape = "cylinder"\nradius_mm = -5\nlength_mm = 100\n'
        "pose = [0, -900, 300, 0, 0, 0]\n",
        "obstacle[0].radius_mm",
        "-5 mm",
    ),
    "cylinder length missing": (
        BASE
        + '\n[[obstacle]]\nshape = "cylinder"\nradius_mm = 5\npose = [0, -900, 300, 0, 0, 0]\n',
        "obstacle[0].length_mm",
        "mm",
    ),
    "sphere radius text": (
        BASE
        + '\n[[obstacle]]\nshape = "sphere"\nradius_mm = "big"\npose = [0, -900, 300, 0, 0, 0]\n',
        "obstacle[0].radius_mm",
        "'big'",
    ),
    "plane mounting": (
        BASE + '\n[[obstacle]]\nshape = "plane"\nmounting = 3\npose = [0,0,-20,0,0,0]\n',
        "obstacle[0].mounting",
        "3",
    ),
    "mesh without file": (
        BASE + '\n[[obstacle]]\nshape = "mesh"\npose = [0,-900,0,0,0,0]\n',
        "obstacle[0].file",
        "STL",
    ),
    "mesh missing": (
        BASE + '\n[[obstacle]]\nshape = "mesh"\nfile = "nope.stl"\npose = [0,-900,0,0,0,0]\n',
        "obstacle[0].file",
        "not found",
    ),
    "mesh not stl": (
        BASE + '\n[[obstacle]]\nshape = "mesh"\nfile = "junk.stl"\npose = [0,-900,0,0,0,0]\n',
        "obstacle[0].file",
        "STL",
    ),
    "clearance negative": (
        BASE + "\n[limits.collision]\nclearance_mm = -1\n",
        "limits.collision.clearance_mm",
        "-1 mm",
    ),
    "clearance huge": (
        BASE + "\n[limits.collision]\nclearance_mm = 5000\n",
        "limits.collision.clearance_mm",
        "5000 mm",
    ),
    "self clearance text": (
        BASE + '\n[limits.collision]\nself_clearance_mm = "x"\n',
        "limits.collision.self_clearance_mm",
        "wrong type",
    ),
    "collision unknown key": (
        BASE + "\n[limits.collision]\nclearance_m = 1\n",
        "limits.collision.clearance_m",
        "unknown key",
    ),
    "tool shape": (
        BASE.replace(
            'model = "ur5"',
            'model = "ur5"\ntool_geometry = [{shape = "cone", pose = [0,0,0,0,0,0]}]',
        ),
        "robot.tool_geometry[0].shape",
        "'cone'",
    ),
    "tool cylinder radius": (
        BASE.replace(
            'model = "ur5"',
            'model = "ur5"\ntool_geometry = [{shape '
            '= "cylinder", radius_mm = 0, length_mm = 100, '
            "pose = [0,0,50,0,0,0]}]",
        ),
        "robot.tool_geometry[0].radius_mm",
        "0 mm",
    ),
    "tool stl missing": (
        BASE.replace('model = "ur5"', 'model = "ur5"\ntool_geometry = "t.stl"'),
        "robot.tool_geometry",
        "not found",
    ),
    "no geometry for the arm": (
        BASE.replace('model = "ur5"', 'model = "ur5e"') + BOX,
        "robot.model",
        "ur5e",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
def test_every_bad_obstacle_input_is_one_line_exit_2(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text, key, value = BAD_INPUTS[case]
    if text.startswith("\n[[obstacle]]"):
        text = BASE + text
    code, err = _cli(tmp_path, text, capsys, {"junk.stl": b"\x80\x81 not a mesh"})
    assert code == 2, err
    assert "cell.toml" in err and key in err and value in err, err


def test_today_paper_plan_collides_in_paper_cell(cell_plan) -> None:  # type: ignore[no-untyped-def]
    """The exact plan of ``paper``, checked against paper-cell's world, collides with both the
    camera housing and the pipe; on the arm configuration paper-cell plans on (its start
    configuration's branch) no key pose is near either. (``paper``'s own plan may take another
    branch: the Cartesian velocity binds, so all shoulder- branches tie to 1e-10 s.)"""
    cell = load_scenario("paper-cell")
    assert cell.world is not None
    traj = plan(load_scenario("paper")).trajectory
    model = CollisionModel(cell.world, cell.robot)
    c = certify_clearance(
        model, traj.t_s, traj.q_rad, traj.qd_rad_s, cell.limits.joint_acceleration_rad_s2
    )
    assert not c.ok and c.min_distance_m < 0.0
    d = model.distances(traj.q_rad).distance_m
    for name in ("camera housing", "pipe"):  # both are hit
        pairs = [i for i, n in enumerate(model.pair_names) if n.endswith(f"/ {name}")]
        assert np.min(d[:, pairs]) < 0.0, name
    # neither obstacle is on a key pose: every key pose keeps > 20 mm from both
    t_cell = cell_plan.trajectory.t_s
    keys = np.minimum(np.searchsorted(t_cell, cell_plan.key_times_s - 1e-9), len(t_cell) - 1)
    at_keys = model.distances(cell_plan.trajectory.q_rad[keys]).distance_m
    obstacle = ~model.is_self
    assert np.min(at_keys[:, obstacle]) > 0.02


@pytest.fixture(scope="module")
def cell_plan():  # type: ignore[no-untyped-def]
    return plan(load_scenario("paper-cell"))


def test_paper_cell_plans_collision_free_and_certified(cell_plan) -> None:  # type: ignore[no-untyped-def]
    r = cell_plan
    assert r.feasible and r.collision is not None and r.collision.ok
    cell = r.scenario
    assert cell.world is not None
    model = CollisionModel(cell.world, cell.robot)
    traj = r.trajectory
    # an independent re-check: every sample, every pair exact (no broad phase)
    d = model.distances(traj.q_rad, cull=False).distance_m
    assert np.all(d >= model.clearance_m - 1e-12)
    assert r.collision.min_distance_m == pytest.approx(float(np.min(d)), abs=1e-12)
    # the key poses are hit: the spline at the key parameters, through the joints' FK
    problem = r.path_problem()
    ratios = r.intervals_s / r.total_time_s
    key_u = problem.knots_and_keys(ratios[None])[1]
    assert r.knots is not None and r.control_points is not None
    pose = evaluate_derivatives(r.knots[None], r.control_points[None], problem.degree, key_u, 0)[0]
    assert np.allclose(pose[0], cell.key_poses, atol=1e-9)
    q_keys = problem.evaluate(r.knots[None], r.control_points[None], key_u, [r.branch]).q[0]
    got = tcp_pose_rotvec(cell.robot, q_keys)
    assert np.allclose(got[:, :3], cell.key_poses[:, :3], atol=1e-9)
    s = r.summary()
    assert s["collision"]["certified"] and s["ratios"]["collision"] <= 1.0
    assert s["collision"]["colliding_plan_time_s"] == pytest.approx(
        plan(load_scenario("paper")).total_time_s
    )


def test_key_pose_inside_an_obstacle_is_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    p3 = PAPER_MM[2]
    text = BASE + (
        f'\n[[obstacle]]\nname = "ball"\nshape = "sphere"\nradius_mm = 30\n'
        f"pose = [{p3[0]}, {p3[1]}, {p3[2]}, 0, 0, 0]\n"
    )
    code, err = _cli(tmp_path, text, capsys)
    assert code == 2 and "key pose P3 collides" in err and "/ ball" in err and "mm" in err, err
    with pytest.raises(KeyPoseCollision) as info:
        plan(parse_scenario(text))
    assert info.value.pose == "P3" and info.value.distance_m < 0


def test_failed_avoidance_is_one_line_exit_3(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """With no LP steps allowed, paper-cell's collision stays: exit 3, one line naming the
    pair, time, depth and the key poses around it, and nothing written."""
    monkeypatch.setattr(avoid, "MAX_ITERATIONS", 0)
    code, err = _cli(tmp_path, CELL_TEXT, capsys)
    assert code == 3, err
    assert "no collision-free path found" in err and "camera housing" in err
    assert "t = " in err and "mm inside the clearance" in err and "(P1-P2)" in err


# seeds whose plain spline the generator below can block (paths clear of self-collision without
# obstacles): for 2, 3, 5 and 8 no drawn obstacle blocks the path and keeps every key pose clear
@pytest.mark.parametrize("seed", [1, 4, 6, 7])
def test_random_obstacles_plan_clear_or_fail_with_one_line(seed: int) -> None:
    """Seeded worlds: key poses clear, the plain spline blocked by a box or a cylinder at one
    of its mid-segment samples. Each plans collision-free (re-checked here on every sample and
    pair) or raises the one-line CollisionUnavoidable; never silently."""
    poses, _ = random_reachable_poses(UR5, seed)
    rng = np.random.default_rng(seed)
    base = scenario_toml(poses, name=f"rand{seed}")
    free = plan(parse_scenario(base))
    traj = free.trajectory
    for _attempt in range(200):  # find an obstacle that blocks the path but no key pose
        k = int(rng.integers(0, len(free.key_times_s) - 1))
        t_mid = 0.5 * (free.key_times_s[k] + free.key_times_s[k + 1])
        i = int(np.searchsorted(traj.t_s, t_mid))
        link = int(rng.integers(3, 7))
        direction = rng.normal(size=3)
        offset = direction / np.linalg.norm(direction) * rng.uniform(0.06, 0.12)
        centre = frame_chain(UR5, traj.q_rad[i])[link, :3, 3] + offset
        shape = "box" if rng.random() < 0.5 else "cylinder"
        size = "size_mm = [60, 60, 60]" if shape == "box" else "radius_mm = 30\nlength_mm = 120"
        mm = centre * 1e3
        text = base + (
            f'\n[[obstacle]]\nname = "o"\nshape = "{shape}"\n{size}\n'
            f"pose = [{mm[0]:.3f}, {mm[1]:.3f}, {mm[2]:.3f}, 0.3, 0.2, 0.1]\n"
        )
        scen = parse_scenario(text)
        assert scen.world is not None
        model = CollisionModel(scen.world, UR5)
        d = model.distances(traj.q_rad).distance_m
        keys = np.minimum(np.searchsorted(traj.t_s, free.key_times_s - 1e-9), len(traj.t_s) - 1)
        margin = d - model.clearance_m
        obstacle = ~model.is_self
        if (
            np.min(margin[:, obstacle]) < 0.0
            and np.min(margin[keys]) > 0.0
            and np.min(margin[keys][:, obstacle]) > 0.005
        ):
            break
    else:
        pytest.fail("no blocking obstacle found")
    try:
        r = plan(scen)
    except CollisionUnavoidable as exc:
        line = str(exc)
        assert "\n" not in line and "no collision-free path found" in line and "t = " in line
        assert exc.segment.startswith("P") and math.isfinite(exc.depth_mm)
        return
    assert r.collision is not None and r.collision.ok and r.feasible
    d = model.distances(r.trajectory.q_rad, cull=False).distance_m
    assert np.all(d >= model.clearance_m - 1e-12)


def test_self_collision_folding_the_wrist_into_the_upper_arm() -> None:
    """A joint motion folding the elbow until the wrist meets the upper arm: the self pair is
    found and the certificate fails; pinocchio + coal on the real meshes agree that the
    meshes touch there."""
    world = World((), robot="ur5", self_clearance_m=0.005)
    model = CollisionModel(world, UR5)
    n = 400
    t = np.linspace(0.0, 4.0, n)
    q = np.tile(np.radians([0.0, -90.0, 0.0, -90.0, 0.0, 0.0]), (n, 1))
    q[:, 2] = np.radians(np.linspace(0.0, 170.0, n))
    qd = np.gradient(q, t, axis=0)
    c = certify_clearance(model, t, q, qd, np.full(6, 3.0))
    assert not c.ok and c.min_distance_m < 0.0
    first, second = c.pair.split(" / ")
    assert first in ("upper_arm", "shoulder", "base") and second.startswith("wrist")
    d = model.distances(q).distance_m
    start_ok = np.all(d[0] >= model.clearance_m)
    assert start_ok  # the stretched arm is clear
    # the real meshes (pinocchio's collision model, coal) collide at the folded end too
    pin = pytest.importorskip("pinocchio")
    from urtraj.arm_visual import share_folder

    share = share_folder()
    assert share is not None
    urdf = share / "example-robot-data/robots/ur_description/urdf/ur5_robot.urdf"
    pmodel = pin.buildModelFromUrdf(str(urdf))
    geom = pin.buildGeomFromUrdf(
        pmodel, str(urdf), pin.GeometryType.COLLISION, package_dirs=[str(share)]
    )
    geom.addAllCollisionPairs()
    names = [g.name for g in geom.geometryObjects]
    ua = names.index("upper_arm_link_0")
    data, gdata = pmodel.createData(), pin.GeometryData(geom)
    pin.computeDistances(pmodel, data, geom, gdata, q[-1])
    wrists = [
        gdata.distanceResults[k].min_distance
        for k, cp in enumerate(geom.collisionPairs)
        if {cp.first, cp.second} & {ua}
        and {names[cp.first], names[cp.second]} & {"wrist_2_link_0", "wrist_3_link_0"}
    ]
    assert min(wrists) < 0.02, wrists


def test_world_without_obstacles_is_none_for_plain_scenarios() -> None:
    assert load_scenario("paper").world is None
    with pytest.raises(ScenarioError):
        parse_scenario(BASE + "\n[[obstacle]]\nshape = 3\n")


def test_given_intervals_that_collide_are_reported_infeasible(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``--intervals`` are judged as given: paper's own intervals in paper-cell are infeasible
    on the collision ratio, exit 3, and the summary names the pair."""
    paper = plan(load_scenario("paper"))
    assert "collision" not in paper.summary()
    scen = tmp_path / "cell.toml"
    scen.write_text(CELL_TEXT)
    summary = tmp_path / "s.json"
    intervals = ",".join(f"{v:.6f}" for v in paper.intervals_s)
    code = main(["plan", str(scen), "--intervals", intervals, "--summary", str(summary),
                 "--quiet"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 3 and "collision" in err, err
    import json

    s = json.loads(summary.read_text())
    assert s["feasible"] is False and s["ratios"]["collision"] > 1.0
    assert "camera housing" in s["collision"]["pair"] and not s["collision"]["certified"]


def test_self_collision_is_avoided_by_the_planner() -> None:
    """Two key poses over the base's front: the plain spline folds wrist 3 into the forearm
    (within the 5 mm self clearance, certificate failing); with ``[limits.collision]`` the
    planner bends the path and certifies it, key poses kept."""
    poses = np.array([[300, -150, 400, 0, 3.1416, 0], [-300, -150, 400, 0, 3.1416, 0]], float)
    base = scenario_toml(poses, name="fold")
    free = plan(parse_scenario(base))
    scen = parse_scenario(base + "\n[limits.collision]\nself_clearance_mm = 5\n")
    assert scen.world is not None and not scen.world.obstacles
    model = CollisionModel(scen.world, UR5)
    traj = free.trajectory
    before = certify_clearance(model, traj.t_s, traj.q_rad, traj.qd_rad_s,
                               scen.limits.joint_acceleration_rad_s2)  # fmt: skip
    assert not before.ok and before.certified_pair == "forearm / wrist_3"
    r = plan(scen)
    assert r.collision is not None and r.collision.ok and r.feasible
    d = model.distances(r.trajectory.q_rad, cull=False).distance_m
    assert np.all(d >= model.clearance_m - 1e-12)
    assert r.colliding_time_s == pytest.approx(free.total_time_s)
