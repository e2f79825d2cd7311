"""Seeded random reachable UR5 scenarios of any number of key poses, for planning at scale.

A scenario is a random joint walk: a start configuration away from the singularities, then
one random step (up to 0.5 rad per joint) per key-pose interval, each step kept only when the
straight joint segment to it stays clear of the wrist, elbow and shoulder singularities,
inside the paper's Cartesian position range with a margin and off the base column. The key
poses are the flange poses of the walk (mm, rotation vectors continuous from pose to pose, as
a pendant shows them); the walk stays in one IK branch, which the scenario fixes. A walk whose
pose-space cubic (at the optimizer's start ratios) leaves that branch is drawn again.

Used by ``benchmarks/plan_scaling.py`` and ``benchmarks/plan_reference.py``; the reference
file stores the poses themselves, so the tests do not depend on this generator.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from planner.ik import ALL_BRANCHES, ik_branch
from planner.kinematics import forward_kinematics, jacobian, tcp_pose_rotvec
from planner.optimize import start_ratios
from planner.path import problem_for_scenario
from planner.robot import UR5, RobotModel
from planner.scenario import Scenario, parse_scenario
from planner.so3 import rotvec_continuous
from tests.helpers import scenario_toml

FloatArray = NDArray[np.float64]

#: Largest joint step of the walk per interval, rad.
STEP_RAD = 0.5
#: Samples of each straight joint segment checked for singularities and reach.
SEGMENT_SAMPLES = 24


def _segment_ok(robot: RobotModel, q_from: FloatArray, q_to: FloatArray) -> bool:
    dense = np.linspace(q_from, q_to, SEGMENT_SAMPLES)
    if np.any(np.abs(dense) > 2.0 * np.pi - 0.5):
        return False
    if not (
        np.all(np.abs(np.sin(dense[:, 4])) > 0.3) and np.all(np.abs(np.sin(dense[:, 2])) > 0.3)
    ):
        return False
    if np.min(np.linalg.svd(jacobian(robot, dense), compute_uv=False)[:, -1]) < 0.05:
        return False
    reach = tcp_pose_rotvec(robot, dense)[:, :3]
    inside = np.all(np.abs(reach) <= np.array([0.9, 0.9, 0.65]))
    return bool(inside and np.min(np.hypot(reach[:, 0], reach[:, 1])) >= 0.2)


def _poses(robot: RobotModel, q: FloatArray) -> FloatArray:
    poses = tcp_pose_rotvec(robot, q)
    for i in range(1, q.shape[0]):
        poses[i, 3:] = rotvec_continuous(poses[i, 3:], poses[i - 1, 3:])
    poses[:, :3] *= 1e3
    return poses


def _path_valid(robot: RobotModel, q: FloatArray) -> bool:
    """The planner's pose-space cubic through the walk's poses stays in the walk's branch
    (IK found, continuous, no singularity) for each of the optimizer's start ratios."""
    branch = _branch(robot, q[0])
    scen = parse_scenario(scenario_text(_poses(robot, q), branch, "walk"), source="walk")
    problem = problem_for_scenario(scen)
    samples = problem.sample(start_ratios(problem, scen.limits), 12, [ALL_BRANCHES[branch]])
    return bool(np.all(samples.valid))


def _branch(robot: RobotModel, q0: FloatArray) -> int:
    t = forward_kinematics(robot, q0)
    return next(
        b.index
        for b in ALL_BRANCHES
        if np.max(np.abs((ik_branch(robot, t, b) - q0 + np.pi) % (2 * np.pi) - np.pi)) < 1e-6
    )


def random_walk_poses(n: int, seed: int, robot: RobotModel = UR5) -> tuple[FloatArray, int]:
    """``n`` key poses (n, 6) in mm and rotation-vector rad, and the walk's IK branch index."""
    if n < 2:
        raise ValueError(f"a path needs at least 2 key poses, got {n}")
    rng = np.random.default_rng(seed)
    while True:
        q0 = np.array(
            [
                rng.uniform(-np.pi, np.pi),
                rng.uniform(-2.2, -0.9),
                rng.uniform(0.6, 2.2),
                rng.uniform(-2.5, -0.5),
                rng.uniform(0.6, 2.5) * rng.choice([-1, 1]),
                rng.uniform(-np.pi, np.pi),
            ]
        )
        if not _segment_ok(robot, q0, q0):
            continue
        qs = [q0]
        for _ in range(200 * n):
            if len(qs) == n:
                break
            q1 = qs[-1] + rng.uniform(-STEP_RAD, STEP_RAD, size=6)
            if _segment_ok(robot, qs[-1], q1):
                qs.append(q1)
        if len(qs) == n and _path_valid(robot, np.array(qs)):
            break
    q = np.array(qs)
    return _poses(robot, q), _branch(robot, q[0])


def scenario_text(poses_mm_rotvec: FloatArray, branch: int, name: str) -> str:
    """Scenario TOML: a UR5 with the paper's limits through the poses, IK branch fixed."""
    return scenario_toml(poses_mm_rotvec, name, extra=f"ik_branch = {branch}")


def random_scenario(n: int, seed: int) -> tuple[Scenario, str]:
    """The parsed scenario of :func:`random_walk_poses` and its TOML text."""
    poses, branch = random_walk_poses(n, seed)
    text = scenario_text(poses, branch, f"random-{n}-{seed}")
    return parse_scenario(text, source=f"random-{n}-{seed}"), text
