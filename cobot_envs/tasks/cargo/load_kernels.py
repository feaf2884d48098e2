"""Compiled geometry of one load (numba ``njit``): grasp errors, the camera detector, box
distances, the facing frame and face goal, the carried-load rows and a load's errors.

Like the shared kernels (:mod:`cobot_envs.tasks.layout`, :mod:`cobot_envs.tasks.routes`), the
single implementation of each rule;
``tests/tasks/test_cargo_kernels.py`` and ``tests/tasks/test_cargo_observations.py``
compare them with numpy references written in the tests. Rows follow the block
layouts of :mod:`cobot_envs.tasks.cargo` (:data:`~cobot_envs.tasks.cargo.load_geometry.DETECTION_BLOCKS`,
:data:`~cobot_envs.tasks.cargo.load_geometry.CARRY_BLOCKS`), their starts passed as packs of
:class:`DetectionAt` / :class:`CarriedAt` built from those layouts.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from cobot_envs.geometry import (
    cross_into,
    dist3,
    mat_vec,
    matrix_to_quaternion_into,
    norm3,
    quat_matrix_into,
    rotvec_into,
)
from cobot_envs.tasks.packs import indices
from cobot_envs.tasks.routes import route_into


class DetectionAt(NamedTuple):
    """Starts of the detector blocks in a detection row (``load_geometry.DETECTION_BLOCKS``)."""

    detected: int
    load_position_body: int
    load_attitude_body: int
    load_velocity_body: int
    load_angular_velocity_body: int
    grasp_point: int
    grasp_normal: int


class DetectorNoise(NamedTuple):
    """Standard deviations of the detector's relative position (m), attitude (rad),
    velocity (m/s) and rate (rad/s)."""

    position: float
    attitude: float
    velocity: float
    rate: float


class CarriedAt(NamedTuple):
    """Starts of the carried-load blocks in a carried row (``load_geometry.CARRY_BLOCKS``)."""

    load_position: int
    load_velocity: int
    load_attitude: int
    load_angular_velocity: int
    load_size: int
    grasp_offset: int
    attached: int
    attached_count: int


#: Entry names of the packs the kernels here read.
DET, NOISE, CA = indices(DetectionAt), indices(DetectorNoise), indices(CarriedAt)


@njit(cache=True)
def grasp_geometry(pos: np.ndarray, rot: np.ndarray, vel: np.ndarray, rate: np.ndarray,
                   gripper_point: np.ndarray, gripper_axis: np.ndarray, load_pos: np.ndarray,
                   load_quat: np.ndarray, load_vel: np.ndarray, load_rate: np.ndarray,
                   points_box: np.ndarray, normals_box: np.ndarray, standoff: float,
                   out: np.ndarray) -> None:
    """Per robot ``i`` into ``out[i]``: the distance from its gripper point to the grasp
    point ``points_box[i]`` (box frame) pushed out by ``standoff`` along the face
    normal ``normals_box[i]``, the gripper-to-grasp distance, the relative speed of
    the two points and the angle between the gripper axis and the inward normal.

    Robot states: position, rotation (world <- body), velocity (world), body rates;
    the load's: box-frame position, quaternion, velocity (world), body rates. The
    gripper point and axis are body-frame vectors of the robot model.
    """
    rot_l = np.empty((3, 3))
    quat_matrix_into(load_quat, rot_l)
    w_l = np.empty(3)
    mat_vec(rot_l, load_rate, w_l)
    arm, grip, w, t, axis, nrm = (np.empty(3), np.empty(3), np.empty(3), np.empty(3),
                                  np.empty(3), np.empty(3))
    for i in range(pos.shape[0]):
        mat_vec(rot[i], gripper_point, arm)  # gripper point and its velocity
        for a in range(3):
            grip[a] = pos[i, a] + arm[a]
        mat_vec(rot[i], rate[i], w)
        cross_into(w, arm, t)
        gv0, gv1, gv2 = vel[i, 0] + t[0], vel[i, 1] + t[1], vel[i, 2] + t[2]
        mat_vec(rot_l, points_box[i], arm)  # grasp point and its velocity
        cross_into(w_l, arm, t)
        mat_vec(rot_l, normals_box[i], nrm)
        mat_vec(rot[i], gripper_axis, axis)
        e2, d2, s2, c = 0.0, 0.0, 0.0, 0.0
        lv = (gv0 - (load_vel[0] + t[0]), gv1 - (load_vel[1] + t[1]), gv2 - (load_vel[2] + t[2]))
        for a in range(3):
            gp = load_pos[a] + arm[a]
            e = grip[a] - (gp + standoff * nrm[a])
            d = grip[a] - gp
            e2 += e * e
            d2 += d * d
            s2 += lv[a] * lv[a]
            c += axis[a] * nrm[a]
        out[i, 0], out[i, 1], out[i, 2] = math.sqrt(e2), math.sqrt(d2), math.sqrt(s2)
        out[i, 3] = math.acos(max(-1.0, min(1.0, -c)))


@njit(cache=True)
def load_detections(pos: np.ndarray, rot: np.ndarray, vel: np.ndarray,
                    gripper_point: np.ndarray, load_pos: np.ndarray, load_quat: np.ndarray,
                    load_vel: np.ndarray, load_rate: np.ndarray, points_box: np.ndarray,
                    normals_box: np.ndarray, seen: np.ndarray, z: np.ndarray,
                    scales: np.ndarray, at: np.ndarray, out: np.ndarray) -> None:
    """The load-detection blocks (at ``at``, a pack of :class:`DetectionAt`) of each robot
    that ``seen[i]`` into ``out[i]``
    (zeroed rows stay for the others): ``[1, p, R[:, 0], R[:, 1], v, w, grasp point
    from gripper, face normal]``, the load relative to the robot in its body frame.

    Detector noise: the ``k``-th seen robot uses the standard normals ``z[k]``
    (position 3, attitude 3, velocity 3, rate 3), times the stds ``scales`` (a pack of
    :class:`DetectorNoise`); no noise when ``z`` has no rows. The attitude noise is the
    rotation ``exp(attitude std * z[3:6])`` applied on the left.
    """
    rot_l = np.empty((3, 3))
    quat_matrix_into(load_quat, rot_l)
    w_l = np.empty(3)
    mat_vec(rot_l, load_rate, w_l)
    rel_p, rel_v, rate, tmp, dq = np.empty(3), np.empty(3), np.empty(3), np.empty(3), np.empty(4)
    rel_r, turn, noisy = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    noise = z.shape[0] > 0
    k = 0
    for i in range(pos.shape[0]):
        if not seen[i]:
            continue
        rt = rot[i]
        for a in range(3):  # R^T (.) column by column
            rel_p[a] = (rt[0, a] * (load_pos[0] - pos[i, 0]) + rt[1, a] * (load_pos[1] - pos[i, 1])
                        + rt[2, a] * (load_pos[2] - pos[i, 2]))
            rel_v[a] = (rt[0, a] * (load_vel[0] - vel[i, 0]) + rt[1, a] * (load_vel[1] - vel[i, 1])
                        + rt[2, a] * (load_vel[2] - vel[i, 2]))
            rate[a] = rt[0, a] * w_l[0] + rt[1, a] * w_l[1] + rt[2, a] * w_l[2]
            for b in range(3):
                rel_r[a, b] = rt[0, a] * rot_l[0, b] + rt[1, a] * rot_l[1, b] + rt[2, a] * rot_l[2, b]
        if noise:
            for a in range(3):
                rel_p[a] = rel_p[a] + (0.0 + scales[NOISE.position] * z[k, a])
            if scales[NOISE.attitude] > 0:
                vx, vy, vz = (0.0 + scales[NOISE.attitude] * z[k, 3], 0.0 + scales[NOISE.attitude] * z[k, 4],
                              0.0 + scales[NOISE.attitude] * z[k, 5])
                angle = math.sqrt(vx * vx + vy * vy + vz * vz)
                half = 0.5 * angle
                f = math.sin(half) / max(angle, 1e-12) if angle > 1e-12 else 0.5
                dq[0], dq[1], dq[2], dq[3] = vx * f, vy * f, vz * f, math.cos(half)
                quat_matrix_into(dq, turn)
                for a in range(3):
                    for b in range(3):
                        noisy[a, b] = (turn[a, 0] * rel_r[0, b] + turn[a, 1] * rel_r[1, b]
                                       + turn[a, 2] * rel_r[2, b])
                rel_r[:, :] = noisy
            for a in range(3):
                rel_v[a] = rel_v[a] + (0.0 + scales[NOISE.velocity] * z[k, 6 + a])
                rate[a] = rate[a] + (0.0 + scales[NOISE.rate] * z[k, 9 + a])
            k += 1
        row = out[i]
        row[at[DET.detected]] = 1.0
        mat_vec(rel_r, points_box[i], tmp)
        for a in range(3):
            row[at[DET.load_position_body] + a] = rel_p[a]
            row[at[DET.load_attitude_body] + a] = rel_r[a, 0]
            row[at[DET.load_attitude_body] + 3 + a] = rel_r[a, 1]
            row[at[DET.load_velocity_body] + a] = rel_v[a]
            row[at[DET.load_angular_velocity_body] + a] = rate[a]
            row[at[DET.grasp_point] + a] = rel_p[a] + tmp[a] - gripper_point[a]
        mat_vec(rel_r, normals_box[i], tmp)
        for a in range(3):
            row[at[DET.grasp_normal] + a] = tmp[a]


@njit(cache=True)
def camera_sees(pos: np.ndarray, rot: np.ndarray, gripper_point: np.ndarray,
                gripper_axis: np.ndarray, target: np.ndarray, camera_range: float,
                cos_fov: float, out: np.ndarray) -> None:
    """Whether each robot's camera (at the gripper point, looking along the gripper
    axis) sees ``target``: within ``camera_range`` and ``cos(angle) >= cos_fov``."""
    cam, axis = np.empty(3), np.empty(3)
    for i in range(pos.shape[0]):
        mat_vec(rot[i], gripper_point, cam)
        mat_vec(rot[i], gripper_axis, axis)
        r0, r1, r2 = (target[0] - (pos[i, 0] + cam[0]), target[1] - (pos[i, 1] + cam[1]),
                      target[2] - (pos[i, 2] + cam[2]))
        dist = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
        cosang = (r0 * axis[0] + r1 * axis[1] + r2 * axis[2]) / max(dist, 1e-9)
        out[i] = dist <= camera_range and cosang >= cos_fov


@njit(cache=True)
def box_surface_distance(points: np.ndarray, center: np.ndarray, quat: np.ndarray,
                         half: np.ndarray, out: np.ndarray) -> None:
    """Distance (n) from world points to the surface of the box at ``center`` with
    attitude ``quat`` (x y z w) and half extents ``half``, into ``out`` (0 inside)."""
    rot = np.empty((3, 3))
    quat_matrix_into(quat, rot)
    for i in range(points.shape[0]):
        d0, d1, d2 = points[i, 0] - center[0], points[i, 1] - center[1], points[i, 2] - center[2]
        s = 0.0
        for a in range(3):
            q = abs(d0 * rot[0, a] + d1 * rot[1, a] + d2 * rot[2, a]) - half[a]
            if q > 0.0:
                s += q * q
        out[i] = math.sqrt(s)


@njit(cache=True)
def _dot3(a: np.ndarray, b: np.ndarray) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(cache=True)
def facing_frame(normal: np.ndarray, hint: np.ndarray, out: np.ndarray) -> None:
    """Rotation (world <- body) with body +Y along ``normal`` into ``out`` (3, 3): body Z
    is ``hint`` made orthogonal to Y (another axis when ``hint`` is within 0.9 of
    ``normal``), X = Y x Z (:func:`cobot_envs.tasks.cargo.load_geometry.facing_rotation`)."""
    ny = math.sqrt(_dot3(normal, normal))
    y = np.empty(3)
    for a in range(3):
        y[a] = normal[a] / ny
    h = np.empty(3)
    for a in range(3):
        h[a] = hint[a]
    d = _dot3(h, y)
    if abs(d) > 0.9:
        h[0], h[1], h[2] = (1.0, 0.0, 0.0) if abs(y[0]) < 0.9 else (0.0, 1.0, 0.0)
        d = _dot3(h, y)
    z = np.empty(3)
    for a in range(3):
        z[a] = h[a] - d * y[a]
    nz = math.sqrt(_dot3(z, z))
    for a in range(3):
        z[a] = z[a] / nz
    out[0, 0] = y[1] * z[2] - y[2] * z[1]
    out[1, 0] = y[2] * z[0] - y[0] * z[2]
    out[2, 0] = y[0] * z[1] - y[1] * z[0]
    for a in range(3):
        out[a, 1] = y[a]
        out[a, 2] = z[a]


@njit(cache=True)
def face_goal(load_pos: np.ndarray, load_quat: np.ndarray, point_box: np.ndarray,
              normal_box: np.ndarray, offset: float, up: np.ndarray,
              goal: np.ndarray) -> None:
    """The body pose facing a load's face from ``offset`` along its outward normal into
    ``goal`` (7: position, quaternion x y z w with ``w >= 0``): the face's centre
    ``point_box`` and normal ``normal_box`` (box frame) moved to the world, the
    position pushed out by ``offset``, the attitude :func:`facing_frame` of the
    normal with hint ``up``."""
    rot = np.empty((3, 3))
    quat_matrix_into(load_quat, rot)
    arm, n = np.empty(3), np.empty(3)
    mat_vec(rot, point_box, arm)
    mat_vec(rot, normal_box, n)
    for a in range(3):
        goal[a] = load_pos[a] + arm[a] + n[a] * offset
    face = np.empty((3, 3))
    facing_frame(n, up, face)
    matrix_to_quaternion_into(face, goal[3:7])


@njit(cache=True)
def carried_rows(robot_pos: np.ndarray, load_pos: np.ndarray, load_quat: np.ndarray,
                 load_vel: np.ndarray, load_rate: np.ndarray, size: np.ndarray,
                 attached: np.ndarray, at: np.ndarray, out: np.ndarray) -> None:
    """The exact (noise-free) :data:`cobot_envs.tasks.cargo.load_geometry.CARRY_BLOCKS` of each robot
    into ``out`` (n, 23): load position, velocity, first two rotation columns, world
    angular velocity, size, own position in the box frame, attached, attached count."""
    rot = np.empty((3, 3))
    quat_matrix_into(load_quat, rot)
    w = np.empty(3)
    mat_vec(rot, load_rate, w)
    count = 0.0
    for i in range(attached.shape[0]):
        count += attached[i]
    for i in range(robot_pos.shape[0]):
        row = out[i]
        for a in range(3):
            row[at[CA.load_position] + a] = load_pos[a]
            row[at[CA.load_velocity] + a] = load_vel[a]
            row[at[CA.load_attitude] + a] = rot[a, 0]
            row[at[CA.load_attitude] + 3 + a] = rot[a, 1]
            row[at[CA.load_angular_velocity] + a] = w[a]
            row[at[CA.load_size] + a] = size[a]
        d0, d1, d2 = (robot_pos[i, 0] - load_pos[0], robot_pos[i, 1] - load_pos[1],
                      robot_pos[i, 2] - load_pos[2])
        for a in range(3):
            row[at[CA.grasp_offset] + a] = rot[0, a] * d0 + rot[1, a] * d1 + rot[2, a] * d2
        row[at[CA.attached]] = attached[i]
        row[at[CA.attached_count]] = count


@njit(cache=True)
def load_errors(pos: np.ndarray, quat: np.ndarray, vel: np.ndarray, rate: np.ndarray,
                target_p: np.ndarray, target_q: np.ndarray, via_hatch: bool,
                route: np.ndarray) -> tuple[float, float, float, float, float]:
    """A load's errors to its target pose: distance, attitude error (rad), speed,
    body-rate norm and the length of the way through its next waypoint
    (:func:`~cobot_envs.tasks.routes.route_into` of the route pack ``route`` when
    ``via_hatch``;
    else straight: the distance)."""
    dist = dist3(target_p, pos)
    conj, e, rv = np.empty(4), np.empty(4), np.empty(3)
    rotvec_into(quat, target_q, conj, e, rv)
    angle = norm3(rv)
    length = dist
    if via_hatch:
        way = np.empty(3)
        route_into(pos, target_p, route, way)
        length = dist3(way, pos) + dist3(target_p, way)
    return dist, angle, norm3(vel), norm3(rate), length
