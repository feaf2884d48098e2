"""tracker_commands: PoseTracker.step's rotor commands for many robots, bitwise."""

from __future__ import annotations

import numpy as np

from cobot_envs.robots.state import BodyState
from cobot_envs.robots.tracker import PoseTracker, ReferenceSample, TrackerGains
from cobot_envs.robots.tracker_batch import REFERENCE_WIDTH, reference_rows, tracker_commands


def _unit(rng: np.random.Generator, m: int) -> np.ndarray:
    q = rng.normal(0.0, 1.0, (m, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def test_rows_equal_the_tracker_bitwise() -> None:
    rng = np.random.default_rng(3)
    m = 120
    for tracker in (PoseTracker(), PoseTracker(gains=TrackerGains(k_x=2.0, k_v=3.0, k_r=9.0,
                                                                   k_omega=5.0, rate_limit=0.7,
                                                                   exact_cancellation=False))):
        pos, quat = rng.normal(0.0, 1.0, (m, 3)), _unit(rng, m)
        vel, rate = rng.normal(0.0, 0.3, (m, 3)), rng.normal(0.0, 0.6, (m, 3))
        qd = _unit(rng, m)
        refs = [ReferenceSample(tuple(rng.normal(0, 1, 3)), tuple(rng.normal(0, 0.2, 3)),
                                tuple(rng.normal(0, 0.1, 3)), tuple(qd[i]),
                                tuple(rng.normal(0, 0.3, 3)), tuple(rng.normal(0, 0.1, 3)))
                for i in range(m)]
        rows = np.empty((m, REFERENCE_WIDTH))
        reference_rows(refs, rows)
        u, sat = np.empty((m, 6)), np.zeros(m, bool)
        assert tracker_commands(tracker, pos, quat, vel, rate, rows, u, sat) == -1
        outs = [tracker.step(BodyState(pos[i], quat[i], vel[i], rate[i]), refs[i])
                for i in range(m)]
        assert np.array_equal(u, np.array([o.u for o in outs]))
        assert sat.tolist() == [o.saturated for o in outs]
        assert 0 < sat.sum() < m  # both allocation branches


def test_a_non_finite_wrench_names_its_row() -> None:
    tracker = PoseTracker()
    pos, quat = np.zeros((3, 3)), np.tile([0.0, 0.0, 0.0, 1.0], (3, 1))
    vel, rate = np.zeros((3, 3)), np.zeros((3, 3))
    rows = np.zeros((3, REFERENCE_WIDTH))
    rows[:, 12] = 1.0
    rows[1, 0] = np.nan
    u, sat = np.empty((3, 6)), np.zeros(3, bool)
    assert tracker_commands(tracker, pos, quat, vel, rate, rows, u, sat) == 1
