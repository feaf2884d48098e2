"""ZeroGWorld: frames, attachments, contacts, determinism, bad input, pickling, resources."""

import gc
import json
import os
import pickle
import resource
import subprocess
import sys

import numpy as np
import pybullet as pb
import pytest
from scipy.spatial.transform import Rotation

from cobot_envs.loads import LoadSpec, random_ctb
from cobot_envs.robots.cobot import CobotModel
from cobot_envs.robots.dynamics import integrate_rigid_body
from cobot_envs.world.sim import WorldConfig, ZeroGWorld

MODEL = CobotModel()


def _shift(mass: float, r: np.ndarray) -> np.ndarray:
    return mass * (r @ r * np.eye(3) - np.outer(r, r))


def test_gravity_is_zero_and_bodies_drift_freely() -> None:
    with ZeroGWorld() as world:
        rid = world.add_robot(MODEL, [4, 0, 0], linear_velocity=[0.01, 0, 0])
        world.step(240)
        st = world.robot_state(rid)
        np.testing.assert_allclose(st.position, [4.01, 0, 0], atol=1e-9)
        np.testing.assert_allclose(st.linear_velocity, [0.01, 0, 0], atol=1e-12)
        assert pb.getPhysicsEngineParameters(physicsClientId=world.client)["gravityAccelerationZ"] == 0


def test_load_frames_round_trip_with_offset_com_and_full_tensor() -> None:
    spec = random_ctb(np.random.default_rng(3))
    q = Rotation.from_euler("xyz", [0.3, -0.2, 0.9]).as_quat()
    with ZeroGWorld() as world:
        lid = world.add_load(spec, [5, 0.1, -0.2], q, [0.01, -0.02, 0.03], [0.1, -0.05, 0.02])
        st = world.load_state(lid)
    np.testing.assert_allclose(st.position, [5, 0.1, -0.2], atol=1e-12)
    assert abs(abs(st.quaternion @ q) - 1) < 1e-12
    np.testing.assert_allclose(st.linear_velocity, [0.01, -0.02, 0.03], atol=1e-12)
    np.testing.assert_allclose(st.angular_velocity, [0.1, -0.05, 0.02], atol=1e-12)


def test_attached_load_moves_as_one_rigid_body_eq14_15() -> None:
    spec = LoadSpec.ctb("ctb_0.5", com_offset=(0.03, -0.02, 0.01))
    box_pos = np.array([0.0, -MODEL.radius - spec.size[1] / 2, 0.0])
    wrench = np.array([1.0, 0.5, 0.0, 0.0, 0.0, 0.05])
    with ZeroGWorld(WorldConfig(with_station=False)) as world:
        rid = world.add_robot(MODEL, [0, 0, 0])
        lid = world.add_load(spec, box_pos)
        world.attach(rid, lid, load_point=(0, spec.size[1] / 2, 0))
        world.set_rotor_commands(rid, MODEL.actuation_inverse @ wrench)
        world.step(3 * 240)
        st = world.robot_state(rid)
    # combined body: mass m, CoM offset p_off from P_c (body frame), J_s about P_s
    m_l, p_l = spec.mass, box_pos + np.array(spec.com_offset)
    m = MODEL.mass + m_l
    p_off = m_l * p_l / m
    j_s = MODEL.inertia_matrix + _shift(MODEL.mass, -p_off) + spec.inertia_matrix + _shift(m_l, p_l - p_off)
    # eq. 15: J_s wdot + w x J_s w = M - p_off x F  (moments about P_s)
    x0 = np.r_[p_off, [0, 0, 0, 1.0], np.zeros(6)]
    _, xs = integrate_rigid_body(x0, m, j_s, np.r_[wrench[:3], wrench[3:] - np.cross(p_off, wrench[:3])], 3.0)
    rot = Rotation.from_quat(xs[-1, 3:7])
    p_c = xs[-1, :3] - rot.apply(p_off)  # eq. 12
    assert np.linalg.norm(p_c) > 0.4
    assert np.linalg.norm(st.position - p_c) < 2e-3
    assert np.degrees((Rotation.from_quat(st.quaternion) * rot.inv()).magnitude()) < 0.2
    # the robot-only prediction would be far off: the test can fail
    _, xr = integrate_rigid_body(np.r_[np.zeros(3), [0, 0, 0, 1.0], np.zeros(6)], MODEL.mass,
                                 MODEL.inertia_matrix, wrench, 3.0)
    assert np.linalg.norm(xr[-1, :3] - p_c) > 0.3


