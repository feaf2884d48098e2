"""Compiled kernels of the environments' per-step hot path (numba ``njit``).

A control step of a fleet env is a few dozen small-array operations (a
handful of robots, 3-vectors and quaternions). In numpy each costs a
microsecond of dispatch whatever its size, which made the Python side of a
step several times slower than the physics engine itself (``cobot bench
envs``). These kernels do the shared per-frame geometry in one compiled
loop each: the state read's frame conversion, rotation matrices, pairwise
distances, wall distances, rotation vectors between attitudes, the k nearest
neighbours and the saturating allocation. They are the single implementation:
the one-body helpers (``ZeroGWorld.body_state``, ``allocate``) call them
with one row, so batched and single results agree bitwise.

Plain IEEE arithmetic (no ``fastmath``), so results are deterministic and
the same in every process; compiled once per machine (``cache=True``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# Moved to the domains they serve (geometry, robots.actuation, robots.allocation) and
# re-exported here, names unchanged, until the task kernels import them from there.
from cobot_envs.geometry import attitude_error as attitude_error
from cobot_envs.geometry import body_frames as body_frames
from cobot_envs.geometry import body_frames_into as body_frames_into
from cobot_envs.geometry import cross_into as _cross_into  # noqa: F401
from cobot_envs.geometry import cross_into as cross_into
from cobot_envs.geometry import dist3 as dist3
from cobot_envs.geometry import frame_from_columns_into as _frame_from_columns_into  # noqa: F401
from cobot_envs.geometry import frame_from_columns_into as frame_from_columns_into
from cobot_envs.geometry import frames_from_columns as frames_from_columns
from cobot_envs.geometry import hamilton_into as _hamilton  # noqa: F401
from cobot_envs.geometry import hamilton_into as hamilton_into
from cobot_envs.geometry import log_into as _log_into  # noqa: F401
from cobot_envs.geometry import log_into as log_into
from cobot_envs.geometry import mat_vec as _mat_vec  # noqa: F401
from cobot_envs.geometry import mat_vec as mat_vec
from cobot_envs.geometry import matrix_quat_into as _matrix_quat_into  # noqa: F401
from cobot_envs.geometry import matrix_quat_into as matrix_quat_into
from cobot_envs.geometry import matrix_quaternions as matrix_quaternions
from cobot_envs.geometry import matrix_rotvecs as matrix_rotvecs
from cobot_envs.geometry import norm3 as norm3
from cobot_envs.geometry import pair_geometry as pair_geometry
from cobot_envs.geometry import pair_geometry_into as pair_geometry_into
from cobot_envs.geometry import quat_matrix_into as _quat_matrix_into  # noqa: F401
from cobot_envs.geometry import quat_matrix_into as quat_matrix_into
from cobot_envs.geometry import rotvec_into as _rotvec_into  # noqa: F401
from cobot_envs.geometry import rotvec_into as rotvec_into
from cobot_envs.geometry import rotvecs_between as rotvecs_between
from cobot_envs.geometry import wall_nearest as wall_nearest
from cobot_envs.geometry import wall_nearest_into as wall_nearest_into
from cobot_envs.robots.actuation import add_rotor_energy as add_rotor_energy
from cobot_envs.robots.actuation import bounded_float32 as bounded_float32
from cobot_envs.robots.actuation import clip_rows as clip_rows
from cobot_envs.robots.actuation import held_wrenches as held_wrenches
from cobot_envs.robots.actuation import rotor_wrenches as rotor_wrenches
from cobot_envs.robots.allocation import allocate_commands as allocate_commands
from cobot_envs.robots.allocation import allocate_rows as allocate_rows
from cobot_envs.robots.allocation import allocate_scaled as allocate_scaled

