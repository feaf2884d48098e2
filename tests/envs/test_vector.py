"""CobotVectorEnv (``gymnasium.make_vec``): env ``b`` reset with seed ``s`` plays bitwise what
``gymnasium.make`` reset with ``s + b`` plays, through autoresets; the same returns as
Gymnasium's ``SyncVectorEnv`` in each autoreset mode, infos included; bad input refused by name."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import data_equivalence
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

import cobot_envs  # noqa: F401  (registers the IDs)
from cobot_envs.envs.vector import CobotVectorEnv

ID = "cobot/Navigation-v0"
# 20 steps an episode; the tolerances let random flights reach the goal: with seed 0 the three
# envs end at different steps, by termination and by truncation
CONFIG = {"action_mode": "velocity", "control_hz": 10, "tracker_hz": 10, "max_seconds": 2.0,
          "goal_tolerance": 0.8, "attitude_tolerance": 3.0, "speed_tolerance": 5.0}
K, STEPS, SEED = 3, 45, 0


def _actions() -> np.ndarray:
    return np.random.default_rng(1).uniform(-1.2, 1.2, (STEPS, K, 6))  # beyond the box: clipped


def _make_vec(**kw: object) -> gym.vector.VectorEnv:
    return gym.make_vec(ID, num_envs=K, vectorization_mode="vector_entry_point", **CONFIG, **kw)


def test_make_vec_builds_it() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # make_vec warns on a missing or malformed autoreset mode
        env = _make_vec()
    assert isinstance(env, CobotVectorEnv) and env.spec is not None and env.spec.id == ID
    assert env.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    single = gym.make(ID, **CONFIG)
    assert env.single_observation_space == single.observation_space
    assert env.single_action_space == single.action_space
    assert env.observation_space == batch_space(single.observation_space, K)
    assert env.action_space == batch_space(single.action_space, K)
    obs, infos = env.reset(seed=SEED)
    assert obs.shape == (K, 31) and obs.dtype == np.float32 and env.observation_space.contains(obs)
    assert infos["_success"].all() and infos["success"].dtype == np.float64
    default = gym.make_vec(ID, num_envs=2)  # the vector entry point is the default mode
    assert isinstance(default, CobotVectorEnv) and default.num_envs == 2
    sync = gym.make_vec(ID, num_envs=2, vectorization_mode="sync")
    assert isinstance(sync, gym.vector.SyncVectorEnv)
    for e in (env, single, default, sync):
        e.close()


def test_each_env_is_gymnasium_make() -> None:
    """Env ``b`` against ``gymnasium.make(ID)`` reset with ``SEED + b`` (next-step autoreset:
    the step after an end returns the reset), and Gymnasium's ``RecordEpisodeStatistics``."""
    actions = _actions()
    vec = gym.wrappers.vector.RecordEpisodeStatistics(_make_vec())
    obs, _ = vec.reset(seed=SEED)
    singles = [gym.make(ID, **CONFIG) for _ in range(K)]
    rows = [s.reset(seed=SEED + b)[0] for b, s in enumerate(singles)]
    assert all(np.array_equal(obs[b], rows[b]) for b in range(K))
    ended = [False] * K
    returns, lengths = [0.0] * K, [0] * K
    partial = kinds = 0
    for t in range(STEPS):
        obs, rew, term, trunc, infos = vec.step(actions[t])
        partial += 0 < sum(ended) < K  # some envs reset, the others stepped alone
        for b, s in enumerate(singles):
            if ended[b]:
                want, r, te, tr = s.reset()[0], 0.0, False, False
                returns[b], lengths[b] = 0.0, 0
            else:
                want, r, te, tr, _ = s.step(actions[t, b])
                returns[b] += r
                lengths[b] += 1
            assert np.array_equal(obs[b], want), (b, t)
            assert (rew[b], bool(term[b]), bool(trunc[b])) == (r, te, tr), (b, t)
            ended[b] = te or tr
            kinds |= (1 if te else 0) | (2 if tr else 0)
            if ended[b]:
                assert infos["_episode"][b]
                assert (infos["episode"]["r"][b], infos["episode"]["l"][b]) == (returns[b], lengths[b])
    assert kinds == 3 and partial >= 2  # terminations, truncations and lone autoresets happened
    for e in (vec, *singles):
        e.close()


