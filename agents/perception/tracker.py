"""Kalman tracker of a load's pose and twist from marker observations.

State (12): position p, velocity v, attitude error dtheta and angular velocity w
(all in the world frame), around a nominal attitude quaternion q (an
error-state / multiplicative filter: ``q_true = Exp(dtheta) q``). Model:
constant velocity and constant rate driven by white acceleration and white
angular acceleration noise:

    p' = p + v dt,   v' = v,   q' = Exp(w dt) q,   w' = w.

Measurement: a marker pose (position, attitude), residual
``[z_p - p, Log(z_q q^-1)]`` with covariance R. A residual whose Mahalanobis
distance ``y^T S^-1 y`` exceeds the chi-square quantile of ``gate_probability``
(6 degrees of freedom) is rejected as an outlier; frames without a measurement
(or with a rejected one) coast on the prediction. After ``max_coast`` seconds
without an accepted measurement the track is lost; the next measurement starts
a new one. After ``reacquire_after`` consecutive rejections the filter is
restarted from the measurement (the load really moved).

Pure numpy/scipy: no OpenCV.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

from cobot_envs.validation import check_range, check_vector

#: Track states reported by :attr:`LoadTracker.status`.
STATUSES = ("none", "tracking", "coasting", "lost")


@dataclass(frozen=True)
class TrackerConfig:
    """Noise model and gating of :class:`LoadTracker`.

    Attributes:
        accel_noise: Spectral density of the white acceleration (m/s^2/sqrt(Hz)).
        angular_accel_noise: Same for the angular acceleration (rad/s^2/sqrt(Hz)).
        position_std: Measurement noise of a marker position (m).
        attitude_std: Measurement noise of a marker attitude (rad).
        init_velocity_std: Prior std of the velocity at track start (m/s).
        init_rate_std: Prior std of the angular velocity at track start (rad/s).
        gate_probability: Chi-square gate (6 dof) for accepting a measurement.
        max_coast: Seconds without an accepted measurement before the track is lost.
        reacquire_after: Consecutive rejected measurements that restart the track.
    """

    accel_noise: float = 0.01
    angular_accel_noise: float = 0.02
    position_std: float = 0.01
    attitude_std: float = 0.03
    init_velocity_std: float = 0.2
    init_rate_std: float = 0.2
    gate_probability: float = 0.999
    max_coast: float = 2.0
    reacquire_after: int = 5

    def __post_init__(self) -> None:
        for name in ("accel_noise", "angular_accel_noise", "position_std", "attitude_std",
                     "init_velocity_std", "init_rate_std", "max_coast"):
            check_range(f"TrackerConfig.{name}", getattr(self, name), 1e-9, 1e6)
        check_range("TrackerConfig.gate_probability", self.gate_probability, 0.5, 1.0, hi_open=True)
        check_range("TrackerConfig.reacquire_after", self.reacquire_after, 1, 10_000)

    @property
    def gate(self) -> float:
        """Mahalanobis-squared threshold of the gate."""
        return float(chi2.ppf(self.gate_probability, 6))


class LoadTracker:
    """Tracks one load through detections, missed frames and outliers.

    Args:
        config: Noise model and gating.
    """

    def __init__(self, config: TrackerConfig | None = None) -> None:
        self.config = config or TrackerConfig()
        self._gate = self.config.gate
        c = self.config
        self._r = np.diag([c.position_std ** 2] * 3 + [c.attitude_std ** 2] * 3)
        self._h = np.zeros((6, 12))
        self._h[0:3, 0:3] = np.eye(3)
        self._h[3:6, 6:9] = np.eye(3)
        self.reset()

    def reset(self) -> None:
        """Forget the track."""
        self.x = np.zeros(12)  # p, v, (dtheta, always 0 between steps), w
        self.q = np.array([0.0, 0.0, 0.0, 1.0])
        self.P = np.eye(12)
        self.time: float | None = None
        self.last_update: float | None = None
        self.status = "none"
        self.rejected = 0  # consecutive rejections
        self.outliers = 0  # total rejections
        self.last_nis: float | None = None

    # ------------------------------------------------------------ estimate
    @property
    def position(self) -> np.ndarray:
        """Estimated box centre (m, world)."""
        return self.x[0:3].copy()

    @property
    def velocity(self) -> np.ndarray:
        """Estimated velocity (m/s, world)."""
        return self.x[3:6].copy()

    @property
    def quaternion(self) -> np.ndarray:
        """Estimated attitude (x, y, z, w)."""
        return self.q.copy()

    @property
    def angular_velocity(self) -> np.ndarray:
        """Estimated angular velocity (rad/s, world frame)."""
        return self.x[9:12].copy()

    @property
    def angular_velocity_body(self) -> np.ndarray:
        """Estimated angular velocity in the load's box frame (the paper's convention)."""
        return Rotation.from_quat(self.q).inv().apply(self.x[9:12])

    @property
    def position_std(self) -> np.ndarray:
        """1-sigma position uncertainty per axis (m)."""
        return np.sqrt(np.diag(self.P)[0:3])

    # ----------------------------------------------------------- filtering
    def _start(self, t: float, position: np.ndarray, quaternion: np.ndarray, r: np.ndarray) -> None:
        c = self.config
        self.x = np.zeros(12)
        self.x[0:3] = position
        self.q = quaternion / np.linalg.norm(quaternion)
        self.P = np.diag([0.0] * 3 + [c.init_velocity_std ** 2] * 3 + [0.0] * 3 + [c.init_rate_std ** 2] * 3)
        idx = [0, 1, 2, 6, 7, 8]
        self.P[np.ix_(idx, idx)] = r
        self.time = self.last_update = t
        self.status = "tracking"
        self.rejected = 0

    def predict(self, t: float) -> None:
        """Propagate the estimate to time ``t`` (no-op before the first measurement)."""
        if self.time is None or self.status == "lost":
            return
        dt = float(t) - self.time
        if dt < 0:
            raise ValueError(f"LoadTracker.predict: time went back ({t} < {self.time})")
        if dt > 0:
            f = np.eye(12)
            f[0:3, 3:6] = dt * np.eye(3)
            f[6:9, 9:12] = dt * np.eye(3)
            qd = np.zeros((12, 12))
            for blk, spec in ((0, self.config.accel_noise), (6, self.config.angular_accel_noise)):
                s = spec ** 2
                qd[blk:blk + 3, blk:blk + 3] = s * dt ** 3 / 3 * np.eye(3)
                qd[blk:blk + 3, blk + 3:blk + 6] = s * dt ** 2 / 2 * np.eye(3)
                qd[blk + 3:blk + 6, blk:blk + 3] = s * dt ** 2 / 2 * np.eye(3)
                qd[blk + 3:blk + 6, blk + 3:blk + 6] = s * dt * np.eye(3)
            self.x[0:3] += dt * self.x[3:6]
            self.q = (Rotation.from_rotvec(dt * self.x[9:12]) * Rotation.from_quat(self.q)).as_quat()
            self.P = f @ self.P @ f.T + qd
            self.time = float(t)
        if self.last_update is not None and self.time - self.last_update > self.config.max_coast:
            self.status = "lost"
        elif self.last_update is not None and self.time > self.last_update:
            self.status = "coasting"

    def update(self, t: float, position: np.ndarray, quaternion: np.ndarray,
               covariance: np.ndarray | None = None) -> bool:
        """Fuse a measured pose at time ``t``; returns whether it passed the gate.

        Starts the track if there is none (or it was lost).

        Args:
            t: Time of the measurement (s).
            position: Measured box centre (m, world).
            quaternion: Measured attitude (x, y, z, w).
            covariance: (6, 6) covariance of [position, attitude error] (world
                frame), e.g. :attr:`LoadObservation.covariance`; default the
                config's ``position_std`` / ``attitude_std``.
        """
        z_p = check_vector("LoadTracker.update position", position, 3)
        z_q = check_vector("LoadTracker.update quaternion", quaternion, 4)
        r = self._r if covariance is None else np.asarray(covariance, dtype=float)
        if r.shape != (6, 6) or not np.all(np.isfinite(r)):
            raise ValueError(f"LoadTracker.update covariance must be a finite 6x6 matrix, got {r.shape}")
        if self.status in ("none", "lost"):
            self._start(float(t), z_p, z_q, r)
            return True
        self.predict(t)
        y = np.concatenate([z_p - self.x[0:3],
                            (Rotation.from_quat(z_q) * Rotation.from_quat(self.q).inv()).as_rotvec()])
        s = self._h @ self.P @ self._h.T + r
        s_inv = np.linalg.inv(s)
        self.last_nis = float(y @ s_inv @ y)
        if self.last_nis > self._gate:
            self.rejected += 1
            self.outliers += 1
            if self.rejected >= self.config.reacquire_after:
                self._start(float(t), z_p, z_q, r)
                return True
            return False
        k = self.P @ self._h.T @ s_inv
        dx = k @ y
        ikh = np.eye(12) - k @ self._h
        self.P = ikh @ self.P @ ikh.T + k @ r @ k.T
        self.x[0:6] += dx[0:6]
        self.x[9:12] += dx[9:12]
        self.q = (Rotation.from_rotvec(dx[6:9]) * Rotation.from_quat(self.q)).as_quat()
        self.last_update = float(t)
        self.status = "tracking"
        self.rejected = 0
        return True

    def step(self, t: float, measurement: tuple[np.ndarray, ...] | None) -> str:
        """One frame: update with ``(position, quaternion[, covariance])`` or coast on ``None``;
        returns the status."""
        if measurement is None:
            self.predict(t)
        else:
            self.update(t, *measurement)
        return self.status
