"""Task behaviour: spawns, success and failure conditions, attach / release logic."""

import math

import numpy as np
import pytest

import cobot_envs
from cobot_envs.geometry import matrix_to_quaternion
from cobot_envs.tasks.cargo import load_geometry


def zeros(env) -> dict:
    return {a: np.zeros(6) for a in env.agents}


def move_bodies(env, delta) -> None:
    """Shift every robot and load by ``delta`` at rest (attachments keep their poses)."""
    w = env.world
    for wid in env.task.robot_ids + env.task.load_ids:
        st = w.body_state(wid)
        w.set_body_state(wid, st.position + delta, st.quaternion)


def test_navigation_spawns_separated_poses_in_the_pickup_area() -> None:
    env = cobot_envs.parallel_env("navigation", n_robots=16)
    obs, _ = env.reset(seed=4)
    t = env.task
    for pts in (env.world and np.array([env.world.robot_state(r).position
                                        for r in t.robot_ids]), t.goal_position):
        d = np.linalg.norm(pts[:, None] - pts[None], axis=2) + np.eye(16) * 9
        assert d.min() >= t.config.spacing - 1e-9
        assert np.all(pts[:, 0] > 8.0) and np.all(np.abs(pts[:, 1:]) < 1 - 0.225)
    assert obs["robot_0"].shape == (19 + 11 + 7 * 3 + 1,)
    env.close()


def test_navigation_succeeds_when_all_robots_rest_at_their_goals() -> None:
    env = cobot_envs.parallel_env("navigation", n_robots=3)
    env.reset(seed=1)
    t = env.task
    for rid, p, q in zip(t.robot_ids, t.goal_position, t.goal_quaternion, strict=True):
        env.world.set_body_state(rid, p + [0.02, 0, 0], q)
    obs, rew, term, trunc, info = env.step(zeros(env))
    assert all(term.values()) and info["robot_2"]["success"]
    assert rew["robot_0"] > t.config.success_bonus - 1
    assert info["robot_0"]["at_goal"] == 1.0 and info["robot_0"]["time_to_goal"] > 0


def test_navigation_counts_a_robot_collision() -> None:
    env = cobot_envs.parallel_env("navigation", n_robots=2, terminate_on_collision=True)
    env.reset(seed=0)
    w, (a, b) = env.world, env.task.robot_ids
    pa = w.robot_state(a).position
    w.set_body_state(b, pa + [0.5, 0, 0], linear_velocity=[-0.3, 0, 0])
    for _ in range(30):
        obs, rew, term, trunc, info = env.step(zeros(env))
        if not env.agents:
            break
    assert info["robot_0"]["failure"] == "collision" and info["robot_0"]["robot_collisions"] >= 1
    assert info["robot_0"]["min_separation"] < 0.5


def test_detector_loses_the_load_outside_the_field_of_view() -> None:
    env = cobot_envs.parallel_env("approach", lost_seconds=0.5)
    obs, _ = env.reset(seed=2)
    sl = env.observation_slices
    assert obs["robot_0"][sl["detected"]][0] == 1.0
    rid = env.task.robot_ids[0]
    st = env.world.robot_state(rid)
    # turn the camera (body -Y) away from the load: half a turn about body Z
    from cobot_envs.geometry import quat_from_rotvec
    from cobot_envs.geometry import quat_multiply_rows as quat_mul

    q = quat_mul(st.quaternion, quat_from_rotvec(np.array([0, 0, math.pi])))[0]
    env.world.set_body_state(rid, st.position, q, st.linear_velocity)
    obs, *_ = env.step(zeros(env))
    o = obs["robot_0"]
    assert o[sl["detected"]][0] == 0.0 and not np.any(o[sl["load_position_body"]])
    for _ in range(60):
        obs, rew, term, trunc, info = env.step(zeros(env))
        if not env.agents:
            break
    assert info["robot_0"]["failure"] == "load lost"


def test_detector_range_and_noise() -> None:
    env = cobot_envs.parallel_env("approach", detector={"camera_range": 0.5})
    obs, _ = env.reset(seed=2)
    assert obs["robot_0"][env.observation_slices["detected"]][0] == 0.0  # 0.9 m away
    env = cobot_envs.parallel_env("approach", detector={"position_noise": 0.0,
                                                        "attitude_noise": 0.0,
                                                        "velocity_noise": 0.0})
    obs, _ = env.reset(seed=2)
    t, w = env.task, env.world
    r, load = w.robot_state(t.robot_ids[0]), w.load_state(t.load_ids[0])
    rel = r.rotation.T @ (load.position - r.position)
    np.testing.assert_allclose(obs["robot_0"][env.observation_slices["load_position_body"]], rel,
                               atol=1e-6)


