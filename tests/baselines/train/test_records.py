"""``cobot train`` records: progress.csv rows for short runs, the platform, no pickles on resume."""

import builtins
import csv
import json
import os
import pickle
import zipfile

import pytest

pytest.importorskip("stable_baselines3")

from baselines.cli import main  # noqa: E402
from baselines.train.records import PROGRESS_COLUMNS  # noqa: E402

SHORT = ["--n-envs", "2", "--eval-episodes", "1", "--env", "control_hz=10", "--ppo", "n_steps=64",
         "--ppo", "batch_size=64"]


def test_short_run_logs_a_row_per_update_and_the_platform(tmp_path) -> None:
    out = tmp_path / "run"
    # 2 envs x 64 steps a rollout: two updates, and no episode (300 steps at 10 Hz) ends
    assert main(["train", "navigation", "--timesteps", "256", "--out", str(out), *SHORT]) == 0
    rows = list(csv.reader((out / "progress.csv").open()))
    assert tuple(rows[0]) == PROGRESS_COLUMNS
    assert [int(r[0]) for r in rows[1:]] == [128, 256]
    for r in rows[1:]:
        rec = dict(zip(PROGRESS_COLUMNS, r, strict=True))
        assert rec["return"] == "" and rec["episodes"] == "0"  # no episode ended yet
        assert float(rec["step_reward"]) == pytest.approx(float(rec["step_reward"]))
    manifest = json.loads((out / "policy.json").read_text())
    plat = manifest["platform"]
    assert plat["cpu_count"] == os.cpu_count() and plat["cpu"] and plat["os"]
    assert plat["packages"]["numpy"] and plat["packages"]["torch"]
    assert "machine" not in manifest or manifest["machine"] != "2-core development machine"


class Payload:
    """Unpickling this writes a marker file (what a crafted run directory could do)."""

    def __init__(self, marker: str) -> None:
        self.marker = marker

    def __reduce__(self):
        return builtins.exec, (f"open({self.marker!r}, 'w').write('ran')",)


@pytest.fixture()
def run_dir(tmp_path):
    out = tmp_path / "run"
    assert main(["train", "navigation", "--timesteps", "128", "--checkpoint-every", "128",
                 "--out", str(out), *SHORT]) == 0
    return out


def test_resume_refuses_a_pickled_normaliser(run_dir, tmp_path, capsys) -> None:
    ck = run_dir / "checkpoints"
    (ck / "vecnormalize_128_steps.safetensors").unlink()
    marker = tmp_path / "pwned"
    (ck / "vecnormalize_128_steps.pkl").write_bytes(pickle.dumps(Payload(str(marker))))
    assert main(["train", "navigation", "--timesteps", "256", "--resume", "--out", str(run_dir),
                 *SHORT]) == 2
    err = capsys.readouterr().err
    assert "pickled normaliser vecnormalize_128_steps.pkl (refused" in err
    assert not marker.exists()


def test_resume_refuses_pickled_objects_in_the_model_archive(run_dir, tmp_path, capsys) -> None:
    path = run_dir / "checkpoints" / "model_128_steps.zip"
    marker = tmp_path / "pwned"
    with zipfile.ZipFile(path) as z:
        entries = {n: z.read(n) for n in z.namelist()}
    entries["policy.pth"] = pickle.dumps(Payload(str(marker)))
    with zipfile.ZipFile(path, "w") as z:
        for name, data in entries.items():
            z.writestr(name, data)
    assert main(["train", "navigation", "--timesteps", "256", "--resume", "--out", str(run_dir),
                 *SHORT]) == 2
    assert "cannot be loaded safely" in capsys.readouterr().err
    assert not marker.exists()


def test_resume_continues_from_the_safetensors_statistics(run_dir) -> None:
    from safetensors.numpy import load_file

    before = load_file(str(run_dir / "checkpoints" / "vecnormalize_128_steps.safetensors"))
    assert main(["train", "navigation", "--timesteps", "256", "--resume", "--out", str(run_dir),
                 *SHORT]) == 0
    after = load_file(str(run_dir / "checkpoints" / "vecnormalize_256_steps.safetensors"))
    # continued: 128 more steps (and the 2 reset observations), not restarted from 0
    assert after["obs_rms.count"][0] == before["obs_rms.count"][0] + 130
    assert not list((run_dir / "checkpoints").glob("*.pkl"))
    assert json.loads((run_dir / "policy.json").read_text())["resumed_from"] == 128


def test_resume_skips_a_cut_newest_checkpoint_and_names_it(run_dir, capsys) -> None:
    """The newest checkpoint cut in half (what a kill during an in-place write leaves) still
    opens as a zip, the one nested in it; --resume names it, skips it, resumes from 128."""
    import shutil

    ck = run_dir / "checkpoints"
    data = (ck / "model_128_steps.zip").read_bytes()
    (ck / "model_256_steps.zip").write_bytes(data[: len(data) // 2])
    for suffix in (".safetensors", ".json"):
        shutil.copy(ck / f"vecnormalize_128_steps{suffix}", ck / f"vecnormalize_256_steps{suffix}")
    capsys.readouterr()
    assert main(["train", "navigation", "--timesteps", "256", "--resume", "--out", str(run_dir),
                 *SHORT]) == 0
    err = capsys.readouterr().err
    assert f"--resume: skipping checkpoint {ck / 'model_256_steps.zip'} (unreadable: no member data, " \
           f"policy.pth" in err
    manifest = json.loads((run_dir / "policy.json").read_text())
    assert manifest["resumed_from"] == 128 and manifest["timesteps"] == 256
    assert manifest["history"][-1]["skipped_checkpoints"] == ["model_256_steps.zip"]
    with zipfile.ZipFile(ck / "model_256_steps.zip") as archive:  # written again, whole
        assert "policy.pth" in archive.namelist()
