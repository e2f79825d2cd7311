"""50 random reachable cells plan feasibly (issue 9): model, tool, payload, calibration and
safety limits drawn at random (seeded), key poses made by forward kinematics of a joint walk
on that very arm. Every plan is real (a small GA, see :data:`CHEAP`; one IK branch: the walk's) and
is checked independently: every key pose reached by the TCP within 1e-6 m and 1e-6 rad by
pinocchio's FK of the calibrated table composed with the TCP, every sample within the limits
(:func:`tests.helpers.assert_every_sample_within_limits`) and re-checked, safety limits
included, by :func:`planner.check.check_trajectory` on the arm as planned.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from planner.calibration import ArmCalibration, format_calibration_toml
from planner.check import JointLimits, check_trajectory
from planner.ik import ALL_BRANCHES, ik_branch
from planner.kinematics import forward_kinematics, jacobian, tcp_pose_rotvec
from planner.optimize import GeneticSettings
from planner.options import PlanOptions
from planner.plan import plan
from planner.robot import ROBOTS, RobotModel
from planner.scenario import load_scenario
from planner.so3 import rotvec_continuous
from tests.helpers import assert_every_sample_within_limits
from tests.test_cells import key_pose_errors

N_CELLS = 50
SEED = 2026
#: A cheap but real optimization: the paper's GA with 8 individuals for 4 generations (the
#: default exact optimizer takes 1-13 s per calibrated cell); the result is certified and
#: stretched to feasibility like any plan.
CHEAP = PlanOptions(optimizer="ga", seed=7, ga=GeneticSettings(population=8, generations=4))


def _walk(robot: RobotModel, rng: np.random.Generator) -> tuple[np.ndarray, int]:
    """3-5 key poses (mm, rotvec rad) of a random joint walk on ``robot`` (TCP, calibration)
    clear of singularities and of the base column, and the walk's IK branch index."""
    reach = abs(robot.a[1]) + abs(robot.a[2])
    while True:
        n = int(rng.integers(3, 6))
        q0 = np.array([rng.uniform(-np.pi, np.pi), rng.uniform(-2.2, -0.9), rng.uniform(0.6, 2.2),
                       rng.uniform(-2.5, -0.5), rng.uniform(0.6, 2.5) * rng.choice([-1, 1]),
                       rng.uniform(-np.pi, np.pi)])  # fmt: skip
        qs = np.vstack([q0, q0 + np.cumsum(rng.uniform(-0.4, 0.4, (n - 1, 6)), axis=0)])
        dense = np.concatenate([np.linspace(qs[i], qs[i + 1], 40) for i in range(n - 1)])
        sigma = np.linalg.svd(jacobian(robot, dense), compute_uv=False)[:, -1]
        if np.min(sigma) < 0.05 * reach or np.min(np.abs(np.sin(dense[:, [2, 4]]))) < 0.3:
            continue
        xyz = tcp_pose_rotvec(robot, dense)[:, :3]
        if np.min(np.hypot(xyz[:, 0], xyz[:, 1])) < 0.25 * reach:
            continue
        t0 = forward_kinematics(robot, qs[0])
        branch = [b.index for b in ALL_BRANCHES
                  if np.max(np.abs((ik_branch(robot, t0, b) - qs[0] + np.pi) % (2 * np.pi)
                                   - np.pi)) < 1e-6]  # fmt: skip
        if not branch:
            continue
        poses = tcp_pose_rotvec(robot, qs)
        for i in range(1, n):
            poses[i, 3:] = rotvec_continuous(poses[i, 3:], poses[i - 1, 3:])
        poses[:, :3] *= 1e3
        return poses, branch[0]


