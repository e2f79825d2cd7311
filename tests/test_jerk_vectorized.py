"""The vectorized chain recursion of :func:`planner.jerk.flange_jerk_bias` against the
joint-by-joint formulation it replaced, on random joints, rates and accelerations."""

from __future__ import annotations

import numpy as np
import pytest

from planner.jerk import flange_jerk_bias
from planner.kinematics import frame_chain
from planner.robot import get_robot


def _bias_per_joint(frames: np.ndarray, q_d: np.ndarray, q_dd: np.ndarray) -> np.ndarray:
    """The former formulation: the recursion written out one joint at a time."""
    z = frames[..., :6, :3, 2]
    p = frames[..., :7, :3, 3]
    shape = q_d.shape[:-1] + (3,)
    w, al, ze, j = np.zeros(shape), np.zeros(shape), np.zeros(shape), np.zeros(shape)
    for i in range(6):
        zi = z[..., i, :]
        qd, qdd = q_d[..., i : i + 1], q_dd[..., i : i + 1]
        zd = np.cross(w, zi)
        zdd = np.cross(al, zi) + np.cross(w, zd)
        w = w + zi * qd
        al = al + zd * qd + zi * qdd
        ze = ze + zdd * qd + 2.0 * zd * qdd
        r = p[..., i + 1, :] - p[..., i, :]
        wr = np.cross(w, r)
        j = j + np.cross(ze, r) + 2.0 * np.cross(al, wr) + np.cross(w, np.cross(al, r))
        j = j + np.cross(w, np.cross(w, wr))
    return np.concatenate([j, ze], axis=-1)


@pytest.mark.parametrize("model", ["ur5", "ur10e"])
@pytest.mark.parametrize("shape", [(200,), (3, 40)])
def test_vectorized_bias_matches_the_per_joint_recursion(model: str, shape: tuple) -> None:
    rng = np.random.default_rng(11)
    q = rng.uniform(-np.pi, np.pi, size=shape + (6,))
    q_d = rng.normal(size=shape + (6,)) * 2.0
    q_dd = rng.normal(size=shape + (6,)) * 5.0
    frames = frame_chain(get_robot(model), q)
    got = flange_jerk_bias(frames, q_d, q_dd)
    want = _bias_per_joint(frames, q_d, q_dd)
    assert got.shape == shape + (6,)
    scale = np.max(np.abs(want))
    assert scale > 1.0  # the random rates give a bias of order one or more
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * scale)
