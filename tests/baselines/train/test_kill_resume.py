"""``cobot train`` killed with SIGKILL (at random points and half-way through a checkpoint write),
then ``--resume``d until it finishes: the run ends at its budget, its legs say what each
process did, and no file in the run directory is truncated. SB3 and BenchMARL backends."""

import csv
import importlib.util
import json
import os
import random
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")
pytestmark = pytest.mark.slow  # each test trains, kills and resumes in subprocesses (1-2 min)

from cobot_envs import atomic  # noqa: E402

ROOT = Path(__file__).resolve().parents[3]
NAV = ["--n-envs", "1", "--eval-episodes", "1", "--env", "control_hz=10", "--env", "max_seconds=5"]


def _cobot(argv: list[str], abort: str = "") -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    env.pop(atomic.ABORT_ENV, None)
    if abort:
        env[atomic.ABORT_ENV] = abort
    return subprocess.Popen([sys.executable, "-m", "baselines.cli", *argv], env=env, cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _rows(path: Path) -> int:
    return max(0, atomic.complete_text(path).count("\n") - 1)


def _kill_after_rows(proc: subprocess.Popen, progress: Path, rows: int, rng: random.Random) -> None:
    """SIGKILL ``proc`` at a random moment after ``progress`` has ``rows`` more rows."""
    goal = _rows(progress) + rows
    deadline = time.time() + 240
    while _rows(progress) < goal and proc.poll() is None and time.time() < deadline:
        time.sleep(0.05)
    time.sleep(rng.uniform(0.0, 0.3))
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=60)


def _finish(proc: subprocess.Popen) -> tuple[int, str]:
    _, err = proc.communicate(timeout=600)
    return proc.returncode, err


def _assert_nothing_truncated(run: Path, own_only: bool = False) -> None:
    """Every file of the run reads back whole; no temporary is left (``own_only``: skip
    BenchMARL's own logs, which it writes in place)."""
    from safetensors.numpy import load_file

    assert not [p for p in run.rglob(".*") if atomic.TEMPORARY.match(p.name)]
    checked = 0
    for p in run.rglob("*"):
        if not p.is_file() or "tb" in p.relative_to(run).parts:
            continue
        if own_only and "benchmarl" in p.relative_to(run).parts and p.suffix != ".pt":
            continue
        if p.suffix == ".json":
            json.loads(p.read_text())
        elif p.suffix in (".zip", ".pt"):
            with zipfile.ZipFile(p) as archive:
                assert archive.testzip() is None, p
        elif p.suffix == ".safetensors":
            assert load_file(str(p)), p
        elif p.suffix == ".csv":
            text = p.read_text()
            assert text.endswith("\n"), p
            widths = {len(r) for r in csv.reader(text.splitlines())}
            assert len(widths) == 1, (p, widths)
        else:
            continue
        checked += 1
    assert checked >= 5


def _assert_legs(run: Path, manifest: dict, total: int, statuses: list[str]) -> list[dict]:
    legs = json.loads((run / "history.json").read_text())
    assert [leg["status"] for leg in legs] == statuses
    assert legs[0]["from_timesteps"] == 0 and legs[-1]["to_timesteps"] == total == manifest["timesteps"]
    for before, after in zip(legs, legs[1:], strict=False):
        assert "--resume" in after["command"]
        assert after["from_timesteps"] <= before["to_timesteps"]  # resumed from a checkpoint it wrote
    assert manifest["history"] == legs
    assert manifest["resumed_from"] == legs[-1]["from_timesteps"]
    return legs


