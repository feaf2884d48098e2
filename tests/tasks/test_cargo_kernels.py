"""The compiled grasp geometry equals the numpy formulas it replaced."""

import math

import numpy as np

from cobot_envs.robots.cobot import CobotModel
from cobot_envs.robots.rotations import quat_to_matrices, quat_to_matrix
from cobot_envs.robots.state import BodyState
from cobot_envs.tasks import cargo, terms


def _reference(r: terms.RobotArrays, model: CobotModel, load: BodyState, points: np.ndarray,
               normals: np.ndarray, standoff: float) -> np.ndarray:
    """The pre-kernel numpy implementation of ``cargo.grasp_errors``."""
    g = np.asarray(model.gripper_point)
    grip = r.position + r.rotation @ g
    w_world = np.einsum("nij,nj->ni", r.rotation, r.angular_velocity)
    grip_v = r.velocity + np.cross(w_world, grip - r.position)
    rot = quat_to_matrix(load.quaternion)
    arm = (rot @ points[:r.n].T).T
    gp = load.position + arm
    gv = load.linear_velocity + np.cross(rot @ load.angular_velocity, arm)
    n = (rot @ normals[:r.n].T).T
    axis = r.rotation @ np.asarray(model.gripper_axis)
    err = np.linalg.norm(grip - (gp + standoff * n), axis=1)
    dist = np.linalg.norm(grip - gp, axis=1)
    speed = np.linalg.norm(grip_v - gv, axis=1)
    angle = np.array([math.acos(max(-1.0, min(1.0, -c))) for c in np.sum(axis * n, axis=1)])
    return np.stack([err, dist, speed, angle], axis=1)


def test_grasp_errors_match_the_numpy_formulas() -> None:
    rng = np.random.default_rng(7)
    model = CobotModel()
    for n in (1, 3):
        for _ in range(10):
            quat = rng.normal(size=(n, 4))
            quat /= np.linalg.norm(quat, axis=1, keepdims=True)
            r = terms.RobotArrays(rng.uniform(-1, 1, (n, 3)), quat, quat_to_matrices(quat),
                                  rng.normal(0, 0.3, (n, 3)), rng.normal(0, 0.5, (n, 3)))
            lq = rng.normal(size=4)
            load = BodyState(rng.uniform(-1, 1, 3), lq / np.linalg.norm(lq),
                             rng.normal(0, 0.1, 3), rng.normal(0, 0.3, 3))
            points = rng.uniform(-0.3, 0.3, (4, 3))  # more rows than robots, as tasks pass
            normals = rng.normal(size=(4, 3))
            normals /= np.linalg.norm(normals, axis=1, keepdims=True)
            got = np.stack(cargo.grasp_errors(r, model, load, points, normals, 0.05), axis=1)
            np.testing.assert_allclose(got, _reference(r, model, load, points, normals, 0.05),
                                       rtol=1e-12, atol=1e-12)
    # aligned gripper on the grasp point, moving with the load: all four errors vanish
    load = BodyState(np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(3), np.zeros(3))
    normal = -np.asarray(model.gripper_axis)  # identity attitude: gripper axis = -normal
    point = -np.asarray(model.gripper_point)  # robot at the origin offset by the gripper
    q = np.array([[0.0, 0.0, 0.0, 1.0]])
    r = terms.RobotArrays(np.zeros((1, 3)), q, quat_to_matrices(q), np.zeros((1, 3)),
                          np.zeros((1, 3)))
    r.position[0] = point - np.asarray(model.gripper_point)
    got = cargo.grasp_errors(r, model, load, point[None], normal[None], 0.0)
    np.testing.assert_allclose(np.concatenate(got), 0.0, atol=1e-7)
