"""Sensors, rotor lag, actuator noise, station geometry and the light core import."""

import subprocess
import sys

import numpy as np
import pytest

from cobot_envs.robots.cobot import CobotModel
from cobot_envs.world.sensors import SensorNoise
from cobot_envs.world.sim import WorldConfig, ZeroGWorld
from cobot_envs.world.station import Station

MODEL = CobotModel()


def test_pose_noise_has_configured_std() -> None:
    cfg = WorldConfig(sensor_noise=SensorNoise(position=0.05, attitude=0.03), seed=1)
    with ZeroGWorld(cfg) as world:
        rid = world.add_robot(MODEL, [3, 0, 0])
        truth = world.robot_state(rid)
        samples = [world.measure(rid) for _ in range(2000)]
    dp = np.array([s.position - truth.position for s in samples])
    np.testing.assert_allclose(dp.std(axis=0), 0.05, rtol=0.08)
    np.testing.assert_allclose(dp.mean(axis=0), 0.0, atol=0.005)
    from scipy.spatial.transform import Rotation

    da = np.array([(Rotation.from_quat(truth.quaternion).inv() * Rotation.from_quat(s.quaternion)
                    ).as_rotvec() for s in samples])
    np.testing.assert_allclose(da.std(axis=0), 0.03, rtol=0.08)


def test_imu_reads_body_acceleration() -> None:
    wrench = np.array([1.2, -0.6, 0.3, 0, 0, 0])
    with ZeroGWorld(WorldConfig(track_acceleration=True, with_station=False)) as world:
        rid = world.add_robot(MODEL, [0, 0, 0], [0, 0, np.sin(0.4), np.cos(0.4)])
        world.set_rotor_commands(rid, MODEL.actuation_inverse @ wrench)
        world.step(4)
        imu = world.imu(rid)
    np.testing.assert_allclose(imu.specific_force, wrench[:3] / MODEL.mass, atol=1e-9)


def test_rotor_lag_is_first_order() -> None:
    tau = 0.05
    model = CobotModel(rotor_time_constant=tau)
    with ZeroGWorld(WorldConfig(physics_hz=960, with_station=False)) as world:
        rid = world.add_robot(model, [0, 0, 0])
        world.set_rotor_commands(rid, np.full(6, 0.5))
        world.step(int(tau * 960))
        u = world.rotor_commands(rid)
    np.testing.assert_allclose(u, 0.5 * (1 - np.exp(-1.0)), rtol=5e-3)


def test_actuator_noise_perturbs_motion_deterministically() -> None:
    def run(seed: int, std: float) -> np.ndarray:
        model = CobotModel(actuator_noise_std=std)
        with ZeroGWorld(WorldConfig(seed=seed, with_station=False)) as world:
            rid = world.add_robot(model, [0, 0, 0])
            world.set_rotor_commands(rid, np.zeros(6))
            world.step(240)
            return world.robot_state(rid).position

    assert np.linalg.norm(run(0, 0.0)) == 0.0
    noisy = run(0, 0.05)
    assert np.linalg.norm(noisy) > 1e-5
    np.testing.assert_array_equal(noisy, run(0, 0.05))


def test_station_geometry_and_clearance() -> None:
    st = Station()
    c = st.config
    assert (c.module_length, 2 * c.half_width, c.hatch_width, c.hatch_height) == (8, 2, 0.8, 1.1)
    assert st.wall_clearance([4.0, 0.0, 0.0]) == pytest.approx(1.0)
    assert st.wall_clearance([4.0, 0.7, 0.0]) == pytest.approx(0.3)
    # through the hatch centre there is room for the 0.45 m robot, beside it there is not
    assert st.wall_clearance([8.0, 0.0, 0.0]) == pytest.approx(0.4)
    assert st.wall_clearance([8.0, 0.6, 0.0]) < 0
    assert st.contains([10.0, 0.0, 0.0], clearance=0.5)
    assert not st.contains([13.0, 0.0, 0.0])
    logistics = st.slots_in("logistics")
    assert len(logistics) == 6 and all(8 < s.position[0] < 12 for s in logistics)
    assert all(st.contains(s.position, clearance=0.2) for s in st.slots)


def test_robot_bounces_off_rack_wall_in_pybullet() -> None:
    with ZeroGWorld() as world:
        rid = world.add_robot(MODEL, [4, 0.5, 0], linear_velocity=[0, 0.3, 0])
        world.step(480)
        st = world.robot_state(rid)
    assert st.position[1] < 1.0 - MODEL.radius + 0.01
    assert st.linear_velocity[1] < 0.0


def test_importing_core_pulls_no_torch_or_ray() -> None:
    code = ("import sys, cobot_envs, cobot_envs.world.sim, cobot_envs.robots.allocation; "
            "bad = [m for m in ('torch', 'ray', 'stable_baselines3') if m in sys.modules]; "
            "print(bad); sys.exit(1 if bad else 0)")
    subprocess.run([sys.executable, "-c", code], check=True)
