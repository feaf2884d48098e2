"""``python -m baselines.analysis.nav_diagnosis``: arrivals, final errors and collision kinds."""

import pytest

pytest.importorskip("safetensors")

from agents.policies.learned import WEIGHTS_DIR  # noqa: E402
from baselines.analysis import nav_diagnosis  # noqa: E402


def test_single_robot_policy_arrives_and_is_parked_at_its_goal():
    d = nav_diagnosis.diagnose(WEIGHTS_DIR / "navigation-1.safetensors", 2, 20000, True)
    assert [e["finished"] for e in d.episodes] == [1, 1]
    for e in d.episodes:
        assert e["distance"][0] < 0.1 and e["robot_collisions"] == 0.0 and e["time"] < 40.0
    assert d.moving_moving == d.moving_parked == 0 and d.onset_times == []


def test_other_tasks_are_refused():
    with pytest.raises(ValueError, match="this diagnoses navigation"):
        nav_diagnosis.diagnose(WEIGHTS_DIR / "grasp.safetensors", 1, 0, False)
