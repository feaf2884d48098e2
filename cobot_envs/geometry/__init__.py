"""Rotation, quaternion and vector geometry, each formula once (numpy and compiled forms).

Robots, the world, the tasks and the controllers all read their rotation maths
from here. Quaternions are scalar last (x, y, z, w), the convention of pybullet
and scipy; rotation matrices map body to world.

Modules:
    quaternion: element-wise definitions and their float, numpy and compiled forms.
    vectors: 3-vectors and 3x3 matrices, pairwise and wall distances.
    frames: body frames from pybullet's centre-of-mass states.
    linalg: fixed-order products, norms, solves and 3x3 eigenvectors (no BLAS / LAPACK),
        imported from ``cobot_envs.geometry.linalg``.
"""

from cobot_envs.geometry.frames import body_frames, body_frames_into
from cobot_envs.geometry.quaternion import (
    EPS,
    Quat,
    Vec3,
    attitude_error,
    compose,
    error_quaternion,
    hamilton_into,
    hamilton_terms,
    invert,
    log_into,
    matrices_to_quaternions_into,
    matrix_rotvecs,
    matrix_to_quaternion,
    matrix_to_quaternion_floats,
    matrix_to_quaternion_into,
    quat_conjugate,
    quat_from_rotvec,
    quat_matrix_into,
    quat_matrix_terms,
    quat_multiply,
    quat_multiply_rows,
    quat_product,
    quat_rate,
    quat_rate_terms,
    quat_to_matrices,
    quat_to_matrix,
    rotate,
    rotate_inverse,
    rotation_from_matrix,
    rotvec_into,
    rotvecs_between,
)
from cobot_envs.geometry.vectors import (
    cross,
    cross_into,
    dist3,
    frame_from_columns_into,
    frames_from_columns,
    mat_vec,
    norm3,
    pair_geometry,
    pair_geometry_into,
    skew,
    wall_nearest,
    wall_nearest_into,
)

__all__ = [
    "EPS", "Quat", "Vec3", "attitude_error", "body_frames", "body_frames_into", "compose", "cross",
    "cross_into", "dist3", "error_quaternion", "frame_from_columns_into", "frames_from_columns",
    "hamilton_into", "hamilton_terms", "invert", "log_into", "mat_vec", "matrices_to_quaternions_into",
    "matrix_rotvecs", "matrix_to_quaternion", "matrix_to_quaternion_floats", "matrix_to_quaternion_into",
    "norm3", "pair_geometry", "pair_geometry_into", "quat_conjugate", "quat_from_rotvec", "quat_matrix_into",
    "quat_matrix_terms", "quat_multiply", "quat_multiply_rows", "quat_product", "quat_rate",
    "quat_rate_terms", "quat_to_matrices", "quat_to_matrix", "rotate", "rotate_inverse",
    "rotation_from_matrix", "rotvec_into", "rotvecs_between", "skew", "wall_nearest", "wall_nearest_into",
]
