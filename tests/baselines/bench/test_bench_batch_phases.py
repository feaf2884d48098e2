"""cobot bench batch_phases: every phase is timed, nested phases add up, the wrappers go."""

from __future__ import annotations

from baselines.bench.batch_phases import PHASES, PhaseTimer, batch_phases, format_phases
from cobot_envs.envs import stepping
from cobot_envs.envs.parallel import CobotParallelEnv
from cobot_envs.tasks.navigation import NavigationTask


def test_phases_of_a_short_run() -> None:
    out = batch_phases("navigation-1", num_envs=2, steps=4)
    phases = out["phases"]
    assert set(phases) == set(PHASES) - {"resets"}  # 4 steps of a 40 s episode: no reset
    for p in phases.values():
        assert 0.0 <= p["exclusive_us"] <= p["inclusive_us"]
    assert phases["batch step"]["calls_per_world_step"] == 0.5  # one call for 2 worlds
    assert phases["conclude"]["calls_per_world_step"] == 1.0
    inner = sum(p["exclusive_us"] for name, p in phases.items() if name != "batch step")
    total = phases["batch step"]["inclusive_us"]
    assert abs(phases["batch step"]["exclusive_us"] + inner - total) < 0.5  # nesting adds up
    assert out["plain_us"] > 0 and "tracker pass" in format_phases(out)
    # every wrapper is gone
    assert stepping.read_frames.__name__ == "read_frames"
    assert "_conclude" not in CobotParallelEnv.__dict__
    assert NavigationTask.score_step.__name__ == "score_step"


def test_timer_counts_nested_calls_once() -> None:
    class Thing:
        def outer(self) -> int:
            return self.inner() + self.inner()

        def inner(self) -> int:
            return 1

    timer = PhaseTimer()
    timer.wrap(Thing, "outer", "outer")
    timer.wrap(Thing, "inner", "inner")
    assert Thing().outer() == 2
    timer.restore()
    assert timer.calls == {"outer": 1, "inner": 2}
    assert timer.exclusive["outer"] + timer.inclusive["inner"] <= timer.inclusive["outer"] + 1e-9
    assert Thing.outer.__name__ == "outer"
