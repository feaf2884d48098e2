"""``cobot evaluate --weights``: a weights file or a ``cobot train`` run directory."""

import json
import shutil

import pytest

from agents.policies import learned
from baselines.cli import main
from baselines.evaluate import plan as eval_plan
from baselines.evaluate.weights import resolve_weights, rows_for_weights

NAV1 = learned.WEIGHTS_DIR / "navigation-1.safetensors"


def as_run_dir(tmp_path, source=NAV1, n_robots=None):
    run = tmp_path / "run"
    run.mkdir()
    shutil.copy(source, run / "policy.safetensors")
    manifest = json.loads(source.with_suffix(".json").read_text())
    if n_robots is not None:
        manifest["config"]["env_config"]["n_robots"] = n_robots
    (run / "policy.json").write_text(json.dumps(manifest))
    return run


def test_run_directory_is_scored_on_its_row_with_its_own_weights(tmp_path, capsys) -> None:
    run = as_run_dir(tmp_path)
    out = tmp_path / "out"
    assert main(["evaluate", "--weights", str(run), "--policy", "learned", "--episodes", "2",
                 "--workers", "1", "--no-videos", "--no-figures", "--no-progress",
                 "--out", str(out)]) == 0
    data = json.loads((out / "evaluation.json").read_text())
    (cell,) = data["results"]
    assert cell["summary"]["row"] == "navigation-1"
    assert cell["summary"]["weights"] == str(run / "policy.safetensors")
    assert cell["summary"]["episodes"] == 2 and cell["summary"]["status"] == "ok"
    assert "--weights" in data["command"] and data["platform"]["cpu_count"] >= 1
    # the same policy through the shipped lookup scores the same episodes
    shipped = tmp_path / "shipped"
    assert main(["evaluate", "--tasks", "navigation-1", "--policy", "learned", "--episodes", "2",
                 "--workers", "1", "--no-videos", "--no-figures", "--no-progress",
                 "--out", str(shipped)]) == 0
    want = json.loads((shipped / "evaluation.json").read_text())["results"][0]
    assert want["episodes"] == cell["episodes"]


def test_weights_for_another_robot_count_get_their_own_row(tmp_path) -> None:
    nav = learned.WEIGHTS_DIR / "navigation.safetensors"
    run = as_run_dir(tmp_path, nav, n_robots=2)
    rows = rows_for_weights(resolve_weights(run), eval_plan.eval_rows(), eval_plan.eval_rows())
    assert rows == [("navigation-2", "navigation", {"n_robots": 2}, None)]
    # a file path works as well as the run directory
    assert resolve_weights(run / "policy.safetensors") == run / "policy.safetensors"


@pytest.mark.parametrize("make, message", [
    (lambda p: p, "holds no policy.safetensors"),
    (lambda p: p / "missing.safetensors", "expected a .safetensors file"),
])
def test_bad_weights_paths_are_one_line_errors(tmp_path, capsys, make, message) -> None:
    assert main(["evaluate", "--weights", str(make(tmp_path)), "--no-progress",
                 "--out", str(tmp_path / "o")]) == 2
    err = [x for x in capsys.readouterr().err.splitlines() if not x.startswith("pybullet")]
    assert len(err) == 1 and message in err[0] and err[0].startswith("cobot evaluate: error:")
