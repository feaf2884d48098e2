"""Conformance over every registered task: PettingZoo's and Gymnasium's checkers
(:mod:`cobot_envs.envs.conformance`, on each spec's ``small_config``), action modes,
vector envs, pickling."""

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, render_test

import cobot_envs
from cobot_envs import registry
from cobot_envs.envs import conformance
from cobot_envs.envs.actions import ACTION_MODE_CLASSES
from cobot_envs.envs.conformance import make, small
from cobot_envs.tasks.base import ACTION_MODES

TASKS = list(registry.TASKS)


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield


def test_registry_lists_the_six_tasks_and_gym_ids() -> None:
    assert TASKS == ["navigation", "approach", "grasp", "transport", "placement", "unload"]
    ids = [s.gym_id for s in registry.TASKS.values()]
    assert ids == ["cobot/Navigation-v0", "cobot/Approach-v0", "cobot/Grasp-v0",
                   "cobot/Transport-v0", "cobot/Placement-v0", "cobot/Unload-v0"]
    for gid in ids:
        assert gid in gym.envs.registry


@pytest.mark.parametrize("task", TASKS)
def test_parallel_api(task: str) -> None:
    conformance.check_parallel_api(task)


@pytest.mark.parametrize("task", TASKS)
def test_aec_api(task: str) -> None:
    conformance.check_aec_api(task)


@pytest.mark.parametrize("task", TASKS)
def test_parallel_seed(task: str) -> None:
    conformance.check_parallel_seed(task)


@pytest.mark.parametrize("task", TASKS)
def test_seeded_rollouts_are_bitwise_equal(task: str) -> None:
    conformance.check_determinism(task, steps=20)


def test_every_config_mode_has_a_plug_in() -> None:
    assert tuple(ACTION_MODE_CLASSES) == ACTION_MODES
    with pytest.raises(ValueError, match="action_mode must be one of"):
        make("navigation", action_mode="thrust")


@pytest.mark.parametrize("task", TASKS)
def test_render_rgb_array(task: str) -> None:
    def env_fn(render_mode=None):
        env = cobot_envs.aec_env(task, render_mode=render_mode,
                                 **small(task, render_width=64, render_height=48))
        return env

    def not_blank(frame: np.ndarray) -> bool:
        return frame.shape == (48, 64, 3) and frame.std() > 1.0

    render_test(env_fn, custom_tests={"rgb_array": not_blank})


@pytest.mark.parametrize("task", TASKS)
def test_gymnasium_check_env(task: str) -> None:
    conformance.check_gymnasium(task, render_width=32, render_height=24)


@pytest.mark.slow
@pytest.mark.parametrize("mode", ACTION_MODES)
@pytest.mark.parametrize("task", TASKS)
def test_every_action_mode_runs(task: str, mode: str) -> None:
    parallel_api_test(make(task, action_mode=mode), num_cycles=4)
    env = make(task, action_mode=mode)
    obs, _ = env.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(4):
        obs, rew, term, trunc, info = env.step(
            {a: rng.uniform(-1, 1, 6).astype(np.float32) for a in env.agents})
        for o in obs.values():
            assert env.observation_space(env.possible_agents[0]).contains(o)
    env.close()


def test_setpoint_action_moves_the_robot_by_the_increment() -> None:
    env = cobot_envs.parallel_env("navigation", n_robots=1, action_mode="setpoint",
                                  setpoint_position_scale=0.5)
    obs, _ = env.reset(seed=0)
    sl = env.observation_slices
    p0 = obs["robot_0"][sl["position"]].astype(float)
    for _ in range(6 * 60):  # hold "0.5 m along +x" from the current pose... 6 s
        obs, *_ = env.step({"robot_0": np.array([0.2, 0, 0, 0, 0, 0], np.float32)})
    v = obs["robot_0"][sl["velocity"]]
    # an offset e makes the PD settle at v = (k_x / k_v) e = 0.6 * 0.1 m = 0.06 m/s along x
    np.testing.assert_allclose(v, [0.06, 0, 0], atol=0.01)
    assert obs["robot_0"][sl["position"]][0] - p0[0] > 0.25


def test_state_space_and_state() -> None:
    env = make("transport")
    env.reset(seed=0)
    s = env.state()
    assert s.shape == env.state_space.shape == (13 * 3,)
    assert s.dtype == np.float32 and np.all(np.isfinite(s))


