"""cobot bench profile's bookkeeping: the timers wrap and restore, the suite split adds up."""

from __future__ import annotations

import cProfile
import pstats

import numpy as np

import cobot_envs
from baselines.bench.profile import Timers, suite_split
from cobot_envs.envs.parallel import CobotParallelEnv


class _Thing:
    def work(self, x: int) -> int:
        return 2 * x


def test_timers_count_and_restore() -> None:
    thing = _Thing()
    with Timers() as t:
        t.wrap(_Thing, "work", "class")
        t.wrap(thing, "work", "instance")  # wraps the class's timed method
        assert thing.work(3) == 6 and _Thing().work(4) == 8
        assert set(t.seconds) == {"class", "instance"}
        assert t.seconds["class"] > 0.0 and t.seconds["instance"] > 0.0
        assert _Thing.work.__name__ == "timed" and "work" in vars(thing)
    assert _Thing.work.__name__ == "work" and "work" not in vars(thing)  # restored
    assert thing.work(5) == 10


def test_suite_split_of_a_real_env_profile() -> None:
    env = cobot_envs.parallel_env("navigation", n_robots=2, action_mode="velocity",
                                  control_hz=20, tracker_hz=20)
    env.reset(seed=0)
    act = {a: np.full(6, 0.3) for a in env.agents}
    prof = cProfile.Profile()
    prof.runcall(lambda: [env.step(act) for _ in range(5)])
    parts = suite_split(pstats.Stats(prof))
    assert abs(sum(parts.values()) - 1.0) < 1e-9
    assert parts["pybullet"] > 0.0 and parts["cobot_envs/envs"] > 0.0
    assert all(k == "pybullet" or k == "numpy / other" or k.startswith("cobot_envs/")
               for k in parts)
    assert CobotParallelEnv.step.__name__ == "step"
    env.close()


def test_cases_are_valid_configs_and_batches_must_fill_their_envs() -> None:
    import pytest

    from baselines.bench.profile import CASES, profile_case
    from cobot_envs.registry import make_task

    for name, case in CASES.items():
        task = make_task(case.task, **case.env_config)  # every field known and in range
        assert task.config.n_robots == case.env_config["n_robots"], name
    assert CASES["navigation4_b25"].n_envs == 32 and CASES["navigation4"].n_envs == 8
    with pytest.raises(ValueError, match="multiple of case 'navigation4_b25'.s 32 envs, got 100"):
        profile_case("navigation4_b25", frames_per_batch=100)
