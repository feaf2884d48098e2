"""NMPC knowing the load tracks better than PD + SO(3); the bench rows exist."""

import pytest

pytest.importorskip("casadi")

from baselines.bench.control import compare_nmpc_pd  # noqa: E402


@pytest.mark.slow
def test_nmpc_with_known_load_beats_pd_so3() -> None:
    res = compare_nmpc_pd(duration=6.0, settle=2.0)
    pd, known = res["pd_so3_robot_model_60hz"], res["nmpc_known_load_20hz"]
    robot_only = res["nmpc_robot_model_20hz"]
    assert known["rms_position_m"] < 0.1 * pd["rms_position_m"]
    assert known["rms_attitude_deg"] < 0.1 * pd["rms_attitude_deg"]
    # knowing the load is what makes the difference
    assert known["rms_position_m"] < robot_only["rms_position_m"]