def random_cell(seed: int, folder: Path) -> Path:
    """A scenario file of a random cell (and its calibration file)."""
    rng = np.random.default_rng(seed)
    model = str(rng.choice(sorted(ROBOTS)))
    nominal = ROBOTS[model]
    tcp_mm = np.concatenate([rng.uniform(-40, 40, 2), rng.uniform(0, 250, 1)])
    tcp = np.concatenate([tcp_mm, rng.uniform(-0.3, 0.3, 3)])
    lines = [f'name = "cell-{seed}"', "[robot]", f'model = "{model}"',
             f"tcp = {[round(float(v), 6) for v in tcp]}",
             f"payload_kg = {round(float(rng.uniform(0, nominal.rated_payload_kg)), 3)}",
             f"payload_cog_mm = {[round(float(v), 3) for v in rng.uniform(-20, 60, 3)]}",
             ]  # fmt: skip
    robot = nominal
    if rng.random() < 0.7:  # a factory-like calibration: a few mm and mrad
        cal = ArmCalibration(model, *(tuple(rng.uniform(-s, s, 6)) for s in (3e-3, 3e-3, 2e-3,
                                                                               2e-3)))  # fmt: skip
        (folder / f"cal-{seed}.toml").write_text(format_calibration_toml(cal))
        lines.append(f'calibration = "cal-{seed}.toml"')
        robot = cal.apply(nominal)
    robot = robot.with_tcp(tuple(np.concatenate([tcp[:3] * 1e-3, tcp[3:]])))
    poses, branch = _walk(robot, rng)
    lines.append(f"ik_branch = {branch}")
    lines += ["[path]", 'rotation = "rotvec"']
    for p in poses:
        lines += ["[[path.key_pose]]", f"pose = {[float(v) for v in p]}"]
    lines += ["[limits.joint]", "velocity_deg_s = [100, 100, 100, 100, 100, 100]",
              "acceleration_deg_s2 = [40, 50, 75, 75, 90, 80]", "[limits.cartesian]",
              "position_mm = [2500, 2500, 2500]", "velocity = [800, 800, 800, 1.0, 1.0, 1.0]",
              "acceleration = [2000, 2000, 2000, 3.0, 3.0, 3.0]"]  # fmt: skip
    if rng.random() < 0.5:  # the safety page's limits too
        lines += ["[limits.safety]", f"tcp_speed_mm_s = {round(float(rng.uniform(150, 800)), 1)}",
                  f"elbow_speed_mm_s = {round(float(rng.uniform(100, 600)), 1)}",
                  f"stopping_time_s = {round(float(rng.uniform(0.3, 1.0)), 3)}"]  # fmt: skip
    path = folder / f"cell-{seed}.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


SEEDS = [int(v) for v in np.random.default_rng(SEED).integers(0, 2**31, N_CELLS)]
CHUNKS = 5


@pytest.mark.parametrize("chunk", range(CHUNKS))
def test_random_cells_plan_feasibly_and_reach_every_key_pose(chunk: int, tmp_path: Path) -> None:
    """Cells ``chunk::CHUNKS`` of the 50 (five tests of ten, each well inside the timeout)."""
    t0 = time.perf_counter()
    for seed in SEEDS[chunk::CHUNKS]:
        scenario = load_scenario(str(random_cell(seed, tmp_path)))
        result = plan(scenario, CHEAP)
        assert result.feasible, (scenario.source, result.binding)
        pos, rot = key_pose_errors(result)
        assert pos.max() < 1e-6 and rot.max() < 1e-6, (scenario.source, pos.max(), rot.max())
        assert_every_sample_within_limits(result.trajectory, scenario)
        check_trajectory(result.trajectory, JointLimits.for_robot(scenario.robot, scenario.limits))
    print(f"{len(SEEDS[chunk::CHUNKS])} random cells in {time.perf_counter() - t0:.1f} s")


def test_the_random_cells_cover_every_case(tmp_path: Path) -> None:
    scenarios = [load_scenario(str(random_cell(seed, tmp_path))) for seed in SEEDS]
    assert len({s.robot.name for s in scenarios}) == len(ROBOTS)  # every model
    assert sum(s.calibration is not None for s in scenarios) >= 20
    assert sum(s.limits.safety is not None for s in scenarios) >= 10
    assert all(s.robot.has_tcp and s.payload_kg > 0 for s in scenarios)
