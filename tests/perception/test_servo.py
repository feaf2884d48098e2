"""Visual servoing (camera pointed at the load), the servo study and ``cobot bench vision``."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from cobot_envs.robots.cobot import CobotModel
from cobot_envs.robots.tracker import ReferenceSample


def test_point_camera_turns_the_axis_onto_the_target_about_the_gripper_point() -> None:
    pytest.importorskip("cv2")
    from agents.perception.servo import point_camera

    model = CobotModel()
    ref = ReferenceSample((1.0, 0.0, 0.0), quaternion=(0.0, 0.0, 0.0, 1.0))
    grip = np.asarray(model.gripper_point)
    eye = np.array(ref.position) + grip
    target = eye + np.array([0.3, -1.0, 0.2])
    out = point_camera(ref, model, target)
    rot = Rotation.from_quat(out.quaternion)
    axis = rot.apply(model.gripper_axis)
    look = (target - eye) / np.linalg.norm(target - eye)
    assert np.allclose(axis, look, atol=1e-9)
    assert np.allclose(np.array(out.position) + rot.apply(grip), eye, atol=1e-12)
    half = point_camera(ref, model, target, 0.5)
    angle = np.arccos(np.clip(np.asarray(model.gripper_axis) @ look, -1, 1))
    turned = Rotation.from_quat(half.quaternion).magnitude()
    assert turned == pytest.approx(angle / 2, rel=1e-9)
    assert point_camera(ref, model, target, 0.0) is ref


def test_servo_study_scenario_and_plot(tmp_path) -> None:
    pytest.importorskip("cv2")
    pytest.importorskip("matplotlib")
    from agents.perception import servo_study

    run = servo_study.episode("approach", "markers", 0, 2.0, 2, record=True, max_seconds=1.5)
    assert run["camera_frames"] > 0 and run["marker_measurements"] > 0.5 * run["camera_frames"]
    assert run["trace"][0]["distance"] > 0.8
    servo_study.plot(run, str(tmp_path / "fig.png"))
    assert (tmp_path / "fig.png").stat().st_size > 10_000


def test_bench_vision_tiny() -> None:
    pytest.importorskip("cv2")
    from baselines.bench import vision

    frames = vision.bench_frames(frames=2)
    assert [r["resolution"] for r in frames] == ["64x48", "160x120", "320x240"]
    assert all(r["render_ms_median"] > 0 and r["detect_ms_median"] > 0 for r in frames)
    row = vision.bench_env({"camera": "all", "camera_hz": 20}, episodes=1, seconds=0.5)
    assert row["steps_per_s_median"] > 0 and row["steps_per_s_best"] >= row["steps_per_s_median"]
