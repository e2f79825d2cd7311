"""The mock's float DH chain equals the planner's ``frame_chain`` (the reference) on every
model, nominal, calibrated-like (theta offsets) and with a TCP, at random joints."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mocks.controller import arm_pose
from mocks.fast_kinematics import flange_and_elbow
from planner.kinematics import frame_chain, tcp_pose_rotvec
from planner.robot import ROBOTS

RNG_SEED = 1216


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_float_chain_equals_frame_chain(name: str) -> None:
    rng = np.random.default_rng(RNG_SEED)
    nominal = ROBOTS[name]
    variants = [
        nominal,
        dataclasses.replace(nominal, theta_offset_rad=tuple(rng.normal(0, 1e-3, 6).tolist())),
        dataclasses.replace(nominal, tcp_in_flange_m_rad=(0.01, -0.02, 0.15, 0.1, -0.2, 0.3)),
    ]
    for robot in variants:
        for q in rng.uniform(-2 * np.pi, 2 * np.pi, size=(50, 6)):
            flange, elbow = flange_and_elbow(robot, q.tolist())
            chain = frame_chain(robot, q)
            np.testing.assert_allclose(flange, chain[6], rtol=0, atol=1e-15)
            np.testing.assert_allclose(elbow, chain[2, :3, 3], rtol=0, atol=1e-15)
            np.testing.assert_allclose(arm_pose(robot, q)[1], tcp_pose_rotvec(robot, q),
                                       rtol=0, atol=1e-12)  # fmt: skip


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_poses_near_a_half_turn_keep_the_planners_sign(name: str) -> None:
    """A rotation by pi has two rotation vectors; the one reported is the planner's: at the
    home pose (the tool points down), near it, and at random poses with joint 5 at +-pi/2 and
    joints 2-4 summing to -pi/2 (at -pi/2 the tool points down: a half turn to the last ulp,
    whose sign is the ulps' choice). Position within 1e-12 m; the rotation vector within
    1e-10 rad: the transforms agree to 1e-15, and the logarithm at a half turn amplifies that
    to ~2e-11 (measured on 27,000 tool-down poses, none with the other sign)."""
    from mocks.controller import HOME_Q_RAD, NEAR_PI_TRACE

    robot = ROBOTS[name]
    rng = np.random.default_rng(RNG_SEED)
    home = np.array(HOME_Q_RAD)
    tool_down = rng.uniform(-np.pi, np.pi, size=(400, 6))
    tool_down[:, 4] = rng.choice([-np.pi / 2, np.pi / 2], size=400)
    tool_down[:, 3] = -np.pi / 2 - tool_down[:, 1] - tool_down[:, 2]
    poses = [home, *(home + rng.normal(0, 1e-9, (20, 6))), *tool_down]
    reference = tcp_pose_rotvec(robot, np.array(poses))
    half_turns = 0
    for q, expected in zip(poses, reference, strict=True):
        transform, pose, _ = arm_pose(robot, q)
        half_turns += np.trace(transform[:3, :3]) <= NEAR_PI_TRACE
        np.testing.assert_allclose(pose[:3], expected[:3], rtol=0, atol=1e-12)
        np.testing.assert_allclose(pose[3:], expected[3:], rtol=0, atol=1e-10)
    assert half_turns > len(poses) // 2  # joint 5 at -pi/2: the tool points down, a half turn


def test_tracking_ik_follows_the_nearest_branch_and_falls_back() -> None:
    """Per-tick speedl poses: Newton from the current joints gives ik_nearest's solution; a
    pose far away (another branch's region) falls back to ik_nearest itself."""
    from mocks.controller import Controller
    from mocks.motion import ToolSpeedMove
    from mocks.recording import MockJournal, NullRecorder
    from planner.controllers import CONTROLLERS

    spec = CONTROLLERS["e-series"]
    c = Controller(spec, MockJournal(NullRecorder()), spec.default_robot)
    c.set_tcp(np.array([0.01, 0.02, 0.1, 0.1, 0.0, 0.2]))
    move = ToolSpeedMove(np.zeros(6), np.array([0.04, -0.02, 0.01, 0.1, 0.0, 0.05]), 0.5,
                         c.tcp_pose_at, c.ik_track)  # fmt: skip
    q = c.target_q
    for _ in range(150):
        q_next = move.step(0.002, q)
        pose = c.tcp_pose_at(q_next)
        np.testing.assert_allclose(q_next, c.ik(pose, q), rtol=0, atol=1e-9)
        q = q_next
    far = c.tcp_pose_at(q + np.array([1.5, -0.8, 1.0, 0.5, 1.2, -2.0]))
    np.testing.assert_allclose(c.ik_track(far, q), c.ik(far, q), rtol=0, atol=1e-12)


def test_twist_between_equals_pinocchios_logarithm() -> None:
    """The per-tick twist in floats equals ``R_prev log3(R_prev^T R_next) / dt`` (pinocchio),
    for turns from 0 to 3 rad (above 0.32 rad it is pinocchio's own), within 1e-12 rad per tick."""
    import pinocchio as pin

    from mocks.controller import twist_between
    from planner.so3 import rotvec_to_matrix

    rng = np.random.default_rng(RNG_SEED)
    dt_s = 0.002
    for scale in (0.0, 1e-9, 1e-6, 1e-3, 0.1, 0.3, 1.0, 3.0):
        for _ in range(50):
            t_prev, t_next = np.eye(4), np.eye(4)
            t_prev[:3, :3] = rotvec_to_matrix(rng.normal(size=3) * 2.0)
            t_prev[:3, 3] = rng.normal(size=3)
            t_next[:3, :3] = t_prev[:3, :3] @ rotvec_to_matrix(rng.normal(size=3) * scale)
            t_next[:3, 3] = t_prev[:3, 3] + rng.normal(size=3) * 1e-3
            r_prev = t_prev[:3, :3]
            w = r_prev @ np.asarray(pin.log3(r_prev.T @ t_next[:3, :3]))
            expected = np.concatenate([t_next[:3, 3] - t_prev[:3, 3], w]) / dt_s
            np.testing.assert_allclose(twist_between(t_prev, t_next, dt_s) * dt_s,
                                       expected * dt_s, rtol=0, atol=1e-12)  # fmt: skip
