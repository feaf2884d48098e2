"""``cobot bench physics-rate``: the comparison against 240 Hz measures what it says."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.bench import physics_rate

NAV1 = physics_rate.CONFIGS[0]


def test_action_sequence_is_smooth_bounded_and_seeded() -> None:
    a = physics_rate.action_sequence(3, 50, 2)
    assert a.shape == (50, 2, 6)
    assert np.abs(a).max() <= 0.3
    assert np.abs(np.diff(a, axis=0)).max() < 0.3  # a walk, not white noise
    np.testing.assert_array_equal(a, physics_rate.action_sequence(3, 50, 2))
    assert not np.array_equal(a, physics_rate.action_sequence(4, 50, 2))


def test_reference_rate_against_itself_is_zero_and_60_hz_is_millimetres() -> None:
    _, task, config = NAV1
    same = physics_rate.compare(task, config, physics_rate.REFERENCE_HZ, seeds=1, seconds=1.0)
    assert same["position_max"]["max"] == 0.0
    assert same["attitude_deg_max"]["max"] < 1e-9  # the same quaternions (angle round-off)
    low = physics_rate.compare(task, config, 60, seeds=1, seconds=1.0)
    mid = physics_rate.compare(task, config, 120, seeds=1, seconds=1.0)
    # first-order integration: a coarser step differs more, by millimetres in 1 s
    assert 1e-5 < mid["position_max"]["max"] < low["position_max"]["max"] < 0.01
    assert low["attitude_deg_max"]["max"] < 1.0


def test_bad_arguments_are_named() -> None:
    with pytest.raises(ValueError, match="--seeds"):
        physics_rate.main(["--seeds", "0"])
