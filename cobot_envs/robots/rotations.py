"""Former home of the scalar-last quaternion helpers, now in :mod:`cobot_envs.geometry`.

Re-exported here, names unchanged, until the tasks and their tests import them
from :mod:`cobot_envs.geometry` (no copies).
"""

from __future__ import annotations

from cobot_envs.geometry import compose as compose
from cobot_envs.geometry import cross as cross
from cobot_envs.geometry import invert as invert
from cobot_envs.geometry import quat_conjugate as quat_conjugate
from cobot_envs.geometry import quat_multiply as quat_multiply
from cobot_envs.geometry import quat_to_matrices as quat_to_matrices
from cobot_envs.geometry import quat_to_matrix as quat_to_matrix
from cobot_envs.geometry import rotation_from_matrix as rotation_from_matrix
