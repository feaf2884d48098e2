"""The numeric info schema (``info_schema="numeric"``) carries, for every registered task,
exactly the keys its infos carry: the safety columns, the monitor's summary and every one
of the task's metrics, as finite floats equal to the default schema's values."""

import math

import numpy as np
import pytest

from cobot_envs import registry
from cobot_envs.envs.conformance import make
from cobot_envs.envs.info_schema import numeric_keys, truncation_code
from cobot_envs.tasks.safety import INFO_COLUMNS, INT_COLUMNS

TASKS = list(registry.TASKS)
CODES = ("failure", "truncation")  # strings in the default schema, codes in the numeric one


def _rollout(task: str, steps: int, **config) -> tuple[list, list[set[str]], tuple[str, ...]]:
    """Infos at reset and after each of ``steps`` seeded random steps, the keys of each
    step's ``Outcome.metrics``, and the task's ``info_metrics``."""
    env = make(task, **config)
    metrics: list[set[str]] = []
    score = env.task.score_step

    def recording(world, frame):  # noqa: ANN001, ANN202 - a test double
        out = score(world, frame)
        metrics.append(set(out.metrics))
        return out

    env.task.score_step = recording
    _, info = env.reset(seed=11)
    infos = [info]
    rng = np.random.default_rng(2)
    for _ in range(steps):
        actions = {a: rng.uniform(-1.0, 1.0, 6) for a in env.possible_agents}
        infos.append(env.step({a: actions[a] for a in env.agents})[4])
    declared = env.task.info_metrics
    env.close()
    return infos, metrics, declared


@pytest.mark.parametrize("task", TASKS)
def test_numeric_schema_keys_are_the_keys_the_infos_carry(task: str) -> None:
    default, metrics, declared = _rollout(task, 3)
    numeric, _, _ = _rollout(task, 3, info_schema="numeric")
    keys = numeric_keys(declared)
    assert declared and metrics and all(m == set(declared) for m in metrics), \
        f"{task}: info_metrics {declared} differ from its metrics {metrics[0]}"
    for step, (plain, coded) in enumerate(zip(default, numeric)):
        assert set(plain) == set(coded)  # the same agents
        for agent, info in coded.items():
            assert tuple(info) == keys, (task, step, agent)
            assert all(type(v) is float and math.isfinite(v) for v in info.values()), info
            if step == 0:  # reset: every key 0
                assert not any(info.values())
                continue
            full = plain[agent]
            assert set(INFO_COLUMNS) <= set(full)
            assert all(type(full[k]) is int for k in INT_COLUMNS)
            for k in keys:
                if k not in CODES:  # every numeric key is carried, with the same value
                    assert k in full and info[k] == float(full[k]), (task, k)
            assert info["failure"] == float(bool(full["failure"]))
            assert info["truncation"] == float(truncation_code(full["truncation_reason"]))
