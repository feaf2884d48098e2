"""The load as the robots see and hold it: grasp faces and errors, the detector, load rows.

Grasp points sit at the centre of a box face; a robot grasps with its
gripper point (``model.gripper_point``, body -Y) on the face, its gripper
axis (body -Y) along the face's inward normal. ``standoff`` distances are
measured between the gripper point and the grasp point along the outward
normal (section 5's ``d``: D1 = 0.4 m, D2 = 0.1 m).

The detector is a camera on the gripper side (optical axis body -Y): the
load is seen when its centre is within ``camera_range`` and within
``camera_fov`` (half angle) of the optical axis; a seen load's relative pose
and twist come with Gaussian noise, an unseen one reads as zeros with
``detected = 0``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from cobot_envs.geometry import matrix_to_quaternion, quat_from_rotvec, quat_to_matrix
from cobot_envs.geometry.linalg import matmul, matvec
from cobot_envs.loads import LoadSpec
from cobot_envs.robots.cobot import CobotModel
from cobot_envs.robots.state import BodyState
from cobot_envs.tasks.cargo.load_kernels import (
    CarriedAt,
    DetectionAt,
    DetectorNoise,
    camera_sees,
    carried_rows,
    facing_frame,
    grasp_geometry,
    load_detections,
)
from cobot_envs.tasks.frame_geometry import RobotArrays
from cobot_envs.tasks.layout import ObsLayout
from cobot_envs.tasks.packs import pack
from cobot_envs.validation import check_range

#: Outward face normals of a box, box frame, in the order robots are assigned to them.
FACES: dict[str, tuple[float, float, float]] = {
    "+x": (1.0, 0.0, 0.0), "-x": (-1.0, 0.0, 0.0), "+y": (0.0, 1.0, 0.0),
    "-y": (0.0, -1.0, 0.0), "+z": (0.0, 0.0, 1.0), "-z": (0.0, 0.0, -1.0)}

#: Blocks added by :func:`load_observation` (name, size, meaning).
DETECTION_BLOCKS: tuple[tuple[str, int, str], ...] = (
    ("detected", 1, "1 when the load is seen (or attached), else 0 and the load blocks are 0"),
    ("load_position_body", 3, "load box centre minus own position, body frame (m)"),
    ("load_attitude_body", 6, "first two columns of R^T R_load (load attitude in the body frame)"),
    ("load_velocity_body", 3, "load velocity minus own velocity, body frame (m/s)"),
    ("load_angular_velocity_body", 3, "load angular velocity, body frame (rad/s)"),
    ("grasp_point", 3, "own grasp point minus own gripper point, body frame (m)"),
    ("grasp_normal", 3, "outward normal of own grasp face, body frame"),
)
#: :data:`DETECTION_BLOCKS` as a layout, and its starts for the compiled detector.
DETECTION_LAYOUT = ObsLayout(DETECTION_BLOCKS)
DETECTION_AT = DETECTION_LAYOUT.offsets(DetectionAt)


@dataclass(frozen=True)
class DetectorConfig:
    """Camera-based load detector.

    Attributes:
        camera_range: Largest detection distance, camera to load centre (m).
        camera_fov: Half angle of the field of view (rad).
        position_noise: Std of the relative position (m).
        attitude_noise: Std of the relative attitude (rad, rotation vector).
        velocity_noise: Std of the relative velocity (m/s) and of the rates (rad/s).
    """

    camera_range: float = 3.0
    camera_fov: float = math.radians(45.0)
    position_noise: float = 0.003
    attitude_noise: float = 0.01
    velocity_noise: float = 0.003

    def __post_init__(self) -> None:
        check_range("DetectorConfig.camera_range", self.camera_range, 0.1, 100.0)
        check_range("DetectorConfig.camera_fov", self.camera_fov, 0.01, math.pi / 2)
        for f in ("position_noise", "attitude_noise", "velocity_noise"):
            check_range(f"DetectorConfig.{f}", getattr(self, f), 0.0, 10.0)


def grasp_point(spec: LoadSpec, face: str) -> tuple[np.ndarray, np.ndarray]:
    """Grasp point (face centre) and outward normal of ``face``, box frame."""
    n = np.asarray(FACES[face])
    return n * np.asarray(spec.size) / 2.0, n


def facing_rotation(normal_world: np.ndarray, up_hint: np.ndarray | None = None) -> np.ndarray:
    """Rotation (world <- body) with body +Y along ``normal_world`` (gripper facing the face),
    body Z towards ``up_hint`` (default world +Z; compiled:
    :func:`cobot_envs.tasks.cargo.observation_kernels.facing_frame`)."""
    out = np.empty((3, 3))
    facing_frame(np.asarray(normal_world, dtype=float),
                 _UP if up_hint is None else np.asarray(up_hint, dtype=float), out)
    return out


_UP = np.array([0.0, 0.0, 1.0])


def grasp_errors(r: RobotArrays, model: CobotModel, load: BodyState, points_box: np.ndarray,
                 normals_box: np.ndarray, standoff: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per robot: distance gripper point -> (grasp point + standoff n), gripper-to-grasp
    distance, relative speed of the two points, angle between gripper axis and -n.

    Robot ``i`` uses ``points_box[i]`` / ``normals_box[i]``; one compiled pass
    (:func:`cobot_envs.tasks.cargo.load_kernels.grasp_geometry`).
    """
    out = np.empty((r.n, 4))
    grasp_geometry(r.position, r.rotation, r.velocity, r.angular_velocity,
                   np.asarray(model.gripper_point, dtype=float),
                   np.asarray(model.gripper_axis, dtype=float),
                   np.asarray(load.position, dtype=float), np.asarray(load.quaternion, dtype=float),
                   np.asarray(load.linear_velocity, dtype=float),
                   np.asarray(load.angular_velocity, dtype=float),
                   np.asarray(points_box, dtype=float), np.asarray(normals_box, dtype=float),
                   float(standoff), out)
    return out[:, 0], out[:, 1], out[:, 2], out[:, 3]


