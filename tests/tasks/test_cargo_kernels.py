"""The compiled grasp geometry equals the numpy formulas it replaced."""

import math

import numpy as np

from cobot_envs.geometry import quat_from_rotvec, quat_to_matrices, quat_to_matrix
from cobot_envs.robots.cobot import CobotModel
from cobot_envs.robots.state import BodyState
from cobot_envs.tasks import frame_geometry
from cobot_envs.tasks.cargo import load_geometry


def _reference(r: frame_geometry.RobotArrays, model: CobotModel, load: BodyState, points: np.ndarray,
               normals: np.ndarray, standoff: float) -> np.ndarray:
    """The pre-kernel numpy implementation of ``load_geometry.grasp_errors``."""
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


def _scene(rng: np.random.Generator, n: int) -> tuple[frame_geometry.RobotArrays, BodyState]:
    """``n`` robots and a load in random states near the origin."""
    quat = rng.normal(size=(n, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    r = frame_geometry.RobotArrays(rng.uniform(-1, 1, (n, 3)), quat, quat_to_matrices(quat),
                          rng.normal(0, 0.3, (n, 3)), rng.normal(0, 0.5, (n, 3)))
    lq = rng.normal(size=4)
    load = BodyState(rng.uniform(-1, 1, 3), lq / np.linalg.norm(lq), rng.normal(0, 0.1, 3),
                     rng.normal(0, 0.3, 3))
    return r, load


def test_grasp_errors_match_the_numpy_formulas() -> None:
    rng = np.random.default_rng(7)
    model = CobotModel()
    for n in (1, 3):
        for _ in range(10):
            r, load = _scene(rng, n)
            points = rng.uniform(-0.3, 0.3, (4, 3))  # more rows than robots, as tasks pass
            normals = rng.normal(size=(4, 3))
            normals /= np.linalg.norm(normals, axis=1, keepdims=True)
            got = np.stack(load_geometry.grasp_errors(r, model, load, points, normals, 0.05), axis=1)
            np.testing.assert_allclose(got, _reference(r, model, load, points, normals, 0.05),
                                       rtol=1e-12, atol=1e-12)
    # aligned gripper on the grasp point, moving with the load: all four errors vanish
    load = BodyState(np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(3), np.zeros(3))
    normal = -np.asarray(model.gripper_axis)  # identity attitude: gripper axis = -normal
    point = -np.asarray(model.gripper_point)  # robot at the origin offset by the gripper
    q = np.array([[0.0, 0.0, 0.0, 1.0]])
    r = frame_geometry.RobotArrays(np.zeros((1, 3)), q, quat_to_matrices(q), np.zeros((1, 3)),
                          np.zeros((1, 3)))
    r.position[0] = point - np.asarray(model.gripper_point)
    got = load_geometry.grasp_errors(r, model, load, point[None], normal[None], 0.0)
    np.testing.assert_allclose(np.concatenate(got), 0.0, atol=1e-7)


def _reference_detections(r: frame_geometry.RobotArrays, model: CobotModel, load: BodyState,
                          points: np.ndarray, normals: np.ndarray, seen: np.ndarray,
                          det: load_geometry.DetectorConfig | None, rng: np.random.Generator
                          ) -> np.ndarray:
    """The pre-kernel numpy implementation of ``load_geometry.load_observation``."""
    out = np.zeros((r.n, 22))
    rot_l = quat_to_matrix(load.quaternion)
    w_l = rot_l @ load.angular_velocity
    g = np.asarray(model.gripper_point)
    for i in np.flatnonzero(seen):
        rt = r.rotation[i].T
        rel_p, rel_r = rt @ (load.position - r.position[i]), rt @ rot_l
        rel_v, rate = rt @ (load.linear_velocity - r.velocity[i]), rt @ w_l
        if det is not None:
            rel_p = rel_p + rng.normal(0.0, det.position_noise, 3)
            if det.attitude_noise > 0:
                dq = quat_from_rotvec(rng.normal(0.0, det.attitude_noise, 3))[0]
                rel_r = quat_to_matrix(dq) @ rel_r
            rel_v = rel_v + rng.normal(0.0, det.velocity_noise, 3)
            rate = rate + rng.normal(0.0, det.velocity_noise, 3)
        gp = rel_p + rel_r @ points[i] - g
        out[i] = np.concatenate([[1.0], rel_p, rel_r[:, 0], rel_r[:, 1], rel_v, rate, gp,
                                 rel_r @ normals[i]])
    return out


def test_detections_and_visibility_match_the_numpy_formulas() -> None:
    rng = np.random.default_rng(11)
    model = CobotModel()
    dets = [None, load_geometry.DetectorConfig(), load_geometry.DetectorConfig(attitude_noise=0.0)]
    n = 3
    for trial in range(12):
        r, load = _scene(rng, n)
        points, normals = rng.uniform(-0.3, 0.3, (n, 3)), rng.normal(size=(n, 3))
        seen = rng.uniform(size=n) < 0.6
        det = dets[trial % 3]
        got = load_geometry.load_observation(r, model, load, points, normals, seen, det,
                                     np.random.default_rng(trial))
        want = _reference_detections(r, model, load, points, normals, seen, det,
                                     np.random.default_rng(trial))
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
        assert np.array_equal(got[:, 0], seen.astype(float))
        # visibility: range and half-angle of the camera at the gripper point
        cfg = load_geometry.DetectorConfig(camera_range=1.5)
        axis = r.rotation @ np.asarray(model.gripper_axis)
        cam = r.position + r.rotation @ np.asarray(model.gripper_point)
        rel = load.position - cam
        dist = np.linalg.norm(rel, axis=1)
        want_seen = (dist <= 1.5) & (np.sum(rel * axis, axis=1) / dist >= np.cos(cfg.camera_fov))
        assert np.array_equal(load_geometry.visible(r, model, load.position, cfg), want_seen)
