"""A key pose the TCP cannot reach names the pose and how far out of reach it is (issue 9).

The expected distances are built independently of :mod:`planner.reach`: a configuration at
the edge of a reach condition (the elbow straight, or folded), its TCP pose from pinocchio,
then the TCP moved by a known distance straight out of reach along the arm's plane.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from planner.errors import UnreachablePoseError
from planner.kinematics import frame_chain
from planner.path import check_key_poses
from planner.pin_model import PinocchioArm
from planner.reach import reach_shortfall
from planner.robot import get_robot
from planner.so3 import matrix_to_rotvec
from tests.helpers import scenario_toml
from urtraj.cli import main


def _moved_out(model: str, q: list[float], distance_m: float, tcp: tuple[float, ...]):  # type: ignore[no-untyped-def]
    """The TCP pose (4, 4) of ``q`` moved ``distance_m`` along the shoulder -> wrist direction
    in the arm's plane (positive: away from the shoulder)."""
    robot = get_robot(model).with_tcp(tcp)
    pose = PinocchioArm(robot).forward_kinematics(np.array(q))
    frames = frame_chain(robot, np.array(q))
    z1 = frames[1, :3, 2]
    arm = frames[4, :3, 3] - frames[1, :3, 3]
    arm -= z1 * (arm @ z1)  # in the plane of the parallel joints
    pose[:3, 3] += distance_m * arm / np.linalg.norm(arm)
    return robot, pose


@pytest.mark.parametrize("model", ["ur5", "ur10e", "ur3e", "ur30"])
@pytest.mark.parametrize("distance_mm", [1.0, 50.0, 300.0])
def test_a_pose_beyond_the_stretched_arm_is_out_by_that_distance(
    model: str, distance_mm: float
) -> None:
    tcp = (0.0, 0.0, 0.15, 0.0, 0.0, 0.0)
    robot, pose = _moved_out(model, [0.3, -1.0, 0.0, -1.2, 1.3, 0.4], distance_mm * 1e-3, tcp)
    short = reach_shortfall(robot, pose)
    assert short.step == "elbow"
    assert short.distance_m == pytest.approx(distance_mm * 1e-3, abs=1e-9)
    assert f"{distance_mm:.1f} mm beyond the reach of the upper arm and forearm" in short.text


def test_reachable_poses_are_within_reach() -> None:
    rng = np.random.default_rng(3)
    for model in ("ur5", "ur16e", "ur20"):
        robot = get_robot(model).with_tcp((0.01, 0.0, 0.12, 0.0, 0.1, 0.0))
        arm = PinocchioArm(robot)
        for q in rng.uniform(-np.pi, np.pi, (40, 6)):
            assert reach_shortfall(robot, arm.forward_kinematics(q)).distance_m <= 1e-9


def test_inside_the_base_cylinder() -> None:
    robot = get_robot("ur5")
    pose = np.eye(4)
    pose[:3, :3] = np.diag([1.0, -1.0, -1.0])  # tool pointing down
    pose[:3, 3] = (0.03, 0.0, 0.4 - robot.d[5])  # wrist centre 30 mm from the base axis
    short = reach_shortfall(robot, pose)
    assert short.step == "shoulder"
    assert short.distance_m == pytest.approx(robot.d[3] - 0.03, abs=1e-12)


def test_key_pose_error_names_the_pose_and_the_distance(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    robot, pose = _moved_out("ur5", [0.3, -1.0, 0.0, -1.2, 1.3, 0.4], 0.25, (0.0,) * 6)
    inside = PinocchioArm(robot).forward_kinematics(np.array([0.3, -1.2, 1.0, -1.2, 1.3, 0.4]))
    poses = np.array([np.concatenate([m[:3, 3], matrix_to_rotvec(m[:3, :3])])
                      for m in (inside, pose)])  # fmt: skip
    with pytest.raises(UnreachablePoseError) as info:
        check_key_poses(robot, poses, ("home", "far"))
    assert info.value.index == 1 and info.value.distance_m == pytest.approx(0.25, abs=1e-9)
    assert "key pose far" in str(info.value) and "out of reach of the ur5 by 250.0 mm" in str(
        info.value
    )
    mm = poses * np.array([1e3, 1e3, 1e3, 1.0, 1.0, 1.0])
    scen = tmp_path / "far.toml"
    scen.write_text(scenario_toml(mm))
    code = main(["plan", str(scen), "--out", str(tmp_path / "t.csv"), "--quiet"])
    err = capsys.readouterr().err
    assert code != 0 and err.count("\n") == 1 and "Traceback" not in err
    assert "key pose P2" in err and "out of reach of the ur5 by 250.0 mm" in err, err