def _contact_pose(env, gap: float) -> None:
    t, w = env.task, env.world
    load = w.load_state(t.load_ids[0])
    for i, rid in enumerate(t.robot_ids):
        arm = load.rotation @ t.scene.points_box[i]  # the grasp point and its velocity
        point = load.position + arm
        v = load.linear_velocity + np.cross(load.rotation @ load.angular_velocity, arm)
        n = load.rotation @ t.scene.normals_box[i]
        rot = load_geometry.facing_rotation(n)
        w.set_body_state(rid, point + n * (gap + t.model.radius), matrix_to_quaternion(rot), v)


def test_grasp_attaches_within_tolerance() -> None:
    env = cobot_envs.parallel_env("grasp", n_robots=2)
    env.reset(seed=0)
    _contact_pose(env, 0.01)
    obs, rew, term, trunc, info = env.step(zeros(env))
    assert all(term.values()) and info["robot_0"]["success"]
    assert len(env.world.attachments) == 2 and info["robot_1"]["attached"] == 1.0


def test_grasp_hard_contact_pushes_the_load_away() -> None:
    env = cobot_envs.parallel_env("grasp")
    env.reset(seed=0)
    t, w = env.task, env.world
    _contact_pose(env, 0.06)
    st = w.robot_state(t.robot_ids[0])
    w.set_body_state(t.robot_ids[0], st.position, st.quaternion,
                     st.linear_velocity - 0.5 * (st.rotation @ [0, 1.0, 0]))  # ram at 0.5 m/s
    for _ in range(20):
        obs, rew, term, trunc, info = env.step(zeros(env))
        if not env.agents:
            break
    assert info["robot_0"]["failure"] == "pushed the load away"
    assert info["robot_0"]["contact_impulse_before_grasp"] > t.config.max_contact_impulse


def test_transport_formation_is_rigid_and_wall_contact_fails() -> None:
    env = cobot_envs.parallel_env("transport", n_robots=2)
    obs, _ = env.reset(seed=0)
    t, w = env.task, env.world
    assert len(w.attachments) == 2
    sl = env.observation_slices
    assert obs["robot_0"][sl["attached_count"]][0] == 2.0
    lever = [w.robot_state(r).position - w.load_state(t.load_ids[0]).position
             for r in t.robot_ids]
    move_bodies(env, np.array([0, 0.5, 0]))  # 0.1 m from the port rack
    push = {}
    for a, o in obs.items():
        c1, c2 = o[sl["attitude"]][:3], o[sl["attitude"]][3:]
        rot = np.column_stack([c1, c2, np.cross(c1, c2)])
        push[a] = np.concatenate([rot.T @ [0, 1.0, 0], np.zeros(3)])
    for _ in range(240):
        obs, rew, term, trunc, info = env.step(push)
        if not env.agents:
            break
    assert info["robot_0"]["failure"] == "wall contact"
    after = [w.robot_state(r).position - w.load_state(t.load_ids[0]).position
             for r in t.robot_ids]
    np.testing.assert_allclose(after, lever, atol=0.01)


def test_placement_releases_in_the_slot_and_checks_clearance() -> None:
    env = cobot_envs.parallel_env("placement", hold_seconds=0.0)
    env.reset(seed=3)
    t, w = env.task, env.world
    load = w.load_state(t.load_ids[0])
    move_bodies(env, t.target_position - load.position)
    obs, rew, term, trunc, info = env.step(zeros(env))
    assert info["robot_0"]["released"] == 1.0 and not w.attachments
    assert not any(term.values())  # robots still touching-close: not clear yet
    assert obs["robot_0"][env.observation_slices["attached"]][0] == 0.0
    for rid in t.robot_ids:  # move the robots away, the load stays
        st = w.robot_state(rid)
        away = np.sign(st.position[0] - t.target_position[0])
        w.set_body_state(rid, st.position + [away * 0.3, -0.1, 0], st.quaternion)
    obs, rew, term, trunc, info = env.step(zeros(env))
    assert all(term.values()) and info["robot_0"]["success"], info["robot_0"]["failure"]


def test_unload_layout_and_phases() -> None:
    env = cobot_envs.parallel_env("unload", n_robots=4, n_loads=3)
    obs, _ = env.reset(seed=5)
    t = env.task
    picks = np.array([j.pick for j in t.jobs])
    assert len(set(picks[:, 0])) == 3 and np.all(np.sign(picks[:-1, 1]) != np.sign(picks[1:, 1]))
    slots = np.array([j.slot for j in t.jobs])
    assert np.all(slots[:, 0] < 8) and np.all(np.diff(slots[:, 0]) > 2)  # aft-most first
    sl = env.observation_slices
    assert obs["robot_0"][sl["phase"]].tolist() == [0, 1, 0, 0, 0, 0]  # approach
    assert obs["robot_3"][sl["phase"]].tolist() == [1, 0, 0, 0, 0, 0]  # parked
    assert obs["robot_0"][sl["hatch_granted"]][0] == 1.0
    assert env.config.max_seconds == 3 * env.config.seconds_per_load
    with pytest.raises(ValueError, match="n_loads"):
        cobot_envs.parallel_env("unload", n_loads=0)


