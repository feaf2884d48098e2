"""The world's fast paths against the straightforward ones they replace.

* wrenches handed to pybullet in ``LINK_FRAME`` vs rotated in Python and applied in
  ``WORLD_FRAME`` (force, torque and application point): equal to round-off;
* the batched state read vs :meth:`ZeroGWorld.body_state` per body: bitwise;
* :meth:`ZeroGWorld.restart` on an open client vs a new world: bitwise;
* :meth:`ZeroGWorld.set_rotor_commands_many` validation names the robot;
* several worlds at once (``read_states``, ``set_rotor_commands_worlds``) vs each on its own:
  bitwise, errors naming the world.
"""

import numpy as np
import pybullet as pb
import pytest

from cobot_envs.loads import LoadSpec
from cobot_envs.robots.cobot import CobotModel
from cobot_envs.tasks.sampling import random_quaternion
from cobot_envs.world.bodies import read_states
from cobot_envs.world.rotor_commands import set_rotor_commands_worlds
from cobot_envs.world.sim import WorldConfig, ZeroGWorld

MODEL = CobotModel()
#: A full inertia tensor: principal axes rotated away from the body axes.
TILTED = CobotModel(inertia=((0.20, 0.01, 0.02), (0.01, 0.10, 0.0), (0.02, 0.0, 0.25)))
LOAD = LoadSpec(size=(0.3, 0.4, 0.5), mass=5.0, com_offset=(0.03, -0.02, 0.04),
                inertia=((0.10, 0.01, 0.02), (0.01, 0.20, 0.0), (0.02, 0.0, 0.27)))


def _scene(seed: int) -> tuple[ZeroGWorld, list[int], np.ndarray]:
    """Robots of both models (random poses and twists) with random rotor commands."""
    rng = np.random.default_rng(seed)
    world = ZeroGWorld(WorldConfig(with_station=False))
    ids = [world.add_robot(m, rng.uniform(-3, 3, 3), random_quaternion(rng, 3.0),
                           0.1 * rng.normal(size=3), 0.5 * rng.normal(size=3))
           for m in (MODEL, TILTED, MODEL, TILTED)]
    u = rng.uniform(-1, 1, (len(ids), 6))
    world.set_rotor_commands_many(ids, u)
    return world, ids, u


def _raw(world: ZeroGWorld, wid: int) -> np.ndarray:
    """pybullet's CoM pose and twist of a body (not the world's frame bookkeeping)."""
    uid, cid = world._bodies[wid].uid, world.client  # noqa: SLF001 - the engine's own state
    (p, q), (v, w) = (pb.getBasePositionAndOrientation(uid, physicsClientId=cid),
                      pb.getBaseVelocity(uid, physicsClientId=cid))
    return np.array(p + q + v + w)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_link_frame_wrench_equals_world_frame_rotation(seed: int) -> None:
    fast, ids, _ = _scene(seed)
    slow, _, _ = _scene(seed)
    cid = slow.client
    for _ in range(240):  # 1 s: any frame mix-up of force, torque or point is O(1)
        fast.step(1)
        slow._apply_world_wrenches(cid, slow._robots)  # noqa: SLF001 - the reference path
        pb.stepSimulation(physicsClientId=cid)
    for wid in ids:
        a, b = _raw(fast, wid), _raw(slow, wid)
        assert np.abs(a - b).max() < 1e-12, (wid, a - b)
        assert np.abs(b[10:13]).max() > 0.1  # the torques did act
    fast.close()
    slow.close()


def test_link_frame_force_accelerates_along_the_rotated_body_axis() -> None:
    with ZeroGWorld(WorldConfig(with_station=False)) as world:
        q = random_quaternion(np.random.default_rng(3), 2.0)
        rid = world.add_robot(TILTED, [0, 0, 0], q)
        force = np.array([1.0, -2.0, 0.5])  # body frame, no torque
        u = TILTED.actuation_inverse @ np.concatenate([force, np.zeros(3)])
        world.set_rotor_commands(rid, u / max(1.0, np.abs(u).max()))
        scale = 1.0 / max(1.0, np.abs(u).max())
        world.step(24)
        st = world.robot_state(rid)
        expected = st.rotation @ force * scale / TILTED.mass * 0.1
        np.testing.assert_allclose(st.linear_velocity, expected, atol=1e-12)
        np.testing.assert_allclose(st.angular_velocity, 0.0, atol=1e-9)


def test_body_states_rows_equal_body_state_bitwise() -> None:
    world, ids, _ = _scene(4)
    rng = np.random.default_rng(5)
    ids += [world.add_load(LOAD, rng.uniform(5, 7, 3), random_quaternion(rng, 3.0),
                           rng.normal(size=3), rng.normal(size=3)) for _ in range(2)]
    world.step(3)
    pos, quat, rot, vel, rate = world.body_states(ids)
    for i, wid in enumerate(ids):
        st = world.body_state(wid)
        for got, want in ((pos[i], st.position), (quat[i], st.quaternion),
                          (vel[i], st.linear_velocity), (rate[i], st.angular_velocity)):
            assert np.array_equal(got, want)
        np.testing.assert_allclose(rot[i], st.rotation, atol=1e-15)
    assert rot.flags.c_contiguous
    with pytest.raises(ValueError, match="unknown robot id"):
        world.body_states(ids, "robot")
    world.close()