def test_gymnasium_vector_env_runs() -> None:
    envs = gym.vector.SyncVectorEnv([lambda: gym.make("cobot/Grasp-v0") for _ in range(2)])
    obs, _ = envs.reset(seed=[1, 2])
    assert obs.shape == (2, envs.single_observation_space.shape[0])
    for _ in range(3):
        obs, rew, term, trunc, info = envs.step(envs.action_space.sample())
    assert np.all(np.isfinite(obs))
    envs.close()


def test_sb3_check_env_when_installed() -> None:
    sb3 = pytest.importorskip("stable_baselines3.common.env_checker")
    sb3.check_env(gym.make("cobot/Navigation-v0").unwrapped)


def test_supersuit_vector_env_when_installed() -> None:
    ss = pytest.importorskip("supersuit")
    vec = ss.pettingzoo_env_to_vec_env_v1(make("navigation", n_robots=2))
    vec = ss.concat_vec_envs_v1(vec, 1, num_cpus=0, base_class="gymnasium")
    vec.reset(seed=0)
    obs, *_ = vec.step(np.zeros((2, 6), np.float32))
    assert obs.shape[0] == 2


@pytest.mark.parametrize("task", ["navigation", "transport"])
def test_pickle_round_trip(task: str) -> None:
    env = make(task)
    fresh = pickle.loads(pickle.dumps(env))
    env.reset(seed=5)
    env.step({a: np.zeros(6) for a in env.agents})
    started = pickle.loads(pickle.dumps(env))  # a running env pickles its config and task
    a, _ = env.reset(seed=11)
    b, _ = fresh.reset(seed=11)
    c, _ = started.reset(seed=11)
    for agent in a:
        assert a[agent].tobytes() == b[agent].tobytes() == c[agent].tobytes()
    single = gym.make("cobot/Approach-v0").unwrapped
    copy = pickle.loads(pickle.dumps(single))
    assert single.reset(seed=2)[0].tobytes() == copy.reset(seed=2)[0].tobytes()
    for e in (env, fresh, started, single, copy):
        e.close()


def test_versioned_modules_and_docstrings() -> None:
    from cobot_envs import navigation_v0, unload_v0

    env = navigation_v0.parallel_env(n_robots=2)
    assert type(env).__name__ == "NavigationParallelEnv"
    for section in ("Action Space", "Observation Space", "Rewards", "Starting State",
                    "Episode End", "Arguments"):
        for task in TASKS:
            assert f"## {section}" in registry.env_class(task).__doc__
    aec = unload_v0.env(n_loads=1)
    aec.reset(seed=0)
    assert aec.agent_selection == "robot_0"
    assert navigation_v0.raw_env is registry.env_class("navigation")
    env.close()
    aec.close()


def test_observation_slices_cover_the_vector() -> None:
    for task in TASKS:
        env = make(task)
        sl = env.observation_slices
        size = env.observation_space("robot_0").shape[0]
        covered = np.zeros(size, int)
        for s in sl.values():
            covered[s] += 1
        assert np.all(covered == 1), task
        env.close()


@pytest.mark.parametrize("camera", ["rgb", "depth"])
def test_camera_observations(camera: str) -> None:
    env = make("approach", camera=camera, camera_width=32, camera_height=24, camera_markers=False)
    parallel_api_test(env, num_cycles=3)
    obs, _ = env.reset(seed=2)
    o = obs["robot_0"]
    assert env.observation_space("robot_0").contains(o)
    img = o["camera"]
    if camera == "rgb":
        assert img.shape == (24, 32, 3) and img.dtype == np.uint8 and img.std() > 1
    else:  # the load ahead is nearer than the far wall
        assert img.shape == (24, 32, 1) and 0.1 < img.min() < img.max() <= 5.0
    from agents.policies.registry import make_scripted

    act, _ = make_scripted("approach", env).predict(obs)
    assert act["robot_0"].shape == (6,)
    env.close()


@pytest.mark.slow
@pytest.mark.parametrize("config", conformance.CAMERA_CONFIGS,
                         ids=lambda c: f"{c['camera']}-{c.get('load_detector', 'abstract')}")
def test_camera_configs_pass_the_conformance_suite(config: dict) -> None:
    """PettingZoo (parallel, AEC, seed), Gymnasium and determinism with cameras on."""
    pytest.importorskip("cv2")  # the markers drawn on the loads
    conformance.check_task("approach", **config)


