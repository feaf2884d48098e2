"""cobot bench batched's pairing: the three players play whole slices, resets included."""

from __future__ import annotations

from baselines.bench.batched import CONFIGS, batch_player, paired, single_player


def test_players_play_through_resets() -> None:
    config = {**dict((c[0], c[2]) for c in CONFIGS)["navigation-1"], "max_seconds": 0.5}
    play, env = single_player("navigation", config, seed=1)
    play(25)  # 10 steps an episode: two resets
    assert env._step_count == 5 and len(env.agents) == 1
    env.close()
    play, batch = batch_player("navigation", config, seed=1, num_envs=2, compiled=False)
    play(25)
    assert not batch.stepper.compiled
    assert [e._step_count for e in batch.envs] == [5, 5]
    batch.close()


def test_paired_reports_every_player() -> None:
    config = dict((c[0], c[2]) for c in CONFIGS)["navigation-1"]
    out = paired("navigation", config, steps=6, num_envs=2, rounds=3, seed=0)
    assert set(out) == {"single", "batched", "plain"}
    assert all(cpu > 0 and wall > 0 for cpu, wall in out.values())