def test_attach_refuses_far_points_and_detach_frees() -> None:
    spec = LoadSpec.ctb("ctb_0.5")
    with ZeroGWorld(WorldConfig(with_station=False)) as world:
        rid = world.add_robot(MODEL, [0, 0, 0])
        lid = world.add_load(spec, [0, -1.0, 0])
        with pytest.raises(ValueError, match="gripper is .* from load"):
            world.attach(rid, lid, load_point=(0, spec.size[1] / 2, 0))
        world.set_body_state(lid, [0, -MODEL.radius - spec.size[1] / 2, 0])
        att = world.attach(rid, lid, load_point=(0, spec.size[1] / 2, 0))
        world.detach(att)
        world.set_rotor_commands(rid, MODEL.actuation_inverse @ np.array([0, 2.0, 0, 0, 0, 0]))
        world.step(240)
        assert np.linalg.norm(world.load_state(lid).linear_velocity) < 1e-9
        with pytest.raises(ValueError, match="unknown attachment"):
            world.detach(att)


def test_docking_two_robots_by_ports() -> None:
    with ZeroGWorld(WorldConfig(with_station=False)) as world:
        a = world.add_robot(MODEL, [0, 0, 0])
        b = world.add_robot(MODEL, [0, 0, MODEL.body_height])
        world.dock(a, b, port_a=0, port_b=1)
        # only robot a pushes (off the pair's CoM): the pair must turn and translate as one body
        world.set_rotor_commands(a, MODEL.actuation_inverse @ np.array([1.0, 0, 0, 0, 0, 0]))
        world.step(240)
        sa, sb = world.robot_state(a), world.robot_state(b)
        assert np.linalg.norm(sa.position - sb.position) == pytest.approx(MODEL.body_height, abs=1e-4)
        rel = Rotation.from_quat(sa.quaternion) * Rotation.from_quat(sb.quaternion).inv()
        assert rel.magnitude() < 1e-3
        np.testing.assert_allclose(sa.angular_velocity, sb.angular_velocity, atol=1e-4)
        assert np.linalg.norm(sa.angular_velocity) > 0.1  # it really turned
        # the pair's CoM moves as the total force over the total mass (at the start, along x)
        v_mid = (sa.linear_velocity + sb.linear_velocity) / 2
        assert 0.6 * 1.0 / (2 * MODEL.mass) < v_mid[0] < 1.0 / (2 * MODEL.mass)


def test_contacts_reported_per_pair_with_impulse() -> None:
    with ZeroGWorld() as world:
        a = world.add_robot(MODEL, [3, 1.0 - MODEL.radius - 0.01, 0], linear_velocity=[0, 0.2, 0])
        impulses = []
        for _ in range(60):
            world.step(4)
            impulses += [c for c in world.contacts() if c.kind == "robot-wall"]
        assert impulses and impulses[0].a == a and impulses[0].b == -1
        total = sum(c.impulse for c in impulses)
        # the wall reverses (or stops) the 0.2 m/s approach: impulse of order m * v
        assert 0.5 * MODEL.mass * 0.2 < total < 2.5 * MODEL.mass * 0.2
        assert world.robot_state(a).linear_velocity[1] <= 0.0


