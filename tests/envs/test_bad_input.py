"""Bad actions, bad configs, misuse of the episode, and the numerical guard."""

import math

import numpy as np
import pybullet as pb
import pytest

import cobot_envs


@pytest.fixture()
def env():
    e = cobot_envs.parallel_env("navigation", n_robots=2)
    e.reset(seed=0)
    yield e
    e.close()


def zeros(env) -> dict:
    return {a: np.zeros(6) for a in env.agents}


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_action_names_the_agent(env, bad: float) -> None:
    acts = zeros(env)
    acts["robot_1"][2] = bad
    with pytest.raises(ValueError, match=r"robot_1.*not finite at index 2"):
        env.step(acts)


def test_wrong_shape_gives_the_expected_shape(env) -> None:
    acts = zeros(env)
    acts["robot_0"] = np.zeros(5)
    with pytest.raises(ValueError, match=r"robot_0.*shape \(5,\), expected \(6,\)"):
        env.step(acts)
    acts["robot_0"] = "fast"
    with pytest.raises(ValueError, match="robot_0.*6 numbers"):
        env.step(acts)


def test_unknown_and_missing_agents_list_the_agents(env) -> None:
    acts = zeros(env)
    acts["robot_7"] = np.zeros(6)
    with pytest.raises(ValueError, match=r"robot_7.*live agents are \['robot_0', 'robot_1'\]"):
        env.step(acts)
    with pytest.raises(ValueError, match=r"missing actions for agent\(s\) \['robot_1'\]"):
        env.step({"robot_0": np.zeros(6)})
    with pytest.raises(ValueError, match="must be a dict"):
        env.step(np.zeros((2, 6)))


def test_out_of_box_actions_are_clipped(env) -> None:
    a = env.step({"robot_0": np.full(6, 50.0), "robot_1": np.zeros(6)})
    assert all(np.all(np.isfinite(o)) for o in a[0].values())


def test_step_before_reset_and_after_the_end_raise() -> None:
    env = cobot_envs.parallel_env("grasp", max_seconds=0.05)
    with pytest.raises(RuntimeError, match="before reset"):
        env.step({"robot_0": np.zeros(6)})
    env.reset(seed=0)
    while env.agents:
        _, _, _, trunc, info = env.step({"robot_0": np.zeros(6)})
    assert trunc["robot_0"] and info["robot_0"]["truncation_reason"] == "time_limit"
    with pytest.raises(RuntimeError, match="after the episode ended"):
        env.step({"robot_0": np.zeros(6)})
    env.close()


