"""Property-based fuzzing of every registered task: step/reset inputs and config ranges.

Two properties, each over every task in :data:`cobot_envs.registry.TASKS`:

* Whatever ``reset(seed=...)`` and ``step(actions)`` get (nan, inf, huge numbers,
  strings, wrong shapes, missing or extra agents, non-dicts, bad seeds), they either
  work (finite observations and rewards) or raise ``ValueError``; no other exception.
* Every config field drawn anywhere inside its validated range (edges included) gives
  an env that resets and steps with finite outputs, or is refused at construction with
  a ``ValueError`` (fields whose ranges depend on each other). The ranges are read from
  the config's own validation: the ``check_range`` / ``check_positive`` calls a default
  config makes are recorded, so a new field or a changed bound is fuzzed without
  editing this file.
"""

from __future__ import annotations

import math
import sys
from dataclasses import fields
from functools import cache
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import cobot_envs
from cobot_envs import registry, validation

TASKS = sorted(registry.TASKS)
SETTINGS = settings(max_examples=50, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


# ------------------------------------------------------------------ recorded ranges
@cache
def field_ranges(task: str) -> dict[str, tuple[float, float, bool, bool]]:
    """``field -> (lo, hi, hi_open, lo_open)`` of every numeric config field of ``task``, as
    its validation checks them (recorded while a default config is built)."""
    seen: dict[str, tuple[float, float, bool, bool]] = {}
    real_range, real_positive = validation.check_range, validation.check_positive

    def rec_range(name: str, value: Any, lo: float, hi: float, *, hi_open: bool = False) -> None:
        seen.setdefault(name.rsplit(".", 1)[-1], (lo, hi, hi_open, False))
        real_range(name, value, lo, hi, hi_open=hi_open)

    def rec_positive(name: str, value: Any) -> None:
        seen.setdefault(name.rsplit(".", 1)[-1], (0.0, math.inf, True, True))
        real_positive(name, value)

    config_cls = registry.task_class(task).config_class  # imports the task's modules first
    patched = []
    ours = [m for name, m in list(sys.modules.items()) if name.split(".")[0] == "cobot_envs"]
    for mod in ours:  # only the package's modules (others may raise on getattr)
        for attr, real, fake in (("check_range", real_range, rec_range),
                                 ("check_positive", real_positive, rec_positive)):
            if getattr(mod, attr, None) is real:
                setattr(mod, attr, fake)
                patched.append((mod, attr, real))
    try:
        defaults = config_cls()
    finally:
        for mod, attr, real in patched:
            setattr(mod, attr, real)
    names = {f.name for f in fields(config_cls)}
    return {k: v for k, v in seen.items() if k in names
            and isinstance(getattr(defaults, k), (int, float)) and not isinstance(
                getattr(defaults, k), bool)}


def test_ranges_are_recorded_for_every_task() -> None:
    for task in TASKS:
        ranges = field_ranges(task)
        assert {"safe_separation", "wall_clearance", "max_seconds", "n_robots"} <= set(ranges)
    assert field_ranges("navigation")["safe_separation"] == (0.0, 10.0, False, False)


def value_in_range(default: Any, lo: float, hi: float, hi_open: bool, lo_open: bool
                   ) -> st.SearchStrategy[Any]:
    """Values inside ``[lo, hi]`` (open ends excluded), the edges and the default first."""
    if isinstance(default, (int, np.integer)):
        top = int(hi) - (1 if hi_open and float(hi).is_integer() else 0)
        top = min(top, 10**6)
        low = int(math.ceil(lo)) + (1 if lo_open and float(lo).is_integer() else 0)
        return st.sampled_from(sorted({low, top, int(default)})) | st.integers(low, top)
    finite_hi = hi if math.isfinite(hi) else max(10.0 * abs(float(default)), 1.0) * 100
    edges = [v for v in (lo, finite_hi, float(default), (lo + finite_hi) / 2)
             if not (lo_open and v == lo) and not (hi_open and v == hi)]
    return st.sampled_from(edges) | st.floats(lo, finite_hi, allow_nan=False,
                                              exclude_min=lo_open, exclude_max=hi_open)


def finite_outputs(obs: dict, rewards: dict) -> None:
    for a, o in obs.items():
        assert np.all(np.isfinite(o)), a
    for a, r in rewards.items():
        assert math.isfinite(r), a


@pytest.mark.slow
@pytest.mark.parametrize("task", TASKS)
@SETTINGS
@given(data=st.data())
def test_every_config_value_in_range_runs_or_is_refused_at_construction(task: str, data) -> None:
    ranges = field_ranges(task)
    name = data.draw(st.sampled_from(sorted(ranges)), label="field")
    default = getattr(registry.task_class(task).config_class(), name)
    value = data.draw(value_in_range(default, *ranges[name]), label=name)
    try:
        env = cobot_envs.parallel_env(task, **{name: value})
    except ValueError as exc:  # only a field that depends on another may refuse in range
        assert str(exc), name
        return
    try:
        obs, _ = env.reset(seed=data.draw(st.integers(0, 2**32), label="seed"))
        finite_outputs(obs, {})
        rng = np.random.default_rng(0)
        for _ in range(2):
            if not env.agents:
                break
            obs, rewards, *_ = env.step({a: rng.uniform(-1, 1, 6) for a in env.agents})
            finite_outputs(obs, rewards)
    finally:
        env.close()


# ----------------------------------------------------------------- step/reset inputs
@cache
def shared_env(task: str) -> Any:
    env = cobot_envs.parallel_env(task)
    env.reset(seed=0)
    return env


FLOATS = st.floats(allow_nan=True, allow_infinity=True, width=64)
ACTION = st.one_of(
    st.lists(st.floats(-1e300, 1e300), min_size=6, max_size=6).map(np.array),
    st.lists(FLOATS, min_size=6, max_size=6).map(np.array),
    st.lists(st.floats(-2, 2), min_size=6, max_size=6),  # a plain list of numbers
    st.lists(st.floats(-2, 2).map(str), min_size=6, max_size=6).map(np.array),
    st.integers(0, 9).map(lambda n: np.zeros(n)),  # wrong lengths
    st.just(np.zeros((6, 1))), st.just(np.zeros((2, 6))), st.just(np.float32(0.5)),
    st.just(None), st.just("0.5"), st.just({"x": 1.0}), st.just(np.ones(6, dtype=bool)),
    st.just(np.array([object()] * 6)),
)
SEED = st.one_of(st.none(), st.integers(-2**70, 2**70), st.floats(allow_nan=True),
                 st.booleans(), st.just("3"), st.just(np.int64(7)), st.just(np.uint32(9)))


def valid_seed(seed: Any) -> bool:
    return seed is None or (isinstance(seed, (int, np.integer)) and not isinstance(seed, bool)
                            and seed >= 0)


def valid_action(action: Any) -> bool:
    arr = np.asarray(action) if not isinstance(action, (dict, str)) and action is not None \
        else None
    return (arr is not None and arr.dtype.kind in "biuf" and arr.shape == (6,)
            and bool(np.all(np.isfinite(arr))))


@pytest.mark.slow
@pytest.mark.parametrize("task", TASKS)
@SETTINGS
@given(data=st.data())
def test_reset_and_step_accept_valid_input_and_refuse_the_rest(task: str, data) -> None:
    env = shared_env(task)
    seed = data.draw(SEED, label="seed")
    if valid_seed(seed):
        try:
            env.reset(seed=seed)
        except ValueError as exc:  # numpy's seed range ends at 2**128: none drawn here
            pytest.fail(f"valid seed {seed!r} refused: {exc}")
    else:
        with pytest.raises(ValueError, match="seed"):
            env.reset(seed=seed)
        env.reset(seed=1)
    if not env.agents:
        env.reset(seed=1)
    agents = list(env.agents)
    keep = data.draw(st.lists(st.sampled_from(agents), unique=True, min_size=0,
                              max_size=len(agents)), label="agents")
    extra = data.draw(st.lists(st.sampled_from(["robot_99", 3, None, "ROBOT_0"]), unique=True,
                               max_size=2), label="extra")
    actions: Any = {a: data.draw(ACTION, label=str(a)) for a in [*keep, *extra]}
    if data.draw(st.booleans(), label="not a dict"):
        actions = data.draw(st.sampled_from([list(actions.values()), None, np.zeros(6), "x"]))
    ok = (isinstance(actions, dict) and not extra and len(keep) == len(agents)
          and all(valid_action(actions[a]) for a in keep))
    if ok:
        obs, rewards, *_ = env.step(actions)
        finite_outputs(obs, rewards)
    else:
        with pytest.raises(ValueError):
            env.step(actions)
