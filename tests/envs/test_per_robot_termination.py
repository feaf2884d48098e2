"""Per-robot termination (``NavigationConfig.finish_at_goal``): robots finish at different
steps, each terminates once, leaves ``agents`` and is held where it finished."""

import pickle

import numpy as np
import pytest

import cobot_envs
from agents.policies.registry import make_scripted


def _fly(mode: str, seed: int = 3, **extra):
    env = cobot_envs.parallel_env("navigation", n_robots=4, finish_at_goal=True, action_mode=mode,
                                  control_hz=20, tracker_hz=20, **extra)
    policy = make_scripted("navigation", env)
    obs, _ = env.reset(seed=seed)
    policy.reset()
    finished_at: dict[str, int] = {}
    parked: dict[str, float] = {}
    drift = 0.0
    step = 0
    last_infos: dict = {}
    while env.agents:
        stepping = list(env.agents)
        act = policy.act_all(obs)
        obs, rew, term, trunc, infos = env.step({a: act[a] for a in stepping})
        step += 1
        # the PettingZoo contract: every dict holds exactly the agents of this step
        for d in (obs, rew, term, trunc, infos):
            assert sorted(d) == sorted(stepping)
        assert all(np.isfinite(v) for v in rew.values())
        for a in stepping:
            if term[a]:
                assert a not in finished_at, f"{a} terminated twice"
                finished_at[a] = step
        assert env.agents == [a for a in stepping if not (term[a] or trunc[a])]
        pos = env.world.body_states(env.task.robot_ids)[0]
        goals = env.task.goal_position
        for a in parked:  # distance of each parked robot from its goal, after parking
            i = env.possible_agents.index(a)
            parked[a] = float(np.linalg.norm(pos[i] - goals[i]))
            drift = max(drift, parked[a])
        for a in stepping:
            if term[a] and env.agents:
                parked[a] = np.nan
        last_infos = infos
    return env, finished_at, drift, last_infos, step, parked


def test_robots_finish_alone_and_stay_parked() -> None:
    env, finished_at, drift, infos, steps, parked = _fly("velocity")
    assert sorted(finished_at) == env.possible_agents          # every robot finished once
    assert len(set(finished_at.values())) > 1                  # not all on the same step
    assert steps == max(finished_at.values()) < env.max_steps  # the last one ends the episode
    assert all(i["success"] for i in infos.values())
    assert env.task.finished.all()
    # held at the goal: within the goal tolerance all along, and brought onto it
    assert drift < env.config.goal_tolerance, f"a parked robot strayed {drift:.3f} m"
    settled = [a for a in parked if steps - finished_at[a] >= 40]  # parked for 2 s or more
    assert len(parked) == 3 and settled and max(parked[a] for a in settled) < 0.01, parked


def test_parking_holds_in_wrench_mode_too() -> None:
    env = cobot_envs.parallel_env("navigation", n_robots=2, finish_at_goal=True,
                                  action_mode="wrench")
    env.reset(seed=0)
    i = 0
    start = env.world.body_states(env.task.robot_ids)[0][i].copy()
    env.parking.park(i, start, env.frame.measured.quaternion[i])
    push = np.array([1.0, 0, 0, 0, 0, 0], np.float32)  # full force: 2 s of it would fly off
    for _ in range(120):  # 2 s; the parked robot's commanded wrench is replaced by its tracker
        env.step({a: push for a in env.agents})
    pos = env.world.body_states(env.task.robot_ids)[0][i]
    assert np.linalg.norm(pos - start) < 0.01


def test_default_navigation_has_no_per_robot_termination() -> None:
    env = cobot_envs.parallel_env("navigation", n_robots=2)
    env.reset(seed=0)
    out = env.task.score_step(env.world, env.frame)
    assert out.finished is None
    env.close()


def test_actions_for_a_finished_agent_are_refused() -> None:
    env, finished_at, *_ = _fly("velocity")
    env.reset(seed=3)
    env.agents = env.agents[1:]  # as after robot_0 finished
    with pytest.raises(ValueError, match=r"unknown or finished agent\(s\) \['robot_0'\]"):
        env.step({a: np.zeros(6) for a in env.possible_agents})


def test_pickled_env_keeps_the_option_and_parks_nothing() -> None:
    env = cobot_envs.parallel_env("navigation", n_robots=2, finish_at_goal=True)
    env.reset(seed=0)
    env.parking.park(0, *env.task.park_pose(0, env.frame))
    copy = pickle.loads(pickle.dumps(env))
    assert copy.config.finish_at_goal and copy.parking.rows == []
    copy.reset(seed=0)
    assert copy.parking.rows == [] and copy.agents == copy.possible_agents


def test_shared_policy_vec_env_sees_each_finisher_done_once() -> None:
    pytest.importorskip("stable_baselines3")
    from baselines.train.shared_vec_env import SharedPolicyVecEnv

    def make():
        return cobot_envs.parallel_env("navigation", n_robots=4, finish_at_goal=True,
                                       action_mode="velocity", control_hz=20, tracker_hz=20)

    vec = SharedPolicyVecEnv(make, 1, seed=3)
    obs = vec.reset()
    policy = make_scripted("navigation", vec.envs[0])
    policy.reset()
    dones, standby, arrived = np.zeros(4, int), np.zeros(4, int), np.zeros(4, int)
    for _ in range(400):
        env = vec.envs[0]
        live = {a: obs[i] for i, a in enumerate(vec.agents) if a in env.agents}
        act = policy.act_all(live)
        actions = np.stack([act.get(a, np.zeros(6)) for a in vec.agents])
        obs, rew, done, infos = vec.step(actions)
        for s, info in enumerate(infos):
            if done[s] and info.get("standby"):
                standby[s] += 1
                assert rew[s] == 0.0 and not info["terminal_observation"].any()
            elif done[s]:
                dones[s] += 1
                arrived[s] += info["arrived"]
        if (dones == 1).all():
            break
    assert (dones == 1).all() and (arrived == 1).all(), (dones, arrived)
    # the robots that finished first end their stand-by segment with the env, the last none
    assert standby.sum() >= 1 and standby.max() == 1 and (standby[dones == 1] <= 1).all()


def test_the_evaluator_scores_an_episode_with_robots_finishing_alone() -> None:
    from baselines.evaluate.episode import run_episode

    env = cobot_envs.parallel_env("navigation", n_robots=4, finish_at_goal=True,
                                  action_mode="velocity", control_hz=20, tracker_hz=20)
    result = run_episode(env, make_scripted("navigation", env), 3, "navigation")
    assert result.success and result.units_done == 1
    assert result.steps < env.max_steps


def test_train_final_check_counts_the_team_not_each_finisher() -> None:
    pytest.importorskip("stable_baselines3")
    from baselines.train.sb3 import evaluate_success

    env_config = {"n_robots": 4, "finish_at_goal": True, "action_mode": "velocity",
                  "control_hz": 20, "tracker_hz": 20}
    env = cobot_envs.parallel_env("navigation", **env_config)
    # the scripted policy wins seed 3 (robots finishing at different steps): 1.0, not 0.25
    assert evaluate_success("navigation", env_config, make_scripted("navigation", env), 1,
                            seed=3) == 1.0