def _rollout(seed: int) -> list[float]:
    rng = np.random.default_rng(seed)
    world = ZeroGWorld(WorldConfig(seed=seed))
    ids = [world.add_robot(MODEL, [2 + i, 0.3 * i - 0.3, 0]) for i in range(3)]
    lid = world.add_load(LoadSpec.ctb("ctb_0.5"), [6, 0, 0], angular_velocity_body=[0.1, 0.2, 0])
    for _ in range(50):
        for rid in ids:
            world.set_rotor_commands(rid, rng.uniform(-1, 1, 6))
        world.step(4)
    out = np.concatenate([world.body_state(i).as_vector() for i in ids + [lid]])
    world.close()
    return out.tolist()


def test_bitwise_determinism_in_process_and_across_processes() -> None:
    a, b = _rollout(7), _rollout(7)
    assert a == b
    assert _rollout(8) != a
    code = ("import json,sys; sys.path.insert(0, 'tests/world'); from test_world import _rollout; "
            "print(json.dumps(_rollout(7)))")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env=env, cwd=os.path.dirname(os.path.dirname(os.path.dirname(__file__))))
    assert json.loads(out.stdout.strip().splitlines()[-1]) == a


def test_bad_commands_raise_naming_robot_and_index() -> None:
    with ZeroGWorld() as world:
        rid = world.add_robot(MODEL, [2, 0, 0])
        with pytest.raises(ValueError, match=rf"robot {rid} rotor command u\[3\] is not finite"):
            world.set_rotor_commands(rid, [0, 0, 0, np.nan, 0, 0])
        with pytest.raises(ValueError, match=r"u\[1\]=1.5 is outside"):
            world.set_rotor_commands(rid, [0, 1.5, 0, 0, 0, 0])
        with pytest.raises(ValueError, match=r"shape \(6,\)"):
            world.set_rotor_commands(rid, [0, 0])
        with pytest.raises(ValueError, match="unknown robot id 99"):
            world.set_rotor_commands(99, np.zeros(6))
        with pytest.raises(ValueError, match="position has a non-finite"):
            world.add_robot(MODEL, [np.inf, 0, 0])
        with pytest.raises(ValueError, match="quaternion must be unit"):
            world.add_robot(MODEL, [1, 0, 0], [0, 0, 0, 0.1])
        with pytest.raises(ValueError, match="n_substeps"):
            world.step(0)
    with pytest.raises(ValueError, match="WorldConfig.physics_hz"):
        WorldConfig(physics_hz=0)
    with pytest.raises(ValueError, match="LoadSpec.mass"):
        LoadSpec(size=(0.2, 0.2, 0.2), mass=-1)
    with pytest.raises(ValueError, match="LoadSpec.inertia"):
        LoadSpec(size=(0.2, 0.2, 0.2), mass=1, inertia=((1, 0, 0), (0, 1, 0), (0, 0, 5)))


def test_unstarted_world_pickles_started_world_refuses() -> None:
    world = ZeroGWorld(WorldConfig(physics_hz=480))
    clone = pickle.loads(pickle.dumps(world))
    assert clone.config.physics_hz == 480 and not clone.connected
    clone.add_robot(MODEL, [1, 0, 0])
    with pytest.raises(TypeError, match="cannot be pickled"):
        pickle.dumps(clone)
    clone.close()


def _connected_clients() -> int:
    return sum(pb.isConnected(physicsClientId=i) for i in range(2048))


@pytest.mark.slow
def test_create_step_close_cycles_leak_nothing() -> None:
    before_clients = _connected_clients()
    for _ in range(20):  # warm-up allocations
        with ZeroGWorld() as w:
            w.add_robot(MODEL, [1, 0, 0])
            w.step(2)
    gc.collect()
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    for _ in range(500):
        w = ZeroGWorld()
        w.add_robot(MODEL, [1, 0, 0])
        w.add_load(LoadSpec.ctb(), [3, 0, 0])
        w.step(2)
        w.close()
    gc.collect()
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    assert _connected_clients() == before_clients
    assert (rss1 - rss0) / 1024 < 50  # ru_maxrss is in KiB on Linux
