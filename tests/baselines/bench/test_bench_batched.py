"""cobot bench batched's pairing: the players play whole slices, resets included."""

from __future__ import annotations

import pytest

from baselines.bench.batched import CONFIGS, INFO_KEYS, PLAIN, PLAYERS, batch_player, paired, single_player


def test_players_play_through_resets() -> None:
    config = {**dict((c[0], c[2]) for c in CONFIGS)["navigation-1"], "max_seconds": 0.5}
    play, env = single_player("navigation", config, seed=1)
    play(25)  # 10 steps an episode: two resets
    assert env._step_count == 5 and len(env.agents) == 1
    env.close()
    play, batch = batch_player("navigation", {**config, "physics_hz": 60}, seed=1, num_envs=2,
                               compiled=False)
    play(25)
    assert not batch.stepper.compiled and batch.envs[0].config.physics_hz == 60
    assert [e._step_count for e in batch.envs] == [5, 5]
    assert batch.info_keys == INFO_KEYS  # navigation has all of them
    batch.close()
    _, batch = batch_player("transport", dict((c[0], c[2]) for c in CONFIGS)["transport-2"],
                            seed=1, num_envs=1)
    assert "at_goal" not in batch.info_keys and "success" in batch.info_keys
    batch.close()


def test_paired_reports_every_player() -> None:
    config = dict((c[0], c[2]) for c in CONFIGS)["navigation-1"]
    players = {**PLAYERS, **PLAIN}
    out = paired("navigation", config, steps=6, num_envs=2, rounds=3, seed=0, players=players)
    assert set(out) == {"single_240", "single_60", "batched_60", "batched_240", "plain_60"}
    assert all(cpu > 0 and wall > 0 for cpu, wall in out.values())


def test_info_keys_are_the_marl_adapters() -> None:
    pytest.importorskip("torchrl")
    from baselines.marl.env import INFO_KEYS as MARL_KEYS

    assert INFO_KEYS == MARL_KEYS
