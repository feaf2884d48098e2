"""Learned weights: numpy inference equals the SB3 actor; pickles and corrupt files refused."""

import json
import pickle

import numpy as np
import pytest

from agents.policies.learned import LearnedPolicy, WeightsError


def _write(tmp_path, tensors: dict, manifest: dict | None = None):
    from safetensors.numpy import save_file

    path = tmp_path / "p.safetensors"
    save_file(tensors, str(path))
    path.with_suffix(".json").write_text(json.dumps(manifest or {"task": "t"}))
    return path


def _tensors(rng: np.random.Generator, obs: int = 5, hid: int = 4, act: int = 3) -> dict:
    return {"pi.0.weight": rng.normal(size=(hid, obs)).astype(np.float32),
            "pi.0.bias": rng.normal(size=hid).astype(np.float32),
            "action.weight": rng.normal(size=(act, hid)).astype(np.float32),
            "action.bias": rng.normal(size=act).astype(np.float32),
            "obs_mean": rng.normal(size=obs), "obs_var": rng.uniform(0.5, 2, size=obs)}


def test_forward_matches_hand_computation(tmp_path) -> None:
    rng = np.random.default_rng(0)
    t = _tensors(rng)
    pol = LearnedPolicy(_write(tmp_path, t), observation_dim=5, action_dim=3)
    obs = rng.normal(size=5)
    x = np.clip((obs - t["obs_mean"]) / np.sqrt(t["obs_var"] + 1e-8), -10, 10)
    h = np.tanh(t["pi.0.weight"].astype(float) @ x + t["pi.0.bias"])
    want = np.clip(t["action.weight"].astype(float) @ h + t["action.bias"], -1, 1)
    act, state = pol.predict(obs)
    np.testing.assert_allclose(act, want, rtol=1e-6)
    assert state is None
    batch, _ = pol.predict({"robot_0": obs, "robot_1": obs})
    np.testing.assert_allclose(batch["robot_1"], want, rtol=1e-6)


class _Evil:
    def __reduce__(self):
        return (exec, ("open('/tmp/cobot_pwned', 'w').write('x')",))


def test_pickled_payload_is_refused_and_never_run(tmp_path) -> None:
    import os

    if os.path.exists("/tmp/cobot_pwned"):
        os.remove("/tmp/cobot_pwned")
    path = tmp_path / "evil.safetensors"
    path.write_bytes(pickle.dumps({"pi.0.weight": _Evil()}))
    path.with_suffix(".json").write_text("{}")
    with pytest.raises(WeightsError, match="evil.safetensors is not a valid safetensors"):
        LearnedPolicy(path)
    assert not os.path.exists("/tmp/cobot_pwned")


def test_corrupt_and_mismatched_files_name_the_problem(tmp_path) -> None:
    rng = np.random.default_rng(1)
    path = _write(tmp_path, _tensors(rng))
    with pytest.raises(WeightsError, match="expects observation size 5, the environment has 7"):
        LearnedPolicy(path, observation_dim=7)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(WeightsError, match="p.safetensors is not a valid"):
        LearnedPolicy(path)
    with pytest.raises(WeightsError, match="does not exist"):
        LearnedPolicy(tmp_path / "missing.safetensors")
    t = _tensors(rng)
    del t["action.weight"]
    with pytest.raises(WeightsError, match="no action head"):
        LearnedPolicy(_write(tmp_path, t))


def _experts(rng: np.random.Generator, n: int, obs: int = 6, hid: int = 4, act: int = 3) -> dict:
    t: dict = {"obs_mean": rng.normal(size=obs), "obs_var": rng.uniform(0.5, 2, size=obs)}
    for i in range(n):
        t[f"expert.{i}.pi.0.weight"] = rng.normal(size=(hid, obs)).astype(np.float32)
        t[f"expert.{i}.pi.0.bias"] = rng.normal(size=hid).astype(np.float32)
        t[f"expert.{i}.action.weight"] = rng.normal(size=(act, hid)).astype(np.float32)
        t[f"expert.{i}.action.bias"] = rng.normal(size=act).astype(np.float32)
    return t


def test_phase_experts_route_each_row_through_its_phase_mlp(tmp_path) -> None:
    """arch phase_experts: the argmax of the raw gate columns (here 3:6) picks the MLP."""
    rng = np.random.default_rng(3)
    t = _experts(rng, 3)
    manifest = {"task": "t", "arch": "phase_experts", "gate": {"start": 3, "stop": 6}}
    pol = LearnedPolicy(_write(tmp_path, t, manifest), observation_dim=6, action_dim=3)
    obs = rng.normal(size=(5, 6))
    obs[:, 3:] = 0.0
    phases = [2, 0, 1, 2, 0]
    obs[np.arange(5), 3 + np.array(phases)] = 1.0
    got, _ = pol.predict(obs)
    for k, (row, e) in enumerate(zip(obs, phases, strict=True)):
        x = np.clip((row - t["obs_mean"]) / np.sqrt(t["obs_var"] + 1e-8), -10, 10)
        h = np.tanh(t[f"expert.{e}.pi.0.weight"].astype(float) @ x + t[f"expert.{e}.pi.0.bias"])
        want = np.clip(t[f"expert.{e}.action.weight"].astype(float) @ h
                       + t[f"expert.{e}.action.bias"], -1, 1)
        np.testing.assert_allclose(got[k], want, rtol=1e-6)
    # one row alone gives bitwise the same action as inside the batch
    single, _ = pol.predict(obs[2])
    assert np.array_equal(single, got[2])


def test_phase_experts_manifest_errors_name_the_problem(tmp_path) -> None:
    rng = np.random.default_rng(4)
    with pytest.raises(WeightsError, match="arch must be one of"):
        LearnedPolicy(_write(tmp_path, _tensors(rng), {"task": "t", "arch": "moe"}))
    with pytest.raises(WeightsError, match="needs gate.start and gate.stop"):
        LearnedPolicy(_write(tmp_path, _experts(rng, 2), {"task": "t", "arch": "phase_experts"}))
    with pytest.raises(WeightsError, match="another number of experts"):
        LearnedPolicy(_write(tmp_path, _experts(rng, 3), {"task": "t", "arch": "phase_experts",
                                                          "gate": {"start": 4, "stop": 6}}))
    with pytest.raises(WeightsError, match=r"no action head expert\.2\.action"):
        LearnedPolicy(_write(tmp_path, _experts(rng, 2), {"task": "t", "arch": "phase_experts",
                                                          "gate": {"start": 3, "stop": 6}}))
