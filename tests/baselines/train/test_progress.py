"""One ``progress.csv`` schema for every backend and one reader, which also reads the files
earlier runs wrote (the shipped weights' curves)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from agents.policies.learned import WEIGHTS_DIR
from baselines.train.records import PROGRESS_COLUMNS, ProgressLog, read_progress
from baselines.train.rllib import progress_row


def _values(cols: dict[str, np.ndarray], row: int) -> dict[str, float | None]:
    return {k: None if math.isnan(v[row]) else float(v[row]) for k, v in cols.items()}


def test_the_writer_writes_the_schema_and_the_reader_reads_it_back(tmp_path) -> None:
    log = ProgressLog(tmp_path, robots=2)
    log.append({"robot_steps": 1024, "env_steps": 512, "wall_seconds": 3.04, "episodes": 0,
                "step_reward": 0.0123456789})
    log.append({"robot_steps": 2048, "env_steps": 1024, "wall_seconds": 6.0, "episodes": 4,
                "return": 1.5, "length": 300.0, "success": 0.25, "arrived": 0.5,
                "collision_episodes": 0.0, "step_reward": -0.5})
    lines = (tmp_path / "progress.csv").read_text().splitlines()
    assert lines == [",".join(PROGRESS_COLUMNS), "1024,512,3.0,0,,,,,,0.0123457",
                     "2048,1024,6.0,4,1.5,300,0.25,0.5,0,-0.5"]
    cols = read_progress(tmp_path)
    assert _values(cols, 0)["return"] is None and _values(cols, 0)["step_reward"] == 0.0123457
    assert _values(cols, 1) == {"robot_steps": 2048, "env_steps": 1024, "wall_seconds": 6.0,
                                "episodes": 4, "return": 1.5, "length": 300, "success": 0.25,
                                "arrived": 0.5, "collision_episodes": 0.0, "step_reward": -0.5}
    with pytest.raises(ValueError, match=r"no column\(s\) \['frames'\]"):
        log.append({"frames": 1})


def test_an_sb3_run_writes_the_schema(tmp_path) -> None:
    pytest.importorskip("stable_baselines3")
    from baselines.cli import main

    out = tmp_path / "run"
    # 2 robots, 2 envs x 64 steps a rollout: a row per update of 256 robot steps, 128 env steps
    assert main(["train", "navigation", "--n-robots", "2", "--timesteps", "512", "--n-envs", "2",
                 "--eval-episodes", "1", "--env", "control_hz=10", "--env", "max_seconds=3",
                 "--ppo", "n_steps=64", "--ppo", "batch_size=64", "--out", str(out)]) == 0
    assert (out / "progress.csv").read_text().splitlines()[0] == ",".join(PROGRESS_COLUMNS)
    cols = read_progress(out)
    assert cols["robot_steps"].tolist() == [256, 512] and cols["env_steps"].tolist() == [128, 256]
    # 30-step episodes: each 64-step rollout ends 2 in each of 2 envs, 2 robots each
    assert cols["episodes"].tolist() == [8, 8]
    for k in ("return", "length", "success", "arrived", "collision_episodes", "step_reward"):
        assert not np.isnan(cols[k]).any(), k
    assert cols["length"].tolist() == [30, 30]


def test_an_rllib_iteration_is_a_row_of_the_schema() -> None:
    """RLlib's result keys (new API stack): lifetime env and per-agent steps, the runners'
    episode counts, mean length and team return (summed over the robots)."""
    result = {"num_env_steps_sampled_lifetime": 512,
              "env_runners": {"num_agent_steps_sampled_lifetime": {"robot_0": 512, "robot_1": 500},
                              "num_episodes": 3, "episode_len_mean": 170.0,
                              "episode_return_mean": -4.0}}
    row = progress_row(result, robots=2, wall=9.5)
    assert row == {"robot_steps": 1012, "env_steps": 512, "wall_seconds": 9.5, "episodes": 6,
                   "return": -2.0, "length": 170.0}
    assert set(row) <= set(PROGRESS_COLUMNS)
    assert progress_row({"env_runners": {}}, 2, 1.0)["episodes"] is None


def test_earlier_benchmarl_files_read_in_robot_steps(tmp_path) -> None:
    (tmp_path / "progress.csv").write_text(
        "frames,wall_seconds,episodes,success_rate,collision_episode_rate,mean_step_reward\n"
        "4000,20.5,3,0.25,0.0,0.01\n8000,41.0,0,,,0.02\n")
    cols = read_progress(tmp_path, robots=2)
    assert cols["env_steps"].tolist() == [4000, 8000]
    assert cols["robot_steps"].tolist() == [8000, 16000]
    assert cols["episodes"].tolist() == [6, 0]  # env episodes x robots
    assert cols["success"][0] == 0.25 and cols["step_reward"].tolist() == [0.01, 0.02]
    assert np.isnan(cols["return"]).all() and np.isnan(cols["success"][1])
    # without a robot count (argument or manifest beside it) the robot steps stay unknown
    assert np.isnan(read_progress(tmp_path)["robot_steps"]).all()
    (tmp_path / "manifest.json").write_text(json.dumps({"config": {"env_config": {"n_robots": 4}}}))
    assert read_progress(tmp_path)["robot_steps"].tolist() == [16000, 32000]


def test_a_resumed_run_rewrites_an_earlier_file_in_the_schema(tmp_path) -> None:
    (tmp_path / "progress.csv").write_text(
        "timesteps,return,length,success,episodes,step_reward,wall_seconds\n"
        "4096,12.0866,165.7,0,10,0.0338141,1.3\n")
    log = ProgressLog(tmp_path, robots=4)
    log.append({"robot_steps": 8192, "env_steps": 2048})
    assert (tmp_path / "progress.csv").read_text().splitlines() == [
        ",".join(PROGRESS_COLUMNS), "4096,1024,1.3,10,12.0866,165.7,0,,,0.0338141",
        "8192,2048,,,,,,,,"]


def test_the_committed_progress_files_read_by_name() -> None:
    """Each shipped curve: its first row, in today's columns, the robot count from the manifest
    beside it (headerless SB3 files, SB3 files with and without ``arrived``, BenchMARL)."""
    studies = WEIGHTS_DIR / "studies"
    first = {
        WEIGHTS_DIR / "approach_progress.csv": {"robot_steps": 2136, "env_steps": 2136,
                                                "return": -5.5146, "length": 267, "success": 0},
        WEIGHTS_DIR / "navigation-1_progress.csv": {"robot_steps": 3200, "return": 0.051719062},
        WEIGHTS_DIR / "navigation_progress.csv": {"robot_steps": 4096, "env_steps": 1024,
                                                  "episodes": 10, "wall_seconds": 1.3,
                                                  "arrived": None},
        WEIGHTS_DIR / "transport_progress.csv": {"robot_steps": 8000, "env_steps": 4000,
                                                 "episodes": 94, "success": 0.0,
                                                 "collision_episodes": 0.8297872340425532,
                                                 "return": None},
        studies / "navigation-1-gamma09": {"robot_steps": 1024, "success": None,
                                           "step_reward": -0.00621761},
        studies / "transport-ppo": {"robot_steps": 2048, "env_steps": 1024, "wall_seconds": 4.9},
        studies / "navigation4-park-ppo-ft": {"robot_steps": 4096, "env_steps": 1024},
    }
    rows = {"approach_progress.csv": 7147, "navigation-1_progress.csv": 7710,
            "transport_progress.csv": 155}
    for path, want in first.items():
        cols = read_progress(path)
        got = _values(cols, 0)
        assert {k: got[k] for k in want} == pytest.approx(want, nan_ok=True), path
        if path.name in rows:
            assert len(cols["robot_steps"]) == rows[path.name]
        assert not np.isnan(cols["robot_steps"]).any() and not np.isnan(cols["env_steps"]).any()
