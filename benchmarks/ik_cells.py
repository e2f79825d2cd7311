"""IK on real cells: the closed form on the nominal table against the refined IK of a
calibrated table, and plan times per robot model (issue 9).

    python benchmarks/ik_cells.py [--poses 1000] [--repeat 5] [--plans]

IK: ``--poses`` random reachable UR5e TCP poses (FK of random joints, a 150 mm tool), all 8
branches in one vectorized call, nominal and with a factory-like calibration (deltas of a few
mm / mrad, seeded); the best of ``--repeat`` runs, and the largest pose error of every
solution that exists, measured with pinocchio (independent FK). ``--plans``: one cell per
model (four key poses from fixed joint configurations, a 150 mm tool, 2 kg), planned with the
default exact optimizer, nominal and calibrated. Timings depend on the machine's load: state
``uptime`` with them.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from planner.calibration import ArmCalibration
from planner.ik import ALL_BRANCHES, ik_flags
from planner.kinematics import forward_kinematics, tcp_pose_rotvec
from planner.robot import ROBOTS, RobotModel

TOOL = (0.0, 0.0, 0.15, 0.0, 0.0, 0.0)


def calibration(model: str, seed: int = 5) -> ArmCalibration:
    """A factory-like calibration of ``model``: deltas of up to 3 mm / 2 mrad (seeded)."""
    rng = np.random.default_rng(seed)
    return ArmCalibration(model, *(tuple(rng.uniform(-s, s, 6)) for s in (3e-3, 3e-3, 2e-3,
                                                                            2e-3)))  # fmt: skip


def time_ik(robot: RobotModel, poses: np.ndarray, repeat: int) -> tuple[float, np.ndarray]:
    """(best wall time s, joints (n, 8, 6)) of all 8 branches of ``poses`` (n, 4, 4)."""
    flags = np.array([[b.shoulder, b.wrist, b.elbow] for b in ALL_BRANCHES], dtype=float)
    targets = np.repeat(poses[:, None], 8, axis=1)
    best, q = np.inf, np.empty(0)
    for _ in range(repeat):
        t0 = time.perf_counter()
        q = ik_flags(robot, targets, flags[:, 0], flags[:, 1], flags[:, 2])
        best = min(best, time.perf_counter() - t0)
    return best, q


def pose_error(robot: RobotModel, q: np.ndarray, poses: np.ndarray) -> float:
    """Largest position (m) or rotation-matrix entry error of the existing solutions, through
    pinocchio's FK of ``robot`` (independent of the planner's FK)."""
    from planner.pin_model import PinocchioArm

    arm = PinocchioArm(robot)
    worst = 0.0
    for i, j in zip(*np.nonzero(np.all(np.isfinite(q), axis=-1)), strict=True):
        reached = arm.forward_kinematics(q[i, j])
        worst = max(worst, float(np.max(np.abs(reached[:3, :] - poses[i, :3, :]))))
    return worst


def bench_ik(n: int, repeat: int) -> None:
    rng = np.random.default_rng(1)
    nominal = ROBOTS["ur5e"].with_tcp(TOOL)
    calibrated = calibration("ur5e").apply(ROBOTS["ur5e"]).with_tcp(TOOL)
    q = rng.uniform(-np.pi, np.pi, (n, 6))
    print(f"IK, {n} UR5e poses x 8 branches, 150 mm tool (best of {repeat})")
    print("| table | time | per solution | solutions | largest pose error (pinocchio) |")
    print("|---|---|---|---|---|")
    for name, robot in (("nominal (closed form)", nominal), ("calibrated (refined)", calibrated)):
        poses = forward_kinematics(robot, q)
        wall, sols = time_ik(robot, poses, repeat)
        found = int(np.sum(np.all(np.isfinite(sols), axis=-1)))
        err = pose_error(robot, sols[: min(n, 200)], poses[: min(n, 200)])
        print(f"| {name} | {wall * 1e3:.1f} ms | {wall / (8 * n) * 1e6:.2f} us | {found} | "
              f"{err:.1e} |")  # fmt: skip


CELL_JOINTS_DEG = [[-30, -110, 110, -90, 90, 0], [0, -100, 100, -100, 90, 20],
                   [30, -90, 110, -110, 90, 40], [60, -100, 120, -100, 90, 60]]  # fmt: skip


def cell_scenario(model: str, calibrated: bool):  # type: ignore[no-untyped-def]
    from planner.scenario import parse_scenario, with_calibration

    arm = ROBOTS[model]
    cal = calibration(model) if calibrated else None
    table = arm if cal is None else cal.apply(arm)
    poses = tcp_pose_rotvec(table.with_tcp(TOOL), np.radians(CELL_JOINTS_DEG))
    rows = "".join("[[path.key_pose]]\npose = " + str([*(p[:3] * 1e3).tolist(),
                   *p[3:].tolist()]) + "\n" for p in poses)  # fmt: skip
    reach = 1e3 * 1.5 * (abs(arm.a[1]) + abs(arm.a[2]))
    text = (f'name = "{model}-cell"\n[robot]\nmodel = "{model}"\ntcp = [0, 0, 150, 0, 0, 0]\n'
            f'payload_kg = 2.0\n[path]\nrotation = "rotvec"\n{rows}'
            "[limits.joint]\nvelocity_deg_s = [100, 100, 100, 100, 100, 100]\n"
            "acceleration_deg_s2 = [40, 50, 75, 75, 90, 80]\n[limits.cartesian]\n"
            f"position_mm = [{reach:.0f}, {reach:.0f}, {reach:.0f}]\n"
            "velocity = [500, 500, 300, 0.5, 0.5, 0.5]\n"
            "acceleration = [800, 800, 500, 0.8, 0.8, 0.8]\n")  # fmt: skip
    scenario = parse_scenario(text, source=f"{model}-cell")
    return scenario if cal is None else with_calibration(scenario, cal, "benchmark")


def bench_plans() -> None:
    from planner.plan import plan

    print("\nplan, one 4-pose cell per model (150 mm tool, 2 kg), default exact optimizer")
    print("| model | nominal | calibrated | duration (calibrated) |")
    print("|---|---|---|---|")
    for model in ROBOTS:
        times = []
        for calibrated in (False, True):
            t0 = time.perf_counter()
            result = plan(cell_scenario(model, calibrated))
            times.append(time.perf_counter() - t0)
        print(f"| {model} | {times[0]:.2f} s | {times[1]:.2f} s | {result.total_time_s:.3f} s |")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--poses", type=int, default=1000)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--plans", action="store_true", help="also time one plan per model")
    args = parser.parse_args(argv)
    bench_ik(args.poses, args.repeat)
    if args.plans:
        bench_plans()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
