"""Rigid-body state shared by the simulator, the sensors and the controllers."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from cobot_envs.geometry.linalg import matvec


@dataclass(frozen=True)
class BodyState:
    """Pose and twist of one body's reference frame.

    Attributes:
        position: Position of the frame origin in the inertial frame I, (3,), m.
        quaternion: Orientation of the frame w.r.t. I, scalar-last (x, y, z, w),
            the convention of both pybullet and scipy.
        linear_velocity: Velocity of the origin in I, (3,), m/s.
        angular_velocity: Angular velocity omega in the BODY frame, (3,), rad/s
            (the paper's convention, eq. 6).
    """

    position: np.ndarray
    quaternion: np.ndarray
    linear_velocity: np.ndarray
    angular_velocity: np.ndarray

    @property
    def rotation(self) -> np.ndarray:
        """Rotation matrix R of the body frame w.r.t. I (3x3)."""
        return Rotation.from_quat(self.quaternion).as_matrix()

    @property
    def angular_velocity_world(self) -> np.ndarray:
        """Angular velocity expressed in the inertial frame, R omega."""
        return matvec(self.rotation, self.angular_velocity)

    def as_vector(self) -> np.ndarray:
        """Concatenated [position, quaternion, linear_velocity, angular_velocity], (13,)."""
        return np.concatenate([self.position, self.quaternion, self.linear_velocity,
                               self.angular_velocity])

    @staticmethod
    def from_vector(x: np.ndarray) -> BodyState:
        """Inverse of :meth:`as_vector`."""
        x = np.asarray(x, dtype=float)
        return BodyState(x[0:3].copy(), x[3:7].copy(), x[7:10].copy(), x[10:13].copy())