def test_sb3_run_killed_at_random_points_and_mid_checkpoint_resumes_to_the_end(tmp_path) -> None:
    rng = random.Random(27)
    run = tmp_path / "run"
    total = 2048
    argv = ["train", "navigation", "--timesteps", str(total), "--checkpoint-every", "256",
            "--ppo", "n_steps=128", "--ppo", "batch_size=64", "--ppo", "n_epochs=2",
            "--out", str(run), *NAV]
    ck = run / "checkpoints"
    # 1. killed half-way through writing its third checkpoint archive (model_768_steps.zip)
    rc, err = _finish(_cobot(argv, abort="3:model_"))
    assert rc == -signal.SIGKILL, err[-2000:]
    assert sorted(p.name for p in ck.glob("model_*.zip")) == ["model_256_steps.zip", "model_512_steps.zip"]
    assert (ck / "vecnormalize_768_steps.safetensors").is_file()  # the normaliser goes first
    assert [p for p in ck.iterdir() if atomic.TEMPORARY.match(p.name)]  # the cut temporary
    (leg,) = json.loads((run / "history.json").read_text())
    assert leg["status"] == "running" and leg["to_timesteps"] == 512
    # 2. resumed, then killed at a random moment of its training
    _kill_after_rows(_cobot([*argv, "--resume"]), run / "progress.csv", rng.randint(2, 5), rng)
    # 3. its newest checkpoint cut in half by hand (what an in-place write killed leaves)
    steps = sorted(int(p.stem.split("_")[1]) for p in ck.glob("model_*_steps.zip"))
    newest = ck / f"model_{steps[-1]}_steps.zip"
    newest.write_bytes(newest.read_bytes()[: newest.stat().st_size // 2])
    # 4. resumed, then killed half-way through a progress.csv row
    rc, err = _finish(_cobot([*argv, "--resume"], abort="2:progress"))
    assert rc == -signal.SIGKILL, err[-2000:]
    assert f"--resume: skipping checkpoint {newest} (unreadable" in err
    # 5. resumed to the end
    rc, err = _finish(_cobot([*argv, "--resume"]))
    assert rc == 0, err[-3000:]
    manifest = json.loads((run / "policy.json").read_text())
    assert manifest["stopped"] is False and 0.0 <= manifest["success_rate"] <= 1.0
    legs = _assert_legs(run, manifest, total, ["killed", "killed", "killed", "finished"])
    assert legs[1]["from_timesteps"] == 512
    assert legs[2]["from_timesteps"] == steps[-2] and legs[2]["skipped_checkpoints"] == [newest.name]
    assert manifest["wall_time_total_s"] == pytest.approx(sum(leg["wall_time_s"] for leg in legs))
    with open(run / "progress.csv", newline="") as fh:
        done = [int(r["robot_steps"]) for r in csv.DictReader(fh)]
    assert done == sorted(set(done)) and done[-1] == total  # no row twice, none torn
    _assert_nothing_truncated(run)


@pytest.mark.skipif(importlib.util.find_spec("benchmarl") is None,
                    reason="the marl extra (benchmarl) is not installed")
def test_benchmarl_run_killed_at_random_points_and_mid_checkpoint_resumes_to_the_end(tmp_path) -> None:
    rng = random.Random(28)
    run = tmp_path / "marl"
    total = 400
    argv = ["train", "navigation", "--backend", "benchmarl", "--timesteps", str(total),
            "--n-envs", "2", "--checkpoint-every", "100", "--eval-episodes", "1",
            "--env", "control_hz=10", "--env", "max_seconds=5",
            "--marl", "frames_per_batch=100", "--marl", "minibatch_size=50",
            "--marl", "minibatch_iters=2", "--marl", "hidden=[16,16]", "--out", str(run)]
    # 1. killed half-way through writing its second checkpoint (checkpoint_200.pt)
    rc, err = _finish(_cobot(argv, abort="2:checkpoint_"))
    assert rc == -signal.SIGKILL, err[-2000:]
    (leg,) = json.loads((run / "history.json").read_text())
    assert leg["status"] == "running" and leg["to_timesteps"] == 100
    # 2. resumed, then killed at a random moment
    _kill_after_rows(_cobot([*argv, "--resume"]), run / "progress.csv", rng.randint(1, 2), rng)
    # 3. resumed to the end
    rc, err = _finish(_cobot([*argv, "--resume"]))
    assert rc == 0, err[-3000:]
    manifest = json.loads((run / "manifest.json").read_text())
    legs = _assert_legs(run, manifest, total, ["killed", "killed", "finished"])
    assert legs[1]["from_timesteps"] == 100
    assert manifest["commands"] == [leg["command"] for leg in legs]
    assert manifest["wall_seconds"] == pytest.approx(sum(leg["wall_time_s"] for leg in legs), abs=0.2)
    assert json.loads((run / "policy.json").read_text())["env_steps"] == total  # 1 robot
    with open(run / "progress.csv", newline="") as fh:
        done = [int(r["env_steps"]) for r in csv.DictReader(fh)]
    assert done == list(range(100, total + 1, 100))  # each batch once: the killed ones again
    _assert_nothing_truncated(run, own_only=True)
