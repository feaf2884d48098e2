"""Three-phase approach and grasp (eq. 11, Fig. 6) in the pybullet world.

The 100-scenario number comes from ``agents.control.approach_study.grasp_study(100)``;
here a seeded sample of 8 keeps the file fast.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import pytest

from agents.control.approach_guidance import ApproachConfig, ApproachGuidance, Phase
from agents.control.approach_study import ApproachScenario, grasp_study, run_approach
from baselines.paper import fig6_approach as approach_cli
from cobot_envs.loads import LoadSpec
from cobot_envs.robots.cobot import CobotModel
from cobot_envs.robots.state import BodyState


def _state(p, v=(0, 0, 0), q=(0, 0, 0, 1), w=(0, 0, 0)) -> BodyState:
    return BodyState(np.asarray(p, float), np.asarray(q, float), np.asarray(v, float),
                     np.asarray(w, float))


def test_eq11_geometry_gripper_faces_the_object() -> None:
    model = CobotModel()
    guide = ApproachGuidance(model)
    obj = _state((1.0, 0.5, 0.0), v=(0.0, 0.03, 0.0))
    st = guide.update(0.0, _state((0.0, 0.2, 0.3)), obj)
    from scipy.spatial.transform import Rotation

    rot_d = Rotation.from_quat(st.reference.quaternion).as_matrix()
    v_hat = np.array([0.0, 1.0, 0.0])
    u_hat = np.array([-1.0, 0.0, 0.3]) / np.linalg.norm([-1.0, 0.0, 0.3])
    assert np.allclose(rot_d[:, 0], v_hat) and np.allclose(rot_d[:, 1], u_hat)
    # the gripper axis (body -Y) points at the object; the gripper sits D1 from it
    assert np.allclose(rot_d @ model.gripper_axis, -u_hat)
    grip_d = np.asarray(st.reference.position) + rot_d @ model.gripper_point
    assert np.allclose(grip_d, obj.position + 0.4 * u_hat)
    assert st.reference.velocity == pytest.approx((0.0, 0.03, 0.0))
    assert st.phase == Phase.MATCH and st.standoff == 0.4


def test_zero_velocity_rule_keeps_heading_and_line_of_sight() -> None:
    guide = ApproachGuidance()
    q_yaw = (0.0, 0.0, math.sin(0.3), math.cos(0.3))
    st = guide.update(0.0, _state((0.0, 0.0, 0.0), q=q_yaw), _state((0.0, 1.0, 0.0)))
    from scipy.spatial.transform import Rotation

    rot_d = Rotation.from_quat(st.reference.quaternion).as_matrix()
    assert np.allclose(rot_d[:, 1], [0.0, -1.0, 0.0])  # u_hat: object -> robot
    body_x = Rotation.from_quat(q_yaw).as_matrix()[:, 0]
    expected = body_x - (body_x @ rot_d[:, 1]) * rot_d[:, 1]
    assert np.allclose(rot_d[:, 0], expected / np.linalg.norm(expected))


def test_config_is_validated() -> None:
    with pytest.raises(ValueError, match="d2"):
        ApproachConfig(d1=0.1, d2=0.2)
    with pytest.raises(ValueError, match="approach_speed"):
        ApproachConfig(approach_speed=0.0)


@pytest.mark.slow
def test_fig6_plateaus_and_grasp_from_the_cli_json(tmp_path: Path) -> None:
    parser = argparse.ArgumentParser()
    approach_cli.add_parser(parser.add_subparsers())
    args = parser.parse_args(["approach", "--out", str(tmp_path)])
    assert args.func(args) == 0
    data = json.loads((tmp_path / "approach.json").read_text())
    assert (tmp_path / "approach.png").stat().st_size > 10_000
    t, d, ph = (np.asarray(data[k]) for k in ("t", "distance", "phase"))
    start = data["phase_start"]
    assert data["grasp_time"] is not None and data["success"]
    assert data["settings"]["object_velocity"] == pytest.approx([0.0, 0.03, 0.0])
    # plateau 1: the last 2 s of MATCH sit at D1; plateau 2: GRASP until the attach at D2
    p1 = d[(ph == Phase.MATCH) & (t >= start["APPROACH"] - 2.0)]
    p2 = d[ph == Phase.GRASP]
    assert len(p1) > 60 and np.all(np.abs(p1 - 0.40) < 0.02)
    assert len(p2) >= 30 and np.all(np.abs(p2 - 0.10) < 0.01)
    # between them the distance decreases monotonically at about the approach rate
    mid = d[ph == Phase.APPROACH]
    assert np.all(np.diff(mid) < 1e-4)
    assert start["MATCH"] < start["APPROACH"] < start["GRASP"] <= data["grasp_time"]
    # after the attach the object stays at D2 (held rigidly)
    after = d[t > data["grasp_time"]]
    assert len(after) > 0 and np.all(np.abs(after - 0.10) < 0.01)
    assert data["max_impulse_before_grasp"] == 0.0 and data["u_max"] <= 1.0
    assert abs(data["plateau_d1"] - 0.4) < 0.02 and abs(data["plateau_d2"] - 0.1) < 0.01


@pytest.mark.slow
def test_zero_velocity_object_is_grasped() -> None:
    res = run_approach(ApproachScenario(object_position=(0.8, -1.2, 0.4),
                                        object_velocity=(0.0, 0.0, 0.0)))
    assert res.success and res.grasp_conditions["distance"] == pytest.approx(0.1, abs=0.01)


@pytest.mark.slow
def test_tumbling_object_off_centre_grasp_point() -> None:
    axis = np.array([0.3, 0.5, 0.8]) / np.linalg.norm([0.3, 0.5, 0.8])
    sc = ApproachScenario(object_position=(1.5, 0.5, -0.3), object_velocity=(0.02, -0.03, 0.01),
                          object_angular_velocity=tuple(axis * math.radians(30.0)),
                          grasp_point=(0.02, 0.0, 0.0),
                          spec=LoadSpec(size=(0.08, 0.08, 0.08), mass=0.8))
    res = run_approach(sc)
    assert res.success and res.max_impulse_before_grasp == 0.0
    c = res.grasp_conditions
    assert abs(c["distance"] - 0.1) < 0.01 and c["relative_speed"] < 0.01
    assert c["attitude_error_deg"] < 2.0


@pytest.mark.slow
def test_grasp_success_over_seeded_scenarios() -> None:
    res = grasp_study(n=8, seed=1)
    assert res["success_rate"] >= 0.95
    assert res["max_impulse_before_grasp"] <= ApproachConfig().safe_contact_impulse
    assert res["u_max"] <= 1.0
    speeds = [c["speed"] for c in res["cases"]]
    assert max(speeds) <= 0.1 and all(1.0 <= c["distance0"] <= 3.0 for c in res["cases"])


@pytest.mark.slow
def test_noisy_measurements_need_tolerances_above_the_noise() -> None:
    """Raw 5 mm / 0.5 deg noise on robot and object: with 3 cm / 4 deg tolerances the
    grasp happens and the true distance is still D2 to 1 mm (default 1-2 cm tolerances
    are meant for a filtered estimate)."""
    from cobot_envs.world.sensors import SensorNoise

    cfg = ApproachConfig(match_position_tol=0.03, grasp_position_tol=0.03,
                         match_attitude_tol=math.radians(4), grasp_attitude_tol=math.radians(4))
    res = run_approach(ApproachScenario(max_time=40.0), config=cfg, seed=0,
                       noise=SensorNoise(position=0.005, attitude=math.radians(0.5)))
    assert res.success and res.max_impulse_before_grasp == 0.0
    d, ph = np.asarray(res.distance), np.asarray(res.phase)
    assert np.all(np.abs(d[ph == Phase.GRASP] - 0.1) < 0.005)