@pytest.mark.parametrize("mode", list(AutoresetMode))
def test_same_returns_as_sync_vector_env(mode: AutoresetMode) -> None:
    """Every return of ``reset`` and ``step``, infos included (Gymnasium's
    ``data_equivalence``, exact), against ``SyncVectorEnv`` over ``gymnasium.make`` with the
    numeric info schema, in each autoreset mode (disabled: partial resets by ``reset_mask``)."""
    actions = _actions()
    vec = _make_vec(autoreset_mode=mode)
    sync = gym.make_vec(ID, num_envs=K, vectorization_mode="sync",
                        vector_kwargs={"autoreset_mode": mode}, info_schema="numeric", **CONFIG)
    assert vec.metadata["autoreset_mode"] is mode
    assert data_equivalence(vec.reset(seed=SEED), sync.reset(seed=SEED), exact=True)
    finals = 0
    for t in range(STEPS):
        got, want = vec.step(actions[t]), sync.step(actions[t])
        assert data_equivalence(got, want, exact=True), (t, [data_equivalence(g, w, exact=True)
                                                             for g, w in zip(got, want)])
        finals += "final_obs" in got[4]
        done = got[2] | got[3]
        if mode is AutoresetMode.DISABLED and done.any():
            with pytest.raises(RuntimeError, match="reset them first"):
                vec.step(actions[t])
            assert data_equivalence(vec.reset(options={"reset_mask": done.copy()}),
                                    sync.reset(options={"reset_mask": done.copy()}), exact=True)
    assert finals >= 3 if mode is AutoresetMode.SAME_STEP else finals == 0
    vec.close()
    sync.close()


def test_bad_input_is_named() -> None:
    env = _make_vec()
    env.reset(seed=SEED)
    with pytest.raises(ValueError, match=r"actions must have shape \(3, 6\).*got \(6,\)"):
        env.step(np.zeros(6))
    with pytest.raises(ValueError, match=r"actions must have shape \(3, 6\).*got \(3, 1, 6\)"):
        env.step(np.zeros((3, 1, 6)))
    with pytest.raises(ValueError, match="reset_mask"):
        env.reset(options={"reset_mask": np.zeros(K, bool)})
    with pytest.raises(ValueError, match="reset_mask"):
        env.reset(options={"reset_mask": [True] * K})
    with pytest.raises(ValueError, match="unknown options"):
        env.reset(options={"difficulty": 1})
    with pytest.raises(ValueError, match="num_envs=3 entries"):
        env.reset(seed=[1, 2])
    with pytest.raises(ValueError, match=r"seed\[1\]"):
        env.reset(seed=[1, -2, 3])
    env.close()
    with pytest.raises(ValueError, match="single-robot: task 'navigation'.*2 robots.*SharedPolicyVecEnv"
                                         ".*CobotTorchEnv"):
        gym.make_vec(ID, num_envs=2, vectorization_mode="vector_entry_point", n_robots=2)
    with pytest.raises(ValueError, match="autoreset_mode.*'Sometimes'"):
        CobotVectorEnv("navigation", 2, autoreset_mode="Sometimes")
    with pytest.raises(ValueError, match="render_mode"):
        CobotVectorEnv("navigation", 2, render_mode="rgb_array")
    with pytest.raises(ValueError, match="info_schema"):
        CobotVectorEnv("navigation", 2, info_schema="default")
    with pytest.raises(ValueError, match="unknown task 'hover'"):
        CobotVectorEnv("hover", 2)
    with pytest.raises(ValueError, match="num_envs"):
        CobotVectorEnv("navigation", 0)
