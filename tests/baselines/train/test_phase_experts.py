"""--policy-arch phase_experts: per-phase fits, the exported file runs as the torch experts do,
the DART noise disturbs the flown actions only, and bad settings are refused."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("torch")

from agents.policies.learned import LearnedPolicy, normalise_observations  # noqa: E402
from baselines.common import seeds  # noqa: E402
from baselines.train.imitation import collect  # noqa: E402
from baselines.train.phase_experts import (  # noqa: E402
    build_experts,
    export_experts,
    fit_experts,
    gate_columns,
    normaliser,
)
from baselines.train.sb3 import TrainConfig  # noqa: E402


def _data(rng: np.random.Generator, n: int = 600) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Two phases (one-hot in columns 4:6) with different linear targets."""
    obs = rng.normal(size=(n, 6))
    pick = rng.integers(0, 2, size=n)
    obs[:, 4:] = 0.0
    obs[np.arange(n), 4 + pick] = 1.0
    act = np.where(pick[:, None] == 0, 0.3 * obs[:, :3], -0.3 * obs[:, 1:4])
    return obs, act, pick


def test_each_expert_fits_its_own_phase_and_the_export_runs_the_same(tmp_path) -> None:
    import torch as th

    rng = np.random.default_rng(0)
    obs, act, pick = _data(rng)
    experts = build_experts(2, 6, 3, [16], seed=0)
    mean, var = normaliser(obs)
    x = normalise_observations(obs, mean, var, 10.0)
    fit = fit_experts(experts, x, act, pick, epochs=40, seed=0)
    assert [f["samples"] for f in fit] == [int((pick == 0).sum()), int((pick == 1).sum())]
    for f in fit:
        assert f["mse_after"] < 0.2 * f["mse_before"]
    path = export_experts(experts, tmp_path / "p.safetensors", {"task": "t"}, mean, var, (4, 6))
    pol = LearnedPolicy(path, observation_dim=6, action_dim=3)
    got, _ = pol.predict(obs)
    with th.no_grad():
        want = np.stack([experts[int(p)](th.as_tensor(r[None], dtype=th.float32))[0].numpy()
                         for r, p in zip(x, pick, strict=True)])
    np.testing.assert_allclose(got, np.clip(want, -1, 1), atol=1e-5)
    # swapping the phase one-hot switches the expert (and so the action)
    swapped = obs.copy()
    swapped[:, 4:] = swapped[:, 5:3:-1]
    assert not np.allclose(pol.predict(swapped)[0], got)


def test_an_expert_without_samples_is_left_alone() -> None:
    rng = np.random.default_rng(1)
    obs, act, _ = _data(rng, 50)
    experts = build_experts(3, 6, 3, [8], seed=0)
    before = [p.detach().clone() for p in experts[2].parameters()]
    fit = fit_experts(experts, obs, act, np.zeros(50, dtype=int), epochs=2)
    assert fit[1]["samples"] == fit[2]["samples"] == 0 and np.isnan(fit[2]["mse_after"])
    assert all(np.array_equal(a.numpy(), b.detach().numpy())
               for a, b in zip(before, experts[2].parameters(), strict=True))
    with pytest.raises(ValueError, match="matching, non-empty data"):
        fit_experts(experts, obs[:0], act[:0], np.zeros(0, dtype=int), epochs=1)


def test_noise_disturbs_the_flight_not_the_labels() -> None:
    env = {"n_robots": 1, "action_mode": "velocity", "control_hz": 10, "tracker_hz": 10,
           "max_seconds": 4.0}
    obs0, act0, _ = collect("navigation", env, episodes=1, seed=3)
    obs1, act1, _ = collect("navigation", env, episodes=1, seed=3, noise=0.3)
    assert np.array_equal(obs0[0], obs1[0])  # same start
    n = min(len(obs0), len(obs1))
    assert not np.allclose(obs0[:n], obs1[:n])  # the flight differs
    assert np.abs(act1).max() <= 1.0  # labels: clipped scripted actions of the states visited
    again, _, _ = collect("navigation", env, episodes=1, seed=3, noise=0.3)
    assert np.array_equal(again, obs1)  # seeded by the episode
    with pytest.raises(ValueError, match="noise must be >= 0"):
        collect("navigation", env, episodes=1, noise=-0.1)