@pytest.mark.parametrize(("task", "config", "field"), [
    ("navigation", {"n_robots": 0}, "n_robots"),
    ("navigation", {"n_robots": 17}, "n_robots"),
    ("navigation", {"n_robots": 13, "spacing": 1.2}, "n_robots"),  # more than the module holds
    ("approach", {"n_robots": 3}, "n_robots"),
    ("transport", {"n_robots": 3, "route": "hatch"}, "n_robots"),
    ("navigation", {"position_noise": -0.1}, "position_noise"),
    ("navigation", {"actuator_noise": -1}, "actuator_noise"),
    ("navigation", {"control_hz": 70}, "control_hz"),
    ("navigation", {"action_mode": "thrust"}, "action_mode"),
    ("navigation", {"n_robots": 2.5}, "n_robots"),
    ("approach", {"detector": {"camera_fov": -1.0}}, "camera_fov"),
    ("approach", {"detector": {"zoom": 2}}, "zoom"),
    ("unload", {"n_loads": 4}, "n_loads"),
    ("navigation", {"speed": 3}, "speed"),
])
def test_invalid_config_raises_naming_the_field(task: str, config: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        cobot_envs.parallel_env(task, **config)


def test_unknown_task_lists_the_tasks() -> None:
    with pytest.raises(ValueError, match="registered tasks"):
        cobot_envs.parallel_env("docking")


def test_blow_up_truncates_with_reason_and_finite_observations(env) -> None:
    rid = env.task.robot_ids[0]
    st = env.world.robot_state(rid)
    env.world.set_body_state(rid, st.position, st.quaternion, [500.0, 0, 0])
    obs, rew, term, trunc, info = env.step(zeros(env))
    assert all(trunc.values()) and not any(term.values())
    assert info["robot_0"]["truncation_reason"].startswith("numerical_blowup")
    assert all(np.all(np.isfinite(o)) for o in obs.values())
    assert env.agents == []


def test_non_finite_world_state_truncates(env) -> None:
    rid = env.task.robot_ids[1]  # a NaN velocity in pybullet: the step's read finds it
    pb.resetBaseVelocity(env.world.body_uid(rid), [math.nan, 0.0, 0.0], [0.0, 0.0, 0.0],
                         physicsClientId=env.world.client)
    obs, _, _, trunc, info = env.step(zeros(env))
    reason = info["robot_1"]["truncation_reason"]
    assert trunc["robot_1"] and "not finite" in reason and f"body {rid} (robot)" in reason
    assert all(np.all(np.isfinite(o)) for o in obs.values())
    assert env.agents == []


def test_human_mode_is_refused_without_display(monkeypatch) -> None:
    from cobot_envs.envs.parallel import render_modes

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert render_modes() == ["rgb_array"]
    with pytest.raises(ValueError, match="render_mode"):
        cobot_envs.parallel_env("navigation", render_mode="video")
    env = cobot_envs.parallel_env("navigation", render_mode="human")
    env.reset(seed=0)
    with pytest.raises(RuntimeError, match="needs a display"):
        env.render()
    env.close()


def test_blow_up_repeats_the_last_observation_whatever_the_caller_did_to_it(env) -> None:
    """Each agent's observation is a row of a fresh array; a caller writing into it
    changes neither the other agents' rows nor what a blow-up repeats."""
    obs, *_ = env.step(zeros(env))
    before = {a: o.copy() for a, o in obs.items()}
    obs["robot_0"][:] = 123.0  # the caller normalises in place
    assert np.array_equal(obs["robot_1"], before["robot_1"])
    rid = env.task.robot_ids[0]
    st = env.world.robot_state(rid)
    env.world.set_body_state(rid, st.position, st.quaternion, [500.0, 0, 0])
    again, _, _, trunc, _ = env.step(zeros(env))
    assert all(trunc.values())
    for a in before:
        assert np.array_equal(again[a], before[a])


@pytest.mark.parametrize("seed", [-1, -(2**40), 1.5, "3", True])
def test_bad_seed_names_seed(seed) -> None:
    env = cobot_envs.parallel_env("navigation")
    with pytest.raises(ValueError, match=r"seed must be an integer >= 0"):
        env.reset(seed=seed)
    single = cobot_envs.single_env("navigation")
    with pytest.raises(ValueError, match=r"seed must be an integer >= 0"):
        single.reset(seed=seed)
    env.close()
    single.close()


@pytest.mark.parametrize("bad", [np.array(["1.5"] * 6), ["1.5"] * 6, [None] * 6,
                                 np.array([object()] * 6)])
def test_non_numeric_actions_are_refused_naming_the_agent(env, bad) -> None:
    acts = zeros(env)
    acts["robot_1"] = bad
    with pytest.raises(ValueError, match=r"robot_1.*must be 6 numbers"):
        env.step(acts)


@pytest.mark.parametrize("field", ["safe_separation", "wall_clearance"])
def test_zero_clearances_run_without_their_penalty(field: str) -> None:
    env = cobot_envs.parallel_env("navigation", **{field: 0.0})
    env.reset(seed=0)
    for _ in range(5):
        _, rewards, *_ = env.step({a: np.full(6, 0.3) for a in env.agents})
    assert all(np.isfinite(list(rewards.values())))
    env.close()
