"""SharedPolicyVecEnv steps its suite envs with a WorldStepper (the compiled tracker pass):
the same observations, rewards, dones and infos as each env stepped on its own."""

from __future__ import annotations

import numpy as np

import cobot_envs
from baselines.train.shared_vec_env import SharedPolicyVecEnv


def _rollout(stepper: bool) -> list:
    make = lambda: cobot_envs.parallel_env("navigation", n_robots=2, action_mode="velocity",  # noqa: E731
                                           control_hz=20, tracker_hz=20, max_seconds=1.0)
    vec = SharedPolicyVecEnv(make, 3, seed=7, central_state=True)
    assert (vec._stepper is not None) and vec._stepper.compiled
    if not stepper:
        vec._stepper = None
    rng = np.random.default_rng(2)
    out = [vec.reset()]
    for _ in range(45):  # 20 steps an episode: resets in every env
        vec.step_async(rng.uniform(-1, 1, (vec.num_envs, 6)))
        obs, rew, done, infos = vec.step_wait()
        out.append((obs, rew, done, [sorted(i.items(), key=lambda kv: kv[0]) for i in infos]))
    vec.close()
    return out


def test_stepper_changes_nothing() -> None:
    with_stepper, alone = _rollout(True), _rollout(False)
    assert np.array_equal(with_stepper[0], alone[0])
    dones = 0
    for (o1, r1, d1, i1), (o2, r2, d2, i2) in zip(with_stepper[1:], alone[1:], strict=True):
        assert np.array_equal(o1, o2) and np.array_equal(r1, r2) and np.array_equal(d1, d2)
        for a, b in zip(i1, i2, strict=True):
            assert str(a) == str(b)
        dones += int(d1.sum())
    assert dones >= 6