def visible(r: RobotArrays, model: CobotModel, load_position: np.ndarray,
            det: DetectorConfig) -> np.ndarray:
    """Which robots' cameras see the load centre (range and field of view; compiled:
    :func:`cobot_envs.tasks.cargo.load_kernels.camera_sees`)."""
    out = np.empty(r.n, dtype=np.bool_)
    camera_sees(r.position, r.rotation, np.asarray(model.gripper_point, dtype=float),
                np.asarray(model.gripper_axis, dtype=float),
                np.asarray(load_position, dtype=float), float(det.camera_range),
                math.cos(det.camera_fov), out)
    return out


def load_observation(r: RobotArrays, model: CobotModel, load: BodyState, points_box: np.ndarray,
                     normals_box: np.ndarray, seen: np.ndarray, det: DetectorConfig | None,
                     rng: np.random.Generator) -> np.ndarray:
    """The :data:`DETECTION_BLOCKS` of every robot, shape (n, DETECTION_LAYOUT.size); noise from
    ``det`` (None: exact).

    The detector's noise is drawn robot after robot (position, attitude when its std
    is positive, velocity, rate); the rows are computed in one compiled pass
    (:func:`cobot_envs.tasks.cargo.load_kernels.load_detections`).
    """
    out = np.zeros((r.n, DETECTION_LAYOUT.size))
    seen = np.asarray(seen, dtype=np.bool_)
    count = int(np.count_nonzero(seen))
    if det is None or count == 0:
        z, scales = _NO_NOISE, _NO_SCALES
    else:
        if det.attitude_noise > 0:
            z = rng.standard_normal((count, 12))
        else:  # no attitude draws: zero columns in their place
            z = np.zeros((count, 12))
            drawn = rng.standard_normal((count, 9))
            z[:, 0:3], z[:, 6:12] = drawn[:, 0:3], drawn[:, 3:9]
        scales = pack(DetectorNoise(position=det.position_noise, attitude=det.attitude_noise,
                                    velocity=det.velocity_noise, rate=det.velocity_noise))
    load_detections(r.position, r.rotation, r.velocity,
                    np.asarray(model.gripper_point, dtype=float),
                    np.asarray(load.position, dtype=float), np.asarray(load.quaternion, dtype=float),
                    np.asarray(load.linear_velocity, dtype=float),
                    np.asarray(load.angular_velocity, dtype=float),
                    np.asarray(points_box, dtype=float), np.asarray(normals_box, dtype=float),
                    seen, z, scales, DETECTION_AT, out)
    return out


_NO_NOISE, _NO_SCALES = np.zeros((0, 12)), np.zeros(len(DetectorNoise._fields))