def test_restart_is_a_new_world_bitwise() -> None:
    def fly(world: ZeroGWorld) -> list[float]:
        rids = [world.add_robot(MODEL, [1.0 + i, 0.1 * i, 0.0]) for i in range(3)]
        lid = world.add_load(LOAD, [4.0, 0.0, 0.0], angular_velocity_body=[0.1, 0.2, 0.0])
        world.set_rotor_commands_many(rids, np.full((3, 6), 0.3))
        world.step(50)
        return [x for r in rids + [lid] for x in world.body_state(r).as_vector().tolist()]

    reused = ZeroGWorld(WorldConfig(seed=3))
    first = fly(reused)
    client = reused.client
    reused.restart(WorldConfig(seed=3))
    assert reused.client == client and reused.time == 0.0 and reused.robot_ids == []
    again = fly(reused)
    with ZeroGWorld(WorldConfig(seed=3)) as fresh:
        assert again == fly(fresh) == first
    reused.close()


def test_set_rotor_commands_many_names_the_bad_robot() -> None:
    world, ids, u = _scene(6)
    bad = u.copy()
    bad[2, 4] = np.nan
    with pytest.raises(ValueError, match=rf"robot {ids[2]} rotor command u\[4\] is not finite"):
        world.set_rotor_commands_many(ids, bad)
    bad[2, 4] = 1.5
    with pytest.raises(ValueError, match=rf"robot {ids[2]} rotor command u\[4\]=1.5 is outside"):
        world.set_rotor_commands_many(ids, bad)
    with pytest.raises(ValueError, match=r"must have shape \(4, 6\)"):
        world.set_rotor_commands_many(ids, u[:3])
    world.set_rotor_commands_many(ids, u)
    for wid, row in zip(ids, u, strict=True):
        assert np.array_equal(world._bodies[wid].u_cmd, row)  # noqa: SLF001
    world.close()


def test_batched_commands_and_their_substep_plan_equal_single_commands() -> None:
    """One model for every robot: the batched call builds the substep wrench plan.
    A later single-robot command must replace it; the result equals a world whose
    commands were all set one robot at a time, bitwise."""
    rng = np.random.default_rng(8)
    starts = [(rng.uniform(-3, 3, 3), random_quaternion(rng, 3.0)) for _ in range(3)]
    u, change = rng.uniform(-1, 1, (3, 6)), rng.uniform(-1, 1, 6)
    worlds = []
    for batched in (True, False):
        world = ZeroGWorld(WorldConfig(with_station=False))
        ids = [world.add_robot(MODEL, p, q) for p, q in starts]
        if batched:
            world.set_rotor_commands_many(ids, u)
            world.step(3)  # on the batched plan
        else:
            for wid, row in zip(ids, u, strict=True):
                world.set_rotor_commands(wid, row)
            world.step(3)
        world.set_rotor_commands(ids[1], change)  # one robot changes: the plan must too
        world.step(3)
        worlds.append((world, ids))
    (a, ids_a), (b, ids_b) = worlds
    for wa, wb in zip(ids_a, ids_b, strict=True):
        np.testing.assert_array_equal(_raw(a, wa), _raw(b, wb))
    assert np.array_equal(a.rotor_commands(ids_a[1]), change)
    moved = _raw(a, ids_a[1])[7:] - _raw(a, ids_a[0])[7:]
    assert np.abs(moved).max() > 0  # the commands act
    a.close()
    b.close()


def test_several_worlds_at_once_are_each_world() -> None:
    scenes = [_scene(s) for s in (11, 12, 13)]
    worlds, ids = [w for w, _, _ in scenes], [i for _, i, _ in scenes]
    together = read_states(worlds, ids)
    alone = [w.body_states(i) for w, i in zip(worlds, ids, strict=True)]
    for k in range(5):
        assert np.array_equal(together[k], np.concatenate([a[k] for a in alone]))
    rng = np.random.default_rng(4)
    u = rng.uniform(-1, 1, (12, 6))
    set_rotor_commands_worlds(worlds, ids, u)
    plain = [_scene(s)[0] for s in (11, 12, 13)]
    for w, i, rows in zip(plain, ids, np.split(u, 3), strict=True):
        w.set_rotor_commands_many(i, rows)
    for w, p in zip(worlds, plain, strict=True):
        w.step(3)
        p.step(3)
        assert np.array_equal(np.stack([_raw(w, i) for i in w.robot_ids]),
                              np.stack([_raw(p, i) for i in p.robot_ids]))
    bad = u.copy()
    bad[9, 1] = np.inf  # world 2, its second robot
    with pytest.raises(ValueError, match=rf"world 2: robot {ids[2][1]} rotor command u\[1\]"):
        set_rotor_commands_worlds(worlds, ids, bad)
    with pytest.raises(ValueError, match=r"must have shape \(12, 6\)"):
        set_rotor_commands_worlds(worlds, ids, u[:8])
    uid, cid = worlds[1]._bodies[ids[1][3]].uid, worlds[1].client  # noqa: SLF001
    pb.resetBaseVelocity(uid, [0.0, np.nan, 0.0], [0.0, 0.0, 0.0], physicsClientId=cid)
    with pytest.raises(FloatingPointError, match=rf"world 1: body {ids[1][3]} \(robot\) state"):
        read_states(worlds, ids)
    for w in worlds + plain:
        w.close()
