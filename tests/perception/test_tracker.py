"""Kalman load tracker: convergence, coasting through dropped frames, outlier gating, loss."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from agents.perception.tracker import LoadTracker, TrackerConfig

V = np.array([0.03, -0.01, 0.02])  # drifting load (paper: 0.03 m/s)
W = np.array([0.0, 0.0, 0.2])  # tumbling about world z (rad/s)
P0 = np.array([2.0, 0.1, -0.2])


def truth(t: float) -> tuple[np.ndarray, np.ndarray]:
    return P0 + V * t, (Rotation.from_rotvec(W * t) * Rotation.from_euler("x", 0.3)).as_quat()


def noisy(rng: np.random.Generator, t: float) -> tuple[np.ndarray, np.ndarray]:
    p, q = truth(t)
    dq = Rotation.from_rotvec(rng.normal(0.0, 0.01, 3))
    return p + rng.normal(0.0, 0.005, 3), (dq * Rotation.from_quat(q)).as_quat()


def attitude_error(q: np.ndarray, t: float) -> float:
    return float((Rotation.from_quat(q) * Rotation.from_quat(truth(t)[1]).inv()).magnitude())


def test_tracker_estimates_velocity_and_rate_and_coasts_through_dropped_frames() -> None:
    rng = np.random.default_rng(0)
    # a free-floating load: little acceleration noise
    trk = LoadTracker(TrackerConfig(accel_noise=0.003, angular_accel_noise=0.005,
                                    position_std=0.005, attitude_std=0.01))
    dt = 0.1
    for k in range(60):
        trk.step(k * dt, noisy(rng, k * dt))
    assert trk.status == "tracking"
    assert np.allclose(trk.velocity, V, atol=0.01)
    assert np.allclose(trk.angular_velocity, W, atol=0.03)
    # 1 s of dropped frames: the prediction carries the pose, the track coasts
    for k in range(60, 70):
        assert trk.step(k * dt, None) == "coasting"
    t = 6.9
    assert np.linalg.norm(trk.position - truth(t)[0]) < 0.02
    assert attitude_error(trk.quaternion, t) < 0.03
    # uncertainty grew while coasting, and shrinks again with the next measurement
    std_coast = trk.position_std.max()
    assert trk.step(7.0, noisy(rng, 7.0)) == "tracking"
    assert trk.position_std.max() < std_coast


def test_tracker_rejects_an_outlier_and_reports_loss_of_track() -> None:
    rng = np.random.default_rng(1)
    trk = LoadTracker(TrackerConfig(position_std=0.005, attitude_std=0.01, max_coast=1.0))
    for k in range(30):
        trk.step(k * 0.1, noisy(rng, k * 0.1))
    before = trk.position
    # a wrong detection (a decoy's marker read as the target, 0.5 m away)
    p, q = truth(3.0)
    assert not trk.update(3.0, p + np.array([0.5, 0.0, 0.0]), q)
    assert trk.outliers == 1 and trk.last_nis > trk.config.gate
    assert np.linalg.norm(trk.position - truth(3.0)[0]) < 0.02  # estimate untouched by it
    assert np.linalg.norm(trk.position - before) < 0.02
    # a flipped attitude (the IPPE ambiguity) is an outlier too
    q_flip = (Rotation.from_euler("y", np.pi / 2) * Rotation.from_quat(q)).as_quat()
    assert not trk.update(3.1, truth(3.1)[0], q_flip)
    # no detection for longer than max_coast: lost; the next detection starts a new track
    assert trk.step(3.5, None) == "coasting"
    assert trk.step(4.2, None) == "lost"
    assert trk.step(4.3, noisy(rng, 4.3)) == "tracking"
    assert np.linalg.norm(trk.position - truth(4.3)[0]) < 0.03


def test_tracker_restarts_after_repeated_rejections_and_validates() -> None:
    trk = LoadTracker(TrackerConfig(reacquire_after=3))
    p, q = truth(0.0)
    trk.update(0.0, p, q)
    moved = p + np.array([1.0, 0.0, 0.0])
    assert [trk.update(0.1 * k, moved, q) for k in (1, 2, 3)] == [False, False, True]
    assert np.allclose(trk.position, moved)
    with pytest.raises(ValueError, match="covariance must be a finite 6x6"):
        trk.update(0.5, p, q, np.eye(3))
    with pytest.raises(ValueError, match="time went back"):
        trk.predict(0.0)
    with pytest.raises(ValueError, match="TrackerConfig.gate_probability"):
        TrackerConfig(gate_probability=1.0)