# ================================================================ carried loads
#: Blocks added by :func:`carried_observation` (name, size, meaning).
CARRY_BLOCKS: tuple[tuple[str, int, str], ...] = (
    ("load_position", 3, "load box centre, world frame (m)"),
    ("load_velocity", 3, "load velocity, world frame (m/s)"),
    ("load_attitude", 6, "first two columns of the load's rotation matrix (world <- box)"),
    ("load_angular_velocity", 3, "load angular velocity, world frame (rad/s)"),
    ("load_size", 3, "box edge lengths (m): the visible geometry (mass properties unknown)"),
    ("grasp_offset", 3, "own position in the load's box frame (m)"),
    ("attached", 1, "1 while this robot holds the load"),
    ("attached_count", 1, "number of robots holding the load"),
)
#: :data:`CARRY_BLOCKS` as a layout, and its starts for the compiled carried rows.
CARRY_LAYOUT = ObsLayout(CARRY_BLOCKS)
CARRIED_AT = CARRY_LAYOUT.offsets(CarriedAt)

#: Faces of the carrying formation, in robot order: fore and aft first, so a
#: pair stays narrower than the hatch; then top and bottom.
FORMATION_FACES: tuple[str, ...] = ("+x", "-x", "+z", "-z")


def attach_formation(world: Any, model: CobotModel, load_id: int, spec: LoadSpec,
                     position: np.ndarray, quaternion: np.ndarray, faces: Sequence[str],
                     gap: float = 0.005) -> tuple[list[int], list[int], np.ndarray]:
    """Spawn one robot per face, gripper on the face centre, and attach it.

    Robots on the x faces have their body Z (thin axis) along the box's Y, so
    the formation is as narrow as the box in Y.

    Returns:
        Robot ids, attachment ids and the grasp points (box frame, (n, 3)).
    """
    rot_l = quat_to_matrix(quaternion)
    robots, attachments, points = [], [], []
    for face in faces:
        p_box, n_box = grasp_point(spec, face)
        n = matvec(rot_l, n_box)
        hint = matvec(rot_l, np.array([0.0, 1.0, 0.0]) if face[1] == "x" else np.array([1.0, 0, 0]))
        rot = facing_rotation(n, hint)
        centre = position + matvec(rot_l, p_box) + n * (model.radius + gap)
        rid = world.add_robot(model, centre, matrix_to_quaternion(rot))
        robots.append(rid)
        attachments.append(world.attach(rid, load_id, robot_point=model.gripper_point,
                                        load_point=p_box))
        points.append(p_box)
    return robots, attachments, np.array(points)


def carried_observation(r: RobotArrays, load: BodyState, spec: LoadSpec, attached: np.ndarray,
                        noise: tuple[float, float, float, float], rng: np.random.Generator
                        ) -> np.ndarray:
    """The :data:`CARRY_BLOCKS` of every robot, shape (n, CARRY_LAYOUT.size).

    The load's state is tracked by every robot (markers on the box) with the
    same noise as its own state estimate (``noise`` = position, attitude,
    velocity and rate std).
    """
    if not any(noise):  # every robot sees the same load state: one compiled pass
        out = np.empty((r.n, CARRY_LAYOUT.size))
        carried_rows(r.position, np.asarray(load.position, dtype=float),
                     np.asarray(load.quaternion, dtype=float),
                     np.asarray(load.linear_velocity, dtype=float),
                     np.asarray(load.angular_velocity, dtype=float),
                     np.asarray(spec.size, dtype=float), np.asarray(attached, dtype=float),
                     CARRIED_AT, out)
        return out
    rot_l = quat_to_matrix(load.quaternion)
    out = np.zeros((r.n, CARRY_LAYOUT.size))
    for i in range(r.n):  # noise drawn robot after robot
        pos, rot, vel = load.position, rot_l, load.linear_velocity
        rate = matvec(rot_l, np.asarray(load.angular_velocity, dtype=float))
        if any(noise):
            pos = pos + rng.normal(0.0, noise[0], 3)
            if noise[1] > 0:
                rot = matmul(rot, quat_to_matrix(quat_from_rotvec(rng.normal(0.0, noise[1], 3))[0]))
            vel = vel + rng.normal(0.0, noise[2], 3)
            rate = rate + rng.normal(0.0, noise[3], 3)
        offset = matvec(rot.T, r.position[i] - pos)
        out[i] = np.concatenate([pos, vel, rot[:, 0], rot[:, 1], rate, spec.size, offset,
                                 [float(attached[i]), float(attached.sum())]])
    return out