def test_phase_experts_settings_are_checked() -> None:
    assert gate_columns("unload", {"n_robots": 2, "n_loads": 1}) == (19, 25)
    with pytest.raises(ValueError, match="no 'phase' observation block"):
        gate_columns("navigation", {"n_robots": 1})
    with pytest.raises(ValueError, match="policy_arch must be"):
        TrainConfig(task="unload", timesteps=0, bc_episodes=1, policy_arch="rnn")
    with pytest.raises(ValueError, match="imitation only"):
        TrainConfig(task="unload", timesteps=10, bc_episodes=1, policy_arch="phase_experts")
    with pytest.raises(ValueError, match="bc_noise must be in"):
        TrainConfig(task="unload", timesteps=0, bc_episodes=1, bc_noise=2.0)
    assert TrainConfig(task="unload", timesteps=0, bc_episodes=1, bc_noise=0.1,
                       policy_arch="phase_experts").policy_arch == "phase_experts"


def test_init_from_copies_the_experts_and_keeps_their_normaliser(tmp_path) -> None:
    from baselines.train.phase_experts import load_experts

    rng = np.random.default_rng(2)
    obs, act, pick = _data(rng, 200)
    src = build_experts(2, 6, 3, [8], seed=0)
    mean, var = normaliser(obs)
    fit_experts(src, normalise_observations(obs, mean, var, 10.0), act, pick, epochs=3)
    path = export_experts(src, tmp_path / "src.safetensors", {"task": "t"}, mean, var, (4, 6))
    dst = build_experts(2, 6, 3, [8], seed=1)
    got_mean, got_var = load_experts(dst, path)
    np.testing.assert_array_equal(got_mean, mean)
    np.testing.assert_array_equal(got_var, var)
    again = export_experts(dst, tmp_path / "dst.safetensors", {"task": "t"}, got_mean, got_var,
                           (4, 6))
    assert np.array_equal(LearnedPolicy(again).predict(obs)[0], LearnedPolicy(path).predict(obs)[0])
    with pytest.raises(ValueError, match="not a phase-experts file with 3 experts"):
        load_experts(build_experts(3, 6, 3, [8], seed=0), path)
    with pytest.raises(ValueError, match="layer sizes"):
        load_experts(build_experts(2, 6, 3, [16], seed=0), path)


def test_the_dataset_is_stored_beside_the_policy_for_a_continued_run(tmp_path) -> None:
    from baselines.train.phase_experts import load_dataset, save_dataset

    rng = np.random.default_rng(5)
    obs, act, _ = _data(rng, 30)
    save_dataset(tmp_path, obs, act)
    got = load_dataset(tmp_path / "policy.safetensors")
    assert got is not None
    np.testing.assert_array_equal(got[0], obs.astype(np.float32))
    np.testing.assert_array_equal(got[1], act.astype(np.float32))
    assert load_dataset(tmp_path / "elsewhere" / "policy.safetensors") is None


def test_the_seed_picks_new_demonstration_and_dagger_episodes(tmp_path, monkeypatch) -> None:
    from baselines.train import phase_experts

    seen: list[int] = []

    class Stop(Exception):
        pass

    def fake_collect(task, env_config, episodes, seed=0, **kw):
        seen.append(seed)
        raise Stop

    monkeypatch.setattr(phase_experts, "collect", fake_collect)
    for seed, out in ((0, "a"), (2, "b")):
        cfg = TrainConfig(task="unload", timesteps=0, bc_episodes=3, policy_arch="phase_experts",
                          seed=seed, out=str(tmp_path / out),
                          env_config={"n_robots": 2, "n_loads": 1})
        with pytest.raises(Stop):
            phase_experts.train_phase_experts(cfg)
    assert seen == [50_000, 52_000]
    assert phase_experts.demo_seed(1) - phase_experts.demo_seed(0) == seeds.DEMONSTRATION_STRIDE
