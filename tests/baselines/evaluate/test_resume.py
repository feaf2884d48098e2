"""``cobot evaluate --resume OUT``: a run killed half-way through storing a cell, resumed, gives
the tables of an uninterrupted run and runs only the episodes that were not stored."""

import csv
import io
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from baselines.cli import main
from baselines.evaluate import store as cell_store
from cobot_envs import atomic

ROOT = Path(__file__).resolve().parents[3]
TIMING = ("wall_seconds", "cpu_seconds")
ARGV = ["evaluate", "--tasks", "navigation-1", "--policy", "scripted", "random", "--episodes", "6",
        "--env", "max_seconds=2",
        "--workers", "1", "--no-videos", "--no-figures", "--no-progress"]


def _without_timing(out: Path) -> tuple[str, list[dict], list[dict]]:
    """The Markdown table, the CSV rows and the JSON cells with the timing fields taken out."""
    rows = list(csv.DictReader(io.StringIO((out / "evaluation.csv").read_text())))
    data = json.loads((out / "evaluation.json").read_text())
    for r in rows + [c["summary"] for c in data["results"]]:
        for k in TIMING:
            r.pop(k)
    return (out / "evaluation.md").read_text(), rows, data["results"]


@pytest.mark.slow
def test_killed_evaluation_resumes_to_the_uninterrupted_tables(tmp_path, capsys) -> None:
    out, whole = tmp_path / "eval", tmp_path / "whole"
    assert main([*ARGV, "--out", str(out)]) == 0
    out.rename(whole)  # the same --out below: the tables' headers name it
    # killed half-way through storing the second finished chunk (2 episodes a chunk)
    env = {**os.environ, "PYTHONPATH": str(ROOT), atomic.ABORT_ENV: "2:navigation-1__"}
    killed = subprocess.run([sys.executable, "-m", "baselines.cli", *ARGV, "--out", str(out)],
                            env=env, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert killed.returncode == -signal.SIGKILL, killed.stderr[-2000:]
    assert not (out / "evaluation.json").exists()
    (stored,) = (out / cell_store.STORE).glob("*.json")  # the first chunk, whole
    assert len(json.loads(stored.read_text())["episodes"]) == 2
    capsys.readouterr()
    assert main([*ARGV, "--resume", str(out)]) == 0
    assert "--resume: 2 stored episodes and 0 traces reused" in capsys.readouterr().err
    assert _without_timing(out) == _without_timing(whole)
    assert not [p for p in out.rglob(".*") if atomic.TEMPORARY.match(p.name)]
    # everything stored now: a second resume runs no episode and writes the same tables
    assert main([*ARGV, "--resume", "--out", str(out)]) == 0
    assert "--resume: 12 stored episodes" in capsys.readouterr().err
    assert _without_timing(out) == _without_timing(whole)


def test_stored_cells_are_keyed_by_weights_digest_config_and_seed(tmp_path) -> None:
    from baselines.evaluate.episode import EpisodeResult
    from baselines.evaluate.plan import PolicySpec

    weights = tmp_path / "w.safetensors"
    weights.write_bytes(b"first")
    job = {"kind": "episodes", "id": "navigation-1/learned", "row": "navigation-1",
           "task": "navigation", "config": {"n_robots": 1}, "seeds": [0, 1],
           "spec": PolicySpec("learned", "navigation", weights=str(weights))}
    result = EpisodeResult(0, True, 1, 1, 3.0, 30, float("inf"), 0.5, 0.0, 0.0, 0.0, 1.5, "", "", {})
    store = cell_store.CellStore(tmp_path / "out", resume=False)
    store.record(job, {"id": job["id"], "results": [result], "seconds": 2.0, "cpu_seconds": 1.0})
    todo, reused = cell_store.CellStore(tmp_path / "out", resume=True).split([job])
    assert [j["seeds"] for j in todo] == [[1]]
    assert reused[0]["results"] == [result] and reused[0]["seconds"] == 2.0
    moved = tmp_path / "moved.safetensors"  # the same bytes elsewhere: still the same cell
    moved.write_bytes(b"first")
    todo, _ = store.split([{**job, "spec": PolicySpec("learned", "navigation", weights=str(moved))}])
    assert [j["seeds"] for j in todo] == [[1]]
    weights.write_bytes(b"other")  # other weights, another config: nothing is reused
    for changed in (job, {**job, "config": {"n_robots": 1, "control_hz": 10}}):
        todo, reused = store.split([changed])
        assert [j["seeds"] for j in todo] == [[0, 1]] and reused == []
    cell_store.CellStore(tmp_path / "out", resume=False)  # without --resume: an empty store
    assert not (tmp_path / "out" / cell_store.STORE).exists()


def test_resume_and_out_must_name_one_folder(capsys) -> None:
    assert main(["evaluate", "--resume", "a", "--out", "b", "--tasks", "navigation-1"]) == 2
    assert "--resume a and --out b name different folders" in capsys.readouterr().err


def test_a_stored_trace_reads_back_equal(tmp_path) -> None:
    import numpy as np

    from baselines.evaluate.runner import Trace

    trace = Trace("navigation-1", "navigation", "scripted", 3, time=[0.0, 0.1],
                  robots=[np.zeros((1, 3)), np.ones((1, 3))], loads=[np.zeros((0, 3))] * 2,
                  goals=np.array([[1.0, 2.0, 3.0]]), goal_label="robot goals", success=True,
                  frames=[np.full((4, 5, 3), 7, np.uint8)], sim_seconds=0.1)
    path = tmp_path / "trace.npz"
    cell_store.save_trace(path, trace)
    back = cell_store.load_trace(path)
    assert (back.row, back.task, back.policy, back.seed, back.success, back.goal_label) == \
        ("navigation-1", "navigation", "scripted", 3, True, "robot goals")
    assert back.time == trace.time and np.array_equal(np.array(back.robots), np.array(trace.robots))
    assert np.array(back.loads).shape == (2, 0, 3) and np.array_equal(back.goals, trace.goals)
    assert len(back.frames) == 1 and back.frames[0].dtype == np.uint8 and back.frames[0][0, 0, 0] == 7
    path.write_bytes(path.read_bytes()[:100])  # unreadable: run again, not a crash
    assert cell_store.load_trace(path) is None