def test_reward_weights_shape_the_reward_exactly() -> None:
    """precision_weight (approach) and separation_weight (navigation) add their documented
    terms and nothing else: the same seeded rollout, reward difference = the term."""

    def rollout(task: str, chase: bool = False, **config: object) -> tuple[np.ndarray, list]:
        env = cobot_envs.parallel_env(task, **config)
        obs, _ = env.reset(seed=4)
        rng = np.random.default_rng(0)
        rewards, frames = [], []
        for _ in range(30):
            act = {a: rng.uniform(-1, 1, 6) for a in env.agents}
            if chase:  # robot_0 flies at its nearest neighbour, the others hold
                nb = obs["robot_0"][env.observation_slices["neighbors"]]
                act = {a: np.zeros(6) for a in env.agents}
                act["robot_0"] = np.r_[np.clip(nb[:3], -1, 1), 0, 0, 0]
            obs, rew, *_ = env.step(act)
            rewards.append(rew["robot_0"])
            frames.append(env._frame)  # noqa: SLF001 - the scored frame
        env.close()
        return np.array(rewards), frames

    base, frames = rollout("approach")
    shaped, _ = rollout("approach", precision_weight=2.0, precision_scale=0.5)
    env = cobot_envs.parallel_env("approach")
    env.reset(seed=4)
    task = env.task
    errs = [load_geometry.grasp_errors(f.robots, task.model, f.loads[0], task.scene.points_box,
                               task.scene.normals_box, 0.1)[0][0] for f in frames]
    seen = np.array([load_geometry.visible(f.robots, task.model, f.loads[0].position,
                                   task.detector)[0] for f in frames], dtype=float)
    env.close()
    pot = 2.0 * np.exp(-np.array(errs) / 0.5)
    want = np.diff(np.concatenate([[pot[0]], pot]))  # first step: no previous error
    np.testing.assert_allclose(shaped - base, want, atol=1e-9)
    assert np.abs(want).max() > 1e-4  # the term is really there
    blind, _ = rollout("approach", view_reward=0.0)
    np.testing.assert_allclose(base - blind, 0.01 * seen, atol=1e-12)
    assert seen.any()

    nav = {"n_robots": 4, "action_mode": "setpoint", "control_hz": 10, "tracker_hz": 10}
    n1, frames = rollout("navigation", chase=True, **nav)
    n2, _ = rollout("navigation", chase=True, separation_weight=3.1, **nav)
    nearest = np.array([f.robots.distances()[0].min() for f in frames])
    hinge = np.square(np.maximum(0.0, 1.0 - nearest / 0.6))
    np.testing.assert_allclose(n1 - n2, 3.0 * hinge, atol=1e-9)
    assert hinge.max() > 0.05  # robot_0 really came inside the safe separation


def test_former_literal_weights_are_config_fields() -> None:
    """The weights that were literals (approach 0.2, transport 0.5, navigation's wall 0.1,
    grasp's impulse 10) are fields: changing one moves the reward by exactly its term."""
    def rollout(task: str, seed: int = 3, **config: object) -> tuple[np.ndarray, list]:
        env = cobot_envs.parallel_env(task, **config)
        env.reset(seed=seed)
        rng = np.random.default_rng(1)
        rewards, frames = [], []
        for _ in range(25):
            if not env.agents:
                break
            _, rew, *_ = env.step({a: rng.uniform(-1, 1, 6) for a in env.agents})
            rewards.append(rew["robot_0"])
            frames.append(env._frame)  # noqa: SLF001 - the scored frame
        env.close()
        return np.array(rewards), frames

    nav = {"n_robots": 2, "margin": 0.0}  # robot_0 comes within 2 wall_clearance of a wall
    base, frames = rollout("navigation", 5, **nav)
    more, _ = rollout("navigation", 5, wall_weight=2.1, **nav)
    env = cobot_envs.parallel_env("navigation", **nav)
    task = env.task
    gap = np.array([task.walls.nearest(f.robots.position)[1][0] for f in frames]) - \
        task.model.radius
    env.close()
    hinge = np.square(np.maximum(0.0, 1.0 - gap / (2 * task.config.wall_clearance)))
    np.testing.assert_allclose(base - more, 2.0 * hinge, atol=1e-9)
    assert hinge.max() > 0.01
    base, _ = rollout("transport", n_robots=1)
    flat, _ = rollout("transport", n_robots=1, attitude_weight=0.0)
    assert np.abs(base - flat).max() > 0  # the attitude progress term is there
    for task_name, field in (("approach", "angle_weight"), ("grasp", "impulse_weight"),
                             ("placement", "release_bonus"), ("unload", "stow_bonus")):
        with pytest.raises(ValueError, match=field):
            cobot_envs.parallel_env(task_name, **{field: -1.0})
