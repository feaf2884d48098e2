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


def test_turning_with_adds_the_rigid_body_rate_of_the_load() -> None:
    pytest.importorskip("cv2")
    from agents.perception.servo import turning_with
    from cobot_envs.robots.state import BodyState

    q_load = Rotation.from_euler("z", 90, degrees=True)
    w_box = np.array([0.1, 0.0, 0.0])  # box frame: world y after the 90 deg yaw
    load = BodyState(np.zeros(3), q_load.as_quat(), np.array([0.03, 0.0, 0.0]), w_box)
    ref = ReferenceSample((1.0, 0.0, 0.0), (0.03, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
    out = turning_with(ref, load, np.array([0.5, 0.0, 0.0]))
    w = np.array([0.0, 0.1, 0.0])
    arm = np.array([0.5, 0.0, 0.0])
    assert np.allclose(out.velocity, np.array([0.03, 0.0, 0.0]) + np.cross(w, arm), atol=1e-12)
    assert np.allclose(out.acceleration, np.cross(w, np.cross(w, arm)), atol=1e-12)
    assert np.allclose(out.angular_velocity, w, atol=1e-12)  # ref attitude = identity
    assert out.position == ref.position and out.quaternion == ref.quaternion


@pytest.mark.parametrize("seed", [14, 20, 36])
def test_decoys_start_clear_of_walls_target_robot_and_its_path(seed: int) -> None:
    pytest.importorskip("cv2")
    from agents.perception import servo_study
    from cobot_envs import registry
    from cobot_envs.loads import LoadSpec

    env = registry.parallel_env("grasp", n_robots=1, load={"drift_speed": 0.03})
    env.reset(seed=seed)
    rng = np.random.default_rng([seed, 7])
    kinds = ["ctb_0.5", "ctb_1.0"]
    pos = servo_study.decoy_positions(env, rng, kinds)
    task, world = env.task, env.world
    hw = task.station.config.half_width
    load = world.load_state(task.load_ids[0])
    robot = world.robot_state(task.robot_ids[0])
    r_t = 0.5 * np.linalg.norm(task.scene.spec.size)
    for p, kind in zip(pos, kinds, strict=True):
        r = 0.5 * np.linalg.norm(LoadSpec.ctb(kind).size)
        assert np.all(np.abs(p[1:]) + r <= hw - servo_study.DECOY_CLEARANCE + 1e-9)
        assert np.linalg.norm(p - load.position) >= r + r_t + servo_study.DECOY_CLEARANCE - 1e-9
        assert np.linalg.norm(p - robot.position) >= r + task.model.radius
    assert np.linalg.norm(pos[0] - pos[1]) >= 0.5 * (np.linalg.norm(LoadSpec.ctb("ctb_0.5").size)
                                                      + np.linalg.norm(LoadSpec.ctb("ctb_1.0").size))
    env.close()