def test_human_viewer_mirrors_the_world(monkeypatch) -> None:
    """The GUI mirror, exercised on a DIRECT client (no display here)."""
    import pybullet as pb

    from cobot_envs.world import render

    monkeypatch.setattr(render, "display_available", lambda: True)
    monkeypatch.setattr(render.pb, "GUI", pb.DIRECT)
    env = make("transport", render_mode="human")
    env.reset(seed=0)
    env.step({a: np.zeros(6) for a in env.agents})
    assert env.render() is None
    viewer = env._viewer
    src = env.world.client
    assert pb.getNumBodies(physicsClientId=viewer.gui) == pb.getNumBodies(physicsClientId=src)
    lid = env.world._bodies[env.task.load_ids[0]].uid  # noqa: SLF001 - compare the same body
    pos, _ = pb.getBasePositionAndOrientation(lid, physicsClientId=src)
    mirrored, _ = pb.getBasePositionAndOrientation(viewer._mirror[lid], physicsClientId=viewer.gui)
    np.testing.assert_allclose(mirrored, pos, atol=1e-9)
    env.reset(seed=1)  # rebuilt world: the mirror rebuilds too
    env.render()
    assert pb.getNumBodies(physicsClientId=viewer.gui) == pb.getNumBodies(
        physicsClientId=env.world.client)
    gui = viewer.gui
    env.close()
    assert not pb.getConnectionInfo(physicsClientId=gui)["isConnected"]


def test_record_video_wrapper_when_moviepy_is_installed(tmp_path) -> None:
    pytest.importorskip("moviepy")
    from gymnasium.wrappers import RecordVideo

    env = RecordVideo(gym.make("cobot/Grasp-v0", render_mode="rgb_array", max_seconds=0.5),
                      str(tmp_path), episode_trigger=lambda k: True)
    env.reset(seed=0)
    while True:
        *_, term, trunc, _ = env.step(env.action_space.sample())
        if term or trunc:
            break
    env.close()
    assert list(tmp_path.glob("*.mp4"))


def test_rotor_failure_is_injected_and_reported() -> None:
    env = make("navigation", n_robots=2, max_seconds=1.0, rotor_failure_probability=1.0,
               rotor_failure_value=0.5, action_mode="rotor")
    env.reset(seed=3)
    robot, rotor, at = env._failure_plan
    seen = False
    while env.agents:
        t_before = env.world.time
        _, _, _, _, info = env.step({a: np.full(6, -0.2) for a in env.agents})
        flag = info[f"robot_{robot}"]["rotor_failure"]
        assert flag == (t_before >= at)
        if flag:
            seen = True
            u = env.world.rotor_commands(env.task.robot_ids[robot])
            assert u[rotor] == 0.5 and np.all(np.delete(u, rotor) == -0.2)
    assert seen and 0.0 <= at <= 1.0
    env.close()


def test_infos_carry_a_task_s_own_cost_components() -> None:
    """A task adding a cost component beyond the safety monitor's: ``info`` has it and
    ``cost`` sums every component (the adapter's general path, not the monitor's
    ready columns)."""
    env = make("navigation", n_robots=2)
    env.reset(seed=4)
    score_step = env.task.score_step

    def with_extra(world, frame):  # noqa: ANN001, ANN202 - a test double
        out = score_step(world, frame)
        out.costs = {**out.costs, "cost_extra": np.array([0.25, 0.5])}
        return out

    env.task.score_step = with_extra
    _, _, _, _, infos = env.step({a: np.zeros(6) for a in env.agents})
    for i, agent in enumerate(env.possible_agents):
        info = infos[agent]
        assert info["cost_extra"] == [0.25, 0.5][i]
        parts = [info[k] for k in ("cost_collision", "cost_separation", "cost_clearance",
                                   "cost_extra")]
        assert info["cost"] == pytest.approx(sum(parts)) and info["cost"] >= 0.25
        assert isinstance(info["agent_collisions"], int) and info["rotor_failure"] is False
        assert info["agent_energy"] == pytest.approx(env.task.safety.energy[i])
    env.close()


def test_infos_carry_the_safety_monitor_s_columns() -> None:
    """The monitor's own cost components: each agent's info holds its column of the
    monitor's table under the names of ``INFO_COLUMNS`` (the adapter unpacks it)."""
    from cobot_envs.tasks.safety import INFO_COLUMNS

    env = make("navigation", n_robots=3, wall_clearance=0.9)  # clearance costs on
    env.reset(seed=5)
    _, _, _, _, infos = env.step({a: np.zeros(6) for a in env.agents})
    table = env.task.safety.table
    assert table[2].sum() > 0  # something to see
    for i, agent in enumerate(env.possible_agents):
        info = infos[agent]
        for row, key in enumerate(INFO_COLUMNS):
            assert info[key] == table[row, i], key
        assert isinstance(info["agent_collisions"], int) and info["rotor_failure"] is False
        assert info["cost"] == info["cost_collision"] + info["cost_separation"] + \
            info["cost_clearance"]
    env.close()
