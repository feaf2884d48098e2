"""Robot camera: intrinsics against pybullet's projection, depth, segmentation, rate."""

from __future__ import annotations

import math

import numpy as np
import pybullet as pb
import pytest

from cobot_envs.loads import LoadSpec
from cobot_envs.robots.cobot import CobotModel
from cobot_envs.world.camera import CameraMount, Intrinsics, RobotCamera, capture, look_at
from cobot_envs.world.sim import WorldConfig, ZeroGWorld


def _red_centroid(rgb: np.ndarray) -> tuple[float, float]:
    mask = (rgb[:, :, 0] > 150) & (rgb[:, :, 1] < 80) & (rgb[:, :, 2] < 80)
    rows, cols = np.nonzero(mask)
    assert rows.size > 20, "the probe sphere is not in the image"
    return float(cols.mean()), float(rows.mean())


@pytest.mark.parametrize("size", [(640, 480), (320, 240), (300, 200)])
def test_intrinsics_project_a_known_point_onto_its_pixel(size: tuple[int, int]) -> None:
    """A small sphere at known points: K's projection lands on its rendered centroid."""
    width, height = size
    intr = Intrinsics(width, height, 60.0)
    world = ZeroGWorld(WorldConfig(with_station=False))
    eye, r_wc = look_at((0.0, 0.0, 0.0), (1.0, 0.0, 0.0))
    radius = 0.015 * 640 / width  # about 10 px across whatever the resolution
    vis = pb.createVisualShape(pb.GEOM_SPHERE, radius=radius, rgbaColor=[1, 0, 0, 1],
                               physicsClientId=world.client)
    probe = pb.createMultiBody(0.0, -1, vis, physicsClientId=world.client)
    for point in ((1.0, 0.0, 0.0), (1.2, 0.25, 0.12), (1.5, -0.3, -0.2)):
        pb.resetBasePositionAndOrientation(probe, point, (0, 0, 0, 1), physicsClientId=world.client)
        frame = capture(world, eye, r_wc, intr)
        uv = intr.project(frame.to_camera(np.array(point)))[0]
        # the sphere's silhouette centroid is the projected centre up to its small
        # perspective elongation off-axis (< 0.1 px here) and its pixelation
        assert np.allclose(_red_centroid(frame.rgb), uv, atol=0.25), (point, uv)
        # depth at the centre pixel: the sphere's front surface along the optical axis
        col, row = (int(round(v)) for v in uv)
        z = frame.to_camera(np.array(point))[0, 2]
        assert frame.depth[row, col] == pytest.approx(z - radius, abs=3e-3 * z)
    world.close()


def test_intrinsics_matrix_values_and_validation() -> None:
    intr = Intrinsics(640, 480, 60.0)
    f = 240.0 / math.tan(math.radians(30.0))
    assert np.allclose(intr.matrix, [[f, 0, 320.0], [0, f, 239.0], [0, 0, 1]])
    with pytest.raises(ValueError, match="Intrinsics.fov"):
        Intrinsics(fov=0.0)
    with pytest.raises(ValueError, match="Intrinsics.width"):
        Intrinsics(width=2)
    with pytest.raises(ValueError, match="z > 0"):
        intr.project(np.array([[0.0, 0.0, -1.0]]))


def test_robot_camera_segmentation_names_world_ids_and_honours_its_rate() -> None:
    world = ZeroGWorld(WorldConfig())
    model = CobotModel()
    robot = world.add_robot(model, (1.0, 0.0, 0.0))
    load = world.add_load(LoadSpec.ctb("ctb_1.0"), (1.0, -0.7, 0.0))
    # the default mount looks along body -Y from the robot's rim
    cam = RobotCamera(world, robot, Intrinsics(160, 120, 60.0),
                      CameraMount.gripper(model.gripper_point, model.gripper_axis), rate_hz=10.0)
    pos, r_wc = cam.pose()
    assert np.allclose(pos, [1.0, -model.radius, 0.0])
    assert np.allclose(r_wc[:, 2], [0.0, -1.0, 0.0])
    frame = cam.capture()
    ids = set(np.unique(frame.segmentation).tolist())
    assert load in ids and robot not in ids  # the load fills the centre; own body behind the lens
    assert frame.segmentation[60, 80] == load
    # depth at the centre: the load's near face (0.7 m - half its 0.425 m depth - camera offset)
    assert frame.depth[60, 80] == pytest.approx(0.7 - 0.2125 - model.radius, abs=0.01)
    assert cam.capture_if_due() is None  # same time: not due
    world.step(24)  # 0.1 s at 240 Hz
    assert cam.capture_if_due() is not None
    with pytest.raises(ValueError, match="RobotCamera.robot"):
        RobotCamera(world, load)
    world.close()


def test_robot_camera_sees_what_the_envs_camera_observation_sees() -> None:
    """The envs' camera (render.body_camera at the gripper point, body z up) and a
    RobotCamera with the gripper mount and the same fov give the same image, so the
    intrinsics documented here are those of the env observations too."""
    from cobot_envs.world.render import body_camera

    world = ZeroGWorld(WorldConfig())
    model = CobotModel()
    tilt = (0.1, -0.05, 0.2, 0.97)
    robot = world.add_robot(model, (2.0, 0.1, 0.0), tilt)
    load = world.add_load(LoadSpec.ctb("ctb_0.5"), (2.3, -0.8, 0.1))
    intr = Intrinsics(64, 48, 90.0, 0.05, 5.0)  # the envs' defaults
    cam = RobotCamera(world, robot, intr, CameraMount.gripper(model.gripper_point, model.gripper_axis))
    state = world.robot_state(robot)
    rgb, depth = body_camera(world.client, state.position + state.rotation @ model.gripper_point,
                             state.rotation, model.gripper_axis, (0.0, 0.0, 1.0), 64, 48, 90.0)
    frame = cam.capture()
    assert np.mean(frame.segmentation == load) > 0.05  # the load is in view
    assert np.mean(np.all(frame.rgb == rgb, axis=2)) > 0.995
    assert np.allclose(frame.depth, depth, atol=1e-3)
    world.close()
