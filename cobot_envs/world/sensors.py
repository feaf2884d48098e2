"""Sensor noise models (pure numpy): pose, velocity, IMU and a load detector.

Attitude noise is a rotation vector with independent Gaussian components,
composed on the right of the true attitude (a body-frame perturbation).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from cobot_envs.geometry.linalg import matvec
from cobot_envs.robots.state import BodyState
from cobot_envs.validation import check_range


@dataclass(frozen=True)
class SensorNoise:
    """Standard deviations of additive Gaussian sensor noise (0 disables a channel).

    Attributes:
        position: Position noise per axis (m).
        attitude: Attitude noise per rotation-vector axis (rad).
        linear_velocity: Velocity noise per axis (m/s).
        angular_velocity: Gyro noise per axis (rad/s).
        acceleration: Accelerometer noise per axis (m/s^2).
    """

    position: float = 0.0
    attitude: float = 0.0
    linear_velocity: float = 0.0
    angular_velocity: float = 0.0
    acceleration: float = 0.0

    def __post_init__(self) -> None:
        for name in ("position", "attitude", "linear_velocity", "angular_velocity", "acceleration"):
            check_range(f"SensorNoise.{name}", getattr(self, name), 0.0, 1e3)

    @property
    def any(self) -> bool:
        """True if any channel is noisy."""
        return any(getattr(self, f) > 0 for f in ("position", "attitude", "linear_velocity",
                                                  "angular_velocity", "acceleration"))


@dataclass(frozen=True)
class ImuReading:
    """Body-frame specific force (m/s^2; equals acceleration in zero g) and rate (rad/s)."""

    specific_force: np.ndarray
    angular_velocity: np.ndarray


def noisy_state(state: BodyState, noise: SensorNoise, rng: np.random.Generator) -> BodyState:
    """A measurement of ``state`` corrupted by ``noise``; returns ``state`` if noise-free."""
    if not noise.any:
        return state
    pos = state.position + rng.normal(0.0, noise.position, 3) if noise.position else state.position
    quat = state.quaternion
    if noise.attitude:
        quat = (Rotation.from_quat(quat) * Rotation.from_rotvec(rng.normal(0, noise.attitude, 3))
                ).as_quat()
    vel = state.linear_velocity
    if noise.linear_velocity:
        vel = vel + rng.normal(0.0, noise.linear_velocity, 3)
    rate = state.angular_velocity
    if noise.angular_velocity:
        rate = rate + rng.normal(0.0, noise.angular_velocity, 3)
    return BodyState(pos, quat, vel, rate)


def imu_reading(state: BodyState, accel_world: np.ndarray, noise: SensorNoise,
                rng: np.random.Generator) -> ImuReading:
    """IMU reading from the true state and the world-frame acceleration of the CoM."""
    f = matvec(state.rotation.T, np.asarray(accel_world, dtype=float))
    w = state.angular_velocity
    if noise.acceleration:
        f = f + rng.normal(0.0, noise.acceleration, 3)
    if noise.angular_velocity:
        w = w + rng.normal(0.0, noise.angular_velocity, 3)
    return ImuReading(f, w)
