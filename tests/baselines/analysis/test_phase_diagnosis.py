"""baselines.analysis.phase_diagnosis: per-phase comparison of a learned unload policy with the
scripted one."""

from __future__ import annotations

import json

import numpy as np
import pytest

from baselines.analysis.phase_diagnosis import main, phase_errors

CFG = {"n_robots": 2, "n_loads": 1}


def _zero_policy(tmp_path, obs_dim: int = 73, act_dim: int = 6):
    """A learned policy that always outputs 0 (weights 0, bias 0); 73 inputs: unload, 2 robots."""
    from safetensors.numpy import save_file

    path = tmp_path / "zero.safetensors"
    save_file({"pi.0.weight": np.zeros((4, obs_dim), np.float32), "pi.0.bias": np.zeros(4, np.float32),
               "action.weight": np.zeros((act_dim, 4), np.float32),
               "action.bias": np.zeros(act_dim, np.float32)}, str(path))
    path.with_suffix(".json").write_text(json.dumps({"task": "unload"}))
    return path


@pytest.mark.slow
def test_a_zero_policy_errs_by_the_label_and_the_phases_are_counted(tmp_path) -> None:
    rep = phase_errors("unload", CFG, str(_zero_policy(tmp_path)), seed=1, max_steps=60,
                       fly="scripted")
    assert rep.steps == 60
    assert sum(p["robot_steps"] for p in rep.phases.values()) == 120  # 2 robots x 60 steps
    assert set(rep.phases) <= set(range(6)) and 1 in rep.phases  # robot 0 approaches first
    for p in rep.phases.values():  # the learner outputs 0: its error is the label itself
        np.testing.assert_allclose(p["mean_abs_error"], p["mean_abs_label"], atol=1e-4)
    assert rep.end["loads_total"] == 1.0


def test_bad_arguments_are_refused(tmp_path) -> None:
    with pytest.raises(ValueError, match="fly must be"):
        phase_errors("unload", CFG, str(_zero_policy(tmp_path)), 0, 1, fly="random")
    with pytest.raises(ValueError, match="no 'phase' observation block"):
        phase_errors("navigation", {"n_robots": 1}, str(_zero_policy(tmp_path, 1)), 0, 1)


def test_the_command_line_prints_json(tmp_path, capsys) -> None:
    assert main(["--weights", str(_zero_policy(tmp_path)), "--seed", "2", "--steps", "5",
                 "--env", "n_robots=2", "--env", "n_loads=1"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["steps"] == 5 and out["end"]["loads_total"] == 1.0
