"""Batched helpers of the environments' hot path: bitwise equal to the one-at-a-time ones."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from cobot_envs.geometry import quat_to_matrices, quat_to_matrix, rotation_from_matrix
from cobot_envs.robots.allocation import allocate, allocate_many
from cobot_envs.robots.cobot import CobotModel

MODEL = CobotModel()
RNG_SEEDS = range(5)


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    """Bitwise equal, signed zeros included."""
    return np.array_equal(a, b) and np.array_equal(np.signbit(a), np.signbit(b))


@pytest.mark.parametrize("seed", RNG_SEEDS)
def test_allocate_many_rows_equal_allocate(seed: int) -> None:
    rng = np.random.default_rng(seed)
    scale = np.array([MODEL.force_ball_radius] * 3 + [MODEL.torque_ball_radius] * 3)
    kinds = set()
    for factor in (0.3, 1.0, 1.7, 4.0):
        w = rng.uniform(-1, 1, (16, 6)) * scale * factor
        w[:4, 3:] = 0.0  # force only
        u = allocate_many(MODEL, w)
        for row, wi in zip(u, w, strict=True):
            ref = allocate(MODEL, wi)
            assert _same(row, ref.u)
            kinds.add((ref.saturated, ref.force_scale == 0.0))
    assert kinds == {(False, False), (True, False), (True, True)}  # every branch ran


@pytest.mark.parametrize("seed", RNG_SEEDS)
def test_quaternion_rows_equal_the_scalar_helpers(seed: int) -> None:
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(12, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[0] = (0.0, -0.0, 0.0, 1.0)  # signed zeros
    mats = quat_to_matrices(q)
    assert mats.flags.c_contiguous and mats.shape == (12, 3, 3)
    for i in range(len(q)):
        assert _same(mats[i], quat_to_matrix(q[i]))


@pytest.mark.parametrize("seed", RNG_SEEDS)
def test_rotation_from_matrix_equals_scipy(seed: int) -> None:
    rng = np.random.default_rng(seed)
    rots = Rotation.random(6, random_state=seed).as_matrix()
    for m in (rots, rots[0], rots + 1e-9 * rng.normal(size=rots.shape),  # needs scipy's fix-up
              rots @ Rotation.from_rotvec(1e-9 * rng.normal(size=(6, 3))).as_matrix()):
        want, got = Rotation.from_matrix(m), rotation_from_matrix(m)
        assert _same(got.as_quat(), want.as_quat()) and _same(got.as_rotvec(), want.as_rotvec())
    with pytest.raises(ValueError, match="Non-positive determinant"):
        rotation_from_matrix(np.diag([1.0, 1.0, -1.0]))
